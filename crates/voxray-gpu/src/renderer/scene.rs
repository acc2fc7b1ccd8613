//! Scenes of several volumes: the host side of `scene.wgsl`. The core's scene plan
//! (`voxray_core::plan::ScenePlan`: validation, the drawn layers, the single-volume shortcut, the
//! shared sample step, each layer's settings) packed into one record, texture and table per
//! layer, and the masks.

use super::skip::{skip_mode, SkipInput};
use super::{GpuRenderer, MaskKey};
use crate::context::{gpu_error, scene_texture_binding, PipelineKind};
use crate::gpu_data::{self, Layer, MAX_LAYERS, NO_MASK, SLOTS_PER_KIND};
use crate::lightrays::lit_frame;
use crate::prepare::prepare;
use crate::shaders::TexelKind;
use crate::upload::{self, VolumeKey};
use crate::Image;
use std::collections::HashMap;
use voxray_core::lightrays::scene_diagonal;
use voxray_core::plan::{in_layer, ScenePlan, TableSpec};
use voxray_core::render::Cancel;
use voxray_core::scene::{Layer as SceneLayer, Overlap, SceneOptions};
use voxray_core::voxel::Voxel;
use voxray_core::{with_voxels, BlendMode, Error, Grid, RenderSettings, Rescale, Result, Volume, VoxelSlice};

/// `MaskGrid::build`'s bits, one byte per voxel: 1 where the mask hides a voxel.
fn hidden_bits<T: Voxel>(data: &[T], labels: &[i64], show_inside: bool, rescale: Rescale) -> Vec<u8> {
    voxray_core::mask::mask_hides(data, labels, show_inside, rescale).map(u8::from).collect()
}

/// Hands out the texture slots of a scene (`shaders/voxel_scene.wgsl`), at most `SLOTS_PER_KIND` per
/// sample type.
struct Slots {
    used: [usize; 3],
    textures: Vec<(u32, wgpu::TextureView)>,
}

impl Slots {
    fn take(&mut self, kind: TexelKind, view: wgpu::TextureView, what: &str) -> Result<u32> {
        let k = kind.slot_base();
        if self.used[k] == SLOTS_PER_KIND {
            return Err(Error::setting(
                "layers",
                format!(
                    "{what} needs a {kind:?} texture, but a scene on the GPU binds at most {SLOTS_PER_KIND} of each sample type \
                     (volumes and masks together); render it on the CPU"
                ),
            ));
        }
        let slot = k * SLOTS_PER_KIND + self.used[k];
        self.used[k] += 1;
        self.textures.push((scene_texture_binding(slot), view));
        Ok(slot as u32)
    }
}

