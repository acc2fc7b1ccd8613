//! Reading a volume's voxels: [`Sampler`] (nearest, trilinear, gradients, the clamp-to-edge
//! addressing), the cells of one sample ([`Cell`]) and of a batch of [`BATCH`] samples
//! ([`CellBatch`]), and the trilinear weights and blends. The smooth label mode's reconstruction
//! is in [`labels`]; the AVX2 gathers beside their portable twins here are in [`avx2`].

use crate::math::clamp_index;
use crate::simd;
use crate::volume::MAX_AXIS_VOXELS;
use crate::voxel::{Voxel, BATCH};

pub mod avx2;
pub mod labels;

/// What [`avx2::cells`] needs of a [`Sampler`] besides the voxels: the index maths, in
/// the lanes' types (kept with the sampler, so a batch does not convert them again).
#[derive(Clone, Copy, Debug)]
pub struct CellGeometry {
    pub max_index: [f32; 3],
    pub max_base: [i32; 3],
    pub strides: [i32; 3],
    pub corner_offset: [i32; 8],
}

/// Reads voxels of one typed volume with clamp-to-edge addressing.
pub struct Sampler<'a, T: Voxel> {
    pub(crate) data: &'a [T],
    pub(crate) dims: [usize; 3],
    stride_j: usize,
    stride_k: usize,
    /// `dims - 1` as f32: the largest valid continuous index per axis.
    pub max_index: [f32; 3],
    /// The largest cell base per axis (`dims - 2`, or 0 for a one-voxel axis).
    max_base: [i32; 3],
    /// Offsets of the 8 corners of a cell, in the order of [`Sampler::cell`].
    corner_offset: [usize; 8],
    /// [`Sampler::cells`] reads with AVX2 gathers (see [`Sampler::use_gathers`]).
    gather: bool,
    /// The index maths of the AVX2 kernels, in their lanes' types (derived from `dims`).
    pub(crate) geometry: CellGeometry,
}

impl<'a, T: Voxel> Sampler<'a, T> {
    pub fn new(data: &'a [T], dims: [usize; 3]) -> Self {
        debug_assert_eq!(data.len(), dims[0] * dims[1] * dims[2]);
        let mut sampler = Sampler {
            data,
            dims,
            stride_j: dims[0],
            stride_k: dims[0] * dims[1],
            max_index: [(dims[0] - 1) as f32, (dims[1] - 1) as f32, (dims[2] - 1) as f32],
            max_base: [0, 1, 2].map(|a| dims[a].saturating_sub(2).min(i32::MAX as usize) as i32),
            corner_offset: {
                let [di, dj, dk] =
                    [usize::from(dims[0] > 1), usize::from(dims[1] > 1) * dims[0], usize::from(dims[2] > 1) * dims[0] * dims[1]];
                [0, di, dj, di + dj, dk, di + dk, dj + dk, di + dj + dk]
            },
            gather: false,
            geometry: CellGeometry { max_index: [0.0; 3], max_base: [0; 3], strides: [0; 3], corner_offset: [0; 8] },
        };
        sampler.geometry = sampler.kernel_geometry();
        sampler
    }

    /// Lets [`Sampler::cells`] read with AVX2 gathers where the CPU, the voxel type and the size
    /// allow it (`on = false`: the plain loop). The values are the same either way.
    pub fn use_gathers(&mut self, on: bool) {
        // The narrow types' gathers read whole 4-byte words that end at (or, at the start, begin
        // at) the element: the buffer must hold at least one word.
        let bytes = std::mem::size_of_val(self.data);
        self.gather = on && simd::has_avx2() && avx2::gathers(T::KIND) && self.data.len() <= i32::MAX as usize && bytes >= 4;
    }

    #[inline(always)]
    pub fn fetch(&self, i: usize, j: usize, k: usize) -> f32 {
        debug_assert!(i < self.dims[0] && j < self.dims[1] && k < self.dims[2]);
        self.data[i + j * self.stride_j + k * self.stride_k].to_f32()
    }

