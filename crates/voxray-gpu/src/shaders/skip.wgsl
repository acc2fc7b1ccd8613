// Empty-space skipping data: the "block holds one value" flags of the volume's `MinMaxGrid`, which
// the smooth label mode reads (the GPU does not skip empty space yet). The port of the block
// queries of voxray-core's `skip` module.

// `skip::BLOCK`: voxels per block edge.
const BLOCK: u32 = 8u;

// Whether the empty-space-skipping block holding `p` holds one value only (its range's min and
// max agree): `MinMaxGrid::block_of`, `linear` and `ranges`, as flags in `label_data`.
fn block_is_uniform(p: vec3<f32>) -> bool {
    let nb = layers[li].blocks;
    let b = min(vec3<u32>(max(p, vec3<f32>(0.0))) / BLOCK, nb - vec3<u32>(1u));
    return label_data[layers[li].blocks_offset + (b.z * nb.y + b.y) * nb.x + b.x].x != 0u;
}
