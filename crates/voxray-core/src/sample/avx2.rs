//! AVX2 gathers for the batched sample loops, chosen at run time.
//!
//! The batched loops ([`super::Sampler::cells`], [`crate::transfer::ScalarLut`]'s batch
//! lookups) read 8 lanes of scattered values: the 8 corners of 8 cells, the table entries of 8
//! samples. Written as a plain loop over lanes, LLVM loads each value on its own and inserts it
//! into a vector register one lane at a time (it does not emit gathers for this pattern), which
//! costs more than the arithmetic the batch saves. These functions do the reads with AVX2 gathers
//! instead. They return the same values as the plain loop (each lane is one voxel converted to
//! `f32` exactly as [`crate::voxel::Voxel::to_f32`] converts it), so the image does not depend on
//! which is used; tests compare the paths.
//!
//! `std::arch` intrinsics are written by hand here because no portable-SIMD crate on stable Rust
//! exposes gathers with run-time feature selection; everything else stays portable code that the
//! compiler vectorises.

use crate::sample::{CellBatch, CellGeometry};
use crate::voxel::{Voxel, VoxelKind, BATCH};

/// Whether [`cells`] has a gather for this voxel type (the others use the plain loop).
pub fn gathers(kind: VoxelKind) -> bool {
    matches!(kind, VoxelKind::U8 | VoxelKind::I8 | VoxelKind::U16 | VoxelKind::I16 | VoxelKind::I32 | VoxelKind::F32)
}

/// [`crate::render`]'s sample positions `base + (k + stride * l) * dp` in `f64`, rounded to `f32`,
/// for the 8 lanes: the same operations as the scalar code (a multiply and an add, no FMA), so
/// the same bits. `stride` 1: a batch of consecutive samples; [`crate::cell_bounds::SEGMENT`]: the
/// first samples of
/// 8 consecutive segments.
///
/// # Safety
/// The CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn positions(base: &[f64; 3], dp: &[f64; 3], k: i64, stride: usize) -> [[f32; BATCH]; 3] {
    use std::arch::x86_64::*;
    // k + stride * l is an integer below 2^53 (at most MAX_SAMPLES_PER_RAY samples, strides of
    // at most SEGMENT), exact in f64 either way.
    let s = stride as f64;
    let k0 = _mm256_add_pd(_mm256_set1_pd(k as f64), _mm256_setr_pd(0.0, s, 2.0 * s, 3.0 * s));
    let k1 = _mm256_add_pd(k0, _mm256_set1_pd(4.0 * s));
    let mut out = [[0f32; BATCH]; 3];
    for a in 0..3 {
        let (b, d) = (_mm256_set1_pd(base[a]), _mm256_set1_pd(dp[a]));
        let lo = _mm256_cvtpd_ps(_mm256_add_pd(b, _mm256_mul_pd(k0, d)));
        let hi = _mm256_cvtpd_ps(_mm256_add_pd(b, _mm256_mul_pd(k1, d)));
        _mm256_storeu_ps(out[a].as_mut_ptr(), _mm256_set_m128(hi, lo));
    }
    out
}

