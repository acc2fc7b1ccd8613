//! The projection modes that sum along the ray (average, additive) and the isosurface.

use crate::mask::MaskRay;
use crate::render::composite::{finish_opaque, over};
use crate::render::ray::Span;
use crate::render::{RayCaster, Skip, EARLY_TERMINATION_ALPHA};
use crate::voxel::Voxel;

impl<T: Voxel> RayCaster<'_, T> {
    /// VTK's GPU average and additive modes: grey `v` with alpha 1 for every ray that meets the
    /// (clipped) volume. Average: `v = mean(α(s)·s_n)`; additive: `v = Σ α(s)·(len/u)·s_n`.
    pub(crate) fn accumulate(&self, ray: &Span, additive: bool) -> [f32; 4] {
        let (sum, count) = self.accumulate_parts(ray, additive, None);
        let v = if additive { sum } else { sum / count.max(1) as f32 }.clamp(0.0, 1.0);
        [v, v, v, 1.0]
    }

    /// The sum behind [`RayCaster::accumulate`] and the number of samples it took.
    pub(crate) fn accumulate_parts(&self, ray: &Span, additive: bool, mask: Option<&MaskRay<'_>>) -> (f32, u32) {
        let mut sum = 0f32;
        let mut count = 0u32;
        // Additive ignores transparent samples; the average counts every sample.
        let skip = if additive { self.composite_skip() } else { Skip::Never };
        self.march(ray, skip, |p, t, seg, _| {
            if mask.is_some_and(|m| m.hidden(t)) {
                return true;
            }
            let s = self.scalar(p);
            let e = self.lut.lookup(s);
            let s_n = (s - self.data_lo) * self.inv_data_span;
            sum += if additive { e.alpha * seg * self.inv_unit * s_n } else { e.alpha * s_n };
            count += 1;
            true
        });
        (sum, count)
    }

    /// Isosurfaces: between consecutive samples, the first iso value crossed is located by linear
    /// interpolation of the scalar; its colour and (uncorrected) opacity come from the tables at
    /// the iso value and it is shaded with the gradient at the hit. Surfaces composite front to back.
    pub(crate) fn isosurface(&self, ray: &Span, to_eye: [f32; 3]) -> [f32; 4] {
        let mut acc = [0f32; 4];
        self.iso_hits(ray, to_eye, None, |_, color, alpha| {
            over(&mut acc, color, alpha);
            acc[3] < EARLY_TERMINATION_ALPHA
        });
        finish_opaque(&mut acc);
        acc
    }

    /// The isosurface hits along the ray in depth order, handed to `hit(t, colour, opacity)`
    /// until it returns false. Hits that `mask` hides are left out.
    pub(crate) fn iso_hits(
        &self,
        ray: &Span,
        to_eye: [f32; 3],
        mask: Option<&MaskRay<'_>>,
        mut hit: impl FnMut(f64, [f32; 3], f32) -> bool,
    ) {
        let Span { oi, di, ta, tb, ends, .. } = *ray;
        let at = |t: f64| [(oi[0] + t * di[0]) as f32, (oi[1] + t * di[1]) as f32, (oi[2] + t * di[2]) as f32];
        let shade = self.property.shading.enabled;
        // The interval's ends count as samples too: a surface between the entry (or a cut, or the
        // seam to a neighbouring volume) and the first grid sample is not lost. A box's partial
        // ray (render::partial) holds the whole ray's ends only where they are its own: it owns
        // the crossings from each of its samples to the next, so it starts at its first sample
        // (the box in front owns the crossing before it) and ends with the sample after its last.
        let (whole_start, whole_end) = (ta == ends[0], tb == ends[1]);
        let mut prev = whole_start.then(|| (self.scalar(at(ta)), ta));
        let mut go_on = true;
        let mut visit = |s: f32, t: f64| -> bool {
            let Some((s_prev, t_prev)) = prev else {
                prev = Some((s, t));
                return true;
            };
            // The crossed iso value nearest to the previous sample along the ray.
            let crossed = if s > s_prev {
                self.iso_values.iter().copied().find(|&v| s_prev < v && v <= s)
            } else if s < s_prev {
                self.iso_values.iter().rev().copied().find(|&v| s <= v && v < s_prev)
            } else {
                None
            };
            if let Some(v) = crossed {
                let frac = ((v - s_prev) / (s - s_prev)) as f64;
                let t_hit = t_prev + frac * (t - t_prev);
                let e = self.lut.lookup(v);
                if e.alpha > 0.0 && !mask.is_some_and(|m| m.hidden(t_hit)) {
                    let color = if shade { self.shade(e.rgb, self.scalar_gradient(at(t_hit)), to_eye, at(t_hit)) } else { e.rgb };
                    go_on = hit(t_hit, color, e.alpha);
                }
            }
            prev = Some((s, t));
            go_on
        };
        // No skipping: a crossing may lie between the last sample before a block and the first after.
        let mut open = true;
        self.march(ray, Skip::Never, |p, t, _, _| {
            open = visit(self.scalar(p), t);
            open
        });
        if open && whole_end {
            visit(self.scalar(at(tb)), tb);
        } else if open {
            // The sample after the box's last one, as the whole ray places it (its voxels are in
            // the box's apron, see render::partial::apron_for).
            let grid = self.sample_grid(ray);
            let (p, t, _, _) = grid.sample(grid.k1 + 1);
            visit(self.scalar(p), t);
        }
    }
}
