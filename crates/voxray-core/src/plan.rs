//! The frame plan: everything a frame derives from (volumes, properties, settings, camera) before
//! a ray is cast, computed once per frame and consumed by every engine: the CPU's
//! [`RayCaster`](crate::render::RayCaster) and scene renderer, and the GPU's set-up, which only
//! packs it into its records.
//!
//! [`LayerPlan`] is one volume's: the checks, the sample step, the table in stored units
//! ([`TableSpec`]), the iso values, the MIP/MinIP saturation bounds, the gradient scales and the
//! transforms. [`ScenePlan`] is a scene's: which layers are drawn, whether the single-volume
//! renderer draws it, the shared sample step and each layer's settings.
//!
//! The default sample step is defined once, here ([`default_step`]): the smallest world voxel
//! spacing of the drawn volumes (VTK GPU's AutoAdjustSampleDistances), times the settings'
//! [`step_factor`](RenderSettings::step_factor) (a preview's coarser steps).

use crate::error::{Error, Result};
use crate::math::{self, Mat4, Vec3};
use crate::property::{BlendMode, ClipPlane, Layer, RenderSettings, SceneOptions, VolumeProperty, MAX_SAMPLES_PER_RAY};
use crate::transfer::{Classifier, ScalarLut};
use crate::volume::{Grid, Rescale, Volume};

/// The smallest world voxel spacing of `grids`: the default sample distance.
pub fn default_step<'g>(grids: impl IntoIterator<Item = &'g Grid>) -> f64 {
    grids.into_iter().flat_map(|g| g.world_spacing()).fold(f64::INFINITY, f64::min)
}

