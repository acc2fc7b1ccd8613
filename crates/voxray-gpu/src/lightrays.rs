//! The lighting rays of `lighting="shadows"` and `"ao"` on the GPU ray caster: the host side of
//! `shaders/lightrays.wgsl` (the port of voxray-core's `lightrays`: extinction, shadow-ray
//! transmittance, ambient occlusion) and `shaders/render_lit.wgsl` (`render::lit`, the shading
//! hook). Every parameter (shadow step, reach, AO directions and radius) comes from the core's
//! own `LitContext`, built here without fields, so both engines read one definition; this module
//! only packs them with the lights and each layer's affine maps.
//!
//! Keep the records in sync with `shaders/lightrays.wgsl` (checked by `tests/it/layout.rs`).

use crate::context::gpu_error;
use crate::gpu_data::MAX_LAYERS;
use bytemuck::{Pod, Zeroable};
use voxray_core::lightrays::{LitContext, MIN_TRANSMITTANCE};
use voxray_core::math::Mat4;
use voxray_core::{AoSettings, Error, Interpolation, Light, Lighting, RenderSettings, Result, VolumeProperty};

/// Lights [`LitFrame`] holds: more are refused (the CPU engine takes any number).
pub const MAX_LIGHTS: usize = 8;
/// `LitFrame::mode`: no lighting rays (the headlight), shadows, ambient occlusion.
pub const LIT_NONE: u32 = 0;
pub const LIT_SHADOWS: u32 = 1;
pub const LIT_AO: u32 = 2;
/// `LitLight::kind`.
pub const LIT_LIGHT_DIRECTIONAL: u32 = 0;
pub const LIT_LIGHT_POINT: u32 = 1;

/// One light of the shadows' rig: a directional light's unit vector towards the light, or a
/// point light's position (world).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct LitLight {
    pub vector_world: [f32; 3],
    pub kind: u32,
    pub color: [f32; 3],
    pub intensity: f32,
}

/// One layer's affine maps as rows (w: the translation).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct LitLayer {
    pub world_from_index: [[f32; 4]; 3],
    pub index_from_world: [[f32; 4]; 3],
}

/// The frame's lighting rays (see `shaders/lightrays.wgsl` for each field).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct LitFrame {
    pub mode: u32,
    pub light_count: u32,
    pub field_count: u32,
    pub ambient: u32,
    pub shadow_step: f32,
    pub reach: f32,
    pub min_tau: f32,
    pub ao_step: f32,
    pub ao_count: u32,
    pub ao_steps: u32,
    pub ao_strength: f32,
    pub reach_samples: u32,
    pub eye_world: [f32; 3],
    pub _pad_0: u32,
    pub fields: [[u32; 4]; 2],
    pub lights: [LitLight; MAX_LIGHTS],
    pub layers: [LitLayer; MAX_LAYERS],
    pub pass_first: u32,
    pub pass_samples: u32,
    pub _pad_1: [u32; 2],
}

const _: () = assert!(std::mem::size_of::<LitLight>() == 32);
const _: () = assert!(std::mem::size_of::<LitLayer>() == 96);
const _: () = assert!(std::mem::offset_of!(LitFrame, eye_world) == 48);
const _: () = assert!(std::mem::offset_of!(LitFrame, lights) == 96);
const _: () = assert!(std::mem::size_of::<LitFrame>() == 1136);

/// The loop iterations one invocation may run on a software adapter, in all: llvmpipe's loop
/// limiter (about 65535, counted over every loop of the invocation together, path.rs) ends every
/// loop at once past it, so a ray that marches further silently stops compositing. Half of it
/// leaves room for the loops [`view_passes`] does not count (loops of a constant trip count,
/// which the driver unrolls, are free).
pub(crate) const SOFTWARE_LOOP_BUDGET: u64 = 32_768;
/// llvmpipe's loop limiter itself (`LP_MAX_TGSI_LOOP_ITERATIONS`): what a scene, which takes no
/// passes, may need at most by [`iterations_per_view_sample`]'s upper bound.
pub(crate) const SOFTWARE_LOOP_LIMIT: u64 = 65_535;

/// Where the view samples of a composite frame's rays go on a software adapter: in passes of
/// `samples` view samples each (`LitFrame::pass_first`, `pass_samples`), every pass resuming
/// each ray where the pass before stopped, so that one invocation's loop iterations (the view
/// samples times each sample's shadow or AO rays) stay within [`SOFTWARE_LOOP_BUDGET`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct ViewPasses {
    pub count: u32,
    pub samples: u32,
}

impl ViewPasses {
    /// One pass over every sample: frames without lighting rays, and every frame on hardware.
    pub const ONE: ViewPasses = ViewPasses { count: 1, samples: u32::MAX };
}

