//! Frame-to-frame behaviour: what is uploaded again, pipelined readback, limits and errors.

use crate::common::*;
use voxray_core::{Classifier, Grid, RenderSettings, Volume, VoxelSlice};
use voxray_gpu::{AdapterChoice, AdapterSummary, GpuRenderer, Packing};

fn volume_data() -> (Vec<u16>, [usize; 3]) {
    let dims = [32, 30, 28];
    (u16_field(dims), dims)
}

#[test]
fn a_camera_change_uploads_no_volume_and_no_table() {
    let mut r = gpu_or_skip!();
    // One voxel a texel, whatever the adapter (software ones pack cells: 4x the bytes).
    r.set_packing(Packing::Never);
    let (data, dims) = volume_data();
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U16(&data)).expect("volume");
    let mut property = property(1000.0);
    property.shading.enabled = true;
    let first = settings(&volume, 40);
    r.render(&volume, &property, &first).expect("render");
    let after_first = r.stats();
    assert_eq!((after_first.volume_uploads, after_first.table_uploads), (1, 1));
    assert_eq!(after_first.volume_bytes, (dims[0] * dims[1] * dims[2] * 2) as u64, "uint16 is stored as R16Uint");

    // Only the camera moves: the volume and the table stay; the image is the CPU's for the new view.
    let mut second = first.clone();
    second.camera.azimuth(40.0).expect("azimuth");
    let image = r.render(&volume, &property, &second).expect("render");
    let s = r.stats();
    assert_eq!((s.volume_uploads, s.table_uploads, s.frames), (1, 1, 2), "{s:?}");
    let cpu = voxray_cpu::render(&volume, &property, &second, None).expect("cpu");
    assert!(diff(&cpu.rgba, &image.rgba).mean < MEAN_BOUND);

    // Moving the volume (placement only) re-uploads nothing either.
    let mut moved = volume.clone();
    moved.grid.origin = [3.0, -2.0, 1.0];
    r.render(&moved, &property, &second).expect("render");
    assert_eq!((r.stats().volume_uploads, r.stats().table_uploads), (1, 1));

    // A new transfer function uploads the table, not the volume.
    property.classifier = classifier(1000.0, 0.5);
    r.render(&volume, &property, &second).expect("render");
    assert_eq!((r.stats().volume_uploads, r.stats().table_uploads), (1, 2));

    // Other voxels (same shape, other buffer) are a new volume.
    let other: Vec<u16> = data.iter().map(|v| v / 2).collect();
    let other_volume = Volume::new(Grid::new(dims), VoxelSlice::U16(&other)).expect("volume");
    r.render(&other_volume, &property, &second).expect("render");
    assert_eq!(r.stats().volume_uploads, 2);
    // ...and the first one is still cached.
    r.render(&volume, &property, &second).expect("render");
    assert_eq!(r.stats().volume_uploads, 2);
    assert_eq!(r.cached_volumes().len(), 2);
    r.forget_volumes();
    r.render(&volume, &property, &second).expect("render");
    assert_eq!(r.stats().volume_uploads, 3);
}

#[test]
fn the_cache_budget_evicts_the_least_recently_used_volume() {
    let mut r = gpu_or_skip!();
    // The budget below counts 2 bytes a voxel: one voxel a texel (software adapters pack cells).
    r.set_packing(Packing::Never);
    let (data, dims) = volume_data();
    let bytes = (data.len() * 2) as u64;
    r.set_cache_budget(bytes * 2);
    let copies: Vec<Vec<u16>> = (0..3).map(|n| data.iter().map(|v| v + n).collect()).collect();
    let property = property(1000.0);
    for c in &copies {
        let volume = Volume::new(Grid::new(dims), VoxelSlice::U16(c)).expect("volume");
        r.render(&volume, &property, &settings(&volume, 16)).expect("render");
    }
    assert_eq!(r.cached_volumes().len(), 2);
    // The oldest went: rendering it again uploads it; the newest is still there.
    let newest = Volume::new(Grid::new(dims), VoxelSlice::U16(&copies[2])).expect("volume");
    r.render(&newest, &property, &settings(&newest, 16)).expect("render");
    assert_eq!(r.stats().volume_uploads, 3);
    let oldest = Volume::new(Grid::new(dims), VoxelSlice::U16(&copies[0])).expect("volume");
    r.render(&oldest, &property, &settings(&oldest, 16)).expect("render");
    assert_eq!(r.stats().volume_uploads, 4);
}

