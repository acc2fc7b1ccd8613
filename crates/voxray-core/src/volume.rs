//! The volume model: a 3D grid of scalars kept in its own type, and its placement in the world.
//!
//! # Conventions (stated once, used everywhere)
//! - Voxel `(i, j, k)` is a *point sample* at index coordinates `(i, j, k)`, as in VTK and ITK. The
//!   volume's extent in index space is `[0, n_i - 1] × [0, n_j - 1] × [0, n_k - 1]` (point bounds);
//!   nothing is drawn in the half voxel outside it (VTK's GPU mapper does the same).
//! - Memory order: `i` (x) fastest, then `j`, then `k`; a numpy array of shape `(n_k, n_j, n_i)` in C
//!   order, which is what SimpleITK's `GetArrayFromImage` returns.
//! - `world_from_index = world_from_volume · T(origin) · D · S(spacing)`, i.e.
//!   `p_world = world_from_volume · (origin + D · (spacing ⊙ ijk))`. `D` is the 3x3 direction matrix
//!   whose column `c` is the world direction of index axis `c` (ITK/SimpleITK/NIfTI-as-read-by-ITK).
//!   `world_from_volume` is the user's optional 4x4 (VTK's vtkVolume user matrix), identity by default.

use crate::error::{Error, Result};
use std::sync::Arc;

use crate::cell_bounds::{CellBounds, NearGrid, CELL_GROUP};
use crate::math::{self, Mat3, Mat4, Vec3};
use crate::simd;
use crate::skip::{DrawnGroups, MinMaxGrid};

/// The voxel types voxray renders without a cast copy.
pub trait Voxel: Copy + PartialOrd + Send + Sync + 'static {
    const NAME: &'static str;
    /// Which type this is, for the code that reads raw memory (the AVX2 gathers). Must name the
    /// implementing type itself; the trait is implemented here for the listed types only.
    const KIND: VoxelKind;
    fn to_f32(self) -> f32;
    fn to_f64(self) -> f64;
    /// Whether the value is finite (always true for integers).
    fn is_finite(self) -> bool {
        true
    }
}

/// The voxel types, as a value (see [`Voxel::KIND`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VoxelKind {
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
    F32,
    F64,
}

macro_rules! int_voxel {
    ($t:ty, $name:literal, $kind:ident) => {
        impl Voxel for $t {
            const NAME: &'static str = $name;
            const KIND: VoxelKind = VoxelKind::$kind;
            #[inline(always)]
            fn to_f32(self) -> f32 {
                self as f32
            }
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
        }
    };
}
int_voxel!(u8, "uint8", U8);
int_voxel!(i8, "int8", I8);
int_voxel!(u16, "uint16", U16);
int_voxel!(i16, "int16", I16);
int_voxel!(u32, "uint32", U32);
int_voxel!(i32, "int32", I32);

impl Voxel for f32 {
    const NAME: &'static str = "float32";
    const KIND: VoxelKind = VoxelKind::F32;
    #[inline(always)]
    fn to_f32(self) -> f32 {
        self
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self as f64
    }
    fn is_finite(self) -> bool {
        f32::is_finite(self)
    }
}
impl Voxel for f64 {
    const NAME: &'static str = "float64";
    const KIND: VoxelKind = VoxelKind::F64;
    #[inline(always)]
    fn to_f32(self) -> f32 {
        self as f32
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self
    }
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }
}

