//! Small linear algebra for geometry set-up (f64). The inner sampling loop works in f32 on its own.
//!
//! Matrices are row-major: `m[row][col]`, and act on column vectors (`p' = M · p`), so a transform
//! `a_from_b` maps coordinates in space `b` to space `a` and they compose right to left:
//! `world_from_index = world_from_volume · volume_from_index`.

pub type Vec3 = [f64; 3];
pub type Mat3 = [[f64; 3]; 3];
pub type Mat4 = [[f64; 4]; 4];

#[inline]
pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline]
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub fn scale(a: Vec3, s: f64) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline]
pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
#[inline]
pub fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}
/// Unit vector along `a`, or `None` for a (near) zero or non-finite vector.
pub fn normalize(a: Vec3) -> Option<Vec3> {
    let n = norm(a);
    if n > 1e-300 && n.is_finite() {
        Some(scale(a, 1.0 / n))
    } else {
        None
    }
}

/// Rotates `v` by `angle_deg` about the unit axis `axis` (right-handed, Rodrigues' formula).
pub fn rotate(v: Vec3, axis: Vec3, angle_deg: f64) -> Vec3 {
    let (s, c) = angle_deg.to_radians().sin_cos();
    let k_cross_v = cross(axis, v);
    let k_dot_v = dot(axis, v);
    [
        v[0] * c + k_cross_v[0] * s + axis[0] * k_dot_v * (1.0 - c),
        v[1] * c + k_cross_v[1] * s + axis[1] * k_dot_v * (1.0 - c),
        v[2] * c + k_cross_v[2] * s + axis[2] * k_dot_v * (1.0 - c),
    ]
}

pub const IDENTITY4: Mat4 = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]];

pub fn mat4_mul(a: &Mat4, b: &Mat4) -> Mat4 {
    let mut out = [[0.0; 4]; 4];
    for (r, row) in out.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = (0..4).map(|k| a[r][k] * b[k][c]).sum();
        }
    }
    out
}

/// `M · (p, 1)` for an affine `M`.
#[inline]
pub fn transform_point(m: &Mat4, p: Vec3) -> Vec3 {
    [
        m[0][0] * p[0] + m[0][1] * p[1] + m[0][2] * p[2] + m[0][3],
        m[1][0] * p[0] + m[1][1] * p[1] + m[1][2] * p[2] + m[1][3],
        m[2][0] * p[0] + m[2][1] * p[1] + m[2][2] * p[2] + m[2][3],
    ]
}

/// `M · (v, 0)`: the linear part only, for directions.
#[inline]
pub fn transform_vector(m: &Mat4, v: Vec3) -> Vec3 {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

pub fn det3(m: &Mat3) -> f64 {
    m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
}

pub fn inverse3(m: &Mat3) -> Option<Mat3> {
    let d = det3(m);
    if !d.is_finite() || d.abs() < 1e-300 {
        return None;
    }
    let inv_d = 1.0 / d;
    let mut out = [[0.0; 3]; 3];
    for (r, row) in out.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            // Cofactor of (c, r): the transpose of the cofactor matrix is the adjugate.
            let (r1, r2) = ((c + 1) % 3, (c + 2) % 3);
            let (c1, c2) = ((r + 1) % 3, (r + 2) % 3);
            *v = (m[r1][c1] * m[r2][c2] - m[r1][c2] * m[r2][c1]) * inv_d;
        }
    }
    Some(out)
}

/// Inverse of an affine 4x4 (last row 0 0 0 1). `None` when the linear part is singular.
pub fn inverse_affine(m: &Mat4) -> Option<Mat4> {
    let lin = [[m[0][0], m[0][1], m[0][2]], [m[1][0], m[1][1], m[1][2]], [m[2][0], m[2][1], m[2][2]]];
    let inv = inverse3(&lin)?;
    let t = [m[0][3], m[1][3], m[2][3]];
    let mut out = IDENTITY4;
    for r in 0..3 {
        for c in 0..3 {
            out[r][c] = inv[r][c];
        }
        out[r][3] = -(inv[r][0] * t[0] + inv[r][1] * t[1] + inv[r][2] * t[2]);
    }
    Some(out)
}

pub fn is_affine(m: &Mat4) -> bool {
    m[3] == [0.0, 0.0, 0.0, 1.0]
}

/// `x` clamped to `[0, max]`, and 0 for NaN (`f32::max` ignores a NaN operand), so the result
/// is always a valid index coordinate.
#[inline(always)]
pub fn clamp_index(x: f32, max: f32) -> f32 {
    x.max(0.0).min(max)
}

/// `1 / d`, computed once per ray for the slab tests and the block walk (divisions are slow).
#[inline(always)]
pub(crate) fn inverse(d: f64) -> f64 {
    1.0 / d
}

/// Ray/box intersection (slab method): the `t` interval where `o + t·d` lies in `[lo, hi]`
/// (`inv_d = 1 / d` per axis).
#[inline(always)]
pub(crate) fn slab(o: [f64; 3], d: [f64; 3], inv_d: [f64; 3], lo: [f64; 3], hi: [f64; 3]) -> Option<(f64, f64)> {
    let mut t0 = f64::NEG_INFINITY;
    let mut t1 = f64::INFINITY;
    for a in 0..3 {
        if d[a].abs() < 1e-300 {
            // Parallel to this pair of faces: inside or never. A small tolerance keeps rays that
            // run exactly along a face (a flat, one-voxel-thick volume).
            if o[a] < lo[a] - 1e-9 || o[a] > hi[a] + 1e-9 {
                return None;
            }
            continue;
        }
        let inv = inv_d[a];
        let (mut ta, mut tb) = ((lo[a] - o[a]) * inv, (hi[a] - o[a]) * inv);
        if ta > tb {
            std::mem::swap(&mut ta, &mut tb);
        }
        t0 = t0.max(ta);
        t1 = t1.min(tb);
    }
    if t1 < t0.max(0.0) {
        None
    } else {
        Some((t0, t1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_affine_round_trips() {
        let m: Mat4 = [[0.0, -2.0, 0.0, 5.0], [1.5, 0.0, 0.0, -1.0], [0.0, 0.3, 3.0, 2.0], [0.0, 0.0, 0.0, 1.0]];
        let inv = inverse_affine(&m).expect("invertible");
        let p = [0.3, -7.0, 11.0];
        let back = transform_point(&inv, transform_point(&m, p));
        for i in 0..3 {
            assert!((back[i] - p[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn rotate_is_right_handed() {
        let v = rotate([0.0, 0.0, 1.0], [0.0, 1.0, 0.0], 90.0);
        assert!((v[0] - 1.0).abs() < 1e-12 && v[1].abs() < 1e-12 && v[2].abs() < 1e-12);
    }
}
