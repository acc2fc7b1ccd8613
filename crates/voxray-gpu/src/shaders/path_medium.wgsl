// The participating medium: extinction and albedo per layer from its table, the majorant walk
// through the skip blocks, and the merged walk of every layer along one ray. The port of
// voxray-core's `path::medium` and of `path::Tracker` (in `path/mod.rs`). The caster's
// `Layer` record of layer `li` gives the table, the placement and the crop (`sample.wgsl`,
// `transfer.wgsl` sample and look up through it); `path_layers[li]` the rest.

// `medium::MAX_OPACITY`.
const MAX_OPACITY: f32 = 0.9999;

// Mirrors `medium::extinction`.
fn extinction(a: f32, inv_unit: f32) -> f32 {
    if (a <= 0.0) {
        return 0.0;
    }
    return -log(1.0 - min(a, MAX_OPACITY)) * inv_unit;
}

// Mirrors `medium::Point`.
struct MediumPoint {
    sigma: f32,
    albedo: vec3<f32>,
}

// Mirrors `LayerField::entry`.
fn medium_entry(v: f32) -> MediumPoint {
    let e = lut_lookup(v);
    return MediumPoint(extinction(e.alpha, layers[li].inv_unit), e.rgb);
}

// Mirrors `LayerField::kept`: the crop box and the clip planes (aux: (normal, n·origin)).
fn medium_kept(p: vec3<f32>, world: vec3<f32>) -> bool {
    if (layers[li].has_crop != 0u && (any(p < layers[li].crop_lo) || any(p > layers[li].crop_hi))) {
        return false;
    }
    for (var i = 0u; i < layers[li].clip_count; i++) {
        let plane = aux[layers[li].clip_offset + i];
        if (dot(plane.xyz, world) - plane.w < 0.0) {
            return false;
        }
    }
    return true;
}

// Mirrors `LayerField::at` (`Field::at`) for layer `li`.
fn medium_at(p: vec3<f32>, world: vec3<f32>) -> MediumPoint {
    if (!medium_kept(p, world)) {
        return MediumPoint(0.0, vec3<f32>(0.0));
    }
    if (path_layers[li].nearest != 0u) {
        return medium_entry(sampler_nearest(p));
    }
    if (path_layers[li].labels == 0u) {
        return medium_entry(sampler_trilinear(p));
    }
    // Labels: the trilinear mix of the corner labels' media.
    let lw = label_weights(sampler_cell(p));
    var out = MediumPoint(0.0, vec3<f32>(0.0));
    for (var l = 0u; l < lw.n; l++) {
        let m = medium_entry(lw.ids[l]);
        let s = lw.sums[l] * m.sigma;
        out.sigma += s;
        out.albedo += s * m.albedo;
    }
    if (out.sigma > 0.0) {
        out.albedo = out.albedo / out.sigma;
    }
    return out;
}

// Mirrors `LayerField::opacity_gradient`: the world-space gradient of the opacity field of layer
// `li` (xyz) and its change per mean voxel spacing (w).
fn medium_opacity_gradient(p: vec3<f32>) -> vec4<f32> {
    let cell = sampler_cell(p);
    var alphas: array<f32, 8>;
    for (var c = 0u; c < 8u; c++) {
        alphas[c] = lut_lookup_alpha(cell.values[c]);
    }
    let g = trilinear_gradient(alphas, cell.frac);
    let world = vec3<f32>(dot(layers[li].world_grad_0.xyz, g), dot(layers[li].world_grad_1.xyz, g), dot(layers[li].world_grad_2.xyz, g));
    return vec4<f32>(world, length(world) * layers[li].mean_spacing);
}

// Mirrors `medium::Walk` (with its `LayerRay`): a layer's ray in index space and its DDA
// through the majorant blocks (`t` in world units).
struct Walk {
    origin: vec3<f32>,
    dir: vec3<f32>,
    t0: f32,
    t1: f32,
    cell: vec3<i32>,
    step: vec3<i32>,
    t_max: vec3<f32>,
    t_delta: vec3<f32>,
    sigma: f32,
    t_next: f32,
    inside: bool,
    done: bool,
    layer: u32,
}

