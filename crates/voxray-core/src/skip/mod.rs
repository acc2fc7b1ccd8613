//! Empty-space skipping: a coarse grid of per-block value ranges, built once per volume and
//! re-classified cheaply (one table query per block) whenever the transfer function changes.
//!
//! Block `b` along an axis stands for the sample positions `[8b, 8b + 8)` in index space; its range
//! covers the voxels `8b - 1 ..= 8b + 9`. A sample in the block interpolates (trilinear or nearest,
//! interpolate- or classify-first) from voxels `8b ..= 8b + 8`; the extra voxel on each side
//! keeps that true for a sample that rounding puts a hair outside the block. So a block whose
//! whole range classifies to zero opacity can be skipped without changing a single bit.
//!
//! Long because: the block grid, the two caches kept with it, the block walk and the start depths
//! are one structure read together; more than a third of the file is their tests.

pub mod avx2;
pub mod cell_bounds;
pub mod drawn;

use crate::camera::RayGenerator;
use crate::math::{self, Mat4};
use crate::sample::Sampler;
use crate::transfer::{ScalarLut, VisibilityKey};
use crate::voxel::{fold_windows, Voxel, BATCH};

pub use cell_bounds::{CellBounds, NearGrid};
pub use drawn::DrawnGroups;

use std::sync::{Arc, Mutex, OnceLock};

/// Voxels per block edge.
pub const BLOCK: usize = 8;

/// Voxels per block edge of the finer grid that composite rays walk (see [`MinMaxGrid::fine`]).
pub const FINE_BLOCK: usize = 4;

/// Min and max voxel value of every block.
#[derive(Clone, Debug, PartialEq)]
pub struct MinMaxGrid {
    /// Voxels per block edge ([`BLOCK`], or [`FINE_BLOCK`] for a `fine` grid).
    pub block: usize,
    /// Blocks along (i, j, k).
    pub blocks: [usize; 3],
    /// `[min, max]` per block, i fastest.
    pub ranges: Vec<[f32; 2]>,
    /// The same ranges over [`FINE_BLOCK`]³ blocks (built with the grid; `None` for the fine grid
    /// itself). Composite rays skip on these: a finer grid leaves out more transparent samples
    /// in the drawn regions, while MIP, whose blocks are decided as the ray reaches them, walks
    /// the coarse grid (fewer steps).
    pub fine: Option<Box<MinMaxGrid>>,
    /// What the last few transfer functions draw of this grid (see [`MinMaxGrid::visibility`]).
    pub visibility_cache: VisibilityCache,
    /// The MIP and MinIP sample bounds of the grid's volume (see [`MinMaxGrid::cell_bounds`]).
    pub cell_bounds: CellBoundsCache,
}

/// Which blocks of a [`MinMaxGrid`] (and of its fine grid) one transfer function may draw.
#[derive(Debug, PartialEq)]
pub struct Visibility {
    /// Per block of the grid.
    pub coarse: Vec<bool>,
    /// Per block of [`MinMaxGrid::finest`].
    pub fine: Vec<bool>,
    /// The index-space box of the drawn fine blocks (empty, lo > hi, when none is drawn).
    pub fine_bounds: [[f64; 3]; 2],
    /// The same question per group of cells, built from the voxels on first use (see
    /// [`Visibility::drawn_groups`]).
    groups: OnceLock<DrawnGroups>,
}

impl Visibility {
    pub fn new(coarse: Vec<bool>, fine: Vec<bool>, fine_bounds: [[f64; 3]; 2]) -> Self {
        Visibility { coarse, fine, fine_bounds, groups: OnceLock::new() }
    }

    /// [`DrawnGroups`] for this visibility's table, built the first time a render asks (from
    /// `data`, the volume of `grid`, which must be the grid this was classified on) and kept
    /// with it. `lut` is the table, or any with the same [`ScalarLut::visibility_key`]: the
    /// answers are the same.
    pub fn drawn_groups<T: Voxel>(&self, grid: &MinMaxGrid, lut: &ScalarLut, data: &[T], dims: [usize; 3]) -> &DrawnGroups {
        self.groups.get_or_init(|| DrawnGroups::build(&self.fine, grid.finest().blocks, lut, data, dims))
    }

    /// The [`DrawnGroups`], if [`Visibility::drawn_groups`] has built them.
    pub fn built_groups(&self) -> Option<&DrawnGroups> {
        self.groups.get()
    }
}

/// The skip data of one volume kept between frames: its [`MinMaxGrid`] (which keeps the
/// visibility of recent tables and the cell bounds with it), built by the first frame that asks.
/// It lives beside the volume, held by whoever keeps the volume between frames (the Python
/// `Volume` does), and must only be handed to renders of that volume's voxels.
#[derive(Debug, Default)]
pub struct SkipCache(OnceLock<Arc<MinMaxGrid>>);

impl SkipCache {
    /// A cache holding `grid` (built from the voxels it will be used with).
    pub fn with_grid(grid: Arc<MinMaxGrid>) -> Self {
        SkipCache(OnceLock::from(grid))
    }

    /// The grid of `data` (dims `dims`), built on the first call.
    pub fn grid<T: Voxel>(&self, data: &[T], dims: [usize; 3]) -> Arc<MinMaxGrid> {
        self.0.get_or_init(|| Arc::new(MinMaxGrid::build(data, dims))).clone()
    }
}

