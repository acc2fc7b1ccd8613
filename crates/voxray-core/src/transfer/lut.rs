//! Transfer functions tabulated per render: [`ScalarLut`] (in stored units, opacity corrected
//! for the step), its entries and batch lookups, and the per-segment opacity correction.

use crate::error::{Error, Result};
use crate::transfer::{avx2, Classifier};
use crate::voxel::BATCH;

/// `1 - (1 - alpha)^(length / unit_distance)`: the opacity of a segment `length` long, for a
/// material whose opacity per `unit_distance` is `alpha` (VTK's opacity correction).
#[inline]
pub fn correct_opacity(alpha: f32, length_over_unit: f32) -> f32 {
    if alpha <= 0.0 {
        0.0
    } else if alpha >= 1.0 {
        1.0
    } else if length_over_unit == 1.0 {
        // A step of one unit distance (the common case: 1-voxel steps of 1 mm voxels): powf's
        // exact result for the exponent 1, without the libm call, which in the AVX2 sample loop
        // also spills the vector registers.
        1.0 - (1.0 - alpha)
    } else {
        1.0 - (1.0 - alpha).powf(length_over_unit)
    }
}

/// One lookup-table entry: colour, the opacity corrected for a full step, and the raw opacity
/// (per unit distance) for partial steps and for blend modes that use it uncorrected.
// repr(C): the AVX2 classify-first kernel gathers the fields by offset (rgb 0-2, alpha 4).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
pub struct LutEntry {
    pub rgb: [f32; 3],
    pub alpha_step: f32,
    pub alpha: f32,
}

impl LutEntry {
    #[inline(always)]
    fn lerp(a: &LutEntry, b: &LutEntry, t: f32) -> LutEntry {
        LutEntry {
            rgb: [
                a.rgb[0] + (b.rgb[0] - a.rgb[0]) * t,
                a.rgb[1] + (b.rgb[1] - a.rgb[1]) * t,
                a.rgb[2] + (b.rgb[2] - a.rgb[2]) * t,
            ],
            alpha_step: a.alpha_step + (b.alpha_step - a.alpha_step) * t,
            alpha: a.alpha + (b.alpha - a.alpha) * t,
        }
    }
}

/// Colour and opacity tabulated over a value domain, evaluated with linear interpolation between
/// entries (continuous data) or by the nearest integer (labels).
#[derive(Clone, Debug)]
pub struct ScalarLut {
    entries: Vec<LutEntry>,
    /// `(r, g, b, alpha_step)` of each entry, packed for the composite fast path.
    step_rgba: Vec<[f32; 4]>,
    /// Value at entry 0.
    lo: f32,
    /// Entries per value unit.
    scale: f32,
    last: f32,
    labels: bool,
    /// `visible_before[i]` = number of entries before `i` with non-zero opacity, for O(1) "is any
    /// value in this range visible" queries (empty-space skipping).
    visible_before: Vec<u32>,
}

/// What [`ScalarLut::any_visible`] depends on; see [`ScalarLut::visibility_key`].
#[derive(Clone, Debug, PartialEq)]
pub struct VisibilityKey {
    lo: u32,
    scale: u32,
    last: u32,
    labels: bool,
    visible_before: Vec<u32>,
}

/// Continuous tables have this many entries: 4x VTK's minimum of 1024, far below 8-bit
/// resolution for the smooth functions people use, and small enough (64 KiB for the composite
/// fast path) to stay in cache.
pub const CONTINUOUS_LUT_SIZE: usize = 4096;

/// Label tables are dense over the volume's id range up to this many ids.
pub const MAX_DENSE_LABELS: i64 = 1 << 24;
/// The largest label id magnitude: every integer up to it is exact in an f64.
pub const MAX_LABEL_VALUE: f64 = 9_007_199_254_740_992.0;

