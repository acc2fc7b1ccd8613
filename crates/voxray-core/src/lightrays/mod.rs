//! The lighting rays of [`Lighting::Shadows`] and [`Lighting::Ao`]: what they read: every drawn
//! layer's extinction, and the estimators built on it (shadow-ray transmittance, local ambient
//! occlusion).
//!
//! Extinction comes from a layer's scalar opacity alone, as VTK's volumetric shadows take it:
//! a sample of opacity `α` per opacity unit distance `u` has `σ = -ln(1 - α) / u`, so a segment
//! `Δ` long lets `exp(-σ Δ) = (1 - α)^(Δ/u)` through, the view rays' own opacity correction.
//! The scalar is interpolated trilinearly, or taken at the nearest voxel for nearest
//! interpolation and label tables (which never blend ids). Gradient opacity and masks do not
//! cast shadows; crop boxes and clipping planes do remove what they cut away.

use crate::error::Result;
use crate::light::{AoSettings, Light, Lighting, ShadowSettings};
use crate::math::{self, inverse, slab, Mat4, Vec3};
use crate::plan::{in_layer, LayerPlan, ScenePlan};
use crate::property::{Interpolation, Layer, RenderSettings, VolumeProperty};
use crate::sample::Sampler;
use crate::skip::{MinMaxGrid, Visibility};
use crate::transfer::{Classifier, ScalarLut};
use crate::voxel::Voxel;
use crate::with_voxels;
use std::sync::Arc;

#[cfg(test)]
pub(crate) mod tests;

/// A shadow ray stops once its transmittance is below this: what is left changes no 8-bit
/// channel by more than a fraction of a step.
pub const MIN_TRANSMITTANCE: f64 = 1.0e-4;

/// One layer's extinction, its voxel type erased.
pub trait OpacityField: Sync + Send {
    /// Extinction (per world unit) at the world point `q`; 0 outside the layer.
    fn extinction(&self, q: Vec3) -> f64;
    /// From the world point `q` along the unit world direction `dir`: the world distance over
    /// which this layer is certainly transparent (0 where it may not be; infinite once the ray
    /// has left the layer for good).
    fn empty_for(&self, q: Vec3, dir: Vec3) -> f64;
}

/// [`OpacityField`] of one typed volume.
pub struct LayerField<'a, T: Voxel> {
    sampler: Sampler<'a, T>,
    lut: ScalarLut,
    index_from_world: Mat4,
    nearest: bool,
    inv_unit: f64,
    minmax: Arc<MinMaxGrid>,
    visibility: Arc<Visibility>,
    box_hi: Vec3,
    crop: Option<[f64; 6]>,
    clip_planes: Vec<(Vec3, Vec3)>,
}

impl<'a, T: Voxel> LayerField<'a, T> {
    /// The field of the volume `plan` was made for (`data`, its voxels; `lut`, `plan`'s table;
    /// `minmax`, its blocks), cut by the crop box and clipping planes of `settings`.
    pub fn new(
        data: &'a [T],
        plan: &LayerPlan,
        property: &VolumeProperty,
        settings: &RenderSettings,
        lut: ScalarLut,
        minmax: Arc<MinMaxGrid>,
    ) -> Self {
        let dims = plan.dims;
        let visibility = minmax.visibility(&lut);
        let nearest = property.interpolation == Interpolation::Nearest || matches!(property.classifier, Classifier::Labels(_));
        LayerField {
            sampler: Sampler::new(data, dims),
            lut,
            index_from_world: plan.index_from_world,
            nearest,
            inv_unit: f64::from(plan.inv_unit),
            minmax,
            visibility,
            box_hi: [(dims[0] - 1) as f64, (dims[1] - 1) as f64, (dims[2] - 1) as f64],
            crop: settings.crop,
            clip_planes: settings.clip_planes.iter().map(|p| (p.origin, p.normal)).collect(),
        }
    }

    fn inside(&self, pi: Vec3, q: Vec3) -> bool {
        let in_box = (0..3).all(|a| pi[a] >= 0.0 && pi[a] <= self.box_hi[a]);
        let in_crop = self.crop.is_none_or(|c| (0..3).all(|a| pi[a] >= c[2 * a] && pi[a] <= c[2 * a + 1]));
        let kept = self.clip_planes.iter().all(|(o, n)| math::dot(*n, math::sub(q, *o)) >= 0.0);
        in_box && in_crop && kept
    }
}