#[test]
fn pipelined_frames_arrive_one_frame_late_and_equal_the_synchronous_ones() {
    let mut r = gpu_or_skip!();
    let (data, dims) = volume_data();
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U16(&data)).expect("volume");
    let property = property(1000.0);
    let views: Vec<RenderSettings> = (0..4)
        .map(|n| {
            let mut s = settings(&volume, 32);
            s.camera.azimuth(25.0 * n as f64).expect("azimuth");
            s
        })
        .collect();
    let expected: Vec<_> = views.iter().map(|s| r.render(&volume, &property, s).expect("render")).collect();
    let mut got = Vec::new();
    for s in &views {
        if let Some(image) = r.render_pipelined(&volume, &property, s).expect("render") {
            got.push(image);
        }
    }
    assert_eq!(got.len(), views.len() - 1, "each call returns the frame before it");
    got.extend(r.finish().expect("finish"));
    assert_eq!(r.finish().expect("finish"), None);
    assert_eq!(got, expected);
}

#[test]
fn a_volume_beyond_the_3d_texture_limit_is_bricked_and_drawn_as_the_cpu_draws_it() {
    let mut r = gpu_or_skip!();
    let max = r.context().limits().max_texture_dimension_3d as usize;
    let dims = [max + 1, 8, 8];
    // Runs of 100 ones and 100 zeros along x: bricks inside a run hold one value (no pool slot),
    // those across a run's end take one.
    let data: Vec<u8> = (0..dims[0] * 64).map(|n| u8::from(((n % dims[0]) / 100).is_multiple_of(2))).collect();
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U8(&data)).expect("volume");
    // The view of the far end (the last run's start, the last bricks, the face at x = max).
    let mut camera = voxray_core::Camera::default();
    camera.reset([max as f64 - 130.0, max as f64, 0.0, 7.0, 0.0, 7.0], 1.0).expect("reset");
    camera.azimuth(30.0).expect("azimuth");
    camera.elevation_orthogonal(20.0).expect("elevation");
    let settings = RenderSettings::new(16, 16, camera);
    let gpu = r.render(&volume, &property(1.0), &settings).expect("bricked");
    let cpu = voxray_cpu::render(&volume, &property(1.0), &settings, None).expect("CPU render");
    let d = diff(&cpu.rgba, &gpu.rgba);
    // The strip of the volume covers a dozen of the 256 pixels.
    assert!(d.drawn >= 8 && d.mean <= MEAN_BOUND && d.p99 <= P99_BOUND && d.max <= MAX_BOUND, "{d:?}");
    let info = r.bricked_volumes();
    assert_eq!(info.len(), 1, "{info:?}");
    assert!(info[0].resident > 0 && info[0].constant > 0, "{info:?}");
    assert_eq!(info[0].bricks[0] as usize, (max + 1).div_ceil(info[0].brick_voxels as usize), "{info:?}");
}

#[test]
fn an_image_beyond_the_storage_binding_limit_is_refused() {
    let mut r = gpu_or_skip!();
    let limit = r.context().limits().max_storage_buffer_binding_size;
    let side = ((limit / 16) as f64).sqrt() as usize + 1;
    if side > voxray_core::property::MAX_IMAGE_SIDE || side * side > voxray_core::property::MAX_IMAGE_PIXELS {
        skip(
            &format!("the adapter's storage limit ({limit} bytes) is above any image voxray accepts"),
            "CI's lavapipe has a lower one; run the GPU tests on lavapipe (VOXRAY_GPU_TEST_ADAPTER unset)",
        );
        return;
    }
    let (data, dims) = volume_data();
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U16(&data)).expect("volume");
    let err = r.render(&volume, &property(1000.0), &settings(&volume, side)).expect_err("too large").to_string();
    assert!(err.contains("max_storage_buffer_binding_size") && err.contains(&format!("{side}x{side}")), "{err}");
}

