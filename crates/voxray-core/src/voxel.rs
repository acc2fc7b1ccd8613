//! Voxel types: the scalar types a volume is stored in ([`Voxel`], [`VoxelKind`]), a borrowed
//! slice of any of them ([`VoxelSlice`], [`with_voxels!`](crate::with_voxels)), and the folds
//! over all voxels (value range, windowed min/max) that the skip structures build on.

use crate::error::{Error, Result};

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
            $crate::voxel::VoxelSlice::U8($data) => $body,
            $crate::voxel::VoxelSlice::I8($data) => $body,
            $crate::voxel::VoxelSlice::U16($data) => $body,
            $crate::voxel::VoxelSlice::I16($data) => $body,
            $crate::voxel::VoxelSlice::U32($data) => $body,
            $crate::voxel::VoxelSlice::I32($data) => $body,
            $crate::voxel::VoxelSlice::F32($data) => $body,
            $crate::voxel::VoxelSlice::F64($data) => $body,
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

/// Samples per batch in the vectorised sample loops: 8 `f32` lanes, one AVX2 register.
pub const BATCH: usize = 8;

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
pub(crate) fn min_max_finite<T: Voxel>(data: &[T]) -> (T, T, bool) {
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

#[cfg(test)]
mod tests {
    use super::*;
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
}