/// The world distance between samples for a volume on `grid`: the settings' sample distance, else
/// [`default_step`], times the settings' step factor; an error if it would take more than
/// [`MAX_SAMPLES_PER_RAY`] samples across the volume.
pub fn sample_step(grid: &Grid, settings: &RenderSettings) -> Result<f64> {
    let step = settings.sample_distance.unwrap_or_else(|| default_step([grid])) * settings.step_factor;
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

/// What a frame's lookup table is built from; two frames with equal specs have the same table
/// (the GPU keeps its uploaded table while the spec is unchanged).
#[derive(Clone, Debug, PartialEq)]
pub struct TableSpec {
    pub classifier: Classifier,
    /// The volume's value range (after its rescale).
    pub data_range: (f64, f64),
    /// The table is read in the volume's stored units (`ScalarLut::in_stored_units`).
    pub rescale: Rescale,
    /// The sample step over the opacity unit distance.
    pub step_over_unit: f32,
}

impl TableSpec {
    /// The table, written in values and moved into the stored units the voxels are read in.
    pub fn build(&self) -> Result<ScalarLut> {
        Ok(ScalarLut::new(&self.classifier, self.data_range, self.step_over_unit)?.in_stored_units(self.rescale))
    }

    /// The label id of a label table's first entry.
    pub fn first_label_id(&self) -> i64 {
        ScalarLut::first_label_id(self.data_range)
    }
}

/// One volume's part of a frame (see the module's documentation).
#[derive(Clone, Debug)]
pub struct LayerPlan {
    pub dims: [usize; 3],
    pub world_from_index: Mat4,
    pub index_from_world: Mat4,
    /// Transpose of the linear part of `index_from_world`: turns an index-space gradient into a
    /// world-space one (`∇_world f = Mᵀ ∇_index f`).
    pub world_grad_from_index_grad: [[f32; 3]; 3],
    pub step: f64,
    pub table: TableSpec,
    /// The property's iso values in stored units, sorted.
    pub iso_values: Vec<f32>,
    /// MinIP may stop at or below `[0]`, MIP at or above `[1]` (stored units).
    pub extreme_saturation: [f32; 2],
    /// Turns the stored scalar's world gradient into gradient opacity's argument: values per mean
    /// world voxel spacing.
    pub gradient_magnitude_scale: f32,
    /// The mean world voxel spacing (the smooth label mode's indicators, which are 0 to 1 whatever
    /// the rescale, take it alone).
    pub mean_spacing: f32,
    /// `1 / opacity_unit_distance`.
    pub inv_unit: f32,
    /// Data range, for VTK's normalised scalar `s_n = (s - lo) / (hi - lo)`: `lo` and `1 / (hi - lo)`
    /// (1 for a constant volume), in stored units.
    pub data_lo: f32,
    pub inv_data_span: f32,
    /// The specular power when it is a small integer.
    pub specular_power_int: Option<i32>,
}

impl LayerPlan {
    /// Validates the property and the settings and derives the frame's values for `volume`.
    pub fn new(volume: &Volume<'_>, property: &VolumeProperty, settings: &RenderSettings) -> Result<Self> {
        property.validate()?;
        settings.validate()?;
        let grid = &volume.grid;
        let index_from_world =
            grid.index_from_world().ok_or_else(|| Error::Volume("the volume's transform is singular".into()))?;
        let spacing = grid.world_spacing();
        let step = sample_step(grid, settings)?;
        let mut world_grad_from_index_grad = [[0f32; 3]; 3];
        for (j, row) in world_grad_from_index_grad.iter_mut().enumerate() {
            for (a, v) in row.iter_mut().enumerate() {
                *v = index_from_world[a][j] as f32;
            }
        }
        let span = volume.range.1 - volume.range.0;
        let p = property.shading.specular_power;
        Ok(LayerPlan {
            dims: grid.dims,
            world_from_index: grid.world_from_index(),
            index_from_world,
            world_grad_from_index_grad,
            step,
            table: TableSpec {
                classifier: property.classifier.clone(),
                data_range: volume.value_range(),
                rescale: volume.rescale,
                step_over_unit: (step / property.opacity_unit_distance) as f32,
            },
            iso_values: stored_iso_values(property, volume),
            extreme_saturation: extreme_saturation(&property.classifier, volume),
            gradient_magnitude_scale: (mean_spacing(&spacing) * volume.rescale.slope) as f32,
            mean_spacing: mean_spacing(&spacing) as f32,
            inv_unit: (1.0 / property.opacity_unit_distance) as f32,
            data_lo: volume.range.0 as f32,
            inv_data_span: if span > 0.0 { (1.0 / span) as f32 } else { 1.0 },
            specular_power_int: (p.fract() == 0.0 && p <= 128.0).then_some(p as i32),
        })
    }
}

/// The property's iso values in the volume's stored units, sorted.
fn stored_iso_values(property: &VolumeProperty, volume: &Volume<'_>) -> Vec<f32> {
    let mut iso: Vec<f32> = property.iso_values.iter().map(|&v| volume.rescale.stored(v) as f32).collect();
    iso.sort_by(f32::total_cmp);
    iso
}

/// The mean world voxel spacing: VTK measures gradient magnitudes for gradient opacity per mean
/// voxel.
fn mean_spacing(world_spacing: &Vec3) -> f64 {
    world_spacing.iter().sum::<f64>() / 3.0
}

/// MinIP may stop at or below `[0]`, MIP at or above `[1]` (stored units): beyond the transfer
/// functions' nodes the classification is constant, and no voxel goes beyond the volume's range.
fn extreme_saturation(classifier: &Classifier, volume: &Volume<'_>) -> [f32; 2] {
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

/// A scene's part of a frame (see the module's documentation).
#[derive(Clone, Debug)]
pub struct ScenePlan {
    /// The drawn layers, in order.
    pub visible: Vec<usize>,
    /// The one visible layer when no layer is masked: the single-volume renderer draws the
    /// scene, with that layer's own step.
    pub single: Option<usize>,
    /// The sample step every layer shares (multi-layer scenes).
    pub step: f64,
    /// Per layer: the settings it is cast with (its planes and crop, the scene's; the shared
    /// step, or for `single` the scene's sample distance and step factor).
    pub settings: Vec<RenderSettings>,
}

impl ScenePlan {
    /// Validates the scene and the settings and plans every layer's settings. `general`: plan even
    /// a single visible layer as a scene (the tests' check that the scene integrator reduces to
    /// the single-volume renderer).
    pub fn new(layers: &[Layer<'_>], settings: &RenderSettings, options: &SceneOptions, general: bool) -> Result<Self> {
        validate_scene(layers, settings, options)?;
        settings.validate()?;
        let visible: Vec<usize> = (0..layers.len()).filter(|&n| layers[n].visible).collect();
        let masked = layers.iter().any(|l| l.mask.is_some());
        let single = match (visible.as_slice(), masked, general) {
            ([only], false, false) => Some(*only),
            _ => None,
        };
        let step = settings.sample_distance.unwrap_or_else(|| default_step(visible.iter().map(|&n| &layers[n].volume.grid)))
            * settings.step_factor;
        let settings = layers
            .iter()
            .enumerate()
            .map(|(n, layer)| match single {
                Some(only) if only == n => layer_settings(layer, settings, options, settings.sample_distance),
                _ => RenderSettings { step_factor: 1.0, ..layer_settings(layer, settings, options, Some(step)) },
            })
            .collect();
        Ok(ScenePlan { visible, single, step, settings })
    }
}

/// Prefixes an error with the layer it comes from.
pub fn in_layer(n: usize, e: Error) -> Error {
    match e {
        Error::Volume(m) => Error::Volume(format!("layer {n}: {m}")),
        Error::TransferFunction { field, message } => Error::tf(format!("layers[{n}].{field}"), message),
        Error::Setting { field, message } => Error::setting(format!("layers[{n}].{field}"), message),
        Error::Camera(m) => Error::Camera(m),
        Error::Cancelled => Error::Cancelled,
    }
}

/// The two families of scenes (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Family {
    /// Composite and isosurface layers, composited in depth order.
    Depth,
    /// One projection mode (MIP, MinIP, average or additive).
    Projection(BlendMode),
}

pub fn family(blend: BlendMode) -> Family {
    match blend {
        BlendMode::Composite | BlendMode::Isosurface => Family::Depth,
        other => Family::Projection(other),
    }
}

fn blend_name(blend: BlendMode) -> &'static str {
    match blend {
        BlendMode::Composite => "composite",
        BlendMode::MaximumIntensity => "mip",
        BlendMode::MinimumIntensity => "minip",
        BlendMode::AverageIntensity => "average",
        BlendMode::Additive => "additive",
        BlendMode::Isosurface => "iso",
    }
}

/// Checks what concerns the scene as a whole; each layer's own inputs are checked when its
/// caster is built.
pub fn validate_scene(layers: &[Layer<'_>], settings: &RenderSettings, options: &SceneOptions) -> Result<()> {
    if layers.is_empty() {
        return Err(Error::setting("layers", "a scene needs at least one volume"));
    }
    let visible: Vec<usize> = (0..layers.len()).filter(|&n| layers[n].visible).collect();
    let Some(&first) = visible.first() else {
        return Err(Error::setting("layers", format!("all {} layers are hidden; nothing to draw", layers.len())));
    };
    let fam = family(layers[first].property.blend);
    for &n in &visible[1..] {
        let b = layers[n].property.blend;
        if family(b) != fam {
            return Err(Error::setting(
                format!("layers[{n}].blend"),
                format!(
                    "{:?} cannot be combined with layer {first}'s {:?}: a scene is either composite/iso layers, \
                     or layers of one projection mode (mip, minip, average or additive)",
                    blend_name(b),
                    blend_name(layers[first].property.blend)
                ),
            ));
        }
    }
    if settings.crop.is_some() {
        return Err(Error::setting("crop", "in a scene, crop each layer (its index box) or give a world_crop box"));
    }
    for (n, layer) in layers.iter().enumerate() {
        if let Some(m) = &layer.mask {
            if m.layer >= layers.len() {
                return Err(Error::setting(
                    format!("layers[{n}].mask"),
                    format!("refers to layer {} but the scene has {} layers", m.layer, layers.len()),
                ));
            }
            if m.layer == n {
                return Err(Error::setting(format!("layers[{n}].mask"), "a layer cannot mask itself"));
            }
            if m.labels.is_empty() {
                return Err(Error::setting(format!("layers[{n}].mask"), "needs at least one label id"));
            }
        }
    }
    if let Some(c) = options.world_crop {
        for a in 0..3 {
            let (lo, hi) = (c[2 * a], c[2 * a + 1]);
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(Error::setting("world_crop", format!("axis {a}: [{lo}, {hi}] must be finite with min <= max")));
            }
        }
    }
    Ok(())
}

/// The world crop box as six clipping planes.
pub fn crop_planes(c: [f64; 6]) -> [ClipPlane; 6] {
    let plane = |origin: Vec3, normal: Vec3| ClipPlane { origin, normal };
    [
        plane([c[0], 0.0, 0.0], [1.0, 0.0, 0.0]),
        plane([c[1], 0.0, 0.0], [-1.0, 0.0, 0.0]),
        plane([0.0, c[2], 0.0], [0.0, 1.0, 0.0]),
        plane([0.0, c[3], 0.0], [0.0, -1.0, 0.0]),
        plane([0.0, 0.0, c[4]], [0.0, 0.0, 1.0]),
        plane([0.0, 0.0, c[5]], [0.0, 0.0, -1.0]),
    ]
}

/// The settings one layer is cast with: the scene's planes and crop box plus its own, its own
/// index crop, and the sample distance `step`.
pub fn layer_settings(layer: &Layer<'_>, settings: &RenderSettings, options: &SceneOptions, step: Option<f64>) -> RenderSettings {
    let mut s = settings.clone();
    s.clip_planes.extend(layer.clip_planes.iter().copied());
    if let Some(c) = options.world_crop {
        s.clip_planes.extend(crop_planes(c));
    }
    s.crop = layer.crop;
    s.sample_distance = step;
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Camera;
    use crate::transfer::{Node, Piecewise};
    use crate::voxel::VoxelSlice;

    fn property() -> VolumeProperty {
        let ramp = |name| Piecewise::new(name, vec![Node::linear(0.0, [0.0]), Node::linear(1.0, [1.0])], (0.0, 1.0));
        let grey = Piecewise::new("color", vec![Node::linear(0.0, [0.5; 3]), Node::linear(1.0, [1.0; 3])], (0.0, 1.0));
        VolumeProperty::new(Classifier::Continuous { color: grey.expect("colour"), opacity: ramp("opacity").expect("opacity") })
    }

    fn grid(spacing: [f64; 3]) -> Grid {
        Grid { spacing, ..Grid::new([4, 5, 6]) }
    }

    /// The default step is the smallest world spacing, the factor multiplies it or the given
    /// distance, and a factor below 1 is refused by name.
    #[test]
    fn the_step_is_the_finest_spacing_times_the_factor() {
        let g = grid([0.5, 0.25, 2.0]);
        let mut settings = RenderSettings::new(8, 8, Camera::default());
        assert_eq!(sample_step(&g, &settings).expect("step"), 0.25);
        settings.step_factor = 3.0;
        assert_eq!(sample_step(&g, &settings).expect("step"), 0.75);
        settings.sample_distance = Some(0.1);
        assert_eq!(sample_step(&g, &settings).expect("step"), 0.1 * 3.0);
        settings.step_factor = 0.5;
        let e = settings.validate().expect_err("factor below 1");
        assert!(e.to_string().contains("step_factor") && e.to_string().contains("0.5"), "{e}");
    }

    /// A scene shares the finest spacing of its drawn layers (hidden ones do not count) times the
    /// factor, and casts every layer with that step and no second factor; one drawn, unmasked
    /// layer keeps the scene's distance and factor for the single-volume renderer.
    #[test]
    fn a_scene_shares_one_step() {
        let voxels = vec![0f32; 4 * 5 * 6];
        let layer = |spacing| Layer::new(Volume::new(grid(spacing), VoxelSlice::F32(&voxels)).expect("volume"), property());
        let mut settings = RenderSettings::new(8, 8, Camera::default());
        settings.step_factor = 2.0;
        let options = SceneOptions::default();
        let hidden = Layer { visible: false, ..layer([0.1, 0.1, 0.1]) };
        let layers = [layer([1.0, 0.5, 1.0]), layer([0.75, 0.75, 0.75]), hidden];
        let plan = ScenePlan::new(&layers, &settings, &options, false).expect("plan");
        assert_eq!((plan.visible.clone(), plan.single, plan.step), (vec![0, 1], None, 1.0));
        for s in &plan.settings {
            assert_eq!((s.sample_distance, s.step_factor), (Some(1.0), 1.0));
        }
        let single = ScenePlan::new(&layers[1..], &settings, &options, false).expect("plan");
        assert_eq!(single.single, Some(0));
        assert_eq!((single.settings[0].sample_distance, single.settings[0].step_factor), (None, 2.0));
        let general = ScenePlan::new(&layers[1..], &settings, &options, true).expect("plan");
        assert_eq!((general.single, general.step, general.settings[0].step_factor), (None, 1.5, 1.0));
    }
}