/// The loop iterations, at most, of one view sample of `frame` (its lighting rays), counting
/// the loops whose trip count is not a constant: the lights' (or directions') loop, each ray's
/// march and, per march step, the layers' loops and the clipping planes' (`clip_planes`, the
/// most any layer has), and `classify` for the sample's own classification
/// ([`classify_iterations`]).
pub(crate) fn iterations_per_view_sample(frame: &LitFrame, clip_planes: u32, classify: u64) -> u64 {
    let fields = u64::from(frame.field_count.max(1));
    let per_step = 1 + 2 * fields + fields * u64::from(clip_planes);
    let rays = match frame.mode {
        LIT_SHADOWS => u64::from(frame.light_count) * (1 + u64::from(frame.reach_samples) * per_step),
        LIT_AO => u64::from(frame.ao_count) * (1 + u64::from(frame.ao_steps) * per_step),
        _ => 0,
    };
    1 + classify + rays
}

/// The passes of a frame whose rays take at most `max_view_samples` view samples each: one on
/// hardware, or without lighting rays; on a software adapter as many as keep each pass's loop
/// iterations within [`SOFTWARE_LOOP_BUDGET`].
pub(crate) fn view_passes(
    frame: &LitFrame,
    clip_planes: u32,
    classify: u64,
    max_view_samples: u64,
    software: bool,
) -> ViewPasses {
    if !software || frame.mode == LIT_NONE {
        return ViewPasses::ONE;
    }
    let per_sample = iterations_per_view_sample(frame, clip_planes, classify);
    let samples = (SOFTWARE_LOOP_BUDGET / per_sample).max(1);
    let count = max_view_samples.div_ceil(samples).max(1);
    if count <= 1 {
        return ViewPasses::ONE;
    }
    ViewPasses { count: u32::try_from(count).unwrap_or(u32::MAX), samples: samples as u32 }
}

/// Bytes of the AO directions' buffer: room for the most directions.
pub(crate) const DIRECTIONS_BYTES: u64 = AoSettings::MAX_DIRECTIONS as u64 * 16;

fn rows(m: &Mat4) -> [[f32; 4]; 3] {
    [0, 1, 2].map(|r| [m[r][0] as f32, m[r][1] as f32, m[r][2] as f32, m[r][3] as f32])
}

/// One layer record of the frame: `(layer index, world_from_index, index_from_world)`.
pub(crate) type LitInput = (usize, Mat4, Mat4);

/// The records of a frame lit by `settings`: the layers `layers` (each record's maps) whose
/// extinction counts are `fields`, with the shadow reach a fraction of `diagonal` (world) and the
/// view step `view_step` (`LitContext::new`'s arguments). Mode `LIT_NONE` without lighting rays.
pub(crate) fn lit_frame(
    settings: &RenderSettings,
    layers: &[LitInput],
    fields: &[usize],
    diagonal: f64,
    view_step: f64,
) -> Result<(LitFrame, Vec<[f32; 4]>)> {
    let mut frame = LitFrame { pass_samples: u32::MAX, ..LitFrame::default() };
    if !settings.lighting.uses_lighting_rays() {
        return Ok((frame, vec![[0.0; 4]]));
    }
    if let Lighting::Shadows(_) = settings.lighting {
        if settings.lights.len() > MAX_LIGHTS {
            return Err(Error::setting(
                "lights",
                format!(
                    "{} lights: lighting='shadows' on the GPU takes at most {MAX_LIGHTS}; render on the CPU (backend=\"cpu\")",
                    settings.lights.len()
                ),
            ));
        }
    }
    // Validates the model and the rig, and derives every parameter.
    let ctx = LitContext::new(settings, Vec::new(), diagonal, view_step)?;
    if fields.len() > MAX_LAYERS || layers.iter().any(|l| l.0 >= MAX_LAYERS) {
        return Err(gpu_error(format!("lighting rays over more than {MAX_LAYERS} layers")));
    }
    frame.mode = match settings.lighting {
        Lighting::Ao(_) => LIT_AO,
        _ => LIT_SHADOWS,
    };
    frame.ambient = u32::from(!matches!(&settings.lighting, Lighting::Shadows(o) if !o.ambient));
    frame.shadow_step = ctx.shadow_step() as f32;
    frame.reach = ctx.reach() as f32;
    frame.reach_samples = u32::try_from(ctx.last_shadow_sample(f64::INFINITY).max(0)).unwrap_or(u32::MAX);
    frame.min_tau = (-MIN_TRANSMITTANCE.ln()) as f32;
    frame.ao_count = ctx.ao_directions().len() as u32;
    frame.ao_steps = ctx.ao_steps();
    frame.ao_step = (ctx.ao_radius() / f64::from(ctx.ao_steps())) as f32;
    frame.ao_strength = ctx.ao_strength();
    let eye = settings.camera.frame()?.position;
    frame.eye_world = eye.map(|v| v as f32);
    frame.field_count = fields.len() as u32;
    for (i, &n) in fields.iter().enumerate() {
        frame.fields[i / 4][i % 4] = n as u32;
    }
    for &(n, world_from_index, index_from_world) in layers {
        frame.layers[n] = LitLayer { world_from_index: rows(&world_from_index), index_from_world: rows(&index_from_world) };
    }
    if frame.mode == LIT_SHADOWS {
        let mut count = 0;
        for light in &ctx.lights {
            let record = match light {
                Light::Directional { direction_world: d, color, intensity } => {
                    let len = voxray_core::math::norm(*d);
                    let to_light = [-d[0] / len, -d[1] / len, -d[2] / len];
                    LitLight {
                        vector_world: to_light.map(|v| v as f32),
                        kind: LIT_LIGHT_DIRECTIONAL,
                        color: *color,
                        intensity: *intensity,
                    }
                }
                Light::Point { position_world: q, color, intensity } => {
                    LitLight { vector_world: q.map(|v| v as f32), kind: LIT_LIGHT_POINT, color: *color, intensity: *intensity }
                }
                // Refused by `Lighting::validate` for shadows.
                Light::Area { .. } | Light::Environment { .. } => continue,
            };
            frame.lights[count] = record;
            count += 1;
        }
        frame.light_count = count as u32;
    }
    let directions = ctx.ao_directions().iter().map(|d| [d[0] as f32, d[1] as f32, d[2] as f32, 0.0]).collect();
    Ok((frame, directions))
}

