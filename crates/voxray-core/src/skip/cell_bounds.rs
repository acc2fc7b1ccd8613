//! Bounds of the samples of small groups of cells, for MIP and MinIP.
//!
//! A linear MIP sample is passed over when none of its cell's 8 corners beats the running
//! maximum (the interpolant lies between them), but finding that out takes the 8 corner reads the
//! sample itself would. In the bench scenes most of the MIP batches that reach the sample loop
//! (in blocks the block walk could not pass over) have no lane that could beat it (measured, see
//! docs/performance.md). A
//! [`CellBounds`] answers for a whole batch with one byte read per lane: the largest (MIP) or
//! smallest (MinIP) voxel of each group of 2x2x2 cells, quantised outward to 8 bits so that the
//! grid costs an eighth of a byte per voxel. Only a batch in which no lane's bound beats the running
//! extreme is passed over, and then every lane's corners would have failed the per-sample test
//! too, so the image keeps its bits. The near grids of the coarse scan ([`NearGrid`], one per
//! octant of ray directions) add a sixteenth of a byte per voxel (8 floats per 8³ cells).

use crate::sample::Sampler;
use crate::skip::beats;
use crate::voxel::{fold_windows, Voxel, BATCH};

/// Cells per group edge.
pub const CELL_GROUP: usize = 2;

/// A quantised bound: a byte. Timer-sampled profiles (`perf record -e cpu-clock`) put the
/// largest share of the CT MIP's time on waiting for the gather of the bounds; with half the
/// bytes (the CT's bounds take 1.1 MiB, within a core's 2 MiB L2) the MIP scenes ran x1.03-1.23
/// faster. 255 levels are still finer than the MIP guess margin (1/64 of the range).
pub type Quantum = u8;

/// Entries after the last bound, so that the AVX2 check's 4-byte read of it stays in the array.
pub const PADDING: usize = 3;

/// Per group of [`CELL_GROUP`]³ cells, a bound of its voxels: the largest, rounded up
/// (`maximum`), or the smallest, rounded down, as `lo + q * step` with a [`Quantum`] `q`.
///
/// Cell `b` along an axis (the one [`crate::volume::Sampler::cell`] gives, `b <= max_base`)
/// belongs to group `b / 2`, which holds the voxels `2g ..= 2g + 2` (clamped to the grid).
#[derive(Clone, Debug, PartialEq)]
pub struct CellBounds {
    /// Upper bounds (MIP) or lower bounds (MinIP).
    pub maximum: bool,
    /// Groups along (i, j, k).
    pub groups: [usize; 3],
    /// The quantised bounds, i fastest, and [`PADDING`] more entries: the AVX2 check reads each
    /// bound as the low byte of a 4-byte word.
    pub q: Vec<Quantum>,
    pub lo: f32,
    pub step: f32,
    /// Per octant of ray directions (see [`CellBounds::near_for`]) and [`NearGrid`] block: the
    /// bound of every group a segment from the block reaches (the largest of their bounds for
    /// MIP, the smallest for MinIP), decoded.
    pub near: [NearGrid; 8],
}

/// Cells per edge of a [`NearGrid`] block.
pub const NEAR_BLOCK: usize = 8;

/// Samples per segment of the coarse scans: a batch's lanes test the first samples of
/// consecutive segments of this many against a [`NearGrid`] (see [`NearGrid`]).
pub const SEGMENT: usize = 8;

/// The largest per-axis index-space step for which a [`NearGrid`] block covers a whole segment:
/// `(SEGMENT - 1)` steps move a cell base by at most `NEAR_BLOCK` (rounding included).
pub const NEAR_MAX_STEP: f64 = 1.125;

