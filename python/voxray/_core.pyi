"""Type stub of the private native module ``voxray._core`` (PyO3). Use the public ``voxray`` API."""

from typing import Any, Dict, List, Optional, Sequence, Tuple, final

import numpy as np
import numpy.typing as npt
from typing_extensions import Self

__all__ = [
    "Volume", "Camera", "Layer", "CancelToken", "GpuPathTracer", "render_scene", "render_partial",
    "path_pass", "path_tone_map", "NoAdapterError", "gpu_adapters",
    "forget_gpu_volumes", "_gpu_testing", "__version__",
]

__version__: str

@final
class Volume:
    """A C-contiguous numpy array of shape (nz, ny, nx) plus its geometry; never copied or cast."""

    def __new__(
        cls,
        array: npt.NDArray[np.generic],
        spacing: Sequence[float],
        origin: Sequence[float],
        direction: Sequence[Sequence[float]],
        world_from_volume: Sequence[Sequence[float]],
        rescale_slope: float = 1.0,
        rescale_intercept: float = 0.0,
    ) -> Self: ...
    @property
    def range(self) -> Tuple[float, float]:
        """(min, max) of the values (after the rescale)."""
    @property
    def dims(self) -> List[int]: ...
    @property
    def world_from_index(self) -> List[List[float]]: ...
    @property
    def world_bounds(self) -> List[float]: ...
    @property
    def world_spacing(self) -> List[float]: ...

@final
class Camera:
    position: List[float]
    focal_point: List[float]
    view_up: List[float]
    view_angle: float
    parallel_projection: bool
    parallel_scale: float
    def __new__(
        cls,
        *,
        position: Sequence[float] = ...,
        focal_point: Sequence[float] = ...,
        view_up: Sequence[float] = ...,
        view_angle: float = ...,
        parallel_projection: bool = ...,
        parallel_scale: float = ...,
    ) -> Self: ...
    @property
    def distance(self) -> float: ...
    def reset(self, bounds: Sequence[float], aspect: float) -> None: ...
    def azimuth(self, angle: float) -> None: ...
    def elevation(self, angle: float) -> None: ...
    def elevation_orthogonal(self, angle: float) -> None: ...
    def roll(self, angle: float) -> None: ...
    def zoom(self, factor: float) -> None: ...
    def dolly(self, factor: float) -> None: ...
    def orthogonalize_view_up(self) -> None: ...
    def validate(self) -> None: ...

@final
class Layer:
    """One volume of a scene with its property (validated on construction)."""

    def __new__(
        cls,
        volume: Volume,
        *,
        color: Optional[Sequence[Sequence[float]]] = None,
        opacity: Optional[Sequence[Sequence[float]]] = None,
        gradient_opacity: Optional[Sequence[Sequence[float]]] = None,
        labels: Optional[Sequence[Tuple[int, Sequence[float]]]] = None,
        label_missing_opacity: Optional[float] = None,
        label_gradient_opacity: Sequence[Tuple[int, Sequence[Sequence[float]]]] = ...,
        blend: str = "composite",
        iso_values: Sequence[float] = ...,
        interpolation: str = "linear",
        classify_first: bool = False,
        shade: bool = False,
        ambient: float = 0.1,
        diffuse: float = 0.7,
        specular: float = 0.2,
        specular_power: float = 10.0,
        opacity_unit_distance: float = 1.0,
        crop: Optional[Sequence[float]] = None,
        clip_planes: Sequence[Sequence[float]] = ...,
        mask: Optional[Tuple[int, Sequence[int], bool]] = None,
        visible: bool = True,
        transform: Optional[Sequence[Sequence[float]]] = None,
    ) -> Self: ...
    @property
    def world_bounds(self) -> List[float]: ...
    @property
    def world_spacing(self) -> List[float]: ...
    def any_visible(self, ranges: Sequence[Tuple[float, float]]) -> List[bool]: ...

@final
class CancelToken:
    """Stops a render started with it at its next tile (CPU) or band of rows (GPU), from any
    thread; the render raises ``voxray.errors.RenderCancelled``."""

    def __new__(cls) -> CancelToken: ...
    def cancel(self) -> None: ...
    @property
    def cancelled(self) -> bool: ...

def render_scene(
    layers: Sequence[Layer],
    *,
    width: int,
    height: int,
    camera: Camera,
    overlap: str = "mix",
    sample_distance: Optional[float] = None,
    step_factor: float = 1.0,
    clip_planes: Sequence[Sequence[float]] = ...,
    world_crop: Optional[Sequence[float]] = None,
    threads: Optional[int] = None,
    empty_space_skipping: bool = True,
    simd: bool = True,
    engine: str = "cpu",
    cancel: Optional[CancelToken] = None,
    lighting: str = "headlight",
    lighting_options: Optional[Dict[str, Any]] = None,
    lights: Sequence[Tuple[str, Optional[Sequence[float]], Optional[Sequence[float]], Optional[Sequence[float]],
                           Sequence[float], float, Optional[npt.NDArray[np.float32]]]] = ...,
    sampling: str = "auto",
) -> Tuple[npt.NDArray[np.float32], str]:
    """Renders with one engine: "cpu", "gpu" (any adapter, hardware first), "gpu-software" or
    "gpu-hardware". A GPU engine without such an adapter raises :class:`NoAdapterError`; one
    that has it but refuses the frame (its limits, a lost device, lighting other than the
    headlight) raises VoxrayError. ``sampling`` ("auto", "exact", "fast") is how a GPU samples
    a single volume. ``lighting``: "headlight", "shadows", "ao" or "path" with its
    options (voxray.lighting's names); ``lights``: (kind, position or direction, u, v, color,
    intensity, image) each."""
    ...