/// The cells of 8 samples, as [`crate::volume::Sampler::cells`] computes them lane by lane.
///
/// # Safety
/// The CPU has AVX2; `T` is one that [`gathers`] accepts, `data` holds at least 4 bytes and at
/// most `i32::MAX` elements, and `g` is the geometry of a sampler over `data`, so that every
/// corner index is below `data.len()` (this is
/// checked: an index out of bounds panics).
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn cells<T: Voxel>(data: &[T], g: &CellGeometry, p: &[[f32; BATCH]; 3]) -> CellBatch {
    use std::arch::x86_64::*;
    let mut frac = [[0f32; BATCH]; 3];
    let mut base = [[0i32; BATCH]; 3];
    let mut origin = _mm256_setzero_si256();
    for a in 0..3 {
        // clamp_index: max(x, 0) then min(., max); maxps returns its second operand (0) for NaN,
        // as f32::max ignores a NaN.
        let x = _mm256_min_ps(_mm256_max_ps(_mm256_loadu_ps(p[a].as_ptr()), _mm256_setzero_ps()), _mm256_set1_ps(g.max_index[a]));
        let b = _mm256_min_epi32(_mm256_cvttps_epi32(x), _mm256_set1_epi32(g.max_base[a]));
        _mm256_storeu_ps(frac[a].as_mut_ptr(), _mm256_sub_ps(x, _mm256_cvtepi32_ps(b)));
        _mm256_storeu_si256(base[a].as_mut_ptr().cast(), b);
        origin = _mm256_add_epi32(origin, _mm256_mullo_epi32(b, _mm256_set1_epi32(g.strides[a])));
    }
    // Every corner lies between the cell's origin and its far corner; check the far corners.
    let far = _mm256_add_epi32(origin, _mm256_set1_epi32(g.corner_offset[7]));
    let outside = _mm256_or_si256(
        _mm256_cmpgt_epi32(far, _mm256_set1_epi32(data.len() as i32 - 1)),
        _mm256_cmpgt_epi32(_mm256_setzero_si256(), origin),
    );
    assert!(_mm256_testz_si256(outside, outside) == 1, "cell index out of bounds");
    let mut values = [[0f32; BATCH]; 8];
    // Corners 2c and 2c + 1 are neighbours along i: one gather of both per lane where it pays.
    if pairs_along_i::<T>(g) {
        for c in (0..8).step_by(2) {
            let idx = _mm256_add_epi32(origin, _mm256_set1_epi32(g.corner_offset[c]));
            let (near, far) = gather_pair::<T>(data.as_ptr().cast(), idx);
            _mm256_storeu_ps(values[c].as_mut_ptr(), near);
            _mm256_storeu_ps(values[c + 1].as_mut_ptr(), far);
        }
    } else {
        for c in 0..8 {
            let idx = _mm256_add_epi32(origin, _mm256_set1_epi32(g.corner_offset[c]));
            _mm256_storeu_ps(values[c].as_mut_ptr(), gather::<T>(data.as_ptr().cast(), idx));
        }
    }
    CellBatch { values, frac, base }
}

/// The voxels nearest to 8 samples, as [`crate::sample::Sampler::nearest`] reads them lane by
/// lane: per axis the position clamped onto the grid, plus one half, truncated (round half up),
/// at most the last voxel; then one gather.
///
/// # Safety
/// As for [`cells`] (this is checked: an index out of bounds panics).
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn nearest<T: Voxel>(data: &[T], g: &CellGeometry, p: &[[f32; BATCH]; 3]) -> [f32; BATCH] {
    use std::arch::x86_64::*;
    let mut index = _mm256_setzero_si256();
    for a in 0..3 {
        let max = _mm256_set1_ps(g.max_index[a]);
        // clamp_index as in `cells` (a NaN becomes 0); x + 0.5 >= 0, so truncation is floor.
        let x = _mm256_min_ps(_mm256_max_ps(_mm256_loadu_ps(p[a].as_ptr()), _mm256_setzero_ps()), max);
        // `max_index` is `dims - 1`, an integer below 2^24: exact as i32.
        let i = _mm256_min_epi32(_mm256_cvttps_epi32(_mm256_add_ps(x, _mm256_set1_ps(0.5))), _mm256_cvttps_epi32(max));
        index = _mm256_add_epi32(index, _mm256_mullo_epi32(i, _mm256_set1_epi32(g.strides[a])));
    }
    let outside = _mm256_or_si256(
        _mm256_cmpgt_epi32(index, _mm256_set1_epi32(data.len() as i32 - 1)),
        _mm256_cmpgt_epi32(_mm256_setzero_si256(), index),
    );
    assert!(_mm256_testz_si256(outside, outside) == 1, "voxel index out of bounds");
    let mut out = [0f32; BATCH];
    _mm256_storeu_ps(out.as_mut_ptr(), gather::<T>(data.as_ptr().cast(), index));
    out
}

/// Whether [`gather_pair`] reads the i-neighbour corners of this geometry's cells: 1- and 2-byte
/// voxels on an axis of more than one voxel (on a one-voxel axis both "corners" are the same).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn pairs_along_i<T: Voxel>(g: &CellGeometry) -> bool {
    g.corner_offset[1] == 1 && std::mem::size_of::<T>() <= 2
}