    /// The voxel nearest to `p` (round half up, as GL_NEAREST on texel centres does).
    #[inline(always)]
    pub fn nearest(&self, p: [f32; 3]) -> f32 {
        let [i, j, k] = self.nearest_index(p);
        self.fetch(i, j, k)
    }

    /// The 8 voxels of the cell holding `p` and the fractional position inside it. Corner `c` is
    /// at offset `(c & 1, (c >> 1) & 1, (c >> 2) & 1)`. At the far faces the cell is the last one
    /// with fraction 1, so the corner values stay inside the grid.
    #[inline(always)]
    pub fn cell(&self, p: [f32; 3]) -> Cell {
        let mut base = [0usize; 3];
        let mut frac = [0f32; 3];
        for a in 0..3 {
            let x = clamp_index(p[a], self.max_index[a]);
            let b = floor_index(x).min(self.max_base[a]);
            base[a] = b as usize;
            frac[a] = x - b as f32;
        }
        let o = base[0] + base[1] * self.stride_j + base[2] * self.stride_k;
        let off = &self.corner_offset;
        let d = self.data;
        // One bounds check for the far corner; the other seven lie between it and `o`.
        let last = o + off[7];
        assert!(last < d.len());
        let at = |i: usize| {
            debug_assert!(i <= last);
            // SAFETY: `i` is `o` plus a corner offset, and every corner offset is at most
            // off[7] (the offsets are sums of subsets of the same non-negative strides), so
            // i <= last < d.len(), checked just above.
            #[allow(unsafe_code)]
            unsafe {
                d.get_unchecked(i).to_f32()
            }
        };
        Cell {
            values: [
                at(o),
                at(o + off[1]),
                at(o + off[2]),
                at(o + off[3]),
                at(o + off[4]),
                at(o + off[5]),
                at(o + off[6]),
                at(last),
            ],
            frac,
            base,
        }
    }

    /// Trilinear interpolation at continuous index `p`.
    #[inline(always)]
    pub fn trilinear(&self, p: [f32; 3]) -> f32 {
        let c = self.cell(p);
        trilinear_blend(&c.values, c.frac)
    }

    /// Central difference of the voxels along `axis` at voxel `ijk`, in scalar units per index
    /// step: `(f[+1] - f[-1]) / 2`, and the one-sided difference at the faces.
    ///
    /// Deliberately unlike VTK's GPU mapper, whose edge-clamped texture lookups halve the
    /// one-sided difference at a face: that tilts every normal on a volume's faces (and on a cut
    /// made by cropping) towards the face, visibly darkening it. Here a linear field has its exact
    /// gradient everywhere. docs/vtk-comparison.md shows the difference.
    #[inline(always)]
    fn voxel_difference(&self, ijk: [usize; 3], axis: usize, center: f32) -> f32 {
        let n = self.dims[axis];
        if n < 2 {
            return 0.0;
        }
        let (lo, hi) = (ijk[axis].saturating_sub(1), (ijk[axis] + 1).min(n - 1));
        let at = |x: usize| {
            let mut q = ijk;
            q[axis] = x;
            self.fetch(q[0], q[1], q[2])
        };
        let f_lo = if lo == ijk[axis] { center } else { at(lo) };
        let f_hi = if hi == ijk[axis] { center } else { at(hi) };
        (f_hi - f_lo) / (hi - lo) as f32
    }

    /// Index-space gradient at the voxel `ijk` by central differences.
    #[inline]
    pub fn voxel_gradient(&self, ijk: [usize; 3]) -> [f32; 3] {
        let center = self.fetch(ijk[0], ijk[1], ijk[2]);
        [self.voxel_difference(ijk, 0, center), self.voxel_difference(ijk, 1, center), self.voxel_difference(ijk, 2, center)]
    }