/// The [`Visibility`] of the last [`VisibilityCache::SLOTS`] tables a grid was classified for, most
/// recent first. Classifying takes one table query per block (measured, see docs/performance.md): a
/// camera that moves under a fixed transfer function (or one whose changes keep every zero
/// opacity zero and every other non-zero) must not pay it each frame. A cache holds only derived
/// data: cloning a grid starts it empty, and it takes no part in comparisons.
#[derive(Default)]
pub struct VisibilityCache(Mutex<Vec<(VisibilityKey, Arc<Visibility>)>>);

impl VisibilityCache {
    /// Tables remembered per grid: a few volumes of a scene may share one grid, each with its own.
    pub const SLOTS: usize = 4;

    /// How many tables are remembered.
    pub fn len(&self) -> usize {
        self.slots().len()
    }

    /// Whether no table is remembered.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn slots(&self) -> std::sync::MutexGuard<'_, Vec<(VisibilityKey, Arc<Visibility>)>> {
        // A panic elsewhere while the lock was held leaves whole entries only: keep using them.
        self.0.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }
}

impl Clone for VisibilityCache {
    fn clone(&self) -> Self {
        VisibilityCache::default()
    }
}

impl PartialEq for VisibilityCache {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl std::fmt::Debug for VisibilityCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "VisibilityCache({} tables)", self.len())
    }
}

/// The [`CellBounds`] of a grid's volume, for MIP (`[0]`) and MinIP (`[1]`), each built the
/// first time a render asks for it and kept with the grid (an eighth of a byte per voxel each). Like
/// [`VisibilityCache`] it holds only derived data: a clone starts empty, and it takes no part in
/// comparisons.
#[derive(Default)]
pub struct CellBoundsCache([OnceLock<Arc<CellBounds>>; 2]);

impl Clone for CellBoundsCache {
    fn clone(&self) -> Self {
        CellBoundsCache::default()
    }
}

impl PartialEq for CellBoundsCache {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl std::fmt::Debug for CellBoundsCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "CellBoundsCache(max: {}, min: {})", self.0[0].get().is_some(), self.0[1].get().is_some())
    }
}

impl MinMaxGrid {
    /// The [`BLOCK`]³ grid of `data`, with its [`FINE_BLOCK`]³ grid: one pass over the voxels
    /// builds the fine ranges, and each coarse range is the union of its fine blocks' (a coarse
    /// block's voxels `8b - 1 ..= 8b + 9` are fine blocks `2b` and `2b + 1`'s `8b - 1 ..= 8b + 5`
    /// and `8b + 3 ..= 8b + 9`).
    pub fn build<T: Voxel>(data: &[T], dims: [usize; 3]) -> Self {
        let fine = Self::build_level(data, dims);
        let ratio = BLOCK / FINE_BLOCK;
        let blocks = dims.map(|n| (n - 1) / BLOCK + 1);
        let mut ranges = vec![[f32::INFINITY, f32::NEG_INFINITY]; blocks[0] * blocks[1] * blocks[2]];
        for (r, parent) in fine.ranges.iter().zip(coarse_parents(fine.blocks, blocks, ratio)) {
            let dst = &mut ranges[parent];
            *dst = [dst[0].min(r[0]), dst[1].max(r[1])];
        }
        MinMaxGrid {
            block: BLOCK,
            blocks,
            ranges,
            fine: Some(Box::new(fine)),
            visibility_cache: VisibilityCache::default(),
            cell_bounds: CellBoundsCache::default(),
        }
    }

