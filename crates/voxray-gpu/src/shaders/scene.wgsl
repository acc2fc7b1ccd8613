// Scenes of several volumes: the port of `scene::SceneCaster`. Joined after the single-volume
// files, with the voxel_scene.wgsl prelude (see shaders.rs). Every layer keeps its own record
// (`layers[l]`), its own texture and table; all share one sample grid along a ray,
// `t_k = anchor + k·Δ`, anchored where the ray first enters any visible layer's box.
//
// The CPU walks each composite layer's runs of non-skippable samples; without empty-space
// skipping here every sample of a layer's interval is visited instead, which gives the same
// image (a skipped sample is transparent, and transparent samples take no part in the overlap
// rules). Isosurface layers yield their hits lazily, in depth order, instead of collecting and
// sorting them first: the merge below takes the nearest pending hit (the earlier layer on a tie),
// which is the CPU's stable sort.

// `Frame::scene_mode` values (`gpu_data::SCENE_*`).
const SCENE_DEPTH: u32 = 0u;
const SCENE_MAXIMUM: u32 = 1u;
const SCENE_MINIMUM: u32 = 2u;
const SCENE_AVERAGE: u32 = 3u;
const SCENE_ADDITIVE: u32 = 4u;
// `Frame::overlap` values (`scene::Overlap`).
const OVERLAP_MIX: u32 = 0u;
// `Layer::mask_layer` of an unmasked layer.
const NO_MASK: u32 = 0xffffffffu;

// The layers a ray meets, in layer order: their spans and masks.
var<private> span_count: u32;
var<private> span_layer: array<u32, MAX_LAYERS>;
var<private> spans: array<Span, MAX_LAYERS>;
var<private> masks: array<MaskRay, MAX_LAYERS>;

// One composite layer's samples along the ray (`scene::Track`, without runs).
struct Track {
    span: u32,
    grid: SampleGrid,
    last: i32,
}

var<private> track_count: u32;
var<private> tracks: array<Track, MAX_LAYERS>;

// One isosurface layer's hits, produced one at a time (`RayCaster::iso_hits` as a generator):
// the next grid sample `k`, the phase (0: grid samples, 1: the interval's far end, 2: done), the
// previous sample, the opacity of the hits so far, and the pending hit.
struct IsoCursor {
    span: u32,
    grid: SampleGrid,
    last: i32,
    k: i32,
    phase: u32,
    s_prev: f32,
    t_prev: f32,
    alpha: f32,
    hit: IsoHit,
}

var<private> iso_count: u32;
var<private> isos: array<IsoCursor, MAX_LAYERS>;

// The index of the visible layer `n` (in order).
fn visible_layer(n: u32) -> u32 {
    return frame.visible[n / 4u][n % 4u];
}

// Moves iso cursor `c` to its next hit (or to its end: `hit.found` false). A layer stops yielding
// hits once its own hits are opaque, as `SceneCaster::depth`'s collector stops `iso_hits`.
fn iso_advance(c: u32, to_eye: vec3<f32>) {
    let sp = isos[c].span;
    li = span_layer[sp];
    let span = spans[sp];
    loop {
        if (isos[c].phase == 2u) {
            isos[c].hit.found = false;
            return;
        }
        var s: f32;
        var t: f32;
        if (isos[c].phase == 0u) {
            if (isos[c].k > isos[c].last) {
                isos[c].phase = 1u;
                continue;
            }
            let smp = grid_sample(isos[c].grid, isos[c].k);
            isos[c].k++;
            s = scalar(smp.p);
            t = smp.t;
        } else {
            s = scalar(span.oi + span.tb * span.di);
            t = span.tb;
            isos[c].phase = 2u;
        }
        let hit = iso_crossing(span, isos[c].s_prev, isos[c].t_prev, s, t, to_eye, masks[sp]);
        isos[c].s_prev = s;
        isos[c].t_prev = t;
        if (hit.found) {
            isos[c].hit = hit;
            isos[c].alpha += (1.0 - isos[c].alpha) * hit.alpha;
            if (!(isos[c].alpha < frame.early_termination_alpha)) {
                isos[c].phase = 2u;
            }
            return;
        }
    }
}

// The iso cursor with the nearest pending hit (the earlier layer on a tie), or NO_MASK if none.
fn nearest_hit() -> u32 {
    var best = NO_MASK;
    for (var c = 0u; c < iso_count; c++) {
        if (isos[c].hit.found && (best == NO_MASK || isos[c].hit.t < isos[best].hit.t)) {
            best = c;
        }
    }
    return best;
}

