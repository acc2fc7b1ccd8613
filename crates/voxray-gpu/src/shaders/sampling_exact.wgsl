// The exact sampling mode, every module's but the fast one's (voxel_filtered.wgsl): each trilinear
// sample blends its 8 voxels by hand, as the CPU does, so the image does not depend on an
// adapter's filtering precision. Joined right after the prelude.

const FAST_SAMPLING: bool = false;

// The fast prelude's hardware-filtered sample; never called here (FAST_SAMPLING is false), it
// only keeps the callers' dead branch well-typed.
fn filtered_trilinear(x: vec3<f32>) -> f32 {
    return 0.0;
}
