// Classification of one sample: colour and segment opacity (both classify orders, the
// uniform-cell shortcut, gradient opacity, shading), and the smooth label mode's. The port of
// voxray-core's `render::classify`.

// Mirrors `RayCaster::gradient_opacity_factor`.
fn gradient_opacity_factor(f: GoFunction, g: vec3<f32>, scale: f32) -> f32 {
    let magnitude = sqrt(g.x * g.x + g.y * g.y + g.z * g.z) * scale;
    return gradient_opacity_eval(f, magnitude);
}

// Mirrors `RayCaster::label_gradient_opacity`: the label's own function, else the property's
// (count 0: none).
fn label_gradient_opacity(id: f32) -> GoFunction {
    // `ScalarLut::label_entry`: below the first entry there is no function at all.
    let x = (id - layers[li].lut_lo) * layers[li].lut_scale;
    if (!(x >= -0.5)) {
        return GoFunction(false, 0u, 0u);
    }
    let index = u32(x + 0.5);
    let base = layers[li].label_go_offset;
    if (base != NO_LABEL_GO) {
        if (f32(index) <= layers[li].lut_last) {
            let e = label_data[base + u32(index)];
            if (e.y > 0u) {
                return GoFunction(true, base + e.x, e.y);
            }
        }
    }
    return property_go();
}

// A sample classified but not yet shaded: its colour, opacity (0: transparent) and the vector
// `RayCaster::shade` takes as its normal. `classify` shades it, so that a module holds one
// inlined copy of the shading (with the lighting rays, the largest part of a lit module).
struct Classified {
    rgb: vec3<f32>,
    alpha: f32,
    gradient: vec3<f32>,
}

// A transparent sample (`None`).
fn transparent() -> Classified {
    return Classified(vec3<f32>(0.0), 0.0, vec3<f32>(0.0));
}

// Mirrors `RayCaster::classify_smooth_labels`: each label's indicator reconstructed with the
// cubic B-spline; visible matter where the visible labels' summed indicator passes 1/2 (soft
// edge of ±1/4); the dominant visible label's colour and opacity; shaded (by `classify`) with
// that label's indicator gradient.
fn classify_smooth_labels(p: vec3<f32>, seg: f32, full: bool) -> Classified {
    let shade_on = layer_shade();
    let cell = sampler_cell(p);
    let v0 = cell.values[0];
    var uniform_cell = true;
    for (var c = 1u; c < 8u; c++) {
        uniform_cell = uniform_cell && cell.values[c] == v0;
    }
    // Inside a region: the 8 corners agree and so does the whole block, whose range covers the
    // B-spline's support.
    if (uniform_cell && block_is_uniform(p)) {
        let e = lut_lookup(v0);
        if (e.alpha <= 0.0) {
            return transparent();
        }
        var a = e.alpha_step;
        if (!full) {
            a = correct_opacity(e.alpha, seg * layers[li].inv_unit);
        }
        let go = label_gradient_opacity(v0);
        if (go.count > 0u) {
            a *= gradient_opacity_eval(go, 0.0);
        }
        return Classified(e.rgb, max(a, 0.0), vec3<f32>(0.0));
    }
    let support = bspline_support(p);
    var visible_weight = 0.0;
    var has_best = false;
    var b = 0u;
    var e: LutEntry;
    for (var i = 0u; i < support.count; i++) {
        let ei = lut_lookup(support.ids[i]);
        if (ei.alpha > 0.0) {
            visible_weight += support.weights[i];
            if (!has_best || support.weights[i] > support.weights[b]) {
                has_best = true;
                b = i;
                e = ei;
            }
        }
    }
    if (!has_best) {
        return transparent();
    }
    let coverage = clamp((visible_weight - 0.5) * 2.0 + 0.5, 0.0, 1.0);
    if (coverage <= 0.0) {
        return transparent();
    }
    var alpha = e.alpha_step;
    if (!full) {
        alpha = correct_opacity(e.alpha, seg * layers[li].inv_unit);
    }
    alpha = coverage * alpha;
    let go = label_gradient_opacity(support.ids[b]);
    var gradient = vec3<f32>(0.0);
    // One label in the whole support: an exactly zero gradient (as the CPU), not rounding noise.
    if ((shade_on || go.count > 0u) && support.count > 1u) {
        gradient = world_gradient(support.gradients[b]);
    }
    if (go.count > 0u) {
        alpha *= gradient_opacity_factor(go, gradient, layers[li].mean_spacing);
    }
    if (alpha <= 0.0) {
        return transparent();
    }
    return Classified(e.rgb, alpha, gradient);
}

// The segment opacities below branch on `full` rather than `select` between the two: `select`
// evaluates both, and the partial segment's `correct_opacity` (a `pow`) on every sample was
// much of lavapipe's composite frame (bench/RESULTS.md, Session 18).

