//! Host-side set-up of one frame: packs the core's frame plan (`voxray_core::plan::LayerPlan`:
//! validation, sample step, table, iso values, transforms) and the camera's ray set-up into the
//! records of `gpu_data`. Everything that depends on the camera is computed here in f64, as the
//! CPU does per ray, and rounded to f32 once.

use crate::gpu_data::{self, Frame, Layer};
use voxray_core::lightrays::layer_diagonal;
use voxray_core::math::{self, Mat4, Vec3};
use voxray_core::plan::{LayerPlan, TableSpec};
use voxray_core::render::EARLY_TERMINATION_ALPHA;
use voxray_core::{BlendMode, ClassifyOrder, Interpolation, RenderSettings, Result, Volume, VolumeProperty};

/// One frame's records, before the renderer places the tables (`Layer::lut_offset`, ...).
pub(crate) struct PreparedFrame {
    pub frame: Frame,
    pub layer: Layer,
    pub lut_key: TableSpec,
    /// Gradient-opacity nodes, iso values and clip planes, at the offsets already set in `layer`.
    pub aux: Vec<[f32; 4]>,
    /// For the lighting rays (`lightrays.rs`): the plan's maps, its shadow-reach diagonal
    /// (`lightrays::layer_diagonal`) and its sample step, in f64.
    pub world_from_index: Mat4,
    pub index_from_world: Mat4,
    pub diagonal: f64,
    pub step: f64,
}

fn f3(v: Vec3) -> [f32; 3] {
    [v[0] as f32, v[1] as f32, v[2] as f32]
}