/// A value per block of [`NEAR_BLOCK`]³ cells (cells `8b ..= 8b + 7` along each axis) that holds
/// for every group of cells a segment starting in the block can reach, for rays going one way
/// along each axis (one grid per octant of directions, see [`CellBounds::near_for`]). A ray
/// whose index-space step is at most [`NEAR_MAX_STEP`] per axis keeps the [`SEGMENT`] samples
/// that start with a sample in block `b` inside cells `8b ..= 8b + 15` along an axis it goes up
/// (`dp >= 0`), and inside cells `8b - 8 ..= 8b + 7` along an axis it goes down: groups
/// `4b ..= 4b + 7` or `4b - 4 ..= 4b + 3`. So one read decides a segment: MIP's coarse scan (can
/// any group near beat the running maximum?) reads 64 samples' worth per batch of reads where a
/// batch of the fine tests reads 8.
///
/// Sample positions are `base + k * dp` in `f64`, rounded to `f32` (monotonic in `k` at every
/// rounding step), and cell bases are floors clamped to the grid (monotonic too), so a segment
/// never steps back against its direction, not even by a rounding error.
///
/// One grid for all directions (cells `8b - 8 ..= 8b + 15`) covered a 24³-cell window where a
/// segment reaches into a 16³ one; an octant's own grid passes fewer of the scanned segments
/// (measured, see docs/performance.md).
#[derive(Clone, Debug, PartialEq)]
pub struct NearGrid {
    /// Blocks along (i, j, k).
    pub blocks: [usize; 3],
    /// Per block, i fastest.
    pub values: Vec<f32>,
}

/// The groups a segment from block `b` reaches along an axis of `n` groups, going down
/// (`backward`) or up.
pub fn near_window(b: usize, n: usize, backward: bool) -> std::ops::Range<usize> {
    const { assert!(NEAR_BLOCK == 4 * CELL_GROUP) };
    if backward {
        (4 * b).saturating_sub(4)..(4 * b + 4).min(n)
    } else {
        4 * b..(4 * b + 8).min(n)
    }
}

impl NearGrid {
    /// The grids of the 8 octants over a grid of `groups` groups of cells (octant bit `a` set:
    /// going down along axis `a`), each block folding (`fold`) `group(n)` of the groups in its
    /// window (group `n`, i fastest). Separable passes of a window of 8 groups along each axis,
    /// layer by layer of groups along k: each layer is folded along i and j (the 4 ways of
    /// going along them) as the blocks along k need it, and kept only while a window along k
    /// holds it, so that besides the grids themselves the build holds a few layers, not a copy
    /// of the groups (which, for a volume of a GiB, was more than the volume itself).
    pub fn build_octants(groups: [usize; 3], group: impl Fn(usize) -> f32, fold: impl Fn(f32, f32) -> f32) -> [Self; 8] {
        let blocks = groups.map(|g| (g - 1) / 4 + 1);
        let [gx, gy, gz] = groups;
        let [bx, by, bz] = blocks;
        // One axis's pass over a line of `n` groups (`at(g)`): the fold of each block's window.
        let line = |n: usize, b: usize, backward: bool, at: &dyn Fn(usize) -> f32| -> f32 {
            let mut w = near_window(b, n, backward);
            let first = at(w.next().expect("a window holds a group"));
            w.fold(first, |acc, g| fold(acc, at(g)))
        };
        // Layer `gk` folded along i, then j, for the 4 ways (octant & 3): [way][bj * bx + bi].
        let layer = |gk: usize| -> [Vec<f32>; 4] {
            let along_i = [false, true].map(|down| {
                let mut out = Vec::with_capacity(bx * gy);
                for gj in 0..gy {
                    let row = (gk * gy + gj) * gx;
                    out.extend((0..bx).map(|bi| line(gx, bi, down, &|gi| group(row + gi))));
                }
                out
            });
            std::array::from_fn(|way| {
                let v = &along_i[way & 1];
                let mut out = Vec::with_capacity(bx * by);
                for bj in 0..by {
                    out.extend((0..bx).map(|bi| line(gy, bj, way & 2 != 0, &|gj| v[gj * bx + bi])));
                }
                out
            })
        };
        let mut values: [Vec<f32>; 8] = std::array::from_fn(|_| Vec::with_capacity(bx * by * bz));
        // The folded layers `first..first + kept.len()`.
        let mut kept: std::collections::VecDeque<[Vec<f32>; 4]> = std::collections::VecDeque::new();
        let mut first = 0;
        for b in 0..bz {
            // Both windows of block b (down and up along k) lie in layers 4b - 4 .. 4b + 8.
            let (lo, hi) = ((4 * b).saturating_sub(4), (4 * b + 8).min(gz));
            while first < lo {
                if kept.pop_front().is_none() {
                    first = lo;
                    break;
                }
                first += 1;
            }
            while first + kept.len() < hi {
                kept.push_back(layer(first + kept.len()));
            }
            for (octant, out) in values.iter_mut().enumerate() {
                let way = octant & 3;
                for n in 0..bx * by {
                    out.push(line(gz, b, octant & 4 != 0, &|gk| kept[gk - first][way][n]));
                }
            }
        }
        values.map(|values| NearGrid { blocks, values })
    }

