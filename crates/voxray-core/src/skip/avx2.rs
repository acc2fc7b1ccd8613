//! AVX2 kernels of the skip structures' batch queries (`Sampler::cells_beating_each`,
//! `near_beating_each`, `cells_drawn`, `blocks_may_beat`); the tests beside the queries compare
//! them with the portable loops bit for bit.

use crate::sample::CellGeometry;
use crate::skip::cell_bounds::NEAR_BLOCK;
use crate::skip::{CellBounds, DrawnGroups, NearGrid};
use crate::voxel::BATCH;

/// [`crate::sample::Sampler::cells_beating_each`]: the lanes whose cell's group bound beats that
/// lane's `best` (above it for MIP bounds, below for MinIP), as a bit mask.
///
/// # Safety
/// The CPU has AVX2; `g` is the geometry of a sampler over a grid whose groups are
/// `bounds.groups` (`CellBounds::groups_for`), and `bounds.q` has fewer than `i32::MAX` entries
/// (this is checked: an index out of bounds panics).
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn cells_beating_each(g: &CellGeometry, bounds: &CellBounds, p: &[[f32; BATCH]; 3], best: &[f32; BATCH]) -> u32 {
    use std::arch::x86_64::*;
    const { assert!(size_of::<super::cell_bounds::Quantum>() == 1 && super::cell_bounds::PADDING == 3) };
    // The last real entry is q.len() - 4: its 4-byte word ends in the padding.
    let idx = coarse_indices::<1>(g, bounds.groups, bounds.q.len() as i32 - 4, p, "cell group");
    // Little-endian: entry idx is the low byte of the word at byte idx.
    let word = _mm256_i32gather_epi32::<1>(bounds.q.as_ptr().cast(), idx);
    let q = _mm256_cvtepi32_ps(_mm256_and_si256(word, _mm256_set1_epi32(0xFF)));
    // decode(): lo + q * step, the same two operations.
    let bound = _mm256_add_ps(_mm256_set1_ps(bounds.lo), _mm256_mul_ps(q, _mm256_set1_ps(bounds.step)));
    lanes_beating(bound, _mm256_loadu_ps(best.as_ptr()), bounds.maximum)
}

/// [`crate::sample::Sampler::near_beating_each`]: the lanes whose cell's [`NearGrid`] bound
/// beats that lane's `best` (above it for MIP bounds, below for MinIP).
///
/// # Safety
/// The CPU has AVX2; `g` is the geometry of a sampler over the grid of `near`, which has fewer
/// than `i32::MAX` entries (the indices are checked: one out of bounds panics).
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn near_beating_each(
    g: &CellGeometry,
    near: &NearGrid,
    p: &[[f32; BATCH]; 3],
    best: &[f32; BATCH],
    maximum: bool,
) -> u32 {
    use std::arch::x86_64::*;
    const { assert!(NEAR_BLOCK == 8) };
    let idx = coarse_indices::<3>(g, near.blocks, near.values.len() as i32 - 1, p, "near block");
    lanes_beating(_mm256_i32gather_ps::<4>(near.values.as_ptr(), idx), _mm256_loadu_ps(best.as_ptr()), maximum)
}

/// [`crate::sample::Sampler::cells_drawn`]: which of the first `n` lanes' cells lie in a drawn
/// group (a bit mask, bit `l`: lane `l`).
///
/// # Safety
/// The CPU has AVX2; `g` is the geometry of a sampler over a grid whose cell groups are
/// `groups.groups`, and `groups.bits` has fewer than `i32::MAX / 32` words (this is checked:
/// an index out of bounds panics).
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn cells_drawn(g: &CellGeometry, groups: &DrawnGroups, p: &[[f32; BATCH]; 3], n: usize) -> u32 {
    use std::arch::x86_64::*;
    const { assert!(super::cell_bounds::CELL_GROUP == 2) };
    let idx = coarse_indices::<1>(g, groups.groups, groups.bits.len() as i32 * 32 - 1, p, "cell group");
    let word = _mm256_i32gather_epi32::<4>(groups.bits.as_ptr().cast(), _mm256_srli_epi32::<5>(idx));
    let bit = _mm256_and_si256(_mm256_srlv_epi32(word, _mm256_and_si256(idx, _mm256_set1_epi32(31))), _mm256_set1_epi32(1));
    let drawn = _mm256_cmpeq_epi32(bit, _mm256_set1_epi32(1));
    (_mm256_movemask_ps(_mm256_castsi256_ps(drawn)) as u32) & ((1u32 << n) - 1)
}

