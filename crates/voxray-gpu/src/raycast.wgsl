// The GPU ray caster: one invocation per pixel, a port of voxray-core's `render.rs` (and the
// sampling of `volume.rs`, the tables of `transfer.rs`) function by function. Every function says
// which Rust function it mirrors; the maths, the order of the operations and the constants are
// the same, so that the parity tests (tests/it/parity.rs) hold the two together. The one
// systematic difference: the CPU sets up each ray in f64 (clip_ray, the sample grid) and this
// shader in f32, with the camera-dependent terms precomputed in f64 on the host (see
// gpu_data.rs) so that no large numbers cancel here.
//
// A voxel prelude is prepended: it binds the volume textures in their native formats and
// defines `fetch(ijk) -> f32` (`Sampler::fetch`) and `mask_bit` (scene masks). A single volume
// has one texture (voxels_float/uint/sint.wgsl); a scene has texture slots (voxels_scene.wgsl)
// and appends scene.wgsl, whose integrator loops over the layers.
//
// Bindings (group 0; keep in sync with `context.rs` and `renderer.rs`):
//   0 volume texels (single-volume preludes)   3 lut_rgba: (r, g, b, alpha_step) per table entry
//   1 frame: per-frame uniform                 4 lut_alpha: raw alpha per table entry
//   2 layers: one record per volume (uniform)  5 aux: gradient-opacity nodes, iso values, clip planes
//   6 out_rgba: premultiplied RGBA per pixel, rows from the top
//   7 label_data: smooth label data: per table entry (offset, count) of the label's own
//     gradient-opacity nodes, the nodes as f32 bits, and one "block holds one value" flag per
//     empty-space-skipping block
//   10-21 scene texture slots (voxels_scene.wgsl)
//
// Per-volume data is an array of `Layer` records, each with its own table (`lut_offset`), aux
// entries and texture slot; every function reads the current one through `layers[li]`.
// `Layer.texel_origin` offsets every fetch, for volumes packed in an atlas or split into bricks.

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
    // Scenes (`voxels_scene.wgsl`, `scene.wgsl`): this layer's texture slot; the layer whose labels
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
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(1) var<uniform> frame: Frame;
@group(0) @binding(2) var<uniform> layers: array<Layer, MAX_LAYERS>;
@group(0) @binding(3) var<storage, read> lut_rgba: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> lut_alpha: array<f32>;
@group(0) @binding(5) var<storage, read> aux: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> out_rgba: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read> label_data: array<vec4<u32>>;

// Layer records: a uniform array, so that the per-sample reads of a layer's fields go through the
// constant cache rather than a private copy of the whole record (`gpu_data::MAX_LAYERS`).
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
// `skip::BLOCK`: voxels per block edge.
const BLOCK: u32 = 8u;

// Stands in for f32::INFINITY: WGSL lets implementations assume that no value is infinite.
const BIG: f32 = 3.0e38;

// ---------------------------------------------------------------------------------------------
// volume.rs
// ---------------------------------------------------------------------------------------------

// Mirrors `volume::Cell`.
struct Cell {
    values: array<f32, 8>,
    frac: vec3<f32>,
    base: vec3<i32>,
}

// Mirrors `volume::clamp_index` (per component).
fn clamp_index(x: vec3<f32>, max_index: vec3<f32>) -> vec3<f32> {
    return min(max(x, vec3<f32>(0.0)), max_index);
}

// The voxel at `ijk` of the current layer (`Sampler::fetch`).
fn voxel(ijk: vec3<i32>) -> f32 {
    return fetch(layers[li].texel_origin + ijk);
}

// Offset of corner `c` of a cell: `Sampler::corner_offset` in index form (no offset along an
// axis of one voxel).
fn corner_offset(c: u32) -> vec3<i32> {
    let step = select(vec3<i32>(0), vec3<i32>(1), layers[li].dims > vec3<i32>(1));
    return vec3<i32>(i32(c & 1u), i32((c >> 1u) & 1u), i32((c >> 2u) & 1u)) * step;
}

// Mirrors `Sampler::cell`.
fn sampler_cell(p: vec3<f32>) -> Cell {
    var cell: Cell;
    let x = clamp_index(p, layers[li].max_index);
    let max_base = max(layers[li].dims - vec3<i32>(2), vec3<i32>(0));
    // `floor_index`: truncation, which is floor for x >= 0.
    let b = min(vec3<i32>(x), max_base);
    cell.base = b;
    cell.frac = x - vec3<f32>(b);
    for (var c = 0u; c < 8u; c++) {
        cell.values[c] = voxel(b + corner_offset(c));
    }
    return cell;
}

// Mirrors `volume::trilinear_weights`.
fn trilinear_weights(f: vec3<f32>) -> array<f32, 8> {
    let fx = f.x;
    let fy = f.y;
    let fz = f.z;
    let gx = 1.0 - fx;
    let gy = 1.0 - fy;
    let gz = 1.0 - fz;
    return array<f32, 8>(
        gx * gy * gz, fx * gy * gz, gx * fy * gz, fx * fy * gz,
        gx * gy * fz, fx * gy * fz, gx * fy * fz, fx * fy * fz,
    );
}

// Mirrors `volume::trilinear_blend`.
fn trilinear_blend(c: array<f32, 8>, f: vec3<f32>) -> f32 {
    let x00 = c[0] + (c[1] - c[0]) * f.x;
    let x10 = c[2] + (c[3] - c[2]) * f.x;
    let x01 = c[4] + (c[5] - c[4]) * f.x;
    let x11 = c[6] + (c[7] - c[6]) * f.x;
    let y0 = x00 + (x10 - x00) * f.y;
    let y1 = x01 + (x11 - x01) * f.y;
    return y0 + (y1 - y0) * f.z;
}

// Mirrors `volume::trilinear_gradient`.
fn trilinear_gradient(c: array<f32, 8>, f: vec3<f32>) -> vec3<f32> {
    let fx = f.x;
    let fy = f.y;
    let fz = f.z;
    let gx = 1.0 - fx;
    let gy = 1.0 - fy;
    let gz = 1.0 - fz;
    let dx = gy * gz * (c[1] - c[0]) + fy * gz * (c[3] - c[2]) + gy * fz * (c[5] - c[4]) + fy * fz * (c[7] - c[6]);
    let dy = gx * gz * (c[2] - c[0]) + fx * gz * (c[3] - c[1]) + gx * fz * (c[6] - c[4]) + fx * fz * (c[7] - c[5]);
    let dz = gx * gy * (c[4] - c[0]) + fx * gy * (c[5] - c[1]) + gx * fy * (c[6] - c[2]) + fx * fy * (c[7] - c[3]);
    return vec3<f32>(dx, dy, dz);
}

