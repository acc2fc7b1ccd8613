// Shading: Phong with VTK's GPU default headlight. The port of voxray-core's `render::shade`. The
// hook every classification calls, `shade(rgb, gradient, to_eye, p)`, comes after: in
// render_headlight.wgsl (the headlight's modules) or render_lit.wgsl (the lit modules, whose
// shading needs `specular_factor` and `headlight_terms` from here).

// `f32::powi` as compiler-rt's __powisf2 computes it (square and multiply), for the integer
// specular powers of `RayCaster::shade`.
fn powi(x: f32, n: i32) -> f32 {
    var a = x;
    var b = n;
    var r = 1.0;
    loop {
        if ((b & 1) != 0) {
            r *= a;
        }
        b /= 2;
        if (b == 0) {
            break;
        }
        a *= a;
    }
    return r;
}

// The specular factor `cos^p` of `RayCaster::shade` and the lit shading's lights, for the cosine
// `cos_r` between the reflected light and the view: 0 where it faces away, `powi` for an integer
// power as the CPU takes it.
fn specular_factor(cos_r: f32) -> f32 {
    if (cos_r <= 0.0) {
        return 0.0;
    }
    if (layers[li].specular_power_int >= 0) {
        return powi(cos_r, layers[li].specular_power_int);
    }
    return pow(cos_r, layers[li].specular_power);
}

// Mirrors `RayCaster::headlight_terms`: the headlight's diffuse `|n·v|` and specular `cos(2θ)^p`
// factors (0 for a zero gradient).
fn headlight_terms(gradient: vec3<f32>, to_eye: vec3<f32>) -> vec2<f32> {
    let len = sqrt(gradient.x * gradient.x + gradient.y * gradient.y + gradient.z * gradient.z);
    var diffuse = 0.0;
    var specular = 0.0;
    if (len > 0.0) {
        let ndl = abs((gradient.x * to_eye.x + gradient.y * to_eye.y + gradient.z * to_eye.z) / len);
        // The reflected headlight against the view direction: cos(2θ) = 2 cos²θ - 1.
        specular = specular_factor(2.0 * ndl * ndl - 1.0);
        diffuse = ndl;
    }
    return vec2<f32>(diffuse, specular);
}

// Mirrors `RayCaster::shade` without lighting rays: Phong with VTK's GPU default headlight,
// two-sided, white.
fn shade_headlight(rgb: vec3<f32>, gradient: vec3<f32>, to_eye: vec3<f32>) -> vec3<f32> {
    let terms = headlight_terms(gradient, to_eye);
    let k = layers[li].ambient + layers[li].diffuse * terms.x;
    let add = layers[li].specular * terms.y;
    return clamp(k * rgb + vec3<f32>(add), vec3<f32>(0.0), vec3<f32>(1.0));
}
