//! Bricked volumes: the host side of `shaders/voxel_bricks.wgsl`. A volume longer than the
//! device's 3D texture limit along some axis (or than [`Bricking::max_volume_voxels`], which
//! tests and benchmarks lower) is cut into bricks of `brick`³ voxels (the last along an axis
//! shorter), and uploaded as a brick pool and a page table:
//!
//! - the pool: one 3D texture in the volume's format (the table of `upload.rs`), at most the
//!   limit along each axis, made of slots of `brick`³ texels; each brick whose voxels are not
//!   all one value takes one slot, in brick order (x fastest);
//! - the page table: per brick, its slot's coordinates (packed, `gpu_data::SLOT_BITS` each), or
//!   `gpu_data::NO_SLOT` and the f32 bits of the one
//!   value its voxels hold (the value `Voxel::to_f32` gives, as the texture holds it) — such a
//!   brick needs no pool memory and reads the same value;
//! - a [`BrickTable`] record per layer (the bricks, the edge, the pool's slots).
//!
//! The shader translates each voxel fetch on its own (`brick_texel`), so the samples, their
//! interpolation and gradients, empty-space skipping and the tables are those of the un-bricked
//! volume: the same values reach the same arithmetic, and the image is the same bits
//! (`tests/it/bricks.rs`). No apron is needed for that. (An engine that translated once per sample
//! and read the whole stencil from one brick would need one: the cell gradient reads voxels
//! `base - 1 ..= base + 2` around a cell's base corner, and the nearest rule with a voxel
//! gradient `round(p) ± 1`, up to `floor(p) + 2`; so 1 voxel before and 2 after each brick, or
//! 2 on each side, and B + 4 texels per slot edge.)
//!
//! Bricks are not chosen by the frame's table (a brick the table draws nothing of still takes a
//! slot): the pool depends on the voxels only, so a new transfer function uploads nothing.

use crate::context::{gpu_error, GpuContext};
use crate::gpu_data::{BrickTable, MAX_LAYERS, NO_SLOT, SLOT_BITS};
use crate::sampling::FilteredFormat;
use crate::upload::{self, GpuVolume};
use voxray_core::voxel::Voxel;
use voxray_core::{with_voxels, Error, Result, Volume};

/// Bytes of the per-layer brick tables (`brick_tables` in `shaders/voxel_bricks.wgsl`).
pub(crate) const BRICK_TABLES_BYTES: u64 = (MAX_LAYERS * std::mem::size_of::<BrickTable>()) as u64;

/// The brick edges tried, largest first, when [`Bricking::brick_voxels`] leaves it open: the
/// largest whose pool fits the limit is taken (larger bricks mean a smaller page table, smaller
/// ones fit a pool around a volume of awkward shape and leave out more one-valued space).
pub const BRICK_EDGES: [u32; 5] = [64, 32, 16, 8, 4];

/// When and how [`crate::GpuRenderer`] bricks a volume ([`crate::GpuRenderer::set_bricking`]).
/// The default bricks only volumes the device cannot hold as one texture.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Bricking {
    /// Volumes with an axis longer than this many voxels are bricked. `None`: the device's
    /// `max_texture_dimension_3d`. A lower value forces bricking (tests, benchmarks); the pool
    /// itself is bounded by the device's limit.
    pub max_volume_voxels: Option<u32>,
    /// Voxels per brick edge, a power of two. `None`: the largest of [`BRICK_EDGES`] whose pool
    /// fits.
    pub brick_voxels: Option<u32>,
}

/// What a bricked volume holds on the GPU besides its pool texture.
pub(crate) struct Bricked {
    /// The layer's table (`page_offset` 0: a frame binds one volume's pages).
    pub table: BrickTable,
    /// The page entries, (slot, value bits) per brick.
    pub pages: wgpu::Buffer,
    /// Bricks with a pool slot, and those of one value (no slot).
    pub resident: usize,
    pub constant: usize,
}

