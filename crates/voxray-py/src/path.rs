//! Bindings of the path tracer: one pass of samples per call (the Python `PathTracer` adds the
//! passes up), the lights taken from `voxray.Light` objects, and the tone map.

use std::sync::{Arc, Mutex};

use numpy::{PyArray3, PyArrayMethods, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;

use voxray_core::path::tone_map as core_tone_map;
use voxray_core::render::Cancel;
use voxray_core::{EnvironmentMap, Light, Lighting, PathSettings, RenderSettings, SceneOptions, ToneMap};

use voxray_gpu::AdapterChoice;

use crate::gpu::{gpu_name, with_gpu, GpuMissing};
use crate::{
    borrow_voxels, core_layers, no_panic, parse_enum, planes, run_interruptible, to_py_err, Camera, CancelToken, Layer,
    NoAdapterError, ENGINES,
};

fn tone_curve(py: Python<'_>, name: &str) -> PyResult<ToneMap> {
    parse_enum(py, "tone_map", name, &[("filmic", ToneMap::Filmic), ("linear", ToneMap::Linear)])
}

/// A `voxray.Light` (read by its attributes: kind, color, intensity, direction, position, u, v,
/// image) as the core's light.
fn light(light: &Bound<'_, PyAny>) -> PyResult<Light> {
    let kind: String = light.getattr("kind")?.extract()?;
    let color = || -> PyResult<[f32; 3]> { light.getattr("color")?.extract() };
    let intensity: f32 = light.getattr("intensity")?.extract()?;
    let vec = |name: &str| -> PyResult<[f64; 3]> { light.getattr(name)?.extract() };
    Ok(match kind.as_str() {
        "directional" => Light::Directional { direction_world: vec("direction")?, color: color()?, intensity },
        "point" => Light::Point { position_world: vec("position")?, color: color()?, intensity },
        "area" => {
            Light::Area { position_world: vec("position")?, u_world: vec("u")?, v_world: vec("v")?, color: color()?, intensity }
        }
        "environment" => {
            let image: PyReadonlyArray3<'_, f32> = light.getattr("image")?.extract()?;
            let shape = image.shape();
            if shape[2] != 3 {
                return Err(PyTypeError::new_err(format!("an environment image has shape (h, w, 3), not {shape:?}")));
            }
            let texels =
                image.as_array().as_standard_layout().as_slice().unwrap_or(&[]).chunks(3).map(|t| [t[0], t[1], t[2]]).collect();
            Light::Environment { map: Arc::new(EnvironmentMap { width: shape[1], height: shape[0], texels }), intensity }
        }
        other => {
            return Err(PyTypeError::new_err(format!("light kind {other:?} is not directional, point, area or environment")))
        }
    })
}

/// Path traces samples `first_sample .. first_sample + spp` of every pixel of a scene with one
/// engine ("cpu", or a GPU adapter: "gpu" any, "gpu-software", "gpu-hardware") and returns their
/// linear mean, premultiplied RGBA float64 of shape (height, width, 4), and the engine used. A GPU
/// engine with no such adapter raises `NoAdapterError` (the caller picks another engine).
#[pyfunction]
#[pyo3(signature = (
    layers, *, width, height, camera, lights, spp, first_sample=0, seed=0, max_bounces=4, anisotropy=0.0,
    gradient_blend=0.5, aperture=0.0, focus_distance=None, overlap="mix", clip_planes=Vec::new(), world_crop=None,
    threads=None, engine="cpu", cancel=None
))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn path_pass<'py>(
    py: Python<'py>,
    layers: Vec<PyRef<'py, Layer>>,
    width: usize,
    height: usize,
    camera: PyRef<'py, Camera>,
    lights: Vec<Bound<'py, PyAny>>,
    spp: u32,
    first_sample: u32,
    seed: u64,
    max_bounces: u32,
    anisotropy: f32,
    gradient_blend: f32,
    aperture: f64,
    focus_distance: Option<f64>,
    overlap: &str,
    clip_planes: Vec<[f64; 6]>,
    world_crop: Option<[f64; 6]>,
    threads: Option<usize>,
    engine: &str,
    cancel: Option<PyRef<'py, CancelToken>>,
) -> PyResult<(Bound<'py, PyArray3<f64>>, String)> {
    let err = |e| to_py_err(py, e);
    let adapter = parse_enum(py, "engine", engine, ENGINES)?;
    let path = PathSettings {
        spp,
        seed,
        max_bounces,
        g: anisotropy,
        gradient_blend,
        aperture,
        focus_distance,
        ..PathSettings::default()
    };
    let settings = RenderSettings {
        clip_planes: planes(&clip_planes),
        lighting: Lighting::Path(path),
        lights: lights.iter().map(light).collect::<PyResult<_>>()?,
        ..RenderSettings::new(width, height, camera.inner.clone())
    };
    let options = SceneOptions {
        overlap: parse_enum(py, "overlap", overlap, &[("mix", voxray_core::Overlap::Mix), ("over", voxray_core::Overlap::Over)])?,
        world_crop,
    };
    let borrowed = borrow_voxels(py, &layers)?;
    let core_layers = core_layers(py, &layers, &borrowed)?;
    let token: Arc<Cancel> = cancel.map(|c| c.inner.clone()).unwrap_or_default();
    let (layers_ref, settings_ref, options_ref, token_ref) = (&core_layers, &settings, &options, &*token);
    type Mean = (Vec<[f64; 4]>, String);
    let render = move || {
        no_panic(|| -> voxray_core::Result<std::result::Result<Mean, String>> {
            let Some(choice) = adapter else {
                let mut p = voxray_cpu::path::Progressive::starting_at(layers_ref, settings_ref, options_ref, first_sample)?;
                p.pass(spp, threads, token_ref)?;
                return Ok(Ok((p.mean(), "cpu".to_string())));
            };
            // The GPU renderer's context (device and compiled pipelines, kept for the process).
            match with_gpu(choice, |gpu| -> voxray_core::Result<Vec<[f64; 4]>> {
                let ctx = gpu.context().clone();
                let mut p = voxray_gpu::path::Progressive::starting_at(ctx, layers_ref, settings_ref, options_ref, first_sample)?;
                p.pass(spp, token_ref)?;
                p.mean()
            }) {
                Ok(mean) => Ok(Ok((mean?, format!("gpu: {}", gpu_name(choice))))),
                Err(GpuMissing::NoAdapter(why)) => Ok(Err(why)),
                Err(GpuMissing::CannotOpen(e)) => Err(e),
            }
        })
    };
    let (mean, used) = run_interruptible(py, &token, render)?.map_err(err)?.map_err(NoAdapterError::new_err)?;
    let flat: Vec<f64> = mean.into_iter().flatten().collect();
    Ok((numpy::PyArray1::from_vec(py, flat).reshape([height, width, 4])?, used))
}

