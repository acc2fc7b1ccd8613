//! The lighting rays against closed forms: a homogeneous sphere's transmittance, a half-space
//! that stops all light, ambient occlusion of empty and filled neighbourhoods (renders: the
//! tests of `render::lit`).

use crate::camera::Camera;
use crate::light::{AoSettings, Light, Lighting, ShadowSettings};
use crate::lightrays::{LayerField, LitContext, OpacityField};
use crate::plan::LayerPlan;
use crate::property::{RenderSettings, VolumeProperty};
use crate::skip::MinMaxGrid;
use crate::transfer::{Classifier, Node, Piecewise};
use crate::volume::{Grid, Volume};
use crate::voxel::VoxelSlice;
use std::sync::Arc;

pub(crate) const N: usize = 40;
pub(crate) const C: f64 = 20.0;

/// A grey classifier with opacity `a * v` for voxel values `v` in [0, 1].
pub(crate) fn property(a: f64) -> VolumeProperty {
    let opacity = Piecewise::new("opacity", vec![Node::linear(0.0, [0.0]), Node::linear(1.0, [a])], (0.0, 1.0));
    let color = Piecewise::new("color", vec![Node::linear(0.0, [0.8; 3]), Node::linear(1.0, [0.8; 3])], (0.0, 1.0));
    VolumeProperty::new(Classifier::Continuous { color: color.expect("colour"), opacity: opacity.expect("opacity") })
}

/// `N`³ voxels of spacing 1 at the origin: 1 where `inside`, else 0.
pub(crate) fn voxels(inside: impl Fn([f64; 3]) -> bool) -> Vec<f32> {
    let mut v = Vec::with_capacity(N * N * N);
    for k in 0..N {
        for j in 0..N {
            for i in 0..N {
                v.push(if inside([i as f64, j as f64, k as f64]) { 1.0 } else { 0.0 });
            }
        }
    }
    v
}

pub(crate) fn sphere(r: f64) -> Vec<f32> {
    voxels(|p| ((p[0] - C).powi(2) + (p[1] - C).powi(2) + (p[2] - C).powi(2)).sqrt() <= r)
}

pub(crate) fn settings(lighting: Lighting, lights: Vec<Light>) -> RenderSettings {
    let mut camera = Camera::default();
    camera.reset([0.0, (N - 1) as f64, 0.0, (N - 1) as f64, 0.0, (N - 1) as f64], 1.0).expect("reset");
    camera.parallel_projection = true;
    RenderSettings { lighting, lights, ..RenderSettings::new(24, 24, camera) }
}

/// The lighting context of one volume of `data` (voxels per unit distance `a * v`).
fn context(data: &[f32], a: f64, lighting: Lighting) -> LitContext<'_> {
    let volume = Volume::new(Grid::new([N; 3]), VoxelSlice::F32(data)).expect("volume");
    let prop = property(a);
    let light = Light::Directional { direction_world: [-1.0, 0.0, 0.0], color: [1.0; 3], intensity: 1.0 };
    let s = settings(lighting, vec![light]);
    let plan = LayerPlan::new(&volume, &prop, &s).expect("plan");
    let lut = plan.table.build().expect("table");
    let grid = Arc::new(MinMaxGrid::build(data, [N; 3]));
    let field: Box<dyn OpacityField> = Box::new(LayerField::new(data, &plan, &prop, &s, lut, grid));
    LitContext::new(&s, vec![field], (3.0 * ((N - 1) as f64).powi(2)).sqrt(), plan.step).expect("context")
}

pub(crate) fn shadows() -> Lighting {
    Lighting::Shadows(ShadowSettings { step_factor: 1.0, ..ShadowSettings::default() })
}