impl ScalarLut {
    /// Tabulates `classifier` with opacity corrected for steps of `step_over_unit` (= sample
    /// distance / opacity unit distance). Continuous functions are tabulated over their own node
    /// range (they are constant outside it, so values beyond it clamp to the end entries and an
    /// outlier voxel cannot dilute the table); label tables are dense over the volume's
    /// `data_range`.
    pub fn new(classifier: &Classifier, data_range: (f64, f64), step_over_unit: f32) -> Result<Self> {
        match classifier {
            Classifier::Continuous { color, opacity } => {
                let (c0, c1) = color.x_range();
                let (o0, o1) = opacity.x_range();
                let lo = c0.min(o0);
                let hi = c1.max(o1);
                let n = CONTINUOUS_LUT_SIZE;
                let span = if hi > lo { hi - lo } else { 1.0 };
                if !span.is_finite() {
                    return Err(Error::tf(
                        "color/opacity",
                        format!("together the functions span x = {lo:e} to {hi:e}, wider than the largest float; narrow them"),
                    ));
                }
                let entries = (0..n)
                    .map(|i| {
                        let x = lo + span * i as f64 / (n - 1) as f64;
                        let rgb = color.eval(x);
                        let a = opacity.eval(x)[0] as f32;
                        LutEntry {
                            rgb: [rgb[0] as f32, rgb[1] as f32, rgb[2] as f32],
                            alpha_step: correct_opacity(a, step_over_unit),
                            alpha: a,
                        }
                    })
                    .collect();
                Ok(ScalarLut::finish(entries, lo as f32, ((n - 1) as f64 / span) as f32, false))
            }
            Classifier::Labels(table) => {
                // Ids past 2^53 are not integers a float holds exactly (and `as i64` saturates).
                if !(data_range.0.abs() <= MAX_LABEL_VALUE && data_range.1.abs() <= MAX_LABEL_VALUE) {
                    return Err(Error::tf(
                        "labels",
                        format!(
                            "the volume's values span {:e}..{:e}, beyond the label ids of +-2^53; is this really a label volume?",
                            data_range.0, data_range.1
                        ),
                    ));
                }
                let lo = ScalarLut::first_label_id(data_range);
                let hi = data_range.1.round() as i64;
                if hi - lo >= MAX_DENSE_LABELS {
                    return Err(Error::tf(
                        "labels",
                        format!("label ids span {lo}..{hi}, more than {MAX_DENSE_LABELS} ids; is this really a label volume?"),
                    ));
                }
                let entries = (lo..=hi)
                    .map(|id| {
                        let [r, g, b, a] = table.get(id);
                        LutEntry { rgb: [r, g, b], alpha_step: correct_opacity(a, step_over_unit), alpha: a }
                    })
                    .collect();
                Ok(ScalarLut::finish(entries, lo as f32, 1.0, true))
            }
        }
    }

    /// The id of a label table's entry 0 for a volume whose values span `data_range`.
    pub fn first_label_id(data_range: (f64, f64)) -> i64 {
        data_range.0.round() as i64
    }

    /// This table read from stored voxels: a value `v = slope · s + intercept` falls where the
    /// stored number `s` now falls, so the renderer looks up stored samples without decoding them.
    /// The identity leaves the table as it is, bit for bit.
    pub fn in_stored_units(mut self, rescale: crate::volume::Rescale) -> Self {
        if !rescale.is_identity() {
            // x = (v - lo) · scale = (s - (lo - intercept) / slope) · (scale · slope).
            self.lo = rescale.stored(f64::from(self.lo)) as f32;
            self.scale = (f64::from(self.scale) * rescale.slope) as f32;
        }
        self
    }

    /// The entry of a label table that id `v` (stored units) rounds to, not clamped (it may lie
    /// past the last), or `None` below the first: how per-label settings are indexed.
    pub fn label_entry(&self, v: f32) -> Option<usize> {
        let x = (v - self.lo) * self.scale;
        // Also `None` for NaN.
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        if !(x >= -0.5) {
            return None;
        }
        Some((x + 0.5) as usize)
    }

    fn finish(entries: Vec<LutEntry>, lo: f32, scale: f32, labels: bool) -> Self {
        let mut visible_before = Vec::with_capacity(entries.len() + 1);
        let mut count = 0u32;
        visible_before.push(0);
        for e in &entries {
            count += u32::from(e.alpha > 0.0);
            visible_before.push(count);
        }
        let last = (entries.len() - 1) as f32;
        let step_rgba = entries.iter().map(|e| [e.rgb[0], e.rgb[1], e.rgb[2], e.alpha_step]).collect();
        ScalarLut { entries, step_rgba, lo, scale, last, labels, visible_before }
    }

    /// The entries, in order (for ports such as the GPU crate, which upload the table as it is
    /// and repeat [`ScalarLut::lookup`]'s index maths).
    pub fn entries(&self) -> &[LutEntry] {
        &self.entries
    }

