//! A box's part of a frame, for sort-last rendering across processes: the volume is cut into
//! boxes of voxels, each renders a partial image from its own voxels (plus an apron), and the
//! partials composited in visibility order give the whole volume's image.
//!
//! # One sample grid, each sample owned once
//! A partial ray is the whole volume's ray: its anchor is the entry into the *whole* volume's
//! box, its interval is the whole volume's after cropping and clipping, and sample `k` keeps its
//! position and segment length (the first and last samples of the whole ray keep their short
//! segments). Of those samples a box draws the ones it owns: sample `k` belongs to the box whose
//! owned region holds its position, the region being the box's voxels `[lo, hi)` per axis as a
//! half-open interval of index space (open to ±∞ on the faces of the whole volume). The regions
//! tile space and the test is a pure function of `k`, computed the same way in every box, so
//! every sample is drawn by exactly one box, rays that graze a border included.
//!
//! # The same values
//! Positions are computed in the whole volume's index space (the same `f64` expressions as a
//! whole render), cast to `f32`, then moved by the box's whole-voxel offset. That subtraction
//! is exact (the position is at least the offset and a multiple of its own ulp), so the sampler
//! reads the same voxels with the same weights: each sample's value, colour and gradient are the
//! whole render's bit for bit, provided the box's array holds the voxels they read, the apron
//! ([`APRON`] voxels beyond the owned box on each side where the volume has them: a cell's far
//! corner and the central differences of its gradients). MIP and MinIP therefore combine
//! exactly (by the extreme value, see [`PartialImage::extreme`]); composite partials combine
//! with `over`, which regroups the per-sample sum (float rounding), and a ray that stops early
//! in a front box fills the rest of its opacity there instead of further back (at most
//! 1/255 of its light, the early-termination threshold).
//!
//! # What a box needs of the whole volume
//! Its offset and the whole volume's shape (for the anchor and the interval), its placement
//! (the sub-array's grid carries the whole volume's origin, spacing, direction and matrix), and
//! the whole volume's value range (the tables, the normalised scalar, the saturation bounds),
//! which the caller gathers first. Skip grids and cell bounds are the box's own.

use crate::error::{Error, Result};
use crate::math::{self, inverse, slab, Mat4, Vec3};
use crate::plan::{LayerPlan, ScenePlan};
use crate::property::{BlendMode, Interpolation, Layer, RenderSettings, SceneOptions, VolumeProperty};
use crate::render::ray::{Entry, Span};
use crate::render::samples::ceil_i64;
use crate::render::{PixelRenderer, RayCaster};
use crate::volume::{Grid, Volume};
use crate::voxel::Voxel;
use crate::with_voxels;

/// Voxels a box's array must hold beyond its owned voxels on every side where the volume has
/// them: a sample in the owned region interpolates from the cell's far corner (one voxel) and
/// shades with central differences at that corner (one more).
pub const APRON: usize = 2;

/// The smooth label mode's B-spline indicators reach one voxel further.
pub const APRON_SMOOTH_LABELS: usize = 3;

/// Where a box's array sits in the whole volume and which voxels it owns; index order
/// `[x, y, z]`, whole-grid voxel indices.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct VolumeBox {
    /// The whole volume's voxels per axis.
    pub full_dims: [usize; 3],
    /// The whole-grid index of the array's first voxel.
    pub offset: [usize; 3],
    /// The owned voxels, `owned_lo <= i < owned_hi` per axis.
    pub owned_lo: [usize; 3],
    pub owned_hi: [usize; 3],
}

/// A box's partial image: premultiplied RGBA, rows from the top, before any background.
#[derive(Clone, Debug, PartialEq)]
pub struct PartialImage {
    pub width: usize,
    pub height: usize,
    pub rgba: Vec<[f32; 4]>,
    /// MIP and MinIP: per pixel the extreme (stored) scalar of the box's samples, `-∞` (MIP) or
    /// `+∞` (MinIP) where the box drew none. Partials combine by it: the pixel of the larger
    /// (smaller) value, which is the whole render's pixel bit for bit. `None` for the other modes.
    pub extreme: Option<Vec<f32>>,
}

