//! The estimator against closed forms: the white furnace, Beer–Lambert transmittance, the
//! exponential free-path law, the 1/sqrt(spp) error decay.

use super::*;
use crate::camera::Camera;
use crate::property::VolumeProperty;
use crate::transfer::{Classifier, Node, Piecewise};
use crate::volume::{Grid, Volume};
use crate::voxel::VoxelSlice;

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

fn camera_on(center: Vec3, distance: f64) -> Camera {
    Camera {
        position: [center[0], center[1] - distance, center[2]],
        focal_point: center,
        view_up: [0.0, 0.0, 1.0],
        ..Camera::default()
    }
}

/// A 9³ volume of value 1 everywhere except the voxels with j = k = 8, which are 2: they raise
/// the majorant of every block along the centre lines without touching the medium there.
fn slab_voxels() -> Vec<f32> {
    let n = 9;
    (0..n * n * n).map(|i| if (i / n) % n == 8 && i / (n * n) == 8 { 2.0 } else { 1.0 }).collect()
}

/// A homogeneous slab's transmittance by ratio tracking is Beer–Lambert's `exp(-σ_t L)` with
/// `σ_t = -ln(1 - a) / u`, here with a majorant three times `σ_t` (so the ratios matter):
/// n = 20000 estimates, mean within 5 standard errors (a chance failure below 1e-6).
#[test]
fn ratio_tracking_gives_beer_lambert() {
    let voxels = slab_voxels();
    let volume = Volume::new(Grid::new([9, 9, 9]), VoxelSlice::F32(&voxels)).expect("volume");
    let mut property = white(&[(0.0, 0.0), (1.0, 0.2), (2.0, 0.74)]);
    property.opacity_unit_distance = 2.0;
    let layers = [Layer::new(volume, property)];
    let settings = RenderSettings::new(4, 4, camera_on([4.0; 3], 20.0));
    let tracer = PathTracer::new(&layers, &settings, &SceneOptions::default(), &Options::default(), &[]).expect("tracer");
    let sigma = extinction_at(&tracer, [4.0, 5.5, 5.5]);
    // The table interpolates between entries 2047 and 2048: close to, not exactly, the node.
    assert!((sigma - (-(0.8f64).ln() / 2.0)).abs() < 1e-4, "sigma {sigma}");
    assert!(tracer.max_majorant() > 2.5 * sigma);
    let origin = [-3.0, 5.5, 5.5];
    // Through the slab (length 8), and stopping inside it after 3.
    for (distance, depth, seed) in [(100.0, 8.0, 1), (6.0, 3.0, 2)] {
        let (mean, se) = mean_transmittance(&tracer, origin, distance, seed);
        let expected = (-sigma * depth).exp();
        assert!((mean - expected).abs() < 5.0 * se + 1e-9, "mean {mean} ± {se}, Beer–Lambert {expected}");
    }
}

/// Two overlapping layers (the second moved 4 units along x): their extinctions add where they
/// overlap, so ratio tracking through both gives `exp(-σ (L_a + L_b))`, and stopping inside gives
/// the optical depth up to there (n = 20000, within 5 standard errors).
#[test]
fn overlapping_layers_add_their_extinctions() {
    let voxels = slab_voxels();
    let layer = |x0: f64| {
        let grid = Grid { origin: [x0, 0.0, 0.0], ..Grid::new([9, 9, 9]) };
        Layer::new(Volume::new(grid, VoxelSlice::F32(&voxels)).expect("volume"), white(&[(0.0, 0.0), (1.0, 0.2), (2.0, 0.74)]))
    };
    let layers = [layer(0.0), layer(4.0)];
    let settings = RenderSettings::new(4, 4, camera_on([4.0; 3], 20.0));
    let tracer = PathTracer::new(&layers, &settings, &SceneOptions::default(), &Options::default(), &[]).expect("tracer");
    let sigma = extinction_at(&tracer, [4.0, 5.5, 5.5]);
    let origin = [-3.0, 5.5, 5.5];
    for (distance, depth) in [(100.0, 16.0), (9.0, 6.0 + 2.0)] {
        let (mean, se) = mean_transmittance(&tracer, origin, distance, 4);
        let expected = (-sigma * depth).exp();
        assert!((mean - expected).abs() < 5.0 * se + 1e-9, "distance {distance}: {mean} ± {se}, expected {expected}");
    }
}

