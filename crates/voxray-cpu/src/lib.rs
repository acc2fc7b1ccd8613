//! # voxray-cpu
//! Runs voxray-core's [`PixelRenderer`] over the image on a rayon thread pool. All the maths is in
//! the core; this crate only decides which thread renders which pixels. Each pixel is a pure
//! function of the scene, so the image is the same bytes for any thread count.

use rayon::prelude::*;
use voxray_core::render::{with_pixel_renderer, PixelRenderer};
use voxray_core::scene::with_scene_renderer;
use voxray_core::{Error, Layer, RenderSettings, Result, SceneOptions, Volume, VolumeProperty};

/// Work items are square tiles: neighbouring rays read neighbouring voxels, so a compact tile
/// keeps its voxels in cache far better than a long row does. Small enough to balance two cores on
/// a partly empty image, large enough to amortise scheduling.
const TILE: usize = 16;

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
    on_threads(threads, || with_pixel_renderer(volume, property, settings, render_tiles))
}

/// Renders a scene of several volumes (see `voxray_core::scene`) with `threads` worker threads.
pub fn render_scene(
    layers: &[Layer<'_>],
    settings: &RenderSettings,
    options: &SceneOptions,
    threads: Option<usize>,
) -> Result<Image> {
    on_threads(threads, || with_scene_renderer(layers, settings, options, render_tiles))
}

/// Runs `run` on rayon's global pool (`None`) or on a pool of `n` threads.
fn on_threads(threads: Option<usize>, run: impl FnOnce() -> Result<Image> + Send) -> Result<Image> {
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
    let (tiles_x, tiles_y) = (width.div_ceil(TILE), height.div_ceil(TILE));
    // Each tile renders into its own buffer; the tiles are then copied into place. Every pixel is
    // a pure function of (x, y), so the bytes do not depend on which thread rendered which tile.
    let tiles: Vec<Vec<[f32; 4]>> = (0..tiles_x * tiles_y)
        .into_par_iter()
        .map(|tile| {
            let (x0, y0) = ((tile % tiles_x) * TILE, (tile / tiles_x) * TILE);
            let (x1, y1) = ((x0 + TILE).min(width), (y0 + TILE).min(height));
            let mut out = Vec::with_capacity((x1 - x0) * (y1 - y0));
            renderer.render_block(x0, y0, x1, y1, &mut out);
            out
        })
        .collect();
    let mut rgba = vec![[0f32; 4]; width * height];
    for (tile, pixels) in tiles.iter().enumerate() {
        let (x0, y0) = ((tile % tiles_x) * TILE, (tile / tiles_x) * TILE);
        let w = (x0 + TILE).min(width) - x0;
        for (row, chunk) in pixels.chunks(w).enumerate() {
            let start = (y0 + row) * width + x0;
            rgba[start..start + w].copy_from_slice(chunk);
        }
    }
    Image { width, height, rgba }
}
