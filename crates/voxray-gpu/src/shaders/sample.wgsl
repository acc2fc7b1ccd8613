// Sampling a volume: cells, trilinear and nearest interpolation, voxel and cell gradients. The port
// of voxray-core's `sample` module (`Sampler`, `Cell`, the trilinear helpers). Voxels come from
// the prelude's `fetch`.

// Whether each texel of the volume holds the 2 x 2 voxels of its z-slice that a cell's near (or
// far) face reads (`fetch_quad`; packed.rs): a cell is then 2 texel reads instead of 8, the cost
// of most of a sample on lavapipe (bench/RESULTS.md, Session 19). Set per pipeline; the values
// are the same voxels, so the image is the same bits.
override PACKED_CELLS: bool = false;

// Mirrors `volume::Cell`.
struct Cell {
    values: array<f32, 8>,
    frac: vec3<f32>,
    base: vec3<i32>,
}

// Mirrors `volume::clamp_index` (per component).
fn clamp_index(x: vec3<f32>, max_index: vec3<f32>) -> vec3<f32> {
    return min(max(x, vec3<f32>(0.0)), max_index);
}

// The voxel at `ijk` of the current layer (`Sampler::fetch`).
fn voxel(ijk: vec3<i32>) -> f32 {
    return fetch(layers[li].texel_origin + ijk);
}

// Offset of corner `c` of a cell: `Sampler::corner_offset` in index form (no offset along an
// axis of one voxel).
fn corner_offset(c: u32) -> vec3<i32> {
    let step = select(vec3<i32>(0), vec3<i32>(1), layers[li].dims > vec3<i32>(1));
    return vec3<i32>(i32(c & 1u), i32((c >> 1u) & 1u), i32((c >> 2u) & 1u)) * step;
}

// Mirrors `Sampler::cell`.
fn sampler_cell(p: vec3<f32>) -> Cell {
    var cell: Cell;
    let x = clamp_index(p, layers[li].max_index);
    let max_base = max(layers[li].dims - vec3<i32>(2), vec3<i32>(0));
    // `floor_index`: truncation, which is floor for x >= 0.
    let b = min(vec3<i32>(x), max_base);
    cell.base = b;
    cell.frac = x - vec3<f32>(b);
    if (PACKED_CELLS) {
        // Corners 0-3 (z) and 4-7 (z + 1) in `corner_offset`'s order, one texel each.
        let at = layers[li].texel_origin + b;
        let near = fetch_quad(at);
        let far = fetch_quad(at + corner_offset(4u));
        cell.values = array<f32, 8>(near.x, near.y, near.z, near.w, far.x, far.y, far.z, far.w);
        return cell;
    }
    for (var c = 0u; c < 8u; c++) {
        cell.values[c] = voxel(b + corner_offset(c));
    }
    return cell;
}

// Mirrors `volume::trilinear_weights`.
fn trilinear_weights(f: vec3<f32>) -> array<f32, 8> {
    let fx = f.x;
    let fy = f.y;
    let fz = f.z;
    let gx = 1.0 - fx;
    let gy = 1.0 - fy;
    let gz = 1.0 - fz;
    return array<f32, 8>(
        gx * gy * gz, fx * gy * gz, gx * fy * gz, fx * fy * gz,
        gx * gy * fz, fx * gy * fz, gx * fy * fz, fx * fy * fz,
    );
}

// Mirrors `volume::trilinear_blend`.
fn trilinear_blend(c: array<f32, 8>, f: vec3<f32>) -> f32 {
    let x00 = c[0] + (c[1] - c[0]) * f.x;
    let x10 = c[2] + (c[3] - c[2]) * f.x;
    let x01 = c[4] + (c[5] - c[4]) * f.x;
    let x11 = c[6] + (c[7] - c[6]) * f.x;
    let y0 = x00 + (x10 - x00) * f.y;
    let y1 = x01 + (x11 - x01) * f.y;
    return y0 + (y1 - y0) * f.z;
}

