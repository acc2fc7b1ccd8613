//! What happens at a scattering event: the Henyey–Greenstein phase function (evaluation and
//! exact sampling) and the surface BRDF of the hybrid model (Lambert plus normalised
//! Blinn–Phong), with the local frame they are sampled in.

use crate::math::{self, Vec3};
use std::f64::consts::PI;

/// Henyey–Greenstein phase function `p(cos θ) = (1 - g²) / (4π (1 + g² - 2g cos θ)^1.5)`, where
/// `θ` is the angle between the incoming travel direction and the scattered one (`g > 0`: forward
/// scattering). It integrates to 1 over the sphere.
#[inline]
pub fn hg_eval(g: f64, cos_theta: f64) -> f64 {
    let denom = 1.0 + g * g - 2.0 * g * cos_theta;
    (1.0 - g * g) / (4.0 * PI * denom * denom.sqrt())
}

/// `cos θ` of a direction drawn from the HG phase function with `u` uniform in `[0, 1)` (the
/// inverse of its cumulative distribution).
#[inline]
pub fn hg_sample_cos(g: f64, u: f64) -> f64 {
    if g.abs() < 1e-3 {
        return 1.0 - 2.0 * u;
    }
    let s = (1.0 - g * g) / (1.0 - g + 2.0 * g * u);
    ((1.0 + g * g - s * s) / (2.0 * g)).clamp(-1.0, 1.0)
}

/// A unit vector at `cos θ` from the unit `axis` and azimuth `2π u`.
pub fn around(axis: Vec3, cos_theta: f64, u: f64) -> Vec3 {
    let (t, b) = basis(axis);
    let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
    let phi = 2.0 * PI * u;
    let v = math::add(math::scale(t, sin_theta * phi.cos()), math::scale(b, sin_theta * phi.sin()));
    math::add(v, math::scale(axis, cos_theta))
}

/// Two unit vectors completing the unit `n` to a right-handed orthonormal frame (Duff et al. 2017).
pub fn basis(n: Vec3) -> (Vec3, Vec3) {
    let sign = 1f64.copysign(n[2]);
    let a = -1.0 / (sign + n[2]);
    let b = n[0] * n[1] * a;
    ([1.0 + sign * n[0] * n[0] * a, sign * b, -sign * n[0]], [b, sign + n[1] * n[1] * a, -n[1]])
}

/// A direction drawn from the HG phase function for a path travelling along `dir`.
pub fn hg_sample(g: f64, dir: Vec3, u1: f64, u2: f64) -> Vec3 {
    around(dir, hg_sample_cos(g, u1), u2)
}

/// The surface model of the hybrid scattering: `f = (1 - ks) albedo / π + ks (n + 2) / (2π)
/// cos^n θ_h` (Lambert plus the energy-normalised Blinn–Phong lobe, white), for the normal `n`
/// facing the outgoing direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Surface {
    pub specular: f64,
    pub shininess: f64,
}

impl Surface {
    /// The BRDF times `cos θ_i` for light arriving from `wi`, leaving towards `wo` (both unit,
    /// pointing away from the point), per colour channel; 0 below the surface.
    pub fn eval_cos(&self, albedo: [f64; 3], n: Vec3, wo: Vec3, wi: Vec3) -> [f64; 3] {
        let cos_i = math::dot(n, wi);
        if cos_i <= 0.0 {
            return [0.0; 3];
        }
        let spec = match math::normalize(math::add(wo, wi)) {
            Some(h) => self.specular * (self.shininess + 2.0) / (2.0 * PI) * math::dot(n, h).max(0.0).powf(self.shininess),
            None => 0.0,
        };
        albedo.map(|a| ((1.0 - self.specular) * a / PI + spec) * cos_i)
    }

    /// The density (per solid angle) with which [`Surface::sample`] draws `wi`.
    pub fn pdf(&self, n: Vec3, wo: Vec3, wi: Vec3) -> f64 {
        let cos_i = math::dot(n, wi);
        if cos_i <= 0.0 {
            return 0.0;
        }
        let diffuse = cos_i / PI;
        let spec = match math::normalize(math::add(wo, wi)) {
            Some(h) if math::dot(wo, h) > 0.0 => {
                let cos_h = math::dot(n, h).max(0.0);
                (self.shininess + 1.0) / (2.0 * PI) * cos_h.powf(self.shininess) / (4.0 * math::dot(wo, h))
            }
            _ => 0.0,
        };
        (1.0 - self.specular) * diffuse + self.specular * spec
    }

