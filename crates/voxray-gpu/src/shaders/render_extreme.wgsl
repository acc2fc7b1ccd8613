// Maximum and minimum intensity projection. The port of voxray-core's `render::extreme` (the
// serial path; the CPU's packets and guesses give the same pixel).

// An optional pixel (`Option<[f32; 4]>`).
struct MaybePixel {
    some: bool,
    rgba: vec4<f32>,
}

// Mirrors `RayCaster::extreme`: MIP (`maximum`) or MinIP, classified once with the uncorrected
// opacity; the pixel is (c·a, a), none when `mask` hides every sample.
fn extreme(span: Span, maximum: bool, mask: MaskRay) -> MaybePixel {
    var best = select(BIG, -BIG, maximum);
    var any_sample = false;
    let g = sample_grid(span);
    let last = last_sample(g);
    for (var k = g.k0; k <= last; k++) {
        let smp = grid_sample(g, k);
        if (mask_hidden(mask, smp.t)) {
            continue;
        }
        let p = smp.p;
        if (any_sample && skip_cannot_beat(p, best, maximum)) {
            // Nothing in this block beats the running extreme: on after its last sample.
            k = skip_block_end(g, p, k);
            continue;
        }
        // The sample itself: a test of the cell's corners against the running extreme first
        // (the blend is not needed when none can beat it) gives the same value but costs more
        // than the blend on lavapipe, which runs both sides of a branch.
        let s = scalar(p);
        best = select(min(best, s), max(best, s), maximum);
        any_sample = true;
        // Past the saturation value the classified pixel cannot change any more.
        if (maximum && !(best < layers[li].saturation_hi)) {
            break;
        }
        if (!maximum && !(best > layers[li].saturation_lo)) {
            break;
        }
    }
    if (!any_sample) {
        // Every sample was masked out.
        return MaybePixel(false, vec4<f32>(0.0));
    }
    let e = lut_lookup(best);
    return MaybePixel(true, vec4<f32>(e.rgb * e.alpha, e.alpha));
}
