//! The frame's lighting from Python: `render_scene`'s `lighting` (a mode name and its options)
//! and `lights` (one tuple per light), as `voxray.lighting` passes them.

use std::sync::Arc;

use numpy::PyReadonlyArray3;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use voxray_core::{AoSettings, EnvironmentMap, Error, Light, Lighting, PathSettings, ShadowSettings, ToneMap};

use crate::to_py_err;

/// One light as `voxray.lighting.Light._core` gives it: `(kind, position or direction, u, v,
/// color, intensity, image)`.
pub(crate) type LightTuple<'py> =
    (String, Option<[f64; 3]>, Option<[f64; 3]>, Option<[f64; 3]>, [f32; 3], f32, Option<PyReadonlyArray3<'py, f32>>);

/// The option `key` of `options` when it is given and not None.
fn item<'py>(options: Option<&Bound<'py, PyDict>>, key: &str) -> PyResult<Option<Bound<'py, PyAny>>> {
    Ok(options.map(|d| d.get_item(key)).transpose()?.flatten().filter(|v| !v.is_none()))
}

/// The core's lighting model of `mode` with the option `options` (Python's option names).
pub(crate) fn lighting(py: Python<'_>, mode: &str, options: Option<&Bound<'_, PyDict>>) -> PyResult<Lighting> {
    Ok(match mode {
        "headlight" => Lighting::Headlight,
        "shadows" => {
            let d = ShadowSettings::default();
            Lighting::Shadows(ShadowSettings {
                step_factor: item(options, "step_factor")?.map(|v| v.extract()).transpose()?.unwrap_or(d.step_factor),
                reach: item(options, "reach")?.map(|v| v.extract()).transpose()?.unwrap_or(d.reach),
                ambient: item(options, "ambient")?.map(|v| v.extract()).transpose()?.unwrap_or(d.ambient),
            })
        }
        "ao" => {
            let d = AoSettings::default();
            Lighting::Ao(AoSettings {
                radius: item(options, "radius")?.map(|v| v.extract()).transpose()?.unwrap_or(None),
                directions: item(options, "directions")?.map(|v| v.extract()).transpose()?.unwrap_or(d.directions),
                steps: item(options, "steps")?.map(|v| v.extract()).transpose()?.unwrap_or(d.steps),
                strength: item(options, "strength")?.map(|v| v.extract()).transpose()?.unwrap_or(d.strength),
            })
        }
        "path" => {
            let d = PathSettings::default();
            let tone: String = item(options, "tone_map")?.map(|v| v.extract()).transpose()?.unwrap_or("filmic".to_string());
            Lighting::Path(PathSettings {
                spp: item(options, "spp")?.map(|v| v.extract()).transpose()?.unwrap_or(d.spp),
                seed: item(options, "seed")?.map(|v| v.extract()).transpose()?.unwrap_or(d.seed),
                max_bounces: item(options, "max_bounces")?.map(|v| v.extract()).transpose()?.unwrap_or(d.max_bounces),
                g: item(options, "anisotropy")?.map(|v| v.extract()).transpose()?.unwrap_or(d.g),
                gradient_blend: item(options, "gradient_blend")?.map(|v| v.extract()).transpose()?.unwrap_or(d.gradient_blend),
                exposure: item(options, "exposure")?.map(|v| v.extract()).transpose()?.unwrap_or(d.exposure),
                tone_map: if tone == "linear" { ToneMap::Linear } else { ToneMap::Filmic },
                aperture: item(options, "aperture")?.map(|v| v.extract()).transpose()?.unwrap_or(d.aperture),
                focus_distance: item(options, "focus_distance")?.map(|v| v.extract()).transpose()?.unwrap_or(None),
            })
        }
        other => {
            return Err(to_py_err(
                py,
                Error::setting("lighting", format!("unknown value {other:?}; choose one of headlight, shadows, ao, path")),
            ))
        }
    })
}

/// The core's lights of `lights`.
pub(crate) fn lights(py: Python<'_>, lights: Vec<LightTuple<'_>>) -> PyResult<Vec<Light>> {
    let need = |n: usize, what: &str, v: Option<[f64; 3]>| {
        v.ok_or_else(|| to_py_err(py, Error::setting(format!("lights[{n}].{what}"), "is missing")))
    };
    lights
        .into_iter()
        .enumerate()
        .map(|(n, (kind, a, u, v, color, intensity, image))| {
            Ok(match kind.as_str() {
                "directional" => Light::Directional { direction_world: need(n, "direction", a)?, color, intensity },
                "point" => Light::Point { position_world: need(n, "position", a)?, color, intensity },
                "area" => Light::Area {
                    position_world: need(n, "position", a)?,
                    u_world: need(n, "u", u)?,
                    v_world: need(n, "v", v)?,
                    color,
                    intensity,
                },
                "environment" => {
                    let image = image.ok_or_else(|| to_py_err(py, Error::setting(format!("lights[{n}].image"), "is missing")))?;
                    let view = image.as_array();
                    let (h, w, c) = view.dim();
                    if c != 3 {
                        return Err(to_py_err(
                            py,
                            Error::setting(format!("lights[{n}].image"), format!("{c} channels, needs 3")),
                        ));
                    }
                    let texels = view
                        .outer_iter()
                        .flat_map(|row| row.outer_iter().map(|t| [t[0], t[1], t[2]]).collect::<Vec<_>>())
                        .collect();
                    Light::Environment { map: Arc::new(EnvironmentMap { width: w, height: h, texels }), intensity }
                }
                other => {
                    return Err(to_py_err(py, Error::setting(format!("lights[{n}].kind"), format!("unknown kind {other:?}"))))
                }
            })
        })
        .collect()
}

/// What the bindings hand the GPU ray caster: the headlight, and `"shadows"` and `"ao"` (its
/// lighting rays, crates/voxray-gpu/src/lightrays.rs). The GPU renderer itself refuses what it
/// cannot draw with them (more than 8 lights, a brick pool, a scene past a software adapter's
/// loop limit), and the backend policy then draws the frame on
/// the CPU. `"path"` has its own engine (`path.rs`).
pub(crate) fn gpu_draws(lighting: &Lighting) -> voxray_core::Result<()> {
    match lighting {
        Lighting::Headlight | Lighting::Shadows(_) | Lighting::Ao(_) => Ok(()),
        other => Err(Error::setting(
            "lighting",
            format!("{:?} is drawn by the path tracer's engine, not the GPU ray caster", other.name()),
        )),
    }
}
