// The viewer: the page's state is a scene dict (docs/scene-file.md, explicit camera); every change
// asks the engine for a frame (fast while the pointer moves, full quality when it is still).
import { basis, dolly, keyLight, orbit, pan, project, worldPerPixel } from "./camera";
import { download, field, fmt, fromHex, h, option, toHex } from "./dom";
import { LabelPanel } from "./labels";
import {
  BOX_EDGES, M4, V3, add, apply4, boundsOf, boxCorners, clamp, cross, dot, identity4, isIdentity, mul4, normalize,
  rotationAbout, scale, sub, tidy4, translation4,
} from "./math";
import { TFEditor } from "./tfeditor";
import type { CameraSpec, Frame, Loaded, MultiscaleFrame, SceneSpec, SessionInfo, Transport, VolumeSpec } from "./types";

type Mode = "orbit" | "move" | "rotate" | "clip";
type Quality = "full" | "fast";

const BLENDS = ["composite", "mip", "minip", "average", "additive", "iso"];
/** The scene's `lighting` modes (docs/lighting.md). */
const LIGHTINGS = ["headlight", "shadows", "ao", "path"];
/** Samples per pixel a path-traced view accumulates to when the scene names none. */
const DEFAULT_SPP = 64;
/** How long after the last interactive change a frame counts as "moving" (ms). */
const SETTLE_MS = 180;

export interface AppOptions {
  /** Called (at most every few hundred ms) with the scene after each change. */
  onScene?: (scene: SceneSpec) => void;
}

interface ClipState {
  enabled: boolean;
  axis: "x" | "y" | "z" | "view" | "custom";
  normal: V3; // unit, before flip
  t: number; // offset of the plane from the scene centre along `normal`, as a fraction of the half extent
  flip: boolean;
}

const copyJSON = <T>(v: T): T => JSON.parse(JSON.stringify(v)) as T;

export class App {
  readonly root: HTMLElement;
  state!: SceneSpec;
  info!: SessionInfo;
  source = "";
  selected = 0;
  mode: Mode = "orbit";
  /** Full-quality frames shown so far, and the state version the last one showed. */
  fullFrames = 0;
  fastFrames = 0;
  /** Path tracing: samples per pixel of the frame on screen, and accumulations started. */
  samples = 0;
  restarts = 0;
  lastPng: Blob | null = null;
  lastError = "";
  readonly tf: TFEditor;
  readonly labels: LabelPanel;

  private initialCamera!: CameraSpec;
  private version = 0;
  private shownVersion = -1;
  private shownQuality: Quality | null = null;
  private failedVersion = -1;
  /** The frame on screen is a path-traced accumulation short of its spp: ask for the next pass. */
  private refining = false;
  private inflight: { version: number; quality: Quality; ctrl: AbortController } | null = null;
  /** The state version whose full frame lacked store bricks, and how many (it is asked for again). */
  private storeRefine = { version: -1, missing: Infinity };
  private seq = 0;
  private interactUntil = 0;
  private idleTimer = 0;
  private sceneTimer = 0;
  private drag: { x: number; y: number; button: number; shift: boolean; id: number } | null = null;
  private clip: ClipState = { enabled: false, axis: "z", normal: [0, 0, 1], t: 0, flip: false };

  private readonly frame: HTMLCanvasElement;
  private readonly overlay: HTMLCanvasElement;
  private readonly stage: HTMLElement;
  private readonly statusEl: HTMLElement;
  private readonly modeButtons = new Map<Mode, HTMLButtonElement>();
  private readonly c: Record<string, HTMLInputElement | HTMLSelectElement> = {};
  private readonly sections: Record<string, HTMLElement> = {};
  private readonly fileInput: HTMLInputElement;

