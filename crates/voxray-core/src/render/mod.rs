//! The ray caster: one pure function per pixel, so any scheduler (the CPU crate's tiles, a serial
//! loop in tests) gives the same bytes.
//!
//! # Sampling along a ray
//! A ray is parameterised by world distance `t` from its origin. It is clipped to the volume's point
//! bounds (then to the cropping box and the clipping planes) giving `[t_a, t_b]`. Samples lie on
//! the grid `t_k = t_anchor + k·Δ`, anchored at the ray's entry into the *unclipped* volume box (or
//! the camera, if it is inside), so clipping or cropping never shifts the samples that remain.
//! Every sample inside `[t_a, t_b]` stands for the segment around it (half-way to its neighbours;
//! the first and last segments reach `t_a` and `t_b`), and its opacity is corrected for that
//! segment's length. The segments tile `[t_a, t_b]` exactly, so a homogeneous slab of thickness
//! `L` gets `1 - (1 - α)^(L/u)` for any `Δ` and any alignment. VTK's GPU mapper instead skips
//! the entry sample and takes `L/Δ` full steps; the two agree when `L` is a multiple of `Δ`.

pub mod cancel;
pub mod classify;
pub mod composite;
pub mod extreme;
pub mod layer;
pub mod lit;
pub mod partial;
pub mod project;
pub mod ray;
pub mod samples;
pub mod shade;

pub use cancel::Cancel;

use crate::camera::RayGenerator;
use crate::error::Result;
use crate::lightrays::{layer_diagonal, LayerField, LitContext};
use crate::math::{Mat4, Vec3};
use crate::plan::LayerPlan;
use crate::property::{BlendMode, Interpolation, RenderSettings, VolumeProperty};
use crate::sample::Sampler;
use crate::skip::{CellBounds, MinMaxGrid, SkipCache, StartDepth, Visibility};
use crate::transfer::{Classifier, PiecewiseFunction, ScalarLut};
use crate::volume::Volume;
use crate::voxel::Voxel;
use crate::with_voxels;
use std::cell::Cell as StdCell;
use std::sync::Arc;

/// Sampling modes of the composite loop, a const parameter so that each gets its own loop.
pub(crate) const NEAREST: u8 = 0;
pub(crate) const INTERPOLATE_FIRST: u8 = 1;
pub(crate) const CLASSIFY_FIRST: u8 = 2;
pub(crate) const SMOOTH_LABELS: u8 = 3;

/// Composite rays stop once the accumulated opacity passes this, as VTK's GPU mapper does: what
/// is left unaccounted for is at most one 8-bit step of any channel.
pub const EARLY_TERMINATION_ALPHA: f32 = 1.0 - 1.0 / 255.0;

/// Renders one pixel. Implemented by [`RayCaster`] for every voxel type.
pub trait PixelRenderer: Sync {
    /// `(width, height)` of the image.
    fn size(&self) -> (usize, usize);
    /// Premultiplied RGBA of pixel `(x, y)` (from the top-left), before any background.
    fn render_pixel(&self, x: usize, y: usize) -> [f32; 4];
    /// The pixels of the block `x0..x1` by `y0..y1`, rows from the top, into `out` (cleared
    /// first): the same values as [`PixelRenderer::render_pixel`] gives one by one. A renderer
    /// may interleave the block's rays to share cached voxels between neighbours.
    fn render_block(&self, x0: usize, y0: usize, x1: usize, y1: usize, out: &mut Vec<[f32; 4]>) {
        out.clear();
        for y in y0..y1 {
            for x in x0..x1 {
                out.push(self.render_pixel(x, y));
            }
        }
    }
}

/// Validates the inputs, builds the lookup tables once, and hands a [`PixelRenderer`] to `schedule`,
/// which decides how the pixels are visited (serially, on a thread pool, ...).
pub fn with_pixel_renderer<R>(
    volume: &Volume<'_>,
    property: &VolumeProperty,
    settings: &RenderSettings,
    schedule: impl FnOnce(&dyn PixelRenderer) -> R,
) -> Result<R> {
    with_voxels!(volume.data, data => {
        let caster = RayCaster::new(volume, data, property, settings)?;
        Ok(schedule(&caster))
    })
}

/// Renders every pixel in order on the calling thread: the reference scheduler.
pub fn render_serial(volume: &Volume<'_>, property: &VolumeProperty, settings: &RenderSettings) -> Result<Vec<[f32; 4]>> {
    with_pixel_renderer(volume, property, settings, serial_pixels)
}

/// Every pixel of `r` in order, rows from the top, on the calling thread.
pub fn serial_pixels(r: &dyn PixelRenderer) -> Vec<[f32; 4]> {
    let (w, h) = r.size();
    (0..h).flat_map(|y| (0..w).map(move |x| (x, y))).map(|(x, y)| r.render_pixel(x, y)).collect()
}

