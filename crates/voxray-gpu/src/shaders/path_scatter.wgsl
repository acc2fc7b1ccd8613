// What happens at a scattering event: the Henyey–Greenstein phase function and the hybrid
// model's surface BRDF (Lambert plus normalised Blinn–Phong). The port of voxray-core's
// `path::scatter`.

const PI: f32 = 3.14159265358979;

// Mirrors `math::normalize`: the unit vector, or zero for a zero vector (`None`).
fn normalize_or_zero(v: vec3<f32>) -> vec3<f32> {
    let n = length(v);
    if (n == 0.0) {
        return vec3<f32>(0.0);
    }
    return v / n;
}

// Mirrors `scatter::hg_eval`.
fn hg_eval(g: f32, cos_theta: f32) -> f32 {
    let denom = 1.0 + g * g - 2.0 * g * cos_theta;
    return (1.0 - g * g) / (4.0 * PI * denom * sqrt(denom));
}

// Mirrors `scatter::hg_sample_cos`.
fn hg_sample_cos(g: f32, u: f32) -> f32 {
    if (abs(g) < 1e-3) {
        return 1.0 - 2.0 * u;
    }
    let s = (1.0 - g * g) / (1.0 - g + 2.0 * g * u);
    return clamp((1.0 + g * g - s * s) / (2.0 * g), -1.0, 1.0);
}

// Mirrors `scatter::basis`: the two vectors completing the unit `n` to an orthonormal frame.
struct Basis {
    t: vec3<f32>,
    b: vec3<f32>,
}

fn basis(n: vec3<f32>) -> Basis {
    let sign = select(1.0, -1.0, n.z < 0.0);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    return Basis(vec3<f32>(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x), vec3<f32>(b, sign + n.y * n.y * a, -n.y));
}

// Mirrors `scatter::around`.
fn around(axis: vec3<f32>, cos_theta: f32, u: f32) -> vec3<f32> {
    let f = basis(axis);
    let sin_theta = sqrt(max(1.0 - cos_theta * cos_theta, 0.0));
    let phi = 2.0 * PI * u;
    return f.t * (sin_theta * cos(phi)) + f.b * (sin_theta * sin(phi)) + axis * cos_theta;
}

// Mirrors `scatter::hg_sample`.
fn hg_sample(g: f32, dir: vec3<f32>, u1: f32, u2: f32) -> vec3<f32> {
    return around(dir, hg_sample_cos(g, u1), u2);
}

// Mirrors `Surface::eval_cos` with the frame's `specular` and `shininess`.
fn surface_eval_cos(albedo: vec3<f32>, n: vec3<f32>, wo: vec3<f32>, wi: vec3<f32>) -> vec3<f32> {
    let cos_i = dot(n, wi);
    if (cos_i <= 0.0) {
        return vec3<f32>(0.0);
    }
    let ks = path_frame.specular;
    let shininess = path_frame.shininess;
    let h = normalize_or_zero(wo + wi);
    var spec = 0.0;
    if (any(h != vec3<f32>(0.0))) {
        spec = ks * (shininess + 2.0) / (2.0 * PI) * pow(max(dot(n, h), 0.0), shininess);
    }
    return ((1.0 - ks) * albedo / PI + vec3<f32>(spec)) * cos_i;
}

// Mirrors `Surface::pdf`.
fn surface_pdf(n: vec3<f32>, wo: vec3<f32>, wi: vec3<f32>) -> f32 {
    let cos_i = dot(n, wi);
    if (cos_i <= 0.0) {
        return 0.0;
    }
    let ks = path_frame.specular;
    let shininess = path_frame.shininess;
    let diffuse = cos_i / PI;
    let h = normalize_or_zero(wo + wi);
    var spec = 0.0;
    if (any(h != vec3<f32>(0.0)) && dot(wo, h) > 0.0) {
        let cos_h = max(dot(n, h), 0.0);
        spec = (shininess + 1.0) / (2.0 * PI) * pow(cos_h, shininess) / (4.0 * dot(wo, h));
    }
    return (1.0 - ks) * diffuse + ks * spec;
}

// Mirrors `Surface::sample`: the next direction, or zero when it falls below the surface.
fn surface_sample(n: vec3<f32>, wo: vec3<f32>, u0: f32, u1: f32, u2: f32) -> vec3<f32> {
    var wi: vec3<f32>;
    if (u0 >= path_frame.specular) {
        wi = around(n, sqrt(u1), u2);
    } else {
        let h = around(n, pow(u1, 1.0 / (path_frame.shininess + 1.0)), u2);
        wi = h * (2.0 * dot(wo, h)) - wo;
    }
    if (dot(n, wi) > 0.0) {
        return wi;
    }
    return vec3<f32>(0.0);
}
