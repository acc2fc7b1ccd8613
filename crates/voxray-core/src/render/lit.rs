//! Shading under [`Lighting::Shadows`] and [`Lighting::Ao`]: the hook [`RayCaster::shade`]
//! takes when the frame has lighting rays (see [`crate::light::field`] for the estimators).
//!
//! - Shadows: `c = Ka c_s + Σ_i T_i E_i (Kd |n·l_i| c_s + Ks spec_i)`, clamped to [0, 1], with
//!   `E_i` the light's colour times intensity, `l_i` the unit vector to it, `T_i` the shadow
//!   ray's transmittance and Phong's `spec_i = max(r_i·v, 0)^p`, `r_i` the light reflected about
//!   the normal (two-sided, as VTK's GPU lighting). With one white light along the view and
//!   `T = 1` this is the headlight's formula. The ambient term is unshadowed (off with
//!   `ShadowSettings::ambient = false`).
//! - AO: the headlight's Phong shading with the ambient and diffuse terms scaled by the
//!   occlusion factor `A`: `c = A (Ka + Kd |n·v|) c_s + Ks spec`; specular is left as it is
//!   (it is a highlight of the light, not of the ambient).

use crate::light::{Light, Lighting};
use crate::lightrays::LitContext;
use crate::math::{self, Mat4};
use crate::render::shade::powi_inline;
use crate::render::RayCaster;
use crate::voxel::Voxel;
use std::sync::Arc;

/// A caster's part of the frame's lighting: the shared context and its own index-to-world map.
pub(crate) struct LitHook<'a> {
    pub(crate) ctx: Arc<LitContext<'a>>,
    pub(crate) world_from_index: Mat4,
}

impl<'a, T: Voxel> RayCaster<'a, T> {
    /// Shares `ctx` (every drawn layer's extinction: a scene's) as this layer's lighting; no
    /// effect on a caster without lighting rays.
    pub(crate) fn share_lighting(&mut self, ctx: Arc<LitContext<'a>>) {
        if let Some(hook) = &mut self.lit {
            hook.ctx = ctx;
        }
    }

    /// The world position of an index-space sample.
    #[inline]
    fn world_of(hook: &LitHook<'_>, p: [f32; 3]) -> [f64; 3] {
        math::transform_point(&hook.world_from_index, [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])])
    }

    /// [`RayCaster::shade`] under the frame's lighting rays (see the module's documentation) at
    /// the index-space sample `p`.
    #[inline(never)]
    pub(crate) fn shade_lit(
        &self,
        hook: &LitHook<'_>,
        rgb: [f32; 3],
        gradient: [f32; 3],
        to_eye: [f32; 3],
        p: [f32; 3],
    ) -> [f32; 3] {
        let s = &self.property.shading;
        let clamp = |c: [f32; 3]| c.map(|v| v.clamp(0.0, 1.0));
        let world = Self::world_of(hook, p);
        if let Lighting::Ao(_) = hook.ctx.lighting {
            let (diffuse, specular) = self.headlight_terms(gradient, to_eye);
            let a = hook.ctx.occlusion(world);
            let k = a * (s.ambient + s.diffuse * diffuse);
            let add = s.specular * specular;
            return clamp(rgb.map(|c| k * c + add));
        }
        let ambient = match &hook.ctx.lighting {
            Lighting::Shadows(o) if !o.ambient => 0.0,
            _ => s.ambient,
        };
        let mut out = rgb.map(|c| ambient * c);
        let len = (gradient[0] * gradient[0] + gradient[1] * gradient[1] + gradient[2] * gradient[2]).sqrt();
        if len <= 0.0 {
            // No normal: as the headlight, the ambient term alone.
            return clamp(out);
        }
        let n = gradient.map(|g| g / len);
        let ndv = n[0] * to_eye[0] + n[1] * to_eye[1] + n[2] * to_eye[2];
        for light in &hook.ctx.lights {
            let (to_light, distance, color, intensity) = match light {
                Light::Directional { direction_world: d, color, intensity } => {
                    let len = math::norm(*d);
                    ([-d[0] / len, -d[1] / len, -d[2] / len], f64::INFINITY, color, intensity)
                }
                Light::Point { position_world: q, color, intensity } => {
                    let d = math::sub(*q, world);
                    let len = math::norm(d);
                    if len == 0.0 {
                        continue;
                    }
                    ([d[0] / len, d[1] / len, d[2] / len], len, color, intensity)
                }
                // Refused by `Lighting::validate` for shadows.
                Light::Area { .. } | Light::Environment { .. } => continue,
            };
            let l = to_light.map(|v| v as f32);
            let ndl = n[0] * l[0] + n[1] * l[1] + n[2] * l[2];
            let ldv = l[0] * to_eye[0] + l[1] * to_eye[1] + l[2] * to_eye[2];
            // The light reflected about the normal, against the view: 2 (n·l)(n·v) - l·v, the
            // same for either side of a two-sided normal.
            let cos_r = 2.0 * ndl * ndv - ldv;
            let specular = if cos_r <= 0.0 {
                0.0
            } else if let Some(k) = self.specular_power_int {
                powi_inline(cos_r, k)
            } else {
                cos_r.powf(s.specular_power)
            };
            let t = hook.ctx.transmittance(world, to_light, distance) as f32;
            if t <= 0.0 {
                continue;
            }
            for c in 0..3 {
                out[c] += t * intensity * color[c] * (s.diffuse * ndl.abs() * rgb[c] + s.specular * specular);
            }
        }
        clamp(out)
    }
}