/// Borrowed voxel data in its native type. The renderer is generic over the element type; this enum
/// is how callers (the CPU crate, the bindings) hand over data without copying it.
#[derive(Clone, Copy, Debug)]
pub enum VoxelSlice<'a> {
    U8(&'a [u8]),
    I8(&'a [i8]),
    U16(&'a [u16]),
    I16(&'a [i16]),
    U32(&'a [u32]),
    I32(&'a [i32]),
    F32(&'a [f32]),
    F64(&'a [f64]),
}

/// Calls `$body` with `$data` bound to the typed slice inside a [`VoxelSlice`].
#[macro_export]
macro_rules! with_voxels {
    ($slice:expr, $data:ident => $body:expr) => {
        match $slice {
            $crate::volume::VoxelSlice::U8($data) => $body,
            $crate::volume::VoxelSlice::I8($data) => $body,
            $crate::volume::VoxelSlice::U16($data) => $body,
            $crate::volume::VoxelSlice::I16($data) => $body,
            $crate::volume::VoxelSlice::U32($data) => $body,
            $crate::volume::VoxelSlice::I32($data) => $body,
            $crate::volume::VoxelSlice::F32($data) => $body,
            $crate::volume::VoxelSlice::F64($data) => $body,
        }
    };
}

impl VoxelSlice<'_> {
    pub fn len(&self) -> usize {
        with_voxels!(*self, d => d.len())
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Largest number of voxels along one axis (index coordinates stay exact in f32 arithmetic far
/// beyond any real volume, and fit an i32).
pub const MAX_AXIS_VOXELS: usize = 1 << 24;

/// Where a grid of voxels sits in the world. See the module docs for the conventions.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    /// Number of points along (i, j, k).
    pub dims: [usize; 3],
    /// Distance between neighbouring points along each index axis, in world units before
    /// `world_from_volume`.
    pub spacing: Vec3,
    /// World position of voxel (0, 0, 0) before `world_from_volume`.
    pub origin: Vec3,
    /// Column `c` is the unit world direction of index axis `c`.
    pub direction: Mat3,
    /// The user's affine transform on top of the image geometry (identity by default).
    pub world_from_volume: Mat4,
}

impl Grid {
    pub fn new(dims: [usize; 3]) -> Self {
        Grid {
            dims,
            spacing: [1.0; 3],
            origin: [0.0; 3],
            direction: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            world_from_volume: math::IDENTITY4,
        }
    }

    pub fn voxel_count(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// Checks that the grid is well formed and the transform invertible.
    pub fn validate(&self) -> Result<()> {
        for (axis, &n) in self.dims.iter().enumerate() {
            if n == 0 {
                return Err(Error::Volume(format!("axis {axis} has size 0 (dims {:?})", self.dims)));
            }
        }
        if let Some(axis) = self.dims.iter().position(|&n| n > MAX_AXIS_VOXELS) {
            return Err(Error::Volume(format!(
                "axis {axis} has {} voxels; at most {MAX_AXIS_VOXELS} per axis are supported",
                self.dims[axis]
            )));
        }
        if self.dims.iter().try_fold(1usize, |acc, &n| acc.checked_mul(n)).is_none() {
            return Err(Error::Volume(format!("dims {:?} overflow the address space", self.dims)));
        }
        for (axis, &s) in self.spacing.iter().enumerate() {
            if !(s.is_finite() && s > 0.0) {
                return Err(Error::Volume(format!("spacing[{axis}] = {s}; spacing must be finite and > 0")));
            }
        }
        if self.origin.iter().any(|v| !v.is_finite()) {
            return Err(Error::Volume(format!("origin {:?} is not finite", self.origin)));
        }
        if self.direction.iter().flatten().any(|v| !v.is_finite()) {
            return Err(Error::Volume("direction matrix has non-finite entries".into()));
        }
        if math::det3(&self.direction).abs() < 1e-6 {
            return Err(Error::Volume(format!("direction matrix {:?} is singular", self.direction)));
        }
        if self.world_from_volume.iter().flatten().any(|v| !v.is_finite()) {
            return Err(Error::Volume("world_from_volume has non-finite entries".into()));
        }
        if !math::is_affine(&self.world_from_volume) {
            return Err(Error::Volume(format!(
                "world_from_volume must be affine (last row 0 0 0 1), got {:?}",
                self.world_from_volume[3]
            )));
        }
        if math::inverse_affine(&self.world_from_volume).is_none() {
            return Err(Error::Volume("world_from_volume is singular".into()));
        }
        Ok(())
    }

    /// `volume_from_index = T(origin) · D · S(spacing)` (the image geometry alone).
    pub fn volume_from_index(&self) -> Mat4 {
        let mut m = math::IDENTITY4;
        for r in 0..3 {
            for c in 0..3 {
                m[r][c] = self.direction[r][c] * self.spacing[c];
            }
            m[r][3] = self.origin[r];
        }
        m
    }

    /// The one mapping from continuous voxel index `(i, j, k)` to world coordinates.
    pub fn world_from_index(&self) -> Mat4 {
        math::mat4_mul(&self.world_from_volume, &self.volume_from_index())
    }

    /// `None` when the grid is degenerate (use [`Grid::validate`] first for a reason).
    pub fn index_from_world(&self) -> Option<Mat4> {
        math::inverse_affine(&self.world_from_index())
    }

    /// World length of one index step along each axis (spacing scaled by `world_from_volume`).
    pub fn world_spacing(&self) -> Vec3 {
        let m = self.world_from_index();
        let mut out = [0.0; 3];
        for (c, o) in out.iter_mut().enumerate() {
            *o = math::norm([m[0][c], m[1][c], m[2][c]]);
        }
        out
    }

    /// Axis-aligned world bounds `[xmin, xmax, ymin, ymax, zmin, zmax]` of the point bounds (the
    /// 8 corners transformed), as `vtkImageData::GetBounds` gives them.
    pub fn world_bounds(&self) -> [f64; 6] {
        let m = self.world_from_index();
        let mut b = [f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY];
        for corner in 0..8 {
            let ijk = [
                if corner & 1 != 0 { (self.dims[0] - 1) as f64 } else { 0.0 },
                if corner & 2 != 0 { (self.dims[1] - 1) as f64 } else { 0.0 },
                if corner & 4 != 0 { (self.dims[2] - 1) as f64 } else { 0.0 },
            ];
            let p = math::transform_point(&m, ijk);
            for a in 0..3 {
                b[2 * a] = b[2 * a].min(p[a]);
                b[2 * a + 1] = b[2 * a + 1].max(p[a]);
            }
        }
        b
    }
}

/// How stored voxels map to the values that transfer functions, iso values and gradient-opacity
/// functions are written in: `value = slope · stored + intercept` (NIfTI's `scl_slope` and
/// `scl_inter`, DICOM's RescaleSlope and RescaleIntercept, `vtkNIFTIImageReader`'s
/// `GetRescaleSlope`).
///
/// A CT stored as bytes with a slope is rendered from its bytes (a quarter of the memory of the
/// decoded float32 array, and a quarter of the bytes each cell read brings in): the renderer never
/// decodes a voxel. It maps the user's values into stored units once per render instead (the
/// tables' domain, the iso values, the gradient magnitudes), which gives the decoded volume's image
/// up to the rounding of those few constants: trilinear interpolation commutes with an affine map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rescale {
    pub slope: f64,
    pub intercept: f64,
}

impl Rescale {
    /// `value = stored`.
    pub const IDENTITY: Rescale = Rescale { slope: 1.0, intercept: 0.0 };

    /// Finite, with a positive slope. A negative slope would turn every ordering the skipping
    /// relies on around (a block's largest stored value would hold its smallest value); a reader
    /// that meets one keeps the decoded values instead.
    pub fn validate(&self) -> Result<()> {
        if !(self.slope.is_finite() && self.slope > 0.0) {
            return Err(Error::Volume(format!("rescale slope = {}; it must be finite and > 0", self.slope)));
        }
        if !self.intercept.is_finite() {
            return Err(Error::Volume(format!("rescale intercept = {}; it must be finite", self.intercept)));
        }
        Ok(())
    }

    pub fn is_identity(&self) -> bool {
        *self == Rescale::IDENTITY
    }

    /// The value of a stored number.
    #[inline]
    pub fn value(&self, stored: f64) -> f64 {
        self.slope * stored + self.intercept
    }

    /// The stored number of a value (not rounded: thresholds and table domains move with it).
    #[inline]
    pub fn stored(&self, value: f64) -> f64 {
        (value - self.intercept) / self.slope
    }
}

impl Default for Rescale {
    fn default() -> Self {
        Rescale::IDENTITY
    }
}

/// A volume: a grid and its voxels, borrowed in their native type, with the finite value range.
#[derive(Clone, Debug)]
pub struct Volume<'a> {
    pub grid: Grid,
    pub data: VoxelSlice<'a>,
    /// `(min, max)` of the stored voxels (in stored units: see [`Volume::value_range`]).
    pub range: (f64, f64),
    /// What the stored voxels mean (identity unless the caller sets one with
    /// [`Volume::with_rescale`]).
    pub rescale: Rescale,
    /// Per-block value ranges for empty-space skipping, if the caller keeps them with the volume
    /// (the renderer builds them per frame otherwise).
    pub minmax: Option<Arc<MinMaxGrid>>,
}

impl<'a> Volume<'a> {
    /// Validates the grid and the data (length, finite values) and computes the value range.
    pub fn new(grid: Grid, data: VoxelSlice<'a>) -> Result<Self> {
        grid.validate()?;
        if data.len() != grid.voxel_count() {
            return Err(Error::Volume(format!(
                "{} voxels given for dims {:?} ({} expected)",
                data.len(),
                grid.dims,
                grid.voxel_count()
            )));
        }
        let range = with_voxels!(data, d => value_range(d, grid.dims))?;
        Ok(Volume { grid, data, range, rescale: Rescale::IDENTITY, minmax: None })
    }

    /// Builds a volume with a range computed earlier by [`value_range`] (no second pass).
    pub fn with_range(grid: Grid, data: VoxelSlice<'a>, range: (f64, f64)) -> Result<Self> {
        grid.validate()?;
        if data.len() != grid.voxel_count() {
            return Err(Error::Volume(format!("{} voxels given for dims {:?}", data.len(), grid.dims)));
        }
        Ok(Volume { grid, data, range, rescale: Rescale::IDENTITY, minmax: None })
    }
}

impl Volume<'_> {
    /// The same voxels read through `rescale` (validated).
    pub fn with_rescale(mut self, rescale: Rescale) -> Result<Self> {
        rescale.validate()?;
        self.rescale = rescale;
        Ok(self)
    }

    /// `(min, max)` of the voxel values, after the rescale.
    pub fn value_range(&self) -> (f64, f64) {
        (self.rescale.value(self.range.0), self.rescale.value(self.range.1))
    }
}

/// Min and max over all voxels; an error naming the first non-finite voxel's index.
pub fn value_range<T: Voxel>(data: &[T], dims: [usize; 3]) -> Result<(f64, f64)> {
    // One pass that vectorises finds whether any voxel is NaN or infinite (never, for integers:
    // the test compiles away); only then a second pass finds the first, for the message.
    let (lo, hi, all_finite) = min_max_finite(data);
    if !all_finite {
        let n = data.iter().position(|v| !v.is_finite()).expect("a non-finite voxel");
        let (i, j, k) = (n % dims[0], (n / dims[0]) % dims[1], n / (dims[0] * dims[1]));
        let bad = data.iter().filter(|v| !v.is_finite()).count();
        return Err(Error::Volume(format!(
            "{bad} voxel(s) are NaN or infinite, the first at index (i, j, k) = ({i}, {j}, {k}) with value {}; \
             replace them (e.g. numpy.nan_to_num) before rendering",
            data[n].to_f64()
        )));
    }
    Ok((lo.to_f64(), hi.to_f64()))
}

/// Lanes of running minima and maxima in [`min_max_finite`]: LLVM keeps a min/max reduction into one accumulator
/// scalar (for floats, since it may not reorder the compares; for integers, behind the generic
/// compare), but vectorises independent lanes, one vector min and max per chunk.
const MIN_MAX_LANES: usize = 32;

/// `x` if it is below `m`, else `m`: the per-lane step of the folds here (a select, which
/// vectorises to one min instruction).
#[inline(always)]
fn lower<T: Voxel>(m: T, x: T) -> T {
    if x < m {
        x
    } else {
        m
    }
}

/// `x` if it is above `m`, else `m` (see [`lower`]).
#[inline(always)]
fn higher<T: Voxel>(m: T, x: T) -> T {
    if x > m {
        x
    } else {
        m
    }
}

/// Folds `lo_in` into `lo` and `hi_in` into `hi`, element by element.
#[inline]
fn fold_planes<T: Voxel>(lo: &mut [T], hi: &mut [T], lo_in: &[T], hi_in: &[T]) {
    for (l, &x) in lo.iter_mut().zip(lo_in) {
        *l = lower(*l, x);
    }
    for (h, &x) in hi.iter_mut().zip(hi_in) {
        *h = higher(*h, x);
    }
}

/// The minimum and maximum of the voxels of every window of a grid of `windows` windows, one
/// layer along k at a time: `visit(wk, lo, hi)` gets layer `wk`'s extremes, `[wj][wi]`, in the
/// voxels' own type. `window(axis, w)` is the voxels window `w` spans along `axis` (they may
/// overlap, and are clamped to the volume by the caller), at most `W` along i; a layer with `wanted(wk)` false is
/// passed over unread. The skip grid's blocks and the MIP bounds' cell groups are both such
/// windows.
///
/// A layer's voxel planes are folded element by element into one plane, then each window row's
/// rows of it into one row, then each window's stretch of that row. The first two folds run
/// along contiguous memory in independent lanes, so they vectorise (a volume's first frame waits
/// on this pass; a fold per window, reading strided stretches, does not), and the temporaries
/// are one plane.
pub fn fold_windows<T: Voxel, const W: usize>(
    data: &[T],
    dims: [usize; 3],
    windows: [usize; 3],
    window: impl Fn(usize, usize) -> std::ops::RangeInclusive<usize>,
    wanted: impl Fn(usize) -> bool,
    mut visit: impl FnMut(usize, &[T], &[T]),
) {
    let [nx, ny, _] = dims;
    let [wx, wy, wz] = windows;
    let plane = nx * ny;
    let (mut plane_lo, mut plane_hi) = (vec![data[0]; plane], vec![data[0]; plane]);
    let (mut row_lo, mut row_hi) = (vec![data[0]; nx], vec![data[0]; nx]);
    let (mut lo, mut hi) = (vec![data[0]; wx * wy], vec![data[0]; wx * wy]);
    for wk in (0..wz).filter(|&wk| wanted(wk)) {
        let ks = window(2, wk);
        plane_lo.copy_from_slice(&data[ks.start() * plane..][..plane]);
        plane_hi.copy_from_slice(&data[ks.start() * plane..][..plane]);
        for k in ks.start() + 1..=*ks.end() {
            let p = &data[k * plane..][..plane];
            fold_planes(&mut plane_lo, &mut plane_hi, p, p);
        }
        for wj in 0..wy {
            let js = window(1, wj);
            row_lo.copy_from_slice(&plane_lo[js.start() * nx..][..nx]);
            row_hi.copy_from_slice(&plane_hi[js.start() * nx..][..nx]);
            for j in js.start() + 1..=*js.end() {
                fold_planes(&mut row_lo, &mut row_hi, &plane_lo[j * nx..][..nx], &plane_hi[j * nx..][..nx]);
            }
            for wi in 0..wx {
                // W steps with the index clamped to the window's end: a loop of known length,
                // unrolled, where a window's own length would make it a loop per window.
                let (first, last) = window(0, wi).into_inner();
                debug_assert!(last - first < W, "window {wi} spans more than {W} voxels");
                let at = |t: usize| (first + t).min(last);
                lo[wj * wx + wi] = (1..W).fold(row_lo[first], |m, t| lower(m, row_lo[at(t)]));
                hi[wj * wx + wi] = (1..W).fold(row_hi[first], |m, t| higher(m, row_hi[at(t)]));
            }
        }
        visit(wk, &lo, &hi);
    }
}

/// Min and max of finite values in their own type, and whether every value is finite (NaN
/// never wins a compare, so it is looked for apart). `data` is not empty.
#[inline]
fn min_max_finite<T: Voxel>(data: &[T]) -> (T, T, bool) {
    let mut lo = [data[0]; MIN_MAX_LANES];
    let mut hi = [data[0]; MIN_MAX_LANES];
    let mut finite = [true; MIN_MAX_LANES];
    let mut chunks = data.chunks_exact(MIN_MAX_LANES);
    for chunk in &mut chunks {
        let chunk: &[T; MIN_MAX_LANES] = chunk.try_into().expect("a whole chunk");
        for l in 0..MIN_MAX_LANES {
            lo[l] = lower(lo[l], chunk[l]);
            hi[l] = higher(hi[l], chunk[l]);
            finite[l] &= chunk[l].is_finite();
        }
    }
    let (mut mn, mut mx, mut all_finite) = (data[0], data[0], finite.iter().all(|&f| f));
    for (&l, &h) in lo.iter().zip(&hi) {
        (mn, mx) = (lower(mn, l), higher(mx, h));
    }
    for &v in chunks.remainder() {
        (mn, mx) = (lower(mn, v), higher(mx, v));
        all_finite &= v.is_finite();
    }
    (mn, mx, all_finite)
}

/// Reads voxels of one typed volume with clamp-to-edge addressing.
pub struct Sampler<'a, T: Voxel> {
    data: &'a [T],
    dims: [usize; 3],
    stride_j: usize,
    stride_k: usize,
    /// `dims - 1` as f32: the largest valid continuous index per axis.
    pub max_index: [f32; 3],
    /// The largest cell base per axis (`dims - 2`, or 0 for a one-voxel axis).
    max_base: [i32; 3],
    /// Offsets of the 8 corners of a cell, in the order of [`Sampler::cell`].
    corner_offset: [usize; 8],
    /// [`Sampler::cells`] reads with AVX2 gathers (see [`Sampler::use_gathers`]).
    gather: bool,
    /// The index maths of the AVX2 kernels, in their lanes' types (derived from `dims`).
    geometry: simd::CellGeometry,
}

impl<'a, T: Voxel> Sampler<'a, T> {
    pub fn new(data: &'a [T], dims: [usize; 3]) -> Self {
        debug_assert_eq!(data.len(), dims[0] * dims[1] * dims[2]);
        let mut sampler = Sampler {
            data,
            dims,
            stride_j: dims[0],
            stride_k: dims[0] * dims[1],
            max_index: [(dims[0] - 1) as f32, (dims[1] - 1) as f32, (dims[2] - 1) as f32],
            max_base: [0, 1, 2].map(|a| dims[a].saturating_sub(2).min(i32::MAX as usize) as i32),
            corner_offset: {
                let [di, dj, dk] =
                    [usize::from(dims[0] > 1), usize::from(dims[1] > 1) * dims[0], usize::from(dims[2] > 1) * dims[0] * dims[1]];
                [0, di, dj, di + dj, dk, di + dk, dj + dk, di + dj + dk]
            },
            gather: false,
            geometry: simd::CellGeometry { max_index: [0.0; 3], max_base: [0; 3], strides: [0; 3], corner_offset: [0; 8] },
        };
        sampler.geometry = sampler.kernel_geometry();
        sampler
    }

    /// Lets [`Sampler::cells`] read with AVX2 gathers where the CPU, the voxel type and the size
    /// allow it (`on = false`: the plain loop). The values are the same either way.
    pub fn use_gathers(&mut self, on: bool) {
        // The narrow types' gathers read whole 4-byte words that end at (or, at the start, begin
        // at) the element: the buffer must hold at least one word.
        let bytes = std::mem::size_of_val(self.data);
        self.gather = on && simd::has_avx2() && simd::gathers(T::KIND) && self.data.len() <= i32::MAX as usize && bytes >= 4;
    }

    #[inline(always)]
    pub fn fetch(&self, i: usize, j: usize, k: usize) -> f32 {
        debug_assert!(i < self.dims[0] && j < self.dims[1] && k < self.dims[2]);
        self.data[i + j * self.stride_j + k * self.stride_k].to_f32()
    }

    /// The voxel nearest to `p` (round half up, as GL_NEAREST on texel centres does).
    #[inline(always)]
    pub fn nearest(&self, p: [f32; 3]) -> f32 {
        let [i, j, k] = self.nearest_index(p);
        self.fetch(i, j, k)
    }

    /// The 8 voxels of the cell holding `p` and the fractional position inside it. Corner `c` is
    /// at offset `(c & 1, (c >> 1) & 1, (c >> 2) & 1)`. At the far faces the cell is the last one
    /// with fraction 1, so the corner values stay inside the grid.
    #[inline(always)]
    pub fn cell(&self, p: [f32; 3]) -> Cell {
        let mut base = [0usize; 3];
        let mut frac = [0f32; 3];
        for a in 0..3 {
            let x = clamp_index(p[a], self.max_index[a]);
            let b = floor_index(x).min(self.max_base[a]);
            base[a] = b as usize;
            frac[a] = x - b as f32;
        }
        let o = base[0] + base[1] * self.stride_j + base[2] * self.stride_k;
        let off = &self.corner_offset;
        let d = self.data;
        // One bounds check for the far corner; the other seven lie between it and `o`.
        let last = o + off[7];
        assert!(last < d.len());
        let at = |i: usize| {
            debug_assert!(i <= last);
            // SAFETY: `i` is `o` plus a corner offset, and every corner offset is at most
            // off[7] (the offsets are sums of subsets of the same non-negative strides), so
            // i <= last < d.len(), checked just above.
            #[allow(unsafe_code)]
            unsafe {
                d.get_unchecked(i).to_f32()
            }
        };
        Cell {
            values: [
                at(o),
                at(o + off[1]),
                at(o + off[2]),
                at(o + off[3]),
                at(o + off[4]),
                at(o + off[5]),
                at(o + off[6]),
                at(last),
            ],
            frac,
            base,
        }
    }

    /// Trilinear interpolation at continuous index `p`.
    #[inline(always)]
    pub fn trilinear(&self, p: [f32; 3]) -> f32 {
        let c = self.cell(p);
        trilinear_blend(&c.values, c.frac)
    }

    /// Central difference of the voxels along `axis` at voxel `ijk`, in scalar units per index
    /// step: `(f[+1] - f[-1]) / 2`, and the one-sided difference at the faces.
    ///
    /// Deliberately unlike VTK's GPU mapper, whose edge-clamped texture lookups halve the
    /// one-sided difference at a face: that tilts every normal on a volume's faces (and on a cut
    /// made by cropping) towards the face, visibly darkening it. Here a linear field has its exact
    /// gradient everywhere. docs/vtk-comparison.md shows the difference.
    #[inline(always)]
    fn voxel_difference(&self, ijk: [usize; 3], axis: usize, center: f32) -> f32 {
        let n = self.dims[axis];
        if n < 2 {
            return 0.0;
        }
        let (lo, hi) = (ijk[axis].saturating_sub(1), (ijk[axis] + 1).min(n - 1));
        let at = |x: usize| {
            let mut q = ijk;
            q[axis] = x;
            self.fetch(q[0], q[1], q[2])
        };
        let f_lo = if lo == ijk[axis] { center } else { at(lo) };
        let f_hi = if hi == ijk[axis] { center } else { at(hi) };
        (f_hi - f_lo) / (hi - lo) as f32
    }

    /// Index-space gradient at the voxel `ijk` by central differences.
    #[inline]
    pub fn voxel_gradient(&self, ijk: [usize; 3]) -> [f32; 3] {
        let center = self.fetch(ijk[0], ijk[1], ijk[2]);
        [self.voxel_difference(ijk, 0, center), self.voxel_difference(ijk, 1, center), self.voxel_difference(ijk, 2, center)]
    }

    /// Index-space gradient inside `cell`: the trilinear blend of the corners' central
    /// differences. Away from the faces this equals VTK's GPU gradient, the central difference of
    /// trilinear samples one voxel either side (shifting by a whole voxel keeps the weights), but
    /// reads 24 more voxels instead of 48.
    #[inline]
    pub fn cell_gradient(&self, cell: &Cell) -> [f32; 3] {
        let w = trilinear_weights(cell.frac);
        let b = cell.base;
        let interior = (0..3).all(|a| b[a] >= 1 && b[a] + 2 < self.dims[a]);
        if interior {
            return self.interior_cell_gradient(cell, &w);
        }
        let mut g = [0f32; 3];
        for (c, &wc) in w.iter().enumerate() {
            let ijk = [
                (b[0] + (c & 1)).min(self.dims[0] - 1),
                (b[1] + ((c >> 1) & 1)).min(self.dims[1] - 1),
                (b[2] + ((c >> 2) & 1)).min(self.dims[2] - 1),
            ];
            for a in 0..3 {
                g[a] += wc * self.voxel_difference(ijk, a, cell.values[c]);
            }
        }
        g
    }

    /// [`Sampler::cell_gradient`] for a cell with a voxel of margin on every side: per axis the
    /// corner differences need the 8 cell values plus 4 voxels before and 4 after the cell.
    #[inline(always)]
    fn interior_cell_gradient(&self, cell: &Cell, w: &[f32; 8]) -> [f32; 3] {
        // Corner pairs (near, far) along each axis, in the corner order of `cell`.
        const PAIRS: [[(usize, usize); 4]; 3] =
            [[(0, 1), (2, 3), (4, 5), (6, 7)], [(0, 2), (1, 3), (4, 6), (5, 7)], [(0, 4), (1, 5), (2, 6), (3, 7)]];
        let b = cell.base;
        let o = b[0] + b[1] * self.stride_j + b[2] * self.stride_k;
        let strides = [1, self.stride_j, self.stride_k];
        let d = self.data;
        let v = &cell.values;
        let mut g = [0f32; 3];
        for a in 0..3 {
            let s = strides[a];
            let mut acc = 0f32;
            for &(near, far) in &PAIRS[a] {
                let off = o + self.corner_offset[near];
                let before = d[off - s].to_f32();
                let after = d[off + 2 * s].to_f32();
                acc += w[near] * (v[far] - before) + w[far] * (after - v[near]);
            }
            g[a] = 0.5 * acc;
        }
        g
    }

    /// The cells of [`BATCH`] samples at once (`p[axis][lane]`), with [`Sampler::cell`]'s
    /// arithmetic lane by lane, so the values and fractions are the same bits. The quantities are
    /// laid out lane-minor (structure of arrays): the position, floor and fraction maths of all
    /// lanes vectorises, and the 64 voxel reads are independent of each other.
    #[inline(always)]
    pub fn cells(&self, p: &[[f32; BATCH]; 3]) -> CellBatch {
        #[cfg(target_arch = "x86_64")]
        if self.gather {
            // SAFETY: `gather` is set only with AVX2, a type with a gather (T::KIND names T) and
            // at most i32::MAX voxels (use_gathers), so strides and offsets fit i32; the geometry
            // is this sampler's own over its data, and cells() checks the corner indices.
            #[allow(unsafe_code)]
            return unsafe { simd::cells(self.data, &self.geometry, p) };
        }
        let strides = [1, self.stride_j, self.stride_k];
        let mut frac = [[0f32; BATCH]; 3];
        let mut base = [[0i32; BATCH]; 3];
        let mut origin = [0usize; BATCH];
        for a in 0..3 {
            for l in 0..BATCH {
                let x = clamp_index(p[a][l], self.max_index[a]);
                let b = floor_index(x).min(self.max_base[a]);
                frac[a][l] = x - b as f32;
                base[a][l] = b;
                origin[l] += b as usize * strides[a];
            }
        }
        let d = self.data;
        let off = &self.corner_offset;
        let mut values = [[0f32; BATCH]; 8];
        for l in 0..BATCH {
            let o = origin[l];
            // One bounds check per lane for its far corner; the other seven lie between it and `o`.
            assert!(o + off[7] < d.len());
            for c in 0..8 {
                // SAFETY: every corner offset is at most off[7] (sums of subsets of the same
                // non-negative strides), so o + off[c] <= o + off[7] < d.len(), checked above.
                #[allow(unsafe_code)]
                let v = unsafe { d.get_unchecked(o + off[c]) };
                values[c][l] = v.to_f32();
            }
        }
        CellBatch { values, frac, base }
    }

    /// Whether any of the first `n` lanes' cells (the ones [`Sampler::cells`] finds for `p`) lies
    /// in a group whose bound beats `best`: above it for MIP bounds, below it for MinIP. When
    /// not, no corner of any of them beats `best` either. `avx2`: with AVX2 (only where
    /// [`simd::has_avx2`]).
    ///
    /// # Panics
    /// If a cell's group lies outside `bounds` (the bounds of another grid; in debug builds, any
    /// bounds of another grid).
    #[inline(always)]
    pub fn cells_may_beat(&self, bounds: &CellBounds, p: &[[f32; BATCH]; 3], best: f32, n: usize, avx2: bool) -> bool {
        debug_assert!(n <= BATCH);
        self.cells_beating_each(bounds, p, &[best; BATCH], avx2) & ((1u32 << n) - 1) != 0
    }

    /// The lanes (bit `l`: lane `l`) whose cell's group bound beats that lane's own `best`
    /// (above it for MIP bounds, below for MinIP): [`Sampler::cells_may_beat`] with a running
    /// extreme per lane, for a packet of rays, one sample each.
    ///
    /// # Panics
    /// If a cell's group lies outside `bounds` (the bounds of another grid; in debug builds, any
    /// bounds of another grid).
    #[inline(always)]
    pub fn cells_beating_each(&self, bounds: &CellBounds, p: &[[f32; BATCH]; 3], best: &[f32; BATCH], avx2: bool) -> u32 {
        // Checked per batch in debug builds only: the kernel checks its indices, and the portable
        // loop's reads are bounds-checked.
        debug_assert_eq!(bounds.groups, CellBounds::groups_for(self.dims), "cell bounds of another grid");
        #[cfg(target_arch = "x86_64")]
        if avx2 && bounds.q.len() < i32::MAX as usize {
            debug_assert!(simd::has_avx2());
            // SAFETY: callers pass `avx2` only where the CPU has it; the groups were checked
            // just above, the length here, and the kernel checks its indices.
            #[allow(unsafe_code)]
            return unsafe { simd::cells_beating_each(&self.geometry, bounds, p, best) };
        }
        let _ = avx2;
        (0..BATCH).fold(0, |mask, l| mask | u32::from(beats(bounds.bound(self.cell_base(p, l)), best[l], bounds.maximum)) << l)
    }

    /// Which of the first `n` lanes' cells (the ones [`Sampler::cells`] finds for `p`) lie in a
    /// drawn group of `groups`, as a bit mask (bit `l`: lane `l`). A sample whose bit is clear is
    /// transparent: its value lies between its cell's corners, all in a hidden group.
    ///
    /// # Panics
    /// If a cell's group lies outside `groups` (groups of another grid).
    #[inline(always)]
    pub fn cells_drawn(&self, groups: &DrawnGroups, p: &[[f32; BATCH]; 3], n: usize, avx2: bool) -> u32 {
        debug_assert!(n <= BATCH);
        // The renderer builds both from one volume; the indices below are checked in any case.
        debug_assert_eq!(groups.groups, CellBounds::groups_for(self.dims), "groups of another grid");
        #[cfg(target_arch = "x86_64")]
        if avx2 && groups.bits.len() < (i32::MAX / 32) as usize {
            debug_assert!(simd::has_avx2());
            // SAFETY: callers pass `avx2` only where the CPU has it; the length was checked
            // here, and the kernel checks its indices.
            #[allow(unsafe_code)]
            return unsafe { simd::cells_drawn(&self.geometry, groups, p, n) };
        }
        let _ = avx2;
        let [gx, gy, _] = groups.groups;
        (0..n).fold(0, |mask, l| {
            let group = self.cell_base(p, l).map(|c| c / CELL_GROUP);
            let g = (group[2] * gy + group[1]) * gx + group[0];
            mask | ((groups.bits[g / 32] >> (g % 32)) & 1) << l
        })
    }

    /// Whether the range of the block (of `grid`, [`crate::skip::BLOCK`]³ voxels) of any of the
    /// first `n` lanes' cells beats `best`: its maximum above it (`maximum`), or its minimum below.
    /// When not, no corner of those cells does (a block's range covers its cells' corners).
    ///
    /// # Panics
    /// If a cell's block lies outside `grid` (a grid of another volume).
    #[inline(always)]
    pub fn blocks_may_beat(
        &self,
        grid: &MinMaxGrid,
        p: &[[f32; BATCH]; 3],
        best: f32,
        n: usize,
        maximum: bool,
        avx2: bool,
    ) -> bool {
        debug_assert!(n <= BATCH && grid.block == crate::skip::BLOCK);
        #[cfg(target_arch = "x86_64")]
        if avx2 && grid.ranges.len() < (i32::MAX / 2) as usize {
            debug_assert!(simd::has_avx2());
            // SAFETY: callers pass `avx2` only where the CPU has it; the length was checked
            // here, and the kernel checks its indices.
            #[allow(unsafe_code)]
            return unsafe { simd::blocks_may_beat(&self.geometry, &grid.ranges, grid.blocks, p, best, n, maximum) };
        }
        let _ = avx2;
        (0..n).any(|l| {
            let r = grid.ranges[grid.linear(self.cell_base(p, l).map(|c| c / crate::skip::BLOCK))];
            beats(r[usize::from(maximum)], best, maximum)
        })
    }

    /// The lanes (bit `l`: lane `l`) whose cell (the one [`Sampler::cells`] finds for `p`) lies
    /// in a block of `near` whose bound beats `best` (above it for MIP bounds, `maximum`; below
    /// for MinIP).
    ///
    /// # Panics
    /// If a cell's block lies outside `near` (the grid of another volume).
    #[inline(always)]
    pub fn near_may_beat(&self, near: &NearGrid, p: &[[f32; BATCH]; 3], best: f32, maximum: bool, avx2: bool) -> u32 {
        self.near_beating_each(near, p, &[best; BATCH], maximum, avx2)
    }

    /// [`Sampler::near_may_beat`] with a running extreme per lane (`best[l]`), for a packet of
    /// rays.
    #[inline(always)]
    pub fn near_beating_each(
        &self,
        near: &NearGrid,
        p: &[[f32; BATCH]; 3],
        best: &[f32; BATCH],
        maximum: bool,
        avx2: bool,
    ) -> u32 {
        #[cfg(target_arch = "x86_64")]
        if avx2 && near.values.len() < i32::MAX as usize {
            debug_assert!(simd::has_avx2());
            // SAFETY: callers pass `avx2` only where the CPU has it; the length was checked
            // here, and the kernel checks its indices.
            #[allow(unsafe_code)]
            return unsafe { simd::near_beating_each(&self.geometry, near, p, best, maximum) };
        }
        let _ = avx2;
        (0..BATCH).fold(0, |mask, l| mask | u32::from(beats(near.at(self.cell_base(p, l)), best[l], maximum)) << l)
    }

    /// The base (lowest corner) of lane `l`'s cell, as [`Sampler::cells`] finds it.
    #[inline(always)]
    fn cell_base(&self, p: &[[f32; BATCH]; 3], l: usize) -> [usize; 3] {
        self.base_of([p[0][l], p[1][l], p[2][l]])
    }

    /// Prefetches the voxels of the cell at `p` (see [`simd::prefetch`]): for a read that is
    /// known long before it is made.
    #[inline(always)]
    pub fn prefetch_cell(&self, p: [f32; 3]) {
        let [i, j, k] = self.base_of(p);
        let o = i + j * self.stride_j + k * self.stride_k;
        // The cell's 8 corners lie in (at most) these 4 rows of 2 voxels.
        for row in [o, o + self.stride_j, o + self.stride_k, o + self.stride_j + self.stride_k] {
            simd::prefetch(self.data.as_ptr().wrapping_add(row));
        }
    }

    /// The base (lowest corner) of the cell at `p`, as [`Sampler::cell`] finds it.
    #[inline(always)]
    pub fn base_of(&self, p: [f32; 3]) -> [usize; 3] {
        std::array::from_fn(|a| floor_index(clamp_index(p[a], self.max_index[a])).min(self.max_base[a]) as usize)
    }

    /// What the AVX2 kernels need to read this sampler's cells (the casts of the strides and
    /// offsets to i32 are exact where `use_gathers` turns the gathers on; `max_index` and
    /// `max_base`, all that `cells_may_beat` reads, are exact always).
    fn kernel_geometry(&self) -> simd::CellGeometry {
        simd::CellGeometry {
            max_index: self.max_index,
            max_base: self.max_base,
            strides: [1, self.stride_j as i32, self.stride_k as i32],
            corner_offset: self.corner_offset.map(|o| o as i32),
        }
    }

    /// [`Sampler::cell_gradient`] of every lane of `cells` (`[axis][lane]`), the same bits; with
    /// AVX2 gathers when every lane's cell is a voxel away from the faces.
    #[inline(always)]
    pub fn cell_gradients(&self, cells: &CellBatch) -> [[f32; BATCH]; 3] {
        #[cfg(target_arch = "x86_64")]
        if self.gather {
            // Every lane's cell base is in [1, dims - 3] on every axis: the lanes' smallest and
            // largest base per axis (a loop the compiler vectorises) decide it.
            let interior = (0..3).all(|a| {
                let b = &cells.base[a];
                let (lo, hi) = b.iter().fold((b[0], b[0]), |(lo, hi), &v| (lo.min(v), hi.max(v)));
                lo >= 1 && (hi as usize) + 2 < self.dims[a]
            });
            if interior {
                // SAFETY: as in cells(): AVX2, a gathering type, this sampler's geometry; and
                // every lane's cell is interior (checked just above).
                #[allow(unsafe_code)]
                return unsafe { simd::interior_gradients(self.data, &self.geometry, &cells.values, &cells.frac, &cells.base) };
            }
        }
        let mut out = [[0f32; BATCH]; 3];
        for l in 0..BATCH {
            let g = self.cell_gradient(&cells.lane(l));
            for a in 0..3 {
                out[a][l] = g[a];
            }
        }
        out
    }

    /// The voxel nearest to `p` as an index.
    #[inline(always)]
    pub fn nearest_index(&self, p: [f32; 3]) -> [usize; 3] {
        let mut ijk = [0usize; 3];
        for a in 0..3 {
            ijk[a] = (floor_index(clamp_index(p[a], self.max_index[a]) + 0.5) as usize).min(self.dims[a] - 1);
        }
        ijk
    }
}

/// `x` clamped to `[0, max]`, and 0 for NaN (`f32::max` ignores a NaN operand), so the result
/// is always a valid index coordinate.
#[inline(always)]
pub fn clamp_index(x: f32, max: f32) -> f32 {
    x.max(0.0).min(max)
}

/// `floor` of an index coordinate from [`clamp_index`] (finite, `0 <= x < 2^24`).
#[inline(always)]
pub fn floor_index(x: f32) -> i32 {
    debug_assert!(x.is_finite() && (0.0..=MAX_AXIS_VOXELS as f32 + 1.0).contains(&x));
    // SAFETY: callers pass values from `clamp_index`, which are finite and within [0, dims - 1]
    // (+ 0.5 for rounding), and Grid::validate keeps dims <= MAX_AXIS_VOXELS = 2^24, so the
    // value is representable as i32; to_int_unchecked is then truncation, which for
    // non-negative values is floor. It saves the saturation checks of `as` in the sample loop.
    #[allow(unsafe_code)]
    unsafe {
        x.to_int_unchecked::<i32>()
    }
}

/// Samples per batch in the vectorised sample loops: 8 `f32` lanes, one AVX2 register.
pub const BATCH: usize = 8;

/// The cells of [`BATCH`] samples: `values[corner][lane]` and `frac[axis][lane]`.
#[derive(Clone, Copy, Debug)]
pub struct CellBatch {
    pub values: [[f32; BATCH]; 8],
    pub frac: [[f32; BATCH]; 3],
    pub base: [[i32; BATCH]; 3],
}

impl CellBatch {
    /// The cell of lane `l`, as [`Sampler::cell`] gives it.
    #[inline(always)]
    pub fn lane(&self, l: usize) -> Cell {
        Cell {
            values: std::array::from_fn(|c| self.values[c][l]),
            frac: [self.frac[0][l], self.frac[1][l], self.frac[2][l]],
            base: [self.base[0][l] as usize, self.base[1][l] as usize, self.base[2][l] as usize],
        }
    }

    /// Whether all 8 corners of lane `l`'s cell hold the same value.
    #[inline(always)]
    pub fn uniform(&self, l: usize) -> bool {
        (1..8).all(|c| self.values[c][l] == self.values[0][l])
    }

    /// The lanes for which [`CellBatch::uniform`] does not hold, as a bit mask (bit `l`: lane
    /// `l`; lane-parallel).
    #[inline(always)]
    pub fn differing(&self) -> u32 {
        let mut differs = 0u32;
        for c in 1..8 {
            for l in 0..BATCH {
                differs |= u32::from(self.values[c][l] != self.values[0][l]) << l;
            }
        }
        differs
    }
}

/// Whether a bound `v` of some samples beats the running extreme `best`: above it for MIP
/// (`maximum`), below it for MinIP. When not, none of those samples can change the extreme.
#[inline(always)]
pub fn beats(v: f32, best: f32, maximum: bool) -> bool {
    if maximum {
        v > best
    } else {
        v < best
    }
}

/// [`trilinear_blend`] of every lane, in the same operation order (so the same bits); `avx2`:
/// with AVX2 instructions (only where [`simd::has_avx2`]).
#[inline(always)]
pub fn trilinear_blend_batch(cells: &CellBatch, avx2: bool) -> [f32; BATCH] {
    let (c, f) = (&cells.values, &cells.frac);
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        debug_assert!(simd::has_avx2());
        // SAFETY: callers pass `avx2` only where the CPU has it.
        #[allow(unsafe_code)]
        return unsafe { simd::blend(c, f) };
    }
    let mut out = [0f32; BATCH];
    for l in 0..BATCH {
        let x00 = c[0][l] + (c[1][l] - c[0][l]) * f[0][l];
        let x10 = c[2][l] + (c[3][l] - c[2][l]) * f[0][l];
        let x01 = c[4][l] + (c[5][l] - c[4][l]) * f[0][l];
        let x11 = c[6][l] + (c[7][l] - c[6][l]) * f[0][l];
        let y0 = x00 + (x10 - x00) * f[1][l];
        let y1 = x01 + (x11 - x01) * f[1][l];
        out[l] = y0 + (y1 - y0) * f[2][l];
    }
    out
}

/// The largest (`maximum`) or smallest corner value of every lane's cell; `avx2` as for
/// [`trilinear_blend_batch`].
#[inline(always)]
pub fn corner_extreme_batch(cells: &CellBatch, maximum: bool, avx2: bool) -> [f32; BATCH] {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        debug_assert!(simd::has_avx2());
        // SAFETY: callers pass `avx2` only where the CPU has it.
        #[allow(unsafe_code)]
        return unsafe { simd::corner_extreme(&cells.values, maximum) };
    }
    let mut out = cells.values[0];
    for c in 1..8 {
        for l in 0..BATCH {
            out[l] = if maximum { out[l].max(cells.values[c][l]) } else { out[l].min(cells.values[c][l]) };
        }
    }
    out
}

/// The cell around a sample: its 8 corner values, fractional position and base voxel.
#[derive(Clone, Copy, Debug)]
pub struct Cell {
    pub values: [f32; 8],
    pub frac: [f32; 3],
    pub base: [usize; 3],
}

/// Trilinear weights of the 8 cell corners (same corner order as [`Sampler::cell`]).
#[inline(always)]
pub fn trilinear_weights(f: [f32; 3]) -> [f32; 8] {
    let (fx, fy, fz) = (f[0], f[1], f[2]);
    let (gx, gy, gz) = (1.0 - fx, 1.0 - fy, 1.0 - fz);
    [gx * gy * gz, fx * gy * gz, gx * fy * gz, fx * fy * gz, gx * gy * fz, fx * gy * fz, gx * fy * fz, fx * fy * fz]
}

#[inline(always)]
pub fn trilinear_blend(c: &[f32; 8], f: [f32; 3]) -> f32 {
    let x00 = c[0] + (c[1] - c[0]) * f[0];
    let x10 = c[2] + (c[3] - c[2]) * f[0];
    let x01 = c[4] + (c[5] - c[4]) * f[0];
    let x11 = c[6] + (c[7] - c[6]) * f[0];
    let y0 = x00 + (x10 - x00) * f[1];
    let y1 = x01 + (x11 - x01) * f[1];
    y0 + (y1 - y0) * f[2]
}

/// Analytic gradient (in index units) of the trilinear interpolant of `c` inside its cell.
#[inline(always)]
pub fn trilinear_gradient(c: &[f32; 8], f: [f32; 3]) -> [f32; 3] {
    let (fx, fy, fz) = (f[0], f[1], f[2]);
    let (gx, gy, gz) = (1.0 - fx, 1.0 - fy, 1.0 - fz);
    let dx = gy * gz * (c[1] - c[0]) + fy * gz * (c[3] - c[2]) + gy * fz * (c[5] - c[4]) + fy * fz * (c[7] - c[6]);
    let dy = gx * gz * (c[2] - c[0]) + fx * gz * (c[3] - c[1]) + gx * fz * (c[6] - c[4]) + fx * fz * (c[7] - c[5]);
    let dz = gx * gy * (c[4] - c[0]) + fx * gy * (c[5] - c[1]) + gx * fy * (c[6] - c[2]) + fx * fy * (c[7] - c[3]);
    [dx, dy, dz]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn world_from_index_applies_direction_spacing_origin_and_user_matrix() {
        let mut g = Grid::new([4, 5, 6]);
        g.spacing = [2.0, 3.0, 0.5];
        g.origin = [10.0, 20.0, 30.0];
        g.direction = [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]];
        g.world_from_volume[0][3] = 100.0;
        let p = math::transform_point(&g.world_from_index(), [1.0, 2.0, 4.0]);
        assert_eq!(p, [100.0 + 10.0 - 2.0, 20.0 - 6.0, 30.0 + 2.0]);
        assert_eq!(g.world_spacing(), [2.0, 3.0, 0.5]);
    }

    #[test]
    fn trilinear_reproduces_linear_functions_and_gradient() {
        let dims = [3, 4, 5];
        let data: Vec<f32> = (0..60).map(|n| (n % 3) as f32 * 2.0 + ((n / 3) % 4) as f32 * 3.0 - (n / 12) as f32).collect();
        let s = Sampler::new(&data, dims);
        let p = [1.25, 2.5, 3.75];
        assert!((s.trilinear(p) - (2.5 + 7.5 - 3.75)).abs() < 1e-5);
        let c = s.cell(p);
        let g = trilinear_gradient(&c.values, c.frac);
        // Central differences of a linear function are exact, inside and at the faces.
        let cg = s.cell_gradient(&s.cell([1.0, 1.5, 2.25]));
        assert!((cg[0] - 2.0).abs() < 1e-5 && (cg[1] - 3.0).abs() < 1e-5 && (cg[2] + 1.0).abs() < 1e-5, "{cg:?}");
        assert_eq!(s.cell_gradient(&s.cell([2.0, 3.0, 4.0])), [2.0, 3.0, -1.0]);
        // The interior fast path agrees with the general one on a non-linear field.
        let dims = [6, 7, 8];
        let wavy: Vec<f32> = (0..6 * 7 * 8).map(|n| ((n * 37 % 11) as f32).sin() * 3.0 + (n % 5) as f32).collect();
        let s2 = Sampler::new(&wavy, dims);
        let c = s2.cell([2.3, 3.7, 4.1]);
        let fast = s2.cell_gradient(&c);
        let w = trilinear_weights(c.frac);
        let mut slow = [0f32; 3];
        for (corner, &wc) in w.iter().enumerate() {
            let ijk = [c.base[0] + (corner & 1), c.base[1] + ((corner >> 1) & 1), c.base[2] + ((corner >> 2) & 1)];
            let g = s2.voxel_gradient(ijk);
            for a in 0..3 {
                slow[a] += wc * g[a];
            }
        }
        for a in 0..3 {
            assert!((fast[a] - slow[a]).abs() < 1e-5, "{fast:?} vs {slow:?}");
        }
        assert!((g[0] - 2.0).abs() < 1e-5 && (g[1] - 3.0).abs() < 1e-5 && (g[2] + 1.0).abs() < 1e-5);
        // The far faces are inside the grid (no out-of-bounds read) and exact.
        assert!((s.trilinear([2.0, 3.0, 4.0]) - (4.0 + 9.0 - 4.0)).abs() < 1e-5);
    }

    #[test]
    fn nan_voxel_is_reported_with_its_index() {
        let mut data = vec![0.0f32; 24];
        data[2 + 3 * 2 + 12] = f32::NAN;
        let err = value_range(&data, [2, 3, 4]).unwrap_err().to_string();
        assert!(err.contains("(0, 1, 3)"), "{err}");
        assert!(err.contains("1 voxel"), "{err}");
    }

    /// The lane-wise min/max and finite test against a plain fold, on lengths below, at and
    /// past one chunk of lanes, with the extremes and the non-finite voxel in the chunks or in
    /// the remainder.
    #[test]
    fn value_range_matches_a_plain_fold() {
        let mut unit = crate::test_rng::units_f32(5);
        for n in [1usize, 2, 31, 32, 33, 64, 95, 1000, 4133] {
            let data: Vec<f32> = (0..n).map(|_| unit() * 200.0 - 100.0).collect();
            let plain = data.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)));
            let dims = [n, 1, 1];
            assert_eq!(value_range(&data, dims).expect("finite"), (f64::from(plain.0), f64::from(plain.1)), "n {n}");
            let bytes: Vec<u8> = data.iter().map(|&v| (v + 100.0) as u8).collect();
            let plain = bytes.iter().fold((u8::MAX, 0u8), |(lo, hi), &v| (lo.min(v), hi.max(v)));
            assert_eq!(min_max_finite(&bytes), (plain.0, plain.1, true), "n {n}");
            for at in [0, n / 2, n - 1] {
                for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
                    let mut with_bad = data.clone();
                    with_bad[at] = bad;
                    let err = value_range(&with_bad, dims).unwrap_err().to_string();
                    assert!(err.contains(&format!("({at}, 0, 0)")) && err.contains("1 voxel"), "n {n}, at {at}: {err}");
                }
            }
        }
    }

    #[test]
    fn zero_axis_is_rejected() {
        assert!(Grid::new([4, 0, 2]).validate().unwrap_err().to_string().contains("axis 1 has size 0"));
    }
}
