"""Render a voxray scene with VTK, for reference images in tests and benchmarks.

voxray promises VTK's volume-rendering semantics (see ``shared/VTK-SEMANTICS.md``).
This module is the other half of that promise: it takes a scene described in
voxray's conventions, translates it to a VTK pipeline, renders it offscreen and
hands back the picture in voxray's conventions, so a test can compare the two
pixel by pixel and a benchmark can time VTK on the same work.

Conventions (voxray's, translated here to VTK's)
------------------------------------------------
* ``array`` has shape ``(nz, ny, nx)``, C order, x fastest (what
  ``SimpleITK.GetArrayFromImage`` returns). VTK's point order is the same
  (x fastest), so the flat buffer is handed to ``vtkImageData`` as is.
* world = origin + direction @ (spacing * ijk), ITK style: column ``i`` of
  ``direction`` is the world direction of index axis ``i``. ``vtkImageData``'s
  direction matrix has exactly this meaning, so it is passed through unchanged.
  An optional ``world_from_volume`` 4x4 becomes the ``vtkVolume`` user matrix.
* The returned image is float32 ``(H, W, 4)`` in [0, 1] with row 0 at the TOP
  (VTK reads back bottom-up; we flip). RGB is ``vol_premultiplied + (1 - a) *
  background`` and A is the volume's own alpha (the background alpha is 0).

Things that are VTK's behaviour, not bugs of this module (see VTK-SEMANTICS.md)
------------------------------------------------------------------------------
* The fixed-point mapper ignores the image direction matrix (§10); the GPU
  mapper applies it. We pass it to both, exactly as VTK would get it, unless
  ``direction_as_user_matrix=True`` (then both mappers place the scene alike).
* GPU shading with a non-identity image direction is not the shading of the
  same pose given as a user matrix (found here, VTK 9.7.2): a ramp whose world
  gradient is perpendicular to the headlight lit 0.878 with the direction on
  the image and 0.09 with ``direction_as_user_matrix=True``; unshaded images
  agree to 1/255. The gradient seems not to be rotated by the direction.
* Readback is 8 bit on the EGL/llvmpipe framebuffer, so values are multiples
  of 1/255 even through the float readback.
* With ``sample_distance=None`` the GPU mapper steps by the smallest world
  voxel spacing, while the fixed-point mapper steps by its ``SampleDistance``
  of 1.0 world units (§2).
* FP has no isosurface or average-intensity blend; asking for them raises.

Use ``vtk_available()`` in a skip marker::

    ok, why = vtk_available()
    needs_vtk = pytest.mark.skipif(not ok, reason=why)

Run ``python3 tests/vtk_reference.py --probe`` to see which window class works.
"""

from __future__ import annotations

import functools
import json
import os
import subprocess
import sys
import time
from typing import Any, Dict, Iterable, Optional, Sequence, Tuple

import numpy as np

__all__ = ["vtk_available", "vtk_render", "BLEND_MODES", "SUPPORTED_DTYPES"]

#: Blend names accepted by ``vtk_render`` -> name of the VTK mapper setter.
BLEND_MODES = {
    "composite": "SetBlendModeToComposite",
    "mip": "SetBlendModeToMaximumIntensity",
    "minip": "SetBlendModeToMinimumIntensity",
    "average": "SetBlendModeToAverageIntensity",
    "additive": "SetBlendModeToAdditive",
    "iso": "SetBlendModeToIsoSurface",
}
#: The fixed-point mapper only implements these (additive renders as composite there).
_FP_BLENDS = ("composite", "mip", "minip", "additive")

SUPPORTED_DTYPES = tuple(
    np.dtype(t)
    for t in ("uint8", "int8", "uint16", "int16", "uint32", "int32", "float32", "float64")
)

# Window classes tried in order. EGL is first because it needs no X server and
# is what the vtk wheel uses headless; OSMesa (libosmesa6) is the CPU fallback;
# "vtkRenderWindow" is the object factory's choice (X11, e.g. under xvfb-run).
_WINDOW_CLASSES = ("vtkEGLRenderWindow", "vtkOSOpenGLRenderWindow", "vtkRenderWindow")
_WINDOW_ENV = "VOXRAY_VTK_WINDOW"  # force one class, e.g. VOXRAY_VTK_WINDOW=vtkOSOpenGLRenderWindow
_PROBE_TIMEOUT_S = 120.0


# --------------------------------------------------------------------------- VTK imports
def _vtk():
    """Import the VTK modules lazily, so that importing this file never fails.

    Importing ``vtkRenderingVolumeOpenGL2`` registers the OpenGL overrides; without
    it ``vtkGPUVolumeRayCastMapper()`` would be the abstract base and render nothing.
    """
    from vtkmodules import vtkRenderingOpenGL2, vtkRenderingVolumeOpenGL2  # noqa: F401
    from vtkmodules.util import numpy_support
    from vtkmodules.vtkCommonCore import (
        vtkFloatArray,
        vtkOutputWindow,
        vtkStringOutputWindow,
    )
    from vtkmodules.vtkCommonDataModel import vtkImageData, vtkPiecewiseFunction, vtkPlane
    from vtkmodules.vtkCommonMath import vtkMatrix4x4
    from vtkmodules.vtkRenderingCore import (
        vtkColorTransferFunction,
        vtkLight,
        vtkRenderer,
        vtkRenderWindow,
        vtkVolume,
        vtkVolumeProperty,
    )
    from vtkmodules.vtkRenderingVolume import (
        vtkFixedPointVolumeRayCastMapper,
        vtkGPUVolumeRayCastMapper,
    )

    return dict(
        ns=numpy_support,
        vtkFloatArray=vtkFloatArray,
        vtkOutputWindow=vtkOutputWindow,
        vtkStringOutputWindow=vtkStringOutputWindow,
        vtkImageData=vtkImageData,
        vtkPiecewiseFunction=vtkPiecewiseFunction,
        vtkPlane=vtkPlane,
        vtkMatrix4x4=vtkMatrix4x4,
        vtkColorTransferFunction=vtkColorTransferFunction,
        vtkLight=vtkLight,
        vtkRenderer=vtkRenderer,
        vtkRenderWindow=vtkRenderWindow,
        vtkVolume=vtkVolume,
        vtkVolumeProperty=vtkVolumeProperty,
        gpu=vtkGPUVolumeRayCastMapper,
        fixed=vtkFixedPointVolumeRayCastMapper,
        gl2=vtkRenderingOpenGL2,
    )


