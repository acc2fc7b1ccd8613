//! Volumes on the GPU: the texture format per voxel type, the upload in bounded slabs, the limits,
//! and the key a cached volume is found by.
//!
//! Formats (all read with `textureLoad`; the ray caster interpolates by hand, as the CPU does, so
//! no format needs to be filterable and hardware filtering's 8-bit weights never enter):
//!
//! | voxels | texture | on upload |
//! |---|---|---|
//! | uint8, int8 | R8Uint, R8Sint | as they are |
//! | uint16, int16 | R16Uint, R16Sint | as they are |
//! | float32 | R32Float | as they are |
//! | uint32, int32, float64 | R32Float | `Voxel::to_f32`, the conversion the CPU makes on every fetch: the same values, the same memory as a 32-bit integer texture |
//!
//! Integer formats give the exact voxel values without the rescaling (and rounding) that
//! unorm/snorm formats would need. Where the adapter cannot bind one of them as a 3D texture the
//! volume falls back to R32Float (converted, 2-4x the memory).

use crate::bricks::Bricked;
use crate::context::{gpu_error, GpuContext};
use crate::sampling::FilteredFormat;
use crate::shaders::TexelKind;
use std::borrow::Cow;
use voxray_core::voxel::{Voxel, VoxelSlice};
use voxray_core::{with_voxels, Error, Result, Volume};

/// Largest slab of voxel bytes handed to `write_texture` at once, so uploading a large volume
/// never needs a staging copy of all of it.
const SLAB_BYTES: usize = 64 << 20;

/// Identifies a volume's voxels: where they live, how many, their type and shape, their range,
/// and a fingerprint of 4096 of them (so a buffer freed and reused at the same address with
/// other data is not mistaken for the cached one). The placement (spacing, origin, direction,
/// world_from_volume) is not part of it: moving a volume re-uploads nothing. Voxels edited in
/// place are not detected: call `GpuRenderer::forget_volumes`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) struct VolumeKey {
    ptr: usize,
    len: usize,
    voxel_type: &'static str,
    dims: [usize; 3],
    range: (u64, u64),
    fingerprint: u64,
}

impl VolumeKey {
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    pub fn of(volume: &Volume<'_>) -> Self {
        let (ptr, voxel_type, fingerprint) = with_voxels!(volume.data, d => (d.as_ptr() as usize, voxel_name(d), fingerprint(d)));
        VolumeKey {
            ptr,
            len: volume.data.len(),
            voxel_type,
            dims: volume.grid.dims,
            range: (volume.range.0.to_bits(), volume.range.1.to_bits()),
            fingerprint,
        }
    }
}

fn voxel_name<T: Voxel>(_: &[T]) -> &'static str {
    T::NAME
}