// Mirrors `Sampler::nearest_index`.
fn nearest_index(p: vec3<f32>) -> vec3<i32> {
    return min(vec3<i32>(clamp_index(p, layers[li].max_index) + vec3<f32>(0.5)), layers[li].dims - vec3<i32>(1));
}

// Mirrors `Sampler::nearest`.
fn sampler_nearest(p: vec3<f32>) -> f32 {
    return voxel(nearest_index(p));
}

// Mirrors `Sampler::trilinear`.
fn sampler_trilinear(p: vec3<f32>) -> f32 {
    let c = sampler_cell(p);
    return trilinear_blend(c.values, c.frac);
}

// Mirrors `Sampler::voxel_difference`: the central difference along `axis` at voxel `ijk`, and
// the exact one-sided difference at the faces.
fn voxel_difference(ijk: vec3<i32>, axis: u32, center: f32) -> f32 {
    let n = layers[li].dims[axis];
    if (n < 2) {
        return 0.0;
    }
    let lo = max(ijk[axis] - 1, 0);
    let hi = min(ijk[axis] + 1, n - 1);
    var q_lo = ijk;
    q_lo[axis] = lo;
    var q_hi = ijk;
    q_hi[axis] = hi;
    let f_lo = select(voxel(q_lo), center, lo == ijk[axis]);
    let f_hi = select(voxel(q_hi), center, hi == ijk[axis]);
    return (f_hi - f_lo) / f32(hi - lo);
}

// Mirrors `Sampler::voxel_gradient`.
fn voxel_gradient(ijk: vec3<i32>) -> vec3<f32> {
    let center = voxel(ijk);
    return vec3<f32>(voxel_difference(ijk, 0u, center), voxel_difference(ijk, 1u, center), voxel_difference(ijk, 2u, center));
}

// Mirrors `Sampler::cell_gradient` (with `Sampler::interior_cell_gradient` for cells with a
// voxel of margin on every side).
fn cell_gradient(cell: Cell) -> vec3<f32> {
    let w = trilinear_weights(cell.frac);
    let b = cell.base;
    let interior = all(b >= vec3<i32>(1)) && all(b + vec3<i32>(2) < layers[li].dims);
    var g = vec3<f32>(0.0);
    if (interior) {
        // Corner pairs (near, far) along each axis, in the corner order of `sampler_cell`;
        // `PAIRS` of `interior_cell_gradient`: along axis a the far corner is near + 2^a.
        let v = cell.values;
        for (var a = 0u; a < 3u; a++) {
            var e = vec3<i32>(0);
            e[a] = 1;
            var acc = 0.0;
            for (var pair = 0u; pair < 4u; pair++) {
                // The 4 corners with bit `a` clear, in increasing order.
                let low = pair & ((1u << a) - 1u);
                let near = low | ((pair >> a) << (a + 1u));
                let far = near | (1u << a);
                let at = b + corner_offset(near);
                let before = voxel(at - e);
                let after = voxel(at + 2 * e);
                acc += w[near] * (v[far] - before) + w[far] * (after - v[near]);
            }
            g[a] = 0.5 * acc;
        }
        return g;
    }
    let last = layers[li].dims - vec3<i32>(1);
    for (var c = 0u; c < 8u; c++) {
        let ijk = min(b + vec3<i32>(i32(c & 1u), i32((c >> 1u) & 1u), i32((c >> 2u) & 1u)), last);
        let wc = w[c];
        for (var a = 0u; a < 3u; a++) {
            g[a] += wc * voxel_difference(ijk, a, cell.values[c]);
        }
    }
    return g;
}

// ---------------------------------------------------------------------------------------------
// transfer.rs
// ---------------------------------------------------------------------------------------------

// Mirrors `transfer::LutEntry`.
struct LutEntry {
    rgb: vec3<f32>,
    alpha_step: f32,
    alpha: f32,
}

// Mirrors `ScalarLut::locate`: (entry below, entry above, weight of the one above).
struct Located {
    i: u32,
    j: u32,
    t: f32,
}

fn lut_locate(v: f32) -> Located {
    let x = min(max((v - layers[li].lut_lo) * layers[li].lut_scale, 0.0), layers[li].lut_last);
    if (layers[li].lut_labels != 0u) {
        // Labels are never blended: the nearest integer id decides.
        let i = u32(x + 0.5);
        return Located(layers[li].lut_offset + i, layers[li].lut_offset + i, 0.0);
    }
    let i = u32(x);
    let j = min(i + 1u, u32(layers[li].lut_last));
    return Located(layers[li].lut_offset + i, layers[li].lut_offset + j, x - f32(i));
}

// Mirrors `ScalarLut::lookup` (and `LutEntry::lerp`).
fn lut_lookup(v: f32) -> LutEntry {
    let l = lut_locate(v);
    let a = lut_rgba[l.i];
    let b = lut_rgba[l.j];
    let aa = lut_alpha[l.i];
    let ab = lut_alpha[l.j];
    return LutEntry(a.xyz + (b.xyz - a.xyz) * l.t, a.w + (b.w - a.w) * l.t, aa + (ab - aa) * l.t);
}

// Mirrors `ScalarLut::lookup_step`: (r, g, b, alpha corrected for a full step).
fn lut_lookup_step(v: f32) -> vec4<f32> {
    let l = lut_locate(v);
    let a = lut_rgba[l.i];
    let b = lut_rgba[l.j];
    return a + (b - a) * l.t;
}

// Mirrors `ScalarLut::lookup_alpha`.
fn lut_lookup_alpha(v: f32) -> f32 {
    let l = lut_locate(v);
    let a = lut_alpha[l.i];
    let b = lut_alpha[l.j];
    return a + (b - a) * l.t;
}

// Mirrors `transfer::correct_opacity`.
fn correct_opacity(alpha: f32, length_over_unit: f32) -> f32 {
    if (alpha <= 0.0) {
        return 0.0;
    } else if (alpha >= 1.0) {
        return 1.0;
    }
    return 1.0 - pow(1.0 - alpha, length_over_unit);
}