// Mirrors `scene::mix`: co-located media, α = 1 - Π(1 - α_i), colour weighted by extinction
// τ_i = -ln(1 - α_i).
struct MixState {
    transmit: f32,
    tau_sum: f32,
    color: vec3<f32>,
}

fn mix_add(m: ptr<function, MixState>, c: vec3<f32>, alpha: f32) {
    let a = clamp(alpha, 0.0, 1.0);
    (*m).transmit *= 1.0 - a;
    // An opaque sample has infinite extinction; capping it keeps the weights finite.
    let tau = -log(max(1.0 - a, 1e-7));
    (*m).tau_sum += tau;
    (*m).color += tau * c;
}

fn mix_result(m: MixState) -> vec4<f32> {
    var color = m.color;
    if (m.tau_sum > 0.0) {
        color = color / m.tau_sum;
    }
    return vec4<f32>(color, 1.0 - m.transmit);
}

// Mirrors `SceneCaster::overlapping_sample`: sample `k` of the composite layers active there,
// combined by the overlap rule.
fn overlapping_sample(k: i32, to_eye: vec3<f32>, acc: ptr<function, vec4<f32>>) {
    var count = 0u;
    var first = vec4<f32>(0.0);
    var m = MixState(1.0, 0.0, vec3<f32>(0.0));
    for (var i = 0u; i < track_count; i++) {
        if (k < tracks[i].grid.k0 || k > tracks[i].last) {
            continue;
        }
        let sp = tracks[i].span;
        li = span_layer[sp];
        let smp = grid_sample(tracks[i].grid, k);
        if (skip_transparent(smp.p) || mask_hidden(masks[sp], smp.t)) {
            continue;
        }
        let c = classify(smp.p, smp.seg, smp.full, to_eye);
        if (c.w <= 0.0) {
            continue;
        }
        if (frame.overlap == OVERLAP_MIX) {
            if (count == 0u) {
                first = c;
            }
            mix_add(&m, c.xyz, c.w);
        } else {
            over(acc, c.xyz, c.w);
        }
        count++;
    }
    if (frame.overlap == OVERLAP_MIX) {
        if (count == 1u) {
            over(acc, first.xyz, first.w);
        } else if (count > 1u) {
            let mixed = mix_result(m);
            over(acc, mixed.xyz, mixed.w);
        }
    }
}

// Mirrors `SceneCaster::depth`: composite and isosurface layers in depth order.
fn scene_depth(to_eye: vec3<f32>, anchor: f32) -> vec4<f32> {
    track_count = 0u;
    iso_count = 0u;
    var k_first = 2147483647;
    var k_end = -2147483647;
    for (var sp = 0u; sp < span_count; sp++) {
        li = span_layer[sp];
        let g = sample_grid(spans[sp]);
        if (layers[li].blend == BLEND_ISOSURFACE) {
            let span = spans[sp];
            var hit: IsoHit;
            hit.found = false;
            isos[iso_count] = IsoCursor(sp, g, last_sample(g), g.k0, 0u, scalar(span.oi + span.ta * span.di), span.ta, 0.0, hit);
            iso_advance(iso_count, to_eye);
            iso_count++;
        } else {
            tracks[track_count] = Track(sp, g, last_sample(g));
            k_first = min(k_first, g.k0);
            k_end = max(k_end, last_sample(g));
            track_count++;
        }
    }
    var acc = vec4<f32>(0.0);
    var done = false;
    for (var k = k_first; k <= k_end && !done; k++) {
        // Isosurface hits in front of sample k come first.
        let t_k = anchor + f32(k) * frame.scene_step;
        loop {
            let c = nearest_hit();
            if (c == NO_MASK || isos[c].hit.t > t_k) {
                break;
            }
            over(&acc, isos[c].hit.rgb, isos[c].hit.alpha);
            iso_advance(c, to_eye);
            if (acc.w >= frame.early_termination_alpha) {
                done = true;
                break;
            }
        }
        if (done) {
            break;
        }
        var active_count = 0u;
        var only = 0u;
        for (var i = 0u; i < track_count; i++) {
            if (k >= tracks[i].grid.k0 && k <= tracks[i].last) {
                active_count++;
                only = i;
            }
        }
        if (active_count == 1u) {
            // One layer here: exactly as if it were alone (`composite_run`).
            let sp = tracks[only].span;
            li = span_layer[sp];
            let smp = grid_sample(tracks[only].grid, k);
            if (!skip_transparent(smp.p) && !mask_hidden(masks[sp], smp.t) && !composite_step(smp.p, smp.seg, smp.full, to_eye, &acc)) {
                done = true;
            }
        } else if (active_count > 1u) {
            overlapping_sample(k, to_eye, &acc);
            if (acc.w >= frame.early_termination_alpha) {
                done = true;
            }
        }
    }
    if (!done) {
        loop {
            let c = nearest_hit();
            if (c == NO_MASK || !(acc.w < frame.early_termination_alpha)) {
                break;
            }
            over(&acc, isos[c].hit.rgb, isos[c].hit.alpha);
            iso_advance(c, to_eye);
        }
    }
    return finish_opaque(acc);
}

