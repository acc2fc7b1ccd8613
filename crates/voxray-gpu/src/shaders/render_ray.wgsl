// Ray geometry: the world direction through a pixel, where a ray meets a layer's box, and the
// drawn interval after cropping and clipping planes. The port of voxray-core's `render::ray`
// (`Span`, `Entry`, `slab`, `RayCaster::entry`/`span_from`/`clip_ray`) and `RayGenerator::ray`.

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
