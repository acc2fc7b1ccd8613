//! The vectorised sample loops (`RenderSettings::simd`), empty-space skipping, the thread count and
//! the scheduler (tiles with interleaved rays, or one pixel at a time) never change a bit of the
//! image. Each test renders a scene several ways and compares the raw bits of every pixel; a
//! failure lists every combination that differs, with its first differing pixel.

use std::sync::{Arc, OnceLock};

use voxray_core::camera::RayGenerator;
use voxray_core::render::render_serial;
use voxray_core::scene::{render_scene_serial, scene_bounds, Overlap};
use voxray_core::skip::{MinMaxGrid, SkipCache};
use voxray_core::transfer::{MissingLabel, ScalarLut};
use voxray_core::voxel::VoxelKind;
use voxray_core::{
    BlendMode, Camera, Classifier, ClassifyOrder, Grid, Interpolation, LabelTable, Layer, Node, Piecewise, PiecewiseFunction,
    RenderSettings, SceneOptions, Volume, VolumeProperty, VoxelSlice,
};

pub(crate) type Pixels = Vec<[f32; 4]>;

const KINDS: [VoxelKind; 8] = [
    VoxelKind::U8,
    VoxelKind::I8,
    VoxelKind::U16,
    VoxelKind::I16,
    VoxelKind::U32,
    VoxelKind::I32,
    VoxelKind::F32,
    VoxelKind::F64,
];

// ---------------------------------------------------------------------------------------------
// Voxels of every type

macro_rules! voxels {
    ($($kind:ident $t:ty),*) => {
        /// Owned voxels of one type (volumes borrow them).
        #[derive(Clone)]
        enum Voxels {
            $($kind(Vec<$t>)),*
        }

        impl Voxels {
            /// `values` as `kind`; integer kinds get integer values in their range (see [`stretch`]).
            fn new(kind: VoxelKind, values: &[f64]) -> Self {
                match kind {
                    $(VoxelKind::$kind => Voxels::$kind(values.iter().map(|&v| v as $t).collect())),*
                }
            }

            fn slice(&self) -> VoxelSlice<'_> {
                match self {
                    $(Voxels::$kind(d) => VoxelSlice::$kind(d)),*
                }
            }

            fn kind(&self) -> VoxelKind {
                match self {
                    $(Voxels::$kind(_) => VoxelKind::$kind),*
                }
            }

            /// The voxels' bytes in memory order.
            #[cfg(all(target_os = "linux", target_arch = "x86_64"))]
            fn bytes(&self) -> Vec<u8> {
                match self {
                    $(Voxels::$kind(d) => d.iter().flat_map(|v| v.to_ne_bytes()).collect()),*
                }
            }
        }

        /// The `len` voxels of type `kind` at `data`.
        ///
        /// # Safety
        /// `data` points at `len` initialised, aligned elements of `kind` that outlive `'a`.
        #[cfg(all(target_os = "linux", target_arch = "x86_64"))]
        #[allow(unsafe_code)]
        unsafe fn raw_slice<'a>(kind: VoxelKind, data: *const u8, len: usize) -> VoxelSlice<'a> {
            match kind {
                // SAFETY: as the caller promises.
                $(VoxelKind::$kind => VoxelSlice::$kind(unsafe { std::slice::from_raw_parts(data.cast::<$t>(), len) })),*
            }
        }
    };
}
voxels!(U8 u8, I8 i8, U16 u16, I16 i16, U32 u32, I32 i32, F32 f32, F64 f64);

fn is_integer(kind: VoxelKind) -> bool {
    !matches!(kind, VoxelKind::F32 | VoxelKind::F64)
}

/// The values a unit field is stretched over per type: most of the narrow types' range, negative
/// values for the signed ones, and beyond f32's 24-bit mantissa for the 32-bit integers.
fn value_span(kind: VoxelKind) -> (f64, f64) {
    match kind {
        VoxelKind::U8 => (0.0, 250.0),
        VoxelKind::I8 => (-120.0, 120.0),
        VoxelKind::U16 => (0.0, 60000.0),
        VoxelKind::I16 => (-30000.0, 30000.0),
        VoxelKind::U32 => (0.0, 4.0e9),
        VoxelKind::I32 => (-2.0e9, 2.0e9),
        VoxelKind::F32 => (-1.5, 2.5),
        VoxelKind::F64 => (-700.0, 1300.0),
    }
}

/// The smallest and largest value of an integer kind (the extremes the gathers must
/// sign-extend), or +-1e6 for the float kinds.
fn extremes(kind: VoxelKind) -> (f64, f64) {
    match kind {
        VoxelKind::U8 => (0.0, u8::MAX as f64),
        VoxelKind::I8 => (i8::MIN as f64, i8::MAX as f64),
        VoxelKind::U16 => (0.0, u16::MAX as f64),
        VoxelKind::I16 => (i16::MIN as f64, i16::MAX as f64),
        VoxelKind::U32 => (0.0, u32::MAX as f64),
        VoxelKind::I32 => (i32::MIN as f64, i32::MAX as f64),
        VoxelKind::F32 | VoxelKind::F64 => (-1.0e6, 1.0e6),
    }
}

/// Unit values `u` as `span.0 + u·(span.1 - span.0)`, rounded for an integer `kind`.
fn stretch(kind: VoxelKind, unit: &[f64], span: (f64, f64)) -> Vec<f64> {
    let v = |u: f64| span.0 + u * (span.1 - span.0);
    unit.iter().map(|&u| if is_integer(kind) { v(u).round() } else { v(u) }).collect()
}

/// A small deterministic generator (64-bit LCG), so that every run sees the same fields.
struct Lcg(u64);