/// What a caster of a box adds to a whole volume's: the whole volume's ray geometry and the
/// owned region.
#[derive(Clone, Debug)]
pub(crate) struct PartialRays {
    /// The whole volume's.
    pub(crate) index_from_world: Mat4,
    /// The box's whole-voxel offset and the whole volume's voxels per axis (for masks).
    pub(crate) offset_voxels: [usize; 3],
    pub(crate) full_dims: [usize; 3],
    /// The whole volume's point bounds' upper corner (the lower is 0).
    whole_hi: Vec3,
    offset: Vec3,
    offset_f32: [f32; 3],
    /// The owned region, `[lo, hi)` per axis, infinite on the whole volume's faces.
    owned_lo: Vec3,
    owned_hi: Vec3,
    /// The owned box within the volume, grown by one voxel: every owned sample lies in it.
    candidate_lo: Vec3,
    candidate_hi: Vec3,
}

impl VolumeBox {
    /// Checks the box against the array's dims (`dims`) and the apron the mode needs.
    pub(crate) fn validate(&self, dims: [usize; 3], apron: usize) -> Result<()> {
        let field = "box";
        for a in 0..3 {
            let axis = ["x", "y", "z"][a];
            let (n, off, lo, hi) = (self.full_dims[a], self.offset[a], self.owned_lo[a], self.owned_hi[a]);
            if off + dims[a] > n {
                return Err(Error::setting(
                    field,
                    format!("axis {axis}: the array's voxels {off}..{} pass the volume's {n}", off + dims[a]),
                ));
            }
            if !(lo < hi && off <= lo && hi <= off + dims[a]) {
                return Err(Error::setting(
                    field,
                    format!(
                        "axis {axis}: owned voxels {lo}..{hi} must be non-empty and inside the array's {off}..{}",
                        off + dims[a]
                    ),
                ));
            }
            let (below, above) = (lo - off, off + dims[a] - hi);
            if below < apron.min(lo) || above < apron.min(n - hi) {
                return Err(Error::setting(
                    field,
                    format!(
                        "axis {axis}: the array holds {below} voxel(s) below the owned voxels {lo}..{hi} and {above} above; \
                         it needs an apron of {apron} where the volume has them"
                    ),
                ));
            }
        }
        Ok(())
    }

    pub(crate) fn rays(&self, index_from_world: Mat4) -> PartialRays {
        let whole_hi = self.full_dims.map(|n| (n - 1) as f64);
        let owned_lo = std::array::from_fn(|a| if self.owned_lo[a] == 0 { f64::NEG_INFINITY } else { self.owned_lo[a] as f64 });
        let owned_hi =
            std::array::from_fn(|a| if self.owned_hi[a] == self.full_dims[a] { f64::INFINITY } else { self.owned_hi[a] as f64 });
        PartialRays {
            index_from_world,
            offset_voxels: self.offset,
            full_dims: self.full_dims,
            whole_hi,
            offset: self.offset.map(|o| o as f64),
            offset_f32: self.offset.map(|o| o as f32),
            owned_lo,
            owned_hi,
            candidate_lo: std::array::from_fn(|a| self.owned_lo[a] as f64 - 1.0),
            candidate_hi: std::array::from_fn(|a| (self.owned_hi[a] as f64).min(whole_hi[a]) + 1.0),
        }
    }
}

