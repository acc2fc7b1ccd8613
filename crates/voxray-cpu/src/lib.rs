//! # voxray-cpu
//! Runs voxray-core's [`PixelRenderer`] over the image on a rayon thread pool. All the maths is in
//! the core; this crate only decides which thread renders which pixels. Each pixel is a pure
//! function of the scene, so the image is the same bytes for any thread count. A [`Cancel`] flag
//! is checked before every tile, so a render stops within one tile's time of being cancelled.

pub mod path;

use rayon::prelude::*;
use voxray_core::render::partial::{with_partial_renderer, PartialImage, VolumeBox};
use voxray_core::render::{with_pixel_renderer, Cancel, PixelRenderer};
use voxray_core::scene::partial::with_partial_scene_renderer;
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
    render_cancellable(volume, property, settings, threads, &Cancel::new())
}

/// [`render`], stopping with [`Error::Cancelled`] once `cancel` is set.
pub fn render_cancellable(
    volume: &Volume<'_>,
    property: &VolumeProperty,
    settings: &RenderSettings,
    threads: Option<usize>,
    cancel: &Cancel,
) -> Result<Image> {
    on_threads(threads, || with_pixel_renderer(volume, property, settings, |r| render_tiles(r, cancel))?)
}

/// Renders a scene of several volumes (see `voxray_core::scene`) with `threads` worker threads.
pub fn render_scene(
    layers: &[Layer<'_>],
    settings: &RenderSettings,
    options: &SceneOptions,
    threads: Option<usize>,
) -> Result<Image> {
    render_scene_cancellable(layers, settings, options, threads, &Cancel::new())
}

/// [`render_scene`], stopping with [`Error::Cancelled`] once `cancel` is set.
pub fn render_scene_cancellable(
    layers: &[Layer<'_>],
    settings: &RenderSettings,
    options: &SceneOptions,
    threads: Option<usize>,
    cancel: &Cancel,
) -> Result<Image> {
    on_threads(threads, || with_scene_renderer(layers, settings, options, |r| render_tiles(r, cancel))?)
}

/// Renders a box's partial image (see `voxray_core::render::partial`) with `threads` worker
/// threads, tile by tile as a frame.
pub fn render_partial(
    layer: &Layer<'_>,
    settings: &RenderSettings,
    options: &SceneOptions,
    region: &VolumeBox,
    threads: Option<usize>,
    cancel: &Cancel,
) -> Result<PartialImage> {
    on_threads(threads, || with_partial_renderer(layer, settings, options, region, |r| Ok(render_tiles(r, cancel)?.rgba)))
}

/// Renders a box's partial image of a scene (see `voxray_core::scene::partial`: every layer's
/// array is the same box of one grid) with `threads` worker threads, tile by tile as a frame.
pub fn render_partial_scene(
    layers: &[Layer<'_>],
    settings: &RenderSettings,
    options: &SceneOptions,
    region: &VolumeBox,
    threads: Option<usize>,
    cancel: &Cancel,
) -> Result<PartialImage> {
    on_threads(threads, || with_partial_scene_renderer(layers, settings, options, region, |r| Ok(render_tiles(r, cancel)?.rgba)))
}

/// Runs `run` on rayon's global pool (`None`) or on a pool of `n` threads.
fn on_threads<R: Send>(threads: Option<usize>, run: impl FnOnce() -> Result<R> + Send) -> Result<R> {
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

fn render_tiles(renderer: &dyn PixelRenderer, cancel: &Cancel) -> Result<Image> {
    cancel.check()?;
    let (width, height) = renderer.size();
    let mut rgba = vec![[0f32; 4]; width * height];
    if rgba.is_empty() {
        return Ok(Image { width, height, rgba });
    }
    // Each band of TILE rows is a task: its tiles are rendered one after another into a small
    // buffer and copied into the band's own rows of the image, so the image is the only
    // frame-sized allocation (with a buffer per tile, they were a second copy: 16 MiB more peak
    // RSS at 1024²). Every pixel is a pure function of (x, y), so the bytes do not depend on
    // which thread rendered which band.
    rgba.par_chunks_mut(width * TILE).enumerate().for_each(|(band, rows)| {
        let (y0, y1) = (band * TILE, ((band + 1) * TILE).min(height));
        let mut pixels = Vec::with_capacity(TILE * TILE);
        for x0 in (0..width).step_by(TILE) {
            if cancel.is_cancelled() {
                return;
            }
            let x1 = (x0 + TILE).min(width);
            renderer.render_block(x0, y0, x1, y1, &mut pixels);
            for (row, chunk) in pixels.chunks(x1 - x0).enumerate() {
                rows[row * width + x0..row * width + x1].copy_from_slice(chunk);
            }
        }
    });
    // A tile skipped after the flag was set leaves its pixels transparent: never return them.
    cancel.check()?;
    Ok(Image { width, height, rgba })
}