def _refuse_after_qt_gl() -> None:
    """VTK's offscreen (EGL) renders come out wrong in a process where napari's viewer ran first
    (its Qt application and vispy's OpenGL context): the same scene's VTK image is several times
    too bright, so every comparison after it fails for a reason that is not voxray's. The suite
    runs tests/test_napari.py in a process of its own (Makefile); this says so where the two are
    mixed by hand, instead of a wall of image differences. (napari's pytest plugin imports vispy
    and PyQt5 in every pytest process; only a QApplication means a viewer ran.)"""
    widgets = sys.modules.get("PyQt5.QtWidgets")
    if widgets is not None and widgets.QApplication.instance() is not None:
        raise RuntimeError("a Qt application (napari's viewer, with its OpenGL context) runs in this process: "
                           "VTK's offscreen renders are not trustworthy after it; run the VTK comparisons and "
                           "tests/test_napari.py in separate pytest processes (as `make test` does)")


def _make_window(class_name: str):
    """Create an offscreen render window of the named class."""
    _refuse_after_qt_gl()
    v = _vtk()
    if class_name == "vtkRenderWindow":
        rw = v["vtkRenderWindow"]()  # object factory: X11/EGL/OSMesa as VTK decides
    else:
        rw = getattr(v["gl2"], class_name)()
    rw.SetOffScreenRendering(1)
    # No MSAA: the volume mappers don't use it and it would blur the box edges
    # differently from a ray caster that shoots one ray per pixel centre.
    rw.SetMultiSamples(0)
    # Keep destination alpha so the readback alpha is the volume's alpha.
    rw.SetAlphaBitPlanes(1)
    # A huge time budget per frame (1/rate seconds) keeps both mappers in their
    # non-interactive mode: no reduced image or sample distance on repeated Render().
    rw.SetDesiredUpdateRate(0.0001)
    return rw


# --------------------------------------------------------------------------- availability
def _probe_in_this_process(class_name: str) -> Dict[str, Any]:
    """Render an opaque 4^3 cube with the GPU mapper and check that it shows.

    Run in a child process by ``vtk_available``: a window class whose library
    is missing may abort the process (OSMesa without libOSMesa does) rather
    than raise.
    """
    img = vtk_render(
        np.full((4, 4, 4), 100, np.uint8),
        color_points=[(0, 1, 1, 1), (255, 1, 1, 1)],
        opacity_points=[(0, 1.0), (255, 1.0)],
        size=(16, 16),
        _window_class=class_name,
    )
    centre = img["image"][8, 8]
    ok = bool(centre[3] > 0.9 and centre[0] > 0.9)
    return dict(ok=ok, window=class_name, gl_renderer=img["gl_renderer"], centre=centre.tolist())


@functools.cache
def _probe() -> Dict[str, Any]:
    """Find the first window class that renders a volume; cached per process."""
    try:
        _vtk()
    except Exception as exc:  # ImportError, or a broken wheel
        return dict(ok=False, reason=f"cannot import vtk: {exc!r}")
    forced = os.environ.get(_WINDOW_ENV)
    classes = (forced,) if forced else _WINDOW_CLASSES
    tried = []
    for cls in classes:
        try:
            out = subprocess.run(
                [sys.executable, os.path.abspath(__file__), "--probe-class", cls],
                capture_output=True,
                text=True,
                timeout=_PROBE_TIMEOUT_S,
            )
        except subprocess.TimeoutExpired:
            tried.append(f"{cls}: timed out")
            continue
        lines = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
        if out.returncode == 0 and lines:
            res = json.loads(lines[-1])
            if res.get("ok"):
                res["reason"] = f"VTK renders offscreen with {cls} ({res.get('gl_renderer')})"
                return res
            tried.append(f"{cls}: rendered but the test cube did not show ({res})")
        else:
            tail = (out.stderr or "").strip().splitlines()[-1:] or ["no output"]
            tried.append(f"{cls}: exit {out.returncode}: {tail[0][:200]}")
    return dict(ok=False, reason="no offscreen OpenGL context for VTK: " + "; ".join(tried))


def vtk_available() -> Tuple[bool, str]:
    """Whether VTK can render volumes offscreen here.

    The first call renders a tiny volume in a child process (about a second),
    trying EGL, then OSMesa, then the factory's default window (set
    ``VOXRAY_VTK_WINDOW`` to force one); the answer is cached for the process.

    Returns
    -------
    ok : bool
        True when a window class rendered the test volume correctly.
    reason : str
        Which window class and OpenGL renderer were found, or why none worked;
        suitable as a ``pytest.mark.skipif`` reason.
    """
    res = _probe()
    return bool(res.get("ok")), str(res.get("reason", ""))


