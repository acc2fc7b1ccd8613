//! Shared test set-up: the GPU context (software Vulkan unless told otherwise), scenes, and the
//! image comparison.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};
use voxray_core::transfer::{Node, Piecewise};
use voxray_core::{Camera, Classifier, RenderSettings, Volume, VolumeProperty};
use voxray_gpu::{AdapterChoice, GpuContext, GpuRenderer};

/// Whether the tests run under CI (`CI=true`, which `.ci/run` exports): there every test does its
/// work, and what elsewhere would be a skip fails ([`skip`]).
pub fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v.eq_ignore_ascii_case("true") || v == "1")
}

/// A test that cannot do its work here: `reason` is printed (`SKIPPED: ...`, visible with or
/// without `--nocapture`) and the test passes, except under CI ([`in_ci`]), where it fails with
/// `reason` and `fix` (what the CI machine lacks).
pub fn skip(reason: &str, fix: &str) {
    assert!(!in_ci(), "{reason}. CI=true, where no test may skip: {fix}");
    // Straight to stderr, past the test harness's capture: a skip shows in a passing run too.
    let _ = writeln!(std::io::stderr(), "SKIPPED: {reason}");
}

/// The test data folder `sub` (a folder of /work/shared/data's layout): the repository's
/// `tests/data/sub`, else `$VOXRAY_DATA/sub`. `None` after [`skip`] when neither exists.
pub fn data_dir(sub: &str) -> Option<PathBuf> {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data");
    let env = std::env::var_os("VOXRAY_DATA").map(PathBuf::from);
    if let Some(dir) = std::iter::once(repo.clone()).chain(env).map(|d| d.join(sub)).find(|d| d.is_dir()) {
        return Some(dir);
    }
    skip(
        &format!("no test data {sub} in {} or $VOXRAY_DATA", repo.display()),
        "the repository's tests/data holds it; check that the clone is complete",
    );
    None
}

/// The context every GPU test shares (one device, pipelines compiled once). The adapter is Mesa's
/// software Vulkan driver (lavapipe) when there is one, so the numbers are the same on every
/// machine, else any adapter; `VOXRAY_GPU_TEST_ADAPTER=hardware|software|any` forces one.
/// `None` when there is no adapter at all: the test then [`skip`]s (fails under CI).
pub fn context() -> Option<Arc<GpuContext>> {
    static CONTEXT: OnceLock<Result<Arc<GpuContext>, String>> = OnceLock::new();
    let ctx = CONTEXT.get_or_init(|| {
        let forced = std::env::var("VOXRAY_GPU_TEST_ADAPTER").ok();
        let choices: Vec<AdapterChoice> = match forced.as_deref() {
            Some("hardware") => vec![AdapterChoice::Hardware],
            Some("software") => vec![AdapterChoice::Software],
            Some("any") => vec![AdapterChoice::Any],
            _ => vec![AdapterChoice::Software, AdapterChoice::Any],
        };
        let mut errors = Vec::new();
        for choice in choices {
            match GpuContext::new(choice) {
                Ok(ctx) => {
                    let a = ctx.adapter();
                    eprintln!("GPU tests run on {} ({}, {}, {})", a.name, a.backend, a.device_type, a.driver);
                    return Ok(Arc::new(ctx));
                }
                Err(e) => errors.push(e.to_string()),
            }
        }
        Err(errors.join("; "))
    });
    match ctx {
        Ok(ctx) => Some(ctx.clone()),
        Err(reason) => {
            skip(
                &format!("no GPU adapter: {reason}"),
                "CI installs Mesa's lavapipe (mesa-vulkan-drivers), so there must be one; see the Vulkan loader's ICD files",
            );
            None
        }
    }
}

/// A renderer on the shared context, or `None` (skipped, see [`context`]).
pub fn renderer() -> Option<GpuRenderer> {
    context().map(GpuRenderer::new)
}

/// A renderer on the shared context, or return from the test (skipped, see [`context`]).
macro_rules! gpu_or_skip {
    () => {
        match $crate::common::renderer() {
            Some(r) => r,
            None => return,
        }
    };
}
pub(crate) use gpu_or_skip;

/// A smooth field with structure at several scales: a shell, a blob and ripples, scaled to
/// `0..=max`.
pub fn field(dims: [usize; 3], max: f64) -> Vec<f64> {
    let mut out = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
    let c = [(dims[0] - 1) as f64 / 2.0, (dims[1] - 1) as f64 / 2.0, (dims[2] - 1) as f64 / 2.0];
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let p = [(i as f64 - c[0]) / c[0], (j as f64 - c[1]) / c[1], (k as f64 - c[2]) / c[2]];
                let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                let shell = (-((r - 0.7) / 0.12).powi(2)).exp();
                let blob = (-((p[0] - 0.2).powi(2) + (p[1] + 0.1).powi(2) + p[2].powi(2)) / 0.05).exp();
                let ripple = 0.15 * (0.5 + 0.5 * (9.0 * p[0]).sin() * (7.0 * p[1]).cos()) * (r < 0.95) as u8 as f64;
                out.push((0.6 * shell + 0.8 * blob + ripple).min(1.0) * max);
            }
        }
    }
    out
}

