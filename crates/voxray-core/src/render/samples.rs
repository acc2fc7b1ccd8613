//! The samples of a ray: its sample grid ([`SampleGrid`]), the march over it, and the runs of
//! samples that empty-space skipping leaves (cursors over the block walk).

use crate::math::slab;
use crate::render::ray::Span;
use crate::render::{RayCaster, Skip};
use crate::skip::cell_bounds::{NEAR_MAX_STEP, SEGMENT};
use crate::skip::BlockWalk;
use crate::voxel::{Voxel, BATCH};

impl<T: Voxel> RayCaster<'_, T> {
    /// Visits the samples of the interval: `visit(position in index space, t, segment length,
    /// is_full_step)`; stops early when `visit` returns false. Samples in blocks that `skip`
    /// rules out are not visited; every other sample keeps the position and segment length it
    /// has without skipping, so skipping never changes the image.
    #[inline(always)]
    pub(crate) fn march(&self, ray: &Span, skip: Skip<'_>, mut visit: impl FnMut([f32; 3], f64, f32, bool) -> bool) {
        self.march_runs(ray, skip, |grid, from, to| {
            for k in from..=to {
                let (p, t, seg, full) = grid.sample(k);
                if !visit(p, t, seg, full) {
                    return false;
                }
            }
            true
        });
    }

    /// Like [`RayCaster::march`], but hands over whole runs of consecutive samples
    /// (`run(grid, first k, last k)`), so that an integrator can keep its sample loop in one
    /// function; [`SampleGrid::sample`] gives each sample's position and segment.
    #[inline(always)]
    pub(crate) fn march_runs(&self, ray: &Span, skip: Skip<'_>, mut run: impl FnMut(&SampleGrid, i64, i64) -> bool) {
        let grid = self.sample_grid(ray);
        let mut cursor = self.cursor(&grid, skip);
        while let Some((from, to)) = self.next_run(&grid, &mut cursor, skip) {
            if !run(&grid, from, to) {
                return;
            }
        }
    }

    /// The samples of an interval: `anchor + k·step` for `k0 <= k <= k1`.
    #[inline(always)]
    pub(crate) fn sample_grid(&self, ray: &Span) -> SampleGrid {
        let Span { di, anchor, ta, tb, sample_origin: o, sample_offset, ends, .. } = *ray;
        let step = self.step;
        // A tolerance of 1e-4 steps keeps samples that lie on the interval's ends up to rounding.
        let first = |t: f64| ceil_i64((t - anchor) / step - 1e-4);
        let last = |t: f64| ((t - anchor) / step + 1e-4).floor() as i64;
        // Sample k sits at `base + k·dp`, a pure function of k, so skipping (which changes where
        // runs start) never moves a sample by a rounding error.
        SampleGrid {
            ray: *ray,
            step,
            step_f32: step as f32,
            inv_step: self.inv_step,
            k0: first(ta),
            k1: last(tb),
            end_k: [first(ends[0]), last(ends[1])],
            shifted: sample_offset != [0.0; 3],
            base: [o[0] + anchor * di[0], o[1] + anchor * di[1], o[2] + anchor * di[2]],
            dp: [di[0] * step, di[1] * step, di[2] * step],
            coarse_scan: di.iter().all(|d| (d * step).abs() <= NEAR_MAX_STEP),
        }
    }

    /// Starts walking the runs of `grid` that `skip` leaves.
    pub(crate) fn cursor(&self, grid: &SampleGrid, skip: Skip<'_>) -> RunCursor {
        self.cursor_within(grid, skip, [f64::NEG_INFINITY, f64::INFINITY])
    }

    /// [`RayCaster::cursor`] for a ray known to be in no drawn block outside `[t_first, t_last]`
    /// (a [`StartDepth`] interval; only with `Skip::Transparent`).
    pub(crate) fn cursor_within(&self, grid: &SampleGrid, skip: Skip<'_>, [t_first, t_last]: [f64; 2]) -> RunCursor {
        if grid.k1 < grid.k0 {
            // The interval is shorter than a step and holds no grid point: one sample for all of
            // it (SampleGrid::sample handles k0 > k1).
            return RunCursor { k: grid.k0, t_enter: 0.0, t_stop: 0.0, state: RunState::Whole(grid.k0), walk: None };
        }
        if !self.skipping || matches!(skip, Skip::Never) {
            return RunCursor { k: grid.k0, t_enter: 0.0, t_stop: 0.0, state: RunState::Whole(grid.k1), walk: None };
        }
        let Span { oi, di, inv_di, ta, tb, .. } = grid.ray;
        let (start, stop) = if matches!(skip, Skip::Transparent(_)) {
            // Outside the box of the drawn blocks every block is transparent: walk only inside it.
            let Some(interval) = self.drawn_interval(&grid.ray, [t_first, t_last]) else { return RunCursor::done() };
            interval
        } else {
            (ta, tb)
        };
        RunCursor {
            k: grid.k0,
            t_enter: start,
            t_stop: stop,
            state: RunState::Walk,
            walk: Some(BlockWalk::new(
                // Composite rays walk the fine grid, MIP the coarse one (see MinMaxGrid::fine).
                if matches!(skip, Skip::Transparent(_)) { self.minmax.finest() } else { &self.minmax },
                oi,
                di,
                inv_di,
                start,
            )),
        }
    }

    /// The samples `(first k, last k)` of `grid` that may lie in a drawn block, for a ray known to
    /// be in none outside `[t_first, t_last]` (a [`StartDepth`] interval): those inside the box
    /// of the drawn blocks, as [`RayCaster::cursor_within`] bounds its walk, as one run; `None`
    /// if there are none. A composite ray that takes this range instead of a block walk must
    /// pass over the batches of hidden cells itself ([`RayCaster::composite_some`]).
    #[inline(always)]
    pub(crate) fn drawn_range(&self, grid: &SampleGrid, t_range: [f64; 2]) -> Option<(i64, i64)> {
        if grid.k1 < grid.k0 {
            // Shorter than a step: its one sample (see `cursor_within`).
            return Some((grid.k0, grid.k0));
        }
        let (start, stop) = self.drawn_interval(&grid.ray, t_range)?;
        // As `next_run` takes a run: the first sample at or after the start.
        let first = grid.k0.max(ceil_i64((start - grid.ray.anchor) * grid.inv_step));
        let last = grid.last_before(stop);
        (first <= last).then_some((first, last))
    }

    /// The part `(start, stop)` of a composite ray's interval that may meet a drawn block: inside
    /// the box of the drawn fine blocks and `[t_first, t_last]` (a [`StartDepth`] interval);
    /// `None` if there is none.
    #[inline(always)]
    pub(crate) fn drawn_interval(&self, ray: &Span, [t_first, t_last]: [f64; 2]) -> Option<(f64, f64)> {
        let Span { oi, di, inv_di, ta, tb, .. } = *ray;
        let Some([lo, hi]) = self.visible_blocks.as_deref().map(|v| v.fine_bounds) else { return Some((ta, tb)) };
        let (v0, v1) = slab(oi, di, inv_di, lo, hi).filter(|_| lo[0] <= hi[0])?;
        let (start, stop) = (ta.max(v0).max(t_first), tb.min(v1).min(t_last));
        (start <= stop).then_some((start, stop))
    }

    /// The next run `(first k, last k)` of samples not ruled out by `skip`, or `None` at the end.
    /// Skipped blocks cost one table read and one DDA step; only a block that is drawn works out
    /// which samples it holds (sample k belongs to the block whose `[t_enter, t_exit)` holds t_k).
    pub(crate) fn next_run(&self, grid: &SampleGrid, c: &mut RunCursor, skip: Skip<'_>) -> Option<(i64, i64)> {
        match c.state {
            RunState::Done => return None,
            RunState::Whole(last) => {
                c.state = RunState::Done;
                return Some((c.k, last));
            }
            RunState::Walk => {}
        }
        let (anchor, tb, k1) = (grid.ray.anchor, c.t_stop, grid.k1);
        let inv_step = grid.inv_step;
        let k_stop = grid.last_before(tb);
        let RunCursor { k, t_enter, state, walk, .. } = c;
        let walk = walk.as_mut()?;
        let search = RunSearch { k, t_enter, state, anchor, inv_step, tb, k1, k_stop };
        match skip {
            Skip::Transparent(visible) => next_visible_run(walk, visible, search),
            Skip::Extreme { maximum: true, best } => next_extreme_run::<true>(walk, &self.minmax.ranges, best.get(), search),
            Skip::Extreme { maximum: false, best } => next_extreme_run::<false>(walk, &self.minmax.ranges, best.get(), search),
            // `cursor` makes no walk for `Skip::Never`.
            Skip::Never => None,
        }
    }
}