/// FNV-1a over the f64 bits of up to 4096 evenly spaced voxels.
fn fingerprint<T: Voxel>(data: &[T]) -> u64 {
    let stride = (data.len() / 4096).max(1);
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for v in data.iter().step_by(stride) {
        for byte in v.to_f64().to_bits().to_le_bytes() {
            h = (h ^ u64::from(byte)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

/// A volume resident on the GPU.
pub(crate) struct GpuVolume {
    pub view: wgpu::TextureView,
    // Kept alive with its view.
    _texture: wgpu::Texture,
    pub kind: TexelKind,
    pub format: wgpu::TextureFormat,
    /// The fast sampling mode's format, or `None` for the exact mode's texture.
    pub filtered: Option<FilteredFormat>,
    /// Uploaded with packed cells (packed.rs).
    pub packed: bool,
    pub bytes: u64,
    /// The frame that last used it (least recently used volumes are evicted first).
    pub last_used: u64,
    /// The page table when the texture is a brick pool (bricks.rs).
    pub bricks: Option<Bricked>,
}

impl GpuVolume {
    /// An exact-mode volume (bricked volumes are sampled exactly).
    pub fn new(
        view: wgpu::TextureView,
        texture: wgpu::Texture,
        kind: TexelKind,
        format: wgpu::TextureFormat,
        bytes: u64,
        last_used: u64,
        bricks: Option<Bricked>,
    ) -> Self {
        GpuVolume { view, _texture: texture, kind, format, filtered: None, packed: false, bytes, last_used, bricks }
    }
}

/// The format a voxel type is stored in on this adapter, and its sample type.
pub(crate) fn texture_format(ctx: &GpuContext, data: &VoxelSlice<'_>) -> (wgpu::TextureFormat, TexelKind) {
    use wgpu::TextureFormat as F;
    let native = match data {
        VoxelSlice::U8(_) => Some((F::R8Uint, TexelKind::Uint)),
        VoxelSlice::I8(_) => Some((F::R8Sint, TexelKind::Sint)),
        VoxelSlice::U16(_) => Some((F::R16Uint, TexelKind::Uint)),
        VoxelSlice::I16(_) => Some((F::R16Sint, TexelKind::Sint)),
        VoxelSlice::U32(_) | VoxelSlice::I32(_) | VoxelSlice::F32(_) | VoxelSlice::F64(_) => None,
    };
    match native {
        Some((format, kind)) if ctx.integer_formats.get(&format).copied().unwrap_or(false) => (format, kind),
        _ => (F::R32Float, TexelKind::Float),
    }
}

/// The bytes of voxels `range` in the texture's format.
pub(crate) fn texel_bytes<'a>(
    data: &VoxelSlice<'a>,
    format: wgpu::TextureFormat,
    range: std::ops::Range<usize>,
) -> Cow<'a, [u8]> {
    // The voxels' own bytes where the format stores them as they are (no copy: a fresh copy per
    // slab was fresh pages for the kernel to fault in and zero, much of a large upload's time).
    if format == wgpu::TextureFormat::R32Float {
        if let VoxelSlice::F32(d) = *data {
            return Cow::Borrowed(bytemuck::cast_slice(&d[range]));
        }
        return Cow::Owned(with_voxels!(*data, d => d[range].iter().flat_map(|v| v.to_f32().to_le_bytes()).collect()));
    }
    // The native integer formats, in the host's byte order (little-endian on every GPU host).
    match *data {
        VoxelSlice::U8(d) => Cow::Borrowed(&d[range]),
        VoxelSlice::I8(d) => Cow::Borrowed(bytemuck::cast_slice(&d[range])),
        VoxelSlice::U16(d) => Cow::Borrowed(bytemuck::cast_slice(&d[range])),
        VoxelSlice::I16(d) => Cow::Borrowed(bytemuck::cast_slice(&d[range])),
        // texture_format never gives these an integer format.
        _ => Cow::Owned(with_voxels!(*data, d => d[range].iter().flat_map(|v| v.to_f32().to_le_bytes()).collect())),
    }
}

/// Checks the volume against the adapter's limits: the error names the limit and the size.
/// The renderer bricks volumes beyond the 3D texture limit (bricks.rs) before they get here;
/// masks, which are not bricked, are refused.
pub(crate) fn check_limits(ctx: &GpuContext, volume: &Volume<'_>, format: wgpu::TextureFormat) -> Result<u64> {
    let dims = volume.grid.dims;
    let max = ctx.limits.max_texture_dimension_3d as usize;
    if let Some(axis) = (0..3).find(|&a| dims[a] > max) {
        return Err(Error::Volume(format!(
            "dims {dims:?}: axis {axis} has {} voxels, more than the GPU's max_texture_dimension_3d = {max} on {} \
             (masks are not split into bricks); render it on the CPU or downsample it",
            dims[axis],
            ctx.adapter().name
        )));
    }
    let bytes_per_texel = format.block_copy_size(None).unwrap_or(4) as u64;
    Ok(volume.grid.voxel_count() as u64 * bytes_per_texel)
}

/// Creates the texture and uploads the voxels in slabs of whole z-slices.
pub(crate) fn upload(ctx: &GpuContext, volume: &Volume<'_>, frame: u64) -> Result<GpuVolume> {
    upload_as(ctx, volume, frame, None, false)
}

/// [`upload`] in the fast sampling mode's format `filtered` (`None`: the exact mode's), or with
/// packed cells (`packed`, the exact mode only: packed.rs).
pub(crate) fn upload_as(
    ctx: &GpuContext,
    volume: &Volume<'_>,
    frame: u64,
    filtered: Option<FilteredFormat>,
    packed: bool,
) -> Result<GpuVolume> {
    let (single, kind) = match filtered {
        // Sampled as f32 (`texture_3d<f32>`); the pipeline is picked by `filtered`, not `kind`.
        Some(f) => (f.texture_format(), TexelKind::Float),
        None => texture_format(ctx, &volume.data),
    };
    let packed_format = if packed && filtered.is_none() { crate::packed::packed_format(single) } else { None };
    let format = packed_format.unwrap_or(single);
    let bytes = check_limits(ctx, volume, format)?;
    let [nx, ny, nz] = volume.grid.dims;
    let bpt = (bytes / volume.grid.voxel_count() as u64) as usize;
    let device = &ctx.device;
    let oom = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
    let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let texture = voxel_texture(device, "voxray volume", [nx, ny, nz].map(|n| n as u32), format);
    let slice_voxels = nx * ny;
    let slab = (SLAB_BYTES / (slice_voxels * bpt).max(1)).clamp(1, nz);
    let mut packed_slab = Vec::new();
    let mut z = 0;
    while z < nz {
        let depth = slab.min(nz - z);
        let single_texels = texel_bytes(&volume.data, single, z * slice_voxels..(z + depth) * slice_voxels);
        let data: &[u8] = if packed_format.is_some() {
            // One buffer for every slab, so its pages are faulted in once.
            crate::packed::pack_slices_into(&mut packed_slab, &single_texels, bpt / 4, nx, ny);
            &packed_slab
        } else {
            &single_texels
        };
        ctx.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &texture,
                mip_level: 0,
                origin: wgpu::Origin3d { x: 0, y: 0, z: z as u32 },
                aspect: wgpu::TextureAspect::All,
            },
            data,
            wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some((nx * bpt) as u32), rows_per_image: Some(ny as u32) },
            wgpu::Extent3d { width: nx as u32, height: ny as u32, depth_or_array_layers: depth as u32 },
        );
        z += depth;
        if z < nz {
            // wgpu holds each written slab in a staging buffer until the next submission and
            // frees it once the device is done with it: submit and wait after each slab, so the
            // upload's peak is one slab beside the texture, not a second copy of the volume.
            let index = ctx.queue.submit([]);
            device
                .poll(wgpu::PollType::Wait { submission_index: Some(index), timeout: None })
                .map_err(|e| gpu_error(format!("uploading a {:?} volume failed: {e}", volume.grid.dims)))?;
        }
    }
    let invalid = pollster::block_on(validation.pop());
    let out_of_memory = pollster::block_on(oom.pop());
    if let Some(e) = out_of_memory {
        return Err(Error::Volume(format!(
            "dims {:?} need {bytes} bytes of GPU memory as {format:?}, more than {} can allocate ({e})",
            volume.grid.dims,
            ctx.adapter().name
        )));
    }
    if let Some(e) = invalid {
        return Err(gpu_error(format!("uploading a {:?} volume as {format:?} failed: {e}", volume.grid.dims)));
    }
    let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
    Ok(GpuVolume {
        view,
        _texture: texture,
        kind,
        format,
        filtered,
        packed: packed_format.is_some(),
        bytes,
        last_used: frame,
        bricks: None,
    })
}

/// A 3D texture of `size` texels in `format` that shaders sample and `write_texture` fills: a
/// volume's (above) or a brick pool's (bricks.rs).
pub(crate) fn voxel_texture(device: &wgpu::Device, label: &str, size: [u32; 3], format: wgpu::TextureFormat) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d { width: size[0], height: size[1], depth_or_array_layers: size[2] },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D3,
        format,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    })
}
