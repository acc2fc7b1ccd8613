// The path tracer's prelude (joined after frame.wgsl, see shaders.rs): its records, its
// bindings, and the voxel access of its volumes, which it reads from one storage buffer of f32
// (every layer's voxels end to end, converted on upload with `Voxel::to_f32`, the conversion the
// CPU applies on every fetch) rather than from the ray caster's textures, so that one pipeline
// serves every voxel type and any number of layers.
//
// Bindings (group 0; keep in sync with `context.rs` and `path.rs`), besides frame.wgsl's
// `layers` (2), `lut_rgba` (3), `lut_alpha` (4) and `aux` (5, the clip planes as
// (normal, n·origin)):
//   22 path_frame: the per-pass record     25 path_voxels: every layer's voxels as f32
//   23 path_layers: one record per layer   26 path_lights: the lights reached by next-event estimation
//   24 path_majorants: σ̄ per skip block    27 path_environment: the environment's texels (linear RGB)
//   28 path_sum: the accumulation, linear premultiplied RGBA per pixel (read and written)

// Keep in sync with `path::records::PathFrame`.
struct PathFrame {
    position: vec3<f32>,
    aperture: f32,
    right: vec3<f32>,
    half_w: f32,
    up: vec3<f32>,
    half_h: f32,
    forward: vec3<f32>,
    focus: f32,
    environment_scale: vec3<f32>,
    anisotropy: f32,
    width: u32,
    height: u32,
    seed: u32,
    first_sample: u32,
    spp: u32,
    max_bounces: u32,
    layer_count: u32,
    light_count: u32,
    parallel: u32,
    show_environment: u32,
    has_environment: u32,
    row0: u32,
    environment_width: u32,
    environment_height: u32,
    gradient_factor: f32,
    specular: f32,
    shininess: f32,
    _pad_0: u32,
    _pad_1: u32,
    _pad_2: u32,
}

// Keep in sync with `path::records::PathLayer`: what `medium::LayerMedium` holds beyond the
// caster's `Layer` record of the same index (table, placement, crop, clip planes).
struct PathLayer {
    blocks: vec3<u32>,
    block: u32,
    majorant_offset: u32,
    voxel_offset: u32,
    nearest: u32,
    labels: u32,
}

// Keep in sync with `path::records::PathLight`: `lights::Emitter` without the environment.
struct PathLight {
    // The travel direction (directional), the position (point) or the corner (area).
    point: vec3<f32>,
    kind: u32,
    edge_u: vec3<f32>,
    _pad_0: f32,
    edge_v: vec3<f32>,
    _pad_1: f32,
    // Radiance (directional, area) or intensity (point), colour times intensity.
    radiance: vec3<f32>,
    _pad_2: f32,
}

// `path::records::LIGHT_*`.
const LIGHT_DIRECTIONAL: u32 = 0u;
const LIGHT_POINT: u32 = 1u;
const LIGHT_AREA: u32 = 2u;
// Layers a path walks at most at once (`path::MAX_PATH_LAYERS`).
const MAX_PATH_LAYERS: u32 = 4u;

@group(0) @binding(22) var<storage, read> path_frame: PathFrame;
@group(0) @binding(23) var<storage, read> path_layers: array<PathLayer>;
@group(0) @binding(24) var<storage, read> path_majorants: array<f32>;
@group(0) @binding(25) var<storage, read> path_voxels: array<f32>;
@group(0) @binding(26) var<storage, read> path_lights: array<PathLight>;
@group(0) @binding(27) var<storage, read> path_environment: array<vec4<f32>>;
@group(0) @binding(28) var<storage, read_write> path_sum: array<vec4<f32>>;

// Mirrors `Sampler::fetch`: the voxel at integer index `ijk` of the current layer `li`, x
// fastest (callers keep `ijk` inside the grid).
fn fetch(ijk: vec3<i32>) -> f32 {
    let d = layers[li].dims;
    return path_voxels[path_layers[li].voxel_offset + u32(ijk.x + d.x * (ijk.y + d.y * ijk.z))];
}

// The path tracer refuses masks (`PathTracer::new`).
fn mask_bit(slot: u32, ijk: vec3<i32>) -> bool {
    return false;
}

// Never read here (`PACKED_CELLS` is false in this module): it only keeps sample.wgsl's packed
// branch well-typed.
fn fetch_quad(ijk: vec3<i32>) -> vec4<f32> {
    return vec4<f32>(0.0);
}