// Mirrors `transfer::shape_segment` (in f32; the CPU evaluates it in f64).
fn shape_segment(s_in: f32, y1: f32, y2: f32, midpoint: f32, sharpness: f32) -> f32 {
    let m = clamp(midpoint, 1e-5, 1.0 - 1e-5);
    var s = select(0.5 + 0.5 * (s_in - m) / (1.0 - m), 0.5 * s_in / m, s_in < m);
    if (sharpness > 0.99) {
        return select(y2, y1, s < 0.5);
    }
    if (sharpness < 0.01) {
        return (1.0 - s) * y1 + s * y2;
    }
    if (s < 0.5) {
        s = 0.5 * pow(s * 2.0, 1.0 + 10.0 * sharpness);
    } else if (s > 0.5) {
        s = 1.0 - 0.5 * pow((1.0 - s) * 2.0, 1.0 + 10.0 * sharpness);
    }
    let ss = s * s;
    let sss = ss * s;
    let h1 = 2.0 * sss - 3.0 * ss + 1.0;
    let h2 = -2.0 * sss + 3.0 * ss;
    let h3 = sss - 2.0 * ss + s;
    let h4 = sss - ss;
    let slope = (y2 - y1) * (1.0 - sharpness);
    let v = h1 * y1 + h2 * y2 + h3 * slope + h4 * slope;
    return clamp(v, min(y1, y2), max(y1, y2));
}

// A gradient-opacity function: its `count` nodes (x, y, midpoint, sharpness) from `offset` of
// `aux` (the property's function) or of `label_data` (a label's own, as f32 bits).
struct GoFunction {
    in_smooth: bool,
    offset: u32,
    count: u32,
}

fn go_node(f: GoFunction, i: u32) -> vec4<f32> {
    if (f.in_smooth) {
        return bitcast<vec4<f32>>(label_data[f.offset + i]);
    }
    return aux[f.offset + i];
}

// The property's gradient-opacity function (count 0: none).
fn property_go() -> GoFunction {
    return GoFunction(false, layers[li].go_offset, layers[li].go_count);
}

// Mirrors `Piecewise::eval` (one channel) for a gradient-opacity function.
fn gradient_opacity_eval(f: GoFunction, x: f32) -> f32 {
    let first = go_node(f, 0u);
    let last = go_node(f, f.count - 1u);
    if (x <= first.x) {
        return first.y;
    }
    if (x >= last.x) {
        return last.y;
    }
    // First node with X > x (strict), as VTK searches; it exists since x < last.x.
    var hi = 1u;
    loop {
        if (hi >= f.count - 1u || go_node(f, hi).x > x) {
            break;
        }
        hi++;
    }
    let n1 = go_node(f, hi - 1u);
    let n2 = go_node(f, hi);
    let s = (x - n1.x) / (n2.x - n1.x);
    return shape_segment(s, n1.y, n2.y, n1.z, n1.w);
}

// ---------------------------------------------------------------------------------------------
// render.rs
// ---------------------------------------------------------------------------------------------

// Mirrors `render::Span`.
struct Span {
    oi: vec3<f32>,
    di: vec3<f32>,
    anchor: f32,
    ta: f32,
    tb: f32,
}

// Mirrors `render::slab`: the `t` interval where `o + t·d` lies in `[lo, hi]`, as (t0, t1, hit).
fn slab(o: vec3<f32>, d: vec3<f32>, lo: vec3<f32>, hi: vec3<f32>) -> vec3<f32> {
    var t0 = -BIG;
    var t1 = BIG;
    for (var a = 0u; a < 3u; a++) {
        // The CPU tests |d| < 1e-300 in f64; in f32 anything this small is as parallel (its
        // slab bounds would be astronomically far either way). The face tolerance is wider than
        // the CPU's 1e-9 because the ray origin here carries f32 rounding: a ray that runs
        // exactly along a face must stay in.
        if (abs(d[a]) < 1e-30) {
            if (o[a] < lo[a] - 1e-4 || o[a] > hi[a] + 1e-4) {
                return vec3<f32>(0.0, 0.0, 0.0);
            }
            continue;
        }
        let inv = 1.0 / d[a];
        var ta = (lo[a] - o[a]) * inv;
        var tb = (hi[a] - o[a]) * inv;
        if (ta > tb) {
            let tmp = ta;
            ta = tb;
            tb = tmp;
        }
        t0 = max(t0, ta);
        t1 = min(t1, tb);
    }
    if (t1 < max(t0, 0.0)) {
        return vec3<f32>(0.0, 0.0, 0.0);
    }
    return vec3<f32>(t0, t1, 1.0);
}

// Mirrors `render::Entry`: where a ray meets the current layer's (unclipped) point bounds.
struct Entry {
    oi: vec3<f32>,
    di: vec3<f32>,
    t0: f32,
    t1: f32,
    hit: bool,
}

// The current layer's index-space ray origin for the pixel at `ndc`: the camera (perspective) or
// the pixel's own origin (parallel).
fn index_origin(ndc: vec2<f32>) -> vec3<f32> {
    var oi = layers[li].origin_index;
    if (frame.parallel != 0u) {
        oi = oi + ndc.x * layers[li].right_index + ndc.y * layers[li].up_index;
    }
    return oi;
}

// The current layer's index-space ray direction for the world direction `dir`.
fn index_direction(dir: vec3<f32>) -> vec3<f32> {
    let m0 = layers[li].index_from_world_0;
    let m1 = layers[li].index_from_world_1;
    let m2 = layers[li].index_from_world_2;
    return vec3<f32>(
        m0.x * dir.x + m0.y * dir.y + m0.z * dir.z,
        m1.x * dir.x + m1.y * dir.y + m1.z * dir.z,
        m2.x * dir.x + m2.y * dir.y + m2.z * dir.z,
    );
}

// Mirrors `RayCaster::entry`. `ndc` is the pixel's position (parallel rays start at different
// points), `dir` the world direction.
fn layer_entry(ndc: vec2<f32>, dir: vec3<f32>) -> Entry {
    let oi = index_origin(ndc);
    let di = index_direction(dir);
    let box_t = slab(oi, di, vec3<f32>(0.0), layers[li].max_index);
    return Entry(oi, di, box_t.x, box_t.y, box_t.z != 0.0);
}

