//! The lighting rays on the GPU ray caster (`lighting="shadows"`, `"ao"`): CPU-vs-GPU parity on a
//! ball lit from one side and a crop of the frog's label field, with directional and point
//! lights, a two-layer scene whose layers shadow each other, and the closed form of a
//! homogeneous sphere's shadow. Small images (32²) and u16/u8 volumes, so the tests reuse the
//! parity suite's pipelines (one per texel kind) and add no compile.

use crate::common::*;
use voxray_core::camera::RayGenerator;
use voxray_core::lightrays::{layer_diagonal, LitContext};
use voxray_core::plan::LayerPlan;
use voxray_core::scene::{Layer, SceneOptions};
use voxray_core::transfer::{Node, Piecewise};
use voxray_core::{
    AoSettings, BlendMode, Camera, Classifier, ClassifyOrder, Grid, LabelTable, Light, Lighting, MissingLabel, RenderSettings,
    ShadowSettings, Volume, VolumeProperty, VoxelSlice,
};

const SIZE: usize = 32;
/// Parity bounds per channel, in /255, set on lavapipe: the GPU marches the shadow and AO rays in
/// f32 (the CPU in f64), so a transmittance differs in its last bits; mean over every pixel and
/// the largest single difference.
const LIT_MEAN_BOUND: f64 = 1.0 / 255.0;
const LIT_MAX_BOUND: f64 = 8.0 / 255.0;

/// Per RGBA channel: (mean, max) absolute CPU-GPU difference.
fn channel_diff(cpu: &[[f32; 4]], gpu: &[[f32; 4]]) -> [(f64, f64); 4] {
    assert_eq!(cpu.len(), gpu.len());
    [0, 1, 2, 3].map(|c| {
        let d: Vec<f64> = cpu.iter().zip(gpu).map(|(a, b)| f64::from((a[c] - b[c]).abs())).collect();
        (d.iter().sum::<f64>() / d.len() as f64, d.iter().copied().fold(0.0, f64::max))
    })
}

/// Checks the per-channel bounds of `cpu` vs `gpu` and that the picture is not empty.
fn check(name: &str, cpu: &[[f32; 4]], gpu: &[[f32; 4]]) {
    let d = channel_diff(cpu, gpu);
    let drawn = cpu.iter().filter(|p| p[3] > 0.0).count();
    let text: Vec<String> = d.iter().map(|(m, x)| format!("{:.1e}/{:.1e}", m * 255.0, x * 255.0)).collect();
    eprintln!("parity {name:<34} mean/max per channel (/255): {}  drawn {drawn}/{}", text.join("  "), cpu.len());
    dump(name, SIZE, SIZE, cpu, gpu);
    assert!(drawn > cpu.len() / 10, "{name}: nearly empty ({drawn} pixels drawn)");
    for (c, (mean, max)) in d.iter().enumerate() {
        assert!(*mean <= LIT_MEAN_BOUND, "{name}: channel {c} mean {} > 1/255", mean * 255.0);
        assert!(*max <= LIT_MAX_BOUND, "{name}: channel {c} max {} > 8/255", max * 255.0);
    }
}

fn directional(direction: [f64; 3]) -> Light {
    Light::Directional { direction_world: direction, color: [1.0; 3], intensity: 1.0 }
}

fn shadows() -> Lighting {
    Lighting::Shadows(ShadowSettings::default())
}

/// A ball of radius 9 (u16, values to 1000, soft edge) in a 28³ grid, and a smaller one beside
/// it, so that the one shadows the other.
fn balls() -> Vec<u16> {
    let n = 28;
    let mut v = Vec::with_capacity(n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = [i as f64, j as f64, k as f64];
                let r = |c: [f64; 3]| ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)).sqrt();
                let big = (9.5 - r([12.0, 13.5, 13.5])).clamp(0.0, 1.0);
                let small = (4.5 - r([23.0, 13.5, 13.5])).clamp(0.0, 1.0);
                v.push(((big * 0.8 + small).min(1.0) * 1000.0).round() as u16);
            }
        }
    }
    v
}

fn ball_property() -> VolumeProperty {
    let mut p = property(1000.0);
    p.shading.enabled = true;
    p
}

/// Renders on both engines and checks parity.
fn parity(name: &str, r: &mut voxray_gpu::GpuRenderer, volume: &Volume<'_>, property: &VolumeProperty, s: &RenderSettings) {
    let cpu = voxray_cpu::render(volume, property, s, None).expect("CPU render");
    let gpu = r.render(volume, property, s).expect("GPU render");
    check(name, &cpu.rgba, &gpu.rgba);
}

