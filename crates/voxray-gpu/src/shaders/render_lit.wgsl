// Shading under the lighting rays (`lighting="shadows"`, `"ao"`) and the shading hook of the lit
// modules (the headlight's modules have render_headlight.wgsl's). The port of voxray-core's
// `render::lit` (`RayCaster::shade_lit`); the estimators are lightrays.wgsl's.

// Mirrors `RayCaster::world_of`: the current layer's index-space sample in world space.
fn lit_world_of(p: vec3<f32>) -> vec3<f32> {
    let m = lit.layers[li];
    return lit_transform(m.world_from_index_0, m.world_from_index_1, m.world_from_index_2, p);
}

// Mirrors `RayCaster::shade_lit` at the index-space sample `p`:
// - shadows: `c = Ka c_s + Σ_i T_i E_i (Kd |n·l_i| c_s + Ks spec_i)`, the ambient term unshadowed
//   (or off), `T_i` the shadow ray's transmittance, two-sided Phong per light;
// - AO: the headlight's Phong with its ambient and diffuse terms scaled by the occlusion
//   `1 - strength (1 - V)`, `V` the mean transmittance over the directions.
// The lights' and the directions' rays go through one loop and one `lit_march` (one inlined copy).
fn shade_lit(rgb: vec3<f32>, gradient: vec3<f32>, to_eye: vec3<f32>, p: vec3<f32>) -> vec3<f32> {
    let world = lit_world_of(p);
    let ao = lit.mode == LIT_AO;
    var ambient = layers[li].ambient;
    if (!ao && lit.ambient == 0u) {
        ambient = 0.0;
    }
    let len = sqrt(gradient.x * gradient.x + gradient.y * gradient.y + gradient.z * gradient.z);
    if (!ao && len <= 0.0) {
        // No normal: as the headlight, the ambient term alone.
        return clamp(ambient * rgb, vec3<f32>(0.0), vec3<f32>(1.0));
    }
    let n = gradient / select(1.0, len, len > 0.0);
    let ndv = n.x * to_eye.x + n.y * to_eye.y + n.z * to_eye.z;
    var out = ambient * rgb;
    var visibility = 0.0;
    let rays = select(lit.light_count, lit.ao_count, ao);
    for (var i = 0u; i < rays; i++) {
        var dir: vec3<f32>;
        var distance = BIG;
        var lit_term = vec3<f32>(0.0);
        if (ao) {
            dir = lit_directions[i].xyz;
        } else {
            let light = lit.lights[i];
            dir = light.vector_world;
            if (light.kind == LIT_LIGHT_POINT) {
                let d = light.vector_world - world;
                let dl = sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
                if (dl == 0.0) {
                    continue;
                }
                dir = d / dl;
                distance = dl;
            }
            let l = dir;
            let ndl = n.x * l.x + n.y * l.y + n.z * l.z;
            let ldv = l.x * to_eye.x + l.y * to_eye.y + l.z * to_eye.z;
            // The light reflected about the normal, against the view: 2 (n·l)(n·v) - l·v, the
            // same for either side of a two-sided normal.
            let specular = specular_factor(2.0 * ndl * ndv - ldv);
            lit_term = light.intensity * light.color
                * (layers[li].diffuse * abs(ndl) * rgb + vec3<f32>(layers[li].specular * specular));
        }
        let t = lit_march(world, dir, ao, distance);
        if (ao) {
            visibility += t;
        } else if (t > 0.0) {
            out += t * lit_term;
        }
    }
    if (ao) {
        let terms = headlight_terms(gradient, to_eye);
        let a = 1.0 - lit.ao_strength * (1.0 - visibility / f32(lit.ao_count));
        let k = a * (layers[li].ambient + layers[li].diffuse * terms.x);
        let add = layers[li].specular * terms.y;
        return clamp(k * rgb + vec3<f32>(add), vec3<f32>(0.0), vec3<f32>(1.0));
    }
    return clamp(out, vec3<f32>(0.0), vec3<f32>(1.0));
}

// Mirrors `RayCaster::shade`, the shading hook, in a lit module (whose frames have lighting rays):
// `gradient` is any vector along the surface normal (zero: ambient only); `p` is the index-space
// sample the lighting rays start from.
fn shade(rgb: vec3<f32>, gradient: vec3<f32>, to_eye: vec3<f32>, p: vec3<f32>) -> vec3<f32> {
    return shade_lit(rgb, gradient, to_eye, p);
}

// The view samples this dispatch marches, (first, count) counted from a ray's first sample: the
// frame's pass (`LitFrame::pass_first`, `pass_samples`).
fn view_pass() -> vec2<u32> {
    return vec2<u32>(lit.pass_first, lit.pass_samples);
}