# --------------------------------------------------------------------------- helpers
def _as_vtk_image(v, array, spacing, origin, direction):
    """Wrap ``array`` (nz, ny, nx) as vtkImageData without a Python-level copy.

    ``ravel()`` is a view for C-contiguous input, and ``numpy_to_vtk(deep=False)``
    keeps a reference to it on the returned VTK array, so VTK reads numpy's
    memory. The scalar type is kept (int8 -> VTK_SIGNED_CHAR, ...): the mappers'
    table sizes and quantisation depend on it (§1 FP tables).
    """
    a = np.asarray(array)
    if a.ndim != 3:
        raise ValueError(f"array must be 3-D (nz, ny, nx), got shape {a.shape}")
    if a.dtype.newbyteorder("=") not in SUPPORTED_DTYPES:
        raise TypeError(f"unsupported dtype {a.dtype}; use one of {[str(d) for d in SUPPORTED_DTYPES]}")
    if not a.dtype.isnative:
        a = a.astype(a.dtype.newbyteorder("="))  # VTK only reads native byte order
    flat = np.ascontiguousarray(a).ravel()  # copies only if not C-contiguous
    nz, ny, nx = a.shape
    vtk_arr = v["ns"].numpy_to_vtk(flat, deep=False)
    vtk_arr.SetName("scalars")
    img = v["vtkImageData"]()
    img.SetDimensions(int(nx), int(ny), int(nz))
    img.SetSpacing(*[float(s) for s in spacing])
    img.SetOrigin(*[float(o) for o in origin])
    if direction is not None:
        d = np.asarray(direction, dtype=float)
        if d.shape != (3, 3):
            raise ValueError("direction must be 3x3")
        # Row-major flattening; column i = world direction of index axis i, which
        # is also vtkImageData's meaning, so no transpose.
        img.SetDirectionMatrix(*d.ravel().tolist())
    img.GetPointData().SetScalars(vtk_arr)
    return img, flat, vtk_arr


def _label_points(labels: Dict[int, Sequence[float]]):
    """Colour and opacity nodes that classify an integer label field exactly.

    Each label L gets a plateau of nodes at L-0.49, L, L+0.49 with its colour and
    opacity. Integers that are not listed (gaps between labels, and anything
    below the smallest or above the largest label) get opacity 0 through nodes
    at 0.51 from the neighbouring labels, so e.g. an unlisted background 0 is
    transparent. Any scalar within 0.49 of a label, including the GPU's
    sub-texel table offset (§1), therefore reads that label's values, with
    nearest or linear TF filtering alike.
    """
    keys = sorted(int(k) for k in labels)
    if not keys:
        raise ValueError("labels must not be empty")
    h, g = 0.49, 0.51
    color, opacity = [], []
    for i, lab in enumerate(keys):
        r, gg, b, a = (float(c) for c in labels[lab])
        for x in (lab - h, lab, lab + h):
            color.append((x, r, gg, b))
            opacity.append((x, a))
        prev_lab = keys[i - 1] if i else None
        next_lab = keys[i + 1] if i + 1 < len(keys) else None
        if prev_lab is None or lab - prev_lab >= 2:
            opacity.append((lab - g, 0.0))
        if next_lab is None or next_lab - lab >= 2:
            opacity.append((lab + g, 0.0))
    return color, sorted(opacity)


def _set_camera(cam, spec: Dict[str, Any]):
    """Apply a voxray camera dict to a vtkCamera, as is (no orthogonalisation)."""
    allowed = {"position", "focal_point", "view_up", "view_angle", "parallel_projection",
               "parallel_scale", "clipping_range"}
    unknown = set(spec) - allowed
    if unknown:
        raise ValueError(f"unknown camera keys {sorted(unknown)}")
    if "position" not in spec or "focal_point" not in spec:
        raise ValueError("camera needs position and focal_point")
    cam.SetPosition(*map(float, spec["position"]))
    cam.SetFocalPoint(*map(float, spec["focal_point"]))
    cam.SetViewUp(*map(float, spec.get("view_up", (0.0, 1.0, 0.0))))
    cam.SetViewAngle(float(spec.get("view_angle", 30.0)))
    cam.SetParallelProjection(1 if spec.get("parallel_projection", False) else 0)
    cam.SetParallelScale(float(spec.get("parallel_scale", 1.0)))
    # "clipping_range" is accepted so a returned camera dict can be passed back in,
    # but it is recomputed each frame with ResetCameraClippingRange (same bounds
    # and camera give the same range).


def _camera_dict(cam) -> Dict[str, Any]:
    return dict(
        position=tuple(cam.GetPosition()),
        focal_point=tuple(cam.GetFocalPoint()),
        view_up=tuple(cam.GetViewUp()),
        view_angle=float(cam.GetViewAngle()),
        parallel_projection=bool(cam.GetParallelProjection()),
        parallel_scale=float(cam.GetParallelScale()),
        clipping_range=tuple(cam.GetClippingRange()),
    )


def _effective_sample_distance(mapper_name, sample_distance, spacing, world_from_volume):
    """The ray step VTK uses, per VTK-SEMANTICS.md §2 (for reporting only)."""
    if sample_distance is not None:
        return float(sample_distance)
    if mapper_name == "fixed":
        return 1.0  # SampleDistance default; non-interactive because of the update rate
    m = np.eye(3) if world_from_volume is None else np.asarray(world_from_volume, float)[:3, :3]
    return float(min(abs(float(s)) * np.linalg.norm(m[:, i]) for i, s in enumerate(spacing)))


