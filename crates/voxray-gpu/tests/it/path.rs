//! The GPU path tracer (`voxray_gpu::path`) against analytic truth and against the CPU's
//! estimator: the white furnace, CPU and GPU means per 4x4 pixel block within 4 standard errors,
//! and the same bytes from the same seed. One pipeline for the whole file (compiled on first use
//! and kept by the shared context); images of 8² to 24² pixels.

use crate::common::*;
use voxray_core::camera::Camera;
use voxray_core::math::Vec3;
use voxray_core::path::lights::{Emitter, Environment};
use voxray_core::path::{Options, PathTracer};
use voxray_core::render::Cancel;
use voxray_core::transfer::{Node, Piecewise};
use voxray_core::{
    Classifier, Grid, LabelTable, Layer, MissingLabel, RenderSettings, SceneOptions, Volume, VolumeProperty, VoxelSlice,
};
use voxray_gpu::path::Progressive;

/// A 12³ ball of density rising to the centre (the core's path tests use the same phantom).
fn ball() -> Vec<f32> {
    let n = 12;
    let c = (n - 1) as f32 / 2.0;
    (0..n * n * n)
        .map(|i| {
            let (x, y, z) = ((i % n) as f32 - c, ((i / n) % n) as f32 - c, (i / (n * n)) as f32 - c);
            (1.0 - (x * x + y * y + z * z).sqrt() / c).max(0.0)
        })
        .collect()
}

/// Opacity linear through `(x, a)` nodes, white.
fn white(opacity: &[(f64, f64)]) -> VolumeProperty {
    let nodes = opacity.iter().map(|&(x, a)| Node::linear(x, [a])).collect();
    let (lo, hi) = (opacity[0].0, opacity[opacity.len() - 1].0);
    let color = Piecewise::new("color", vec![Node::linear(lo, [1.0; 3]), Node::linear(hi, [1.0; 3])], (0.0, 1.0));
    VolumeProperty::new(Classifier::Continuous {
        color: color.expect("colour"),
        opacity: Piecewise::new("opacity", nodes, (0.0, 1.0)).expect("opacity"),
    })
}

/// Blue to orange, opacity rising with density.
fn tinted() -> VolumeProperty {
    let color = Piecewise::new("color", vec![Node::linear(0.0, [0.2, 0.4, 0.9]), Node::linear(1.0, [0.9, 0.6, 0.2])], (0.0, 1.0));
    let opacity =
        Piecewise::new("opacity", vec![Node::linear(0.0, [0.0]), Node::linear(0.5, [0.6]), Node::linear(1.0, [0.9])], (0.0, 1.0));
    VolumeProperty::new(Classifier::Continuous { color: color.expect("colour"), opacity: opacity.expect("opacity") })
}

/// An 8x4 equirectangular sky: blue rising towards +z (row 0), red going round the azimuth.
fn sky() -> Environment {
    let (width, height) = (8, 4);
    let texels = (0..width * height)
        .map(|i| {
            let (c, r) = ((i % width) as f32, (i / width) as f32);
            [0.1 + 0.1 * c, 0.3, 0.9 - 0.2 * r]
        })
        .collect();
    Environment { width, height, texels, scale: [0.8; 3] }
}

fn camera_on(center: Vec3, distance: f64) -> Camera {
    Camera {
        position: [center[0], center[1] - distance, center[2]],
        focal_point: center,
        view_up: [0.0, 0.0, 1.0],
        ..Camera::default()
    }
}

/// The GPU's per-sample values of every pixel: `spp` passes of one sample, each sum read back
/// (the difference of consecutive sums is that pass's sample).
fn gpu_samples(p: &mut Progressive, spp: u32) -> Vec<Vec<[f64; 4]>> {
    let (w, h) = p.size();
    let mut out = vec![Vec::with_capacity(spp as usize); w * h];
    let mut last = vec![[0f64; 4]; w * h];
    for s in 0..spp {
        p.pass(1, &Cancel::new()).expect("pass");
        let n = f64::from(s + 1);
        let mean = p.mean().expect("mean");
        for (i, m) in mean.iter().enumerate() {
            let sum = m.map(|v| v * n);
            out[i].push([0, 1, 2, 3].map(|c| sum[c] - last[i][c]));
            last[i] = sum;
        }
    }
    out
}

fn cpu_samples(tracer: &PathTracer<'_>, spp: u32) -> Vec<Vec<[f64; 4]>> {
    let (w, h) = tracer.size();
    (0..w * h).map(|i| (0..spp).map(|s| tracer.sample(i % w, i / w, s)).collect()).collect()
}

