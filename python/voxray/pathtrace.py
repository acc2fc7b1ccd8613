"""Progressive Monte Carlo path tracing of volumes: ``lighting="path"`` (see docs/pathtrace.md).

:func:`render_path` renders a frame to its ``spp`` samples per pixel; :class:`PathTracer` gives the
same frame pass by pass (:meth:`PathTracer.passes`), for a viewer that refines the picture while
the camera is still and starts a new tracer when it moves. The samples of a pixel depend only on
the seed, the pixel and the sample index, so the image is the same for any thread count and any
split into passes.

Examples
--------
>>> import numpy as np, voxray
>>> from voxray.lighting import PathTracing
>>> z, y, x = np.mgrid[-1:1:24j, -1:1:24j, -1:1:24j]
>>> ball = voxray.Layer(voxray.Volume(np.clip(1 - np.sqrt(x**2 + y**2 + z**2), 0, 1).astype(np.float32)),
...                     color=[(0, 1, 0.9, 0.8), (1, 1, 1, 1)], opacity=[(0.1, 0), (0.5, 0.8)])
>>> sun = voxray.Light.directional((1, 1, -1), intensity=2.0)
>>> img = render_path([ball], settings=PathTracing(spp=4), lights=[sun], camera=None, size=(32, 32))
>>> img.shape, img.samples
((32, 32, 4), 4)
"""

from __future__ import annotations

import warnings
from typing import Any, Callable, Iterable, Iterator, Optional, Sequence, Tuple

import numpy as np

from . import _core
from ._engine import CancelToken, _size, anatomical, scene_bounds, whole_number
from .camera import Camera
from .errors import RenderCancelled, VoxrayError, VoxrayWarning
from .image import Image
from .layer import Layer, _box, _planes
from .lighting import Light, PathTracing, parse_lights

__all__ = ["render_path", "PathTracer"]

#: The backends the path tracer runs on, and the engines each tries in turn: ``"auto"`` takes a
#: hardware GPU when there is one, else the CPU. A software GPU (Mesa's lavapipe) is never picked
#: by ``"auto"``: it runs the same paths on the same cores as the CPU engine, in f32 through a JIT,
#: and is slower than the CPU engine (bench/RESULTS.md, session 17); ask for it by name.
PATH_BACKENDS = {"auto": ("gpu-hardware", "cpu"), "cpu": ("cpu",), "gpu": ("gpu",), "gpu-software": ("gpu-software",),
                 "gpu-hardware": ("gpu-hardware",)}


