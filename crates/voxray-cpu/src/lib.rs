//! # voxray-cpu
//! Runs voxray-core's [`PixelRenderer`] over the image on a rayon thread pool. All the maths is in
//! the core; this crate only decides which thread renders which pixels. Each pixel is a pure
//! function of the scene, so the image is the same bytes for any thread count.

use rayon::prelude::*;
use voxray_core::render::{with_pixel_renderer, PixelRenderer};
use voxray_core::{Error, RenderSettings, Result, Volume, VolumeProperty};

/// Rows per work item: small enough to balance two cores on a partly empty image, large enough
/// to amortise scheduling.
const ROWS_PER_TASK: usize = 4;

/// More threads than this only cost start-up time (a render with an explicit count starts its
/// own pool), and a typo like 1_000_000 would otherwise spawn until the OS gives up.
pub const MAX_THREADS: usize = 256;

/// A rendered image: premultiplied RGBA, `width * height` pixels, rows from the top.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub rgba: Vec<[f32; 4]>,
}

/// Renders `volume` with `threads` worker threads (`None`: rayon's global pool, one per core).
pub fn render(
    volume: &Volume<'_>,
    property: &VolumeProperty,
    settings: &RenderSettings,
    threads: Option<usize>,
) -> Result<Image> {
    let run = || with_pixel_renderer(volume, property, settings, render_tiles);
    match threads {
        None => run(),
        Some(n) if n == 0 || n > MAX_THREADS => {
            Err(Error::setting("threads", format!("{n}: give between 1 and {MAX_THREADS} threads (default: one per core)")))
        }
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|e| Error::setting("threads", format!("cannot start {n} threads: {e}")))?
            .install(run),
    }
}

fn render_tiles(renderer: &dyn PixelRenderer) -> Image {
    let (width, height) = renderer.size();
    let mut rgba = vec![[0f32; 4]; width * height];
    rgba.par_chunks_mut(width * ROWS_PER_TASK).enumerate().for_each(|(task, rows)| {
        for (n, pixel) in rows.iter_mut().enumerate() {
            let y = task * ROWS_PER_TASK + n / width;
            *pixel = renderer.render_pixel(n % width, y);
        }
    });
    Image { width, height, rgba }
}