impl Lcg {
    /// Uniform in `[0, 1)`.
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn linear_index(dims: [usize; 3], i: usize, j: usize, k: usize) -> usize {
    (k * dims[1] + j) * dims[0] + i
}

/// A sparse, smooth field in `[0, 1]`: three Gaussian blobs (centres as fractions of the extent),
/// a faint ramp (for MinIP to find), seeded noise everywhere, clamped at 0 (so integer types get
/// runs of equal voxels), and seeded spikes in the first block row. Most blocks stay below the
/// opacity threshold of [`THRESHOLD`], so skipping has blocks to jump over.
fn unit_field(dims: [usize; 3], seed: u64) -> Vec<f64> {
    const BLOBS: [([f64; 3], f64, f64); 3] =
        [([0.2, 0.25, 0.25], 3.0, 1.0), ([0.7, 0.7, 0.65], 2.5, 0.9), ([0.8, 0.2, 0.8], 2.0, 0.8)];
    let mut rng = Lcg(seed);
    let mut out = Vec::with_capacity(dims.iter().product());
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let p = [i as f64, j as f64, k as f64];
                let mut v = 0.08 * (i + j) as f64 / (dims[0] + dims[1]) as f64 + 0.02 * (rng.unit() - 0.5);
                for (centre, sigma, height) in BLOBS {
                    let r2: f64 = (0..3).map(|a| (p[a] - centre[a] * (dims[a] - 1) as f64).powi(2)).sum();
                    v += height * (-r2 / (2.0 * sigma * sigma)).exp();
                }
                if i < 7 && k < 8 && rng.unit() < 0.04 {
                    v += 0.4 + 0.6 * rng.unit();
                }
                out.push(v.clamp(0.0, 1.0));
            }
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Voxel buffers fenced by inaccessible pages

/// Where a fenced buffer touches its fence.
#[derive(Clone, Copy, Debug)]
enum Fence {
    /// The buffer starts right after an inaccessible page.
    Start,
    /// The buffer ends right before an inaccessible page.
    End,
}

/// Voxel buffers placed against an inaccessible page, so that a read of even one byte before
/// (fence at the start) or after (fence at the end) the buffer faults, where a heap buffer would
/// let it pass unnoticed. On x86-64 Linux, where the AVX2 gathers run.
#[cfg(all(target_os = "linux", target_arch = "x86_64"))]
mod fence {
    use super::{raw_slice, Fence, Voxels};
    use std::ffi::c_void;
    use voxray_core::voxel::VoxelKind;
    use voxray_core::VoxelSlice;

    extern "C" {
        fn mmap(addr: *mut c_void, len: usize, prot: i32, flags: i32, fd: i32, offset: i64) -> *mut c_void;
        fn mprotect(addr: *mut c_void, len: usize, prot: i32) -> i32;
        fn munmap(addr: *mut c_void, len: usize) -> i32;
        fn sysconf(name: i32) -> i64;
    }
    const PROT_NONE: i32 = 0;
    const PROT_READ: i32 = 1;
    const PROT_WRITE: i32 = 2;
    const MAP_PRIVATE: i32 = 2;
    const MAP_ANONYMOUS: i32 = 0x20;
    const SC_PAGESIZE: i32 = 30;

    /// A copy of some voxels in a mapping of its own, between two inaccessible pages.
    pub struct Fenced {
        kind: VoxelKind,
        len: usize,
        map: (*mut u8, usize),
        data: *const u8,
    }

    impl Fenced {
        #[allow(unsafe_code)]
        pub fn new(voxels: &Voxels, fence: Fence) -> Self {
            let bytes = voxels.bytes();
            // SAFETY: sysconf has no preconditions.
            let page = usize::try_from(unsafe { sysconf(SC_PAGESIZE) }).expect("page size");
            let pages = bytes.len().div_ceil(page).max(1);
            let len = (pages + 2) * page;
            // SAFETY: a fresh anonymous private mapping; every pointer below stays inside it, the
            // pages at its two ends are made inaccessible, and the ones between hold the voxels.
            unsafe {
                let base =
                    mmap(std::ptr::null_mut(), len, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0).cast::<u8>();
                assert!(!base.is_null() && base as isize != -1, "mmap failed");
                assert_eq!(mprotect(base.cast(), page, PROT_NONE), 0, "mprotect");
                assert_eq!(mprotect(base.add((pages + 1) * page).cast(), page, PROT_NONE), 0, "mprotect");
                let offset = match fence {
                    Fence::Start => page,
                    Fence::End => (pages + 1) * page - bytes.len(),
                };
                let data = base.add(offset);
                std::ptr::copy_nonoverlapping(bytes.as_ptr(), data, bytes.len());
                Fenced { kind: voxels.kind(), len: voxels.slice().len(), map: (base, len), data }
            }
        }

        #[allow(unsafe_code)]
        pub fn slice(&self) -> VoxelSlice<'_> {
            // SAFETY: `data` holds the `len` elements of `kind` copied in by `new`, aligned (the
            // page size is a multiple of every element size, and the buffer starts or ends on a
            // page boundary), and mapped until `self` is dropped.
            unsafe { raw_slice(self.kind, self.data, self.len) }
        }
    }

    impl Drop for Fenced {
        #[allow(unsafe_code)]
        fn drop(&mut self) {
            // SAFETY: the mapping made in `new`; no slice of it outlives `self`.
            unsafe { munmap(self.map.0.cast(), self.map.1) };
        }
    }
}

/// Elsewhere a fenced buffer is an ordinary copy.
#[cfg(not(all(target_os = "linux", target_arch = "x86_64")))]
mod fence {
    use super::{Fence, Voxels};
    use voxray_core::VoxelSlice;

    pub struct Fenced(Voxels);

    impl Fenced {
        pub fn new(voxels: &Voxels, _fence: Fence) -> Self {
            Fenced(voxels.clone())
        }

        pub fn slice(&self) -> VoxelSlice<'_> {
            self.0.slice()
        }
    }
}

use fence::Fenced;

/// Set in the child process that [`in_child_process`] starts.
const CHILD: &str = "VOXRAY_SIMD_TEST_CHILD";

/// Runs `body`, the test `name` of this module, in a child process (this test binary again, with
/// only that test): a read that hits a fence faults, which would end every test of the binary
/// without saying which one failed. The child prints each case before rendering it, so the
/// failure names the case that faulted.
fn in_child_process(name: &str, body: impl FnOnce()) {
    if std::env::var_os(CHILD).is_some() {
        return body();
    }
    let module = module_path!().split_once("::").map_or(module_path!(), |(_, m)| m);
    let test = format!("{module}::{name}");
    let out = std::process::Command::new(std::env::current_exe().expect("test binary"))
        .args([test.as_str(), "--exact", "--test-threads=1", "--nocapture"])
        .env(CHILD, "1")
        .output()
        .expect("start the child process");
    let stderr = String::from_utf8_lossy(&out.stderr);
    let last_case = stderr.lines().rfind(|l| l.starts_with("rendering ")).unwrap_or("no case started");
    let messages: Vec<&str> = stderr.lines().filter(|l| !l.starts_with("rendering ")).collect();
    assert!(
        out.status.success(),
        "{test} failed in its child process ({}); last {last_case}\n{}",
        out.status,
        messages.join("\n")
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("1 passed"), "the child process did not run {test}");
}

// ---------------------------------------------------------------------------------------------
// Properties, cameras, rendering

/// Opacity over the unit interval: transparent below 0.3 of the range, so blocks can be skipped.
const THRESHOLD: [(f64, f64); 4] = [(0.0, 0.0), (0.3, 0.0), (0.6, 0.5), (1.0, 0.9)];
/// Some opacity everywhere, so that MinIP shows the faint background.
const FLOOR: [(f64, f64); 2] = [(0.0, 0.25), (1.0, 0.9)];