// A span that marks a ray that misses (`None`): `tb < ta`.
fn miss() -> Span {
    var m: Span;
    m.ta = 1.0;
    m.tb = 0.0;
    return m;
}

fn span_hits(s: Span) -> bool {
    return !(s.tb < s.ta);
}

// Mirrors `RayCaster::span_from`: the drawn interval of a ray that met the box, from the entry
// (or the camera) to the exit, cut by the cropping box and the clipping planes; samples lie on
// `anchor + k·step`.
fn span_from(e: Entry, ndc: vec2<f32>, dir: vec3<f32>, anchor: f32) -> Span {
    var ta = max(e.t0, 0.0);
    var tb = e.t1;
    if (layers[li].has_crop != 0u) {
        let c = slab(e.oi, e.di, layers[li].crop_lo, layers[li].crop_hi);
        if (c.z == 0.0) {
            return miss();
        }
        ta = max(ta, c.x);
        tb = min(tb, c.y);
    }
    for (var n = 0u; n < layers[li].clip_count; n++) {
        // Keep n·(o + t d - p) >= 0. aux holds (normal, n·(camera - p)) and, for parallel
        // rays, the change of that base per unit of ndc.
        let plane = aux[layers[li].clip_offset + 2u * n];
        var base = plane.w;
        if (frame.parallel != 0u) {
            let per_ndc = aux[layers[li].clip_offset + 2u * n + 1u];
            base = base + ndc.x * per_ndc.x + ndc.y * per_ndc.y;
        }
        let rate = plane.x * dir.x + plane.y * dir.y + plane.z * dir.z;
        if (rate > 0.0) {
            ta = max(ta, -base / rate);
        } else if (rate < 0.0) {
            tb = min(tb, -base / rate);
        } else if (base < 0.0) {
            return miss();
        }
    }
    if (tb - ta <= 1e-9 * max(layers[li].step, 1.0)) {
        return miss();
    }
    return Span(e.oi, e.di, anchor, ta, tb);
}

// Mirrors `RayCaster::clip_ray`.
fn clip_ray(ndc: vec2<f32>, dir: vec3<f32>) -> Span {
    let e = layer_entry(ndc, dir);
    if (!e.hit) {
        return miss();
    }
    return span_from(e, ndc, dir, max(e.t0, 0.0));
}

// Mirrors `scene::MaskRay`: the mask layer's index-space ray, its dims, the texture slot of the
// masked layer's hidden bits (`voxels_scene.wgsl`), and what lies outside the mask layer.
// `enabled` false: nothing is hidden.
struct MaskRay {
    enabled: bool,
    oi: vec3<f32>,
    di: vec3<f32>,
    dims: vec3<i32>,
    slot: u32,
    outside_hidden: bool,
}

fn no_mask() -> MaskRay {
    var m: MaskRay;
    m.enabled = false;
    return m;
}

// Mirrors `MaskRay::hidden`: the nearest voxel's label decides; the label layer's voxels reach
// half a voxel beyond its point bounds.
fn mask_hidden(m: MaskRay, t: f32) -> bool {
    if (!m.enabled) {
        return false;
    }
    let x = floor(m.oi + t * m.di + vec3<f32>(0.5));
    if (!(all(x >= vec3<f32>(0.0)) && all(x < vec3<f32>(m.dims)))) {
        return m.outside_hidden;
    }
    return mask_bit(m.slot, vec3<i32>(x));
}

// Mirrors `render::SampleGrid`.
struct SampleGrid {
    span: Span,
    k0: i32,
    k1: i32,
    base: vec3<f32>,
    dp: vec3<f32>,
}

// Mirrors the set-up of the grid in `RayCaster::march_runs`.
fn sample_grid(span: Span) -> SampleGrid {
    let step = layers[li].step;
    // A tolerance of 1e-4 steps keeps samples that lie on the interval's ends up to rounding.
    let k0 = i32(ceil((span.ta - span.anchor) / step - 1e-4));
    let k1 = i32(floor((span.tb - span.anchor) / step + 1e-4));
    return SampleGrid(span, k0, k1, span.oi + span.anchor * span.di, span.di * step);
}

// The last sample of the grid: one sample for the whole interval when it holds no grid point
// (`march_runs` then visits `k0` alone).
fn last_sample(g: SampleGrid) -> i32 {
    return max(g.k0, g.k1);
}

// Mirrors the tuple `(position, t, segment length, is a full step)` of `SampleGrid::sample`.
struct Sample {
    p: vec3<f32>,
    t: f32,
    seg: f32,
    full: bool,
}

// Mirrors `SampleGrid::sample`.
fn grid_sample(g: SampleGrid, k: i32) -> Sample {
    let step = layers[li].step;
    let kf = f32(k);
    let t = g.span.anchor + kf * step;
    if (k != g.k0 && k != g.k1) {
        // The common case: a full step, position straight from k.
        return Sample(g.base + kf * g.dp, t, step, true);
    }
    let ta = g.span.ta;
    let tb = g.span.tb;
    var tt: f32;
    var seg: f32;
    if (g.k1 < g.k0) {
        // No grid point in the interval: one sample in its middle for all of it.
        tt = 0.5 * (ta + tb);
        seg = tb - ta;
    } else {
        let seg_start = select(t - 0.5 * step, ta, k == g.k0);
        let seg_end = select(t + 0.5 * step, tb, k == g.k1);
        // The ends may sit a rounding error outside the interval; clamp them onto it.
        tt = clamp(t, ta, tb);
        seg = max(seg_end - seg_start, 0.0);
    }
    return Sample(g.span.oi + tt * g.span.di, tt, seg, false);
}

// Mirrors `RayCaster::scalar`.
fn scalar(p: vec3<f32>) -> f32 {
    if (layers[li].interpolation == INTERPOLATION_NEAREST) {
        return sampler_nearest(p);
    }
    if (layers[li].interpolation == INTERPOLATION_SMOOTH_LABELS) {
        return dominant_label(sampler_cell(p));
    }
    return sampler_trilinear(p);
}

// Mirrors `RayCaster::world_gradient`.
fn world_gradient(g: vec3<f32>) -> vec3<f32> {
    let m0 = layers[li].world_grad_0;
    let m1 = layers[li].world_grad_1;
    let m2 = layers[li].world_grad_2;
    return vec3<f32>(
        m0.x * g.x + m0.y * g.y + m0.z * g.z,
        m1.x * g.x + m1.y * g.y + m1.z * g.z,
        m2.x * g.x + m2.y * g.y + m2.z * g.z,
    );
}

