//! A box's part of a scene's frame, for sort-last rendering of scenes: several layers on one
//! grid (a data layer, a label layer, the label field that masks another layer), each cut to the
//! same box of voxels with its apron, rendered by the scene integrator over the scene's one
//! sample grid.
//!
//! # Why the partials add up to the scene
//! Every layer's caster is a box's partial caster ([`crate::render::partial`]): its rays are the
//! whole layer's, its samples the whole ray's on the scene's shared anchor, and it draws the ones
//! whose position lies in the box's owned region. The layers share the grid, so sample `k` of
//! every layer is at the same index-space point and is owned by the same box: a box composites,
//! per sample, exactly the layers the single-process scene does there, with the same overlap
//! rule. A mask reads its label layer's nearest voxel at the same whole-layer position, from the
//! box's array (an owned sample's nearest voxel lies within one voxel of the box, inside the
//! apron), so it hides the same samples. Composite partials then combine with `over` (the
//! rounding and early termination of [`crate::render::partial`], within 1/255), additive ones by
//! their sums, MIP and MinIP of one visible layer by its extreme value (the same bits).
//! Isosurface layers find the crossings from each owned sample to the next (the box reads the
//! sample after its last one, in its apron), so every crossing is found by one box; a hit's
//! depth and shading are computed in the box's index space (float rounding, within 1/255).
//!
//! # What is refused, and why
//! - Layers on different grids: ownership is a sample's position in one grid's voxels; another
//!   grid would need its own box of the world region, apron and ownership test in its own index
//!   space (not done).
//! - Average: a ray's mean needs its sample count over every box.
//! - MIP and MinIP of several visible layers: the scene picks among the layers' own extreme
//!   pixels by luminance; a partial carries one extreme value per pixel.
//! - Shadows and ambient occlusion: their rays leave the box.

use crate::error::{Error, Result};
use crate::plan::{family, in_layer, Family, LayerPlan, ScenePlan};
use crate::property::{BlendMode, Layer, RenderSettings, SceneOptions};
use crate::render::layer::LayerCaster;
use crate::render::partial::{apron_for, box_plan, extreme_partial, with_partial_renderer, PartialImage, VolumeBox, APRON};
use crate::render::{PixelRenderer, RayCaster};
use crate::scene::SceneCaster;
use crate::volume::{Grid, Volume};
use crate::with_voxels;

/// A box's partial renderer of a scene: validates the inputs, builds every layer's partial
/// caster (tables over each whole layer's value range, `layer.volume.range`), hands the scene
/// integrator to `schedule`, and finishes the partial image.
///
/// Every layer's volume is the same box's array of one grid (each with the whole layer's
/// placement); `region` places them. A scene of one visible, unmasked layer is the single
/// layer's partial render ([`with_partial_renderer`]). See the module docs for what is refused.
pub fn with_partial_scene_renderer(
    layers: &[Layer<'_>],
    settings: &RenderSettings,
    options: &SceneOptions,
    region: &VolumeBox,
    schedule: impl FnOnce(&dyn PixelRenderer) -> Result<Vec<[f32; 4]>>,
) -> Result<PartialImage> {
    let Some(first) = layers.first() else {
        return Err(Error::setting("layers", "a scene needs at least one volume"));
    };
    if settings.lighting.uses_lighting_rays() {
        return Err(Error::setting("lighting", "shadows and ambient occlusion have no partial render: their rays leave the box"));
    }
    for (n, layer) in layers.iter().enumerate() {
        let (g, f) = (&layer.volume.grid, &first.volume.grid);
        let same = g.dims == f.dims
            && g.spacing == f.spacing
            && g.origin == f.origin
            && g.direction == f.direction
            && g.world_from_volume == f.world_from_volume;
        if !same {
            return Err(Error::setting(
                format!("layers[{n}]"),
                "is not on layer 0's grid (the box's voxels, spacing, origin, direction and transform): a partial \
                 scene cuts one grid into boxes, and a sample belongs to the box whose voxels hold its position",
            ));
        }
        if layer.visible && layer.property.blend == BlendMode::AverageIntensity {
            return Err(Error::setting(
                format!("layers[{n}].blend"),
                "AverageIntensity has no partial render (a ray's mean needs its sample count over every box); use \
                 composite, MIP, MinIP, additive or iso",
            ));
        }
    }
    // The whole layers' frame plan: the same shared step, settings and transforms as the scene's
    // own render.
    let wholes: Vec<Layer<'_>> = layers
        .iter()
        .map(|l| Layer {
            volume: Volume { grid: Grid { dims: region.full_dims, ..l.volume.grid.clone() }, ..l.volume.clone() },
            skip: None,
            ..l.clone()
        })
        .collect();
    wholes[0].volume.grid.validate()?;
    let plan = ScenePlan::new(&wholes, settings, options, false)?;
    if let Some(only) = plan.single {
        return with_partial_renderer(&layers[only], settings, options, region, schedule);
    }
    let fam = family(layers[plan.visible[0]].property.blend);
    let extreme = match fam {
        Family::Projection(BlendMode::MaximumIntensity) => Some(true),
        Family::Projection(BlendMode::MinimumIntensity) => Some(false),
        _ => None,
    };
    if extreme.is_some() && plan.visible.len() > 1 {
        return Err(Error::setting(
            "blend",
            "MIP and MinIP scenes of several visible layers have no partial render: the scene picks among the layers' \
             own extreme pixels by luminance, and a partial carries one extreme value per pixel",
        ));
    }
    let whole_plans = (0..layers.len())
        .map(|n| LayerPlan::new(&wholes[n].volume, &layers[n].property, &plan.settings[n]).map_err(|e| in_layer(n, e)))
        .collect::<Result<Vec<_>>>()?;
    let apron = layers.iter().zip(&whole_plans).map(|(l, p)| apron_for(&l.property, p)).max().unwrap_or(APRON);
    region.validate(first.volume.grid.dims, apron)?;
    let mut casters: Vec<Box<dyn LayerCaster + '_>> = Vec::with_capacity(layers.len());
    for (n, (layer, whole_plan)) in layers.iter().zip(whole_plans).enumerate() {
        let s = &plan.settings[n];
        let layer_plan = box_plan(&whole_plan, region, layer.volume.grid.dims);
        let caster: Box<dyn LayerCaster + '_> = with_voxels!(layer.volume.data, data => {
            let mut caster =
                RayCaster::from_plan(layer_plan, data, &layer.property, s, layer.skip).map_err(|e| in_layer(n, e))?;
            caster.make_partial(region.rays(whole_plan.index_from_world));
            Box::new(caster)
        });
        casters.push(caster);
    }
    let scene = SceneCaster::from_casters(casters, layers, settings, &plan, options)?;
    let pixels = schedule(&scene)?;
    let (width, height) = (settings.width, settings.height);
    Ok(match extreme {
        Some(maximum) => {
            let only = &scene.layers[plan.visible[0]];
            extreme_partial(width, height, pixels, maximum, |v| only.classify_extreme(v))
        }
        None => PartialImage { width, height, rgba: pixels, extreme: None },
    })
}

#[cfg(test)]
#[path = "partial_tests.rs"]
mod tests;
