//! The renderer: persistent buffers, the volume and table caches, dispatch and readback.
//!
//! Per frame the renderer uploads only what changed: the frame record, the layer record and the
//! small `aux` array (a few hundred bytes) always; the lookup table when the classifier, the
//! volume's range or the step changed; a volume only the first time it is seen. Readback goes
//! through two output slots, so [`GpuRenderer::render_pipelined`] returns frame N-1 while frame
//! N renders, and never waits on more than the frame before.

mod scene;
mod skip;
mod timing;
mod volumes;

use crate::bricks::{Bricking, BRICK_TABLES_BYTES};
use crate::context::{gpu_error, GpuContext, Pipeline, PipelineKind, Specialization};
use crate::gpu_data::{self, Frame, Layer};
use crate::lightrays::{lit_frame, view_passes, LitBuffers, ViewPasses};
use crate::packed::Packing;
use crate::prepare::prepare;
use crate::sampling::Sampling;
use crate::upload::{GpuVolume, VolumeKey};
use crate::Image;
use skip::{skip_mode, SkipData, SkipInput};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Instant;
pub use timing::FrameTimes;
use timing::{ms_since, GpuClock, STAMP_BYTES};
use voxray_core::plan::{in_layer, TableSpec};
use voxray_core::render::Cancel;
use voxray_core::skip::MinMaxGrid;
use voxray_core::transfer::ScalarLut;
use voxray_core::{Classifier, Error, RenderSettings, Result, Volume, VolumeProperty};

/// What the renderer has sent to the GPU so far (tests check that a camera change re-uploads no
/// volume and no table).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct UploadStats {
    pub frames: u64,
    /// Volumes uploaded, and their bytes on the GPU.
    pub volume_uploads: u64,
    pub volume_bytes: u64,
    /// Lookup tables uploaded, and their bytes.
    pub table_uploads: u64,
    pub table_bytes: u64,
    /// Bytes of the per-frame records (frame, layers, aux), every frame.
    pub frame_bytes: u64,
    /// Empty-space-skipping flags uploaded (when a volume, table or mode changed), their bytes,
    /// and how many blocks the last upload marks as transparent (composite, additive).
    pub skip_uploads: u64,
    pub skip_bytes: u64,
    pub skip_hidden_blocks: u64,
}

/// The lookup tables of a frame on the GPU, one per layer, end to end in one pair of buffers.
struct GpuLut {
    keys: Vec<TableSpec>,
    rgba: wgpu::Buffer,
    alpha: wgpu::Buffer,
    /// Per table: where it starts and its index maths (`ScalarLut::domain`).
    placed: Vec<PlacedLut>,
    /// The tables themselves (empty-space skipping asks them which blocks they draw).
    tables: Vec<Arc<ScalarLut>>,
}

#[derive(Clone, Copy)]
struct PlacedLut {
    offset: u32,
    entries: usize,
    lo: f32,
    scale: f32,
    labels: bool,
}

impl PlacedLut {
    /// Points `layer` at this table.
    fn apply(&self, layer: &mut Layer) {
        layer.lut_lo = self.lo;
        layer.lut_scale = self.scale;
        layer.lut_last = (self.entries - 1) as f32;
        layer.lut_labels = u32::from(self.labels);
        layer.lut_offset = self.offset;
    }
}

/// What the smooth label data was built from: per layer, its volume and table (`None`: not in
/// the smooth label mode).
type SmoothKey = Vec<Option<(VolumeKey, TableSpec)>>;

/// Where a layer's smooth label data sits in `label_data`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct SmoothPlacement {
    blocks: [u32; 3],
    blocks_offset: u32,
    label_go_offset: u32,
}

/// A volume's empty-space-skipping blocks and, per block, whether it holds one value only.
struct BlockFlags {
    blocks: [u32; 3],
    flags: Vec<[u32; 4]>,
}

/// A mask's hidden bits, by the mask layer's voxels and the masked layer's rule.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
struct MaskKey {
    volume: VolumeKey,
    /// The mask layer's rescale (slope, intercept) as bits: its ids are values.
    rescale: (u64, u64),
    labels: Vec<i64>,
    show_inside: bool,
}