/// The sample grid of one ray: where sample `k` is and how long a segment it stands for.
pub(crate) struct SampleGrid {
    pub(crate) ray: Span,
    pub(crate) step: f64,
    pub(crate) step_f32: f32,
    /// `1 / step`, computed once per render (not per run: divisions are slow).
    pub(crate) inv_step: f64,
    /// The first and last samples of the runs (of the whole ray, or of a partial ray's part).
    pub(crate) k0: i64,
    pub(crate) k1: i64,
    /// The whole ray's first and last samples, whose segments reach the ends `ray.ends`: `[k0,
    /// k1]` except for a partial ray.
    pub(crate) end_k: [i64; 2],
    /// Whether positions are moved by `ray.sample_offset` (a partial ray's box).
    pub(crate) shifted: bool,
    pub(crate) base: [f64; 3],
    pub(crate) dp: [f64; 3],
    /// Whether the step is short enough for the coarse scans (see [`NearGrid`](crate::cell_bounds::NearGrid)).
    pub(crate) coarse_scan: bool,
}

/// The next piece of a run for the batched loops (see [`SampleGrid::next_piece`]).
pub(crate) enum Piece {
    /// An end sample of the interval: it has its own position and segment, so it takes the
    /// per-sample step.
    End(i64),
    /// `n` (at most [`BATCH`]) full-step samples from `first`.
    Batch { first: i64, n: usize },
}