    /// The entry of the block that holds cell `base`.
    #[inline(always)]
    pub fn at(&self, base: [usize; 3]) -> f32 {
        let b = base.map(|c| c / NEAR_BLOCK);
        self.values[(b[2] * self.blocks[1] + b[1]) * self.blocks[0] + b[0]]
    }
}

impl CellBounds {
    /// Groups along each axis of a grid of `dims` voxels.
    pub fn groups_for(dims: [usize; 3]) -> [usize; 3] {
        dims.map(|n| n.saturating_sub(2) / CELL_GROUP + 1)
    }

    /// The bounds of `data` (`dims` voxels, finite values from `lo` to `hi` as `f32`): each
    /// layer of groups' extremes from [`fold_groups`], quantised as it comes.
    pub fn build<T: Voxel>(data: &[T], dims: [usize; 3], maximum: bool, (lo, hi): (f32, f32)) -> Self {
        let step = quantum(lo, hi);
        let quant = Quantiser { lo, step, maximum };
        let groups = Self::groups_for(dims);
        let [gx, gy, gz] = groups;
        let mut q = vec![0 as Quantum; gx * gy * gz + PADDING];
        // The groups' extremes in the voxels' type, then as f32: the conversion is monotonic, so
        // it gives the extremes of the converted voxels.
        let mut layer = vec![0f32; gx * gy];
        fold_groups(
            data,
            dims,
            |_| true,
            |gk, lo, hi| {
                for (l, &v) in layer.iter_mut().zip(if maximum { hi } else { lo }) {
                    *l = v.to_f32();
                }
                quant.layer(&layer, &mut q[gk * gx * gy..(gk + 1) * gx * gy]);
            },
        );
        // decode() is monotonic, so the fold of the decoded bounds is the decoded fold.
        let near = NearGrid::build_octants(groups, |g| decode(lo, step, q[g]), |a, b| if maximum { a.max(b) } else { a.min(b) });
        CellBounds { maximum, groups, q, lo, step, near }
    }

    /// The near grid for segments whose index-space step is `dp`: octant bit `a` is the sign bit
    /// of `dp[a]` (either grid holds for a zero step).
    #[inline(always)]
    pub fn near_for(&self, dp: &[f64; 3]) -> &NearGrid {
        let octant = usize::from(dp[0].is_sign_negative())
            | usize::from(dp[1].is_sign_negative()) << 1
            | usize::from(dp[2].is_sign_negative()) << 2;
        &self.near[octant]
    }

    /// The bound of the group holding cell `base`, as the AVX2 check computes it.
    #[inline(always)]
    pub fn bound(&self, base: [usize; 3]) -> f32 {
        decode(self.lo, self.step, self.q[self.group_of(base)])
    }

    /// Prefetches the bound of the group holding cell `base` (see [`crate::simd::prefetch`]).
    #[inline(always)]
    pub fn prefetch(&self, base: [usize; 3]) {
        crate::simd::prefetch(self.q.as_ptr().wrapping_add(self.group_of(base)));
    }

    #[inline(always)]
    fn group_of(&self, base: [usize; 3]) -> usize {
        let [gx, gy, _] = self.groups;
        base[0] / CELL_GROUP + gx * (base[1] / CELL_GROUP + gy * (base[2] / CELL_GROUP))
    }
}

/// The value of a quantised bound. The AVX2 check computes it with the same two operations.
#[inline(always)]
pub fn decode(lo: f32, step: f32, q: Quantum) -> f32 {
    lo + f32::from(q) * step
}

