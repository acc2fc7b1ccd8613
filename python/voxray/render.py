"""The :func:`render` entry point: a volume, its transfer functions and a view in; an Image out."""

from __future__ import annotations

from typing import Any, Iterable, Optional, Sequence, Tuple, Union

from ._engine import BACKENDS, CancelToken, _size, gpu_adapters, render_layers, scene_bounds
from .camera import Camera
from .errors import VoxrayError
from .image import Image
from .layer import BLEND_MODES, Layer, _drawing_keywords
from .multiscale import Multiscale
from .scene import Scene
from .volume import Volume

# BACKENDS, gpu_adapters, render_layers and scene_bounds live in voxray._engine (under this module
# and voxray.scene alike) and stay importable from here.
__all__ = ["render", "render_layers", "BLEND_MODES", "BACKENDS", "gpu_adapters", "scene_bounds"]

class _Box:
    """The finest level's bounds of a multiscale volume, as :func:`scene_bounds` reads a layer's."""

    visible = True

    def __init__(self, ms: Multiscale):
        from .outofcore import _level_bounds

        self.bounds = _level_bounds(ms.levels[0])


#: The default background. Compared by identity: a Scene keeps its own background unless one is given.
BLACK = (0.0, 0.0, 0.0)


def _as_volume(item: Any, n: Optional[int]) -> Volume:
    """A Volume of ``item``: itself, or the Volume of a numpy array or another library's image."""
    if isinstance(item, Volume):
        return item
    where = "volume" if n is None else f"item {n} of the list"
    if isinstance(item, (list, tuple, dict, str, bytes)) or item is None:
        raise VoxrayError(f"{where} must be a voxray.Volume, a voxray.Layer, a voxray.open(...) volume, a list of them, "
                          "a voxray.Scene, a numpy array or an image of SimpleITK, nibabel, xarray, VTK or PyVista; "
                          f"got {type(item).__name__}")
    return Volume(item)


