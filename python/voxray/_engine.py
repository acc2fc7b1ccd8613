"""The engine call under :func:`voxray.render` and :meth:`voxray.Scene.render`: prepared layers, a
view and the frame settings in, an :class:`~voxray.Image` out.

Private: :mod:`voxray.render` (the public entry point) and :mod:`voxray.scene` both render through
:func:`render_layers`, and neither imports the other for it. ``_core.render_scene`` is called in
exactly one place, :func:`render_layers`.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
import warnings
from typing import Any, Iterable, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _core
from ._numbers import exact_int
from .camera import Camera
from .errors import VoxrayError, VoxrayWarning
from .image import Image
from .layer import Layer, _box, _planes

__all__ = ["BACKENDS", "CancelToken", "render_layers", "scene_bounds", "gpu_adapters"]

#: A flag that stops a render started with it (``render(..., cancel=token)``) from any thread:
#: ``token.cancel()``; the render raises :class:`voxray.RenderCancelled` within a tile's time (CPU)
#: or a band of rows (GPU). A token stays cancelled; use a new one per job.
CancelToken = _core.CancelToken

#: The engines ``backend=`` chooses from (see :func:`voxray.render`).
BACKENDS = ("auto", "cpu", "gpu", "gpu-software")
# The engines each backend tries, in order (`_core.render_scene`'s `engine`): "auto" takes a
# hardware GPU when there is one, else the CPU engine (never a software adapter: the CPU engine
# beats it); "gpu" takes any adapter, hardware first, and is an error without one.
_ENGINES = {"auto": ("gpu-hardware", "cpu"), "cpu": ("cpu",), "gpu": ("gpu",), "gpu-software": ("gpu-software",)}


#: The largest image side (the core's MAX_IMAGE_SIDE; it also bounds the pixel count).
MAX_IMAGE_SIDE = 16384


def whole_number(value: Any, what: str, lo: int, hi: int) -> int:
    """``value`` as an int in [lo, hi]: an integer, or a float with no fractional part (never
    truncated silently), else a VoxrayError naming ``what`` and the value."""
    out = exact_int(value)
    if out is None:
        raise VoxrayError(f"{what}={value!r} must be a whole number (it is not rounded for you)")
    if not lo <= out <= hi:
        raise VoxrayError(f"{what}={out} must lie in [{lo}, {hi}]")
    return out


def _size(size: Any) -> Tuple[int, int]:
    try:
        w, h = size
    except (TypeError, ValueError):
        raise VoxrayError(f"size {size!r} must be (width, height)") from None
    # Whole numbers here (never truncated); the core bounds them (at most MAX_IMAGE_SIDE a side
    # and 2^26 pixels), naming the size.
    w, h = (whole_number(v, f"size[{i}]", -(2**62), 2**62) for i, v in enumerate((w, h)))
    if w < 1 or h < 1:
        raise VoxrayError(f"size {w}x{h}: width and height must be at least 1")
    return w, h


def scene_bounds(layers: Sequence[Layer]) -> Tuple[float, ...]:
    """World bounds of the union of the visible layers."""
    boxes = np.array([layer.bounds for layer in layers if layer.visible])
    if boxes.size == 0:
        raise VoxrayError(f"all {len(layers)} layers are hidden; nothing to draw")
    return (boxes[:, 0].min(), boxes[:, 1].max(), boxes[:, 2].min(), boxes[:, 3].max(), boxes[:, 4].min(), boxes[:, 5].max())


def anatomical(layers: Sequence[Layer]) -> bool:
    """Whether the default camera takes 3D Slicer's anterior view: every visible layer's volume
    lies in a patient's world (:attr:`voxray.Volume.anatomical`)."""
    visible = [layer for layer in layers if layer.visible]
    return bool(visible) and all(getattr(layer.volume, "anatomical", False) for layer in visible)


def frame_layers(layers: Sequence[Layer], camera: Camera, width: int, height: int) -> List[Layer]:
    """``layers`` with each layer of a multiscale proxy (:meth:`voxray.multiscale.Multiscale.proxy`)
    replaced by its frame's layer: the level and the bricks that ``camera`` needs at ``width`` x
    ``height`` pixels. A mask naming a replaced layer finds its replacement (``_stands_for``)."""
    sources = {id(layer.mask.source) for layer in layers if layer.mask is not None and isinstance(layer.mask.source, Layer)}
    if any(isinstance(layer.mask.source, int) for layer in layers if layer.mask is not None) and \
            any(getattr(layer, "_frame_source", None) is not None for layer in layers):
        raise VoxrayError("a scene with a multiscale store names its mask sources by layer, not by index (a store's "
                          "frame may be drawn as several layers)")
    out: List[Layer] = []
    for layer in layers:
        source = getattr(layer, "_frame_source", None)
        if source is None:
            out.append(layer)
            continue
        ms, drawing, options = source
        # A mask source must stay one layer: drawn from one level.
        drawn = ms.frame_layers(camera, width, height, layer_options=dict(options, mask=layer.mask),
                                single_level=id(layer) in sources, **drawing)
        for new in drawn:
            new._stands_for = layer
        out.extend(drawn)
    return out