impl SampleGrid {
    /// The next piece of the run `*k..=to` (`*k <= to`), and moves `*k` past it: the interval's
    /// end samples one at a time, the full steps between them in batches.
    #[inline(always)]
    pub(crate) fn next_piece(&self, k: &mut i64, to: i64) -> Piece {
        let first = *k;
        if first == self.k0 || first == self.k1 {
            *k += 1;
            return Piece::End(first);
        }
        let last_full = if to == self.k1 { to - 1 } else { to };
        let n = ((last_full - first + 1) as usize).min(BATCH);
        *k += n as i64;
        Piece::Batch { first, n }
    }

    /// The index-space positions of the full-step samples `k .. k + BATCH` (`[axis][lane]`),
    /// the same bits as [`SampleGrid::sample`] gives them one by one.
    #[inline(always)]
    pub(crate) fn positions(&self, k: i64, avx2: bool) -> [[f32; BATCH]; 3] {
        self.positions_every(k, 1, avx2)
    }

    /// The positions of samples `k + SEGMENT * l` for the 8 lanes, the first samples of 8
    /// consecutive segments.
    #[inline(always)]
    pub(crate) fn segment_starts(&self, k: i64, avx2: bool) -> [[f32; BATCH]; 3] {
        self.positions_every(k, SEGMENT, avx2)
    }

    /// The positions of samples `k + stride * l` for the 8 lanes, the same bits as
    /// [`SampleGrid::sample`] gives them one by one.
    #[inline(always)]
    pub(crate) fn positions_every(&self, k: i64, stride: usize, avx2: bool) -> [[f32; BATCH]; 3] {
        #[cfg(target_arch = "x86_64")]
        if avx2 {
            debug_assert!(crate::simd::has_avx2());
            // SAFETY: callers pass `avx2` only where the CPU has it.
            #[allow(unsafe_code)]
            let p = unsafe { crate::sample::avx2::positions(&self.base, &self.dp, k, stride) };
            return self.shift(p);
        }
        let mut p = [[0f32; BATCH]; 3];
        for a in 0..3 {
            for l in 0..BATCH {
                p[a][l] = (self.base[a] + (k + (stride * l) as i64) as f64 * self.dp[a]) as f32;
            }
        }
        self.shift(p)
    }

    /// Positions moved into a partial ray's box (see [`Span::sample_offset`]); unchanged otherwise.
    #[inline(always)]
    fn shift(&self, mut p: [[f32; BATCH]; 3]) -> [[f32; BATCH]; 3] {
        if self.shifted {
            for (axis, offset) in p.iter_mut().zip(self.ray.sample_offset) {
                for v in axis.iter_mut() {
                    *v -= offset;
                }
            }
        }
        p
    }

    /// The last sample of a run that reaches `stop`: k1 at the interval's end; where a walk or a
    /// range stops early (the box of drawn blocks), one sample past the stop for rounding (a
    /// sample too many is transparent there, and so harmless).
    #[inline(always)]
    pub(crate) fn last_before(&self, stop: f64) -> i64 {
        if stop >= self.ray.tb {
            self.k1
        } else {
            ceil_i64((stop - self.ray.anchor) * self.inv_step).min(self.k1)
        }
    }

