//! AVX2 kernels of [`super::ScalarLut`]'s batch lookups (their portable twins are the lane
//! loops in `lut.rs`, which the tests there compare with these bit for bit).

use crate::voxel::BATCH;

/// What the table kernels ([`lookup_step_if_visible`], [`classify_first_sums`]) need of a
/// [`super::ScalarLut`], over one of its tables of `E` per entry.
#[derive(Clone, Copy, Debug)]
pub struct LutGeometry<E> {
    pub table: *const E,
    pub entries: usize,
    pub lo: f32,
    pub scale: f32,
    pub last: f32,
    pub labels: bool,
}

/// Where each lane's value falls in the table of `t`, as `ScalarLut::locate` finds it: the entry
/// below, the entry above (the same one for labels) and the weight of the one above (0 for
/// labels).
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn locate<E>(
    t: &LutGeometry<E>,
    v: &[f32; BATCH],
) -> (std::arch::x86_64::__m256i, std::arch::x86_64::__m256i, std::arch::x86_64::__m256) {
    use std::arch::x86_64::*;
    let x = _mm256_mul_ps(_mm256_sub_ps(_mm256_loadu_ps(v.as_ptr()), _mm256_set1_ps(t.lo)), _mm256_set1_ps(t.scale));
    let x = _mm256_min_ps(_mm256_max_ps(x, _mm256_setzero_ps()), _mm256_set1_ps(t.last));
    if t.labels {
        let i = _mm256_cvttps_epi32(_mm256_add_ps(x, _mm256_set1_ps(0.5)));
        (i, i, _mm256_setzero_ps())
    } else {
        let i = _mm256_cvttps_epi32(x);
        let j = _mm256_min_epi32(_mm256_add_epi32(i, _mm256_set1_epi32(1)), _mm256_set1_epi32(t.entries as i32 - 1));
        (i, j, _mm256_sub_ps(x, _mm256_cvtepi32_ps(i)))
    }
}

/// [`super::ScalarLut::lookup_step`] of 8 values, `[channel][lane]`, same bits; or
/// `None` when none of the first `n` lanes has a non-zero opacity (`n = 0`: always the entries).
/// The opacities are gathered first, so an all-transparent batch costs a quarter of the table
/// reads.
///
/// # Safety
/// The CPU has AVX2; `t` describes a live table of `t.entries` entries (at most 2^24), and
/// `t.last = entries - 1`.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn lookup_step_if_visible(t: &LutGeometry<[f32; 4]>, v: &[f32; BATCH], n: usize) -> Option<[[f32; BATCH]; 4]> {
    use std::arch::x86_64::*;
    let (below, above, w) = locate(t, v);
    let (below, above) = (_mm256_slli_epi32::<2>(below), _mm256_slli_epi32::<2>(above));
    let channel = |ch: i32| {
        let c = _mm256_set1_epi32(ch);
        let a = _mm256_i32gather_ps::<4>(t.table.cast(), _mm256_add_epi32(below, c));
        let b = _mm256_i32gather_ps::<4>(t.table.cast(), _mm256_add_epi32(above, c));
        _mm256_add_ps(a, _mm256_mul_ps(_mm256_sub_ps(b, a), w))
    };
    let alpha = channel(3);
    if n > 0 {
        let visible = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(alpha, _mm256_setzero_ps())) as u32;
        if visible & ((1u32 << n) - 1) == 0 {
            return None;
        }
    }
    // The colours: each lane's two entries as whole 16-byte loads, turned into channel vectors by
    // a 4x4 transpose per half (16 loads instead of 6 gathers of 8).
    let (mut ib, mut ia) = ([0i32; BATCH], [0i32; BATCH]);
    _mm256_storeu_si256(ib.as_mut_ptr().cast(), below);
    _mm256_storeu_si256(ia.as_mut_ptr().cast(), above);
    let channels = |index: &[i32; BATCH]| -> [__m256; 3] {
        // `index` is in floats (entry * 4).
        let entry = |l: usize| _mm_loadu_ps(t.table.cast::<f32>().add(index[l] as usize));
        let r: [__m256; 4] = std::array::from_fn(|l| _mm256_set_m128(entry(l + 4), entry(l)));
        let t0 = _mm256_unpacklo_ps(r[0], r[1]);
        let t1 = _mm256_unpackhi_ps(r[0], r[1]);
        let t2 = _mm256_unpacklo_ps(r[2], r[3]);
        let t3 = _mm256_unpackhi_ps(r[2], r[3]);
        [_mm256_shuffle_ps::<0x44>(t0, t2), _mm256_shuffle_ps::<0xEE>(t0, t2), _mm256_shuffle_ps::<0x44>(t1, t3)]
    };
    let (a, b) = (channels(&ib), channels(&ia));
    let mut out = [[0f32; BATCH]; 4];
    _mm256_storeu_ps(out[3].as_mut_ptr(), alpha);
    for ch in 0..3 {
        _mm256_storeu_ps(out[ch].as_mut_ptr(), _mm256_add_ps(a[ch], _mm256_mul_ps(_mm256_sub_ps(b[ch], a[ch]), w)));
    }
    Some(out)
}