    /// The MIP (`maximum`) or MinIP bounds of `data`, the volume this grid was built from: the
    /// kept ones, else built now (one pass over the voxels) and kept.
    pub fn cell_bounds<T: Voxel>(&self, data: &[T], dims: [usize; 3], maximum: bool) -> Arc<CellBounds> {
        let slot = &self.cell_bounds.0[usize::from(!maximum)];
        slot.get_or_init(|| {
            // The blocks' ranges cover every voxel: their union is the volume's range.
            let range = self.ranges.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), r| (lo.min(r[0]), hi.max(r[1])));
            Arc::new(CellBounds::build(data, dims, maximum, range))
        })
        .clone()
    }

    /// Which blocks `lut` may draw: the cached answer when a recent table drew the same values
    /// (`ScalarLut::same_visibility`, an exact test, so stale flags never hide a visible voxel),
    /// else classified now and remembered.
    pub fn visibility(&self, lut: &ScalarLut) -> Arc<Visibility> {
        {
            let mut slots = self.visibility_cache.slots();
            if let Some(i) = slots.iter().position(|(key, _)| lut.same_visibility(key)) {
                // Most recent first.
                let entry = slots.remove(i);
                let hit = entry.1.clone();
                slots.insert(0, entry);
                return hit;
            }
        }
        // Classified outside the lock: another thread may classify the same table meanwhile,
        // which costs time but gives the same flags.
        let coarse: Vec<bool> = self.ranges.iter().map(|r| lut.any_visible(r[0], r[1])).collect();
        let fine = self.fine_visible(&coarse, |r| lut.any_visible(r[0], r[1]));
        let fine_bounds = self.finest().bounds_of(&fine);
        let visibility = Arc::new(Visibility::new(coarse, fine, fine_bounds));
        let mut slots = self.visibility_cache.slots();
        slots.insert(0, (lut.visibility_key(), visibility.clone()));
        slots.truncate(VisibilityCache::SLOTS);
        visibility
    }

    /// Per block of [`MinMaxGrid::finest`]: `visible(range)`, given this grid's own blocks'
    /// `coarse_visible`. A fine block lies in its coarse block, so the fine blocks of a hidden
    /// coarse one are hidden without a query.
    pub fn fine_visible(&self, coarse_visible: &[bool], visible: impl Fn([f32; 2]) -> bool) -> Vec<bool> {
        let Some(fine) = self.fine.as_deref() else { return coarse_visible.to_vec() };
        let parents = coarse_parents(fine.blocks, self.blocks, self.block / fine.block);
        fine.ranges.iter().zip(parents).map(|(&r, parent)| coarse_visible[parent] && visible(r)).collect()
    }

    /// The grid of [`FINE_BLOCK`]³-voxel blocks, straight from the voxels.
    pub fn build_level<T: Voxel>(data: &[T], dims: [usize; 3]) -> Self {
        let block = FINE_BLOCK;
        let blocks = dims.map(|n| (n - 1) / block + 1);
        let mut ranges = Vec::with_capacity(blocks[0] * blocks[1] * blocks[2]);
        // Block b along an axis of n voxels covers voxels `block·b - 1 ..= block·b + block + 1`.
        let span = |axis: usize, b: usize| (b * block).saturating_sub(1)..=(b * block + block + 1).min(dims[axis] - 1);
        // A window spans `block + 3` voxels along i.
        fold_windows::<T, { FINE_BLOCK + 3 }>(
            data,
            dims,
            blocks,
            span,
            |_| true,
            |_, lo, hi| {
                ranges.extend(lo.iter().zip(hi).map(|(l, h)| [l.to_f32(), h.to_f32()]));
            },
        );
        MinMaxGrid {
            block,
            blocks,
            ranges,
            fine: None,
            visibility_cache: VisibilityCache::default(),
            cell_bounds: CellBoundsCache::default(),
        }
    }

    /// The grid composite rays walk: the fine one where there is one.
    pub fn finest(&self) -> &MinMaxGrid {
        self.fine.as_deref().unwrap_or(self)
    }

    /// The block holding the index-space position `p` (clamped into the grid).
    #[inline(always)]
    pub fn block_of(&self, p: [f64; 3]) -> [usize; 3] {
        // Blocks are 8 or 4 voxels: a shift, not a division (tens of cycles) per ray and axis.
        let b = |a: usize| div_block(p[a].max(0.0) as usize, self.block).min(self.blocks[a] - 1);
        [b(0), b(1), b(2)]
    }

    /// The index-space box `[lo, hi]` of the blocks marked in `selected` (one flag per block):
    /// every position outside it lies in an unmarked block. Empty (lo > hi) if none is marked.
    pub fn bounds_of(&self, selected: &[bool]) -> [[f64; 3]; 2] {
        let mut lo = [usize::MAX; 3];
        let mut hi = [0usize; 3];
        let mut n = 0;
        for bk in 0..self.blocks[2] {
            for bj in 0..self.blocks[1] {
                for bi in 0..self.blocks[0] {
                    if selected[n] {
                        for (a, b) in [bi, bj, bk].into_iter().enumerate() {
                            lo[a] = lo[a].min(b);
                            hi[a] = hi[a].max(b);
                        }
                    }
                    n += 1;
                }
            }
        }
        if lo[0] == usize::MAX {
            return [[1.0; 3], [0.0; 3]];
        }
        [lo.map(|b| (b * self.block) as f64), hi.map(|b| ((b + 1) * self.block) as f64)]
    }

    #[inline(always)]
    pub fn linear(&self, b: [usize; 3]) -> usize {
        (b[2] * self.blocks[1] + b[1]) * self.blocks[0] + b[0]
    }
}

/// `v / block`, by a shift where `block` is a power of two (always, in the renderer).
#[inline(always)]
fn div_block(v: usize, block: usize) -> usize {
    if block.is_power_of_two() {
        v >> block.trailing_zeros()
    } else {
        v / block
    }
}

/// For each block of a fine grid (`fine` blocks, in memory order), the linear index of the coarse
/// block (`coarse` blocks, `ratio` fine ones per edge) that holds it.
fn coarse_parents(fine: [usize; 3], coarse: [usize; 3], ratio: usize) -> impl Iterator<Item = usize> {
    (0..fine[2]).flat_map(move |k| {
        (0..fine[1]).flat_map(move |j| {
            let row = ((k / ratio) * coarse[1] + j / ratio) * coarse[0];
            (0..fine[0]).map(move |i| row + i / ratio)
        })
    })
}

/// Walks the blocks a ray crosses, front to back (a 3D DDA, Amanatides & Woo): the ray
/// `o + t·d` in index space from `t_start`; yields each block and the `t` at which the ray
/// leaves it, then `(usize::MAX, ∞)` once the ray has left the grid.
pub struct BlockWalk {
    /// Linear index of the current block (`usize::MAX` once the ray has left the grid).
    linear: usize,
    /// Blocks left to step through along each axis before the ray leaves the grid.
    left: [usize; 3],
    /// Change of the linear index per step along each axis.
    step: [isize; 3],
    t_next: [f64; 3],
    t_delta: [f64; 3],
}

