//! How a frame is lit: the light rig ([`Light`]) and the lighting model ([`Lighting`]), plain data
//! with validation. One rig per frame: they live in [`RenderSettings`](crate::RenderSettings),
//! not in a layer's property.
//!
//! [`Lighting::Headlight`] (the default) is VTK's GPU default light, today's image. The other
//! models light with [`RenderSettings::lights`](crate::RenderSettings::lights):
//! - [`Lighting::Shadows`]: local Phong shading per light, each light's diffuse and specular
//!   terms attenuated by the transmittance of a shadow ray towards it (single scattering);
//! - [`Lighting::Ao`]: the headlight's Phong shading with its ambient and diffuse terms scaled
//!   by a local ambient occlusion;
//! - [`Lighting::Path`]: progressive Monte Carlo path tracing (the path tracer's own module).
//!
//! Conventions: positions and directions are in world units, after `world_from_volume`;
//! colours are linear RGB in `[0, 1]`; a directional light's `direction_world` is the direction
//! the light travels (from the light into the scene), as VTK's `focal_point - position`.

use crate::error::{Error, Result};
use crate::math::{self, Vec3};
use std::sync::Arc;

/// An equirectangular (latitude-longitude) environment image: linear RGB texels, rows from the
/// top. Row 0 is the direction `+z` (world up), the last row `-z`; column 0 is the direction
/// `+x`, the columns going round through `+y` (azimuth `atan2(y, x)` from 0 to 2π).
#[derive(Clone, Debug, PartialEq)]
pub struct EnvironmentMap {
    pub width: usize,
    pub height: usize,
    /// `width * height` texels, row-major, rows from the top.
    pub texels: Vec<[f32; 3]>,
}

impl EnvironmentMap {
    pub fn validate(&self) -> Result<()> {
        let (w, h) = (self.width, self.height);
        if w == 0 || h == 0 {
            return Err(Error::setting("lights.environment", format!("image is {w}x{h}: both sides must be at least 1")));
        }
        if self.texels.len() != w * h {
            return Err(Error::setting(
                "lights.environment",
                format!("{} texels for a {w}x{h} image (needs {})", self.texels.len(), w * h),
            ));
        }
        if let Some(t) = self.texels.iter().find(|t| t.iter().any(|v| !(v.is_finite() && *v >= 0.0))) {
            return Err(Error::setting("lights.environment", format!("texel {t:?} is not finite and >= 0")));
        }
        Ok(())
    }
}

/// One light of the rig.
#[derive(Clone, Debug, PartialEq)]
pub enum Light {
    /// Parallel light travelling along `direction_world` (any length but zero).
    Directional { direction_world: Vec3, color: [f32; 3], intensity: f32 },
    /// Light from a point, unattenuated by distance (VTK's positional light with its default
    /// attenuation `(1, 0, 0)`).
    Point { position_world: Vec3, color: [f32; 3], intensity: f32 },
    /// A one-sided rectangle centred at `position_world` with edges `u_world` and `v_world`;
    /// it emits towards `u × v`. Radiance `color * intensity`.
    Area { position_world: Vec3, u_world: Vec3, v_world: Vec3, color: [f32; 3], intensity: f32 },
    /// Light from every direction, from an environment image times `intensity`.
    Environment { map: Arc<EnvironmentMap>, intensity: f32 },
}

