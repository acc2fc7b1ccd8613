"""The :func:`render` entry point: a volume, its transfer functions and a view in; an Image out."""

from __future__ import annotations

from typing import Any, Iterable, Optional, Sequence, Tuple, Union

from ._engine import BACKENDS, gpu_adapters, render_layers, scene_bounds
from .camera import Camera
from .errors import VoxrayError
from .image import Image
from .layer import BLEND_MODES, Layer, _drawing_keywords
from .scene import Scene
from .volume import Volume

# BACKENDS, gpu_adapters, render_layers and scene_bounds live in voxray._engine (under this module
# and voxray.scene alike) and stay importable from here.
__all__ = ["render", "render_layers", "BLEND_MODES", "BACKENDS", "gpu_adapters", "scene_bounds"]

#: The default background. Compared by identity: a Scene keeps its own background unless one is given.
BLACK = (0.0, 0.0, 0.0)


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
    **drawing: Any,
) -> Image:
    """Ray-casts one volume or a scene of several on the CPU (no GPU, no OpenGL); returns the image.

    Parameters
    ----------
    volume : Volume, Layer, list of Volume/Layer, or Scene
        What to draw (see :func:`voxray.read`). Several volumes render as one scene, composited
        sample by sample along each ray; a plain Volume in a list is drawn with the colouring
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
            layers.append(Layer(item, **drawing))
        else:
            raise VoxrayError(f"item {n} of the list must be a voxray.Volume or voxray.Layer, got {type(item).__name__}")
    return render_layers(
        layers, camera=camera, azimuth=azimuth, elevation=elevation, roll=roll, zoom=zoom, dolly=dolly,
        parallel=parallel, size=(512, 512) if size is None else size, background=background, threads=threads,
        empty_space_skipping=empty_space_skipping, simd=simd, overlap=overlap, world_crop=world_crop,
        sample_distance=sample_distance, clip_planes=clip_planes, preview=preview, backend=backend,
    )
