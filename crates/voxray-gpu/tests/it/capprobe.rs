//! Repro of the lit pipeline's alpha bug (session 18): a u16 ball, shadows, 24², against the CPU.
//! n=64 at step 0.25 and n=128 at step 0.5 lose up to 0.29-0.39 of alpha; every step >= 0.5 at
//! n <= 64, step 1 at n=256 (more loop iterations) are exact: not a plain loop-count cap.
use crate::common::*;
use voxray_core::{Grid, Light, Lighting, ShadowSettings, Volume, VoxelSlice};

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
fn cap_probe() {
    let mut r = gpu_or_skip!();
    for n in [32usize, 64, 128] {
        let data = ball(n);
        let volume = Volume::new(Grid::new([n; 3]), VoxelSlice::U16(&data)).expect("volume");
        let mut property = property(1000.0);
        property.shading.enabled = true;
        for step in [0.25f64, 0.5, 1.0] {
            let mut s = settings(&volume, 24);
            s.sample_distance = Some(step);
            s.lighting = Lighting::Shadows(ShadowSettings::default());
            s.lights = vec![Light::Directional { direction_world: [1.0, 0.2, -0.3], color: [1.0; 3], intensity: 1.0 }];
            let cpu = voxray_cpu::render(&volume, &property, &s, None).expect("cpu");
            let gpu = r.render(&volume, &property, &s).expect("gpu");
            let da = cpu.rgba.iter().zip(&gpu.rgba).map(|(a, b)| (a[3] - b[3]).abs()).fold(0.0f32, f32::max);
            let dc = cpu.rgba.iter().zip(&gpu.rgba).map(|(a, b)| (a[0] - b[0]).abs()).fold(0.0f32, f32::max);
            let amax = cpu.rgba.iter().map(|p| p[3]).fold(0.0f32, f32::max);
            let mut h = s.clone();
            h.lighting = Lighting::Headlight;
            let head = voxray_cpu::render(&volume, &property, &h, None).expect("cpu");
            let dl = cpu.rgba.iter().zip(&head.rgba).map(|(a, b)| (a[0] - b[0]).abs()).fold(0.0f32, f32::max);
            eprintln!("PROBE   shadows vs headlight (cpu) max |dred| {dl:.4}");
            let gh = r.render(&volume, &property, &h).expect("gpu headlight");
            let dh = head.rgba.iter().zip(&gh.rgba).map(|(a, b)| (a[3] - b[3]).abs()).fold(0.0f32, f32::max);
            eprintln!("PROBE   headlight gpu vs cpu max |dalpha| {dh:.4}");
            eprintln!("PROBE n={n} step={step}: max |dalpha| {:.4}  max |dred| {:.4}  cpu max alpha {amax:.3}", da, dc);
        }
    }
}