    /// `(value at entry 0, entries per value unit, label table?)`: the index maths of
    /// [`ScalarLut::lookup`] is `x = clamp((v - lo) * scale, 0, len - 1)`, then the nearest
    /// entry for a label table and linear interpolation between entries otherwise.
    pub fn domain(&self) -> (f32, f32, bool) {
        (self.lo, self.scale, self.labels)
    }

    /// Whether [`ScalarLut::any_visible`] answers every query as it did for the table `key` was
    /// taken from (see [`ScalarLut::visibility_key`]).
    pub fn same_visibility(&self, key: &VisibilityKey) -> bool {
        key.lo == self.lo.to_bits()
            && key.scale == self.scale.to_bits()
            && key.last == self.last.to_bits()
            && key.labels == self.labels
            && key.visible_before == self.visible_before
    }

    /// Everything [`ScalarLut::any_visible`] reads, so that what it decided per block can be
    /// kept for the next render with a table that draws the same values (colour and opacity
    /// changes that keep every zero a zero and every non-zero a non-zero).
    pub fn visibility_key(&self) -> VisibilityKey {
        VisibilityKey {
            lo: self.lo.to_bits(),
            scale: self.scale.to_bits(),
            last: self.last.to_bits(),
            labels: self.labels,
            visible_before: self.visible_before.clone(),
        }
    }

    /// Whether any value in `[v_min, v_max]` has non-zero opacity: exact for this table, including
    /// the neighbouring entry that linear interpolation between entries reads.
    pub fn any_visible(&self, v_min: f32, v_max: f32) -> bool {
        let x0 = ((v_min - self.lo) * self.scale).clamp(0.0, self.last);
        let x1 = ((v_max - self.lo) * self.scale).clamp(0.0, self.last);
        let (i0, i1) = if self.labels {
            ((x0 + 0.5) as usize, (x1 + 0.5) as usize)
        } else {
            // ceil(x1) for x1 >= 0 without a libm call (the baseline x86-64 target has no
            // rounding instruction, and this runs once per block per render).
            let up = x1 as usize;
            (x0 as usize, (up + usize::from((up as f32) < x1)).min(self.entries.len() - 1))
        };
        self.visible_before[i1 + 1] > self.visible_before[i0]
    }

    /// Colour and opacity at value `v`.
    #[inline(always)]
    pub fn lookup(&self, v: f32) -> LutEntry {
        // Labels are never blended: the nearest integer id decides (locate gives t = 0).
        let (i, j, t) = self.locate(v);
        LutEntry::lerp(&self.entries[i], &self.entries[j], t)
    }

    /// Where `v` falls: the entry below and the weight of the one above (0 for labels).
    #[inline(always)]
    fn locate(&self, v: f32) -> (usize, usize, f32) {
        let x = crate::math::clamp_index((v - self.lo) * self.scale, self.last);
        // Tables have at most MAX_DENSE_LABELS (2^24) entries, within floor_index's domain.
        if self.labels {
            let i = crate::sample::floor_index(x + 0.5) as usize;
            return (i, i, 0.0);
        }
        let i = crate::sample::floor_index(x) as usize;
        (i, (i + 1).min(self.entries.len() - 1), x - i as f32)
    }

    /// `(r, g, b, alpha corrected for a full step)` at `v`: what a composite step needs.
    #[inline(always)]
    pub fn lookup_step(&self, v: f32) -> [f32; 4] {
        let (i, j, t) = self.locate(v);
        let (a, b) = (&self.step_rgba[i], &self.step_rgba[j]);
        [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t, a[3] + (b[3] - a[3]) * t]
    }

