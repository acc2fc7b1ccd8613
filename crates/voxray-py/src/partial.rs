//! `render_partial`: a box's partial image of a volume or a scene on one grid, for sort-last
//! rendering (`voxray.distributed`).

use std::sync::Arc;

use numpy::{PyArray2, PyArray3, PyArrayMethods};
use pyo3::prelude::*;
use voxray_core::render::partial::VolumeBox;
use voxray_core::render::Cancel;
use voxray_core::{Overlap, RenderSettings, SceneOptions};

use crate::{borrow_voxels, core_layers, no_panic, parse_enum, planes, run_interruptible, to_py_err, Camera, CancelToken, Layer};

type Partial<'py> = (Bound<'py, PyArray3<f32>>, Option<Bound<'py, PyArray2<f32>>>);

/// Renders the part of a scene's frame that one box owns. Each layer's volume is the same box's
/// array of one grid (with the whole layer's origin and spacing; masks refer to layers by
/// index); `full_shape` and `offset` (numpy order z, y, x) place it in the whole grid; `owned`
/// is its voxels `((z0, z1), (y0, y1), (x0, x1))`, ends exclusive; `value_ranges` the whole
/// layers' (stored units), one per layer. Returns the premultiplied RGBA (height, width, 4) and,
/// for MIP/MinIP, the extreme value per pixel (±inf where the box drew nothing), by which
/// partials combine.
#[pyfunction]
#[pyo3(signature = (
    layers, *, full_shape, offset, owned, value_ranges, width, height, camera, overlap="mix", sample_distance=None,
    step_factor=1.0, clip_planes=Vec::new(), world_crop=None, threads=None, empty_space_skipping=true, simd=true,
    cancel=None
))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn render_partial<'py>(
    py: Python<'py>,
    layers: Vec<PyRef<'py, Layer>>,
    full_shape: [usize; 3],
    offset: [usize; 3],
    owned: [[usize; 2]; 3],
    value_ranges: Vec<(f64, f64)>,
    width: usize,
    height: usize,
    camera: PyRef<'py, Camera>,
    overlap: &str,
    sample_distance: Option<f64>,
    step_factor: f64,
    clip_planes: Vec<[f64; 6]>,
    world_crop: Option<[f64; 6]>,
    threads: Option<usize>,
    empty_space_skipping: bool,
    simd: bool,
    cancel: Option<PyRef<'py, CancelToken>>,
) -> PyResult<Partial<'py>> {
    let err = |e| to_py_err(py, e);
    if value_ranges.len() != layers.len() {
        let message = format!("{} ranges for {} layers; give one per layer", value_ranges.len(), layers.len());
        return Err(err(voxray_core::Error::setting("value_ranges", message)));
    }
    for (n, &(lo, hi)) in value_ranges.iter().enumerate() {
        if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
            let message = format!("({lo}, {hi}) must be finite with lo <= hi");
            return Err(err(voxray_core::Error::setting(format!("value_ranges[{n}]"), message)));
        }
    }
    // numpy's (z, y, x) into the core's index order (x, y, z).
    let xyz = |v: [usize; 3]| [v[2], v[1], v[0]];
    let region = VolumeBox {
        full_dims: xyz(full_shape),
        offset: xyz(offset),
        owned_lo: xyz(owned.map(|r| r[0])),
        owned_hi: xyz(owned.map(|r| r[1])),
    };
    let settings = RenderSettings {
        clip_planes: planes(&clip_planes),
        sample_distance,
        step_factor,
        empty_space_skipping,
        simd,
        ..RenderSettings::new(width, height, camera.inner.clone())
    };
    let overlap = parse_enum(py, "overlap", overlap, &[("mix", Overlap::Mix), ("over", Overlap::Over)])?;
    let options = SceneOptions { overlap, world_crop };
    let borrowed = borrow_voxels(py, &layers)?;
    let mut core = core_layers(py, &layers, &borrowed)?;
    for (layer, range) in core.iter_mut().zip(value_ranges) {
        layer.volume.range = range;
    }
    let token: Arc<Cancel> = cancel.map(|c| c.inner.clone()).unwrap_or_default();
    let (core_ref, settings_ref, options_ref, region_ref, token_ref) = (&core[..], &settings, &options, &region, &*token);
    let render = move || {
        no_panic(|| voxray_cpu::render_partial_scene(core_ref, settings_ref, options_ref, region_ref, threads, token_ref))
    };
    let image = run_interruptible(py, &token, render)?.map_err(err)?;
    let flat: Vec<f32> = bytemuck::allocation::cast_vec(image.rgba);
    let rgba = numpy::PyArray1::from_vec(py, flat).reshape([image.height, image.width, 4])?;
    let extreme = match image.extreme {
        Some(values) => Some(numpy::PyArray1::from_vec(py, values).reshape([image.height, image.width])?),
        None => None,
    };
    Ok((rgba, extreme))
}