/// A continuous property: a blue-yellow-red colour ramp over `span`, and `opacity` nodes
/// `(x, alpha)` given over the unit interval and stretched to `span` as the voxels are.
pub(crate) fn ramp_property(span: (f64, f64), opacity: &[(f64, f64)]) -> VolumeProperty {
    let x = |u: f64| span.0 + u * (span.1 - span.0);
    let color = Piecewise::new(
        "color",
        vec![Node::linear(x(0.0), [0.1, 0.2, 0.9]), Node::linear(x(0.5), [0.9, 0.9, 0.2]), Node::linear(x(1.0), [1.0, 0.3, 0.1])],
        (0.0, 1.0),
    )
    .expect("valid");
    let opacity =
        Piecewise::new("opacity", opacity.iter().map(|&(u, a)| Node::linear(x(u), [a])).collect(), (0.0, 1.0)).expect("valid");
    let mut property = VolumeProperty::new(Classifier::Continuous { color, opacity });
    property.iso_values = vec![x(0.45), x(0.75)];
    property
}

/// Transparent at 0 (the background), visible towards the kind's [`extremes`]: blue at the low
/// end, red at the high end.
fn extremes_classifier(kind: VoxelKind) -> Classifier {
    let (lo, hi) = extremes(kind);
    let mut color = vec![Node::linear(0.0, [0.5; 3]), Node::linear(hi, [1.0, 0.2, 0.1])];
    let mut opacity = vec![Node::linear(0.0, [0.0]), Node::linear(0.5 * hi, [0.0]), Node::linear(hi, [0.9])];
    if lo < 0.0 {
        color.insert(0, Node::linear(lo, [0.1, 0.3, 1.0]));
        opacity.splice(0..0, [Node::linear(lo, [0.9]), Node::linear(0.5 * lo, [0.0])]);
    }
    Classifier::Continuous {
        color: Piecewise::new("color", color, (0.0, 1.0)).expect("valid"),
        opacity: Piecewise::new("opacity", opacity, (0.0, 1.0)).expect("valid"),
    }
}

/// Gradient opacity rising from 0.3 to 1 over gradient magnitudes of 0 to 5% of `span` per voxel.
fn gradient_opacity(span: (f64, f64)) -> PiecewiseFunction {
    let g = 0.05 * (span.1 - span.0);
    Piecewise::new("gradient_opacity", vec![Node::linear(0.0, [0.3]), Node::linear(g, [1.0])], (0.0, 1.0)).expect("valid")
}

/// The matrix of properties for voxels over `span`, named. Composite reads every setting, so it
/// gets every combination of interpolation, classification order, shading and gradient opacity.
/// The other modes read only the interpolation (and isosurfaces the shading): for them the
/// settings they ignore are switched together, all off or all on.
fn matrix_properties(span: (f64, f64)) -> Vec<(String, VolumeProperty)> {
    let mut out = Vec::new();
    for blend in BlendMode::ALL {
        for bits in 0..16 {
            let interpolation = if bits & 1 == 0 { Interpolation::Linear } else { Interpolation::Nearest };
            let (classify_first, shading, gradient) = (bits & 2 != 0, bits & 4 != 0, bits & 8 != 0);
            if blend != BlendMode::Composite && !(classify_first == shading && shading == gradient) {
                continue;
            }
            let order = if classify_first { ClassifyOrder::ClassifyFirst } else { ClassifyOrder::InterpolateFirst };
            let mut p = ramp_property(span, if blend == BlendMode::MinimumIntensity { &FLOOR } else { &THRESHOLD });
            p.blend = blend;
            p.interpolation = interpolation;
            p.classify_order = order;
            p.shading.enabled = shading;
            p.gradient_opacity = gradient.then(|| gradient_opacity(span));
            out.push((format!("{blend:?} {interpolation:?} {order:?} shading={shading} gradient_opacity={gradient}"), p));
        }
    }
    out
}

/// A perspective camera looking obliquely at `bounds` from the (+x, +y, +z) side.
pub(crate) fn oblique_camera(bounds: [f64; 6], aspect: f64) -> Camera {
    let mut camera = Camera::default();
    camera.reset(bounds, aspect).expect("reset");
    camera.azimuth(35.0).expect("azimuth");
    camera.elevation_orthogonal(25.0).expect("elevation");
    camera
}

fn centre(bounds: [f64; 6]) -> [f64; 3] {
    [(bounds[0] + bounds[1]) / 2.0, (bounds[2] + bounds[3]) / 2.0, (bounds[4] + bounds[5]) / 2.0]
}

/// A parallel camera looking down -z at `bounds` with a margin: rays along an index axis.
pub(crate) fn down_camera(bounds: [f64; 6]) -> Camera {
    let c = centre(bounds);
    Camera {
        position: [c[0], c[1], bounds[5] + 50.0],
        focal_point: c,
        view_up: [0.0, 1.0, 0.0],
        view_angle_deg: 30.0,
        parallel_projection: true,
        parallel_scale: 0.5 * (bounds[3] - bounds[2]) + 1.3,
    }
}

pub(crate) fn settings(camera: &Camera, (width, height): (usize, usize), sample_distance: Option<f64>) -> RenderSettings {
    RenderSettings { sample_distance, ..RenderSettings::new(width, height, camera.clone()) }
}

/// `base` with the vectorised loops and empty-space skipping on or off.
fn paths(base: &RenderSettings, simd: bool, empty_space_skipping: bool) -> RenderSettings {
    RenderSettings { simd, empty_space_skipping, ..base.clone() }
}

fn cpu(volume: &Volume<'_>, property: &VolumeProperty, settings: &RenderSettings, threads: Option<usize>) -> Pixels {
    voxray_cpu::render(volume, property, settings, threads).expect("render").rgba
}

/// [`cpu`] on 2 threads, in a pool kept for the whole run: `voxray_cpu::render` with a thread
/// count starts a pool per render, which costs more than rendering these small images.
fn cpu2(volume: &Volume<'_>, property: &VolumeProperty, settings: &RenderSettings) -> Pixels {
    static POOL: OnceLock<rayon::ThreadPool> = OnceLock::new();
    let pool = POOL.get_or_init(|| rayon::ThreadPoolBuilder::new().num_threads(2).build().expect("pool"));
    pool.install(|| cpu(volume, property, settings, None))
}

/// Collects differences, so that a failing test lists every combination that differs (with its
/// first differing pixel) rather than stopping at the first.
#[derive(Default)]
pub(crate) struct Diffs {
    cases: usize,
    comparisons: usize,
    failures: Vec<String>,
}