    /// Index-space gradient inside `cell`: the trilinear blend of the corners' central
    /// differences. Away from the faces this equals VTK's GPU gradient, the central difference of
    /// trilinear samples one voxel either side (shifting by a whole voxel keeps the weights), but
    /// reads 24 more voxels instead of 48.
    #[inline]
    pub fn cell_gradient(&self, cell: &Cell) -> [f32; 3] {
        let w = trilinear_weights(cell.frac);
        let b = cell.base;
        let interior = (0..3).all(|a| b[a] >= 1 && b[a] + 2 < self.dims[a]);
        if interior {
            return self.interior_cell_gradient(cell, &w);
        }
        let mut g = [0f32; 3];
        for (c, &wc) in w.iter().enumerate() {
            let ijk = [
                (b[0] + (c & 1)).min(self.dims[0] - 1),
                (b[1] + ((c >> 1) & 1)).min(self.dims[1] - 1),
                (b[2] + ((c >> 2) & 1)).min(self.dims[2] - 1),
            ];
            for a in 0..3 {
                g[a] += wc * self.voxel_difference(ijk, a, cell.values[c]);
            }
        }
        g
    }

    /// [`Sampler::cell_gradient`] for a cell with a voxel of margin on every side: per axis the
    /// corner differences need the 8 cell values plus 4 voxels before and 4 after the cell.
    #[inline(always)]
    fn interior_cell_gradient(&self, cell: &Cell, w: &[f32; 8]) -> [f32; 3] {
        // Corner pairs (near, far) along each axis, in the corner order of `cell`.
        const PAIRS: [[(usize, usize); 4]; 3] =
            [[(0, 1), (2, 3), (4, 5), (6, 7)], [(0, 2), (1, 3), (4, 6), (5, 7)], [(0, 4), (1, 5), (2, 6), (3, 7)]];
        let b = cell.base;
        let o = b[0] + b[1] * self.stride_j + b[2] * self.stride_k;
        let strides = [1, self.stride_j, self.stride_k];
        let d = self.data;
        let v = &cell.values;
        let mut g = [0f32; 3];
        for a in 0..3 {
            let s = strides[a];
            let mut acc = 0f32;
            for &(near, far) in &PAIRS[a] {
                let off = o + self.corner_offset[near];
                let before = d[off - s].to_f32();
                let after = d[off + 2 * s].to_f32();
                acc += w[near] * (v[far] - before) + w[far] * (after - v[near]);
            }
            g[a] = 0.5 * acc;
        }
        g
    }

    /// The cells of [`BATCH`] samples at once (`p[axis][lane]`), with [`Sampler::cell`]'s
    /// arithmetic lane by lane, so the values and fractions are the same bits. The quantities are
    /// laid out lane-minor (structure of arrays): the position, floor and fraction maths of all
    /// lanes vectorises, and the 64 voxel reads are independent of each other.
    #[inline(always)]
    pub fn cells(&self, p: &[[f32; BATCH]; 3]) -> CellBatch {
        #[cfg(target_arch = "x86_64")]
        if self.gather {
            // SAFETY: `gather` is set only with AVX2, a type with a gather (T::KIND names T) and
            // at most i32::MAX voxels (use_gathers), so strides and offsets fit i32; the geometry
            // is this sampler's own over its data, and cells() checks the corner indices.
            #[allow(unsafe_code)]
            return unsafe { avx2::cells(self.data, &self.geometry, p) };
        }
        let strides = [1, self.stride_j, self.stride_k];
        let mut frac = [[0f32; BATCH]; 3];
        let mut base = [[0i32; BATCH]; 3];
        let mut origin = [0usize; BATCH];
        for a in 0..3 {
            for l in 0..BATCH {
                let x = clamp_index(p[a][l], self.max_index[a]);
                let b = floor_index(x).min(self.max_base[a]);
                frac[a][l] = x - b as f32;
                base[a][l] = b;
                origin[l] += b as usize * strides[a];
            }
        }
        let d = self.data;
        let off = &self.corner_offset;
        let mut values = [[0f32; BATCH]; 8];
        for l in 0..BATCH {
            let o = origin[l];
            // One bounds check per lane for its far corner; the other seven lie between it and `o`.
            assert!(o + off[7] < d.len());
            for c in 0..8 {
                // SAFETY: every corner offset is at most off[7] (sums of subsets of the same
                // non-negative strides), so o + off[c] <= o + off[7] < d.len(), checked above.
                #[allow(unsafe_code)]
                let v = unsafe { d.get_unchecked(o + off[c]) };
                values[c][l] = v.to_f32();
            }
        }
        CellBatch { values, frac, base }
    }