/// Per layer `gk` of cell groups (group `g` along an axis of `n` voxels holds voxels `2g ..=
/// 2g + 2`, clamped), the minimum and the maximum of each group's voxels, `[gj][gi]`, in the
/// voxels' own type, handed to `visit(gk, lo, hi)`; a layer with `wanted(gk)` false is passed
/// over unread ([`fold_windows`], whose windows are the groups).
pub fn fold_groups<T: Voxel>(data: &[T], dims: [usize; 3], wanted: impl Fn(usize) -> bool, visit: impl FnMut(usize, &[T], &[T])) {
    let group = |axis: usize, g: usize| 2 * g..=(2 * g + 2).min(dims[axis] - 1);
    fold_windows::<T, { CELL_GROUP + 1 }>(data, dims, CellBounds::groups_for(dims), group, wanted, visit);
}

/// The smallest step with `decode(lo, step, Quantum::MAX) >= hi`, so that every value of
/// `[lo, hi]` has an upper bound (0 where `lo == hi`: every bound is `lo`).
fn quantum(lo: f32, hi: f32) -> f32 {
    if hi <= lo {
        return 0.0;
    }
    let mut step = ((f64::from(hi) - f64::from(lo)) / f64::from(Quantum::MAX)) as f32;
    while decode(lo, step, Quantum::MAX) < hi {
        step = step.next_up();
    }
    step
}

/// Rounds values to their quantised bounds.
struct Quantiser {
    lo: f32,
    step: f32,
    maximum: bool,
}

impl Quantiser {
    fn layer(&self, values: &[f32], out: &mut [Quantum]) {
        for (o, &v) in out.iter_mut().zip(values) {
            *o = self.bound(v);
        }
    }

    /// The smallest `q` whose value is at least `v` (`maximum`), else the largest whose value is
    /// at most `v`. `v` lies in `[lo, hi]`; `decode` is monotonic in `q`, so a first guess from
    /// the division is moved to the exact answer in a step or two.
    fn bound(&self, v: f32) -> Quantum {
        if self.step == 0.0 {
            return 0;
        }
        let at = |q: Quantum| decode(self.lo, self.step, q);
        let guess = ((f64::from(v) - f64::from(self.lo)) / f64::from(self.step)).clamp(0.0, f64::from(Quantum::MAX));
        if self.maximum {
            let mut q = guess.ceil() as Quantum;
            while q > 0 && at(q - 1) >= v {
                q -= 1;
            }
            while at(q) < v {
                q += 1;
            }
            q
        } else {
            let mut q = guess.floor() as Quantum;
            while q < Quantum::MAX && at(q + 1) <= v {
                q += 1;
            }
            while at(q) > v {
                q -= 1;
            }
            q
        }
    }
}

