// Maximum and minimum intensity projection. The port of voxray-core's `render::extreme` (the
// serial path; the CPU's packets and guesses give the same pixel).

// An optional pixel (`Option<[f32; 4]>`).
struct MaybePixel {
    some: bool,
    rgba: vec4<f32>,
}

// The current layer's fields that an extreme ray reads on every sample, read once before its
// loop: a storage read of `layers[li]` is a load per lane on lavapipe, and a sample pays for
// every one in its loop body (docs/gpu.md "Speed").
struct ExtremeLayer {
    step: f32,
    // Whether the layer's skip grid holds this mode's bounds (`skip_cannot_beat`'s test).
    skip_on: bool,
    skip_blocks: vec3<u32>,
    skip_shift: vec3<u32>,
    skip_size: f32,
    skip_offset: u32,
    max_index: vec3<f32>,
    max_base: vec3<i32>,
    texel_origin: vec3<i32>,
    // `corner_offset(4u)`: the far face's texel of a packed cell.
    far: vec3<i32>,
    // The saturation value past which the classified pixel cannot change.
    saturation: f32,
}

fn extreme_layer(maximum: bool) -> ExtremeLayer {
    let mode = select(SKIP_MINIMUM, SKIP_MAXIMUM, maximum);
    let dims = layers[li].dims;
    return ExtremeLayer(
        layers[li].step,
        layers[li].skip_mode == mode,
        layers[li].skip_blocks,
        vec3<u32>(countTrailingZeros(layers[li].skip_block)),
        f32(layers[li].skip_block),
        layers[li].skip_offset,
        layers[li].max_index,
        max(dims - vec3<i32>(2), vec3<i32>(0)),
        layers[li].texel_origin,
        select(vec3<i32>(0), vec3<i32>(0, 0, 1), dims > vec3<i32>(1)),
        select(layers[li].saturation_lo, layers[li].saturation_hi, maximum),
    );
}

// `skip_block_of` on the record read once.
fn extreme_block_of(x: ExtremeLayer, p: vec3<f32>) -> vec3<u32> {
    return min(vec3<u32>(max(p, vec3<f32>(0.0))) >> x.skip_shift, x.skip_blocks - vec3<u32>(1u));
}

// `skip_block_end` on the record read once (the same arithmetic).
fn extreme_block_end(x: ExtremeLayer, g: SampleGrid, p: vec3<f32>, k: i32) -> i32 {
    let lo = vec3<f32>(extreme_block_of(x, p)) * x.skip_size;
    let hi = lo + vec3<f32>(x.skip_size);
    // The exit plane per axis chosen by select, not by a branch: the same quotients, and no
    // masked branches on lavapipe.
    let d = g.span.di;
    let plane = select(lo, hi, d > vec3<f32>(0.0));
    let tq = select(vec3<f32>(BIG), (plane - g.span.oi) / d, d != vec3<f32>(0.0));
    let t_exit = min(BIG, min(min(tq.x, tq.y), tq.z));
    let before = ceil((t_exit - g.span.anchor) / x.step) - 1.0;
    return i32(clamp(before, f32(k), f32(last_sample(g))));
}

// `grid_sample` on the record read once (the same arithmetic): (position, t).
fn extreme_sample(g: SampleGrid, k: i32, step: f32) -> vec4<f32> {
    let kf = f32(k);
    let t = g.span.anchor + kf * step;
    if (k != g.k0 && k != g.k1) {
        return vec4<f32>(g.base + kf * g.dp, t);
    }
    let ta = g.span.ta;
    let tb = g.span.tb;
    var tt: f32;
    if (g.k1 < g.k0) {
        tt = 0.5 * (ta + tb);
    } else {
        tt = clamp(t, ta, tb);
    }
    return vec4<f32>(g.span.oi + tt * g.span.di, tt);
}

// `scalar` on the record read once: the packed cells' trilinear sample (`sampler_cell`,
// `trilinear_blend`) inline, every other mode by `scalar`.
fn extreme_scalar(x: ExtremeLayer, p: vec3<f32>) -> f32 {
    if (layer_interpolation() == INTERPOLATION_LINEAR && !FAST_SAMPLING) {
        if (PACKED_CELLS) {
            let xi = clamp_index(p, x.max_index);
            let b = min(vec3<i32>(xi), x.max_base);
            let at = x.texel_origin + b;
            let near = fetch_quad(at);
            let far = fetch_quad(at + x.far);
            let c = array<f32, 8>(near.x, near.y, near.z, near.w, far.x, far.y, far.z, far.w);
            return trilinear_blend(c, xi - vec3<f32>(b));
        }
    }
    return scalar(p);
}

// Mirrors `RayCaster::extreme`: MIP (`maximum`) or MinIP, classified once with the uncorrected
// opacity; the pixel is (c·a, a), none when `mask` hides every sample. The samples are the CPU's,
// taken in another order and some of those the CPU leaves out taken too: neither changes a
// maximum (minimum), so the pixel is the same bits.
fn extreme(span: Span, maximum: bool, mask: MaskRay) -> MaybePixel {
    // Samples per block test in the loop: lavapipe runs the test (a storage read per lane) for
    // every sample it is written for, so fewer tests pay; larger groups take more samples that
    // a test would have left out (bench/RESULTS.md, Session 19, issue 26). Local to the
    // function: a shader-only constant, with no host twin.
    const EXTREME_GROUP: i32 = 2;
    let x = extreme_layer(maximum);
    var best = select(BIG, -BIG, maximum);
    var any_sample = false;
    let g = sample_grid(span);
    let last = last_sample(g);
    // The ray's end samples first (the extreme does not depend on the order), so that the loop
    // over the samples between them takes full steps only and has no end-segment code.
    for (var e = 0; e < 2; e++) {
        let pt = extreme_sample(g, select(last, g.k0, e == 0), x.step);
        if (!mask_hidden(mask, pt.w)) {
            let s = extreme_scalar(x, pt.xyz);
            best = select(min(best, s), max(best, s), maximum);
            any_sample = true;
        }
    }
    let inner_last = last - 1;
    for (var k = g.k0 + 1; k <= inner_last;) {
        if (select(!(best > x.saturation), !(best < x.saturation), maximum)) {
            // Past the saturation value the classified pixel cannot change any more.
            break;
        }
        if (any_sample && x.skip_on) {
            let p = g.base + f32(k) * g.dp;
            let b = extreme_block_of(x, p);
            let nb = x.skip_blocks;
            let bound = bitcast<f32>(skip_data[x.skip_offset + (b.z * nb.y + b.y) * nb.x + b.x]);
            if (!select((bound < best), (bound > best), maximum)) {
                // Nothing in this block beats the running extreme: on after its last sample.
                k = extreme_block_end(x, g, p, k) + 1;
                continue;
            }
        }
        // A group of samples with one block test: a sample past the block it began in, or
        // past the loop's last one (clamped onto it, taken twice), cannot change the extreme
        // unless it beats it, so the value is the same as with a test for each.
        for (var j = 0; j < EXTREME_GROUP; j++) {
            let kf = f32(min(k + j, inner_last));
            if (!mask_hidden(mask, g.span.anchor + kf * x.step)) {
                let s = extreme_scalar(x, g.base + kf * g.dp);
                best = select(min(best, s), max(best, s), maximum);
                any_sample = true;
            }
        }
        k += EXTREME_GROUP;
    }
    if (!any_sample) {
        // Every sample was masked out.
        return MaybePixel(false, vec4<f32>(0.0));
    }
    let e = lut_lookup(best);
    return MaybePixel(true, vec4<f32>(e.rgb * e.alpha, e.alpha));
}