impl Light {
    /// The light's kind as the Python API names it.
    pub fn kind(&self) -> &'static str {
        match self {
            Light::Directional { .. } => "directional",
            Light::Point { .. } => "point",
            Light::Area { .. } => "area",
            Light::Environment { .. } => "environment",
        }
    }

    /// Checks the light, `n` being its index in the rig (for the message).
    pub fn validate(&self, n: usize) -> Result<()> {
        let field = format!("lights[{n}]");
        let finite = |name: &str, v: Vec3| -> Result<()> {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(Error::setting(format!("{field}.{name}"), format!("{v:?} is not finite")))
            }
        };
        let color_ok = |color: [f32; 3], intensity: f32| -> Result<()> {
            if !color.iter().all(|c| c.is_finite() && *c >= 0.0) {
                return Err(Error::setting(format!("{field}.color"), format!("{color:?} must be finite and >= 0")));
            }
            if !(intensity.is_finite() && intensity >= 0.0) {
                return Err(Error::setting(format!("{field}.intensity"), format!("{intensity} must be finite and >= 0")));
            }
            Ok(())
        };
        match self {
            Light::Directional { direction_world, color, intensity } => {
                finite("direction", *direction_world)?;
                if math::norm(*direction_world) == 0.0 {
                    return Err(Error::setting(format!("{field}.direction"), "is the zero vector"));
                }
                color_ok(*color, *intensity)
            }
            Light::Point { position_world, color, intensity } => {
                finite("position", *position_world)?;
                color_ok(*color, *intensity)
            }
            Light::Area { position_world, u_world, v_world, color, intensity } => {
                finite("position", *position_world)?;
                finite("u", *u_world)?;
                finite("v", *v_world)?;
                if math::norm(math::cross(*u_world, *v_world)) == 0.0 {
                    return Err(Error::setting(
                        format!("{field}.u"),
                        format!("{u_world:?} and v {v_world:?} span no area (zero or parallel edges)"),
                    ));
                }
                color_ok(*color, *intensity)
            }
            Light::Environment { map, intensity } => {
                map.validate().map_err(|e| match e {
                    Error::Setting { message, .. } => Error::setting(format!("{field}.image"), message),
                    other => other,
                })?;
                color_ok([1.0; 3], *intensity)
            }
        }
    }
}

/// The lighting model of a frame (see the module's documentation).
#[derive(Clone, Debug, PartialEq, Default)]
pub enum Lighting {
    /// VTK's GPU default light: a white headlight, Phong, two-sided; the lights are not used.
    #[default]
    Headlight,
    Shadows(ShadowSettings),
    Ao(AoSettings),
    Path(PathSettings),
}

impl Lighting {
    /// Does the model light the samples with lighting rays (shadows, AO: `crate::lightrays`)?
    pub fn uses_lighting_rays(&self) -> bool {
        matches!(self, Lighting::Shadows(_) | Lighting::Ao(_))
    }

    /// The model's name as the Python API spells it.
    pub fn name(&self) -> &'static str {
        match self {
            Lighting::Headlight => "headlight",
            Lighting::Shadows(_) => "shadows",
            Lighting::Ao(_) => "ao",
            Lighting::Path(_) => "path",
        }
    }

    /// Checks the model's settings and that `lights` suits it.
    pub fn validate(&self, lights: &[Light]) -> Result<()> {
        for (n, l) in lights.iter().enumerate() {
            l.validate(n)?;
        }
        match self {
            Lighting::Headlight => Ok(()),
            Lighting::Ao(a) => a.validate(),
            Lighting::Shadows(s) => {
                s.validate()?;
                if lights.is_empty() {
                    return Err(Error::setting(
                        "lights",
                        "lighting='shadows' needs at least one directional or point light (none given)",
                    ));
                }
                for (n, l) in lights.iter().enumerate() {
                    if !matches!(l, Light::Directional { .. } | Light::Point { .. }) {
                        return Err(Error::setting(
                            format!("lights[{n}]"),
                            format!("lighting='shadows' takes directional and point lights, not {}", l.kind()),
                        ));
                    }
                }
                Ok(())
            }
            Lighting::Path(p) => p.validate(),
        }
    }
}

/// Options of [`Lighting::Shadows`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadowSettings {
    /// The shadow rays' sample step over the view rays' step (at least 1: coarser is cheaper).
    pub step_factor: f64,
    /// How far a shadow ray goes, as a fraction of the scene's bounding-box diagonal, in (0, 1]
    /// (VTK's `GlobalIlluminationReach`); 1: to the edge of the scene.
    pub reach: f64,
    /// Keep the ambient term Phong's `ambient` coefficient gives (unshadowed) as it is.
    pub ambient: bool,
}

impl Default for ShadowSettings {
    fn default() -> Self {
        ShadowSettings { step_factor: 2.0, reach: 1.0, ambient: true }
    }
}