/// Everything one render needs, prepared once: tables, transforms, ray set-up.
pub struct RayCaster<'a, T: Voxel> {
    data: &'a [T],
    dims: [usize; 3],
    sampler: Sampler<'a, T>,
    lut: ScalarLut,
    gradient_opacity: Option<PiecewiseFunction>,
    /// Per entry of a label LUT: the index of the label's own gradient-opacity function.
    label_gradient_opacity: Vec<Option<usize>>,
    label_gradient_functions: Vec<PiecewiseFunction>,
    property: VolumeProperty,
    rays: RayGenerator,
    width: usize,
    height: usize,
    index_from_world: Mat4,
    /// Transpose of the linear part of `index_from_world`: turns an index-space gradient into a
    /// world-space one (`∇_world f = Mᵀ ∇_index f`).
    world_grad_from_index_grad: [[f32; 3]; 3],
    /// Turns the stored scalar's world gradient into the magnitude gradient-opacity functions
    /// read: VTK measures it in values per mean world voxel spacing, so this is the mean spacing
    /// times the rescale's slope.
    gradient_magnitude_scale: f32,
    /// The same for the smooth label mode's label indicators, which are 0 to 1 whatever the
    /// rescale: the mean world voxel spacing alone.
    mean_spacing: f32,
    /// Point bounds in index space, `[lo, hi]` per axis.
    box_lo: Vec3,
    box_hi: Vec3,
    crop: Option<[f64; 6]>,
    clip_planes: Vec<(Vec3, Vec3)>,
    step: f64,
    /// `1 / step`.
    inv_step: f64,
    inv_unit: f32,
    /// Data range, for VTK's normalised scalar `s_n = (s - lo) / (hi - lo)`.
    data_lo: f32,
    inv_data_span: f32,
    iso_values: Vec<f32>,
    minmax: Arc<MinMaxGrid>,
    /// Per block of both grids: may any sample in it have non-zero opacity? Only for the modes
    /// where a transparent sample contributes nothing (composite, additive); `None` otherwise.
    visible_blocks: Option<Arc<Visibility>>,
    /// Linear MIP and MinIP with skipping and the batched loops: the volume's sample bounds, with
    /// which a batch whose cells cannot beat the running extreme is passed over unread.
    cell_bounds: Option<Arc<CellBounds>>,
    /// With `visible_blocks` (and skipping, no cropping or clipping): where each group of
    /// [`GROUP`]x[`GROUP`] composite rays may first reach a drawn block.
    start_depth: Option<StartDepth>,
    /// Turns empty-space skipping off (tests compare both paths).
    skipping: bool,
    /// The batched (vectorised) sample loops; off: the per-sample loops (tests compare both).
    simd: bool,
    /// Run the AVX2 build of the pixel loop (detected at run time; only with `simd`).
    avx2: bool,
    /// The specular power when it is a small integer.
    specular_power_int: Option<i32>,
    /// MinIP may stop at or below `[0]`, MIP at or above `[1]`: beyond these values the
    /// classification is constant (the transfer functions clamp outside their nodes) or no voxel
    /// goes further (the volume's range), so the pixel is already final.
    extreme_saturation: [f32; 2],
    /// The frame's lighting rays (shadows, AO), when its lighting has them: shading takes
    /// [`RayCaster::shade_lit`], every sample is shaded, and the per-sample loops run.
    lit: Option<lit::LitHook<'a>>,
    /// A box's partial render ([`partial`]): the whole volume's rays, the owned region.
    partial: Option<partial::PartialRays>,
    /// MIP and MinIP pixels are `[value, 1, 0, 0]` (a partial's extreme, classified after).
    extreme_values: bool,
}

