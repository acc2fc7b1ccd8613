// One layer's pixel by its blend mode, and the single-volume entry point `main`. The port of
// voxray-core's `render::layer` / `RayCaster::render_pixel`.

// Mirrors `RayCaster::render_pixel` for the current layer.
// `prior`: what the passes before composited (`view_pass`; composite frames only).
fn render_layer(ndc: vec2<f32>, dir: vec3<f32>, prior: vec4<f32>) -> vec4<f32> {
    let span = clip_ray(ndc, dir);
    if (span.tb < span.ta) {
        return vec4<f32>(0.0);
    }
    let to_eye = -dir;
    switch (layer_blend()) {
        case BLEND_COMPOSITE: {
            return composite(span, to_eye, prior);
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

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    // Bands of rows: `frame.row0` is the band's first row.
    let px = vec2<u32>(gid.x, gid.y + frame.row0);
    if (px.x >= frame.width || px.y >= frame.height) {
        return;
    }
    let ndc = vec2<f32>(
        (f32(px.x) + 0.5) / f32(frame.width) * 2.0 - 1.0,
        1.0 - (f32(px.y) + 0.5) / f32(frame.height) * 2.0,
    );
    let dir = ray_direction(ndc);
    // One volume per image for now; a scene composites its layers here.
    let index = px.y * frame.width + px.x;
    var color = vec4<f32>(0.0);
    if (frame.layer_count > 0u) {
        li = 0u;
        // A later pass resumes the ray from what the passes before left in the pixel.
        var prior = vec4<f32>(0.0);
        if (view_pass().x > 0u) {
            prior = out_rgba[index];
        }
        color = render_layer(ndc, dir, prior);
    }
    out_rgba[index] = color;
}