impl<T: Voxel> OpacityField for LayerField<'_, T> {
    fn extinction(&self, q: Vec3) -> f64 {
        let pi = math::transform_point(&self.index_from_world, q);
        if !self.inside(pi, q) {
            return 0.0;
        }
        let p = [pi[0] as f32, pi[1] as f32, pi[2] as f32];
        let v = if self.nearest { self.sampler.nearest(p) } else { self.sampler.trilinear(p) };
        let a = f64::from(self.lut.lookup(v).alpha);
        if a <= 0.0 {
            0.0
        } else if a >= 1.0 {
            f64::INFINITY
        } else {
            -(1.0 - a).ln() * self.inv_unit
        }
    }

    fn empty_for(&self, q: Vec3, dir: Vec3) -> f64 {
        let pi = math::transform_point(&self.index_from_world, q);
        let di = math::transform_vector(&self.index_from_world, dir);
        // The segment of the ray inside the volume's box, in world distance from q.
        let Some((t0, _)) = slab(pi, di, di.map(inverse), [0.0; 3], self.box_hi) else {
            return f64::INFINITY;
        };
        if t0 > 0.0 {
            return t0;
        }
        let grid = self.minmax.finest();
        let b = grid.block_of(pi);
        if self.visibility.fine[grid.linear(b)] {
            return 0.0;
        }
        // Transparent block: to its far face along the ray.
        let size = grid.block as f64;
        let mut exit = f64::INFINITY;
        for a in 0..3 {
            if di[a] != 0.0 {
                let face = if di[a] > 0.0 { (b[a] + 1) as f64 * size } else { b[a] as f64 * size };
                exit = exit.min((face - pi[a]) / di[a]);
            }
        }
        exit.max(0.0)
    }
}

/// The lighting of one frame: the model, the rig and every drawn layer's extinction.
pub struct LitContext<'a> {
    pub lighting: Lighting,
    pub lights: Vec<Light>,
    fields: Vec<Box<dyn OpacityField + 'a>>,
    /// The shadow rays' step and how far they go (world units).
    shadow_step: f64,
    reach: f64,
    /// Ambient occlusion: the unit directions, the radius, and the step along each direction.
    ao_directions: Vec<Vec3>,
    ao_radius: f64,
    ao_steps: u32,
    ao_strength: f32,
}

impl<'a> LitContext<'a> {
    /// The context of `fields` (the drawn layers', whose bounding box has the world `diagonal`),
    /// for views sampled every `view_step` world units.
    pub fn new(
        settings: &RenderSettings,
        fields: Vec<Box<dyn OpacityField + 'a>>,
        diagonal: f64,
        view_step: f64,
    ) -> Result<Self> {
        settings.lighting.validate(&settings.lights)?;
        let shadows = match &settings.lighting {
            Lighting::Shadows(s) => *s,
            _ => ShadowSettings::default(),
        };
        let ao = match &settings.lighting {
            Lighting::Ao(a) => *a,
            _ => AoSettings::default(),
        };
        Ok(LitContext {
            lighting: settings.lighting.clone(),
            lights: settings.lights.clone(),
            fields,
            shadow_step: view_step * shadows.step_factor,
            reach: shadows.reach * diagonal,
            ao_directions: fibonacci_sphere(ao.directions),
            ao_radius: ao.radius.unwrap_or(8.0 * view_step),
            ao_steps: ao.steps,
            ao_strength: ao.strength,
        })
    }

    /// The shadow rays' world step.
    pub fn shadow_step(&self) -> f64 {
        self.shadow_step
    }

    /// The ambient occlusion's world radius.
    pub fn ao_radius(&self) -> f64 {
        self.ao_radius
    }

    /// How far a shadow ray goes (world units): the reach times the scene's diagonal.
    pub fn reach(&self) -> f64 {
        self.reach
    }

    /// The ambient occlusion's unit directions (world), its samples along each, and its strength.
    pub fn ao_directions(&self) -> &[Vec3] {
        &self.ao_directions
    }

    pub fn ao_steps(&self) -> u32 {
        self.ao_steps
    }

    pub fn ao_strength(&self) -> f32 {
        self.ao_strength
    }

    /// The index of the last shadow sample of a ray `distance` long (at most the reach):
    /// [`LitContext::transmittance`] takes the samples `1..=last`.
    pub fn last_shadow_sample(&self, distance: f64) -> i64 {
        (distance.min(self.reach) / self.shadow_step + 1e-9).floor() as i64
    }

    /// The summed extinction of every layer at `q`.
    pub fn extinction(&self, q: Vec3) -> f64 {
        self.fields.iter().map(|f| f.extinction(q)).sum()
    }

    /// The transmittance from the world point `p` towards a light along the unit `dir`, at most
    /// `distance` away: `exp(-Σ_j σ(p + j Δ dir) Δ)` over the samples `j = 1, 2, ...` with
    /// `j Δ <= min(distance, reach)` (`Δ` the shadow step; the sample at `p` itself does not
    /// shadow `p`). Runs of samples in blocks every layer leaves transparent, or past every
    /// layer, are passed over (they add nothing); the ray stops below [`MIN_TRANSMITTANCE`].
    pub fn transmittance(&self, p: Vec3, dir: Vec3, distance: f64) -> f64 {
        let step = self.shadow_step;
        let last = self.last_shadow_sample(distance);
        let min_tau = -MIN_TRANSMITTANCE.ln();
        let mut tau = 0.0f64;
        let mut j = 1i64;
        while j <= last {
            let t = j as f64 * step;
            let q = [p[0] + t * dir[0], p[1] + t * dir[1], p[2] + t * dir[2]];
            let empty = self.fields.iter().map(|f| f.empty_for(q, dir)).fold(f64::INFINITY, f64::min);
            if empty > 0.0 {
                if empty == f64::INFINITY {
                    break;
                }
                // The next sample past the empty run.
                let skip = ((t + empty) / step).ceil() as i64;
                j = skip.max(j + 1);
                continue;
            }
            tau += self.extinction(q) * step;
            if tau > min_tau {
                return 0.0;
            }
            j += 1;
        }
        (-tau).exp()
    }