/// Which blocks a march may jump over.
#[derive(Clone, Copy)]
pub(crate) enum Skip<'s> {
    /// Visit every sample.
    Never,
    /// Jump over blocks whose whole range is transparent.
    Transparent(&'s [bool]),
    /// Jump over blocks that cannot raise (MIP) or lower (MinIP) the running extreme.
    Extreme { maximum: bool, best: &'s StdCell<f32> },
}

impl<'a, T: Voxel> RayCaster<'a, T> {
    pub fn new(volume: &Volume<'_>, data: &'a [T], property: &VolumeProperty, settings: &RenderSettings) -> Result<Self> {
        Self::with_skip(volume, data, property, settings, None)
    }

    /// [`RayCaster::new`] with the volume's skip data kept between frames (`skip`: the cache the
    /// caller holds beside this volume; `None`: built for this frame only).
    pub fn with_skip(
        volume: &Volume<'_>,
        data: &'a [T],
        property: &VolumeProperty,
        settings: &RenderSettings,
        skip: Option<&SkipCache>,
    ) -> Result<Self> {
        let plan = LayerPlan::new(volume, property, settings)?;
        Self::from_plan(plan, data, property, settings, skip)
    }

    /// The caster of one volume from its frame plan (`data`: the voxels of the volume `plan` was
    /// made for, with the same `property` and `settings`; `skip`: as for [`RayCaster::with_skip`]).
    pub fn from_plan(
        plan: LayerPlan,
        data: &'a [T],
        property: &VolumeProperty,
        settings: &RenderSettings,
        skip: Option<&SkipCache>,
    ) -> Result<Self> {
        let lut = plan.table.build()?;
        let label_lo = plan.table.first_label_id();
        let dims = plan.dims;
        let minmax = skip.map_or_else(|| Arc::new(MinMaxGrid::build(data, dims)), |cache| cache.grid(data, dims));
        // Which blocks the table may draw, kept with the grid for the next render.
        let visible_blocks =
            matches!(property.blend, BlendMode::Composite | BlendMode::Additive).then(|| minmax.visibility(&lut));
        // The composite block loop's nearest and linear modes test their batches against the
        // drawn cell groups (built on the first render with this table, then kept with its
        // visibility).
        if let Some(v) = visible_blocks.as_deref() {
            let batched = matches!(property.interpolation, Interpolation::Linear | Interpolation::Nearest)
                && property.blend == BlendMode::Composite;
            if batched && settings.simd && settings.empty_space_skipping {
                v.drawn_groups(&minmax, &lut, data, dims);
            }
        }
        let maximum = match property.blend {
            BlendMode::MaximumIntensity => Some(true),
            BlendMode::MinimumIntensity => Some(false),
            _ => None,
        };
        let cell_bounds = maximum
            .filter(|_| settings.empty_space_skipping && settings.simd && property.interpolation == Interpolation::Linear)
            .map(|maximum| minmax.cell_bounds(data, dims, maximum));
        let (label_gradient_opacity, label_gradient_functions) = match &property.classifier {
            Classifier::Labels(table) if !table.gradient_opacity.is_empty() => {
                let mut index = vec![None; lut.entries().len()];
                let mut functions = Vec::new();
                for (id, f) in &table.gradient_opacity {
                    if let Some(slot) = usize::try_from(id - label_lo).ok().and_then(|i| index.get_mut(i)) {
                        *slot = Some(functions.len());
                        functions.push(f.clone());
                    }
                }
                (index, functions)
            }
            _ => (Vec::new(), Vec::new()),
        };
        let rays = RayGenerator::new(&settings.camera, settings.width, settings.height)?;
        let lit = match settings.lighting.uses_lighting_rays() {
            true => {
                let field = LayerField::new(data, &plan, property, settings, lut.clone(), minmax.clone());
                let ctx = LitContext::new(settings, vec![Box::new(field)], layer_diagonal(&plan), plan.step)?;
                Some(lit::LitHook { ctx: Arc::new(ctx), world_from_index: plan.world_from_index })
            }
            false => None,
        };
        // Lighting rays shade every layer (the property's coefficients), on the per-sample loops.
        let mut property = property.clone();
        property.shading.enabled |= lit.is_some();
        let simd = settings.simd && lit.is_none();
        let start_depth = visible_blocks
            .as_deref()
            .filter(|_| settings.empty_space_skipping && settings.crop.is_none() && settings.clip_planes.is_empty())
            .and_then(|visible| {
                let size = (settings.width, settings.height);
                StartDepth::new(&rays, size, &plan.world_from_index, &minmax, &visible.coarse, GROUP)
            });
        Ok(RayCaster {
            start_depth,
            label_gradient_opacity,
            label_gradient_functions,
            data,
            dims,
            sampler: {
                let mut sampler = Sampler::new(data, dims);
                sampler.use_gathers(settings.simd);
                sampler
            },
            lut,
            gradient_opacity: property.gradient_opacity.clone(),
            property,
            rays,
            width: settings.width,
            height: settings.height,
            index_from_world: plan.index_from_world,
            world_grad_from_index_grad: plan.world_grad_from_index_grad,
            gradient_magnitude_scale: plan.gradient_magnitude_scale,
            mean_spacing: plan.mean_spacing,
            box_lo: [0.0; 3],
            box_hi: [(dims[0] - 1) as f64, (dims[1] - 1) as f64, (dims[2] - 1) as f64],
            crop: settings.crop,
            clip_planes: settings.clip_planes.iter().map(|p| (p.origin, p.normal)).collect(),
            step: plan.step,
            inv_step: 1.0 / plan.step,
            inv_unit: plan.inv_unit,
            data_lo: plan.data_lo,
            inv_data_span: plan.inv_data_span,
            iso_values: plan.iso_values,
            minmax,
            cell_bounds,
            visible_blocks,
            skipping: settings.empty_space_skipping,
            simd,
            avx2: simd && crate::simd::has_avx2(),
            extreme_saturation: plan.extreme_saturation,
            specular_power_int: plan.specular_power_int,
            lit,
            partial: None,
            extreme_values: false,
        })
    }
}

impl<T: Voxel> PixelRenderer for RayCaster<'_, T> {
    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    fn render_pixel(&self, x: usize, y: usize) -> [f32; 4] {
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is set only when the CPU reports AVX2, FMA, BMI1/2 and LZCNT.
            #[allow(unsafe_code)]
            return unsafe { self.render_pixel_avx2(x, y) };
        }
        self.render_pixel_any(x, y)
    }

    fn render_block(&self, x0: usize, y0: usize, x1: usize, y1: usize, out: &mut Vec<[f32; 4]>) {
        out.clear();
        out.resize((x1 - x0) * (y1 - y0), [0.0; 4]);
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is set only when the CPU reports AVX2, FMA, BMI1/2 and LZCNT.
            #[allow(unsafe_code)]
            return unsafe { self.render_block_avx2(x0, y0, x1, y1, out) };
        }
        self.render_block_any(x0, y0, x1, y1, out);
    }
}

