// The lighting rays of `lighting="shadows"` and `"ao"`: every drawn layer's extinction, the
// shadow rays' transmittance towards a light and local ambient occlusion. The port of
// voxray-core's `lightrays` (`LayerField`, `LitContext`); the host side (the records, every
// parameter taken from the core's `LitContext`) is lightrays.rs.
//
// Extinction comes from a layer's scalar opacity alone: `σ = -ln(1 - α) / u` at the sample's
// interpolated scalar (nearest for nearest interpolation and label tables). Crop boxes and
// clipping planes remove what they cut away; masks and gradient opacity cast no shadow. Points
// are in world space, as on the CPU (which works in f64; here f32): a layer's point `q` maps to
// its index space with the full affine `LitLayer.index_from_world`. Each function that reads a
// layer sets `li` to it and restores it, so the sampling and table functions read that layer.

// Keep in sync with `lightrays::LitLight`: a directional light's unit vector towards the light
// (`-direction / |direction|`, from the host in f64) or a point light's position.
struct LitLight {
    vector_world: vec3<f32>,
    kind: u32,
    color: vec3<f32>,
    intensity: f32,
}

// Keep in sync with `lightrays::LitLayer`: rows of a layer's affine maps (w: the translation).
struct LitLayer {
    world_from_index_0: vec4<f32>,
    world_from_index_1: vec4<f32>,
    world_from_index_2: vec4<f32>,
    index_from_world_0: vec4<f32>,
    index_from_world_1: vec4<f32>,
    index_from_world_2: vec4<f32>,
}

// Keep in sync with `lightrays::LitFrame`.
struct LitFrame {
    // LIT_*; the lights (shadows), the layers whose extinction counts (`fields`), whether the
    // shadows keep the ambient term.
    mode: u32,
    light_count: u32,
    field_count: u32,
    ambient: u32,
    // `LitContext::shadow_step`, `reach`, `-ln(MIN_TRANSMITTANCE)`, and the AO's step along a
    // direction (`radius / steps`).
    shadow_step: f32,
    reach: f32,
    min_tau: f32,
    ao_step: f32,
    ao_count: u32,
    ao_steps: u32,
    ao_strength: f32,
    // `LitContext::last_shadow_sample` of a ray that goes the whole reach.
    reach_samples: u32,
    // The camera's position: clipping planes are stored against it (`aux`, prepare.rs).
    eye_world: vec3<f32>,
    _pad_0: u32,
    fields: array<vec4<u32>, 2>,
    lights: array<LitLight, MAX_LIGHTS>,
    layers: array<LitLayer, MAX_LAYERS>,
    // The view samples of this pass (`lightrays::ViewPasses`): a composite ray marches its
    // samples `pass_first .. pass_first + pass_samples` (counted from its first), resuming from
    // the pixel the pass before left, so that on a software adapter one invocation's loops stay
    // within llvmpipe's loop limiter (about 65535 iterations in all, which otherwise ends the
    // march early). `pass_samples` is 0xffffffff for one pass over the whole ray.
    pass_first: u32,
    pass_samples: u32,
    _pad_1: vec2<u32>,
}

@group(0) @binding(30) var<storage, read> lit: LitFrame;
// The AO's unit directions (`LitContext::ao_directions`, w unused).
@group(0) @binding(31) var<storage, read> lit_directions: array<vec4<f32>>;

// `lightrays::MAX_LIGHTS`: lights the record holds.
const MAX_LIGHTS: u32 = 8u;
// `lightrays::LIT_*`: the frame's lighting rays.
const LIT_NONE: u32 = 0u;
const LIT_SHADOWS: u32 = 1u;
const LIT_AO: u32 = 2u;
// `lightrays::LIT_LIGHT_*`: `LitLight.kind`.
const LIT_LIGHT_DIRECTIONAL: u32 = 0u;
const LIT_LIGHT_POINT: u32 = 1u;

// `math::transform_point` with the rows `r0..r2` of an affine map.
fn lit_transform(r0: vec4<f32>, r1: vec4<f32>, r2: vec4<f32>, p: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(dot(r0.xyz, p) + r0.w, dot(r1.xyz, p) + r1.w, dot(r2.xyz, p) + r2.w);
}

// Mirrors `LayerField::inside` for the current layer: `pi` in its point bounds and crop box, the
// world point `q` on the kept side of every clipping plane.
fn lit_inside(pi: vec3<f32>, q: vec3<f32>) -> bool {
    if (any(pi < vec3<f32>(0.0)) || any(pi > layers[li].max_index)) {
        return false;
    }
    if (layers[li].has_crop != 0u && (any(pi < layers[li].crop_lo) || any(pi > layers[li].crop_hi))) {
        return false;
    }
    for (var c = 0u; c < layers[li].clip_count; c++) {
        // (normal, n·(eye - origin)): n·(q - origin) = n·(q - eye) + n·(eye - origin).
        let plane = aux[layers[li].clip_offset + 2u * c];
        if (dot(plane.xyz, q - lit.eye_world) + plane.w < 0.0) {
            return false;
        }
    }
    return true;
}