impl<T: Voxel> Sampler<'_, T> {
    /// Whether any of the first `n` lanes' cells (the ones [`Sampler::cells`] finds for `p`) lies
    /// in a group whose bound beats `best`: above it for MIP bounds, below it for MinIP. When
    /// not, no corner of any of them beats `best` either. `avx2`: with AVX2 (only where
    /// [`crate::simd::has_avx2`]).
    ///
    /// # Panics
    /// If a cell's group lies outside `bounds` (the bounds of another grid; in debug builds, any
    /// bounds of another grid).
    #[inline(always)]
    pub fn cells_may_beat(&self, bounds: &CellBounds, p: &[[f32; BATCH]; 3], best: f32, n: usize, avx2: bool) -> bool {
        debug_assert!(n <= BATCH);
        self.cells_beating_each(bounds, p, &[best; BATCH], avx2) & ((1u32 << n) - 1) != 0
    }

    /// The lanes (bit `l`: lane `l`) whose cell's group bound beats that lane's own `best`
    /// (above it for MIP bounds, below for MinIP): [`Sampler::cells_may_beat`] with a running
    /// extreme per lane, for a packet of rays, one sample each.
    ///
    /// # Panics
    /// If a cell's group lies outside `bounds` (the bounds of another grid; in debug builds, any
    /// bounds of another grid).
    #[inline(always)]
    pub fn cells_beating_each(&self, bounds: &CellBounds, p: &[[f32; BATCH]; 3], best: &[f32; BATCH], avx2: bool) -> u32 {
        // Checked per batch in debug builds only: the kernel checks its indices, and the portable
        // loop's reads are bounds-checked.
        debug_assert_eq!(bounds.groups, CellBounds::groups_for(self.dims), "cell bounds of another grid");
        #[cfg(target_arch = "x86_64")]
        if avx2 && bounds.q.len() < i32::MAX as usize {
            debug_assert!(crate::simd::has_avx2());
            // SAFETY: callers pass `avx2` only where the CPU has it; the groups were checked
            // just above, the length here, and the kernel checks its indices.
            #[allow(unsafe_code)]
            return unsafe { super::avx2::cells_beating_each(&self.geometry, bounds, p, best) };
        }
        let _ = avx2;
        (0..BATCH).fold(0, |mask, l| mask | u32::from(beats(bounds.bound(self.cell_base(p, l)), best[l], bounds.maximum)) << l)
    }

    /// The lanes (bit `l`: lane `l`) whose cell (the one [`Sampler::cells`] finds for `p`) lies
    /// in a block of `near` whose bound beats `best` (above it for MIP bounds, `maximum`; below
    /// for MinIP).
    ///
    /// # Panics
    /// If a cell's block lies outside `near` (the grid of another volume).
    #[inline(always)]
    pub fn near_may_beat(&self, near: &NearGrid, p: &[[f32; BATCH]; 3], best: f32, maximum: bool, avx2: bool) -> u32 {
        self.near_beating_each(near, p, &[best; BATCH], maximum, avx2)
    }

    /// [`Sampler::near_may_beat`] with a running extreme per lane (`best[l]`), for a packet of
    /// rays.
    #[inline(always)]
    pub fn near_beating_each(
        &self,
        near: &NearGrid,
        p: &[[f32; BATCH]; 3],
        best: &[f32; BATCH],
        maximum: bool,
        avx2: bool,
    ) -> u32 {
        #[cfg(target_arch = "x86_64")]
        if avx2 && near.values.len() < i32::MAX as usize {
            debug_assert!(crate::simd::has_avx2());
            // SAFETY: callers pass `avx2` only where the CPU has it; the length was checked
            // here, and the kernel checks its indices.
            #[allow(unsafe_code)]
            return unsafe { super::avx2::near_beating_each(&self.geometry, near, p, best, maximum) };
        }
        let _ = avx2;
        (0..BATCH).fold(0, |mask, l| mask | u32::from(beats(near.at(self.cell_base(p, l)), best[l], maximum)) << l)
    }
}

#[cfg(test)]
mod tests {
    use crate::voxel::Voxel;

    use super::*;
    /// A small deterministic volume of `f32` values over a wide range, with a spike.
    fn volume(dims: [usize; 3]) -> Vec<f32> {
        let mut x = 12345u32;
        (0..dims[0] * dims[1] * dims[2])
            .map(|i| {
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
                if i == 17 {
                    1.0e4
                } else {
                    ((x >> 8) % 20_000) as f32 * 0.37 - 1500.0
                }
            })
            .collect()
    }

