//! MIP and MinIP: the running extreme along a ray, started from the neighbours' values, in
//! packets of rays, skipping what cannot beat it (block ranges, cell bounds, the near grid).

use crate::mask::MaskRay;
use crate::property::Interpolation;
use crate::render::ray::Span;
use crate::render::samples::{Piece, SampleGrid};
use crate::render::{RayCaster, Skip, StdCell};
use crate::sample::{corner_extreme_batch, trilinear_blend, trilinear_blend_batch};
use crate::skip::cell_bounds::SEGMENT;
use crate::skip::{beats, CellBounds, NearGrid};
use crate::voxel::{Voxel, BATCH};

impl<T: Voxel> RayCaster<'_, T> {
    /// MIP (`maximum = true`) or MinIP: the extreme scalar along the ray, classified once with the
    /// uncorrected opacity; the pixel is `(c·a, a)`.
    pub(crate) fn extreme(&self, ray: &Span, maximum: bool, mask: Option<&MaskRay<'_>>) -> Option<[f32; 4]> {
        self.extreme_pixel(self.extreme_value(ray, maximum, mask, if maximum { f32::NEG_INFINITY } else { f32::INFINITY }))
    }

    /// The pixel of an extreme value (`None` for ±∞: every sample was masked out).
    #[inline]
    pub(crate) fn extreme_pixel(&self, value: f32) -> Option<[f32; 4]> {
        if !value.is_finite() {
            return None;
        }
        if self.extreme_values {
            return Some([value, 1.0, 0.0, 0.0]);
        }
        Some(self.classify_extreme(value))
    }

    /// The premultiplied pixel of an extreme value.
    #[inline]
    pub(crate) fn classify_extreme(&self, value: f32) -> [f32; 4] {
        let e = self.lut.lookup(value);
        [e.rgb[0] * e.alpha, e.rgb[1] * e.alpha, e.rgb[2] * e.alpha, e.alpha]
    }

    /// The extreme of `init` and the ray's samples. Samples (and blocks) that cannot beat the
    /// running extreme are passed over, so a high `init` for MIP (low for MinIP) saves work; the
    /// result is the ray's true extreme whenever that beats `init`.
    #[inline(always)]
    pub(crate) fn extreme_value(&self, ray: &Span, maximum: bool, mask: Option<&MaskRay<'_>>, init: f32) -> f32 {
        let best = StdCell::new(init);
        let linear = self.property.interpolation == Interpolation::Linear;
        if linear && self.simd && mask.is_none() {
            self.extreme_batched(&self.sample_grid(ray), maximum, &best);
        } else {
            self.extreme_serial(ray, maximum, linear, mask, &best);
        }
        best.get()
    }

    /// MIP or MinIP rays of a block, each started from a guess: a little below the smaller MIP
    /// value of its left and upper neighbours (above the larger, for MinIP). Neighbouring rays
    /// see similar extremes, so most blocks and samples are passed over at once instead of
    /// raising the running extreme step by step. A ray whose extreme does not beat its guess is
    /// cast again from a guess 4 and then 16 times further below (at an edge of the image's
    /// bright regions, a cast from a lower guess still passes over most blocks), and at last
    /// from scratch, so every pixel is exactly what [`RayCaster::extreme`] gives.
    ///
    /// With the sample bounds and AVX2, the rows after a block's first are cast in packets of
    /// [`PACKET`] rays ([`RayCaster::extreme_packet`]), each lane guessing from the row above.
    #[inline(always)]
    pub(crate) fn extreme_block(&self, x0: usize, y0: usize, x1: usize, y1: usize, out: &mut [[f32; 4]], maximum: bool) {
        let width = x1 - x0;
        let none = if maximum { f32::NEG_INFINITY } else { f32::INFINITY };
        // 1/64 of the data range: below the neighbour's value by more than typical noise.
        let margin = 1.0 / (64.0 * self.inv_data_span);
        let mut above: Vec<Option<f32>> = vec![None; width];
        let batched = self.property.interpolation == Interpolation::Linear && self.simd;
        let bounds = self.cell_bounds.as_deref().filter(|b| batched && b.maximum == maximum);
        // Packets place their samples from the grid's base themselves; a partial ray's are moved
        // into its box (SampleGrid::sample), so partials cast one ray at a time.
        let packets = bounds.filter(|_| self.avx2 && self.partial.is_none());
        // The fold's start for the guesses of packet lanes: the other end of the range.
        let none_other = if maximum { f32::INFINITY } else { f32::NEG_INFINITY };
        let mut row: Vec<Option<SampleGrid>> = Vec::with_capacity(width);
        for y in y0..y1 {
            // The row's rays are set up first, in a loop of their own: each set-up is a long
            // chain of dependent steps (ray, box, sample grid), and here the core overlaps the
            // chains of neighbouring rays, where after each cast (which ends on a branch that
            // cannot be predicted) it would start the next one alone.
            row.clear();
            for x in x0..x1 {
                let (origin, dir) = self.rays.ray(x, y);
                // No closures here (so no `Option::map`): a closure would be compiled on its
                // own, without the AVX2 features of the caller this function is inlined into.
                #[allow(clippy::manual_map)]
                row.push(match self.clip_ray(origin, dir) {
                    Some(span) => Some(self.sample_grid(&span)),
                    None => None,
                });
            }
            // The end samples (the ray's first and last) are read on their own, each a chain of
            // reads its cast waits on (its group bound, then maybe its corners), from a part of
            // the volume no ray near has read yet: they are asked for here, well before. Not in
            // the rows cast in packets, which gather their end samples together (x1.01-1.03
            // without the prefetch there).
            if let Some(bounds) = bounds.filter(|_| packets.is_none() || y == y0) {
                for grid in row.iter().flatten() {
                    for end in [grid.k0, grid.k1] {
                        let p = grid.sample(end).0;
                        bounds.prefetch(self.sampler.base_of(p));
                        self.sampler.prefetch_cell(p);
                    }
                }
            }
            let mut left: Option<f32> = None;
            let mut i = 0;
            while i < width {
                if let Some(bounds) = packets.filter(|_| y > y0 && i + PACKET <= width) {
                    let lanes: [Option<&SampleGrid>; PACKET] = std::array::from_fn(|l| row[i + l].as_ref());
                    if let Some(near) = self.packet_near(&lanes, bounds) {
                        // Each lane's guess: the least extreme of the pixels above it, above left and
                        // above right (its left neighbour is in the packet; lane 0's "above left"
                        // is its left neighbour, already done). Then the rounds of margins as for
                        // one ray, each a packet of the lanes that missed, then from scratch.
                        let guess: [Option<f32>; PACKET] = std::array::from_fn(|l| {
                            let near_above = &above[(i + l).saturating_sub(1)..(i + l + 2).min(width)];
                            near_above.iter().try_fold(none_other, |g, a| a.map(|a| if maximum { g.min(a) } else { g.max(a) }))
                        });
                        let mut value = [none; PACKET];
                        let mut todo = lanes;
                        for (round, m) in [1.0f32, 4.0, 16.0, f32::INFINITY].into_iter().enumerate() {
                            // A few lanes that missed are cast again one by one: a packet's step
                            // costs the same with one lane as with eight.
                            if round > 0 && todo.iter().flatten().count() <= PACKET_RECAST_FROM {
                                for l in 0..PACKET {
                                    if let Some(grid) = todo[l] {
                                        let margins = [4.0, 16.0];
                                        value[l] =
                                            self.extreme_guessed(grid, guess[l], &margins[round - 1..], margin, batched, maximum);
                                    }
                                }
                                break;
                            }
                            let init: [f32; PACKET] = std::array::from_fn(|l| match guess[l] {
                                Some(g) if m.is_finite() => lowered_guess(g, m * margin, maximum),
                                _ => none,
                            });
                            let v = self.extreme_packet(&todo, init, bounds, near, maximum);
                            for l in 0..PACKET {
                                if todo[l].is_some() && (beats(v[l], init[l], maximum) || init[l] == none) {
                                    value[l] = v[l];
                                    todo[l] = None;
                                }
                            }
                            if todo.iter().all(Option::is_none) {
                                break;
                            }
                        }
                        for l in 0..PACKET {
                            let value = lanes[l].map(|_| value[l]);
                            out[(y - y0) * width + i + l] = value.and_then(|v| self.extreme_pixel(v)).unwrap_or([0.0; 4]);
                            (left, above[i + l]) = (value, value);
                        }
                        i += PACKET;
                        continue;
                    }
                }
                let guess = match (left, above[i]) {
                    (Some(a), Some(b)) => Some(if maximum { a.min(b) } else { a.max(b) }),
                    (a, b) => a.or(b),
                };
                // No closure (see the row's set-up).
                #[allow(clippy::manual_map)]
                let value = match &row[i] {
                    None => None,
                    // Margins of 1/64, 1/16 and 1/4 of the data range (measured, see
                    // docs/performance.md).
                    Some(grid) => Some(self.extreme_guessed(grid, guess, &[1.0, 4.0, 16.0], margin, batched, maximum)),
                };
                out[(y - y0) * width + i] = value.and_then(|v| self.extreme_pixel(v)).unwrap_or([0.0; 4]);
                (left, above[i]) = (value, value);
                i += 1;
            }
        }
    }

    /// The ray's extreme, cast first from the guess `g0` moved by each of `margins` (times
    /// `margin`) in turn until the result beats it, then from scratch: the same value as a cast
    /// from scratch whenever that beats the guesses.
    #[inline(always)]
    pub(crate) fn extreme_guessed(
        &self,
        grid: &SampleGrid,
        g0: Option<f32>,
        margins: &[f32],
        margin: f32,
        batched: bool,
        maximum: bool,
    ) -> f32 {
        let none = if maximum { f32::NEG_INFINITY } else { f32::INFINITY };
        if let Some(g0) = g0 {
            for &m in margins {
                let g = lowered_guess(g0, m * margin, maximum);
                let v = self.extreme_from(grid, batched, maximum, g);
                if beats(v, g, maximum) {
                    return v;
                }
            }
        }
        self.extreme_from(grid, batched, maximum, none)
    }

    /// The near grid of a packet's rays: `None` unless every ray in it has steps short enough
    /// for the coarse scan and all go the same way along each axis.
    #[inline(always)]
    pub(crate) fn packet_near<'b>(&self, lanes: &[Option<&SampleGrid>; PACKET], bounds: &'b CellBounds) -> Option<&'b NearGrid> {
        let mut near: Option<&NearGrid> = None;
        for grid in lanes.iter().flatten() {
            let n = bounds.near_for(&grid.dp);
            if !grid.coarse_scan || near.is_some_and(|m| !std::ptr::eq(m, n)) {
                return None;
            }
            near = Some(n);
        }
        near
    }

    /// MIP or MinIP of a packet of rays (`None`: no ray in that lane), lane `l` started from
    /// `init[l]`: [`RayCaster::extreme_batched`] with the rays in the lanes. Each step takes one
    /// sample of every ray (its `j`-th full step), so one gather of group bounds, one of near
    /// blocks and one of cells serve all of them, and the packet's rays share one loop, one
    /// branch per step. Same rules per sample (a sample counts only where a corner beats the
    /// lane's running extreme), so each lane ends with the extreme the ray alone reaches (the
    /// order of the samples does not change a maximum); a lane goes on past saturation, which
    /// changes no pixel. `near`: the rays' octant's near grid ([`RayCaster::packet_near`]).
    #[inline(always)]
    pub(crate) fn extreme_packet(
        &self,
        lanes: &[Option<&SampleGrid>; PACKET],
        init: [f32; PACKET],
        bounds: &CellBounds,
        near: &NearGrid,
        maximum: bool,
    ) -> [f32; PACKET] {
        let mut best = init;
        // Past saturation a lane's pixel is final (as the ray alone stops there).
        let saturation = self.extreme_saturation[usize::from(maximum)];
        let mut done = 0u32;
        for (l, &b) in best.iter().enumerate() {
            done |= u32::from(saturated(b, saturation, maximum)) << l;
        }
        let (mut base, mut dp) = ([[0f64; PACKET]; 3], [[0f64; PACKET]; 3]);
        let mut first = [0f64; PACKET];
        let mut count = [0i64; PACKET];
        // The end samples (each has its own position): the first ones of all lanes together,
        // then the last ones (none where the interval holds a single sample, k1 <= k0).
        let mut ends = [[[0f32; PACKET]; 3]; 2];
        let mut has_end = [0u32; 2];
        for l in 0..PACKET {
            let Some(grid) = lanes[l] else { continue };
            for (e, end) in [grid.k0, grid.k1].into_iter().enumerate().take(if grid.k1 > grid.k0 { 2 } else { 1 }) {
                let p = grid.sample(end).0;
                for a in 0..3 {
                    ends[e][a][l] = p[a];
                }
                has_end[e] |= 1 << l;
            }
            for a in 0..3 {
                (base[a][l], dp[a][l]) = (grid.base[a], grid.dp[a]);
            }
            first[l] = (grid.k0 + 1) as f64;
            count[l] = (grid.k1 - grid.k0 - 1).max(0);
        }
        for (p, lanes) in ends.iter().zip(has_end) {
            let beat = self.sampler.cells_beating_each(bounds, p, &best, self.avx2) & lanes & !done;
            if beat != 0 {
                self.fold_packet(p, beat, &mut best, &mut done, maximum, saturation);
            }
        }
        let steps = count.iter().copied().max().unwrap_or(0);
        let mut segment = 0u32;
        // The lanes with a j-th step, worked out again where the next lane runs out of steps.
        let (mut live, mut live_until) = (0u32, 0i64);
        let mut j = 0i64;
        while j < steps {
            if j >= live_until {
                (live, live_until) = (0, i64::MAX);
                for (l, &n) in count.iter().enumerate() {
                    if j < n {
                        live |= 1 << l;
                        live_until = live_until.min(n);
                    }
                }
            }
            let lanes = live & !done;
            if lanes == 0 {
                break;
            }
            // The j-th full step of every lane: base + k·dp with k exact in f64, as
            // SampleGrid::positions computes it.
            let mut p = [[0f32; BATCH]; 3];
            for a in 0..3 {
                for l in 0..PACKET {
                    p[a][l] = (base[a][l] + (first[l] + j as f64) * dp[a][l]) as f32;
                }
            }
            // Segment by segment (SEGMENT steps from a multiple of SEGMENT): the near blocks
            // first, then each step's group bounds, then the cells of the lanes that beat them.
            if j % SEGMENT as i64 == 0 {
                segment = self.sampler.near_beating_each(near, &p, &best, maximum, self.avx2) & lanes;
                if segment == 0 {
                    j += SEGMENT as i64;
                    continue;
                }
            }
            let beat = self.sampler.cells_beating_each(bounds, &p, &best, self.avx2) & segment & lanes;
            if beat != 0 {
                self.fold_packet(&p, beat, &mut best, &mut done, maximum, saturation);
            }
            j += 1;
        }
        best
    }

    /// Reads the cells of the packet's samples at `p` and folds lanes `beat` into their running
    /// extremes with the per-sample rule (a sample counts only where a corner beats the lane's
    /// extreme); a lane that reaches `saturation` joins `done`.
    #[inline(always)]
    pub(crate) fn fold_packet(
        &self,
        p: &[[f32; BATCH]; 3],
        mut beat: u32,
        best: &mut [f32; PACKET],
        done: &mut u32,
        maximum: bool,
        saturation: f32,
    ) {
        let cells = self.sampler.cells(p);
        let extremes = corner_extreme_batch(&cells, maximum, self.avx2);
        let s = trilinear_blend_batch(&cells, self.avx2);
        while beat != 0 {
            let l = beat.trailing_zeros() as usize;
            beat &= beat - 1;
            best[l] = fold_extreme(best[l], extremes[l], s[l], maximum);
            *done |= u32::from(saturated(best[l], saturation, maximum)) << l;
        }
    }

    /// [`RayCaster::extreme_value`] (no mask) for a ray whose sample grid is known; `batched`:
    /// linear sampling with SIMD.
    #[inline(always)]
    pub(crate) fn extreme_from(&self, grid: &SampleGrid, batched: bool, maximum: bool, init: f32) -> f32 {
        let best = StdCell::new(init);
        if batched {
            self.extreme_batched(grid, maximum, &best);
        } else {
            let linear = self.property.interpolation == Interpolation::Linear;
            self.extreme_serial(&grid.ray, maximum, linear, None, &best);
        }
        best.get()
    }

    /// The sample loop of [`RayCaster::extreme`], one sample at a time.
    #[inline(always)]
    pub(crate) fn extreme_serial(
        &self,
        ray: &Span,
        maximum: bool,
        linear: bool,
        mask: Option<&MaskRay<'_>>,
        best: &StdCell<f32>,
    ) {
        self.march(ray, Skip::Extreme { maximum, best }, |p, t, _, _| {
            if mask.is_some_and(|m| m.hidden(t)) {
                return true;
            }
            let s = if linear {
                // The interpolant lies between the cell's corner values: when none of them can
                // beat the running extreme, the blend is not needed.
                let cell = self.sampler.cell(p);
                let v = &cell.values;
                let beats = if maximum { v.iter().any(|&c| c > best.get()) } else { v.iter().any(|&c| c < best.get()) };
                if !beats {
                    return true;
                }
                trilinear_blend(&cell.values, cell.frac)
            } else {
                self.scalar(p)
            };
            best.set(if maximum { best.get().max(s) } else { best.get().min(s) });
            // Past the saturation value the classified pixel cannot change any more.
            if maximum {
                best.get() < self.extreme_saturation[1]
            } else {
                best.get() > self.extreme_saturation[0]
            }
        });
    }

    /// [`RayCaster::extreme_serial`] for linear sampling, [`BATCH`] samples at a time: the cells,
    /// their corner extremes and blends are computed lane-parallel, then folded into `best` in
    /// order with the per-sample loop's rules (a sample counts only if a corner beats the running
    /// extreme; the ray stops at saturation), so `best` ends with the same bits.
    #[inline(always)]
    pub(crate) fn extreme_batched(&self, grid: &SampleGrid, maximum: bool, best: &StdCell<f32>) {
        let saturation = self.extreme_saturation[usize::from(maximum)];
        // Folds one sample in; false once the pixel is final.
        let fold = |corner_extreme: f32, s: f32| {
            best.set(fold_extreme(best.get(), corner_extreme, s, maximum));
            !saturated(best.get(), saturation, maximum)
        };
        // The run loop is written out (not march_runs with a closure) so that all of it inlines
        // into the AVX2 build of the block loop.
        let bounds = self.cell_bounds.as_deref().filter(|b| b.maximum == maximum);
        // With the sample bounds, no block walk: a coarse scan over segments, then each batch
        // tests its cells' groups (and, where the steps are too long for the scan, its blocks first).
        let skip = if bounds.is_some() { Skip::Never } else { Skip::Extreme { maximum, best } };
        let mut cursor = self.cursor(grid, skip);
        let mut scan = SegmentScan::NONE;
        while let Some((from, to)) = self.next_run(grid, &mut cursor, skip) {
            let mut k = from;
            while k <= to {
                match grid.next_piece(&mut k, to) {
                    Piece::End(end) => {
                        // An end sample (its own position) whose group cannot beat the extreme
                        // changes nothing: its cell is not read.
                        let p = grid.sample(end).0;
                        if let Some(bounds) = bounds {
                            if !beats(bounds.bound(self.sampler.base_of(p)), best.get(), maximum) {
                                continue;
                            }
                        }
                        // Written out, not a closure: a closure called twice is compiled on its
                        // own, without the AVX2 features of the block loop.
                        let cell = self.sampler.cell(p);
                        let v = cell.values.iter().copied();
                        let e = if maximum { v.fold(f32::NEG_INFINITY, f32::max) } else { v.fold(f32::INFINITY, f32::min) };
                        if !fold(e, trilinear_blend(&cell.values, cell.frac)) {
                            return;
                        }
                    }
                    Piece::Batch { first, n } => {
                        if let Some(bounds) = bounds.filter(|_| grid.coarse_scan) {
                            // The coarse scan first: whole segments whose groups cannot beat the
                            // running extreme (which only improves, so a pass stays valid).
                            if !scan.covers(first) {
                                let starts = grid.segment_starts(first, self.avx2);
                                let beat = self.sampler.near_may_beat(
                                    bounds.near_for(&grid.dp),
                                    &starts,
                                    best.get(),
                                    maximum,
                                    self.avx2,
                                );
                                scan = SegmentScan::new(first, !beat);
                            }
                            if let Some(next) = scan.pass_from(first) {
                                match grid.resume_after(next, to) {
                                    Some(resume) => k = resume,
                                    None => break,
                                }
                                continue;
                            }
                        }
                        let p = grid.positions(first, self.avx2);
                        if let Some(bounds) = bounds {
                            // After the coarse scan, the group bounds alone: a batch the scan let
                            // through mostly beats its 8³ blocks too, so testing them was one more
                            // read to wait on before the group read (x1.08-1.12 on the CT and MNI
                            // MIP without it).
                            // Without the scan (long steps), the blocks first, then the groups.
                            if (!grid.coarse_scan
                                && !self.sampler.blocks_may_beat(&self.minmax, &p, best.get(), n, maximum, self.avx2))
                                || !self.sampler.cells_may_beat(bounds, &p, best.get(), n, self.avx2)
                            {
                                continue;
                            }
                        }
                        let cells = self.sampler.cells(&p);
                        let extremes = corner_extreme_batch(&cells, maximum, self.avx2);
                        let s = trilinear_blend_batch(&cells, self.avx2);
                        for l in 0..n {
                            if !fold(extremes[l], s[l]) {
                                return;
                            }
                        }
                    }
                }
            }
        }
    }
}

