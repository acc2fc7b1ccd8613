// Small vector and matrix helpers. Matrices are row-major 4x4 acting on column vectors, named
// a_from_b, as in the engine (ARCHITECTURE.md).

export type V3 = [number, number, number];
export type M4 = number[][];

export const add = (a: V3, b: V3): V3 => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
export const sub = (a: V3, b: V3): V3 => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
export const scale = (a: V3, k: number): V3 => [a[0] * k, a[1] * k, a[2] * k];
export const dot = (a: V3, b: V3): number => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
export const cross = (a: V3, b: V3): V3 => [
  a[1] * b[2] - a[2] * b[1],
  a[2] * b[0] - a[0] * b[2],
  a[0] * b[1] - a[1] * b[0],
];
export const norm = (a: V3): number => Math.sqrt(dot(a, a));
export function normalize(a: V3): V3 {
  const n = norm(a);
  return n > 0 ? scale(a, 1 / n) : [0, 0, 0];
}

/** Rotates v about the unit axis by deg degrees (right-hand rule, Rodrigues). */
export function rotate(v: V3, axis: V3, deg: number): V3 {
  const k = normalize(axis);
  const t = (deg * Math.PI) / 180;
  const c = Math.cos(t);
  const s = Math.sin(t);
  const kv = cross(k, v);
  const kd = dot(k, v) * (1 - c);
  return [v[0] * c + kv[0] * s + k[0] * kd, v[1] * c + kv[1] * s + k[1] * kd, v[2] * c + kv[2] * s + k[2] * kd];
}

export function identity4(): M4 {
  return [
    [1, 0, 0, 0],
    [0, 1, 0, 0],
    [0, 0, 1, 0],
    [0, 0, 0, 1],
  ];
}

export function mul4(a: M4, b: M4): M4 {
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

export function apply4(m: M4, p: V3): V3 {
  return [
    m[0][0] * p[0] + m[0][1] * p[1] + m[0][2] * p[2] + m[0][3],
    m[1][0] * p[0] + m[1][1] * p[1] + m[1][2] * p[2] + m[1][3],
    m[2][0] * p[0] + m[2][1] * p[1] + m[2][2] * p[2] + m[2][3],
  ];
}

export function translation4(d: V3): M4 {
  const m = identity4();
  m[0][3] = d[0];
  m[1][3] = d[1];
  m[2][3] = d[2];
  return m;
}

export function rotation4(axis: V3, deg: number): M4 {
  const m = identity4();
  const cols: V3[] = [rotate([1, 0, 0], axis, deg), rotate([0, 1, 0], axis, deg), rotate([0, 0, 1], axis, deg)];
  for (let c = 0; c < 3; c++) for (let r = 0; r < 3; r++) m[r][c] = cols[c][r];
  return m;
}

/** A rotation about the world point c: T(c) R T(-c). */
export function rotationAbout(c: V3, axis: V3, deg: number): M4 {
  return mul4(translation4(c), mul4(rotation4(axis, deg), translation4(scale(c, -1))));
}

export function isIdentity(m: M4): boolean {
  const id = identity4();
  return m.every((row, i) => row.every((v, j) => Math.abs(v - id[i][j]) < 1e-12));
}

/** Cleans round-off (|v| < 1e-12 becomes 0) so saved matrices stay readable. */
export function tidy4(m: M4): M4 {
  return m.map((row) => row.map((v) => (Math.abs(v) < 1e-12 ? 0 : v)));
}

/** The 8 corners of an axis-aligned box [x0, x1, y0, y1, z0, z1]. */
export function boxCorners(b: number[]): V3[] {
  const out: V3[] = [];
  for (const z of [b[4], b[5]]) for (const y of [b[2], b[3]]) for (const x of [b[0], b[1]]) out.push([x, y, z]);
  return out;
}

/** Corner index pairs of the 12 edges of boxCorners' order. */
export const BOX_EDGES: [number, number][] = [
  [0, 1], [2, 3], [4, 5], [6, 7],
  [0, 2], [1, 3], [4, 6], [5, 7],
  [0, 4], [1, 5], [2, 6], [3, 7],
];

export function boundsOf(points: V3[]): number[] {
  const b = [Infinity, -Infinity, Infinity, -Infinity, Infinity, -Infinity];
  for (const p of points) {
    for (let a = 0; a < 3; a++) {
      b[2 * a] = Math.min(b[2 * a], p[a]);
      b[2 * a + 1] = Math.max(b[2 * a + 1], p[a]);
    }
  }
  return b;
}

export const clamp = (v: number, lo: number, hi: number): number => Math.min(hi, Math.max(lo, v));