/// A storage buffer that grows (by powers of two) when a frame needs more.
struct GrowBuffer {
    label: &'static str,
    buffer: wgpu::Buffer,
    usage: wgpu::BufferUsages,
}

impl GrowBuffer {
    fn new(device: &wgpu::Device, label: &'static str, usage: wgpu::BufferUsages, size: u64) -> Self {
        let buffer = device.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size, usage, mapped_at_creation: false });
        GrowBuffer { label, buffer, usage }
    }

    fn write(&mut self, ctx: &GpuContext, bytes: &[u8]) {
        let needed = (bytes.len() as u64).max(16);
        if needed > self.buffer.size() {
            self.buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(self.label),
                size: needed.next_power_of_two(),
                usage: self.usage,
                mapped_at_creation: false,
            });
        }
        if !bytes.is_empty() {
            ctx.queue.write_buffer(&self.buffer, 0, bytes);
        }
    }
}

type MapResult = Arc<Mutex<Option<std::result::Result<(), wgpu::BufferAsyncError>>>>;

/// One frame in flight: the shader's output, the staging copy the host maps, and its state.
struct OutputSlot {
    width: usize,
    height: usize,
    output: wgpu::Buffer,
    staging: wgpu::Buffer,
    /// Whether `staging` holds the frame's two timestamps after the image (`timing::GpuClock`).
    timed: bool,
    /// Set while a frame rendered into this slot waits to be read.
    pending: Option<(wgpu::SubmissionIndex, MapResult)>,
}

/// Renders volumes on one [`GpuContext`], keeping them and their tables on the GPU between frames.
pub struct GpuRenderer {
    ctx: Arc<GpuContext>,
    volumes: HashMap<VolumeKey, GpuVolume>,
    /// Hidden bits of scene masks.
    masks: HashMap<MaskKey, GpuVolume>,
    /// 1x1x1 textures of each sample type for a scene's unused texture slots.
    dummies: [wgpu::TextureView; 3],
    lut: Option<GpuLut>,
    frame_buffer: wgpu::Buffer,
    layers: wgpu::Buffer,
    aux: GrowBuffer,
    /// Smooth label data (`label_data` of shaders/frame.wgsl), what it was built from, and where each
    /// layer's part starts.
    smooth: GrowBuffer,
    smooth_key: Option<(SmoothKey, Vec<SmoothPlacement>)>,
    /// Per volume: its blocks and a "holds one value" flag per block (`MinMaxGrid`).
    block_flags: HashMap<VolumeKey, Arc<BlockFlags>>,
    /// Per volume without a caller's `SkipCache`: its min/max grid.
    grids: HashMap<VolumeKey, Arc<MinMaxGrid>>,
    /// Empty-space skipping's flags on the GPU (`skip_data`).
    skip: SkipData,
    /// When volumes are bricked, the per-layer brick tables (`brick_tables`), an empty page
    /// table for volumes of one texture, and the page table the next single-volume dispatch binds.
    bricking: Bricking,
    /// Whether the exact mode packs cells (packed.rs).
    packing: Packing,
    brick_tables: wgpu::Buffer,
    no_pages: wgpu::Buffer,
    bound_pages: Option<wgpu::Buffer>,
    /// The frame's lighting rays (`lit`, `lit_directions`; `lightrays.rs`).
    lit: LitBuffers,
    slots: [Option<OutputSlot>; 2],
    next_slot: usize,
    frame: u64,
    stats: UploadStats,
    cache_budget_bytes: u64,
    /// When the frame being submitted started, and the stage times of the last frame.
    started: Instant,
    times: FrameTimes,
    /// The timestamp queries of timed frames (`set_gpu_timing`).
    clock: Option<GpuClock>,
    /// How single volumes are sampled (`Sampling::Auto` unless set).
    sampling: Sampling,
}

impl std::fmt::Debug for GpuRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuRenderer").field("ctx", &self.ctx).field("stats", &self.stats).finish_non_exhaustive()
    }
}

/// Volumes beyond this many bytes in total are evicted, least recently used first (those of the
/// current frame never).
pub const DEFAULT_CACHE_BUDGET_BYTES: u64 = 2 << 30;