// Mirrors `LayerField::ray` and `math::slab`: the layer's ray for the world ray, clipped to its
// point box; `t1 < t0` when it misses. The index-space transform is the rows of the layer's
// `index_from_world` (xyz the linear part, w the translation).
fn walk_ray(l: u32, origin: vec3<f32>, dir: vec3<f32>) -> Walk {
    var w: Walk;
    let r0 = layers[l].index_from_world_0;
    let r1 = layers[l].index_from_world_1;
    let r2 = layers[l].index_from_world_2;
    w.origin = vec3<f32>(dot(r0.xyz, origin) + r0.w, dot(r1.xyz, origin) + r1.w, dot(r2.xyz, origin) + r2.w);
    w.dir = vec3<f32>(dot(r0.xyz, dir), dot(r1.xyz, dir), dot(r2.xyz, dir));
    w.layer = l;
    var t0 = -BIG;
    var t1 = BIG;
    let hi = layers[l].max_index;
    for (var a = 0u; a < 3u; a++) {
        if (abs(w.dir[a]) < 1e-30) {
            if (w.origin[a] < -1e-6 || w.origin[a] > hi[a] + 1e-6) {
                t1 = -BIG;
            }
            continue;
        }
        let inv = 1.0 / w.dir[a];
        let ta = (0.0 - w.origin[a]) * inv;
        let tb = (hi[a] - w.origin[a]) * inv;
        t0 = max(t0, min(ta, tb));
        t1 = min(t1, max(ta, tb));
    }
    w.t0 = max(t0, 0.0);
    w.t1 = t1;
    return w;
}

// Mirrors `Walk::read`.
fn walk_read(w: ptr<function, Walk>) {
    let pl = path_layers[(*w).layer];
    let c = vec3<u32>((*w).cell);
    (*w).sigma = path_majorants[pl.majorant_offset + c.x + pl.blocks.x * (c.y + pl.blocks.y * c.z)];
    (*w).t_next = min(min(min((*w).t_max.x, (*w).t_max.y), (*w).t_max.z), (*w).t1);
}

// Mirrors `Walk::locate`.
fn walk_locate(w: ptr<function, Walk>, t: f32) {
    (*w).inside = true;
    let pl = path_layers[(*w).layer];
    let b = f32(pl.block);
    for (var a = 0u; a < 3u; a++) {
        let p = (*w).origin[a] + t * (*w).dir[a];
        let c = clamp(i32(floor(p / b)), 0, i32(pl.blocks[a]) - 1);
        (*w).cell[a] = c;
        let d = (*w).dir[a];
        if (d > 0.0) {
            (*w).step[a] = 1;
            (*w).t_max[a] = (f32(c + 1) * b - (*w).origin[a]) / d;
            (*w).t_delta[a] = b / d;
        } else if (d < 0.0) {
            (*w).step[a] = -1;
            (*w).t_max[a] = (f32(c) * b - (*w).origin[a]) / d;
            (*w).t_delta[a] = -b / d;
        } else {
            (*w).step[a] = 0;
            (*w).t_max[a] = BIG;
            (*w).t_delta[a] = BIG;
        }
    }
    walk_read(w);
}

// Mirrors `Walk::finish`.
fn walk_finish(w: ptr<function, Walk>) {
    (*w).done = true;
    (*w).sigma = 0.0;
    (*w).t_next = BIG;
}

// Mirrors `Walk::new` from `t_start` = 0.
fn walk_start(w: ptr<function, Walk>) {
    (*w).sigma = 0.0;
    (*w).t_next = BIG;
    (*w).inside = false;
    (*w).done = false;
    (*w).t_max = vec3<f32>(BIG);
    (*w).t_delta = vec3<f32>(BIG);
    (*w).step = vec3<i32>(0);
    (*w).cell = vec3<i32>(0);
    if (0.0 >= (*w).t1) {
        (*w).done = true;
    } else if (0.0 < (*w).t0) {
        (*w).t_next = (*w).t0;
    } else {
        walk_locate(w, 0.0);
    }
}

