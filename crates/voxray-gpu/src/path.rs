//! Progressive path tracing on the GPU (`lighting="path"`): the port of voxray-core's `path`
//! module (`shaders/path_*.wgsl`, with the ray caster's sampling and table files), scheduled as
//! the CPU crate's `path.rs` schedules the core: passes of samples per pixel added into a linear
//! accumulation, tone mapped at read-back by the core's [`tone_map`].
//!
//! Everything the paths read is what the core's [`PathTracer`] prepared (its checks, the layers'
//! [`LayerMedium`]s, the camera, the lights), packed here into the records of
//! `shaders/path_frame.wgsl`; the random numbers are the same `u32`s. The shader computes in f32
//! where the CPU computes in f64, so the two images agree in expectation, not bit for bit: the
//! parity test compares their means per pixel block within a few standard errors.
//!
//! The volumes go to the GPU as one storage buffer of f32 voxels (not the ray caster's cached
//! textures): one pipeline for every voxel type, at four bytes per voxel, uploaded per tracer.

use crate::context::{gpu_error, GpuContext, Pipeline, PipelineKind};
use crate::gpu_data::{self, Layer};
use crate::Image;
use bytemuck::{Pod, Zeroable};
use std::sync::{Arc, Mutex};
use voxray_core::path::lights::Emitter;
use voxray_core::path::medium::LayerMedium;
use voxray_core::path::{tone_map, PathTracer, ToneMap};
use voxray_core::render::Cancel;
use voxray_core::voxel::Voxel;
use voxray_core::{with_voxels, Error, Layer as SceneLayer, Lighting, RenderSettings, Result, SceneOptions};

/// Layers a GPU path walks at once at most (`MAX_PATH_LAYERS` in `shaders/path_frame.wgsl`).
pub const MAX_PATH_LAYERS: usize = 4;

/// Pixel-samples per submission at most: a pass is split into dispatches of whole samples of the
/// image, so that a hardware GPU's watchdog never sees one long dispatch and a cancel flag is
/// checked between them.
const SAMPLES_PER_SUBMISSION: usize = 1 << 17;

/// The per-dispatch record. Keep in sync with `PathFrame` in `shaders/path_frame.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct PathFrame {
    pub position: [f32; 3],
    pub aperture: f32,
    pub right: [f32; 3],
    pub half_w: f32,
    pub up: [f32; 3],
    pub half_h: f32,
    pub forward: [f32; 3],
    pub focus: f32,
    pub environment_scale: [f32; 3],
    pub anisotropy: f32,
    pub width: u32,
    pub height: u32,
    pub seed: u32,
    pub first_sample: u32,
    pub spp: u32,
    pub max_bounces: u32,
    pub layer_count: u32,
    pub light_count: u32,
    pub parallel: u32,
    pub show_environment: u32,
    pub has_environment: u32,
    pub row0: u32,
    pub environment_width: u32,
    pub environment_height: u32,
    pub gradient_factor: f32,
    pub specular: f32,
    pub shininess: f32,
    pub _pad: [u32; 3],
}

/// What a layer's medium holds beyond its caster `Layer` record. Keep in sync with `PathLayer`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct PathLayer {
    pub blocks: [u32; 3],
    pub block: u32,
    pub majorant_offset: u32,
    pub voxel_offset: u32,
    pub nearest: u32,
    pub labels: u32,
}

/// A light reached by next-event estimation. Keep in sync with `PathLight`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct PathLight {
    /// The travel direction (directional), the position (point) or the corner (area).
    pub point: [f32; 3],
    pub kind: u32,
    pub edge_u: [f32; 3],
    pub _pad_0: f32,
    pub edge_v: [f32; 3],
    pub _pad_1: f32,
    pub radiance: [f32; 3],
    pub _pad_2: f32,
}

pub const LIGHT_DIRECTIONAL: u32 = 0;
pub const LIGHT_POINT: u32 = 1;
pub const LIGHT_AREA: u32 = 2;

const _: () = assert!(std::mem::size_of::<PathFrame>() == 160);
const _: () = assert!(std::mem::offset_of!(PathFrame, width) == 80);
const _: () = assert!(std::mem::offset_of!(PathFrame, environment_width) == 128);
const _: () = assert!(std::mem::size_of::<PathLayer>() == 32);
const _: () = assert!(std::mem::size_of::<PathLight>() == 64);

fn f3(v: [f64; 3]) -> [f32; 3] {
    v.map(|x| x as f32)
}

