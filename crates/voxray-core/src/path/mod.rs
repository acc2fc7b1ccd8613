//! Progressive Monte Carlo path tracing of the volume (the `"path"` lighting mode).
//!
//! A pixel's value is the mean of independent path samples, each a pure function of (seed,
//! pixel, sample index): the random numbers come from a counter-based hash ([`rng`]), so the image
//! does not depend on thread count, tile order or pass sizes, and schedulers only add samples.
//!
//! # The estimator
//! - **Free paths** by delta (Woodcock) tracking against the piecewise-constant majorant of the
//!   skip blocks ([`medium`]): a tentative collision is real with probability `σ_t / σ̄`.
//! - **Transmittance** to lights by ratio tracking against the same majorants.
//! - **Extinction** `σ_t = -ln(1 - a) / opacity_unit_distance` from the opacity transfer
//!   function (VTK's opacity per unit distance, see [`medium`]); **albedo** from the colour
//!   transfer function, or a label's colour. Gradient opacity and the Phong coefficients of the
//!   ray caster do not apply.
//! - **Scattering** (Kroes, Post and Botha 2012's hybrid): at a real collision the path scatters
//!   off a surface with probability `P = 1 - exp(-gradient_factor · m)`, where `m` is the change
//!   of opacity per mean voxel spacing (the opacity field's gradient; its direction is the
//!   normal, so smooth label boundaries give smooth normals), else by the Henyey–Greenstein phase
//!   function of anisotropy `g`. The surface is Lambert plus normalised Blinn–Phong
//!   ([`scatter::Surface`]).
//! - **Lights** ([`lights`]): directional, point and area lights by next-event estimation at every
//!   collision; the environment by the paths that leave the volume (a camera ray that leaves it
//!   shows the environment only with `show_environment`).
//! - **Multi-volume scenes**: extinctions add at a point (the scene's "mix"); a real collision
//!   picks a layer with probability proportional to its `σ_t`, whose albedo and surface it uses.
//! - **Camera**: subpixel jitter and a thin lens (`aperture` radius, `focal_distance`, by default
//!   the camera's focal point distance).
//! - Paths end after `max_bounces` scattering events or by Russian roulette from the fourth on.
//!
//! The accumulation is linear (premultiplied RGBA: alpha is the fraction of camera paths that
//! collided); [`tone_map`] applies the exposure and the filmic curve to the mean at the end.

pub mod lights;
pub mod medium;
pub mod rng;
pub mod scatter;

use crate::camera::CameraFrame;
use crate::error::{Error, Result};
pub use crate::light::ToneMap;
use crate::light::{Light, Lighting, PathSettings};
use crate::math::{self, Vec3};
use crate::plan::{layer_settings, validate_scene};
use crate::property::{Layer, RenderSettings, SceneOptions};
use lights::{Emitter, Environment};
use medium::{Field, Point, Walk};
use rng::Rng;
use scatter::Surface;
use smallvec::SmallVec;
use std::f64::consts::PI;

/// The path tracer's options: [`PathSettings`] (see [`Options::from_settings`]) and the surface
/// model's constants.
#[derive(Clone, Debug, PartialEq)]
pub struct Options {
    pub seed: u32,
    /// Scattering events per path at most.
    pub max_bounces: u32,
    /// Henyey–Greenstein anisotropy `g` in `(-1, 1)`.
    pub anisotropy: f64,
    /// Scales the surface probability (0: phase function only).
    pub gradient_factor: f64,
    /// Weight `ks` of the Blinn–Phong lobe in `[0, 1]`.
    pub specular: f64,
    pub shininess: f64,
    /// Exposure in stops: the linear mean is multiplied by `2^exposure` before tone mapping.
    pub exposure: f64,
    pub tone_map: ToneMap,
    /// Thin-lens radius in world units (0: a pinhole).
    pub aperture: f64,
    /// Distance in focus along the view direction (`None`: the focal point's).
    pub focal_distance: Option<f64>,
    /// Camera rays that leave the volume see the environment (opaque pixels), else transparent.
    pub show_environment: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            seed: 0,
            max_bounces: 8,
            anisotropy: 0.0,
            gradient_factor: gradient_factor(0.5),
            specular: 0.1,
            shininess: 20.0,
            exposure: 0.0,
            tone_map: ToneMap::Filmic,
            aperture: 0.0,
            focal_distance: None,
            show_environment: false,
        }
    }
}

