// The path tracer's estimator and its entry point: the port of voxray-core's `path::PathTracer`
// (`camera_ray`, `sample`, `event`, `free_path`, `transmittance`). Each invocation adds
// `spp` samples of one pixel, in sample order, to its sum: the pass is a pure function of its
// inputs, so the same seed gives the same bytes.

struct Ray {
    origin: vec3<f32>,
    dir: vec3<f32>,
}

// Mirrors `PathTracer::camera_ray`.
fn camera_ray(x: u32, y: u32) -> Ray {
    let jx = rng_uniform();
    let jy = rng_uniform();
    let ndc_x = (f32(x) + jx) / f32(path_frame.width) * 2.0 - 1.0;
    let ndc_y = 1.0 - (f32(y) + jy) / f32(path_frame.height) * 2.0;
    let offset = path_frame.right * (ndc_x * path_frame.half_w) + path_frame.up * (ndc_y * path_frame.half_h);
    var ray: Ray;
    if (path_frame.parallel != 0u) {
        ray = Ray(path_frame.position + offset, path_frame.forward);
    } else {
        ray = Ray(path_frame.position, normalize(path_frame.forward + offset));
    }
    let u1 = rng_uniform();
    let u2 = rng_uniform();
    if (path_frame.aperture <= 0.0) {
        return ray;
    }
    // Thin lens: every ray through the lens point reaches the same point on the plane in focus.
    let focus_point = ray.origin + ray.dir * (path_frame.focus / dot(ray.dir, path_frame.forward));
    let r = path_frame.aperture * sqrt(u1);
    let phi = 2.0 * PI * u2;
    let lens = ray.origin + path_frame.right * (r * cos(phi)) + path_frame.up * (r * sin(phi));
    var d = normalize_or_zero(focus_point - lens);
    if (all(d == vec3<f32>(0.0))) {
        d = ray.dir;
    }
    return Ray(lens, d);
}

// A real collision (`PathTracer::free_path`'s result); `layer` MAX_PATH_LAYERS: none.
struct Hit {
    world: vec3<f32>,
    layer: u32,
    p: vec3<f32>,
    point: MediumPoint,
}

// Mirrors `PathTracer::free_path`: delta tracking against the majorants.
fn free_path(origin: vec3<f32>, dir: vec3<f32>) -> Hit {
    tracker_new(origin, dir);
    loop {
        let c = tracker_next_collision(BIG);
        if (!c.found) {
            break;
        }
        let world = origin + dir * c.t;
        let m = tracker_medium(c.t, world, rng_uniform());
        if (rng_uniform() * c.majorant < m.total) {
            if (m.layer == MAX_PATH_LAYERS) {
                break;
            }
            return Hit(world, m.layer, m.p, m.point);
        }
    }
    return Hit(vec3<f32>(0.0), MAX_PATH_LAYERS, vec3<f32>(0.0), MediumPoint(0.0, vec3<f32>(0.0)));
}

// Mirrors `PathTracer::transmittance`: ratio tracking over `distance` along `dir`.
fn transmittance(origin: vec3<f32>, dir: vec3<f32>, distance: f32) -> f32 {
    tracker_new(origin, dir);
    var tr = 1.0;
    loop {
        let c = tracker_next_collision(distance);
        if (!c.found) {
            break;
        }
        let world = origin + dir * c.t;
        let m = tracker_medium(c.t, world, 0.0);
        tr *= max(1.0 - m.total / c.majorant, 0.0);
        if (tr < 0.05) {
            // Russian roulette on the remaining weight keeps the estimate unbiased.
            if (rng_uniform() >= 0.5) {
                return 0.0;
            }
            tr *= 2.0;
        }
    }
    return tr;
}

// Mirrors `PathTracer::event`: the normal of a surface event, or zero for a medium event, at
// index point `p` of layer `layer`.
fn scatter_event(layer: u32, p: vec3<f32>, wo: vec3<f32>) -> vec3<f32> {
    let u = rng_uniform();
    if (path_frame.gradient_factor <= 0.0) {
        return vec3<f32>(0.0);
    }
    li = layer;
    let gm = medium_opacity_gradient(p);
    let p_surface = 1.0 - exp(-path_frame.gradient_factor * gm.w);
    if (u >= p_surface) {
        return vec3<f32>(0.0);
    }
    // The normal points out of the material (against the opacity gradient), towards `wo`.
    var n = normalize_or_zero(-gm.xyz);
    if (dot(n, wo) < 0.0) {
        n = -n;
    }
    return n;
}