  constructor(parent: HTMLElement, private readonly transport: Transport, private readonly options: AppOptions = {}) {
    this.tf = new TFEditor(this);
    this.labels = new LabelPanel(this);
    this.frame = h("canvas", { class: "vx-frame", width: 256, height: 256 });
    this.overlay = h("canvas", { class: "vx-overlay" });
    this.stage = h("div", { class: "vx-stage" }, this.frame, this.overlay);
    this.statusEl = h("div", { class: "vx-status" }, "connecting\u2026");
    this.fileInput = h("input", { type: "file", class: "vx-load-input", accept: ".json,.toml,application/json", hidden: true,
      onchange: () => this.loadFile() });
    const toolbar = h("div", { class: "vx-toolbar" });
    const modes: [Mode, string, string][] = [
      ["orbit", "Orbit", "drag: orbit \u00b7 shift/right-drag: pan \u00b7 wheel: zoom"],
      ["move", "Move", "drag: move the selected volume in the view plane"],
      ["rotate", "Rotate", "drag: rotate the selected volume about its centre"],
      ["clip", "Clip", "drag up/down: move the clipping plane"],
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
      this.fileInput,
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

  async start(): Promise<void> {
    try {
      this.load(await this.transport.session());
    } catch (err) {
      this.setStatus(`error: ${(err as Error).message}`, true);
    }
  }

  /** Replaces the scene (the session's, or a loaded scene file's). */
  load(loaded: Loaded): void {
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

  changed(interactive: boolean): void {
    this.version++;
    if (interactive) this.interactUntil = performance.now() + SETTLE_MS;
    this.root.dataset.version = String(this.version);
    this.schedule();
    this.drawOverlay();
    if (this.options.onScene) {
      clearTimeout(this.sceneTimer);
      this.sceneTimer = window.setTimeout(() => this.options.onScene!(copyJSON(this.state)), 250);
    }
  }

  setInteracting(on: boolean): void {
    if (on) this.interactUntil = performance.now() + SETTLE_MS;
    else this.interactUntil = 0;
    this.schedule();
  }

  /** True when the newest state is on screen at full quality and nothing is being rendered. */
  idle(): boolean {
    return !this.inflight && this.shownVersion === this.version && this.shownQuality === "full" && !this.refining;
  }

  // --- frames --------------------------------------------------------------------------------

  private moving(): boolean {
    return performance.now() < this.interactUntil;
  }

  private schedule(): void {
    if (!this.state) return;
    const moving = this.moving();
    if (moving) {
      clearTimeout(this.idleTimer);
      this.idleTimer = window.setTimeout(() => this.schedule(), Math.max(20, this.interactUntil - performance.now() + 10));
    }
    if (this.inflight) {
      // A full-quality frame of a state that has changed since is not worth waiting for.
      if (this.inflight.quality === "full" && this.inflight.version < this.version) this.inflight.ctrl.abort();
      return; // schedule() runs again when it ends
    }
    if (this.version === this.failedVersion) return;
    const quality: Quality = moving ? "fast" : "full";
    // While a path-traced view is still, each full frame of the same state is one more pass of
    // the server's accumulation: keep asking until it reports all its samples.
    const done = this.shownQuality === "full" && !this.refining;
    if (this.shownVersion === this.version && (done || quality === "fast")) return;
    this.send(quality);
  }

  private send(quality: Quality): void {
    const version = this.version;
    const seq = ++this.seq;
    const ctrl = new AbortController();
    const scene = copyJSON(this.state);
    this.inflight = { version, quality, ctrl };
    this.root.dataset.busy = "1";
    this.transport
      .render(scene, quality, seq, ctrl.signal)
      .then(async (frame) => {
        if (frame && version >= this.shownVersion) await this.display(frame, scene, version, quality);
        if (this.lastError) this.lastError = "";
      })
      .catch((err: Error) => {
        if (err.name === "AbortError") return;
        this.failedVersion = version;
        this.setStatus(`error: ${err.message}`, true);
      })
      .finally(() => {
        this.inflight = null;
        this.root.dataset.busy = "";
        this.schedule();
      });
  }

  private async display(frame: Frame, scene: SceneSpec, version: number, quality: Quality): Promise<void> {
    const bmp = await createImageBitmap(frame.blob, { premultiplyAlpha: "none", colorSpaceConversion: "none" });
    const [w, hgt] = scene.size;
    if (this.frame.width !== w || this.frame.height !== hgt) {
      this.frame.width = w;
      this.frame.height = hgt;
    }
    this.fitStage(w, hgt);
    const g = this.frame.getContext("2d")!;
    g.imageSmoothingEnabled = quality === "fast";
    g.clearRect(0, 0, w, hgt);
    g.drawImage(bmp, 0, 0, w, hgt);
    const [fw, fh] = frame.meta.size ?? [bmp.width, bmp.height];
    bmp.close();
    this.shownVersion = version;
    this.shownQuality = quality;
    const m = frame.meta;
    const path = m.lighting === "path" && m.samples !== undefined && m.spp !== undefined;
    this.refining = quality === "full" && path && m.samples! < m.spp!;
    if (quality === "full") {
      this.samples = path ? m.samples! : 0;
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
    this.setStatus(`${quality === "full" ? "full" : "fast"} ${fw}\u00d7${fh} \u00b7 ${fmt(frame.meta.render_ms)} ms` +
      ` \u00b7 ${this.state.volumes.length} volume${this.state.volumes.length > 1 ? "s" : ""}` +
      (frame.meta.backend ? ` \u00b7 ${frame.meta.backend}` : "") + multiscaleStatus(frame.meta.multiscale) +
      (path && quality === "full" ? ` \u00b7 path ${m.samples}/${m.spp} spp` : ""));
    if (frame.meta.backend) this.root.dataset.backend = frame.meta.backend;
    const ms = frame.meta.multiscale?.[0];
    if (ms) this.root.dataset.level = String(ms.level);
    // A store's frame drawn in part from coarser levels while its bricks are read: ask for the
    // same view again shortly, while each answer lacks fewer bricks than the last.
    const missing = (frame.meta.multiscale ?? []).reduce((n, f) => n + (f.missing ?? 0), 0);
    this.root.dataset.missing = String(missing);
    if (quality === "full" && missing > 0 && (this.storeRefine.version !== version || missing < this.storeRefine.missing)) {
      this.storeRefine = { version, missing };
      window.setTimeout(() => {
        if (this.version !== version || this.shownVersion !== version) return;
        this.shownQuality = "fast"; // so schedule() asks for the full frame again
        this.schedule();
      }, 150);
    }
    this.drawOverlay();
  }

  /** The image is shown at its own size, or smaller where the page is narrower. */
  private fitStage(w: number, hgt: number): void {
    this.stage.style.setProperty("--vx-aspect", `${w} / ${hgt}`);
    this.stage.style.maxWidth = `${w}px`;
  }

  private setStatus(text: string, error = false): void {
    this.statusEl.textContent = text;
    this.statusEl.classList.toggle("vx-error", error);
    if (error) this.lastError = text;
  }

  // --- pointer on the image ---------------------------------------------------------------------

  private setMode(mode: Mode): void {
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
  private delta(e: PointerEvent): [number, number] {
    const r = this.overlay.getBoundingClientRect();
    const [w, hgt] = this.state.size;
    return [((e.clientX - this.drag!.x) * w) / r.width, ((e.clientY - this.drag!.y) * hgt) / r.height];
  }

  private onDown(e: PointerEvent): void {
    if (!this.state) return;
    if ((this.mode === "move" || this.mode === "rotate") && e.button === 0) this.pick(e);
    this.drag = { x: e.clientX, y: e.clientY, button: e.button, shift: e.shiftKey, id: e.pointerId };
    this.overlay.setPointerCapture(e.pointerId);
    e.preventDefault();
  }

  /** The Move/Rotate tools act on the volume under the pointer (where boxes overlap, the one whose
   * centre is nearest). */
  private pick(e: PointerEvent): void {
    const r = this.overlay.getBoundingClientRect();
    const [w, hgt] = this.state.size;
    const x = ((e.clientX - r.left) * w) / r.width;
    const y = ((e.clientY - r.top) * hgt) / r.height;
    const hits: [number, number][] = [];
    this.state.volumes.forEach((_, n) => {
      const q = this.corners(n).map((p) => project(this.state.camera, p, w, hgt));
      if (q.some((p) => !p)) return;
      const xs = q.map((p) => p![0]);
      const ys = q.map((p) => p![1]);
      if (x >= Math.min(...xs) && x <= Math.max(...xs) && y >= Math.min(...ys) && y <= Math.max(...ys)) {
        const m = project(this.state.camera, this.volumeCenter(n), w, hgt)!;
        hits.push([n, Math.hypot(m[0] - x, m[1] - y)]);
      }
    });
    if (!hits.length) return;
    hits.sort((a, b) => a[1] - b[1]);
    if (hits[0][0] === this.selected) return;
    this.selected = hits[0][0];
    this.refresh();
  }

  private onMove(e: PointerEvent): void {
    if (!this.drag || !this.state) return;
    const [dx, dy] = this.delta(e);
    if (dx === 0 && dy === 0) return;
    this.drag.x = e.clientX;
    this.drag.y = e.clientY;
    const [w, hgt] = this.state.size;
    const cam = this.state.camera;
    const panning = this.drag.button === 2 || this.drag.button === 1 || this.drag.shift;
    if (this.mode === "orbit" || panning) {
      this.state.camera = panning ? pan(cam, dx, dy, hgt) : orbit(cam, (-dx * 200) / w, (dy * 200) / hgt);
    } else if (this.mode === "move" || this.mode === "rotate") {
      const v = this.state.volumes[this.selected];
      const m = v.transform ?? identity4();
      const c = this.volumeCenter(this.selected);
      const b = basis(cam);
      let step: M4;
      if (this.mode === "move") {
        const k = worldPerPixel(cam, hgt, dot(sub(c, cam.position), b.dir));
        step = translation4(add(scale(b.right, dx * k), scale(b.up, -dy * k)));
      } else {
        step = mul4(rotationAbout(c, b.up, (dx * 200) / w), rotationAbout(c, b.right, (dy * 200) / hgt));
      }
      this.setTransform(this.selected, mul4(step, m));
    } else if (this.mode === "clip") {
      // The plane follows the pointer along its normal's direction on the screen (or up/down when
      // the normal points at the viewer).
      this.clip.enabled = true;
      const half = Math.max(this.halfExtent(this.clip.normal), 1e-9);
      const b = this.sceneBounds();
      const c: V3 = [(b[0] + b[1]) / 2, (b[2] + b[3]) / 2, (b[4] + b[5]) / 2];
      const p0 = project(cam, c, w, hgt);
      const p1 = project(cam, add(c, scale(this.clip.normal, half)), w, hgt);
      let move: number; // world distance along the normal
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

  private onUp(e: PointerEvent): void {
    if (!this.drag) return;
    if (this.overlay.hasPointerCapture(e.pointerId)) this.overlay.releasePointerCapture(e.pointerId);
    this.drag = null;
  }

  private onWheel(e: WheelEvent): void {
    if (!this.state) return;
    e.preventDefault();
    const factor = Math.pow(1.0015, -e.deltaY);
    this.state.camera = dolly(this.state.camera, factor);
    this.changed(true);
  }

  private resetView(): void {
    this.state.camera = copyJSON(this.initialCamera);
    this.changed(false);
  }

  // --- geometry of the volumes -------------------------------------------------------------------

  private corners(n: number): V3[] {
    const v = this.state.volumes[n];
    const info = this.info.volumes[v.path];
    if (!info) return [];
    const [nx, ny, nz] = info.dims;
    const m = mul4(v.transform ?? identity4(), info.world_from_index);
    return boxCorners([0, nx - 1, 0, ny - 1, 0, nz - 1]).map((p) => apply4(m, p));
  }

  /** Client (page) coordinates of volume n's centre on the image: for tests and automation. */
  volumeCenterClient(n: number): { x: number; y: number } | null {
    const r = this.overlay.getBoundingClientRect();
    const [w, hgt] = this.state.size;
    const q = project(this.state.camera, this.volumeCenter(n), w, hgt);
    return q ? { x: r.left + (q[0] * r.width) / w, y: r.top + (q[1] * r.height) / hgt } : null;
  }

  private volumeCenter(n: number): V3 {
    const c = this.corners(n);
    return scale(c.reduce((a, p) => add(a, p), [0, 0, 0] as V3), 1 / Math.max(1, c.length));
  }

  private sceneBounds(): number[] {
    const pts: V3[] = [];
    this.state.volumes.forEach((v, n) => {
      if (v.visible !== false) pts.push(...this.corners(n));
    });
    return pts.length ? boundsOf(pts) : [0, 1, 0, 1, 0, 1];
  }

  private halfExtent(normal: V3): number {
    const b = this.sceneBounds();
    return 0.5 * (Math.abs(normal[0]) * (b[1] - b[0]) + Math.abs(normal[1]) * (b[3] - b[2]) + Math.abs(normal[2]) * (b[5] - b[4]));
  }

  private setTransform(n: number, m: M4): void {
    const v = this.state.volumes[n];
    if (isIdentity(m)) delete v.transform;
    else v.transform = tidy4(m);
    this.refreshTransform();
  }

  // --- clipping plane ------------------------------------------------------------------------------

  private clipFromState(): ClipState {
    const p = this.state.clip_planes?.[0];
    if (!p) return { enabled: false, axis: "z", normal: [0, 0, 1], t: 0, flip: false };
    const n = normalize([p[3], p[4], p[5]]);
    let axis: ClipState["axis"] = "custom";
    let normal = n;
    let flip = false;
    (["x", "y", "z"] as const).forEach((a, i) => {
      if (Math.abs(Math.abs(n[i]) - 1) < 1e-9) {
        axis = a;
        flip = n[i] < 0;
        normal = [0, 0, 0];
        normal[i] = 1;
      }
    });
    const b = this.sceneBounds();
    const centre: V3 = [(b[0] + b[1]) / 2, (b[2] + b[3]) / 2, (b[4] + b[5]) / 2];
    const half = this.halfExtent(normal);
    const t = half > 0 ? dot(sub([p[0], p[1], p[2]], centre), normal) / half : 0;
    return { enabled: true, axis, normal, t: clamp(t, -1, 1), flip };
  }

  private applyClip(): void {
    const planes = (this.state.clip_planes ?? []).slice();
    if (this.clip.enabled) {
      const b = this.sceneBounds();
      const centre: V3 = [(b[0] + b[1]) / 2, (b[2] + b[3]) / 2, (b[4] + b[5]) / 2];
      const o = add(centre, scale(this.clip.normal, this.clip.t * this.halfExtent(this.clip.normal)));
      const n = this.clip.flip ? scale(this.clip.normal, -1) : this.clip.normal;
      const plane = [...o, ...n].map((v) => (Math.abs(v) < 1e-12 ? 0 : v));
      if (planes.length) planes[0] = plane;
      else planes.push(plane);
    } else if (planes.length) {
      planes.shift();
    }
    if (planes.length) this.state.clip_planes = planes;
    else delete this.state.clip_planes;
  }

  private clipPolygon(): V3[] {
    const p = this.state.clip_planes?.[0];
    if (!p || !this.clip.enabled) return [];
    const o: V3 = [p[0], p[1], p[2]];
    const n = normalize([p[3], p[4], p[5]]);
    const c = boxCorners(this.sceneBounds());
    const pts: V3[] = [];
    for (const [i, j] of BOX_EDGES) {
      const a = dot(sub(c[i], o), n);
      const b = dot(sub(c[j], o), n);
      if ((a <= 0 && b >= 0) || (a >= 0 && b <= 0)) {
        if (a === b) continue;
        const t = a / (a - b);
        pts.push(add(c[i], scale(sub(c[j], c[i]), t)));
      }
    }
    if (pts.length < 3) return [];
    const centre = scale(pts.reduce((s, q) => add(s, q), [0, 0, 0] as V3), 1 / pts.length);
    const u = normalize(sub(pts[0], centre));
    const w = cross(n, u);
    return pts.sort(
      (a, b) => Math.atan2(dot(sub(a, centre), w), dot(sub(a, centre), u)) - Math.atan2(dot(sub(b, centre), w), dot(sub(b, centre), u)),
    );
  }

  // --- overlay ---------------------------------------------------------------------------------

  private drawOverlay(): void {
    const o = this.overlay;
    const r = o.getBoundingClientRect();
    const dpr = window.devicePixelRatio || 1;
    const bw = Math.max(1, Math.round(r.width * dpr));
    const bh = Math.max(1, Math.round(r.height * dpr));
    if (o.width !== bw || o.height !== bh) {
      o.width = bw;
      o.height = bh;
    }
    const g = o.getContext("2d")!;
    g.setTransform(1, 0, 0, 1, 0, 0);
    g.clearRect(0, 0, bw, bh);
    if (!this.state || !this.info) return;
    const [w, hgt] = this.state.size;
    const sx = bw / w;
    const sy = bh / hgt;
    const cam = this.state.camera;
    const pr = (p: V3): [number, number] | null => {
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
      poly.forEach((p, i) => (i ? g.lineTo(p![0], p![1]) : g.moveTo(p![0], p![1])));
      g.closePath();
      g.fillStyle = this.mode === "clip" ? "rgba(80, 200, 255, 0.18)" : "rgba(80, 200, 255, 0.06)";
      g.fill();
      g.strokeStyle = this.mode === "clip" ? "rgba(80, 200, 255, 0.95)" : "rgba(80, 200, 255, 0.4)";
      g.lineWidth = 1.5 * dpr;
      g.stroke();
    }
  }

  // --- panels ----------------------------------------------------------------------------------

  private section(key: string, title: string, open: boolean, ...body: HTMLElement[]): HTMLElement {
    const el = h("details", { class: `vx-section vx-section-${key}`, open }, h("summary", {}, title), ...body);
    this.sections[key] = el;
    return el;
  }

  private input(key: string, attrs: Record<string, any>, onchange: (el: any) => void): HTMLInputElement {
    const el = h("input", { class: `vx-${key}`, ...attrs });
    el.addEventListener(attrs.type === "range" || attrs.type === "color" ? "input" : "change", () => onchange(el));
    this.c[key] = el;
    return el;
  }

  private select(key: string, values: string[], onchange: (el: HTMLSelectElement) => void): HTMLSelectElement {
    const el = h("select", { class: `vx-${key}` }, ...values.map((v) => option(v)));
    el.addEventListener("change", () => onchange(el));
    this.c[key] = el;
    return el;
  }

  /** The lighting mode of the state (`lighting` is a mode name or `{mode, ...options}`). */
  private lightingMode(): string {
    const l = this.state.lighting;
    if (typeof l === "string") return l;
    if (l && typeof l === "object" && typeof (l as Record<string, unknown>).mode === "string") {
      return (l as Record<string, unknown>).mode as string;
    }
    return "headlight";
  }

  /** Sets the lighting mode (keeping the options of the same mode). Shadows and path tracing need
   * a light: a scene without one gets a key light from the camera's upper left, fixed in the world. */
  private setLighting(mode: string, spp?: number): void {
    const old = this.state.lighting;
    const same = this.lightingMode() === mode && old && typeof old === "object";
    if (mode === "headlight") delete this.state.lighting;
    else if (mode === "path") {
      const options: Record<string, unknown> = same ? { ...(old as Record<string, unknown>) } : { mode };
      if (spp !== undefined) options.spp = spp;
      else if (options.spp === undefined) options.spp = DEFAULT_SPP;
      this.state.lighting = options;
    } else this.state.lighting = same ? old : mode;
    if ((mode === "shadows" || mode === "path") && !(Array.isArray(this.state.lights) && this.state.lights.length)) {
      this.state.lights = [{ kind: "directional", direction: keyLight(this.state.camera) }];
    }
    this.refreshScene();
    this.changed(false);
  }

  private get vol(): VolumeSpec {
    return this.state.volumes[this.selected];
  }

  private setVol(key: string, value: unknown): void {
    const v = this.vol as Record<string, unknown>;
    if (value === undefined) delete v[key];
    else v[key] = value;
    this.changed(false);
  }

  private num(el: HTMLInputElement): number | undefined {
    const x = parseFloat(el.value);
    return Number.isFinite(x) ? x : undefined;
  }

  private buildPanels(): HTMLElement[] {
    const scene = this.section(
      "scene", "Scene", true,
      h("div", { class: "vx-row" },
        field("Overlap", this.select("overlap", ["mix", "over"], (el) => {
          this.state.overlap = el.value;
          this.changed(false);
        }), "where composite volumes overlap: mix (order-independent) or over (earlier in front)"),
        field("Background", this.input("background", { type: "color" }, (el) => {
          if (this.state.background !== null) this.state.background = fromHex(el.value);
          this.changed(false);
        })),
        field("transparent", this.input("transparent", { type: "checkbox" }, (el) => {
          this.state.background = el.checked ? null : fromHex((this.c.background as HTMLInputElement).value);
          this.changed(false);
        }))),
      h("div", { class: "vx-row" },
        field("Width", this.input("width", { type: "number", min: 16, step: 1 }, () => this.setSize())),
        field("Height", this.input("height", { type: "number", min: 16, step: 1 }, () => this.setSize())),
        field("Step", this.input("sample-distance", { type: "number", min: 0, step: "any", placeholder: "auto" }, (el) => {
          const x = this.num(el);
          if (x !== undefined && x > 0) this.state.sample_distance = x;
          else delete this.state.sample_distance;
          this.changed(false);
        }), "world distance between samples (empty: the finest voxel spacing)")),
      h("div", { class: "vx-row" },
        field("Lighting", this.select("lighting", LIGHTINGS, (el) => this.setLighting(el.value)),
          "headlight (VTK's), shadows (a key light's shadow rays), ao (ambient occlusion), path (path tracing, refined while the view is still)"),
        field("spp", this.input("spp", { type: "number", min: 1, step: 1 }, (el) => {
          const x = this.num(el);
          if (x !== undefined && x >= 1) this.setLighting("path", Math.round(x));
        }), "samples per pixel the path tracer accumulates to")),
    );
    const volume = this.section(
      "volume", "Volume", true,
      h("div", { class: "vx-row" },
        field("Volume", this.select("volume-select", [], (el) => {
          this.selected = parseInt(el.value, 10) || 0;
          this.refresh();
        })),
        field("visible", this.input("visible", { type: "checkbox" }, (el) => this.setVol("visible", el.checked)))),
      h("div", { class: "vx-row" },
        field("Blend", this.select("blend", BLENDS, (el) => {
          this.vol.blend = el.value;
          if (el.value === "iso" && this.vol.iso === undefined && this.info.volumes[this.vol.path]) {
            const [lo, hi] = this.info.volumes[this.vol.path].range;
            this.vol.iso = (lo + hi) / 2;
          }
          this.refreshVolume();
          this.changed(false);
        })),
        field("Iso", this.input("iso", { type: "number", step: "any" }, (el) => this.setVol("iso", this.num(el)))),
        field("Interpolation", this.select("interpolation", ["linear", "nearest", "smooth"], (el) => this.setVol("interpolation", el.value)))),
      h("div", { class: "vx-row" },
        field("shade", this.input("shade", { type: "checkbox" }, (el) => this.setVol("shade", el.checked))),
        field("classify first", this.input("classify-first", { type: "checkbox" }, (el) => this.setVol("classify_first", el.checked))),
        field("Unit dist.", this.input("unit-distance", { type: "number", min: 0, step: "any" }, (el) => {
          const x = this.num(el);
          if (x !== undefined && x > 0) this.setVol("opacity_unit_distance", x);
        }), "opacity_unit_distance: world distance over which opacity applies as given")),
      h("div", { class: "vx-row vx-shading" },
        ...(["ambient", "diffuse", "specular", "specular_power"] as const).map((k) =>
          field(k.replace("_", " "), this.input(k, { type: "number", min: 0, step: "any" }, (el) => {
            const x = this.num(el);
            if (x !== undefined && x >= 0) this.setVol(k, x);
          })))),
    );
    const tf = this.section("tf", "Transfer function", true, this.tf.root);
    const labels = this.section("labels", "Labels", true, this.labels.root);
    const rot = (axis: V3, deg: number, text: string) =>
      h("button", { type: "button", class: "vx-rot", onclick: () => {
        const m = this.vol.transform ?? identity4();
        this.setTransform(this.selected, mul4(rotationAbout(this.volumeCenter(this.selected), axis, deg), m));
        this.changed(false);
      } }, text);
    const transform = this.section(
      "transform", "Transform (box widget)", false,
      h("div", { class: "vx-row" },
        ...[0, 1, 2].map((i) => field(["x", "y", "z"][i], this.input(`t${i}`, { type: "number", step: "any" }, (el) => {
          const m = copyJSON(this.vol.transform ?? identity4());
          m[i][3] = this.num(el) ?? 0;
          this.setTransform(this.selected, m);
          this.changed(false);
        })))),
      h("div", { class: "vx-row" },
        rot([1, 0, 0], -15, "x \u221215\u00b0"), rot([1, 0, 0], 15, "x +15\u00b0"),
        rot([0, 1, 0], -15, "y \u221215\u00b0"), rot([0, 1, 0], 15, "y +15\u00b0"),
        rot([0, 0, 1], -15, "z \u221215\u00b0"), rot([0, 0, 1], 15, "z +15\u00b0")),
      h("div", { class: "vx-row" },
        h("button", { type: "button", class: "vx-transform-reset", onclick: () => {
          this.setTransform(this.selected, identity4());
          this.changed(false);
        } }, "Reset transform"),
        h("span", { class: "vx-hint" }, "or the Move / Rotate tools on the image")),
    );
    const clip = this.section(
      "clip", "Clipping plane", false,
      h("div", { class: "vx-row" },
        field("on", this.input("clip-on", { type: "checkbox" }, (el) => {
          this.clip.enabled = el.checked;
          this.applyClip();
          this.changed(false);
        })),
        field("Normal", this.select("clip-axis", ["x", "y", "z", "view", "custom"], (el) => {
          const axis = el.value as ClipState["axis"];
          if (axis === "custom") return;
          this.clip.axis = axis;
          this.clip.normal = axis === "view" ? scale(basis(this.state.camera).dir, -1)
            : (axis === "x" ? [1, 0, 0] : axis === "y" ? [0, 1, 0] : [0, 0, 1]);
          this.clip.enabled = true;
          this.applyClip();
          this.refreshClip();
          this.changed(false);
        })),
        field("flip", this.input("clip-flip", { type: "checkbox" }, (el) => {
          this.clip.flip = el.checked;
          this.applyClip();
          this.changed(false);
        }))),
      h("div", { class: "vx-row" },
        field("Position", this.input("clip-t", { type: "range", min: -1, max: 1, step: 0.002 }, (el) => {
          this.clip.t = parseFloat(el.value);
          this.clip.enabled = true;
          this.applyClip();
          this.refreshClip();
          this.setInteracting(true);
          this.changed(true);
        }))),
      h("div", { class: "vx-hint" }, "keeps the side the normal points to; the Clip tool drags it on the image"),
    );
    return [scene, volume, tf, labels, transform, clip];
  }

  private setSize(): void {
    const max = this.info?.max_side ?? 2048;
    const w = clamp(Math.round(this.num(this.c.width as HTMLInputElement) ?? this.state.size[0]), 16, max);
    const hh = clamp(Math.round(this.num(this.c.height as HTMLInputElement) ?? this.state.size[1]), 16, max);
    this.state.size = [w, hh];
    this.refreshScene();
    this.changed(false);
  }

  /** Puts the state into every control (after load or a change of the selected volume). */
  private refresh(): void {
    const sel = this.c["volume-select"] as HTMLSelectElement;
    sel.replaceChildren(...this.state.volumes.map((v, i) => option(String(i), `${i}: ${v.name ?? v.path.split("/").pop()}`)));
    sel.value = String(this.selected);
    (sel.closest(".vx-field") as HTMLElement).hidden = this.state.volumes.length < 2;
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

  private refreshScene(): void {
    const s = this.state;
    (this.c.overlap as HTMLSelectElement).value = s.overlap ?? "mix";
    (this.c.overlap.closest(".vx-field") as HTMLElement).hidden = s.volumes.length < 2;
    (this.c.transparent as HTMLInputElement).checked = s.background === null;
    if (s.background) (this.c.background as HTMLInputElement).value = toHex(s.background);
    (this.c.width as HTMLInputElement).value = String(s.size[0]);
    (this.c.height as HTMLInputElement).value = String(s.size[1]);
    (this.c["sample-distance"] as HTMLInputElement).value = s.sample_distance === undefined ? "" : String(s.sample_distance);
    const mode = this.lightingMode();
    (this.c.lighting as HTMLSelectElement).value = mode;
    const spp = this.c.spp as HTMLInputElement;
    const options = (typeof s.lighting === "object" && s.lighting ? s.lighting : {}) as Record<string, unknown>;
    spp.value = String(options.spp ?? DEFAULT_SPP);
    (spp.closest(".vx-field") as HTMLElement).hidden = mode !== "path";
    this.fitStage(s.size[0], s.size[1]);
  }

  private refreshVolume(): void {
    const v = this.vol;
    (this.c.visible as HTMLInputElement).checked = v.visible !== false;
    (this.c.blend as HTMLSelectElement).value = v.blend ?? "composite";
    const iso = this.c.iso as HTMLInputElement;
    iso.value = v.iso === undefined ? "" : String(Array.isArray(v.iso) ? v.iso[0] : v.iso);
    (iso.closest(".vx-field") as HTMLElement).hidden = v.blend !== "iso";
    const interp = this.c.interpolation as HTMLSelectElement;
    interp.value = v.interpolation ?? "linear";
    (interp.querySelector('option[value="smooth"]') as HTMLOptionElement).disabled = typeof v.labels !== "string";
    (this.c.shade as HTMLInputElement).checked = !!v.shade;
    (this.c["classify-first"] as HTMLInputElement).checked = !!v.classify_first;
    (this.c["unit-distance"] as HTMLInputElement).value = String(v.opacity_unit_distance ?? 1);
    for (const k of ["ambient", "diffuse", "specular", "specular_power"]) {
      (this.c[k] as HTMLInputElement).value = String((v as Record<string, unknown>)[k] ?? "");
    }
  }

  private refreshTransform(): void {
    const m = this.vol?.transform ?? identity4();
    for (let i = 0; i < 3; i++) (this.c[`t${i}`] as HTMLInputElement).value = fmt(m[i][3]);
  }

  private refreshClip(): void {
    (this.c["clip-on"] as HTMLInputElement).checked = this.clip.enabled;
    (this.c["clip-axis"] as HTMLSelectElement).value = this.clip.axis;
    (this.c["clip-flip"] as HTMLInputElement).checked = this.clip.flip;
    (this.c["clip-t"] as HTMLInputElement).value = String(this.clip.t);
  }

  // --- files -----------------------------------------------------------------------------------

  /** The scene file text of the current view (what `voxray render --scene` reads). */
  sceneText(): string {
    return JSON.stringify(this.state, null, 2) + "\n";
  }

  private saveScene(): void {
    download(new Blob([this.sceneText()], { type: "application/json" }), "scene.json");
  }

  private savePng(): void {
    if (this.lastPng) download(this.lastPng, "voxray.png");
  }

  private async loadFile(): Promise<void> {
    const file = this.fileInput.files?.[0];
    this.fileInput.value = "";
    if (!file) return;
    try {
      const text = await file.text();
      const format = file.name.toLowerCase().endsWith(".toml") ? "toml" : "json";
      this.load(await this.transport.loadScene(text, format, file.name));
    } catch (err) {
      this.setStatus(`error: ${(err as Error).message}`, true);
    }
  }
}

/** "level 2 of 5, 40 bricks (12 read)" (or "levels 0-2 of 5, ...") per multiscale layer, for the status line. */
export function multiscaleStatus(frames: MultiscaleFrame[] | undefined): string {
  if (!frames || frames.length === 0) return "";
  return frames.map((f) => {
    const drawn = Object.keys(f.levels_drawn ?? {}).map(Number).sort((a, b) => a - b);
    const which = drawn.length > 1 ? `levels ${drawn[0]}\u2013${drawn[drawn.length - 1]}` : `level ${f.level}`;
    return ` \u00b7 ${which} of ${f.levels}, ${f.bricks} bricks` +
      ` (${f.bricks_read} read${f.bricks_skipped ? `, ${f.bricks_skipped} empty` : ""}` +
      `${f.missing ? `, ${f.missing} loading` : ""})`;
  }).join("");
}