impl BlockWalk {
    /// `inv_d` is `1 / d` per axis (any value where `d` is 0).
    pub fn new(grid: &MinMaxGrid, o: [f64; 3], d: [f64; 3], inv_d: [f64; 3], t_start: f64) -> Self {
        let p = [o[0] + t_start * d[0], o[1] + t_start * d[1], o[2] + t_start * d[2]];
        let b = grid.block_of(p);
        let strides = [1, grid.blocks[0] as isize, (grid.blocks[0] * grid.blocks[1]) as isize];
        let mut walk = BlockWalk {
            linear: grid.linear(b),
            left: [usize::MAX; 3],
            step: [0; 3],
            t_next: [f64::INFINITY; 3],
            t_delta: [f64::INFINITY; 3],
        };
        for a in 0..3 {
            if d[a] > 0.0 {
                walk.step[a] = strides[a];
                walk.left[a] = grid.blocks[a] - 1 - b[a];
                walk.t_next[a] = (((b[a] + 1) * grid.block) as f64 - o[a]) * inv_d[a];
                walk.t_delta[a] = grid.block as f64 * inv_d[a];
            } else if d[a] < 0.0 {
                walk.step[a] = -strides[a];
                walk.left[a] = b[a];
                walk.t_next[a] = ((b[a] * grid.block) as f64 - o[a]) * inv_d[a];
                walk.t_delta[a] = -(grid.block as f64) * inv_d[a];
            }
        }
        walk
    }

    /// The current block (as a linear index into the grid) and the `t` where the ray leaves it;
    /// then moves on. `(usize::MAX, ∞)` once the ray has left the grid.
    #[inline(always)]
    pub fn next_block(&mut self) -> (usize, f64) {
        // The axis of the nearest face (ties to the lower axis), without branches.
        let t = &self.t_next;
        let a01 = usize::from(t[1] < t[0]);
        let a = if t[2] < t[a01] { 2 } else { a01 };
        let (block, t_exit) = (self.linear, self.t_next[a]);
        self.t_next[a] += self.t_delta[a];
        if self.left[a] == 0 {
            // Out of the grid: from now on every step gives (MAX, ∞) again.
            self.linear = usize::MAX;
            self.t_next = [f64::INFINITY; 3];
            self.left = [0; 3];
        } else {
            self.left[a] -= 1;
            self.linear = self.linear.wrapping_add_signed(self.step[a]);
        }
        (block, t_exit)
    }
}

impl Iterator for BlockWalk {
    /// A block (as a linear index into the grid) and the `t` where the ray leaves it.
    type Item = (usize, f64);

    /// [`BlockWalk::next_block`], `None` once the ray has left the grid.
    #[inline(always)]
    fn next(&mut self) -> Option<(usize, f64)> {
        let (block, t_exit) = self.next_block();
        (block != usize::MAX).then_some((block, t_exit))
    }
}

/// Per group of `group x group` pixels: the `t` interval outside which none of its rays can be in
/// a drawn block (empty, `[∞, -∞]`, where none can reach one), so that composite rays walk only
/// that part, and rays of a group that sees no drawn block are not cast at all. VTK's GPU mapper
/// does the same with its space-leaping image.
///
/// Built per render from the drawn blocks' boxes (each widened by a voxel): every pixel whose ray
/// meets a box lies inside the rectangle of the box's projected corners, and the ray is in the box
/// between its nearest corner's depth and its farthest corner's distance. Only the drawn blocks
/// with a hidden face neighbour (or none, at the grid's edge) are projected: a ray that starts
/// outside the grid enters and leaves any drawn region through one of those. Hence the two
/// conditions of [`StartDepth::new`].
#[derive(Clone, Debug)]
pub struct StartDepth {
    group: usize,
    groups_x: usize,
    t_range: Vec<[f64; 2]>,
}

