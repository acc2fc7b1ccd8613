//! Integration tests of the GPU ray caster (one test binary, as in voxray-cpu). GPU tests run on
//! Mesa's software Vulkan driver where there is one (see `common::context`) and pass as skipped,
//! with a printed reason, where there is no adapter at all, except under `CI=true`, where that
//! fails (`common::skip`).

mod bricks;
mod common;
mod fast;
mod frames;
mod frog;
mod layout;
mod lighting;
mod lit_passes;
mod packed;
mod parity;
mod path;
mod scenes;
mod shaders;
mod skipping;
