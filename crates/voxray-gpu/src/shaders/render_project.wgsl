// The other projections: average, additive and isosurface. The port of voxray-core's
// `render::project`.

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
        if (additive && skip_transparent(smp.p)) {
            // Adds 0 (the count is the average's alone): on after the block's last sample.
            k = skip_block_end(g, smp.p, k);
            continue;
        }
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
        if (layer_shade()) {
            let at = span.oi + t_hit * span.di;
            color = shade(e.rgb, scalar_gradient(at), to_eye, at);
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