    /// `fold_groups` gives each group's exact minimum and maximum, in the voxels' type, for
    /// every layer asked for and no other, on odd, even and one-voxel axes.
    #[test]
    fn fold_groups_matches_brute_force() {
        fn check<T: Voxel + std::fmt::Debug>(dims: [usize; 3], value: impl Fn(usize) -> T) {
            let data: Vec<T> = (0..dims.iter().product::<usize>()).map(value).collect();
            let [gx, gy, gz] = CellBounds::groups_for(dims);
            let mut visited = vec![];
            fold_groups(
                &data,
                dims,
                |gk| gk % 3 != 1,
                |gk, lo, hi| {
                    visited.push(gk);
                    assert_eq!((lo.len(), hi.len()), (gx * gy, gx * gy));
                    for gj in 0..gy {
                        for gi in 0..gx {
                            let g = [gi, gj, gk];
                            let range = |a: usize| (2 * g[a])..=(2 * g[a] + 2).min(dims[a] - 1);
                            let mut voxels = vec![];
                            for k in range(2) {
                                for j in range(1) {
                                    for i in range(0) {
                                        voxels.push(data[i + dims[0] * (j + dims[1] * k)]);
                                    }
                                }
                            }
                            let min = voxels.iter().copied().fold(voxels[0], |m, v| if v < m { v } else { m });
                            let max = voxels.iter().copied().fold(voxels[0], |m, v| if v > m { v } else { m });
                            assert_eq!((lo[gj * gx + gi], hi[gj * gx + gi]), (min, max), "{} {dims:?} {g:?}", T::NAME);
                        }
                    }
                },
            );
            assert_eq!(visited, (0..gz).filter(|gk| gk % 3 != 1).collect::<Vec<_>>());
        }
        for dims in [[7, 6, 5], [2, 9, 4], [1, 5, 3], [8, 1, 1], [1, 1, 1], [33, 10, 12]] {
            let mix = |i: usize| (i.wrapping_mul(2_654_435_761) >> 7) % 1000;
            check(dims, |i| mix(i) as f32 * 0.37 - 150.0);
            check(dims, |i| (mix(i) % 256) as u8);
            check(dims, |i| mix(i) as i16 - 500);
        }
    }

    /// Every group's bound against its voxels, from a brute-force fold: the bound holds (at or
    /// above every voxel for MIP, at or below for MinIP), and it is within one quantum of the
    /// extreme (so the grid does prune).
    #[test]
    fn bounds_hold_and_are_tight() {
        for dims in [[7, 6, 5], [2, 9, 4], [1, 5, 3], [8, 1, 1], [1, 1, 1]] {
            let data = volume(dims);
            for maximum in [true, false] {
                let range = data.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
                let b = CellBounds::build(&data, dims, maximum, range);
                assert_eq!(b.groups, CellBounds::groups_for(dims));
                assert_eq!(b.q.len(), b.groups.iter().product::<usize>() + PADDING);
                for gk in 0..b.groups[2] {
                    for gj in 0..b.groups[1] {
                        for gi in 0..b.groups[0] {
                            let g = [gi, gj, gk];
                            let range = |a: usize| (2 * g[a])..=(2 * g[a] + 2).min(dims[a] - 1);
                            let mut extreme = if maximum { f32::NEG_INFINITY } else { f32::INFINITY };
                            for k in range(2) {
                                for j in range(1) {
                                    for i in range(0) {
                                        let v = data[i + dims[0] * (j + dims[1] * k)];
                                        extreme = if maximum { extreme.max(v) } else { extreme.min(v) };
                                    }
                                }
                            }
                            let bound = b.bound([2 * gi, 2 * gj, 2 * gk]);
                            assert_eq!(bound, b.bound([(2 * gi + 1).min(dims[0].saturating_sub(2)), 2 * gj, 2 * gk]));
                            if maximum {
                                assert!(
                                    bound >= extreme && bound - extreme <= b.step * 1.01,
                                    "{dims:?} {g:?}: {bound} vs {extreme}"
                                );
                            } else {
                                assert!(
                                    bound <= extreme && extreme - bound <= b.step * 1.01,
                                    "{dims:?} {g:?}: {bound} vs {extreme}"
                                );
                            }
                        }
                    }
                }
            }
        }
    }