    /// [`Sampler::nearest`] of [`BATCH`] samples at once (`p[axis][lane]`): the same values,
    /// with one AVX2 gather where [`Sampler::cells`] gathers.
    #[inline(always)]
    pub fn nearest_batch(&self, p: &[[f32; BATCH]; 3]) -> [f32; BATCH] {
        #[cfg(target_arch = "x86_64")]
        if self.gather {
            // SAFETY: as in cells(): `gather` is set only with AVX2, a gathering type and at most
            // i32::MAX voxels; the geometry is this sampler's own, and the kernel checks its
            // indices.
            #[allow(unsafe_code)]
            return unsafe { avx2::nearest(self.data, &self.geometry, p) };
        }
        std::array::from_fn(|l| self.nearest([p[0][l], p[1][l], p[2][l]]))
    }

    /// The base (lowest corner) of lane `l`'s cell, as [`Sampler::cells`] finds it.
    #[inline(always)]
    pub(crate) fn cell_base(&self, p: &[[f32; BATCH]; 3], l: usize) -> [usize; 3] {
        self.base_of([p[0][l], p[1][l], p[2][l]])
    }

    /// Prefetches the voxels of the cell at `p` (see [`simd::prefetch`]): for a read that is
    /// known long before it is made.
    #[inline(always)]
    pub fn prefetch_cell(&self, p: [f32; 3]) {
        let [i, j, k] = self.base_of(p);
        let o = i + j * self.stride_j + k * self.stride_k;
        // The cell's 8 corners lie in (at most) these 4 rows of 2 voxels.
        for row in [o, o + self.stride_j, o + self.stride_k, o + self.stride_j + self.stride_k] {
            simd::prefetch(self.data.as_ptr().wrapping_add(row));
        }
    }

    /// The base (lowest corner) of the cell at `p`, as [`Sampler::cell`] finds it.
    #[inline(always)]
    pub fn base_of(&self, p: [f32; 3]) -> [usize; 3] {
        std::array::from_fn(|a| floor_index(clamp_index(p[a], self.max_index[a])).min(self.max_base[a]) as usize)
    }

    /// What the AVX2 kernels need to read this sampler's cells (the casts of the strides and
    /// offsets to i32 are exact where `use_gathers` turns the gathers on; `max_index` and
    /// `max_base`, all that `cells_may_beat` reads, are exact always).
    fn kernel_geometry(&self) -> CellGeometry {
        CellGeometry {
            max_index: self.max_index,
            max_base: self.max_base,
            strides: [1, self.stride_j as i32, self.stride_k as i32],
            corner_offset: self.corner_offset.map(|o| o as i32),
        }
    }

    /// [`Sampler::cell_gradient`] of every lane of `cells` (`[axis][lane]`), the same bits; with
    /// AVX2 gathers when every lane's cell is a voxel away from the faces.
    #[inline(always)]
    pub fn cell_gradients(&self, cells: &CellBatch) -> [[f32; BATCH]; 3] {
        #[cfg(target_arch = "x86_64")]
        if self.gather {
            // Every lane's cell base is in [1, dims - 3] on every axis: the lanes' smallest and
            // largest base per axis (a loop the compiler vectorises) decide it.
            let interior = (0..3).all(|a| {
                let b = &cells.base[a];
                let (lo, hi) = b.iter().fold((b[0], b[0]), |(lo, hi), &v| (lo.min(v), hi.max(v)));
                lo >= 1 && (hi as usize) + 2 < self.dims[a]
            });
            if interior {
                // SAFETY: as in cells(): AVX2, a gathering type, this sampler's geometry; and
                // every lane's cell is interior (checked just above).
                #[allow(unsafe_code)]
                return unsafe { avx2::interior_gradients(self.data, &self.geometry, &cells.values, &cells.frac, &cells.base) };
            }
        }
        let mut out = [[0f32; BATCH]; 3];
        for l in 0..BATCH {
            let g = self.cell_gradient(&cells.lane(l));
            for a in 0..3 {
                out[a][l] = g[a];
            }
        }
        out
    }

