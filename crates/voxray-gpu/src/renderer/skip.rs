//! Empty-space skipping on the GPU: the host side of `shaders/skip.wgsl`. Per layer, from the
//! volume's `MinMaxGrid` (the one the CPU walks, kept by the caller's `SkipCache` or here) and the
//! frame's table, the flags the CPU skips by: composite and additive rays leave out the blocks of
//! the fine grid that `MinMaxGrid::visibility` finds transparent; MIP and MinIP rays leave out the
//! blocks of the coarse grid whose maximum (minimum) cannot beat the running extreme. A sample
//! keeps its position either way and a skipped one would have added nothing, so the image is the
//! same bits with and without skipping (`tests/it/skipping.rs`).

use super::{GpuRenderer, GrowBuffer};
use crate::gpu_data::{self, Layer};
use crate::upload::VolumeKey;
use std::sync::Arc;
use voxray_core::plan::TableSpec;
use voxray_core::skip::{MinMaxGrid, SkipCache};
use voxray_core::transfer::ScalarLut;
use voxray_core::{with_voxels, BlendMode, Interpolation, RenderSettings, Volume, VolumeProperty};

/// What one layer's skip data is built from: its volume, its table and its mode.
pub(super) type SkipKey = Vec<Option<(VolumeKey, TableSpec, u32)>>;

/// Where a layer's flags sit in the skip buffer, and their grid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct SkipPlacement {
    mode: u32,
    offset: u32,
    blocks: [u32; 3],
    block: u32,
}

impl SkipPlacement {
    const NONE: SkipPlacement = SkipPlacement { mode: gpu_data::SKIP_NONE, offset: 0, blocks: [1; 3], block: 1 };

    fn apply(&self, r: &mut Layer) {
        // shaders/skip.wgsl finds a sample's block with a shift.
        debug_assert!(self.block.is_power_of_two(), "skip block edge {} is not a power of two", self.block);
        r.skip_mode = self.mode;
        r.skip_offset = self.offset;
        r.skip_blocks = self.blocks;
        r.skip_block = self.block;
    }
}

/// The skip buffer and what it holds.
pub(super) struct SkipData {
    pub buffer: GrowBuffer,
    key: Option<(SkipKey, Vec<SkipPlacement>)>,
}

impl SkipData {
    pub fn new(device: &wgpu::Device) -> Self {
        let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
        SkipData { buffer: GrowBuffer::new(device, "voxray skip flags", usage, 16), key: None }
    }

    pub fn forget(&mut self) {
        self.key = None;
    }
}

/// How a layer skips (`SKIP_*`): what the CPU's `RayCaster` skips for the blend mode, where a
/// sample's value lies in its block's range (nearest and trilinear, either classify order; the
/// smooth label mode's B-splines reach further than a block's border voxel).
pub(crate) fn skip_mode(property: &VolumeProperty, settings: &RenderSettings) -> u32 {
    if !settings.empty_space_skipping || property.interpolation == Interpolation::SmoothLabels {
        return gpu_data::SKIP_NONE;
    }
    match property.blend {
        BlendMode::Composite | BlendMode::Additive => gpu_data::SKIP_TRANSPARENT,
        BlendMode::MaximumIntensity => gpu_data::SKIP_MAXIMUM,
        BlendMode::MinimumIntensity => gpu_data::SKIP_MINIMUM,
        BlendMode::AverageIntensity | BlendMode::Isosurface => gpu_data::SKIP_NONE,
    }
}

/// One layer's inputs to [`GpuRenderer::skip_flags`].
pub(super) struct SkipInput<'v, 'a> {
    pub volume: &'v Volume<'a>,
    pub key: VolumeKey,
    pub cache: Option<&'v SkipCache>,
    pub mode: u32,
}

impl GpuRenderer {
    /// The volume's min/max grid: the caller's cache's, else the one kept here by volume.
    pub(super) fn minmax(&mut self, volume: &Volume<'_>, key: VolumeKey, cache: Option<&SkipCache>) -> Arc<MinMaxGrid> {
        if let Some(cache) = cache {
            return with_voxels!(volume.data, d => cache.grid(d, volume.grid.dims));
        }
        self.grids
            .entry(key)
            .or_insert_with(|| Arc::new(with_voxels!(volume.data, d => MinMaxGrid::build(d, volume.grid.dims))))
            .clone()
    }

    /// Fills each record's skip fields (one record and input per layer, the tables already in
    /// `self.lut` in the same order), uploading the flags when their inputs changed.
    pub(super) fn skip_flags(&mut self, records: &mut [Layer], inputs: &[SkipInput<'_, '_>]) {
        let Some(lut) = &self.lut else { return };
        let key: SkipKey = inputs
            .iter()
            .zip(&lut.keys)
            .map(|(i, table)| (i.mode != gpu_data::SKIP_NONE).then(|| (i.key, table.clone(), i.mode)))
            .collect();
        if let Some((cached, placements)) = &self.skip.key {
            if *cached == key {
                for (r, p) in records.iter_mut().zip(placements) {
                    p.apply(r);
                }
                return;
            }
        }
        let tables: Vec<Arc<ScalarLut>> = lut.tables.clone();
        let mut data: Vec<u32> = Vec::new();
        let mut placements = Vec::with_capacity(records.len());
        let mut hidden = 0u64;
        for ((r, input), table) in records.iter_mut().zip(inputs).zip(&tables) {
            let mut p = SkipPlacement::NONE;
            if input.mode != gpu_data::SKIP_NONE {
                let grid = self.minmax(input.volume, input.key, input.cache);
                let offset = data.len() as u32;
                let used = if input.mode == gpu_data::SKIP_TRANSPARENT {
                    let visible = grid.visibility(table);
                    hidden += visible.fine.iter().filter(|&&v| !v).count() as u64;
                    data.extend(visible.fine.iter().map(|&v| u32::from(v)));
                    grid.finest()
                } else {
                    let bound = usize::from(input.mode == gpu_data::SKIP_MAXIMUM);
                    data.extend(grid.ranges.iter().map(|r| r[bound].to_bits()));
                    &grid
                };
                p = SkipPlacement { mode: input.mode, offset, blocks: used.blocks.map(|b| b as u32), block: used.block as u32 };
            }
            p.apply(r);
            placements.push(p);
        }
        self.skip.buffer.write(&self.ctx, bytemuck::cast_slice(&data));
        self.stats.skip_uploads += 1;
        self.stats.skip_bytes += data.len() as u64 * 4;
        self.stats.skip_hidden_blocks = hidden;
        self.skip.key = Some((key, placements));
    }
}