/// The ball lit from one side by a directional light, by a point light, and under AO (default
/// and a wider radius with fewer directions), against the CPU; then a crop of the frog's label
/// field (nearest samples, label tables) under shadows and AO.
#[test]
fn shadows_and_ao_match_the_cpu() {
    let mut r = gpu_or_skip!();
    let data = balls();
    let volume = Volume::new(Grid::new([28; 3]), VoxelSlice::U16(&data)).expect("volume");
    let property = ball_property();
    let mut s = settings(&volume, SIZE);
    let side = directional([1.0, 0.2, -0.3]);
    for (name, lighting, lights) in [
        ("shadows, directional", shadows(), vec![side.clone()]),
        (
            "shadows, point + directional",
            shadows(),
            vec![Light::Point { position_world: [-10.0, 30.0, 14.0], color: [1.0, 0.8, 0.6], intensity: 0.8 }, side.clone()],
        ),
        (
            "shadows, no ambient, step 1",
            Lighting::Shadows(ShadowSettings { step_factor: 1.0, reach: 0.5, ambient: false }),
            vec![side],
        ),
        ("ao", Lighting::Ao(AoSettings::default()), vec![]),
        (
            "ao, radius 6, 6 directions",
            Lighting::Ao(AoSettings { radius: Some(6.0), directions: 6, steps: 3, strength: 0.8 }),
            vec![],
        ),
    ] {
        s.lighting = lighting;
        s.lights = lights;
        parity(name, &mut r, &volume, &property, &s);
    }

    // A 40x40x30 crop of the frog's labels (every organ but the skin drawn, classify-first).
    let Some(frog) = frog_labels() else { return };
    let (lo, dims) = ([40, 36, 18], [40, 40, 30]);
    let mut crop = Vec::with_capacity(dims.iter().product());
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                crop.push(frog.data[(lo[0] + i) + (lo[1] + j) * frog.dims[0] + (lo[2] + k) * frog.dims[0] * frog.dims[1]]);
            }
        }
    }
    let mut grid = Grid::new(dims);
    grid.spacing = frog.spacing;
    let volume = Volume::new(grid, VoxelSlice::U8(&crop)).expect("crop");
    let table = LabelTable::new(frog.entries, MissingLabel::HashedColor { opacity: 0.4 }).expect("table");
    let mut property = VolumeProperty::new(Classifier::Labels(table));
    property.classify_order = ClassifyOrder::ClassifyFirst;
    let mut s = settings(&volume, SIZE);
    s.camera = camera(&volume, 20.0, -60.0);
    s.lighting = shadows();
    s.lights =
        vec![directional([0.3, -1.0, 0.4]), Light::Point { position_world: [0.0, 0.0, 80.0], color: [1.0; 3], intensity: 0.5 }];
    parity("frog crop, shadows", &mut r, &volume, &property, &s);
    s.lighting = Lighting::Ao(AoSettings::default());
    parity("frog crop, ao", &mut r, &volume, &property, &s);
    // Smooth labels under shadows, drawn since the passes count the mode's support search
    // (`lightrays::classify_iterations`): session 18's bad pixels in this mode were the loop cap.
    property.interpolation = voxray_core::Interpolation::SmoothLabels;
    s.lighting = shadows();
    s.lights = vec![directional([0.3, -1.0, 0.4])];
    parity("frog crop, smooth, shadows", &mut r, &volume, &property, &s);
}

/// Two layers on different grids shadow each other: the scene's lighting rays sum every visible
/// layer's extinction, as `lightrays::scene_context` does.
#[test]
fn scene_layers_shadow_each_other() {
    let mut r = gpu_or_skip!();
    let data = balls();
    let a = Volume::new(Grid::new([28; 3]), VoxelSlice::U16(&data)).expect("a");
    let mut grid = Grid::new([28; 3]);
    grid.origin = [14.0, -6.0, 4.0];
    grid.spacing = [0.8, 1.1, 0.9];
    let b = Volume::new(grid, VoxelSlice::U16(&data)).expect("b");
    let layers = vec![Layer::new(a, ball_property()), Layer::new(b, ball_property())];
    let bounds = voxray_core::scene::scene_bounds(&layers).expect("bounds");
    let mut camera = Camera::default();
    camera.reset(bounds, 1.0).expect("reset");
    camera.azimuth(30.0).expect("azimuth");
    camera.elevation_orthogonal(20.0).expect("elevation");
    let mut s = RenderSettings::new(SIZE, SIZE, camera);
    s.lights = vec![directional([1.0, 0.4, -0.2])];
    for (name, lighting) in [("scene, shadows", shadows()), ("scene, ao", Lighting::Ao(AoSettings::default()))] {
        s.lighting = lighting;
        let cpu = voxray_cpu::render_scene(&layers, &s, &SceneOptions::default(), None).expect("CPU scene");
        let gpu = r.render_scene(&layers, &s, &SceneOptions::default()).expect("GPU scene");
        check(name, &cpu.rgba, &gpu.rgba);
    }
}

