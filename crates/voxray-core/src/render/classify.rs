//! Classification of samples: the table lookups of every sampling mode (nearest,
//! interpolate-first, classify-first, smooth labels), one sample or a batch at a time.

use crate::property::Interpolation;
use crate::render::samples::SampleGrid;
use crate::render::{RayCaster, CLASSIFY_FIRST, INTERPOLATE_FIRST, NEAREST, SMOOTH_LABELS};
use crate::sample::labels::dominant_label;
use crate::sample::{trilinear_blend, trilinear_gradient, trilinear_weights, Cell, CellBatch};
use crate::transfer::{correct_opacity, LutEntry, PiecewiseFunction};
use crate::voxel::{Voxel, BATCH};

impl<T: Voxel> RayCaster<'_, T> {
    /// The scalar at `p` (index space) with the property's interpolation.
    #[inline(always)]
    pub(crate) fn scalar(&self, p: [f32; 3]) -> f32 {
        match self.property.interpolation {
            Interpolation::Linear => self.sampler.trilinear(p),
            Interpolation::Nearest => self.sampler.nearest(p),
            Interpolation::SmoothLabels => dominant_label(&self.sampler.cell(p)),
        }
    }

    /// The smooth label mode (see [`Interpolation::SmoothLabels`]). Each label's 0/1 indicator is
    /// reconstructed with the cubic B-spline (the 4x4x4 voxels around the sample): a C2-smooth
    /// field, so its iso-1/2 surface is smooth where the trilinear one keeps the voxels' facets.
    /// The sample lies in visible matter where the visible labels' summed indicator passes 1/2,
    /// with a soft edge of ±1/4 (about half a voxel) that anti-aliases the surface along the ray.
    /// Colour and opacity are the dominant visible label's own, never a blend of two labels'
    /// colours; the shading normal is the gradient of that label's indicator, and gradient
    /// opacity (the table's per-label function, else the property's) reads that gradient's
    /// magnitude per mean voxel spacing.
    #[inline(always)]
    pub(crate) fn classify_smooth_labels(&self, p: [f32; 3], seg: f32, full: bool, to_eye: [f32; 3]) -> Option<([f32; 3], f32)> {
        let shade = self.property.shading.enabled;
        let cell = self.sampler.cell(p);
        let v = &cell.values;
        // Inside a region: the 8 corners agree and so does the whole block, whose range covers
        // the B-spline's support (voxels 8b - 1 ..= 8b + 9 for samples in [8b, 8b + 8)).
        if v.iter().all(|&x| x == v[0]) {
            let block = self.minmax.ranges[self.minmax.linear(self.minmax.block_of([p[0] as f64, p[1] as f64, p[2] as f64]))];
            if block[0] == block[1] {
                let e = self.lut.lookup(v[0]);
                if e.alpha <= 0.0 {
                    return None;
                }
                let mut a = if full { e.alpha_step } else { correct_opacity(e.alpha, seg * self.inv_unit) };
                if let Some(go) = self.label_gradient_opacity(v[0]) {
                    a *= go.eval(0.0)[0] as f32;
                }
                let color = if shade { self.shade(e.rgb, [0.0; 3], to_eye, p) } else { e.rgb };
                return (a > 0.0).then_some((color, a));
            }
        }
        let support = self.sampler.bspline_support(p);
        let mut visible_weight = 0f32;
        let mut best: Option<(usize, LutEntry)> = None;
        for i in 0..support.count {
            let e = self.lut.lookup(support.ids[i]);
            if e.alpha > 0.0 {
                visible_weight += support.weights[i];
                let better = match &best {
                    None => true,
                    Some((b, _)) => support.weights[i] > support.weights[*b],
                };
                if better {
                    best = Some((i, e));
                }
            }
        }
        let (b, e) = best?;
        let coverage = ((visible_weight - 0.5) * 2.0 + 0.5).clamp(0.0, 1.0);
        if coverage <= 0.0 {
            return None;
        }
        let mut alpha = coverage * if full { e.alpha_step } else { correct_opacity(e.alpha, seg * self.inv_unit) };
        let go = self.label_gradient_opacity(support.ids[b]);
        // One label in the whole support: its indicator is 1 everywhere and its gradient exactly
        // zero (the summed derivative weights only cancel to rounding noise, which shading would
        // normalise into an arbitrary normal).
        let gradient =
            (shade || go.is_some())
                .then(|| if support.count == 1 { [0.0; 3] } else { self.world_gradient(support.gradients[b]) });
        if let (Some(go), Some(g)) = (go, gradient) {
            alpha *= self.gradient_opacity_factor(go, g, self.mean_spacing);
        }
        if alpha <= 0.0 {
            return None;
        }
        let color = if shade { self.shade(e.rgb, gradient.unwrap_or([0.0; 3]), to_eye, p) } else { e.rgb };
        Some((color, alpha))
    }

    /// The gradient-opacity function of a label in the smooth label mode: the table's own for
    /// this id, else the property's.
    #[inline]
    pub(crate) fn label_gradient_opacity(&self, id: f32) -> Option<&PiecewiseFunction> {
        self.label_gradient_opacity
            .get(self.lut.label_entry(id)?)
            .and_then(|n| n.map(|n| &self.label_gradient_functions[n]))
            .or(self.gradient_opacity.as_ref())
    }

    /// [`RayCaster::finish_sample`] for a batch of interpolate-first samples with gradients: the
    /// table entries `rgba` and index-space gradients `g_index` (`[axis][lane]`) of the visible
    /// lanes `lanes` (a bit mask of lanes with `rgba` opacity above 0; the others come out
    /// transparent). Each lane takes exactly the
    /// operations `finish_sample` does (with `world_gradient` first), so the same bits; written as
    /// loops over the lanes, which the compiler turns into vector code where it can.
    #[inline(always)]
    pub(crate) fn finish_batch(
        &self,
        rgba: &[[f32; BATCH]; 4],
        g_index: &[[f32; BATCH]; 3],
        lanes: u32,
        to_eye: [f32; 3],
    ) -> ([[f32; BATCH]; 3], [f32; BATCH]) {
        let mut alpha = [0f32; BATCH];
        for l in 0..BATCH {
            alpha[l] = if lanes >> l & 1 == 1 { rgba[3][l] } else { 0.0 };
        }
        let m = &self.world_grad_from_index_grad;
        let mut g = [[0f32; BATCH]; 3];
        for (a, row) in m.iter().enumerate() {
            for l in 0..BATCH {
                g[a][l] = row[0] * g_index[0][l] + row[1] * g_index[1][l] + row[2] * g_index[2][l];
            }
        }
        if let Some(go) = &self.gradient_opacity {
            for l in 0..BATCH {
                if alpha[l] > 0.0 {
                    alpha[l] *= self.gradient_opacity_factor(go, [g[0][l], g[1][l], g[2][l]], self.gradient_magnitude_scale);
                }
            }
        }
        let mut color = [rgba[0], rgba[1], rgba[2]];
        if self.property.shading.enabled {
            self.shade_batch(&mut color, &g, to_eye);
        }
        (color, alpha)
    }

    /// The colour and opacity of every lane of a classify-first batch without gradients: the
    /// lanes in `straddling` (a bit mask) blend their 8 corners' classifications as
    /// [`RayCaster::classify_cell`] does, with the same operations in the same order (so the
    /// same bits); the other lanes of `lanes` take their table entry `rgba` (all their corners
    /// agree), and the rest come out transparent. `seg`: the samples' segment length (a full
    /// step).
    #[inline(always)]
    pub(crate) fn classify_first_lanes(
        &self,
        cells: &CellBatch,
        seg: f32,
        rgba: &[[f32; BATCH]; 4],
        lanes: u32,
        straddling: u32,
    ) -> ([[f32; BATCH]; 3], [f32; BATCH]) {
        let mut w = [[0f32; BATCH]; 8];
        for l in 0..BATCH {
            let lane = trilinear_weights([cells.frac[0][l], cells.frac[1][l], cells.frac[2][l]]);
            for c in 0..8 {
                w[c][l] = lane[c];
            }
        }
        let (a_sum, c_sum) = self.lut.classify_first_sums(&cells.values, &w, self.avx2);
        let length_over_unit = seg * self.inv_unit;
        let mut color = [rgba[0], rgba[1], rgba[2]];
        let mut alpha = [0f32; BATCH];
        for l in 0..BATCH {
            if straddling >> l & 1 == 1 {
                // As classify_cell: transparent where `a_sum <= 0` (a NaN goes on, as there).
                #[allow(clippy::neg_cmp_op_on_partial_ord)]
                if !(a_sum[l] <= 0.0) {
                    let inv = 1.0 / a_sum[l];
                    alpha[l] = correct_opacity(a_sum[l].min(1.0), length_over_unit);
                    for (ch, sum) in color.iter_mut().zip(&c_sum) {
                        ch[l] = sum[l] * inv;
                    }
                }
            } else if lanes >> l & 1 == 1 {
                alpha[l] = rgba[3][l];
            }
        }
        (color, alpha)
    }

    /// The shaded colour and segment opacity of sample `k` of `grid`, `None` if transparent.
    pub(crate) fn classify_sample(&self, grid: &SampleGrid, k: i64, to_eye: [f32; 3]) -> Option<([f32; 3], f32)> {
        let (p, _, seg, full) = grid.sample(k);
        match self.mode() {
            NEAREST => self.classify::<NEAREST>(p, seg, full, to_eye),
            INTERPOLATE_FIRST => self.classify::<INTERPOLATE_FIRST>(p, seg, full, to_eye),
            CLASSIFY_FIRST => self.classify::<CLASSIFY_FIRST>(p, seg, full, to_eye),
            _ => self.classify::<SMOOTH_LABELS>(p, seg, full, to_eye),
        }
    }

    /// Classifies the sample at `p` standing for a segment `seg` long: colour and opacity from
    /// the tables (corrected for the segment), gradient opacity, shading. `None` if transparent.
    #[inline(always)]
    pub(crate) fn classify<const MODE: u8>(
        &self,
        p: [f32; 3],
        seg: f32,
        full: bool,
        to_eye: [f32; 3],
    ) -> Option<([f32; 3], f32)> {
        if MODE == SMOOTH_LABELS {
            return self.classify_smooth_labels(p, seg, full, to_eye);
        }
        if MODE != NEAREST {
            return self.classify_cell::<MODE>(&self.sampler.cell(p), seg, full, to_eye);
        }
        let e = self.lut.lookup(self.sampler.nearest(p));
        if e.alpha <= 0.0 {
            return None;
        }
        let mut alpha = if full { e.alpha_step } else { correct_opacity(e.alpha, seg * self.inv_unit) };
        let shade = self.property.shading.enabled;
        let gradient = (shade || self.gradient_opacity.is_some())
            .then(|| self.world_gradient(self.sampler.voxel_gradient(self.sampler.nearest_index(p))));
        if let (Some(go), Some(g)) = (&self.gradient_opacity, gradient) {
            alpha *= self.gradient_opacity_factor(go, g, self.gradient_magnitude_scale);
        }
        if alpha <= 0.0 {
            return None;
        }
        Some((if shade { self.shade(e.rgb, gradient.unwrap_or([0.0; 3]), to_eye, p) } else { e.rgb }, alpha))
    }

    /// [`RayCaster::classify`] for the linear modes (interpolate- or classify-first), given the
    /// sample's cell.
    #[inline(always)]
    pub(crate) fn classify_cell<const MODE: u8>(
        &self,
        cell: &Cell,
        seg: f32,
        full: bool,
        to_eye: [f32; 3],
    ) -> Option<([f32; 3], f32)> {
        let shade = self.property.shading.enabled;
        let classify_first = MODE == CLASSIFY_FIRST;
        let needs_gradient = shade || self.gradient_opacity.is_some();
        let (rgb, alpha, opacity_gradient) = if classify_first && cell.values.iter().all(|&v| v == cell.values[0]) {
            // Inside a region (most samples of a label field) all 8 corners classify alike:
            // one lookup, and the opacity gradient is zero.
            let e = self.lut.lookup(cell.values[0]);
            if e.alpha <= 0.0 {
                return None;
            }
            let a = if full { e.alpha_step } else { correct_opacity(e.alpha, seg * self.inv_unit) };
            (e.rgb, a, shade.then_some([0.0; 3]))
        } else if classify_first {
            let w = trilinear_weights(cell.frac);
            let mut alphas = [0f32; 8];
            let mut a_sum = 0f32;
            let mut c_sum = [0f32; 3];
            for c in 0..8 {
                let e = self.lut.lookup(cell.values[c]);
                alphas[c] = e.alpha;
                let wa = w[c] * e.alpha;
                a_sum += wa;
                c_sum[0] += wa * e.rgb[0];
                c_sum[1] += wa * e.rgb[1];
                c_sum[2] += wa * e.rgb[2];
            }
            if a_sum <= 0.0 {
                return None;
            }
            let inv = 1.0 / a_sum;
            let a = correct_opacity(a_sum.min(1.0), seg * self.inv_unit);
            // Label fields shade on the surface of the classified opacity, not on the
            // meaningless gradient of label ids.
            let g = shade.then(|| trilinear_gradient(&alphas, cell.frac));
            ([c_sum[0] * inv, c_sum[1] * inv, c_sum[2] * inv], a, g)
        } else {
            let v = trilinear_blend(&cell.values, cell.frac);
            let e = self.lut.lookup_step(v);
            if e[3] <= 0.0 {
                return None;
            }
            let a = if full { e[3] } else { correct_opacity(self.lut.lookup_alpha(v), seg * self.inv_unit) };
            ([e[0], e[1], e[2]], a, None)
        };
        let scalar_grad = needs_gradient.then(|| self.world_gradient(self.sampler.cell_gradient(cell)));
        let p = std::array::from_fn(|a| cell.base[a] as f32 + cell.frac[a]);
        self.finish_sample(rgb, alpha, opacity_gradient, scalar_grad, to_eye, p)
    }

    /// The end of a linear-mode sample's classification: gradient opacity (from the scalar's
    /// gradient), then shading (with the opacity's gradient where classify-first has one, else
    /// the scalar's). `None` if the sample ends up transparent.
    #[inline(always)]
    pub(crate) fn finish_sample(
        &self,
        rgb: [f32; 3],
        mut alpha: f32,
        opacity_gradient: Option<[f32; 3]>,
        scalar_grad: Option<[f32; 3]>,
        to_eye: [f32; 3],
        p: [f32; 3],
    ) -> Option<([f32; 3], f32)> {
        if let (Some(go), Some(g)) = (&self.gradient_opacity, scalar_grad) {
            alpha *= self.gradient_opacity_factor(go, g, self.gradient_magnitude_scale);
        }
        if alpha <= 0.0 {
            return None;
        }
        let color = if self.property.shading.enabled {
            let g = match opacity_gradient {
                Some(g_index) => self.world_gradient(g_index),
                None => scalar_grad.unwrap_or([0.0; 3]),
            };
            self.shade(rgb, g, to_eye, p)
        } else {
            rgb
        };
        Some((color, alpha))
    }
}

/// The fewest visible samples of a shaded interpolate-first batch that are finished (gradient
/// opacity, shading) together in lanes rather than one by one.
pub(crate) const FINISH_IN_LANES_FROM: u32 = 3;

/// The fewest cells straddling labels in a classify-first batch without gradients that are
/// classified together in lanes rather than one by one.
pub(crate) const CLASSIFY_IN_LANES_FROM: u32 = 2;
