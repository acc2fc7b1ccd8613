"""The :func:`render` entry point: a volume, its transfer functions and a view in; an Image out."""

from __future__ import annotations

import math
from typing import Any, Iterable, Optional, Sequence, Tuple, Union

import numpy as np

from . import _core
from .camera import Camera
from .errors import VoxrayError
from .image import Image
from .transfer import ColorTF, LabelTable, OpacityTF
from .volume import Volume

__all__ = ["render", "BLEND_MODES"]

BLEND_MODES = ("composite", "mip", "minip", "average", "additive", "iso")


def _size(size: Any) -> Tuple[int, int]:
    try:
        w, h = size
        w, h = int(w), int(h)
    except (TypeError, ValueError):
        raise VoxrayError(f"size {size!r} must be (width, height)") from None
    if w < 1 or h < 1:
        raise VoxrayError(f"size {w}x{h}: width and height must be at least 1")
    return w, h


def _planes(clip_planes: Iterable[Any]) -> list:
    out = []
    for n, plane in enumerate(clip_planes):
        flat = np.asarray(plane, dtype=np.float64).reshape(-1)
        if flat.shape != (6,):
            raise VoxrayError(f"clip plane {n} = {plane!r} must be (origin, normal) or 6 numbers ox,oy,oz,nx,ny,nz")
        out.append(flat.tolist())
    return out


def _crop(crop: Any) -> Optional[list]:
    if crop is None:
        return None
    flat = np.asarray(crop, dtype=np.float64).reshape(-1)
    if flat.shape != (6,):
        raise VoxrayError(f"crop {crop!r} must be ((i0, i1), (j0, j1), (k0, k1)) in voxel index coordinates")
    return flat.tolist()


def render(
    volume: Volume,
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
    size: Tuple[int, int] = (512, 512),
    background: Optional[Sequence[float]] = (0.0, 0.0, 0.0),
    threads: Optional[int] = None,
    empty_space_skipping: bool = True,
) -> Image:
    """Ray-casts a volume on the CPU (no GPU, no OpenGL) and returns the image.

    Parameters
    ----------
    volume : Volume
        What to draw (see :func:`voxray.read`).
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
    interpolation : {"linear", "nearest"}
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
    background : (r, g, b) in [0, 1], or None
        None gives a transparent background (the image keeps the volume's alpha).
    threads : int, optional
        Worker threads (default: one per core). The image does not depend on it.
    empty_space_skipping : bool
        Jump over blocks of voxels that cannot contribute (default). The image is the same
        bytes either way; off is for testing and benchmarking.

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
    """
    if not isinstance(volume, Volume):
        raise VoxrayError(f"volume must be a voxray.Volume (see voxray.read), got {type(volume).__name__}")
    if blend not in BLEND_MODES:
        raise VoxrayError(f"blend={blend!r}; choose one of {', '.join(BLEND_MODES)}")
    if interpolation not in ("linear", "nearest"):
        raise VoxrayError(f"interpolation={interpolation!r}; choose 'linear' or 'nearest'")
    width, height = _size(size)
    iso_values = [] if iso is None else [float(v) for v in np.atleast_1d(np.asarray(iso, dtype=np.float64))]
    if blend == "iso" and not iso_values:
        raise VoxrayError("blend='iso' needs iso values, e.g. iso=500")

    kwargs: dict = {}
    if labels is not None:
        if not isinstance(labels, LabelTable):
            raise VoxrayError(f"labels must be a voxray.LabelTable, got {type(labels).__name__}")
        if color is not None or opacity is not None or cmap is not None or range is not None:
            raise VoxrayError("give either labels or color/opacity/cmap/range, not both")
        kwargs["labels"] = labels._entries()
        kwargs["label_missing_opacity"] = labels._missing_opacity()
        if classify_first is None:
            classify_first = True
    else:
        if range is not None:
            try:
                lo, hi = (float(v) for v in range)
            except (TypeError, ValueError):
                raise VoxrayError(f"range {range!r} must be two numbers (lo, hi)") from None
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise VoxrayError(f"range ({lo}, {hi}) must be finite with lo < hi")
        else:
            lo, hi = volume.range
            if hi <= lo:
                hi = lo + 1.0  # a constant volume: any non-empty range classifies it the same
        if color is None:
            color = ColorTF.from_cmap(cmap or "gray", (lo, hi))
        if opacity is None:
            # Composite needs an opacity ramp to show structure; the other modes read the
            # classified extreme/sum, where a constant 1 leaves the colour map in charge.
            opacity = OpacityTF.ramp(lo, hi) if blend == "composite" else OpacityTF.constant(1.0)
        kwargs["color"] = [list(p) for p in color.points]
        kwargs["opacity"] = [list(p) for p in opacity.points]
    if gradient_opacity is not None:
        kwargs["gradient_opacity"] = [list(p) for p in gradient_opacity.points]

    if camera is None:
        camera = Camera.looking_at(volume.bounds, aspect=width / height, azimuth=azimuth, elevation=elevation,
                                   roll=roll, zoom=zoom, dolly=dolly, parallel=parallel)
    else:
        camera = camera.copy().orbit(azimuth=azimuth, elevation=elevation, roll=roll, zoom=zoom, dolly=dolly)
    if background is not None:
        bg = tuple(float(c) for c in background)
        if len(bg) != 3 or any(not 0.0 <= c <= 1.0 for c in bg):
            raise VoxrayError(f"background {background!r} must be (r, g, b) in [0, 1], or None for transparent")

    if threads is not None and int(threads) < 1:
        raise VoxrayError(f"threads={threads}: at least one thread is needed")
    premultiplied = _core.render(
        volume._vol,
        width=width,
        height=height,
        camera=camera,
        blend=blend,
        iso_values=iso_values,
        interpolation=interpolation,
        classify_first=bool(classify_first),
        shade=bool(shade),
        ambient=float(ambient),
        diffuse=float(diffuse),
        specular=float(specular),
        specular_power=float(specular_power),
        opacity_unit_distance=float(opacity_unit_distance),
        sample_distance=None if sample_distance is None else float(sample_distance),
        clip_planes=_planes(clip_planes),
        crop=_crop(crop),
        threads=None if threads is None else int(threads),
        empty_space_skipping=bool(empty_space_skipping),
        **kwargs,
    )
    img = Image(premultiplied, background=background)
    img.camera = camera
    return img