/// Kroes et al. 2012's surface probability is `1 - exp(-25 g_f³ m)` for their gradient factor
/// `g_f` in `[0, 1]` (our `gradient_blend`) and the normalised gradient magnitude `m`.
pub fn gradient_factor(gradient_blend: f64) -> f64 {
    25.0 * gradient_blend.powi(3)
}

impl Options {
    /// The options of the public settings (the surface model's constants at their defaults).
    pub fn from_settings(p: &PathSettings) -> Self {
        Options {
            // The 64-bit seed folded into the hash's 32 bits.
            seed: (p.seed ^ (p.seed >> 32)) as u32,
            max_bounces: p.max_bounces,
            anisotropy: f64::from(p.g),
            gradient_factor: gradient_factor(f64::from(p.gradient_blend)),
            exposure: f64::from(p.exposure),
            tone_map: p.tone_map,
            aperture: p.aperture,
            focal_distance: p.focus_distance,
            ..Options::default()
        }
    }

    pub fn validate(&self) -> Result<()> {
        let check = |ok: bool, field: &str, value: f64, rule: &str| {
            if ok {
                Ok(())
            } else {
                Err(Error::setting(field, format!("{value} {rule}")))
            }
        };
        let g = self.anisotropy;
        check(g.is_finite() && g > -1.0 && g < 1.0, "anisotropy", g, "must lie in (-1, 1)")?;
        let f = self.gradient_factor;
        check(f.is_finite() && f >= 0.0, "gradient_factor", f, "must be finite and >= 0")?;
        let s = self.specular;
        check((0.0..=1.0).contains(&s), "specular", s, "must lie in [0, 1]")?;
        let n = self.shininess;
        check(n.is_finite() && n >= 0.0, "shininess", n, "must be finite and >= 0")?;
        let e = self.exposure;
        check(e.is_finite() && e.abs() <= 64.0, "exposure", e, "must be finite, in stops within [-64, 64]")?;
        let a = self.aperture;
        check(a.is_finite() && a >= 0.0, "aperture", a, "must be finite and >= 0")?;
        if let Some(d) = self.focal_distance {
            check(d.is_finite() && d > 0.0, "focal_distance", d, "must be finite and > 0")?;
        }
        check(self.max_bounces <= 1024, "max_bounces", f64::from(self.max_bounces), "must be at most 1024")?;
        Ok(())
    }
}

/// The linear mean `rgba` (premultiplied) as display values: exposure, then the tone curve on the
/// un-premultiplied colour.
pub fn tone_map(rgba: [f64; 4], exposure: f64, curve: ToneMap) -> [f32; 4] {
    let a = rgba[3].clamp(0.0, 1.0);
    if a <= 0.0 {
        return [0.0; 4];
    }
    let gain = exposure.exp2() / rgba[3];
    let map = |x: f64| {
        let x = (x * gain).max(0.0);
        let y = match curve {
            ToneMap::Linear => x,
            ToneMap::Filmic => (x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14),
        };
        (y.clamp(0.0, 1.0) * a) as f32
    };
    [map(rgba[0]), map(rgba[1]), map(rgba[2]), a as f32]
}

/// The camera of a path-traced frame: its frame, the half extents of the view (tangents, or world
/// units for a parallel projection) and the distance in focus along the view direction.
#[derive(Clone, Copy, Debug)]
pub struct PathCamera {
    pub frame: CameraFrame,
    pub parallel: bool,
    pub half_w: f64,
    pub half_h: f64,
    pub focus: f64,
}

