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
}

const _: () = assert!(std::mem::size_of::<LitLight>() == 32);
const _: () = assert!(std::mem::size_of::<LitLayer>() == 96);
const _: () = assert!(std::mem::offset_of!(LitFrame, eye_world) == 48);
const _: () = assert!(std::mem::offset_of!(LitFrame, lights) == 96);
const _: () = assert!(std::mem::size_of::<LitFrame>() == 1120);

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
    let mut frame = LitFrame::default();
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

/// What the GPU ray caster does not draw with lighting rays yet: `lighting="shadows"` on a
/// layer in the smooth label mode. On lavapipe a few rays of such frames lose their opacity
/// (12 of 4096 pixels of the frog at 64², the rest within the parity bound), which shadow rays
/// never change on the CPU; until that is understood the frame is refused, so that `auto` draws
/// it on the CPU. AO in the smooth label mode agrees with the CPU and is drawn.
pub(crate) fn lit_refuses(property: &VolumeProperty, settings: &RenderSettings) -> Result<()> {
    if matches!(settings.lighting, Lighting::Shadows(_)) && property.interpolation == Interpolation::SmoothLabels {
        return Err(Error::setting(
            "interpolation",
            "lighting='shadows' with smooth label interpolation is drawn by the CPU engine only (backend=\"cpu\")",
        ));
    }
    Ok(())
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
    pub fn write(&self, queue: &wgpu::Queue, frame: &LitFrame, directions: &[[f32; 4]]) -> u64 {
        queue.write_buffer(&self.frame, 0, bytemuck::bytes_of(frame));
        let n = directions.len().min(AoSettings::MAX_DIRECTIONS as usize);
        queue.write_buffer(&self.directions, 0, bytemuck::cast_slice(&directions[..n]));
        (std::mem::size_of::<LitFrame>() + n * 16) as u64
    }
}
