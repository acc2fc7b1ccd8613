// The emitters a path sees: directional, point and area lights by next-event estimation, and the
// environment for the paths that leave the volume. The port of voxray-core's `path::lights`.

// Mirrors `Environment::radiance` (equirectangular: row 0 is +z, column 0 is +x, azimuth
// `atan2(y, x)` from 0 to 2π).
fn environment_radiance(dir: vec3<f32>) -> vec3<f32> {
    var phi = atan2(dir.y, dir.x);
    if (phi < 0.0) {
        phi += 2.0 * PI;
    }
    let theta = acos(clamp(dir.z, -1.0, 1.0));
    let w = path_frame.environment_width;
    let h = path_frame.environment_height;
    let c = min(u32(max(phi / (2.0 * PI) * f32(w), 0.0)), w - 1u);
    let r = min(u32(max(theta / PI * f32(h), 0.0)), h - 1u);
    return path_environment[r * w + c].xyz * path_frame.environment_scale;
}

// Mirrors `lights::LightSample`; `ok` false for a sample with no contribution (`None`).
struct LightSample {
    ok: bool,
    wi: vec3<f32>,
    distance: f32,
    weight: vec3<f32>,
}

// Mirrors `Emitter::sample` seen from `x`.
fn light_sample(light: PathLight, x: vec3<f32>, u: f32, v: f32) -> LightSample {
    var s = LightSample(false, vec3<f32>(0.0), 0.0, vec3<f32>(0.0));
    if (light.kind == LIGHT_DIRECTIONAL) {
        s.wi = normalize_or_zero(-light.point);
        s.ok = any(s.wi != vec3<f32>(0.0));
        s.distance = BIG;
        s.weight = light.radiance;
    } else if (light.kind == LIGHT_POINT) {
        let d = light.point - x;
        s.wi = normalize_or_zero(d);
        s.ok = any(s.wi != vec3<f32>(0.0));
        s.distance = length(d);
        s.weight = light.radiance;
    } else {
        let q = light.point + light.edge_u * u + light.edge_v * v;
        let d = q - x;
        let r2 = dot(d, d);
        s.wi = normalize_or_zero(d);
        let normal_area = cross(light.edge_u, light.edge_v);
        let area = length(normal_area);
        // One-sided: it lights the points its normal faces.
        let cos_l = -dot(normal_area, s.wi) / area;
        s.ok = any(s.wi != vec3<f32>(0.0)) && cos_l > 0.0;
        s.distance = sqrt(r2);
        // Solid-angle density of uniform area sampling: r² / (A cos θ_l).
        s.weight = light.radiance * (area * cos_l / r2);
    }
    return s;
}