/// The caster's `Layer` record of a medium, with the fields the path tracer reads set: the
/// placement (`index_from_world` rows with the translation in `w`), the gradient transform, the
/// bounds, the table, the crop and the clip planes (at `clip_offset` of `aux`).
fn layer_record(m: &LayerMedium, lut_offset: u32, clip_offset: u32) -> Layer {
    let mut r = Layer::zeroed();
    let t = &m.index_from_world;
    r.index_from_world = [0, 1, 2].map(|i| [t[i][0] as f32, t[i][1] as f32, t[i][2] as f32, t[i][3] as f32]);
    r.world_grad = [0, 1, 2].map(|j| {
        let g = m.world_grad_from_index_grad[j];
        [g[0], g[1], g[2], 0.0]
    });
    r.max_index = m.dims.map(|n| (n - 1) as f32);
    r.dims = m.dims.map(|n| n as i32);
    r.inv_unit = m.inv_unit as f32;
    r.mean_spacing = m.mean_spacing as f32;
    if let Some(c) = m.crop {
        r.has_crop = 1;
        r.crop_lo = [c[0] as f32, c[2] as f32, c[4] as f32];
        r.crop_hi = [c[1] as f32, c[3] as f32, c[5] as f32];
    }
    let (lo, scale, labels) = m.lut.domain();
    r.lut_lo = lo;
    r.lut_scale = scale;
    r.lut_last = (m.lut.entries().len() - 1) as f32;
    r.lut_labels = u32::from(labels);
    r.lut_offset = lut_offset;
    r.interpolation = if m.nearest { gpu_data::INTERPOLATION_NEAREST } else { gpu_data::INTERPOLATION_LINEAR };
    r.clip_offset = clip_offset;
    r.clip_count = m.clip_planes.len() as u32;
    r.mask_layer = gpu_data::NO_MASK;
    r.label_go_offset = gpu_data::NO_LABEL_GO;
    r
}

fn light_record(e: &Emitter) -> Option<PathLight> {
    let base = PathLight::default();
    Some(match e {
        Emitter::Directional { direction, radiance } => {
            PathLight { point: f3(*direction), kind: LIGHT_DIRECTIONAL, radiance: f3(*radiance), ..base }
        }
        Emitter::Point { position, intensity } => {
            PathLight { point: f3(*position), kind: LIGHT_POINT, radiance: f3(*intensity), ..base }
        }
        Emitter::Area { corner, edge_u, edge_v, radiance } => PathLight {
            point: f3(*corner),
            kind: LIGHT_AREA,
            edge_u: f3(*edge_u),
            edge_v: f3(*edge_v),
            radiance: f3(*radiance),
            ..base
        },
        Emitter::Environment(_) => return None,
    })
}

/// A frame's path tracer on the GPU with its accumulation (the GPU twin of
/// `voxray_cpu::path::Progressive`).
pub struct Progressive {
    ctx: Arc<GpuContext>,
    pipeline: Arc<Pipeline>,
    bind_group: wgpu::BindGroup,
    frame_buffer: wgpu::Buffer,
    record: PathFrame,
    /// Sum of the samples per pixel (linear premultiplied RGBA), its copy before the current
    /// pass (restored when the pass is cancelled), and the buffer the host reads it through.
    sum: wgpu::Buffer,
    backup: wgpu::Buffer,
    staging: wgpu::Buffer,
    width: usize,
    height: usize,
    first: u32,
    samples: u32,
    exposure: f64,
    tone_map: ToneMap,
}

impl std::fmt::Debug for Progressive {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Progressive").field("size", &(self.width, self.height)).field("samples", &self.samples).finish()
    }
}

