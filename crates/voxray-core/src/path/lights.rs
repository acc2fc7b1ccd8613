//! The emitters a path sees: directional, point and area lights (reached by next-event
//! estimation only) and an environment (reached by the paths that leave the volume only; no
//! importance sampling: a path's escape direction is its phase function's or BRDF's).

use crate::error::{Error, Result};
use crate::math::{self, Vec3};
use std::f64::consts::PI;

/// An equirectangular environment image ([`crate::light::EnvironmentMap`]'s layout): texel row 0
/// is the direction +z, the last row -z; column 0 is +x, the columns going round through +y
/// (azimuth `atan2(y, x)` from 0 to 2π).
#[derive(Clone, Debug, PartialEq)]
pub struct Environment {
    pub width: usize,
    pub height: usize,
    /// Linear RGB, rows from the top.
    pub texels: Vec<[f32; 3]>,
    /// Multiplies every texel (colour times intensity).
    pub scale: [f64; 3],
}

impl Environment {
    /// A uniform environment of radiance `radiance`.
    pub fn uniform(radiance: [f64; 3]) -> Self {
        Environment { width: 1, height: 1, texels: vec![[1.0; 3]], scale: radiance }
    }

    /// The radiance seen looking along `dir` (unit): what a path leaving along `dir` gathers.
    pub fn radiance(&self, dir: Vec3) -> [f64; 3] {
        let phi = dir[1].atan2(dir[0]).rem_euclid(2.0 * PI);
        let theta = dir[2].clamp(-1.0, 1.0).acos();
        let c = ((phi / (2.0 * PI)) * self.width as f64) as usize;
        let r = ((theta / PI) * self.height as f64) as usize;
        let t = self.texels[r.min(self.height - 1) * self.width + c.min(self.width - 1)];
        [0, 1, 2].map(|i| f64::from(t[i]) * self.scale[i])
    }
}

/// One light of a path-traced frame, in world units.
#[derive(Clone, Debug, PartialEq)]
pub enum Emitter {
    /// Parallel light travelling along `direction` (unit), of irradiance `radiance` on a surface
    /// facing it.
    Directional {
        direction: Vec3,
        radiance: [f64; 3],
    },
    /// Light from `position` of irradiance `intensity` at any distance (VTK's positional light
    /// with its default attenuation, as [`crate::light::Light::Point`] documents).
    Point {
        position: Vec3,
        intensity: [f64; 3],
    },
    /// A one-sided parallelogram `corner + s·edge_u + t·edge_v` (`s, t` in `[0, 1]`) emitting
    /// radiance `radiance` towards `edge_u × edge_v`; sampled uniformly by area.
    Area {
        corner: Vec3,
        edge_u: Vec3,
        edge_v: Vec3,
        radiance: [f64; 3],
    },
    Environment(Environment),
}

/// A light sample seen from a point: the unit direction towards the light, the distance to it
/// (infinite for directional light), and the arriving radiance over the sample's density.
pub struct LightSample {
    pub wi: Vec3,
    pub distance: f64,
    pub weight: [f64; 3],
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Emitter {
    /// Checks the light's numbers; `n` names it in errors.
    pub fn validate(&self, n: usize) -> Result<()> {
        let bad = |what: &str| Err(Error::setting(format!("lights[{n}]"), what.to_string()));
        let colour_ok = |c: &[f64; 3]| finite(c) && c.iter().all(|&x| x >= 0.0);
        match self {
            Emitter::Directional { direction, radiance } => {
                if !finite(direction) || math::norm(*direction) == 0.0 {
                    return bad(&format!("direction {direction:?} must be finite and non-zero"));
                }
                if !colour_ok(radiance) {
                    return bad(&format!("colour times intensity {radiance:?} must be finite and >= 0"));
                }
            }
            Emitter::Point { position, intensity } => {
                if !finite(position) || !colour_ok(intensity) {
                    return bad(&format!("position {position:?} and intensity {intensity:?} must be finite, intensity >= 0"));
                }
            }
            Emitter::Area { corner, edge_u, edge_v, radiance } => {
                if !(finite(corner) && finite(edge_u) && finite(edge_v)) || math::norm(math::cross(*edge_u, *edge_v)) == 0.0 {
                    return bad("an area light needs a finite corner and two non-parallel, non-zero edges");
                }
                if !colour_ok(radiance) {
                    return bad(&format!("colour times intensity {radiance:?} must be finite and >= 0"));
                }
            }
            Emitter::Environment(e) => {
                if e.width == 0 || e.height == 0 || e.texels.len() != e.width * e.height {
                    return bad(&format!("environment image {}x{} has {} texels", e.width, e.height, e.texels.len()));
                }
                if !colour_ok(&e.scale) || e.texels.iter().any(|t| t.iter().any(|&x| !(x.is_finite() && x >= 0.0))) {
                    return bad("environment texels and intensity must be finite and >= 0");
                }
            }
        }
        Ok(())
    }

    /// A sample of this light seen from `x` (`u`, `v` uniform); `None` for the environment and
    /// for a sample with no contribution.
    pub fn sample(&self, x: Vec3, u: f64, v: f64) -> Option<LightSample> {
        match self {
            Emitter::Directional { direction, radiance } => {
                let wi = math::normalize(math::scale(*direction, -1.0))?;
                Some(LightSample { wi, distance: f64::INFINITY, weight: *radiance })
            }
            Emitter::Point { position, intensity } => {
                let d = math::sub(*position, x);
                let wi = math::normalize(d)?;
                Some(LightSample { wi, distance: math::norm(d), weight: *intensity })
            }
            Emitter::Area { corner, edge_u, edge_v, radiance } => {
                let q = math::add(*corner, math::add(math::scale(*edge_u, u), math::scale(*edge_v, v)));
                let d = math::sub(q, x);
                let r2 = math::dot(d, d);
                let wi = math::normalize(d)?;
                let normal_area = math::cross(*edge_u, *edge_v);
                let area = math::norm(normal_area);
                // One-sided: it lights the points its normal faces.
                let cos_l = -math::dot(normal_area, wi) / area;
                if cos_l <= 0.0 {
                    return None;
                }
                // Solid-angle density of uniform area sampling: r² / (A cos θ_l).
                let g = area * cos_l / r2;
                Some(LightSample { wi, distance: r2.sqrt(), weight: radiance.map(|l| l * g) })
            }
            Emitter::Environment(_) => None,
        }
    }
}
