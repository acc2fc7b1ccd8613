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

use crate::camera::RayGenerator;
use crate::error::{Error, Result};
use crate::math::{self, Mat4, Vec3};
use crate::property::{BlendMode, ClassifyOrder, Interpolation, RenderSettings, VolumeProperty, MAX_SAMPLES_PER_RAY};
use crate::transfer::{correct_opacity, Classifier, LutEntry, PiecewiseFunction, ScalarLut};
use std::cell::Cell as StdCell;
use std::sync::Arc;

use crate::cell_bounds::{CellBounds, NearGrid, NEAR_MAX_STEP, SEGMENT};
use crate::scene::{LayerCaster, MaskGrid, MaskRay};
use crate::skip::{BlockWalk, DrawnGroups, MinMaxGrid, StartDepth, Visibility};
use crate::volume::{
    self, corner_extreme_batch, trilinear_blend, trilinear_blend_batch, trilinear_gradient, trilinear_weights, Cell, CellBatch,
    Sampler, Volume, Voxel, BATCH,
};
use crate::with_voxels;

/// Sampling modes of the composite loop, a const parameter so that each gets its own loop.
const NEAREST: u8 = 0;
const INTERPOLATE_FIRST: u8 = 1;
const CLASSIFY_FIRST: u8 = 2;
const SMOOTH_LABELS: u8 = 3;

/// The distinct labels of a cell's 8 corners with their summed trilinear weights:
/// `(ids, weights, count)`, in order of first appearance.
#[inline(always)]
fn label_weights(cell: &Cell) -> ([f32; 8], [f32; 8], usize) {
    let w = trilinear_weights(cell.frac);
    let mut ids = [0f32; 8];
    let mut sums = [0f32; 8];
    let mut n = 0;
    for c in 0..8 {
        let v = cell.values[c];
        match ids[..n].iter().position(|&id| id == v) {
            Some(i) => sums[i] += w[c],
            None => {
                ids[n] = v;
                sums[n] = w[c];
                n += 1;
            }
        }
    }
    (ids, sums, n)
}

/// The distinct labels around a sample with their summed B-spline weights and weight gradients.
struct LabelSupport {
    ids: [f32; 64],
    weights: [f32; 64],
    gradients: [[f32; 3]; 64],
    count: usize,
}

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