/// Along the sphere's axis the shadow ray's transmittance is the discrete sum our samples
/// take, `exp(-Σ_j σ(v_j) Δ)` with `σ(v) = -ln(1 - a v)` and `v_j` the voxel row linearly
/// interpolated at `x_j` (tight); off the axis it is the closed form `exp(-σ chord)` within the
/// discretisation bound (two boundary samples and a voxel of interpolated edge: `σ (2Δ + 2)`).
#[test]
fn a_sphere_shadows_by_its_chord() {
    let (r, a) = (12.0, 0.2);
    let data = sphere(r);
    let ctx = context(&data, a, shadows());
    let step = ctx.shadow_step();
    let sigma = -(1.0f64 - a).ln();
    let start = [C - r - 4.0, C, C];
    let measured = ctx.transmittance(start, [1.0, 0.0, 0.0], f64::INFINITY);
    let row: Vec<f64> = (0..N).map(|i| f64::from(data[(C as usize * N + C as usize) * N + i])).collect();
    let mut tau = 0.0;
    let mut j = 1;
    while start[0] + j as f64 * step <= (N - 1) as f64 {
        let x = start[0] + j as f64 * step;
        let (i0, f) = (x.floor() as usize, x - x.floor());
        let v = row[i0] * (1.0 - f) + row[(i0 + 1).min(N - 1)] * f;
        tau += -(1.0 - a * v).ln() * step;
        j += 1;
    }
    assert!((measured / (-tau).exp() - 1.0).abs() < 1e-4, "axis: {measured} vs discrete {}", (-tau).exp());
    for d in [0.0, 4.0, 8.0, 10.5] {
        let chord = 2.0 * (r * r - d * d).sqrt();
        let t = ctx.transmittance([C - r - 4.0, C + d, C], [1.0, 0.0, 0.0], f64::INFINITY);
        let bound = sigma * (2.0 * step + 2.0);
        assert!((t.ln() + sigma * chord).abs() <= bound, "offset {d}: ln T = {} vs -σ chord = {}", t.ln(), -sigma * chord);
    }
    // A ray that misses the sphere, and one that starts past it, see nothing.
    assert_eq!(ctx.transmittance([C - r - 4.0, C + r + 2.0, C], [1.0, 0.0, 0.0], f64::INFINITY), 1.0);
    assert_eq!(ctx.transmittance([C + r + 2.0, C, C], [1.0, 0.0, 0.0], f64::INFINITY), 1.0);
    // Reach and a point light's distance end the ray: stopping at the centre takes half.
    let half = ctx.transmittance(start, [1.0, 0.0, 0.0], r + 4.0);
    assert!((half.ln() - measured.ln() / 2.0).abs() <= sigma * (step + 1.0), "{half} vs sqrt {}", measured.sqrt());
}

/// An opaque half-space (opacity 1) between a point and the light leaves it no light at all;
/// on the light's side nothing is lost.
#[test]
fn a_half_space_removes_light_exactly() {
    let data = voxels(|p| p[0] >= 25.0);
    let ctx = context(&data, 1.0, shadows());
    assert_eq!(ctx.transmittance([10.0, C, C], [1.0, 0.0, 0.0], f64::INFINITY), 0.0);
    assert_eq!(ctx.transmittance([10.0, C, C], [0.8, 0.6, 0.0], f64::INFINITY), 0.0);
    assert_eq!(ctx.transmittance([10.0, C, C], [-1.0, 0.0, 0.0], f64::INFINITY), 1.0);
    assert_eq!(ctx.transmittance([10.0, C, C], [0.0, 0.0, 1.0], f64::INFINITY), 1.0);
}

/// Ambient occlusion: 1 in an empty neighbourhood, `exp(-σ R)` in a homogeneous one (the
/// midpoint rule is exact there), and the strength blends towards 1.
#[test]
fn occlusion_of_empty_and_filled_neighbourhoods() {
    let (a, radius) = (0.3, 5.0);
    let ao = |strength| Lighting::Ao(AoSettings { radius: Some(radius), strength, ..AoSettings::default() });
    let empty = voxels(|_| false);
    assert_eq!(context(&empty, a, ao(1.0)).occlusion([C, C, C]), 1.0);
    let full = voxels(|_| true);
    let expected = (-(-(1.0f64 - a).ln()) * radius).exp();
    let got = f64::from(context(&full, a, ao(1.0)).occlusion([C, C, C]));
    assert!((got - expected).abs() < 1e-5, "{got} vs exp(-σR) = {expected}");
    let half = f64::from(context(&full, a, ao(0.5)).occlusion([C, C, C]));
    assert!((half - (1.0 - 0.5 * (1.0 - expected))).abs() < 1e-5, "{half}");
    // One voxel above the flat face of an opaque half-space, the 6 of the 12 directions that
    // point down are blocked but for the shallowest, which cross the face's interpolated edge.
    let face = voxels(|p| p[2] <= C);
    let v = f64::from(context(&face, 1.0, ao(1.0)).occlusion([C, C, C + 1.0]));
    assert!((0.5..0.6).contains(&v), "{v}");
}
