// Transfer functions: the lookup table (the core's own `ScalarLut` entries, uploaded as they are),
// opacity correction, and the piecewise gradient-opacity functions evaluated as `Piecewise::eval`
// does. The port of voxray-core's `transfer` module (`transfer::lut`, `transfer::function`).

// Mirrors `transfer::LutEntry`.
struct LutEntry {
    rgb: vec3<f32>,
    alpha_step: f32,
    alpha: f32,
}

// Mirrors `ScalarLut::locate`: (entry below, entry above, weight of the one above).
struct Located {
    i: u32,
    j: u32,
    t: f32,
}

fn lut_locate(v: f32) -> Located {
    let x = min(max((v - layers[li].lut_lo) * layers[li].lut_scale, 0.0), layers[li].lut_last);
    if (layers[li].lut_labels != 0u) {
        // Labels are never blended: the nearest integer id decides.
        let i = u32(x + 0.5);
        return Located(layers[li].lut_offset + i, layers[li].lut_offset + i, 0.0);
    }
    let i = u32(x);
    let j = min(i + 1u, u32(layers[li].lut_last));
    return Located(layers[li].lut_offset + i, layers[li].lut_offset + j, x - f32(i));
}

// Mirrors `ScalarLut::lookup` (and `LutEntry::lerp`).
fn lut_lookup(v: f32) -> LutEntry {
    let l = lut_locate(v);
    let a = lut_rgba[l.i];
    let b = lut_rgba[l.j];
    let aa = lut_alpha[l.i];
    let ab = lut_alpha[l.j];
    return LutEntry(a.xyz + (b.xyz - a.xyz) * l.t, a.w + (b.w - a.w) * l.t, aa + (ab - aa) * l.t);
}

// Mirrors `ScalarLut::lookup_step`: (r, g, b, alpha corrected for a full step).
fn lut_lookup_step(v: f32) -> vec4<f32> {
    let l = lut_locate(v);
    let a = lut_rgba[l.i];
    let b = lut_rgba[l.j];
    return a + (b - a) * l.t;
}

// Mirrors `ScalarLut::lookup_alpha`.
fn lut_lookup_alpha(v: f32) -> f32 {
    let l = lut_locate(v);
    let a = lut_alpha[l.i];
    let b = lut_alpha[l.j];
    return a + (b - a) * l.t;
}

// Mirrors `transfer::correct_opacity`.
fn correct_opacity(alpha: f32, length_over_unit: f32) -> f32 {
    if (alpha <= 0.0) {
        return 0.0;
    } else if (alpha >= 1.0) {
        return 1.0;
    }
    return 1.0 - pow(1.0 - alpha, length_over_unit);
}

// Mirrors `transfer::shape_segment` (in f32; the CPU evaluates it in f64).
fn shape_segment(s_in: f32, y1: f32, y2: f32, midpoint: f32, sharpness: f32) -> f32 {
    let m = clamp(midpoint, 1e-5, 1.0 - 1e-5);
    var s = select(0.5 + 0.5 * (s_in - m) / (1.0 - m), 0.5 * s_in / m, s_in < m);
    if (sharpness > 0.99) {
        return select(y2, y1, s < 0.5);
    }
    if (sharpness < 0.01) {
        return (1.0 - s) * y1 + s * y2;
    }
    if (s < 0.5) {
        s = 0.5 * pow(s * 2.0, 1.0 + 10.0 * sharpness);
    } else if (s > 0.5) {
        s = 1.0 - 0.5 * pow((1.0 - s) * 2.0, 1.0 + 10.0 * sharpness);
    }
    let ss = s * s;
    let sss = ss * s;
    let h1 = 2.0 * sss - 3.0 * ss + 1.0;
    let h2 = -2.0 * sss + 3.0 * ss;
    let h3 = sss - 2.0 * ss + s;
    let h4 = sss - ss;
    let slope = (y2 - y1) * (1.0 - sharpness);
    let v = h1 * y1 + h2 * y2 + h3 * slope + h4 * slope;
    return clamp(v, min(y1, y2), max(y1, y2));
}

// A gradient-opacity function: its `count` nodes (x, y, midpoint, sharpness) from `offset` of
// `aux` (the property's function) or of `label_data` (a label's own, as f32 bits).
struct GoFunction {
    in_smooth: bool,
    offset: u32,
    count: u32,
}

fn go_node(f: GoFunction, i: u32) -> vec4<f32> {
    if (f.in_smooth) {
        return bitcast<vec4<f32>>(label_data[f.offset + i]);
    }
    return aux[f.offset + i];
}

// The property's gradient-opacity function (count 0: none).
fn property_go() -> GoFunction {
    return GoFunction(false, layers[li].go_offset, layers[li].go_count);
}

// Mirrors `Piecewise::eval` (one channel) for a gradient-opacity function.
fn gradient_opacity_eval(f: GoFunction, x: f32) -> f32 {
    let first = go_node(f, 0u);
    let last = go_node(f, f.count - 1u);
    if (x <= first.x) {
        return first.y;
    }
    if (x >= last.x) {
        return last.y;
    }
    // First node with X > x (strict), as VTK searches; it exists since x < last.x.
    var hi = 1u;
    loop {
        if (hi >= f.count - 1u || go_node(f, hi).x > x) {
            break;
        }
        hi++;
    }
    let n1 = go_node(f, hi - 1u);
    let n2 = go_node(f, hi);
    let s = (x - n1.x) / (n2.x - n1.x);
    return shape_segment(s, n1.y, n2.y, n1.z, n1.w);
}