/// Everything a frame's paths need, prepared once.
pub struct PathTracer<'a> {
    fields: Vec<Box<dyn Field + 'a>>,
    lights: Vec<Emitter>,
    environment: Option<Environment>,
    frame: CameraFrame,
    parallel: bool,
    half_w: f64,
    half_h: f64,
    focus: f64,
    width: usize,
    height: usize,
    options: Options,
    surface: Surface,
}

/// The path tracer's form of a light: colours times intensities, the area light by its corner.
pub fn emitter(light: &Light) -> Emitter {
    let rgb = |c: &[f32; 3], i: f32| c.map(|x| f64::from(x) * f64::from(i));
    match light {
        Light::Directional { direction_world, color, intensity } => {
            Emitter::Directional { direction: *direction_world, radiance: rgb(color, *intensity) }
        }
        Light::Point { position_world, color, intensity } => {
            Emitter::Point { position: *position_world, intensity: rgb(color, *intensity) }
        }
        Light::Area { position_world, u_world, v_world, color, intensity } => Emitter::Area {
            corner: math::sub(*position_world, math::scale(math::add(*u_world, *v_world), 0.5)),
            edge_u: *u_world,
            edge_v: *v_world,
            radiance: rgb(color, *intensity),
        },
        Light::Environment { map, intensity } => Emitter::Environment(Environment {
            width: map.width,
            height: map.height,
            texels: map.texels.clone(),
            scale: [f64::from(*intensity); 3],
        }),
    }
}

/// Whether a path's event is a surface or a medium one.
enum Event {
    Surface(Vec3),
    Medium,
}