def frame_camera(layers: Sequence[Layer], camera: Optional[Camera], size: Tuple[int, int], *, azimuth: float = 0.0,
                 elevation: float = 0.0, roll: float = 0.0, zoom: float = 1.0, dolly: float = 1.0,
                 parallel: bool = False) -> Camera:
    """The camera a frame of ``layers`` is drawn with: ``camera`` (copied) orbited by the view
    keywords, or VTK's reset camera of the scene's bounds when it is None. The one definition
    behind :func:`render_layers` and :meth:`voxray.Scene.path_tracer` (the viewer's accumulation),
    so both see the same rays."""
    width, height = size
    if camera is None:
        return Camera.looking_at(scene_bounds(layers), aspect=width / height, azimuth=azimuth, elevation=elevation,
                                 roll=roll, zoom=zoom, dolly=dolly, parallel=parallel, anatomical=anatomical(layers))
    return camera.copy().orbit(azimuth=azimuth, elevation=elevation, roll=roll, zoom=zoom, dolly=dolly)


def render_layers(
    layers: Sequence[Layer],
    *,
    camera: Optional[Camera] = None,
    azimuth: float = 0.0,
    elevation: float = 0.0,
    roll: float = 0.0,
    zoom: float = 1.0,
    dolly: float = 1.0,
    parallel: bool = False,
    size: Tuple[int, int] = (512, 512),
    background: Optional[Sequence[float]] = (0.0, 0.0, 0.0),
    threads: Optional[int] = None,
    empty_space_skipping: bool = True,
    simd: bool = True,
    overlap: str = "mix",
    world_crop: Any = None,
    sample_distance: Optional[float] = None,
    clip_planes: Iterable[Any] = (),
    preview: int = 1,
    backend: str = "auto",
    cancel: Optional["CancelToken"] = None,
    lighting: Any = "headlight",
    lights: Any = None,
    exact: Optional[bool] = None,
) -> Image:
    """Renders prepared layers: the one path behind :func:`render` and :meth:`Scene.render`.

    Ctrl-C (or any signal handler that raises) stops the native render within a tile's time (CPU)
    or a band of rows (GPU) and raises here; so does ``cancel.cancel()`` from another thread, as
    :class:`voxray.RenderCancelled`.
    """
    if cancel is not None and not isinstance(cancel, CancelToken):
        raise VoxrayError(f"cancel={cancel!r} must be a voxray.CancelToken")
    if backend not in BACKENDS:
        raise VoxrayError(f"backend={backend!r}; choose one of {', '.join(BACKENDS)}")
    if isinstance(preview, bool) or not isinstance(preview, (int, np.integer)) or not 1 <= preview <= 16:
        raise VoxrayError(f"preview={preview!r} must be a whole factor from 1 (full quality) to 16")
    if overlap not in ("mix", "over"):
        raise VoxrayError(f"overlap={overlap!r}; choose 'mix' or 'over'")
    if exact is not None and not isinstance(exact, (bool, np.bool_)):
        raise VoxrayError(f"exact={exact!r} must be True (the CPU's interpolation), False (hardware filtering) "
                          "or None (fast on a hardware GPU, exact on a software one)")
    width, height = _size(size)
    camera = frame_camera(layers, camera, (width, height), azimuth=azimuth, elevation=elevation, roll=roll, zoom=zoom,
                          dolly=dolly, parallel=parallel)
    if any(getattr(layer, "_frame_source", None) is not None for layer in layers):
        f = int(preview) if isinstance(preview, (int, np.integer)) else 1
        layers = frame_layers(layers, camera, max(1, -(-width // f)), max(1, -(-height // f)))
    if background is not None:
        bg = tuple(float(c) for c in background)
        if len(bg) != 3 or any(not 0.0 <= c <= 1.0 for c in bg):
            raise VoxrayError(f"background {background!r} must be (r, g, b) in [0, 1], or None for transparent")
    if threads is not None:
        threads = whole_number(threads, "threads", 1, 4096)
    from .lighting import parse_lighting, parse_lights

    if parse_lighting(lighting)[0] == "path":
        # Path tracing is its own progressive estimator (delta tracking needs no sample distance),
        # drawn to its samples per pixel here; the viewer drives voxray.pathtrace.PathTracer itself.
        from .pathtrace import render_path

        if preview != 1:
            raise VoxrayError(f"preview={preview!r}: a path-traced frame converges by samples, not by preview")
        return render_path(layers, settings=parse_lighting(lighting)[1], lights=parse_lights(lights), camera=camera,
                           size=(width, height), background=background, clip_planes=clip_planes,
                           world_crop=world_crop, overlap=overlap, threads=threads, backend=backend, cancel=cancel)
    light_mode, light_options, core_lights = _core_lighting(lighting, lights)
    core_layers = [layer._core_layer(layers, n) for n, layer in enumerate(layers)]
    # A preview frame: `preview` times fewer pixels per axis and `preview` times longer steps
    # (opacity is corrected for the step, so the look is kept), upsampled afterwards. The core
    # scales the step (given or default) by the factor.
    step = None if sample_distance is None else float(sample_distance)
    render_w, render_h = (width, height) if preview == 1 else (max(1, -(-width // preview)), max(1, -(-height // preview)))
    if backend != "cpu":
        _quiet_headless_vulkan()
    options = dict(
        width=render_w,
        height=render_h,
        camera=camera,
        overlap=overlap,
        sample_distance=step,
        step_factor=float(preview),
        clip_planes=_planes(clip_planes),
        world_crop=_box(world_crop, "world_crop", "(x0, x1, y0, y1, z0, z1) in world coordinates"),
        threads=threads,
        empty_space_skipping=bool(empty_space_skipping),
        simd=bool(simd),
        cancel=cancel,
        lighting=light_mode,
        lighting_options=light_options,
        lights=core_lights,
        sampling="auto" if exact is None else ("exact" if exact else "fast"),
    )
    premultiplied, used = _render_with_policy(core_layers, _ENGINES[backend], options)
    if preview > 1:
        premultiplied = _upsample(premultiplied, width, height)
    img = Image(premultiplied, background=background)
    img.camera = camera
    img.backend = used
    return img


def render_partial(
    layers: Union[Layer, Sequence[Layer]],
    *,
    full_shape: Sequence[int],
    offset: Sequence[int],
    owned: Sequence[Sequence[int]],
    value_ranges: Sequence[Tuple[float, float]],
    camera: Camera,
    size: Tuple[int, int],
    threads: Optional[int] = None,
    sample_distance: Optional[float] = None,
    clip_planes: Iterable[Any] = (),
    world_crop: Any = None,
    empty_space_skipping: bool = True,
    simd: bool = True,
    preview: int = 1,
    overlap: str = "mix",
) -> Tuple[np.ndarray, Optional[np.ndarray]]:
    """One box's partial image of a whole volume's (or a scene's) frame
    (:func:`voxray._core.render_partial`, what ``voxray.distributed`` renders on each worker), at
    ``size`` divided by ``preview``. ``layers``: one layer, or a scene's layers whose volumes are
    the same box's arrays of one grid (masks name their label layer in the list);
    ``value_ranges``: each whole layer's (min, max).

    Examples
    --------
    >>> import numpy as np, voxray
    >>> from voxray._engine import render_partial
    >>> whole = np.arange(8 * 8 * 8, dtype=np.float32).reshape(8, 8, 8)
    >>> low = voxray.Layer(voxray.Volume(np.ascontiguousarray(whole[:6])), cmap="gray", range=(0, 511), blend="mip")
    >>> cam = voxray.Camera.looking_at((0, 7, 0, 7, 0, 7), aspect=1.0)
    >>> rgba, extreme = render_partial(low, full_shape=(8, 8, 8), offset=(0, 0, 0), owned=((0, 4), (0, 8), (0, 8)),
    ...                                value_ranges=[(0.0, 511.0)], camera=cam, size=(16, 16))
    >>> rgba.shape, extreme.shape, bool(np.isfinite(extreme).any())
    ((16, 16, 4), (16, 16), True)
    """
    if isinstance(preview, bool) or not isinstance(preview, (int, np.integer)) or not 1 <= preview <= 16:
        raise VoxrayError(f"preview={preview!r} must be a whole factor from 1 (full quality) to 16")
    width, height = _size(size)
    render_w, render_h = (width, height) if preview == 1 else (max(1, -(-width // preview)), max(1, -(-height // preview)))
    if threads is not None:
        threads = whole_number(threads, "threads", 1, 4096)
    scene = [layers] if isinstance(layers, Layer) else list(layers)
    core_layers = [layer._core_layer(scene, n) for n, layer in enumerate(scene)]
    rgba, extreme = _core.render_partial(
        core_layers, full_shape=tuple(int(n) for n in full_shape), offset=tuple(int(n) for n in offset),
        owned=tuple((int(a), int(b)) for a, b in owned),
        value_ranges=[(float(lo), float(hi)) for lo, hi in value_ranges],
        width=render_w, height=render_h, camera=camera, overlap=overlap,
        sample_distance=None if sample_distance is None else float(sample_distance), step_factor=float(preview),
        clip_planes=_planes(clip_planes),
        world_crop=_box(world_crop, "world_crop", "(x0, x1, y0, y1, z0, z1) in world coordinates"),
        threads=threads, empty_space_skipping=bool(empty_space_skipping), simd=bool(simd))
    return rgba, extreme


def _core_lighting(lighting: Any, lights: Any) -> Tuple[str, Optional[dict], list]:
    """``render_scene``'s lighting arguments of ``lighting=`` and ``lights=``."""
    import dataclasses

    from .lighting import parse_lighting, parse_lights

    mode, options = parse_lighting(lighting)
    rig = parse_lights(lights)
    core = [(light.kind, light.direction if light.kind == "directional" else light.position, light.u, light.v,
             light.color, light.intensity, light.image) for light in rig]
    return mode, None if options is None else dataclasses.asdict(options), core


# The GPU refusals already warned about (by their message): each is said once per process.
_WARNED: set = set()


def _render_with_policy(core_layers: list, engines: Sequence[str], options: dict) -> Tuple[np.ndarray, str]:
    """The backend policy: the engines of one backend, tried in order. A missing adapter moves on
    silently (that is what ``auto`` expects on a machine without a GPU). A GPU engine that refuses
    the frame (more layers or textures than it binds, a volume whose brick pool does not fit its
    texture limit, an image or table past its buffer limits, a device that is lost or does not
    open) moves on to the next
    engine, the CPU, which either draws it, with a VoxrayWarning that names why (once per reason),
    or raises its own error: a frame the CPU refuses too is the caller's mistake, not the GPU's."""
    refused = None
    for n, engine in enumerate(engines):
        last = n + 1 == len(engines)
        try:
            premultiplied, used = _core.render_scene(core_layers, engine=engine, **options)
        except _core.NoAdapterError as e:
            if last:
                raise VoxrayError(f"backend: {e}") from None
            continue
        except (VoxrayError, RuntimeError) as e:
            if last or engine == "cpu":
                raise
            refused = f"{type(e).__name__}: {e}" if not isinstance(e, VoxrayError) else str(e)
            continue
        if refused is not None and refused not in _WARNED:
            _WARNED.add(refused)
            warnings.warn(f"the GPU refused this frame, so the CPU engine drew it: {refused}", VoxrayWarning, stacklevel=4)
        return premultiplied, used
    raise VoxrayError(f"backend: none of {', '.join(engines)} could render")


def _quiet_headless_vulkan() -> None:
    """Mesa's Vulkan drivers print "XDG_RUNTIME_DIR is invalid or not set" to stderr when a GPU
    instance is created without a valid runtime directory (headless servers, containers, CI).
    Give the process a private one (mode 0700, as the XDG spec asks) only in that case; a valid
    setting is left alone."""
    current = os.environ.get("XDG_RUNTIME_DIR")
    if current and os.path.isdir(current):
        return
    path = tempfile.mkdtemp(prefix="voxray-xdg-")
    atexit.register(shutil.rmtree, path, ignore_errors=True)
    os.environ["XDG_RUNTIME_DIR"] = path


def gpu_adapters() -> Tuple[list, Optional[int]]:
    """The system's GPU adapters (name, backend, device type, driver, software?, largest 3D
    texture) and the index of the one ``backend="auto"`` would use (None: the CPU engine).

    Examples
    --------
    >>> adapters, auto = gpu_adapters()
    >>> auto is None or not adapters[auto]["software"]
    True
    """
    _quiet_headless_vulkan()
    rows, auto = _core.gpu_adapters()
    out = [dict(row, software=row["software"] == "true", max_texture_dimension_3d=int(row["max_texture_dimension_3d"]))
           for row in rows]
    return out, auto


def _upsample(rgba: np.ndarray, width: int, height: int) -> np.ndarray:
    """Bilinear upsampling of premultiplied RGBA (Pillow's float mode, per channel)."""
    from PIL import Image as PILImage

    channels = [np.asarray(PILImage.fromarray(np.ascontiguousarray(rgba[..., c], dtype=np.float32)).resize(
        (width, height), PILImage.BILINEAR)) for c in range(4)]
    return np.clip(np.stack(channels, axis=-1), 0.0, 1.0).astype(np.float32)