    /// The voxel nearest to `p` as an index.
    #[inline(always)]
    pub fn nearest_index(&self, p: [f32; 3]) -> [usize; 3] {
        let mut ijk = [0usize; 3];
        for a in 0..3 {
            ijk[a] = (floor_index(clamp_index(p[a], self.max_index[a]) + 0.5) as usize).min(self.dims[a] - 1);
        }
        ijk
    }
}

/// `floor` of an index coordinate from [`clamp_index`] (finite, `0 <= x < 2^24`).
#[inline(always)]
pub fn floor_index(x: f32) -> i32 {
    debug_assert!(x.is_finite() && (0.0..=MAX_AXIS_VOXELS as f32 + 1.0).contains(&x));
    // SAFETY: callers pass values from `clamp_index`, which are finite and within [0, dims - 1]
    // (+ 0.5 for rounding), and Grid::validate keeps dims <= MAX_AXIS_VOXELS = 2^24, so the
    // value is representable as i32; to_int_unchecked is then truncation, which for
    // non-negative values is floor. It saves the saturation checks of `as` in the sample loop.
    #[allow(unsafe_code)]
    unsafe {
        x.to_int_unchecked::<i32>()
    }
}

/// The cells of [`BATCH`] samples: `values[corner][lane]` and `frac[axis][lane]`.
#[derive(Clone, Copy, Debug)]
pub struct CellBatch {
    pub values: [[f32; BATCH]; 8],
    pub frac: [[f32; BATCH]; 3],
    pub base: [[i32; BATCH]; 3],
}

impl CellBatch {
    /// The cell of lane `l`, as [`Sampler::cell`] gives it.
    #[inline(always)]
    pub fn lane(&self, l: usize) -> Cell {
        Cell {
            values: std::array::from_fn(|c| self.values[c][l]),
            frac: [self.frac[0][l], self.frac[1][l], self.frac[2][l]],
            base: [self.base[0][l] as usize, self.base[1][l] as usize, self.base[2][l] as usize],
        }
    }

    /// Whether all 8 corners of lane `l`'s cell hold the same value.
    #[inline(always)]
    pub fn uniform(&self, l: usize) -> bool {
        (1..8).all(|c| self.values[c][l] == self.values[0][l])
    }

    /// The lanes for which [`CellBatch::uniform`] does not hold, as a bit mask (bit `l`: lane
    /// `l`; lane-parallel).
    #[inline(always)]
    pub fn differing(&self) -> u32 {
        let mut differs = 0u32;
        for c in 1..8 {
            for l in 0..BATCH {
                differs |= u32::from(self.values[c][l] != self.values[0][l]) << l;
            }
        }
        differs
    }
}

/// [`trilinear_blend`] of every lane, in the same operation order (so the same bits); `avx2`:
/// with AVX2 instructions (only where [`simd::has_avx2`]).
#[inline(always)]
pub fn trilinear_blend_batch(cells: &CellBatch, avx2: bool) -> [f32; BATCH] {
    let (c, f) = (&cells.values, &cells.frac);
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        debug_assert!(simd::has_avx2());
        // SAFETY: callers pass `avx2` only where the CPU has it.
        #[allow(unsafe_code)]
        return unsafe { avx2::blend(c, f) };
    }
    let mut out = [0f32; BATCH];
    for l in 0..BATCH {
        let x00 = c[0][l] + (c[1][l] - c[0][l]) * f[0][l];
        let x10 = c[2][l] + (c[3][l] - c[2][l]) * f[0][l];
        let x01 = c[4][l] + (c[5][l] - c[4][l]) * f[0][l];
        let x11 = c[6][l] + (c[7][l] - c[6][l]) * f[0][l];
        let y0 = x00 + (x10 - x00) * f[1][l];
        let y1 = x01 + (x11 - x01) * f[1][l];
        out[l] = y0 + (y1 - y0) * f[2][l];
    }
    out
}