// Mirrors `Walk::advance`.
fn walk_advance(w: ptr<function, Walk>) {
    if ((*w).done) {
        return;
    }
    if (!(*w).inside) {
        walk_locate(w, (*w).t_next);
        return;
    }
    if ((*w).t_next >= (*w).t1) {
        walk_finish(w);
        return;
    }
    let tm = (*w).t_max;
    var a = 2u;
    if (tm.x <= tm.y && tm.x <= tm.z) {
        a = 0u;
    } else if (tm.y <= tm.z) {
        a = 1u;
    }
    (*w).cell[a] += (*w).step[a];
    (*w).t_max[a] += (*w).t_delta[a];
    let pl = path_layers[(*w).layer];
    if ((*w).cell[a] < 0 || (*w).cell[a] >= i32(pl.blocks[a])) {
        walk_finish(w);
        return;
    }
    walk_read(w);
}

// `path::Tracker`: the walks of the layers the ray meets, and the distance reached.
var<private> walks: array<Walk, MAX_PATH_LAYERS>;
var<private> walk_count: u32;
var<private> tracker_t: f32;

// Mirrors `Tracker::new`.
fn tracker_new(origin: vec3<f32>, dir: vec3<f32>) {
    walk_count = 0u;
    tracker_t = 0.0;
    for (var l = 0u; l < path_frame.layer_count; l++) {
        var w = walk_ray(l, origin, dir);
        if (w.t0 < w.t1) {
            walk_start(&w);
            walks[walk_count] = w;
            walk_count++;
        }
    }
}

// Mirrors `Tracker::next_collision`: the next tentative collision before `t_end`, as
// (found, t, majorant there).
struct Collision {
    found: bool,
    t: f32,
    majorant: f32,
}

fn tracker_next_collision(t_end: f32) -> Collision {
    var tau = -log(1.0 - rng_uniform());
    loop {
        var sigma = 0.0;
        var t_next = BIG;
        for (var i = 0u; i < walk_count; i++) {
            sigma += walks[i].sigma;
            t_next = min(t_next, walks[i].t_next);
        }
        let end = min(t_next, t_end);
        if (end >= BIG && sigma == 0.0) {
            return Collision(false, 0.0, 0.0);
        }
        if (sigma > 0.0 && sigma * (end - tracker_t) > tau) {
            tracker_t += tau / sigma;
            return Collision(true, tracker_t, sigma);
        }
        tau -= sigma * (end - tracker_t);
        if (t_next >= t_end) {
            return Collision(false, 0.0, 0.0);
        }
        tracker_t = t_next;
        for (var i = 0u; i < walk_count; i++) {
            if (walks[i].t_next <= t_next) {
                var w = walks[i];
                walk_advance(&w);
                walks[i] = w;
            }
        }
    }
    return Collision(false, 0.0, 0.0);
}

// The layer a real collision scatters in (`Tracker::medium`'s pick): its index, index point and
// medium; `layer` is MAX_PATH_LAYERS for none.
struct Picked {
    total: f32,
    layer: u32,
    p: vec3<f32>,
    point: MediumPoint,
}

// Mirrors `Tracker::medium`: the summed extinction at `t` (world point `world`) and the layer
// picked by `u` in proportion to each layer's σ_t.
fn tracker_medium(t: f32, world: vec3<f32>, u: f32) -> Picked {
    var sigmas: array<f32, MAX_PATH_LAYERS>;
    var albedos: array<vec3<f32>, MAX_PATH_LAYERS>;
    var points: array<vec3<f32>, MAX_PATH_LAYERS>;
    var layer_of: array<u32, MAX_PATH_LAYERS>;
    var n = 0u;
    var total = 0.0;
    for (var i = 0u; i < walk_count; i++) {
        let w = walks[i];
        if (t < w.t0 || t > w.t1) {
            continue;
        }
        let p = w.origin + t * w.dir;
        li = w.layer;
        let m = medium_at(p, world);
        if (m.sigma > 0.0) {
            total += m.sigma;
            sigmas[n] = m.sigma;
            albedos[n] = m.albedo;
            points[n] = p;
            layer_of[n] = w.layer;
            n++;
        }
    }
    var picked = Picked(total, MAX_PATH_LAYERS, vec3<f32>(0.0), MediumPoint(0.0, vec3<f32>(0.0)));
    var remaining = u * total;
    for (var k = 0u; k < n; k++) {
        picked.layer = layer_of[k];
        picked.p = points[k];
        picked.point = MediumPoint(sigmas[k], albedos[k]);
        remaining -= sigmas[k];
        if (remaining < 0.0) {
            break;
        }
    }
    return picked;
}