impl ShadowSettings {
    pub fn validate(&self) -> Result<()> {
        let f = self.step_factor;
        if !(f.is_finite() && f >= 1.0) {
            return Err(Error::setting("lighting.step_factor", format!("{f} must be finite and at least 1")));
        }
        let r = self.reach;
        if !(r.is_finite() && r > 0.0 && r <= 1.0) {
            return Err(Error::setting("lighting.reach", format!("{r} must be in (0, 1]")));
        }
        Ok(())
    }
}

/// Options of [`Lighting::Ao`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AoSettings {
    /// How far occluders count, in world units; `None`: 8 view sample steps.
    pub radius: Option<f64>,
    /// How many directions (a fixed spherical Fibonacci set, 1 to [`AoSettings::MAX_DIRECTIONS`]).
    pub directions: u32,
    /// Samples along each direction over the radius (1 to 64).
    pub steps: u32,
    /// How much of the occlusion is applied, in [0, 1]: the factor is `1 - strength (1 - V)`
    /// for the visibility `V`.
    pub strength: f32,
}

impl AoSettings {
    pub const MAX_DIRECTIONS: u32 = 64;
}

impl Default for AoSettings {
    fn default() -> Self {
        AoSettings { radius: None, directions: 12, steps: 4, strength: 1.0 }
    }
}

impl AoSettings {
    pub fn validate(&self) -> Result<()> {
        if let Some(r) = self.radius {
            if !(r.is_finite() && r > 0.0) {
                return Err(Error::setting("lighting.radius", format!("{r} must be finite and > 0")));
            }
        }
        let d = self.directions;
        if !(1..=Self::MAX_DIRECTIONS).contains(&d) {
            return Err(Error::setting("lighting.directions", format!("{d} must be 1 to {}", Self::MAX_DIRECTIONS)));
        }
        let s = self.steps;
        if !(1..=64).contains(&s) {
            return Err(Error::setting("lighting.steps", format!("{s} must be 1 to 64")));
        }
        let k = self.strength;
        if !(0.0..=1.0).contains(&k) {
            return Err(Error::setting("lighting.strength", format!("{k} must be in [0, 1]")));
        }
        Ok(())
    }
}

/// The tone map the path tracer applies to its linear HDR accumulation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ToneMap {
    /// Clamp to [0, 1].
    Linear,
    /// A filmic curve (the path tracer's documentation says which).
    #[default]
    Filmic,
}

/// Options of [`Lighting::Path`] (the path tracer's; plain data here).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathSettings {
    /// Samples per pixel.
    pub spp: u32,
    /// Seeds the counter-based random numbers (the same seed gives the same image).
    pub seed: u64,
    /// Most scattering events along a path.
    pub max_bounces: u32,
    /// Henyey–Greenstein anisotropy, in (-1, 1).
    pub g: f32,
    /// Kroes et al. 2012's hybrid: how strongly the gradient magnitude turns phase-function
    /// scattering into surface (BRDF) scattering, in [0, 1] (0: phase function only).
    pub gradient_blend: f32,
    /// Exposure in stops (the radiance is scaled by `2^exposure` before the tone map).
    pub exposure: f32,
    pub tone_map: ToneMap,
    /// Thin-lens aperture radius in world units (0: a pinhole, everything sharp).
    pub aperture: f64,
    /// Distance from the camera in world units that is in focus; `None`: the camera's focal point.
    pub focus_distance: Option<f64>,
}

impl Default for PathSettings {
    fn default() -> Self {
        PathSettings {
            spp: 64,
            seed: 0,
            max_bounces: 4,
            g: 0.0,
            gradient_blend: 0.5,
            exposure: 0.0,
            tone_map: ToneMap::Filmic,
            aperture: 0.0,
            focus_distance: None,
        }
    }
}

