// Label fields: the labels of a cell with their trilinear weights, the dominant label, and the
// cubic B-spline support of the smooth label mode. The port of voxray-core's `sample::labels`.

// Mirrors `render::label_weights`: the distinct labels of a cell's corners with their summed
// trilinear weights, in order of first appearance.
struct LabelWeights {
    ids: array<f32, 8>,
    sums: array<f32, 8>,
    n: u32,
}

fn label_weights(cell: Cell) -> LabelWeights {
    let w = trilinear_weights(cell.frac);
    var lw: LabelWeights;
    lw.n = 0u;
    for (var c = 0u; c < 8u; c++) {
        let v = cell.values[c];
        var found = false;
        for (var i = 0u; i < lw.n; i++) {
            if (lw.ids[i] == v) {
                lw.sums[i] += w[c];
                found = true;
                break;
            }
        }
        if (!found) {
            lw.ids[lw.n] = v;
            lw.sums[lw.n] = w[c];
            lw.n++;
        }
    }
    return lw;
}

// Mirrors `RayCaster::dominant_label`.
fn dominant_label(cell: Cell) -> f32 {
    let lw = label_weights(cell);
    var best = 0u;
    for (var i = 1u; i < lw.n; i++) {
        if (lw.sums[i] > lw.sums[best]) {
            best = i;
        }
    }
    return lw.ids[best];
}

// Mirrors `render::LabelSupport`: the distinct labels around a sample with their summed
// B-spline weights and weight gradients.
struct LabelSupport {
    ids: array<f32, 64>,
    weights: array<f32, 64>,
    gradients: array<vec3<f32>, 64>,
    count: u32,
}

// Mirrors `RayCaster::bspline_support`: the labels of the 4x4x4 voxels around `p` (clamped to
// the edge) with their summed cubic B-spline weights and the index-space gradients of those sums.
fn bspline_support(p: vec3<f32>) -> LabelSupport {
    var base: vec3<i32>;
    var w: array<vec4<f32>, 3>;
    var dw: array<vec4<f32>, 3>;
    for (var a = 0u; a < 3u; a++) {
        let x = min(max(p[a], 0.0), layers[li].max_index[a]);
        let f0 = i32(x);
        let f = x - f32(f0);
        base[a] = f0 - 1;
        let g = 1.0 - f;
        w[a] = vec4<f32>(
            g * g * g / 6.0,
            (3.0 * f * f * f - 6.0 * f * f + 4.0) / 6.0,
            (-3.0 * f * f * f + 3.0 * f * f + 3.0 * f + 1.0) / 6.0,
            f * f * f / 6.0,
        );
        dw[a] = vec4<f32>(-g * g / 2.0, (3.0 * f * f - 4.0 * f) / 2.0, (-3.0 * f * f + 2.0 * f + 1.0) / 2.0, f * f / 2.0);
    }
    let last = layers[li].dims - vec3<i32>(1);
    var out: LabelSupport;
    out.count = 0u;
    for (var dk = 0; dk < 4; dk++) {
        let k = clamp(base.z + dk, 0, last.z);
        for (var dj = 0; dj < 4; dj++) {
            let j = clamp(base.y + dj, 0, last.y);
            let wjk = w[1][dj] * w[2][dk];
            let djk_y = dw[1][dj] * w[2][dk];
            let djk_z = w[1][dj] * dw[2][dk];
            for (var di = 0; di < 4; di++) {
                let i = clamp(base.x + di, 0, last.x);
                let label = voxel(vec3<i32>(i, j, k));
                var slot = out.count;
                for (var n = 0u; n < out.count; n++) {
                    if (out.ids[n] == label) {
                        slot = n;
                        break;
                    }
                }
                if (slot == out.count) {
                    out.ids[slot] = label;
                    out.count++;
                }
                out.weights[slot] += w[0][di] * wjk;
                out.gradients[slot] += vec3<f32>(dw[0][di] * wjk, w[0][di] * djk_y, w[0][di] * djk_z);
            }
        }
    }
    return out;
}