/// `(data[idx[l]], data[idx[l] + 3])` as `f32` for the 8 lanes of a 1-byte type: both ends of
/// the 4-byte word at `idx`, one gather.
///
/// # Safety
/// As for [`gather`], `T` is a 1-byte type, and every `idx[l] + 3` is a valid element index.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn gather_ends_u8<T: Voxel>(
    data: *const u8,
    idx: std::arch::x86_64::__m256i,
) -> (std::arch::x86_64::__m256, std::arch::x86_64::__m256) {
    use std::arch::x86_64::*;
    let word = _mm256_i32gather_epi32::<1>(data.cast(), idx);
    let first = _mm256_slli_epi32::<24>(word);
    let (first, last) = match T::KIND {
        VoxelKind::U8 => (_mm256_srli_epi32::<24>(first), _mm256_srli_epi32::<24>(word)),
        VoxelKind::I8 => (_mm256_srai_epi32::<24>(first), _mm256_srai_epi32::<24>(word)),
        kind => unreachable!("gather_ends_u8 for {kind:?}"),
    };
    (_mm256_cvtepi32_ps(first), _mm256_cvtepi32_ps(last))
}

/// `(data[idx[l]], data[idx[l] + 1])` as `f32` for the 8 lanes of a 1- or 2-byte type, with half
/// the gathers of two [`gather`]s: 2-byte types gather both as one 4-byte word, 1-byte types as
/// the 4-byte word that ends at `idx + 1` (that starts at the buffer, for the first elements).
/// Each value is converted as [`gather`] converts it, so the bits are the same. (4-byte types
/// gather faster one by one: 8-byte pair gathers and their shuffles cost more time, measured, see
/// docs/performance.md.)
///
/// # Safety
/// As for [`gather`], `T` is a 1- or 2-byte type, and every `idx[l] + 1` is a valid element
/// index too.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn gather_pair<T: Voxel>(
    data: *const u8,
    idx: std::arch::x86_64::__m256i,
) -> (std::arch::x86_64::__m256, std::arch::x86_64::__m256) {
    use std::arch::x86_64::*;
    let kind = T::KIND;
    match kind {
        VoxelKind::U16 | VoxelKind::I16 => {
            let word = _mm256_i32gather_epi32::<2>(data.cast(), idx);
            let (near, far) = if kind == VoxelKind::U16 {
                (_mm256_srli_epi32::<16>(_mm256_slli_epi32::<16>(word)), _mm256_srli_epi32::<16>(word))
            } else {
                (_mm256_srai_epi32::<16>(_mm256_slli_epi32::<16>(word)), _mm256_srai_epi32::<16>(word))
            };
            (_mm256_cvtepi32_ps(near), _mm256_cvtepi32_ps(far))
        }
        VoxelKind::U8 | VoxelKind::I8 => {
            // The far element `idx + 1` is byte p = idx + 1 - start (3, or less at the start).
            let next = _mm256_add_epi32(idx, _mm256_set1_epi32(1));
            let start = _mm256_sub_epi32(_mm256_max_epi32(next, _mm256_set1_epi32(3)), _mm256_set1_epi32(3));
            let word = _mm256_i32gather_epi32::<1>(data.cast(), start);
            let p = _mm256_sub_epi32(next, start);
            // The far element to the top byte, the near one just below it.
            let top = _mm256_sllv_epi32(word, _mm256_slli_epi32::<3>(_mm256_sub_epi32(_mm256_set1_epi32(3), p)));
            let below = _mm256_slli_epi32::<8>(top);
            let (near, far) = if kind == VoxelKind::U8 {
                (_mm256_srli_epi32::<24>(below), _mm256_srli_epi32::<24>(top))
            } else {
                (_mm256_srai_epi32::<24>(below), _mm256_srai_epi32::<24>(top))
            };
            (_mm256_cvtepi32_ps(near), _mm256_cvtepi32_ps(far))
        }
        _ => unreachable!("no pair gather for {kind:?}"),
    }
}

