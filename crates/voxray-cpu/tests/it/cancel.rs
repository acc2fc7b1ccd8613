//! Cancelling a render: a flag set before the frame gives `Error::Cancelled` and no image; a flag
//! set from another thread mid-frame stops the tiles that have not started.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use voxray_core::render::Cancel;
use voxray_core::{Camera, Error, Grid, Layer, RenderSettings, SceneOptions, Volume, VolumeProperty, VoxelSlice};

use super::continuous;

fn cube(n: usize) -> Vec<f32> {
    vec![1.0f32; n * n * n]
}

fn settings(side: usize, volume: &Volume<'_>, step: f64) -> RenderSettings {
    let mut camera = Camera::default();
    camera.reset(volume.grid.world_bounds(), 1.0).expect("reset");
    let mut settings = RenderSettings::new(side, side, camera);
    settings.sample_distance = Some(step);
    settings
}

#[test]
fn a_cancelled_flag_gives_no_image() {
    let data = cube(8);
    let volume = Volume::new(Grid::new([8, 8, 8]), VoxelSlice::F32(&data)).expect("volume");
    let property = VolumeProperty::new(continuous(0.01));
    let cancel = Cancel::new();
    cancel.cancel();
    let single = voxray_cpu::render_cancellable(&volume, &property, &settings(16, &volume, 1.0), Some(1), &cancel);
    assert!(matches!(single, Err(Error::Cancelled)), "{single:?}");
    let layers = [Layer::new(volume.clone(), property.clone())];
    let scene =
        voxray_cpu::render_scene_cancellable(&layers, &settings(16, &volume, 1.0), &SceneOptions::default(), Some(1), &cancel);
    assert!(matches!(scene, Err(Error::Cancelled)), "{scene:?}");
    // The same render without the flag draws the cube.
    let image = voxray_cpu::render(&volume, &property, &settings(16, &volume, 1.0), Some(1)).expect("render");
    assert!(image.rgba[8 * 16 + 8][3] > 0.0);
}

#[test]
fn cancelling_mid_frame_stops_within_a_fraction_of_the_frame() {
    let n = 64;
    let data = cube(n);
    let volume = Volume::new(Grid::new([n, n, n]), VoxelSlice::F32(&data)).expect("volume");
    // Nearly transparent, so no ray terminates early, at a tiny step: a slow frame.
    let property = VolumeProperty::new(continuous(1e-6));
    let settings = settings(256, &volume, 0.02);
    let started = Instant::now();
    let full = voxray_cpu::render(&volume, &property, &settings, Some(2)).expect("render");
    let full_time = started.elapsed();
    assert_eq!(full.rgba.len(), 256 * 256);

    let cancel = Cancel::new();
    let finished = AtomicUsize::new(0);
    let (result, stopped_after) = std::thread::scope(|s| {
        let worker = s.spawn(|| {
            let r = voxray_cpu::render_cancellable(&volume, &property, &settings, Some(2), &cancel);
            finished.store(1, Ordering::SeqCst);
            r
        });
        std::thread::sleep(full_time / 10);
        let at = Instant::now();
        cancel.cancel();
        let r = worker.join().expect("no panic");
        (r, at.elapsed())
    });
    assert!(matches!(result, Err(Error::Cancelled)), "{result:?}");
    // One tile per thread may still be in flight: far less than the rest of the frame. The bound
    // is loose (half the frame) because this machine is shared; a render that ignored the flag
    // would take the remaining nine tenths.
    assert!(stopped_after < full_time / 2 + Duration::from_millis(20), "{stopped_after:?} of {full_time:?}");
}
