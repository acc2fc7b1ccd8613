//! The composite blend mode: front-to-back compositing of classified samples, per ray and per
//! block of interleaved rays, with early termination.

use crate::mask::MaskRay;
use crate::property::{ClassifyOrder, Interpolation};
use crate::render::classify::{CLASSIFY_IN_LANES_FROM, FINISH_IN_LANES_FROM};
use crate::render::ray::Span;
use crate::render::samples::{Piece, RunCursor, SampleGrid};
use crate::render::{RayCaster, Skip, CLASSIFY_FIRST, EARLY_TERMINATION_ALPHA, GROUP, INTERPOLATE_FIRST, NEAREST, SMOOTH_LABELS};
use crate::sample::trilinear_blend_batch;
use crate::skip::{DrawnGroups, Visibility};
use crate::voxel::{Voxel, BATCH};

impl<T: Voxel> RayCaster<'_, T> {
    /// The sampling mode of the composite loop (see [`NEAREST`] and friends).
    pub(crate) fn mode(&self) -> u8 {
        match (self.property.interpolation, self.property.classify_order) {
            // Nearest sampling reads one voxel: both orders are the same.
            (Interpolation::Nearest, _) => NEAREST,
            (Interpolation::Linear, ClassifyOrder::InterpolateFirst) => INTERPOLATE_FIRST,
            (Interpolation::Linear, ClassifyOrder::ClassifyFirst) => CLASSIFY_FIRST,
            (Interpolation::SmoothLabels, _) => SMOOTH_LABELS,
        }
    }

    #[inline(always)]
    pub(crate) fn composite(&self, ray: &Span, to_eye: [f32; 3]) -> [f32; 4] {
        // Monomorphised per sampling mode to keep the sample loop free of per-sample mode tests.
        match self.mode() {
            NEAREST => self.composite_with::<NEAREST>(ray, to_eye),
            INTERPOLATE_FIRST => self.composite_with::<INTERPOLATE_FIRST>(ray, to_eye),
            CLASSIFY_FIRST => self.composite_with::<CLASSIFY_FIRST>(ray, to_eye),
            _ => self.composite_with::<SMOOTH_LABELS>(ray, to_eye),
        }
    }

    #[inline(always)]
    pub(crate) fn composite_with<const MODE: u8>(&self, ray: &Span, to_eye: [f32; 3]) -> [f32; 4] {
        let mut acc = [0f32; 4];
        self.march_runs(ray, self.composite_skip(), |grid, from, to| {
            self.composite_run::<MODE>(grid, from, to, to_eye, &mut acc, None)
        });
        finish_opaque(&mut acc);
        acc
    }

    /// What composite (and additive) rays may jump over.
    pub(crate) fn composite_skip(&self) -> Skip<'_> {
        self.visible_blocks.as_deref().map_or(Skip::Never, |v| Skip::Transparent(&v.fine))
    }

    /// Composites samples `from..=to` of `grid` into `acc`, leaving out those `mask` hides.
    /// False once the ray is opaque. The sample loop stays in this function so the per-sample
    /// step inlines into it.
    #[inline(always)]
    pub(crate) fn composite_run<const MODE: u8>(
        &self,
        grid: &SampleGrid,
        from: i64,
        to: i64,
        to_eye: [f32; 3],
        acc: &mut [f32; 4],
        mask: Option<&MaskRay<'_>>,
    ) -> bool {
        if (MODE == INTERPOLATE_FIRST || MODE == CLASSIFY_FIRST || MODE == NEAREST) && self.simd && mask.is_none() {
            return self.composite_run_batched::<MODE>(grid, from, to, to_eye, acc);
        }
        for k in from..=to {
            let (p, t, seg, full) = grid.sample(k);
            if mask.is_some_and(|m| m.hidden(t)) {
                continue;
            }
            if !self.composite_step::<MODE>(p, seg, full, to_eye, acc) {
                return false;
            }
        }
        true
    }

    /// [`RayCaster::composite_run`] for nearest and the linear modes, [`BATCH`] samples at a time
    /// (see [`RayCaster::composite_some`]).
    #[inline(always)]
    pub(crate) fn composite_run_batched<const MODE: u8>(
        &self,
        grid: &SampleGrid,
        from: i64,
        to: i64,
        to_eye: [f32; 3],
        acc: &mut [f32; 4],
    ) -> bool {
        let (mut k, mut dense) = (from, false);
        while k <= to {
            if !self.composite_some::<MODE>(grid, &mut k, to, to_eye, acc, None, &mut dense) {
                return false;
            }
        }
        true
    }

    /// Composites the next few samples `k..` of a run ending at `to` and moves `k` past them;
    /// false once the ray is opaque. In the nearest and linear modes up to [`BATCH`] samples at a
    /// time: the positions, cells (nearest: voxels), blends and table lookups of a batch are
    /// computed lane-parallel, then the
    /// samples are finished (gradient, shading; classify-first cells that straddle labels) and
    /// composited one by one in order, so the result is the same bits as the per-sample loop. A
    /// batch may compute a few samples past early termination; they are not used. The interval's
    /// end samples have their own positions and segments and take the per-sample step.
    ///
    /// `drawn`: the cell groups each batch's samples are tested against first (`None`: every
    /// sample is taken; a sample of a hidden group is transparent either way, so the image is
    /// the same bits). `dense` is set to whether this was a batch of [`BATCH`]-or-fewer samples
    /// whose table entries were all visible.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(crate) fn composite_some<const MODE: u8>(
        &self,
        grid: &SampleGrid,
        k: &mut i64,
        to: i64,
        to_eye: [f32; 3],
        acc: &mut [f32; 4],
        drawn: Option<&DrawnGroups>,
        dense: &mut bool,
    ) -> bool {
        *dense = false;
        let needs_gradient = self.property.shading.enabled || self.gradient_opacity.is_some();
        // `lanes`: the batch's samples that may be drawn (bit l: lane l).
        let (n, positions, lanes) = loop {
            match grid.next_piece(k, to) {
                Piece::End(end) => {
                    let (p, _, seg, full) = grid.sample(end);
                    return self.composite_step::<MODE>(p, seg, full, to_eye, acc);
                }
                Piece::Batch { first, n } => {
                    let positions = grid.positions(first, self.avx2);
                    // Without a block walk (see `drawn_range`), the samples whose cells lie in
                    // hidden groups are passed over here: they are transparent.
                    let mut lanes = (1u32 << n) - 1;
                    if let Some(groups) = drawn {
                        lanes = self.sampler.cells_drawn(groups, &positions, n, self.avx2);
                        if lanes == 0 {
                            if *k > to {
                                return true;
                            }
                            continue;
                        }
                        if lanes & 1 == 0 && needs_gradient {
                            // A batch that starts at its first drawn sample: a drawn stretch
                            // takes as few batches, and so gradient gathers, as it can. Without
                            // gradients the batch goes on as it is (its hidden lanes are
                            // transparent): starting over would make the next batch's reads wait
                            // on this test (x1.06-1.14 on the composite scenes without it; the
                            // shaded CT was x0.98 without it).
                            *k = first + i64::from(lanes.trailing_zeros());
                            continue;
                        }
                    }
                    break (n, positions, lanes);
                }
            }
        };
        if MODE == NEAREST {
            return self.composite_nearest(&positions, n, lanes, grid.step_f32, to_eye, acc, dense);
        }
        let cells = self.sampler.cells(&positions);
        // Interpolate-first: the blended scalar's entry. Classify-first: the first corner's,
        // which is the sample's when all 8 corners agree (the others are done one by one).
        let scalars = if MODE == CLASSIFY_FIRST { cells.values[0] } else { trilinear_blend_batch(&cells, self.avx2) };
        // Whether the entries alone decide which lanes are drawn: always for interpolate-first;
        // for classify-first without gradients when every lane's corners agree (inside label
        // regions), since the other lanes are classified one by one below. Lanes of hidden
        // groups need not agree: every corner there is transparent, and so is its entry.
        // Classify-first without gradients: the drawn lanes whose cells straddle labels.
        let straddling = if MODE == CLASSIFY_FIRST && !needs_gradient { cells.differing() & lanes } else { 0 };
        let entries_decide = MODE == INTERPOLATE_FIRST || (!needs_gradient && straddling == 0);
        let rgba = if entries_decide {
            // Many batches of a drawn block are still all transparent (most, in the CT): they
            // composite nothing, and skip the colour lookups and the gradients.
            match self.lut.lookup_step_batch_if_visible(&scalars, n, self.avx2) {
                Some(rgba) => rgba,
                None => return true,
            }
        } else {
            self.lut.lookup_step_batch(&scalars, self.avx2)
        };
        *dense = all_visible(&rgba[3], n);
        // Interpolate-first gradients, for the whole batch at once where any sample is visible.
        let gradients = (MODE == INTERPOLATE_FIRST && needs_gradient && rgba[3][..n].iter().any(|&a| a > 0.0))
            .then(|| self.sampler.cell_gradients(&cells));
        // Cells that straddle labels, classified corner by corner for the whole batch in lanes
        // (AVX2 gathers of the table) rather than lane by lane. With one such lane, its own
        // classification below is as fast (bench/ab.py on the frog's LabelTable scene: 2 lanes
        // and up x1.10-1.14, 1 x1.07).
        if straddling.count_ones() >= CLASSIFY_IN_LANES_FROM {
            let (colors, alphas) = self.classify_first_lanes(&cells, grid.step_f32, &rgba, lanes, straddling);
            return composite_lanes(acc, &colors, &alphas, lanes);
        }
        if let (INTERPOLATE_FIRST, Some(g)) = (MODE, &gradients) {
            // Loops, not closures, here and in what this calls: a closure may be compiled on
            // its own, without the AVX2 features of the block loop (see `extreme_block`).
            let mut visible = 0u32;
            for l in 0..n {
                visible |= u32::from(rgba[3][l] > 0.0) << l;
            }
            visible &= lanes;
            // With fewer visible lanes, the lanes' own loop below is faster: it shades only those
            // (bench/ab.py: 3 lanes and up gave x1.13-1.32 on the shaded scenes, 1 or 4 less).
            if visible.count_ones() >= FINISH_IN_LANES_FROM {
                // Gradient opacity and shading for the whole batch in lanes, then compositing in
                // order: a lane loop per step, without the per-sample branches that the shaded
                // scenes' visible and hidden samples, mixed within a batch, mispredict.
                let (colors, alphas) = self.finish_batch(&rgba, g, visible, to_eye);
                return composite_lanes(acc, &colors, &alphas, visible);
            }
        }
        for l in 0..n {
            if lanes & (1 << l) == 0 {
                // In a hidden group: transparent.
                continue;
            }
            let sample = if MODE == CLASSIFY_FIRST && (needs_gradient || !cells.uniform(l)) {
                self.classify_cell::<MODE>(&cells.lane(l), grid.step_f32, true, to_eye)
            } else if rgba[3][l] > 0.0 {
                let rgb = [rgba[0][l], rgba[1][l], rgba[2][l]];
                if let Some(g) = &gradients {
                    let g = self.world_gradient([g[0][l], g[1][l], g[2][l]]);
                    self.finish_sample(
                        rgb,
                        rgba[3][l],
                        None,
                        Some(g),
                        to_eye,
                        [positions[0][l], positions[1][l], positions[2][l]],
                    )
                } else {
                    Some((rgb, rgba[3][l]))
                }
            } else {
                None
            };
            if let Some((color, alpha)) = sample {
                over(acc, color, alpha);
                if acc[3] >= EARLY_TERMINATION_ALPHA {
                    return false;
                }
            }
        }
        true
    }

    /// The nearest mode's part of [`RayCaster::composite_some`]: the batch's voxels (one gather)
    /// and their table entries (opacities first: an all-transparent batch stops there), then the
    /// drawn lanes of `lanes` composited in order. Without gradients a lane's entry is its sample,
    /// as [`RayCaster::classify`] makes it from the same entry (a label's entry is not blended;
    /// a continuous table's is, with the same arithmetic); with them each visible lane is
    /// classified on its own. A lane outside `lanes` lies in a hidden cell group, and its voxel is
    /// a corner of its cell: transparent.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(crate) fn composite_nearest(
        &self,
        positions: &[[f32; BATCH]; 3],
        n: usize,
        lanes: u32,
        seg: f32,
        to_eye: [f32; 3],
        acc: &mut [f32; 4],
        dense: &mut bool,
    ) -> bool {
        let values = self.sampler.nearest_batch(positions);
        let Some(rgba) = self.lut.lookup_step_batch_if_visible(&values, n, self.avx2) else { return true };
        *dense = all_visible(&rgba[3], n);
        let needs_gradient = self.property.shading.enabled || self.gradient_opacity.is_some();
        for l in 0..n {
            if lanes & (1 << l) == 0 || rgba[3][l] <= 0.0 {
                continue;
            }
            let sample = if needs_gradient {
                self.classify::<NEAREST>([positions[0][l], positions[1][l], positions[2][l]], seg, true, to_eye)
            } else {
                Some(([rgba[0][l], rgba[1][l], rgba[2][l]], rgba[3][l]))
            };
            if let Some((color, alpha)) = sample {
                over(acc, color, alpha);
                if acc[3] >= EARLY_TERMINATION_ALPHA {
                    return false;
                }
            }
        }
        true
    }

    /// Composite rays of a block, interleaved: each ray of a group of neighbours takes one batch
    /// in turn, so that the group walks through the volume together and the voxels one ray
    /// brings into the cache are read by its neighbours before they are evicted. Every ray does
    /// exactly the work it does alone, in the same order, so each pixel is the same bits as
    /// [`PixelRenderer::render_pixel`]'s.
    ///
    /// A ray tests its next batch against the drawn cell groups unless its last batch was dense
    /// (every sample visible): inside a drawn region the test finds every group drawn, and the
    /// rays of the small volumes spend most of their batches there (the skip tests' share in
    /// `bench/probes/profile.py`). The first batch past the region is then read in full and found
    /// transparent, and the ray tests again from the next.
    #[inline(always)]
    pub(crate) fn composite_block<const MODE: u8>(&self, x0: usize, y0: usize, x1: usize, y1: usize, out: &mut [[f32; 4]]) {
        struct Ray {
            grid: SampleGrid,
            cursor: RunCursor,
            k: i64,
            to: i64,
            acc: [f32; 4],
            to_eye: [f32; 3],
            slot: usize,
            /// The last batch was dense: take the next one without the group test.
            dense: bool,
        }
        let width = x1 - x0;
        let skip = self.composite_skip();
        // With skipping, these rays take no block walk: each batch tests its own cells' groups.
        let drawn = self.visible_blocks.as_deref().filter(|_| self.skipping).and_then(Visibility::built_groups);
        let mut rays: Vec<Ray> = Vec::with_capacity(GROUP * GROUP);
        for gy in (y0..y1).step_by(GROUP) {
            for gx in (x0..x1).step_by(GROUP) {
                rays.clear();
                for y in gy..(gy + GROUP).min(y1) {
                    for x in gx..(gx + GROUP).min(x1) {
                        let slot = (y - y0) * width + (x - x0);
                        out[slot] = [0.0; 4];
                        // Where this ray may be in a drawn block; t_first = ∞: nowhere.
                        let t_range = self.start_depth.as_ref().map_or([f64::NEG_INFINITY, f64::INFINITY], |d| d.at(x, y));
                        if t_range[0] == f64::INFINITY {
                            continue;
                        }
                        let (origin, dir) = self.rays.ray(x, y);
                        let Some(span) = self.clip_ray(origin, dir) else { continue };
                        let grid = self.sample_grid(&span);
                        let (cursor, (k, to)) = if drawn.is_some() {
                            let Some(range) = self.drawn_range(&grid, t_range) else { continue };
                            (RunCursor::done(), range)
                        } else {
                            let mut cursor = self.cursor_within(&grid, skip, t_range);
                            let Some(range) = self.next_run(&grid, &mut cursor, skip) else { continue };
                            (cursor, range)
                        };
                        let to_eye = [-dir[0] as f32, -dir[1] as f32, -dir[2] as f32];
                        rays.push(Ray { grid, cursor, k, to, acc: [0.0; 4], to_eye, slot, dense: false });
                    }
                }
                while !rays.is_empty() {
                    let mut i = 0;
                    while i < rays.len() {
                        let r = &mut rays[i];
                        let groups = if r.dense { None } else { drawn };
                        let mut alive =
                            self.composite_some::<MODE>(&r.grid, &mut r.k, r.to, r.to_eye, &mut r.acc, groups, &mut r.dense);
                        if alive && r.k > r.to {
                            match self.next_run(&r.grid, &mut r.cursor, skip) {
                                Some((k, to)) => (r.k, r.to) = (k, to),
                                None => alive = false,
                            }
                        }
                        if alive {
                            i += 1;
                        } else {
                            let mut acc = r.acc;
                            finish_opaque(&mut acc);
                            out[r.slot] = acc;
                            rays.swap_remove(i);
                        }
                    }
                }
            }
        }
    }

    /// [`RayCaster::composite_run`] for the property's interpolation and classification order.
    pub(crate) fn composite_run_any(
        &self,
        grid: &SampleGrid,
        from: i64,
        to: i64,
        to_eye: [f32; 3],
        acc: &mut [f32; 4],
        mask: Option<&MaskRay<'_>>,
    ) -> bool {
        match self.mode() {
            NEAREST => self.composite_run::<NEAREST>(grid, from, to, to_eye, acc, mask),
            INTERPOLATE_FIRST => self.composite_run::<INTERPOLATE_FIRST>(grid, from, to, to_eye, acc, mask),
            CLASSIFY_FIRST => self.composite_run::<CLASSIFY_FIRST>(grid, from, to, to_eye, acc, mask),
            _ => self.composite_run::<SMOOTH_LABELS>(grid, from, to, to_eye, acc, mask),
        }
    }

    /// One composite sample at `p` standing for a segment `seg` long, composited front to back
    /// into `acc`. False once the ray is opaque.
    #[inline(always)]
    pub(crate) fn composite_step<const MODE: u8>(
        &self,
        p: [f32; 3],
        seg: f32,
        full: bool,
        to_eye: [f32; 3],
        acc: &mut [f32; 4],
    ) -> bool {
        match self.classify::<MODE>(p, seg, full, to_eye) {
            Some((color, alpha)) => {
                over(acc, color, alpha);
                acc[3] < EARLY_TERMINATION_ALPHA
            }
            None => true,
        }
    }
}

