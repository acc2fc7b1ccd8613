//! The records the shader reads, as `#[repr(C)]` Pod structs with explicit padding.
//!
//! Keep in sync with `shaders/frame.wgsl` (`Frame`, `Layer`; checked by `tests/it/layout.rs`). WGSL lays a `vec3<f32>` out at a
//! 16-byte boundary with 12 bytes of size, so every `[f32; 3]` here sits at a multiple of 16 and
//! is followed by one 4-byte scalar; the size assertions below catch a field added on one side
//! only.

use bytemuck::{Pod, Zeroable};

/// The per-frame record: the camera frame (world space) and the image.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Frame {
    pub right: [f32; 3],
    pub half_w: f32,
    pub up: [f32; 3],
    pub half_h: f32,
    pub forward: [f32; 3],
    pub parallel: u32,
    pub width: u32,
    pub height: u32,
    pub layer_count: u32,
    pub early_termination_alpha: f32,
    /// Scenes: `SCENE_*`, `OVERLAP_*`, the visible layers in order, the shared sample distance.
    pub scene_mode: u32,
    pub overlap: u32,
    pub visible_count: u32,
    pub scene_step: f32,
    pub visible: [[u32; 4]; 2],
    /// The image row of the dispatch's first invocation: a frame is dispatched in bands of rows,
    /// so that a cancelled render stops between bands.
    pub row0: u32,
    pub _pad: [u32; 3],
}

/// One volume as the shader sees it: placement, sampling, classification and shading. See
/// `shaders/frame.wgsl` for what each field means.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Layer {
    pub index_from_world: [[f32; 4]; 3],
    pub world_grad: [[f32; 4]; 3],
    pub origin_index: [f32; 3],
    pub step: f32,
    pub right_index: [f32; 3],
    pub inv_unit: f32,
    pub up_index: [f32; 3],
    pub data_lo: f32,
    pub max_index: [f32; 3],
    pub inv_data_span: f32,
    pub crop_lo: [f32; 3],
    pub has_crop: u32,
    pub crop_hi: [f32; 3],
    pub gradient_magnitude_scale: f32,
    pub dims: [i32; 3],
    pub blend: u32,
    pub texel_origin: [i32; 3],
    pub interpolation: u32,
    pub lut_lo: f32,
    pub lut_scale: f32,
    pub lut_last: f32,
    pub lut_labels: u32,
    pub lut_offset: u32,
    pub classify_first: u32,
    pub shade: u32,
    /// The specular power when it is a small integer (`RayCaster::specular_power_int`), else -1.
    pub specular_power_int: i32,
    pub ambient: f32,
    pub diffuse: f32,
    pub specular: f32,
    pub specular_power: f32,
    pub saturation_lo: f32,
    pub saturation_hi: f32,
    pub go_offset: u32,
    pub go_count: u32,
    pub iso_offset: u32,
    pub iso_count: u32,
    pub clip_offset: u32,
    pub clip_count: u32,
    /// Scenes: the texture slot (`4 * kind + n`), the mask layer (`NO_MASK`: none), the slot of
    /// the hidden bits, and whether outside the mask layer is hidden.
    pub texture_slot: u32,
    pub mask_layer: u32,
    pub mask_slot: u32,
    pub mask_show_inside: u32,
    /// Smooth label mode: blocks per axis, where the layer's block flags start in `label_data`, and
    /// where its per-label gradient-opacity entries start (`NO_LABEL_GO`: none).
    pub blocks: [u32; 3],
    pub blocks_offset: u32,
    pub label_go_offset: u32,
    /// `RayCaster::mean_spacing`: the gradient-opacity scale of the smooth label mode's label
    /// indicators (`gradient_magnitude_scale` is the scalar's).
    pub mean_spacing: f32,
    /// Empty-space skipping (`SKIP_*`, host side in `renderer/skip.rs`): the mode, where the
    /// layer's per-block entries start in `skip_data`, the blocks along each axis and the voxels
    /// per block edge.
    pub skip_mode: u32,
    pub skip_offset: u32,
    pub skip_blocks: [u32; 3],
    pub skip_block: u32,
}

