// Empty-space skipping: the block queries of voxray-core's `skip` module. Two uses:
// - the smooth label mode's "block holds one value" flags of the volume's `MinMaxGrid` (in
//   `label_data`), the shortcut of `RayCaster::classify_smooth_labels`;
// - skipping itself (`skip_data`, `Layer.skip_*`, host side in renderer/skip.rs): composite and
//   additive rays leave out the samples in the blocks of the fine grid that the frame's table
//   draws nothing of (`Visibility::fine`), MIP and MinIP rays those in the blocks of the coarse
//   grid whose maximum (minimum) cannot beat the running extreme. A sample keeps its position,
//   and one left out would have added nothing (its value lies in its block's range, which one
//   border voxel on each side keeps true up to rounding), so the image is the same bits.

// `skip::BLOCK`: voxels per block edge.
const BLOCK: u32 = 8u;

// Whether the empty-space-skipping block holding `p` holds one value only (its range's min and
// max agree): `MinMaxGrid::block_of`, `linear` and `ranges`, as flags in `label_data`.
fn block_is_uniform(p: vec3<f32>) -> bool {
    let nb = layers[li].blocks;
    let b = min(vec3<u32>(max(p, vec3<f32>(0.0))) / BLOCK, nb - vec3<u32>(1u));
    return label_data[layers[li].blocks_offset + (b.z * nb.y + b.y) * nb.x + b.x].x != 0u;
}

// Mirrors `MinMaxGrid::block_of` on the current layer's skip grid. The block edge is a power of
// two (`skip::BLOCK`, `FINE_BLOCK`, or 1 without skipping; asserted where renderer/skip.rs sets
// it), so the division is a shift: an integer division is a scalar divide per lane and axis on a
// CPU (lavapipe), a large part of a MIP sample's cost (bench/RESULTS.md, Session 19).
fn skip_block_of(p: vec3<f32>) -> vec3<u32> {
    let nb = layers[li].skip_blocks;
    let shift = vec3<u32>(countTrailingZeros(layers[li].skip_block));
    return min(vec3<u32>(max(p, vec3<f32>(0.0))) >> shift, nb - vec3<u32>(1u));
}

// The current layer's skip entry of block `b` (`MinMaxGrid::linear`).
fn skip_entry(b: vec3<u32>) -> u32 {
    let nb = layers[li].skip_blocks;
    return skip_data[layers[li].skip_offset + (b.z * nb.y + b.y) * nb.x + b.x];
}

// Whether a composite or additive sample at `p` lies in a block the table draws nothing of
// (`next_visible_run`'s test).
fn skip_transparent(p: vec3<f32>) -> bool {
    return layers[li].skip_mode == SKIP_TRANSPARENT && skip_entry(skip_block_of(p)) == 0u;
}

// Whether no sample in the block holding `p` can beat the running extreme `best`
// (`next_extreme_run`'s test, `skip::beats` on the block's bound).
fn skip_cannot_beat(p: vec3<f32>, best: f32, maximum: bool) -> bool {
    let mode = select(SKIP_MINIMUM, SKIP_MAXIMUM, maximum);
    if (layers[li].skip_mode != mode) {
        return false;
    }
    let bound = bitcast<f32>(skip_entry(skip_block_of(p)));
    return !select((bound < best), (bound > best), maximum);
}