/// [`crate::sample::Sampler::blocks_may_beat`]: whether the block range of any of the first `n`
/// lanes' cells beats `best`.
///
/// # Safety
/// The CPU has AVX2; `g` is the geometry of a sampler over a grid of `blocks` blocks of
/// [`super::BLOCK`]³ voxels, and `ranges` has fewer than `i32::MAX / 2` entries (this
/// is checked: an index out of bounds panics).
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn blocks_may_beat(
    g: &CellGeometry,
    ranges: &[[f32; 2]],
    blocks: [usize; 3],
    p: &[[f32; BATCH]; 3],
    best: f32,
    n: usize,
    maximum: bool,
) -> bool {
    use std::arch::x86_64::*;
    const { assert!(super::BLOCK == 8) };
    let idx = coarse_indices::<3>(g, blocks, ranges.len() as i32 - 1, p, "block");
    // [min, max] per block: float 2b is the minimum, 2b + 1 the maximum.
    let at = _mm256_add_epi32(_mm256_slli_epi32::<1>(idx), _mm256_set1_epi32(i32::from(maximum)));
    let bound = _mm256_i32gather_ps::<4>(ranges.as_ptr().cast(), at);
    lanes_beating(bound, _mm256_set1_ps(best), maximum) & ((1u32 << n) - 1) != 0
}

/// Per lane, the linear index of the coarse cell that holds the lane's cell, in a grid of `dims`
/// coarse cells of `2^SHIFT` cells per edge (2x2x2-cell groups, 8³ blocks): the cell base
/// exactly as [`cells`] computes it, shifted. Checked to lie in `0..=last` (an index out of
/// bounds panics, naming `what`).
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn coarse_indices<const SHIFT: i32>(
    g: &CellGeometry,
    dims: [usize; 3],
    last: i32,
    p: &[[f32; BATCH]; 3],
    what: &str,
) -> std::arch::x86_64::__m256i {
    use std::arch::x86_64::*;
    let strides = [1, dims[0] as i32, (dims[0] * dims[1]) as i32];
    let mut idx = _mm256_setzero_si256();
    for a in 0..3 {
        let x = _mm256_min_ps(_mm256_max_ps(_mm256_loadu_ps(p[a].as_ptr()), _mm256_setzero_ps()), _mm256_set1_ps(g.max_index[a]));
        let b = _mm256_min_epi32(_mm256_cvttps_epi32(x), _mm256_set1_epi32(g.max_base[a]));
        idx = _mm256_add_epi32(idx, _mm256_mullo_epi32(_mm256_srli_epi32::<SHIFT>(b), _mm256_set1_epi32(strides[a])));
    }
    let outside =
        _mm256_or_si256(_mm256_cmpgt_epi32(idx, _mm256_set1_epi32(last)), _mm256_cmpgt_epi32(_mm256_setzero_si256(), idx));
    assert!(_mm256_testz_si256(outside, outside) == 1, "{what} index out of bounds");
    idx
}

/// The lanes whose `bound` beats their `best`: above it (`maximum`) or below it, as a bit mask.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn lanes_beating(bound: std::arch::x86_64::__m256, best: std::arch::x86_64::__m256, maximum: bool) -> u32 {
    use std::arch::x86_64::*;
    let beats = if maximum { _mm256_cmp_ps::<_CMP_GT_OQ>(bound, best) } else { _mm256_cmp_ps::<_CMP_LT_OQ>(bound, best) };
    _mm256_movemask_ps(beats) as u32
}