/// A box's partial renderer: validates the inputs, builds the tables (over the whole volume's
/// value range, `layer.volume.range`), hands a [`PixelRenderer`] to `schedule` (which renders
/// every pixel, rows from the top, as for a frame), and finishes the partial image.
///
/// `layer.volume` is the box's array (its grid: the array's dims with the whole volume's
/// placement); `region` places it. Composite, MIP, MinIP, additive and isosurfaces (see
/// [`RayCaster::iso_hits`]: a box owns the crossings from each of its samples to the next); no
/// mask, no lighting rays (shadows and occlusion would need the other boxes' voxels).
pub fn with_partial_renderer(
    layer: &Layer<'_>,
    settings: &RenderSettings,
    options: &SceneOptions,
    region: &VolumeBox,
    schedule: impl FnOnce(&dyn PixelRenderer) -> Result<Vec<[f32; 4]>>,
) -> Result<PartialImage> {
    let property = &layer.property;
    if property.blend == BlendMode::AverageIntensity {
        return Err(Error::setting(
            "blend",
            "AverageIntensity has no partial render (a ray's mean needs its sample count over every box); use \
             composite, MIP, MinIP, additive or iso",
        ));
    }
    if settings.lighting.uses_lighting_rays() {
        return Err(Error::setting("lighting", "shadows and ambient occlusion have no partial render: their rays leave the box"));
    }
    if layer.mask.is_some() || !layer.visible {
        return Err(Error::setting("mask", "a partial render draws one visible layer without a mask"));
    }
    // The whole volume's frame plan: the same settings, step and transforms as its own render.
    let whole = Layer {
        volume: Volume { grid: Grid { dims: region.full_dims, ..layer.volume.grid.clone() }, ..layer.volume.clone() },
        skip: None,
        ..layer.clone()
    };
    whole.volume.grid.validate()?;
    let scene = ScenePlan::new(std::slice::from_ref(&whole), settings, options, false)?;
    let cast_settings = &scene.settings[0];
    let whole_plan = LayerPlan::new(&whole.volume, property, cast_settings)?;
    region.validate(layer.volume.grid.dims, apron_for(property, &whole_plan))?;
    let plan = box_plan(&whole_plan, region, layer.volume.grid.dims);
    with_voxels!(layer.volume.data, data => {
        let mut caster = RayCaster::from_plan(plan, data, property, cast_settings, layer.skip)?;
        caster.make_partial(region.rays(whole_plan.index_from_world));
        let pixels = schedule(&caster)?;
        Ok(caster.finish_partial(pixels))
    })
}

/// The apron a layer's box needs: [`APRON`] ([`APRON_SMOOTH_LABELS`]), and for an isosurface
/// one more step's voxels, rounded up: a box owns the crossings between each of its samples and
/// the next, so it reads the sample after its last one (and shades hits before it).
pub(crate) fn apron_for(property: &VolumeProperty, plan: &LayerPlan) -> usize {
    let base = if property.interpolation == Interpolation::SmoothLabels { APRON_SMOOTH_LABELS } else { APRON };
    if property.blend != BlendMode::Isosurface {
        return base;
    }
    // A step's largest extent along an index axis: the step times the norm of that axis's row.
    let m = &plan.index_from_world;
    let voxels = (0..3).map(|a| (m[a][0] * m[a][0] + m[a][1] * m[a][1] + m[a][2] * m[a][2]).sqrt() * plan.step);
    // A step of one voxel (the default step along the finest axis) comes out a rounding error
    // above 1; the sampler clamps to the array's edge, so an overshoot of that size is harmless.
    base + (voxels.fold(0.0, f64::max) - 1e-9).ceil().max(0.0) as usize
}

/// The plan of a box's array of `dims` voxels from the whole volume's: the same step, tables and
/// settings, the transforms moved by the box's offset.
pub(crate) fn box_plan(whole_plan: &LayerPlan, region: &VolumeBox, dims: [usize; 3]) -> LayerPlan {
    let mut plan = whole_plan.clone();
    let offset = region.offset.map(|o| o as f64);
    plan.dims = dims;
    plan.world_from_index = math::mat4_mul(&whole_plan.world_from_index, &translation(offset));
    plan.index_from_world = math::mat4_mul(&translation(offset.map(|o| -o)), &whole_plan.index_from_world);
    plan
}

/// The partial image of MIP or MinIP pixels `[value, drawn, 0, 0]`, classified by `classify`.
pub(crate) fn extreme_partial(
    width: usize,
    height: usize,
    pixels: Vec<[f32; 4]>,
    maximum: bool,
    classify: impl Fn(f32) -> [f32; 4],
) -> PartialImage {
    let none = if maximum { f32::NEG_INFINITY } else { f32::INFINITY };
    let extreme: Vec<f32> = pixels.iter().map(|p| if p[1] > 0.0 { p[0] } else { none }).collect();
    let rgba = extreme.iter().map(|&v| if v.is_finite() { classify(v) } else { [0.0; 4] }).collect();
    PartialImage { width, height, rgba, extreme: Some(extreme) }
}

/// The 4x4 that adds `t`.
fn translation(t: Vec3) -> Mat4 {
    [[1.0, 0.0, 0.0, t[0]], [0.0, 1.0, 0.0, t[1]], [0.0, 0.0, 1.0, t[2]], [0.0, 0.0, 0.0, 1.0]]
}

