//! # voxray-gpu
//! voxray's GPU ray caster: wgpu (headless, compute only) with WGSL shaders that port
//! voxray-core's functions one to one. The maths has one definition, the core's; each WGSL
//! function names the Rust function it mirrors, and the parity tests (`tests/it/parity.rs`)
//! compare the two images on Mesa's software Vulkan driver.
//!
//! - [`GpuContext`]: instance, adapter, device and queue, created once ([`GpuContext::shared`])
//!   and reused; [`AdapterChoice`] picks hardware first and software only when asked;
//!   [`adapters`] lists what the system has (for `voxray info --gpu`).
//! - [`GpuRenderer`]: keeps volumes (in their native precision, see `upload.rs`) and lookup tables
//!   on the GPU between frames, so the next frame uploads only what changed; renders one volume
//!   ([`GpuRenderer::render`], or pipelined one frame behind) or a scene of several
//!   ([`GpuRenderer::render_scene`], the same image as `voxray_cpu::render_scene`).
//! - [`path::Progressive`]: the path tracer (`lighting="path"`), the port of voxray-core's `path`
//!   module, progressive like `voxray_cpu::path::Progressive`.
//!
//! ```no_run
//! # fn main() -> voxray_core::Result<()> {
//! use voxray_gpu::{AdapterChoice, GpuContext, GpuRenderer};
//! # let (volume, property, settings): (voxray_core::Volume, voxray_core::VolumeProperty, voxray_core::RenderSettings) = todo!();
//! let mut renderer = GpuRenderer::new(GpuContext::shared(AdapterChoice::Auto)?);
//! let image = renderer.render(&volume, &property, &settings)?; // premultiplied RGBA, as voxray_cpu::Image
//! # Ok(()) }
//! ```
//!
//! Empty-space skipping runs as on the CPU, from the same min/max blocks and table visibility, and
//! gives the same bits as marching every sample (`renderer/skip.rs`, `shaders/skip.wgsl`).
//! [`Sampling`] chooses how a single volume's trilinear samples are taken: blended by hand as on
//! the CPU (exact), or by the texture unit's hardware filtering (fast, the default on hardware
//! adapters; `sampling.rs`, `shaders/voxel_filtered.wgsl`). Each mode of a single volume has its
//! own pipeline (`shaders/specialize.wgsl`). A volume beyond the 3D texture limit is bricked: a
//! brick pool texture and a page table, the same bits as one texture (`bricks.rs`,
//! `shaders/voxel_bricks.wgsl`; single volumes only, sampled exactly; scenes refuse it).

mod bricks;
mod context;
pub mod gpu_data;
pub mod lightrays;
mod packed;
pub mod path;
mod prepare;
mod renderer;
mod sampling;
pub mod shaders;
mod specialize;
mod upload;

pub use bricks::{BrickedVolume, Bricking, BRICK_EDGES};
pub use context::{adapters, AdapterChoice, AdapterSummary, GpuContext};
pub use packed::{Packing, PACKED_MAX_BYTES};
pub use renderer::{FrameTimes, GpuRenderer, UploadStats, DEFAULT_CACHE_BUDGET_BYTES};
pub use sampling::Sampling;

/// A rendered image: premultiplied RGBA, `width * height` pixels, rows from the top (the layout
/// of `voxray_cpu::Image`).
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub rgba: Vec<[f32; 4]>,
}

// The bindings keep one renderer per Python object and may move it between threads.
const _: () = {
    const fn send_sync<T: Send + Sync>() {}
    const fn send<T: Send>() {}
    send_sync::<GpuContext>();
    send::<GpuRenderer>();
};