impl Diffs {
    /// Records `image` unless it is the same bits as `reference`, pixel by pixel.
    fn compare(&mut self, case: &str, width: usize, reference: &[[f32; 4]], image: &[[f32; 4]]) {
        self.comparisons += 1;
        assert_eq!(reference.len(), image.len(), "{case}: image sizes differ");
        let bits = |p: &[f32; 4]| p.map(f32::to_bits);
        let differ: Vec<usize> = (0..image.len()).filter(|&i| bits(&reference[i]) != bits(&image[i])).collect();
        if let Some(&i) = differ.first() {
            self.failures.push(format!(
                "{case}: {} of {} pixels differ, the first at (x {}, y {}): reference {:?}, here {:?}",
                differ.len(),
                image.len(),
                i % width,
                i / width,
                reference[i],
                image[i]
            ));
        }
    }

    /// Records an image in which nothing is drawn (no pixel with alpha and some colour above 0):
    /// comparing it would show nothing.
    pub(crate) fn expect_drawn(&mut self, case: &str, image: &[[f32; 4]]) {
        if !image.iter().any(|p| p[3] > 0.0 && p[..3].iter().any(|&c| c > 0.0)) {
            self.failures.push(format!("{case}: nothing is drawn, so the comparison shows nothing"));
        }
    }

    pub(crate) fn finish(self) {
        let n = self.failures.len();
        assert!(n == 0, "{n} of {} checks failed:\n{}", self.comparisons, self.failures.join("\n"));
    }
}

/// Renders one volume every way the promise covers and records in `diffs` each image that is not
/// the same bits as the reference (SIMD on, skipping on, 2 threads, tiled): SIMD off, skipping off,
/// both off, `voxray_cpu::render` with 1, 2, 3 or all threads (in turn from case to case: tiles do
/// not depend on the thread count), and the serial scheduler (one `render_pixel` per pixel, no
/// interleaved rays). Returns the reference.
pub(crate) fn render_every_way(
    diffs: &mut Diffs,
    case: &str,
    volume: &Volume<'_>,
    property: &VolumeProperty,
    base: &RenderSettings,
) -> Pixels {
    let w = base.width;
    let reference = cpu2(volume, property, &paths(base, true, true));
    for (simd, skipping) in [(false, true), (true, false), (false, false)] {
        let image = cpu2(volume, property, &paths(base, simd, skipping));
        diffs.compare(&format!("{case} | simd={simd} skipping={skipping} threads=2"), w, &reference, &image);
    }
    let threads = [Some(1), Some(2), Some(3), None][diffs.cases % 4];
    diffs.cases += 1;
    let image = cpu(volume, property, &paths(base, true, true), threads);
    diffs.compare(&format!("{case} | simd=true skipping=true threads={threads:?}"), w, &reference, &image);
    let serial = render_serial(volume, property, &paths(base, true, true)).expect("render");
    diffs.compare(&format!("{case} | simd=true skipping=true render_serial"), w, &reference, &serial);
    reference
}

// ---------------------------------------------------------------------------------------------
// Tests

/// The whole matrix: 8 voxel types x 6 blend modes x linear/nearest x both classification orders
/// x shading x gradient opacity (see [`matrix_properties`]), through an oblique perspective
/// camera and an axis-aligned parallel one, on a non-cubic volume whose sides are not multiples
/// of the 8-voxel block, into an image whose sides are not multiples of the 16-pixel tile.
#[test]
fn simd_on_off_skip_on_off_threads_serial_are_bit_identical() {
    let dims = [23, 19, 17];
    let unit = unit_field(dims, 7);
    let mut grid = Grid::new(dims);
    grid.spacing = [1.0, 0.8, 1.25];
    grid.origin = [-3.0, 2.0, 1.0];
    let size = (31, 25);
    let bounds = grid.world_bounds();
    let cameras = [
        ("oblique perspective", oblique_camera(bounds, size.0 as f64 / size.1 as f64), Some(0.7)),
        ("parallel down -z", down_camera(bounds), None),
    ];
    let mut diffs = Diffs::default();
    for kind in KINDS {
        let span = value_span(kind);
        let voxels = Voxels::new(kind, &stretch(kind, &unit, span));
        let volume = Volume::new(grid.clone(), voxels.slice()).expect("volume");
        // Skipping has blocks to jump over, and blocks to draw.
        let lut = ScalarLut::new(&ramp_property(span, &THRESHOLD).classifier, volume.range, 1.0).expect("lut");
        let blocks = voxray_core::with_voxels!(volume.data, d => MinMaxGrid::build(d, dims));
        let hidden = blocks.ranges.iter().filter(|r| !lut.any_visible(r[0], r[1])).count();
        assert!(
            hidden > 0 && hidden < blocks.ranges.len(),
            "{kind:?}: {hidden} of {} blocks are transparent",
            blocks.ranges.len()
        );
        for (camera_name, camera, step) in &cameras {
            let base = settings(camera, size, *step);
            for (name, property) in matrix_properties(span) {
                let case = format!("{kind:?} {camera_name} {name}");
                let reference = render_every_way(&mut diffs, &case, &volume, &property, &base);
                diffs.expect_drawn(&case, &reference);
            }
        }
    }
    diffs.finish();
}

/// The AVX2 gathers of the narrow types read the 4 bytes that end at an element (that start at
/// it, for the first elements). Volumes whose only visible voxels are the first five, or the
/// last five, of the buffer, alternating between the type's extremes, held against an
/// inaccessible page so that a read outside the buffer faults: SIMD on equals off, and the
/// voxels at the buffer's ends are what is drawn (everything else is transparent).
#[test]
fn simd_reads_voxels_at_the_start_and_end_of_the_buffer_exactly() {
    in_child_process("simd_reads_voxels_at_the_start_and_end_of_the_buffer_exactly", || {
        let dims = [11, 10, 9];
        let n = dims.iter().product::<usize>();
        let size = (33, 29);
        let grid = Grid::new(dims);
        // From the (+, +, +) side the corners (0, 0, 0) and (n - 1)^3 and their edges lie inside
        // the image, so the rays through them are long and most of their samples are batched.
        let camera = oblique_camera(grid.world_bounds(), size.0 as f64 / size.1 as f64);
        let base = settings(&camera, size, Some(0.3));
        let mut diffs = Diffs::default();
        for kind in KINDS {
            let (lo, hi) = extremes(kind);
            let (a, b) = if lo < 0.0 { (lo, hi) } else { (hi, (0.75 * hi).round()) };
            let classifier = extremes_classifier(kind);
            for (where_, first) in [("first", true), ("last", false)] {
                let mut values = vec![0.0; n];
                for e in 0..5 {
                    values[if first { e } else { n - 1 - e }] = if e % 2 == 0 { a } else { b };
                }
                let voxels = Voxels::new(kind, &values);
                for fence in [Fence::Start, Fence::End] {
                    let fenced = Fenced::new(&voxels, fence);
                    let volume = Volume::new(grid.clone(), fenced.slice()).expect("volume");
                    for (blend, order, shading) in [
                        (BlendMode::Composite, ClassifyOrder::InterpolateFirst, false),
                        (BlendMode::Composite, ClassifyOrder::ClassifyFirst, true),
                        (BlendMode::MaximumIntensity, ClassifyOrder::InterpolateFirst, false),
                        (BlendMode::MinimumIntensity, ClassifyOrder::InterpolateFirst, false),
                    ] {
                        let mut property = VolumeProperty::new(classifier.clone());
                        (property.blend, property.classify_order, property.shading.enabled) = (blend, order, shading);
                        let case =
                            format!("{kind:?} {where_} 5 voxels, fence at the {fence:?}, {blend:?} {order:?} shading={shading}");
                        eprintln!("rendering {case}");
                        let reference = render_every_way(&mut diffs, &case, &volume, &property, &base);
                        if blend == BlendMode::Composite {
                            diffs.expect_drawn(&case, &reference);
                        }
                    }
                }
            }
        }
        diffs.finish();
    });
}