/// The mean and standard error of 20000 ratio-tracking estimates along +x from `origin`.
fn mean_transmittance(tracer: &PathTracer<'_>, origin: Vec3, distance: f64, seed: u32) -> (f64, f64) {
    let n = 20_000;
    let (mut sum, mut sq) = (0.0, 0.0);
    for i in 0..n {
        let t = tracer.transmittance(origin, [1.0, 0.0, 0.0], distance, &mut Rng::new(seed, i, 0));
        sum += t;
        sq += t * t;
    }
    let mean = sum / f64::from(n);
    (mean, ((sq / f64::from(n) - mean * mean) / f64::from(n)).sqrt())
}

fn extinction_at(tracer: &PathTracer<'_>, p: [f64; 3]) -> f64 {
    tracer.fields[0].at(p, p).sigma
}

/// Delta tracking's free paths follow the exponential law: 10 bins of equal probability
/// `(1 - e^{-σL}) / 10` over the slab plus the escapes (probability `e^{-σL}`), chi-square of
/// n = 20000 paths below the 0.999 quantile of chi²(10), 29.6 (a chance failure once per thousand
/// seeds; the seed is fixed).
#[test]
fn delta_tracking_free_paths_are_exponential() {
    let voxels = slab_voxels();
    let volume = Volume::new(Grid::new([9, 9, 9]), VoxelSlice::F32(&voxels)).expect("volume");
    let layers = [Layer::new(volume, white(&[(0.0, 0.0), (1.0, 0.15), (2.0, 0.6)]))];
    let settings = RenderSettings::new(4, 4, camera_on([4.0; 3], 20.0));
    let tracer = PathTracer::new(&layers, &settings, &SceneOptions::default(), &Options::default(), &[]).expect("tracer");
    let sigma = extinction_at(&tracer, [4.0, 5.5, 5.5]);
    let (origin, length) = ([-3.0, 5.5, 5.5], 8.0);
    let escape = (-sigma * length).exp();
    let bins = 10;
    let mut counts = vec![0f64; bins + 1];
    let n = 20_000;
    for i in 0..n {
        match tracer.free_path(origin, [1.0, 0.0, 0.0], &mut Rng::new(9, i, 0)) {
            None => counts[bins] += 1.0,
            Some((world, ..)) => {
                let t = world[0] - 0.0;
                // F(t) = 1 - e^{-σt} over the slab, in units of the collided mass.
                let f = (1.0 - (-sigma * t).exp()) / (1.0 - escape);
                counts[((f * bins as f64) as usize).min(bins - 1)] += 1.0;
            }
        }
    }
    let mut chi2 = 0.0;
    for (b, &seen) in counts.iter().enumerate() {
        let p = if b == bins { escape } else { (1.0 - escape) / bins as f64 };
        let expected = p * f64::from(n);
        chi2 += (seen - expected).powi(2) / expected;
    }
    assert!(chi2 < 29.6, "chi-square {chi2}: {counts:?}");
}

/// A 12³ ball of density rising to the centre.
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

fn mean_image(tracer: &PathTracer<'_>, spp: u32, first: u32) -> Vec<[f64; 4]> {
    let (w, h) = tracer.size();
    (0..w * h)
        .map(|i| {
            let mut acc = [0.0; 4];
            for s in first..first + spp {
                let v = tracer.sample(i % w, i / w, s);
                for c in 0..4 {
                    acc[c] += v[c];
                }
            }
            acc.map(|a| a / f64::from(spp))
        })
        .collect()
}