impl GpuRenderer {
    pub fn new(ctx: Arc<GpuContext>) -> Self {
        let device = &ctx.device;
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
        let frame_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("voxray frame"),
            size: std::mem::size_of::<Frame>() as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let layers = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("voxray layers"),
            size: crate::context::LAYERS_BYTES,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let aux = GrowBuffer::new(device, "voxray aux", storage, 256);
        let smooth = GrowBuffer::new(device, "voxray smooth labels", storage, 16);
        let skip = SkipData::new(device);
        let brick_buffer = |label: &'static str, size: u64| {
            device.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size, usage: storage, mapped_at_creation: false })
        };
        let brick_tables = brick_buffer("voxray brick tables", BRICK_TABLES_BYTES);
        let no_pages = brick_buffer("voxray no brick pages", 16);
        let lit = LitBuffers::new(device);
        let dummy = |format: wgpu::TextureFormat| {
            device
                .create_texture(&wgpu::TextureDescriptor {
                    label: Some("voxray empty slot"),
                    size: wgpu::Extent3d { width: 1, height: 1, depth_or_array_layers: 1 },
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D3,
                    format,
                    usage: wgpu::TextureUsages::TEXTURE_BINDING,
                    view_formats: &[],
                })
                .create_view(&wgpu::TextureViewDescriptor::default())
        };
        // In TexelKind::slot_base order.
        let dummies =
            [dummy(wgpu::TextureFormat::R32Float), dummy(wgpu::TextureFormat::R8Uint), dummy(wgpu::TextureFormat::R8Sint)];
        GpuRenderer {
            ctx,
            volumes: HashMap::new(),
            masks: HashMap::new(),
            dummies,
            lut: None,
            frame_buffer,
            layers,
            aux,
            smooth,
            smooth_key: None,
            block_flags: HashMap::new(),
            grids: HashMap::new(),
            skip,
            bricking: Bricking::default(),
            packing: Packing::default(),
            brick_tables,
            no_pages,
            bound_pages: None,
            lit,
            slots: [None, None],
            next_slot: 0,
            frame: 0,
            stats: UploadStats::default(),
            cache_budget_bytes: DEFAULT_CACHE_BUDGET_BYTES,
            started: Instant::now(),
            times: FrameTimes::default(),
            clock: None,
            sampling: Sampling::Auto,
        }
    }

    pub fn context(&self) -> &Arc<GpuContext> {
        &self.ctx
    }

    pub fn stats(&self) -> UploadStats {
        self.stats
    }

    /// The stage times of the last frame received.
    pub fn frame_times(&self) -> FrameTimes {
        self.times
    }

    /// Renders one image and waits for it: premultiplied RGBA, rows from the top, the same layout
    /// as `voxray_cpu::Image`.
    pub fn render(&mut self, volume: &Volume<'_>, property: &VolumeProperty, settings: &RenderSettings) -> Result<Image> {
        let slot = self.submit(volume, property, settings, None)?;
        self.receive(slot)
    }

    /// Submits a frame and returns the one submitted before it (`None` on the first call): the
    /// host reads frame N-1 while the GPU renders frame N. [`GpuRenderer::finish`] returns the
    /// last one.
    pub fn render_pipelined(
        &mut self,
        volume: &Volume<'_>,
        property: &VolumeProperty,
        settings: &RenderSettings,
    ) -> Result<Option<Image>> {
        let slot = self.submit(volume, property, settings, None)?;
        let previous = 1 - slot;
        if self.slots[previous].as_ref().is_some_and(|s| s.pending.is_some()) {
            return self.receive(previous).map(Some);
        }
        Ok(None)
    }

    /// The frame still in flight after [`GpuRenderer::render_pipelined`], if any.
    pub fn finish(&mut self) -> Result<Option<Image>> {
        for slot in [self.next_slot, 1 - self.next_slot] {
            if self.slots[slot].as_ref().is_some_and(|s| s.pending.is_some()) {
                return self.receive(slot).map(Some);
            }
        }
        Ok(None)
    }

    /// The tables for `keys` (one per layer): the cached ones, or `ScalarLut::new`'s, uploaded
    /// end to end. `layer_of` names the layer of each key in errors (scenes).
    fn luts(&mut self, keys: &[TableSpec], layer_of: impl Fn(usize) -> Option<usize>) -> Result<()> {
        if self.lut.as_ref().is_some_and(|l| l.keys == keys) {
            return Ok(());
        }
        let limit = self.ctx.limits.max_storage_buffer_binding_size.min(self.ctx.limits.max_buffer_size);
        let mut rgba: Vec<[f32; 4]> = Vec::new();
        let mut alpha: Vec<f32> = Vec::new();
        let mut placed = Vec::with_capacity(keys.len());
        let mut tables = Vec::with_capacity(keys.len());
        for (n, key) in keys.iter().enumerate() {
            let in_layer = |e: Error| match layer_of(n) {
                Some(l) => in_layer(l, e),
                None => e,
            };
            let lut = key.build().map_err(in_layer)?;
            let entries = lut.entries();
            let rgba_bytes = (rgba.len() + entries.len()) as u64 * 16;
            if rgba_bytes > limit {
                return Err(in_layer(Error::tf(
                    "classifier",
                    format!(
                        "its table has {} entries ({rgba_bytes} bytes with the tables before it), more than the GPU's \
                         max_storage_buffer_binding_size = {limit} on {}",
                        entries.len(),
                        self.ctx.adapter().name
                    ),
                )));
            }
            let (lo, scale, labels) = lut.domain();
            placed.push(PlacedLut { offset: rgba.len() as u32, entries: entries.len(), lo, scale, labels });
            rgba.extend(entries.iter().map(|e| [e.rgb[0], e.rgb[1], e.rgb[2], e.alpha_step]));
            alpha.extend(entries.iter().map(|e| e.alpha));
            tables.push(Arc::new(lut));
        }
        let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
        let make = |label: &'static str, bytes: &[u8]| {
            let buffer = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: (bytes.len() as u64).max(16).next_multiple_of(4),
                usage,
                mapped_at_creation: false,
            });
            self.ctx.queue.write_buffer(&buffer, 0, bytes);
            buffer
        };
        let rgba_buffer = make("voxray lut rgba", bytemuck::cast_slice(&rgba));
        let alpha_buffer = make("voxray lut alpha", bytemuck::cast_slice(&alpha));
        self.stats.table_uploads += keys.len() as u64;
        self.stats.table_bytes += rgba.len() as u64 * 16 + alpha.len() as u64 * 4;
        self.lut = Some(GpuLut { keys: keys.to_vec(), rgba: rgba_buffer, alpha: alpha_buffer, placed, tables });
        Ok(())
    }

    /// The smooth label mode's data for `records` (one per layer, with its volume and table
    /// key): per label table entry its own gradient-opacity function (as `RayCaster::new`
    /// indexes them), and per block of the volume whether it holds one value (the shortcut of
    /// `RayCaster::classify_smooth_labels`). Uploaded only when the inputs change.
    fn smooth_labels(&mut self, records: &mut [Layer], inputs: &[(&Volume<'_>, VolumeKey, &TableSpec)]) {
        let smooth = |r: &Layer| r.interpolation == gpu_data::INTERPOLATION_SMOOTH_LABELS;
        let key: SmoothKey = records.iter().zip(inputs).map(|(r, (_, v, l))| smooth(r).then(|| (*v, (*l).clone()))).collect();
        if key.iter().all(Option::is_none) {
            return;
        }
        if let Some((cached, placements)) = &self.smooth_key {
            if *cached == key {
                for (r, p) in records.iter_mut().zip(placements) {
                    p.apply(r);
                }
                return;
            }
        }
        let mut data: Vec<[u32; 4]> = Vec::new();
        let mut placements = Vec::with_capacity(records.len());
        for (r, (volume, vkey, lkey)) in records.iter_mut().zip(inputs) {
            let mut p = SmoothPlacement { blocks: [1; 3], blocks_offset: 0, label_go_offset: gpu_data::NO_LABEL_GO };
            if smooth(r) {
                if !self.block_flags.contains_key(vkey) {
                    let grid = self.minmax(volume, *vkey, None);
                    self.block_flags.insert(*vkey, Arc::new(block_flags(&grid)));
                }
                let Some(flags) = self.block_flags.get(vkey).cloned() else { continue };
                p.blocks = flags.blocks;
                p.blocks_offset = data.len() as u32;
                data.extend_from_slice(&flags.flags);
                if let Some(go) = label_gradient_opacity(&lkey.classifier, lkey.first_label_id(), r.lut_last as usize + 1) {
                    p.label_go_offset = data.len() as u32;
                    data.extend(go);
                }
            }
            p.apply(r);
            placements.push(p);
        }
        self.smooth.write(&self.ctx, bytemuck::cast_slice(&data));
        self.stats.table_bytes += data.len() as u64 * 16;
        self.smooth_key = Some((key, placements));
    }

    /// A free output slot sized for the image.
    fn slot(&mut self, width: usize, height: usize) -> Result<usize> {
        let index = if self.slots[self.next_slot].as_ref().is_some_and(|s| s.pending.is_some()) {
            1 - self.next_slot
        } else {
            self.next_slot
        };
        if self.slots[index].as_ref().is_some_and(|s| s.pending.is_some()) {
            // Both in flight (cannot happen through the public API): drain the older one.
            return Err(gpu_error("both output slots are in flight"));
        }
        let bytes = (width * height * 16) as u64;
        let limit = self.ctx.limits.max_storage_buffer_binding_size.min(self.ctx.limits.max_buffer_size);
        if bytes > limit {
            return Err(Error::setting(
                "size",
                format!(
                    "{width}x{height} needs a {bytes}-byte image buffer, more than the GPU's max_storage_buffer_binding_size = {limit} on {}",
                    self.ctx.adapter().name
                ),
            ));
        }
        let timed = self.clock.is_some();
        let fits = self.slots[index].as_ref().is_some_and(|s| s.width == width && s.height == height && s.timed == timed);
        if !fits {
            let device = &self.ctx.device;
            let output = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("voxray image"),
                size: bytes,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            let staging = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("voxray image readback"),
                size: bytes + if timed { STAMP_BYTES } else { 0 },
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            self.slots[index] = Some(OutputSlot { width, height, output, staging, timed, pending: None });
        }
        self.next_slot = 1 - index;
        Ok(index)
    }

    /// Prepares and submits one frame into an output slot; returns the slot.
    fn submit(
        &mut self,
        volume: &Volume<'_>,
        property: &VolumeProperty,
        settings: &RenderSettings,
        cancel: Option<&Cancel>,
    ) -> Result<usize> {
        self.submit_with_skip(volume, property, settings, None, cancel)
    }

    /// [`GpuRenderer::submit`] with the caller's skip data of the volume, if it keeps one.
    fn submit_with_skip(
        &mut self,
        volume: &Volume<'_>,
        property: &VolumeProperty,
        settings: &RenderSettings,
        cache: Option<&voxray_core::skip::SkipCache>,
        cancel: Option<&Cancel>,
    ) -> Result<usize> {
        self.started = Instant::now();
        self.ctx.check_health()?;
        let mut prepared = prepare(volume, property, settings)?;
        self.frame += 1;
        let filtered_format = self.filtered_format(volume);
        let key = self.volume_as(volume, filtered_format, self.packs_cells(volume, filtered_format))?;
        self.luts(std::slice::from_ref(&prepared.lut_key), |_| None)?;
        let (kind, view, filtered, packed, bricked) = match self.volumes.get(&key) {
            Some(v) => (v.kind, v.view.clone(), v.filtered, v.packed, v.bricks.as_ref().map(|b| (b.table, b.pages.clone()))),
            None => return Err(gpu_error("the volume left the cache")),
        };
        let is_bricked = bricked.is_some();
        // The exact pipelines bind a page table (a dummy one for a single texture, context.rs);
        // the fast pipeline binds its sampler instead.
        if filtered.is_none() {
            let (table, pages) = bricked.unwrap_or_else(|| (gpu_data::BrickTable::default(), self.no_pages.clone()));
            self.ctx.queue.write_buffer(&self.brick_tables, 0, bytemuck::bytes_of(&table));
            self.bound_pages = Some(pages);
        } else {
            self.bound_pages = None;
        }
        let Some(lut) = &self.lut else { return Err(gpu_error("no lookup table")) };
        lut.placed[0].apply(&mut prepared.layer);
        self.smooth_labels(std::slice::from_mut(&mut prepared.layer), &[(volume, key, &prepared.lut_key)]);
        let skip = SkipInput { volume, key, cache, mode: skip_mode(property, settings) };
        self.skip_flags(std::slice::from_mut(&mut prepared.layer), &[skip]);
        let l = &prepared.layer;
        let lit = settings.lighting.uses_lighting_rays();
        if lit && is_bricked {
            return Err(crate::lightrays::bricked_refusal());
        }
        let mode = Specialization {
            blend: l.blend,
            interpolation: l.interpolation,
            shade: l.shade,
            classify_first: l.classify_first,
            gradient_opacity: u32::from(l.go_count > 0),
            packed: u32::from(packed),
            lit,
        };
        let maps = [(0, prepared.world_from_index, prepared.index_from_world)];
        let (lit_record, directions) = lit_frame(settings, &maps, &[0], prepared.diagonal, prepared.step)?;
        self.stats.frame_bytes += self.lit.write(&self.ctx.queue, &lit_record, &directions);
        let pipeline = self.ctx.pipeline(match (filtered, is_bricked) {
            (Some(f), _) => PipelineKind::Filtered(f, mode),
            (None, true) => PipelineKind::BrickedVolume(kind, mode),
            (None, false) => PipelineKind::Volume(kind, mode),
        })?;
        // A composite ray's lighting rays on a software adapter: passes of view samples within
        // llvmpipe's loop limiter (`lightrays::view_passes`). Other blends shade one sample a ray.
        let passes = if l.blend == gpu_data::BLEND_COMPOSITE {
            let max_samples = (prepared.diagonal / prepared.step).ceil() as u64 + 2;
            view_passes(
                &lit_record,
                l.clip_count,
                crate::lightrays::classify_iterations(property),
                max_samples,
                self.ctx.adapter().is_software,
            )
        } else {
            ViewPasses::ONE
        };
        self.dispatch(
            &pipeline,
            &[(0, view)],
            &prepared.frame,
            &[prepared.layer],
            &prepared.aux,
            (settings.width, settings.height),
            passes,
            cancel,
        )
    }

    /// Uploads the frame's records, binds everything and submits the ray caster into a free
    /// output slot, whose readback is then requested; returns the slot.
    fn dispatch(
        &mut self,
        pipeline: &Pipeline,
        textures: &[(u32, wgpu::TextureView)],
        frame: &Frame,
        layers: &[Layer],
        aux: &[[f32; 4]],
        (width, height): (usize, usize),
        passes: ViewPasses,
        cancel: Option<&Cancel>,
    ) -> Result<usize> {
        self.times.prepare_ms = ms_since(self.started);
        let submitting = Instant::now();
        let slot = self.slot(width, height)?;
        let Some(lut) = &self.lut else { return Err(gpu_error("no lookup table")) };
        let (lut_rgba, lut_alpha) = (lut.rgba.clone(), lut.alpha.clone());
        let ctx = self.ctx.clone();
        let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let frame_bytes = bytemuck::bytes_of(frame);
        let layer_bytes: &[u8] = bytemuck::cast_slice(layers);
        ctx.queue.write_buffer(&self.layers, 0, layer_bytes);
        self.aux.write(&ctx, bytemuck::cast_slice(aux));
        self.stats.frame_bytes += (frame_bytes.len() + layer_bytes.len() + aux.len() * 16) as u64;
        self.stats.frames += 1;
        let Some(out) = self.slots[slot].as_mut() else { return Err(gpu_error("output slot missing")) };
        let mut entries: Vec<wgpu::BindGroupEntry<'_>> = textures
            .iter()
            .map(|(binding, view)| wgpu::BindGroupEntry { binding: *binding, resource: wgpu::BindingResource::TextureView(view) })
            .collect();
        entries.extend([
            wgpu::BindGroupEntry { binding: 1, resource: self.frame_buffer.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 2, resource: self.layers.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 3, resource: lut_rgba.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 4, resource: lut_alpha.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 5, resource: self.aux.buffer.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 6, resource: out.output.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 7, resource: self.smooth.buffer.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 8, resource: self.skip.buffer.buffer.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 30, resource: self.lit.frame.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 31, resource: self.lit.directions.as_entire_binding() },
        ]);
        if let Some(sampler) = &pipeline.sampler {
            entries.push(wgpu::BindGroupEntry { binding: 9, resource: wgpu::BindingResource::Sampler(sampler) });
        }
        // A single volume's page table (context.rs binds it for the exact volume pipelines only).
        let pages = self.bound_pages.take();
        if let Some(pages) = &pages {
            entries.push(wgpu::BindGroupEntry { binding: 9, resource: self.brick_tables.as_entire_binding() });
            entries.push(wgpu::BindGroupEntry { binding: 29, resource: pages.as_entire_binding() });
        }
        let bind_group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("voxray ray caster"),
            layout: &pipeline.layout,
            entries: &entries,
        });
        // Without a cancel flag the frame is one dispatch per view pass (one pass but for lit
        // frames on a software adapter, `lightrays::view_passes`). With one, each pass is bands
        // of rows, one submission each, at most two in flight: the flag is checked between
        // bands, so a cancelled frame stops within about two bands' time.
        let rows_per_band = match cancel {
            None => height.max(1),
            Some(_) => band_rows(height),
        };
        let mut frame = *frame;
        let mut previous: Option<wgpu::SubmissionIndex> = None;
        for pass in 0..passes.count {
            if passes.count > 1 {
                // Queue writes land before the next submission, after the ones before it.
                self.lit.write_pass(&ctx.queue, pass.saturating_mul(passes.samples), passes.samples);
            }
            let last_pass = pass + 1 == passes.count;
            for y0 in (0..height).step_by(rows_per_band) {
                if cancel.is_some_and(Cancel::is_cancelled) {
                    if let Some(p) = previous {
                        wait_for(&ctx, p)?;
                    }
                    return Err(Error::Cancelled);
                }
                let rows = rows_per_band.min(height - y0);
                let last_dispatch = last_pass && y0 + rows >= height;
                frame.row0 = y0 as u32;
                ctx.queue.write_buffer(&self.frame_buffer, 0, bytemuck::bytes_of(&frame));
                let mut encoder =
                    ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("voxray frame") });
                {
                    let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                        label: Some("voxray ray caster"),
                        timestamp_writes: self.clock.as_ref().and_then(|c| c.writes(pass == 0 && y0 == 0, last_dispatch)),
                    });
                    pass.set_pipeline(&pipeline.pipeline);
                    pass.set_bind_group(0, &bind_group, &[]);
                    pass.dispatch_workgroups((width as u32).div_ceil(8), (rows as u32).div_ceil(8), 1);
                }
                if last_dispatch {
                    encoder.copy_buffer_to_buffer(&out.output, 0, &out.staging, 0, out.output.size());
                    if let (Some(clock), true) = (&self.clock, out.timed) {
                        clock.resolve(&mut encoder, &out.staging, out.output.size());
                    }
                }
                let submitted = ctx.queue.submit([encoder.finish()]);
                if let Some(p) = previous.replace(submitted) {
                    wait_for(&ctx, p)?;
                }
            }
        }
        // The last band's submission, which also copies the image out.
        let Some(index) = previous else { return Err(gpu_error("an image with no rows")) };
        let result: MapResult = Arc::new(Mutex::new(None));
        let sink = result.clone();
        out.staging.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            if let Ok(mut s) = sink.lock() {
                *s = Some(r);
            }
        });
        out.pending = Some((index, result));
        if let Some(e) = pollster::block_on(scope.pop()) {
            // The slot's buffers may be mid-mapping: start afresh next frame.
            self.slots[slot] = None;
            return Err(gpu_error(format!("the frame was rejected on {}: {e}", ctx.adapter().name)));
        }
        self.times.submit_ms = ms_since(submitting);
        Ok(slot)
    }

    /// Waits for the frame in `slot` and reads it back.
    fn receive(&mut self, slot: usize) -> Result<Image> {
        let ctx = self.ctx.clone();
        let Some(out) = self.slots[slot].as_mut() else { return Err(gpu_error("output slot missing")) };
        let Some((index, result)) = out.pending.take() else { return Err(gpu_error("no frame in flight")) };
        let waiting = Instant::now();
        ctx.device
            .poll(wgpu::PollType::Wait { submission_index: Some(index), timeout: None })
            .map_err(|e| gpu_error(format!("waiting for the frame failed on {}: {e}", ctx.adapter().name)))?;
        // The map callback runs on whichever thread polls the device: another renderer on the
        // same context may have taken it out of the queue and not yet run it when our wait
        // returns, so wait for the callback itself (briefly: the frame is done).
        let started = std::time::Instant::now();
        let mapped = loop {
            if let Some(r) = result.lock().map_err(|_| gpu_error("readback lock poisoned"))?.take() {
                break r;
            }
            if started.elapsed() > std::time::Duration::from_secs(10) {
                return Err(gpu_error("the image was not mapped 10 s after the frame completed"));
            }
            ctx.device.poll(wgpu::PollType::Poll).map_err(|e| gpu_error(format!("polling the device failed: {e}")))?;
            std::thread::yield_now();
        };
        mapped.map_err(|e| gpu_error(format!("reading the image back failed: {e}")))?;
        self.times.wait_ms = ms_since(waiting);
        let reading = Instant::now();
        let rgba = {
            let view =
                out.staging.slice(..).get_mapped_range().map_err(|e| gpu_error(format!("mapping the image failed: {e}")))?;
            let image_bytes = out.output.size() as usize;
            self.times.gpu_ms = match (&self.clock, out.timed) {
                (Some(clock), true) => clock.ms(&view[image_bytes..]),
                _ => None,
            };
            bytemuck::pod_collect_to_vec::<u8, [f32; 4]>(&view[..image_bytes])
        };
        out.staging.unmap();
        self.times.readback_ms = ms_since(reading);
        ctx.check_health()?;
        Ok(Image { width: out.width, height: out.height, rgba })
    }
}

