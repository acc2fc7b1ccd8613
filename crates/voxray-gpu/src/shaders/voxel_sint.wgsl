// Voxel access for volumes stored in native signed integer formats (int8 as R8Sint, int16 as
// R16Sint): no conversion on upload and every value exact in f32, as `Voxel::to_f32` gives it.
// Joined after frame.wgsl and voxel_bricks.wgsl (see shaders.rs).

@group(0) @binding(0) var volume_texels: texture_3d<i32>;

// Mirrors `Sampler::fetch`: the voxel at integer index `ijk` as f32.
fn fetch(ijk: vec3<i32>) -> f32 {
    // Through the page table when the volume is bricked (voxel_bricks.wgsl).
    if (BRICKED) {
        let t = brick_texel(ijk);
        return select(f32(textureLoad(volume_texels, t.texel, 0).x), t.value, t.constant);
    }
    return f32(textureLoad(volume_texels, ijk, 0).x);
}

// Single volumes have no masks (`voxel_scene.wgsl` reads the hidden bits of masked layers).
fn mask_bit(slot: u32, ijk: vec3<i32>) -> bool {
    return false;
}