#[test]
fn invalid_inputs_are_the_cores_errors() {
    let mut r = gpu_or_skip!();
    let (data, dims) = volume_data();
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U16(&data)).expect("volume");
    let mut property = property(1000.0);
    let mut settings = settings(&volume, 16);
    settings.sample_distance = Some(1e-9);
    let err = r.render(&volume, &property, &settings).expect_err("too many samples").to_string();
    let cpu_err = voxray_cpu::render(&volume, &property, &settings, None).expect_err("too many samples").to_string();
    assert_eq!(err, cpu_err);
    settings.sample_distance = None;
    property.blend = voxray_core::BlendMode::Isosurface;
    let err = r.render(&volume, &property, &settings).expect_err("no iso values").to_string();
    assert!(err.contains("iso_values"), "{err}");
    // A label table over a huge id range is the core's error too.
    let wide: Vec<i32> = data.iter().map(|&v| v as i32 * 100_000).collect();
    let wide = Volume::new(Grid::new(dims), VoxelSlice::I32(&wide)).expect("volume");
    let labels = voxray_core::LabelTable::new(vec![], voxray_core::MissingLabel::Hidden).expect("table");
    let label_property = voxray_core::VolumeProperty::new(Classifier::Labels(labels));
    let err = r.render(&wide, &label_property, &settings).expect_err("too many ids").to_string();
    assert!(err.contains("labels"), "{err}");
    // The renderer still works afterwards.
    property.blend = voxray_core::BlendMode::Composite;
    r.render(&volume, &property, &settings).expect("render");
}

#[test]
fn two_renderers_share_one_context() {
    let Some(ctx) = context() else { return };
    let mut a = GpuRenderer::new(ctx.clone());
    let mut b = GpuRenderer::new(ctx);
    let (data, dims) = volume_data();
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U16(&data)).expect("volume");
    let property = property(1000.0);
    let s = settings(&volume, 24);
    assert_eq!(a.render(&volume, &property, &s).expect("a"), b.render(&volume, &property, &s).expect("b"));
}

fn summary(name: &str, device_type: &str, is_software: bool) -> AdapterSummary {
    AdapterSummary {
        name: name.into(),
        backend: "Vulkan".into(),
        device_type: device_type.into(),
        driver: String::new(),
        is_software,
        max_texture_dimension_3d: 2048,
        max_storage_buffer_binding_size: 1 << 27,
    }
}

#[test]
fn auto_never_picks_a_software_adapter() {
    // No GPU needed: the choice is a function of the adapter list.
    let software = summary("llvmpipe (LLVM 15.0.6, 256 bits)", "Cpu", true);
    let integrated = summary("Intel(R) UHD Graphics", "IntegratedGpu", false);
    let discrete = summary("NVIDIA H100", "DiscreteGpu", false);
    assert_eq!(AdapterChoice::Auto.pick(std::slice::from_ref(&software)), None);
    assert_eq!(AdapterChoice::Hardware.pick(std::slice::from_ref(&software)), None);
    assert_eq!(AdapterChoice::Software.pick(std::slice::from_ref(&software)), Some(0));
    assert_eq!(AdapterChoice::Any.pick(std::slice::from_ref(&software)), Some(0));
    let all = [software.clone(), integrated.clone(), discrete];
    assert_eq!(AdapterChoice::Auto.pick(&all), Some(2), "discrete before integrated");
    assert_eq!(AdapterChoice::Any.pick(&all), Some(2));
    assert_eq!(AdapterChoice::Software.pick(&all), Some(0));
    assert_eq!(AdapterChoice::Auto.pick(&[software, integrated]), Some(1));
    assert_eq!(AdapterChoice::Auto.pick(&[]), None);
}