impl StartDepth {
    /// `None` where rays may start inside the grid: the camera (or, for a parallel projection, its
    /// plane) within a voxel of the grid's box. Callers must not use it with a cropping box or
    /// clipping planes either, which start rays inside.
    pub fn new(
        rays: &RayGenerator,
        (width, height): (usize, usize),
        world_from_index: &Mat4,
        grid: &MinMaxGrid,
        visible: &[bool],
        group: usize,
    ) -> Option<Self> {
        let nb = grid.blocks;
        let project = |lo: [f64; 3], hi: [f64; 3]| -> Option<[f64; 6]> {
            // [x_min, x_max, y_min, y_max, depth_min, distance_max] over the 8 corners.
            let inf = f64::INFINITY;
            let mut r = [inf, -inf, inf, -inf, inf, -inf];
            for c in 0..8 {
                let p = [0, 1, 2].map(|a| if c >> a & 1 == 0 { lo[a] } else { hi[a] });
                let (x, y, depth, distance) = rays.project(math::transform_point(world_from_index, p))?;
                r = [r[0].min(x), r[1].max(x), r[2].min(y), r[3].max(y), r[4].min(depth), r[5].max(distance)];
            }
            Some(r)
        };
        let grid_hi = nb.map(|n| (n * grid.block) as f64 + 1.0);
        // (NaN depths, from a degenerate transform, also give no bound.)
        let nearest = project([-1.0; 3], grid_hi)?[4];
        if nearest.is_nan() || nearest <= 0.0 {
            return None;
        }
        let groups_x = width.div_ceil(group);
        let groups_y = height.div_ceil(group);
        let mut t_range = vec![[f64::INFINITY, f64::NEG_INFINITY]; groups_x * groups_y];
        let hidden = |b: [usize; 3], a: usize, up: bool| {
            let mut n = b;
            if up {
                if b[a] + 1 == nb[a] {
                    return true;
                }
                n[a] += 1;
            } else {
                if b[a] == 0 {
                    return true;
                }
                n[a] -= 1;
            }
            !visible[grid.linear(n)]
        };
        let g = group as f64;
        for bk in 0..nb[2] {
            for bj in 0..nb[1] {
                for bi in 0..nb[0] {
                    let b = [bi, bj, bk];
                    if !visible[grid.linear(b)] || !(0..3).any(|a| hidden(b, a, false) || hidden(b, a, true)) {
                        continue;
                    }
                    let lo = b.map(|v| (v * grid.block) as f64 - 1.0);
                    let hi = b.map(|v| ((v + 1) * grid.block) as f64 + 1.0);
                    let [x0, x1, y0, y1, depth, distance] = project(lo, hi)?;
                    // The groups holding a pixel centre within a pixel of the rectangle.
                    let (gx1, gy1) = (((x1 + 1.0) / g).floor(), ((y1 + 1.0) / g).floor());
                    if gx1 < 0.0 || gy1 < 0.0 {
                        continue;
                    }
                    let gx0 = ((x0 - 1.0) / g).floor().max(0.0) as usize;
                    let gy0 = ((y0 - 1.0) / g).floor().max(0.0) as usize;
                    let (gx1, gy1) = ((gx1 as usize).min(groups_x - 1), (gy1 as usize).min(groups_y - 1));
                    // A little wider than the nearest depth and farthest distance, for rounding.
                    let t0 = depth - 1e-9 * depth.abs() - 1e-9;
                    let t1 = distance + 1e-9 * distance.abs() + 1e-9;
                    for gy in gy0..=gy1 {
                        for v in &mut t_range[gy * groups_x + gx0.min(gx1 + 1)..gy * groups_x + gx1 + 1] {
                            *v = [v[0].min(t0), v[1].max(t1)];
                        }
                    }
                }
            }
        }
        Some(StartDepth { group, groups_x, t_range })
    }

    /// The interval `[t_first, t_last]` of the group holding pixel `(x, y)` (`t_first = ∞` where
    /// its rays cannot reach a drawn block).
    #[inline(always)]
    pub fn at(&self, x: usize, y: usize) -> [f64; 2] {
        self.t_range[div_block(y, self.group) * self.groups_x + div_block(x, self.group)]
    }
}

/// Whether a bound `v` of some samples beats the running extreme `best`: above it for MIP
/// (`maximum`), below it for MinIP. When not, none of those samples can change the extreme.
#[inline(always)]
pub fn beats(v: f32, best: f32, maximum: bool) -> bool {
    if maximum {
        v > best
    } else {
        v < best
    }
}

impl<T: Voxel> Sampler<'_, T> {
    /// Whether the range of the block (of `grid`, [`BLOCK`]³ voxels) of any of the
    /// first `n` lanes' cells beats `best`: its maximum above it (`maximum`), or its minimum below.
    /// When not, no corner of those cells does (a block's range covers its cells' corners).
    ///
    /// # Panics
    /// If a cell's block lies outside `grid` (a grid of another volume).
    #[inline(always)]
    pub fn blocks_may_beat(
        &self,
        grid: &MinMaxGrid,
        p: &[[f32; BATCH]; 3],
        best: f32,
        n: usize,
        maximum: bool,
        avx2: bool,
    ) -> bool {
        debug_assert!(n <= BATCH && grid.block == BLOCK);
        #[cfg(target_arch = "x86_64")]
        if avx2 && grid.ranges.len() < (i32::MAX / 2) as usize {
            debug_assert!(crate::simd::has_avx2());
            // SAFETY: callers pass `avx2` only where the CPU has it; the length was checked
            // here, and the kernel checks its indices.
            #[allow(unsafe_code)]
            return unsafe { avx2::blocks_may_beat(&self.geometry, &grid.ranges, grid.blocks, p, best, n, maximum) };
        }
        let _ = avx2;
        (0..n).any(|l| {
            let r = grid.ranges[grid.linear(self.cell_base(p, l).map(|c| c / BLOCK))];
            beats(r[usize::from(maximum)], best, maximum)
        })
    }
}

#[cfg(test)]
mod tests {
    use crate::camera::RayGenerator;
    use crate::math;
    use crate::math::Mat4;
    use crate::transfer::ScalarLut;
    use crate::voxel::Voxel;