    /// What the AVX2 table lookups need of this table, over `table`: `step_rgba` or `entries`,
    /// which have one element per entry.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn geometry<E>(&self, table: &[E]) -> avx2::LutGeometry<E> {
        debug_assert_eq!(table.len(), self.entries.len());
        avx2::LutGeometry {
            table: table.as_ptr(),
            entries: table.len(),
            lo: self.lo,
            scale: self.scale,
            last: self.last,
            labels: self.labels,
        }
    }

    /// [`ScalarLut::lookup_step`] of every lane, with the same arithmetic (so the same bits):
    /// `[channel][lane]`. `avx2`: with AVX2 gathers (only where [`crate::simd::has_avx2`]).
    #[inline(always)]
    pub fn lookup_step_batch(&self, v: &[f32; BATCH], avx2: bool) -> [[f32; BATCH]; 4] {
        self.lookup_step_lanes(v, 0, avx2).unwrap_or([[0.0; BATCH]; 4])
    }

    /// [`ScalarLut::lookup_step_batch`], or `None` when none of the first `n` lanes (`1..=BATCH`)
    /// has a non-zero opacity: the opacities are looked up first, and a transparent batch skips
    /// the colours (with AVX2, 2 gathers instead of 8).
    #[inline(always)]
    pub fn lookup_step_batch_if_visible(&self, v: &[f32; BATCH], n: usize, avx2: bool) -> Option<[[f32; BATCH]; 4]> {
        debug_assert!((1..=BATCH).contains(&n));
        self.lookup_step_lanes(v, n, avx2)
    }

    /// Both batch lookups: `None` when `n > 0` and none of the first `n` lanes is visible.
    #[inline(always)]
    fn lookup_step_lanes(&self, v: &[f32; BATCH], n: usize, avx2: bool) -> Option<[[f32; BATCH]; 4]> {
        #[cfg(target_arch = "x86_64")]
        if avx2 {
            debug_assert!(crate::simd::has_avx2());
            // SAFETY: callers pass `avx2` only where the CPU has it; the table is this one's,
            // with at most MAX_DENSE_LABELS (2^24) entries and `last = len - 1`.
            #[allow(unsafe_code)]
            return unsafe { avx2::lookup_step_if_visible(&self.geometry(&self.step_rgba), v, n) };
        }
        let located: [(usize, usize, f32); BATCH] = std::array::from_fn(|l| self.locate(v[l]));
        let alpha: [f32; BATCH] = std::array::from_fn(|l| {
            let (i, j, t) = located[l];
            let (a, b) = (self.step_rgba[i][3], self.step_rgba[j][3]);
            a + (b - a) * t
        });
        if n > 0 && alpha[..n].iter().all(|&a| a <= 0.0) {
            return None;
        }
        let mut out = [[0f32; BATCH]; 4];
        out[3] = alpha;
        for (l, &(i, j, t)) in located.iter().enumerate() {
            let (a, b) = (&self.step_rgba[i], &self.step_rgba[j]);
            for c in 0..3 {
                out[c][l] = a[c] + (b[c] - a[c]) * t;
            }
        }
        Some(out)
    }

    /// The classify-first sums of 8 lanes' cells: per lane, over the corners `c` in order,
    /// `Σ w[c] · alpha(values[c])` and `Σ w[c] · alpha · rgb` with the raw [`ScalarLut::lookup`]
    /// entries, the same operations as [`crate::render`]'s per-cell blend (so the same bits).
    /// `avx2`: with AVX2 gathers (only where [`crate::simd::has_avx2`]).
    #[inline(always)]
    pub fn classify_first_sums(
        &self,
        values: &[[f32; BATCH]; 8],
        w: &[[f32; BATCH]; 8],
        avx2: bool,
    ) -> ([f32; BATCH], [[f32; BATCH]; 3]) {
        #[cfg(target_arch = "x86_64")]
        if avx2 {
            debug_assert!(crate::simd::has_avx2());
            // SAFETY: callers pass `avx2` only where the CPU has it; the table is this one's,
            // with at most MAX_DENSE_LABELS (2^24) entries (5 floats each, below i32::MAX) and
            // `last = len - 1`.
            #[allow(unsafe_code)]
            return unsafe { avx2::classify_first_sums(&self.geometry(&self.entries), values, w) };
        }
        let mut a_sum = [0f32; BATCH];
        let mut c_sum = [[0f32; BATCH]; 3];
        for c in 0..8 {
            for l in 0..BATCH {
                let e = self.lookup(values[c][l]);
                let wa = w[c][l] * e.alpha;
                a_sum[l] += wa;
                for ch in 0..3 {
                    c_sum[ch][l] += wa * e.rgb[ch];
                }
            }
        }
        (a_sum, c_sum)
    }

    /// The raw opacity (per unit distance) at `v`.
    #[inline(always)]
    pub fn lookup_alpha(&self, v: f32) -> f32 {
        let (i, j, t) = self.locate(v);
        let (a, b) = (self.entries[i].alpha, self.entries[j].alpha);
        a + (b - a) * t
    }
}