    /// Where a run `..=to` goes on after a coarse scan passed over its samples up to `next`
    /// (exclusive): there, or at the interval's last sample, which has a position of its own and
    /// is always taken; `None` when the run is over.
    #[inline(always)]
    pub(crate) fn resume_after(&self, next: i64, to: i64) -> Option<i64> {
        if next <= to {
            Some(next)
        } else if to == self.k1 {
            Some(to)
        } else {
            None
        }
    }

    /// `(index-space position, t, segment length, is a full step)` of sample `k`.
    #[inline(always)]
    pub(crate) fn sample(&self, k: i64) -> ([f32; 3], f64, f32, bool) {
        let Span { di, sample_origin: o, sample_offset: off, .. } = self.ray;
        let kf = k as f64;
        if k != self.end_k[0] && k != self.end_k[1] {
            // The common case: a full step, position straight from k.
            let (b, d) = (&self.base, &self.dp);
            let t = self.ray.anchor + kf * self.step;
            let p = [(b[0] + kf * d[0]) as f32, (b[1] + kf * d[1]) as f32, (b[2] + kf * d[2]) as f32];
            let p = if self.shifted { [p[0] - off[0], p[1] - off[1], p[2] - off[2]] } else { p };
            return (p, t, self.step_f32, true);
        }
        let (t, seg) = self.end_sample(k);
        let p = [(o[0] + t * di[0]) as f32, (o[1] + t * di[1]) as f32, (o[2] + t * di[2]) as f32];
        let p = if self.shifted { [p[0] - off[0], p[1] - off[1], p[2] - off[2]] } else { p };
        (p, t, seg as f32, false)
    }

    /// `(t, segment length)` of the whole ray's first or last sample `k`.
    #[inline(always)]
    pub(crate) fn end_sample(&self, k: i64) -> (f64, f64) {
        let [ta, tb] = self.ray.ends;
        let [k0, k1] = self.end_k;
        if k1 < k0 {
            // No grid point in the interval: one sample in its middle for all of it.
            (0.5 * (ta + tb), tb - ta)
        } else {
            let t = self.ray.anchor + k as f64 * self.step;
            let seg_start = if k == k0 { ta } else { t - 0.5 * self.step };
            let seg_end = if k == k1 { tb } else { t + 0.5 * self.step };
            // The ends may sit a rounding error outside the interval; clamp them onto it.
            (t.clamp(ta, tb), (seg_end - seg_start).max(0.0))
        }
    }

    /// Where sample `k` lies along the ray (`t`), as [`SampleGrid::sample`] places it.
    #[inline(always)]
    pub(crate) fn sample_t(&self, k: i64) -> f64 {
        if k != self.end_k[0] && k != self.end_k[1] {
            self.ray.anchor + k as f64 * self.step
        } else {
            self.end_sample(k).0
        }
    }
}

/// [`RayCaster::next_run`] for MIP (`MAXIMUM`) and MinIP: passes over the blocks whose range
/// cannot beat `best` (the running extreme, fixed while the walk looks for the next run), then
/// makes a run of the one block that can. Each block is decided when the ray reaches it, since
/// the extreme rises (or falls) as the ray goes.
#[inline(always)]
pub(crate) fn next_extreme_run<const MAXIMUM: bool>(
    walk: &mut BlockWalk,
    ranges: &[[f32; 2]],
    best: f32,
    mut s: RunSearch<'_>,
) -> Option<(i64, i64)> {
    // The walk's end (`usize::MAX`) cannot be passed over: it ends the run at `k_stop`.
    let prunable = |block: usize| ranges.get(block).is_some_and(|r| if MAXIMUM { r[1] <= best } else { r[0] >= best });
    if *s.k > s.k1 {
        return s.stop();
    }
    loop {
        let (block, t_exit) = walk.next_block();
        if prunable(block) {
            if t_exit >= s.tb {
                return s.stop();
            }
            *s.t_enter = t_exit;
            continue;
        }
        // A run of this one block; the next run may start at its exit.
        let ends = t_exit >= s.tb || block == usize::MAX;
        if let Some(run) = s.take(t_exit, ends, t_exit, ends) {
            return Some(run);
        }
        if ends || *s.k > s.k1 {
            return s.stop();
        }
    }
}

