//! PyO3 bindings: the private module `voxray._core`. Thin wrappers, numpy conversion and error
//! mapping only; argument coercion, defaults and docs live in the Python package.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::sync::Arc;
use std::time::Duration;

use numpy::{PyArray3, PyArrayDescrMethods, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyType};

use voxray_core::render::Cancel;
use voxray_core::skip::SkipCache;
use voxray_core::transfer::{LabelTable, MissingLabel, Node, Piecewise};
use voxray_core::voxel::{value_range, VoxelKind};
use voxray_core::{
    BlendMode, Classifier, ClassifyOrder, ClipPlane, Grid, Interpolation, Mask, Overlap, RenderSettings, Rescale, SceneOptions,
    Shading, VolumeProperty, VoxelSlice,
};
use voxray_gpu::AdapterChoice;

mod gpu;
mod light;
mod partial;
mod path;
use gpu::{gpu_name, with_gpu, GpuMissing};

/// Maps a core error to `voxray.errors.VoxrayError` (a ValueError): the one place errors cross.
fn to_py_err(py: Python<'_>, err: voxray_core::Error) -> PyErr {
    let message = err.to_string();
    // A cancelled frame is not bad input: its own class, so that callers that catch ValueError
    // for bad input do not swallow a cancellation.
    let class = if matches!(err, voxray_core::Error::Cancelled) { "RenderCancelled" } else { "VoxrayError" };
    match py.import("voxray.errors").and_then(|m| m.getattr(class)) {
        Ok(cls) => match cls.cast_into::<PyType>() {
            Ok(cls) => PyErr::from_type(cls, message),
            Err(_) => pyo3::exceptions::PyValueError::new_err(message),
        },
        Err(_) => pyo3::exceptions::PyValueError::new_err(message),
    }
}

/// Runs `f`, turning a Rust panic (a bug in voxray) into a RuntimeError instead of letting it
/// reach Python as a PanicException.
fn no_panic<R>(f: impl FnOnce() -> R) -> PyResult<R> {
    catch_unwind(AssertUnwindSafe(f)).map_err(|payload| {
        let what = payload
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| payload.downcast_ref::<&str>().copied())
            .unwrap_or("unknown panic");
        PyRuntimeError::new_err(format!("internal error in voxray (please report it): {what}"))
    })
}

/// The voxel type of a numpy array (the core's list of the types it renders without a cast).
fn voxel_kind(array: &Bound<'_, PyUntypedArray>) -> PyResult<VoxelKind> {
    let py = array.py();
    let d = array.dtype();
    let kinds = [
        (numpy::dtype::<u8>(py), VoxelKind::U8),
        (numpy::dtype::<i8>(py), VoxelKind::I8),
        (numpy::dtype::<u16>(py), VoxelKind::U16),
        (numpy::dtype::<i16>(py), VoxelKind::I16),
        (numpy::dtype::<u32>(py), VoxelKind::U32),
        (numpy::dtype::<i32>(py), VoxelKind::I32),
        (numpy::dtype::<f32>(py), VoxelKind::F32),
        (numpy::dtype::<f64>(py), VoxelKind::F64),
    ];
    for (candidate, kind) in kinds {
        if d.is_equiv_to(&candidate) {
            return Ok(kind);
        }
    }
    Err(PyTypeError::new_err(format!(
        "unsupported voxel type {d}; voxray renders uint8, int8, uint16, int16, uint32, int32, float32 and float64"
    )))
}

/// A volume: a reference to a C-contiguous numpy array of shape (nz, ny, nx) plus its geometry.
/// The voxels are never copied or cast.
#[pyclass(frozen, module = "voxray._core")]
struct Volume {
    array: Py<PyUntypedArray>,
    dtype: VoxelKind,
    grid: Grid,
    /// Of the stored voxels.
    range: (f64, f64),
    rescale: Rescale,
    /// The core's skip data, built on the first render and kept: the voxels of a Volume never
    /// change.
    skip: SkipCache,
}

