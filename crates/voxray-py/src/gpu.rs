//! The GPU renderers the bindings keep, one per adapter choice, and the functions that reach them.

use std::sync::Mutex;

use pyo3::prelude::*;

use voxray_gpu::{AdapterChoice, Bricking, GpuContext, GpuRenderer, Packing};

use crate::{no_panic, parse_enum, to_py_err};

/// Why there is no GPU renderer for a choice.
#[derive(Clone, Debug)]
pub(crate) enum GpuMissing {
    /// The system has no adapter of that kind (`NoAdapterError`: the caller picks another engine).
    NoAdapter(String),
    /// It has one, but its device did not open (a `VoxrayError`, like any other GPU refusal).
    CannotOpen(voxray_core::Error),
}

/// One GPU renderer per adapter choice, created on first use and kept for the process: the
/// device, pipelines and uploaded volumes are reused from frame to frame. A failed creation is
/// remembered too, so the system is asked only once per choice; a renderer whose device was lost
/// is dropped after its failed frame, so the next frame opens a new device.
type GpuSlot = std::result::Result<GpuRenderer, GpuMissing>;
static GPUS: Mutex<Vec<(AdapterChoice, GpuSlot)>> = Mutex::new(Vec::new());

fn open_gpu(choice: AdapterChoice, context: voxray_core::Result<GpuContext>) -> GpuSlot {
    match context {
        Ok(ctx) => Ok(GpuRenderer::new(std::sync::Arc::new(ctx))),
        Err(e) if choice.pick(&voxray_gpu::adapters()).is_none() => Err(GpuMissing::NoAdapter(e.to_string())),
        Err(e) => Err(GpuMissing::CannotOpen(e)),
    }
}

pub(crate) fn with_gpu<R>(choice: AdapterChoice, f: impl FnOnce(&mut GpuRenderer) -> R) -> std::result::Result<R, GpuMissing> {
    // A panic while rendering poisons the lock; the next frame re-validates everything it
    // uploads, so the renderer is still usable.
    let mut gpus = GPUS.lock().unwrap_or_else(|p| p.into_inner());
    if !gpus.iter().any(|(c, _)| *c == choice) {
        let slot = match GpuContext::shared(choice) {
            Ok(ctx) => Ok(GpuRenderer::new(ctx)),
            Err(e) => open_gpu(choice, Err(e)),
        };
        gpus.push((choice, slot));
    }
    let Some(at) = gpus.iter().position(|(c, _)| *c == choice) else {
        return Err(GpuMissing::NoAdapter("no GPU renderer".into()));
    };
    match &mut gpus[at].1 {
        Ok(renderer) => {
            let out = f(renderer);
            if renderer.context().is_lost() {
                drop(gpus.remove(at));
            }
            Ok(out)
        }
        Err(why) => Err(why.clone()),
    }
}

