//! Composite rays under shadows on a software adapter, whose loop limiter (llvmpipe: about
//! 65535 loop iterations per invocation, over all its loops together) ended the march of rays
//! with many view samples times many shadow samples: a u16 ball at 24², sub-voxel view steps,
//! lost up to 0.29 (n = 64, step 0.25) and 0.38 (n = 128, step 0.5) of alpha against the CPU,
//! which shadows never change. The renderer now splits such frames into passes of view samples
//! (`lightrays::view_passes`); the image must be the one-pass march's, the CPU's up to f32.
use crate::common::*;
use voxray_core::{Grid, Light, Lighting, ShadowSettings, Volume, VoxelSlice};

/// A ball of radius 0.45 n with a one-voxel ramp at its edge, 0..120.
fn ball(n: usize) -> Vec<u16> {
    let c = (n as f64 - 1.0) / 2.0;
    let mut v = Vec::with_capacity(n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let r = ((i as f64 - c).powi(2) + (j as f64 - c).powi(2) + (k as f64 - c).powi(2)).sqrt();
                v.push(((0.45 * n as f64 - r).clamp(0.0, 1.0) * 120.0).round() as u16);
            }
        }
    }
    v
}

#[test]
fn long_lit_rays_keep_their_opacity() {
    let mut r = gpu_or_skip!();
    for (n, step) in [(64usize, 0.25f64), (128, 0.5)] {
        let data = ball(n);
        let volume = Volume::new(Grid::new([n; 3]), VoxelSlice::U16(&data)).expect("volume");
        let mut property = property(1000.0);
        property.shading.enabled = true;
        let mut s = settings(&volume, 24);
        s.sample_distance = Some(step);
        s.lighting = Lighting::Shadows(ShadowSettings::default());
        s.lights = vec![Light::Directional { direction_world: [1.0, 0.2, -0.3], color: [1.0; 3], intensity: 1.0 }];
        let cpu = voxray_cpu::render(&volume, &property, &s, None).expect("cpu");
        let gpu = r.render(&volume, &property, &s).expect("gpu");
        // The ball is thick (CPU alpha up to 0.49 and 0.74): a ray cut short shows.
        let alpha_max = cpu.rgba.iter().map(|p| p[3]).fold(0.0f32, f32::max);
        assert!(alpha_max > 0.4, "n={n}: the ball is too thin to test ({alpha_max})");
        for c in 0..4 {
            let worst = cpu.rgba.iter().zip(&gpu.rgba).map(|(a, b)| (a[c] - b[c]).abs()).fold(0.0f32, f32::max);
            assert!(worst <= 1e-3, "n={n} step={step}: channel {c} differs by up to {worst} from the CPU");
        }
    }
}