impl PathSettings {
    pub fn validate(&self) -> Result<()> {
        if self.spp == 0 {
            return Err(Error::setting("lighting.spp", "0 must be at least 1"));
        }
        let g = self.g;
        if !(g.is_finite() && g > -1.0 && g < 1.0) {
            return Err(Error::setting("lighting.g", format!("{g} must be in (-1, 1)")));
        }
        let b = self.gradient_blend;
        if !(0.0..=1.0).contains(&b) {
            return Err(Error::setting("lighting.gradient_blend", format!("{b} must be in [0, 1]")));
        }
        if !self.exposure.is_finite() {
            return Err(Error::setting("lighting.exposure", format!("{} is not finite", self.exposure)));
        }
        let a = self.aperture;
        if !(a.is_finite() && a >= 0.0) {
            return Err(Error::setting("lighting.aperture", format!("{a} must be finite and >= 0")));
        }
        if let Some(f) = self.focus_distance {
            if !(f.is_finite() && f > 0.0) {
                return Err(Error::setting("lighting.focus_distance", format!("{f} must be finite and > 0")));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn white(direction: Vec3) -> Light {
        Light::Directional { direction_world: direction, color: [1.0; 3], intensity: 1.0 }
    }

    /// Each bad value is refused by its field's name, with the value.
    #[test]
    fn bad_lights_and_settings_are_named() {
        let e = Lighting::Shadows(ShadowSettings::default()).validate(&[]).expect_err("no light");
        assert!(e.to_string().contains("lights") && e.to_string().contains("shadows"), "{e}");
        let e = Lighting::Headlight.validate(&[white([1.0, 0.0, 0.0]), white([0.0; 3])]).expect_err("zero");
        assert!(e.to_string().contains("lights[1].direction"), "{e}");
        let bad = Light::Point { position_world: [0.0; 3], color: [1.0, -1.0, 0.0], intensity: 1.0 };
        let e = Lighting::Headlight.validate(&[bad]).expect_err("colour");
        assert!(e.to_string().contains("lights[0].color") && e.to_string().contains("-1"), "{e}");
        let area = Light::Area {
            position_world: [0.0; 3],
            u_world: [1.0, 0.0, 0.0],
            v_world: [2.0, 0.0, 0.0],
            color: [1.0; 3],
            intensity: 1.0,
        };
        let e = Lighting::Headlight.validate(std::slice::from_ref(&area)).expect_err("area");
        assert!(e.to_string().contains("lights[0].u"), "{e}");
        let e = Lighting::Shadows(ShadowSettings { reach: 1.5, ..Default::default() }).validate(&[white([0.0, 0.0, 1.0])]);
        assert!(e.expect_err("reach").to_string().contains("lighting.reach"));
        let e = Lighting::Ao(AoSettings { directions: 0, ..Default::default() }).validate(&[]);
        assert!(e.expect_err("directions").to_string().contains("lighting.directions"));
        let e = Lighting::Path(PathSettings { g: 1.0, ..Default::default() }).validate(&[]);
        assert!(e.expect_err("g").to_string().contains("lighting.g"));
        let map = EnvironmentMap { width: 2, height: 1, texels: vec![[1.0; 3]] };
        let e = Lighting::Headlight.validate(&[Light::Environment { map: Arc::new(map), intensity: 1.0 }]);
        assert!(e.expect_err("texels").to_string().contains("lights[0].image"));
    }

    /// Shadows take directional and point lights only; the defaults validate.
    #[test]
    fn shadows_refuse_area_and_environment_lights() {
        let map = Arc::new(EnvironmentMap { width: 1, height: 1, texels: vec![[1.0; 3]] });
        let env = Light::Environment { map, intensity: 1.0 };
        let e = Lighting::Shadows(ShadowSettings::default()).validate(&[white([0.0, 0.0, -1.0]), env.clone()]);
        assert!(e.expect_err("env").to_string().contains("lights[1]"));
        for lighting in [
            Lighting::Headlight,
            Lighting::Shadows(ShadowSettings::default()),
            Lighting::Ao(AoSettings::default()),
            Lighting::Path(PathSettings::default()),
        ] {
            let lights = [white([0.0, 0.0, -1.0])];
            lighting.validate(&lights).unwrap_or_else(|e| panic!("{}: {e}", lighting.name()));
        }
        Lighting::Path(PathSettings::default()).validate(&[env]).expect("path takes an environment");
    }
}