/// A path tracer kept on a GPU between passes: the volumes, tables and lights are uploaded once
/// (`voxray_gpu::path::Progressive`), and each `add` runs one pass into the GPU's accumulation.
/// What `voxray.pathtrace.PathTracer` keeps for a GPU backend; `path_pass` is the CPU's.
#[pyclass(frozen, module = "voxray._core")]
pub(crate) struct GpuPathTracer {
    inner: Mutex<voxray_gpu::path::Progressive>,
    engine: String,
}

#[pymethods]
impl GpuPathTracer {
    /// The tracer of a scene on a GPU engine ("gpu", "gpu-software", "gpu-hardware"), its samples
    /// starting at `first_sample`. A GPU engine with no such adapter raises `NoAdapterError`.
    #[new]
    #[pyo3(signature = (
        layers, *, width, height, camera, lights, first_sample=0, seed=0, max_bounces=4, anisotropy=0.0,
        gradient_blend=0.5, aperture=0.0, focus_distance=None, overlap="mix", clip_planes=Vec::new(), world_crop=None,
        engine="gpu"
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new<'py>(
        py: Python<'py>,
        layers: Vec<PyRef<'py, Layer>>,
        width: usize,
        height: usize,
        camera: PyRef<'py, Camera>,
        lights: Vec<Bound<'py, PyAny>>,
        first_sample: u32,
        seed: u64,
        max_bounces: u32,
        anisotropy: f32,
        gradient_blend: f32,
        aperture: f64,
        focus_distance: Option<f64>,
        overlap: &str,
        clip_planes: Vec<[f64; 6]>,
        world_crop: Option<[f64; 6]>,
        engine: &str,
    ) -> PyResult<Self> {
        let choice = parse_enum(
            py,
            "engine",
            engine,
            &[("gpu", AdapterChoice::Any), ("gpu-software", AdapterChoice::Software), ("gpu-hardware", AdapterChoice::Hardware)],
        )?;
        let path = PathSettings {
            spp: 1,
            seed,
            max_bounces,
            g: anisotropy,
            gradient_blend,
            aperture,
            focus_distance,
            ..PathSettings::default()
        };
        let settings = RenderSettings {
            clip_planes: planes(&clip_planes),
            lighting: Lighting::Path(path),
            lights: lights.iter().map(light).collect::<PyResult<_>>()?,
            ..RenderSettings::new(width, height, camera.inner.clone())
        };
        let options = SceneOptions {
            overlap: parse_enum(
                py,
                "overlap",
                overlap,
                &[("mix", voxray_core::Overlap::Mix), ("over", voxray_core::Overlap::Over)],
            )?,
            world_crop,
        };
        let borrowed = borrow_voxels(py, &layers)?;
        let core_layers = core_layers(py, &layers, &borrowed)?;
        let made = no_panic(|| {
            with_gpu(choice, |gpu| {
                voxray_gpu::path::Progressive::starting_at(gpu.context().clone(), &core_layers, &settings, &options, first_sample)
            })
        })?;
        match made {
            Ok(p) => Ok(GpuPathTracer {
                inner: Mutex::new(p.map_err(|e| to_py_err(py, e))?),
                engine: format!("gpu: {}", gpu_name(choice)),
            }),
            Err(GpuMissing::NoAdapter(why)) => Err(NoAdapterError::new_err(why)),
            Err(GpuMissing::CannotOpen(e)) => Err(to_py_err(py, e)),
        }
    }

    /// Adds `spp` samples per pixel (the next sample indices); a cancelled pass adds nothing and
    /// raises `RenderCancelled`.
    #[pyo3(signature = (spp, *, cancel=None))]
    fn add(&self, py: Python<'_>, spp: u32, cancel: Option<PyRef<'_, CancelToken>>) -> PyResult<()> {
        let token: Arc<Cancel> = cancel.map(|c| c.inner.clone()).unwrap_or_default();
        let (inner, token_ref) = (&self.inner, &*token);
        let run = move || {
            no_panic(|| -> voxray_core::Result<()> {
                let mut p = inner.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
                p.pass(spp, token_ref)
            })
        };
        run_interruptible(py, &token, run)?.map_err(|e| to_py_err(py, e))
    }

    /// The linear mean of the samples so far, premultiplied RGBA float64 of shape (height, width, 4).
    fn mean<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let p = self.inner.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
        let (width, height) = p.size();
        let mean = no_panic(|| p.mean())?.map_err(|e| to_py_err(py, e))?;
        let flat: Vec<f64> = mean.into_iter().flatten().collect();
        numpy::PyArray1::from_vec(py, flat).reshape([height, width, 4])
    }

    /// Samples per pixel so far.
    #[getter]
    fn samples(&self) -> u32 {
        self.inner.lock().unwrap_or_else(|poisoned| poisoned.into_inner()).samples()
    }

    /// The engine, as `render_scene` names it (`"gpu: <adapter>"`).
    #[getter]
    fn engine(&self) -> String {
        self.engine.clone()
    }
}

/// The exposure (stops) and tone curve ("filmic" or "linear") applied to a linear premultiplied
/// RGBA mean of shape (height, width, 4): display values, float32.
#[pyfunction]
#[pyo3(signature = (mean, *, exposure=0.0, tone_map="filmic"))]
pub(crate) fn path_tone_map<'py>(
    py: Python<'py>,
    mean: PyReadonlyArray3<'py, f64>,
    exposure: f64,
    tone_map: &str,
) -> PyResult<Bound<'py, PyArray3<f32>>> {
    let curve = tone_curve(py, tone_map)?;
    let shape = mean.shape().to_vec();
    if shape[2] != 4 {
        return Err(PyTypeError::new_err(format!("the mean has shape (h, w, 4), not {shape:?}")));
    }
    let a = mean.as_array();
    let mut out = Vec::with_capacity(shape[0] * shape[1] * 4);
    for row in a.outer_iter() {
        for px in row.outer_iter() {
            out.extend(core_tone_map([px[0], px[1], px[2], px[3]], exposure, curve));
        }
    }
    numpy::PyArray1::from_vec(py, out).reshape([shape[0], shape[1], 4])
}