/// MIP's (`maximum`) or MinIP's rule for one sample: `s` counts only where a corner of its cell
/// (`corner_extreme`, the largest or smallest) beats the running extreme `best` (the interpolant
/// lies between the corners, so where none beats it the blend is not needed).
#[inline(always)]
pub(crate) fn fold_extreme(best: f32, corner_extreme: f32, s: f32, maximum: bool) -> f32 {
    if maximum && corner_extreme > best {
        best.max(s)
    } else if !maximum && corner_extreme < best {
        best.min(s)
    } else {
        best
    }
}

/// A MIP (`maximum`) or MinIP guess `g` moved by `by` away from the extreme: below it for MIP,
/// above it for MinIP, so that a ray whose extreme is near the guess still beats it.
#[inline(always)]
pub(crate) fn lowered_guess(g: f32, by: f32, maximum: bool) -> f32 {
    if maximum {
        g - by
    } else {
        g + by
    }
}

/// Whether the running extreme has reached the saturation value: the pixel is final.
#[inline(always)]
pub(crate) fn saturated(best: f32, saturation: f32, maximum: bool) -> bool {
    if maximum {
        best >= saturation
    } else {
        best <= saturation
    }
}

/// Rays per MIP or MinIP packet (see [`RayCaster::extreme_packet`]).
pub(crate) const PACKET: usize = BATCH;

