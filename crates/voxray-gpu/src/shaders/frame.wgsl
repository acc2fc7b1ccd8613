// The GPU ray caster is a port of voxray-core, function by function, one file per core module
// (see shaders.rs for how the files are joined into a module). Every function says which Rust
// function it mirrors; the maths, the order of the operations and the constants are the same, so
// that the parity tests (tests/it/parity.rs) hold the two together. The one systematic
// difference: the CPU sets up each ray in f64 (clip_ray, the sample grid) and the shader in f32,
// with the camera-dependent terms precomputed in f64 on the host (see gpu_data.rs) so that no
// large numbers cancel here.
//
// This file: the records the host writes (`gpu_data.rs`), the bindings, and the constants shared
// with the host. A voxel prelude (voxel_float/uint/sint.wgsl for a single volume,
// voxel_scene.wgsl for a scene's texture slots) binds the volume textures in their native formats
// and defines `fetch(ijk) -> f32` (`Sampler::fetch`) and `mask_bit` (scene masks).
//
// Bindings (group 0; keep in sync with `context.rs` and `renderer.rs`):
//   0 volume texels (single-volume preludes)   3 lut_rgba: (r, g, b, alpha_step) per table entry
//   1 frame: the per-frame record              4 lut_alpha: raw alpha per table entry
//   2 layers: one record per volume            5 aux: gradient-opacity nodes, iso values, clip planes
//   6 out_rgba: premultiplied RGBA per pixel, rows from the top
//   7 label_data: smooth label data: per table entry (offset, count) of the label's own
//     gradient-opacity nodes, the nodes as f32 bits, and one "block holds one value" flag per
//     empty-space-skipping block
//   8 skip_data: empty-space skipping, per block of each layer's skip grid: 1 where its table
//     draws something (composite, additive), or the block's max (MIP) / min (MinIP) as f32 bits
//   10-21 scene texture slots (voxel_scene.wgsl)
//   30-31 the lighting rays' record and AO directions (lightrays.wgsl)
//
// Per-volume data is an array of `Layer` records, each with its own table (`lut_offset`), aux
// entries and texture slot; every function reads the current one through `layers[li]`.
// `Layer.texel_origin` offsets every fetch, for volumes packed in an atlas or split into bricks.
// The naga layout test (tests/it/layout.rs) checks these records and constants against the host's.

// Keep in sync with `gpu_data::Frame`.
struct Frame {
    right: vec3<f32>,
    half_w: f32,
    up: vec3<f32>,
    half_h: f32,
    forward: vec3<f32>,
    parallel: u32,
    width: u32,
    height: u32,
    layer_count: u32,
    // `voxray_core::render::EARLY_TERMINATION_ALPHA`, passed in so the constant has one home.
    early_termination_alpha: f32,
    // Scenes (`scene.wgsl`): the family of the scene (SCENE_*), the overlap rule (OVERLAP_*), the
    // visible layers in order, and the shared sample distance.
    scene_mode: u32,
    overlap: u32,
    visible_count: u32,
    scene_step: f32,
    visible: array<vec4<u32>, 2>,
    // The image row of this dispatch's first invocation (`gpu_data::Frame::row0`).
    row0: u32,
    _pad_0: u32,
    _pad_1: u32,
    _pad_2: u32,
}

