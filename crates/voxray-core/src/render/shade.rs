//! Gradients and shading: world gradients of the scalar, gradient opacity, and VTK's Phong
//! headlight, one sample or a batch at a time.

use crate::property::Interpolation;
use crate::render::RayCaster;
use crate::transfer::PiecewiseFunction;
use crate::voxel::{Voxel, BATCH};

impl<T: Voxel> RayCaster<'_, T> {
    /// World-space gradient of the scalar by central differences one voxel either side (one-sided
    /// at the faces), with the property's interpolation, as VTK's GPU mapper computes it.
    pub(crate) fn scalar_gradient(&self, p: [f32; 3]) -> [f32; 3] {
        let g_index = match self.property.interpolation {
            Interpolation::Linear | Interpolation::SmoothLabels => self.sampler.cell_gradient(&self.sampler.cell(p)),
            Interpolation::Nearest => self.sampler.voxel_gradient(self.sampler.nearest_index(p)),
        };
        self.world_gradient(g_index)
    }

    #[inline(always)]
    pub(crate) fn world_gradient(&self, g: [f32; 3]) -> [f32; 3] {
        let m = &self.world_grad_from_index_grad;
        [
            m[0][0] * g[0] + m[0][1] * g[1] + m[0][2] * g[2],
            m[1][0] * g[0] + m[1][1] * g[1] + m[1][2] * g[2],
            m[2][0] * g[0] + m[2][1] * g[1] + m[2][2] * g[2],
        ]
    }

    /// [`RayCaster::shade`] of every lane (`[channel][lane]` colours, `[axis][lane]` gradients),
    /// the same operations per lane, as selects instead of branches.
    #[inline(always)]
    pub(crate) fn shade_batch(&self, rgb: &mut [[f32; BATCH]; 3], g: &[[f32; BATCH]; 3], to_eye: [f32; 3]) {
        let s = &self.property.shading;
        let mut diffuse = [0f32; BATCH];
        let mut cos_2theta = [0f32; BATCH];
        let mut lit = [false; BATCH];
        for l in 0..BATCH {
            let len = (g[0][l] * g[0][l] + g[1][l] * g[1][l] + g[2][l] * g[2][l]).sqrt();
            let ndl = ((g[0][l] * to_eye[0] + g[1][l] * to_eye[1] + g[2][l] * to_eye[2]) / len).abs();
            lit[l] = len > 0.0;
            diffuse[l] = if lit[l] { ndl } else { 0.0 };
            cos_2theta[l] = 2.0 * ndl * ndl - 1.0;
        }
        let powered = match self.specular_power_int {
            Some(n) => powi_batch(cos_2theta, n),
            None => {
                let mut p = cos_2theta;
                for v in &mut p {
                    *v = v.powf(s.specular_power);
                }
                p
            }
        };
        for l in 0..BATCH {
            // Not `cos_2theta > 0`: as in `shade`, a NaN takes the power (and stays NaN).
            #[allow(clippy::neg_cmp_op_on_partial_ord)]
            let specular = if lit[l] && !(cos_2theta[l] <= 0.0) { powered[l] } else { 0.0 };
            let k = s.ambient + s.diffuse * diffuse[l];
            let add = s.specular * specular;
            for c in rgb.iter_mut() {
                c[l] = (k * c[l] + add).clamp(0.0, 1.0);
            }
        }
    }

    /// Gradient-opacity factor for a world gradient `g`, whose length times `scale` is the
    /// function's argument: [`RayCaster::gradient_magnitude_scale`] for the scalar's gradients,
    /// [`RayCaster::mean_spacing`] for label indicators.
    #[inline]
    pub(crate) fn gradient_opacity_factor(&self, go: &PiecewiseFunction, g: [f32; 3], scale: f32) -> f32 {
        let magnitude = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt() * scale;
        go.eval(magnitude as f64)[0] as f32
    }

    /// Phong shading with VTK's GPU default light: a headlight (light and view direction both
    /// `to_eye`), two-sided, white. `gradient` is any vector along the surface normal (its sign
    /// does not matter with two-sided lighting); zero leaves the ambient term only. `p`: the
    /// index-space sample, which the frame's lighting rays (shadows, AO) start from.
    #[inline]
    pub(crate) fn shade(&self, rgb: [f32; 3], gradient: [f32; 3], to_eye: [f32; 3], p: [f32; 3]) -> [f32; 3] {
        if let Some(hook) = &self.lit {
            return self.shade_lit(hook, rgb, gradient, to_eye, p);
        }
        let s = &self.property.shading;
        let (diffuse, specular) = self.headlight_terms(gradient, to_eye);
        let k = s.ambient + s.diffuse * diffuse;
        let add = s.specular * specular;
        [(k * rgb[0] + add).clamp(0.0, 1.0), (k * rgb[1] + add).clamp(0.0, 1.0), (k * rgb[2] + add).clamp(0.0, 1.0)]
    }

    /// The headlight's diffuse `|n·v|` and specular `cos(2θ)^p` factors (0 for a zero gradient).
    #[inline]
    pub(crate) fn headlight_terms(&self, gradient: [f32; 3], to_eye: [f32; 3]) -> (f32, f32) {
        let s = &self.property.shading;
        let len = (gradient[0] * gradient[0] + gradient[1] * gradient[1] + gradient[2] * gradient[2]).sqrt();
        if len > 0.0 {
            let ndl = ((gradient[0] * to_eye[0] + gradient[1] * to_eye[1] + gradient[2] * to_eye[2]) / len).abs();
            // The reflected headlight against the view direction: cos(2θ) = 2 cos²θ - 1.
            let cos_2theta = 2.0 * ndl * ndl - 1.0;
            let spec = if cos_2theta <= 0.0 {
                0.0
            } else if let Some(n) = self.specular_power_int {
                // Integer powers (VTK's default is 10) by multiplication: far cheaper than powf.
                powi_inline(cos_2theta, n)
            } else {
                cos_2theta.powf(s.specular_power)
            };
            (ndl, spec)
        } else {
            (0.0, 0.0)
        }
    }
}