def _gl_renderer(rw) -> str:
    try:
        for line in rw.ReportCapabilities().splitlines():
            if line.startswith("OpenGL renderer string:"):
                return line.split(":", 1)[1].strip()
    except Exception:  # ReportCapabilities needs a context; not worth failing over
        pass
    return "unknown"


# --------------------------------------------------------------------------- main entry
def _stage(v, rw, prop, background, width, height, camera, azimuth, elevation, roll, zoom, dolly):
    """A renderer in ``rw`` showing ``prop`` (a vtkVolume or vtkMultiVolume) over a transparent
    background, with ``camera`` as given or VTK's reset camera then the orbit; (renderer, camera)."""
    ren = v["vtkRenderer"]()
    ren.SetBackground(*map(float, background))
    ren.SetBackgroundAlpha(0.0)
    rw.AddRenderer(ren)
    rw.SetSize(width, height)
    ren.AddVolume(prop)
    cam = ren.GetActiveCamera()
    if camera is not None:
        _set_camera(cam, camera)
    else:
        ren.ResetCamera()
        cam.Azimuth(float(azimuth))
        cam.Elevation(float(elevation))
        cam.Roll(float(roll))
        cam.Zoom(float(zoom))
        cam.Dolly(float(dolly))
        cam.OrthogonalizeViewUp()  # Elevation leaves view-up alone (§8)
    return ren, cam


def _read_rgba(v, rw, width, height) -> np.ndarray:
    """The back buffer as float RGBA (8-bit precision), row 0 at the top."""
    buf = v["vtkFloatArray"]()
    rw.GetRGBAPixelData(0, 0, width - 1, height - 1, 0, buf)
    pix = v["ns"].vtk_to_numpy(buf).reshape(height, width, 4)
    return np.clip(pix[::-1], 0.0, 1.0).astype(np.float32, copy=True)