@_drawing_keywords
def render(
    volume: Union[Volume, Layer, Sequence[Union[Volume, Layer]], Any],
    *,
    sample_distance: Optional[float] = None,
    clip_planes: Iterable[Any] = (),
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
    cancel: Optional[CancelToken] = None,
    cluster: Any = None,
    lighting: Any = "headlight",
    lights: Any = None,
    **drawing: Any,
) -> Image:
    """Ray-casts one volume or a scene of several on the CPU (no GPU, no OpenGL); returns the image.

    Parameters
    ----------
    volume : Volume, Layer, Multiscale, list of them, Scene, numpy array or another library's image
        What to draw (see :func:`voxray.read`; :func:`voxray.open` gives a Multiscale, drawn at
        its chosen level with a layer per channel: :meth:`voxray.multiscale.Multiscale.layers`).
        An array or image is drawn as ``Volume(volume)`` (a numpy array with spacing 1 and origin
        0; give other geometry with ``Volume(array, spacing=..., origin=...)``). Several volumes
        render as one scene, composited sample by sample along each ray; a plain Volume in a list
        is drawn with the colouring
        keywords below, a :class:`voxray.Layer` with its own. A :class:`voxray.Scene` brings its
        own layers and view; keywords given here override its view.
    <drawing keywords>
    sample_distance : float, optional
        World distance between samples; default the smallest voxel spacing.
    clip_planes : iterable of (origin, normal)
        World-space planes; the half-space the normal points into is kept.
    camera : Camera, optional
        Used as given. Otherwise VTK's reset camera on the volume's bounds (looking down -z,
        +y up), then ``azimuth``, ``elevation``, ``roll``, ``zoom``, ``dolly`` (degrees, factors).
        For volumes in a patient's world (:attr:`Volume.anatomical`: DICOM, NIfTI, ...) the
        reset camera is 3D Slicer's default view instead: from the anterior, superior up
        (:meth:`Camera.looking_at`).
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
        CPU engine (never a software GPU, which the CPU engine beats), and when the GPU refuses a
        frame (more layers or textures than it binds, a volume or image past its limits, a lost
        device) the CPU draws it with a :class:`VoxrayWarning` naming why (once per reason), so
        ``"auto"`` fails only where the CPU would; ``"gpu"`` a hardware GPU,
        else a software one (Mesa's lavapipe), else an error; ``"gpu-software"`` only a software
        adapter (tests). The GPU gives the same image within 1/255 on average. ``img.backend``
        says which one drew it.
    cancel : voxray.CancelToken, optional
        Another thread's ``cancel.cancel()`` stops this render, which then raises
        :class:`voxray.RenderCancelled`. Ctrl-C stops any render without one (KeyboardInterrupt).
    lighting : str, dict or options object
        The lighting model: ``"headlight"`` (the default, VTK's headlight), ``"shadows"`` (each
        light of ``lights`` shadowed by the volume), ``"ao"`` (the headlight with ambient
        occlusion) or ``"path"`` (path tracing); options as :class:`voxray.lighting.Shadows`,
        :class:`voxray.lighting.AmbientOcclusion` or :class:`voxray.lighting.PathTracing`, or a
        dict ``{"mode": ..., **options}``. Any model but the headlight shades every composite and
        isosurface layer (with its ambient, diffuse and specular) and draws on the CPU. See
        docs/lighting.md.
    lights : voxray.Light, dict or list of them, optional
        The scene's lights (world coordinates), for ``"shadows"`` (directional and point lights)
        and ``"path"``.
    preview : int
        Progressive rendering: a factor ``n > 1`` renders ``n`` times fewer pixels per axis with
        ``n`` times longer steps and upsamples the result (about ``n**3`` times faster), for frames
        while the camera moves; 1 (the default) is full quality.
    cluster : distributed.Client, optional
        Render a chunked volume (a :func:`voxray.open` store, a Dask array, or a list of
        :class:`voxray.distributed.Chunked` layers on one grid) across the cluster's workers,
        sort-last: each worker reads its own bricks from the store and the partial images are
        composited on the workers (:func:`voxray.distributed.render_on_cluster`,
        docs/distributed.md).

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
    if cluster is not None:
        from .distributed import render_on_cluster

        if backend not in ("auto", "cpu"):
            raise VoxrayError(f"backend={backend!r}: a distributed render's partials render on the CPU engine")
        if cancel is not None:
            raise VoxrayError("cancel= does not reach a distributed render; cancel its Dask futures instead")
        if lighting != "headlight" or lights:
            raise VoxrayError(f"lighting={lighting!r}: a distributed render draws the headlight only (its "
                              "partials cannot see each other's shadows)")
        return render_on_cluster(
            volume, cluster, camera=camera, azimuth=azimuth, elevation=elevation, roll=roll, zoom=zoom, dolly=dolly,
            parallel=parallel, size=size, background=background, threads=1 if threads is None else threads,
            sample_distance=sample_distance, clip_planes=clip_planes, world_crop=world_crop, preview=preview,
            empty_space_skipping=empty_space_skipping, simd=simd, overlap=overlap, **drawing)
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
            cancel=cancel,
        )
    if isinstance(volume, (list, tuple)):
        items: list = list(volume)
        if not items:
            raise VoxrayError("render needs at least one volume; got an empty list")
    else:
        items = [volume]
    if any(isinstance(item, Multiscale) for item in items):
        # A frame of a multiscale volume reads the level and the bricks its camera sees, so the
        # camera comes first: VTK's reset camera on the finest levels' bounds (stable when the
        # level changes), then the orbit keywords, which render_layers must not apply again.
        width, height = _size((512, 512) if size is None else size)
        bounds = scene_bounds([item for item in items if isinstance(item, Layer)] +
                              [_Box(item) for item in items if isinstance(item, Multiscale)])
        if camera is None:
            camera = Camera.looking_at(bounds, aspect=width / height, azimuth=azimuth, elevation=elevation, roll=roll,
                                       zoom=zoom, dolly=dolly, parallel=parallel)
        else:
            camera = camera.copy().orbit(azimuth=azimuth, elevation=elevation, roll=roll, zoom=zoom, dolly=dolly)
        azimuth, elevation, roll, zoom, dolly = 0.0, 0.0, 0.0, 1.0, 1.0
        if isinstance(preview, int) and preview > 1:
            width, height = max(1, -(-width // preview)), max(1, -(-height // preview))
    layers = []
    for n, item in enumerate(items):
        if isinstance(item, Layer):
            layers.append(item)
        elif isinstance(item, Multiscale):
            layers.extend(item.frame_layers(camera, width, height, **drawing))
        else:
            layers.append(Layer(_as_volume(item, n if len(items) > 1 or item is not volume else None), **drawing))
    return render_layers(
        layers, camera=camera, azimuth=azimuth, elevation=elevation, roll=roll, zoom=zoom, dolly=dolly,
        parallel=parallel, size=(512, 512) if size is None else size, background=background, threads=threads,
        empty_space_skipping=empty_space_skipping, simd=simd, overlap=overlap, world_crop=world_crop,
        sample_distance=sample_distance, clip_planes=clip_planes, preview=preview, backend=backend, cancel=cancel,
        lighting=lighting, lights=lights,
    )
