//! The label modes' reconstruction: the labels of a cell with their summed trilinear weights,
//! the dominant label, and the cubic B-spline support of the smooth label mode (see
//! [`crate::property::Interpolation::SmoothLabels`]).

use crate::math::clamp_index;
use crate::sample::{floor_index, trilinear_weights, Cell, Sampler};
use crate::voxel::Voxel;

/// The distinct labels of a cell's 8 corners with their summed trilinear weights:
/// `(ids, weights, count)`, in order of first appearance.
#[inline(always)]
pub fn label_weights(cell: &Cell) -> ([f32; 8], [f32; 8], usize) {
    let w = trilinear_weights(cell.frac);
    let mut ids = [0f32; 8];
    let mut sums = [0f32; 8];
    let mut n = 0;
    for c in 0..8 {
        let v = cell.values[c];
        match ids[..n].iter().position(|&id| id == v) {
            Some(i) => sums[i] += w[c],
            None => {
                ids[n] = v;
                sums[n] = w[c];
                n += 1;
            }
        }
    }
    (ids, sums, n)
}

/// The distinct labels around a sample with their summed B-spline weights and weight gradients.
pub struct LabelSupport {
    pub ids: [f32; 64],
    pub weights: [f32; 64],
    pub gradients: [[f32; 3]; 64],
    pub count: usize,
}

/// The label with the largest summed trilinear weight over the cell's corners (ties: the
/// first corner's), whether visible or not: the smooth-label mode's "which region is this".
pub fn dominant_label(cell: &Cell) -> f32 {
    let (ids, sums, n) = label_weights(cell);
    let mut best = 0;
    for i in 1..n {
        if sums[i] > sums[best] {
            best = i;
        }
    }
    ids[best]
}

impl<T: Voxel> Sampler<'_, T> {
    /// The labels of the 4x4x4 voxels around `p` (clamped to the edge) with their summed cubic
    /// B-spline weights and the index-space gradients of those sums.
    pub fn bspline_support(&self, p: [f32; 3]) -> LabelSupport {
        let mut base = [0i64; 3];
        let mut w = [[0f32; 4]; 3];
        let mut dw = [[0f32; 4]; 3];
        for a in 0..3 {
            let x = clamp_index(p[a], self.max_index[a]);
            let f0 = floor_index(x);
            let f = x - f0 as f32;
            base[a] = f0 as i64 - 1;
            let g = 1.0 - f;
            w[a] = [
                g * g * g / 6.0,
                (3.0 * f * f * f - 6.0 * f * f + 4.0) / 6.0,
                (-3.0 * f * f * f + 3.0 * f * f + 3.0 * f + 1.0) / 6.0,
                f * f * f / 6.0,
            ];
            dw[a] = [-g * g / 2.0, (3.0 * f * f - 4.0 * f) / 2.0, (-3.0 * f * f + 2.0 * f + 1.0) / 2.0, f * f / 2.0];
        }
        let clamp = |v: i64, a: usize| v.clamp(0, self.dims[a] as i64 - 1) as usize;
        let mut out = LabelSupport { ids: [0.0; 64], weights: [0.0; 64], gradients: [[0.0; 3]; 64], count: 0 };
        for dk in 0..4 {
            let k = clamp(base[2] + dk as i64, 2);
            for dj in 0..4 {
                let j = clamp(base[1] + dj as i64, 1);
                let (wjk, djk_y, djk_z) = (w[1][dj] * w[2][dk], dw[1][dj] * w[2][dk], w[1][dj] * dw[2][dk]);
                for di in 0..4 {
                    let i = clamp(base[0] + di as i64, 0);
                    let label = self.fetch(i, j, k);
                    let slot = match out.ids[..out.count].iter().position(|&id| id == label) {
                        Some(n) => n,
                        None => {
                            out.ids[out.count] = label;
                            out.count += 1;
                            out.count - 1
                        }
                    };
                    out.weights[slot] += w[0][di] * wjk;
                    let g = &mut out.gradients[slot];
                    g[0] += dw[0][di] * wjk;
                    g[1] += w[0][di] * djk_y;
                    g[2] += w[0][di] * djk_z;
                }
            }
        }
        out
    }
}
