// Front-to-back compositing with early ray termination. The port of voxray-core's
// `render::composite` (`over`, `finish_opaque`, `RayCaster::composite`).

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

// Mirrors `RayCaster::composite_step`; false once the ray is opaque.
fn composite_step(p: vec3<f32>, seg: f32, full: bool, to_eye: vec3<f32>, acc: ptr<function, vec4<f32>>) -> bool {
    let c = classify(p, seg, full, to_eye);
    if (c.w <= 0.0) {
        return true;
    }
    over(acc, c.xyz, c.w);
    return (*acc).w < frame.early_termination_alpha;
}

// Mirrors `RayCaster::composite` / `composite_with`. The grid's end samples (partial segments,
// or the only sample) are taken apart from the loop over its full steps, so that the loop holds
// no partial-segment code (lavapipe runs a branch's code whether a lane takes it or not), and
// without the skip test: a sample in a block the table draws nothing of adds nothing, so the
// image is the same bits.
fn composite(span: Span, to_eye: vec3<f32>) -> vec4<f32> {
    var acc = vec4<f32>(0.0);
    let g = sample_grid(span);
    let first = grid_sample(g, g.k0);
    var going = composite_step(first.p, first.seg, first.full, to_eye, &acc);
    let step = layers[li].step;
    var k = g.k0 + 1;
    if (going) {
        for (; k < g.k1; k++) {
            let p = g.base + f32(k) * g.dp;
            if (skip_transparent(p)) {
                // This block draws nothing: on after its last sample.
                k = skip_block_end(g, p, k);
                continue;
            }
            if (!composite_step(p, step, true, to_eye, &acc)) {
                going = false;
                break;
            }
        }
    }
    // The last sample, unless it was the first or lay in a block left out.
    if (going && k == g.k1 && g.k1 > g.k0) {
        let s = grid_sample(g, g.k1);
        composite_step(s.p, s.seg, s.full, to_eye, &acc);
    }
    return finish_opaque(acc);
}
