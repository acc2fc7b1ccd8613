// Label masks of scene layers: a mask layer's ray and whether it hides a sample. The port of
// voxray-core's `mask` module (`MaskRay`); the hidden bits are read with the prelude's `mask_bit`.
// Single-volume renders pass `no_mask()`.

// Mirrors `scene::MaskRay`: the mask layer's index-space ray, its dims, the texture slot of the
// masked layer's hidden bits (`voxel_scene.wgsl`), and what lies outside the mask layer.
// `enabled` false: nothing is hidden.
struct MaskRay {
    enabled: bool,
    oi: vec3<f32>,
    di: vec3<f32>,
    dims: vec3<i32>,
    slot: u32,
    outside_hidden: bool,
}

fn no_mask() -> MaskRay {
    var m: MaskRay;
    m.enabled = false;
    return m;
}

// Mirrors `MaskRay::hidden`: the nearest voxel's label decides; the label layer's voxels reach
// half a voxel beyond its point bounds.
fn mask_hidden(m: MaskRay, t: f32) -> bool {
    if (!m.enabled) {
        return false;
    }
    let x = floor(m.oi + t * m.di + vec3<f32>(0.5));
    if (!(all(x >= vec3<f32>(0.0)) && all(x < vec3<f32>(m.dims)))) {
        return m.outside_hidden;
    }
    return mask_bit(m.slot, vec3<i32>(x));
}