/// One search of [`RayCaster::next_run`]: the parts of a [`RunCursor`] it moves (borrowed apart
/// from its walk) and the ray's sample grid.
pub(crate) struct RunSearch<'c> {
    k: &'c mut i64,
    t_enter: &'c mut f64,
    state: &'c mut RunState,
    anchor: f64,
    inv_step: f64,
    /// Where the walk ends.
    tb: f64,
    k1: i64,
    /// The last sample of a run that reaches the walk's end.
    k_stop: i64,
}

impl RunSearch<'_> {
    /// Ends the walk: no more runs.
    fn stop(&mut self) -> Option<(i64, i64)> {
        *self.state = RunState::Done;
        None
    }

    /// The samples of the run from the entry to `run_exit` (to `k_stop` where it reaches the
    /// walk's end, `run_ends`): the first at or after the entry, the last before the exit. Then
    /// moves the cursor on to `resume`, or ends the walk (`done`). `None` if the run holds no
    /// sample.
    #[inline(always)]
    fn take(&mut self, run_exit: f64, run_ends: bool, resume: f64, done: bool) -> Option<(i64, i64)> {
        let first = (*self.k).max(ceil_i64((*self.t_enter - self.anchor) * self.inv_step));
        let last = if run_ends { self.k_stop } else { (ceil_i64((run_exit - self.anchor) * self.inv_step) - 1).min(self.k1) };
        if done {
            *self.state = RunState::Done;
        } else {
            *self.k = (*self.k).max(last + 1);
            *self.t_enter = resume;
        }
        (first <= last).then_some((first, last))
    }
}

/// [`RayCaster::next_run`] for [`Skip::Transparent`]: passes over the hidden blocks, then makes
/// one run of the drawn blocks that follow (long runs keep the batched sample loops full). A step
/// over a hidden block is a DDA step, a table read and two compares.
#[inline(always)]
pub(crate) fn next_visible_run(walk: &mut BlockWalk, visible: &[bool], mut s: RunSearch<'_>) -> Option<(i64, i64)> {
    // The walk's end (`usize::MAX`) counts as drawn: it ends the run at `k_stop`.
    let drawn = |block: usize| visible.get(block).copied().unwrap_or(true);
    while *s.k <= s.k1 {
        let (mut block, mut t_exit) = walk.next_block();
        while !drawn(block) {
            if t_exit >= s.tb {
                return s.stop();
            }
            *s.t_enter = t_exit;
            (block, t_exit) = walk.next_block();
        }
        // The run ends where the ray leaves its last drawn block (`run_exit`); `resume` is where
        // the next one may start (after the hidden block that ended this one).
        let mut run_exit = t_exit;
        let mut run_ends = t_exit >= s.tb || block == usize::MAX;
        let (mut resume, mut done) = (t_exit, run_ends);
        while !run_ends {
            let (next, t_next) = walk.next_block();
            let next_ends = t_next >= s.tb || next == usize::MAX;
            resume = t_next;
            if !drawn(next) {
                done = next_ends;
                break;
            }
            run_exit = t_next;
            (run_ends, done) = (next_ends, next_ends);
        }
        if let Some(run) = s.take(run_exit, run_ends, resume, done) {
            return Some(run);
        }
        if done {
            return None;
        }
    }
    s.stop()
}

/// `ceil` without a libm call (the baseline x86-64 target has no rounding instruction).
#[inline(always)]
pub(crate) fn ceil_i64(x: f64) -> i64 {
    let i = x as i64;
    if (i as f64) < x {
        i + 1
    } else {
        i
    }
}

/// Where [`RayCaster::next_run`] stands.
pub(crate) struct RunCursor {
    pub(crate) k: i64,
    pub(crate) t_enter: f64,
    /// Where the walk ends: the interval's end, or earlier where the ray leaves the box of the
    /// blocks that can be drawn.
    pub(crate) t_stop: f64,
    pub(crate) state: RunState,
    pub(crate) walk: Option<BlockWalk>,
}

impl RunCursor {
    /// A cursor with no more runs.
    pub(crate) fn done() -> Self {
        RunCursor { k: 0, t_enter: 0.0, t_stop: 0.0, state: RunState::Done, walk: None }
    }
}

#[derive(Clone, Copy)]
pub(crate) enum RunState {
    /// One run from `k` to the given last sample, then done.
    Whole(i64),
    /// Walking the blocks.
    Walk,
    Done,
}