// Mirrors `LayerField::extinction` of layer `n` at the world point `q` (BIG for an opaque
// sample, the CPU's infinity).
fn layer_extinction(n: u32, q: vec3<f32>) -> f32 {
    let here = li;
    li = n;
    let m = lit.layers[n];
    let pi = lit_transform(m.index_from_world_0, m.index_from_world_1, m.index_from_world_2, q);
    var e = 0.0;
    if (lit_inside(pi, q)) {
        var v: f32;
        if (layers[li].interpolation == INTERPOLATION_NEAREST || layers[li].lut_labels != 0u) {
            v = sampler_nearest(pi);
        } else {
            v = sampler_trilinear(pi);
        }
        let a = lut_lookup_alpha(v);
        if (a >= 1.0) {
            e = BIG;
        } else if (a > 0.0) {
            e = -log(1.0 - a) * layers[li].inv_unit;
        }
    }
    li = here;
    return e;
}

// Mirrors `LitContext::extinction`: the summed extinction of every drawn layer at `q`.
fn lit_extinction(q: vec3<f32>) -> f32 {
    var sum = 0.0;
    for (var f = 0u; f < lit.field_count; f++) {
        let e = layer_extinction(lit.fields[f / 4u][f % 4u], q);
        if (e >= BIG) {
            return BIG;
        }
        sum += e;
    }
    return sum;
}

// Mirrors `LayerField::empty_for` of layer `n`: from `q` along the unit `dir`, the world distance
// over which the layer is certainly transparent (BIG once the ray has left its box for good). The
// blocks are the layer's skip grid when it has transparent-block flags (`SKIP_TRANSPARENT`, the
// fine grid the CPU walks); without them every block counts as drawn, which samples more but
// finds the same sum (a skipped sample adds nothing).
fn layer_empty_for(n: u32, q: vec3<f32>, dir: vec3<f32>) -> f32 {
    let here = li;
    li = n;
    let m = lit.layers[n];
    let pi = lit_transform(m.index_from_world_0, m.index_from_world_1, m.index_from_world_2, q);
    let di = vec3<f32>(dot(m.index_from_world_0.xyz, dir), dot(m.index_from_world_1.xyz, dir), dot(m.index_from_world_2.xyz, dir));
    var out = 0.0;
    let s = slab(pi, di, vec3<f32>(0.0), layers[li].max_index);
    if (s.z == 0.0) {
        out = BIG;
    } else if (s.x > 0.0) {
        out = s.x;
    } else if (layers[li].skip_mode == SKIP_TRANSPARENT) {
        let b = skip_block_of(pi);
        if (skip_entry(b) == 0u) {
            // Transparent block: to its far face along the ray.
            let size = f32(layers[li].skip_block);
            var exit = BIG;
            for (var a = 0u; a < 3u; a++) {
                if (di[a] != 0.0) {
                    let face = select(f32(b[a]) * size, f32(b[a] + 1u) * size, di[a] > 0.0);
                    exit = min(exit, (face - pi[a]) / di[a]);
                }
            }
            out = max(exit, 0.0);
        }
    }
    li = here;
    return out;
}

// Mirrors `LitContext::transmittance` (`ao` false) and one direction of `LitContext::occlusion`
// (`ao` true), one march for both so that a module holds one copy of the sampling (lavapipe
// inlines every call):
// - a shadow ray from the world point `p` towards a light along the unit `dir`, at most
//   `distance` away (BIG: a directional light): `exp(-Σ_j σ(p + j Δ dir) Δ)` over `j = 1..=last`,
//   passing over runs every layer leaves transparent, 0 below MIN_TRANSMITTANCE;
// - an AO direction: `exp(-Σ_s σ(p + (s + ½) h dir) h)` over the `steps` samples of the radius.
fn lit_march(p: vec3<f32>, dir: vec3<f32>, ao: bool, distance: f32) -> f32 {
    var step = lit.shadow_step;
    var offset = 0.0;
    var last = i32(lit.reach_samples);
    if (ao) {
        // Sample j = s + 1 sits at (j - ½) h.
        step = lit.ao_step;
        offset = -0.5;
        last = i32(lit.ao_steps);
    } else if (distance < lit.reach) {
        // `last_shadow_sample` (whose 1e-9 is below an f32's resolution here).
        last = i32(floor(distance / step));
    }
    var tau = 0.0;
    var j = 1;
    loop {
        if (j > last) {
            break;
        }
        let t = (f32(j) + offset) * step;
        let q = p + t * dir;
        if (!ao) {
            var empty = BIG;
            for (var f = 0u; f < lit.field_count; f++) {
                empty = min(empty, layer_empty_for(lit.fields[f / 4u][f % 4u], q, dir));
            }
            if (empty > 0.0) {
                if (empty >= BIG) {
                    break;
                }
                // The next sample past the empty run.
                j = max(i32(ceil((t + empty) / step)), j + 1);
                continue;
            }
        }
        let e = lit_extinction(q);
        if (e >= BIG) {
            // An opaque sample: the CPU's infinite optical depth.
            return 0.0;
        }
        tau += e * step;
        if (!ao && tau > lit.min_tau) {
            return 0.0;
        }
        j += 1;
    }
    return exp(-tau);
}