impl<'a> PathTracer<'a> {
    /// Checks the scene, the settings, the options and the lights (at most one environment) and
    /// builds each drawn layer's medium. Masks are not supported in this mode.
    pub fn new(
        layers: &[Layer<'a>],
        settings: &RenderSettings,
        scene: &SceneOptions,
        options: &Options,
        lights: &[Emitter],
    ) -> Result<Self> {
        validate_scene(layers, settings, scene)?;
        settings.validate()?;
        options.validate()?;
        if let Some(n) = layers.iter().position(|l| l.mask.is_some()) {
            return Err(Error::setting(format!("layers[{n}].mask"), "masks are not supported by the path tracer"));
        }
        let mut environment = None;
        let mut rest = Vec::new();
        for (n, light) in lights.iter().enumerate() {
            light.validate(n)?;
            match light {
                Emitter::Environment(_) if environment.is_some() => {
                    return Err(Error::setting(format!("lights[{n}]"), "give at most one environment light"));
                }
                Emitter::Environment(e) => environment = Some(e.clone()),
                other => rest.push(other.clone()),
            }
        }
        let mut fields = Vec::new();
        for (n, layer) in layers.iter().enumerate().filter(|(_, l)| l.visible) {
            let s = layer_settings(layer, settings, scene, settings.sample_distance);
            fields.push(medium::layer_field(layer, &s).map_err(|e| crate::plan::in_layer(n, e))?);
        }
        let camera = &settings.camera;
        let aspect = settings.width as f64 / settings.height as f64;
        let half_h =
            if camera.parallel_projection { camera.parallel_scale } else { (camera.view_angle_deg.to_radians() / 2.0).tan() };
        Ok(PathTracer {
            fields,
            lights: rest,
            environment,
            frame: camera.frame()?,
            parallel: camera.parallel_projection,
            half_w: half_h * aspect,
            half_h,
            focus: options.focal_distance.unwrap_or_else(|| camera.distance()),
            width: settings.width,
            height: settings.height,
            surface: Surface { specular: options.specular, shininess: options.shininess },
            options: options.clone(),
        })
    }

    /// The tracer of a frame whose settings ask for path tracing (`settings.lighting` is
    /// [`Lighting::Path`]), lit by `settings.lights`.
    pub fn from_settings(layers: &[Layer<'a>], settings: &RenderSettings, scene: &SceneOptions) -> Result<Self> {
        let Lighting::Path(path) = &settings.lighting else {
            return Err(Error::setting(
                "lighting",
                format!("the path tracer renders lighting='path', not {:?}", settings.lighting.name()),
            ));
        };
        let lights: Vec<Emitter> = settings.lights.iter().map(emitter).collect();
        Self::new(layers, settings, scene, &Options::from_settings(path), &lights)
    }

    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    pub fn options(&self) -> &Options {
        &self.options
    }

    /// The drawn layers' media, in the order of the visible layers.
    pub fn fields(&self) -> &[Box<dyn Field + 'a>] {
        &self.fields
    }

    /// The lights reached by next-event estimation (every light but the environment).
    pub fn lights(&self) -> &[Emitter] {
        &self.lights
    }

    pub fn environment(&self) -> Option<&Environment> {
        self.environment.as_ref()
    }

    pub fn surface(&self) -> Surface {
        self.surface
    }

    /// The camera as the path tracer's rays use it (the GPU port packs the same numbers).
    pub fn camera(&self) -> PathCamera {
        PathCamera { frame: self.frame, parallel: self.parallel, half_w: self.half_w, half_h: self.half_h, focus: self.focus }
    }

    /// The largest majorant of any layer (a bound on `σ_t` everywhere).
    pub fn max_majorant(&self) -> f64 {
        self.fields.iter().map(|f| f.majorants().max()).fold(0.0, f64::max)
    }

    /// The camera ray of pixel `(x, y)` with jitter and lens position from `rng`.
    fn camera_ray(&self, x: usize, y: usize, rng: &mut Rng) -> (Vec3, Vec3) {
        let (jx, jy) = (rng.uniform(), rng.uniform());
        let ndc_x = (x as f64 + jx) / self.width as f64 * 2.0 - 1.0;
        let ndc_y = 1.0 - (y as f64 + jy) / self.height as f64 * 2.0;
        let f = &self.frame;
        let offset = math::add(math::scale(f.right, ndc_x * self.half_w), math::scale(f.up, ndc_y * self.half_h));
        let (origin, dir) = if self.parallel {
            (math::add(f.position, offset), f.forward)
        } else {
            let d = math::add(f.forward, offset);
            (f.position, math::scale(d, 1.0 / math::norm(d)))
        };
        let (u1, u2) = (rng.uniform(), rng.uniform());
        if self.options.aperture <= 0.0 {
            return (origin, dir);
        }
        // Thin lens: every ray through the lens point reaches the same point on the plane in focus.
        let focus_point = math::add(origin, math::scale(dir, self.focus / math::dot(dir, f.forward)));
        let r = self.options.aperture * u1.sqrt();
        let phi = 2.0 * PI * u2;
        let lens = math::add(origin, math::add(math::scale(f.right, r * phi.cos()), math::scale(f.up, r * phi.sin())));
        let d = math::normalize(math::sub(focus_point, lens)).unwrap_or(dir);
        (lens, d)
    }

    /// One path sample of pixel `(x, y)`: linear premultiplied RGBA.
    pub fn sample(&self, x: usize, y: usize, sample: u32) -> [f64; 4] {
        let mut rng = Rng::new(self.options.seed, (y * self.width + x) as u32, sample);
        let (mut origin, mut dir) = self.camera_ray(x, y, &mut rng);
        let mut radiance = [0.0; 3];
        let mut beta = [1.0f64; 3];
        let mut alpha = 0.0;
        let g = self.options.anisotropy;
        for bounce in 0..=self.options.max_bounces {
            if bounce > 0 {
                rng.bounce(bounce);
            }
            let Some((x_world, point, layer, t_walk)) = self.free_path(origin, dir, &mut rng) else {
                if bounce > 0 || self.options.show_environment {
                    if let Some(env) = &self.environment {
                        let l = env.radiance(dir);
                        radiance = [0, 1, 2].map(|c| radiance[c] + beta[c] * l[c]);
                    }
                }
                if bounce == 0 && self.options.show_environment {
                    alpha = 1.0;
                }
                break;
            };
            if bounce == 0 {
                alpha = 1.0;
            }
            let wo = math::scale(dir, -1.0);
            let event = self.event(layer, t_walk, wo, &mut rng);
            // Next-event estimation towards every light.
            for light in &self.lights {
                let (u, v) = (rng.uniform(), rng.uniform());
                let Some(ls) = light.sample(x_world, u, v) else { continue };
                let f = match &event {
                    Event::Surface(n) => self.surface.eval_cos(point.albedo, *n, wo, ls.wi),
                    Event::Medium => point.albedo.map(|a| a * scatter::hg_eval(g, math::dot(dir, ls.wi))),
                };
                if f.iter().all(|&c| c <= 0.0) {
                    continue;
                }
                let tr = self.transmittance(x_world, ls.wi, ls.distance, &mut rng);
                if tr > 0.0 {
                    radiance = [0, 1, 2].map(|c| radiance[c] + beta[c] * f[c] * ls.weight[c] * tr);
                }
            }
            if bounce == self.options.max_bounces {
                break;
            }
            // The next direction.
            let (u0, u1, u2) = (rng.uniform(), rng.uniform(), rng.uniform());
            let next = match &event {
                Event::Medium => {
                    beta = [0, 1, 2].map(|c| beta[c] * point.albedo[c]);
                    scatter::hg_sample(g, dir, u1, u2)
                }
                Event::Surface(n) => {
                    let Some(wi) = self.surface.sample(*n, wo, u0, u1, u2) else { break };
                    let pdf = self.surface.pdf(*n, wo, wi);
                    if pdf <= 0.0 {
                        break;
                    }
                    let f = self.surface.eval_cos(point.albedo, *n, wo, wi);
                    beta = [0, 1, 2].map(|c| beta[c] * f[c] / pdf);
                    wi
                }
            };
            if bounce >= 3 {
                let q = beta.iter().fold(0.0f64, |m, &b| m.max(b)).min(1.0);
                if rng.uniform() >= q {
                    break;
                }
                beta = beta.map(|b| b / q);
            }
            origin = x_world;
            dir = next;
        }
        [radiance[0], radiance[1], radiance[2], alpha]
    }

    /// Surface or medium scattering at a real collision in layer `layer` at index point `p`.
    fn event(&self, layer: usize, p: [f64; 3], wo: Vec3, rng: &mut Rng) -> Event {
        let u = rng.uniform();
        if self.options.gradient_factor <= 0.0 {
            return Event::Medium;
        }
        let (grad, m) = self.fields[layer].opacity_gradient(p);
        let p_surface = 1.0 - (-self.options.gradient_factor * m).exp();
        if u >= p_surface {
            return Event::Medium;
        }
        // The normal points out of the material (against the opacity gradient), towards `wo`.
        let Some(mut n) = math::normalize(math::scale(grad, -1.0)) else { return Event::Medium };
        if math::dot(n, wo) < 0.0 {
            n = math::scale(n, -1.0);
        }
        Event::Surface(n)
    }

    /// Delta tracking from `origin` along `dir`: the first real collision (world point, medium,
    /// layer, index point in that layer), or `None` when the path leaves every volume.
    fn free_path(&self, origin: Vec3, dir: Vec3, rng: &mut Rng) -> Option<(Vec3, Point, usize, [f64; 3])> {
        let mut tracker = Tracker::new(&self.fields, origin, dir);
        loop {
            let (t, majorant) = tracker.next_collision(rng, f64::INFINITY)?;
            let world = math::add(origin, math::scale(dir, t));
            let (sigma, picked) = tracker.medium(t, world, rng.uniform());
            if rng.uniform() * majorant < sigma {
                let (layer, p, point) = picked?;
                return Some((world, point, layer, p));
            }
        }
    }

    /// Ratio tracking: the transmittance from `origin` over `distance` along `dir`.
    fn transmittance(&self, origin: Vec3, dir: Vec3, distance: f64, rng: &mut Rng) -> f64 {
        let mut tracker = Tracker::new(&self.fields, origin, dir);
        let mut tr = 1.0;
        while let Some((t, majorant)) = tracker.next_collision(rng, distance) {
            let world = math::add(origin, math::scale(dir, t));
            let (sigma, _) = tracker.medium(t, world, 0.0);
            tr *= (1.0 - sigma / majorant).max(0.0);
            if tr < 0.05 {
                // Russian roulette on the remaining weight keeps the estimate unbiased.
                if rng.uniform() >= 0.5 {
                    return 0.0;
                }
                tr *= 2.0;
            }
        }
        tr
    }
}

/// The merged majorant walks of every layer along one ray.
struct Tracker<'s, 'a> {
    fields: &'s [Box<dyn Field + 'a>],
    /// (layer, walk) of the layers the ray meets.
    walks: SmallVec<[(usize, Walk); 2]>,
    t: f64,
}

impl<'s, 'a> Tracker<'s, 'a> {
    fn new(fields: &'s [Box<dyn Field + 'a>], origin: Vec3, dir: Vec3) -> Self {
        let walks = fields
            .iter()
            .enumerate()
            .filter_map(|(n, f)| f.ray(origin, dir).map(|r| (n, Walk::new(r, 0.0, f.majorants()))))
            .collect();
        Tracker { fields, walks, t: 0.0 }
    }