const _: () = assert!(std::mem::size_of::<Frame>() == 128);
const _: () = assert!(std::mem::offset_of!(Frame, visible) == 80);
const _: () = assert!(std::mem::size_of::<Layer>() == 368);
const _: () = assert!(std::mem::offset_of!(Layer, skip_blocks) == 352);
const _: () = assert!(std::mem::offset_of!(Layer, blocks) == 320);
const _: () = assert!(std::mem::offset_of!(Layer, origin_index) == 96);
const _: () = assert!(std::mem::offset_of!(Layer, dims) == 192);
const _: () = assert!(std::mem::offset_of!(Layer, lut_lo) == 224);
const _: () = assert!(std::mem::offset_of!(Layer, clip_count) == 300);

/// Layer records the shader's array holds (`MAX_LAYERS` in shaders/frame.wgsl).
pub const MAX_LAYERS: usize = 8;

/// Textures of each sample type a scene can bind (`shaders/voxel_scene.wgsl`).
pub const SLOTS_PER_KIND: usize = 4;
/// `Layer::mask_layer` of an unmasked layer.
pub const NO_MASK: u32 = u32::MAX;
/// `Frame::scene_mode` values (`scene.wgsl`).
pub const SCENE_DEPTH: u32 = 0;
pub const SCENE_MAXIMUM: u32 = 1;
pub const SCENE_MINIMUM: u32 = 2;
pub const SCENE_AVERAGE: u32 = 3;
pub const SCENE_ADDITIVE: u32 = 4;
/// `Frame::overlap` values.
pub const OVERLAP_MIX: u32 = 0;
pub const OVERLAP_OVER: u32 = 1;

/// `Layer::blend` values (the `BLEND_*` constants of `shaders/frame.wgsl`).
pub const BLEND_COMPOSITE: u32 = 0;
pub const BLEND_MAXIMUM: u32 = 1;
pub const BLEND_MINIMUM: u32 = 2;
pub const BLEND_AVERAGE: u32 = 3;
pub const BLEND_ADDITIVE: u32 = 4;
pub const BLEND_ISOSURFACE: u32 = 5;
/// `Layer::interpolation` values.
pub const INTERPOLATION_NEAREST: u32 = 0;
pub const INTERPOLATION_LINEAR: u32 = 1;
pub const INTERPOLATION_SMOOTH_LABELS: u32 = 2;
/// `Layer::label_go_offset` of a table without per-label gradient opacity.
pub const NO_LABEL_GO: u32 = u32::MAX;
/// `Layer::skip_mode` values: no skipping; leave out the samples in blocks the table draws
/// nothing of (composite, additive; `skip_data` holds 1 per drawn block); leave out those in
/// blocks whose maximum (MIP) or minimum (MinIP) cannot beat the running extreme (`skip_data`
/// holds the bound's f32 bits).
pub const SKIP_NONE: u32 = 0;
pub const SKIP_TRANSPARENT: u32 = 1;
pub const SKIP_MAXIMUM: u32 = 2;
pub const SKIP_MINIMUM: u32 = 3;

/// Where a bricked layer's voxels lie (`shaders/voxel_bricks.wgsl`, one record per layer, in
/// `brick_tables`): the volume's bricks of `brick`³ voxels along each axis, the pool texture's
/// slots along each axis (a slot holds one brick; slot `s` sits at
/// `(s % slots.x, s / slots.x % slots.y, s / (slots.x * slots.y))` in units of `brick`, packed in
/// the page entry as `SLOT_BITS`-bit coordinates; `brick` is a power of two), and
/// where the layer's page entries start in `brick_pages`. All zero (`brick` 0) for a layer whose
/// volume is one texture.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct BrickTable {
    pub bricks: [u32; 3],
    pub brick: u32,
    pub slots: [u32; 3],
    pub page_offset: u32,
}

const _: () = assert!(std::mem::size_of::<BrickTable>() == 32);

/// A page entry's slot for a brick all of whose voxels hold one value: no pool slot, the entry's
/// second word holds the value's f32 bits.
pub const NO_SLOT: u32 = u32::MAX;
/// Bits per coordinate of a page entry's slot (`x | y << SLOT_BITS | z << 2 * SLOT_BITS`): at most
/// `1 << SLOT_BITS` slots along each axis of a pool.
pub const SLOT_BITS: u32 = 10;
