//! Integration tests of the GPU ray caster (one test binary, as in voxray-cpu). GPU tests run on
//! Mesa's software Vulkan driver where there is one (see `common::context`) and pass as skipped,
//! with a printed reason, where there is no adapter at all.

mod common;
mod frames;
mod frog;
mod parity;
mod scenes;
mod shaders;