// Mirrors `RayCaster::scalar_gradient` (smooth labels take the linear mode's).
fn scalar_gradient(p: vec3<f32>) -> vec3<f32> {
    if (layers[li].interpolation == INTERPOLATION_NEAREST) {
        return world_gradient(voxel_gradient(nearest_index(p)));
    }
    return world_gradient(cell_gradient(sampler_cell(p)));
}

// Mirrors `RayCaster::gradient_opacity_factor`.
fn gradient_opacity_factor(f: GoFunction, g: vec3<f32>, scale: f32) -> f32 {
    let magnitude = sqrt(g.x * g.x + g.y * g.y + g.z * g.z) * scale;
    return gradient_opacity_eval(f, magnitude);
}

// `f32::powi` as compiler-rt's __powisf2 computes it (square and multiply), for the integer
// specular powers of `RayCaster::shade`.
fn powi(x: f32, n: i32) -> f32 {
    var a = x;
    var b = n;
    var r = 1.0;
    loop {
        if ((b & 1) != 0) {
            r *= a;
        }
        b /= 2;
        if (b == 0) {
            break;
        }
        a *= a;
    }
    return r;
}

// Mirrors `RayCaster::shade`: Phong with VTK's GPU default headlight, two-sided, white.
fn shade(rgb: vec3<f32>, gradient: vec3<f32>, to_eye: vec3<f32>) -> vec3<f32> {
    let len = sqrt(gradient.x * gradient.x + gradient.y * gradient.y + gradient.z * gradient.z);
    var diffuse = 0.0;
    var specular = 0.0;
    if (len > 0.0) {
        let ndl = abs((gradient.x * to_eye.x + gradient.y * to_eye.y + gradient.z * to_eye.z) / len);
        // The reflected headlight against the view direction: cos(2θ) = 2 cos²θ - 1.
        let cos_2theta = 2.0 * ndl * ndl - 1.0;
        if (cos_2theta <= 0.0) {
            specular = 0.0;
        } else if (layers[li].specular_power_int >= 0) {
            specular = powi(cos_2theta, layers[li].specular_power_int);
        } else {
            specular = pow(cos_2theta, layers[li].specular_power);
        }
        diffuse = ndl;
    }
    let k = layers[li].ambient + layers[li].diffuse * diffuse;
    let add = layers[li].specular * specular;
    return clamp(k * rgb + vec3<f32>(add), vec3<f32>(0.0), vec3<f32>(1.0));
}

// Mirrors `render::over`: front-to-back compositing behind premultiplied `acc`.
fn over(acc: ptr<function, vec4<f32>>, color: vec3<f32>, alpha: f32) {
    let t = (1.0 - (*acc).w) * alpha;
    *acc = *acc + vec4<f32>(t * color, t);
}

// Mirrors `render::finish_opaque`.
fn finish_opaque(acc: vec4<f32>) -> vec4<f32> {
    if (acc.w >= frame.early_termination_alpha && acc.w < 1.0) {
        let inv = 1.0 / acc.w;
        return min(acc * inv, vec4<f32>(1.0));
    }
    return acc;
}

// Mirrors `render::label_weights`: the distinct labels of a cell's corners with their summed
// trilinear weights, in order of first appearance.
struct LabelWeights {
    ids: array<f32, 8>,
    sums: array<f32, 8>,
    n: u32,
}

fn label_weights(cell: Cell) -> LabelWeights {
    let w = trilinear_weights(cell.frac);
    var lw: LabelWeights;
    lw.n = 0u;
    for (var c = 0u; c < 8u; c++) {
        let v = cell.values[c];
        var found = false;
        for (var i = 0u; i < lw.n; i++) {
            if (lw.ids[i] == v) {
                lw.sums[i] += w[c];
                found = true;
                break;
            }
        }
        if (!found) {
            lw.ids[lw.n] = v;
            lw.sums[lw.n] = w[c];
            lw.n++;
        }
    }
    return lw;
}

// Mirrors `RayCaster::dominant_label`.
fn dominant_label(cell: Cell) -> f32 {
    let lw = label_weights(cell);
    var best = 0u;
    for (var i = 1u; i < lw.n; i++) {
        if (lw.sums[i] > lw.sums[best]) {
            best = i;
        }
    }
    return lw.ids[best];
}

// Mirrors `RayCaster::label_gradient_opacity`: the label's own function, else the property's
// (count 0: none).
fn label_gradient_opacity(id: f32) -> GoFunction {
    // `ScalarLut::label_entry`: below the first entry there is no function at all.
    let x = (id - layers[li].lut_lo) * layers[li].lut_scale;
    if (!(x >= -0.5)) {
        return GoFunction(false, 0u, 0u);
    }
    let index = u32(x + 0.5);
    let base = layers[li].label_go_offset;
    if (base != NO_LABEL_GO) {
        if (f32(index) <= layers[li].lut_last) {
            let e = label_data[base + u32(index)];
            if (e.y > 0u) {
                return GoFunction(true, base + e.x, e.y);
            }
        }
    }
    return property_go();
}

// Whether the empty-space-skipping block holding `p` holds one value only (its range's min and
// max agree): `MinMaxGrid::block_of`, `linear` and `ranges`, as flags in `label_data`.
fn block_is_uniform(p: vec3<f32>) -> bool {
    let nb = layers[li].blocks;
    let b = min(vec3<u32>(max(p, vec3<f32>(0.0))) / BLOCK, nb - vec3<u32>(1u));
    return label_data[layers[li].blocks_offset + (b.z * nb.y + b.y) * nb.x + b.x].x != 0u;
}

// Mirrors `render::LabelSupport`: the distinct labels around a sample with their summed
// B-spline weights and weight gradients.
struct LabelSupport {
    ids: array<f32, 64>,
    weights: array<f32, 64>,
    gradients: array<vec3<f32>, 64>,
    count: u32,
}