/// A camera in the plane `index[flat] = 0` of a volume one voxel thick along `flat`, looking at
/// its centre from an oblique direction (perspective) or along the next axis (parallel). The
/// image has an odd height, so the middle row's rays lie exactly in the plane: only they meet it.
fn in_plane_camera(bounds: [f64; 6], flat: usize, parallel: bool, aspect: f64) -> Camera {
    let (a, b) = ((flat + 1) % 3, (flat + 2) % 3);
    let c = centre(bounds);
    let mut position = c;
    let extent = (bounds[2 * b + 1] - bounds[2 * b]).max(bounds[2 * a + 1] - bounds[2 * a]);
    let mut up = [0.0; 3];
    up[flat] = 1.0;
    if parallel {
        position[a] += 40.0;
    } else {
        position[a] += 2.0 * extent + 3.0;
        position[b] += 1.2 * extent + 2.0;
    }
    Camera {
        position,
        focal_point: c,
        view_up: up,
        view_angle_deg: 30.0,
        parallel_projection: parallel,
        parallel_scale: (0.5 * (bounds[2 * b + 1] - bounds[2 * b]) + 1.0) / aspect,
    }
}

/// A few properties for the small volumes: composite both ways, MIP and additive.
fn small_volume_properties(span: (f64, f64)) -> [(String, VolumeProperty); 4] {
    [
        (BlendMode::Composite, ClassifyOrder::InterpolateFirst, true),
        (BlendMode::Composite, ClassifyOrder::ClassifyFirst, false),
        (BlendMode::MaximumIntensity, ClassifyOrder::InterpolateFirst, false),
        (BlendMode::Additive, ClassifyOrder::InterpolateFirst, false),
    ]
    .map(|(blend, order, shading)| {
        let mut p = ramp_property(span, &THRESHOLD);
        (p.blend, p.classify_order, p.shading.enabled) = (blend, order, shading);
        (format!("{blend:?} {order:?} shading={shading}"), p)
    })
}

/// Volumes one voxel thick ([n, m, 1] and its turns), fenced, seen edge-on (only rays in their
/// plane meet them), and a single voxel, whose point bounds have no extent, so that nothing is
/// drawn: SIMD on equals off.
#[test]
fn simd_handles_flat_and_single_voxel_volumes() {
    in_child_process("simd_handles_flat_and_single_voxel_volumes", || {
        let mut diffs = Diffs::default();
        let size = (33, 9);
        for kind in KINDS {
            let span = value_span(kind);
            for (dims, flat) in [([13, 11, 1], 2), ([1, 12, 9], 0), ([10, 1, 8], 1)] {
                let voxels = Voxels::new(kind, &stretch(kind, &unit_field(dims, 3), span));
                let grid = Grid::new(dims);
                for fence in [Fence::Start, Fence::End] {
                    let fenced = Fenced::new(&voxels, fence);
                    let volume = Volume::new(grid.clone(), fenced.slice()).expect("volume");
                    for parallel in [false, true] {
                        let camera = in_plane_camera(grid.world_bounds(), flat, parallel, size.0 as f64 / size.1 as f64);
                        let base = settings(&camera, size, Some(0.3));
                        for (name, property) in small_volume_properties(span) {
                            let case = format!("{kind:?} {dims:?} fence at the {fence:?} parallel={parallel} {name}");
                            eprintln!("rendering {case}");
                            let reference = render_every_way(&mut diffs, &case, &volume, &property, &base);
                            diffs.expect_drawn(&format!("{case}, middle row"), &reference[4 * size.0..5 * size.0]);
                        }
                    }
                }
            }
            let voxels = Voxels::new(kind, &stretch(kind, &[1.0], span));
            let fenced = Fenced::new(&voxels, Fence::End);
            let volume = Volume::new(Grid::new([1, 1, 1]), fenced.slice()).expect("volume");
            let along_z = Camera { position: [0.0, 0.0, 20.0], parallel_projection: true, ..Camera::default() };
            for camera in [along_z, oblique_camera(volume.grid.world_bounds(), 1.0)] {
                for (name, property) in small_volume_properties(span) {
                    let case = format!("{kind:?} single voxel {name}");
                    eprintln!("rendering {case}");
                    let reference =
                        render_every_way(&mut diffs, &case, &volume, &property, &settings(&camera, (3, 3), Some(0.05)));
                    assert!(reference.iter().all(|p| *p == [0.0; 4]), "{case}: a point has no extent to draw: {reference:?}");
                }
            }
        }
        diffs.finish();
    });
}

/// Lines of 2 to 4 voxels along each axis, fenced, seen end-on through a one-pixel image with
/// many samples (so that they are batched): the 8-bit gathers read a 4-byte word, more than a
/// buffer of 2 or 3 voxels holds. SIMD on equals off, and nothing is read outside the buffer.
#[test]
fn simd_gathers_stay_inside_buffers_shorter_than_a_word() {
    in_child_process("simd_gathers_stay_inside_buffers_shorter_than_a_word", || {
        let mut diffs = Diffs::default();
        for kind in KINDS {
            let span = value_span(kind);
            for dims in [[2, 1, 1], [3, 1, 1], [4, 1, 1], [1, 3, 1], [1, 1, 2]] {
                let axis = dims.iter().position(|&d| d > 1).expect("a line");
                let voxels = Voxels::new(kind, &stretch(kind, &[0.9, 0.4, 1.0, 0.7][..dims[axis]], span));
                let mut position = [0.0; 3];
                position[axis] = 20.0;
                let camera = Camera {
                    position,
                    focal_point: [0.0; 3],
                    view_up: if axis == 1 { [0.0, 0.0, 1.0] } else { [0.0, 1.0, 0.0] },
                    view_angle_deg: 30.0,
                    parallel_projection: true,
                    parallel_scale: 1.0,
                };
                let base = settings(&camera, (1, 1), Some(0.05));
                for fence in [Fence::Start, Fence::End] {
                    let fenced = Fenced::new(&voxels, fence);
                    let volume = Volume::new(Grid::new(dims), fenced.slice()).expect("volume");
                    for (name, property) in small_volume_properties(span) {
                        let case = format!("{kind:?} line {dims:?} fence at the {fence:?} {name}");
                        eprintln!("rendering {case}");
                        let reference = render_every_way(&mut diffs, &case, &volume, &property, &base);
                        diffs.expect_drawn(&case, &reference);
                    }
                }
            }
        }
        diffs.finish();
    });
}