#[test]
fn adapters_are_listed_and_classified() {
    let list = voxray_gpu::adapters();
    for a in &list {
        eprintln!(
            "adapter: {a:?}; Auto would {}",
            if AdapterChoice::Auto.pick(std::slice::from_ref(a)).is_some() { "use it" } else { "not use it" }
        );
        if a.name.contains("llvmpipe") || a.name.contains("lavapipe") {
            assert!(a.is_software, "{a:?}");
        }
    }
    if let Some(ctx) = context() {
        assert!(list.iter().any(|a| a.name == ctx.adapter().name));
    }
}

/// The settings of a frame drawn in bands of rows: a height that is not a multiple of the band,
/// so that the last band is partial.
fn banded_settings(volume: &Volume<'_>) -> RenderSettings {
    let mut s = settings(volume, 40);
    s.height = 203;
    s
}

/// Checks the GPU time of the frame just drawn against the wall clock since `wall`.
fn assert_gpu_time(r: &GpuRenderer, wall: std::time::Instant, what: &str) {
    let wall_ms = wall.elapsed().as_secs_f64() * 1e3;
    let gpu_ms = r.frame_times().gpu_ms.unwrap_or_else(|| panic!("{what}: no GPU time"));
    assert!(gpu_ms > 0.0 && gpu_ms <= wall_ms, "{what}: GPU {gpu_ms} ms against {wall_ms} ms of wall clock");
}

#[test]
fn a_cancellable_frame_is_banded_into_the_same_image_and_stops_when_cancelled() {
    use voxray_core::render::Cancel;
    use voxray_core::{Error, Layer, SceneOptions};
    let mut r = gpu_or_skip!();
    let (data, dims) = volume_data();
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U16(&data)).expect("volume");
    let property = property(1000.0);
    let settings = banded_settings(&volume);
    let layers = [Layer::new(volume.clone(), property.clone())];
    let options = SceneOptions::default();
    let whole = r.render_scene(&layers, &settings, &options).expect("one dispatch");
    let banded = r.render_scene_cancellable(&layers, &settings, &options, &Cancel::new()).expect("bands");
    assert_eq!(whole.rgba, banded.rgba, "the bands tile the image exactly");

    let cancelled = Cancel::new();
    cancelled.cancel();
    let stopped = r.render_scene_cancellable(&layers, &settings, &options, &cancelled);
    assert!(matches!(stopped, Err(Error::Cancelled)), "{stopped:?}");
    // The renderer is usable after a cancelled frame.
    let again = r.render_scene(&layers, &settings, &options).expect("after a cancelled frame");
    assert_eq!(whole.rgba, again.rgba);
}

#[test]
fn timed_frames_report_their_gpu_time_and_keep_their_image() {
    use voxray_core::render::Cancel;
    use voxray_core::{Layer, SceneOptions};
    let mut r = gpu_or_skip!();
    let (data, dims) = volume_data();
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U16(&data)).expect("volume");
    let property = property(1000.0);
    let settings = banded_settings(&volume);
    let untimed = r.render(&volume, &property, &settings).expect("untimed");
    assert_eq!(r.frame_times().gpu_ms, None, "frames are not timed unless asked");
    if !r.set_gpu_timing(true) {
        // Every Vulkan adapter this project has met has timestamp queries (lavapipe included).
        let name = r.context().adapter().name.clone();
        skip(&format!("{name} has no timestamp queries"), "a device with TIMESTAMP_QUERY");
        return;
    }
    let wall = std::time::Instant::now();
    let timed = r.render(&volume, &property, &settings).expect("timed");
    assert_gpu_time(&r, wall, "one dispatch");
    assert_eq!(untimed.rgba, timed.rgba, "the timestamps sit behind the image, not in it");

    // A banded frame is timed from its first band's start to its last band's end.
    let layers = [Layer::new(volume.clone(), property.clone())];
    let wall = std::time::Instant::now();
    let banded = r.render_scene_cancellable(&layers, &settings, &SceneOptions::default(), &Cancel::new()).expect("bands");
    assert_gpu_time(&r, wall, "a banded frame");
    assert_eq!(untimed.rgba, banded.rgba);

    assert!(!r.set_gpu_timing(false));
    let again = r.render(&volume, &property, &settings).expect("untimed again");
    assert_eq!((again.rgba == untimed.rgba, r.frame_times().gpu_ms), (true, None));
}