impl<T: Voxel> RayCaster<'_, T> {
    /// Turns a caster of a box's array (made from the box's plan) into its partial caster.
    pub(crate) fn make_partial(&mut self, rays: PartialRays) {
        // The start depths are intervals of the box's own rays; a partial ray starts where the
        // box's samples do, which its block walk finds as quickly.
        self.start_depth = None;
        self.extreme_values = matches!(self.property.blend, BlendMode::MaximumIntensity | BlendMode::MinimumIntensity);
        self.partial = Some(rays);
    }

    /// The partial image of `pixels` (MIP and MinIP: `[value, drawn, 0, 0]` per pixel, see
    /// [`RayCaster::extreme_pixel`]).
    fn finish_partial(&self, pixels: Vec<[f32; 4]>) -> PartialImage {
        if !self.extreme_values {
            return PartialImage { width: self.width, height: self.height, rgba: pixels, extreme: None };
        }
        let maximum = self.property.blend == BlendMode::MaximumIntensity;
        extreme_partial(self.width, self.height, pixels, maximum, |v| self.classify_extreme(v))
    }

    /// The part of the whole volume's ray (through world `origin` along `dir`) that this box
    /// owns, in the box's index space with the whole ray's samples; `None` if it owns none.
    #[inline(always)]
    pub(crate) fn partial_span(&self, p: &PartialRays, origin: Vec3, dir: Vec3) -> Option<Span> {
        let entry = self.whole_entry(p, origin, dir)?;
        self.owned_span(p, &entry, origin, dir, entry.t0.max(0.0))
    }

    /// Where the ray meets the whole volume's point bounds, from the whole render's expressions
    /// (in the whole volume's index space).
    #[inline(always)]
    pub(crate) fn whole_entry(&self, p: &PartialRays, origin: Vec3, dir: Vec3) -> Option<Entry> {
        let oi = math::transform_point(&p.index_from_world, origin);
        let di = math::transform_vector(&p.index_from_world, dir);
        let inv_di = di.map(inverse);
        let (t0, t1) = slab(oi, di, inv_di, [0.0; 3], p.whole_hi)?;
        Some(Entry { oi, di, inv_di, t0, t1 })
    }

    /// The owned part of the whole volume's span from `entry` (see [`RayCaster::whole_entry`])
    /// on the sample grid of `anchor` (a scene's shared anchor, or the entry's own).
    #[inline(always)]
    pub(crate) fn owned_span(&self, p: &PartialRays, entry: &Entry, origin: Vec3, dir: Vec3, anchor: f64) -> Option<Span> {
        let Entry { oi, di, inv_di, .. } = *entry;
        let whole = self.span_from(entry, origin, dir, anchor)?;
        let grid = self.sample_grid(&whole);
        let owned = |k: i64| {
            let t = grid.sample_t(k);
            (0..3).all(|a| {
                let q = oi[a] + t * di[a];
                p.owned_lo[a] <= q && q < p.owned_hi[a]
            })
        };
        let box_oi = math::sub(oi, p.offset);
        let moved = Span { oi: box_oi, sample_origin: oi, sample_offset: p.offset_f32, ..whole };
        if grid.k1 < grid.k0 {
            // A ray shorter than a step: its one sample, if this box owns it.
            return owned(grid.k0).then_some(moved);
        }
        // The owned samples are consecutive (positions move monotonically with k and the region
        // is a box) and inside the candidate box: from its interval, trim to them.
        let (c0, c1) = slab(oi, di, inv_di, p.candidate_lo, p.candidate_hi)?;
        let mut first = grid.k0.max(ceil_i64((c0 - whole.anchor) * self.inv_step) - 2);
        let mut last = grid.k1.min(ceil_i64((c1 - whole.anchor) * self.inv_step) + 1);
        while first <= last && !owned(first) {
            first += 1;
        }
        while last >= first && !owned(last) {
            last -= 1;
        }
        if first > last {
            return None;
        }
        // The run's interval: the whole ray's ends where it holds them, else half a step beyond
        // its first and last samples (so that the grid's k0 and k1 are exactly those).
        let ta = if first == grid.k0 { whole.ta } else { whole.anchor + (first as f64 - 0.5) * self.step };
        let tb = if last == grid.k1 { whole.tb } else { whole.anchor + (last as f64 + 0.5) * self.step };
        Some(Span { ta, tb, ..moved })
    }
}

#[cfg(test)]
#[path = "partial_tests.rs"]
mod tests;