/// A label field of ids `ids` = [visible, hidden (opacity 0), visible, not in the table]: seeded
/// ellipsoidal regions over background 0, and seeded single-voxel specks of every id.
fn label_field(dims: [usize; 3], ids: [f64; 4]) -> Vec<f64> {
    const REGIONS: [([f64; 3], f64); 4] =
        [([0.3, 0.3, 0.3], 4.5), ([0.65, 0.35, 0.6], 3.5), ([0.4, 0.7, 0.7], 4.0), ([0.75, 0.75, 0.25], 3.0)];
    let mut rng = Lcg(99);
    let mut out = Vec::with_capacity(dims.iter().product());
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let p = [i as f64, j as f64, k as f64];
                let inside = REGIONS
                    .iter()
                    .position(|(c, r)| (0..3).map(|a| (p[a] - c[a] * (dims[a] - 1) as f64).powi(2)).sum::<f64>() < r * r);
                let speck = rng.unit() < 0.02;
                let pick = (rng.unit() * 4.0) as usize;
                out.push(match inside {
                    Some(r) => ids[r],
                    None if speck => ids[pick],
                    None => 0.0,
                });
            }
        }
    }
    out
}

/// Label fields (classify-first, the labels' default, and nearest and smooth labels): visible
/// labels, a label hidden by opacity 0, the background hidden, an id missing from the table
/// (hashed colour or hidden), with and without shading and gradient opacity, for every voxel
/// type (negative ids for the signed ones): the same bits with SIMD on and off.
#[test]
fn label_fields_are_bit_identical_with_simd_on_and_off() {
    let dims = [21, 18, 15];
    let grid = Grid::new(dims);
    let size = (31, 27);
    let bounds = grid.world_bounds();
    let cameras = [oblique_camera(bounds, size.0 as f64 / size.1 as f64), down_camera(bounds)];
    let mut diffs = Diffs::default();
    for kind in KINDS {
        let signed = !matches!(kind, VoxelKind::U8 | VoxelKind::U16 | VoxelKind::U32);
        let visible: i64 = if signed { -3 } else { 3 };
        let ids = [1.0, 2.0, visible as f64, 5.0];
        let voxels = Voxels::new(kind, &label_field(dims, ids));
        let volume = Volume::new(grid.clone(), voxels.slice()).expect("volume");
        // Ids missing from the table get a hashed colour for the unsigned types, nothing for the
        // others.
        let missing = if signed { MissingLabel::Hidden } else { MissingLabel::HashedColor { opacity: 0.45 } };
        let table = LabelTable::new(
            vec![(0, [0.0; 4]), (1, [0.9, 0.2, 0.1, 0.5]), (2, [0.2, 0.9, 0.2, 0.0]), (visible, [0.1, 0.3, 0.9, 0.8])],
            missing,
        )
        .expect("valid");
        for interpolation in [Interpolation::Linear, Interpolation::Nearest, Interpolation::SmoothLabels] {
            for (shading, gradient) in [(false, false), (true, false), (true, true)] {
                let mut property = VolumeProperty::new(Classifier::Labels(table.clone()));
                property.classify_order = ClassifyOrder::ClassifyFirst;
                property.interpolation = interpolation;
                property.shading.enabled = shading;
                property.gradient_opacity = gradient.then(|| gradient_opacity((0.0, 5.0)));
                for (c, camera) in cameras.iter().enumerate() {
                    let options = format!("shading={shading} gradient_opacity={gradient} camera {c}");
                    let case = format!("{kind:?} labels, missing {missing:?}, {interpolation:?} {options}");
                    let reference = render_every_way(&mut diffs, &case, &volume, &property, &settings(camera, size, Some(0.6)));
                    diffs.expect_drawn(&case, &reference);
                }
            }
        }
    }
    diffs.finish();
}

/// Sets the voxels of the box `lo..=hi` to `value`.
fn fill(values: &mut [u8], dims: [usize; 3], lo: [usize; 3], hi: [usize; 3], value: u8) {
    for k in lo[2]..=hi[2] {
        for j in lo[1]..=hi[1] {
            for i in lo[0]..=hi[0] {
                values[linear_index(dims, i, j, k)] = value;
            }
        }
    }
}

