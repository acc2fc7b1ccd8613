//! Scenes of several volumes, composited sample by sample along each ray.
//!
//! # What a scene means
//! Every layer keeps its own grid (dims, spacing, origin, direction, `world_from_volume`) and its
//! own property; nothing is resampled onto a common grid. A ray covers the union of the layers'
//! bounds and samples each layer only inside that layer's own (cropped, clipped) interval.
//!
//! **Sample positions.** All layers share one sample grid along a ray, `t_k = anchor + k·Δ`:
//! - `Δ` is the scene's sample distance, or by default the smallest world voxel spacing of any
//!   visible layer, so no layer is sampled more coarsely than it would be alone (coarser layers
//!   are over-sampled, which costs time but never accuracy; opacity is corrected for `Δ`);
//! - the anchor is where the ray first enters any visible layer's box (or the camera, if inside).
//!
//! So samples of different layers at the same `k` are at the same world point, a volume cut into
//! pieces renders like the whole, and "at the same depth" is well defined for the overlap rules.
//! With one layer this is exactly the single-volume renderer.
//!
//! **Overlap.** Where several composite layers have a sample at the same `k`:
//! - [`Overlap::Mix`] (default) treats them as co-located media: extinctions add, so the
//!   combined opacity is `1 - Π(1 - α_i)` and the colour is the extinction-weighted mean
//!   `Σ τ_i c_i / Σ τ_i` with `τ_i = -ln(1 - α_i)`. Both are symmetric: layer order does not matter.
//! - [`Overlap::Over`] composites them front to back in layer order (Krissian & Falcon-Torres's
//!   rule: later layers sit "just behind" earlier ones).
//!
//! Isosurface layers contribute their hits at their exact depth, in front of the composite sample
//! that follows them; with only isosurface layers the nearest hit is in front. Scalars of
//! different volumes are not comparable, so MIP/MinIP layers combine by their classified pixels:
//! each layer's own MIP (MinIP) pixel, and the brightest (darkest) by premultiplied luminance
//! wins. Average layers give the mean over all their samples, additive layers the sum. A scene is
//! either depth-composited (composite and isosurface layers) or one projection mode; mixing the
//! two families has no single meaning and is an error.
//!
//! **Masks.** A layer may be masked by a label layer (visible or not): where the mask's nearest
//! voxel label is (or is not) in a set, the layer's samples are left out.
//!
//! **Sort-last.** [`partial`] renders one box of a scene on one grid (every layer, masks and
//! their label fields cut to the same box) with this integrator, for `voxray.distributed`.

use crate::camera::RayGenerator;
use crate::error::Result;
use crate::lightrays::scene_context;
use crate::mask::{MaskGrid, MaskRay};
use crate::plan::{family, in_layer, Family, ScenePlan};
use crate::property::{BlendMode, RenderSettings};
use crate::render::composite::{finish_opaque, over};
use crate::render::layer::LayerCaster;
use crate::render::ray::{Entry, Span};
use crate::render::samples::{RunCursor, SampleGrid};
use crate::render::{serial_pixels, PixelRenderer, RayCaster, EARLY_TERMINATION_ALPHA};
use crate::skip::SkipCache;
use crate::with_voxels;
use smallvec::SmallVec;

pub use crate::property::{Layer, Mask, Overlap, SceneOptions};

pub mod partial;