/// A bricked volume as the renderer reports it ([`crate::GpuRenderer::bricked_volumes`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BrickedVolume {
    pub dims: [usize; 3],
    /// Voxels per brick edge, and bricks along each axis.
    pub brick_voxels: u32,
    pub bricks: [u32; 3],
    /// Bricks with a pool slot, and bricks of one value (no slot).
    pub resident: usize,
    pub constant: usize,
    /// The pool texture's size in texels, and the bytes of pool and page table.
    pub pool_texels: [u32; 3],
    pub bytes: u64,
}

impl BrickedVolume {
    pub(crate) fn of(dims: [usize; 3], v: &GpuVolume) -> Option<Self> {
        let b = v.bricks.as_ref()?;
        let t = b.table;
        Some(BrickedVolume {
            dims,
            brick_voxels: t.brick,
            bricks: t.bricks,
            resident: b.resident,
            constant: b.constant,
            pool_texels: t.slots.map(|s| s * t.brick),
            bytes: v.bytes,
        })
    }
}

/// A volume's bricks of one edge, and the pool they would take.
struct Plan {
    brick: usize,
    bricks: [usize; 3],
    /// Per brick (x fastest): `None` for a brick that needs a slot, else its one value's bits.
    values: Vec<Option<u32>>,
    resident: usize,
    slots: [usize; 3],
}

impl Plan {
    fn new<T: Voxel>(data: &[T], dims: [usize; 3], brick: usize) -> Self {
        let bricks = dims.map(|d| d.div_ceil(brick));
        let mut values = Vec::with_capacity(bricks.iter().product());
        for kz in 0..bricks[2] {
            for ky in 0..bricks[1] {
                for kx in 0..bricks[0] {
                    values.push(one_value(data, dims, [kx, ky, kz].map(|k| k * brick), brick));
                }
            }
        }
        let resident = values.iter().filter(|v| v.is_none()).count();
        Plan { brick, bricks, values, resident, slots: [0; 3] }
    }

    /// Arranges the resident bricks in slots of a pool at most `limit` texels along each axis
    /// (rows of slots along x first, then y, then z); false when they do not fit.
    fn fit(&mut self, limit: usize) -> bool {
        // A page entry packs each slot coordinate in SLOT_BITS bits.
        let per_axis = (limit / self.brick).min(1 << SLOT_BITS);
        if per_axis == 0 {
            return false;
        }
        let n = self.resident.max(1);
        let sx = n.min(per_axis);
        let sy = n.div_ceil(sx).min(per_axis);
        let sz = n.div_ceil(sx * sy);
        self.slots = [sx, sy, sz];
        sz <= per_axis
    }

    fn capacity(&self, limit: usize) -> usize {
        (limit / self.brick).min(1 << SLOT_BITS).pow(3)
    }
}

/// The f32 bits of the one value the brick at `lo` holds, or `None` when it holds several.
fn one_value<T: Voxel>(data: &[T], dims: [usize; 3], lo: [usize; 3], brick: usize) -> Option<u32> {
    let [nx, ny, _] = dims;
    let hi: [usize; 3] = std::array::from_fn(|a| (lo[a] + brick).min(dims[a]));
    let first = data[(lo[2] * ny + lo[1]) * nx + lo[0]].to_f32().to_bits();
    for z in lo[2]..hi[2] {
        for y in lo[1]..hi[1] {
            let row = (z * ny + y) * nx;
            if data[row + lo[0]..row + hi[0]].iter().any(|v| v.to_f32().to_bits() != first) {
                return None;
            }
        }
    }
    Some(first)
}

/// The axis longer than `max` voxels, if any.
pub(crate) fn long_axis(dims: [usize; 3], max: u32) -> Option<usize> {
    (0..3).find(|&a| dims[a] > max as usize)
}

/// Uploads `volume` as one texture, or as a brick pool and page table when an axis is longer
/// than `bricking` allows.
pub(crate) fn upload_volume(
    ctx: &GpuContext,
    volume: &Volume<'_>,
    frame: u64,
    bricking: &Bricking,
    filtered: Option<FilteredFormat>,
    packed: bool,
) -> Result<GpuVolume> {
    match bricked_axis(ctx, volume, bricking) {
        None => upload::upload_as(ctx, volume, frame, filtered, packed),
        // A pool is sampled exactly (the renderer asks for no filtered format then).
        Some(axis) => upload_bricked(ctx, volume, frame, bricking, axis),
    }
}