// Mirrors `volume::trilinear_gradient`.
fn trilinear_gradient(c: array<f32, 8>, f: vec3<f32>) -> vec3<f32> {
    let fx = f.x;
    let fy = f.y;
    let fz = f.z;
    let gx = 1.0 - fx;
    let gy = 1.0 - fy;
    let gz = 1.0 - fz;
    let dx = gy * gz * (c[1] - c[0]) + fy * gz * (c[3] - c[2]) + gy * fz * (c[5] - c[4]) + fy * fz * (c[7] - c[6]);
    let dy = gx * gz * (c[2] - c[0]) + fx * gz * (c[3] - c[1]) + gx * fz * (c[6] - c[4]) + fx * fz * (c[7] - c[5]);
    let dz = gx * gy * (c[4] - c[0]) + fx * gy * (c[5] - c[1]) + gx * fy * (c[6] - c[2]) + fx * fy * (c[7] - c[3]);
    return vec3<f32>(dx, dy, dz);
}

// Mirrors `Sampler::nearest_index`.
fn nearest_index(p: vec3<f32>) -> vec3<i32> {
    return min(vec3<i32>(clamp_index(p, layers[li].max_index) + vec3<f32>(0.5)), layers[li].dims - vec3<i32>(1));
}

// Mirrors `Sampler::nearest`.
fn sampler_nearest(p: vec3<f32>) -> f32 {
    return voxel(nearest_index(p));
}

// Mirrors `Sampler::trilinear` (in the fast sampling mode, by the texture unit).
fn sampler_trilinear(p: vec3<f32>) -> f32 {
    if (FAST_SAMPLING) {
        return filtered_trilinear(clamp_index(p, layers[li].max_index));
    }
    let c = sampler_cell(p);
    return trilinear_blend(c.values, c.frac);
}

// Mirrors `Sampler::voxel_difference`: the central difference along `axis` at voxel `ijk`, and
// the exact one-sided difference at the faces.
fn voxel_difference(ijk: vec3<i32>, axis: u32, center: f32) -> f32 {
    let n = layers[li].dims[axis];
    if (n < 2) {
        return 0.0;
    }
    let lo = max(ijk[axis] - 1, 0);
    let hi = min(ijk[axis] + 1, n - 1);
    var q_lo = ijk;
    q_lo[axis] = lo;
    var q_hi = ijk;
    q_hi[axis] = hi;
    let f_lo = select(voxel(q_lo), center, lo == ijk[axis]);
    let f_hi = select(voxel(q_hi), center, hi == ijk[axis]);
    return (f_hi - f_lo) / f32(hi - lo);
}

// Mirrors `Sampler::voxel_gradient`.
fn voxel_gradient(ijk: vec3<i32>) -> vec3<f32> {
    let center = voxel(ijk);
    return vec3<f32>(voxel_difference(ijk, 0u, center), voxel_difference(ijk, 1u, center), voxel_difference(ijk, 2u, center));
}

