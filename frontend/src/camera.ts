// The explicit camera of the scene file (vtkCamera's conventions) and what the mouse does to it.
import { V3, add, cross, dot, norm, normalize, rotate, scale, sub } from "./math";
import type { CameraSpec } from "./types";

export interface Basis {
  dir: V3; // unit direction of projection
  right: V3;
  up: V3; // orthogonal view up
  dist: number; // position to focal point
}

export function basis(cam: CameraSpec): Basis {
  const d = sub(cam.focal_point, cam.position);
  const dist = norm(d);
  const dir = normalize(d);
  const right = normalize(cross(dir, cam.view_up));
  const up = cross(right, dir);
  return { dir, right, up, dist };
}

/** The direction of travel of a key light from the camera's upper left (the view direction turned
 * down and to the right, as bench/lighting.py's `key_light`), rounded for the scene file. */
export function keyLight(cam: CameraSpec): V3 {
  const b = basis(cam);
  const d = add(b.dir, add(scale(b.up, -0.7), scale(b.right, 0.7)));
  return d.map((v) => Math.round(v * 1e6) / 1e6) as V3;
}

function copy(cam: CameraSpec): CameraSpec {
  return {
    position: [...cam.position] as V3,
    focal_point: [...cam.focal_point] as V3,
    view_up: [...cam.view_up] as V3,
    view_angle: cam.view_angle,
    parallel_scale: cam.parallel_scale,
    parallel: cam.parallel,
  };
}

/** vtkCamera Azimuth (about the view up through the focal point), then Elevation (about the
 * right axis, carrying the view up along so that it stays orthogonal). */
export function orbit(cam: CameraSpec, azimuthDeg: number, elevationDeg: number): CameraSpec {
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

/** World distance per screen pixel at the focal point, for an image `heightPx` pixels high. */
export function worldPerPixel(cam: CameraSpec, heightPx: number, depth?: number): number {
  if (cam.parallel) return (2 * cam.parallel_scale) / heightPx;
  const d = depth ?? basis(cam).dist;
  return (2 * d * Math.tan((cam.view_angle * Math.PI) / 360)) / heightPx;
}

/** Moves position and focal point so that the scene follows the pointer. */
export function pan(cam: CameraSpec, dxPx: number, dyPx: number, heightPx: number): CameraSpec {
  const out = copy(cam);
  const b = basis(cam);
  const k = worldPerPixel(cam, heightPx);
  const move = add(scale(b.right, -dxPx * k), scale(b.up, dyPx * k));
  out.position = add(out.position, move);
  out.focal_point = add(out.focal_point, move);
  return out;
}

/** Moves the camera towards the focal point by `factor` (> 1 magnifies); parallel: the scale. */
export function dolly(cam: CameraSpec, factor: number): CameraSpec {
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

/** Screen position (pixels, rows from the top) of a world point in a width x height image, and its
 * depth along the view direction; null behind the camera. */
export function project(cam: CameraSpec, p: V3, width: number, height: number): [number, number, number] | null {
  const b = basis(cam);
  const v = sub(p, cam.position);
  const z = dot(v, b.dir);
  const x = dot(v, b.right);
  const y = dot(v, b.up);
  let half: number;
  if (cam.parallel) {
    half = cam.parallel_scale;
  } else {
    if (z <= 1e-9) return null;
    half = z * Math.tan((cam.view_angle * Math.PI) / 360);
  }
  const aspect = width / height;
  return [(1 + x / (half * aspect)) * 0.5 * width, (1 - y / half) * 0.5 * height, z];
}
