//! Run-time CPU feature detection for the AVX2 kernels (which sit beside their portable twins:
//! `sample/avx2.rs`, `transfer/avx2.rs`, `skip/avx2.rs`), and a prefetch hint.

/// Asks the CPU to bring the cache line holding `p` into L1, without waiting for it: a read
/// issued early whose value is used later, where a plain load would hold up what depends on it.
/// Any address is allowed (a prefetch never faults); elsewhere than on x86-64 it does nothing.
#[inline(always)]
pub fn prefetch<T>(p: *const T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch is a hint: it reads nothing the program sees and cannot fault, whatever
    // the address (SSE is part of x86-64's baseline).
    #[allow(unsafe_code)]
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(p.cast());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

/// Whether this CPU has what the AVX2 paths use (AVX2, FMA, BMI1/2, LZCNT: x86-64-v3).
pub fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma")
            && std::arch::is_x86_feature_detected!("bmi1")
            && std::arch::is_x86_feature_detected!("bmi2")
            && std::arch::is_x86_feature_detected!("lzcnt")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