/// For the tests of the CPU fallback (`tests/test_gpu_fallback.py`): replaces the renderer of a
/// GPU `engine` by one on a new device whose limits are the adapter's with `limits` applied
/// (lower ones make it refuse what the adapter could do; higher ones make the device fail to
/// open), or, with `lose_device`, destroys the current renderer's device as a driver reset
/// would. No options: a new renderer with the adapter's own limits. `brick_above` and
/// `brick_voxels` force bricking (`voxray_gpu::Bricking`): volumes with an axis longer than
/// `brick_above` voxels are bricked, in bricks of `brick_voxels` (tests and bench/gpu.py).
/// `packing` ("auto", "never", "always": `voxray_gpu::Packing`) sets the exact mode's packed cells.
#[pyfunction]
#[pyo3(name = "_gpu_testing", signature = (engine, *, limits=None, lose_device=false, brick_above=None, brick_voxels=None, packing=None))]
pub(crate) fn gpu_testing(
    py: Python<'_>,
    engine: &str,
    limits: Option<std::collections::HashMap<String, u64>>,
    lose_device: bool,
    brick_above: Option<u32>,
    brick_voxels: Option<u32>,
    packing: Option<&str>,
) -> PyResult<()> {
    let choice = parse_enum(
        py,
        "engine",
        engine,
        &[("gpu", AdapterChoice::Any), ("gpu-software", AdapterChoice::Software), ("gpu-hardware", AdapterChoice::Hardware)],
    )?;
    let packing = match packing {
        Some(p) => {
            parse_enum(py, "packing", p, &[("auto", Packing::Auto), ("never", Packing::Never), ("always", Packing::Always)])?
        }
        None => Packing::Auto,
    };
    let limits = limits.unwrap_or_default();
    for name in limits.keys() {
        if !TESTING_LIMITS.contains(&name.as_str()) {
            return Err(to_py_err(
                py,
                voxray_core::Error::setting("limits", format!("{name:?} is not one of {}", TESTING_LIMITS.join(", "))),
            ));
        }
    }
    py.detach(|| {
        no_panic(|| {
            let mut gpus = GPUS.lock().unwrap_or_else(|p| p.into_inner());
            if lose_device {
                if let Some((_, Ok(renderer))) = gpus.iter().find(|(c, _)| *c == choice) {
                    renderer.context().destroy_device();
                }
                return;
            }
            let context = GpuContext::with_limits(choice, |l| {
                for (name, &value) in &limits {
                    let clamp = |v: u64| u32::try_from(v).unwrap_or(u32::MAX);
                    match name.as_str() {
                        "max_texture_dimension_3d" => l.max_texture_dimension_3d = clamp(value),
                        "max_storage_buffer_binding_size" => l.max_storage_buffer_binding_size = value,
                        "max_buffer_size" => l.max_buffer_size = value,
                        _ => l.max_sampled_textures_per_shader_stage = clamp(value),
                    }
                }
            });
            let mut slot = open_gpu(choice, context);
            if let Ok(renderer) = &mut slot {
                renderer.set_bricking(Bricking { max_volume_voxels: brick_above, brick_voxels });
                renderer.set_packing(packing);
            }
            gpus.retain(|(c, _)| *c != choice);
            gpus.push((choice, slot));
        })
    })
}

/// The limits `_gpu_testing` may set.
const TESTING_LIMITS: [&str; 4] =
    ["max_texture_dimension_3d", "max_storage_buffer_binding_size", "max_buffer_size", "max_sampled_textures_per_shader_stage"];

pub(crate) fn gpu_name(choice: AdapterChoice) -> String {
    let gpus = GPUS.lock().unwrap_or_else(|p| p.into_inner());
    gpus.iter()
        .find(|(c, _)| *c == choice)
        .and_then(|(_, s)| s.as_ref().ok())
        .map(|r| r.context().adapter().name.clone())
        .unwrap_or_default()
}

/// Drops every volume the GPU renderers hold, so the next GPU frame uploads its voxels again.
/// `Volume.modified()` calls it: voxels edited in place keep the address (and maybe the range and
/// sampled fingerprint) that key the GPU's copy.
#[pyfunction]
pub(crate) fn forget_gpu_volumes(py: Python<'_>) {
    // Without the GIL: a frame rendering on another thread holds the lock until it ends.
    py.detach(|| {
        let mut gpus = GPUS.lock().unwrap_or_else(|p| p.into_inner());
        for (_, slot) in gpus.iter_mut() {
            if let Ok(renderer) = slot {
                renderer.forget_volumes();
            }
        }
    });
}

/// One adapter as Python sees it: field name to text.
type AdapterRow = std::collections::HashMap<String, String>;

/// The system's GPU adapters, and the index of the one `backend="auto"` would use.
#[pyfunction]
pub(crate) fn gpu_adapters(py: Python<'_>) -> PyResult<(Vec<AdapterRow>, Option<usize>)> {
    py.detach(|| {
        no_panic(|| {
            let all = voxray_gpu::adapters();
            let auto = AdapterChoice::Auto.pick(&all);
            let rows = all
                .iter()
                .map(|a| {
                    let mut row = std::collections::HashMap::new();
                    row.insert("name".to_string(), a.name.clone());
                    row.insert("backend".to_string(), a.backend.clone());
                    row.insert("device_type".to_string(), a.device_type.clone());
                    row.insert("driver".to_string(), a.driver.clone());
                    row.insert("software".to_string(), a.is_software.to_string());
                    row.insert("max_texture_dimension_3d".to_string(), a.max_texture_dimension_3d.to_string());
                    row
                })
                .collect();
            (rows, auto)
        })
    })
}