// Mirrors `scene::pick_second`: MIP across layers keeps the brighter classified pixel (MinIP the
// darker) by premultiplied luminance, then by opacity; on a tie the earlier layer stays.
fn pick_second(a: vec4<f32>, b: vec4<f32>, maximum: bool) -> bool {
    let ka = vec2<f32>(0.2126 * a.x + 0.7152 * a.y + 0.0722 * a.z, a.w);
    let kb = vec2<f32>(0.2126 * b.x + 0.7152 * b.y + 0.0722 * b.z, b.w);
    if (maximum) {
        return kb.x > ka.x || (kb.x == ka.x && kb.y > ka.y);
    }
    return kb.x < ka.x || (kb.x == ka.x && kb.y < ka.y);
}

// The mask of the current layer along the ray at `ndc`, `dir` (`SceneCaster::render_pixel`).
fn layer_mask(ndc: vec2<f32>, dir: vec3<f32>) -> MaskRay {
    let l = li;
    let m = layers[l].mask_layer;
    if (m == NO_MASK) {
        return no_mask();
    }
    li = m;
    let mask = MaskRay(true, index_origin(ndc), index_direction(dir), layers[m].dims, layers[l].mask_slot, layers[l].mask_show_inside != 0u);
    li = l;
    return mask;
}

// Mirrors `SceneCaster::render_pixel`.
fn render_scene_pixel(ndc: vec2<f32>, dir: vec3<f32>) -> vec4<f32> {
    var entries: array<Entry, MAX_LAYERS>;
    var anchor = BIG;
    var any_entry = false;
    for (var n = 0u; n < frame.visible_count; n++) {
        li = visible_layer(n);
        entries[n] = layer_entry(ndc, dir);
        if (entries[n].hit) {
            // The shared anchor: the first entry into any layer (or the camera).
            anchor = min(anchor, max(entries[n].t0, 0.0));
            any_entry = true;
        }
    }
    if (!any_entry) {
        return vec4<f32>(0.0);
    }
    span_count = 0u;
    for (var n = 0u; n < frame.visible_count; n++) {
        if (!entries[n].hit) {
            continue;
        }
        li = visible_layer(n);
        let span = span_from(entries[n], ndc, dir, anchor);
        if (span_hits(span)) {
            span_layer[span_count] = li;
            spans[span_count] = span;
            masks[span_count] = layer_mask(ndc, dir);
            span_count++;
        }
    }
    if (span_count == 0u) {
        return vec4<f32>(0.0);
    }
    let to_eye = -dir;
    if (frame.scene_mode == SCENE_DEPTH) {
        return scene_depth(to_eye, anchor);
    }
    if (frame.scene_mode == SCENE_MAXIMUM || frame.scene_mode == SCENE_MINIMUM) {
        let maximum = frame.scene_mode == SCENE_MAXIMUM;
        var best = MaybePixel(false, vec4<f32>(0.0));
        for (var sp = 0u; sp < span_count; sp++) {
            li = span_layer[sp];
            let p = extreme(spans[sp], maximum, masks[sp]);
            if (p.some && (!best.some || pick_second(best.rgba, p.rgba, maximum))) {
                best = p;
            }
        }
        return best.rgba;
    }
    let additive = frame.scene_mode == SCENE_ADDITIVE;
    var total = Accumulated(0.0, 0u);
    for (var sp = 0u; sp < span_count; sp++) {
        li = span_layer[sp];
        let a = accumulate_parts(spans[sp], additive, masks[sp]);
        total.sum += a.sum;
        total.count += a.count;
    }
    return accumulated_pixel(total, additive);
}

@compute @workgroup_size(8, 8, 1)
fn main_scene(@builtin(global_invocation_id) gid: vec3<u32>) {
    // Bands of rows: `frame.row0` is the band's first row.
    let px = vec2<u32>(gid.x, gid.y + frame.row0);
    if (px.x >= frame.width || px.y >= frame.height) {
        return;
    }
    let ndc = vec2<f32>(
        (f32(px.x) + 0.5) / f32(frame.width) * 2.0 - 1.0,
        1.0 - (f32(px.y) + 0.5) / f32(frame.height) * 2.0,
    );
    out_rgba[px.y * frame.width + px.x] = render_scene_pixel(ndc, ray_direction(ndc));
}