// Keep in sync with `gpu_data::Layer`. All camera-dependent terms are computed on the host in
// f64 (as the CPU computes them per ray) and rounded once.
struct Layer {
    // Rows of the linear part of index_from_world (w unused): `di = M · dir`.
    index_from_world_0: vec4<f32>,
    index_from_world_1: vec4<f32>,
    index_from_world_2: vec4<f32>,
    // Rows of `world_grad_from_index_grad` (w unused).
    world_grad_0: vec4<f32>,
    world_grad_1: vec4<f32>,
    world_grad_2: vec4<f32>,
    // Ray origin in index space: the camera position (perspective) or the image centre's ray
    // origin (parallel), and per unit of ndc the index-space offsets of a parallel ray's origin.
    origin_index: vec3<f32>,
    step: f32,
    right_index: vec3<f32>,
    inv_unit: f32,
    up_index: vec3<f32>,
    data_lo: f32,
    // Point bounds `[0, dims - 1]`: `Sampler::max_index` and `RayCaster::box_hi`.
    max_index: vec3<f32>,
    inv_data_span: f32,
    crop_lo: vec3<f32>,
    has_crop: u32,
    crop_hi: vec3<f32>,
    gradient_magnitude_scale: f32,
    dims: vec3<i32>,
    blend: u32,
    // Added to every voxel index before `fetch`: where this volume (or brick) sits in the texture.
    texel_origin: vec3<i32>,
    interpolation: u32,
    lut_lo: f32,
    lut_scale: f32,
    lut_last: f32,
    lut_labels: u32,
    lut_offset: u32,
    classify_first: u32,
    shade: u32,
    specular_power_int: i32,
    ambient: f32,
    diffuse: f32,
    specular: f32,
    specular_power: f32,
    saturation_lo: f32,
    saturation_hi: f32,
    go_offset: u32,
    go_count: u32,
    iso_offset: u32,
    iso_count: u32,
    clip_offset: u32,
    clip_count: u32,
    // Scenes (`voxel_scene.wgsl`, `scene.wgsl`): this layer's texture slot; the layer whose labels
    // mask it (NO_MASK: none), the slot of its hidden bits, and what lies outside the mask layer.
    texture_slot: u32,
    mask_layer: u32,
    mask_slot: u32,
    mask_show_inside: u32,
    // Smooth label mode: the empty-space-skipping blocks along each axis and where this layer's
    // "block holds one value" flags start in `label_data`, and where its table's per-label
    // gradient-opacity entries start there (NO_LABEL_GO: none).
    blocks: vec3<u32>,
    blocks_offset: u32,
    label_go_offset: u32,
    // The gradient-opacity scale of label indicators (the smooth label mode).
    mean_spacing: f32,
    // Empty-space skipping (skip.wgsl): the mode (SKIP_*), where this layer's per-block entries
    // start in `skip_data`, the blocks along each axis and the voxels per block edge.
    skip_mode: u32,
    skip_offset: u32,
    skip_blocks: vec3<u32>,
    skip_block: u32,
}

// Read-only storage rather than uniform buffers: Mesa's lavapipe inlines uniform-buffer values
// that reach a branch into the shader and recompiles it (seconds to minutes of LLVM) whenever they
// change, which the camera terms do every frame; storage buffers are never inlined.
@group(0) @binding(1) var<storage, read> frame: Frame;
@group(0) @binding(2) var<storage, read> layers: array<Layer, MAX_LAYERS>;
@group(0) @binding(3) var<storage, read> lut_rgba: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> lut_alpha: array<f32>;
@group(0) @binding(5) var<storage, read> aux: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> out_rgba: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read> label_data: array<vec4<u32>>;
@group(0) @binding(8) var<storage, read> skip_data: array<u32>;

// Layer records: a fixed array read in place, not a private copy of the whole record
// (`gpu_data::MAX_LAYERS`).
const MAX_LAYERS: u32 = 8u;

// The layer being rendered by this invocation: every integrator reads `layers[li]`.
var<private> li: u32;

// Blend modes (`gpu_data::BLEND_*`).
const BLEND_COMPOSITE: u32 = 0u;
const BLEND_MAXIMUM: u32 = 1u;
const BLEND_MINIMUM: u32 = 2u;
const BLEND_AVERAGE: u32 = 3u;
const BLEND_ADDITIVE: u32 = 4u;
const BLEND_ISOSURFACE: u32 = 5u;
// Interpolation (`gpu_data::INTERPOLATION_*`).
const INTERPOLATION_NEAREST: u32 = 0u;
const INTERPOLATION_LINEAR: u32 = 1u;
const INTERPOLATION_SMOOTH_LABELS: u32 = 2u;
// `Layer::label_go_offset` of a table without per-label gradient opacity.
const NO_LABEL_GO: u32 = 0xffffffffu;
// Empty-space skipping (`gpu_data::SKIP_*`).
const SKIP_NONE: u32 = 0u;
const SKIP_TRANSPARENT: u32 = 1u;
const SKIP_MAXIMUM: u32 = 2u;
const SKIP_MINIMUM: u32 = 3u;

// Stands in for f32::INFINITY: WGSL lets implementations assume that no value is infinite.
const BIG: f32 = 3.0e38;