#[cfg(test)]
mod tests {
    use crate::transfer::tests::ramp;
    use crate::transfer::{Classifier, LabelTable, MissingLabel, Node, Piecewise};
    use crate::voxel::BATCH;

    use super::*;
    #[test]
    fn tables_whose_span_overflows_are_errors() {
        let color = Piecewise::new("color", vec![Node::linear(-1e308, [0.0; 3]), Node::linear(0.0, [1.0; 3])], (0.0, 1.0))
            .expect("each function alone spans a finite width");
        let opacity = Piecewise::new("opacity", vec![Node::linear(0.0, [0.0]), Node::linear(1e308, [1.0])], (0.0, 1.0))
            .expect("each function alone spans a finite width");
        let both = Classifier::Continuous { color, opacity };
        let err = ScalarLut::new(&both, (0.0, 1.0), 1.0).expect_err("together they overflow");
        assert!(err.to_string().contains("wider than the largest float"), "{err}");
        let labels = Classifier::Labels(LabelTable::new(vec![(1, [1.0, 0.0, 0.0, 1.0])], MissingLabel::Hidden).expect("table"));
        let err = ScalarLut::new(&labels, (0.0, 1e30), 1.0).expect_err("ids past 2^53");
        assert!(err.to_string().contains("2^53"), "{err}");
        let err = ScalarLut::new(&labels, (-9.0e18, 9.0e18), 1.0).expect_err("a span i64 cannot hold");
        assert!(err.to_string().contains("2^53"), "{err}");
    }

    #[test]
    fn label_lut_rounds_and_falls_back() {
        let table = LabelTable::new(vec![(0, [0.0; 4]), (2, [1.0, 0.0, 0.0, 0.25])], MissingLabel::HashedColor { opacity: 0.5 })
            .expect("valid");
        let lut = ScalarLut::new(&Classifier::Labels(table), (0.0, 3.0), 1.0).expect("lut");
        assert_eq!(lut.lookup(2.4).rgb, [1.0, 0.0, 0.0]);
        assert_eq!(lut.lookup(0.3).alpha, 0.0);
        let missing = lut.lookup(1.0);
        assert_eq!(missing.alpha, 0.5);
        assert_eq!(missing.rgb, LabelTable::fallback_color(1));
    }

    /// A table read in stored units looks up a stored number as the value it decodes to, and the
    /// identity leaves the table's bits alone.
    #[test]
    fn stored_units_move_the_domain_only() {
        use crate::volume::Rescale;
        let color =
            Piecewise::new("color", vec![Node::linear(-40.0, [0.1, 0.9, 0.3]), Node::linear(900.0, [1.0, 0.2, 0.6])], (0.0, 1.0))
                .expect("valid");
        let opacity =
            Piecewise::new("opacity", vec![Node::linear(10.0, [0.0]), Node::linear(700.0, [0.8])], (0.0, 1.0)).expect("valid");
        let values = ScalarLut::new(&Classifier::Continuous { color, opacity }, (0.0, 1.0), 0.5).expect("lut");
        assert_eq!(values.clone().in_stored_units(Rescale::IDENTITY).domain(), values.domain());
        let rescale = Rescale { slope: 3.7, intercept: -52.0 };
        let stored = values.clone().in_stored_units(rescale);
        for s in 0..=255 {
            let (a, b) = (stored.lookup(s as f32), values.lookup(rescale.value(s as f64) as f32));
            assert!((a.alpha - b.alpha).abs() < 1e-5 && (a.rgb[0] - b.rgb[0]).abs() < 1e-5, "stored {s}");
            let visible = values.any_visible(rescale.value(s as f64) as f32, rescale.value(s as f64 + 1.0) as f32);
            assert_eq!(stored.any_visible(s as f32, s as f32 + 1.0), visible, "stored {s}");
        }
        // Labels: ids 1000.. stored as 0.., one per step.
        let table = LabelTable::new(vec![(1001, [1.0, 0.0, 0.0, 0.5])], MissingLabel::Hidden).expect("valid");
        let labels = ScalarLut::new(&Classifier::Labels(table), (1000.0, 1003.0), 1.0).expect("lut");
        let stored = labels.in_stored_units(Rescale { slope: 1.0, intercept: 1000.0 });
        assert_eq!(stored.lookup(1.0).alpha, 0.5);
        assert_eq!(stored.lookup(2.0).alpha, 0.0);
        assert_eq!(stored.label_entry(1.0), Some(1));
        assert_eq!(stored.label_entry(-1.0), None);
        assert_eq!(stored.label_entry(7.0), Some(7), "past the last entry: not clamped");
    }