impl GpuRenderer {
    /// Renders a scene of several volumes (see `voxray_core::scene`) and waits for it: the same
    /// image as `voxray_cpu::render_scene`. One visible, unmasked layer is the single-volume
    /// renderer, as on the CPU.
    pub fn render_scene(
        &mut self,
        layers: &[SceneLayer<'_>],
        settings: &RenderSettings,
        options: &SceneOptions,
    ) -> Result<Image> {
        let slot = self.submit_scene(layers, settings, options, None)?;
        self.receive(slot)
    }

    /// [`GpuRenderer::render_scene`], stopping with `Error::Cancelled` between bands of rows once
    /// `cancel` is set.
    pub fn render_scene_cancellable(
        &mut self,
        layers: &[SceneLayer<'_>],
        settings: &RenderSettings,
        options: &SceneOptions,
        cancel: &Cancel,
    ) -> Result<Image> {
        cancel.check()?;
        let slot = self.submit_scene(layers, settings, options, Some(cancel))?;
        self.receive(slot)
    }

    fn submit_scene(
        &mut self,
        layers: &[SceneLayer<'_>],
        settings: &RenderSettings,
        options: &SceneOptions,
        cancel: Option<&Cancel>,
    ) -> Result<usize> {
        let plan = ScenePlan::new(layers, settings, options, false)?;
        if let Some(only) = plan.single {
            let layer = &layers[only];
            return self
                .submit_with_skip(&layer.volume, &layer.property, &plan.settings[only], layer.skip, cancel)
                .map_err(|e| in_layer(only, e));
        }
        let visible = &plan.visible;
        if layers.len() > MAX_LAYERS {
            return Err(Error::setting(
                "layers",
                format!("{} layers: a scene on the GPU holds at most {MAX_LAYERS} (hidden mask layers included)", layers.len()),
            ));
        }
        self.started = std::time::Instant::now();
        self.ctx.check_health()?;
        let mut prepared = Vec::with_capacity(layers.len());
        for (n, layer) in layers.iter().enumerate() {
            prepared.push(prepare(&layer.volume, &layer.property, &plan.settings[n]).map_err(|e| in_layer(n, e))?);
        }
        self.frame += 1;

        // One texture per distinct volume, then the masks' hidden bits.
        let mut slots = Slots { used: [0; 3], textures: Vec::new() };
        let mut volume_slot: HashMap<VolumeKey, u32> = HashMap::new();
        for (n, layer) in layers.iter().enumerate() {
            let key = self.volume(&layer.volume).map_err(|e| in_layer(n, e))?;
            let slot = match volume_slot.get(&key) {
                Some(&s) => s,
                None => {
                    let v = self.volumes.get(&key).ok_or_else(|| gpu_error("the volume left the cache"))?;
                    if let Some(b) = &v.bricks {
                        return Err(in_layer(
                            n,
                            Error::Volume(format!(
                                "dims {:?} are bricked ({}^3 voxels per brick) on the GPU, and scenes of several volumes \
                                 do not read bricked volumes yet; render the scene on the CPU",
                                layer.volume.grid.dims, b.table.brick
                            )),
                        ));
                    }
                    let s = slots.take(v.kind, v.view.clone(), &format!("layer {n}"))?;
                    volume_slot.insert(key, s);
                    s
                }
            };
            prepared[n].layer.texture_slot = slot;
        }
        let mut mask_slot: HashMap<MaskKey, u32> = HashMap::new();
        for (n, layer) in layers.iter().enumerate() {
            let Some(mask) = &layer.mask else { continue };
            let source = &layers[mask.layer].volume;
            let mut labels = mask.labels.clone();
            labels.sort_unstable();
            let key = MaskKey {
                volume: VolumeKey::of(source),
                rescale: (source.rescale.slope.to_bits(), source.rescale.intercept.to_bits()),
                labels,
                show_inside: mask.show_inside,
            };
            let slot = match mask_slot.get(&key) {
                Some(&s) => s,
                None => {
                    self.mask_texture(&key, source, mask).map_err(|e| in_layer(n, e))?;
                    let m = self.masks.get(&key).ok_or_else(|| gpu_error("the mask left the cache"))?;
                    let s = slots.take(m.kind, m.view.clone(), &format!("the mask of layer {n}"))?;
                    mask_slot.insert(key, s);
                    s
                }
            };
            let record = &mut prepared[n].layer;
            record.mask_layer = mask.layer as u32;
            record.mask_slot = slot;
            record.mask_show_inside = u32::from(mask.show_inside);
        }
        // Unused slots still need a texture of their sample type.
        for kind in TexelKind::ALL {
            let k = kind.slot_base();
            for n in slots.used[k]..SLOTS_PER_KIND {
                slots.textures.push((scene_texture_binding(k * SLOTS_PER_KIND + n), self.dummies[k].clone()));
            }
        }

        // The tables end to end, and the aux arrays end to end.
        let keys: Vec<TableSpec> = prepared.iter().map(|p| p.lut_key.clone()).collect();
        self.luts(&keys, Some)?;
        let placed = self.lut.as_ref().map(|l| l.placed.clone()).ok_or_else(|| gpu_error("no lookup table"))?;
        let mut records: Vec<Layer> = Vec::with_capacity(layers.len());
        let mut aux: Vec<[f32; 4]> = Vec::new();
        for (p, table) in prepared.iter().zip(&placed) {
            let mut record = p.layer;
            table.apply(&mut record);
            let base = aux.len() as u32;
            record.go_offset += base;
            record.iso_offset += base;
            record.clip_offset += base;
            aux.extend_from_slice(&p.aux);
            records.push(record);
        }

        let inputs: Vec<(&Volume<'_>, VolumeKey, &TableSpec)> =
            layers.iter().zip(&prepared).map(|(l, p)| (&l.volume, VolumeKey::of(&l.volume), &p.lut_key)).collect();
        self.smooth_labels(&mut records, &inputs);
        let skips: Vec<SkipInput<'_, '_>> = layers
            .iter()
            .enumerate()
            .map(|(n, l)| SkipInput {
                volume: &l.volume,
                key: inputs[n].1,
                cache: l.skip,
                // Hidden layers (masks) are not drawn.
                mode: if visible.contains(&n) { skip_mode(&l.property, &plan.settings[n]) } else { gpu_data::SKIP_NONE },
            })
            .collect();
        self.skip_flags(&mut records, &skips);
        let first = visible[0];
        let mut frame = prepared[first].frame;
        frame.layer_count = layers.len() as u32;
        frame.scene_mode = match layers[first].property.blend {
            BlendMode::Composite | BlendMode::Isosurface => gpu_data::SCENE_DEPTH,
            BlendMode::MaximumIntensity => gpu_data::SCENE_MAXIMUM,
            BlendMode::MinimumIntensity => gpu_data::SCENE_MINIMUM,
            BlendMode::AverageIntensity => gpu_data::SCENE_AVERAGE,
            BlendMode::Additive => gpu_data::SCENE_ADDITIVE,
        };
        frame.overlap = match options.overlap {
            Overlap::Mix => gpu_data::OVERLAP_MIX,
            Overlap::Over => gpu_data::OVERLAP_OVER,
        };
        frame.visible_count = visible.len() as u32;
        for (i, &n) in visible.iter().enumerate() {
            frame.visible[i / 4][i % 4] = n as u32;
        }
        frame.scene_step = plan.step as f32;
        debug_assert!(records.iter().all(|r| r.mask_layer == NO_MASK || (r.mask_layer as usize) < layers.len()));
        // Every visible layer's extinction, the reach over the scene's diagonal, the shared step
        // (`lightrays::scene_context`).
        let maps: Vec<_> = prepared.iter().enumerate().map(|(n, p)| (n, p.world_from_index, p.index_from_world)).collect();
        let diagonal = scene_diagonal(layers, &plan);
        let (lit, directions) = lit_frame(settings, &maps, visible, diagonal, plan.step)?;
        if self.ctx.adapter().is_software {
            let clip_planes = records.iter().map(|r| r.clip_count).max().unwrap_or(0);
            let max_samples = (diagonal / plan.step).ceil() as u64 + 2;
            let classify = layers.iter().map(|l| crate::lightrays::classify_iterations(&l.property)).max().unwrap_or(64);
            crate::lightrays::software_scene_check(&lit, clip_planes, classify, visible.len(), max_samples)?;
        }
        self.stats.frame_bytes += self.lit.write(&self.ctx.queue, &lit, &directions);
        let kind = if settings.lighting.uses_lighting_rays() {
            PipelineKind::LitScene(crate::context::Specialization::common(&records))
        } else {
            PipelineKind::Scene
        };
        let pipeline = self.ctx.pipeline(kind)?;
        // The scene pipeline binds no page table.
        self.bound_pages = None;
        let size = (settings.width, settings.height);
        self.dispatch(&pipeline, &slots.textures, &frame, &records, &aux, size, crate::lightrays::ViewPasses::ONE, cancel)
    }

    /// The hidden bits of a mask on the GPU (an R8Uint texture), built and uploaded once per
    /// mask layer voxels and rule.
    fn mask_texture(&mut self, key: &MaskKey, source: &Volume<'_>, mask: &voxray_core::scene::Mask) -> Result<()> {
        if let Some(m) = self.masks.get_mut(key) {
            m.last_used = self.frame;
            return Ok(());
        }
        let bits = with_voxels!(source.data, d => hidden_bits(d, &mask.labels, mask.show_inside, source.rescale));
        let grid = Grid::new(source.grid.dims);
        let volume = Volume::with_range(grid, VoxelSlice::U8(&bits), (0.0, 1.0))?;
        let texture = upload::upload(&self.ctx, &volume, self.frame)?;
        self.stats.volume_uploads += 1;
        self.stats.volume_bytes += texture.bytes;
        // Masks are few and small; keep the ones of the last frames only.
        let frame = self.frame;
        self.masks.retain(|_, m| m.last_used + 1 >= frame);
        self.masks.insert(key.clone(), texture);
        Ok(())
    }
}
