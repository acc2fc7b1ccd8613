// Shading: Phong with VTK's GPU default headlight. The port of voxray-core's `render::shade`.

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

// Mirrors `RayCaster::shade`: Phong with VTK's GPU default headlight, two-sided, white.
fn shade(rgb: vec3<f32>, gradient: vec3<f32>, to_eye: vec3<f32>) -> vec3<f32> {
    let len = sqrt(gradient.x * gradient.x + gradient.y * gradient.y + gradient.z * gradient.z);
    var diffuse = 0.0;
    var specular = 0.0;
    if (len > 0.0) {
        let ndl = abs((gradient.x * to_eye.x + gradient.y * to_eye.y + gradient.z * to_eye.z) / len);
        // The reflected headlight against the view direction: cos(2θ) = 2 cos²θ - 1.
        let cos_2theta = 2.0 * ndl * ndl - 1.0;
        if (cos_2theta <= 0.0) {
            specular = 0.0;
        } else if (layers[li].specular_power_int >= 0) {
            specular = powi(cos_2theta, layers[li].specular_power_int);
        } else {
            specular = pow(cos_2theta, layers[li].specular_power);
        }
        diffuse = ndl;
    }
    let k = layers[li].ambient + layers[li].diffuse * diffuse;
    let add = layers[li].specular * specular;
    return clamp(k * rgb + vec3<f32>(add), vec3<f32>(0.0), vec3<f32>(1.0));
}