def render_partial(
    layers: Sequence[Layer],
    *,
    full_shape: Sequence[int],
    offset: Sequence[int],
    owned: Sequence[Sequence[int]],
    value_ranges: Sequence[Tuple[float, float]],
    width: int,
    height: int,
    camera: Camera,
    overlap: str = "mix",
    sample_distance: Optional[float] = None,
    step_factor: float = 1.0,
    clip_planes: Sequence[Sequence[float]] = ...,
    world_crop: Optional[Sequence[float]] = None,
    threads: Optional[int] = None,
    empty_space_skipping: bool = True,
    simd: bool = True,
    cancel: Optional[CancelToken] = None,
) -> Tuple[npt.NDArray[np.float32], Optional[npt.NDArray[np.float32]]]:
    """The part of a scene's frame one box owns (CPU engine, sort-last rendering). Each layer's
    volume is the same box's array of one grid (with the whole layer's origin and spacing; masks
    name their label layer by index); ``full_shape`` and ``offset`` (z, y, x) place it; ``owned``
    is its voxels ((z0, z1), (y0, y1), (x0, x1)), ends exclusive, with an apron of 2 voxels (3 for
    smooth labels) around them in the array where the grid has them; ``value_ranges`` the whole
    layers' (stored units), one per layer. Returns the premultiplied RGBA (height, width, 4) and,
    for MIP/MinIP, the extreme value per pixel (-inf/+inf where the box drew nothing), by which
    partials combine. An isosurface needs one step's voxels more apron. Average, MIP/MinIP of
    several visible layers and layers on different grids are refused
    (crates/voxray-core/src/scene/partial.rs says why)."""
    ...

def path_pass(
    layers: Sequence[Layer],
    *,
    width: int,
    height: int,
    camera: Camera,
    lights: Sequence[Any],
    spp: int,
    first_sample: int = 0,
    seed: int = 0,
    max_bounces: int = 4,
    anisotropy: float = 0.0,
    gradient_blend: float = 0.5,
    aperture: float = 0.0,
    focus_distance: Optional[float] = None,
    overlap: str = "mix",
    clip_planes: Sequence[Sequence[float]] = ...,
    world_crop: Optional[Sequence[float]] = None,
    threads: Optional[int] = None,
    engine: str = "cpu",
    cancel: Optional[CancelToken] = None,
) -> Tuple[npt.NDArray[np.float64], str]:
    """The linear premultiplied RGBA mean of samples ``first_sample .. first_sample + spp`` per
    pixel and the engine used ("cpu", "gpu", "gpu-software", "gpu-hardware"; a GPU engine with no
    such adapter raises NoAdapterError); ``lights`` are ``voxray.Light`` objects."""
    ...

@final
class GpuPathTracer:
    """A path tracer kept on a GPU between passes (volumes, tables and lights uploaded once)."""

    def __new__(
        cls,
        layers: Sequence[Layer],
        *,
        width: int,
        height: int,
        camera: Camera,
        lights: Sequence[Any],
        first_sample: int = 0,
        seed: int = 0,
        max_bounces: int = 4,
        anisotropy: float = 0.0,
        gradient_blend: float = 0.5,
        aperture: float = 0.0,
        focus_distance: Optional[float] = None,
        overlap: str = "mix",
        clip_planes: Sequence[Sequence[float]] = ...,
        world_crop: Optional[Sequence[float]] = None,
        engine: str = "gpu",
    ) -> GpuPathTracer: ...
    def add(self, spp: int, *, cancel: Optional[CancelToken] = None) -> None:
        """Adds ``spp`` samples per pixel; a cancelled pass adds nothing."""
        ...
    def mean(self) -> npt.NDArray[np.float64]:
        """The linear premultiplied RGBA mean of the samples so far, (height, width, 4)."""
        ...
    @property
    def samples(self) -> int: ...
    @property
    def engine(self) -> str: ...

def path_tone_map(mean: npt.NDArray[np.float64], *, exposure: float = 0.0, tone_map: str = "filmic") -> npt.NDArray[np.float32]:
    """Exposure (stops) and the tone curve ("filmic" or "linear") on a linear premultiplied mean."""
    ...

class NoAdapterError(RuntimeError):
    """No GPU adapter of the kind the engine asks for; the message says what was found."""

def gpu_adapters() -> Tuple[List[Dict[str, str]], Optional[int]]: ...
def forget_gpu_volumes() -> None:
    """Drops the GPU renderers' copies of every volume (``Volume.modified()``)."""
    ...
def _gpu_testing(engine: str, *, limits: Optional[Dict[str, int]] = None, lose_device: bool = False,
                 brick_above: Optional[int] = None, brick_voxels: Optional[int] = None,
                 packing: Optional[str] = None) -> None:
    """For the tests of the CPU fallback: a new renderer for a GPU engine on a device with the
    adapter's limits changed by ``limits``, or, with ``lose_device``, its device destroyed;
    ``brick_above``/``brick_voxels`` force bricking of volumes longer than that many voxels;
    ``packing`` ("auto", "never", "always") sets the exact mode's packed cells."""
    ...