/// The world distance between samples: the settings' sample distance, else the smallest world
/// voxel spacing; an error if it would take more than [`MAX_SAMPLES_PER_RAY`] samples across the
/// volume. (The GPU crate takes its step from here too.)
pub fn sample_step(grid: &volume::Grid, settings: &RenderSettings) -> Result<f64> {
    let step = settings.sample_distance.unwrap_or_else(|| grid.world_spacing().iter().copied().fold(f64::INFINITY, f64::min));
    let b = grid.world_bounds();
    let diagonal = math::norm([b[1] - b[0], b[3] - b[2], b[5] - b[4]]);
    if diagonal / step > MAX_SAMPLES_PER_RAY {
        return Err(Error::setting(
            "sample_distance",
            format!("{step} gives {:.0} samples across the volume (at most {MAX_SAMPLES_PER_RAY:.0})", diagonal / step),
        ));
    }
    Ok(step)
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

/// The property's iso values in the volume's stored units, sorted (shared with the GPU port).
pub fn stored_iso_values(property: &VolumeProperty, volume: &Volume<'_>) -> Vec<f32> {
    let mut iso: Vec<f32> = property.iso_values.iter().map(|&v| volume.rescale.stored(v) as f32).collect();
    iso.sort_by(f32::total_cmp);
    iso
}

/// The mean world voxel spacing: VTK measures gradient magnitudes for gradient opacity per mean
/// voxel (shared with the GPU port).
pub fn mean_spacing(world_spacing: &Vec3) -> f64 {
    world_spacing.iter().sum::<f64>() / 3.0
}

/// What turns the length of a stored scalar's world gradient into gradient opacity's argument:
/// values per mean world voxel spacing (shared with the GPU port). Label indicator gradients
/// (the smooth label mode) take [`mean_spacing`] alone.
pub fn gradient_magnitude_scale(world_spacing: &Vec3, volume: &Volume<'_>) -> f32 {
    (mean_spacing(world_spacing) * volume.rescale.slope) as f32
}

/// MinIP may stop at or below `[0]`, MIP at or above `[1]` (stored units): beyond the transfer
/// functions' nodes the classification is constant, and no voxel goes beyond the volume's range.
/// Shared with the GPU port.
pub fn extreme_saturation(classifier: &Classifier, volume: &Volume<'_>) -> [f32; 2] {
    let (lo, hi) = volume.range;
    match classifier {
        Classifier::Continuous { color, opacity } => {
            let nodes_lo = volume.rescale.stored(color.x_range().0.min(opacity.x_range().0));
            let nodes_hi = volume.rescale.stored(color.x_range().1.max(opacity.x_range().1));
            [nodes_lo.max(lo) as f32, nodes_hi.min(hi) as f32]
        }
        Classifier::Labels(_) => [lo as f32, hi as f32],
    }
}

impl<'a, T: Voxel> RayCaster<'a, T> {
    pub fn new(volume: &Volume<'_>, data: &'a [T], property: &VolumeProperty, settings: &RenderSettings) -> Result<Self> {
        property.validate()?;
        settings.validate()?;
        let grid = &volume.grid;
        let index_from_world =
            grid.index_from_world().ok_or_else(|| Error::Volume("the volume's transform is singular".into()))?;
        let spacing = grid.world_spacing();
        let step = sample_step(grid, settings)?;
        let step_over_unit = (step / property.opacity_unit_distance) as f32;
        // The table is written in values; the voxels are read in stored units (see `Rescale`).
        let value_lut = ScalarLut::new(&property.classifier, volume.value_range(), step_over_unit)?;
        let label_lo = ScalarLut::first_label_id(volume.value_range());
        let lut = value_lut.in_stored_units(volume.rescale);
        let mut world_grad_from_index_grad = [[0f32; 3]; 3];
        for (j, row) in world_grad_from_index_grad.iter_mut().enumerate() {
            for (a, v) in row.iter_mut().enumerate() {
                *v = index_from_world[a][j] as f32;
            }
        }
        let dims = grid.dims;
        let span = volume.range.1 - volume.range.0;
        let iso_values = stored_iso_values(property, volume);
        let minmax = volume.minmax.clone().unwrap_or_else(|| Arc::new(MinMaxGrid::build(data, dims)));
        // Which blocks the table may draw, kept with the grid for the next render.
        let visible_blocks =
            matches!(property.blend, BlendMode::Composite | BlendMode::Additive).then(|| minmax.visibility(&lut));
        // The composite block loop's linear modes test their batches against the drawn cell
        // groups (built on the first render with this table, then kept with its visibility).
        if let Some(v) = visible_blocks.as_deref() {
            let batched = property.interpolation == Interpolation::Linear && property.blend == BlendMode::Composite;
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
        let start_depth = visible_blocks
            .as_deref()
            .filter(|_| settings.empty_space_skipping && settings.crop.is_none() && settings.clip_planes.is_empty())
            .and_then(|visible| {
                let size = (settings.width, settings.height);
                StartDepth::new(&rays, size, &grid.world_from_index(), &minmax, &visible.coarse, GROUP)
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
            property: property.clone(),
            rays,
            width: settings.width,
            height: settings.height,
            index_from_world,
            world_grad_from_index_grad,
            gradient_magnitude_scale: gradient_magnitude_scale(&spacing, volume),
            mean_spacing: mean_spacing(&spacing) as f32,
            box_lo: [0.0; 3],
            box_hi: [(dims[0] - 1) as f64, (dims[1] - 1) as f64, (dims[2] - 1) as f64],
            crop: settings.crop,
            clip_planes: settings.clip_planes.iter().map(|p| (p.origin, p.normal)).collect(),
            step,
            inv_step: 1.0 / step,
            inv_unit: (1.0 / property.opacity_unit_distance) as f32,
            data_lo: volume.range.0 as f32,
            inv_data_span: if span > 0.0 { (1.0 / span) as f32 } else { 1.0 },
            iso_values,
            minmax,
            cell_bounds,
            visible_blocks,
            skipping: settings.empty_space_skipping,
            simd: settings.simd,
            avx2: settings.simd && crate::simd::has_avx2(),
            extreme_saturation: extreme_saturation(&property.classifier, volume),
            specular_power_int: {
                let p = property.shading.specular_power;
                (p.fract() == 0.0 && p <= 128.0).then_some(p as i32)
            },
        })
    }

    /// The scalar at `p` (index space) with the property's interpolation.
    #[inline(always)]
    fn scalar(&self, p: [f32; 3]) -> f32 {
        match self.property.interpolation {
            Interpolation::Linear => self.sampler.trilinear(p),
            Interpolation::Nearest => self.sampler.nearest(p),
            Interpolation::SmoothLabels => self.dominant_label(&self.sampler.cell(p)),
        }
    }

    /// The label with the largest summed trilinear weight over the cell's corners (ties: the
    /// first corner's), whether visible or not: the smooth-label mode's "which region is this".
    fn dominant_label(&self, cell: &Cell) -> f32 {
        let (ids, sums, n) = label_weights(cell);
        let mut best = 0;
        for i in 1..n {
            if sums[i] > sums[best] {
                best = i;
            }
        }
        ids[best]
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
    fn classify_smooth_labels(&self, p: [f32; 3], seg: f32, full: bool, to_eye: [f32; 3]) -> Option<([f32; 3], f32)> {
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
                let color = if shade { self.shade(e.rgb, [0.0; 3], to_eye) } else { e.rgb };
                return (a > 0.0).then_some((color, a));
            }
        }
        let support = self.bspline_support(p);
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
        let color = if shade { self.shade(e.rgb, gradient.unwrap_or([0.0; 3]), to_eye) } else { e.rgb };
        Some((color, alpha))
    }

    /// The labels of the 4x4x4 voxels around `p` (clamped to the edge) with their summed cubic
    /// B-spline weights and the index-space gradients of those sums.
    fn bspline_support(&self, p: [f32; 3]) -> LabelSupport {
        let mut base = [0i64; 3];
        let mut w = [[0f32; 4]; 3];
        let mut dw = [[0f32; 4]; 3];
        for a in 0..3 {
            let x = volume::clamp_index(p[a], self.sampler.max_index[a]);
            let f0 = volume::floor_index(x);
            let f = x - f0 as f32;
            base[a] = f0 as i64 - 1;
            let g = 1.0 - f;
            w[a] = [
                g * g * g / 6.0,
                (3.0 * f * f * f - 6.0 * f * f + 4.0) / 6.0,
                (-3.0 * f * f * f + 3.0 * f * f + 3.0 * f + 1.0) / 6.0,
                f * f * f / 6.0,
            ];
            dw[a] = [-g * g / 2.0, (3.0 * f * f - 4.0 * f) / 2.0, (-3.0 * f * f + 2.0 * f + 1.0) / 2.0, f * f / 2.0];
        }
        let clamp = |v: i64, a: usize| v.clamp(0, self.dims[a] as i64 - 1) as usize;
        let mut out = LabelSupport { ids: [0.0; 64], weights: [0.0; 64], gradients: [[0.0; 3]; 64], count: 0 };
        for dk in 0..4 {
            let k = clamp(base[2] + dk as i64, 2);
            for dj in 0..4 {
                let j = clamp(base[1] + dj as i64, 1);
                let (wjk, djk_y, djk_z) = (w[1][dj] * w[2][dk], dw[1][dj] * w[2][dk], w[1][dj] * dw[2][dk]);
                for di in 0..4 {
                    let i = clamp(base[0] + di as i64, 0);
                    let label = self.sampler.fetch(i, j, k);
                    let slot = match out.ids[..out.count].iter().position(|&id| id == label) {
                        Some(n) => n,
                        None => {
                            out.ids[out.count] = label;
                            out.count += 1;
                            out.count - 1
                        }
                    };
                    out.weights[slot] += w[0][di] * wjk;
                    let g = &mut out.gradients[slot];
                    g[0] += dw[0][di] * wjk;
                    g[1] += w[0][di] * djk_y;
                    g[2] += w[0][di] * djk_z;
                }
            }
        }
        out
    }

    /// The gradient-opacity function of a label in the smooth label mode: the table's own for
    /// this id, else the property's.
    #[inline]
    fn label_gradient_opacity(&self, id: f32) -> Option<&PiecewiseFunction> {
        self.label_gradient_opacity
            .get(self.lut.label_entry(id)?)
            .and_then(|n| n.map(|n| &self.label_gradient_functions[n]))
            .or(self.gradient_opacity.as_ref())
    }

    /// World-space gradient of the scalar by central differences one voxel either side (one-sided
    /// at the faces), with the property's interpolation, as VTK's GPU mapper computes it.
    fn scalar_gradient(&self, p: [f32; 3]) -> [f32; 3] {
        let g_index = match self.property.interpolation {
            Interpolation::Linear | Interpolation::SmoothLabels => self.sampler.cell_gradient(&self.sampler.cell(p)),
            Interpolation::Nearest => self.sampler.voxel_gradient(self.sampler.nearest_index(p)),
        };
        self.world_gradient(g_index)
    }

    #[inline(always)]
    fn world_gradient(&self, g: [f32; 3]) -> [f32; 3] {
        let m = &self.world_grad_from_index_grad;
        [
            m[0][0] * g[0] + m[0][1] * g[1] + m[0][2] * g[2],
            m[1][0] * g[0] + m[1][1] * g[1] + m[1][2] * g[2],
            m[2][0] * g[0] + m[2][1] * g[1] + m[2][2] * g[2],
        ]
    }

    /// [`RayCaster::finish_sample`] for a batch of interpolate-first samples with gradients: the
    /// table entries `rgba` and index-space gradients `g_index` (`[axis][lane]`) of the visible
    /// lanes `lanes` (a bit mask of lanes with `rgba` opacity above 0; the others come out
    /// transparent). Each lane takes exactly the
    /// operations `finish_sample` does (with `world_gradient` first), so the same bits; written as
    /// loops over the lanes, which the compiler turns into vector code where it can.
    #[inline(always)]
    fn finish_batch(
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
    fn classify_first_lanes(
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

    /// [`RayCaster::shade`] of every lane (`[channel][lane]` colours, `[axis][lane]` gradients),
    /// the same operations per lane, as selects instead of branches.
    #[inline(always)]
    fn shade_batch(&self, rgb: &mut [[f32; BATCH]; 3], g: &[[f32; BATCH]; 3], to_eye: [f32; 3]) {
        let s = &self.property.shading;
        let mut diffuse = [0f32; BATCH];
        let mut cos_2theta = [0f32; BATCH];
        let mut lit = [false; BATCH];
        for l in 0..BATCH {
            let len = (g[0][l] * g[0][l] + g[1][l] * g[1][l] + g[2][l] * g[2][l]).sqrt();
            let ndl = ((g[0][l] * to_eye[0] + g[1][l] * to_eye[1] + g[2][l] * to_eye[2]) / len).abs();
            lit[l] = len > 0.0;
            diffuse[l] = if lit[l] { ndl } else { 0.0 };
            cos_2theta[l] = 2.0 * ndl * ndl - 1.0;
        }
        let powered = match self.specular_power_int {
            Some(n) => powi_batch(cos_2theta, n),
            None => {
                let mut p = cos_2theta;
                for v in &mut p {
                    *v = v.powf(s.specular_power);
                }
                p
            }
        };
        for l in 0..BATCH {
            // Not `cos_2theta > 0`: as in `shade`, a NaN takes the power (and stays NaN).
            #[allow(clippy::neg_cmp_op_on_partial_ord)]
            let specular = if lit[l] && !(cos_2theta[l] <= 0.0) { powered[l] } else { 0.0 };
            let k = s.ambient + s.diffuse * diffuse[l];
            let add = s.specular * specular;
            for c in rgb.iter_mut() {
                c[l] = (k * c[l] + add).clamp(0.0, 1.0);
            }
        }
    }

    /// Gradient-opacity factor for a world gradient `g`, whose length times `scale` is the
    /// function's argument: [`RayCaster::gradient_magnitude_scale`] for the scalar's gradients,
    /// [`RayCaster::mean_spacing`] for label indicators.
    #[inline]
    fn gradient_opacity_factor(&self, go: &PiecewiseFunction, g: [f32; 3], scale: f32) -> f32 {
        let magnitude = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt() * scale;
        go.eval(magnitude as f64)[0] as f32
    }

    /// Phong shading with VTK's GPU default light: a headlight (light and view direction both
    /// `to_eye`), two-sided, white. `gradient` is any vector along the surface normal (its sign
    /// does not matter with two-sided lighting); zero leaves the ambient term only.
    #[inline]
    fn shade(&self, rgb: [f32; 3], gradient: [f32; 3], to_eye: [f32; 3]) -> [f32; 3] {
        let s = &self.property.shading;
        let len = (gradient[0] * gradient[0] + gradient[1] * gradient[1] + gradient[2] * gradient[2]).sqrt();
        let (diffuse, specular) = if len > 0.0 {
            let ndl = ((gradient[0] * to_eye[0] + gradient[1] * to_eye[1] + gradient[2] * to_eye[2]) / len).abs();
            // The reflected headlight against the view direction: cos(2θ) = 2 cos²θ - 1.
            let cos_2theta = 2.0 * ndl * ndl - 1.0;
            let spec = if cos_2theta <= 0.0 {
                0.0
            } else if let Some(n) = self.specular_power_int {
                // Integer powers (VTK's default is 10) by multiplication: far cheaper than powf.
                powi_inline(cos_2theta, n)
            } else {
                cos_2theta.powf(s.specular_power)
            };
            (ndl, spec)
        } else {
            (0.0, 0.0)
        };
        let k = s.ambient + s.diffuse * diffuse;
        let add = s.specular * specular;
        [(k * rgb[0] + add).clamp(0.0, 1.0), (k * rgb[1] + add).clamp(0.0, 1.0), (k * rgb[2] + add).clamp(0.0, 1.0)]
    }

    /// The ray's index-space origin and direction, anchor and clipped interval `[t_a, t_b]`.
    #[inline(always)]
    fn clip_ray(&self, origin: Vec3, dir: Vec3) -> Option<Span> {
        let entry = self.entry(origin, dir)?;
        self.span_from(&entry, origin, dir, entry.t0.max(0.0))
    }

    /// Where the ray meets the volume's (unclipped) point bounds.
    #[inline(always)]
    pub(crate) fn entry(&self, origin: Vec3, dir: Vec3) -> Option<Entry> {
        let oi = math::transform_point(&self.index_from_world, origin);
        let di = math::transform_vector(&self.index_from_world, dir);
        let inv_di = di.map(inverse);
        let (t0, t1) = slab(oi, di, inv_di, self.box_lo, self.box_hi)?;
        Some(Entry { oi, di, inv_di, t0, t1 })
    }

    /// The drawn interval of a ray that met the box: from the entry (or the camera) to the exit,
    /// cut by the cropping box and the clipping planes. Samples lie on `anchor + k·step`; a scene
    /// gives every volume the same anchor so that their samples coincide.
    #[inline(always)]
    pub(crate) fn span_from(&self, entry: &Entry, origin: Vec3, dir: Vec3, anchor: f64) -> Option<Span> {
        let Entry { oi, di, inv_di, t0, t1 } = *entry;
        let (mut ta, mut tb) = (t0.max(0.0), t1);
        if let Some(c) = self.crop {
            let (c0, c1) = slab(oi, di, inv_di, [c[0], c[2], c[4]], [c[1], c[3], c[5]])?;
            ta = ta.max(c0);
            tb = tb.min(c1);
        }
        for (p, n) in &self.clip_planes {
            // Keep n·(o + t d - p) >= 0.
            let base = math::dot(*n, math::sub(origin, *p));
            let rate = math::dot(*n, dir);
            if rate > 0.0 {
                ta = ta.max(-base / rate);
            } else if rate < 0.0 {
                tb = tb.min(-base / rate);
            } else if base < 0.0 {
                return None;
            }
        }
        if tb - ta <= 1e-9 * self.step.max(1.0) {
            return None;
        }
        Some(Span { oi, di, inv_di, anchor, ta, tb })
    }

    /// Visits the samples of the interval: `visit(position in index space, t, segment length,
    /// is_full_step)`; stops early when `visit` returns false. Samples in blocks that `skip`
    /// rules out are not visited; every other sample keeps the position and segment length it
    /// has without skipping, so skipping never changes the image.
    #[inline(always)]
    fn march(&self, ray: &Span, skip: Skip<'_>, mut visit: impl FnMut([f32; 3], f64, f32, bool) -> bool) {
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
    fn march_runs(&self, ray: &Span, skip: Skip<'_>, mut run: impl FnMut(&SampleGrid, i64, i64) -> bool) {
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
        let Span { oi, di, anchor, ta, tb, .. } = *ray;
        let step = self.step;
        // A tolerance of 1e-4 steps keeps samples that lie on the interval's ends up to rounding.
        let k0 = ceil_i64((ta - anchor) / step - 1e-4);
        let k1 = ((tb - anchor) / step + 1e-4).floor() as i64;
        // Sample k sits at `base + k·dp`, a pure function of k, so skipping (which changes where
        // runs start) never moves a sample by a rounding error.
        SampleGrid {
            ray: *ray,
            step,
            step_f32: step as f32,
            inv_step: self.inv_step,
            k0,
            k1,
            base: [oi[0] + anchor * di[0], oi[1] + anchor * di[1], oi[2] + anchor * di[2]],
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
    fn drawn_interval(&self, ray: &Span, [t_first, t_last]: [f64; 2]) -> Option<(f64, f64)> {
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

    /// The sampling mode of the composite loop (see [`NEAREST`] and friends).
    fn mode(&self) -> u8 {
        match (self.property.interpolation, self.property.classify_order) {
            // Nearest sampling reads one voxel: both orders are the same.
            (Interpolation::Nearest, _) => NEAREST,
            (Interpolation::Linear, ClassifyOrder::InterpolateFirst) => INTERPOLATE_FIRST,
            (Interpolation::Linear, ClassifyOrder::ClassifyFirst) => CLASSIFY_FIRST,
            (Interpolation::SmoothLabels, _) => SMOOTH_LABELS,
        }
    }

    #[inline(always)]
    fn composite(&self, ray: &Span, to_eye: [f32; 3]) -> [f32; 4] {
        // Monomorphised per sampling mode to keep the sample loop free of per-sample mode tests.
        match self.mode() {
            NEAREST => self.composite_with::<NEAREST>(ray, to_eye),
            INTERPOLATE_FIRST => self.composite_with::<INTERPOLATE_FIRST>(ray, to_eye),
            CLASSIFY_FIRST => self.composite_with::<CLASSIFY_FIRST>(ray, to_eye),
            _ => self.composite_with::<SMOOTH_LABELS>(ray, to_eye),
        }
    }

    #[inline(always)]
    fn composite_with<const MODE: u8>(&self, ray: &Span, to_eye: [f32; 3]) -> [f32; 4] {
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
    fn composite_run<const MODE: u8>(
        &self,
        grid: &SampleGrid,
        from: i64,
        to: i64,
        to_eye: [f32; 3],
        acc: &mut [f32; 4],
        mask: Option<&MaskRay<'_>>,
    ) -> bool {
        if (MODE == INTERPOLATE_FIRST || MODE == CLASSIFY_FIRST) && self.simd && mask.is_none() {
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

    /// [`RayCaster::composite_run`] for the linear modes, [`BATCH`] samples at a time (see
    /// [`RayCaster::composite_some`]).
    #[inline(always)]
    fn composite_run_batched<const MODE: u8>(
        &self,
        grid: &SampleGrid,
        from: i64,
        to: i64,
        to_eye: [f32; 3],
        acc: &mut [f32; 4],
    ) -> bool {
        let mut k = from;
        while k <= to {
            if !self.composite_some::<MODE>(grid, &mut k, to, to_eye, acc, None) {
                return false;
            }
        }
        true
    }

    /// Composites the next few samples `k..` of a run ending at `to` and moves `k` past them;
    /// false once the ray is opaque. In the linear modes up to [`BATCH`] samples at a time: the
    /// positions, cells, blends and table lookups of a batch are computed lane-parallel, then the
    /// samples are finished (gradient, shading; classify-first cells that straddle labels) and
    /// composited one by one in order, so the result is the same bits as the per-sample loop. A
    /// batch may compute a few samples past early termination; they are not used. The interval's
    /// end samples have their own positions and segments and take the per-sample step.
    #[inline(always)]
    fn composite_some<const MODE: u8>(
        &self,
        grid: &SampleGrid,
        k: &mut i64,
        to: i64,
        to_eye: [f32; 3],
        acc: &mut [f32; 4],
        drawn: Option<&DrawnGroups>,
    ) -> bool {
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
            // Many batches of a drawn block are still all transparent (80% in the CT): they
            // composite nothing, and skip the colour lookups and the gradients.
            match self.lut.lookup_step_batch_if_visible(&scalars, n, self.avx2) {
                Some(rgba) => rgba,
                None => return true,
            }
        } else {
            self.lut.lookup_step_batch(&scalars, self.avx2)
        };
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
                    self.finish_sample(rgb, rgba[3][l], None, Some(g), to_eye)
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

    /// Composite rays of a block, interleaved: each ray of a group of neighbours takes one batch
    /// in turn, so that the group walks through the volume together and the voxels one ray
    /// brings into the cache are read by its neighbours before they are evicted. Every ray does
    /// exactly the work it does alone, in the same order, so each pixel is the same bits as
    /// [`PixelRenderer::render_pixel`]'s.
    #[inline(always)]
    fn composite_block<const MODE: u8>(&self, x0: usize, y0: usize, x1: usize, y1: usize, out: &mut [[f32; 4]]) {
        struct Ray {
            grid: SampleGrid,
            cursor: RunCursor,
            k: i64,
            to: i64,
            acc: [f32; 4],
            to_eye: [f32; 3],
            slot: usize,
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
                        rays.push(Ray { grid, cursor, k, to, acc: [0.0; 4], to_eye, slot });
                    }
                }
                while !rays.is_empty() {
                    let mut i = 0;
                    while i < rays.len() {
                        let r = &mut rays[i];
                        let mut alive = self.composite_some::<MODE>(&r.grid, &mut r.k, r.to, r.to_eye, &mut r.acc, drawn);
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

    /// One composite sample at `p` standing for a segment `seg` long, composited front to back
    /// into `acc`. False once the ray is opaque.
    #[inline(always)]
    fn composite_step<const MODE: u8>(&self, p: [f32; 3], seg: f32, full: bool, to_eye: [f32; 3], acc: &mut [f32; 4]) -> bool {
        match self.classify::<MODE>(p, seg, full, to_eye) {
            Some((color, alpha)) => {
                over(acc, color, alpha);
                acc[3] < EARLY_TERMINATION_ALPHA
            }
            None => true,
        }
    }

    /// Classifies the sample at `p` standing for a segment `seg` long: colour and opacity from
    /// the tables (corrected for the segment), gradient opacity, shading. `None` if transparent.
    #[inline(always)]
    fn classify<const MODE: u8>(&self, p: [f32; 3], seg: f32, full: bool, to_eye: [f32; 3]) -> Option<([f32; 3], f32)> {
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
        Some((if shade { self.shade(e.rgb, gradient.unwrap_or([0.0; 3]), to_eye) } else { e.rgb }, alpha))
    }

    /// [`RayCaster::classify`] for the linear modes (interpolate- or classify-first), given the
    /// sample's cell.
    #[inline(always)]
    fn classify_cell<const MODE: u8>(&self, cell: &Cell, seg: f32, full: bool, to_eye: [f32; 3]) -> Option<([f32; 3], f32)> {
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
        self.finish_sample(rgb, alpha, opacity_gradient, scalar_grad, to_eye)
    }

    /// The end of a linear-mode sample's classification: gradient opacity (from the scalar's
    /// gradient), then shading (with the opacity's gradient where classify-first has one, else
    /// the scalar's). `None` if the sample ends up transparent.
    #[inline(always)]
    fn finish_sample(
        &self,
        rgb: [f32; 3],
        mut alpha: f32,
        opacity_gradient: Option<[f32; 3]>,
        scalar_grad: Option<[f32; 3]>,
        to_eye: [f32; 3],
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
            self.shade(rgb, g, to_eye)
        } else {
            rgb
        };
        Some((color, alpha))
    }

    /// MIP (`maximum = true`) or MinIP: the extreme scalar along the ray, classified once with the
    /// uncorrected opacity; the pixel is `(c·a, a)`.
    pub(crate) fn extreme(&self, ray: &Span, maximum: bool, mask: Option<&MaskRay<'_>>) -> Option<[f32; 4]> {
        self.extreme_pixel(self.extreme_value(ray, maximum, mask, if maximum { f32::NEG_INFINITY } else { f32::INFINITY }))
    }

    /// The pixel of an extreme value (`None` for ±∞: every sample was masked out).
    #[inline]
    fn extreme_pixel(&self, value: f32) -> Option<[f32; 4]> {
        if !value.is_finite() {
            return None;
        }
        let e = self.lut.lookup(value);
        Some([e.rgb[0] * e.alpha, e.rgb[1] * e.alpha, e.rgb[2] * e.alpha, e.alpha])
    }

    /// The extreme of `init` and the ray's samples. Samples (and blocks) that cannot beat the
    /// running extreme are passed over, so a high `init` for MIP (low for MinIP) saves work; the
    /// result is the ray's true extreme whenever that beats `init`.
    #[inline(always)]
    fn extreme_value(&self, ray: &Span, maximum: bool, mask: Option<&MaskRay<'_>>, init: f32) -> f32 {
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
    fn extreme_block(&self, x0: usize, y0: usize, x1: usize, y1: usize, out: &mut [[f32; 4]], maximum: bool) {
        let width = x1 - x0;
        let none = if maximum { f32::NEG_INFINITY } else { f32::INFINITY };
        // 1/64 of the data range: below the neighbour's value by more than typical noise.
        let margin = 1.0 / (64.0 * self.inv_data_span);
        let mut above: Vec<Option<f32>> = vec![None; width];
        let batched = self.property.interpolation == Interpolation::Linear && self.simd;
        let bounds = self.cell_bounds.as_deref().filter(|b| batched && b.maximum == maximum);
        let packets = bounds.filter(|_| self.avx2);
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
                                if todo[l].is_some() && (volume::beats(v[l], init[l], maximum) || init[l] == none) {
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
                    // Margins of 1/64, 1/16 and 1/4 of the data range (interleaved A/B: x1.08 on
                    // the CT, where 9.6% of the rays missed the first guess).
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
    fn extreme_guessed(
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
                if volume::beats(v, g, maximum) {
                    return v;
                }
            }
        }
        self.extreme_from(grid, batched, maximum, none)
    }

    /// The near grid of a packet's rays: `None` unless every ray in it has steps short enough
    /// for the coarse scan and all go the same way along each axis.
    #[inline(always)]
    fn packet_near<'b>(&self, lanes: &[Option<&SampleGrid>; PACKET], bounds: &'b CellBounds) -> Option<&'b NearGrid> {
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
    fn extreme_packet(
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
    fn fold_packet(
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
    fn extreme_from(&self, grid: &SampleGrid, batched: bool, maximum: bool, init: f32) -> f32 {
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
    fn extreme_serial(&self, ray: &Span, maximum: bool, linear: bool, mask: Option<&MaskRay<'_>>, best: &StdCell<f32>) {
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
    fn extreme_batched(&self, grid: &SampleGrid, maximum: bool, best: &StdCell<f32>) {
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
                            if !volume::beats(bounds.bound(self.sampler.base_of(p)), best.get(), maximum) {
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

    /// VTK's GPU average and additive modes: grey `v` with alpha 1 for every ray that meets the
    /// (clipped) volume. Average: `v = mean(α(s)·s_n)`; additive: `v = Σ α(s)·(len/u)·s_n`.
    fn accumulate(&self, ray: &Span, additive: bool) -> [f32; 4] {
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
    fn isosurface(&self, ray: &Span, to_eye: [f32; 3]) -> [f32; 4] {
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
        let Span { oi, di, ta, tb, .. } = *ray;
        let at = |t: f64| [(oi[0] + t * di[0]) as f32, (oi[1] + t * di[1]) as f32, (oi[2] + t * di[2]) as f32];
        let shade = self.property.shading.enabled;
        // The interval's ends count as samples too: a surface between the entry (or a cut, or the
        // seam to a neighbouring volume) and the first grid sample is not lost.
        let mut prev = (self.scalar(at(ta)), ta);
        let mut go_on = true;
        let mut visit = |s: f32, t: f64| -> bool {
            let (s_prev, t_prev) = prev;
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
                    let color = if shade { self.shade(e.rgb, self.scalar_gradient(at(t_hit)), to_eye) } else { e.rgb };
                    go_on = hit(t_hit, color, e.alpha);
                }
            }
            prev = (s, t);
            go_on
        };
        // No skipping: a crossing may lie between the last sample before a block and the first after.
        let mut open = true;
        self.march(ray, Skip::Never, |p, t, _, _| {
            open = visit(self.scalar(p), t);
            open
        });
        if open {
            visit(self.scalar(at(tb)), tb);
        }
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

/// MIP's (`maximum`) or MinIP's rule for one sample: `s` counts only where a corner of its cell
/// (`corner_extreme`, the largest or smallest) beats the running extreme `best` (the interpolant
/// lies between the corners, so where none beats it the blend is not needed).
#[inline(always)]
fn fold_extreme(best: f32, corner_extreme: f32, s: f32, maximum: bool) -> f32 {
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
fn lowered_guess(g: f32, by: f32, maximum: bool) -> f32 {
    if maximum {
        g - by
    } else {
        g + by
    }
}

/// Whether the running extreme has reached the saturation value: the pixel is final.
#[inline(always)]
fn saturated(best: f32, saturation: f32, maximum: bool) -> bool {
    if maximum {
        best >= saturation
    } else {
        best <= saturation
    }
}

/// Rays per MIP or MinIP packet (see [`RayCaster::extreme_packet`]).
const PACKET: usize = BATCH;

/// The most lanes of a packet that missed their guess which are cast again one by one; more are
/// cast again as a packet.
const PACKET_RECAST_FROM: usize = 4;

/// Rays are interleaved in groups of `GROUP x GROUP` neighbouring pixels (see
/// [`RayCaster::composite_block`]).
const GROUP: usize = 4;

/// The fewest visible samples of a shaded interpolate-first batch that are finished (gradient
/// opacity, shading) together in lanes rather than one by one.
const FINISH_IN_LANES_FROM: u32 = 3;

/// The fewest cells straddling labels in a classify-first batch without gradients that are
/// classified together in lanes rather than one by one.
const CLASSIFY_IN_LANES_FROM: u32 = 2;

impl<T: Voxel> RayCaster<'_, T> {
    /// [`RayCaster::render_block_any`] compiled for x86-64-v3, like [`RayCaster::render_pixel_avx2`].
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt")]
    fn render_block_avx2(&self, x0: usize, y0: usize, x1: usize, y1: usize, out: &mut [[f32; 4]]) {
        self.render_block_any(x0, y0, x1, y1, out);
    }

    /// The pixels of a block into `out` (rows from the top): with `simd`, MIP and MinIP rays
    /// start from their neighbours' values and linear composite rays are interleaved; every
    /// other case renders pixel by pixel.
    #[inline(always)]
    fn render_block_any(&self, x0: usize, y0: usize, x1: usize, y1: usize, out: &mut [[f32; 4]]) {
        match (self.simd, self.property.blend, self.mode()) {
            (true, BlendMode::MaximumIntensity, _) => self.extreme_block(x0, y0, x1, y1, out, true),
            (true, BlendMode::MinimumIntensity, _) => self.extreme_block(x0, y0, x1, y1, out, false),
            (true, BlendMode::Composite, INTERPOLATE_FIRST) => self.composite_block::<INTERPOLATE_FIRST>(x0, y0, x1, y1, out),
            (true, BlendMode::Composite, CLASSIFY_FIRST) => self.composite_block::<CLASSIFY_FIRST>(x0, y0, x1, y1, out),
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

/// The sample grid of one ray: where sample `k` is and how long a segment it stands for.
pub(crate) struct SampleGrid {
    pub(crate) ray: Span,
    pub(crate) step: f64,
    pub(crate) step_f32: f32,
    /// `1 / step`, computed once per render (not per run: divisions are slow).
    pub(crate) inv_step: f64,
    pub(crate) k0: i64,
    pub(crate) k1: i64,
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
    fn positions_every(&self, k: i64, stride: usize, avx2: bool) -> [[f32; BATCH]; 3] {
        #[cfg(target_arch = "x86_64")]
        if avx2 {
            debug_assert!(crate::simd::has_avx2());
            // SAFETY: callers pass `avx2` only where the CPU has it.
            #[allow(unsafe_code)]
            return unsafe { crate::simd::positions(&self.base, &self.dp, k, stride) };
        }
        let mut p = [[0f32; BATCH]; 3];
        for a in 0..3 {
            for l in 0..BATCH {
                p[a][l] = (self.base[a] + (k + (stride * l) as i64) as f64 * self.dp[a]) as f32;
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
        let Span { oi, di, anchor, ta, tb, .. } = self.ray;
        let kf = k as f64;
        let t = anchor + kf * self.step;
        if k != self.k0 && k != self.k1 {
            // The common case: a full step, position straight from k.
            let (b, d) = (&self.base, &self.dp);
            return ([(b[0] + kf * d[0]) as f32, (b[1] + kf * d[1]) as f32, (b[2] + kf * d[2]) as f32], t, self.step_f32, true);
        }
        let (t, seg) = if self.k1 < self.k0 {
            // No grid point in the interval: one sample in its middle for all of it.
            (0.5 * (ta + tb), tb - ta)
        } else {
            let seg_start = if k == self.k0 { ta } else { t - 0.5 * self.step };
            let seg_end = if k == self.k1 { tb } else { t + 0.5 * self.step };
            // The ends may sit a rounding error outside the interval; clamp them onto it.
            (t.clamp(ta, tb), (seg_end - seg_start).max(0.0))
        };
        ([(oi[0] + t * di[0]) as f32, (oi[1] + t * di[1]) as f32, (oi[2] + t * di[2]) as f32], t, seg as f32, false)
    }
}

/// Where a ray's coarse scan stands (see [`NearGrid`](crate::cell_bounds::NearGrid)): from sample `from`, segment `j` (samples
/// `from + SEGMENT * j ..`) may be passed over where bit `j` of `pass` is set. One batch of
/// reads answers for `BATCH` segments; the fine tests take over in the segments it cannot pass.
#[derive(Clone, Copy)]
pub(crate) struct SegmentScan {
    from: i64,
    pass: u32,
}

impl SegmentScan {
    /// A scan that covers no sample.
    pub(crate) const NONE: SegmentScan = SegmentScan { from: i64::MIN / 4, pass: 0 };

    /// Whether sample `k` lies in the scanned segments.
    #[inline(always)]
    fn covers(&self, k: i64) -> bool {
        (0..(SEGMENT * BATCH) as i64).contains(&(k - self.from))
    }

    /// If sample `k`'s segment may be passed over: the first sample after it and the passable
    /// segments that follow it.
    #[inline(always)]
    fn pass_from(&self, k: i64) -> Option<i64> {
        if !self.covers(k) {
            return None;
        }
        let j = (k - self.from) / SEGMENT as i64;
        let run = (self.pass >> j).trailing_ones();
        (run > 0).then(|| self.from + SEGMENT as i64 * (j + i64::from(run)))
    }

    /// The scan from `k` on with the segments whose lanes are set in `pass`.
    #[inline(always)]
    fn new(k: i64, pass: u32) -> Self {
        SegmentScan { from: k, pass: pass & ((1 << BATCH) - 1) }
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

/// [`RayCaster::next_run`] for MIP (`MAXIMUM`) and MinIP: passes over the blocks whose range
/// cannot beat `best` (the running extreme, fixed while the walk looks for the next run), then
/// makes a run of the one block that can. Each block is decided when the ray reaches it, since
/// the extreme rises (or falls) as the ray goes.
#[inline(always)]
fn next_extreme_run<const MAXIMUM: bool>(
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
struct RunSearch<'c> {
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
fn next_visible_run(walk: &mut BlockWalk, visible: &[bool], mut s: RunSearch<'_>) -> Option<(i64, i64)> {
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

/// Composites the lanes in `lanes` (a bit mask) of a batch finished in lanes, in order, into
/// `acc`, leaving out those of opacity 0; false once the ray is opaque (the per-sample loop's
/// rules, so the same bits).
#[inline(always)]
fn composite_lanes(acc: &mut [f32; 4], colors: &[[f32; BATCH]; 3], alphas: &[f32; BATCH], mut lanes: u32) -> bool {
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

/// [`powi_inline`] of every lane: the same multiplications in the same order.
#[inline(always)]
fn powi_batch(mut x: [f32; BATCH], n: i32) -> [f32; BATCH] {
    let mut b = n.unsigned_abs();
    let mut r = [1.0f32; BATCH];
    loop {
        if b & 1 != 0 {
            for l in 0..BATCH {
                r[l] *= x[l];
            }
        }
        b /= 2;
        if b == 0 {
            break;
        }
        for v in &mut x {
            *v *= *v;
        }
    }
    if n < 0 {
        for v in &mut r {
            *v = 1.0 / *v;
        }
    }
    r
}

/// `x^n` by square-and-multiply, the loop of compiler-rt's `__powisf2` (which `f32::powi` calls
/// out of line), so the same bits, inlined into the shading of every visible sample.
#[inline(always)]
fn powi_inline(mut x: f32, n: i32) -> f32 {
    let mut b = n.unsigned_abs();
    let mut r = 1.0f32;
    loop {
        if b & 1 != 0 {
            r *= x;
        }
        b /= 2;
        if b == 0 {
            break;
        }
        x *= x;
    }
    if n < 0 {
        1.0 / r
    } else {
        r
    }
}

/// `ceil` without a libm call (the baseline x86-64 target has no rounding instruction).
#[inline(always)]
fn ceil_i64(x: f64) -> i64 {
    let i = x as i64;
    if (i as f64) < x {
        i + 1
    } else {
        i
    }
}

/// Where a ray meets a volume's point bounds: index-space origin `oi` and direction `di` (per
/// world unit of `t`) and the interval `[t0, t1]` (`t0` may be behind the camera).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Entry {
    pub(crate) oi: [f64; 3],
    pub(crate) di: [f64; 3],
    /// `1 / di` per axis (see [`inverse`]).
    pub(crate) inv_di: [f64; 3],
    pub(crate) t0: f64,
    pub(crate) t1: f64,
}

/// Where [`RayCaster::next_run`] stands.
pub(crate) struct RunCursor {
    k: i64,
    t_enter: f64,
    /// Where the walk ends: the interval's end, or earlier where the ray leaves the box of the
    /// blocks that can be drawn.
    t_stop: f64,
    state: RunState,
    walk: Option<BlockWalk>,
}

impl RunCursor {
    /// A cursor with no more runs.
    fn done() -> Self {
        RunCursor { k: 0, t_enter: 0.0, t_stop: 0.0, state: RunState::Done, walk: None }
    }
}

#[derive(Clone, Copy)]
enum RunState {
    /// One run from `k` to the given last sample, then done.
    Whole(i64),
    /// Walking the blocks.
    Walk,
    Done,
}

/// A ray clipped to what is drawn: index-space origin `oi` and direction `di` (per world unit of
/// `t`), the sample grid's `anchor`, and the interval `[ta, tb]`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Span {
    pub(crate) oi: [f64; 3],
    pub(crate) di: [f64; 3],
    /// `1 / di` per axis (see [`inverse`]).
    pub(crate) inv_di: [f64; 3],
    pub(crate) anchor: f64,
    pub(crate) ta: f64,
    pub(crate) tb: f64,
}

/// `1 / d`, computed once per ray for the slab tests and the block walk (divisions are slow).
#[inline(always)]
pub(crate) fn inverse(d: f64) -> f64 {
    1.0 / d
}

/// Ray/box intersection (slab method): the `t` interval where `o + t·d` lies in `[lo, hi]`
/// (`inv_d = 1 / d` per axis).
#[inline(always)]
fn slab(o: [f64; 3], d: [f64; 3], inv_d: [f64; 3], lo: [f64; 3], hi: [f64; 3]) -> Option<(f64, f64)> {
    let mut t0 = f64::NEG_INFINITY;
    let mut t1 = f64::INFINITY;
    for a in 0..3 {
        if d[a].abs() < 1e-300 {
            // Parallel to this pair of faces: inside or never. A small tolerance keeps rays that
            // run exactly along a face (a flat, one-voxel-thick volume).
            if o[a] < lo[a] - 1e-9 || o[a] > hi[a] + 1e-9 {
                return None;
            }
            continue;
        }
        let inv = inv_d[a];
        let (mut ta, mut tb) = ((lo[a] - o[a]) * inv, (hi[a] - o[a]) * inv);
        if ta > tb {
            std::mem::swap(&mut ta, &mut tb);
        }
        t0 = t0.max(ta);
        t1 = t1.min(tb);
    }
    if t1 < t0.max(0.0) {
        None
    } else {
        Some((t0, t1))
    }
}

impl<T: Voxel> LayerCaster for RayCaster<'_, T> {
    fn blend(&self) -> BlendMode {
        self.property.blend
    }
    fn entry(&self, origin: Vec3, dir: Vec3) -> Option<Entry> {
        RayCaster::entry(self, origin, dir)
    }
    fn span_from(&self, entry: &Entry, origin: Vec3, dir: Vec3, anchor: f64) -> Option<Span> {
        RayCaster::span_from(self, entry, origin, dir, anchor)
    }
    fn index_ray(&self, origin: Vec3, dir: Vec3) -> ([f64; 3], [f64; 3]) {
        (math::transform_point(&self.index_from_world, origin), math::transform_vector(&self.index_from_world, dir))
    }
    fn sample_grid(&self, span: &Span) -> SampleGrid {
        RayCaster::sample_grid(self, span)
    }
    fn composite_cursor(&self, grid: &SampleGrid) -> RunCursor {
        self.cursor(grid, self.composite_skip())
    }
    fn next_composite_run(&self, grid: &SampleGrid, cursor: &mut RunCursor) -> Option<(i64, i64)> {
        self.next_run(grid, cursor, self.composite_skip())
    }
    fn composite_run(
        &self,
        grid: &SampleGrid,
        from: i64,
        to: i64,
        to_eye: [f32; 3],
        acc: &mut [f32; 4],
        mask: Option<&MaskRay<'_>>,
    ) -> bool {
        self.composite_run_any(grid, from, to, to_eye, acc, mask)
    }
    fn classify_sample(&self, grid: &SampleGrid, k: i64, to_eye: [f32; 3]) -> Option<([f32; 3], f32)> {
        RayCaster::classify_sample(self, grid, k, to_eye)
    }
    fn extreme(&self, span: &Span, maximum: bool, mask: Option<&MaskRay<'_>>) -> Option<[f32; 4]> {
        RayCaster::extreme(self, span, maximum, mask)
    }
    fn accumulate_parts(&self, span: &Span, additive: bool, mask: Option<&MaskRay<'_>>) -> (f32, u32) {
        RayCaster::accumulate_parts(self, span, additive, mask)
    }
    fn iso_hits(
        &self,
        span: &Span,
        to_eye: [f32; 3],
        mask: Option<&MaskRay<'_>>,
        hit: &mut dyn FnMut(f64, [f32; 3], f32) -> bool,
    ) {
        RayCaster::iso_hits(self, span, to_eye, mask, hit)
    }
    fn mask_grid(&self, labels: &[i64], show_inside: bool, rescale: crate::volume::Rescale) -> MaskGrid {
        MaskGrid::build(self.data, self.dims, labels, show_inside, rescale)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The inlined power gives `f32::powi`'s bits (compiler-rt's loop) for the specular powers
    /// shading uses.
    #[test]
    fn powi_inline_matches_powi() {
        for n in -3..=128 {
            for i in 0..=1000 {
                let x = i as f32 / 1000.0;
                let (ours, std) = (powi_inline(x, n), std::hint::black_box(x).powi(std::hint::black_box(n)));
                assert_eq!(ours.to_bits(), std.to_bits(), "{x}^{n}: {ours} vs {std}");
            }
        }
    }
}