#[pymethods]
impl Volume {
    #[new]
    #[pyo3(signature = (array, spacing, origin, direction, world_from_volume, rescale_slope=1.0, rescale_intercept=0.0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        array: Bound<'_, PyUntypedArray>,
        spacing: [f64; 3],
        origin: [f64; 3],
        direction: [[f64; 3]; 3],
        world_from_volume: [[f64; 4]; 4],
        rescale_slope: f64,
        rescale_intercept: f64,
    ) -> PyResult<Self> {
        let rescale = Rescale { slope: rescale_slope, intercept: rescale_intercept };
        rescale.validate().map_err(|e| to_py_err(py, e))?;
        if array.ndim() != 3 {
            return Err(to_py_err(
                py,
                voxray_core::Error::Volume(format!("array has {} dimensions; a volume needs 3 (nz, ny, nx)", array.ndim())),
            ));
        }
        if !array.is_c_contiguous() {
            return Err(to_py_err(
                py,
                voxray_core::Error::Volume("array must be C-contiguous (use numpy.ascontiguousarray)".into()),
            ));
        }
        let dtype = voxel_kind(&array)?;
        let shape = array.shape();
        let grid = Grid { dims: [shape[2], shape[1], shape[0]], spacing, origin, direction, world_from_volume };
        grid.validate().map_err(|e| to_py_err(py, e))?;
        let dims = grid.dims;
        let range = {
            let voxels = Borrowed::new(&array, dtype)?;
            let slice = voxels.slice()?;
            let result = py.detach(|| no_panic(|| voxray_core::with_voxels!(slice, d => value_range(d, dims))));
            result?.map_err(|e| to_py_err(py, e))?
        };
        Ok(Volume { array: array.unbind(), dtype, grid, range, rescale, skip: SkipCache::default() })
    }

    /// (min, max) of the voxel values (after the rescale).
    #[getter]
    fn range(&self) -> (f64, f64) {
        (self.rescale.value(self.range.0), self.rescale.value(self.range.1))
    }

    /// (nx, ny, nz).
    #[getter]
    fn dims(&self) -> [usize; 3] {
        self.grid.dims
    }

    /// The one mapping from continuous voxel index (i, j, k) to world coordinates (4x4 row-major).
    #[getter]
    fn world_from_index(&self) -> [[f64; 4]; 4] {
        self.grid.world_from_index()
    }

    /// [xmin, xmax, ymin, ymax, zmin, zmax] of the 8 transformed corners (point bounds).
    #[getter]
    fn world_bounds(&self) -> [f64; 6] {
        self.grid.world_bounds()
    }

    /// World length of one index step along each axis.
    #[getter]
    fn world_spacing(&self) -> [f64; 3] {
        self.grid.world_spacing()
    }
}

/// A camera with VTK's conventions (see voxray-core's camera module).
#[pyclass(subclass, module = "voxray._core", name = "Camera")]
#[derive(Clone)]
struct Camera {
    inner: voxray_core::Camera,
}

fn camera_result(py: Python<'_>, r: voxray_core::Result<()>) -> PyResult<()> {
    r.map_err(|e| to_py_err(py, e))
}

#[pymethods]
impl Camera {
    #[new]
    #[pyo3(signature = (*, position=[0.0, 0.0, 1.0], focal_point=[0.0, 0.0, 0.0], view_up=[0.0, 1.0, 0.0], view_angle=30.0, parallel_projection=false, parallel_scale=1.0))]
    fn new(
        position: [f64; 3],
        focal_point: [f64; 3],
        view_up: [f64; 3],
        view_angle: f64,
        parallel_projection: bool,
        parallel_scale: f64,
    ) -> Self {
        Camera {
            inner: voxray_core::Camera {
                position,
                focal_point,
                view_up,
                view_angle_deg: view_angle,
                parallel_projection,
                parallel_scale,
            },
        }
    }

    #[getter]
    fn get_position(&self) -> [f64; 3] {
        self.inner.position
    }
    #[setter]
    fn set_position(&mut self, v: [f64; 3]) {
        self.inner.position = v;
    }
    #[getter]
    fn get_focal_point(&self) -> [f64; 3] {
        self.inner.focal_point
    }
    #[setter]
    fn set_focal_point(&mut self, v: [f64; 3]) {
        self.inner.focal_point = v;
    }
    #[getter]
    fn get_view_up(&self) -> [f64; 3] {
        self.inner.view_up
    }
    #[setter]
    fn set_view_up(&mut self, v: [f64; 3]) {
        self.inner.view_up = v;
    }
    #[getter]
    fn get_view_angle(&self) -> f64 {
        self.inner.view_angle_deg
    }
    #[setter]
    fn set_view_angle(&mut self, v: f64) {
        self.inner.view_angle_deg = v;
    }
    #[getter]
    fn get_parallel_projection(&self) -> bool {
        self.inner.parallel_projection
    }
    #[setter]
    fn set_parallel_projection(&mut self, v: bool) {
        self.inner.parallel_projection = v;
    }
    #[getter]
    fn get_parallel_scale(&self) -> f64 {
        self.inner.parallel_scale
    }
    #[setter]
    fn set_parallel_scale(&mut self, v: f64) {
        self.inner.parallel_scale = v;
    }
    #[getter]
    fn distance(&self) -> f64 {
        self.inner.distance()
    }

