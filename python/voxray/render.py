"""The :func:`render` entry point: a volume, its transfer functions and a view in; an Image out."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from typing import Any, Iterable, Optional, Sequence, Tuple, Union

import numpy as np

from . import _core
from .camera import Camera
from .errors import VoxrayError
from .image import Image
from .layer import BLEND_MODES, Layer, _box, _planes
from .transfer import ColorTF, LabelTable, OpacityTF
from .volume import Volume

__all__ = ["render", "render_layers", "BLEND_MODES"]

BACKENDS = ("auto", "cpu", "gpu", "gpu-software")
# The engines each backend tries, in order (`_core.render_scene`'s `engine`): "auto" takes a
# hardware GPU when there is one, else the CPU engine (never a software adapter: the CPU engine
# beats it); "gpu" takes any adapter, hardware first, and is an error without one.
_ENGINES = {"auto": ("gpu-hardware", "cpu"), "cpu": ("cpu",), "gpu": ("gpu",), "gpu-software": ("gpu-software",)}

#: The default background. Compared by identity: a Scene keeps its own background unless one is given.
BLACK = (0.0, 0.0, 0.0)


def _size(size: Any) -> Tuple[int, int]:
    try:
        w, h = size
        w, h = int(w), int(h)
    except (TypeError, ValueError):
        raise VoxrayError(f"size {size!r} must be (width, height)") from None
    if w < 1 or h < 1:
        raise VoxrayError(f"size {w}x{h}: width and height must be at least 1")
    return w, h


def scene_bounds(layers: Sequence[Layer]) -> Tuple[float, ...]:
    """World bounds of the union of the visible layers."""
    boxes = np.array([layer.bounds for layer in layers if layer.visible])
    if boxes.size == 0:
        raise VoxrayError(f"all {len(layers)} layers are hidden; nothing to draw")
    return (boxes[:, 0].min(), boxes[:, 1].max(), boxes[:, 2].min(), boxes[:, 3].max(), boxes[:, 4].min(), boxes[:, 5].max())


def render(
    volume: Union[Volume, Layer, Sequence[Union[Volume, Layer]], Any],
    *,
    labels: Optional[LabelTable] = None,
    cmap: Optional[str] = None,
    range: Optional[Sequence[float]] = None,
    color: Optional[ColorTF] = None,
    opacity: Optional[OpacityTF] = None,
    gradient_opacity: Optional[OpacityTF] = None,
    blend: str = "composite",
    iso: Union[float, Sequence[float], None] = None,
    interpolation: str = "linear",
    classify_first: Optional[bool] = None,
    shade: bool = False,
    ambient: float = 0.1,
    diffuse: float = 0.7,
    specular: float = 0.2,
    specular_power: float = 10.0,
    opacity_unit_distance: float = 1.0,
    sample_distance: Optional[float] = None,
    clip_planes: Iterable[Any] = (),
    crop: Any = None,
    camera: Optional[Camera] = None,
    azimuth: float = 0.0,
    elevation: float = 0.0,
    roll: float = 0.0,
    zoom: float = 1.0,
    dolly: float = 1.0,
    parallel: bool = False,
    size: Optional[Tuple[int, int]] = None,
    background: Optional[Sequence[float]] = BLACK,
    threads: Optional[int] = None,
    empty_space_skipping: bool = True,
    simd: bool = True,
    overlap: str = "mix",
    world_crop: Any = None,
    preview: int = 1,
    backend: str = "auto",
) -> Image:
    """Ray-casts one volume or a scene of several on the CPU (no GPU, no OpenGL); returns the image.

    Parameters
    ----------
    volume : Volume, Layer, list of Volume/Layer, or Scene
        What to draw (see :func:`voxray.read`). Several volumes render as one scene, composited
        sample by sample along each ray; a plain Volume in a list is drawn with the colouring
        keywords below, a :class:`voxray.Layer` with its own. A :class:`voxray.Scene` brings its
        own layers and view; keywords given here override its view.
    labels : LabelTable, optional
        Draw the volume as a label field with these colours (classify-first by default).
    cmap, range : str, (lo, hi)
        Quick colouring of continuous data: a matplotlib colormap over ``range`` (default: the
        data range), with an opacity ramp from 0 to 1 over the same range unless ``opacity`` is given.
    color, opacity : ColorTF, OpacityTF
        Explicit transfer functions (VTK semantics); they override ``cmap``.
    gradient_opacity : OpacityTF, optional
        Opacity factor by gradient magnitude (scalar units per mean voxel spacing).
    blend : {"composite", "mip", "minip", "average", "additive", "iso"}
        How samples along a ray combine. MIP/MinIP classify the extreme value; average and
        additive give VTK's grey images; ``iso`` draws the surfaces at ``iso`` values.
    iso : float or sequence of float
        Iso values for ``blend="iso"``.
    interpolation : {"linear", "nearest", "smooth"}
        ``"smooth"``: the label-aware mode for label fields (see :class:`voxray.Layer`).
    classify_first : bool, optional
        Classify the 8 neighbouring voxels, then interpolate colours (default for labels), instead
        of interpolating the scalar first (default for continuous data).
    shade : bool
        Phong shading with a headlight; ``ambient``, ``diffuse``, ``specular``, ``specular_power``
        default to VTK's 0.1, 0.7, 0.2, 10.
    opacity_unit_distance : float
        World distance over which opacity is the transfer function's value (VTK default 1).
    sample_distance : float, optional
        World distance between samples; default the smallest voxel spacing.
    clip_planes : iterable of (origin, normal)
        World-space planes; the half-space the normal points into is kept.
    crop : ((i0, i1), (j0, j1), (k0, k1)), optional
        Only the part inside this box of voxel index coordinates is drawn.
    camera : Camera, optional
        Used as given. Otherwise VTK's reset camera on the volume's bounds (looking down -z,
        +y up), then ``azimuth``, ``elevation``, ``roll``, ``zoom``, ``dolly`` (degrees, factors).
    parallel : bool
        Parallel projection for the default camera.
    size : (width, height)
        Default 512x512 (a Scene's own size).
    background : (r, g, b) in [0, 1], or None
        None gives a transparent background (the image keeps the volume's alpha).
    threads : int, optional
        Worker threads (default: one per core). The image does not depend on it.
    empty_space_skipping : bool
        Jump over blocks of voxels that cannot contribute (default). The image is the same
        bytes either way; off is for testing and benchmarking.
    simd : bool
        The CPU engine's vectorised sample loops (batches of 8 samples, AVX2 where the CPU has
        it, chosen at run time). The image is the same bytes either way; off is for testing and
        benchmarking.
    overlap : {"mix", "over"}
        Where several composite layers overlap: ``"mix"`` treats them as co-located media
        (extinctions add; the order of layers does not matter), ``"over"`` puts earlier layers in
        front of later ones at equal depth.
    world_crop : (x0, x1, y0, y1, z0, z1), optional
        A world-space box that crops every layer.
    backend : {"auto", "cpu", "gpu", "gpu-software"}
        Which engine renders. ``"auto"`` (default) takes a hardware GPU when there is one, else the
        CPU engine (never a software GPU, which the CPU engine beats); ``"gpu"`` a hardware GPU,
        else a software one (Mesa's lavapipe), else an error; ``"gpu-software"`` only a software
        adapter (tests). The GPU gives the same image within 1/255 on average. ``img.backend``
        says which one drew it.
    preview : int
        Progressive rendering: a factor ``n > 1`` renders ``n`` times fewer pixels per axis with
        ``n`` times longer steps and upsamples the result (about ``n**3`` times faster), for frames
        while the camera moves; 1 (the default) is full quality.

    Returns
    -------
    Image
        ``np.asarray(img)`` is (H, W, 4) uint8; ``img.save("out.png")``.

    Examples
    --------
    >>> import numpy as np, voxray
    >>> vol = voxray.Volume(np.random.default_rng(0).random((32, 32, 32), dtype=np.float32))
    >>> img = voxray.render(vol, cmap="gray", size=(64, 64), azimuth=30, elevation=20)
    >>> np.asarray(img).shape
    (64, 64, 4)

    Two volumes in one scene, the second a shifted copy drawn in another colour map:

    >>> shift = [[1, 0, 0, 16], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
    >>> img = voxray.render([vol, voxray.Layer(vol, cmap="magma", transform=shift)], size=(32, 32))
    """
    from .scene import Scene

    if isinstance(volume, Scene):
        # The scene's own view, with the orbit keywords applied on top and size/background only
        # when given.
        view = volume.view
        return volume.render(
            camera=camera, azimuth=view["azimuth"] + azimuth, elevation=view["elevation"] + elevation,
            roll=view["roll"] + roll, zoom=view["zoom"] * zoom, dolly=view["dolly"] * dolly, size=size,
            background="scene" if background is BLACK else background, threads=threads,
            empty_space_skipping=empty_space_skipping, simd=simd, preview=preview,
            backend=None if backend == "auto" else backend,  # the scene's own, unless asked otherwise
        )
    layer_kwargs = dict(
        labels=labels, cmap=cmap, range=range, color=color, opacity=opacity, gradient_opacity=gradient_opacity,
        blend=blend, iso=iso, interpolation=interpolation, classify_first=classify_first, shade=shade,
        ambient=ambient, diffuse=diffuse, specular=specular, specular_power=specular_power,
        opacity_unit_distance=opacity_unit_distance, crop=crop,
    )
    if isinstance(volume, (Volume, Layer)):
        items: list = [volume]
    elif isinstance(volume, (list, tuple)):
        items = list(volume)
        if not items:
            raise VoxrayError("render needs at least one volume; got an empty list")
    else:
        raise VoxrayError(
            f"volume must be a voxray.Volume, a voxray.Layer, a list of them or a voxray.Scene, got {type(volume).__name__}"
        )
    layers = []
    for n, item in enumerate(items):
        if isinstance(item, Layer):
            layers.append(item)
        elif isinstance(item, Volume):
            layers.append(Layer(item, **layer_kwargs))
        else:
            raise VoxrayError(f"item {n} of the list must be a voxray.Volume or voxray.Layer, got {type(item).__name__}")
    return render_layers(
        layers, camera=camera, azimuth=azimuth, elevation=elevation, roll=roll, zoom=zoom, dolly=dolly,
        parallel=parallel, size=(512, 512) if size is None else size, background=background, threads=threads,
        empty_space_skipping=empty_space_skipping, simd=simd, overlap=overlap, world_crop=world_crop,
        sample_distance=sample_distance, clip_planes=clip_planes, preview=preview, backend=backend,
    )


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
) -> Image:
    """Renders prepared layers: the one path behind :func:`render` and :meth:`Scene.render`."""
    if backend not in BACKENDS:
        raise VoxrayError(f"backend={backend!r}; choose one of {', '.join(BACKENDS)}")
    if isinstance(preview, bool) or not isinstance(preview, (int, np.integer)) or not 1 <= preview <= 16:
        raise VoxrayError(f"preview={preview!r} must be a whole factor from 1 (full quality) to 16")
    if overlap not in ("mix", "over"):
        raise VoxrayError(f"overlap={overlap!r}; choose 'mix' or 'over'")
    width, height = _size(size)
    if camera is None:
        camera = Camera.looking_at(scene_bounds(layers), aspect=width / height, azimuth=azimuth, elevation=elevation,
                                   roll=roll, zoom=zoom, dolly=dolly, parallel=parallel)
    else:
        camera = camera.copy().orbit(azimuth=azimuth, elevation=elevation, roll=roll, zoom=zoom, dolly=dolly)
    if background is not None:
        bg = tuple(float(c) for c in background)
        if len(bg) != 3 or any(not 0.0 <= c <= 1.0 for c in bg):
            raise VoxrayError(f"background {background!r} must be (r, g, b) in [0, 1], or None for transparent")
    if threads is not None and int(threads) < 1:
        raise VoxrayError(f"threads={threads}: at least one thread is needed")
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
        threads=None if threads is None else int(threads),
        empty_space_skipping=bool(empty_space_skipping),
        simd=bool(simd),
    )
    engines = _ENGINES[backend]
    for n, engine in enumerate(engines):
        try:
            premultiplied, used = _core.render_scene(core_layers, engine=engine, **options)
            break
        except _core.NoAdapterError as e:
            if n + 1 == len(engines):
                raise VoxrayError(f"backend: {e}") from None
    if preview > 1:
        premultiplied = _upsample(premultiplied, width, height)
    img = Image(premultiplied, background=background)
    img.camera = camera
    img.backend = used
    return img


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

    channels = [np.asarray(PILImage.fromarray(np.ascontiguousarray(rgba[..., c]), mode="F").resize(
        (width, height), PILImage.BILINEAR)) for c in range(4)]
    return np.clip(np.stack(channels, axis=-1), 0.0, 1.0).astype(np.float32)
