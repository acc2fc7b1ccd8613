//! Where the last frame's time went (for profiling: `gpu_bench` prints it): wall-clock stage times,
//! and the GPU's own time of the frame's dispatches from timestamp queries, where the device has
//! them and the renderer was asked to time ([`GpuRenderer::set_gpu_timing`]).

use super::GpuRenderer;
use crate::context::GpuContext;
use std::time::Instant;

/// Where the last frame's time went, in milliseconds. The stage times are wall clock: the renderer
/// submits and then blocks on the device, so `wait_ms` is the dispatch's run time plus the copy of
/// the image into the readback buffer plus the driver's latency; `gpu_ms` is the GPU's own time.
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
    /// The GPU's time from the start of the frame's first compute pass to the end of its last, by
    /// timestamp queries: `None` unless timing is on and the device offers them.
    pub gpu_ms: Option<f64>,
}

pub(super) fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Bytes a timed frame's two timestamps take at the end of its readback buffer.
pub(super) const STAMP_BYTES: u64 = 2 * wgpu::QUERY_SIZE as u64;

/// The timestamp queries of timed frames: a frame writes the first one at the start of its first
/// compute pass and the second at the end of its last, resolves them here and copies them behind
/// the image in its readback buffer, so that one mapping reads both.
pub(super) struct GpuClock {
    queries: wgpu::QuerySet,
    resolved: wgpu::Buffer,
    /// Nanoseconds per timestamp tick.
    period_ns: f64,
}

impl GpuClock {
    /// `None` when the device was opened without `TIMESTAMP_QUERY` (the adapter lacks it).
    pub fn new(ctx: &GpuContext) -> Option<Self> {
        if !ctx.device.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
            return None;
        }
        let queries = ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("voxray frame timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count: 2,
        });
        let resolved = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("voxray resolved timestamps"),
            size: STAMP_BYTES,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        Some(GpuClock { queries, resolved, period_ns: f64::from(ctx.queue.get_timestamp_period()) })
    }

    /// The timestamp writes of a compute pass that is the frame's first and/or last.
    pub fn writes(&self, first: bool, last: bool) -> Option<wgpu::ComputePassTimestampWrites<'_>> {
        (first || last).then(|| wgpu::ComputePassTimestampWrites {
            query_set: &self.queries,
            beginning_of_pass_write_index: first.then_some(0),
            end_of_pass_write_index: last.then_some(1),
        })
    }

    /// Records the copy of the two timestamps to `offset` in `staging` (after the last pass).
    pub fn resolve(&self, encoder: &mut wgpu::CommandEncoder, staging: &wgpu::Buffer, offset: u64) {
        encoder.resolve_query_set(&self.queries, 0..2, &self.resolved, 0);
        encoder.copy_buffer_to_buffer(&self.resolved, 0, staging, offset, STAMP_BYTES);
    }

    /// The milliseconds between the two timestamps in `stamps` (the readback's last
    /// [`STAMP_BYTES`]); `None` if the GPU's counter went backwards (a reset between passes).
    pub fn ms(&self, stamps: &[u8]) -> Option<f64> {
        let tick = |i: usize| -> Option<u64> { Some(u64::from_le_bytes(stamps.get(i * 8..i * 8 + 8)?.try_into().ok()?)) };
        let ticks = tick(1)?.checked_sub(tick(0)?)?;
        Some(ticks as f64 * self.period_ns * 1e-6)
    }
}

impl GpuRenderer {
    /// Times each frame's dispatches on the GPU with timestamp queries (`FrameTimes::gpu_ms`), or
    /// stops; returns whether frames are timed (false when the device has no timestamp queries).
    /// Off by default: a timed frame resolves and copies two more values.
    pub fn set_gpu_timing(&mut self, on: bool) -> bool {
        self.clock = if on { GpuClock::new(&self.ctx) } else { None };
        self.clock.is_some()
    }
}