def vtk_render(
    array: np.ndarray,
    *,
    spacing: Sequence[float] = (1.0, 1.0, 1.0),
    origin: Sequence[float] = (0.0, 0.0, 0.0),
    direction: Optional[np.ndarray] = None,
    world_from_volume: Optional[np.ndarray] = None,
    color_points: Optional[Iterable[Sequence[float]]] = None,
    opacity_points: Optional[Iterable[Sequence[float]]] = None,
    gradient_opacity_points: Optional[Iterable[Sequence[float]]] = None,
    labels: Optional[Dict[int, Sequence[float]]] = None,
    blend: str = "composite",
    iso_values: Sequence[float] = (),
    interpolation: str = "linear",
    shade: bool = False,
    ambient: float = 0.1,
    diffuse: float = 0.7,
    specular: float = 0.2,
    specular_power: float = 10.0,
    opacity_unit_distance: float = 1.0,
    sample_distance: Optional[float] = None,
    clip_planes: Sequence[Tuple[Sequence[float], Sequence[float]]] = (),
    cropping: Optional[Sequence[Sequence[float]]] = None,
    camera: Optional[Dict[str, Any]] = None,
    azimuth: float = 0.0,
    elevation: float = 0.0,
    roll: float = 0.0,
    zoom: float = 1.0,
    dolly: float = 1.0,
    size: Tuple[int, int] = (256, 256),
    background: Sequence[float] = (0.0, 0.0, 0.0),
    mapper: str = "gpu",
    frames: int = 1,
    orbit_step_deg: float = 0.0,
    direction_as_user_matrix: bool = False,
    lights: Optional[Sequence[Dict[str, Any]]] = None,
    volumetric_scattering_blending: float = 0.0,
    global_illumination_reach: float = 0.0,
    scattering_anisotropy: float = 0.0,
    _window_class: Optional[str] = None,
) -> Dict[str, Any]:
    """Render a volume with VTK offscreen and return the picture and camera.

    Parameters
    ----------
    array : numpy.ndarray
        Scalars, shape ``(nz, ny, nx)``, x fastest; uint8, int8, uint16, int16,
        uint32, int32, float32 or float64. Not copied when C-contiguous.
    spacing, origin : sequence of 3 float
        Voxel spacing ``(sx, sy, sz)`` and world position of voxel (0, 0, 0).
    direction : (3, 3) array_like, optional
        ITK direction; column i is the world direction of index axis i.
        Passed to ``vtkImageData.SetDirectionMatrix`` (the FP mapper ignores it).
    world_from_volume : (4, 4) array_like, optional
        Extra model matrix, set as the ``vtkVolume`` user matrix.
    color_points : list of (x, r, g, b), optional
        ``vtkColorTransferFunction.AddRGBPoint`` nodes, r, g, b in [0, 1].
    opacity_points : list of (x, a), optional
        ``vtkPiecewiseFunction.AddPoint`` nodes of the scalar opacity.
        If neither these nor ``labels`` are given, VTK's GPU defaults for empty
        TFs are used explicitly on both mappers: colour black->white and opacity
        0->0.5 over the data range [min, max].
    gradient_opacity_points : list of (g, a), optional
        Gradient-opacity nodes; None means no gradient opacity at all (the
        property's GO function is never created, §4).
    labels : dict {int: (r, g, b, a)}, optional
        Label-field classification; builds both TFs (see ``_label_points``):
        each listed label is a plateau of +-0.49, unlisted integers are
        transparent. Use with ``interpolation="nearest"`` for exact classes.
        Mutually exclusive with ``color_points``/``opacity_points``.
    blend : {"composite", "mip", "minip", "average", "additive", "iso"}
        ``mapper.SetBlendModeTo*``. "average" and "iso" are GPU only.
    iso_values : sequence of float
        Contour values for ``blend="iso"`` (``GetIsoSurfaceValues().SetValue``).
    interpolation : {"linear", "nearest"}
        Volume (and, on the GPU, TF-table) interpolation. Note VTK's own
        property default is nearest; ours is linear.
    shade, ambient, diffuse, specular, specular_power : bool, float
        Volume property lighting (default headlight of the renderer).
    opacity_unit_distance : float
        ``ScalarOpacityUnitDistance`` u in alpha' = 1 - (1 - alpha)^(step/u).
    sample_distance : float, optional
        None keeps the mapper's auto-adjusted default; a float turns
        ``AutoAdjustSampleDistances`` off and sets ``SampleDistance``.
    clip_planes : list of (origin, normal)
        World-space planes; VTK keeps the points with n . (p - o) >= 0.
    cropping : ((x0, x1), (y0, y1), (z0, z1)), optional
        Cropping region planes in data coordinates (origin and spacing
        applied), sub-volume flag: only the box inside is rendered.
    camera : dict, optional
        ``position``, ``focal_point`` (required), ``view_up`` (0,1,0),
        ``view_angle`` (30), ``parallel_projection`` (False),
        ``parallel_scale`` (1), used as is; ``clipping_range`` is accepted but
        recomputed. If None: ``renderer.ResetCamera()`` on the volume, then
        Azimuth, Elevation, Roll, Zoom, Dolly with the values below, then
        ``OrthogonalizeViewUp``.
    azimuth, elevation, roll, zoom, dolly : float
        Camera moves applied after ResetCamera (ignored when ``camera`` given).
    size : (int, int)
        Image (width, height) in pixels.
    background : (r, g, b)
        Renderer background; its alpha is 0, so output alpha = volume alpha.
    mapper : {"gpu", "fixed"}
        vtkGPUVolumeRayCastMapper (OpenGL) or vtkFixedPointVolumeRayCastMapper.
    frames : int
        Number of frames to render with the same pipeline (for benchmarks).
    orbit_step_deg : float
        Camera azimuth added between consecutive frames.
    direction_as_user_matrix : bool
        False (default, faithful to VTK): origin and direction go on the
        vtkImageData, so the FP mapper ignores the direction (§10) and draws
        a directed image (most NIfTI files) in the wrong place. True: the image
        gets origin 0 and identity direction and the vtkVolume user matrix
        becomes ``world_from_volume @ [[direction, origin], [0, 1]]``, which
        places the same world scene on both mappers. ``cropping`` planes are
        then in spacing * ijk units (no origin).
    lights : list of dict, optional
        Directional scene lights instead of the renderer's automatic headlight:
        ``direction`` (of travel, world units: VTK's ``focal_point - position``),
        ``intensity`` (1), ``color`` (white). None keeps the headlight.
    volumetric_scattering_blending, global_illumination_reach : float
        GPU mapper only (VTK >= 9.2): ``SetVolumetricScatteringBlending`` (0: no
        volumetric shadows; in (0, 1] shadows blended with gradient shading by
        the gradient magnitude; 2: scattering only) and
        ``SetGlobalIlluminationReach`` (shadow-ray reach, 0..1 of the volume).
    scattering_anisotropy : float
        ``vtkVolumeProperty.SetScatteringAnisotropy`` (Henyey-Greenstein g).

    Returns
    -------
    dict
        ``image``: float32 (H, W, 4) in [0, 1], row 0 at the top, of the last
        frame; ``camera``: the camera of the last frame (see ``camera``, plus
        ``clipping_range``); ``seconds``: list of per-frame ``Render()`` times
        (the first includes shader compilation and texture upload);
        ``sample_distance``: the ray step VTK uses (§2, for information);
        ``window``, ``gl_renderer``: what rendered it; ``vtk_log``: VTK warnings.

    Raises
    ------
    ValueError, TypeError
        For arguments VTK would silently misuse (unknown blend, FP + iso, ...).
    RuntimeError
        When VTK reports an error during the render (e.g. shader failure), as
        the picture would then be meaningless.
    """
    v = _vtk()
    if blend not in BLEND_MODES:
        raise ValueError(f"blend must be one of {sorted(BLEND_MODES)}, got {blend!r}")
    if mapper not in ("gpu", "fixed"):
        raise ValueError(f"mapper must be 'gpu' or 'fixed', got {mapper!r}")
    if mapper == "fixed" and blend not in _FP_BLENDS:
        raise ValueError(f"vtkFixedPointVolumeRayCastMapper has no {blend!r} blend mode")
    if interpolation not in ("linear", "nearest"):
        raise ValueError(f"interpolation must be 'linear' or 'nearest', got {interpolation!r}")
    if labels is not None and (color_points is not None or opacity_points is not None):
        raise ValueError("give either labels or color_points/opacity_points, not both")
    if mapper != "gpu" and (volumetric_scattering_blending or global_illumination_reach):
        raise ValueError("volumetric scattering is vtkGPUVolumeRayCastMapper's only")
    frames = int(frames)
    if frames < 1:
        raise ValueError("frames must be >= 1")
    width, height = (int(s) for s in size)

    window_class = _window_class
    if window_class is None:
        probe = _probe()
        if not probe.get("ok"):
            raise RuntimeError(probe.get("reason"))
        window_class = probe["window"]

    # Collect VTK's messages for the duration of the call: errors become a
    # RuntimeError instead of a silently black picture. The previous output
    # window is restored in `finally`, so other VTK users are unaffected.
    log = v["vtkStringOutputWindow"]()
    prev_out = v["vtkOutputWindow"].GetInstance()
    v["vtkOutputWindow"].SetInstance(log)
    rw = None
    try:
        user = None if world_from_volume is None else np.asarray(world_from_volume, dtype=float)
        if user is not None and user.shape != (4, 4):
            raise ValueError("world_from_volume must be 4x4")
        if direction_as_user_matrix:
            pose = np.eye(4)
            if direction is not None:
                pose[:3, :3] = np.asarray(direction, dtype=float)
            pose[:3, 3] = [float(o) for o in origin]
            user = pose if user is None else user @ pose
            origin, direction = (0.0, 0.0, 0.0), None
        # `flat`/`vtk_arr` stay referenced until the render is done: VTK reads numpy memory.
        img, flat, vtk_arr = _as_vtk_image(v, array, spacing, origin, direction)
        # Finite data range; this is also the GPU table range (ColorRangeType /
        # ScalarOpacityRangeType = SCALAR, §1), so TFs are sampled over [min, max].
        finite = flat[np.isfinite(flat)] if flat.dtype.kind == "f" else flat
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)

        # ---- transfer functions, exactly from the nodes given
        ctf = v["vtkColorTransferFunction"]()
        otf = v["vtkPiecewiseFunction"]()
        if labels is not None:
            color_points, opacity_points = _label_points(labels)
        if color_points is None:
            color_points = [(lo, 0.0, 0.0, 0.0), (hi, 1.0, 1.0, 1.0)]
        if opacity_points is None:
            opacity_points = [(lo, 0.0), (hi, 0.5)]
        for x, r, g, b in color_points:
            ctf.AddRGBPoint(float(x), float(r), float(g), float(b))
        for x, a in opacity_points:
            otf.AddPoint(float(x), float(a))

        prop = v["vtkVolumeProperty"]()
        prop.SetColor(ctf)
        prop.SetScalarOpacity(otf)
        if gradient_opacity_points is not None:
            gtf = v["vtkPiecewiseFunction"]()
            for gm, a in gradient_opacity_points:
                gtf.AddPoint(float(gm), float(a))
            prop.SetGradientOpacity(gtf)
        # else: never call GetGradientOpacity(): it would create a default GO
        # and switch the GPU mapper's gradient-opacity path on (§4).
        if interpolation == "linear":
            prop.SetInterpolationTypeToLinear()
        else:
            prop.SetInterpolationTypeToNearest()
        prop.SetShade(1 if shade else 0)
        prop.SetAmbient(float(ambient))
        prop.SetDiffuse(float(diffuse))
        prop.SetSpecular(float(specular))
        prop.SetSpecularPower(float(specular_power))
        prop.SetScalarOpacityUnitDistance(float(opacity_unit_distance))
        if scattering_anisotropy:
            prop.SetScatteringAnisotropy(float(scattering_anisotropy))
        for i, iso in enumerate(iso_values):
            prop.GetIsoSurfaceValues().SetValue(i, float(iso))

        # ---- mapper
        m = v[mapper]()
        m.SetInputData(img)
        getattr(m, BLEND_MODES[blend])()
        if mapper == "gpu":
            m.SetUseJittering(0)  # deterministic samples at t = k * step (§3)
            if volumetric_scattering_blending:
                m.SetVolumetricScatteringBlending(float(volumetric_scattering_blending))
                m.SetGlobalIlluminationReach(float(global_illumination_reach))
        if sample_distance is not None:
            m.SetAutoAdjustSampleDistances(0)
            m.SetSampleDistance(float(sample_distance))
        for po, pn in clip_planes:
            plane = v["vtkPlane"]()
            plane.SetOrigin(*map(float, po))
            plane.SetNormal(*map(float, pn))
            m.AddClippingPlane(plane)
        if cropping is not None:
            (x0, x1), (y0, y1), (z0, z1) = cropping
            m.SetCropping(1)
            m.SetCroppingRegionPlanes(float(x0), float(x1), float(y0), float(y1), float(z0), float(z1))
            m.SetCroppingRegionFlagsToSubVolume()

        vol = v["vtkVolume"]()
        vol.SetMapper(m)
        vol.SetProperty(prop)
        if user is not None:
            mat = v["vtkMatrix4x4"]()
            mat.DeepCopy(user.ravel().tolist())  # row-major, like numpy
            vol.SetUserMatrix(mat)

        # ---- window, renderer, camera
        rw = _make_window(window_class)
        ren, cam = _stage(v, rw, vol, background, width, height, camera, azimuth, elevation, roll, zoom, dolly)
        if lights is not None:
            ren.AutomaticLightCreationOff()
            ren.RemoveAllLights()
            for spec in lights:
                light = v["vtkLight"]()
                light.SetLightTypeToSceneLight()  # fixed in the world, as voxray's lights
                light.SetPositional(0)
                d = [float(c) for c in spec["direction"]]
                light.SetFocalPoint(0.0, 0.0, 0.0)
                light.SetPosition(-d[0], -d[1], -d[2])
                light.SetIntensity(float(spec.get("intensity", 1.0)))
                light.SetColor(*[float(c) for c in spec.get("color", (1.0, 1.0, 1.0))])
                ren.AddLight(light)

        # ---- frames: same pipeline, only the camera moves
        seconds = []
        for k in range(frames):
            if k:
                cam.Azimuth(float(orbit_step_deg))
            ren.ResetCameraClippingRange()
            t0 = time.perf_counter()
            rw.Render()
            # Render() may return before the GPU is done; glFinish for honest timings.
            rw.WaitForCompletion()
            seconds.append(time.perf_counter() - t0)

        # ---- readback of the back buffer, bottom-up float RGBA (8-bit precision)
        image = _read_rgba(v, rw, width, height)

        text = log.GetOutput() or ""
        if "ERROR:" in text:
            raise RuntimeError("VTK reported an error while rendering:\n" + text.strip())
        return dict(
            image=image,
            camera=_camera_dict(cam),
            seconds=seconds,
            sample_distance=_effective_sample_distance(mapper, sample_distance, spacing, user),
            window=window_class,
            gl_renderer=_gl_renderer(rw),
            vtk_log=[s for s in text.split("\n\n") if s.strip()],
        )
    finally:
        if rw is not None:
            # Finalize releases the GL resources of every prop and destroys the
            # context; without it, many calls in one process leak contexts.
            rw.Finalize()
        v["vtkOutputWindow"].SetInstance(prev_out)