// Mirrors `Sampler::cell_gradient` (with `Sampler::interior_cell_gradient` for cells with a
// voxel of margin on every side).
fn cell_gradient(cell: Cell) -> vec3<f32> {
    let w = trilinear_weights(cell.frac);
    let b = cell.base;
    let interior = all(b >= vec3<i32>(1)) && all(b + vec3<i32>(2) < layers[li].dims);
    var g = vec3<f32>(0.0);
    if (interior) {
        // Corner pairs (near, far) along each axis, in the corner order of `sampler_cell`;
        // `PAIRS` of `interior_cell_gradient`: along axis a the far corner is near + 2^a.
        let v = cell.values;
        // With packed cells the 24 voxels one before and one after the cell along each axis
        // are 10 texels: per axis, the `before` and `after` voxels of its 4 pairs in pair order.
        var befores: array<vec4<f32>, 3>;
        var afters: array<vec4<f32>, 3>;
        if (PACKED_CELLS) {
            let o = layers[li].texel_origin + b;
            let xm0 = fetch_quad(o + vec3<i32>(-1, 0, 0));
            let xm1 = fetch_quad(o + vec3<i32>(-1, 0, 1));
            let xp0 = fetch_quad(o + vec3<i32>(1, 0, 0));
            let xp1 = fetch_quad(o + vec3<i32>(1, 0, 1));
            let ym0 = fetch_quad(o + vec3<i32>(0, -1, 0));
            let ym1 = fetch_quad(o + vec3<i32>(0, -1, 1));
            let yp0 = fetch_quad(o + vec3<i32>(0, 1, 0));
            let yp1 = fetch_quad(o + vec3<i32>(0, 1, 1));
            befores = array<vec4<f32>, 3>(
                vec4<f32>(xm0.x, xm0.z, xm1.x, xm1.z),
                vec4<f32>(ym0.x, ym0.y, ym1.x, ym1.y),
                fetch_quad(o + vec3<i32>(0, 0, -1)),
            );
            afters = array<vec4<f32>, 3>(
                vec4<f32>(xp0.y, xp0.w, xp1.y, xp1.w),
                vec4<f32>(yp0.z, yp0.w, yp1.z, yp1.w),
                fetch_quad(o + vec3<i32>(0, 0, 2)),
            );
        }
        for (var a = 0u; a < 3u; a++) {
            var e = vec3<i32>(0);
            e[a] = 1;
            var acc = 0.0;
            for (var pair = 0u; pair < 4u; pair++) {
                // The 4 corners with bit `a` clear, in increasing order.
                let low = pair & ((1u << a) - 1u);
                let near = low | ((pair >> a) << (a + 1u));
                let far = near | (1u << a);
                var before: f32;
                var after: f32;
                if (PACKED_CELLS) {
                    before = befores[a][pair];
                    after = afters[a][pair];
                } else {
                    let at = b + corner_offset(near);
                    before = voxel(at - e);
                    after = voxel(at + 2 * e);
                }
                acc += w[near] * (v[far] - before) + w[far] * (after - v[near]);
            }
            g[a] = 0.5 * acc;
        }
        return g;
    }
    let last = layers[li].dims - vec3<i32>(1);
    for (var c = 0u; c < 8u; c++) {
        let ijk = min(b + vec3<i32>(i32(c & 1u), i32((c >> 1u) & 1u), i32((c >> 2u) & 1u)), last);
        let wc = w[c];
        for (var a = 0u; a < 3u; a++) {
            g[a] += wc * voxel_difference(ijk, a, cell.values[c]);
        }
    }
    return g;
}

// `cell_gradient` of the cell at `p` in the fast sampling mode: for a cell with a voxel of margin
// on every side it is half the difference of the trilinear samples one voxel either side along
// each axis (the same weights blend the corners' central differences), 6 filtered samples instead
// of 32 voxels; other cells take `cell_gradient` itself (its faces' one-sided differences).
fn fast_cell_gradient(p: vec3<f32>) -> vec3<f32> {
    let x = clamp_index(p, layers[li].max_index);
    let b = min(vec3<i32>(x), max(layers[li].dims - vec3<i32>(2), vec3<i32>(0)));
    if (all(b >= vec3<i32>(1)) && all(b + vec3<i32>(2) < layers[li].dims)) {
        let ex = vec3<f32>(1.0, 0.0, 0.0);
        let ey = vec3<f32>(0.0, 1.0, 0.0);
        let ez = vec3<f32>(0.0, 0.0, 1.0);
        return 0.5 * vec3<f32>(
            filtered_trilinear(x + ex) - filtered_trilinear(x - ex),
            filtered_trilinear(x + ey) - filtered_trilinear(x - ey),
            filtered_trilinear(x + ez) - filtered_trilinear(x - ez),
        );
    }
    return cell_gradient(sampler_cell(p));
}