    /// The next tentative collision before `t_end`: `(t, majorant there)`.
    fn next_collision(&mut self, rng: &mut Rng, t_end: f64) -> Option<(f64, f64)> {
        let mut tau = -(1.0 - rng.uniform()).ln();
        loop {
            let sigma: f64 = self.walks.iter().map(|(_, w)| w.sigma).sum();
            let t_next = self.walks.iter().map(|(_, w)| w.t_next).fold(f64::INFINITY, f64::min);
            let end = t_next.min(t_end);
            if end == f64::INFINITY && sigma == 0.0 {
                return None;
            }
            if sigma > 0.0 && sigma * (end - self.t) > tau {
                self.t += tau / sigma;
                return Some((self.t, sigma));
            }
            tau -= sigma * (end - self.t);
            if t_next >= t_end {
                return None;
            }
            self.t = t_next;
            for (n, w) in self.walks.iter_mut() {
                if w.t_next <= t_next {
                    w.advance(self.fields[*n].majorants());
                }
            }
        }
    }

    /// The summed extinction at `t` (world point `world`) and the layer a real collision there
    /// scatters in, picked by `u` in proportion to each layer's `σ_t` (with its index point and
    /// medium): in expectation the layers' `σ_t`-weighted mix, as "mix" composites them.
    fn medium(&self, t: f64, world: Vec3, u: f64) -> (f64, Option<(usize, [f64; 3], Point)>) {
        let mut parts: SmallVec<[(usize, [f64; 3], Point); 4]> = SmallVec::new();
        let mut total = 0.0;
        for (n, w) in &self.walks {
            if !w.covers(t) {
                continue;
            }
            let p = w.index_point(t);
            let m = self.fields[*n].at(p, world);
            if m.sigma > 0.0 {
                total += m.sigma;
                parts.push((*n, p, m));
            }
        }
        let mut target = u * total;
        let mut picked = None;
        for part in parts {
            picked = Some(part);
            target -= part.2.sigma;
            if target < 0.0 {
                break;
            }
        }
        (total, picked)
    }
}

#[cfg(test)]
mod tests;