    fn reset(&mut self, py: Python<'_>, bounds: [f64; 6], aspect: f64) -> PyResult<()> {
        camera_result(py, self.inner.reset(bounds, aspect))
    }
    fn azimuth(&mut self, py: Python<'_>, angle: f64) -> PyResult<()> {
        camera_result(py, self.inner.azimuth(angle))
    }
    fn elevation(&mut self, py: Python<'_>, angle: f64) -> PyResult<()> {
        camera_result(py, self.inner.elevation(angle))
    }
    fn elevation_orthogonal(&mut self, py: Python<'_>, angle: f64) -> PyResult<()> {
        camera_result(py, self.inner.elevation_orthogonal(angle))
    }
    fn roll(&mut self, py: Python<'_>, angle: f64) -> PyResult<()> {
        camera_result(py, self.inner.roll(angle))
    }
    fn zoom(&mut self, py: Python<'_>, factor: f64) -> PyResult<()> {
        camera_result(py, self.inner.zoom(factor))
    }
    fn dolly(&mut self, py: Python<'_>, factor: f64) -> PyResult<()> {
        camera_result(py, self.inner.dolly(factor))
    }
    fn orthogonalize_view_up(&mut self, py: Python<'_>) -> PyResult<()> {
        camera_result(py, self.inner.orthogonalize_view_up())
    }
    fn validate(&self, py: Python<'_>) -> PyResult<()> {
        camera_result(py, self.inner.validate())
    }
}

/// The `engine=` names of the renderers (`render_scene`, `path_pass`): the CPU, or a GPU adapter.
/// `render_scene`'s `sampling`: how a GPU samples a single volume (`voxray_gpu::Sampling`).
const SAMPLINGS: &[(&str, voxray_gpu::Sampling)] =
    &[("auto", voxray_gpu::Sampling::Auto), ("exact", voxray_gpu::Sampling::Exact), ("fast", voxray_gpu::Sampling::Fast)];

pub(crate) const ENGINES: &[(&str, Option<AdapterChoice>)] = &[
    ("cpu", None),
    ("gpu", Some(AdapterChoice::Any)),
    ("gpu-software", Some(AdapterChoice::Software)),
    ("gpu-hardware", Some(AdapterChoice::Hardware)),
];

fn parse_enum<T: Copy>(py: Python<'_>, field: &str, value: &str, options: &[(&str, T)]) -> PyResult<T> {
    options.iter().find(|(name, _)| *name == value).map(|(_, v)| *v).ok_or_else(|| {
        let names: Vec<&str> = options.iter().map(|(n, _)| *n).collect();
        to_py_err(py, voxray_core::Error::setting(field, format!("unknown value {value:?}; choose one of {}", names.join(", "))))
    })
}