/// The rows of one band of a cancellable frame: an eighth of the image, rounded up to a whole
/// number of workgroups (8 rows).
fn band_rows(height: usize) -> usize {
    height.div_ceil(8).next_multiple_of(8).max(8)
}

/// Waits until the GPU has finished submission `index`.
fn wait_for(ctx: &GpuContext, index: wgpu::SubmissionIndex) -> Result<()> {
    ctx.device
        .poll(wgpu::PollType::Wait { submission_index: Some(index), timeout: None })
        .map(|_| ())
        .map_err(|e| gpu_error(format!("waiting for a band of the frame failed on {}: {e}", ctx.adapter().name)))
}

impl SmoothPlacement {
    fn apply(&self, r: &mut Layer) {
        r.blocks = self.blocks;
        r.blocks_offset = self.blocks_offset;
        r.label_go_offset = self.label_go_offset;
    }
}

/// The blocks of `RayCaster::new`'s `MinMaxGrid`, as one flag per block: does its range hold one
/// value? (Built once per volume: the caller keeps the flags by volume key.)
fn block_flags(grid: &MinMaxGrid) -> BlockFlags {
    BlockFlags {
        blocks: [grid.blocks[0] as u32, grid.blocks[1] as u32, grid.blocks[2] as u32],
        flags: grid.ranges.iter().map(|r| [u32::from(r[0] == r[1]), 0, 0, 0]).collect(),
    }
}

/// Per-label gradient-opacity functions of a label table, indexed as `RayCaster::new` indexes
/// them (by table entry `id - lo`; the last function listed for an id wins): per entry
/// `(offset, count)` of its nodes relative to the start of this block (count 0: none, use the
/// property's), then the nodes `(x, y, midpoint, sharpness)` as f32 bits. `None` when the table
/// has none.
fn label_gradient_opacity(classifier: &Classifier, first_id: i64, entries: usize) -> Option<Vec<[u32; 4]>> {
    let Classifier::Labels(table) = classifier else { return None };
    if table.gradient_opacity.is_empty() {
        return None;
    }
    let lo = first_id;
    let mut out = vec![[0u32; 4]; entries];
    for (id, f) in &table.gradient_opacity {
        let Some(index) = id.checked_sub(lo).and_then(|d| usize::try_from(d).ok()).filter(|&i| i < entries) else { continue };
        out[index] = [out.len() as u32, f.nodes().len() as u32, 0, 0];
        out.extend(f.nodes().iter().map(|n| {
            [(n.x as f32).to_bits(), (n.y[0] as f32).to_bits(), (n.midpoint as f32).to_bits(), (n.sharpness as f32).to_bits()]
        }));
    }
    Some(out)
}
