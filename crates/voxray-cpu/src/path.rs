//! Progressive path tracing on the CPU: passes of samples per pixel over bands of rows, added
//! into a linear accumulation. Every sample is a pure function of (seed, pixel, sample index)
//! and each pixel sums its samples in order, so the accumulation is the same bytes on any number
//! of threads; a cancelled pass leaves the accumulation as it was.

use crate::{on_threads, Image};
use rayon::prelude::*;
use voxray_core::path::{tone_map, PathTracer};
use voxray_core::render::Cancel;
use voxray_core::{Error, Layer, Lighting, RenderSettings, Result, SceneOptions};

/// Rows per task: a band of a 512-pixel-wide image takes a few milliseconds per sample per pixel,
/// so the flag is checked often and two cores stay balanced.
const BAND: usize = 4;

/// A frame's path tracer with its accumulation.
pub struct Progressive<'a> {
    tracer: PathTracer<'a>,
    /// Sum of the linear premultiplied RGBA samples per pixel, rows from the top.
    sum: Vec<[f64; 4]>,
    /// The first sample index of the accumulation.
    first: u32,
    samples: u32,
}

impl<'a> Progressive<'a> {
    /// The tracer of `layers` under `settings` (whose `lighting` must be `"path"`), with no samples.
    pub fn new(layers: &[Layer<'a>], settings: &RenderSettings, scene: &SceneOptions) -> Result<Self> {
        Self::starting_at(layers, settings, scene, 0)
    }

    /// [`Progressive::new`] whose samples start at index `first` (a caller that keeps the
    /// accumulation itself renders its next pass so).
    pub fn starting_at(layers: &[Layer<'a>], settings: &RenderSettings, scene: &SceneOptions, first: u32) -> Result<Self> {
        let tracer = PathTracer::from_settings(layers, settings, scene)?;
        let (w, h) = tracer.size();
        Ok(Progressive { tracer, sum: vec![[0.0; 4]; w * h], first, samples: 0 })
    }

    /// Samples per pixel so far.
    pub fn samples(&self) -> u32 {
        self.samples
    }

    /// Adds `spp` samples per pixel (the next sample indices) on `threads` threads (`None`:
    /// rayon's global pool). Stops with [`Error::Cancelled`] once `cancel` is set, the
    /// accumulation unchanged.
    pub fn pass(&mut self, spp: u32, threads: Option<usize>, cancel: &Cancel) -> Result<()> {
        let (w, _) = self.tracer.size();
        let (tracer, first) = (&self.tracer, self.first.wrapping_add(self.samples));
        let end = first.checked_add(spp).ok_or_else(|| Error::setting("spp", "more than 2^32 samples per pixel"))?;
        let mut pass = vec![[0f64; 4]; self.sum.len()];
        on_threads(threads, || {
            pass.par_chunks_mut(w * BAND).enumerate().for_each(|(band, rows)| {
                if cancel.is_cancelled() {
                    return;
                }
                for (i, px) in rows.iter_mut().enumerate() {
                    let (x, y) = (i % w, band * BAND + i / w);
                    for s in first..end {
                        let v = tracer.sample(x, y, s);
                        for c in 0..4 {
                            px[c] += v[c];
                        }
                    }
                }
            });
            cancel.check()
        })?;
        for (acc, p) in self.sum.iter_mut().zip(&pass) {
            for c in 0..4 {
                acc[c] += p[c];
            }
        }
        self.samples += spp;
        Ok(())
    }

    /// The linear mean per pixel (premultiplied RGBA; zero before any sample).
    pub fn mean(&self) -> Vec<[f64; 4]> {
        let n = f64::from(self.samples.max(1));
        self.sum.iter().map(|p| p.map(|v| v / n)).collect()
    }

    /// The mean through the exposure and tone curve: the displayed image.
    pub fn image(&self) -> Image {
        let (width, height) = self.tracer.size();
        let o = self.tracer.options();
        let rgba = self.mean().into_iter().map(|p| tone_map(p, o.exposure, o.tone_map)).collect();
        Image { width, height, rgba }
    }
}

/// Path traces a scene to `settings.lighting`'s `spp` samples per pixel in one pass (see
/// [`Progressive`] for passes).
pub fn render_path(
    layers: &[Layer<'_>],
    settings: &RenderSettings,
    scene: &SceneOptions,
    threads: Option<usize>,
    cancel: &Cancel,
) -> Result<Image> {
    let Lighting::Path(p) = &settings.lighting else {
        return Err(Error::setting("lighting", "render_path needs lighting='path'"));
    };
    let mut progressive = Progressive::new(layers, settings, scene)?;
    progressive.pass(p.spp, threads, cancel)?;
    Ok(progressive.image())
}