/// `data[idx[l]]` as `f32` for the 8 lanes (the match on the type folds away: one gather path
/// per voxel type).
///
/// # Safety
/// The CPU has AVX2; `T` is the element type at `data`, one that [`gathers`] accepts; every
/// `idx[l]` is a valid element index; the buffer holds at least 4 bytes.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn gather<T: Voxel>(data: *const u8, idx: std::arch::x86_64::__m256i) -> std::arch::x86_64::__m256 {
    use std::arch::x86_64::*;
    let kind = T::KIND;
    // The narrow types read the 4 bytes that END at their element (that start at it, for the
    // first elements of the buffer), which lie inside the buffer as long as it holds at least 4
    // bytes (Sampler::use_gathers requires that), and shift the element out.
    match kind {
        VoxelKind::F32 => _mm256_i32gather_ps::<4>(data.cast(), idx),
        VoxelKind::I32 => _mm256_cvtepi32_ps(_mm256_i32gather_epi32::<4>(data.cast(), idx)),
        VoxelKind::U16 | VoxelKind::I16 => {
            // Element `idx` is half-word p = idx - start (0 or 1) of the word at `start`.
            let start = _mm256_sub_epi32(_mm256_max_epi32(idx, _mm256_set1_epi32(1)), _mm256_set1_epi32(1));
            let word = _mm256_i32gather_epi32::<2>(data.cast(), start);
            let p = _mm256_sub_epi32(idx, start);
            // Move the element to the top half-word, then shift it down with or without sign.
            let top = _mm256_sllv_epi32(word, _mm256_slli_epi32::<4>(_mm256_sub_epi32(_mm256_set1_epi32(1), p)));
            let v = if kind == VoxelKind::U16 { _mm256_srli_epi32::<16>(top) } else { _mm256_srai_epi32::<16>(top) };
            _mm256_cvtepi32_ps(v)
        }
        VoxelKind::U8 | VoxelKind::I8 => {
            let start = _mm256_sub_epi32(_mm256_max_epi32(idx, _mm256_set1_epi32(3)), _mm256_set1_epi32(3));
            let word = _mm256_i32gather_epi32::<1>(data.cast(), start);
            let p = _mm256_sub_epi32(idx, start);
            let top = _mm256_sllv_epi32(word, _mm256_slli_epi32::<3>(_mm256_sub_epi32(_mm256_set1_epi32(3), p)));
            let v = if kind == VoxelKind::U8 { _mm256_srli_epi32::<24>(top) } else { _mm256_srai_epi32::<24>(top) };
            _mm256_cvtepi32_ps(v)
        }
        VoxelKind::U32 | VoxelKind::F64 => unreachable!("no gather for {kind:?}"),
    }
}

/// [`crate::volume::trilinear_blend`] of 8 cells (same operations, same bits).
///
/// # Safety
/// The CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn blend(c: &[[f32; BATCH]; 8], f: &[[f32; BATCH]; 3]) -> [f32; BATCH] {
    use std::arch::x86_64::*;
    let v: [__m256; 8] = std::array::from_fn(|i| _mm256_loadu_ps(c[i].as_ptr()));
    let (fx, fy, fz) = (_mm256_loadu_ps(f[0].as_ptr()), _mm256_loadu_ps(f[1].as_ptr()), _mm256_loadu_ps(f[2].as_ptr()));
    let lerp = |a: __m256, b: __m256, t: __m256| _mm256_add_ps(a, _mm256_mul_ps(_mm256_sub_ps(b, a), t));
    let x00 = lerp(v[0], v[1], fx);
    let x10 = lerp(v[2], v[3], fx);
    let x01 = lerp(v[4], v[5], fx);
    let x11 = lerp(v[6], v[7], fx);
    let y0 = lerp(x00, x10, fy);
    let y1 = lerp(x01, x11, fy);
    let mut out = [0f32; BATCH];
    _mm256_storeu_ps(out.as_mut_ptr(), lerp(y0, y1, fz));
    out
}

/// The largest (`maximum`) or smallest corner value of 8 cells.
///
/// # Safety
/// The CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn corner_extreme(c: &[[f32; BATCH]; 8], maximum: bool) -> [f32; BATCH] {
    use std::arch::x86_64::*;
    let mut e = _mm256_loadu_ps(c[0].as_ptr());
    for corner in &c[1..] {
        let v = _mm256_loadu_ps(corner.as_ptr());
        e = if maximum { _mm256_max_ps(e, v) } else { _mm256_min_ps(e, v) };
    }
    let mut out = [0f32; BATCH];
    _mm256_storeu_ps(out.as_mut_ptr(), e);
    out
}