pub fn u16_field(dims: [usize; 3]) -> Vec<u16> {
    field(dims, 1000.0).iter().map(|&v| v.round() as u16).collect()
}

/// Colour blue → red → yellow and an opacity ramp over `0..max`.
pub fn classifier(max: f64, opacity_scale: f64) -> Classifier {
    Classifier::Continuous {
        color: Piecewise::new(
            "color",
            vec![
                Node::linear(0.0, [0.1, 0.2, 0.9]),
                Node::linear(0.4 * max, [0.9, 0.2, 0.1]),
                Node::linear(max, [1.0, 0.9, 0.3]),
            ],
            (0.0, 1.0),
        )
        .expect("valid"),
        opacity: Piecewise::new(
            "opacity",
            vec![
                Node::linear(0.1 * max, [0.0]),
                Node::linear(0.35 * max, [0.15 * opacity_scale]),
                Node::linear(0.6 * max, [0.05 * opacity_scale]),
                Node::linear(max, [0.6 * opacity_scale]),
            ],
            (0.0, 1.0),
        )
        .expect("valid"),
    }
}

pub fn property(max: f64) -> VolumeProperty {
    VolumeProperty::new(classifier(max, 1.0))
}

/// A perspective camera reset to the volume and turned off its axes (no ray runs along a face).
pub fn camera(volume: &Volume<'_>, azimuth: f64, elevation: f64) -> Camera {
    let mut camera = Camera::default();
    camera.reset(volume.grid.world_bounds(), 1.0).expect("reset");
    camera.azimuth(azimuth).expect("azimuth");
    camera.elevation_orthogonal(elevation).expect("elevation");
    camera.zoom(1.3).expect("zoom");
    camera
}

pub fn settings(volume: &Volume<'_>, size: usize) -> RenderSettings {
    RenderSettings::new(size, size, camera(volume, 30.0, 20.0))
}

/// Differences between two images over every RGBA channel of every pixel.
#[derive(Debug)]
pub struct Diff {
    pub mean: f64,
    pub p99: f64,
    pub max: f64,
    /// Pixels the CPU drew (alpha > 0), to catch a blank scene.
    pub drawn: usize,
}

pub fn diff(cpu: &[[f32; 4]], gpu: &[[f32; 4]]) -> Diff {
    assert_eq!(cpu.len(), gpu.len());
    let mut d: Vec<f64> = cpu.iter().zip(gpu).flat_map(|(a, b)| (0..4).map(move |c| (a[c] as f64 - b[c] as f64).abs())).collect();
    d.sort_by(f64::total_cmp);
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let p99 = d[((d.len() as f64 * 0.99).ceil() as usize).min(d.len()) - 1];
    Diff { mean, p99, max: d[d.len() - 1], drawn: cpu.iter().filter(|p| p[3] > 0.0).count() }
}

/// The parity bounds of the issue: mean ≤ 1/255 and p99 ≤ 4/255 over RGBA, set on lavapipe.
pub const MEAN_BOUND: f64 = 1.0 / 255.0;
pub const P99_BOUND: f64 = 4.0 / 255.0;
/// The bound on any one channel of any one pixel, so that a few wrong pixels (or a NaN) cannot
/// hide under the mean and the p99: the shaded smooth labels reach 21/255 on lavapipe (the
/// B-spline indicator's normal is sensitive to the last bit of its sums), every other test 6/255.
pub const MAX_BOUND: f64 = 32.0 / 255.0;

/// Renders on the CPU (the reference) and the GPU, prints the numbers and checks the bounds.
pub fn check_parity(
    name: &str,
    renderer: &mut GpuRenderer,
    volume: &Volume<'_>,
    property: &VolumeProperty,
    settings: &RenderSettings,
) -> Diff {
    check_parity_within(name, renderer, volume, property, settings, P99_BOUND)
}

/// [`check_parity`] with another p99 bound (each use says why).
pub fn check_parity_within(
    name: &str,
    renderer: &mut GpuRenderer,
    volume: &Volume<'_>,
    property: &VolumeProperty,
    settings: &RenderSettings,
    p99_bound: f64,
) -> Diff {
    let cpu = voxray_cpu::render(volume, property, settings, None).expect("CPU render");
    let gpu = renderer.render(volume, property, settings).expect("GPU render");
    assert_eq!((gpu.width, gpu.height), (cpu.width, cpu.height));
    let d = diff(&cpu.rgba, &gpu.rgba);
    // One line per test, greppable: `cargo test -p voxray-gpu -- --nocapture | grep parity`.
    eprintln!(
        "parity {name:<28} mean {:.1e} ({:.4}/255)  p99 {:.1e} ({:.4}/255)  max {:.1e}  drawn {}/{}",
        d.mean,
        d.mean * 255.0,
        d.p99,
        d.p99 * 255.0,
        d.max,
        d.drawn,
        cpu.rgba.len()
    );
    dump(name, cpu.width, cpu.height, &cpu.rgba, &gpu.rgba);
    assert!(d.drawn > cpu.rgba.len() / 10, "{name}: the scene is nearly empty ({} pixels drawn)", d.drawn);
    assert!(d.mean <= MEAN_BOUND, "{name}: mean abs diff {} > 1/255 ({d:?})", d.mean);
    assert!(d.p99 <= p99_bound, "{name}: p99 abs diff {} > {}/255 ({d:?})", d.p99, p99_bound * 255.0);
    assert!(d.max <= MAX_BOUND, "{name}: max abs diff {} > 32/255 ({d:?})", d.max);
    d
}

