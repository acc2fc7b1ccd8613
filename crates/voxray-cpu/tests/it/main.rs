//! Integration tests of the CPU renderer (one test binary, as polars does, to keep link time down).

use voxray_core::transfer::{Node, Piecewise};
use voxray_core::{BlendMode, Camera, Classifier, Grid, RenderSettings, Volume, VolumeProperty, VoxelSlice};

fn continuous(opacity: f64) -> Classifier {
    Classifier::Continuous {
        color: Piecewise::new("color", vec![Node::linear(0.0, [1.0, 1.0, 1.0])], (0.0, 1.0)).expect("valid"),
        opacity: Piecewise::new("opacity", vec![Node::linear(0.0, [opacity])], (0.0, 1.0)).expect("valid"),
    }
}

/// A parallel camera looking down -z at the centre of an `n`-cube.
fn top_camera(n: usize) -> Camera {
    let c = (n - 1) as f64 / 2.0;
    Camera {
        position: [c, c, 10.0 * n as f64],
        focal_point: [c, c, c],
        view_up: [0.0, 1.0, 0.0],
        view_angle_deg: 30.0,
        parallel_projection: true,
        parallel_scale: n as f64 / 2.0,
    }
}

#[test]
fn homogeneous_slab_has_closed_form_alpha_for_any_step() {
    let n = 17;
    let data = vec![1.0f32; n * n * n];
    let volume = Volume::new(Grid::new([n, n, n]), VoxelSlice::F32(&data)).expect("volume");
    let property = VolumeProperty::new(continuous(0.1));
    for step in [1.0, 0.5, 0.3, 0.7, 2.0] {
        let mut settings = RenderSettings::new(8, 8, top_camera(n));
        settings.sample_distance = Some(step);
        let image = voxray_cpu::render(&volume, &property, &settings, Some(2)).expect("render");
        let expected = 1.0 - 0.9f64.powf((n - 1) as f64);
        let alpha = image.rgba[8 * 4 + 4][3] as f64;
        assert!((alpha - expected).abs() < 1e-3, "step {step}: alpha {alpha}, expected {expected}");
    }
}

#[test]
fn same_bytes_for_any_thread_count_and_with_or_without_skipping() {
    let n = 40;
    // A sparse, seeded field: mostly empty, so skipping has work to do.
    let mut state = 12345u64;
    let data: Vec<u16> = (0..n * n * n)
        .map(|_| {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let r = (state >> 33) as u16;
            if r.is_multiple_of(7) {
                r % 1000
            } else {
                0
            }
        })
        .collect();
    let volume = Volume::new(Grid::new([n, n, n]), VoxelSlice::U16(&data)).expect("volume");
    let mut camera = Camera::default();
    camera.reset(volume.grid.world_bounds(), 1.0).expect("reset");
    camera.azimuth(30.0).expect("azimuth");
    camera.elevation_orthogonal(20.0).expect("elevation");
    for blend in [BlendMode::Composite, BlendMode::MaximumIntensity, BlendMode::Additive] {
        let mut property = VolumeProperty::new(Classifier::Continuous {
            color: Piecewise::new(
                "color",
                vec![Node::linear(0.0, [0.0, 0.0, 1.0]), Node::linear(999.0, [1.0, 0.5, 0.0])],
                (0.0, 1.0),
            )
            .expect("valid"),
            opacity: Piecewise::new("opacity", vec![Node::linear(300.0, [0.0]), Node::linear(999.0, [0.6])], (0.0, 1.0))
                .expect("valid"),
        });
        property.blend = blend;
        property.shading.enabled = blend == BlendMode::Composite;
        let settings = RenderSettings::new(48, 40, camera.clone());
        let reference = voxray_cpu::render(&volume, &property, &settings, Some(1)).expect("render");
        assert!(reference.rgba.iter().any(|p| p[3] > 0.0), "{blend:?}: the test scene is empty");
        // The core's serial reference scheduler gives the same pixels as the tiled, threaded one.
        let serial = voxray_core::render::render_serial(&volume, &property, &settings).expect("render");
        assert_eq!(serial, reference.rgba, "{blend:?}: serial vs tiled");
        for threads in [Some(2), Some(3), None] {
            assert_eq!(
                voxray_cpu::render(&volume, &property, &settings, threads).expect("render"),
                reference,
                "{blend:?} {threads:?}"
            );
        }
        let mut no_skip = settings.clone();
        no_skip.empty_space_skipping = false;
        assert_eq!(
            voxray_cpu::render(&volume, &property, &no_skip, Some(2)).expect("render"),
            reference,
            "{blend:?} without skipping"
        );
    }
}

#[test]
fn zero_threads_is_an_error() {
    let data = vec![0u8; 8];
    let volume = Volume::new(Grid::new([2, 2, 2]), VoxelSlice::U8(&data)).expect("volume");
    let err =
        voxray_cpu::render(&volume, &VolumeProperty::new(continuous(0.5)), &RenderSettings::new(4, 4, top_camera(2)), Some(0));
    assert!(err.unwrap_err().to_string().contains("threads"));
}

mod cancel;
mod dense;
mod partial;
mod path;
mod scene;
mod simd;