    use super::*;
    use crate::transfer::{Classifier, Node, Piecewise};
    /// A grey table over `[0, 100]` with opacity `ramp` (value, opacity) and the colour `grey`.
    pub(crate) fn table(ramp: &[(f64, f64)], grey: f64) -> ScalarLut {
        let opacity = Piecewise::new("opacity", ramp.iter().map(|&(x, a)| Node::linear(x, [a])).collect(), (0.0, 1.0));
        let color = Piecewise::new("color", vec![Node::linear(0.0, [grey; 3]), Node::linear(100.0, [1.0; 3])], (0.0, 1.0));
        let classifier = Classifier::Continuous { color: color.expect("colour"), opacity: opacity.expect("opacity") };
        ScalarLut::new(&classifier, (0.0, 100.0), 1.0).expect("table")
    }

    /// The MIP and MinIP sample bounds are built once per grid and mode: a second render gets the
    /// same grid back, the two modes get their own, and a clone of the grid starts without them.
    #[test]
    fn cell_bounds_are_built_once_per_mode() {
        let dims = [9, 7, 5];
        let data: Vec<f32> = (0..dims.iter().product::<usize>()).map(|i| ((i * 37) % 101) as f32).collect();
        let grid = MinMaxGrid::build(&data, dims);
        let max = grid.cell_bounds(&data, dims, true);
        assert!(Arc::ptr_eq(&max, &grid.cell_bounds(&data, dims, true)));
        let min = grid.cell_bounds(&data, dims, false);
        assert!(max.maximum && !min.maximum && !Arc::ptr_eq(&max, &min));
        assert_eq!(*max, CellBounds::build(&data, dims, true, (0.0, 100.0)));
        let copy = grid.clone();
        assert!(copy.cell_bounds.0.iter().all(|slot| slot.get().is_none()));
        assert_eq!(copy, grid);
    }

    /// The cached block flags are reused only for a table that draws the same values, and then
    /// equal a fresh classification; a table that makes a hidden value visible is classified
    /// again (stale flags must never hide a voxel); at most `SLOTS` tables are remembered.
    #[test]
    fn visibility_cache_is_exact() {
        let dims = [40, 33, 27];
        // Values rise along i, so each table hides a different slab of blocks.
        let data: Vec<f32> = (0..dims[0] * dims[1] * dims[2]).map(|n| (n % dims[0]) as f32 * 2.5).collect();
        let grid = MinMaxGrid::build(&data, dims);
        let fresh = |lut: &ScalarLut| {
            let coarse: Vec<bool> = grid.ranges.iter().map(|r| lut.any_visible(r[0], r[1])).collect();
            let fine: Vec<bool> = grid.finest().ranges.iter().map(|r| lut.any_visible(r[0], r[1])).collect();
            let fine_bounds = grid.finest().bounds_of(&fine);
            Visibility::new(coarse, fine, fine_bounds)
        };
        let high = table(&[(0.0, 0.0), (60.0, 0.0), (80.0, 0.5)], 0.0);
        let first = grid.visibility(&high);
        assert_eq!(*first, fresh(&high));
        assert!(first.fine.contains(&false) && first.fine.contains(&true), "the table hides some blocks and draws others");
        // Same table again, and one with other colours and non-zero opacities: the cached flags.
        assert!(Arc::ptr_eq(&first, &grid.visibility(&high)));
        let recoloured = table(&[(0.0, 0.0), (60.0, 0.0), (80.0, 0.9)], 0.5);
        assert!(Arc::ptr_eq(&first, &grid.visibility(&recoloured)));
        // Opacity from zero to non-zero where the cached flags hide every block: classified again.
        let low = table(&[(0.0, 0.3), (20.0, 0.0), (60.0, 0.0), (80.0, 0.5)], 0.0);
        let second = grid.visibility(&low);
        assert!(!Arc::ptr_eq(&first, &second));
        assert_eq!(*second, fresh(&low));
        let first_low_block = grid.finest().linear([0, 0, 0]);
        assert!(!first.fine[first_low_block] && second.fine[first_low_block]);
        // Both stay cached, most recent first; older tables fall out past SLOTS.
        assert!(Arc::ptr_eq(&first, &grid.visibility(&high)));
        assert_eq!(grid.visibility_cache.len(), 2);
        for cut in [10.0, 30.0, 50.0, 70.0] {
            let lut = table(&[(0.0, 0.0), (cut, 0.0), (cut + 5.0, 1.0)], 0.0);
            assert_eq!(*grid.visibility(&lut), fresh(&lut));
        }
        assert_eq!(grid.visibility_cache.len(), VisibilityCache::SLOTS);
        assert!(!Arc::ptr_eq(&first, &grid.visibility(&high)), "the oldest table was dropped");
        // A clone starts with an empty cache and still compares equal.
        let copy = grid.clone();
        assert!(copy.visibility_cache.is_empty());
        assert_eq!(copy, grid);
    }