/// The largest (`maximum`) or smallest corner value of every lane's cell; `avx2` as for
/// [`trilinear_blend_batch`].
#[inline(always)]
pub fn corner_extreme_batch(cells: &CellBatch, maximum: bool, avx2: bool) -> [f32; BATCH] {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        debug_assert!(simd::has_avx2());
        // SAFETY: callers pass `avx2` only where the CPU has it.
        #[allow(unsafe_code)]
        return unsafe { avx2::corner_extreme(&cells.values, maximum) };
    }
    let mut out = cells.values[0];
    for c in 1..8 {
        for l in 0..BATCH {
            out[l] = if maximum { out[l].max(cells.values[c][l]) } else { out[l].min(cells.values[c][l]) };
        }
    }
    out
}

/// The cell around a sample: its 8 corner values, fractional position and base voxel.
#[derive(Clone, Copy, Debug)]
pub struct Cell {
    pub values: [f32; 8],
    pub frac: [f32; 3],
    pub base: [usize; 3],
}

/// Trilinear weights of the 8 cell corners (same corner order as [`Sampler::cell`]).
#[inline(always)]
pub fn trilinear_weights(f: [f32; 3]) -> [f32; 8] {
    let (fx, fy, fz) = (f[0], f[1], f[2]);
    let (gx, gy, gz) = (1.0 - fx, 1.0 - fy, 1.0 - fz);
    [gx * gy * gz, fx * gy * gz, gx * fy * gz, fx * fy * gz, gx * gy * fz, fx * gy * fz, gx * fy * fz, fx * fy * fz]
}

#[inline(always)]
pub fn trilinear_blend(c: &[f32; 8], f: [f32; 3]) -> f32 {
    let x00 = c[0] + (c[1] - c[0]) * f[0];
    let x10 = c[2] + (c[3] - c[2]) * f[0];
    let x01 = c[4] + (c[5] - c[4]) * f[0];
    let x11 = c[6] + (c[7] - c[6]) * f[0];
    let y0 = x00 + (x10 - x00) * f[1];
    let y1 = x01 + (x11 - x01) * f[1];
    y0 + (y1 - y0) * f[2]
}

/// Analytic gradient (in index units) of the trilinear interpolant of `c` inside its cell.
#[inline(always)]
pub fn trilinear_gradient(c: &[f32; 8], f: [f32; 3]) -> [f32; 3] {
    let (fx, fy, fz) = (f[0], f[1], f[2]);
    let (gx, gy, gz) = (1.0 - fx, 1.0 - fy, 1.0 - fz);
    let dx = gy * gz * (c[1] - c[0]) + fy * gz * (c[3] - c[2]) + gy * fz * (c[5] - c[4]) + fy * fz * (c[7] - c[6]);
    let dy = gx * gz * (c[2] - c[0]) + fx * gz * (c[3] - c[1]) + gx * fz * (c[6] - c[4]) + fx * fz * (c[7] - c[5]);
    let dz = gx * gy * (c[4] - c[0]) + fx * gy * (c[5] - c[1]) + gx * fy * (c[6] - c[2]) + fx * fy * (c[7] - c[3]);
    [dx, dy, dz]
}