// Mirrors `RayCaster::bspline_support`: the labels of the 4x4x4 voxels around `p` (clamped to
// the edge) with their summed cubic B-spline weights and the index-space gradients of those sums.
fn bspline_support(p: vec3<f32>) -> LabelSupport {
    var base: vec3<i32>;
    var w: array<vec4<f32>, 3>;
    var dw: array<vec4<f32>, 3>;
    for (var a = 0u; a < 3u; a++) {
        let x = min(max(p[a], 0.0), layers[li].max_index[a]);
        let f0 = i32(x);
        let f = x - f32(f0);
        base[a] = f0 - 1;
        let g = 1.0 - f;
        w[a] = vec4<f32>(
            g * g * g / 6.0,
            (3.0 * f * f * f - 6.0 * f * f + 4.0) / 6.0,
            (-3.0 * f * f * f + 3.0 * f * f + 3.0 * f + 1.0) / 6.0,
            f * f * f / 6.0,
        );
        dw[a] = vec4<f32>(-g * g / 2.0, (3.0 * f * f - 4.0 * f) / 2.0, (-3.0 * f * f + 2.0 * f + 1.0) / 2.0, f * f / 2.0);
    }
    let last = layers[li].dims - vec3<i32>(1);
    var out: LabelSupport;
    out.count = 0u;
    for (var dk = 0; dk < 4; dk++) {
        let k = clamp(base.z + dk, 0, last.z);
        for (var dj = 0; dj < 4; dj++) {
            let j = clamp(base.y + dj, 0, last.y);
            let wjk = w[1][dj] * w[2][dk];
            let djk_y = dw[1][dj] * w[2][dk];
            let djk_z = w[1][dj] * dw[2][dk];
            for (var di = 0; di < 4; di++) {
                let i = clamp(base.x + di, 0, last.x);
                let label = voxel(vec3<i32>(i, j, k));
                var slot = out.count;
                for (var n = 0u; n < out.count; n++) {
                    if (out.ids[n] == label) {
                        slot = n;
                        break;
                    }
                }
                if (slot == out.count) {
                    out.ids[slot] = label;
                    out.count++;
                }
                out.weights[slot] += w[0][di] * wjk;
                out.gradients[slot] += vec3<f32>(dw[0][di] * wjk, w[0][di] * djk_y, w[0][di] * djk_z);
            }
        }
    }
    return out;
}

// Mirrors `RayCaster::classify_smooth_labels`: each label's indicator reconstructed with the
// cubic B-spline; visible matter where the visible labels' summed indicator passes 1/2 (soft
// edge of ±1/4); the dominant visible label's colour and opacity; shaded with that label's
// indicator gradient. (colour, opacity), opacity 0 when transparent.
fn classify_smooth_labels(p: vec3<f32>, seg: f32, full: bool, to_eye: vec3<f32>) -> vec4<f32> {
    let shade_on = layers[li].shade != 0u;
    let cell = sampler_cell(p);
    let v0 = cell.values[0];
    var uniform_cell = true;
    for (var c = 1u; c < 8u; c++) {
        uniform_cell = uniform_cell && cell.values[c] == v0;
    }
    // Inside a region: the 8 corners agree and so does the whole block, whose range covers the
    // B-spline's support.
    if (uniform_cell && block_is_uniform(p)) {
        let e = lut_lookup(v0);
        if (e.alpha <= 0.0) {
            return vec4<f32>(0.0);
        }
        var a = select(correct_opacity(e.alpha, seg * layers[li].inv_unit), e.alpha_step, full);
        let go = label_gradient_opacity(v0);
        if (go.count > 0u) {
            a *= gradient_opacity_eval(go, 0.0);
        }
        var color = e.rgb;
        if (shade_on) {
            color = shade(e.rgb, vec3<f32>(0.0), to_eye);
        }
        return vec4<f32>(color, max(a, 0.0));
    }
    let support = bspline_support(p);
    var visible_weight = 0.0;
    var has_best = false;
    var b = 0u;
    var e: LutEntry;
    for (var i = 0u; i < support.count; i++) {
        let ei = lut_lookup(support.ids[i]);
        if (ei.alpha > 0.0) {
            visible_weight += support.weights[i];
            if (!has_best || support.weights[i] > support.weights[b]) {
                has_best = true;
                b = i;
                e = ei;
            }
        }
    }
    if (!has_best) {
        return vec4<f32>(0.0);
    }
    let coverage = clamp((visible_weight - 0.5) * 2.0 + 0.5, 0.0, 1.0);
    if (coverage <= 0.0) {
        return vec4<f32>(0.0);
    }
    var alpha = coverage * select(correct_opacity(e.alpha, seg * layers[li].inv_unit), e.alpha_step, full);
    let go = label_gradient_opacity(support.ids[b]);
    var gradient = vec3<f32>(0.0);
    // One label in the whole support: an exactly zero gradient (as the CPU), not rounding noise.
    if ((shade_on || go.count > 0u) && support.count > 1u) {
        gradient = world_gradient(support.gradients[b]);
    }
    if (go.count > 0u) {
        alpha *= gradient_opacity_factor(go, gradient, layers[li].mean_spacing);
    }
    if (alpha <= 0.0) {
        return vec4<f32>(0.0);
    }
    var color = e.rgb;
    if (shade_on) {
        color = shade(e.rgb, gradient, to_eye);
    }
    return vec4<f32>(color, alpha);
}