/// With `VOXRAY_GPU_TEST_DUMP=dir`, writes both images of a parity test to `dir` as PPM.
pub fn dump(name: &str, width: usize, height: usize, cpu: &[[f32; 4]], gpu: &[[f32; 4]]) {
    if let Some(dir) = std::env::var_os("VOXRAY_GPU_TEST_DUMP") {
        for (which, rgba) in [("cpu", cpu), ("gpu", gpu)] {
            let path = Path::new(&dir).join(format!("{}-{which}.ppm", name.replace([' ', ',', '(', ')', ':', '+'], "_")));
            std::fs::write(&path, ppm(width, height, rgba)).expect("dump");
        }
    }
}

/// A binary PPM of the image over black (premultiplied RGB as it is), for looking at a failing
/// test: set `VOXRAY_GPU_TEST_DUMP=/some/dir`.
fn ppm(width: usize, height: usize, rgba: &[[f32; 4]]) -> Vec<u8> {
    let mut out = format!("P6\n{width} {height}\n255\n").into_bytes();
    out.extend(rgba.iter().flat_map(|p| [p[0], p[1], p[2]].map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8)));
    out
}

/// The VTK textbook frog's tissue labels (tests/data/vtk-frogtissue-labels), subsampled to
/// 125x118x68 (every 4th voxel in x and y, every 2nd in z: labels are subsampled, never averaged),
/// with its table's colours: skin (id 14) translucent, the organs more opaque, background hidden.
pub struct FrogLabels {
    pub data: Vec<u8>,
    pub dims: [usize; 3],
    pub spacing: [f64; 3],
    pub entries: Vec<(i64, [f32; 4])>,
}

/// The MetaImage header's `key = value` lines.
fn header(text: &str, key: &str) -> String {
    text.lines().find_map(|l| l.split_once('=').filter(|(k, _)| k.trim() == key).map(|(_, v)| v.trim().to_string())).expect(key)
}

/// [`FrogLabels`], or `None` after [`skip`] when the data folder is not there.
pub fn frog_labels() -> Option<FrogLabels> {
    use std::io::Read;
    let dir = data_dir("vtk-frogtissue-labels")?;
    let mhd = std::fs::read_to_string(dir.join("frogtissue.mhd")).expect("frogtissue.mhd");
    let dims: Vec<usize> = header(&mhd, "DimSize").split_whitespace().map(|v| v.parse().expect("dim")).collect();
    let spacing: Vec<f64> = header(&mhd, "ElementSpacing").split_whitespace().map(|v| v.parse().expect("spacing")).collect();
    assert_eq!(header(&mhd, "ElementType"), "MET_UCHAR");
    let compressed = std::fs::read(dir.join(header(&mhd, "ElementDataFile"))).expect("zraw");
    let mut full = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
    // The header's CompressedDataSize is not exact (README): read the zlib stream to its end.
    flate2::read::ZlibDecoder::new(&compressed[..]).read_to_end(&mut full).expect("zlib");
    assert_eq!(full.len(), dims[0] * dims[1] * dims[2]);
    let step = [4, 4, 2];
    let small = [dims[0].div_ceil(step[0]), dims[1].div_ceil(step[1]), dims[2].div_ceil(step[2])];
    let mut data = Vec::with_capacity(small[0] * small[1] * small[2]);
    for k in 0..small[2] {
        for j in 0..small[1] {
            for i in 0..small[0] {
                data.push(full[(i * step[0]) + (j * step[1]) * dims[0] + (k * step[2]) * dims[0] * dims[1]]);
            }
        }
    }
    let csv = std::fs::read_to_string(dir.join("frogtissue_labels.csv")).expect("csv");
    let entries = csv
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let id: i64 = f[0].parse().expect("id");
            let c = |n: usize| f[n].trim().parse::<f32>().expect("rgb") / 255.0;
            let alpha = match id {
                0 => 0.0,
                14 => 0.05,
                _ => 0.4,
            };
            (id, [c(3), c(4), c(5), alpha])
        })
        .collect();
    Some(FrogLabels { data, dims: small, spacing: [0, 1, 2].map(|a| spacing[a] * step[a] as f64), entries })
}