/// The frame plan of `volume` (the checks of `RayCaster::new`) packed into the shader's records,
/// with `RayGenerator::new`'s camera set-up and what the shader needs per frame.
pub(crate) fn prepare(volume: &Volume<'_>, property: &VolumeProperty, settings: &RenderSettings) -> Result<PreparedFrame> {
    let plan = LayerPlan::new(volume, property, settings)?;
    let index_from_world = plan.index_from_world;
    let step = plan.step;
    let dims = plan.dims;

    // RayGenerator::new: the camera frame and the half extents of the view.
    let camera = &settings.camera;
    camera.validate()?;
    let cam = camera.frame()?;
    let aspect = settings.width as f64 / settings.height as f64;
    let half_h =
        if camera.parallel_projection { camera.parallel_scale } else { (camera.view_angle_deg.to_radians() / 2.0).tan() };
    let half_w = half_h * aspect;

    let frame = Frame {
        right: f3(cam.right),
        half_w: half_w as f32,
        up: f3(cam.up),
        half_h: half_h as f32,
        forward: f3(cam.forward),
        parallel: u32::from(camera.parallel_projection),
        width: settings.width as u32,
        height: settings.height as u32,
        layer_count: 1,
        early_termination_alpha: EARLY_TERMINATION_ALPHA,
        scene_mode: gpu_data::SCENE_DEPTH,
        overlap: gpu_data::OVERLAP_MIX,
        visible_count: 0,
        scene_step: step as f32,
        visible: [[0; 4]; 2],
        row0: 0,
        _pad: [0; 3],
    };

    let mut aux: Vec<[f32; 4]> = Vec::new();
    // Gradient opacity: the nodes of the function itself (the CPU evaluates it per sample, not
    // from a table).
    let go_offset = aux.len() as u32;
    if let Some(go) = &property.gradient_opacity {
        aux.extend(go.nodes().iter().map(|n| [n.x as f32, n.y[0] as f32, n.midpoint as f32, n.sharpness as f32]));
    }
    let go_count = aux.len() as u32 - go_offset;
    // Iso values, in stored units and sorted.
    let iso_offset = aux.len() as u32;
    if property.blend == BlendMode::Isosurface {
        aux.extend(plan.iso_values.iter().map(|&v| [v, 0.0, 0.0, 0.0]));
    }
    let iso_count = aux.len() as u32 - iso_offset;
    // Clip planes: (normal, n·(camera − p)) and the change of that base per unit of ndc for
    // parallel rays, whose origins move across the image (`clip_ray`'s `base`).
    let clip_offset = aux.len() as u32;
    for plane in &settings.clip_planes {
        let (p, n) = (plane.origin, plane.normal);
        let base = math::dot(n, math::sub(cam.position, p));
        aux.push([n[0] as f32, n[1] as f32, n[2] as f32, base as f32]);
        aux.push([(math::dot(n, cam.right) * half_w) as f32, (math::dot(n, cam.up) * half_h) as f32, 0.0, 0.0]);
    }
    let clip_count = settings.clip_planes.len() as u32;

    let row = |r: usize| [index_from_world[r][0] as f32, index_from_world[r][1] as f32, index_from_world[r][2] as f32, 0.0];
    let grad_row = |j: usize| {
        let g = plan.world_grad_from_index_grad[j];
        [g[0], g[1], g[2], 0.0]
    };
    let crop = settings.crop;
    let [saturation_lo, saturation_hi] = plan.extreme_saturation;
    let p = property.shading.specular_power;
    let layer = Layer {
        index_from_world: [row(0), row(1), row(2)],
        world_grad: [grad_row(0), grad_row(1), grad_row(2)],
        origin_index: f3(math::transform_point(&index_from_world, cam.position)),
        step: step as f32,
        right_index: f3(math::scale(math::transform_vector(&index_from_world, cam.right), half_w)),
        inv_unit: plan.inv_unit,
        up_index: f3(math::scale(math::transform_vector(&index_from_world, cam.up), half_h)),
        data_lo: plan.data_lo,
        max_index: [(dims[0] - 1) as f32, (dims[1] - 1) as f32, (dims[2] - 1) as f32],
        inv_data_span: plan.inv_data_span,
        crop_lo: crop.map_or([0.0; 3], |c| [c[0] as f32, c[2] as f32, c[4] as f32]),
        has_crop: u32::from(crop.is_some()),
        crop_hi: crop.map_or([0.0; 3], |c| [c[1] as f32, c[3] as f32, c[5] as f32]),
        gradient_magnitude_scale: plan.gradient_magnitude_scale,
        dims: [dims[0] as i32, dims[1] as i32, dims[2] as i32],
        blend: match property.blend {
            BlendMode::Composite => gpu_data::BLEND_COMPOSITE,
            BlendMode::MaximumIntensity => gpu_data::BLEND_MAXIMUM,
            BlendMode::MinimumIntensity => gpu_data::BLEND_MINIMUM,
            BlendMode::AverageIntensity => gpu_data::BLEND_AVERAGE,
            BlendMode::Additive => gpu_data::BLEND_ADDITIVE,
            BlendMode::Isosurface => gpu_data::BLEND_ISOSURFACE,
        },
        texel_origin: [0; 3],
        interpolation: match property.interpolation {
            Interpolation::Nearest => gpu_data::INTERPOLATION_NEAREST,
            Interpolation::Linear => gpu_data::INTERPOLATION_LINEAR,
            Interpolation::SmoothLabels => gpu_data::INTERPOLATION_SMOOTH_LABELS,
        },
        classify_first: u32::from(property.classify_order == ClassifyOrder::ClassifyFirst),
        // Lighting rays shade every layer (the property's coefficients), as `RayCaster::from_plan`.
        shade: u32::from(property.shading.enabled || settings.lighting.uses_lighting_rays()),
        specular_power_int: plan.specular_power_int.unwrap_or(-1),
        ambient: property.shading.ambient,
        diffuse: property.shading.diffuse,
        specular: property.shading.specular,
        specular_power: p,
        saturation_lo,
        saturation_hi,
        go_offset,
        go_count,
        iso_offset,
        iso_count,
        clip_offset,
        clip_count,
        // Set by the renderer once the table is placed.
        lut_lo: 0.0,
        lut_scale: 0.0,
        lut_last: 0.0,
        lut_labels: 0,
        lut_offset: 0,
        texture_slot: 0,
        mask_layer: gpu_data::NO_MASK,
        mask_slot: 0,
        mask_show_inside: 0,
        // Set by the renderer for the smooth label mode.
        blocks: [1; 3],
        blocks_offset: 0,
        label_go_offset: gpu_data::NO_LABEL_GO,
        mean_spacing: plan.mean_spacing,
        // Set by the renderer (renderer/skip.rs).
        skip_mode: gpu_data::SKIP_NONE,
        skip_offset: 0,
        skip_blocks: [1; 3],
        skip_block: 1,
    };
    Ok(PreparedFrame {
        frame,
        layer,
        aux,
        world_from_index: plan.world_from_index,
        index_from_world: plan.index_from_world,
        diagonal: layer_diagonal(&plan),
        step,
        lut_key: plan.table,
    })
}
