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

// Mirrors `RayCaster::composite` / `composite_with`, over the samples of this pass (`view_pass`)
// behind `prior`, what the passes before composited (transparent for the first). The samples
// and their order are the one-pass march's, so the passes together give its image; a ray that
// an earlier pass ended (opaque, then `finish_opaque`) stays as it is.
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
    for (var k = first; k <= last; k++) {
        let s = grid_sample(g, k);
        if (skip_transparent(s.p)) {
            // This block draws nothing: on after its last sample.
            k = skip_block_end(g, s.p, k);
            continue;
        }
        if (!composite_step(s.p, s.seg, s.full, to_eye, &acc)) {
            break;
        }
    }
    // Idempotent: a pass after the ray's end leaves it as it is.
    return finish_opaque(acc);
}
