// Voxel access for the fast sampling mode (`Sampling::Fast`, shaders.rs `compose_filtered`): a
// single volume in a filterable format (uint8 as R8Unorm, uint16 as R16Unorm, every other type as
// R32Float where the adapter filters it) read through a linear sampler, so that a trilinear sample
// is one `textureSampleLevel` that the texture unit interpolates, at the adapter's filtering
// precision rather than with the CPU's f32 blend. Single voxels (`fetch`) stay exact: a
// normalized texel is scaled back and rounded to the integer voxel it holds. Joined after
// frame.wgsl instead of the exact preludes and sampling_exact.wgsl.

@group(0) @binding(0) var volume_texels: texture_3d<f32>;
// Linear filtering, clamp-to-edge addressing (`context.rs`).
@group(0) @binding(9) var volume_linear: sampler;

// A texel times this is the voxel value: 255 (R8Unorm), 65535 (R16Unorm) or 1 (R32Float). Set per
// pipeline (`FilteredFormat::texel_scale`), so the compiler sees a constant.
override TEXEL_SCALE: f32 = 1.0;

// Whether trilinear samples come from the texture unit (here) or are blended by hand
// (sampling_exact.wgsl).
const FAST_SAMPLING: bool = true;

// Mirrors `Sampler::fetch`: the voxel at integer index `ijk` as f32, exactly.
fn fetch(ijk: vec3<i32>) -> f32 {
    let texel = textureLoad(volume_texels, ijk, 0).x;
    if (TEXEL_SCALE == 1.0) {
        return texel;
    }
    return round(texel * TEXEL_SCALE);
}

// The trilinear sample at index-space `x`, already clamped to the point bounds as
// `Sampler::trilinear` clamps it: voxel `i` is at index `i` on the CPU and its texel's centre is
// at `(i + 0.5) / n` in texture coordinates.
fn filtered_trilinear(x: vec3<f32>) -> f32 {
    let texel = x + vec3<f32>(layers[li].texel_origin) + vec3<f32>(0.5);
    let uvw = texel / vec3<f32>(textureDimensions(volume_texels));
    return textureSampleLevel(volume_texels, volume_linear, uvw, 0.0).x * TEXEL_SCALE;
}

// Single volumes have no masks (`voxel_scene.wgsl` reads the hidden bits of masked layers).
fn mask_bit(slot: u32, ijk: vec3<i32>) -> bool {
    return false;
}

// Never read here (`PACKED_CELLS` is false in this module): it only keeps sample.wgsl's packed
// branch well-typed.
fn fetch_quad(ijk: vec3<i32>) -> vec4<f32> {
    return vec4<f32>(0.0);
}