/// The most lanes of a packet that missed their guess which are cast again one by one; more are
/// cast again as a packet.
pub(crate) const PACKET_RECAST_FROM: usize = 4;

/// Where a ray's coarse scan stands (see [`NearGrid`](crate::cell_bounds::NearGrid)): from sample `from`, segment `j` (samples
/// `from + SEGMENT * j ..`) may be passed over where bit `j` of `pass` is set. One batch of
/// reads answers for `BATCH` segments; the fine tests take over in the segments it cannot pass.
#[derive(Clone, Copy)]
pub(crate) struct SegmentScan {
    pub(crate) from: i64,
    pub(crate) pass: u32,
}

impl SegmentScan {
    /// A scan that covers no sample.
    pub(crate) const NONE: SegmentScan = SegmentScan { from: i64::MIN / 4, pass: 0 };

    /// Whether sample `k` lies in the scanned segments.
    #[inline(always)]
    pub(crate) fn covers(&self, k: i64) -> bool {
        (0..(SEGMENT * BATCH) as i64).contains(&(k - self.from))
    }

    /// If sample `k`'s segment may be passed over: the first sample after it and the passable
    /// segments that follow it.
    #[inline(always)]
    pub(crate) fn pass_from(&self, k: i64) -> Option<i64> {
        if !self.covers(k) {
            return None;
        }
        let j = (k - self.from) / SEGMENT as i64;
        let run = (self.pass >> j).trailing_ones();
        (run > 0).then(|| self.from + SEGMENT as i64 * (j + i64::from(run)))
    }

    /// The scan from `k` on with the segments whose lanes are set in `pass`.
    #[inline(always)]
    pub(crate) fn new(k: i64, pass: u32) -> Self {
        SegmentScan { from: k, pass: pass & ((1 << BATCH) - 1) }
    }
}