impl Progressive {
    /// The tracer of `layers` under `settings` (whose `lighting` must be `"path"`), with no
    /// samples: the core's checks ([`PathTracer::from_settings`]), then the media, lights and
    /// camera uploaded once.
    pub fn new(ctx: Arc<GpuContext>, layers: &[SceneLayer<'_>], settings: &RenderSettings, scene: &SceneOptions) -> Result<Self> {
        Self::starting_at(ctx, layers, settings, scene, 0)
    }

    /// [`Progressive::new`] whose samples start at index `first`.
    pub fn starting_at(
        ctx: Arc<GpuContext>,
        layers: &[SceneLayer<'_>],
        settings: &RenderSettings,
        scene: &SceneOptions,
        first: u32,
    ) -> Result<Self> {
        let tracer = PathTracer::from_settings(layers, settings, scene)?;
        Self::from_tracer(ctx, &tracer, layers, first)
    }

    /// The GPU twin of the core's `tracer` (built from `layers`, for options and lights beyond
    /// the public settings, as the tests use), its samples starting at index `first`.
    pub fn from_tracer(ctx: Arc<GpuContext>, tracer: &PathTracer<'_>, layers: &[SceneLayer<'_>], first: u32) -> Result<Self> {
        ctx.check_health()?;
        let fields = tracer.fields();
        if fields.len() > MAX_PATH_LAYERS {
            return Err(Error::setting(
                "layers",
                format!("{} visible layers; the GPU path tracer walks at most {MAX_PATH_LAYERS}", fields.len()),
            ));
        }
        let limit = ctx.limits.max_storage_buffer_binding_size.min(ctx.limits.max_buffer_size);
        let mut records = vec![Layer::zeroed(); gpu_data::MAX_LAYERS];
        let mut path_layers = Vec::new();
        let (mut rgba, mut alpha, mut aux, mut majorants, mut voxels) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let visible = layers.iter().filter(|l| l.visible);
        for (n, (layer, field)) in visible.zip(fields).enumerate() {
            let m = field.medium();
            let voxel_bytes = (voxels.len() + layer.volume.data.len()) as u64 * 4;
            if voxel_bytes > limit || voxels.len() + layer.volume.data.len() > u32::MAX as usize {
                return Err(Error::setting(
                    format!("layers[{n}].volume"),
                    format!(
                        "the GPU path tracer holds the voxels as f32: {voxel_bytes} bytes with the layers before, more than \
                         max_storage_buffer_binding_size = {limit} on {}",
                        ctx.adapter().name
                    ),
                ));
            }
            records[n] = layer_record(m, rgba.len() as u32, aux.len() as u32);
            let entries = m.lut.entries();
            rgba.extend(entries.iter().map(|e| [e.rgb[0], e.rgb[1], e.rgb[2], e.alpha_step]));
            alpha.extend(entries.iter().map(|e| e.alpha));
            aux.extend(m.clip_planes.iter().map(|(o, normal)| {
                let d: f64 = (0..3).map(|a| normal[a] * o[a]).sum();
                [normal[0] as f32, normal[1] as f32, normal[2] as f32, d as f32]
            }));
            let g = &m.majorants;
            path_layers.push(PathLayer {
                blocks: g.blocks.map(|b| b as u32),
                block: g.block as u32,
                majorant_offset: majorants.len() as u32,
                voxel_offset: voxels.len() as u32,
                nearest: u32::from(m.nearest),
                labels: u32::from(m.labels),
            });
            majorants.extend(g.sigma.iter().map(|&s| s as f32));
            with_voxels!(layer.volume.data, d => voxels.extend(d.iter().map(|v| v.to_f32())));
        }
        let lights: Vec<PathLight> = tracer.lights().iter().filter_map(light_record).collect();
        let (w, h) = tracer.size();
        let cam = tracer.camera();
        let o = tracer.options();
        let surface = tracer.surface();
        let mut record = PathFrame {
            position: f3(cam.frame.position),
            aperture: o.aperture as f32,
            right: f3(cam.frame.right),
            half_w: cam.half_w as f32,
            up: f3(cam.frame.up),
            half_h: cam.half_h as f32,
            forward: f3(cam.frame.forward),
            focus: cam.focus as f32,
            anisotropy: o.anisotropy as f32,
            width: w as u32,
            height: h as u32,
            seed: o.seed,
            max_bounces: o.max_bounces,
            layer_count: fields.len() as u32,
            light_count: lights.len() as u32,
            parallel: u32::from(cam.parallel),
            show_environment: u32::from(o.show_environment),
            gradient_factor: o.gradient_factor as f32,
            specular: surface.specular as f32,
            shininess: surface.shininess as f32,
            ..PathFrame::default()
        };
        let mut environment = vec![[0f32; 4]];
        if let Some(e) = tracer.environment() {
            environment = e.texels.iter().map(|t| [t[0], t[1], t[2], 0.0]).collect();
            record.has_environment = 1;
            record.environment_scale = f3(e.scale);
            record.environment_width = e.width as u32;
            record.environment_height = e.height as u32;
        }
        let sum_bytes = (w * h * 16) as u64;
        if sum_bytes > limit || (environment.len() * 16) as u64 > limit {
            return Err(Error::setting(
                "size",
                format!(
                    "{w}x{h} (or the environment image) needs more than max_storage_buffer_binding_size = {limit} on {}",
                    ctx.adapter().name
                ),
            ));
        }

        let device = &ctx.device;
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
        let make = |label: &'static str, bytes: &[u8], usage: wgpu::BufferUsages| {
            let buffer = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                // At least one element of the largest runtime array (`PathLight`, 64 bytes): an empty
                // array still binds.
                size: (bytes.len() as u64).max(64).next_multiple_of(16),
                usage,
                mapped_at_creation: false,
            });
            if !bytes.is_empty() {
                ctx.queue.write_buffer(&buffer, 0, bytes);
            }
            buffer
        };
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let layers_buffer = make("voxray path layers", bytemuck::cast_slice(&records), storage);
        let rgba_buffer = make("voxray path lut rgba", bytemuck::cast_slice(&rgba), storage);
        let alpha_buffer = make("voxray path lut alpha", bytemuck::cast_slice(&alpha), storage);
        let aux_buffer = make("voxray path clip planes", bytemuck::cast_slice(&aux), storage);
        let frame_buffer = make("voxray path frame", bytemuck::bytes_of(&record), storage);
        let path_layer_buffer = make("voxray path media", bytemuck::cast_slice(&path_layers), storage);
        let majorant_buffer = make("voxray path majorants", bytemuck::cast_slice(&majorants), storage);
        let voxel_buffer = make("voxray path voxels", bytemuck::cast_slice(&voxels), storage);
        let light_buffer = make("voxray path lights", bytemuck::cast_slice(&lights), storage);
        let environment_buffer = make("voxray path environment", bytemuck::cast_slice(&environment), storage);
        let zeros = vec![0u8; sum_bytes as usize];
        let copy = wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
        let sum = make("voxray path sum", &zeros, storage | copy);
        let staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("voxray path readback"),
            size: sum.size(),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let backup = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("voxray path sum backup"),
            size: sum.size(),
            usage: copy,
            mapped_at_creation: false,
        });
        let pipeline = ctx.pipeline(PipelineKind::Path)?;
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("voxray path tracer"),
            layout: &pipeline.layout,
            entries: &[
                bind(2, &layers_buffer),
                bind(3, &rgba_buffer),
                bind(4, &alpha_buffer),
                bind(5, &aux_buffer),
                bind(22, &frame_buffer),
                bind(23, &path_layer_buffer),
                bind(24, &majorant_buffer),
                bind(25, &voxel_buffer),
                bind(26, &light_buffer),
                bind(27, &environment_buffer),
                bind(28, &sum),
            ],
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(gpu_error(format!("the path tracer's buffers were rejected on {}: {e}", ctx.adapter().name)));
        }
        let (exposure, tone_map) = (o.exposure, o.tone_map);
        Ok(Progressive {
            ctx,
            pipeline,
            bind_group,
            frame_buffer,
            record,
            sum,
            backup,
            staging,
            width: w,
            height: h,
            first,
            samples: 0,
            exposure,
            tone_map,
        })
    }

    /// Samples per pixel so far.
    pub fn samples(&self) -> u32 {
        self.samples
    }

    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// Adds `spp` samples per pixel (the next sample indices) in dispatches of a few whole
    /// samples of the image. Stops with [`Error::Cancelled`] once `cancel` is set, the
    /// accumulation unchanged (restored from its copy).
    pub fn pass(&mut self, spp: u32, cancel: &Cancel) -> Result<()> {
        let first = self.first.wrapping_add(self.samples);
        first.checked_add(spp).ok_or_else(|| Error::setting("spp", "more than 2^32 samples per pixel"))?;
        let ctx = self.ctx.clone();
        ctx.check_health()?;
        // llvmpipe (lavapipe) bounds the loop iterations of one invocation in all, about 65535
        // (its loop limiter): past that every loop exits at once and the pixel's remaining
        // samples are lost. One sample per dispatch keeps each invocation's count to one path's
        // (tests/it/path.rs's two-layer furnace needs it); hardware GPUs have no such limit.
        let per_dispatch = if ctx.adapter().is_software {
            1
        } else {
            (SAMPLES_PER_SUBMISSION / (self.width * self.height).max(1)).clamp(1, 64) as u32
        };
        let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut encoder =
            ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("voxray path backup") });
        encoder.copy_buffer_to_buffer(&self.sum, 0, &self.backup, 0, self.sum.size());
        ctx.queue.submit([encoder.finish()]);
        let mut done = 0u32;
        while done < spp {
            if cancel.is_cancelled() {
                let mut encoder =
                    ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("voxray path restore") });
                encoder.copy_buffer_to_buffer(&self.backup, 0, &self.sum, 0, self.sum.size());
                let restored = ctx.queue.submit([encoder.finish()]);
                wait(&ctx, restored)?;
                return Err(Error::Cancelled);
            }
            let n = per_dispatch.min(spp - done);
            let record = PathFrame { first_sample: first + done, spp: n, ..self.record };
            ctx.queue.write_buffer(&self.frame_buffer, 0, bytemuck::bytes_of(&record));
            let mut encoder =
                ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("voxray path pass") });
            {
                let mut pass = encoder
                    .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("voxray path pass"), timestamp_writes: None });
                pass.set_pipeline(&self.pipeline.pipeline);
                pass.set_bind_group(0, &self.bind_group, &[]);
                pass.dispatch_workgroups((self.width as u32).div_ceil(8), (self.height as u32).div_ceil(8), 1);
            }
            let submitted = ctx.queue.submit([encoder.finish()]);
            // At most one dispatch in flight: the next record is written only after the GPU has
            // read this one (writes are ordered before the next submission, not after this one).
            wait(&ctx, submitted)?;
            done += n;
        }
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(gpu_error(format!("a path-tracing pass was rejected on {}: {e}", ctx.adapter().name)));
        }
        ctx.check_health()?;
        self.samples += spp;
        Ok(())
    }

    /// The sum of the samples per pixel, read back.
    fn read_sum(&self) -> Result<Vec<[f32; 4]>> {
        let ctx = &self.ctx;
        let mut encoder =
            ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("voxray path readback") });
        encoder.copy_buffer_to_buffer(&self.sum, 0, &self.staging, 0, self.sum.size());
        let index = ctx.queue.submit([encoder.finish()]);
        let result: Arc<Mutex<Option<std::result::Result<(), wgpu::BufferAsyncError>>>> = Arc::new(Mutex::new(None));
        let sink = result.clone();
        self.staging.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            if let Ok(mut s) = sink.lock() {
                *s = Some(r);
            }
        });
        wait(ctx, index)?;
        let started = std::time::Instant::now();
        let mapped = loop {
            if let Some(r) = result.lock().map_err(|_| gpu_error("readback lock poisoned"))?.take() {
                break r;
            }
            if started.elapsed() > std::time::Duration::from_secs(10) {
                return Err(gpu_error("the path sum was not mapped 10 s after the copy completed"));
            }
            ctx.device.poll(wgpu::PollType::Poll).map_err(|e| gpu_error(format!("polling the device failed: {e}")))?;
            std::thread::yield_now();
        };
        mapped.map_err(|e| gpu_error(format!("reading the path sum back failed: {e}")))?;
        let sum = {
            let view =
                self.staging.slice(..).get_mapped_range().map_err(|e| gpu_error(format!("mapping the path sum failed: {e}")))?;
            bytemuck::pod_collect_to_vec::<u8, [f32; 4]>(&view)
        };
        self.staging.unmap();
        Ok(sum[..self.width * self.height].to_vec())
    }

    /// The linear mean per pixel (premultiplied RGBA; zero before any sample).
    pub fn mean(&self) -> Result<Vec<[f64; 4]>> {
        let n = f64::from(self.samples.max(1));
        Ok(self.read_sum()?.into_iter().map(|p| p.map(|v| f64::from(v) / n)).collect())
    }

    /// The mean through the exposure and the tone curve (the core's [`tone_map`]): the image.
    pub fn image(&self) -> Result<Image> {
        let rgba = self.mean()?.into_iter().map(|p| tone_map(p, self.exposure, self.tone_map)).collect();
        Ok(Image { width: self.width, height: self.height, rgba })
    }
}

fn wait(ctx: &GpuContext, index: wgpu::SubmissionIndex) -> Result<()> {
    ctx.device
        .poll(wgpu::PollType::Wait { submission_index: Some(index), timeout: None })
        .map(|_| ())
        .map_err(|e| gpu_error(format!("waiting for a path-tracing pass failed on {}: {e}", ctx.adapter().name)))
}

fn bind(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry { binding, resource: buffer.as_entire_binding() }
}

/// Path traces a scene to `settings.lighting`'s `spp` samples per pixel in one pass on the GPU
/// (see [`Progressive`] for passes); the GPU twin of `voxray_cpu::path::render_path`.
pub fn render_path(
    ctx: Arc<GpuContext>,
    layers: &[SceneLayer<'_>],
    settings: &RenderSettings,
    scene: &SceneOptions,
    cancel: &Cancel,
) -> Result<Image> {
    let Lighting::Path(p) = &settings.lighting else {
        return Err(Error::setting("lighting", "render_path needs lighting='path'"));
    };
    let mut progressive = Progressive::new(ctx, layers, settings, scene)?;
    progressive.pass(p.spp, cancel)?;
    progressive.image()
}