/// The loop iterations a view sample's own classification may take under `property`, for
/// [`iterations_per_view_sample`]: gradient opacity's nodes and the like within 64, and in the
/// smooth label mode its support search (sample_labels.wgsl, `bspline_support`): for each of the
/// 64 voxels, a loop over the labels found so far, taken here as up to 8 labels in a support.
/// Session 18 saw a few of the frog's rays lose their opacity under shadows in this mode: the
/// loop limiter, which this count keeps the passes under.
pub(crate) fn classify_iterations(property: &VolumeProperty) -> u64 {
    if property.interpolation == Interpolation::SmoothLabels {
        64 * 8
    } else {
        64
    }
}

/// The frame's lighting records on the GPU (bindings 30 and 31 of the ray caster).
pub(crate) struct LitBuffers {
    pub frame: wgpu::Buffer,
    pub directions: wgpu::Buffer,
}

impl LitBuffers {
    pub fn new(device: &wgpu::Device) -> Self {
        let buffer = |label: &str, size: u64| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        LitBuffers {
            frame: buffer("voxray lighting", std::mem::size_of::<LitFrame>() as u64),
            directions: buffer("voxray AO directions", DIRECTIONS_BYTES),
        }
    }

    /// Uploads one frame's records (a few hundred bytes); returns the bytes written.
    /// Rewrites the record's pass (`pass_first`, `pass_samples`) for the next submission.
    pub fn write_pass(&self, queue: &wgpu::Queue, first: u32, samples: u32) {
        queue.write_buffer(
            &self.frame,
            std::mem::offset_of!(LitFrame, pass_first) as u64,
            bytemuck::cast_slice(&[first, samples]),
        );
    }

    pub fn write(&self, queue: &wgpu::Queue, frame: &LitFrame, directions: &[[f32; 4]]) -> u64 {
        queue.write_buffer(&self.frame, 0, bytemuck::bytes_of(frame));
        let n = directions.len().min(AoSettings::MAX_DIRECTIONS as usize);
        queue.write_buffer(&self.directions, 0, bytemuck::cast_slice(&directions[..n]));
        (std::mem::size_of::<LitFrame>() + n * 16) as u64
    }
}

/// Lighting rays on a volume in a brick pool are refused: the shadow and AO rays would read the
/// page table on every sample of every ray, and no parity test covers that pipeline (its cold
/// compile costs CI more than its use is worth today), so `auto` draws such a frame on the CPU.
pub(crate) fn bricked_refusal() -> Error {
    Error::setting(
        "lighting",
        "lighting='shadows' and 'ao' on a volume beyond the GPU's largest 3D texture (a brick pool) are drawn by the CPU engine only (backend=\"cpu\")",
    )
}

/// A scene with lighting rays on a software adapter whose rays may run past llvmpipe's loop
/// limiter ([`SOFTWARE_LOOP_LIMIT`], by the upper bound of [`iterations_per_view_sample`]) is refused: the scene integrator keeps every layer's ray
/// state in the invocation (scene.wgsl), so it is not split into passes as a single volume's
/// composite is, and a ray cut short would silently lose opacity.
pub(crate) fn software_scene_check(
    frame: &LitFrame,
    clip_planes: u32,
    classify: u64,
    layers: usize,
    max_view_samples: u64,
) -> Result<()> {
    if frame.mode == LIT_NONE {
        return Ok(());
    }
    let needed = max_view_samples
        .saturating_mul(iterations_per_view_sample(frame, clip_planes, classify))
        .saturating_mul(layers.max(1) as u64);
    if needed > SOFTWARE_LOOP_LIMIT {
        return Err(Error::setting(
            "lighting",
            format!(
                "this scene's lighting rays need up to {needed} loop iterations a ray, more than a software GPU adapter \
                 runs in one invocation ({SOFTWARE_LOOP_LIMIT}); draw it on the CPU (backend=\"cpu\"), or with a coarser \
                 sample_distance or a shorter shadow reach"
            ),
        ));
    }
    Ok(())
}