/// Per 4x4 pixel block and channel, the CPU's and the GPU's means differ by at most `k`
/// standard errors of the difference (each side's variance from its own samples); returns the
/// blocks with anything drawn.
fn check_blocks(name: &str, width: usize, cpu: &[Vec<[f64; 4]>], gpu: &[Vec<[f64; 4]>], k: f64) -> usize {
    let height = cpu.len() / width;
    let stats = |pixels: &[&Vec<[f64; 4]>], c: usize| {
        let values: Vec<f64> = pixels.iter().flat_map(|p| p.iter().map(move |v| v[c])).collect();
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
        (mean, var / n)
    };
    let mut drawn = 0;
    for by in (0..height).step_by(4) {
        for bx in (0..width).step_by(4) {
            let idx: Vec<usize> = (by..by + 4).flat_map(|y| (bx..bx + 4).map(move |x| y * width + x)).collect();
            let pc: Vec<&Vec<[f64; 4]>> = idx.iter().map(|&i| &cpu[i]).collect();
            let pg: Vec<&Vec<[f64; 4]>> = idx.iter().map(|&i| &gpu[i]).collect();
            let mut any = false;
            for c in 0..4 {
                let ((mc, vc), (mg, vg)) = (stats(&pc, c), stats(&pg, c));
                let se = (vc + vg).sqrt();
                // 1e-6: f32 sums of values that are exactly equal (both 0, or both alpha 1).
                assert!(
                    (mc - mg).abs() <= k * se + 1e-6,
                    "{name}: block ({bx}, {by}) channel {c}: CPU {mc:.5}, GPU {mg:.5}, {:.1} standard errors ({se:.5})",
                    (mc - mg).abs() / se
                );
                any |= mc > 0.01;
            }
            drawn += usize::from(any);
        }
    }
    drawn
}

/// White furnace on the GPU: a non-absorbing ball (albedo 1) with surfaces (Lambert) and
/// anisotropic scattering under a uniform white environment, then two overlapping balls (the
/// merged walk of two layers): every path that enters leaves with weight 1, so each pixel's
/// colour equals its alpha. In f32 each scattering event rounds the weight by about 1e-7, hence
/// the bound of 1e-4 (an absorbing or energy-creating estimator moves it by more than 1e-2).
#[test]
fn white_furnace_gives_radiance_one() {
    let Some(ctx) = context() else { return };
    let voxels = ball();
    let layer = |x0: f64| {
        let grid = Grid { origin: [x0, 0.0, 0.0], ..Grid::new([12, 12, 12]) };
        Layer::new(Volume::new(grid, VoxelSlice::F32(&voxels)).expect("volume"), white(&[(0.0, 0.0), (0.3, 0.95), (1.0, 0.95)]))
    };
    let settings = RenderSettings::new(8, 8, camera_on([7.5, 5.5, 5.5], 40.0));
    let options = Options { anisotropy: 0.6, gradient_factor: 8.0, specular: 0.0, max_bounces: 1024, ..Options::default() };
    let lights = [Emitter::Environment(Environment::uniform([1.0; 3]))];
    for layers in [vec![layer(2.0)], vec![layer(0.0), layer(4.0)]] {
        let tracer = PathTracer::new(&layers, &settings, &SceneOptions::default(), &options, &lights).expect("tracer");
        let mut gpu = Progressive::from_tracer(ctx.clone(), &tracer, &layers, 0).expect("gpu tracer");
        gpu.pass(16, &Cancel::new()).expect("pass");
        let image = gpu.mean().expect("mean");
        assert!(image.iter().any(|p| p[3] > 0.9), "the balls cover pixels");
        assert!(image.iter().any(|p| p[3] == 0.0), "some rays miss them");
        for p in &image {
            for c in 0..3 {
                assert!((p[c] - p[3]).abs() < 1e-4, "{} layers: {p:?}", layers.len());
            }
        }
    }
}

/// The same seed gives the same bytes twice (passes of 3 + 5 and of 8 samples alike: the sum is
/// per pixel in sample order); another seed gives another image.
#[test]
fn same_seed_same_bytes() {
    let Some(ctx) = context() else { return };
    let voxels = ball();
    let volume = Volume::new(Grid::new([12, 12, 12]), VoxelSlice::F32(&voxels)).expect("volume");
    let layers = [Layer::new(volume, tinted())];
    let settings = RenderSettings::new(8, 8, camera_on([5.5; 3], 40.0));
    let lights = [Emitter::Directional { direction: [0.6, 0.8, -0.3], radiance: [2.0; 3] }];
    let image = |seed: u32, passes: &[u32]| {
        let options = Options { seed, ..Options::default() };
        let tracer = PathTracer::new(&layers, &settings, &SceneOptions::default(), &options, &lights).expect("tracer");
        let mut gpu = Progressive::from_tracer(ctx.clone(), &tracer, &layers, 0).expect("gpu tracer");
        for &spp in passes {
            gpu.pass(spp, &Cancel::new()).expect("pass");
        }
        gpu.image().expect("image").rgba
    };
    let a = image(7, &[8]);
    assert!(a.iter().any(|p| p[0] > 0.01), "the light reaches the ball");
    assert_eq!(a, image(7, &[8]));
    let b = image(7, &[3, 5]);
    let close = a.iter().zip(&b).all(|(p, q)| (0..4).all(|c| (p[c] - q[c]).abs() < 1e-5));
    assert!(close, "passes of 3 + 5 samples give the mean of 8 (up to the f32 sum's rounding)");
    assert_ne!(a, image(8, &[8]));
}

