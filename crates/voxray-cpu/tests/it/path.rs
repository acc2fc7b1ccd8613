//! The progressive path tracer: the same bytes on 1 and N threads and for any split into passes,
//! cancellation that leaves the accumulation intact.

use voxray_core::render::Cancel;
use voxray_core::transfer::{Node, Piecewise};
use voxray_core::{Camera, Classifier, Grid, Layer, Light, Lighting, PathSettings, RenderSettings, SceneOptions, Volume};
use voxray_core::{VolumeProperty, VoxelSlice};
use voxray_cpu::path::{render_path, Progressive};

fn ball(n: usize) -> Vec<u8> {
    let c = (n - 1) as f32 / 2.0;
    (0..n * n * n)
        .map(|i| {
            let (x, y, z) = ((i % n) as f32 - c, ((i / n) % n) as f32 - c, (i / (n * n)) as f32 - c);
            (255.0 * (1.0 - (x * x + y * y + z * z).sqrt() / c).max(0.0)) as u8
        })
        .collect()
}

fn settings(n: usize, spp: u32) -> RenderSettings {
    let c = (n - 1) as f64 / 2.0;
    let camera =
        Camera { position: [c, c - 4.0 * n as f64, c], focal_point: [c; 3], view_up: [0.0, 0.0, 1.0], ..Camera::default() };
    RenderSettings {
        lighting: Lighting::Path(PathSettings { spp, seed: 7, gradient_blend: 0.8, g: 0.3, ..PathSettings::default() }),
        lights: vec![Light::Directional { direction_world: [0.5, 1.0, -0.5], color: [1.0, 0.9, 0.8], intensity: 2.0 }],
        ..RenderSettings::new(24, 20, camera)
    }
}

fn property() -> VolumeProperty {
    let color =
        Piecewise::new("color", vec![Node::linear(0.0, [0.9, 0.5, 0.3]), Node::linear(255.0, [1.0, 1.0, 0.9])], (0.0, 1.0));
    let opacity = Piecewise::new("opacity", vec![Node::linear(40.0, [0.0]), Node::linear(120.0, [0.6])], (0.0, 1.0));
    VolumeProperty::new(Classifier::Continuous { color: color.expect("colour"), opacity: opacity.expect("opacity") })
}

/// The same seed gives the same bytes on 1 and 3 threads, and 8 spp in one pass equals 3 + 5.
#[test]
fn path_images_do_not_depend_on_threads_or_passes() {
    let n = 16;
    let voxels = ball(n);
    let volume = Volume::new(Grid::new([n; 3]), VoxelSlice::U8(&voxels)).expect("volume");
    let layers = [Layer::new(volume, property())];
    let s = settings(n, 8);
    let cancel = Cancel::new();
    let one = render_path(&layers, &s, &SceneOptions::default(), Some(1), &cancel).expect("1 thread");
    let three = render_path(&layers, &s, &SceneOptions::default(), Some(3), &cancel).expect("3 threads");
    assert_eq!(one, three);
    assert!(one.rgba.iter().any(|p| p[3] > 0.5) && one.rgba.iter().any(|p| p[3] == 0.0), "ball and background");
    let mut split = Progressive::new(&layers, &s, &SceneOptions::default()).expect("tracer");
    split.pass(3, Some(2), &cancel).expect("pass");
    split.pass(5, Some(2), &cancel).expect("pass");
    assert_eq!(split.samples(), 8);
    assert_eq!(split.image(), one);
}

/// A cancelled pass returns `Cancelled` and adds nothing.
#[test]
fn a_cancelled_pass_keeps_the_accumulation() {
    let n = 16;
    let voxels = ball(n);
    let volume = Volume::new(Grid::new([n; 3]), VoxelSlice::U8(&voxels)).expect("volume");
    let layers = [Layer::new(volume, property())];
    let mut p = Progressive::new(&layers, &settings(n, 4), &SceneOptions::default()).expect("tracer");
    p.pass(2, Some(1), &Cancel::new()).expect("pass");
    let before = p.mean();
    let cancel = Cancel::new();
    cancel.cancel();
    let e = p.pass(2, Some(1), &cancel).expect_err("cancelled");
    assert!(matches!(e, voxray_core::Error::Cancelled));
    assert_eq!((p.samples(), p.mean()), (2, before));
    let headlight = RenderSettings { lighting: Lighting::Headlight, ..settings(n, 4) };
    let e = Progressive::new(&layers, &headlight, &SceneOptions::default()).err().expect("not path");
    assert!(e.to_string().contains("lighting"), "{e}");
}