/// The block ranges are kept with the volume (as the Python bindings keep them) and reused for
/// every transfer function; which blocks are visible, and the box of visible blocks, must come
/// from the current one. Transfer function A shows only a far corner (value 200), so a region of
/// value 50 lies outside A's box of visible blocks; B shows the region too. Rendering A, then B,
/// then A with the same `Volume`: B draws the region, and every image is the one rendered with
/// fresh block ranges, without skipping and without SIMD.
#[test]
fn shared_block_ranges_follow_the_transfer_function_with_simd() {
    let dims = [40, 36, 33];
    let (region_lo, region_hi) = ([3, 3, 3], [10, 10, 10]);
    let mut values = vec![0u8; dims.iter().product()];
    fill(&mut values, dims, region_lo, region_hi, 50);
    fill(&mut values, dims, [30, 27, 24], [37, 34, 31], 200);
    let grid = Grid::new(dims);
    let shared = Volume::new(grid.clone(), VoxelSlice::U8(&values)).expect("volume");
    let minmax = Arc::new(MinMaxGrid::build(&values, dims));
    let cache = SkipCache::with_grid(minmax.clone());
    // Renders of `shared` go through a one-layer scene that hands the renderer the kept cache.
    let layer = |property: &VolumeProperty| Layer { skip: Some(&cache), ..Layer::new(shared.clone(), property.clone()) };
    let shared_cpu = |property: &VolumeProperty, settings: &RenderSettings| {
        voxray_cpu::render_scene(&[layer(property)], settings, &SceneOptions::default(), Some(2)).expect("render").rgba
    };
    let fresh = Volume::new(grid.clone(), VoxelSlice::U8(&values)).expect("volume");
    let classifier = |opacity: &[(f64, f64)]| Classifier::Continuous {
        color: Piecewise::new(
            "color",
            vec![Node::linear(0.0, [0.2, 0.4, 1.0]), Node::linear(255.0, [1.0, 0.6, 0.2])],
            (0.0, 1.0),
        )
        .expect("valid"),
        opacity: Piecewise::new("opacity", opacity.iter().map(|&(x, a)| Node::linear(x, [a])).collect(), (0.0, 1.0))
            .expect("valid"),
    };
    let tf_a = classifier(&[(0.0, 0.0), (100.0, 0.0), (200.0, 0.7), (255.0, 0.7)]);
    let tf_b = classifier(&[(0.0, 0.0), (30.0, 0.0), (50.0, 0.5), (70.0, 0.0), (100.0, 0.0), (200.0, 0.7), (255.0, 0.7)]);
    // The region is outside the box of the blocks A may draw, so the walk under A stops short of it.
    let lut_a = ScalarLut::new(&tf_a, shared.range, 1.0).expect("lut");
    let visible_a: Vec<bool> = minmax.ranges.iter().map(|r| lut_a.any_visible(r[0], r[1])).collect();
    let [box_lo, box_hi] = minmax.bounds_of(&visible_a);
    assert!(
        (0..3).any(|a| region_hi[a] as f64 + 1.0 < box_lo[a] || region_lo[a] as f64 - 1.0 > box_hi[a]),
        "A's visible box {box_lo:?}..{box_hi:?} must leave out the region"
    );

    let size = (43, 39);
    let bounds = grid.world_bounds();
    let down = down_camera(bounds);
    // The pixels whose rays run through the middle of the region.
    let rays = RayGenerator::new(&down, size.0, size.1).expect("rays");
    let over_region: Vec<usize> = (0..size.0 * size.1)
        .filter(|&n| {
            let (origin, _) = rays.ray(n % size.0, n / size.0);
            (0..2).all(|a| origin[a] > region_lo[a] as f64 + 1.5 && origin[a] < region_hi[a] as f64 - 1.5)
        })
        .collect();
    assert!(over_region.len() >= 9, "{} pixels over the region", over_region.len());

    let mut diffs = Diffs::default();
    for (blend, order) in [
        (BlendMode::Composite, ClassifyOrder::InterpolateFirst),
        (BlendMode::Composite, ClassifyOrder::ClassifyFirst),
        (BlendMode::Additive, ClassifyOrder::InterpolateFirst),
    ] {
        let property = |classifier: &Classifier| {
            let mut p = VolumeProperty::new(classifier.clone());
            (p.blend, p.classify_order) = (blend, order);
            p
        };
        let (a, b) = (property(&tf_a), property(&tf_b));
        // What a pixel over the region shows: composite's opacity, additive's grey (its alpha is 1
        // on every ray that meets the volume).
        let drawn = |p: [f32; 4]| if blend == BlendMode::Additive { p[0] } else { p[3] };
        for (camera_name, camera) in [("parallel down -z", down.clone()), ("oblique", oblique_camera(bounds, 43.0 / 39.0))] {
            let base = settings(&camera, size, None);
            let case = |what: &str| format!("{blend:?} {order:?} {camera_name}: {what}");
            let first_a = shared_cpu(&a, &base);
            let image_b = shared_cpu(&b, &base);
            let again_a = shared_cpu(&a, &base);
            diffs.expect_drawn(&case("A"), &first_a);
            diffs.compare(&case("A after B vs A before B"), size.0, &first_a, &again_a);
            diffs.compare(&case("A, fresh block ranges"), size.0, &first_a, &cpu(&fresh, &a, &base, Some(2)));
            for (simd, skipping) in [(true, true), (false, true), (true, false), (false, false)] {
                let what = format!("B with shared block ranges vs fresh ones, simd={simd} skipping={skipping}");
                diffs.compare(&case(&what), size.0, &image_b, &cpu(&fresh, &b, &paths(&base, simd, skipping), Some(2)));
            }
            let serial = render_scene_serial(&[layer(&b)], &paths(&base, false, true), &SceneOptions::default()).expect("render");
            diffs.compare(&case("B, render_serial with simd off"), size.0, &image_b, &serial);
            if camera_name.starts_with("parallel") {
                for &n in &over_region {
                    let (x, y) = (n % size.0, n / size.0);
                    assert_eq!(drawn(first_a[n]), 0.0, "{}: A draws the region at ({x}, {y})", case("A"));
                    assert!(drawn(image_b[n]) > 0.0, "{}: B leaves the region out at ({x}, {y}): {:?}", case("B"), image_b[n]);
                }
            }
        }
    }
    diffs.finish();
}

/// Two overlapping layers of different types on different grids (one turned and non-uniformly
/// spaced), composite (interpolate- and classify-first), composite with an isosurface layer,
/// and MIP, with both overlap rules: the same bits with SIMD on and off, with skipping on and
/// off, serial and tiled.
#[test]
fn overlapping_scene_layers_are_bit_identical_with_simd_on_and_off() {
    let (dims_a, dims_b) = ([23, 19, 17], [17, 21, 15]);
    let (kind_a, kind_b) = (VoxelKind::U16, VoxelKind::I8);
    let (span_a, span_b) = (value_span(kind_a), value_span(kind_b));
    let voxels_a = Voxels::new(kind_a, &stretch(kind_a, &unit_field(dims_a, 11), span_a));
    let voxels_b = Voxels::new(kind_b, &stretch(kind_b, &unit_field(dims_b, 12), span_b));
    let volume_a = Volume::new(Grid::new(dims_a), voxels_a.slice()).expect("a");
    let mut grid_b = Grid::new(dims_b);
    grid_b.spacing = [0.9, 1.1, 1.0];
    grid_b.origin = [7.0, 4.0, 3.0];
    let (c, s) = (20f64.to_radians().cos(), 20f64.to_radians().sin());
    grid_b.world_from_volume = [[c, -s, 0.0, 0.0], [s, c, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]];
    let volume_b = Volume::new(grid_b, voxels_b.slice()).expect("b");
    fn layer<'a>(volume: &Volume<'a>, span: (f64, f64), blend: BlendMode, order: ClassifyOrder, shading: bool) -> Layer<'a> {
        let mut p = ramp_property(span, &THRESHOLD);
        (p.blend, p.classify_order, p.shading.enabled) = (blend, order, shading);
        Layer::new(volume.clone(), p)
    }
    let (ci, cf) = (ClassifyOrder::InterpolateFirst, ClassifyOrder::ClassifyFirst);
    let (composite, iso, mip) = (BlendMode::Composite, BlendMode::Isosurface, BlendMode::MaximumIntensity);
    let scenes = [
        ("composite", [layer(&volume_a, span_a, composite, ci, false), layer(&volume_b, span_b, composite, cf, true)]),
        ("composite + isosurface", [layer(&volume_a, span_a, composite, ci, true), layer(&volume_b, span_b, iso, ci, true)]),
        ("mip", [layer(&volume_a, span_a, mip, ci, false), layer(&volume_b, span_b, mip, ci, false)]),
    ];
    let size = (39, 33);
    let mut diffs = Diffs::default();
    for (name, layers) in &scenes {
        let bounds = scene_bounds(layers).expect("bounds");
        for (camera_name, camera) in [("oblique", oblique_camera(bounds, 39.0 / 33.0)), ("parallel down -z", down_camera(bounds))]
        {
            for overlap in [Overlap::Mix, Overlap::Over] {
                let options = SceneOptions { overlap, ..Default::default() };
                let base = settings(&camera, size, Some(0.75));
                let case = format!("scene {name} {camera_name} {overlap:?}");
                let scene =
                    |s: &RenderSettings, threads| voxray_cpu::render_scene(layers, s, &options, threads).expect("render").rgba;
                let reference = scene(&paths(&base, true, true), Some(2));
                diffs.expect_drawn(&case, &reference);
                for (simd, skipping) in [(false, true), (true, false), (false, false)] {
                    let what = format!("{case} | simd={simd} skipping={skipping}");
                    diffs.compare(&what, size.0, &reference, &scene(&paths(&base, simd, skipping), Some(2)));
                }
                diffs.compare(&format!("{case} | threads=None"), size.0, &reference, &scene(&base, None));
                for simd in [true, false] {
                    let serial = render_scene_serial(layers, &paths(&base, simd, true), &options).expect("render");
                    diffs.compare(&format!("{case} | simd={simd} render_scene_serial"), size.0, &reference, &serial);
                }
            }
        }
    }
    diffs.finish();
}