// Mirrors `PathTracer::sample`: one path sample of pixel (x, y), linear premultiplied RGBA.
fn path_sample(x: u32, y: u32, sample: u32) -> vec4<f32> {
    rng_new(path_frame.seed, y * path_frame.width + x, sample);
    let cam = camera_ray(x, y);
    var origin = cam.origin;
    var dir = cam.dir;
    var radiance = vec3<f32>(0.0);
    var beta = vec3<f32>(1.0);
    var alpha = 0.0;
    let g = path_frame.anisotropy;
    for (var bounce = 0u; bounce <= path_frame.max_bounces; bounce++) {
        if (bounce > 0u) {
            rng_bounce(bounce);
        }
        let hit = free_path(origin, dir);
        if (hit.layer == MAX_PATH_LAYERS) {
            if (bounce > 0u || path_frame.show_environment != 0u) {
                if (path_frame.has_environment != 0u) {
                    radiance += beta * environment_radiance(dir);
                }
            }
            if (bounce == 0u && path_frame.show_environment != 0u) {
                alpha = 1.0;
            }
            break;
        }
        if (bounce == 0u) {
            alpha = 1.0;
        }
        let wo = -dir;
        let n = scatter_event(hit.layer, hit.p, wo);
        let surface = any(n != vec3<f32>(0.0));
        // Next-event estimation towards every light.
        for (var l = 0u; l < path_frame.light_count; l++) {
            let u = rng_uniform();
            let v = rng_uniform();
            let ls = light_sample(path_lights[l], hit.world, u, v);
            if (!ls.ok) {
                continue;
            }
            var f: vec3<f32>;
            if (surface) {
                f = surface_eval_cos(hit.point.albedo, n, wo, ls.wi);
            } else {
                f = hit.point.albedo * hg_eval(g, dot(dir, ls.wi));
            }
            if (all(f <= vec3<f32>(0.0))) {
                continue;
            }
            let tr = transmittance(hit.world, ls.wi, ls.distance);
            if (tr > 0.0) {
                radiance += beta * f * ls.weight * tr;
            }
        }
        if (bounce == path_frame.max_bounces) {
            break;
        }
        // The next direction.
        let u0 = rng_uniform();
        let u1 = rng_uniform();
        let u2 = rng_uniform();
        var next: vec3<f32>;
        if (!surface) {
            beta *= hit.point.albedo;
            next = hg_sample(g, dir, u1, u2);
        } else {
            let wi = surface_sample(n, wo, u0, u1, u2);
            if (all(wi == vec3<f32>(0.0))) {
                break;
            }
            let pdf = surface_pdf(n, wo, wi);
            if (pdf <= 0.0) {
                break;
            }
            beta *= surface_eval_cos(hit.point.albedo, n, wo, wi) / pdf;
            next = wi;
        }
        if (bounce >= 3u) {
            let q = min(max(max(beta.x, beta.y), max(beta.z, 0.0)), 1.0);
            if (rng_uniform() >= q) {
                break;
            }
            beta = beta / q;
        }
        origin = hit.world;
        dir = next;
    }
    return vec4<f32>(radiance, alpha);
}

// One pass: `spp` samples from `first_sample` for each pixel of the band from `row0`, added to
// the pixel's sum (mirrors `Progressive::pass`).
@compute @workgroup_size(8, 8, 1)
fn main_path(@builtin(global_invocation_id) id: vec3<u32>) {
    let x = id.x;
    let y = id.y + path_frame.row0;
    if (x >= path_frame.width || y >= path_frame.height) {
        return;
    }
    var acc = vec4<f32>(0.0);
    for (var s = 0u; s < path_frame.spp; s++) {
        acc += path_sample(x, y, path_frame.first_sample + s);
    }
    let pixel = y * path_frame.width + x;
    path_sum[pixel] = path_sum[pixel] + acc;
}