    /// Local ambient occlusion at the world point `p`: the mean over the fixed directions of
    /// the transmittance over the radius `R`, each by the midpoint rule with `steps` samples
    /// (`exp(-Σ_s σ(p + (s + ½) h d) h)`, `h = R / steps`), so an empty neighbourhood gives 1
    /// and a homogeneous one `exp(-σ R)`. Returns the factor `1 - strength (1 - V)`.
    pub fn occlusion(&self, p: Vec3) -> f32 {
        let h = self.ao_radius / f64::from(self.ao_steps);
        let mut sum = 0.0f64;
        for d in &self.ao_directions {
            let mut tau = 0.0;
            for s in 0..self.ao_steps {
                let t = (f64::from(s) + 0.5) * h;
                tau += self.extinction([p[0] + t * d[0], p[1] + t * d[1], p[2] + t * d[2]]) * h;
            }
            sum += (-tau).exp();
        }
        let visibility = (sum / self.ao_directions.len() as f64) as f32;
        1.0 - self.ao_strength * (1.0 - visibility)
    }
}

/// `n` unit directions spread evenly over the sphere (the spherical Fibonacci lattice): fixed,
/// so AO is deterministic.
pub fn fibonacci_sphere(n: u32) -> Vec<Vec3> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|j| {
            let z = 1.0 - (2.0 * f64::from(j) + 1.0) / f64::from(n);
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = golden * f64::from(j);
            [r * phi.cos(), r * phi.sin(), z]
        })
        .collect()
}

/// The world length a single layer's shadow reach is a fraction of: the diagonal of its index
/// box mapped to world (a scene's is [`scene_diagonal`]).
pub fn layer_diagonal(plan: &LayerPlan) -> f64 {
    math::norm(math::transform_vector(&plan.world_from_index, plan.dims.map(|d| (d - 1) as f64)))
}

/// The world length a scene's shadow reach is a fraction of: the diagonal of the union of its
/// visible layers' world bounds.
pub fn scene_diagonal(layers: &[Layer<'_>], plan: &ScenePlan) -> f64 {
    let b = union_bounds(plan.visible.iter().map(|&n| layers[n].volume.grid.world_bounds()));
    math::norm([b[1] - b[0], b[3] - b[2], b[5] - b[4]])
}

/// The union of world boxes `[x0, x1, y0, y1, z0, z1]`.
pub fn union_bounds(boxes: impl IntoIterator<Item = [f64; 6]>) -> [f64; 6] {
    let mut u = [f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY];
    for b in boxes {
        for a in 0..3 {
            u[2 * a] = u[2 * a].min(b[2 * a]);
            u[2 * a + 1] = u[2 * a + 1].max(b[2 * a + 1]);
        }
    }
    u
}

/// A scene's shared lighting context and, per layer, the min/max grid built for it.
pub type SceneLighting<'a> = (Arc<LitContext<'a>>, Vec<Option<Arc<MinMaxGrid>>>);

/// A scene's lighting, shared by its layers: every visible layer's field (planned with the
/// scene's settings for it), and per layer the min/max grid built for it (to hand to the layer's
/// caster, so it is built once). `None` when the lighting has no lighting rays.
pub fn scene_context<'a>(layers: &[Layer<'a>], settings: &RenderSettings, plan: &ScenePlan) -> Result<Option<SceneLighting<'a>>> {
    if !settings.lighting.uses_lighting_rays() {
        return Ok(None);
    }
    let mut fields: Vec<Box<dyn OpacityField + 'a>> = Vec::new();
    let mut grids = vec![None; layers.len()];
    for &n in &plan.visible {
        let layer = &layers[n];
        let s = &plan.settings[n];
        let layer_plan = LayerPlan::new(&layer.volume, &layer.property, s).map_err(|e| in_layer(n, e))?;
        let lut = layer_plan.table.build().map_err(|e| in_layer(n, e))?;
        let field: Box<dyn OpacityField + 'a> = with_voxels!(layer.volume.data, data => {
            let dims = layer_plan.dims;
            let grid = layer.skip.map_or_else(|| Arc::new(MinMaxGrid::build(data, dims)), |c| c.grid(data, dims));
            grids[n] = Some(grid.clone());
            Box::new(LayerField::new(data, &layer_plan, &layer.property, s, lut, grid))
        });
        fields.push(field);
    }
    let diagonal = scene_diagonal(layers, plan);
    Ok(Some((Arc::new(LitContext::new(settings, fields, diagonal, plan.step)?), grids)))
}
