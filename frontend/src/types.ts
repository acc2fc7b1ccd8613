// The scene-file schema (docs/scene-file.md) as the page keeps it, and what the server tells it.
import type { M4, V3 } from "./math";

export interface CameraSpec {
  position: V3;
  focal_point: V3;
  view_up: V3;
  view_angle: number;
  parallel_scale: number;
  parallel: boolean;
}

export interface LabelEdit {
  color?: V3;
  opacity?: number;
  visible?: boolean;
}

export interface VolumeSpec {
  path: string;
  name?: string;
  labels?: string;
  label_opacity?: number;
  label_background?: number | null;
  label_overrides?: Record<string, LabelEdit>;
  color?: number[][];
  opacity?: number[][];
  gradient_opacity?: number[][];
  blend?: string;
  iso?: number | number[];
  interpolation?: string;
  classify_first?: boolean;
  shade?: boolean;
  ambient?: number;
  diffuse?: number;
  specular?: number;
  specular_power?: number;
  opacity_unit_distance?: number;
  clip_planes?: number[][];
  transform?: M4;
  visible?: boolean;
  [key: string]: unknown;
}

export interface SceneSpec {
  volumes: VolumeSpec[];
  overlap?: string;
  camera: CameraSpec;
  size: [number, number];
  background?: V3 | null;
  sample_distance?: number;
  clip_planes?: number[][];
  /** A mode name or `{mode, ...options}` (docs/lighting.md); absent: the headlight. */
  lighting?: string | Record<string, unknown>;
  lights?: Record<string, unknown>[];
  [key: string]: unknown;
}

export interface VolumeInfo {
  path: string;
  name: string | null;
  dims: [number, number, number];
  dtype: string;
  range: [number, number];
  spacing: V3;
  bounds: number[];
  world_from_index: M4;
  histogram: { range: [number, number]; counts: number[] };
  values: { ids: number[]; counts: number[] } | null;
}

export interface LabelRow {
  id: number;
  name: string;
  color: V3;
  opacity: number;
  visible: boolean;
}

export interface PresetInfo {
  name: string;
  description: string;
  units: string;
  blend: string;
  shade: boolean;
  ambient: number;
  diffuse: number;
  specular: number;
  specular_power: number;
  color: number[][];
  opacity: number[][];
  gradient_opacity: number[][] | null;
}

export interface SessionInfo {
  volumes: Record<string, VolumeInfo>;
  tables: (LabelRow[] | null)[];
  colormaps: Record<string, V3[]>;
  presets: PresetInfo[];
  max_side: number;
}

export interface FrameMeta {
  size: [number, number];
  render_ms: number;
  /** The engine that drew the frame: "cpu" or "gpu: <adapter>" (`Image.backend`). */
  backend?: string;
  quality: "full" | "fast";
  seq: number | null;
  /** Per multiscale (OME-Zarr) layer: the level drawn and its bricks (`Multiscale.last_frame`). */
  multiscale?: MultiscaleFrame[];
  /** Path-traced frames: "path", the samples per pixel so far and the total the accumulation
   * reaches, and whether this frame began a new accumulation (the scene changed). */
  lighting?: string;
  samples?: number;
  spp?: number;
  restarted?: boolean;
}

export interface MultiscaleFrame {
  layer: number;
  level: number;
  levels: number;
  bricks: number;
  bricks_total: number;
  bricks_read: number;
  bricks_skipped: number;
  /** Bricks read per level where the view spans several levels (near fine, far coarse). */
  levels_drawn?: Record<string, number>;
  /** Bricks the frame wanted that are not in memory yet: drawn coarser, being read. */
  missing?: number;
}

export interface Frame {
  blob: Blob;
  meta: FrameMeta;
}

export interface Loaded {
  scene: SceneSpec;
  info: SessionInfo;
  source?: string;
}

/** How the page reaches the engine: HTTP (voxray view) or widget messages (Jupyter). */
export interface Transport {
  session(): Promise<Loaded>;
  /** Resolves to null when the frame was superseded by a newer request. */
  render(scene: SceneSpec, quality: "full" | "fast", seq: number, signal?: AbortSignal): Promise<Frame | null>;
  /** Validates and normalises a scene file's contents (JSON text, TOML text, or an object). */
  loadScene(text: string, format: "json" | "toml", source: string): Promise<Loaded>;
}