/// Validates the scene, prepares every layer once, and hands a [`PixelRenderer`] to `schedule`.
/// A scene of one visible, unmasked layer is the single-volume renderer itself.
pub fn with_scene_renderer<R>(
    layers: &[Layer<'_>],
    settings: &RenderSettings,
    options: &SceneOptions,
    schedule: impl FnOnce(&dyn PixelRenderer) -> R,
) -> Result<R> {
    scene_renderer(layers, settings, options, false, schedule)
}

/// Like [`with_scene_renderer`] but always through the multi-layer integrator, even for one
/// layer: tests use it to show that the integrator reduces to the single-volume renderer.
pub fn with_general_scene_renderer<R>(
    layers: &[Layer<'_>],
    settings: &RenderSettings,
    options: &SceneOptions,
    schedule: impl FnOnce(&dyn PixelRenderer) -> R,
) -> Result<R> {
    scene_renderer(layers, settings, options, true, schedule)
}

fn scene_renderer<R>(
    layers: &[Layer<'_>],
    settings: &RenderSettings,
    options: &SceneOptions,
    always_general: bool,
    schedule: impl FnOnce(&dyn PixelRenderer) -> R,
) -> Result<R> {
    let plan = ScenePlan::new(layers, settings, options, always_general)?;
    if let Some(only) = plan.single {
        let layer = &layers[only];
        return with_voxels!(layer.volume.data, data => {
            let caster = RayCaster::with_skip(&layer.volume, data, &layer.property, &plan.settings[only], layer.skip)
                .map_err(|e| in_layer(only, e))?;
            Ok(schedule(&caster))
        });
    }
    let caster = SceneCaster::new(layers, settings, &plan, options)?;
    Ok(schedule(&caster))
}

/// Renders every pixel of a scene in order on the calling thread: the reference scheduler.
pub fn render_scene_serial(layers: &[Layer<'_>], settings: &RenderSettings, options: &SceneOptions) -> Result<Vec<[f32; 4]>> {
    with_scene_renderer(layers, settings, options, serial_pixels)
}

/// The multi-layer integrator.
struct SceneCaster<'a> {
    /// One caster per layer (hidden ones too: they may be masks).
    layers: Vec<Box<dyn LayerCaster + 'a>>,
    visible: Vec<usize>,
    /// Per layer: the mask layer and its bits.
    masks: Vec<Option<(usize, MaskGrid)>>,
    family: Family,
    overlap: Overlap,
    rays: RayGenerator,
    width: usize,
    height: usize,
    step: f64,
}

/// One composite layer's samples along a ray, walked run by run.
struct Track<'t> {
    layer: &'t dyn LayerCaster,
    grid: SampleGrid,
    cursor: RunCursor,
    run: Option<(i64, i64)>,
    mask: Option<&'t MaskRay<'t>>,
}

/// Up to this many layers per ray live on the stack.
const INLINE_LAYERS: usize = 8;

impl<'a> SceneCaster<'a> {
    fn new(layers: &'a [Layer<'a>], settings: &RenderSettings, plan: &ScenePlan, options: &SceneOptions) -> Result<Self> {
        let mut casters: Vec<Box<dyn LayerCaster + 'a>> = Vec::with_capacity(layers.len());
        // Shadow and AO rays read every drawn layer: one lighting context for all.
        let lit = scene_context(layers, settings, plan)?;
        for (n, layer) in layers.iter().enumerate() {
            let s = &plan.settings[n];
            let built = lit.as_ref().and_then(|(_, grids)| grids[n].clone()).map(SkipCache::with_grid);
            let caster: Box<dyn LayerCaster + 'a> = with_voxels!(layer.volume.data, data => {
                let mut caster = RayCaster::with_skip(&layer.volume, data, &layer.property, s, layer.skip.or(built.as_ref()))
                    .map_err(|e| in_layer(n, e))?;
                if let Some((ctx, _)) = &lit {
                    caster.share_lighting(ctx.clone());
                }
                Box::new(caster)
            });
            casters.push(caster);
        }
        Self::from_casters(casters, layers, settings, plan, options)
    }

    /// The integrator over casters already built, one per layer of `layers` (in order).
    fn from_casters(
        casters: Vec<Box<dyn LayerCaster + 'a>>,
        layers: &[Layer<'_>],
        settings: &RenderSettings,
        plan: &ScenePlan,
        options: &SceneOptions,
    ) -> Result<Self> {
        let masks = layers
            .iter()
            .map(|l| {
                l.mask
                    .as_ref()
                    .map(|m| (m.layer, casters[m.layer].mask_grid(&m.labels, m.show_inside, layers[m.layer].volume.rescale)))
            })
            .collect();
        Ok(SceneCaster {
            family: family(layers[plan.visible[0]].property.blend),
            layers: casters,
            visible: plan.visible.clone(),
            masks,
            overlap: options.overlap,
            rays: RayGenerator::new(&settings.camera, settings.width, settings.height)?,
            width: settings.width,
            height: settings.height,
            step: plan.step,
        })
    }

    /// Depth compositing of composite and isosurface layers along one ray.
    fn depth(&self, spans: &[(usize, Span)], masks: &[Option<MaskRay<'_>>], to_eye: [f32; 3], anchor: f64) -> [f32; 4] {
        let mut hits: SmallVec<[(f64, [f32; 3], f32); INLINE_LAYERS]> = SmallVec::new();
        let mut tracks: SmallVec<[Track<'_>; INLINE_LAYERS]> = SmallVec::new();
        for ((l, span), mask) in spans.iter().zip(masks) {
            let layer = &*self.layers[*l];
            if layer.blend() == BlendMode::Isosurface {
                let mut alpha = 0f32;
                layer.iso_hits(span, to_eye, mask.as_ref(), &mut |t, color, a| {
                    hits.push((t, color, a));
                    alpha += (1.0 - alpha) * a;
                    alpha < EARLY_TERMINATION_ALPHA
                });
            } else {
                let grid = layer.sample_grid(span);
                let mut cursor = layer.composite_cursor(&grid);
                let run = layer.next_composite_run(&grid, &mut cursor);
                tracks.push(Track { layer, grid, cursor, run, mask: mask.as_ref() });
            }
        }
        // Stable: hits at the same depth keep layer order.
        hits.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut acc = [0f32; 4];
        let mut h = 0;
        let mut k = i64::MIN;
        let step = self.step;
        'rays: loop {
            let mut next = i64::MAX;
            for tr in tracks.iter_mut() {
                while let Some((_, to)) = tr.run {
                    if to >= k {
                        break;
                    }
                    tr.run = tr.layer.next_composite_run(&tr.grid, &mut tr.cursor);
                }
                if let Some((from, _)) = tr.run {
                    next = next.min(from.max(k));
                }
            }
            if next == i64::MAX {
                break;
            }
            k = next;
            // Isosurface hits in front of sample k come first.
            let t_k = anchor + k as f64 * step;
            while h < hits.len() && hits[h].0 <= t_k {
                over(&mut acc, hits[h].1, hits[h].2);
                h += 1;
                if acc[3] >= EARLY_TERMINATION_ALPHA {
                    break 'rays;
                }
            }
            // The run of samples over which the set of active layers stays the same.
            let mut end = if h < hits.len() { (((hits[h].0 - anchor) / step).ceil() as i64 - 1).max(k) } else { i64::MAX };
            let mut active: SmallVec<[usize; INLINE_LAYERS]> = SmallVec::new();
            for (i, tr) in tracks.iter().enumerate() {
                if let Some((from, to)) = tr.run {
                    if from <= k {
                        active.push(i);
                        end = end.min(to);
                    } else {
                        end = end.min(from - 1);
                    }
                }
            }
            if let [only] = active.as_slice() {
                // One layer here: its own monomorphised loop, exactly as if it were alone.
                let tr = &tracks[*only];
                if !tr.layer.composite_run(&tr.grid, k, end, to_eye, &mut acc, tr.mask) {
                    break 'rays;
                }
            } else {
                for kk in k..=end {
                    self.overlapping_sample(&tracks, &active, kk, to_eye, &mut acc);
                    if acc[3] >= EARLY_TERMINATION_ALPHA {
                        break 'rays;
                    }
                }
            }
            k = end + 1;
        }
        while h < hits.len() && acc[3] < EARLY_TERMINATION_ALPHA {
            over(&mut acc, hits[h].1, hits[h].2);
            h += 1;
        }
        finish_opaque(&mut acc);
        acc
    }

    /// Sample `k` of several layers at once, combined by the overlap rule.
    #[inline]
    fn overlapping_sample(&self, tracks: &[Track<'_>], active: &[usize], k: i64, to_eye: [f32; 3], acc: &mut [f32; 4]) {
        let mut samples: SmallVec<[([f32; 3], f32); INLINE_LAYERS]> = SmallVec::new();
        for &i in active {
            let tr = &tracks[i];
            if tr.mask.is_some_and(|m| m.hidden(tr.grid.sample(k).1)) {
                continue;
            }
            if let Some(s) = tr.layer.classify_sample(&tr.grid, k, to_eye) {
                samples.push(s);
            }
        }
        match (self.overlap, samples.as_slice()) {
            (_, []) => {}
            (_, [(color, alpha)]) => over(acc, *color, *alpha),
            (Overlap::Over, all) => {
                for (color, alpha) in all {
                    over(acc, *color, *alpha);
                }
            }
            (Overlap::Mix, all) => {
                let (color, alpha) = mix(all);
                over(acc, color, alpha);
            }
        }
    }
}

/// Co-located media: `α = 1 - Π(1 - α_i)`, colour weighted by extinction `τ_i = -ln(1 - α_i)`.
pub fn mix(samples: &[([f32; 3], f32)]) -> ([f32; 3], f32) {
    let mut transmit = 1f32;
    let mut tau_sum = 0f32;
    let mut color = [0f32; 3];
    for (c, a) in samples {
        let a = a.clamp(0.0, 1.0);
        transmit *= 1.0 - a;
        // An opaque sample has infinite extinction; capping it keeps the weights finite and lets
        // the opaque colours dominate.
        let tau = -(1.0 - a).max(1e-7).ln();
        tau_sum += tau;
        for ch in 0..3 {
            color[ch] += tau * c[ch];
        }
    }
    if tau_sum > 0.0 {
        for ch in color.iter_mut() {
            *ch /= tau_sum;
        }
    }
    (color, 1.0 - transmit)
}

impl PixelRenderer for SceneCaster<'_> {
    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    fn render_pixel(&self, x: usize, y: usize) -> [f32; 4] {
        let (origin, dir) = self.rays.ray(x, y);
        let mut entries: SmallVec<[(usize, Entry); INLINE_LAYERS]> = SmallVec::new();
        for &l in &self.visible {
            if let Some(e) = self.layers[l].entry(origin, dir) {
                entries.push((l, e));
            }
        }
        // The shared anchor: the first entry into any layer (or the camera).
        let Some(anchor) = entries.iter().map(|(_, e)| e.t0.max(0.0)).reduce(f64::min) else {
            return [0.0; 4];
        };
        let spans: SmallVec<[(usize, Span); INLINE_LAYERS]> =
            entries.iter().filter_map(|(l, e)| Some((*l, self.layers[*l].span_from(e, origin, dir, anchor)?))).collect();
        if spans.is_empty() {
            return [0.0; 4];
        }
        let masks: SmallVec<[Option<MaskRay<'_>>; INLINE_LAYERS]> = spans
            .iter()
            .map(|(l, _)| {
                self.masks[*l].as_ref().map(|(m, grid)| {
                    let (oi, di) = self.layers[*m].index_ray(origin, dir);
                    MaskRay { oi, di, grid }
                })
            })
            .collect();
        let to_eye = [-dir[0] as f32, -dir[1] as f32, -dir[2] as f32];
        match self.family {
            Family::Depth => self.depth(&spans, &masks, to_eye, anchor),
            Family::Projection(mode @ (BlendMode::MaximumIntensity | BlendMode::MinimumIntensity)) => {
                let maximum = mode == BlendMode::MaximumIntensity;
                spans
                    .iter()
                    .zip(&masks)
                    .filter_map(|((l, span), mask)| self.layers[*l].extreme(span, maximum, mask.as_ref()))
                    .reduce(|a, b| if pick_second(a, b, maximum) { b } else { a })
                    .unwrap_or([0.0; 4])
            }
            Family::Projection(mode) => {
                let additive = mode == BlendMode::Additive;
                let (mut sum, mut count) = (0f32, 0u32);
                for ((l, span), mask) in spans.iter().zip(&masks) {
                    let (s, c) = self.layers[*l].accumulate_parts(span, additive, mask.as_ref());
                    sum += s;
                    count += c;
                }
                let v = if additive { sum } else { sum / count.max(1) as f32 }.clamp(0.0, 1.0);
                [v, v, v, 1.0]
            }
        }
    }
}

/// MIP across layers keeps the brighter of two classified pixels (MinIP the darker): by
/// premultiplied luminance (Rec. 709 weights), then by opacity; on a tie the earlier layer stays.
/// The pixels are never blended channel by channel, which would invent colours that no layer has.
fn pick_second(a: [f32; 4], b: [f32; 4], maximum: bool) -> bool {
    let key = |p: [f32; 4]| (0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2], p[3]);
    let (ka, kb) = (key(a), key(b));
    if maximum {
        kb.0 > ka.0 || (kb.0 == ka.0 && kb.1 > ka.1)
    } else {
        kb.0 < ka.0 || (kb.0 == ka.0 && kb.1 < ka.1)
    }
}

/// World bounds `[x0, x1, y0, y1, z0, z1]` of the union of the visible layers.
pub fn scene_bounds(layers: &[Layer<'_>]) -> Option<[f64; 6]> {
    let mut out: Option<[f64; 6]> = None;
    for layer in layers.iter().filter(|l| l.visible) {
        let b = layer.volume.grid.world_bounds();
        out = Some(match out {
            None => b,
            Some(o) => [o[0].min(b[0]), o[1].max(b[1]), o[2].min(b[2]), o[3].max(b[3]), o[4].min(b[4]), o[5].max(b[5])],
        });
    }
    out
}