    /// `Sampler::cells_may_beat`, AVX2 and portable, on batches of positions in and around the
    /// grid (clamped the way the cells are): both give the same answer, and where it is "no",
    /// no corner of any of the lanes' cells beats the running extreme. Both answers occur.
    #[test]
    fn batch_check_is_exact_on_both_paths() {
        use crate::sample::Sampler;
        use crate::voxel::BATCH;
        let dims = [9, 7, 6];
        let data = volume(dims);
        let range = data.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        let mut sampler = Sampler::new(&data, dims);
        sampler.use_gathers(true);
        let mut unit = crate::test_rng::units_f32(7);
        for maximum in [true, false] {
            let bounds = CellBounds::build(&data, dims, maximum, range);
            let mut answers = [0usize; 2];
            for _ in 0..4000 {
                let p: [[f32; BATCH]; 3] =
                    std::array::from_fn(|a| std::array::from_fn(|_| unit() * (dims[a] as f32 + 2.0) - 1.0));
                let n = 1 + (unit() * (BATCH as f32 - 0.01)) as usize;
                // Half the time a uniform value, half the time near the batch's own corner
                // extreme (within two quanta either way), where the decision is tight.
                let best = if unit() < 0.5 {
                    range.0 + unit() * (range.1 - range.0)
                } else {
                    let cells = sampler.cells(&p);
                    let all = (0..n).flat_map(|l| (0..8).map(move |c| cells.values[c][l]));
                    let e = if maximum { all.fold(f32::NEG_INFINITY, f32::max) } else { all.fold(f32::INFINITY, f32::min) };
                    e + (unit() * 4.0 - 2.0) * bounds.step
                };
                let portable = sampler.cells_may_beat(&bounds, &p, best, n, false);
                let fast = sampler.cells_may_beat(&bounds, &p, best, n, crate::simd::has_avx2());
                assert_eq!(portable, fast, "{p:?} best {best} n {n}");
                // A running extreme per lane (a packet of rays): the same lanes on both paths.
                let each: [f32; BATCH] = std::array::from_fn(|_| best + (unit() * 4.0 - 2.0) * bounds.step);
                let portable_each = sampler.cells_beating_each(&bounds, &p, &each, false);
                assert_eq!(
                    portable_each,
                    sampler.cells_beating_each(&bounds, &p, &each, crate::simd::has_avx2()),
                    "{p:?} {each:?}"
                );
                answers[usize::from(portable)] += 1;
                if !portable {
                    let cells = sampler.cells(&p);
                    for l in 0..n {
                        let corners = (0..8).map(|c| cells.values[c][l]);
                        assert!(corners.clone().all(|c| if maximum { c <= best } else { c >= best }), "lane {l} of {p:?}");
                    }
                }
            }
            assert!(answers.iter().all(|&a| a > 100), "{answers:?}");
        }
    }

