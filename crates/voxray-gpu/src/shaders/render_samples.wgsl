// Where a ray samples, and what it reads there: the sample grid anchored on the ray (partial end
// segments included), the scalar of the layer's interpolation mode and its world-space gradient.
// The port of voxray-core's `render::samples` (`SampleGrid`) and `RayCaster::scalar`/
// `scalar_gradient`/`world_gradient`.

// Mirrors `render::SampleGrid`.
struct SampleGrid {
    span: Span,
    k0: i32,
    k1: i32,
    base: vec3<f32>,
    dp: vec3<f32>,
}

// Mirrors the set-up of the grid in `RayCaster::march_runs`.
fn sample_grid(span: Span) -> SampleGrid {
    let step = layers[li].step;
    // A tolerance of 1e-4 steps keeps samples that lie on the interval's ends up to rounding.
    let k0 = i32(ceil((span.ta - span.anchor) / step - 1e-4));
    let k1 = i32(floor((span.tb - span.anchor) / step + 1e-4));
    return SampleGrid(span, k0, k1, span.oi + span.anchor * span.di, span.di * step);
}

// The last sample of the grid: one sample for the whole interval when it holds no grid point
// (`march_runs` then visits `k0` alone).
fn last_sample(g: SampleGrid) -> i32 {
    return max(g.k0, g.k1);
}

// Mirrors the run search of `next_visible_run` / `next_extreme_run` over one block: the last
// sample of `g` before the ray leaves the skip block holding `p` (where `BlockWalk` finds it
// leaves), and at least `k`, the sample at `p`. The samples after `k` up to it lie in the same
// block (up to rounding, which the block's border voxel covers), so a caller that leaves out
// sample `k` for its block leaves them out too and goes on after the one returned.
fn skip_block_end(g: SampleGrid, p: vec3<f32>, k: i32) -> i32 {
    let size = f32(layers[li].skip_block);
    let lo = vec3<f32>(skip_block_of(p)) * size;
    let hi = lo + vec3<f32>(size);
    var t_exit = BIG;
    for (var a = 0u; a < 3u; a++) {
        let d = g.span.di[a];
        if (d > 0.0) {
            t_exit = min(t_exit, (hi[a] - g.span.oi[a]) / d);
        } else if (d < 0.0) {
            t_exit = min(t_exit, (lo[a] - g.span.oi[a]) / d);
        }
    }
    // The last grid point before the exit, clamped into the grid before the conversion.
    let before = ceil((t_exit - g.span.anchor) / layers[li].step) - 1.0;
    return i32(clamp(before, f32(k), f32(last_sample(g))));
}

// Mirrors the tuple `(position, t, segment length, is a full step)` of `SampleGrid::sample`.
struct Sample {
    p: vec3<f32>,
    t: f32,
    seg: f32,
    full: bool,
}

// Mirrors `SampleGrid::sample`.
fn grid_sample(g: SampleGrid, k: i32) -> Sample {
    let step = layers[li].step;
    let kf = f32(k);
    let t = g.span.anchor + kf * step;
    if (k != g.k0 && k != g.k1) {
        // The common case: a full step, position straight from k.
        return Sample(g.base + kf * g.dp, t, step, true);
    }
    let ta = g.span.ta;
    let tb = g.span.tb;
    var tt: f32;
    var seg: f32;
    if (g.k1 < g.k0) {
        // No grid point in the interval: one sample in its middle for all of it.
        tt = 0.5 * (ta + tb);
        seg = tb - ta;
    } else {
        let seg_start = select(t - 0.5 * step, ta, k == g.k0);
        let seg_end = select(t + 0.5 * step, tb, k == g.k1);
        // The ends may sit a rounding error outside the interval; clamp them onto it.
        tt = clamp(t, ta, tb);
        seg = max(seg_end - seg_start, 0.0);
    }
    return Sample(g.span.oi + tt * g.span.di, tt, seg, false);
}

// Mirrors `RayCaster::scalar`.
fn scalar(p: vec3<f32>) -> f32 {
    if (layer_interpolation() == INTERPOLATION_NEAREST) {
        return sampler_nearest(p);
    }
    if (layer_interpolation() == INTERPOLATION_SMOOTH_LABELS) {
        return dominant_label(sampler_cell(p));
    }
    return sampler_trilinear(p);
}

// Mirrors `RayCaster::world_gradient`.
fn world_gradient(g: vec3<f32>) -> vec3<f32> {
    let m0 = layers[li].world_grad_0;
    let m1 = layers[li].world_grad_1;
    let m2 = layers[li].world_grad_2;
    return vec3<f32>(
        m0.x * g.x + m0.y * g.y + m0.z * g.z,
        m1.x * g.x + m1.y * g.y + m1.z * g.z,
        m2.x * g.x + m2.y * g.y + m2.z * g.z,
    );
}

// Mirrors `RayCaster::scalar_gradient` (smooth labels take the linear mode's).
fn scalar_gradient(p: vec3<f32>) -> vec3<f32> {
    if (layer_interpolation() == INTERPOLATION_NEAREST) {
        return world_gradient(voxel_gradient(nearest_index(p)));
    }
    if (FAST_SAMPLING) {
        return world_gradient(fast_cell_gradient(p));
    }
    return world_gradient(cell_gradient(sampler_cell(p)));
}