    /// A direction for the next segment: cosine-weighted with probability `1 - ks`, else about
    /// the Blinn–Phong half vector; `None` when it falls below the surface.
    pub fn sample(&self, n: Vec3, wo: Vec3, u0: f64, u1: f64, u2: f64) -> Option<Vec3> {
        let wi = if u0 >= self.specular {
            around(n, u1.sqrt(), u2)
        } else {
            let h = around(n, u1.powf(1.0 / (self.shininess + 1.0)), u2);
            math::sub(math::scale(h, 2.0 * math::dot(wo, h)), wo)
        };
        (math::dot(n, wi) > 0.0).then_some(wi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::path::rng::Rng;

    /// HG integrates to 1, and the histogram of sampled cosines matches its density in every
    /// bin: chi-square over 20 bins of n = 100000 samples against the 0.999 quantile of chi²(19)
    /// (43.8), so the test fails by chance once in a thousand seeds; the seed is fixed.
    #[test]
    fn hg_sampling_matches_its_density() {
        for g in [-0.6, 0.0, 0.3, 0.85] {
            let m = 20000;
            let integral: f64 =
                (0..m).map(|i| hg_eval(g, -1.0 + 2.0 * (i as f64 + 0.5) / m as f64) * 2.0 * PI * 2.0 / m as f64).sum();
            assert!((integral - 1.0).abs() < 1e-3, "g {g}: integral {integral}");
            let bins = 20;
            let n = 100_000;
            let mut counts = vec![0f64; bins];
            let mut rng = Rng::new(11, 0, 0);
            for _ in 0..n {
                let c = hg_sample_cos(g, rng.uniform());
                counts[(((c + 1.0) / 2.0 * bins as f64) as usize).min(bins - 1)] += 1.0;
            }
            let mut chi2 = 0.0;
            for (b, &seen) in counts.iter().enumerate() {
                // The probability of the bin by the midpoint rule on a fine sub-grid.
                let (lo, hi) = (-1.0 + 2.0 * b as f64 / bins as f64, -1.0 + 2.0 * (b + 1) as f64 / bins as f64);
                let sub = 200;
                let p: f64 = (0..sub)
                    .map(|i| hg_eval(g, lo + (hi - lo) * (i as f64 + 0.5) / sub as f64) * 2.0 * PI * (hi - lo) / sub as f64)
                    .sum();
                let expected = p * n as f64;
                chi2 += (seen - expected).powi(2) / expected;
            }
            assert!(chi2 < 43.8, "g {g}: chi-square {chi2}");
        }
    }

    /// Sampled directions have the HG mean cosine g about the travel direction, and the frame is
    /// orthonormal for any axis, including -z (the branch of the construction).
    #[test]
    fn hg_directions_have_mean_cosine_g() {
        let g = 0.5;
        let dir = math::normalize([0.3, -0.2, -0.9]).expect("unit");
        let mut rng = Rng::new(3, 1, 2);
        let n = 100_000;
        let mean: f64 = (0..n).map(|_| math::dot(hg_sample(g, dir, rng.uniform(), rng.uniform()), dir)).sum::<f64>() / n as f64;
        assert!((mean - g).abs() < 0.01, "mean cosine {mean}");
        for axis in [[0.0, 0.0, -1.0], [0.0, 0.0, 1.0], dir] {
            let (t, b) = basis(axis);
            for (x, y) in [(t, b), (t, axis), (b, axis)] {
                assert!(math::dot(x, y).abs() < 1e-12);
            }
            assert!((math::norm(t) - 1.0).abs() < 1e-12 && (math::norm(b) - 1.0).abs() < 1e-12);
        }
    }

    /// The surface estimator `f cos / pdf` averages to the directional albedo computed by
    /// quadrature: for pure Lambert exactly the albedo (energy is conserved, as the white furnace
    /// needs), and with a specular lobe the Monte Carlo mean agrees with the integral.
    #[test]
    fn surface_sampling_is_unbiased() {
        let n = [0.0, 0.0, 1.0];
        let wo = math::normalize([0.4, 0.0, 0.8]).expect("unit");
        for s in [Surface { specular: 0.0, shininess: 10.0 }, Surface { specular: 0.3, shininess: 20.0 }] {
            let mut rng = Rng::new(5, 0, 0);
            let count = 200_000;
            let mut sum = 0.0;
            for _ in 0..count {
                if let Some(wi) = s.sample(n, wo, rng.uniform(), rng.uniform(), rng.uniform()) {
                    sum += s.eval_cos([1.0; 3], n, wo, wi)[0] / s.pdf(n, wo, wi);
                }
            }
            let mc = sum / count as f64;
            // The integral over the hemisphere on a (cos θ, φ) grid.
            let (nt, np) = (400, 400);
            let mut quad = 0.0;
            for i in 0..nt {
                let c = (i as f64 + 0.5) / nt as f64;
                for j in 0..np {
                    let wi = around(n, c, (j as f64 + 0.5) / np as f64);
                    quad += s.eval_cos([1.0; 3], n, wo, wi)[0] / (nt * np) as f64 * 2.0 * PI;
                }
            }
            assert!((mc - quad).abs() < 0.01, "{s:?}: Monte Carlo {mc}, quadrature {quad}");
            if s.specular == 0.0 {
                assert!((mc - 1.0).abs() < 1e-9, "Lambert weight {mc}");
            }
        }
    }
}