    /// The walk visits, in order, the blocks a finely sampled ray passes through, reports the
    /// `t` where it leaves each, and after leaving the grid keeps answering `(usize::MAX, ∞)`.
    #[test]
    fn block_walk_follows_the_ray() {
        let dims = [77, 50, 41];
        let data = vec![0f32; dims[0] * dims[1] * dims[2]];
        let grid = MinMaxGrid::build(&data, dims);
        let mut seed = 7u32;
        let mut rnd = || {
            seed = seed.wrapping_mul(1_103_515_245).wrapping_add(12345);
            f64::from(seed >> 8) / f64::from(1u32 << 24)
        };
        for n in 0..500 {
            let o = [rnd() * 80.0, rnd() * 56.0, rnd() * 48.0];
            let mut d = [rnd() - 0.5, rnd() - 0.5, rnd() - 0.5];
            if n % 5 == 0 {
                d[n % 3] = 0.0;
            }
            let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-9);
            let d = d.map(|v| v / len);
            let inv = d.map(|v| 1.0 / v);
            let mut walk = BlockWalk::new(&grid, o, d, inv, 0.0);
            let mut t_enter = 0.0;
            let mut steps = 0;
            loop {
                let (block, t_exit) = walk.next_block();
                if block == usize::MAX {
                    assert!(t_exit.is_infinite());
                    break;
                }
                steps += 1;
                assert!(steps < 100, "ray {o:?} {d:?}: the walk must end");
                assert!(t_exit >= t_enter - 1e-9, "faces come in order");
                // Points strictly inside [t_enter, t_exit] lie in `block`, away from faces.
                for s in 1..8 {
                    let t = t_enter + (t_exit.min(t_enter + 200.0) - t_enter) * f64::from(s) / 8.0;
                    let p = [0, 1, 2].map(|a| o[a] + t * d[a]);
                    let near_face = p.iter().any(|v| (v / BLOCK as f64 - (v / BLOCK as f64).round()).abs() < 1e-6);
                    if !near_face {
                        assert_eq!(grid.linear(grid.block_of(p)), block, "ray {o:?} {d:?} at t {t}");
                    }
                }
                t_enter = t_exit;
            }
            // Past the grid: the end answer again, without stepping anywhere.
            for _ in 0..3 {
                assert_eq!(walk.next_block(), (usize::MAX, f64::INFINITY));
            }
            assert!(walk.next().is_none());
        }
    }

    /// Every point of every pixel's ray that lies in a drawn block (closed box, index space) is
    /// inside the pixel's [`StartDepth`] interval, for perspective and parallel cameras, near and
    /// far, and a rotated, sheared, anisotropic `world_from_index`; and the bound does cull: some
    /// groups see no drawn block, and some start after the grid's entry.
    #[test]
    fn start_depth_bounds_every_drawn_block() {
        use crate::camera::Camera;
        let blocks = [6usize, 5, 4];
        let dims = [blocks[0] * BLOCK - 3, blocks[1] * BLOCK, blocks[2] * BLOCK - 7];
        let grid = MinMaxGrid {
            block: BLOCK,
            blocks,
            ranges: vec![[0.0, 0.0]; blocks.iter().product()],
            fine: None,
            visibility_cache: VisibilityCache::default(),
            cell_bounds: CellBoundsCache::default(),
        };
        // Two drawn clumps and a few single blocks.
        let visible: Vec<bool> = (0..grid.ranges.len())
            .map(|i| {
                let (x, y, z) = (i % 6, (i / 6) % 5, i / 30);
                (x >= 3 && y <= 1 && z >= 1) || (x <= 1 && y >= 3 && z <= 2) || i % 17 == 5
            })
            .collect();
        let (c, sn) = (0.8f64, 0.6f64);
        let world_from_index: Mat4 =
            [[0.9 * c, -1.1 * sn, 0.2, 4.0], [0.9 * sn, 1.1 * c, 0.0, -7.0], [0.1, 0.0, 1.3, 2.0], [0.0, 0.0, 0.0, 1.0]];
        let index_from_world = math::inverse_affine(&world_from_index).expect("invertible");
        let corners: Vec<[f64; 3]> = (0..8)
            .map(|c| [0, 1, 2].map(|a| if c >> a & 1 == 0 { 0.0 } else { (dims[a] - 1) as f64 }))
            .map(|p| math::transform_point(&world_from_index, p))
            .collect();
        let bounds = [0, 1, 2].map(|a| {
            let v = corners.iter().map(|p| p[a]);
            (v.clone().fold(f64::INFINITY, f64::min), v.fold(f64::NEG_INFINITY, f64::max))
        });
        let bounds = [bounds[0].0, bounds[0].1, bounds[1].0, bounds[1].1, bounds[2].0, bounds[2].1];
        let (width, height) = (45, 38);
        let (mut culled, mut later, mut checked) = (0, 0, 0);
        for (parallel, azimuth, dolly) in [(false, 30.0, 1.0), (false, 200.0, 2.2), (true, 75.0, 1.0), (true, 310.0, 1.0)] {
            let mut camera = Camera::default();
            camera.reset(bounds, width as f64 / height as f64).expect("reset");
            camera.azimuth(azimuth).expect("azimuth");
            camera.elevation_orthogonal(25.0).expect("elevation");
            camera.dolly(dolly).expect("dolly");
            camera.parallel_projection = parallel;
            let rays = RayGenerator::new(&camera, width, height).expect("rays");
            let depth = StartDepth::new(&rays, (width, height), &world_from_index, &grid, &visible, 4).expect("in front");
            for y in 0..height {
                for x in 0..width {
                    let [t0, t1] = depth.at(x, y);
                    let (o, d) = rays.ray(x, y);
                    let (oi, di) = (math::transform_point(&index_from_world, o), math::transform_vector(&index_from_world, d));
                    let mut entered = f64::INFINITY;
                    for n in 0..40_000 {
                        let t = n as f64 * 0.01;
                        let p = [0, 1, 2].map(|a| oi[a] + t * di[a]);
                        if (0..3).any(|a| p[a] < 0.0 || p[a] > (blocks[a] * BLOCK) as f64) {
                            continue;
                        }
                        entered = entered.min(t);
                        // Every block whose closed box holds p.
                        let lo = p.map(|v| ((v / BLOCK as f64).ceil() as usize).saturating_sub(1));
                        let hi = p.map(|v| (v / BLOCK as f64).floor() as usize);
                        for bz in lo[2]..=hi[2].min(blocks[2] - 1) {
                            for by in lo[1]..=hi[1].min(blocks[1] - 1) {
                                for bx in lo[0]..=hi[0].min(blocks[0] - 1) {
                                    if visible[grid.linear([bx, by, bz])] {
                                        checked += 1;
                                        assert!(
                                            t0 <= t && t <= t1,
                                            "parallel {parallel} az {azimuth}: pixel ({x}, {y}) is in block ({bx}, {by}, {bz}) at t {t}, outside [{t0}, {t1}]"
                                        );
                                    }
                                }
                            }
                        }
                    }
                    if t0 == f64::INFINITY {
                        culled += 1;
                    } else if t0 > entered + 1.0 {
                        later += 1;
                    }
                }
            }
        }
        assert!(checked > 10_000 && culled > 100 && later > 100, "checked {checked}, culled {culled}, later {later}");
        // A camera inside the grid: no bound.
        let mut inside = Camera::default();
        inside.reset(bounds, 1.0).expect("reset");
        inside.position = math::transform_point(&world_from_index, [20.0, 20.0, 10.0]);
        let rays = RayGenerator::new(&inside, 8, 8).expect("rays");
        assert!(StartDepth::new(&rays, (8, 8), &world_from_index, &grid, &visible, 4).is_none());
    }

    #[test]
    fn ranges_cover_the_far_border_voxel() {
        let dims = [17, 9, 3];
        let data: Vec<f32> = (0..dims[0] * dims[1] * dims[2]).map(|n| (n % 17) as f32).collect();
        let g = MinMaxGrid::build(&data, dims);
        assert_eq!(g.blocks, [3, 2, 1]);
        // Block 0 along x covers voxels 0..=9, block 1 covers 7..=16, block 2 covers 15..=16.
        assert_eq!(g.ranges[0], [0.0, 9.0]);
        assert_eq!(g.ranges[1], [7.0, 16.0]);
        assert_eq!(g.ranges[2], [15.0, 16.0]);
    }

    /// Both levels hold, per block, exactly the range of the voxels `block·b - 1 ..= block·b +
    /// block + 1` (clamped to the volume), by brute force, on dims that are and are not multiples
    /// of the block sizes.
    #[test]
    fn both_levels_match_brute_force() {
        fn check<T: Voxel>(data: &[T], dims: [usize; 3]) {
            let coarse = MinMaxGrid::build(data, dims);
            let fine = coarse.fine.as_deref().expect("fine grid");
            assert!(fine.fine.is_none() && std::ptr::eq(coarse.finest(), fine));
            for grid in [&coarse, fine] {
                let b = grid.block;
                assert_eq!(grid.blocks, dims.map(|d| (d - 1) / b + 1));
                assert_eq!(grid.ranges.len(), grid.blocks.iter().product::<usize>());
                for (idx, range) in grid.ranges.iter().enumerate() {
                    let bb =
                        [idx % grid.blocks[0], (idx / grid.blocks[0]) % grid.blocks[1], idx / (grid.blocks[0] * grid.blocks[1])];
                    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
                    for k in (bb[2] * b).saturating_sub(1)..=(bb[2] * b + b + 1).min(dims[2] - 1) {
                        for j in (bb[1] * b).saturating_sub(1)..=(bb[1] * b + b + 1).min(dims[1] - 1) {
                            for i in (bb[0] * b).saturating_sub(1)..=(bb[0] * b + b + 1).min(dims[0] - 1) {
                                let v = data[(k * dims[1] + j) * dims[0] + i].to_f32();
                                (lo, hi) = (lo.min(v), hi.max(v));
                            }
                        }
                    }
                    assert_eq!(*range, [lo, hi], "{}, dims {dims:?}, block {b}, {bb:?}", T::NAME);
                }
            }
        }
        for dims in [[17, 9, 3], [16, 24, 8], [33, 5, 21], [1, 7, 2], [70, 41, 37], [2, 1, 1]] {
            let n = dims[0] * dims[1] * dims[2];
            let f: Vec<f32> = (0..n).map(|i| ((i * 7919) % 101) as f32 - 50.0).collect();
            check(&f, dims);
            check(&(0..n).map(|i| ((i * 7919) % 251) as u8).collect::<Vec<_>>(), dims);
            check(&(0..n).map(|i| ((i * 7919) % 4001) as i16 - 2000).collect::<Vec<_>>(), dims);
            check(&(0..n).map(|i| ((i * 104_729) % 65_521) as u16).collect::<Vec<_>>(), dims);
            check(&(0..n).map(|i| ((i * 104_729) % 1_000_003) as i32 - 500_000).collect::<Vec<_>>(), dims);
            check(&f.iter().map(|&v| f64::from(v) * 0.25).collect::<Vec<_>>(), dims);
        }
    }
}