/// White furnace: a non-absorbing medium (albedo 1) of any density, with surfaces (Lambert) and
/// anisotropic scattering, under a uniform white environment: every path that enters the medium
/// leaves it with weight 1, so each pixel's colour equals its alpha (radiance 1 where the medium
/// is); an absorbing or energy-creating estimator would move it by far more than the bound.
#[test]
fn white_furnace_gives_radiance_one() {
    let voxels = ball();
    for (density, g, gradient_factor) in [(0.3, 0.0, 0.0), (0.95, 0.6, 8.0), (0.999, -0.4, 30.0)] {
        let volume = Volume::new(Grid::new([12, 12, 12]), VoxelSlice::F32(&voxels)).expect("volume");
        let layers = [Layer::new(volume, white(&[(0.0, 0.0), (0.3, density), (1.0, density)]))];
        let settings = RenderSettings::new(8, 8, camera_on([5.5; 3], 40.0));
        let options = Options { anisotropy: g, gradient_factor, specular: 0.0, max_bounces: 1024, ..Options::default() };
        let lights = [Emitter::Environment(Environment::uniform([1.0; 3]))];
        let tracer = PathTracer::new(&layers, &settings, &SceneOptions::default(), &options, &lights).expect("tracer");
        let image = mean_image(&tracer, 16, 0);
        assert!(image.iter().any(|p| p[3] > 0.9), "the ball covers pixels");
        for p in &image {
            for c in 0..3 {
                assert!((p[c] - p[3]).abs() < 1e-9, "density {density}, g {g}: {p:?}");
            }
        }
    }
}

/// The error against a 4096-spp reference falls as spp^-1/2: the log-log slope of the RMSE over
/// 4, 16 and 64 spp lies in [-0.6, -0.4] (the reference's own noise and the RMSE's sampling error
/// over 64 pixels move it by a few hundredths).
#[test]
fn error_falls_as_one_over_root_spp() {
    let voxels = ball();
    let volume = Volume::new(Grid::new([12, 12, 12]), VoxelSlice::F32(&voxels)).expect("volume");
    let layers = [Layer::new(volume, white(&[(0.0, 0.0), (0.5, 0.6), (1.0, 0.9)]))];
    let settings = RenderSettings::new(8, 8, camera_on([5.5; 3], 40.0));
    let lights = [Emitter::Directional { direction: [0.6, 0.8, -0.3], radiance: [2.0; 3] }];
    let tracer = PathTracer::new(&layers, &settings, &SceneOptions::default(), &Options::default(), &lights).expect("tracer");
    let reference = mean_image(&tracer, 4096, 1 << 20);
    let rmse = |spp: u32| {
        let img = mean_image(&tracer, spp, 0);
        let se: f64 = img.iter().zip(&reference).map(|(a, b)| (a[0] - b[0]).powi(2)).sum::<f64>() / img.len() as f64;
        se.sqrt()
    };
    let points: Vec<(f64, f64)> = [4u32, 16, 64].iter().map(|&s| (f64::from(s).ln(), rmse(s).ln())).collect();
    let mx = points.iter().map(|p| p.0).sum::<f64>() / 3.0;
    let my = points.iter().map(|p| p.1).sum::<f64>() / 3.0;
    let slope =
        points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>() / points.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>();
    assert!((-0.6..=-0.4).contains(&slope), "slope {slope}: {points:?}");
}

/// Bad options and lights are refused by name.
#[test]
fn bad_options_name_the_field() {
    for (options, field) in [
        (Options { anisotropy: 1.0, ..Options::default() }, "anisotropy"),
        (Options { specular: 1.5, ..Options::default() }, "specular"),
        (Options { aperture: -1.0, ..Options::default() }, "aperture"),
        (Options { focal_distance: Some(0.0), ..Options::default() }, "focal_distance"),
    ] {
        let e = options.validate().expect_err(field);
        assert!(e.to_string().contains(field), "{e}");
    }
    let e = Emitter::Point { position: [f64::NAN; 3], intensity: [1.0; 3] }.validate(2).expect_err("nan");
    assert!(e.to_string().contains("lights[2]"), "{e}");
}

/// Filmic tone mapping keeps black black, is monotone, stays below 1 and keeps premultiplied
/// alpha; exposure is a power of two on the linear mean.
#[test]
fn tone_mapping_is_monotone_and_premultiplied() {
    assert_eq!(tone_map([0.0; 4], 0.0, ToneMap::Filmic), [0.0; 4]);
    let mut last = 0.0;
    for i in 1..100 {
        let v = tone_map([f64::from(i) * 0.1, 0.0, 0.0, 1.0], 0.0, ToneMap::Filmic)[0];
        assert!(v >= last && v <= 1.0);
        last = v;
    }
    let half = tone_map([0.1, 0.1, 0.1, 0.5], 1.0, ToneMap::Linear);
    assert!((half[0] - 0.2).abs() < 1e-6 && half[3] == 0.5, "{half:?}");
}

