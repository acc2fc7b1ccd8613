//! Wall-clock times of the stages of the last frame (for profiling: `gpu_bench` prints them).

use std::time::Instant;

/// Where the last frame's time went, in milliseconds of wall clock. GPU time is the wait: the
/// renderer submits and then blocks on the device, so `wait_ms` is the dispatch's run time plus
/// the copy of the image into the readback buffer (wgpu's timestamp queries would split it
/// further, where an adapter offers them).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameTimes {
    /// Host preparation: the frame plan, uploads of what changed (volume, table, skip flags).
    pub prepare_ms: f64,
    /// Recording and submitting the dispatch (all bands; a cancellable frame waits between them).
    pub submit_ms: f64,
    /// Waiting for the GPU to finish the frame.
    pub wait_ms: f64,
    /// Mapping the readback buffer and copying the image out.
    pub readback_ms: f64,
}

pub(super) fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}