class PathTracer:
    """A frame's path tracer with its accumulation of samples.

    Parameters
    ----------
    layers : sequence of voxray.Layer
        The scene; extinctions of overlapping layers add ("mix"). Masks are not supported.
    settings : voxray.lighting.PathTracing
        Samples per pixel (``spp``, the total :meth:`render` reaches), seed, bounces, anisotropy,
        the surface blend, exposure, tone map, thin lens.
    lights : sequence of voxray.Light
        Directional, point and area lights (next-event estimation) and at most one environment
        (lights the paths that leave the volume).
    camera : voxray.Camera or None
        The view; None: VTK's default view of the scene (as :func:`voxray.render`).
    size : (width, height)
        Image size in pixels.
    background : (r, g, b) or None
        Behind the volume (None: transparent).
    clip_planes, world_crop
        As for :func:`voxray.render`.
    threads : int or None
        CPU threads (None: one per core); the image does not depend on it.
    backend : str
        ``"auto"`` (a hardware GPU, else the CPU), ``"cpu"``, ``"gpu"`` (any adapter),
        ``"gpu-software"`` or ``"gpu-hardware"``. The CPU (f64) and GPU (f32) run the same
        estimator with the same random numbers: their images agree in expectation, within the
        Monte Carlo error, not bit for bit. ``img.backend`` names the engine used.

    Examples
    --------
    >>> import numpy as np, voxray
    >>> from voxray.lighting import PathTracing
    >>> cube = voxray.Layer(voxray.Volume(np.ones((8, 8, 8), np.float32)), color=[(0, 1, 1, 1)], opacity=[(0, 0.5)])
    >>> tracer = PathTracer([cube], settings=PathTracing(spp=3), lights=[voxray.Light.directional((0, 0, -1))],
    ...                     camera=None, size=(16, 16))
    >>> [img.samples for img in tracer.passes()]
    [1, 2, 3]
    """

    def __init__(self, layers: Sequence[Layer], *, settings: PathTracing, lights: Iterable[Any], camera: Optional[Camera],
                 size: Tuple[int, int], background: Optional[Sequence[float]] = (0.0, 0.0, 0.0),
                 clip_planes: Iterable[Any] = (), world_crop: Any = None, overlap: str = "mix",
                 threads: Optional[int] = None, backend: str = "auto") -> None:
        if not isinstance(settings, PathTracing):
            raise VoxrayError(f"settings={settings!r} must be a voxray.lighting.PathTracing")
        if backend not in PATH_BACKENDS:
            raise VoxrayError(f"backend={backend!r}: the path tracer runs on {', '.join(map(repr, PATH_BACKENDS))}")
        self._engines = PATH_BACKENDS[backend]
        self.backend: Optional[str] = None
        layers = list(layers)
        if not layers or not all(isinstance(layer, Layer) for layer in layers):
            raise VoxrayError(f"layers={layers!r} must be a non-empty sequence of voxray.Layer")
        self.width, self.height = _size(size)
        if camera is None:
            camera = Camera.looking_at(scene_bounds(layers), aspect=self.width / self.height, anatomical=anatomical(layers))
        self.camera = camera.copy()
        self.settings = settings
        self.lights: Tuple[Light, ...] = parse_lights(list(lights))
        self.background = background
        self._core_layers = [layer._core_layer(layers, n) for n, layer in enumerate(layers)]
        self._options = dict(
            width=self.width, height=self.height, camera=self.camera, lights=list(self.lights),
            seed=settings.seed, max_bounces=settings.max_bounces, anisotropy=settings.anisotropy,
            gradient_blend=settings.gradient_blend, aperture=settings.aperture, focus_distance=settings.focus_distance,
            overlap=overlap, clip_planes=_planes(clip_planes), world_crop=_box(world_crop, "world_crop",
                                                                                "(x0, x1, y0, y1, z0, z1) in world coordinates"),
            threads=None if threads is None else whole_number(threads, "threads", 1, 4096),
        )
        self._sum = np.zeros((self.height, self.width, 4), np.float64)
        self._gpu: Optional[Any] = None
        self.samples = 0

    def add(self, spp: int = 1, *, cancel: Optional[CancelToken] = None) -> None:
        """Adds ``spp`` samples per pixel (the next sample indices); a cancelled pass adds nothing
        and raises :class:`voxray.RenderCancelled`."""
        spp = whole_number(spp, "spp", 1, 1 << 20)
        if cancel is not None and not isinstance(cancel, CancelToken):
            raise VoxrayError(f"cancel={cancel!r} must be a voxray.CancelToken")
        total = None
        for n, engine in enumerate(self._engines):
            last = n + 1 == len(self._engines)
            try:
                if engine == "cpu":
                    mean, used = _core.path_pass(self._core_layers, spp=spp, first_sample=self.samples, cancel=cancel,
                                                 engine=engine, **self._options)
                    total = self._sum + mean * spp
                else:
                    # A GPU keeps the volumes and the accumulation between passes.
                    if self._gpu is None:
                        options = {k: v for k, v in self._options.items() if k != "threads"}
                        self._gpu = _core.GpuPathTracer(self._core_layers, first_sample=self.samples, engine=engine,
                                                        **options)
                    self._gpu.add(spp, cancel=cancel)
                    used = self._gpu.engine
                    total = self._gpu.mean() * self._gpu.samples
            except _core.NoAdapterError as e:
                # As the ray caster's policy (_engine._render_with_policy): a missing adapter
                # moves on silently, a GPU's refusal moves on to the CPU with a warning.
                if last:
                    raise VoxrayError(f"backend: {e}") from None
                continue
            except (VoxrayError, RuntimeError) as e:
                if last or engine == "cpu" or isinstance(e, RenderCancelled):
                    raise
                warnings.warn(f"the GPU refused this frame, so the CPU engine traced it: {e}", VoxrayWarning, stacklevel=2)
                continue
            # Later passes use the engine that worked, so the sum is one engine's samples.
            self._engines = (engine,)
            self.backend = used
            break
        assert total is not None
        self._sum = total
        self.samples += spp

    def image(self) -> Image:
        """The accumulation so far through the exposure and tone map, as an :class:`voxray.Image`
        (``img.samples``: samples per pixel; ``img.linear``: the linear premultiplied mean)."""
        linear = self._sum / max(self.samples, 1)
        shown = _core.path_tone_map(linear, exposure=float(self.settings.exposure), tone_map=self.settings.tone_map)
        img = Image(shown, background=self.background)
        img.camera = self.camera
        img.backend = self.backend or self._engines[0]
        img.samples = self.samples
        img.linear = linear
        return img

    def passes(self, spp_per_pass: int = 1, *, cancel: Optional[CancelToken] = None) -> Iterator[Image]:
        """Yields the image after each pass of ``spp_per_pass`` samples until ``settings.spp``."""
        spp_per_pass = whole_number(spp_per_pass, "spp_per_pass", 1, 1 << 20)
        while self.samples < self.settings.spp:
            self.add(min(spp_per_pass, self.settings.spp - self.samples), cancel=cancel)
            yield self.image()

    def render(self, *, cancel: Optional[CancelToken] = None,
               progress: Optional[Callable[[int, int], None]] = None) -> Image:
        """Adds samples up to ``settings.spp`` (in passes of about a tenth, calling
        ``progress(samples, spp)`` after each) and returns the image."""
        step = max(1, -(-self.settings.spp // 10)) if progress is not None else self.settings.spp
        for img in self.passes(step, cancel=cancel):
            if progress is not None:
                progress(img.samples, self.settings.spp)
        return self.image()


def render_path(layers: Sequence[Layer], *, settings: PathTracing, lights: Iterable[Any], camera: Optional[Camera],
                size: Tuple[int, int], background: Optional[Sequence[float]] = (0.0, 0.0, 0.0),
                clip_planes: Iterable[Any] = (), world_crop: Any = None, overlap: str = "mix",
                threads: Optional[int] = None, backend: str = "auto", cancel: Optional[CancelToken] = None,
                progress: Optional[Callable[[int, int], None]] = None) -> Image:
    """Path traces ``layers`` to ``settings.spp`` samples per pixel (see :class:`PathTracer` for
    the parameters): what ``voxray.render(..., lighting="path")`` calls.

    Returns
    -------
    voxray.Image
        Tone-mapped; ``img.samples`` and ``img.linear`` (the linear premultiplied mean) beside it.
    """
    tracer = PathTracer(layers, settings=settings, lights=lights, camera=camera, size=size, background=background,
                        clip_planes=clip_planes, world_crop=world_crop, overlap=overlap, threads=threads,
                        backend=backend)
    return tracer.render(cancel=cancel, progress=progress)