/// Front-to-back compositing of a sample (`color`, `alpha`) behind premultiplied `acc`.
#[inline(always)]
pub(crate) fn over(acc: &mut [f32; 4], color: [f32; 3], alpha: f32) {
    let t = (1.0 - acc[3]) * alpha;
    acc[0] += t * color[0];
    acc[1] += t * color[1];
    acc[2] += t * color[2];
    acc[3] += t;
}

/// A ray that stopped at [`EARLY_TERMINATION_ALPHA`] is made exactly opaque: the little that is
/// left is filled with the ray's own mean colour (`acc / alpha`). Otherwise a solid surface would
/// come out with alpha 254/255 and show the background through; the colour moves by under one
/// 8-bit step.
#[inline]
pub(crate) fn finish_opaque(acc: &mut [f32; 4]) {
    if acc[3] >= EARLY_TERMINATION_ALPHA && acc[3] < 1.0 {
        let inv = 1.0 / acc[3];
        for c in acc.iter_mut() {
            *c = (*c * inv).min(1.0);
        }
    }
}

/// Whether the first `n` of a batch's opacities are all above 0.
#[inline(always)]
fn all_visible(alphas: &[f32; BATCH], n: usize) -> bool {
    let mut visible = 0u32;
    for (l, &a) in alphas.iter().enumerate() {
        visible |= u32::from(a > 0.0) << l;
    }
    visible & ((1u32 << n) - 1) == (1u32 << n) - 1
}

/// Composites the lanes in `lanes` (a bit mask) of a batch finished in lanes, in order, into
/// `acc`, leaving out those of opacity 0; false once the ray is opaque (the per-sample loop's
/// rules, so the same bits).
#[inline(always)]
pub(crate) fn composite_lanes(acc: &mut [f32; 4], colors: &[[f32; BATCH]; 3], alphas: &[f32; BATCH], mut lanes: u32) -> bool {
    while lanes != 0 {
        let l = lanes.trailing_zeros() as usize;
        lanes &= lanes - 1;
        if alphas[l] > 0.0 {
            over(acc, [colors[0][l], colors[1][l], colors[2][l]], alphas[l]);
            if acc[3] >= EARLY_TERMINATION_ALPHA {
                return false;
            }
        }
    }
    true
}
