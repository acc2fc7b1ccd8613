//! # voxray-core
//! The reference algorithms of voxray: the volume grid and its placement in the world, transfer
//! functions with VTK's semantics, a VTK-convention camera, sampling and the blend modes. It has no
//! threads, no GPU and no Python; `voxray-cpu` schedules [`render::PixelRenderer`] over tiles, and
//! the GPU port mirrors these functions.
//!
//! ## Conventions
//! - Voxels are point samples at integer index coordinates; see [`volume`] for memory order and
//!   `world_from_index`.
//! - Matrices are row-major and act on column vectors; `a_from_b` maps space `b` into space `a`.
//! - World distances (sample distance, opacity unit distance) are in world units, after
//!   `world_from_volume`.
//! - Colours are linear RGB in `[0, 1]`; images are premultiplied RGBA rows from the top.

pub mod camera;
pub mod error;
pub mod light;
pub mod lightrays;
pub mod mask;
pub mod math;
pub mod path;
pub mod plan;
pub mod property;
pub mod render;
pub mod sample;
pub mod scene;
pub mod simd;
pub mod skip;
pub mod transfer;
pub mod volume;
pub mod voxel;

pub use camera::Camera;
pub use error::{Error, Result};
pub use light::{AoSettings, EnvironmentMap, Light, Lighting, PathSettings, ShadowSettings, ToneMap};
pub use property::{
    BlendMode, ClassifyOrder, ClipPlane, Interpolation, Layer, Mask, Overlap, RenderSettings, SceneOptions, Shading,
    VolumeProperty,
};
pub use transfer::{Classifier, ColorFunction, LabelTable, MissingLabel, Node, Piecewise, PiecewiseFunction};
pub use volume::{Grid, Rescale, Volume};
pub use voxel::VoxelSlice;

/// Deterministic random numbers for the tests: streams of values in `[0, 1]` (the high half of a
/// 32-bit linear congruential generator, over 65535).
#[cfg(test)]
pub(crate) mod test_rng {
    fn lcg(mut x: u32) -> impl FnMut() -> u16 {
        move || {
            x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (x >> 16) as u16
        }
    }

    pub(crate) fn units_f32(seed: u32) -> impl FnMut() -> f32 {
        let mut next = lcg(seed);
        move || f32::from(next()) / 65535.0
    }

    pub(crate) fn units_f64(seed: u32) -> impl FnMut() -> f64 {
        let mut next = lcg(seed);
        move || f64::from(next()) / 65535.0
    }
}
