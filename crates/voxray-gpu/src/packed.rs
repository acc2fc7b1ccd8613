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

/// The largest packed texture `Packing::Auto` makes: 4x a volume's own bytes (512³ uint8, or
/// 320³ float32, fit).
pub const PACKED_MAX_BYTES: u64 = 512 << 20;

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
pub(crate) fn pack_slices(single: &[u8], bytes_per_voxel: usize, nx: usize, ny: usize) -> Vec<u8> {
    let slice_bytes = nx * ny * bytes_per_voxel;
    let mut packed = Vec::with_capacity(single.len() * 4);
    for slice in single.chunks_exact(slice_bytes) {
        for y in 0..ny {
            let y1 = (y + 1).min(ny - 1);
            for x in 0..nx {
                let x1 = (x + 1).min(nx - 1);
                for (i, j) in [(x, y), (x1, y), (x, y1), (x1, y1)] {
                    let at = (j * nx + i) * bytes_per_voxel;
                    packed.extend_from_slice(&slice[at..at + bytes_per_voxel]);
                }
            }
        }
    }
    packed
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
}
