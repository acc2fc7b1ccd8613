//! The renderer's volume cache: uploads (one texture, the fast mode's filterable format, or a
//! brick pool past the 3D texture limit), how single volumes are sampled, eviction.

use voxray_core::{Result, Volume};

use super::GpuRenderer;
use crate::bricks::{self, BrickedVolume, Bricking};
use crate::context::gpu_error;
use crate::packed::{self, Packing};
use crate::sampling::{self, FilteredFormat, Sampling};
use crate::upload::{self, VolumeKey};

impl GpuRenderer {
    /// The volumes on the GPU: `(dims, texture format, bytes)`, in no particular order.
    pub fn cached_volumes(&self) -> Vec<([usize; 3], wgpu::TextureFormat, u64)> {
        self.volumes.iter().map(|(k, v)| (k.dims(), v.format, v.bytes)).collect()
    }

    /// Drops every cached volume (for voxels edited in place, which the cache cannot see).
    pub fn forget_volumes(&mut self) {
        self.volumes.clear();
        self.masks.clear();
        self.block_flags.clear();
        self.grids.clear();
        self.skip.forget();
        self.smooth_key = None;
    }

    /// How single volumes are sampled from the next frame on (scenes of several layers and
    /// bricked volumes always sample exactly). A volume cached in the other mode's format is
    /// uploaded again.
    pub fn set_sampling(&mut self, sampling: Sampling) {
        self.sampling = sampling;
    }

    pub fn sampling(&self) -> Sampling {
        self.sampling
    }

    /// The fast mode's format for `volume` when this renderer's mode asks for the fast path on
    /// its adapter, the adapter filters a format that holds the voxels, and the volume fits one
    /// texture (hardware filtering would blend across a brick pool's faces); `None`: exact.
    pub(super) fn filtered_format(&self, volume: &Volume<'_>) -> Option<FilteredFormat> {
        if !self.sampling.is_fast(self.ctx.adapter().is_software) || bricks::is_bricked(&self.ctx, volume, &self.bricking) {
            return None;
        }
        sampling::filtered_format(&self.ctx.filterable_formats, &volume.data)
    }

    /// Whether the exact mode uploads single volumes with packed cells from the next frame on
    /// (packed.rs; the image is the same bits either way). Under `Never` or `Always` a volume
    /// cached the other way is uploaded again; `Auto` keeps a cached volume as it is.
    pub fn set_packing(&mut self, packing: Packing) {
        self.packing = packing;
    }

    /// Whether `volume`, sampled in the fast mode's format `filtered` (`None`: exact), is
    /// uploaded with packed cells: the exact mode's single textures only, by `Packing`.
    pub(super) fn packs_cells(&self, volume: &Volume<'_>, filtered: Option<FilteredFormat>) -> bool {
        if filtered.is_some() || bricks::is_bricked(&self.ctx, volume, &self.bricking) {
            return false;
        }
        match self.packing {
            Packing::Never => false,
            Packing::Always => true,
            Packing::Auto => {
                // A volume cached for the exact mode keeps the form it was uploaded in: the
                // memory the rule reads changes from frame to frame, the upload itself among it.
                if let Some(cached) = self.volumes.get(&VolumeKey::of(volume)).filter(|v| v.filtered.is_none()) {
                    return cached.packed;
                }
                let (format, _) = upload::texture_format(&self.ctx, &volume.data);
                let voxel_bytes = u64::from(format.block_copy_size(None).unwrap_or(4));
                self.ctx.adapter().is_software && packed::auto_packs(4 * voxel_bytes * volume.grid.voxel_count() as u64)
            }
        }
    }

    /// When volumes are bricked (the default: those beyond the device's 3D texture limit). A
    /// change drops the cached volumes, which were uploaded under the old rule.
    pub fn set_bricking(&mut self, bricking: Bricking) {
        if bricking != self.bricking {
            self.bricking = bricking;
            self.forget_volumes();
        }
    }

    /// The cached volumes that are bricked, in no particular order.
    pub fn bricked_volumes(&self) -> Vec<BrickedVolume> {
        self.volumes.iter().filter_map(|(k, v)| BrickedVolume::of(k.dims(), v)).collect()
    }

    /// How many bytes of volumes the cache may keep.
    pub fn set_cache_budget(&mut self, bytes: u64) {
        self.cache_budget_bytes = bytes;
    }

    /// Uploads `volume` now unless it is cached, and waits until the GPU has it (so the first
    /// frame's time is the render alone, and an upload can be timed).
    pub fn preload(&mut self, volume: &Volume<'_>) -> Result<()> {
        self.frame += 1;
        let filtered = self.filtered_format(volume);
        self.volume_as(volume, filtered, self.packs_cells(volume, filtered))?;
        let index = self.ctx.queue.submit([]);
        self.ctx
            .device
            .poll(wgpu::PollType::Wait { submission_index: Some(index), timeout: None })
            .map_err(|e| gpu_error(format!("waiting for the upload failed on {}: {e}", self.ctx.adapter().name)))?;
        self.ctx.check_health()
    }

    /// The cached volume for `volume`, uploading it first if needed.
    pub(super) fn volume(&mut self, volume: &Volume<'_>) -> Result<VolumeKey> {
        self.volume_as(volume, None, false)
    }

    /// [`GpuRenderer::volume`] in the fast sampling mode's format `filtered` (`None`: exact), with
    /// packed cells or not (`packed`, exact only); a volume cached in another format is replaced.
    pub(super) fn volume_as(&mut self, volume: &Volume<'_>, filtered: Option<FilteredFormat>, packed: bool) -> Result<VolumeKey> {
        let key = VolumeKey::of(volume);
        if let Some(v) = self.volumes.get_mut(&key) {
            if v.filtered == filtered && v.packed == packed {
                v.last_used = self.frame;
                return Ok(key);
            }
            self.volumes.remove(&key);
        }
        let uploaded = bricks::upload_volume(&self.ctx, volume, self.frame, &self.bricking, filtered, packed)?;
        self.stats.volume_uploads += 1;
        self.stats.volume_bytes += uploaded.bytes;
        self.volumes.insert(key, uploaded);
        self.evict();
        Ok(key)
    }

    pub(super) fn evict(&mut self) {
        loop {
            let total: u64 = self.volumes.values().map(|v| v.bytes).sum();
            if total <= self.cache_budget_bytes {
                return;
            }
            let oldest = self.volumes.iter().filter(|(_, v)| v.last_used < self.frame).min_by_key(|(_, v)| v.last_used);
            match oldest {
                Some((&k, _)) => {
                    self.volumes.remove(&k);
                    self.block_flags.remove(&k);
                    self.grids.remove(&k);
                    self.skip.forget();
                }
                None => return,
            }
        }
    }
}
