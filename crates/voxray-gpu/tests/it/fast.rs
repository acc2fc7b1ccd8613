//! The fast sampling mode (`Sampling::Fast`): trilinear samples from the texture unit's hardware
//! filtering, against the CPU at the bound the mode promises (docs/gpu.md): mean ≤ 0.5/255 and
//! p99 ≤ 4/255 over RGBA. The exact mode's parity is `parity.rs`.

use crate::common::*;
use voxray_core::{BlendMode, Grid, RenderSettings, Volume, VolumeProperty, VoxelSlice};
use voxray_gpu::{GpuRenderer, Sampling};

/// The fast mode's bounds against the CPU (set on lavapipe, whose texture unit filters in f32
/// for float textures and with 8-bit weights for normalized ones; a hardware GPU's 8-bit
/// weights are within them too: a weight off by 1/512 moves a sample by 1/512 of a voxel step).
const FAST_MEAN_BOUND: f64 = 0.5 / 255.0;
const FAST_P99_BOUND: f64 = 4.0 / 255.0;

/// Renders `volume` on the CPU, on the GPU in the fast mode and in the exact mode; checks the
/// fast image against the CPU's at the fast bounds and that the volume went up in `format`
/// (so the fast path, not the exact one, drew it).
fn check_fast(
    name: &str,
    r: &mut GpuRenderer,
    volume: &Volume<'_>,
    property: &VolumeProperty,
    settings: &RenderSettings,
    format: &[wgpu::TextureFormat],
) {
    let cpu = voxray_cpu::render(volume, property, settings, None).expect("CPU render");
    r.set_sampling(Sampling::Fast);
    let fast = r.render(volume, property, settings).expect("fast GPU render");
    let used: Vec<wgpu::TextureFormat> = r.cached_volumes().iter().map(|(_, f, _)| *f).collect();
    r.set_sampling(Sampling::Exact);
    let exact = r.render(volume, property, settings).expect("exact GPU render");
    let d = diff(&cpu.rgba, &fast.rgba);
    let e = diff(&cpu.rgba, &exact.rgba);
    eprintln!(
        "fast {name:<24} mean {:.4}/255  p99 {:.4}/255  max {:.2}/255  (exact: mean {:.4}/255, max {:.2}/255) as {used:?}",
        d.mean * 255.0,
        d.p99 * 255.0,
        d.max * 255.0,
        e.mean * 255.0,
        e.max * 255.0
    );
    assert!(used.iter().any(|f| format.contains(f)), "{name}: uploaded as {used:?}, not as one of {format:?}");
    assert!(d.drawn > cpu.rgba.len() / 10, "{name}: the scene is nearly empty ({} pixels drawn)", d.drawn);
    assert!(d.mean <= FAST_MEAN_BOUND, "{name}: mean abs diff {}/255 > 0.5/255 ({d:?})", d.mean * 255.0);
    assert!(d.p99 <= FAST_P99_BOUND, "{name}: p99 abs diff {}/255 > 4/255 ({d:?})", d.p99 * 255.0);
    // The exact mode's own bound still holds after the switch back (the volume is uploaded again
    // in its exact format).
    assert!(e.mean <= MEAN_BOUND && e.p99 <= P99_BOUND, "{name}: exact mode after fast: {e:?}");
}

#[test]
fn fast_uint16_composite_shaded_and_mip() {
    let mut r = gpu_or_skip!();
    let dims = [36, 40, 30];
    let data = u16_field(dims);
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U16(&data)).expect("volume");
    // R16Unorm where the adapter has 16-bit norm formats, else R32Float.
    let formats = [wgpu::TextureFormat::R16Unorm, wgpu::TextureFormat::R32Float];
    let mut property = property(1000.0);
    let settings = settings(&volume, 40);
    check_fast("uint16 composite", &mut r, &volume, &property, &settings, &formats);
    property.shading.enabled = true;
    check_fast("uint16 composite shaded", &mut r, &volume, &property, &settings, &formats);
    property.shading.enabled = false;
    property.blend = BlendMode::MaximumIntensity;
    check_fast("uint16 MIP", &mut r, &volume, &property, &settings, &formats);
}

#[test]
fn fast_uint8_and_float32() {
    let mut r = gpu_or_skip!();
    let dims = [30, 28, 26];
    let base = field(dims, 1.0);
    let u8s: Vec<u8> = base.iter().map(|v| (v * 200.0).round() as u8).collect();
    let f32s: Vec<f32> = base.iter().map(|v| (v * 200.0) as f32).collect();
    let property = property(200.0);
    for (name, slice, format) in [
        ("uint8 composite", VoxelSlice::U8(&u8s), wgpu::TextureFormat::R8Unorm),
        ("float32 composite", VoxelSlice::F32(&f32s), wgpu::TextureFormat::R32Float),
    ] {
        let volume = Volume::new(Grid::new(dims), slice).expect("volume");
        let settings = settings(&volume, 32);
        if format == wgpu::TextureFormat::R32Float && !r.context().filters(format) {
            // Without FLOAT32_FILTERABLE float volumes sample exactly: nothing fast to check.
            skip("this adapter does not filter R32Float", "lavapipe has FLOAT32_FILTERABLE");
            continue;
        }
        check_fast(name, &mut r, &volume, &property, &settings, &[format]);
    }
}