/// The axis too long for one texture under `bricking`, if `volume` is to be bricked.
fn bricked_axis(ctx: &GpuContext, volume: &Volume<'_>, bricking: &Bricking) -> Option<usize> {
    let limit = ctx.limits.max_texture_dimension_3d;
    let max = bricking.max_volume_voxels.unwrap_or(limit).min(limit);
    long_axis(volume.grid.dims, max)
}

/// Whether `volume` is uploaded as a brick pool under `bricking`.
pub(crate) fn is_bricked(ctx: &GpuContext, volume: &Volume<'_>, bricking: &Bricking) -> bool {
    bricked_axis(ctx, volume, bricking).is_some()
}

/// The pool and page table of `volume`, whose axis `axis` is too long for one texture.
fn upload_bricked(ctx: &GpuContext, volume: &Volume<'_>, frame: u64, bricking: &Bricking, axis: usize) -> Result<GpuVolume> {
    let dims = volume.grid.dims;
    let limit = ctx.limits.max_texture_dimension_3d as usize;
    let adapter = &ctx.adapter().name;
    let edges: Vec<u32> = match bricking.brick_voxels {
        Some(b) if !b.is_power_of_two() || b as usize > limit => {
            return Err(Error::setting(
                "brick_voxels",
                format!(
                    "{b} voxels per brick edge: must be a power of two, at most max_texture_dimension_3d = {limit} on {adapter}"
                ),
            ));
        }
        Some(b) => vec![b],
        None => BRICK_EDGES.iter().copied().filter(|&b| b as usize <= limit).collect(),
    };
    let mut tried = Vec::new();
    let mut chosen = None;
    for &edge in &edges {
        let mut plan = with_voxels!(volume.data, d => Plan::new(d, dims, edge as usize));
        if plan.fit(limit) {
            chosen = Some(plan);
            break;
        }
        tried.push(format!("{} bricks of {edge}^3 for {} slots", plan.resident, plan.capacity(limit)));
    }
    let Some(plan) = chosen else {
        return Err(Error::Volume(format!(
            "dims {dims:?}: axis {axis} has {} voxels, more than the GPU's max_texture_dimension_3d = {limit} on {adapter}, \
             and its bricks do not fit a brick pool within that limit ({}); render it on the CPU or downsample it",
            dims[axis],
            tried.join(", ")
        )));
    };
    let [sx, sy, _] = plan.slots;
    let slot_at = |slot: usize| [slot % sx, slot / sx % sy, slot / (sx * sy)];
    let pages: Vec<[u32; 2]> = {
        let mut slot = 0usize;
        plan.values
            .iter()
            .map(|v| match v {
                Some(bits) => [NO_SLOT, *bits],
                None => {
                    let [x, y, z] = slot_at(slot).map(|c| c as u32);
                    slot += 1;
                    [x | y << SLOT_BITS | z << (2 * SLOT_BITS), 0]
                }
            })
            .collect()
    };
    let page_bytes = (pages.len() * 8) as u64;
    let buffer_limit = ctx.limits.max_storage_buffer_binding_size.min(ctx.limits.max_buffer_size);
    if page_bytes > buffer_limit {
        return Err(Error::Volume(format!(
            "dims {dims:?}: its page table of {} bricks needs {page_bytes} bytes, more than the GPU's \
             max_storage_buffer_binding_size = {buffer_limit} on {adapter}; render it on the CPU",
            pages.len()
        )));
    }
    let (format, kind) = upload::texture_format(ctx, &volume.data);
    let bpt = format.block_copy_size(None).unwrap_or(4) as usize;
    let b = plan.brick;
    let pool = plan.slots.map(|s| (s * b) as u32);
    let pool_bytes = pool.iter().map(|&p| p as u64).product::<u64>() * bpt as u64;
    let device = &ctx.device;
    let oom = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
    let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let texture = upload::voxel_texture(device, "voxray brick pool", pool, format);
    let [nx, ny, _] = dims;
    let mut slot = 0usize;
    let mut bytes = Vec::new();
    for (n, value) in plan.values.iter().enumerate() {
        if value.is_some() {
            continue;
        }
        let k = [n % plan.bricks[0], n / plan.bricks[0] % plan.bricks[1], n / (plan.bricks[0] * plan.bricks[1])];
        let lo = k.map(|k| k * b);
        let extent: [usize; 3] = std::array::from_fn(|a| b.min(dims[a] - lo[a]));
        bytes.clear();
        for z in lo[2]..lo[2] + extent[2] {
            for y in lo[1]..lo[1] + extent[1] {
                let row = (z * ny + y) * nx + lo[0];
                bytes.extend_from_slice(&upload::texel_bytes(&volume.data, format, row..row + extent[0]));
            }
        }
        let origin = slot_at(slot).map(|s| (s * b) as u32);
        ctx.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &texture,
                mip_level: 0,
                origin: wgpu::Origin3d { x: origin[0], y: origin[1], z: origin[2] },
                aspect: wgpu::TextureAspect::All,
            },
            &bytes,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some((extent[0] * bpt) as u32),
                rows_per_image: Some(extent[1] as u32),
            },
            wgpu::Extent3d { width: extent[0] as u32, height: extent[1] as u32, depth_or_array_layers: extent[2] as u32 },
        );
        slot += 1;
    }
    let page_buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("voxray brick pages"),
        size: page_bytes.max(16),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    ctx.queue.write_buffer(&page_buffer, 0, bytemuck::cast_slice(&pages));
    let invalid = pollster::block_on(validation.pop());
    let out_of_memory = pollster::block_on(oom.pop());
    if let Some(e) = out_of_memory {
        return Err(Error::Volume(format!(
            "dims {dims:?} need a {pool:?} brick pool of {pool_bytes} bytes as {format:?}, more than {adapter} can allocate ({e})"
        )));
    }
    if let Some(e) = invalid {
        return Err(gpu_error(format!("uploading the brick pool of a {dims:?} volume as {format:?} failed: {e}")));
    }
    let table = BrickTable {
        bricks: plan.bricks.map(|n| n as u32),
        brick: b as u32,
        slots: plan.slots.map(|s| s as u32),
        page_offset: 0,
    };
    let bricked = Bricked { table, pages: page_buffer, resident: plan.resident, constant: plan.values.len() - plan.resident };
    let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
    Ok(GpuVolume::new(view, texture, kind, format, pool_bytes + page_bytes, frame, Some(bricked)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_valued_bricks_need_no_slot_and_the_rest_fit_in_rows_of_slots() {
        // 20 x 8 x 8 in bricks of 8: 3 x 1 x 1 bricks, the middle one all 7s.
        let dims = [20, 8, 8];
        let data: Vec<u8> = (0..20 * 64).map(|i| if (8..16).contains(&(i % 20)) { 7 } else { (i % 5) as u8 }).collect();
        let mut plan = Plan::new(&data, dims, 8);
        assert_eq!(plan.bricks, [3, 1, 1]);
        assert_eq!(plan.values, vec![None, Some(7.0f32.to_bits()), None]);
        assert_eq!(plan.resident, 2);
        assert!(plan.fit(16));
        assert_eq!(plan.slots, [2, 1, 1]);
        // A pool of one slot per axis holds one brick, not two.
        assert!(!plan.fit(8));
        assert!(plan.fit(2048));
        assert_eq!(plan.slots, [2, 1, 1]);
    }

    #[test]
    fn slots_fill_rows_then_layers() {
        let dims = [40, 40, 40];
        let data: Vec<f32> = (0..40 * 40 * 40).map(|i| i as f32).collect();
        let mut plan = Plan::new(&data, dims, 16);
        assert_eq!(plan.bricks, [3, 3, 3]);
        assert_eq!(plan.resident, 27);
        // 64 texels: 4 slots per axis; 27 bricks take 4 x 4 x 2 slots.
        assert!(plan.fit(64));
        assert_eq!(plan.slots, [4, 4, 2]);
        // 32 texels: 8 slots, too few.
        assert!(!plan.fit(32));
    }
}