// Mirrors `RayCaster::classify`: the shaded colour and segment opacity of the sample at `p`
// standing for a segment `seg` long; opacity 0 when it is transparent (`None`).
fn classify(p: vec3<f32>, seg: f32, full: bool, to_eye: vec3<f32>) -> vec4<f32> {
    var c: Classified;
    if (layer_interpolation() == INTERPOLATION_SMOOTH_LABELS) {
        c = classify_smooth_labels(p, seg, full);
    } else {
        c = classify_scalar(p, seg, full);
    }
    if (c.alpha <= 0.0) {
        return vec4<f32>(0.0);
    }
    var color = c.rgb;
    if (layer_shade()) {
        color = shade(c.rgb, c.gradient, to_eye, p);
    }
    return vec4<f32>(color, c.alpha);
}

// The opacity of a sample of value `v` looked up after interpolating, whose full step's opacity is
// `step_alpha`: that, or for a partial segment `seg` long its own (`correct_opacity` of the
// table's alpha: a `pow` and a second lookup, only there).
fn segment_alpha(v: f32, step_alpha: f32, seg: f32, full: bool) -> f32 {
    if (full) {
        return step_alpha;
    }
    return correct_opacity(lut_lookup_alpha(v), seg * layers[li].inv_unit);
}

// `RayCaster::classify` of the scalar classifiers (continuous and label tables, nearest and
// linear, both orders), unshaded.
fn classify_scalar(p: vec3<f32>, seg: f32, full: bool) -> Classified {
    let shade_on = layer_shade();
    let has_go = layer_has_gradient_opacity();
    let linear = layer_interpolation() == INTERPOLATION_LINEAR;
    // Nearest sampling reads one voxel: both orders are the same (`RayCaster::composite`).
    let classify_first = linear && layer_classify_first();
    let needs_gradient = shade_on || has_go;
    var rgb: vec3<f32>;
    var alpha: f32;
    var cell: Cell;
    // The opacity gradient (index space) of classify-first shading, when there is one.
    var has_opacity_gradient = false;
    var opacity_gradient = vec3<f32>(0.0);
    // The fast sampling mode classifies one filtered sample (classify-first needs the corners).
    let filtered = FAST_SAMPLING && linear && !classify_first;
    if (filtered) {
        let v = sampler_trilinear(p);
        let e = lut_lookup_step(v);
        if (e.w <= 0.0) {
            return transparent();
        }
        alpha = segment_alpha(v, e.w, seg, full);
        rgb = e.xyz;
    } else if (linear) {
        cell = sampler_cell(p);
        let v0 = cell.values[0];
        var uniform_cell = true;
        for (var c = 1u; c < 8u; c++) {
            uniform_cell = uniform_cell && cell.values[c] == v0;
        }
        if (classify_first && uniform_cell) {
            // All 8 corners classify alike: one lookup, and the opacity gradient is zero.
            let e = lut_lookup(v0);
            if (e.alpha <= 0.0) {
                return transparent();
            }
            alpha = e.alpha_step;
            if (!full) {
                alpha = correct_opacity(e.alpha, seg * layers[li].inv_unit);
            }
            rgb = e.rgb;
            has_opacity_gradient = shade_on;
        } else if (classify_first) {
            let w = trilinear_weights(cell.frac);
            var alphas: array<f32, 8>;
            var a_sum = 0.0;
            var c_sum = vec3<f32>(0.0);
            for (var c = 0u; c < 8u; c++) {
                let e = lut_lookup(cell.values[c]);
                alphas[c] = e.alpha;
                let wa = w[c] * e.alpha;
                a_sum += wa;
                c_sum += wa * e.rgb;
            }
            if (a_sum <= 0.0) {
                return transparent();
            }
            let inv = 1.0 / a_sum;
            alpha = correct_opacity(min(a_sum, 1.0), seg * layers[li].inv_unit);
            rgb = c_sum * inv;
            // Label fields shade on the surface of the classified opacity.
            if (shade_on) {
                has_opacity_gradient = true;
                opacity_gradient = trilinear_gradient(alphas, cell.frac);
            }
        } else {
            let v = trilinear_blend(cell.values, cell.frac);
            let e = lut_lookup_step(v);
            if (e.w <= 0.0) {
                return transparent();
            }
            alpha = segment_alpha(v, e.w, seg, full);
            rgb = e.xyz;
        }
    } else {
        let e = lut_lookup(sampler_nearest(p));
        if (e.alpha <= 0.0) {
            return transparent();
        }
        alpha = e.alpha_step;
        if (!full) {
            alpha = correct_opacity(e.alpha, seg * layers[li].inv_unit);
        }
        rgb = e.rgb;
    }
    var scalar_grad = vec3<f32>(0.0);
    if (needs_gradient) {
        var g: vec3<f32>;
        if (filtered) {
            g = fast_cell_gradient(p);
        } else if (linear) {
            g = cell_gradient(cell);
        } else {
            g = voxel_gradient(nearest_index(p));
        }
        scalar_grad = world_gradient(g);
    }
    if (has_go) {
        alpha *= gradient_opacity_factor(property_go(), scalar_grad, layers[li].gradient_magnitude_scale);
    }
    if (alpha <= 0.0) {
        return transparent();
    }
    var g = scalar_grad;
    if (has_opacity_gradient) {
        g = world_gradient(opacity_gradient);
    }
    return Classified(rgb, alpha, g);
}