/// [`crate::volume::Sampler::cell_gradient`] of 8 cells that all lie a voxel away from every face
/// (the caller checks), in the same operation order as the scalar `interior_cell_gradient`, so
/// the same bits: `[axis][lane]`.
///
/// # Safety
/// As for [`cells`], and every lane's cell has `1 <= base[a]` and `base[a] + 2 < dims[a]` (so
/// the voxels before and after the cell along each axis exist).
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn interior_gradients<T: Voxel>(
    data: &[T],
    g: &CellGeometry,
    values: &[[f32; BATCH]; 8],
    frac: &[[f32; BATCH]; 3],
    base: &[[i32; BATCH]; 3],
) -> [[f32; BATCH]; 3] {
    use std::arch::x86_64::*;
    // Corner pairs (near, far) along each axis, as in the scalar code.
    const PAIRS: [[(usize, usize); 4]; 3] =
        [[(0, 1), (2, 3), (4, 5), (6, 7)], [(0, 2), (1, 3), (4, 6), (5, 7)], [(0, 4), (1, 5), (2, 6), (3, 7)]];
    let one = _mm256_set1_ps(1.0);
    let f: [__m256; 3] = std::array::from_fn(|a| _mm256_loadu_ps(frac[a].as_ptr()));
    let gf: [__m256; 3] = std::array::from_fn(|a| _mm256_sub_ps(one, f[a]));
    let mul = |a: __m256, b: __m256| _mm256_mul_ps(a, b);
    // trilinear_weights: [gx*gy*gz, fx*gy*gz, gx*fy*gz, fx*fy*gz, gx*gy*fz, fx*gy*fz, gx*fy*fz, fx*fy*fz]
    let w = [
        mul(mul(gf[0], gf[1]), gf[2]),
        mul(mul(f[0], gf[1]), gf[2]),
        mul(mul(gf[0], f[1]), gf[2]),
        mul(mul(f[0], f[1]), gf[2]),
        mul(mul(gf[0], gf[1]), f[2]),
        mul(mul(f[0], gf[1]), f[2]),
        mul(mul(gf[0], f[1]), f[2]),
        mul(mul(f[0], f[1]), f[2]),
    ];
    let v: [__m256; 8] = std::array::from_fn(|c| _mm256_loadu_ps(values[c].as_ptr()));
    let mut origin = _mm256_setzero_si256();
    for a in 0..3 {
        origin = _mm256_add_epi32(
            origin,
            _mm256_mullo_epi32(_mm256_loadu_si256(base[a].as_ptr().cast()), _mm256_set1_epi32(g.strides[a])),
        );
    }
    let ptr: *const u8 = data.as_ptr().cast();
    // The voxel before and after each pair along its axis: `[axis][pair]`. For 1- and 2-byte
    // voxels with i-neighbour corners, with fewer gathers: along j and k the "before" (and
    // "after") voxels of pairs 2p and 2p + 1 are i-neighbours (their near corners differ by
    // one voxel along i), one pair gather each; along i, a 1-byte voxel's before and after are
    // the two ends of the 4-byte word that starts at the before voxel.
    let paired = pairs_along_i::<T>(g);
    let mut before = [[_mm256_setzero_ps(); 4]; 3];
    let mut after = [[_mm256_setzero_ps(); 4]; 3];
    for a in 0..3 {
        let stride = _mm256_set1_epi32(g.strides[a]);
        let at = |pair: usize| _mm256_add_epi32(origin, _mm256_set1_epi32(g.corner_offset[PAIRS[a][pair].0]));
        if paired && a > 0 {
            for pair in [0, 2] {
                (before[a][pair], before[a][pair + 1]) = gather_pair::<T>(ptr, _mm256_sub_epi32(at(pair), stride));
                (after[a][pair], after[a][pair + 1]) =
                    gather_pair::<T>(ptr, _mm256_add_epi32(at(pair), _mm256_add_epi32(stride, stride)));
            }
        } else if paired && std::mem::size_of::<T>() == 1 {
            for pair in 0..4 {
                (before[a][pair], after[a][pair]) = gather_ends_u8::<T>(ptr, _mm256_sub_epi32(at(pair), stride));
            }
        } else {
            for pair in 0..4 {
                before[a][pair] = gather::<T>(ptr, _mm256_sub_epi32(at(pair), stride));
                after[a][pair] = gather::<T>(ptr, _mm256_add_epi32(at(pair), _mm256_add_epi32(stride, stride)));
            }
        }
    }
    let mut out = [[0f32; BATCH]; 3];
    for a in 0..3 {
        let mut acc = _mm256_setzero_ps();
        for (pair, &(near, far)) in PAIRS[a].iter().enumerate() {
            let (before, after) = (before[a][pair], after[a][pair]);
            // acc += w[near] * (v[far] - before) + w[far] * (after - v[near])
            let term = _mm256_add_ps(mul(w[near], _mm256_sub_ps(v[far], before)), mul(w[far], _mm256_sub_ps(after, v[near])));
            acc = _mm256_add_ps(acc, term);
        }
        _mm256_storeu_ps(out[a].as_mut_ptr(), mul(_mm256_set1_ps(0.5), acc));
    }
    out
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use crate::simd::has_avx2;
    use crate::voxel::{Voxel, BATCH};

    use super::*;
    /// The gathers read every element as `Voxel::to_f32` converts it (pairs for the 1- and 2-byte
    /// types), including the first elements of the buffer (where the 1-byte reads start at the
    /// buffer) and the last.
    fn gathers_read_each_element<T: Voxel>(make: impl Fn(usize) -> T) {
        if !has_avx2() {
            return;
        }
        let data: Vec<T> = (0..11).map(make).collect();
        let lanes = [0i32, 1, 2, 3, 5, 7, 8, 9];
        // SAFETY: AVX2 was detected; every index and index + 1 is below data.len() = 11, and the
        // buffer holds at least 4 bytes.
        let narrow = std::mem::size_of::<T>() <= 2;
        #[allow(unsafe_code)]
        let (single, (near, far)) = unsafe {
            let idx = std::arch::x86_64::_mm256_loadu_si256(lanes.as_ptr().cast());
            let mut out = [[0f32; BATCH]; 3];
            std::arch::x86_64::_mm256_storeu_ps(out[0].as_mut_ptr(), gather::<T>(data.as_ptr().cast(), idx));
            if narrow {
                let (n, f) = gather_pair::<T>(data.as_ptr().cast(), idx);
                std::arch::x86_64::_mm256_storeu_ps(out[1].as_mut_ptr(), n);
                std::arch::x86_64::_mm256_storeu_ps(out[2].as_mut_ptr(), f);
            }
            (out[0], (out[1], out[2]))
        };
        if std::mem::size_of::<T>() == 1 {
            let starts = [0i32, 1, 2, 3, 4, 5, 6, 7];
            // SAFETY: AVX2; every start + 3 is below 11.
            #[allow(unsafe_code)]
            let (first, last) = unsafe {
                let idx = std::arch::x86_64::_mm256_loadu_si256(starts.as_ptr().cast());
                let (f, l) = gather_ends_u8::<T>(data.as_ptr().cast(), idx);
                let mut out = [[0f32; BATCH]; 2];
                std::arch::x86_64::_mm256_storeu_ps(out[0].as_mut_ptr(), f);
                std::arch::x86_64::_mm256_storeu_ps(out[1].as_mut_ptr(), l);
                (out[0], out[1])
            };
            for (l, &i) in starts.iter().enumerate() {
                assert_eq!(first[l].to_bits(), data[i as usize].to_f32().to_bits(), "{} lane {l}", T::NAME);
                assert_eq!(last[l].to_bits(), data[i as usize + 3].to_f32().to_bits(), "{} lane {l}", T::NAME);
            }
        }
        for (l, &i) in lanes.iter().enumerate() {
            let i = i as usize;
            assert_eq!(single[l].to_bits(), data[i].to_f32().to_bits(), "{} lane {l}", T::NAME);
            if narrow {
                assert_eq!(near[l].to_bits(), data[i].to_f32().to_bits(), "{} lane {l}", T::NAME);
                assert_eq!(far[l].to_bits(), data[i + 1].to_f32().to_bits(), "{} lane {l}", T::NAME);
            }
        }
    }

    #[test]
    fn gathers_match_the_scalar_reads() {
        // Values with the sign bit and high bits set, so that a wrong shift or sign shows.
        gathers_read_each_element(|i| (i as u8).wrapping_mul(37).wrapping_add(200));
        gathers_read_each_element(|i| (i as i8).wrapping_mul(37).wrapping_sub(100));
        gathers_read_each_element(|i| (i as u16).wrapping_mul(9_001).wrapping_add(40_000));
        gathers_read_each_element(|i| (i as i16).wrapping_mul(9_001).wrapping_sub(20_000));
        gathers_read_each_element(|i| (i as i32).wrapping_mul(-700_001_113));
        gathers_read_each_element(|i| i as f32 * -1.75 + 0.1);
    }
}