/// The closed form: a homogeneous sphere (opacity `a` per unit: `σ = -ln(1 - a)`) between a
/// directional light and an opaque screen. The screen is drawn as an isosurface (one shading
/// point per pixel, where its flat face's normal is the light's direction) with no ambient and
/// no specular term, so each pixel is the shadow ray's transmittance, `exp(-σ chord)` for a ray
/// passing the sphere's centre at distance `d` (`chord = 2 sqrt(r² - d²)`), within the CPU
/// test's discretisation bound `σ (2Δ + 2)`; the sphere itself (values below the isovalue) is
/// not drawn. Pixels off the sphere see the full light.
#[test]
fn a_sphere_shadows_the_screen_by_its_chord() {
    let mut r = gpu_or_skip!();
    let (n, c, radius, a) = (32usize, 13.5, 9.0, 0.15);
    let mut data = Vec::with_capacity(n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let d = ((i as f64 - c).powi(2) + (j as f64 - c).powi(2) + (k as f64 - c).powi(2)).sqrt();
                data.push(if i >= 28 {
                    1000u16
                } else if d <= radius {
                    500
                } else {
                    0
                });
            }
        }
    }
    let volume = Volume::new(Grid::new([n; 3]), VoxelSlice::U16(&data)).expect("volume");
    let mut property = VolumeProperty::new(Classifier::Continuous {
        color: Piecewise::new("color", vec![Node::linear(0.0, [1.0; 3]), Node::linear(1000.0, [1.0; 3])], (0.0, 1.0))
            .expect("color"),
        opacity: Piecewise::new(
            "opacity",
            vec![Node::linear(0.0, [0.0]), Node::linear(500.0, [a]), Node::linear(750.0, [1.0]), Node::linear(1000.0, [1.0])],
            (0.0, 1.0),
        )
        .expect("opacity"),
    });
    property.blend = BlendMode::Isosurface;
    property.iso_values = vec![750.0];
    property.shading.enabled = true;
    property.shading.ambient = 0.0;
    property.shading.diffuse = 1.0;
    property.shading.specular = 0.0;
    // A parallel view along +x from the light's side, through the sphere onto the screen.
    let camera = Camera {
        position: [-40.0, c, c],
        focal_point: [c, c, c],
        view_up: [0.0, 0.0, 1.0],
        parallel_projection: true,
        parallel_scale: 13.0,
        ..Camera::default()
    };
    let mut s = RenderSettings::new(SIZE, SIZE, camera);
    s.lighting = Lighting::Shadows(ShadowSettings { ambient: false, ..ShadowSettings::default() });
    s.lights = vec![directional([1.0, 0.0, 0.0])];
    let cpu = voxray_cpu::render(&volume, &property, &s, None).expect("CPU render");
    let gpu = r.render(&volume, &property, &s).expect("GPU render");
    check("sphere's shadow on a screen", &cpu.rgba, &gpu.rgba);

    let plan = LayerPlan::new(&volume, &property, &s).expect("plan");
    let step = LitContext::new(&s, Vec::new(), layer_diagonal(&plan), plan.step).expect("context").shadow_step();
    let sigma = -(1.0f64 - a).ln();
    let rays = RayGenerator::new(&s.camera, SIZE, SIZE).expect("rays");
    let (mut inside, mut outside) = (0, 0);
    for y in 0..SIZE {
        for x in 0..SIZE {
            let (origin, _) = rays.ray(x, y);
            let d = ((origin[1] - c).powi(2) + (origin[2] - c).powi(2)).sqrt();
            let t = f64::from(gpu.rgba[y * SIZE + x][0]);
            // Away from the screen's edges (its face is flat there) and from the sphere's rim.
            if !(1.0..=30.0).contains(&origin[1]) || !(1.0..=30.0).contains(&origin[2]) {
                continue;
            }
            if d < radius - 1.5 {
                let chord = 2.0 * (radius * radius - d * d).sqrt();
                let bound = sigma * (2.0 * step + 2.0);
                assert!(
                    (t.ln() + sigma * chord).abs() <= bound,
                    "pixel ({x}, {y}), d {d:.2}: ln T = {:.3} vs -σ chord = {:.3}",
                    t.ln(),
                    -sigma * chord
                );
                inside += 1;
            } else if d > radius + 1.5 {
                assert!((t - 1.0).abs() < 1e-4, "pixel ({x}, {y}) off the sphere (d {d:.2}): {t}");
                outside += 1;
            }
        }
    }
    assert!(inside > 100 && outside > 50, "{inside} shadowed and {outside} lit pixels checked");
}