# --------------------------------------------------------------------------- several volumes
#: Keys of one input of ``vtk_render_multi`` (the per-volume arguments of ``vtk_render``).
_MULTI_INPUT_KEYS = frozenset({
    "array", "spacing", "origin", "direction", "world_from_volume", "color_points", "opacity_points",
    "gradient_opacity_points", "interpolation", "shade", "ambient", "diffuse", "specular",
    "specular_power", "opacity_unit_distance",
})


def _multi_input_volume(v, spec: Dict[str, Any], keep: list):
    """One ``vtkMultiVolume`` input: its vtkImageData and a vtkVolume with property and user matrix.

    The property is built exactly as ``vtk_render`` builds it (TF nodes as given, VTK's GPU
    defaults for missing TFs, no gradient opacity unless asked for). ``keep`` receives the
    numpy buffer and VTK arrays, which must outlive the render.
    """
    unknown = set(spec) - _MULTI_INPUT_KEYS
    if unknown:
        raise ValueError(f"unknown input keys {sorted(unknown)}; use {sorted(_MULTI_INPUT_KEYS)}")
    if "array" not in spec:
        raise ValueError("every input needs an 'array'")
    interpolation = spec.get("interpolation", "linear")
    if interpolation not in ("linear", "nearest"):
        raise ValueError(f"interpolation must be 'linear' or 'nearest', got {interpolation!r}")
    img, flat, vtk_arr = _as_vtk_image(v, spec["array"], spec.get("spacing", (1.0, 1.0, 1.0)),
                                       spec.get("origin", (0.0, 0.0, 0.0)), spec.get("direction"))
    keep.extend((img, flat, vtk_arr))
    finite = flat[np.isfinite(flat)] if flat.dtype.kind == "f" else flat
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    color_points = spec.get("color_points") or [(lo, 0.0, 0.0, 0.0), (hi, 1.0, 1.0, 1.0)]
    opacity_points = spec.get("opacity_points") or [(lo, 0.0), (hi, 0.5)]
    ctf = v["vtkColorTransferFunction"]()
    for x, r, g, b in color_points:
        ctf.AddRGBPoint(float(x), float(r), float(g), float(b))
    otf = v["vtkPiecewiseFunction"]()
    for x, a in opacity_points:
        otf.AddPoint(float(x), float(a))
    prop = v["vtkVolumeProperty"]()
    prop.SetColor(ctf)
    prop.SetScalarOpacity(otf)
    if spec.get("gradient_opacity_points") is not None:
        gtf = v["vtkPiecewiseFunction"]()
        for gm, a in spec["gradient_opacity_points"]:
            gtf.AddPoint(float(gm), float(a))
        prop.SetGradientOpacity(gtf)
    if interpolation == "linear":
        prop.SetInterpolationTypeToLinear()
    else:
        prop.SetInterpolationTypeToNearest()
    prop.SetShade(1 if spec.get("shade", False) else 0)
    prop.SetAmbient(float(spec.get("ambient", 0.1)))
    prop.SetDiffuse(float(spec.get("diffuse", 0.7)))
    prop.SetSpecular(float(spec.get("specular", 0.2)))
    prop.SetSpecularPower(float(spec.get("specular_power", 10.0)))
    prop.SetScalarOpacityUnitDistance(float(spec.get("opacity_unit_distance", 1.0)))
    vol = v["vtkVolume"]()
    vol.SetProperty(prop)
    user = spec.get("world_from_volume")
    if user is not None:
        user = np.asarray(user, dtype=float)
        if user.shape != (4, 4):
            raise ValueError("world_from_volume must be 4x4")
        mat = v["vtkMatrix4x4"]()
        mat.DeepCopy(user.ravel().tolist())  # row-major, like numpy
        vol.SetUserMatrix(mat)
    keep.extend((ctf, otf, prop))
    return img, vol