/// CPU and GPU run the same estimator: on a 24² image of the ball (scalar: surfaces and phase
/// function, a thin lens, a directional light and an equirectangular environment image whose
/// texels all differ, so a wrong texel lookup shows) the means of every 4x4 pixel block (16
/// pixels x 64 samples) agree per channel within 4 standard errors. The two use different seeds,
/// so their samples are independent and the bound is the statistics', with 36 blocks x 4
/// channels a chance failure has probability below 1% for a random seed; the seeds are fixed.
#[test]
fn cpu_and_gpu_means_agree_on_a_ball() {
    let Some(ctx) = context() else { return };
    let voxels = ball();
    let volume = Volume::new(Grid::new([12, 12, 12]), VoxelSlice::F32(&voxels)).expect("volume");
    let layers = [Layer::new(volume, tinted())];
    let settings = RenderSettings::new(24, 24, camera_on([5.5; 3], 28.0));
    let lights = [Emitter::Directional { direction: [0.6, 0.8, -0.3], radiance: [2.0; 3] }, Emitter::Environment(sky())];
    let tracer = |seed: u32| {
        let options = Options { seed, anisotropy: 0.3, aperture: 0.8, ..Options::default() };
        PathTracer::new(&layers, &settings, &SceneOptions::default(), &options, &lights).expect("tracer")
    };
    let cpu = cpu_samples(&tracer(1), 64);
    let mut gpu = Progressive::from_tracer(ctx, &tracer(2), &layers, 0).expect("gpu tracer");
    let gpu = gpu_samples(&mut gpu, 64);
    let drawn = check_blocks("ball", 24, &cpu, &gpu, 4.0);
    assert!(drawn >= 8, "only {drawn} blocks show the ball");
}

/// The same on a crop of the frog's label field (nearest labels, their colours as albedo; a
/// point light and an area light).
#[test]
fn cpu_and_gpu_means_agree_on_frog_labels() {
    let Some(frog) = frog_labels() else { return };
    let Some(ctx) = context() else { return };
    // A 40x40x24 crop about the middle of the subsampled frog.
    let (d, size) = (frog.dims, [40, 40, 24]);
    let start = [0, 1, 2].map(|a| (d[a] - size[a]) / 2);
    let mut data = Vec::with_capacity(size[0] * size[1] * size[2]);
    for k in 0..size[2] {
        for j in 0..size[1] {
            for i in 0..size[0] {
                data.push(frog.data[(start[0] + i) + d[0] * ((start[1] + j) + d[1] * (start[2] + k))]);
            }
        }
    }
    let mut grid = Grid::new(size);
    grid.spacing = frog.spacing;
    let table = LabelTable::new(frog.entries, MissingLabel::HashedColor { opacity: 0.4 }).expect("table");
    let volume = Volume::new(grid, VoxelSlice::U8(&data)).expect("volume");
    let mut property = VolumeProperty::new(Classifier::Labels(table));
    property.interpolation = voxray_core::Interpolation::Nearest;
    let layers = [Layer::new(volume.clone(), property)];
    let settings = RenderSettings::new(24, 24, camera(&volume, 20.0, -60.0));
    let c = volume.grid.world_bounds();
    let center = [(c[0] + c[1]) / 2.0, (c[2] + c[3]) / 2.0, (c[4] + c[5]) / 2.0];
    let lights = [
        Emitter::Point { position: [center[0] + 60.0, center[1] - 60.0, center[2] + 40.0], intensity: [3.0; 3] },
        Emitter::Area {
            corner: [center[0] - 30.0, center[1] - 30.0, center[2] + 50.0],
            edge_u: [0.0, 60.0, 0.0],
            edge_v: [60.0, 0.0, 0.0],
            radiance: [1.5; 3],
        },
    ];
    let tracer = |seed: u32| {
        let options = Options { seed, max_bounces: 4, ..Options::default() };
        PathTracer::new(&layers, &settings, &SceneOptions::default(), &options, &lights).expect("tracer")
    };
    let cpu = cpu_samples(&tracer(3), 64);
    let mut gpu = Progressive::from_tracer(ctx, &tracer(4), &layers, 0).expect("gpu tracer");
    let gpu = gpu_samples(&mut gpu, 64);
    let drawn = check_blocks("frog labels", 24, &cpu, &gpu, 4.0);
    assert!(drawn >= 8, "only {drawn} blocks show the frog");
}
