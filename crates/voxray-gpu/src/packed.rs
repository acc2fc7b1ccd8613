//! Packed cells: a single volume uploaded so that each texel holds the 2 x 2 voxels of its
//! z-slice that a trilinear cell's near (or far) face reads, `(x, y)`, `(x + 1, y)`, `(x, y + 1)`,
//! `(x + 1, y + 1)` (each `+ 1` clamped to the last voxel, as `Sampler::corner_offset` adds none
//! along an axis of one voxel), in the 4-channel twin of the volume's own format. The exact
//! sampling mode then reads a cell with 2 texel loads instead of 8 (`PACKED_CELLS` in
//! `shaders/sample.wgsl`); single voxels are the texel's first channel, so every other read is
//! unchanged and the image is the same bits.
//!
//! This is for software adapters: on lavapipe a texel load is a gather over 8 lanes with its own
//! address and bounds arithmetic, and the 8 loads of a cell were most of a sample
//! (bench/RESULTS.md, Session 19). It costs 4x the texture memory, so `Packing::Auto` packs only
//! on software adapters (a hardware GPU's default is the fast mode's texture unit) and only
//! volumes whose packed texture stays within [`PACKED_MAX_BYTES`].

/// Whether the exact mode uploads single volumes with packed cells
/// ([`GpuRenderer::set_packing`](crate::GpuRenderer::set_packing)). Never for the fast mode's
/// formats, bricked volumes or scenes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Packing {
    /// On software adapters, for volumes whose packed texture fits [`PACKED_MAX_BYTES`].
    #[default]
    Auto,
    /// Never: one voxel a texel.
    Never,
    /// Whatever the adapter and size (for tests and benchmarks).
    Always,
}

/// The largest packed texture `Packing::Auto` makes: 4x a volume's own bytes (512³ float32, or
/// 812³ uint8, fit). On a software adapter the texture is host memory, so Auto also keeps it
/// within a quarter of the memory the system reports available ([`auto_packs`]).
pub const PACKED_MAX_BYTES: u64 = 2 << 30;

/// The cap where the available memory cannot be read (not Linux): the 512³ uint8 of before.
const PACKED_MAX_BYTES_UNKNOWN_MEMORY: u64 = 512 << 20;

/// Whether `Packing::Auto` packs a volume whose packed texture takes `packed_bytes` (on a
/// software adapter; the caller checks that).
pub(crate) fn auto_packs(packed_bytes: u64) -> bool {
    let room = available_memory().map_or(PACKED_MAX_BYTES_UNKNOWN_MEMORY, |bytes| bytes / 4);
    packed_bytes <= PACKED_MAX_BYTES.min(room)
}

/// The bytes this process may still allocate, by the kernel's estimate (`MemAvailable`) and its
/// control group's limit where it has one (a container's `memory.max` below the host's memory).
/// Read by hand: two small text files, which no crate in the tree reads already.
fn available_memory() -> Option<u64> {
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok()?;
    let available = meminfo_available(&meminfo)?;
    let read = |name: &str| std::fs::read_to_string(format!("/sys/fs/cgroup/{name}")).ok()?.trim().parse::<u64>().ok();
    Some(match (read("memory.max"), read("memory.current")) {
        (Some(max), Some(current)) => available.min(max.saturating_sub(current)),
        _ => available,
    })
}

/// `MemAvailable` of a `/proc/meminfo` text, in bytes.
fn meminfo_available(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let mut words = line.split_whitespace().skip(1);
    let value: u64 = words.next()?.parse().ok()?;
    (words.next()? == "kB").then_some(value * 1024)
}

/// The 4-channel format that packs voxels of the one-voxel `format` (`upload::texture_format`).
pub(crate) fn packed_format(format: wgpu::TextureFormat) -> Option<wgpu::TextureFormat> {
    use wgpu::TextureFormat as F;
    match format {
        F::R8Uint => Some(F::Rgba8Uint),
        F::R8Sint => Some(F::Rgba8Sint),
        F::R16Uint => Some(F::Rgba16Uint),
        F::R16Sint => Some(F::Rgba16Sint),
        F::R32Float => Some(F::Rgba32Float),
        _ => None,
    }
}