def _multi_sample_distance(inputs: Sequence[Dict[str, Any]], sample_distance: Optional[float]) -> float:
    """The step VTK takes through a vtkMultiVolume (for reporting): the explicit one, or with
    AutoAdjustSampleDistances the smallest world spacing of the input on port 0 *only*
    (vtkOpenGLGPUVolumeRayCastMapper::vtkInternal::UpdateSamplingDistance reads
    ``GetTransformedInput(0)`` and ``AssembledInputs[0].Volume->GetMatrix()``)."""
    if sample_distance is not None:
        return float(sample_distance)
    first = inputs[0]
    return _effective_sample_distance("gpu", None, first.get("spacing", (1.0, 1.0, 1.0)),
                                      first.get("world_from_volume"))


def vtk_render_multi(
    inputs: Sequence[Dict[str, Any]],
    *,
    sample_distance: Optional[float] = None,
    camera: Optional[Dict[str, Any]] = None,
    azimuth: float = 0.0,
    elevation: float = 0.0,
    roll: float = 0.0,
    zoom: float = 1.0,
    dolly: float = 1.0,
    size: Tuple[int, int] = (128, 128),
    background: Sequence[float] = (0.0, 0.0, 0.0),
    _window_class: Optional[str] = None,
) -> Dict[str, Any]:
    """Render several volumes in one ``vtkMultiVolume`` on one ``vtkGPUVolumeRayCastMapper``.

    This is VTK's multi-volume path (VTK-SEMANTICS.md §12): input ``n`` of the list goes on
    mapper input port ``n`` and its own ``vtkVolume`` (property and user matrix) is registered
    with ``vtkMultiVolume.SetVolume(volume, n)``; only the vtkMultiVolume is added to the
    renderer. VTK samples every input at each step of one ray through the union box and
    composites them in port order. Only composite blending exists on this path; lighting and the
    sample distance come from port 0. Window, readback, jittering (off), camera handling and
    the returned picture are exactly those of :func:`vtk_render`.

    Parameters
    ----------
    inputs : list of dict
        One dict per volume, in port order, with the per-volume keywords of :func:`vtk_render`:
        ``array`` (required), ``spacing``, ``origin``, ``direction``, ``world_from_volume``
        (the vtkVolume user matrix), ``color_points``, ``opacity_points``,
        ``gradient_opacity_points``, ``interpolation``, ``shade``, ``ambient``, ``diffuse``,
        ``specular``, ``specular_power``, ``opacity_unit_distance``.
    sample_distance : float, optional
        None keeps VTK's AutoAdjustSampleDistances, which steps by the smallest world spacing
        of **port 0's** input whatever the others are; a float is used for the whole scene.
    camera, azimuth, elevation, roll, zoom, dolly, size, background
        As in :func:`vtk_render`; ``ResetCamera`` uses ``vtkMultiVolume.GetBounds()``.

    Returns
    -------
    dict
        ``image`` (float32 (H, W, 4), row 0 at the top), ``camera``, ``seconds``,
        ``sample_distance`` (the step VTK uses, see ``sample_distance``), ``bounds`` (what
        ``vtkMultiVolume.GetBounds()`` reported), ``fragment_shader`` (the GLSL VTK generated for
        this scene, or None if it could not be read back), ``window``, ``gl_renderer``, ``vtk_log``.
    """
    from vtkmodules.vtkRenderingVolume import vtkMultiVolume

    v = _vtk()
    inputs = list(inputs)
    if len(inputs) < 1:
        raise ValueError("vtk_render_multi needs at least one input")
    width, height = (int(s) for s in size)
    window_class = _window_class
    if window_class is None:
        probe = _probe()
        if not probe.get("ok"):
            raise RuntimeError(probe.get("reason"))
        window_class = probe["window"]

    log = v["vtkStringOutputWindow"]()
    prev_out = v["vtkOutputWindow"].GetInstance()
    v["vtkOutputWindow"].SetInstance(log)
    rw = None
    keep: list = []  # numpy buffers and VTK objects that must outlive the render
    try:
        mapper = v["gpu"]()
        mapper.SetUseJittering(0)  # deterministic samples at t = k * step (§3)
        mapper.SetBlendModeToComposite()  # the only mode vtkMultiVolume implements
        if sample_distance is not None:
            mapper.SetAutoAdjustSampleDistances(0)
            mapper.SetSampleDistance(float(sample_distance))
        multi = vtkMultiVolume()
        multi.SetMapper(mapper)
        for port, spec in enumerate(inputs):
            img, vol = _multi_input_volume(v, spec, keep)
            mapper.SetInputDataObject(port, img)
            multi.SetVolume(vol, port)
            keep.append(vol)

        rw = _make_window(window_class)
        ren, cam = _stage(v, rw, multi, background, width, height, camera, azimuth, elevation, roll, zoom, dolly)
        ren.ResetCameraClippingRange()
        t0 = time.perf_counter()
        rw.Render()
        rw.WaitForCompletion()
        seconds = [time.perf_counter() - t0]

        image = _read_rgba(v, rw, width, height)

        shader = None
        try:
            program = rw.GetShaderCache().GetLastShaderBound()
            source = program.GetFragmentShader().GetSource() if program is not None else ""
            shader = source if "castRay" in source else None
        except Exception:  # only informative; older VTK may not expose it
            shader = None

        text = log.GetOutput() or ""
        if "ERROR:" in text:
            raise RuntimeError("VTK reported an error while rendering:\n" + text.strip())
        return dict(
            image=image,
            camera=_camera_dict(cam),
            seconds=seconds,
            sample_distance=_multi_sample_distance(inputs, sample_distance),
            bounds=tuple(float(b) for b in multi.GetBounds()),
            fragment_shader=shader,
            window=window_class,
            gl_renderer=_gl_renderer(rw),
            vtk_log=[s for s in text.split("\n\n") if s.strip()],
        )
    finally:
        if rw is not None:
            rw.Finalize()
        v["vtkOutputWindow"].SetInstance(prev_out)


__all__.append("vtk_render_multi")


# --------------------------------------------------------------------------- CLI probe
def _main(argv: Sequence[str]) -> int:
    if len(argv) >= 2 and argv[0] == "--probe-class":
        print(json.dumps(_probe_in_this_process(argv[1])))
        return 0
    if argv and argv[0] == "--probe":
        ok, why = vtk_available()
        print(("OK: " if ok else "UNAVAILABLE: ") + why)
        return 0 if ok else 1
    print("usage: vtk_reference.py --probe | --probe-class CLASS", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