/// What the GPU ray caster still refuses, before anything is drawn: a shadow rig beyond the
/// record's lights (the CPU takes any number), named with the limit.
#[test]
fn more_lights_than_the_record_holds_are_refused() {
    let mut r = gpu_or_skip!();
    let data = balls();
    let volume = Volume::new(Grid::new([28; 3]), VoxelSlice::U16(&data)).expect("volume");
    let mut s = settings(&volume, 8);
    s.lighting = shadows();
    s.lights = vec![directional([1.0, 0.0, 0.0]); voxray_gpu::lightrays::MAX_LIGHTS + 1];
    let e = r.render(&volume, &ball_property(), &s).expect_err("9 lights");
    assert!(e.to_string().contains("lights") && e.to_string().contains("at most 8"), "{e}");
    s.lights.truncate(voxray_gpu::lightrays::MAX_LIGHTS);
    r.render(&volume, &ball_property(), &s).expect("8 lights");
}

/// A 40x40x30 crop of VTK's headsq CT (i16, 3.2 x 3.2 x 1.5 mm voxels: the face and skull),
/// bone opacity, under shadows (a directional and a point light) and AO, against the CPU: real
/// data with soft tissue in front of bone, anisotropic spacing and a signed texel kind.
#[test]
fn a_ct_crop_matches_the_cpu() {
    let mut r = gpu_or_skip!();
    let Some(dir) = data_dir("vtk-headsq-ct") else { return };
    let (n, lo, dims) = ([64usize, 64, 93], [12usize, 12, 30], [40usize, 40, 30]);
    let mut ct = Vec::with_capacity(n[0] * n[1] * n[2]);
    for slice in 1..=n[2] {
        let bytes = std::fs::read(dir.join(format!("quarter.{slice}"))).expect("headsq slice");
        ct.extend(bytes.chunks_exact(2).map(|b| i16::from_le_bytes([b[0], b[1]])));
    }
    assert_eq!(ct.len(), n[0] * n[1] * n[2], "headsq: 64 x 64 x 93 voxels");
    let mut crop = Vec::with_capacity(dims.iter().product());
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                crop.push(ct[(lo[0] + i) + (lo[1] + j) * n[0] + (lo[2] + k) * n[0] * n[1]]);
            }
        }
    }
    let mut grid = Grid::new(dims);
    grid.spacing = [3.2, 3.2, 1.5];
    let volume = Volume::new(grid, VoxelSlice::I16(&crop)).expect("crop");
    let bone = Classifier::Continuous {
        color: Piecewise::new(
            "color",
            vec![Node::linear(1100.0, [0.8, 0.5, 0.4]), Node::linear(2500.0, [1.0, 1.0, 0.9])],
            (0.0, 1.0),
        )
        .expect("color"),
        opacity: Piecewise::new("opacity", vec![Node::linear(1150.0, [0.0]), Node::linear(2500.0, [0.7])], (0.0, 1.0))
            .expect("opacity"),
    };
    let mut property = VolumeProperty::new(bone);
    property.shading.enabled = true;
    let mut s = settings(&volume, SIZE);
    s.lighting = shadows();
    s.lights = vec![
        directional([0.4, -1.0, 0.3]),
        Light::Point { position_world: [60.0, 160.0, 20.0], color: [1.0, 0.9, 0.8], intensity: 0.7 },
    ];
    parity("ct crop, shadows", &mut r, &volume, &property, &s);
    s.lighting = Lighting::Ao(AoSettings::default());
    parity("ct crop, ao", &mut r, &volume, &property, &s);
}