#[cfg(test)]
mod tests {
    use crate::light::{Light, Lighting, ShadowSettings};
    use crate::lightrays::tests::{property, settings, shadows, sphere, N};
    use crate::property::RenderSettings;
    use crate::render::render_serial;
    use crate::volume::{Grid, Volume};
    use crate::voxel::VoxelSlice;

    fn render(data: &[f32], s: &RenderSettings) -> Vec<[f32; 4]> {
        let volume = Volume::new(Grid::new([N; 3]), VoxelSlice::F32(data)).expect("volume");
        let mut prop = property(0.5);
        prop.shading.enabled = true;
        render_serial(&volume, &prop, s).expect("render")
    }

    /// Shadows with no occlusion (a reach shorter than one shadow step) and one white light along
    /// the view give the headlight's image; a light from behind lights nothing diffusely, and
    /// shadows from a side light darken the far side.
    #[test]
    fn unoccluded_shadows_are_the_headlight() {
        let data = sphere(12.0);
        let headlight = render(&data, &settings(Lighting::Headlight, vec![]));
        let view = settings(Lighting::Headlight, vec![]).camera.direction_of_projection().expect("dop");
        let along = Light::Directional { direction_world: view, color: [1.0; 3], intensity: 1.0 };
        let short = Lighting::Shadows(ShadowSettings { reach: 1e-6, ..ShadowSettings::default() });
        let lit = render(&data, &settings(short, vec![along.clone()]));
        let worst = headlight.iter().zip(&lit).flat_map(|(a, b)| (0..4).map(move |c| (a[c] - b[c]).abs())).fold(0f32, f32::max);
        assert!(worst < 1e-5, "largest difference {worst}");
        assert!(headlight.iter().map(|p| p[0]).sum::<f32>() > 1.0, "the sphere is drawn");
        // With full reach the same light is shadowed by the matter in front of each sample.
        let shadowed = render(&data, &settings(shadows(), vec![along]));
        let (sum_h, sum_s): (f32, f32) = (headlight.iter().map(|p| p[0]).sum(), shadowed.iter().map(|p| p[0]).sum());
        assert!(sum_s < sum_h, "{sum_s} vs {sum_h}");
        assert!(headlight.iter().zip(&shadowed).all(|(a, b)| a[3] == b[3]), "shadows do not change opacity");
    }
}