    /// The unit-step shortcut is powf's own result, bit for bit.
    #[test]
    fn unit_step_opacity_is_powf_exactly() {
        for i in 1..10_000 {
            let a = i as f32 / 10_000.0;
            let powf = 1.0 - (1.0 - a).powf(std::hint::black_box(1.0f32));
            assert_eq!(correct_opacity(a, 1.0).to_bits(), powf.to_bits(), "alpha {a}");
        }
    }

    #[test]
    fn opacity_correction_matches_closed_form() {
        assert!((correct_opacity(0.1, 2.0) - (1.0 - 0.9f32 * 0.9)).abs() < 1e-6);
        assert_eq!(correct_opacity(1.0, 0.1), 1.0);
    }

    /// The AVX2 classify-first sums are the portable loop's bits, for labels (nearest entry) and
    /// continuous tables (interpolated), with values outside the table's domain too.
    #[test]
    fn classify_first_sums_match_the_portable_loop() {
        if !crate::simd::has_avx2() {
            return;
        }
        let table = LabelTable::new(
            vec![(0, [0.0; 4]), (2, [1.0, 0.0, 0.0, 0.25]), (5, [0.2, 0.7, 0.1, 0.9])],
            MissingLabel::HashedColor { opacity: 0.5 },
        )
        .expect("valid");
        let color =
            Piecewise::new("color", vec![Node::linear(-3.0, [0.1, 0.9, 0.3]), Node::linear(40.0, [1.0, 0.2, 0.6])], (0.0, 1.0))
                .expect("valid");
        let luts = [
            ScalarLut::new(&Classifier::Labels(table), (0.0, 6.0), 1.0).expect("lut"),
            ScalarLut::new(&Classifier::Continuous { color, opacity: ramp() }, (-5.0, 50.0), 0.7).expect("lut"),
        ];
        let mut next = crate::test_rng::units_f32(7);
        for lut in &luts {
            for _ in 0..200 {
                let values: [[f32; BATCH]; 8] = std::array::from_fn(|_| std::array::from_fn(|_| next() * 70.0 - 10.0));
                let w: [[f32; BATCH]; 8] = std::array::from_fn(|_| std::array::from_fn(|_| next()));
                let (a, c) = lut.classify_first_sums(&values, &w, false);
                let (a2, c2) = lut.classify_first_sums(&values, &w, true);
                assert_eq!(a.map(f32::to_bits), a2.map(f32::to_bits));
                assert_eq!(c.map(|ch| ch.map(f32::to_bits)), c2.map(|ch| ch.map(f32::to_bits)));
                assert!(a.iter().any(|&v| v > 0.0), "the test draws visible corners");
            }
        }
        // Label cells as a label field has them: one id, two (a boundary) or now and then a
        // third, with ids outside the table and past its ends; the AVX2 kernel takes a path of
        // its own for cells of at most two ids.
        let ids = [0.0f32, 2.0, 5.0, 3.0, -4.0, 60.0];
        for _ in 0..400 {
            let pick = |u: f32| ids[((u * ids.len() as f32) as usize).min(ids.len() - 1)];
            let (first, second, third) = (pick(next()), pick(next()), pick(next()));
            let values: [[f32; BATCH]; 8] = std::array::from_fn(|_| {
                std::array::from_fn(|_| match next() {
                    u if u < 0.5 => first,
                    u if u < 0.97 => second,
                    _ => third,
                })
            });
            let w: [[f32; BATCH]; 8] = std::array::from_fn(|_| std::array::from_fn(|_| next()));
            let (a, c) = luts[0].classify_first_sums(&values, &w, false);
            let (a2, c2) = luts[0].classify_first_sums(&values, &w, true);
            assert_eq!(a.map(f32::to_bits), a2.map(f32::to_bits), "{values:?}");
            assert_eq!(c.map(|ch| ch.map(f32::to_bits)), c2.map(|ch| ch.map(f32::to_bits)), "{values:?}");
        }
    }
}