// Mirrors `RayCaster::classify`: the shaded colour and segment opacity of the sample at `p`
// standing for a segment `seg` long; opacity 0 when it is transparent (`None`).
fn classify(p: vec3<f32>, seg: f32, full: bool, to_eye: vec3<f32>) -> vec4<f32> {
    if (layers[li].interpolation == INTERPOLATION_SMOOTH_LABELS) {
        return classify_smooth_labels(p, seg, full, to_eye);
    }
    let shade_on = layers[li].shade != 0u;
    let has_go = layers[li].go_count > 0u;
    let linear = layers[li].interpolation == INTERPOLATION_LINEAR;
    // Nearest sampling reads one voxel: both orders are the same (`RayCaster::composite`).
    let classify_first = linear && layers[li].classify_first != 0u;
    let needs_gradient = shade_on || has_go;
    var rgb: vec3<f32>;
    var alpha: f32;
    var cell: Cell;
    // The opacity gradient (index space) of classify-first shading, when there is one.
    var has_opacity_gradient = false;
    var opacity_gradient = vec3<f32>(0.0);
    if (linear) {
        cell = sampler_cell(p);
        let v0 = cell.values[0];
        var uniform_cell = true;
        for (var c = 1u; c < 8u; c++) {
            uniform_cell = uniform_cell && cell.values[c] == v0;
        }
        if (classify_first && uniform_cell) {
            // All 8 corners classify alike: one lookup, and the opacity gradient is zero.
            let e = lut_lookup(v0);
            if (e.alpha <= 0.0) {
                return vec4<f32>(0.0);
            }
            alpha = select(correct_opacity(e.alpha, seg * layers[li].inv_unit), e.alpha_step, full);
            rgb = e.rgb;
            has_opacity_gradient = shade_on;
        } else if (classify_first) {
            let w = trilinear_weights(cell.frac);
            var alphas: array<f32, 8>;
            var a_sum = 0.0;
            var c_sum = vec3<f32>(0.0);
            for (var c = 0u; c < 8u; c++) {
                let e = lut_lookup(cell.values[c]);
                alphas[c] = e.alpha;
                let wa = w[c] * e.alpha;
                a_sum += wa;
                c_sum += wa * e.rgb;
            }
            if (a_sum <= 0.0) {
                return vec4<f32>(0.0);
            }
            let inv = 1.0 / a_sum;
            alpha = correct_opacity(min(a_sum, 1.0), seg * layers[li].inv_unit);
            rgb = c_sum * inv;
            // Label fields shade on the surface of the classified opacity.
            if (shade_on) {
                has_opacity_gradient = true;
                opacity_gradient = trilinear_gradient(alphas, cell.frac);
            }
        } else {
            let v = trilinear_blend(cell.values, cell.frac);
            let e = lut_lookup_step(v);
            if (e.w <= 0.0) {
                return vec4<f32>(0.0);
            }
            alpha = select(correct_opacity(lut_lookup_alpha(v), seg * layers[li].inv_unit), e.w, full);
            rgb = e.xyz;
        }
    } else {
        let e = lut_lookup(sampler_nearest(p));
        if (e.alpha <= 0.0) {
            return vec4<f32>(0.0);
        }
        alpha = select(correct_opacity(e.alpha, seg * layers[li].inv_unit), e.alpha_step, full);
        rgb = e.rgb;
    }
    var scalar_grad = vec3<f32>(0.0);
    if (needs_gradient) {
        var g: vec3<f32>;
        if (linear) {
            g = cell_gradient(cell);
        } else {
            g = voxel_gradient(nearest_index(p));
        }
        scalar_grad = world_gradient(g);
    }
    if (has_go) {
        alpha *= gradient_opacity_factor(property_go(), scalar_grad, layers[li].gradient_magnitude_scale);
    }
    if (alpha <= 0.0) {
        return vec4<f32>(0.0);
    }
    var color = rgb;
    if (shade_on) {
        var g = scalar_grad;
        if (has_opacity_gradient) {
            g = world_gradient(opacity_gradient);
        }
        color = shade(rgb, g, to_eye);
    }
    return vec4<f32>(color, alpha);
}

// Mirrors `RayCaster::composite_step`; false once the ray is opaque.
fn composite_step(p: vec3<f32>, seg: f32, full: bool, to_eye: vec3<f32>, acc: ptr<function, vec4<f32>>) -> bool {
    let c = classify(p, seg, full, to_eye);
    if (c.w <= 0.0) {
        return true;
    }
    over(acc, c.xyz, c.w);
    return (*acc).w < frame.early_termination_alpha;
}

// Mirrors `RayCaster::composite` / `composite_with`.
fn composite(span: Span, to_eye: vec3<f32>) -> vec4<f32> {
    var acc = vec4<f32>(0.0);
    let g = sample_grid(span);
    let last = last_sample(g);
    for (var k = g.k0; k <= last; k++) {
        let s = grid_sample(g, k);
        if (!composite_step(s.p, s.seg, s.full, to_eye, &acc)) {
            break;
        }
    }
    return finish_opaque(acc);
}

// An optional pixel (`Option<[f32; 4]>`).
struct MaybePixel {
    some: bool,
    rgba: vec4<f32>,
}

// Mirrors `RayCaster::extreme`: MIP (`maximum`) or MinIP, classified once with the uncorrected
// opacity; the pixel is (c·a, a), none when `mask` hides every sample.
fn extreme(span: Span, maximum: bool, mask: MaskRay) -> MaybePixel {
    var best = select(BIG, -BIG, maximum);
    var any_sample = false;
    let linear = layers[li].interpolation == INTERPOLATION_LINEAR;
    let g = sample_grid(span);
    let last = last_sample(g);
    for (var k = g.k0; k <= last; k++) {
        let smp = grid_sample(g, k);
        if (mask_hidden(mask, smp.t)) {
            continue;
        }
        let p = smp.p;
        var s: f32;
        if (linear) {
            // The interpolant lies between the cell's corner values: when none of them can
            // beat the running extreme, the blend is not needed.
            let cell = sampler_cell(p);
            var beats = false;
            for (var c = 0u; c < 8u; c++) {
                let v = cell.values[c];
                beats = beats || select((v < best), (v > best), maximum);
            }
            if (!beats) {
                continue;
            }
            s = trilinear_blend(cell.values, cell.frac);
        } else {
            s = scalar(p);
        }
        best = select(min(best, s), max(best, s), maximum);
        any_sample = true;
        // Past the saturation value the classified pixel cannot change any more.
        if (maximum && !(best < layers[li].saturation_hi)) {
            break;
        }
        if (!maximum && !(best > layers[li].saturation_lo)) {
            break;
        }
    }
    if (!any_sample) {
        // Every sample was masked out.
        return MaybePixel(false, vec4<f32>(0.0));
    }
    let e = lut_lookup(best);
    return MaybePixel(true, vec4<f32>(e.rgb * e.alpha, e.alpha));
}

// Mirrors `RayCaster::accumulate_parts`: the sum behind `accumulate` and the number of samples
// it took, leaving out those `mask` hides.
struct Accumulated {
    sum: f32,
    count: u32,
}

fn accumulate_parts(span: Span, additive: bool, mask: MaskRay) -> Accumulated {
    var sum = 0.0;
    var count = 0u;
    let g = sample_grid(span);
    let last = last_sample(g);
    for (var k = g.k0; k <= last; k++) {
        let smp = grid_sample(g, k);
        if (mask_hidden(mask, smp.t)) {
            continue;
        }
        let s = scalar(smp.p);
        let e = lut_lookup(s);
        let s_n = (s - layers[li].data_lo) * layers[li].inv_data_span;
        if (additive) {
            sum += e.alpha * smp.seg * layers[li].inv_unit * s_n;
        } else {
            sum += e.alpha * s_n;
        }
        count++;
    }
    return Accumulated(sum, count);
}