/// The voxels of one volume, borrowed from numpy for the length of a render.
enum Borrowed<'py> {
    U8(numpy::PyReadonlyArray3<'py, u8>),
    I8(numpy::PyReadonlyArray3<'py, i8>),
    U16(numpy::PyReadonlyArray3<'py, u16>),
    I16(numpy::PyReadonlyArray3<'py, i16>),
    U32(numpy::PyReadonlyArray3<'py, u32>),
    I32(numpy::PyReadonlyArray3<'py, i32>),
    F32(numpy::PyReadonlyArray3<'py, f32>),
    F64(numpy::PyReadonlyArray3<'py, f64>),
}

impl<'py> Borrowed<'py> {
    fn new(array: &Bound<'py, PyUntypedArray>, dtype: VoxelKind) -> PyResult<Self> {
        Ok(match dtype {
            VoxelKind::U8 => Borrowed::U8(array.cast::<PyArray3<u8>>()?.readonly()),
            VoxelKind::I8 => Borrowed::I8(array.cast::<PyArray3<i8>>()?.readonly()),
            VoxelKind::U16 => Borrowed::U16(array.cast::<PyArray3<u16>>()?.readonly()),
            VoxelKind::I16 => Borrowed::I16(array.cast::<PyArray3<i16>>()?.readonly()),
            VoxelKind::U32 => Borrowed::U32(array.cast::<PyArray3<u32>>()?.readonly()),
            VoxelKind::I32 => Borrowed::I32(array.cast::<PyArray3<i32>>()?.readonly()),
            VoxelKind::F32 => Borrowed::F32(array.cast::<PyArray3<f32>>()?.readonly()),
            VoxelKind::F64 => Borrowed::F64(array.cast::<PyArray3<f64>>()?.readonly()),
        })
    }

    fn slice(&self) -> PyResult<VoxelSlice<'_>> {
        Ok(match self {
            Borrowed::U8(a) => VoxelSlice::U8(a.as_slice()?),
            Borrowed::I8(a) => VoxelSlice::I8(a.as_slice()?),
            Borrowed::U16(a) => VoxelSlice::U16(a.as_slice()?),
            Borrowed::I16(a) => VoxelSlice::I16(a.as_slice()?),
            Borrowed::U32(a) => VoxelSlice::U32(a.as_slice()?),
            Borrowed::I32(a) => VoxelSlice::I32(a.as_slice()?),
            Borrowed::F32(a) => VoxelSlice::F32(a.as_slice()?),
            Borrowed::F64(a) => VoxelSlice::F64(a.as_slice()?),
        })
    }
}

/// One volume of a scene with how it is drawn: its property (validated here), crop box, clipping
/// planes, mask and visibility.
#[pyclass(frozen, module = "voxray._core")]
struct Layer {
    volume: Py<Volume>,
    /// The volume's grid with the layer's transform on top.
    grid: Grid,
    property: VolumeProperty,
    crop: Option<[f64; 6]>,
    clip_planes: Vec<ClipPlane>,
    mask: Option<Mask>,
    visible: bool,
}

fn planes(clip_planes: &[[f64; 6]]) -> Vec<ClipPlane> {
    clip_planes.iter().map(|p| ClipPlane { origin: [p[0], p[1], p[2]], normal: [p[3], p[4], p[5]] }).collect()
}

#[pymethods]
impl Layer {
    #[new]
    #[pyo3(signature = (
        volume, *, color=None, opacity=None, gradient_opacity=None, labels=None,
        label_missing_opacity=None, label_gradient_opacity=Vec::new(), blend="composite", iso_values=Vec::new(), interpolation="linear",
        classify_first=false, shade=false, ambient=0.1, diffuse=0.7, specular=0.2, specular_power=10.0,
        opacity_unit_distance=1.0, crop=None, clip_planes=Vec::new(), mask=None, visible=true, transform=None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        volume: Py<Volume>,
        color: Option<Vec<[f64; 6]>>,
        opacity: Option<Vec<[f64; 4]>>,
        gradient_opacity: Option<Vec<[f64; 4]>>,
        labels: Option<Vec<(i64, [f32; 4])>>,
        label_missing_opacity: Option<f32>,
        label_gradient_opacity: Vec<(i64, Vec<[f64; 4]>)>,
        blend: &str,
        iso_values: Vec<f64>,
        interpolation: &str,
        classify_first: bool,
        shade: bool,
        ambient: f32,
        diffuse: f32,
        specular: f32,
        specular_power: f32,
        opacity_unit_distance: f64,
        crop: Option<[f64; 6]>,
        clip_planes: Vec<[f64; 6]>,
        mask: Option<(usize, Vec<i64>, bool)>,
        visible: bool,
        transform: Option<[[f64; 4]; 4]>,
    ) -> PyResult<Self> {
        let err = |e| to_py_err(py, e);
        let classifier = match (labels, color, opacity) {
            (Some(entries), None, None) => {
                let missing = match label_missing_opacity {
                    None => MissingLabel::Hidden,
                    Some(opacity) => MissingLabel::HashedColor { opacity },
                };
                let mut table = LabelTable::new(entries, missing).map_err(err)?;
                for (id, nodes) in label_gradient_opacity {
                    let nodes = nodes.iter().map(|n| Node { x: n[0], y: [n[1]], midpoint: n[2], sharpness: n[3] }).collect();
                    let f = Piecewise::new(&format!("label {id} gradient_opacity"), nodes, (0.0, 1.0)).map_err(err)?;
                    table.gradient_opacity.push((id, f));
                }
                Classifier::Labels(table)
            }
            (None, Some(color), Some(opacity)) => {
                let color =
                    color.iter().map(|n| Node { x: n[0], y: [n[1], n[2], n[3]], midpoint: n[4], sharpness: n[5] }).collect();
                let opacity = opacity.iter().map(|n| Node { x: n[0], y: [n[1]], midpoint: n[2], sharpness: n[3] }).collect();
                Classifier::Continuous {
                    color: Piecewise::new("color", color, (0.0, 1.0)).map_err(err)?,
                    opacity: Piecewise::new("opacity", opacity, (0.0, 1.0)).map_err(err)?,
                }
            }
            _ => return Err(PyTypeError::new_err("give either labels, or both color and opacity")),
        };
        let gradient_opacity = match gradient_opacity {
            None => None,
            Some(nodes) => {
                let nodes = nodes.iter().map(|n| Node { x: n[0], y: [n[1]], midpoint: n[2], sharpness: n[3] }).collect();
                Some(Piecewise::new("gradient_opacity", nodes, (0.0, 1.0)).map_err(err)?)
            }
        };
        let property = VolumeProperty {
            classifier,
            gradient_opacity,
            shading: Shading { enabled: shade, ambient, diffuse, specular, specular_power },
            interpolation: parse_enum(
                py,
                "interpolation",
                interpolation,
                &[
                    ("nearest", Interpolation::Nearest),
                    ("linear", Interpolation::Linear),
                    ("smooth", Interpolation::SmoothLabels),
                ],
            )?,
            classify_order: if classify_first { ClassifyOrder::ClassifyFirst } else { ClassifyOrder::InterpolateFirst },
            blend: parse_enum(
                py,
                "blend",
                blend,
                &[
                    ("composite", BlendMode::Composite),
                    ("mip", BlendMode::MaximumIntensity),
                    ("minip", BlendMode::MinimumIntensity),
                    ("average", BlendMode::AverageIntensity),
                    ("additive", BlendMode::Additive),
                    ("iso", BlendMode::Isosurface),
                ],
            )?,
            iso_values,
            opacity_unit_distance,
        };
        property.validate().map_err(err)?;
        let mask = mask.map(|(layer, labels, show_inside)| Mask { layer, labels, show_inside });
        // The layer's transform goes on top of the volume's own; the voxels stay shared.
        let mut grid = volume.get().grid.clone();
        if let Some(t) = transform {
            grid.world_from_volume = voxray_core::math::mat4_mul(&t, &grid.world_from_volume);
            grid.validate().map_err(|e| match e {
                voxray_core::Error::Volume(m) => to_py_err(py, voxray_core::Error::setting("transform", m)),
                other => to_py_err(py, other),
            })?;
        }
        Ok(Layer { volume, grid, property, crop, clip_planes: planes(&clip_planes), mask, visible })
    }

    /// World bounds of the layer (its transform applied).
    #[getter]
    fn world_bounds(&self) -> [f64; 6] {
        self.grid.world_bounds()
    }

    /// The smallest world voxel spacing (the default sample distance).
    #[getter]
    fn world_spacing(&self) -> [f64; 3] {
        self.grid.world_spacing()
    }

    /// Per `(lo, hi)` range of stored values: whether any value in it has a non-zero opacity under
    /// this layer's colouring, as the renderer's lookup table decides (with the entry next to a
    /// range that linear interpolation between entries reads). A brick whose neighbourhood
    /// answers false draws nothing, so voxray.outofcore need not read it.
    fn any_visible(&self, py: Python<'_>, ranges: Vec<(f64, f64)>) -> PyResult<Vec<bool>> {
        if ranges.is_empty() {
            return Ok(Vec::new());
        }
        let rescale = self.volume.get().rescale;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for &(a, b) in &ranges {
            for v in [rescale.value(a), rescale.value(b)] {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
        // A label table is dense over the data range: the ranges' hull gives every id its entry.
        let spec = voxray_core::plan::TableSpec {
            classifier: self.property.classifier.clone(),
            data_range: (lo, hi),
            rescale,
            step_over_unit: 1.0,
        };
        let lut = spec.build().map_err(|e| to_py_err(py, e))?;
        Ok(ranges.iter().map(|&(a, b)| lut.any_visible(a.min(b) as f32, a.max(b) as f32)).collect())
    }
}

/// The voxels of `layers`' volumes, borrowed from numpy for one render.
fn borrow_voxels<'py>(py: Python<'py>, layers: &[PyRef<'py, Layer>]) -> PyResult<Vec<Borrowed<'py>>> {
    layers.iter().map(|l| l.volume.get()).map(|v| Borrowed::new(v.array.bind(py), v.dtype)).collect()
}

/// The core's layers over `borrowed` (from [`borrow_voxels`] of the same `layers`).
fn core_layers<'b>(
    py: Python<'_>,
    layers: &'b [PyRef<'_, Layer>],
    borrowed: &'b [Borrowed<'_>],
) -> PyResult<Vec<voxray_core::Layer<'b>>> {
    let mut core_layers = Vec::with_capacity(layers.len());
    for (layer, voxels) in layers.iter().zip(borrowed) {
        let volume = layer.volume.get();
        let core_volume = voxray_core::Volume::with_range(layer.grid.clone(), voxels.slice()?, volume.range)
            .and_then(|v| v.with_rescale(volume.rescale))
            .map_err(|e| to_py_err(py, e))?;
        core_layers.push(voxray_core::Layer {
            volume: core_volume,
            property: layer.property.clone(),
            crop: layer.crop,
            clip_planes: layer.clip_planes.clone(),
            mask: layer.mask.clone(),
            visible: layer.visible,
            // Layers that share a volume share its cache.
            skip: Some(&volume.skip),
        });
    }
    Ok(core_layers)
}

/// Runs `render` with the GIL released, cancelling `token` when a Python signal handler raises
/// (that exception is then what the caller gets).
fn run_interruptible<T: Send>(py: Python<'_>, token: &Arc<Cancel>, render: impl FnOnce() -> PyResult<T> + Send) -> PyResult<T> {
    let (rendered, interrupted) = py.detach(|| {
        std::thread::scope(|s| {
            // Python runs signal handlers on the main thread between bytecodes, so a frame rendered
            // with the GIL released would see Ctrl-C only when it ended. The frame renders on a
            // worker instead, while this thread runs the handlers every few milliseconds; a handler
            // that raises (KeyboardInterrupt, the CLI's SIGTERM exit) cancels the frame, and its
            // exception is what the caller gets.
            let (done, finished) = mpsc::channel::<()>();
            let worker = s.spawn(move || {
                let result = render();
                let _ = done.send(());
                result
            });
            let mut interrupted: Option<PyErr> = None;
            while let Err(RecvTimeoutError::Timeout) = finished.recv_timeout(Duration::from_millis(10)) {
                if interrupted.is_none() {
                    if let Err(e) = Python::attach(|py| py.check_signals()) {
                        token.cancel();
                        interrupted = Some(e);
                    }
                }
            }
            let joined = worker
                .join()
                .unwrap_or_else(|_| Err(PyRuntimeError::new_err("internal error in voxray (please report it): render thread")));
            (joined, interrupted)
        })
    });
    if let Some(e) = interrupted {
        return Err(e);
    }
    rendered
}

/// Renders a scene of layers with one engine ("cpu", or a GPU adapter: "gpu" any, hardware first;
/// "gpu-software"; "gpu-hardware"); returns premultiplied RGBA float32 of shape (height, width, 4),
/// rows from the top, and the engine used. One layer is the single-volume renderer. A GPU engine
/// with no such adapter raises `NoAdapterError`: which engine to try instead is the caller's call.
#[pyfunction]
#[pyo3(signature = (
    layers, *, width, height, camera, overlap="mix", sample_distance=None, step_factor=1.0, clip_planes=Vec::new(),
    world_crop=None, threads=None, empty_space_skipping=true, simd=true, engine="cpu", cancel=None,
    lighting="headlight", lighting_options=None, lights=Vec::new(), sampling="auto"
))]
#[allow(clippy::too_many_arguments)]
fn render_scene<'py>(
    py: Python<'py>,
    layers: Vec<PyRef<'py, Layer>>,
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
    engine: &str,
    cancel: Option<PyRef<'py, CancelToken>>,
    lighting: &str,
    lighting_options: Option<Bound<'py, PyDict>>,
    lights: Vec<light::LightTuple<'py>>,
    sampling: &str,
) -> PyResult<(Bound<'py, PyArray3<f32>>, String)> {
    let err = |e| to_py_err(py, e);
    let adapter = parse_enum(py, "engine", engine, ENGINES)?;
    let sampling = parse_enum(py, "sampling", sampling, SAMPLINGS)?;
    let settings = RenderSettings {
        width,
        height,
        camera: camera.inner.clone(),
        clip_planes: planes(&clip_planes),
        crop: None,
        sample_distance,
        step_factor,
        empty_space_skipping,
        simd,
        lighting: light::lighting(py, lighting, lighting_options.as_ref())?,
        lights: light::lights(py, lights)?,
    };
    let options = SceneOptions {
        overlap: parse_enum(py, "overlap", overlap, &[("mix", Overlap::Mix), ("over", Overlap::Over)])?,
        world_crop,
    };
    let borrowed = borrow_voxels(py, &layers)?;
    let core_layers = core_layers(py, &layers, &borrowed)?;
    type Rendered = (Vec<[f32; 4]>, usize, usize, String);
    let token: Arc<Cancel> = cancel.map(|c| c.inner.clone()).unwrap_or_default();
    let (layers_ref, settings_ref, options_ref, token_ref) = (&core_layers, &settings, &options, &*token);
    let render = move || {
        no_panic(|| -> voxray_core::Result<std::result::Result<Rendered, String>> {
            let Some(choice) = adapter else {
                let image = voxray_cpu::render_scene_cancellable(layers_ref, settings_ref, options_ref, threads, token_ref)?;
                return Ok(Ok((image.rgba, image.width, image.height, "cpu".to_string())));
            };
            light::gpu_draws(&settings_ref.lighting)?;
            let render_on = |gpu: &mut voxray_gpu::GpuRenderer| {
                gpu.set_sampling(sampling);
                gpu.render_scene_cancellable(layers_ref, settings_ref, options_ref, token_ref)
            };
            match with_gpu(choice, render_on) {
                Ok(result) => {
                    let image = result?;
                    Ok(Ok((image.rgba, image.width, image.height, format!("gpu: {}", gpu_name(choice)))))
                }
                Err(GpuMissing::NoAdapter(why)) => Ok(Err(why)),
                Err(GpuMissing::CannotOpen(e)) => Err(e),
            }
        })
    };
    let rendered = run_interruptible(py, &token, render)?.map_err(err)?;
    let (rgba, width, height, used) = rendered.map_err(NoAdapterError::new_err)?;
    // The same allocation as f32s (same alignment, same bytes): numpy takes it over, no copy.
    let flat: Vec<f32> = bytemuck::allocation::cast_vec(rgba);
    let out = numpy::PyArray1::from_vec(py, flat);
    Ok((out.reshape([height, width, 4])?, used))
}