/// Composite rays start and stop their walk where the drawn blocks' projection says they may be
/// in one (`voxray_core::skip::StartDepth`), and rays that see none are not cast. That is exact:
/// skipping off (which casts every ray over the whole volume) gives the same bits, through
/// cameras near and far, wide and narrow, perspective and parallel, looking at a rotated,
/// sheared, anisotropic volume that the image border cuts, and from inside the volume (where
/// the bound is not used). A block of the image whose corner is not on the 4-pixel ray groups
/// is the same bits as its pixels one by one. (Checked to fail when the bound leaves out the
/// drawn blocks whose hidden neighbour is above them.)
#[test]
fn start_depth_leaves_every_pixel_unchanged() {
    // The sparse field, plus a large solid ball (drawn blocks with drawn neighbours all round,
    // which the bound must see past to the ball's surface).
    let dims = [61, 54, 47];
    let mut unit = unit_field(dims, 11);
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let r2 = (i as f64 - 33.0).powi(2) + (j as f64 - 25.0).powi(2) + (k as f64 - 24.0).powi(2);
                if r2 < 18.0f64.powi(2) {
                    let v = &mut unit[linear_index(dims, i, j, k)];
                    *v = v.max(0.45 + 0.1 * (i % 3) as f64);
                }
            }
        }
    }
    let mut grid = Grid::new(dims);
    grid.spacing = [0.9, 1.2, 1.05];
    grid.origin = [5.0, -4.0, 2.0];
    let (c, s) = (0.8f64, 0.6f64);
    grid.direction = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
    grid.world_from_volume = [[1.0, 0.15, 0.0, 3.0], [0.0, 1.0, 0.1, 0.0], [0.0, 0.0, 1.0, -2.0], [0.0, 0.0, 0.0, 1.0]];
    let size = (53, 41);
    let aspect = size.0 as f64 / size.1 as f64;
    let bounds = grid.world_bounds();
    let span = value_span(VoxelKind::F32);
    let voxels = Voxels::new(VoxelKind::F32, &stretch(VoxelKind::F32, &unit, span));
    let volume = Volume::new(grid.clone(), voxels.slice()).expect("volume");
    let camera = |azimuth: f64, elevation: f64, dolly: f64, angle: f64, parallel: bool, pan: f64| {
        let mut c = Camera { view_angle_deg: angle, parallel_projection: parallel, ..Camera::default() };
        c.reset(bounds, aspect).expect("reset");
        c.azimuth(azimuth).expect("azimuth");
        c.elevation_orthogonal(elevation).expect("elevation");
        c.dolly(dolly).expect("dolly");
        // Slide the camera sideways so the image border cuts the volume.
        let right = c.frame().expect("frame").right;
        for a in 0..3 {
            c.position[a] += pan * right[a];
            c.focal_point[a] += pan * right[a];
        }
        c
    };
    let cameras = [
        ("oblique", camera(35.0, 25.0, 1.0, 30.0, false, 0.0)),
        ("near and wide", camera(160.0, -40.0, 2.6, 80.0, false, 0.0)),
        ("cut by the border", camera(250.0, 10.0, 1.6, 30.0, false, 18.0)),
        ("inside", camera(70.0, 15.0, 12.0, 60.0, false, 0.0)),
        ("parallel", camera(300.0, 60.0, 1.0, 30.0, true, 0.0)),
        ("parallel, cut", camera(20.0, -75.0, 1.0, 30.0, true, -15.0)),
    ];
    let mut properties = Vec::new();
    for shade in [false, true] {
        for order in [ClassifyOrder::InterpolateFirst, ClassifyOrder::ClassifyFirst] {
            let mut p = ramp_property(span, &THRESHOLD);
            p.shading.enabled = shade;
            p.classify_order = order;
            properties.push((format!("shade {shade} {order:?}"), p));
        }
    }
    let mut diffs = Diffs::default();
    for (camera_name, camera) in &cameras {
        let base = settings(camera, size, Some(0.8));
        for (name, property) in &properties {
            let case = format!("{camera_name} {name}");
            let reference = render_every_way(&mut diffs, &case, &volume, property, &base);
            diffs.expect_drawn(&case, &reference);
            // A block off the ray-group grid, against its pixels one by one.
            let (x0, y0, x1, y1) = (3, 5, 50, 38);
            let (block, pixels) = voxray_core::render::with_pixel_renderer(&volume, property, &base, |r| {
                let mut out = Vec::new();
                r.render_block(x0, y0, x1, y1, &mut out);
                let pixels: Pixels =
                    (y0..y1).flat_map(|y| (x0..x1).map(move |x| (x, y))).map(|(x, y)| r.render_pixel(x, y)).collect();
                (out, pixels)
            })
            .expect("render");
            diffs.compare(&format!("{case} | render_block({x0}, {y0}, {x1}, {y1})"), x1 - x0, &pixels, &block);
        }
    }
    diffs.finish();
}