/// [`powi_inline`] of every lane: the same multiplications in the same order.
#[inline(always)]
pub(crate) fn powi_batch(mut x: [f32; BATCH], n: i32) -> [f32; BATCH] {
    let mut b = n.unsigned_abs();
    let mut r = [1.0f32; BATCH];
    loop {
        if b & 1 != 0 {
            for l in 0..BATCH {
                r[l] *= x[l];
            }
        }
        b /= 2;
        if b == 0 {
            break;
        }
        for v in &mut x {
            *v *= *v;
        }
    }
    if n < 0 {
        for v in &mut r {
            *v = 1.0 / *v;
        }
    }
    r
}

/// `x^n` by square-and-multiply, the loop of compiler-rt's `__powisf2` (which `f32::powi` calls
/// out of line), so the same bits, inlined into the shading of every visible sample.
#[inline(always)]
pub(crate) fn powi_inline(mut x: f32, n: i32) -> f32 {
    let mut b = n.unsigned_abs();
    let mut r = 1.0f32;
    loop {
        if b & 1 != 0 {
            r *= x;
        }
        b /= 2;
        if b == 0 {
            break;
        }
        x *= x;
    }
    if n < 0 {
        1.0 / r
    } else {
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    /// The inlined power gives `f32::powi`'s bits (compiler-rt's loop) for the specular powers
    /// shading uses.
    #[test]
    fn powi_inline_matches_powi() {
        for n in -3..=128 {
            for i in 0..=1000 {
                let x = i as f32 / 1000.0;
                let (ours, std) = (powi_inline(x, n), std::hint::black_box(x).powi(std::hint::black_box(n)));
                assert_eq!(ours.to_bits(), std.to_bits(), "{x}^{n}: {ours} vs {std}");
            }
        }
    }
}