// The grey pixel of the average and additive modes (`RayCaster::accumulate`).
fn accumulated_pixel(a: Accumulated, additive: bool) -> vec4<f32> {
    var v = a.sum;
    if (!additive) {
        v = a.sum / f32(max(a.count, 1u));
    }
    v = clamp(v, 0.0, 1.0);
    return vec4<f32>(v, v, v, 1.0);
}

// Mirrors `RayCaster::accumulate`: VTK's GPU average and additive modes.
fn accumulate(span: Span, additive: bool) -> vec4<f32> {
    return accumulated_pixel(accumulate_parts(span, additive, no_mask()), additive);
}

// One isosurface hit: its depth, colour and (uncorrected) opacity.
struct IsoHit {
    found: bool,
    t: f32,
    rgb: vec3<f32>,
    alpha: f32,
}

// Mirrors the `visit` closure of `RayCaster::iso_hits` (its state, the previous sample, is the
// caller's): the iso value crossed between (s_prev, t_prev) and (s, t) nearest to the previous
// sample, located by linear interpolation, coloured from the tables at the iso value and shaded
// with the gradient at the hit. None when nothing is crossed, the value is transparent, or
// `mask` hides the hit.
fn iso_crossing(span: Span, s_prev: f32, t_prev: f32, s: f32, t: f32, to_eye: vec3<f32>, mask: MaskRay) -> IsoHit {
    var hit: IsoHit;
    hit.found = false;
    // The crossed iso value nearest to the previous sample along the ray (values sorted).
    var crossed = false;
    var v = 0.0;
    if (s > s_prev) {
        for (var n = 0u; n < layers[li].iso_count; n++) {
            let c = aux[layers[li].iso_offset + n].x;
            if (s_prev < c && c <= s) {
                v = c;
                crossed = true;
                break;
            }
        }
    } else if (s < s_prev) {
        for (var n = i32(layers[li].iso_count) - 1; n >= 0; n--) {
            let c = aux[layers[li].iso_offset + u32(n)].x;
            if (s <= c && c < s_prev) {
                v = c;
                crossed = true;
                break;
            }
        }
    }
    if (!crossed) {
        return hit;
    }
    let frac = (v - s_prev) / (s - s_prev);
    let t_hit = t_prev + frac * (t - t_prev);
    let e = lut_lookup(v);
    if (e.alpha > 0.0 && !mask_hidden(mask, t_hit)) {
        var color = e.rgb;
        if (layers[li].shade != 0u) {
            color = shade(e.rgb, scalar_gradient(span.oi + t_hit * span.di), to_eye);
        }
        hit = IsoHit(true, t_hit, color, e.alpha);
    }
    return hit;
}

// Mirrors `RayCaster::isosurface` (through `RayCaster::iso_hits`): the interval's ends count as
// samples too, so a surface between the entry (or a cut) and the first grid sample is not lost.
fn isosurface(span: Span, to_eye: vec3<f32>) -> vec4<f32> {
    var acc = vec4<f32>(0.0);
    var s_prev = scalar(span.oi + span.ta * span.di);
    var t_prev = span.ta;
    let g = sample_grid(span);
    let last = last_sample(g);
    var open = true;
    for (var k = g.k0; k <= last; k++) {
        let smp = grid_sample(g, k);
        let s = scalar(smp.p);
        let hit = iso_crossing(span, s_prev, t_prev, s, smp.t, to_eye, no_mask());
        s_prev = s;
        t_prev = smp.t;
        if (hit.found) {
            over(&acc, hit.rgb, hit.alpha);
            open = acc.w < frame.early_termination_alpha;
            if (!open) {
                break;
            }
        }
    }
    if (open) {
        let hit = iso_crossing(span, s_prev, t_prev, scalar(span.oi + span.tb * span.di), span.tb, to_eye, no_mask());
        if (hit.found) {
            over(&acc, hit.rgb, hit.alpha);
        }
    }
    return finish_opaque(acc);
}

// Mirrors `RayCaster::render_pixel` for the current layer.
fn render_layer(ndc: vec2<f32>, dir: vec3<f32>) -> vec4<f32> {
    let span = clip_ray(ndc, dir);
    if (span.tb < span.ta) {
        return vec4<f32>(0.0);
    }
    let to_eye = -dir;
    switch (layers[li].blend) {
        case BLEND_COMPOSITE: {
            return composite(span, to_eye);
        }
        case BLEND_MAXIMUM: {
            return extreme(span, true, no_mask()).rgba;
        }
        case BLEND_MINIMUM: {
            return extreme(span, false, no_mask()).rgba;
        }
        case BLEND_AVERAGE: {
            return accumulate(span, false);
        }
        case BLEND_ADDITIVE: {
            return accumulate(span, true);
        }
        case BLEND_ISOSURFACE: {
            return isosurface(span, to_eye);
        }
        default: {
            return vec4<f32>(0.0);
        }
    }
}

// Mirrors `RayGenerator::ray`: the world direction of the ray through the centre of pixel
// (x, y), and the pixel's ndc (parallel rays start at `origin_index + ndc · (right, up)`).
fn ray_direction(ndc: vec2<f32>) -> vec3<f32> {
    if (frame.parallel != 0u) {
        return frame.forward;
    }
    let offset = ndc.x * frame.half_w * frame.right + ndc.y * frame.half_h * frame.up;
    let d = frame.forward + offset;
    return d * (1.0 / sqrt(d.x * d.x + d.y * d.y + d.z * d.z));
}

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= frame.width || gid.y >= frame.height) {
        return;
    }
    let ndc = vec2<f32>(
        (f32(gid.x) + 0.5) / f32(frame.width) * 2.0 - 1.0,
        1.0 - (f32(gid.y) + 0.5) / f32(frame.height) * 2.0,
    );
    let dir = ray_direction(ndc);
    // One volume per image for now; a scene composites its layers here.
    var color = vec4<f32>(0.0);
    if (frame.layer_count > 0u) {
        li = 0u;
        color = render_layer(ndc, dir);
    }
    out_rgba[gid.y * frame.width + gid.x] = color;
}
