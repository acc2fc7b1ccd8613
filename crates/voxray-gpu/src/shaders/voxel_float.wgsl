// Voxel access for volumes stored as R32Float (float32 data as it is; float64, uint32 and int32
// converted on upload with `Voxel::to_f32`, the conversion the CPU applies on every fetch, so the
// values are bit-identical). Joined after frame.wgsl and voxel_bricks.wgsl (see shaders.rs).

@group(0) @binding(0) var volume_texels: texture_3d<f32>;

// Mirrors `Sampler::fetch`: the voxel at integer index `ijk` as f32. Callers keep `ijk` inside
// the grid (clamp-to-edge addressing is done by the index maths, as on the CPU).
fn fetch(ijk: vec3<i32>) -> f32 {
    // Through the page table when the volume is bricked (voxel_bricks.wgsl).
    if (BRICKED) {
        let t = brick_texel(ijk);
        return select(textureLoad(volume_texels, t.texel, 0).x, t.value, t.constant);
    }
    return textureLoad(volume_texels, ijk, 0).x;
}

// The voxels (x, y), (x + 1, y), (x, y + 1), (x + 1, y + 1) of the z-slice of `ijk` (`+ 1` clamped
// to the last voxel), from the texel at `ijk` of a volume uploaded with packed cells
// (`PACKED_CELLS`, packed.rs); only read then, never for a bricked volume.
fn fetch_quad(ijk: vec3<i32>) -> vec4<f32> {
    return textureLoad(volume_texels, ijk, 0);
}

// Single volumes have no masks (`voxel_scene.wgsl` reads the hidden bits of masked layers).
fn mask_bit(slot: u32, ijk: vec3<i32>) -> bool {
    return false;
}
