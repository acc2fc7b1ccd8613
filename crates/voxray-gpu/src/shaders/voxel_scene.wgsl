// Voxel access for scenes of several volumes: up to 4 textures of each sample type, each in its
// native format (see upload.rs), and the hidden bits of masked layers (R8Uint textures in the
// uint slots). A layer's `texture_slot` is 4 * kind + n (kind 0 float, 1 uint, 2 sint).
// Joined after frame.wgsl (see shaders.rs), whose `layers` and `li` it reads.

@group(0) @binding(10) var volume_f0: texture_3d<f32>;
@group(0) @binding(11) var volume_f1: texture_3d<f32>;
@group(0) @binding(12) var volume_f2: texture_3d<f32>;
@group(0) @binding(13) var volume_f3: texture_3d<f32>;
@group(0) @binding(14) var volume_u0: texture_3d<u32>;
@group(0) @binding(15) var volume_u1: texture_3d<u32>;
@group(0) @binding(16) var volume_u2: texture_3d<u32>;
@group(0) @binding(17) var volume_u3: texture_3d<u32>;
@group(0) @binding(18) var volume_i0: texture_3d<i32>;
@group(0) @binding(19) var volume_i1: texture_3d<i32>;
@group(0) @binding(20) var volume_i2: texture_3d<i32>;
@group(0) @binding(21) var volume_i3: texture_3d<i32>;

// The texel at `ijk` of texture slot `slot`, as f32 (every supported format is exact in f32).
fn slot_texel(slot: u32, ijk: vec3<i32>) -> f32 {
    switch (slot) {
        case 0u: {
            return textureLoad(volume_f0, ijk, 0).x;
        }
        case 1u: {
            return textureLoad(volume_f1, ijk, 0).x;
        }
        case 2u: {
            return textureLoad(volume_f2, ijk, 0).x;
        }
        case 3u: {
            return textureLoad(volume_f3, ijk, 0).x;
        }
        case 4u: {
            return f32(textureLoad(volume_u0, ijk, 0).x);
        }
        case 5u: {
            return f32(textureLoad(volume_u1, ijk, 0).x);
        }
        case 6u: {
            return f32(textureLoad(volume_u2, ijk, 0).x);
        }
        case 7u: {
            return f32(textureLoad(volume_u3, ijk, 0).x);
        }
        case 8u: {
            return f32(textureLoad(volume_i0, ijk, 0).x);
        }
        case 9u: {
            return f32(textureLoad(volume_i1, ijk, 0).x);
        }
        case 10u: {
            return f32(textureLoad(volume_i2, ijk, 0).x);
        }
        case 11u: {
            return f32(textureLoad(volume_i3, ijk, 0).x);
        }
        default: {
            return 0.0;
        }
    }
}

// Mirrors `Sampler::fetch` for the current layer `layers[li]`.
fn fetch(ijk: vec3<i32>) -> f32 {
    return slot_texel(layers[li].texture_slot, ijk);
}

// Whether voxel `ijk` of a mask (its hidden bits in texture slot `slot`) is hidden.
fn mask_bit(slot: u32, ijk: vec3<i32>) -> bool {
    return slot_texel(slot, ijk) != 0.0;
}

// Never read here (`PACKED_CELLS` is false in this module): it only keeps sample.wgsl's packed
// branch well-typed.
fn fetch_quad(ijk: vec3<i32>) -> vec4<f32> {
    return vec4<f32>(0.0);
}