/// The packed texels of whole z-slices, from the same slices' one-voxel texels `single`
/// (`bytes_per_voxel` each, `nx * ny` a slice).
#[cfg(test)]
pub(crate) fn pack_slices(single: &[u8], bytes_per_voxel: usize, nx: usize, ny: usize) -> Vec<u8> {
    let mut packed = Vec::new();
    pack_slices_into(&mut packed, single, bytes_per_voxel, nx, ny);
    packed
}

/// [`pack_slices`] into `packed` (its contents replaced; a buffer kept across an upload's slabs).
pub(crate) fn pack_slices_into(packed: &mut Vec<u8>, single: &[u8], bytes_per_voxel: usize, nx: usize, ny: usize) {
    packed.clear();
    packed.resize(single.len() * 4, 0);
    match bytes_per_voxel {
        1 => pack_voxels::<1>(packed, single, nx, ny),
        2 => pack_voxels::<2>(packed, single, nx, ny),
        4 => pack_voxels::<4>(packed, single, nx, ny),
        8 => pack_voxels::<8>(packed, single, nx, ny),
        n => unreachable!("no packed format has {n}-byte voxels"),
    }
}

/// Packs `N`-byte voxels, each moved as one `[u8; N]` into `packed` (of the final size; a
/// byte-wise copy per voxel made packing the larger part of a first frame).
fn pack_voxels<const N: usize>(packed: &mut [u8], single: &[u8], nx: usize, ny: usize) {
    // `[u8; N]` has alignment 1: the casts cannot fail on alignment, only on a partial voxel.
    let voxels: &[[u8; N]] = bytemuck::cast_slice(single);
    let out: &mut [[u8; N]] = bytemuck::cast_slice_mut(packed);
    let slice_voxels = nx * ny;
    for (slice, out) in voxels.chunks_exact(slice_voxels).zip(out.chunks_exact_mut(slice_voxels * 4)) {
        for y in 0..ny {
            let row = &slice[y * nx..(y + 1) * nx];
            let y1 = (y + 1).min(ny - 1);
            let next = &slice[y1 * nx..(y1 + 1) * nx];
            let out_row = &mut out[y * nx * 4..(y + 1) * nx * 4];
            for (x, texel) in out_row.chunks_exact_mut(4).enumerate() {
                let x1 = (x + 1).min(nx - 1);
                texel.copy_from_slice(&[row[x], row[x1], next[x], next[x1]]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packs_the_cell_faces_with_clamped_neighbours() {
        // A 3 x 2 slice of one-byte voxels: 0 1 2 / 3 4 5.
        let packed = pack_slices(&[0, 1, 2, 3, 4, 5], 1, 3, 2);
        assert_eq!(packed.len(), 24);
        assert_eq!(&packed[0..4], &[0, 1, 3, 4]);
        // The last column and row clamp onto themselves.
        assert_eq!(&packed[8..12], &[2, 2, 5, 5]);
        assert_eq!(&packed[12..16], &[3, 4, 3, 4]);
        assert_eq!(&packed[20..24], &[5, 5, 5, 5]);
        // Two-byte voxels move as wholes.
        let wide = pack_slices(&[1, 0, 2, 0], 2, 2, 1);
        assert_eq!(wide, vec![1, 0, 2, 0, 1, 0, 2, 0, 2, 0, 2, 0, 2, 0, 2, 0]);
        assert_eq!(packed_format(wgpu::TextureFormat::R16Uint), Some(wgpu::TextureFormat::Rgba16Uint));
        assert_eq!(packed_format(wgpu::TextureFormat::R8Unorm), None);
    }

    #[test]
    fn auto_packs_within_the_cap_and_the_available_memory() {
        let meminfo = "MemTotal:       24572012 kB\nMemFree:         1000 kB\nMemAvailable:   23992508 kB\n";
        assert_eq!(meminfo_available(meminfo), Some(23992508 * 1024));
        assert_eq!(meminfo_available("MemTotal: 5 kB\n"), None);
        assert_eq!(meminfo_available("MemAvailable: 5 MB\n"), None);
        assert!(!auto_packs(PACKED_MAX_BYTES + 1), "never past the cap");
        assert!(auto_packs(1 << 20), "a small volume always packs");
        let room = available_memory().map_or(PACKED_MAX_BYTES_UNKNOWN_MEMORY, |b| b / 4);
        assert!(auto_packs(room.min(PACKED_MAX_BYTES)));
        assert!(!auto_packs(room + 1));
    }
}
