// The colour/opacity transfer-function editor, drawn over the volume's histogram.
//
// Opacity points: drag to move, click on empty space to add (and drag), double-click or right-click
// to delete. Colour points (the markers under the colour bar): drag sideways, click the bar to add
// one with the colour found there, double-click to pick its colour, right-click to delete.
// Colormap and preset menus replace the functions; window/level moves and stretches all points.
import { clamp } from "./math";
import { field, fmt, fromHex, h, option, toHex } from "./dom";
import type { PresetInfo, VolumeInfo, VolumeSpec } from "./types";

export interface EditorHost {
  changed(interactive: boolean): void;
  setInteracting(on: boolean): void;
}

type Kind = "opacity" | "color";
interface Hit {
  kind: Kind;
  index: number;
}

const HEIGHT = 150;
const PAD = 8;
const BAR_H = 14;
const MARK_H = 9;

/** Piecewise-linear value of points [x, v0, v1, ...] at x (clamped outside, as VTK). */
function evalLinear(points: number[][], x: number, n: number): number[] {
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

export class TFEditor {
  readonly root: HTMLElement;
  readonly canvas: HTMLCanvasElement;
  private readonly ctx: CanvasRenderingContext2D;
  private spec: VolumeSpec | null = null;
  private info: VolumeInfo | null = null;
  private colormaps: Record<string, number[][]> = {};
  private presets: PresetInfo[] = [];
  private drag: Hit | null = null;
  private selected: Hit | null = null;
  private readonly cmapSelect: HTMLSelectElement;
  private readonly presetSelect: HTMLSelectElement;
  private readonly windowInput: HTMLInputElement;
  private readonly levelInput: HTMLInputElement;
  private readonly picker: HTMLInputElement;
  private readonly readout: HTMLElement;
  private pickIndex = -1;

  constructor(private readonly host: EditorHost) {
    this.canvas = h("canvas", { class: "vx-tf-canvas", tabIndex: 0, title: "Transfer function" });
    this.ctx = this.canvas.getContext("2d")!;
    this.cmapSelect = h("select", { class: "vx-cmap", onchange: () => this.applyColormap(this.cmapSelect.value) });
    this.presetSelect = h("select", { class: "vx-preset", onchange: () => this.applyPreset(this.presetSelect.value) });
    this.windowInput = h("input", { type: "number", class: "vx-window", step: "any", onchange: () => this.applyWindowLevel() });
    this.levelInput = h("input", { type: "number", class: "vx-level", step: "any", onchange: () => this.applyWindowLevel() });
    this.picker = h("input", { type: "color", class: "vx-color-picker", oninput: () => this.pickColor() });
    this.readout = h("div", { class: "vx-tf-readout" }, "\u00a0");
    const fit = h("button", { type: "button", class: "vx-fit", title: "Stretch the points over the data range",
      onclick: () => this.fitToData() }, "Fit to data");
    this.root = h(
      "div",
      { class: "vx-tf" },
      this.canvas,
      this.readout,
      h("div", { class: "vx-row" }, field("Colormap", this.cmapSelect), field("Preset", this.presetSelect)),
      h("div", { class: "vx-row" }, field("Window", this.windowInput), field("Level", this.levelInput), fit),
      this.picker,
      h("div", { class: "vx-hint" }, "click: add \u00b7 drag: move \u00b7 double-click / right-click: delete \u00b7 double-click a colour marker: pick colour"),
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

  set(spec: VolumeSpec | null, info: VolumeInfo | null, colormaps: Record<string, number[][]>, presets: PresetInfo[]): void {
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
  sync(): void {
    const [lo, hi] = this.span();
    this.windowInput.value = fmt(hi - lo);
    this.levelInput.value = fmt((lo + hi) / 2);
    this.draw();
  }

  // --- geometry ------------------------------------------------------------------------------

  private get colorPoints(): number[][] {
    return (this.spec?.color as number[][]) ?? [];
  }
  private get opacityPoints(): number[][] {
    return (this.spec?.opacity as number[][]) ?? [];
  }

  /** The x-range shown: the data range and every point. */
  domain(): [number, number] {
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
  private span(): [number, number] {
    const xs = [...this.colorPoints, ...this.opacityPoints].map((p) => p[0]);
    if (xs.length === 0) return this.domain();
    const lo = Math.min(...xs);
    const hi = Math.max(...xs);
    return hi > lo ? [lo, hi] : this.info ? [this.info.range[0], this.info.range[1]] : [lo, lo + 1];
  }

  private size(): [number, number] {
    return [Math.max(40, this.canvas.clientWidth || 300), HEIGHT];
  }
  private plotBottom(): number {
    return HEIGHT - PAD - BAR_H - MARK_H - 4;
  }
  private barTop(): number {
    return HEIGHT - PAD - BAR_H - MARK_H;
  }
  xToPx(x: number): number {
    const [d0, d1] = this.domain();
    const w = this.size()[0];
    return PAD + ((x - d0) / (d1 - d0)) * (w - 2 * PAD);
  }
  pxToX(px: number): number {
    const [d0, d1] = this.domain();
    const w = this.size()[0];
    return d0 + ((px - PAD) / (w - 2 * PAD)) * (d1 - d0);
  }
  aToPx(a: number): number {
    return this.plotBottom() - a * (this.plotBottom() - PAD);
  }
  pxToA(py: number): number {
    return clamp((this.plotBottom() - py) / (this.plotBottom() - PAD), 0, 1);
  }

  private local(e: MouseEvent): [number, number] {
    const r = this.canvas.getBoundingClientRect();
    return [e.clientX - r.left, e.clientY - r.top];
  }

  /** Client (page) coordinates of a point's handle: for tests and automation. */
  pointClient(kind: Kind, index: number): { x: number; y: number } {
    const r = this.canvas.getBoundingClientRect();
    const pts = kind === "opacity" ? this.opacityPoints : this.colorPoints;
    const p = pts[index];
    const x = this.xToPx(p[0]);
    const y = kind === "opacity" ? this.aToPx(p[1]) : this.barTop() + BAR_H + MARK_H / 2;
    return { x: r.left + x, y: r.top + y };
  }

  private hit(px: number, py: number): Hit | null {
    let best: Hit | null = null;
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

  private onDown(e: PointerEvent): void {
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

  private onMove(e: PointerEvent): void {
    const [px, py] = this.local(e);
    const x = this.pxToX(px);
    this.readout.textContent = this.spec
      ? `value ${fmt(x)}   opacity ${fmt(evalLinear(this.opacityPoints, x, 1)[0])}`
      : "\u00a0";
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

  private onUp(e: PointerEvent): void {
    if (!this.drag) return;
    this.drag = null;
    if (this.canvas.hasPointerCapture(e.pointerId)) this.canvas.releasePointerCapture(e.pointerId);
    this.host.setInteracting(false);
  }

  private onDouble(e: MouseEvent): void {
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

  private pickColor(): void {
    const p = this.colorPoints[this.pickIndex];
    if (!p) return;
    const [r, g, b] = fromHex(this.picker.value);
    p[1] = r;
    p[2] = g;
    p[3] = b;
    this.host.changed(false);
    this.draw();
  }

  private insert(kind: Kind, point: number[]): Hit | null {
    if (!this.spec) return null;
    const pts = kind === "opacity" ? this.opacityPoints : this.colorPoints;
    let i = pts.findIndex((p) => p[0] > point[0]);
    if (i < 0) i = pts.length;
    if (pts.some((p) => p[0] === point[0])) return null;
    pts.splice(i, 0, point);
    return { kind, index: i };
  }

  private remove(hit: Hit): void {
    const pts = hit.kind === "opacity" ? this.opacityPoints : this.colorPoints;
    if (pts.length <= 1) return; // a function needs a point
    pts.splice(hit.index, 1);
    this.selected = null;
    this.host.changed(false);
    this.sync();
  }

  // --- menus ---------------------------------------------------------------------------------

  private applyColormap(name: string): void {
    const stops = this.colormaps[name];
    if (!this.spec || !stops) return;
    let [lo, hi] = this.span();
    if (!(hi > lo) && this.info) [lo, hi] = this.info.range;
    const n = stops.length;
    this.spec.color = stops.map((c, i) => [lo + ((hi - lo) * i) / (n - 1), c[0], c[1], c[2]]);
    this.cmapSelect.value = "";
    this.host.changed(false);
    this.sync();
  }

  private applyPreset(name: string): void {
    const p = this.presets.find((q) => q.name === name);
    if (!this.spec || !p) return;
    // HU presets fit CT data as they are; MR (arbitrary units) and [0, 1] presets are stretched
    // over the data range.
    const xs = [...p.color, ...p.opacity].map((q) => q[0]);
    const a = Math.min(...xs);
    const b = Math.max(...xs);
    let map = (x: number) => x;
    let k = 1;
    if (p.units !== "HU" && this.info && b > a) {
      const [lo, hi] = this.info.range;
      k = (hi - lo) / (b - a);
      map = (x: number) => (x === b ? hi : lo + (x - a) * k);
    }
    this.spec.color = p.color.map((q) => [map(q[0]), ...q.slice(1)]);
    this.spec.opacity = p.opacity.map((q) => [map(q[0]), ...q.slice(1)]);
    if (p.gradient_opacity) this.spec.gradient_opacity = p.gradient_opacity.map((q) => [q[0] * k, ...q.slice(1)]);
    else delete this.spec.gradient_opacity;
    Object.assign(this.spec, {
      blend: p.blend, shade: p.shade, ambient: p.ambient, diffuse: p.diffuse, specular: p.specular,
      specular_power: p.specular_power,
    });
    this.presetSelect.value = "";
    this.host.changed(false);
    this.sync();
  }

  private remap(lo: number, hi: number): void {
    const [a, b] = this.span();
    if (!this.spec || !(b > a) || !(hi > lo)) return;
    const k = (hi - lo) / (b - a);
    const move = (p: number[]) => {
      p[0] = p[0] === b ? hi : lo + (p[0] - a) * k;
    };
    this.colorPoints.forEach(move);
    this.opacityPoints.forEach(move);
    this.host.changed(false);
    this.sync();
  }

  private applyWindowLevel(): void {
    const w = parseFloat(this.windowInput.value);
    const l = parseFloat(this.levelInput.value);
    if (!(w > 0) || !Number.isFinite(l)) {
      this.sync();
      return;
    }
    this.remap(l - w / 2, l + w / 2);
  }

  private fitToData(): void {
    if (this.info) this.remap(this.info.range[0], this.info.range[1]);
  }

  // --- drawing -------------------------------------------------------------------------------

  draw(): void {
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
    // Histogram (log counts).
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
      const hh = (Math.log1p(c) / maxLog) * (bottom - PAD);
      g.fillRect(x0, bottom - hh, x1 - x0, hh);
    });
    // Colour under the opacity curve, and the curve.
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
}