    /// The near grids of the bounds: each octant's block value is exactly the fold of the
    /// groups' bounds in its window (brute force, windows written out here), and a segment of
    /// `SEGMENT` samples with an index-space step of up to `NEAR_MAX_STEP` per axis, from a start
    /// in the block, only reads cells whose groups lie in the window of its direction's octant,
    /// on random rays, with starts on cell edges too, steps at the limit and zero steps of
    /// either sign. `Sampler::near_may_beat` gives the same lanes with AVX2 and without.
    #[test]
    fn near_grid_covers_its_segments() {
        use crate::sample::Sampler;
        use crate::voxel::BATCH;
        let mut unit = crate::test_rng::units_f64(3);
        // Groups 4b ..= 4b + 7 going up, 4b - 4 ..= 4b + 3 going down.
        let window = |nb: usize, n: usize, down: bool| {
            if down {
                (4 * nb).saturating_sub(4)..(4 * nb + 4).min(n)
            } else {
                4 * nb..(4 * nb + 8).min(n)
            }
        };
        for dims in [[40, 29, 21], [3, 50, 1], [1, 1, 1], [18, 2, 35]] {
            let data = volume(dims);
            let range = data.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
            let mut sampler = Sampler::new(&data, dims);
            sampler.use_gathers(true);
            for maximum in [true, false] {
                let b = CellBounds::build(&data, dims, maximum, range);
                let [gx, gy, gz] = b.groups;
                for (octant, near) in b.near.iter().enumerate() {
                    let down = |a: usize| octant >> a & 1 == 1;
                    assert_eq!(near.blocks, b.groups.map(|g| (g - 1) / 4 + 1));
                    for (n, &value) in near.values.iter().enumerate() {
                        let nb = [n % near.blocks[0], n / near.blocks[0] % near.blocks[1], n / (near.blocks[0] * near.blocks[1])];
                        let mut fold = if maximum { f32::NEG_INFINITY } else { f32::INFINITY };
                        for k in window(nb[2], gz, down(2)) {
                            for j in window(nb[1], gy, down(1)) {
                                for i in window(nb[0], gx, down(0)) {
                                    let v = decode(b.lo, b.step, b.q[(k * gy + j) * gx + i]);
                                    fold = if maximum { fold.max(v) } else { fold.min(v) };
                                }
                            }
                        }
                        assert_eq!(value, fold, "{dims:?} octant {octant} block {nb:?}");
                    }
                }
                for _ in 0..4000 {
                    // A start anywhere in and around the grid (on a cell edge one time in four)
                    // and a step of up to the limit per axis (at the limit one time in four,
                    // zero one time in ten).
                    let start: [f64; 3] = std::array::from_fn(|a| {
                        let p = unit() * (dims[a] as f64 + 2.0) - 1.0;
                        if unit() < 0.25 {
                            p.round() - 1e-7
                        } else {
                            p
                        }
                    });
                    let dp: [f64; 3] = std::array::from_fn(|_| {
                        let u = unit();
                        let d = if u < 0.1 {
                            0.0
                        } else if u < 0.35 {
                            NEAR_MAX_STEP
                        } else {
                            unit() * NEAR_MAX_STEP
                        };
                        if unit() < 0.5 {
                            -d
                        } else {
                            d
                        }
                    });
                    let near = b.near_for(&dp);
                    let p: [[f32; BATCH]; 3] =
                        std::array::from_fn(|a| std::array::from_fn(|l| (start[a] + l as f64 * dp[a]) as f32));
                    let cells = sampler.cells(&p);
                    let nb: [usize; 3] = std::array::from_fn(|a| cells.base[a][0] as usize / NEAR_BLOCK);
                    for l in 1..SEGMENT {
                        for (a, &n) in [gx, gy, gz].iter().enumerate() {
                            let g = cells.base[a][l] as usize / CELL_GROUP;
                            let down = dp[a].is_sign_negative();
                            assert!(
                                window(nb[a], n, down).contains(&g),
                                "{dims:?} start {start:?} step {dp:?}: lane {l} axis {a}"
                            );
                        }
                        let base = std::array::from_fn(|a| cells.base[a][l] as usize);
                        let (bound, value) = (b.bound(base), near.at(std::array::from_fn(|a| cells.base[a][0] as usize)));
                        assert!(if maximum { bound <= value } else { bound >= value });
                    }
                    let best = range.0 + unit() as f32 * (range.1 - range.0);
                    let portable = sampler.near_may_beat(near, &p, best, maximum, false);
                    assert_eq!(portable, sampler.near_may_beat(near, &p, best, maximum, crate::simd::has_avx2()));
                    let each: [f32; BATCH] = std::array::from_fn(|_| range.0 + unit() as f32 * (range.1 - range.0));
                    let portable_each = sampler.near_beating_each(near, &p, &each, maximum, false);
                    assert_eq!(portable_each, sampler.near_beating_each(near, &p, &each, maximum, crate::simd::has_avx2()));
                }
            }
        }
    }

    /// The quantiser's edge cases: a constant volume, the range's ends, and a range whose ends
    /// are far apart in magnitude.
    #[test]
    fn quantiser_edges() {
        let b = CellBounds::build(&[3.5f32; 8], [2, 2, 2], true, (3.5, 3.5));
        assert_eq!((b.step, b.bound([0, 0, 0])), (0.0, 3.5));
        for (lo, hi) in [(-1.0e30f32, 1.0e30f32), (0.0, 1.0), (-3.0, 1.0e-7), (1.0, 1.0 + 1.0e-6)] {
            let step = quantum(lo, hi);
            assert!(decode(lo, step, Quantum::MAX) >= hi);
            for v in [lo, hi, lo + (hi - lo) / 3.0, hi - (hi - lo) / 7.0] {
                let up = Quantiser { lo, step, maximum: true }.bound(v);
                let down = Quantiser { lo, step, maximum: false }.bound(v);
                assert!(decode(lo, step, up) >= v && (up == 0 || decode(lo, step, up - 1) < v));
                assert!(decode(lo, step, down) <= v && (down == Quantum::MAX || decode(lo, step, down + 1) > v));
            }
        }
    }
}