/// Rays are interleaved in groups of `GROUP x GROUP` neighbouring pixels (see
/// [`RayCaster::composite_block`]).
pub(crate) const GROUP: usize = 4;

impl<T: Voxel> RayCaster<'_, T> {
    /// [`RayCaster::render_block_any`] compiled for x86-64-v3, like [`RayCaster::render_pixel_avx2`].
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt")]
    fn render_block_avx2(&self, x0: usize, y0: usize, x1: usize, y1: usize, out: &mut [[f32; 4]]) {
        self.render_block_any(x0, y0, x1, y1, out);
    }

    /// The pixels of a block into `out` (rows from the top): with `simd`, MIP and MinIP rays
    /// start from their neighbours' values and nearest and linear composite rays are interleaved; every
    /// other case renders pixel by pixel.
    #[inline(always)]
    fn render_block_any(&self, x0: usize, y0: usize, x1: usize, y1: usize, out: &mut [[f32; 4]]) {
        match (self.simd, self.property.blend, self.mode()) {
            (true, BlendMode::MaximumIntensity, _) => self.extreme_block(x0, y0, x1, y1, out, true),
            (true, BlendMode::MinimumIntensity, _) => self.extreme_block(x0, y0, x1, y1, out, false),
            (true, BlendMode::Composite, INTERPOLATE_FIRST) => self.composite_block::<INTERPOLATE_FIRST>(x0, y0, x1, y1, out),
            (true, BlendMode::Composite, CLASSIFY_FIRST) => self.composite_block::<CLASSIFY_FIRST>(x0, y0, x1, y1, out),
            (true, BlendMode::Composite, NEAREST) => self.composite_block::<NEAREST>(x0, y0, x1, y1, out),
            _ => {
                let width = x1 - x0;
                for y in y0..y1 {
                    for x in x0..x1 {
                        out[(y - y0) * width + (x - x0)] = self.render_pixel_any(x, y);
                    }
                }
            }
        }
    }

    /// The pixel loop compiled for x86-64-v3 (AVX2, FMA, BMI): the same source as
    /// [`RayCaster::render_pixel_any`], inlined here so that its batched loops use 256-bit
    /// registers. Rust never contracts `a * b + c` into an FMA by itself, so the image is the same
    /// bits as the baseline build's.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt")]
    fn render_pixel_avx2(&self, x: usize, y: usize) -> [f32; 4] {
        self.render_pixel_any(x, y)
    }

    #[inline(always)]
    fn render_pixel_any(&self, x: usize, y: usize) -> [f32; 4] {
        let (origin, dir) = self.rays.ray(x, y);
        let Some(ray) = self.clip_ray(origin, dir) else {
            return [0.0; 4];
        };
        let to_eye = [-dir[0] as f32, -dir[1] as f32, -dir[2] as f32];
        match self.property.blend {
            BlendMode::Composite => self.composite(&ray, to_eye),
            BlendMode::MaximumIntensity => self.extreme(&ray, true, None).unwrap_or([0.0; 4]),
            BlendMode::MinimumIntensity => self.extreme(&ray, false, None).unwrap_or([0.0; 4]),
            BlendMode::AverageIntensity => self.accumulate(&ray, false),
            BlendMode::Additive => self.accumulate(&ray, true),
            BlendMode::Isosurface => self.isosurface(&ray, to_eye),
        }
    }
}
