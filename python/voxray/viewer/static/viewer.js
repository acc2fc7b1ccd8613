"use strict";
(() => {
  // src/math.ts
  var add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
  var sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  var scale = (a, k) => [a[0] * k, a[1] * k, a[2] * k];
  var dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  var cross = (a, b) => [
    a[1] * b[2] - a[2] * b[1],
    a[2] * b[0] - a[0] * b[2],
    a[0] * b[1] - a[1] * b[0]
  ];
  var norm = (a) => Math.sqrt(dot(a, a));
  function normalize(a) {
    const n = norm(a);
    return n > 0 ? scale(a, 1 / n) : [0, 0, 0];
  }
  function rotate(v, axis, deg) {
    const k = normalize(axis);
    const t = deg * Math.PI / 180;
    const c = Math.cos(t);
    const s = Math.sin(t);
    const kv = cross(k, v);
    const kd = dot(k, v) * (1 - c);
    return [v[0] * c + kv[0] * s + k[0] * kd, v[1] * c + kv[1] * s + k[1] * kd, v[2] * c + kv[2] * s + k[2] * kd];
  }
  function identity4() {
    return [
      [1, 0, 0, 0],
      [0, 1, 0, 0],
      [0, 0, 1, 0],
      [0, 0, 0, 1]
    ];
  }
  function mul4(a, b) {
    const out = identity4();
    for (let i = 0; i < 4; i++) {
      for (let j = 0; j < 4; j++) {
        let s = 0;
        for (let k = 0; k < 4; k++) s += a[i][k] * b[k][j];
        out[i][j] = s;
      }
    }
    return out;
  }
  function apply4(m, p) {
    return [
      m[0][0] * p[0] + m[0][1] * p[1] + m[0][2] * p[2] + m[0][3],
      m[1][0] * p[0] + m[1][1] * p[1] + m[1][2] * p[2] + m[1][3],
      m[2][0] * p[0] + m[2][1] * p[1] + m[2][2] * p[2] + m[2][3]
    ];
  }
  function translation4(d) {
    const m = identity4();
    m[0][3] = d[0];
    m[1][3] = d[1];
    m[2][3] = d[2];
    return m;
  }
  function rotation4(axis, deg) {
    const m = identity4();
    const cols = [rotate([1, 0, 0], axis, deg), rotate([0, 1, 0], axis, deg), rotate([0, 0, 1], axis, deg)];
    for (let c = 0; c < 3; c++) for (let r = 0; r < 3; r++) m[r][c] = cols[c][r];
    return m;
  }
  function rotationAbout(c, axis, deg) {
    return mul4(translation4(c), mul4(rotation4(axis, deg), translation4(scale(c, -1))));
  }
  function isIdentity(m) {
    const id = identity4();
    return m.every((row, i) => row.every((v, j) => Math.abs(v - id[i][j]) < 1e-12));
  }
  function tidy4(m) {
    return m.map((row) => row.map((v) => Math.abs(v) < 1e-12 ? 0 : v));
  }
  function boxCorners(b) {
    const out = [];
    for (const z of [b[4], b[5]]) for (const y of [b[2], b[3]]) for (const x of [b[0], b[1]]) out.push([x, y, z]);
    return out;
  }
  var BOX_EDGES = [
    [0, 1],
    [2, 3],
    [4, 5],
    [6, 7],
    [0, 2],
    [1, 3],
    [4, 6],
    [5, 7],
    [0, 4],
    [1, 5],
    [2, 6],
    [3, 7]
  ];
  function boundsOf(points) {
    const b = [Infinity, -Infinity, Infinity, -Infinity, Infinity, -Infinity];
    for (const p of points) {
      for (let a = 0; a < 3; a++) {
        b[2 * a] = Math.min(b[2 * a], p[a]);
        b[2 * a + 1] = Math.max(b[2 * a + 1], p[a]);
      }
    }
    return b;
  }
  var clamp = (v, lo, hi) => Math.min(hi, Math.max(lo, v));

  // src/camera.ts
  function basis(cam) {
    const d = sub(cam.focal_point, cam.position);
    const dist = norm(d);
    const dir = normalize(d);
    const right = normalize(cross(dir, cam.view_up));
    const up = cross(right, dir);
    return { dir, right, up, dist };
  }
  function keyLight(cam) {
    const b = basis(cam);
    const d = add(b.dir, add(scale(b.up, -0.7), scale(b.right, 0.7)));
    return d.map((v) => Math.round(v * 1e6) / 1e6);
  }
  function copy(cam) {
    return {
      position: [...cam.position],
      focal_point: [...cam.focal_point],
      view_up: [...cam.view_up],
      view_angle: cam.view_angle,
      parallel_scale: cam.parallel_scale,
      parallel: cam.parallel
    };
  }
  function orbit(cam, azimuthDeg, elevationDeg) {
    const out = copy(cam);
    const f = out.focal_point;
    let off = sub(out.position, f);
    if (azimuthDeg) off = rotate(off, out.view_up, azimuthDeg);
    out.position = add(f, off);
    if (elevationDeg) {
      const b = basis(out);
      const axis = scale(b.right, -1);
      out.position = add(f, rotate(sub(out.position, f), axis, elevationDeg));
      out.view_up = rotate(b.up, axis, elevationDeg);
    } else {
      out.view_up = basis(out).up;
    }
    return out;
  }
  function worldPerPixel(cam, heightPx, depth) {
    if (cam.parallel) return 2 * cam.parallel_scale / heightPx;
    const d = depth ?? basis(cam).dist;
    return 2 * d * Math.tan(cam.view_angle * Math.PI / 360) / heightPx;
  }
  function pan(cam, dxPx, dyPx, heightPx) {
    const out = copy(cam);
    const b = basis(cam);
    const k = worldPerPixel(cam, heightPx);
    const move = add(scale(b.right, -dxPx * k), scale(b.up, dyPx * k));
    out.position = add(out.position, move);
    out.focal_point = add(out.focal_point, move);
    return out;
  }
  function dolly(cam, factor) {
    const out = copy(cam);
    if (cam.parallel) {
      out.parallel_scale = cam.parallel_scale / factor;
      return out;
    }
    const b = basis(cam);
    const dist = Math.max(b.dist / factor, 1e-6);
    out.position = sub(out.focal_point, scale(b.dir, dist));
    return out;
  }
  function project(cam, p, width, height) {
    const b = basis(cam);
    const v = sub(p, cam.position);
    const z = dot(v, b.dir);
    const x = dot(v, b.right);
    const y = dot(v, b.up);
    let half;
    if (cam.parallel) {
      half = cam.parallel_scale;
    } else {
      if (z <= 1e-9) return null;
      half = z * Math.tan(cam.view_angle * Math.PI / 360);
    }
    const aspect = width / height;
    return [(1 + x / (half * aspect)) * 0.5 * width, (1 - y / half) * 0.5 * height, z];
  }

  // src/dom.ts
  function h(tag, attrs = {}, ...children) {
    const el = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs)) {
      if (v === null || v === void 0 || v === false) continue;
      if (typeof v === "function") {
        el.addEventListener(k.replace(/^on/, "").toLowerCase(), v);
      } else if (k === "class") {
        el.className = String(v);
      } else if (k in el && typeof el[k] !== "function" && k !== "list" && k !== "style") {
        el[k] = v;
      } else {
        el.setAttribute(k, v === true ? "" : String(v));
      }
    }
    for (const c of children) {
      if (c === null || c === void 0 || c === false) continue;
      el.append(typeof c === "string" ? document.createTextNode(c) : c);
    }
    return el;
  }
  function option(value, label) {
    return h("option", { value }, label ?? value);
  }
  function field(label, control, title) {
    return h("label", { class: "vx-field", title: title ?? null }, h("span", {}, label), control);
  }
  function toHex(rgb) {
    return "#" + rgb.slice(0, 3).map((c) => Math.round(Math.min(1, Math.max(0, c)) * 255).toString(16).padStart(2, "0")).join("");
  }
  function fromHex(hex) {
    const n = parseInt(hex.slice(1), 16);
    return [(n >> 16 & 255) / 255, (n >> 8 & 255) / 255, (n & 255) / 255];
  }
  function fmt(v) {
    if (!Number.isFinite(v)) return String(v);
    const a = Math.abs(v);
    if (a !== 0 && (a >= 1e5 || a < 1e-3)) return v.toExponential(3);
    return String(Math.round(v * 1e3) / 1e3);
  }
  function download(blob, name) {
    const url = URL.createObjectURL(blob);
    const a = h("a", { href: url, download: name });
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 1e4);
  }

  // src/labels.ts
  function fallbackColor(label) {
    const golden = 0.618033988749895;
    let hue = label * golden % 1;
    if (hue < 0) hue += 1;
    hue *= 6;
    const s = 0.65;
    const v = 0.95;
    const c = v * s;
    const x = c * (1 - Math.abs(hue % 2 - 1));
    const table = [[c, x, 0], [x, c, 0], [0, c, x], [0, x, c], [x, 0, c], [c, 0, x]];
    const [r, g, b] = table[Math.min(Math.floor(hue), 5)];
    const m = v - c;
    return [r + m, g + m, b + m];
  }
  var LabelPanel = class {
    constructor(host) {
      this.host = host;
      this.spec = null;
      this.rows = [];
      this.search = h("input", {
        type: "search",
        class: "vx-label-search",
        placeholder: "search labels by name or id",
        oninput: () => this.filter()
      });
      this.body = h("tbody");
      this.summary = h("span", { class: "vx-label-summary" });
      const all = (on) => () => {
        for (const r of this.rows) if (!r.tr.hidden) this.edit(r, "visible", on, false);
        this.host.changed(false);
      };
      this.root = h(
        "div",
        { class: "vx-labels" },
        h(
          "div",
          { class: "vx-row" },
          this.search,
          h("button", { type: "button", class: "vx-labels-all", onclick: all(true) }, "show"),
          h("button", { type: "button", class: "vx-labels-none", onclick: all(false) }, "hide")
        ),
        this.summary,
        h(
          "div",
          { class: "vx-label-scroll" },
          h(
            "table",
            { class: "vx-label-table" },
            h("thead", {}, h(
              "tr",
              {},
              h("th", {}, "on"),
              h("th", {}, ""),
              h("th", {}, "id"),
              h("th", {}, "name"),
              h("th", {}, "voxels"),
              h("th", {}, "opacity")
            )),
            this.body
          )
        )
      );
    }
    set(spec, info, table) {
      this.spec = spec;
      this.rows = [];
      this.body.replaceChildren();
      if (!spec || !table) return;
      const background = spec.label_background === void 0 ? 0 : spec.label_background;
      const byId = new Map(table.map((r) => [r.id, r]));
      const counts = /* @__PURE__ */ new Map();
      if (info?.values) info.values.ids.forEach((id, i) => counts.set(id, info.values.counts[i]));
      const ids = info?.values ? info.values.ids : table.map((r) => r.id);
      const defaultOpacity = spec.label_opacity ?? 1;
      for (const id of ids) {
        if (id === background) continue;
        const t = byId.get(id);
        const base = t ? { color: t.color, opacity: t.opacity, visible: t.visible } : { color: fallbackColor(id), opacity: defaultOpacity, visible: true };
        const row = {
          id,
          name: t?.name || (t ? "" : "(not in the table)"),
          count: counts.get(id) ?? null,
          base,
          tr: h("tr", { "data-label-id": id }),
          visible: h("input", { type: "checkbox", class: "vx-label-visible", title: "visible" }),
          color: h("input", { type: "color", class: "vx-label-color" }),
          opacity: h("input", { type: "range", class: "vx-label-opacity", min: 0, max: 1, step: 0.01 })
        };
        row.visible.addEventListener("change", () => this.edit(row, "visible", row.visible.checked));
        row.color.addEventListener("input", () => this.edit(row, "color", fromHex(row.color.value)));
        row.opacity.addEventListener("input", () => this.edit(row, "opacity", parseFloat(row.opacity.value), true));
        row.opacity.addEventListener("change", () => this.host.setInteracting(false));
        row.tr.append(
          h("td", {}, row.visible),
          h("td", {}, row.color),
          h("td", { class: "vx-num" }, String(id)),
          h("td", { class: "vx-label-name" }, row.name),
          h("td", { class: "vx-num" }, row.count === null ? "" : String(row.count)),
          h("td", {}, row.opacity)
        );
        this.rows.push(row);
        this.body.append(row.tr);
      }
      this.sync();
      this.filter();
    }
    /** The current value of a label (override, else the table's). */
    value(row) {
      const o = this.spec?.label_overrides?.[String(row.id)] ?? {};
      return { color: o.color ?? row.base.color, opacity: o.opacity ?? row.base.opacity, visible: o.visible ?? row.base.visible };
    }
    sync() {
      for (const row of this.rows) {
        const v = this.value(row);
        row.visible.checked = v.visible;
        row.color.value = toHex(v.color);
        row.opacity.value = String(v.opacity);
        row.tr.classList.toggle("vx-off", !v.visible);
      }
      const shown = this.rows.filter((r) => this.value(r).visible).length;
      this.summary.textContent = `${this.rows.length} labels in the volume, ${shown} shown`;
    }
    edit(row, key, value, interactive = false) {
      var _a, _b;
      if (!this.spec) return;
      const all = (_a = this.spec).label_overrides ?? (_a.label_overrides = {});
      const o = all[_b = String(row.id)] ?? (all[_b] = {});
      const same = key === "color" ? value.every((c, i) => Math.abs(c - row.base.color[i]) < 0.5 / 255) : value === row.base[key];
      if (same) delete o[key];
      else o[key] = value;
      if (Object.keys(o).length === 0) delete all[String(row.id)];
      if (Object.keys(all).length === 0) delete this.spec.label_overrides;
      this.sync();
      if (interactive) this.host.setInteracting(true);
      this.host.changed(interactive);
    }
    filter() {
      const q = this.search.value.trim().toLowerCase();
      for (const r of this.rows) {
        r.tr.hidden = q !== "" && !r.name.toLowerCase().includes(q) && String(r.id) !== q;
      }
    }
    /** For tests: the row of a label id, or of the first name containing `name`. */
    row(which) {
      const r = this.rows.find((x) => typeof which === "number" ? x.id === which : x.name.toLowerCase().includes(which.toLowerCase()));
      return r ? r.tr : null;
    }
  };

  // src/tfeditor.ts
  var HEIGHT = 150;
  var PAD = 8;
  var BAR_H = 14;
  var MARK_H = 9;
  function evalLinear(points, x, n) {
    if (points.length === 0) return new Array(n).fill(0);
    if (x <= points[0][0]) return points[0].slice(1, 1 + n);
    const last = points[points.length - 1];
    if (x >= last[0]) return last.slice(1, 1 + n);
    for (let i = 1; i < points.length; i++) {
      if (x < points[i][0]) {
        const a = points[i - 1];
        const b = points[i];
        const t = (x - a[0]) / (b[0] - a[0]);
        return a.slice(1, 1 + n).map((v, k) => v + t * (b[1 + k] - v));
      }
    }
    return last.slice(1, 1 + n);
  }
  var TFEditor = class {
    constructor(host) {
      this.host = host;
      this.spec = null;
      this.info = null;
      this.colormaps = {};
      this.presets = [];
      this.drag = null;
      this.selected = null;
      this.pickIndex = -1;
      this.canvas = h("canvas", { class: "vx-tf-canvas", tabIndex: 0, title: "Transfer function" });
      this.ctx = this.canvas.getContext("2d");
      this.cmapSelect = h("select", { class: "vx-cmap", onchange: () => this.applyColormap(this.cmapSelect.value) });
      this.presetSelect = h("select", { class: "vx-preset", onchange: () => this.applyPreset(this.presetSelect.value) });
      this.windowInput = h("input", { type: "number", class: "vx-window", step: "any", onchange: () => this.applyWindowLevel() });
      this.levelInput = h("input", { type: "number", class: "vx-level", step: "any", onchange: () => this.applyWindowLevel() });
      this.picker = h("input", { type: "color", class: "vx-color-picker", oninput: () => this.pickColor() });
      this.readout = h("div", { class: "vx-tf-readout" }, "\xA0");
      const fit = h("button", {
        type: "button",
        class: "vx-fit",
        title: "Stretch the points over the data range",
        onclick: () => this.fitToData()
      }, "Fit to data");
      this.root = h(
        "div",
        { class: "vx-tf" },
        this.canvas,
        this.readout,
        h("div", { class: "vx-row" }, field("Colormap", this.cmapSelect), field("Preset", this.presetSelect)),
        h("div", { class: "vx-row" }, field("Window", this.windowInput), field("Level", this.levelInput), fit),
        this.picker,
        h("div", { class: "vx-hint" }, "click: add \xB7 drag: move \xB7 double-click / right-click: delete \xB7 double-click a colour marker: pick colour")
      );
      const c = this.canvas;
      c.addEventListener("pointerdown", (e) => this.onDown(e));
      c.addEventListener("pointermove", (e) => this.onMove(e));
      c.addEventListener("pointerup", (e) => this.onUp(e));
      c.addEventListener("pointercancel", (e) => this.onUp(e));
      c.addEventListener("dblclick", (e) => this.onDouble(e));
      c.addEventListener("contextmenu", (e) => {
        e.preventDefault();
        const hit = this.hit(...this.local(e));
        if (hit) this.remove(hit);
      });
      c.addEventListener("keydown", (e) => {
        if ((e.key === "Delete" || e.key === "Backspace") && this.selected) {
          this.remove(this.selected);
          e.preventDefault();
        }
      });
      new ResizeObserver(() => this.draw()).observe(c);
    }
    set(spec, info, colormaps, presets) {
      this.spec = spec;
      this.info = info;
      this.colormaps = colormaps;
      this.presets = presets;
      this.selected = null;
      this.cmapSelect.replaceChildren(option("", "(choose)"), ...Object.keys(colormaps).map((n) => option(n)));
      this.presetSelect.replaceChildren(option("", "(choose)"), ...presets.map((p) => option(p.name)));
      this.sync();
    }
    /** Re-reads the spec (after an outside change) and redraws. */
    sync() {
      const [lo, hi] = this.span();
      this.windowInput.value = fmt(hi - lo);
      this.levelInput.value = fmt((lo + hi) / 2);
      this.draw();
    }
    // --- geometry ------------------------------------------------------------------------------
    get colorPoints() {
      return this.spec?.color ?? [];
    }
    get opacityPoints() {
      return this.spec?.opacity ?? [];
    }
    /** The x-range shown: the data range and every point. */
    domain() {
      let lo = this.info ? this.info.range[0] : 0;
      let hi = this.info ? this.info.range[1] : 1;
      for (const p of [...this.colorPoints, ...this.opacityPoints]) {
        lo = Math.min(lo, p[0]);
        hi = Math.max(hi, p[0]);
      }
      if (!(hi > lo)) hi = lo + 1;
      return [lo, hi];
    }
    /** min and max x of all points (what window/level describe). */
    span() {
      const xs = [...this.colorPoints, ...this.opacityPoints].map((p) => p[0]);
      if (xs.length === 0) return this.domain();
      const lo = Math.min(...xs);
      const hi = Math.max(...xs);
      return hi > lo ? [lo, hi] : this.info ? [this.info.range[0], this.info.range[1]] : [lo, lo + 1];
    }
    size() {
      return [Math.max(40, this.canvas.clientWidth || 300), HEIGHT];
    }
    plotBottom() {
      return HEIGHT - PAD - BAR_H - MARK_H - 4;
    }
    barTop() {
      return HEIGHT - PAD - BAR_H - MARK_H;
    }
    xToPx(x) {
      const [d0, d1] = this.domain();
      const w = this.size()[0];
      return PAD + (x - d0) / (d1 - d0) * (w - 2 * PAD);
    }
    pxToX(px) {
      const [d0, d1] = this.domain();
      const w = this.size()[0];
      return d0 + (px - PAD) / (w - 2 * PAD) * (d1 - d0);
    }
    aToPx(a) {
      return this.plotBottom() - a * (this.plotBottom() - PAD);
    }
    pxToA(py) {
      return clamp((this.plotBottom() - py) / (this.plotBottom() - PAD), 0, 1);
    }
    local(e) {
      const r = this.canvas.getBoundingClientRect();
      return [e.clientX - r.left, e.clientY - r.top];
    }
    /** Client (page) coordinates of a point's handle: for tests and automation. */
    pointClient(kind, index) {
      const r = this.canvas.getBoundingClientRect();
      const pts = kind === "opacity" ? this.opacityPoints : this.colorPoints;
      const p = pts[index];
      const x = this.xToPx(p[0]);
      const y = kind === "opacity" ? this.aToPx(p[1]) : this.barTop() + BAR_H + MARK_H / 2;
      return { x: r.left + x, y: r.top + y };
    }
    hit(px, py) {
      let best = null;
      let bestD = 9;
      this.opacityPoints.forEach((p, i) => {
        const d = Math.hypot(this.xToPx(p[0]) - px, this.aToPx(p[1]) - py);
        if (d < bestD) {
          bestD = d;
          best = { kind: "opacity", index: i };
        }
      });
      if (best) return best;
      if (py >= this.barTop() - 2) {
        bestD = 7;
        this.colorPoints.forEach((p, i) => {
          const d = Math.abs(this.xToPx(p[0]) - px);
          if (d < bestD) {
            bestD = d;
            best = { kind: "color", index: i };
          }
        });
      }
      return best;
    }
    // --- pointer -------------------------------------------------------------------------------
    onDown(e) {
      if (!this.spec || e.button !== 0) return;
      const [px, py] = this.local(e);
      let hit = this.hit(px, py);
      if (!hit) {
        const x = this.pxToX(px);
        if (py < this.barTop() - 2) {
          hit = this.insert("opacity", [x, this.pxToA(py)]);
        } else {
          hit = this.insert("color", [x, ...evalLinear(this.colorPoints, x, 3)]);
        }
        if (!hit) return;
        this.host.changed(true);
      }
      this.drag = hit;
      this.selected = hit;
      this.canvas.setPointerCapture(e.pointerId);
      this.host.setInteracting(true);
      this.draw();
      e.preventDefault();
    }
    onMove(e) {
      const [px, py] = this.local(e);
      const x = this.pxToX(px);
      this.readout.textContent = this.spec ? `value ${fmt(x)}   opacity ${fmt(evalLinear(this.opacityPoints, x, 1)[0])}` : "\xA0";
      if (!this.drag || !this.spec) return;
      const pts = this.drag.kind === "opacity" ? this.opacityPoints : this.colorPoints;
      const i = this.drag.index;
      const [d0, d1] = this.domain();
      const eps = (d1 - d0) * 1e-4;
      const lo = i > 0 ? pts[i - 1][0] + eps : -Infinity;
      const hi = i < pts.length - 1 ? pts[i + 1][0] - eps : Infinity;
      pts[i][0] = clamp(x, lo, hi);
      if (this.drag.kind === "opacity") pts[i][1] = this.pxToA(py);
      this.host.changed(true);
      this.sync();
    }
    onUp(e) {
      if (!this.drag) return;
      this.drag = null;
      if (this.canvas.hasPointerCapture(e.pointerId)) this.canvas.releasePointerCapture(e.pointerId);
      this.host.setInteracting(false);
    }
    onDouble(e) {
      const hit = this.hit(...this.local(e));
      if (!hit) return;
      if (hit.kind === "color") {
        this.pickIndex = hit.index;
        this.picker.value = toHex(this.colorPoints[hit.index].slice(1, 4));
        this.picker.click();
      } else {
        this.remove(hit);
      }
    }
    pickColor() {
      const p = this.colorPoints[this.pickIndex];
      if (!p) return;
      const [r, g, b] = fromHex(this.picker.value);
      p[1] = r;
      p[2] = g;
      p[3] = b;
      this.host.changed(false);
      this.draw();
    }
    insert(kind, point) {
      if (!this.spec) return null;
      const pts = kind === "opacity" ? this.opacityPoints : this.colorPoints;
      let i = pts.findIndex((p) => p[0] > point[0]);
      if (i < 0) i = pts.length;
      if (pts.some((p) => p[0] === point[0])) return null;
      pts.splice(i, 0, point);
      return { kind, index: i };
    }
    remove(hit) {
      const pts = hit.kind === "opacity" ? this.opacityPoints : this.colorPoints;
      if (pts.length <= 1) return;
      pts.splice(hit.index, 1);
      this.selected = null;
      this.host.changed(false);
      this.sync();
    }
    // --- menus ---------------------------------------------------------------------------------
    applyColormap(name) {
      const stops = this.colormaps[name];
      if (!this.spec || !stops) return;
      let [lo, hi] = this.span();
      if (!(hi > lo) && this.info) [lo, hi] = this.info.range;
      const n = stops.length;
      this.spec.color = stops.map((c, i) => [lo + (hi - lo) * i / (n - 1), c[0], c[1], c[2]]);
      this.cmapSelect.value = "";
      this.host.changed(false);
      this.sync();
    }
    applyPreset(name) {
      const p = this.presets.find((q) => q.name === name);
      if (!this.spec || !p) return;
      const xs = [...p.color, ...p.opacity].map((q) => q[0]);
      const a = Math.min(...xs);
      const b = Math.max(...xs);
      let map = (x) => x;
      let k = 1;
      if (p.units !== "HU" && this.info && b > a) {
        const [lo, hi] = this.info.range;
        k = (hi - lo) / (b - a);
        map = (x) => x === b ? hi : lo + (x - a) * k;
      }
      this.spec.color = p.color.map((q) => [map(q[0]), ...q.slice(1)]);
      this.spec.opacity = p.opacity.map((q) => [map(q[0]), ...q.slice(1)]);
      if (p.gradient_opacity) this.spec.gradient_opacity = p.gradient_opacity.map((q) => [q[0] * k, ...q.slice(1)]);
      else delete this.spec.gradient_opacity;
      Object.assign(this.spec, {
        blend: p.blend,
        shade: p.shade,
        ambient: p.ambient,
        diffuse: p.diffuse,
        specular: p.specular,
        specular_power: p.specular_power
      });
      this.presetSelect.value = "";
      this.host.changed(false);
      this.sync();
    }
    remap(lo, hi) {
      const [a, b] = this.span();
      if (!this.spec || !(b > a) || !(hi > lo)) return;
      const k = (hi - lo) / (b - a);
      const move = (p) => {
        p[0] = p[0] === b ? hi : lo + (p[0] - a) * k;
      };
      this.colorPoints.forEach(move);
      this.opacityPoints.forEach(move);
      this.host.changed(false);
      this.sync();
    }
    applyWindowLevel() {
      const w = parseFloat(this.windowInput.value);
      const l = parseFloat(this.levelInput.value);
      if (!(w > 0) || !Number.isFinite(l)) {
        this.sync();
        return;
      }
      this.remap(l - w / 2, l + w / 2);
    }
    fitToData() {
      if (this.info) this.remap(this.info.range[0], this.info.range[1]);
    }
    // --- drawing -------------------------------------------------------------------------------
    draw() {
      const [w, hgt] = this.size();
      const dpr = window.devicePixelRatio || 1;
      if (this.canvas.width !== Math.round(w * dpr) || this.canvas.height !== Math.round(hgt * dpr)) {
        this.canvas.width = Math.round(w * dpr);
        this.canvas.height = Math.round(hgt * dpr);
        this.canvas.style.height = `${hgt}px`;
      }
      const g = this.ctx;
      g.setTransform(dpr, 0, 0, dpr, 0, 0);
      g.clearRect(0, 0, w, hgt);
      g.fillStyle = "#1b1d22";
      g.fillRect(0, 0, w, hgt);
      if (!this.spec || !this.info) return;
      const bottom = this.plotBottom();
      const hist = this.info.histogram;
      const counts = hist.counts;
      const maxLog = Math.log1p(Math.max(1, ...counts));
      const [h0, h1] = hist.range;
      const bw = (h1 - h0) / counts.length || 1;
      g.fillStyle = "#3a3f4b";
      counts.forEach((c, i) => {
        if (!c) return;
        const x0 = this.xToPx(h0 + i * bw);
        const x1 = Math.max(x0 + 1, this.xToPx(h0 + (i + 1) * bw));
        const hh = Math.log1p(c) / maxLog * (bottom - PAD);
        g.fillRect(x0, bottom - hh, x1 - x0, hh);
      });
      const op = this.opacityPoints;
      const col = this.colorPoints;
      const steps = Math.max(2, Math.round(w - 2 * PAD));
      for (let s = 0; s < steps; s++) {
        const px = PAD + s;
        const x = this.pxToX(px + 0.5);
        const [r, gg, b] = evalLinear(col, x, 3);
        const a = evalLinear(op, x, 1)[0];
        g.fillStyle = `rgba(${Math.round(r * 255)},${Math.round(gg * 255)},${Math.round(b * 255)},0.55)`;
        g.fillRect(px, this.aToPx(a), 1, bottom - this.aToPx(a));
        g.fillStyle = `rgb(${Math.round(r * 255)},${Math.round(gg * 255)},${Math.round(b * 255)})`;
        g.fillRect(px, this.barTop(), 1, BAR_H);
      }
      g.strokeStyle = "#e8e8e8";
      g.lineWidth = 1.5;
      g.beginPath();
      g.moveTo(PAD, this.aToPx(op.length ? op[0][1] : 0));
      for (const p of op) g.lineTo(this.xToPx(p[0]), this.aToPx(p[1]));
      g.lineTo(w - PAD, this.aToPx(op.length ? op[op.length - 1][1] : 0));
      g.stroke();
      op.forEach((p, i) => {
        const sel = this.selected?.kind === "opacity" && this.selected.index === i;
        g.beginPath();
        g.arc(this.xToPx(p[0]), this.aToPx(p[1]), sel ? 5.5 : 4.5, 0, 2 * Math.PI);
        g.fillStyle = sel ? "#ffcc33" : "#ffffff";
        g.fill();
        g.strokeStyle = "#000";
        g.lineWidth = 1;
        g.stroke();
      });
      const my = this.barTop() + BAR_H;
      col.forEach((p, i) => {
        const x = this.xToPx(p[0]);
        const sel = this.selected?.kind === "color" && this.selected.index === i;
        g.beginPath();
        g.moveTo(x, my);
        g.lineTo(x - 4.5, my + MARK_H);
        g.lineTo(x + 4.5, my + MARK_H);
        g.closePath();
        g.fillStyle = toHex(p.slice(1, 4));
        g.fill();
        g.strokeStyle = sel ? "#ffcc33" : "#ddd";
        g.stroke();
      });
      g.strokeStyle = "#555";
      g.strokeRect(PAD - 0.5, PAD - 0.5, w - 2 * PAD + 1, bottom - PAD + 1);
    }
  };

  // src/app.ts
  var BLENDS = ["composite", "mip", "minip", "average", "additive", "iso"];
  var LIGHTINGS = ["headlight", "shadows", "ao", "path"];
  var DEFAULT_SPP = 64;
  var SETTLE_MS = 180;
  var copyJSON = (v) => JSON.parse(JSON.stringify(v));
  var App = class {
    constructor(parent, transport, options = {}) {
      this.transport = transport;
      this.options = options;
      this.source = "";
      this.selected = 0;
      this.mode = "orbit";
      /** Full-quality frames shown so far, and the state version the last one showed. */
      this.fullFrames = 0;
      this.fastFrames = 0;
      /** Path tracing: samples per pixel of the frame on screen, and accumulations started. */
      this.samples = 0;
      this.restarts = 0;
      this.lastPng = null;
      this.lastError = "";
      this.version = 0;
      this.shownVersion = -1;
      this.shownQuality = null;
      this.failedVersion = -1;
      /** The frame on screen is a path-traced accumulation short of its spp: ask for the next pass. */
      this.refining = false;
      this.inflight = null;
      /** The state version whose full frame lacked store bricks, and how many (it is asked for again). */
      this.storeRefine = { version: -1, missing: Infinity };
      this.seq = 0;
      this.interactUntil = 0;
      this.idleTimer = 0;
      this.sceneTimer = 0;
      this.drag = null;
      this.clip = { enabled: false, axis: "z", normal: [0, 0, 1], t: 0, flip: false };
      this.modeButtons = /* @__PURE__ */ new Map();
      this.c = {};
      this.sections = {};
      this.tf = new TFEditor(this);
      this.labels = new LabelPanel(this);
      this.frame = h("canvas", { class: "vx-frame", width: 256, height: 256 });
      this.overlay = h("canvas", { class: "vx-overlay" });
      this.stage = h("div", { class: "vx-stage" }, this.frame, this.overlay);
      this.statusEl = h("div", { class: "vx-status" }, "connecting\u2026");
      this.fileInput = h("input", {
        type: "file",
        class: "vx-load-input",
        accept: ".json,.toml,application/json",
        hidden: true,
        onchange: () => this.loadFile()
      });
      const toolbar = h("div", { class: "vx-toolbar" });
      const modes = [
        ["orbit", "Orbit", "drag: orbit \xB7 shift/right-drag: pan \xB7 wheel: zoom"],
        ["move", "Move", "drag: move the selected volume in the view plane"],
        ["rotate", "Rotate", "drag: rotate the selected volume about its centre"],
        ["clip", "Clip", "drag up/down: move the clipping plane"]
      ];
      for (const [mode, label, title] of modes) {
        const b = h("button", { type: "button", class: `vx-mode vx-mode-${mode}`, title, onclick: () => this.setMode(mode) }, label);
        this.modeButtons.set(mode, b);
        toolbar.append(b);
      }
      toolbar.append(
        h("span", { class: "vx-sep" }),
        h("button", { type: "button", class: "vx-reset-view", onclick: () => this.resetView() }, "Reset view"),
        h("button", { type: "button", class: "vx-save-png", onclick: () => this.savePng() }, "Save PNG"),
        h("button", { type: "button", class: "vx-save-scene", onclick: () => this.saveScene() }, "Save scene"),
        h("button", { type: "button", class: "vx-load-scene", onclick: () => this.fileInput.click() }, "Load scene\u2026"),
        this.fileInput
      );
      const side = h("div", { class: "vx-side" }, ...this.buildPanels());
      this.root = h("div", { class: "vx-app" }, h("div", { class: "vx-main" }, toolbar, this.stage, this.statusEl), side);
      parent.append(this.root);
      this.setMode("orbit");
      const o = this.overlay;
      o.addEventListener("pointerdown", (e) => this.onDown(e));
      o.addEventListener("pointermove", (e) => this.onMove(e));
      o.addEventListener("pointerup", (e) => this.onUp(e));
      o.addEventListener("pointercancel", (e) => this.onUp(e));
      o.addEventListener("contextmenu", (e) => e.preventDefault());
      o.addEventListener("wheel", (e) => this.onWheel(e), { passive: false });
      new ResizeObserver(() => this.drawOverlay()).observe(this.stage);
    }
    async start() {
      try {
        this.load(await this.transport.session());
      } catch (err) {
        this.setStatus(`error: ${err.message}`, true);
      }
    }
    /** Replaces the scene (the session's, or a loaded scene file's). */
    load(loaded) {
      this.state = loaded.scene;
      this.info = loaded.info;
      this.source = loaded.source ?? this.source;
      this.initialCamera = copyJSON(loaded.scene.camera);
      this.selected = 0;
      this.clip = this.clipFromState();
      this.refresh();
      this.changed(false);
    }
    // --- the EditorHost of the panels ----------------------------------------------------------
    changed(interactive) {
      this.version++;
      if (interactive) this.interactUntil = performance.now() + SETTLE_MS;
      this.root.dataset.version = String(this.version);
      this.schedule();
      this.drawOverlay();
      if (this.options.onScene) {
        clearTimeout(this.sceneTimer);
        this.sceneTimer = window.setTimeout(() => this.options.onScene(copyJSON(this.state)), 250);
      }
    }
    setInteracting(on) {
      if (on) this.interactUntil = performance.now() + SETTLE_MS;
      else this.interactUntil = 0;
      this.schedule();
    }
    /** True when the newest state is on screen at full quality and nothing is being rendered. */
    idle() {
      return !this.inflight && this.shownVersion === this.version && this.shownQuality === "full" && !this.refining;
    }
    // --- frames --------------------------------------------------------------------------------
    moving() {
      return performance.now() < this.interactUntil;
    }
    schedule() {
      if (!this.state) return;
      const moving = this.moving();
      if (moving) {
        clearTimeout(this.idleTimer);
        this.idleTimer = window.setTimeout(() => this.schedule(), Math.max(20, this.interactUntil - performance.now() + 10));
      }
      if (this.inflight) {
        if (this.inflight.quality === "full" && this.inflight.version < this.version) this.inflight.ctrl.abort();
        return;
      }
      if (this.version === this.failedVersion) return;
      const quality = moving ? "fast" : "full";
      const done = this.shownQuality === "full" && !this.refining;
      if (this.shownVersion === this.version && (done || quality === "fast")) return;
      this.send(quality);
    }
    send(quality) {
      const version = this.version;
      const seq = ++this.seq;
      const ctrl = new AbortController();
      const scene = copyJSON(this.state);
      this.inflight = { version, quality, ctrl };
      this.root.dataset.busy = "1";
      this.transport.render(scene, quality, seq, ctrl.signal).then(async (frame) => {
        if (frame && version >= this.shownVersion) await this.display(frame, scene, version, quality);
        if (this.lastError) this.lastError = "";
      }).catch((err) => {
        if (err.name === "AbortError") return;
        this.failedVersion = version;
        this.setStatus(`error: ${err.message}`, true);
      }).finally(() => {
        this.inflight = null;
        this.root.dataset.busy = "";
        this.schedule();
      });
    }
    async display(frame, scene, version, quality) {
      const bmp = await createImageBitmap(frame.blob, { premultiplyAlpha: "none", colorSpaceConversion: "none" });
      const [w, hgt] = scene.size;
      if (this.frame.width !== w || this.frame.height !== hgt) {
        this.frame.width = w;
        this.frame.height = hgt;
      }
      this.fitStage(w, hgt);
      const g = this.frame.getContext("2d");
      g.imageSmoothingEnabled = quality === "fast";
      g.clearRect(0, 0, w, hgt);
      g.drawImage(bmp, 0, 0, w, hgt);
      const [fw, fh] = frame.meta.size ?? [bmp.width, bmp.height];
      bmp.close();
      this.shownVersion = version;
      this.shownQuality = quality;
      const m = frame.meta;
      const path = m.lighting === "path" && m.samples !== void 0 && m.spp !== void 0;
      this.refining = quality === "full" && path && m.samples < m.spp;
      if (quality === "full") {
        this.samples = path ? m.samples : 0;
        if (m.restarted) this.restarts++;
        this.root.dataset.samples = String(this.samples);
      }
      if (quality === "fast") this.fastFrames++;
      if (quality === "full") {
        this.fullFrames++;
        if (frame.blob.type === "image/png") this.lastPng = frame.blob;
      }
      this.root.dataset.frames = String(this.fullFrames);
      this.root.dataset.quality = quality;
      this.setStatus(`${quality === "full" ? "full" : "fast"} ${fw}\xD7${fh} \xB7 ${fmt(frame.meta.render_ms)} ms \xB7 ${this.state.volumes.length} volume${this.state.volumes.length > 1 ? "s" : ""}` + (frame.meta.backend ? ` \xB7 ${frame.meta.backend}` : "") + multiscaleStatus(frame.meta.multiscale) + (path && quality === "full" ? ` \xB7 path ${m.samples}/${m.spp} spp` : ""));
      if (frame.meta.backend) this.root.dataset.backend = frame.meta.backend;
      const ms = frame.meta.multiscale?.[0];
      if (ms) this.root.dataset.level = String(ms.level);
      const missing = (frame.meta.multiscale ?? []).reduce((n, f) => n + (f.missing ?? 0), 0);
      this.root.dataset.missing = String(missing);
      if (quality === "full" && missing > 0 && (this.storeRefine.version !== version || missing < this.storeRefine.missing)) {
        this.storeRefine = { version, missing };
        window.setTimeout(() => {
          if (this.version !== version || this.shownVersion !== version) return;
          this.shownQuality = "fast";
          this.schedule();
        }, 150);
      }
      this.drawOverlay();
    }
    /** The image is shown at its own size, or smaller where the page is narrower. */
    fitStage(w, hgt) {
      this.stage.style.setProperty("--vx-aspect", `${w} / ${hgt}`);
      this.stage.style.maxWidth = `${w}px`;
    }
    setStatus(text, error = false) {
      this.statusEl.textContent = text;
      this.statusEl.classList.toggle("vx-error", error);
      if (error) this.lastError = text;
    }
    // --- pointer on the image ---------------------------------------------------------------------
    setMode(mode) {
      this.mode = mode;
      for (const [m, b] of this.modeButtons) b.setAttribute("aria-pressed", String(m === mode));
      this.overlay.dataset.mode = mode;
      if (mode === "clip" && !this.clip.enabled && this.state) {
        this.clip.enabled = true;
        this.applyClip();
        this.refreshClip();
      }
      this.drawOverlay();
    }
    /** Pointer delta in image pixels. */
    delta(e) {
      const r = this.overlay.getBoundingClientRect();
      const [w, hgt] = this.state.size;
      return [(e.clientX - this.drag.x) * w / r.width, (e.clientY - this.drag.y) * hgt / r.height];
    }
    onDown(e) {
      if (!this.state) return;
      if ((this.mode === "move" || this.mode === "rotate") && e.button === 0) this.pick(e);
      this.drag = { x: e.clientX, y: e.clientY, button: e.button, shift: e.shiftKey, id: e.pointerId };
      this.overlay.setPointerCapture(e.pointerId);
      e.preventDefault();
    }
    /** The Move/Rotate tools act on the volume under the pointer (where boxes overlap, the one whose
     * centre is nearest). */
    pick(e) {
      const r = this.overlay.getBoundingClientRect();
      const [w, hgt] = this.state.size;
      const x = (e.clientX - r.left) * w / r.width;
      const y = (e.clientY - r.top) * hgt / r.height;
      const hits = [];
      this.state.volumes.forEach((_, n) => {
        const q = this.corners(n).map((p) => project(this.state.camera, p, w, hgt));
        if (q.some((p) => !p)) return;
        const xs = q.map((p) => p[0]);
        const ys = q.map((p) => p[1]);
        if (x >= Math.min(...xs) && x <= Math.max(...xs) && y >= Math.min(...ys) && y <= Math.max(...ys)) {
          const m = project(this.state.camera, this.volumeCenter(n), w, hgt);
          hits.push([n, Math.hypot(m[0] - x, m[1] - y)]);
        }
      });
      if (!hits.length) return;
      hits.sort((a, b) => a[1] - b[1]);
      if (hits[0][0] === this.selected) return;
      this.selected = hits[0][0];
      this.refresh();
    }
    onMove(e) {
      if (!this.drag || !this.state) return;
      const [dx, dy] = this.delta(e);
      if (dx === 0 && dy === 0) return;
      this.drag.x = e.clientX;
      this.drag.y = e.clientY;
      const [w, hgt] = this.state.size;
      const cam = this.state.camera;
      const panning = this.drag.button === 2 || this.drag.button === 1 || this.drag.shift;
      if (this.mode === "orbit" || panning) {
        this.state.camera = panning ? pan(cam, dx, dy, hgt) : orbit(cam, -dx * 200 / w, dy * 200 / hgt);
      } else if (this.mode === "move" || this.mode === "rotate") {
        const v = this.state.volumes[this.selected];
        const m = v.transform ?? identity4();
        const c = this.volumeCenter(this.selected);
        const b = basis(cam);
        let step;
        if (this.mode === "move") {
          const k = worldPerPixel(cam, hgt, dot(sub(c, cam.position), b.dir));
          step = translation4(add(scale(b.right, dx * k), scale(b.up, -dy * k)));
        } else {
          step = mul4(rotationAbout(c, b.up, dx * 200 / w), rotationAbout(c, b.right, dy * 200 / hgt));
        }
        this.setTransform(this.selected, mul4(step, m));
      } else if (this.mode === "clip") {
        this.clip.enabled = true;
        const half = Math.max(this.halfExtent(this.clip.normal), 1e-9);
        const b = this.sceneBounds();
        const c = [(b[0] + b[1]) / 2, (b[2] + b[3]) / 2, (b[4] + b[5]) / 2];
        const p0 = project(cam, c, w, hgt);
        const p1 = project(cam, add(c, scale(this.clip.normal, half)), w, hgt);
        let move;
        const s = p0 && p1 ? [(p1[0] - p0[0]) / half, (p1[1] - p0[1]) / half] : [0, 0];
        const s2 = s[0] * s[0] + s[1] * s[1];
        if (s2 * half * half > 100) move = (dx * s[0] + dy * s[1]) / s2;
        else move = -dy * worldPerPixel(cam, hgt);
        this.clip.t = clamp(this.clip.t + move / half, -1, 1);
        this.applyClip();
        this.refreshClip();
      }
      this.changed(true);
    }
    onUp(e) {
      if (!this.drag) return;
      if (this.overlay.hasPointerCapture(e.pointerId)) this.overlay.releasePointerCapture(e.pointerId);
      this.drag = null;
    }
    onWheel(e) {
      if (!this.state) return;
      e.preventDefault();
      const factor = Math.pow(1.0015, -e.deltaY);
      this.state.camera = dolly(this.state.camera, factor);
      this.changed(true);
    }
    resetView() {
      this.state.camera = copyJSON(this.initialCamera);
      this.changed(false);
    }
    // --- geometry of the volumes -------------------------------------------------------------------
    corners(n) {
      const v = this.state.volumes[n];
      const info = this.info.volumes[v.path];
      if (!info) return [];
      const [nx, ny, nz] = info.dims;
      const m = mul4(v.transform ?? identity4(), info.world_from_index);
      return boxCorners([0, nx - 1, 0, ny - 1, 0, nz - 1]).map((p) => apply4(m, p));
    }
    /** Client (page) coordinates of volume n's centre on the image: for tests and automation. */
    volumeCenterClient(n) {
      const r = this.overlay.getBoundingClientRect();
      const [w, hgt] = this.state.size;
      const q = project(this.state.camera, this.volumeCenter(n), w, hgt);
      return q ? { x: r.left + q[0] * r.width / w, y: r.top + q[1] * r.height / hgt } : null;
    }
    volumeCenter(n) {
      const c = this.corners(n);
      return scale(c.reduce((a, p) => add(a, p), [0, 0, 0]), 1 / Math.max(1, c.length));
    }
    sceneBounds() {
      const pts = [];
      this.state.volumes.forEach((v, n) => {
        if (v.visible !== false) pts.push(...this.corners(n));
      });
      return pts.length ? boundsOf(pts) : [0, 1, 0, 1, 0, 1];
    }
    halfExtent(normal) {
      const b = this.sceneBounds();
      return 0.5 * (Math.abs(normal[0]) * (b[1] - b[0]) + Math.abs(normal[1]) * (b[3] - b[2]) + Math.abs(normal[2]) * (b[5] - b[4]));
    }
    setTransform(n, m) {
      const v = this.state.volumes[n];
      if (isIdentity(m)) delete v.transform;
      else v.transform = tidy4(m);
      this.refreshTransform();
    }
    // --- clipping plane ------------------------------------------------------------------------------
    clipFromState() {
      const p = this.state.clip_planes?.[0];
      if (!p) return { enabled: false, axis: "z", normal: [0, 0, 1], t: 0, flip: false };
      const n = normalize([p[3], p[4], p[5]]);
      let axis = "custom";
      let normal = n;
      let flip = false;
      ["x", "y", "z"].forEach((a, i) => {
        if (Math.abs(Math.abs(n[i]) - 1) < 1e-9) {
          axis = a;
          flip = n[i] < 0;
          normal = [0, 0, 0];
          normal[i] = 1;
        }
      });
      const b = this.sceneBounds();
      const centre = [(b[0] + b[1]) / 2, (b[2] + b[3]) / 2, (b[4] + b[5]) / 2];
      const half = this.halfExtent(normal);
      const t = half > 0 ? dot(sub([p[0], p[1], p[2]], centre), normal) / half : 0;
      return { enabled: true, axis, normal, t: clamp(t, -1, 1), flip };
    }
    applyClip() {
      const planes = (this.state.clip_planes ?? []).slice();
      if (this.clip.enabled) {
        const b = this.sceneBounds();
        const centre = [(b[0] + b[1]) / 2, (b[2] + b[3]) / 2, (b[4] + b[5]) / 2];
        const o = add(centre, scale(this.clip.normal, this.clip.t * this.halfExtent(this.clip.normal)));
        const n = this.clip.flip ? scale(this.clip.normal, -1) : this.clip.normal;
        const plane = [...o, ...n].map((v) => Math.abs(v) < 1e-12 ? 0 : v);
        if (planes.length) planes[0] = plane;
        else planes.push(plane);
      } else if (planes.length) {
        planes.shift();
      }
      if (planes.length) this.state.clip_planes = planes;
      else delete this.state.clip_planes;
    }
    clipPolygon() {
      const p = this.state.clip_planes?.[0];
      if (!p || !this.clip.enabled) return [];
      const o = [p[0], p[1], p[2]];
      const n = normalize([p[3], p[4], p[5]]);
      const c = boxCorners(this.sceneBounds());
      const pts = [];
      for (const [i, j] of BOX_EDGES) {
        const a = dot(sub(c[i], o), n);
        const b = dot(sub(c[j], o), n);
        if (a <= 0 && b >= 0 || a >= 0 && b <= 0) {
          if (a === b) continue;
          const t = a / (a - b);
          pts.push(add(c[i], scale(sub(c[j], c[i]), t)));
        }
      }
      if (pts.length < 3) return [];
      const centre = scale(pts.reduce((s, q) => add(s, q), [0, 0, 0]), 1 / pts.length);
      const u = normalize(sub(pts[0], centre));
      const w = cross(n, u);
      return pts.sort(
        (a, b) => Math.atan2(dot(sub(a, centre), w), dot(sub(a, centre), u)) - Math.atan2(dot(sub(b, centre), w), dot(sub(b, centre), u))
      );
    }
    // --- overlay ---------------------------------------------------------------------------------
    drawOverlay() {
      const o = this.overlay;
      const r = o.getBoundingClientRect();
      const dpr = window.devicePixelRatio || 1;
      const bw = Math.max(1, Math.round(r.width * dpr));
      const bh = Math.max(1, Math.round(r.height * dpr));
      if (o.width !== bw || o.height !== bh) {
        o.width = bw;
        o.height = bh;
      }
      const g = o.getContext("2d");
      g.setTransform(1, 0, 0, 1, 0, 0);
      g.clearRect(0, 0, bw, bh);
      if (!this.state || !this.info) return;
      const [w, hgt] = this.state.size;
      const sx = bw / w;
      const sy = bh / hgt;
      const cam = this.state.camera;
      const pr = (p) => {
        const q = project(cam, p, w, hgt);
        return q ? [q[0] * sx, q[1] * sy] : null;
      };
      const many = this.state.volumes.length > 1;
      const gizmo = this.mode === "move" || this.mode === "rotate";
      this.state.volumes.forEach((_, n) => {
        const sel = n === this.selected;
        if (!(gizmo && sel) && !many) return;
        const c = this.corners(n).map(pr);
        g.strokeStyle = sel && gizmo ? "rgba(255, 204, 51, 0.95)" : sel ? "rgba(255, 204, 51, 0.45)" : "rgba(200, 200, 200, 0.3)";
        g.lineWidth = (sel && gizmo ? 2 : 1) * dpr;
        g.beginPath();
        for (const [i, j] of BOX_EDGES) {
          const a = c[i];
          const b = c[j];
          if (!a || !b) continue;
          g.moveTo(a[0], a[1]);
          g.lineTo(b[0], b[1]);
        }
        g.stroke();
        if (sel && gizmo) {
          const m = pr(this.volumeCenter(n));
          if (m) {
            g.fillStyle = "rgba(255, 204, 51, 0.95)";
            g.beginPath();
            g.arc(m[0], m[1], 4 * dpr, 0, 2 * Math.PI);
            g.fill();
          }
        }
      });
      const poly = this.clipPolygon().map(pr);
      if (poly.length >= 3 && poly.every((p) => p)) {
        g.beginPath();
        poly.forEach((p, i) => i ? g.lineTo(p[0], p[1]) : g.moveTo(p[0], p[1]));
        g.closePath();
        g.fillStyle = this.mode === "clip" ? "rgba(80, 200, 255, 0.18)" : "rgba(80, 200, 255, 0.06)";
        g.fill();
        g.strokeStyle = this.mode === "clip" ? "rgba(80, 200, 255, 0.95)" : "rgba(80, 200, 255, 0.4)";
        g.lineWidth = 1.5 * dpr;
        g.stroke();
      }
    }
    // --- panels ----------------------------------------------------------------------------------
    section(key, title, open, ...body) {
      const el = h("details", { class: `vx-section vx-section-${key}`, open }, h("summary", {}, title), ...body);
      this.sections[key] = el;
      return el;
    }
    input(key, attrs, onchange) {
      const el = h("input", { class: `vx-${key}`, ...attrs });
      el.addEventListener(attrs.type === "range" || attrs.type === "color" ? "input" : "change", () => onchange(el));
      this.c[key] = el;
      return el;
    }
    select(key, values, onchange) {
      const el = h("select", { class: `vx-${key}` }, ...values.map((v) => option(v)));
      el.addEventListener("change", () => onchange(el));
      this.c[key] = el;
      return el;
    }
    /** The lighting mode of the state (`lighting` is a mode name or `{mode, ...options}`). */
    lightingMode() {
      const l = this.state.lighting;
      if (typeof l === "string") return l;
      if (l && typeof l === "object" && typeof l.mode === "string") {
        return l.mode;
      }
      return "headlight";
    }
    /** Sets the lighting mode (keeping the options of the same mode). Shadows and path tracing need
     * a light: a scene without one gets a key light from the camera's upper left, fixed in the world. */
    setLighting(mode, spp) {
      const old = this.state.lighting;
      const same = this.lightingMode() === mode && old && typeof old === "object";
      if (mode === "headlight") delete this.state.lighting;
      else if (mode === "path") {
        const options = same ? { ...old } : { mode };
        if (spp !== void 0) options.spp = spp;
        else if (options.spp === void 0) options.spp = DEFAULT_SPP;
        this.state.lighting = options;
      } else this.state.lighting = same ? old : mode;
      if ((mode === "shadows" || mode === "path") && !(Array.isArray(this.state.lights) && this.state.lights.length)) {
        this.state.lights = [{ kind: "directional", direction: keyLight(this.state.camera) }];
      }
      this.refreshScene();
      this.changed(false);
    }
    get vol() {
      return this.state.volumes[this.selected];
    }
    setVol(key, value) {
      const v = this.vol;
      if (value === void 0) delete v[key];
      else v[key] = value;
      this.changed(false);
    }
    num(el) {
      const x = parseFloat(el.value);
      return Number.isFinite(x) ? x : void 0;
    }
    buildPanels() {
      const scene = this.section(
        "scene",
        "Scene",
        true,
        h(
          "div",
          { class: "vx-row" },
          field("Overlap", this.select("overlap", ["mix", "over"], (el) => {
            this.state.overlap = el.value;
            this.changed(false);
          }), "where composite volumes overlap: mix (order-independent) or over (earlier in front)"),
          field("Background", this.input("background", { type: "color" }, (el) => {
            if (this.state.background !== null) this.state.background = fromHex(el.value);
            this.changed(false);
          })),
          field("transparent", this.input("transparent", { type: "checkbox" }, (el) => {
            this.state.background = el.checked ? null : fromHex(this.c.background.value);
            this.changed(false);
          }))
        ),
        h(
          "div",
          { class: "vx-row" },
          field("Width", this.input("width", { type: "number", min: 16, step: 1 }, () => this.setSize())),
          field("Height", this.input("height", { type: "number", min: 16, step: 1 }, () => this.setSize())),
          field("Step", this.input("sample-distance", { type: "number", min: 0, step: "any", placeholder: "auto" }, (el) => {
            const x = this.num(el);
            if (x !== void 0 && x > 0) this.state.sample_distance = x;
            else delete this.state.sample_distance;
            this.changed(false);
          }), "world distance between samples (empty: the finest voxel spacing)")
        ),
        h(
          "div",
          { class: "vx-row" },
          field(
            "Lighting",
            this.select("lighting", LIGHTINGS, (el) => this.setLighting(el.value)),
            "headlight (VTK's), shadows (a key light's shadow rays), ao (ambient occlusion), path (path tracing, refined while the view is still)"
          ),
          field("spp", this.input("spp", { type: "number", min: 1, step: 1 }, (el) => {
            const x = this.num(el);
            if (x !== void 0 && x >= 1) this.setLighting("path", Math.round(x));
          }), "samples per pixel the path tracer accumulates to")
        )
      );
      const volume = this.section(
        "volume",
        "Volume",
        true,
        h(
          "div",
          { class: "vx-row" },
          field("Volume", this.select("volume-select", [], (el) => {
            this.selected = parseInt(el.value, 10) || 0;
            this.refresh();
          })),
          field("visible", this.input("visible", { type: "checkbox" }, (el) => this.setVol("visible", el.checked)))
        ),
        h(
          "div",
          { class: "vx-row" },
          field("Blend", this.select("blend", BLENDS, (el) => {
            this.vol.blend = el.value;
            if (el.value === "iso" && this.vol.iso === void 0 && this.info.volumes[this.vol.path]) {
              const [lo, hi] = this.info.volumes[this.vol.path].range;
              this.vol.iso = (lo + hi) / 2;
            }
            this.refreshVolume();
            this.changed(false);
          })),
          field("Iso", this.input("iso", { type: "number", step: "any" }, (el) => this.setVol("iso", this.num(el)))),
          field("Interpolation", this.select("interpolation", ["linear", "nearest", "smooth"], (el) => this.setVol("interpolation", el.value)))
        ),
        h(
          "div",
          { class: "vx-row" },
          field("shade", this.input("shade", { type: "checkbox" }, (el) => this.setVol("shade", el.checked))),
          field("classify first", this.input("classify-first", { type: "checkbox" }, (el) => this.setVol("classify_first", el.checked))),
          field("Unit dist.", this.input("unit-distance", { type: "number", min: 0, step: "any" }, (el) => {
            const x = this.num(el);
            if (x !== void 0 && x > 0) this.setVol("opacity_unit_distance", x);
          }), "opacity_unit_distance: world distance over which opacity applies as given")
        ),
        h(
          "div",
          { class: "vx-row vx-shading" },
          ...["ambient", "diffuse", "specular", "specular_power"].map((k) => field(k.replace("_", " "), this.input(k, { type: "number", min: 0, step: "any" }, (el) => {
            const x = this.num(el);
            if (x !== void 0 && x >= 0) this.setVol(k, x);
          })))
        )
      );
      const tf = this.section("tf", "Transfer function", true, this.tf.root);
      const labels = this.section("labels", "Labels", true, this.labels.root);
      const rot = (axis, deg, text) => h("button", { type: "button", class: "vx-rot", onclick: () => {
        const m = this.vol.transform ?? identity4();
        this.setTransform(this.selected, mul4(rotationAbout(this.volumeCenter(this.selected), axis, deg), m));
        this.changed(false);
      } }, text);
      const transform = this.section(
        "transform",
        "Transform (box widget)",
        false,
        h(
          "div",
          { class: "vx-row" },
          ...[0, 1, 2].map((i) => field(["x", "y", "z"][i], this.input(`t${i}`, { type: "number", step: "any" }, (el) => {
            const m = copyJSON(this.vol.transform ?? identity4());
            m[i][3] = this.num(el) ?? 0;
            this.setTransform(this.selected, m);
            this.changed(false);
          })))
        ),
        h(
          "div",
          { class: "vx-row" },
          rot([1, 0, 0], -15, "x \u221215\xB0"),
          rot([1, 0, 0], 15, "x +15\xB0"),
          rot([0, 1, 0], -15, "y \u221215\xB0"),
          rot([0, 1, 0], 15, "y +15\xB0"),
          rot([0, 0, 1], -15, "z \u221215\xB0"),
          rot([0, 0, 1], 15, "z +15\xB0")
        ),
        h(
          "div",
          { class: "vx-row" },
          h("button", { type: "button", class: "vx-transform-reset", onclick: () => {
            this.setTransform(this.selected, identity4());
            this.changed(false);
          } }, "Reset transform"),
          h("span", { class: "vx-hint" }, "or the Move / Rotate tools on the image")
        )
      );
      const clip = this.section(
        "clip",
        "Clipping plane",
        false,
        h(
          "div",
          { class: "vx-row" },
          field("on", this.input("clip-on", { type: "checkbox" }, (el) => {
            this.clip.enabled = el.checked;
            this.applyClip();
            this.changed(false);
          })),
          field("Normal", this.select("clip-axis", ["x", "y", "z", "view", "custom"], (el) => {
            const axis = el.value;
            if (axis === "custom") return;
            this.clip.axis = axis;
            this.clip.normal = axis === "view" ? scale(basis(this.state.camera).dir, -1) : axis === "x" ? [1, 0, 0] : axis === "y" ? [0, 1, 0] : [0, 0, 1];
            this.clip.enabled = true;
            this.applyClip();
            this.refreshClip();
            this.changed(false);
          })),
          field("flip", this.input("clip-flip", { type: "checkbox" }, (el) => {
            this.clip.flip = el.checked;
            this.applyClip();
            this.changed(false);
          }))
        ),
        h(
          "div",
          { class: "vx-row" },
          field("Position", this.input("clip-t", { type: "range", min: -1, max: 1, step: 2e-3 }, (el) => {
            this.clip.t = parseFloat(el.value);
            this.clip.enabled = true;
            this.applyClip();
            this.refreshClip();
            this.setInteracting(true);
            this.changed(true);
          }))
        ),
        h("div", { class: "vx-hint" }, "keeps the side the normal points to; the Clip tool drags it on the image")
      );
      return [scene, volume, tf, labels, transform, clip];
    }
    setSize() {
      const max = this.info?.max_side ?? 2048;
      const w = clamp(Math.round(this.num(this.c.width) ?? this.state.size[0]), 16, max);
      const hh = clamp(Math.round(this.num(this.c.height) ?? this.state.size[1]), 16, max);
      this.state.size = [w, hh];
      this.refreshScene();
      this.changed(false);
    }
    /** Puts the state into every control (after load or a change of the selected volume). */
    refresh() {
      const sel = this.c["volume-select"];
      sel.replaceChildren(...this.state.volumes.map((v2, i) => option(String(i), `${i}: ${v2.name ?? v2.path.split("/").pop()}`)));
      sel.value = String(this.selected);
      sel.closest(".vx-field").hidden = this.state.volumes.length < 2;
      this.refreshScene();
      this.refreshVolume();
      this.refreshTransform();
      this.refreshClip();
      const v = this.vol;
      const isLabels = typeof v.labels === "string";
      this.sections.tf.hidden = isLabels;
      this.sections.labels.hidden = !isLabels;
      this.sections.transform.toggleAttribute("open", this.state.volumes.length > 1);
      const info = this.info.volumes[v.path] ?? null;
      this.tf.set(isLabels ? null : v, info, this.info.colormaps, this.info.presets);
      this.labels.set(isLabels ? v : null, info, isLabels ? this.info.tables[this.selected] ?? null : null);
      this.drawOverlay();
    }
    refreshScene() {
      const s = this.state;
      this.c.overlap.value = s.overlap ?? "mix";
      this.c.overlap.closest(".vx-field").hidden = s.volumes.length < 2;
      this.c.transparent.checked = s.background === null;
      if (s.background) this.c.background.value = toHex(s.background);
      this.c.width.value = String(s.size[0]);
      this.c.height.value = String(s.size[1]);
      this.c["sample-distance"].value = s.sample_distance === void 0 ? "" : String(s.sample_distance);
      const mode = this.lightingMode();
      this.c.lighting.value = mode;
      const spp = this.c.spp;
      const options = typeof s.lighting === "object" && s.lighting ? s.lighting : {};
      spp.value = String(options.spp ?? DEFAULT_SPP);
      spp.closest(".vx-field").hidden = mode !== "path";
      this.fitStage(s.size[0], s.size[1]);
    }
    refreshVolume() {
      const v = this.vol;
      this.c.visible.checked = v.visible !== false;
      this.c.blend.value = v.blend ?? "composite";
      const iso = this.c.iso;
      iso.value = v.iso === void 0 ? "" : String(Array.isArray(v.iso) ? v.iso[0] : v.iso);
      iso.closest(".vx-field").hidden = v.blend !== "iso";
      const interp = this.c.interpolation;
      interp.value = v.interpolation ?? "linear";
      interp.querySelector('option[value="smooth"]').disabled = typeof v.labels !== "string";
      this.c.shade.checked = !!v.shade;
      this.c["classify-first"].checked = !!v.classify_first;
      this.c["unit-distance"].value = String(v.opacity_unit_distance ?? 1);
      for (const k of ["ambient", "diffuse", "specular", "specular_power"]) {
        this.c[k].value = String(v[k] ?? "");
      }
    }
    refreshTransform() {
      const m = this.vol?.transform ?? identity4();
      for (let i = 0; i < 3; i++) this.c[`t${i}`].value = fmt(m[i][3]);
    }
    refreshClip() {
      this.c["clip-on"].checked = this.clip.enabled;
      this.c["clip-axis"].value = this.clip.axis;
      this.c["clip-flip"].checked = this.clip.flip;
      this.c["clip-t"].value = String(this.clip.t);
    }
    // --- files -----------------------------------------------------------------------------------
    /** The scene file text of the current view (what `voxray render --scene` reads). */
    sceneText() {
      return JSON.stringify(this.state, null, 2) + "\n";
    }
    saveScene() {
      download(new Blob([this.sceneText()], { type: "application/json" }), "scene.json");
    }
    savePng() {
      if (this.lastPng) download(this.lastPng, "voxray.png");
    }
    async loadFile() {
      const file = this.fileInput.files?.[0];
      this.fileInput.value = "";
      if (!file) return;
      try {
        const text = await file.text();
        const format = file.name.toLowerCase().endsWith(".toml") ? "toml" : "json";
        this.load(await this.transport.loadScene(text, format, file.name));
      } catch (err) {
        this.setStatus(`error: ${err.message}`, true);
      }
    }
  };
  function multiscaleStatus(frames) {
    if (!frames || frames.length === 0) return "";
    return frames.map((f) => {
      const drawn = Object.keys(f.levels_drawn ?? {}).map(Number).sort((a, b) => a - b);
      const which = drawn.length > 1 ? `levels ${drawn[0]}\u2013${drawn[drawn.length - 1]}` : `level ${f.level}`;
      return ` \xB7 ${which} of ${f.levels}, ${f.bricks} bricks (${f.bricks_read} read${f.bricks_skipped ? `, ${f.bricks_skipped} empty` : ""}${f.missing ? `, ${f.missing} loading` : ""})`;
    }).join("");
  }

  // src/transport.ts
  async function errorOf(res) {
    let message = `${res.status} ${res.statusText}`;
    try {
      const body = await res.json();
      if (body && typeof body.error === "string") message = body.error;
    } catch {
    }
    return new Error(message);
  }
  var HttpTransport = class {
    constructor(base, token2) {
      this.base = base;
      this.client = Math.random().toString(36).slice(2);
      this.headers = { "Content-Type": "application/json" };
      if (token2) this.headers["X-Voxray-Token"] = token2;
    }
    async session() {
      const res = await fetch(`${this.base}api/session`, { headers: this.headers, cache: "no-store" });
      if (!res.ok) throw await errorOf(res);
      return await res.json();
    }
    async render(scene, quality, seq, signal) {
      const res = await fetch(`${this.base}api/render`, {
        method: "POST",
        headers: this.headers,
        body: JSON.stringify({ scene, quality, seq, client: this.client }),
        signal
      });
      if (res.status === 409) return null;
      if (!res.ok) throw await errorOf(res);
      const meta = JSON.parse(res.headers.get("X-Voxray-Meta") || "{}");
      return { blob: await res.blob(), meta };
    }
    async loadScene(text, format, source) {
      const res = await fetch(`${this.base}api/scene`, {
        method: "POST",
        headers: this.headers,
        body: JSON.stringify({ text, format, source })
      });
      if (!res.ok) throw await errorOf(res);
      return await res.json();
    }
  };

  // src/main.ts
  var token = new URLSearchParams(location.search).get("token");
  var root = document.getElementById("vx-root") ?? document.body;
  var app = new App(root, new HttpTransport(new URL(".", location.href).href, token));
  window.__voxray = app;
  void app.start();
})();
