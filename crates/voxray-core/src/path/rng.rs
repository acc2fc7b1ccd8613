//! Counter-based random numbers: every number is a hash of (seed, pixel, sample index, bounce,
//! draw count), so a pixel's path does not depend on which thread traced it, in which order, or
//! on which engine (the WGSL port computes the same `u32`s).
//!
//! The hash is the PCG-RXS-M-XS permutation used as a hash (Jarzynski and Olano, "Hash Functions
//! for GPU Rendering", JCGT 2020), nested once per input: a bijection on `u32` with good
//! avalanche, cheap on both engines.

/// The PCG hash of one word.
#[inline(always)]
pub fn pcg(v: u32) -> u32 {
    let state = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

/// The random numbers of one sample of one pixel.
#[derive(Clone, Copy, Debug)]
pub struct Rng {
    /// Hash of (seed, pixel, sample).
    path: u32,
    /// Hash of `path` and the bounce.
    key: u32,
    /// Numbers drawn in this bounce so far.
    counter: u32,
}

impl Rng {
    /// The stream of sample `sample` of pixel `pixel` (`y * width + x`), at bounce 0.
    pub fn new(seed: u32, pixel: u32, sample: u32) -> Self {
        let path = pcg(seed ^ pcg(pixel ^ pcg(sample)));
        let mut rng = Rng { path, key: 0, counter: 0 };
        rng.bounce(0);
        rng
    }

    /// Restarts the stream for bounce `bounce`: the numbers of a bounce do not depend on how many
    /// the bounces before it drew.
    pub fn bounce(&mut self, bounce: u32) {
        self.key = pcg(self.path ^ pcg(bounce.wrapping_add(0x9e37_79b9)));
        self.counter = 0;
    }

    /// The next raw word.
    #[inline(always)]
    pub fn next_u32(&mut self) -> u32 {
        let h = pcg(self.key.wrapping_add(pcg(self.counter)));
        self.counter = self.counter.wrapping_add(1);
        h
    }

    /// A uniform number in `[0, 1)` with 24 random bits (exact in f32 and f64).
    #[inline(always)]
    pub fn uniform(&mut self) -> f64 {
        f64::from(self.next_u32() >> 8) * (1.0 / 16_777_216.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The stream is a function of its inputs only, and changing any input changes it; its mean
    /// and variance are those of U(0, 1) (n = 200000: the standard error of the mean is 6.5e-4,
    /// so the 5-sigma bound fails by chance with probability below 1e-6).
    #[test]
    fn streams_are_reproducible_distinct_and_uniform() {
        let draw = |seed, pixel, sample, bounce| {
            let mut r = Rng::new(seed, pixel, sample);
            r.bounce(bounce);
            (0..4).map(|_| r.next_u32()).collect::<Vec<_>>()
        };
        assert_eq!(draw(1, 2, 3, 4), draw(1, 2, 3, 4));
        for other in [draw(2, 2, 3, 4), draw(1, 3, 3, 4), draw(1, 2, 4, 4), draw(1, 2, 3, 5)] {
            assert_ne!(other, draw(1, 2, 3, 4));
        }
        let n = 200_000u32;
        let (mut sum, mut sq) = (0.0, 0.0);
        for i in 0..n {
            let u = Rng::new(7, i, i / 3).uniform();
            assert!((0.0..1.0).contains(&u));
            sum += u;
            sq += u * u;
        }
        let mean = sum / f64::from(n);
        let var = sq / f64::from(n) - mean * mean;
        assert!((mean - 0.5).abs() < 5.0 * (1.0f64 / 12.0 / f64::from(n)).sqrt(), "mean {mean}");
        assert!((var - 1.0 / 12.0).abs() < 2e-3, "variance {var}");
    }
}
