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

// Mirrors `RayCaster::composite` / `composite_with`, over the samples of this pass (`view_pass`:
// all of them but in lit frames on a software adapter, lightrays.rs) behind `prior`, what the
// passes before composited (transparent for the first). The samples and their order are the
// one-pass march's, so the passes together give its image; a ray that an earlier pass ended
// (opaque, then `finish_opaque`) stays as it is. The grid's end samples (partial segments, or
// the only sample) are taken apart from the loop over its full steps, so that the loop holds
// no partial-segment code (lavapipe runs a branch's code whether a lane takes it or not), and
// without the skip test: a sample in a block the table draws nothing of adds nothing, so the
// image is the same bits.
fn composite(span: Span, to_eye: vec3<f32>, prior: vec4<f32>) -> vec4<f32> {
    var acc = prior;
    if (acc.w >= frame.early_termination_alpha) {
        return acc;
    }
    let g = sample_grid(span);
    let range = view_pass();
    var last = last_sample(g);
    // Past the ray's last sample, the pass marches nothing.
    let remaining = u32(last - g.k0) + 1u;
    if (range.x >= remaining) {
        return finish_opaque(acc);
    }
    let first = g.k0 + i32(range.x);
    if (range.y < remaining - range.x) {
        last = first + i32(range.y) - 1;
    }
    var going = true;
    var k = first;
    if (first == g.k0) {
        let s = grid_sample(g, g.k0);
        going = composite_step(s.p, s.seg, s.full, to_eye, &acc);
        k = g.k0 + 1;
    }
    // The pass's full steps: up to its last sample, or the grid's last, taken below.
    let full_end = min(last, g.k1 - 1);
    let step = layers[li].step;
    if (going) {
        for (; k <= full_end; k++) {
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
    // The grid's last sample, when this pass holds it, unless it was the first or lay in a
    // block left out.
    if (going && last == g.k1 && k == g.k1 && g.k1 > g.k0) {
        let s = grid_sample(g, g.k1);
        composite_step(s.p, s.seg, s.full, to_eye, &acc);
    }
    // Idempotent: a pass after the ray's end leaves it as it is.
    return finish_opaque(acc);
}