/// A flag that stops a render started with it (`render_scene(..., cancel=token)`) at its next tile
/// (CPU) or row band (GPU), from any thread; the render then raises `voxray.errors.RenderCancelled`.
#[pyclass(frozen, module = "voxray._core")]
struct CancelToken {
    inner: Arc<Cancel>,
}

#[pymethods]
impl CancelToken {
    #[new]
    fn new() -> Self {
        CancelToken { inner: Arc::new(Cancel::new()) }
    }

    /// Stops every render using this token; a token stays cancelled.
    fn cancel(&self) {
        self.inner.cancel();
    }

    #[getter]
    fn cancelled(&self) -> bool {
        self.inner.is_cancelled()
    }
}

pyo3::create_exception!(
    _core,
    NoAdapterError,
    PyRuntimeError,
    "No GPU adapter of the kind the engine asks for (the message says what was found); the caller decides whether to fall back to the CPU engine."
);

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Volume>()?;
    m.add_class::<Camera>()?;
    m.add_class::<Layer>()?;
    m.add_class::<CancelToken>()?;
    m.add_class::<path::GpuPathTracer>()?;
    m.add_function(wrap_pyfunction!(render_scene, m)?)?;
    m.add_function(wrap_pyfunction!(partial::render_partial, m)?)?;
    m.add_function(wrap_pyfunction!(path::path_pass, m)?)?;
    m.add_function(wrap_pyfunction!(path::path_tone_map, m)?)?;
    m.add_function(wrap_pyfunction!(gpu::gpu_adapters, m)?)?;
    m.add_function(wrap_pyfunction!(gpu::forget_gpu_volumes, m)?)?;
    m.add_function(wrap_pyfunction!(gpu::gpu_testing, m)?)?;
    m.add("NoAdapterError", m.py().get_type::<NoAdapterError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