#[cfg(test)]
mod tests {
    use super::*;
    /// The batched nearest read (AVX2 gathers and the portable loop) gives `Sampler::nearest`'s
    /// voxel lane by lane, for positions in, on and around the grid (and NaN), with narrow and
    /// wide voxels and one-voxel axes.
    #[test]
    fn nearest_batch_is_nearest_lane_by_lane() {
        fn check<T: Voxel>(data: &[T], dims: [usize; 3], next: &mut impl FnMut() -> f32) {
            for gathers in [false, true] {
                let mut s = Sampler::new(data, dims);
                s.use_gathers(gathers);
                for round in 0..500 {
                    let mut p: [[f32; BATCH]; 3] =
                        std::array::from_fn(|a| std::array::from_fn(|_| next() * (dims[a] as f32 + 3.0) - 1.5));
                    if round % 7 == 0 {
                        // Half-way between voxels (round half up), the far face, NaN.
                        p[0] = [0.5, 1.5, dims[0] as f32 - 1.0, dims[0] as f32 - 0.5, f32::NAN, -0.5, 0.49999997, 2.5];
                    }
                    let batch = s.nearest_batch(&p);
                    for l in 0..BATCH {
                        let one = s.nearest([p[0][l], p[1][l], p[2][l]]);
                        assert_eq!(batch[l].to_bits(), one.to_bits(), "{dims:?} gathers={gathers} lane {l} at {p:?}");
                    }
                }
            }
        }
        let mut next = crate::test_rng::units_f32(31);
        for dims in [[7, 5, 3], [1, 6, 4], [9, 1, 1], [2, 2, 2]] {
            let n: usize = dims.iter().product();
            let bytes: Vec<u8> = (0..n).map(|i| (i * 37 % 251) as u8).collect();
            let shorts: Vec<i16> = (0..n).map(|i| (i as i16 * 911) - 3000).collect();
            let floats: Vec<f32> = (0..n).map(|i| i as f32 * 0.25 - 3.0).collect();
            check(&bytes, dims, &mut next);
            check(&shorts, dims, &mut next);
            check(&floats, dims, &mut next);
        }
    }

    #[test]
    fn trilinear_reproduces_linear_functions_and_gradient() {
        let dims = [3, 4, 5];
        let data: Vec<f32> = (0..60).map(|n| (n % 3) as f32 * 2.0 + ((n / 3) % 4) as f32 * 3.0 - (n / 12) as f32).collect();
        let s = Sampler::new(&data, dims);
        let p = [1.25, 2.5, 3.75];
        assert!((s.trilinear(p) - (2.5 + 7.5 - 3.75)).abs() < 1e-5);
        let c = s.cell(p);
        let g = trilinear_gradient(&c.values, c.frac);
        // Central differences of a linear function are exact, inside and at the faces.
        let cg = s.cell_gradient(&s.cell([1.0, 1.5, 2.25]));
        assert!((cg[0] - 2.0).abs() < 1e-5 && (cg[1] - 3.0).abs() < 1e-5 && (cg[2] + 1.0).abs() < 1e-5, "{cg:?}");
        assert_eq!(s.cell_gradient(&s.cell([2.0, 3.0, 4.0])), [2.0, 3.0, -1.0]);
        // The interior fast path agrees with the general one on a non-linear field.
        let dims = [6, 7, 8];
        let wavy: Vec<f32> = (0..6 * 7 * 8).map(|n| ((n * 37 % 11) as f32).sin() * 3.0 + (n % 5) as f32).collect();
        let s2 = Sampler::new(&wavy, dims);
        let c = s2.cell([2.3, 3.7, 4.1]);
        let fast = s2.cell_gradient(&c);
        let w = trilinear_weights(c.frac);
        let mut slow = [0f32; 3];
        for (corner, &wc) in w.iter().enumerate() {
            let ijk = [c.base[0] + (corner & 1), c.base[1] + ((corner >> 1) & 1), c.base[2] + ((corner >> 2) & 1)];
            let g = s2.voxel_gradient(ijk);
            for a in 0..3 {
                slow[a] += wc * g[a];
            }
        }
        for a in 0..3 {
            assert!((fast[a] - slow[a]).abs() < 1e-5, "{fast:?} vs {slow:?}");
        }
        assert!((g[0] - 2.0).abs() < 1e-5 && (g[1] - 3.0).abs() < 1e-5 && (g[2] + 1.0).abs() < 1e-5);
        // The far faces are inside the grid (no out-of-bounds read) and exact.
        assert!((s.trilinear([2.0, 3.0, 4.0]) - (4.0 + 9.0 - 4.0)).abs() < 1e-5);
    }
}