/// Single scattering of a directional light by a homogeneous slab, seen along the light: a camera
/// ray scatters once (`max_bounces` 0) towards the light, so the expected radiance is
/// `ρ E p(-1) (1 - e^{-2σL}) / 2` (HG backscatter `p(-1)`, the light attenuated over the same depth
/// as the view ray) and the alpha `1 - e^{-σL}`; within 5 standard errors of 8192 paths.
#[test]
fn single_scattering_matches_the_closed_form() {
    let voxels = vec![1f32; 9 * 9 * 9];
    let volume = Volume::new(Grid::new([9, 9, 9]), VoxelSlice::F32(&voxels)).expect("volume");
    let mut property = white(&[(0.0, 0.0), (2.0, 0.3)]);
    property.opacity_unit_distance = 4.0;
    let layers = [Layer::new(volume, property)];
    let camera = Camera {
        position: [-10.0, 4.0, 4.0],
        focal_point: [4.0; 3],
        view_up: [0.0, 0.0, 1.0],
        parallel_projection: true,
        parallel_scale: 0.5,
        ..Camera::default()
    };
    let settings = RenderSettings::new(4, 4, camera);
    let g = 0.4;
    let options = Options { max_bounces: 0, anisotropy: g, gradient_factor: 0.0, ..Options::default() };
    let lights = [Emitter::Directional { direction: [1.0, 0.0, 0.0], radiance: [3.0; 3] }];
    let tracer = PathTracer::new(&layers, &settings, &SceneOptions::default(), &options, &lights).expect("tracer");
    let sigma = extinction_at(&tracer, [4.0; 3]);
    let n = 512;
    let (mut sum, mut sq, mut alpha) = (0.0, 0.0, 0.0);
    for y in 0..4 {
        for x in 0..4 {
            for s in 0..n {
                let v = tracer.sample(x, y, s);
                sum += v[0];
                sq += v[0] * v[0];
                alpha += v[3];
            }
        }
    }
    let count = f64::from(16 * n);
    let (mean, alpha) = (sum / count, alpha / count);
    let se = ((sq / count - mean * mean) / count).sqrt();
    let expected = 3.0 * scatter::hg_eval(g, -1.0) * (1.0 - (-2.0 * sigma * 8.0).exp()) / 2.0;
    assert!((mean - expected).abs() < 5.0 * se, "radiance {mean} ± {se}, closed form {expected}");
    let expected_alpha = 1.0 - (-sigma * 8.0).exp();
    assert!((alpha - expected_alpha).abs() < 5.0 * (expected_alpha * (1.0 - expected_alpha) / count).sqrt(), "alpha {alpha}");
}

/// Label fields scatter with their labels' colours: a label of colour (1, 0.5, 0) under a white
/// environment keeps the red of every path (albedo 1: red equals the coverage), removes all blue
/// from the paths that collide, and leaves green between.
#[test]
fn labels_scatter_with_their_colours() {
    use crate::transfer::{LabelTable, MissingLabel};
    let n = 12;
    let voxels: Vec<u8> = ball().iter().map(|&d| u8::from(d > 0.2)).collect();
    let table = LabelTable::new(vec![(1, [1.0, 0.5, 0.0, 0.4])], MissingLabel::Hidden).expect("table");
    let volume = Volume::new(Grid::new([n, n, n]), VoxelSlice::U8(&voxels)).expect("volume");
    let layers = [Layer::new(volume, VolumeProperty::new(Classifier::Labels(table)))];
    let settings = RenderSettings::new(8, 8, camera_on([5.5; 3], 40.0));
    let options = Options { specular: 0.0, max_bounces: 1024, ..Options::default() };
    let lights = [Emitter::Environment(Environment::uniform([1.0; 3]))];
    let tracer = PathTracer::new(&layers, &settings, &SceneOptions::default(), &options, &lights).expect("tracer");
    let image = mean_image(&tracer, 16, 0);
    assert!(image.iter().any(|p| p[3] > 0.9), "the labels cover pixels");
    for p in &image {
        assert!((p[0] - p[3]).abs() < 1e-9 && p[2] == 0.0 && p[1] <= p[3] + 1e-12, "{p:?}");
    }
    assert!(image.iter().any(|p| p[1] > 0.05 && p[1] < 0.95 * p[3]), "green is absorbed in part");
}