/// [`super::ScalarLut::classify_first_sums`]: per lane, `Σ w[c] · alpha` and
/// `Σ w[c] · alpha · rgb` over the 8 corners in order, each corner's entry located and
/// interpolated as `ScalarLut::lookup` does (labels: the nearest entry, lerped with itself at
/// t = 0, as there), so the same bits.
///
/// # Safety
/// The CPU has AVX2; `t` describes a live table of `t.entries` entries (at most 2^24), and
/// `t.last = entries - 1`.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn classify_first_sums(
    t: &LutGeometry<super::LutEntry>,
    values: &[[f32; BATCH]; 8],
    w: &[[f32; BATCH]; 8],
) -> ([f32; BATCH], [[f32; BATCH]; 3]) {
    use std::arch::x86_64::*;
    const FLOATS: i32 = (size_of::<super::LutEntry>() / 4) as i32;
    const { assert!(FLOATS == 5) };
    if t.labels {
        return classify_first_label_sums(t, values, w);
    }
    let base = t.table.cast::<f32>();
    let mut a_sum = _mm256_setzero_ps();
    let mut c_sum = [_mm256_setzero_ps(); 3];
    for c in 0..8 {
        let (below, above, tw) = locate(t, &values[c]);
        let (below, above) =
            (_mm256_mullo_epi32(below, _mm256_set1_epi32(FLOATS)), _mm256_mullo_epi32(above, _mm256_set1_epi32(FLOATS)));
        // LutEntry::lerp of one field (labels: the entry with itself, as there).
        let field = |f: i32| {
            let a = _mm256_i32gather_ps::<4>(base, _mm256_add_epi32(below, _mm256_set1_epi32(f)));
            let b = if t.labels { a } else { _mm256_i32gather_ps::<4>(base, _mm256_add_epi32(above, _mm256_set1_epi32(f))) };
            _mm256_add_ps(a, _mm256_mul_ps(_mm256_sub_ps(b, a), tw))
        };
        let wa = _mm256_mul_ps(_mm256_loadu_ps(w[c].as_ptr()), field(4));
        a_sum = _mm256_add_ps(a_sum, wa);
        for (ch, sum) in c_sum.iter_mut().enumerate() {
            *sum = _mm256_add_ps(*sum, _mm256_mul_ps(wa, field(ch as i32)));
        }
    }
    let mut out = ([0f32; BATCH], [[0f32; BATCH]; 3]);
    _mm256_storeu_ps(out.0.as_mut_ptr(), a_sum);
    for ch in 0..3 {
        _mm256_storeu_ps(out.1[ch].as_mut_ptr(), c_sum[ch]);
    }
    out
}

/// [`classify_first_sums`] for a label table, same bits: a cell that straddles labels mostly
/// holds two ids (a boundary between two regions), so each lane's entries are gathered for two
/// ids only, corner 0's and one that differs from it, and every corner holding one of them takes
/// that entry (a lookup is a pure function of the id). A corner where some lane holds a third
/// id gathers its own entries, as [`classify_first_sums`] does. The sums are taken over the
/// corners in order with the same operations, and each field is the label lookup's lerp of the
/// entry with itself at t = 0.
///
/// # Safety
/// As [`classify_first_sums`], with `t.labels`.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn classify_first_label_sums(
    t: &LutGeometry<super::LutEntry>,
    values: &[[f32; BATCH]; 8],
    w: &[[f32; BATCH]; 8],
) -> ([f32; BATCH], [[f32; BATCH]; 3]) {
    use std::arch::x86_64::*;
    const FLOATS: i32 = (size_of::<super::LutEntry>() / 4) as i32;
    // The fields a sum reads: the colour's three, then the raw opacity.
    const FIELDS: [i32; 4] = [0, 1, 2, 4];
    let base = t.table.cast::<f32>();
    // The entry fields of each lane's id in `v` (its lerp with itself at t = 0, as `locate` gives
    // labels).
    let entry = |v: &[f32; BATCH]| -> [__m256; 4] {
        let (below, _, tw) = locate(t, v);
        let below = _mm256_mullo_epi32(below, _mm256_set1_epi32(FLOATS));
        FIELDS.map(|f| {
            let a = _mm256_i32gather_ps::<4>(base, _mm256_add_epi32(below, _mm256_set1_epi32(f)));
            _mm256_add_ps(a, _mm256_mul_ps(_mm256_sub_ps(a, a), tw))
        })
    };
    let v0 = _mm256_loadu_ps(values[0].as_ptr());
    // The second id of each lane: the last corner's that differs from corner 0's (corner 0's
    // own where all agree).
    let mut v1 = v0;
    for corner in &values[1..] {
        let vc = _mm256_loadu_ps(corner.as_ptr());
        v1 = _mm256_blendv_ps(v1, vc, _mm256_cmp_ps::<_CMP_NEQ_UQ>(vc, v0));
    }
    let mut second = [0f32; BATCH];
    _mm256_storeu_ps(second.as_mut_ptr(), v1);
    let (e0, e1) = (entry(&values[0]), entry(&second));
    let mut a_sum = _mm256_setzero_ps();
    let mut c_sum = [_mm256_setzero_ps(); 3];
    for c in 0..8 {
        let vc = _mm256_loadu_ps(values[c].as_ptr());
        let is0 = _mm256_cmp_ps::<_CMP_EQ_OQ>(vc, v0);
        let known = _mm256_or_ps(is0, _mm256_cmp_ps::<_CMP_EQ_OQ>(vc, v1));
        let e = if _mm256_movemask_ps(known) == 0xff {
            [0, 1, 2, 3].map(|f| _mm256_blendv_ps(e1[f], e0[f], is0))
        } else {
            entry(&values[c])
        };
        let wa = _mm256_mul_ps(_mm256_loadu_ps(w[c].as_ptr()), e[3]);
        a_sum = _mm256_add_ps(a_sum, wa);
        for (ch, sum) in c_sum.iter_mut().enumerate() {
            *sum = _mm256_add_ps(*sum, _mm256_mul_ps(wa, e[ch]));
        }
    }
    let mut out = ([0f32; BATCH], [[0f32; BATCH]; 3]);
    _mm256_storeu_ps(out.0.as_mut_ptr(), a_sum);
    for ch in 0..3 {
        _mm256_storeu_ps(out.1[ch].as_mut_ptr(), c_sum[ch]);
    }
    out
}
