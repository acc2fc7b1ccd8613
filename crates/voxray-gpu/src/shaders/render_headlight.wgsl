// The shading hook of the headlight's modules (frames without lighting rays; the lit modules
// have render_lit.wgsl's, so these hold none of the lighting rays' code to compile). The port of
// the hook in voxray-core's `RayCaster::shade`.

// Mirrors `RayCaster::shade` without lighting rays: the headlight; `p`, where lighting rays would
// start, is not needed.
fn shade(rgb: vec3<f32>, gradient: vec3<f32>, to_eye: vec3<f32>, p: vec3<f32>) -> vec3<f32> {
    return shade_headlight(rgb, gradient, to_eye);
}

// The view samples this dispatch marches, (first, count) counted from a ray's first sample: all
// of them, in one pass (render_lit.wgsl's frames may take several).
fn view_pass() -> vec2<u32> {
    return vec2<u32>(0u, 0xffffffffu);
}
