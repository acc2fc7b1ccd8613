"""Volumes read lazily: OME-Zarr pyramids (NGFF 0.4 and 0.5), plain Zarr arrays and groups, Dask
arrays, on a local path or an fsspec URL. :func:`voxray.open` reads the metadata only; voxels are
read when a level is drawn (:meth:`Multiscale.volume`, :func:`voxray.render`).

The metadata is read with zarr 3 (``zarr.open_group``/``open_array``, both Zarr formats) and
checked with ome-zarr's own validators (``ome_zarr.axes.Axes``, the format's
``validate_coordinate_transformations``). The store is opened here rather than through
``ome_zarr.io.parse_url``: ome-zarr 0.18 builds its fsspec stores with ``storage_options=None``
(again for every sub-group, e.g. the labels), so a network read could not be given a timeout;
and ome-zarr does not check that the levels of a pyramid agree with each other, which is done
below (shapes, types, axes, scales). See ``docs/chunked.md``.
"""

from __future__ import annotations

import math
import os
import re
import sys
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from .errors import VoxrayError

__all__ = ["Level", "Multiscale", "open", "from_pyramid", "is_zarr", "parse_bytes", "materialize"]

#: The memory budget of a drawn level when none is given.
DEFAULT_MEMORY_LIMIT = "2GiB"
#: Seconds a network read may wait for an answer when no ``timeout`` is given.
DEFAULT_TIMEOUT = 30.0

_UNITS = {"": 1, "b": 1, "kb": 10**3, "mb": 10**6, "gb": 10**9, "tb": 10**12,
          "kib": 2**10, "mib": 2**20, "gib": 2**30, "tib": 2**40}


def parse_bytes(value: Union[int, str], what: str = "memory_limit") -> int:
    """A byte count from an int or a string such as ``"2GiB"``, ``"512 MB"`` or ``"1e9"``.

    Examples
    --------
    >>> parse_bytes("2GiB"), parse_bytes("1.5 kB"), parse_bytes(4096)
    (2147483648, 1500, 4096)
    """
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        n = int(value)
    elif isinstance(value, str):
        m = re.fullmatch(r"\s*([0-9.]+(?:e[0-9]+)?)\s*([a-zA-Z]*)\s*", value)
        unit = m.group(2).lower() if m else ""
        if m is None or unit not in _UNITS:
            raise VoxrayError(f"{what}={value!r} must be a byte count like 2GiB, 512MB or 1000000")
        n = int(float(m.group(1)) * _UNITS[unit])
    else:
        raise VoxrayError(f"{what}={value!r} must be a byte count (an int, or a string like '2GiB')")
    if n <= 0:
        raise VoxrayError(f"{what}={value!r} must be more than 0 bytes")
    return n


def _is_lazy(array: Any) -> bool:
    """A Dask or Zarr array (read only on demand), told apart without importing either."""
    module = type(array).__module__
    return module.startswith("dask.") or module.startswith("zarr.")


def materialize(array: Any, what: str = "the array") -> np.ndarray:
    """The voxels of a Dask or Zarr array as one numpy array, filled in place chunk by chunk (a
    Dask ``compute()`` would hold the chunks and their concatenation at once); any other array is
    returned by ``numpy.asarray`` (no copy for a numpy array or ``np.memmap``).

    Examples
    --------
    >>> import dask.array as da
    >>> materialize(da.arange(8, chunks=3).reshape(2, 2, 2)).sum()
    np.int64(28)
    """
    if not _is_lazy(array):
        return np.asarray(array)
    _check_fits(int(np.prod(array.shape, dtype=np.int64)) * np.dtype(array.dtype).itemsize, what)
    if type(array).__module__.startswith("zarr."):
        with _network_errors(what):
            return np.asarray(array[...])  # zarr fills one output array chunk by chunk
    import dask.array as da

    out = np.empty(array.shape, dtype=array.dtype)
    with _network_errors(what):
        da.store(array, out, lock=False, **dask_scheduler())
    return out


def dask_scheduler() -> Dict[str, Any]:
    """The ``scheduler=`` keyword for a Dask computation of bricks: Dask's own choice when a
    distributed client may be active (``distributed`` imported) or a scheduler is configured,
    else the threaded scheduler given as a function. Dask looks for a distributed client by
    importing ``distributed`` whenever no function is given, which costs more than reading the
    few bricks of a coarse first frame."""
    import dask

    if "distributed" in sys.modules or dask.config.get("scheduler", None) is not None:
        return {}
    import dask.threaded

    return {"scheduler": dask.threaded.get}


def _check_fits(nbytes: int, what: str) -> None:
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # not POSIX: let the allocation decide
        return
    if total > 0 and nbytes > total:
        raise VoxrayError(f"{what} holds {nbytes / 2**30:.1f} GiB, more than this machine's memory "
                          f"({total / 2**30:.1f} GiB): open it with voxray.open(...) and draw a coarser level")


class _network_errors:
    """Turns the errors of a network read (a timeout, a refused connection) into a VoxrayError
    naming what was read: a stalled server must give an error, never a hang."""

    def __init__(self, what: str):
        self.what = what

    def __enter__(self) -> None:
        return None

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> bool:
        if exc is None:
            return False
        import asyncio

        network: Tuple[type, ...] = (TimeoutError, asyncio.TimeoutError, ConnectionError)
        try:
            import aiohttp

            network += (aiohttp.ClientError,)
        except ImportError:  # pragma: no cover - aiohttp comes with fsspec's http
            pass
        if isinstance(exc, network):
            kind = "no answer in time" if isinstance(exc, (TimeoutError, asyncio.TimeoutError)) else type(exc).__name__
            raise VoxrayError(f"{self.what}: the read failed ({kind}: {exc})") from None
        return False


# --------------------------------------------------------------------------
# Levels and the multiscale volume
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class Level:
    """One level of a pyramid: its lazy voxels and where they sit.

    ``spacing`` and ``origin`` are in x, y, z order (as every voxray volume); ``shape`` and
    ``chunks`` in the array's order (z, y, x).
    """

    index: int
    path: str
    shape: Tuple[int, int, int]
    chunks: Tuple[int, int, int]
    dtype: np.dtype
    spacing: Tuple[float, float, float]
    origin: Tuple[float, float, float]
    array: Any  # a dask array of every axis of the store (t, c, z, y, x or fewer)

    @property
    def nbytes(self) -> int:
        """Bytes of one 3-D volume (one time point, one channel) of this level."""
        return int(np.prod(self.shape, dtype=np.int64)) * self.dtype.itemsize


class Multiscale:
    """A volume read lazily: the levels of a pyramid (finest first), its channels and time
    points, its label images. Made by :func:`voxray.open`; nothing but metadata is read until a
    level is drawn.

    Attributes
    ----------
    levels : tuple of Level
        Finest first.
    axes : tuple of (name, type, unit)
        The store's axes (``type`` is ``"time"``, ``"channel"`` or ``"space"``).
    channels : tuple of str
        Channel names (``omero`` metadata, else ``"0"``, ``"1"``, ...); one entry without a
        channel axis.
    time_points : int
        The length of the time axis (1 without one).
    time, channel, level : int or None
        What :meth:`volume` and :func:`voxray.render` draw (``channel=None``: every channel, a
        layer each; ``level=None``: the finest level within ``memory_limit``).
    labels : dict of str to Multiscale
        The store's label images (OME-Zarr ``labels/``), each with its :attr:`label_table`.
    label_table : LabelTable or None
        The colours of a label image (``image-label`` ``colors``).
    """

    def __init__(self, *, name: str, source: str, levels: Sequence[Level], axes: Sequence[Tuple[str, str, str]],
                 channels: Sequence[str], channel_colors: Sequence[Optional[Tuple[float, float, float]]],
                 channel_windows: Sequence[Optional[Tuple[float, float]]], time: Optional[int],
                 channel: Union[int, str, None], level: Optional[int], memory_limit: int, lod_bias: float = 0.0,
                 labels: Optional[Dict[str, "Multiscale"]] = None, label_table: Any = None,
                 brick_ranges: Optional[Sequence[Any]] = None):
        self.name = name
        self.source = source
        self.levels = tuple(levels)
        self.axes = tuple(axes)
        self.channels = tuple(channels)
        self._channel_colors = tuple(channel_colors)
        self._channel_windows = tuple(channel_windows)
        self.memory_limit = memory_limit
        try:
            self.lod_bias = float(lod_bias)
        except (TypeError, ValueError):
            self.lod_bias = math.nan
        if not math.isfinite(self.lod_bias):
            raise VoxrayError(f"lod_bias={lod_bias!r} must be a finite number (levels of 2x)")
        self._frames: Any = None  # outofcore.FrameVolumes, made by the first frame
        #: Frames draw what is in memory now, each part of the view from its own level where its
        #: bricks are resident and from the finest resident coarser level where not (never a
        #: hole); ``last_frame["missing"]`` counts the bricks still to read. The viewer's mode
        #: (it reads them ahead and draws again); False (the default): a frame reads what it needs.
        self.progressive = False
        self._missing = 0
        self._ranges: Dict[int, Tuple[float, float]] = {}
        # Per level: where its bricks' (min, max) come from (an array read once), or None.
        self._brick_range_sources: List[Any] = list(brick_ranges or [None] * len(self.levels))
        if len(self._brick_range_sources) != len(self.levels):
            raise VoxrayError(f"{source}: brick_ranges has {len(self._brick_range_sources)} entries for "
                              f"{len(self.levels)} level(s); give one per level (None where unknown)")
        self._brick_ranges: Dict[int, Optional[np.ndarray]] = {}
        self.last_frame: Optional[Dict[str, Any]] = None
        self.labels: Dict[str, Multiscale] = dict(labels or {})
        self.label_table = label_table
        types = [t for _, t, _ in self.axes]
        self.time_points = int(self.levels[0].array.shape[types.index("time")]) if "time" in types else 1
        self.time = self._time(time)
        self.channel = None if channel is None else self._channel(channel)
        self.level = None if level is None else self._level(level)

    # -- choices -----------------------------------------------------------

    def _time(self, time: Optional[int]) -> int:
        if time is None:
            return 0
        from ._numbers import exact_int

        t = exact_int(time)
        if t is None or not 0 <= t < self.time_points:
            raise VoxrayError(f"time={time!r}: {self.source} has {self.time_points} time point(s), "
                              f"0 to {self.time_points - 1}")
        return t

    def _channel(self, channel: Union[int, str]) -> int:
        if isinstance(channel, str):
            if channel in self.channels:
                return self.channels.index(channel)
            raise VoxrayError(f"channel={channel!r}: {self.source} has the channels {', '.join(map(repr, self.channels))}")
        from ._numbers import exact_int

        c = exact_int(channel)
        if c is None or not 0 <= c < len(self.channels):
            raise VoxrayError(f"channel={channel!r}: {self.source} has {len(self.channels)} channel(s), "
                              f"0 to {len(self.channels) - 1}")
        return c

    def _level(self, level: int) -> int:
        from ._numbers import exact_int

        n = exact_int(level)
        if n is None or not -len(self.levels) <= n < len(self.levels):
            raise VoxrayError(f"level={level!r}: {self.source} has {len(self.levels)} level(s), "
                              f"0 (finest) to {len(self.levels) - 1}")
        return n % len(self.levels)

    def _drawn_channels(self, channel: Union[int, str, None]) -> List[int]:
        if channel is not None:
            return [self._channel(channel)]
        if self.channel is not None:
            return [self.channel]
        return list(range(len(self.channels)))

    def pick_level(self, level: Optional[int] = None, *, channels: int = 1) -> int:
        """The level drawn: ``level`` (or the pinned :attr:`level`), else the finest level whose
        ``channels`` volumes fit within :attr:`memory_limit`.

        Examples
        --------
        >>> import dask.array as da, voxray
        >>> ms = voxray.open(da.zeros((64, 64, 64), dtype="uint8"), memory_limit="100kB")
        >>> ms.pick_level()  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        voxray.errors.VoxrayError: ...: even level 0 (64x64x64 uint8, 262144 bytes per channel) exceeds ...
        """
        if level is not None:
            chosen = self._level(level)
        elif self.level is not None:
            chosen = self.level
        else:
            fitting = [lv.index for lv in self.levels if lv.nbytes * channels <= self.memory_limit]
            if not fitting:
                last = self.levels[-1]
                shape = "x".join(map(str, last.shape[::-1]))
                raise VoxrayError(f"{self.source}: even level {last.index} ({shape} {last.dtype}, {last.nbytes} bytes per "
                                  f"channel) exceeds memory_limit={self.memory_limit} bytes; raise memory_limit or pin a "
                                  "level with level=")
            chosen = fitting[0]
        need = self.levels[chosen].nbytes * channels
        if need > self.memory_limit:
            raise VoxrayError(f"{self.source}: level {chosen} needs {need} bytes for {channels} channel(s), more than "
                              f"memory_limit={self.memory_limit} bytes; pick a coarser level or raise memory_limit")
        return chosen

    def brick_ranges(self, level: int) -> Optional[np.ndarray]:
        """The (min, max) of every brick (chunk) of ``level`` at the drawn time point, shape
        ``(bricks along z, y, x, 2)``, float64, or None where the store does not say (written by
        :func:`voxray.convert.convert`; given to :func:`from_pyramid`). Read once.

        Examples
        --------
        >>> import dask.array as da, numpy as np
        >>> ranges = np.array([[[[0, 0], [3, 9]]]])  # one brick along z and y, two along x
        >>> ms = from_pyramid([da.zeros((4, 4, 8), dtype="uint8", chunks=4)], brick_ranges=[ranges])
        >>> ms.brick_ranges(0)[0, 0, 1]
        array([3., 9.])
        """
        n = self._level(level)
        if n not in self._brick_ranges:
            self._brick_ranges[n] = self._read_brick_ranges(n)
        return self._brick_ranges[n]

    def has_brick_ranges(self, level: int) -> bool:
        """Whether the store gives ``level``'s brick ranges (nothing is read)."""
        return self._brick_range_sources[self._level(level)] is not None

    def _read_brick_ranges(self, n: int) -> Optional[np.ndarray]:
        src = self._brick_range_sources[n]
        if src is None:
            return None
        lv = self.levels[n]
        counts = tuple(-(-size // c) for size, c in zip(lv.shape, lv.chunks))
        with _network_errors(f"{self.source} level {n} brick ranges"):
            ranges = np.asarray(src() if callable(src) else src[...], dtype=np.float64)
        if ranges.shape != counts + (2,):
            raise VoxrayError(f"{self.source} level {n}: brick_ranges has shape {ranges.shape}; the level's "
                              f"{'x'.join(map(str, counts))} bricks (z, y, x) need {counts + (2,)} (min, max each)")
        return ranges

    # -- voxels ------------------------------------------------------------

    def array(self, level: Optional[int] = None, *, channel: Union[int, str, None] = None) -> Any:
        """The lazy (Dask) 3-D array ``(nz, ny, nx)`` of one channel at :attr:`time` on ``level``
        (default: the pinned level, else 0). Nothing is read.

        Examples
        --------
        >>> import dask.array as da, voxray
        >>> voxray.open(da.zeros((2, 3, 4, 5, 6), dtype="uint8"), time=1).array(channel=2).shape
        (4, 5, 6)
        """
        lv = self.levels[self._level(level) if level is not None else (self.level or 0)]
        types = [t for _, t, _ in self.axes]
        index: List[Any] = []
        channels = self._drawn_channels(channel)
        if len(channels) != 1 and "channel" in types:
            raise VoxrayError(f"{self.source} has {len(self.channels)} channels; pick one with channel=")
        for t in types:
            if t == "time":
                index.append(self.time)
            elif t == "channel":
                index.append(channels[0])
            else:
                index.append(slice(None))
        return lv.array[tuple(index)]

    def volume(self, level: Optional[int] = None, *, channel: Union[int, str, None] = None) -> Any:
        """One channel of one level read into a :class:`voxray.Volume`, placed by the store's
        scale and translation (level ``level``, else the pinned one, else the finest within
        :attr:`memory_limit`).

        Examples
        --------
        >>> import dask.array as da, voxray
        >>> vol = voxray.open(da.ones((4, 6, 8), dtype="uint8", chunks=2)).volume()
        >>> vol.dims, vol.range
        ((8, 6, 4), (1.0, 1.0))
        """
        from .volume import Volume

        chosen = self.pick_level(level)
        lv = self.levels[chosen]
        channels = self._drawn_channels(channel)
        what = f"{self.source} level {chosen}" + (f" channel {self.channels[channels[0]]!r}" if len(self.channels) > 1 else "")
        voxels = materialize(self.array(chosen, channel=channel), what)
        name = self.name if len(self.channels) == 1 else f"{self.name}:{self.channels[channels[0]]}"
        return Volume(voxels, spacing=lv.spacing, origin=lv.origin, name=name)

    def layers(self, level: Optional[int] = None, *, channel: Union[int, str, None] = None, **drawing: Any) -> List[Any]:
        """The drawn channels of one level, read whole, as :class:`voxray.Layer` s on the same grid
        (one per channel, mixed sample by sample). :func:`voxray.render` instead reads only the
        bricks in view (:meth:`frame_layers`).

        ``drawing`` (the keywords of :class:`voxray.Layer`) applies to every channel. Without a
        colouring keyword a channel gets its ``omero`` colour as a ramp from black over its
        window (else its value range) with a matching opacity ramp, and a label image its
        :attr:`label_table`.
        """
        channels = self._drawn_channels(channel)
        chosen = self.pick_level(level, channels=len(channels))
        return [self._layer(self.volume(chosen, channel=c), c, len(channels), drawing, lambda: None) for c in channels]

    def frame_layers(self, camera: Any, width: int, height: int, *, layer_options: Optional[Dict[str, Any]] = None,
                     single_level: bool = False, **drawing: Any) -> List[Any]:
        """The layers of one frame seen by ``camera`` at ``width`` x ``height`` pixels, with only
        the bricks in view read (through the brick cache); see :mod:`voxray.outofcore`.
        :attr:`last_frame` says what was drawn and read.

        Each part of the view is drawn from the level whose voxel, at its nearest point, projects
        to about one pixel (:attr:`lod_bias`; :func:`voxray.outofcore.plan_bricks`). Where that is
        one level for the whole view (always with :attr:`level` pinned, ``single_level=True``, a
        ``mask`` in ``layer_options`` or a blend other than composite, MIP and MinIP), the frame
        is one layer per drawn channel: that level's render, bit for bit. Where the view spans
        several levels, it is one layer per level and channel, each masked to the level-0 bricks
        its level draws by a hidden owner layer (one voxel per level-0 brick, last in the list),
        mixed sample by sample on one sample grid, so each sample is drawn by exactly one level.

        Without ``range`` or a colour function, a continuous channel is coloured over its
        ``omero`` window, else over the value range of the coarsest level (read once), so that the
        colours do not change with the bricks in view. ``layer_options``: the
        :class:`voxray.Layer` keywords that are not drawing keywords (``clip_planes``,
        ``transform``, ``mask``, ``visible``, ``name``), given to every drawn layer.
        """
        from .layer import Layer, Mask
        from .outofcore import FrameVolumes, transparent_bricks
        from .volume import Volume

        options = dict(layer_options or {})
        channels = self._drawn_channels(None)
        if self._frames is None:
            self._frames = FrameVolumes(self)
        self._frames.last_reads = 0
        self._frames.last_skipped = 0
        per_level, owner_grid = self._frame_plans(camera, width, height, len(channels), mixed=not (
            single_level or options.get("mask") is not None
            or drawing.get("blend", "composite") not in ("composite", "mip", "minip")), progressive=self.progressive)
        out, owner_layer = [], None
        if owner_grid is not None:
            fine = self.levels[0]
            # One voxel per level-0 brick, at the brick's centre: the nearest voxel of a point is
            # the brick that holds it (the mask rule), and the voxels reach half a brick beyond.
            chunks_xyz, spacing = np.asarray(fine.chunks)[::-1], np.asarray(fine.spacing)
            owner = Volume(owner_grid, spacing=tuple(chunks_xyz * spacing),
                           origin=tuple(np.asarray(fine.origin) + (chunks_xyz - 1) / 2 * spacing), name=f"{self.name}:levels")
            owner_layer = Layer(owner, cmap="gray", range=(0, 255), visible=False, name=f"{self.name}:levels")
        # Every last-frame array not reused is dropped before the new ones are made.
        self._frames.release(per_level, channels)
        for level, plan in sorted(per_level.items()):
            level_drawing = drawing
            if drawing.get("crop") is not None:
                level_drawing = dict(drawing, crop=self._level_crop(drawing["crop"], level))
            for c in channels:
                # The colouring first: bricks it draws nothing of (by their value ranges) are not read.
                fixed = lambda c=c: self._value_range(c)  # noqa: E731
                kwargs = self._layer_kwargs(c, len(channels), level_drawing, fixed, fixed)
                skip = transparent_bricks(self, plan, kwargs)
                vol = self._frames.volume(plan, c, skip=skip)
                extra = dict(options)
                if owner_layer is not None:
                    extra["mask"] = Mask(owner_layer, show=[level + 1])
                out.append(Layer(vol, **kwargs, **extra))
        if owner_layer is not None:
            out.append(owner_layer)
        finest = min(per_level)
        lv = self.levels[finest]
        self.last_frame = dict(
            level=finest, bricks=sum(len(p.bricks) for p in per_level.values()),
            bricks_total=math.prod(-(-n // c) for n, c in zip(lv.shape, lv.chunks)),
            bricks_read=self._frames.last_reads, bricks_skipped=self._frames.last_skipped,
            bytes_in_view=sum(p.nbytes for p in per_level.values()) * len(channels),
            bytes_held=sum(p.held_bytes for p in per_level.values()) * len(channels), cache_bytes=self._frames.cache.nbytes,
            levels_drawn={level: len(p.bricks) for level, p in sorted(per_level.items())}, missing=self._missing)
        # The frames of levels not drawn are dropped: a level change keeps only the cache.
        self._frames.keep_levels(set(per_level))
        return out

    def _frame_plans(self, camera: Any, width: int, height: int, nchannels: int, *, mixed: bool = True,
                     progressive: bool = False, full_plan: bool = False) -> Tuple[Dict[int, Any], Optional[np.ndarray]]:
        """A frame's levels: per level its :class:`~voxray.outofcore.FramePlan`, and the owner
        grid of :func:`~voxray.outofcore.plan_bricks` where several levels are drawn (None: one
        level). ``mixed=False`` (or a pinned :attr:`level`) draws one level, as does a view
        whose parts all want the same one. ``progressive``: from the bricks in memory
        (:func:`~voxray.outofcore.resident_plan`), the count of those missing in ``_missing``;
        ``full_plan``: the bricks a progressive frame wants (plan_bricks', whatever the levels)."""
        from .outofcore import plan_bricks, plan_frame, resident_plan

        budget = self.memory_limit // 2  # the other half holds the brick cache
        self._missing = 0
        if mixed and self.level is None:
            bias = self.lod_bias
            for _ in range(4):  # coarser until the bricks in view fit
                plan = plan_bricks(self, camera, width, height, lod_bias=bias)
                if plan.held_bytes * nchannels <= budget:
                    break
                bias += 1.0
            fits = plan.held_bytes * nchannels <= budget
            if full_plan and fits:
                return plan.plans, plan.owner
            if progressive and fits and self._frames is not None:
                channels = self._drawn_channels(None)
                drawn, self._missing = resident_plan(
                    self, plan, lambda level, brick: self._frames.resident(level, brick, channels))
                if len(drawn.plans) > 1:
                    return drawn.plans, drawn.owner
                return dict(drawn.plans), None
            if len(plan.plans) > 1 and fits:
                return plan.plans, plan.owner
            if len(plan.plans) == 1 and fits:
                (level,) = plan.levels
                single = plan_frame(self, camera, width, height, level=level, channels=nchannels)
                return {level: single}, None
        single = plan_frame(self, camera, width, height, lod_bias=self.lod_bias, channels=nchannels)
        return {single.level: single}, None

    def prefetch(self, camera: Any, width: int, height: int, **drawing: Any) -> int:
        """Reads ahead into the brick cache the bricks a frame of ``camera`` at ``width`` x
        ``height`` would read from the store (by :meth:`frame_layers`' rules: its level, the
        bricks in view, not those the colouring draws nothing of), at most half the cache; returns
        how many bricks it read. The viewer calls it from a thread for the camera one step ahead
        (:func:`voxray.outofcore.next_camera`) while the user moves the view.

        Examples
        --------
        >>> import dask.array as da, voxray
        >>> ms = voxray.open(da.ones((32, 32, 32), dtype="uint8", chunks=8))
        >>> cam = voxray.Camera.looking_at((0, 31, 0, 31, 0, 31))
        >>> ms.prefetch(cam, 16, 16), voxray.render(ms, camera=cam, size=(16, 16)) is not None
        (64, True)
        >>> ms.last_frame["bricks_read"]  # all from the cache
        0
        """
        from .outofcore import FrameVolumes, transparent_bricks

        channels = self._drawn_channels(None)
        mixed = drawing.get("blend", "composite") in ("composite", "mip", "minip")
        # A progressive frame counts as missing what its full plan reads: that plan's bricks.
        per_level, _ = self._frame_plans(camera, width, height, len(channels), mixed=mixed, full_plan=self.progressive)
        if self._frames is None:
            self._frames = FrameVolumes(self)
        read = 0
        # Every last-frame array not reused is dropped before the new ones are made.
        self._frames.release(per_level, channels)
        for level, plan in sorted(per_level.items()):
            level_drawing = drawing
            if drawing.get("crop") is not None:
                level_drawing = dict(drawing, crop=self._level_crop(drawing["crop"], level))
            for c in channels:
                fixed = lambda c=c: self._value_range(c)  # noqa: E731
                kwargs = self._layer_kwargs(c, len(channels), level_drawing, fixed, fixed)
                read += self._frames.prefetch(plan, c, skip=transparent_bricks(self, plan, kwargs))
        return read

    def _level_crop(self, crop: Any, level: int) -> List[float]:
        """A ``crop`` box in the finest level's voxel indices, in level ``level``'s (the same
        world box: levels differ in spacing and in where their voxel centres lie)."""
        from .layer import _box

        box = _box(crop, "crop", "((i0, i1), (j0, j1), (k0, k1)) in the finest level's voxel indices")
        fine, lv = self.levels[0], self.levels[level]
        return [(fine.origin[a // 2] + box[a] * fine.spacing[a // 2] - lv.origin[a // 2]) / lv.spacing[a // 2]
                for a in range(6)]

    def proxy(self) -> Any:
        """A small :class:`voxray.Volume` that stands for this volume in a :class:`voxray.Scene`
        (scene files and the viewer use it for an OME-Zarr path): the coarsest level, read whole.
        A :class:`voxray.Layer` of it is checked and coloured as :meth:`frame_layers` colours the
        frames, has the finest level's bounds, and is drawn, frame by frame, from the level and
        the bricks that frame's camera needs, never from the proxy's voxels. One channel only.

        Examples
        --------
        >>> import dask.array as da, voxray
        >>> ms = voxray.open(da.ones((32, 32, 32), dtype="uint8", chunks=8))
        >>> scene = voxray.Scene([voxray.Layer(ms.proxy(), cmap="gray")], size=(16, 16))
        >>> img = scene.render()
        >>> ms.last_frame["level"], ms.last_frame["bricks_read"] > 0
        (0, True)
        """
        channels = self._drawn_channels(None)
        if len(channels) != 1:
            raise VoxrayError(f"{self.source} has {len(channels)} channels ({', '.join(map(repr, self.channels))}): a "
                              "layer of a scene draws one; open it with voxray.open(path, channel=...)")
        proxy = self.volume(len(self.levels) - 1)
        proxy._multiscale = self
        return proxy

    @property
    def range(self) -> Tuple[float, float]:
        """(min, max) of the drawn channels' coarsest level (read once): the default colour range
        of a frame (see :meth:`frame_layers`).

        Examples
        --------
        >>> import dask.array as da, voxray
        >>> voxray.open(da.arange(24, dtype="uint8", chunks=5).reshape(2, 3, 4)).range
        (0.0, 23.0)
        """
        ranges = [self._value_range(c) for c in self._drawn_channels(None)]
        return (min(r[0] for r in ranges), max(r[1] for r in ranges))

    def _value_range(self, channel: int) -> Tuple[float, float]:
        """The value range of a channel's coarsest level (the default colour range of frames)."""
        if channel not in self._ranges:
            coarsest = materialize(self.array(len(self.levels) - 1, channel=channel), f"{self.source} coarsest level")
            self._ranges[channel] = (float(coarsest.min()), float(coarsest.max()))
        return self._ranges[channel]

    def _layer(self, vol: Any, c: int, nchannels: int, drawing: Dict[str, Any],
               default_range: Callable[[], Optional[Tuple[float, float]]]) -> Any:
        """The layer of channel ``c`` read into ``vol``; ``default_range()`` gives the colour range
        when the drawing keywords give none (None: the volume's range)."""
        from .layer import Layer

        return Layer(vol, **self._layer_kwargs(c, nchannels, drawing, default_range, lambda: vol.range))

    def _layer_kwargs(self, c: int, nchannels: int, drawing: Dict[str, Any],
                      default_range: Callable[[], Optional[Tuple[float, float]]],
                      volume_range: Callable[[], Tuple[float, float]]) -> Dict[str, Any]:
        """The :class:`voxray.Layer` keywords of channel ``c`` (see :meth:`_layer`)."""
        from .transfer import ColorTF, OpacityTF

        kwargs = dict(drawing)
        colouring = any(drawing.get(k) is not None for k in ("labels", "cmap", "color", "opacity"))
        if not colouring and self.label_table is not None:
            kwargs["labels"] = self.label_table
        elif not colouring and (nchannels > 1 or self._channel_colors[c] is not None):
            lo, hi = self._channel_windows[c] or default_range() or volume_range()
            if not hi > lo:
                hi = lo + 1.0
            rgb = self._channel_colors[c] or (1.0, 1.0, 1.0)
            kwargs["color"] = ColorTF([(lo, 0.0, 0.0, 0.0), (hi, *rgb)])
            kwargs["opacity"] = OpacityTF.ramp(lo, hi)
        elif kwargs.get("labels") is None and kwargs.get("range") is None and kwargs.get("color") is None:
            fixed = default_range()
            if fixed is not None:
                lo, hi = fixed
                kwargs["range"] = (lo, hi if hi > lo else lo + 1.0)
        return kwargs

    def __repr__(self) -> str:
        lv = self.levels[0]
        shape = "x".join(map(str, lv.shape[::-1]))
        extra = []
        if len(self.channels) > 1:
            extra.append(f"channels={list(self.channels)}")
        if self.time_points > 1:
            extra.append(f"time={self.time} of {self.time_points}")
        if self.labels:
            extra.append(f"labels={list(self.labels)}")
        more = (", " + ", ".join(extra)) if extra else ""
        return (f"Multiscale({self.name!r}, {len(self.levels)} level(s), finest {shape} {lv.dtype}, "
                f"spacing={lv.spacing}{more})")


# --------------------------------------------------------------------------
# Opening a source
# --------------------------------------------------------------------------


def _is_url(source: str) -> bool:
    return bool(re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*://", source)) and not source.startswith("file://")


def is_zarr(path: Any) -> bool:
    """Whether ``path`` names a Zarr store: a URL, a name ending in ``.zarr`` (a trailing
    ``/`` allowed), or a folder holding Zarr metadata (``zarr.json``, ``.zgroup``, ``.zarray``)."""
    if not isinstance(path, (str, os.PathLike)):
        return False
    text = os.fspath(path)
    if not isinstance(text, str):
        return False
    if _is_url(text) or text.rstrip("/").lower().endswith(".zarr"):
        return True
    return os.path.isdir(text) and any(os.path.isfile(os.path.join(text, m)) for m in ("zarr.json", ".zgroup", ".zarray"))


def _open_store(source: str, timeout: float) -> Any:
    """A read-only zarr store for a local path or an fsspec URL; http(s) reads time out after
    ``timeout`` seconds (connecting and between bytes)."""
    from zarr.storage import FsspecStore, LocalStore

    if not _is_url(source):
        path = source[len("file://"):] if source.startswith("file://") else source
        if not os.path.exists(path):
            raise FileNotFoundError(2, "No such file or directory", path)
        return LocalStore(path, read_only=True)
    options: Dict[str, Any] = {}
    if source.startswith(("http://", "https://")):
        import aiohttp

        options["client_kwargs"] = {"timeout": aiohttp.ClientTimeout(total=None, connect=timeout, sock_read=timeout)}
    try:
        return FsspecStore.from_url(source, storage_options=options, read_only=True)
    except (ImportError, ValueError) as exc:
        raise VoxrayError(f"{source}: cannot open the URL ({exc})") from None


def _zarr_node(store: Any, source: str, path: str = "") -> Any:
    import zarr

    with _network_errors(source):
        try:
            return zarr.open(store=store, path=path, mode="r")
        except (FileNotFoundError, KeyError, ValueError) as exc:
            where = f"{source}/{path}" if path else source
            raise VoxrayError(f"{where}: not a Zarr array or group ({type(exc).__name__}: {exc})") from None


def open(
    source: Any,
    *,
    level: Optional[int] = None,
    time: Optional[int] = None,
    channel: Union[int, str, None] = None,
    memory_limit: Union[int, str] = DEFAULT_MEMORY_LIMIT,
    lod_bias: float = 0.0,
    timeout: float = DEFAULT_TIMEOUT,
) -> Multiscale:
    """Opens a volume lazily: its metadata now, its voxels when a level is drawn.

    Parameters
    ----------
    source : str, os.PathLike, Dask array, Zarr array or group
        An OME-Zarr image (NGFF 0.4 or 0.5: ``multiscales``, axes, per-level scale and
        translation, ``omero`` channels, ``labels/``), a plain Zarr v2/v3 array, or a group
        holding one array, on a local path or an fsspec URL (``http://``, ``s3://``, ...); or an
        in-memory Dask or Zarr array (3-D ``(z, y, x)``, 4-D ``(c, z, y, x)`` or 5-D
        ``(t, c, z, y, x)``).
    level : int, optional
        Pin the level drawn (0 = finest; negative counts from the coarsest). Default: the finest
        whose drawn channels fit within ``memory_limit``.
    time : int, optional
        The time point drawn (default 0).
    channel : int or str, optional
        Draw only this channel (index or ``omero`` label); default every channel, each a layer of
        one scene.
    memory_limit : int or str
        The bytes a drawn level may take (``"2GiB"``, ``"512MB"``, an int). A frame of
        :func:`voxray.render` keeps the bricks in view within half of it and its brick cache
        within the other half.
    lod_bias : float
        Level choice of a frame, in levels of 2x: a frame draws the coarsest level whose voxel
        spans at most ``2**lod_bias`` pixels where the volume is nearest (0: about one pixel;
        1: twice coarser, faster; -1: finer than the pixels).
    timeout : float
        Seconds a network read may wait (connecting, and between bytes) before it fails.

    Returns
    -------
    Multiscale

    Examples
    --------
    >>> import dask.array as da, voxray
    >>> ms = voxray.open(da.zeros((2, 16, 16, 16), dtype="uint16", chunks=8))
    >>> ms.channels, ms.levels[0].shape, ms.levels[0].chunks
    (('0', '1'), (16, 16, 16), (8, 8, 8))
    """
    limit = parse_bytes(memory_limit)
    timeout = float(timeout)
    if not (math.isfinite(timeout) and timeout > 0):
        raise VoxrayError(f"timeout={timeout!r} must be a positive number of seconds")
    choices = dict(level=level, time=time, channel=channel, memory_limit=limit, lod_bias=lod_bias)
    if _is_lazy(source) and hasattr(source, "shape") and hasattr(source, "dtype"):
        return _from_arrays(source, "the array", **choices)
    if isinstance(source, (str, os.PathLike)):
        text = os.fspath(source)
        store = _open_store(text, timeout)
        node = _zarr_node(store, text)
        name = os.path.basename(text.rstrip("/")) or text
    elif type(source).__module__.startswith("zarr."):  # a zarr group
        node, text, name = source, repr(source), getattr(source, "basename", "") or "zarr"
    else:
        raise VoxrayError(f"voxray.open takes a path, a URL, a Dask or a Zarr array or group; got {type(source).__name__}")
    import zarr

    if isinstance(node, zarr.Array):
        return _from_arrays(node, text, name=name, **choices)
    return _from_group(node, text, name, choices)


def from_pyramid(
    arrays: Sequence[Any],
    *,
    spacing: Sequence[float] = (1.0, 1.0, 1.0),
    origin: Sequence[float] = (0.0, 0.0, 0.0),
    name: str = "pyramid",
    level: Optional[int] = None,
    memory_limit: Union[int, str] = DEFAULT_MEMORY_LIMIT,
    lod_bias: float = 0.0,
    brick_ranges: Optional[Sequence[Any]] = None,
) -> Multiscale:
    """A multiscale volume of in-memory Dask or Zarr arrays ``(z, y, x)``, finest first, each
    halving the one before (as :func:`voxray.convert.convert` writes them): level ``l`` has
    ``2**l * spacing`` and its first voxel at ``origin + (2**l - 1) / 2 * spacing``.

    ``brick_ranges`` gives, per level, the (min, max) of each chunk (an array of shape ``(chunks
    along z, y, x, 2)``, a function returning one, or None where unknown): bricks in view that
    the colouring shows nothing of are then not read (:meth:`Multiscale.brick_ranges`).

    Examples
    --------
    >>> import dask.array as da
    >>> ms = from_pyramid([da.zeros((8, 8, 8), dtype="uint8"), da.zeros((4, 4, 4), dtype="uint8")], spacing=(1, 1, 2))
    >>> ms.levels[1].spacing, ms.levels[1].origin
    ((2.0, 2.0, 4.0), (0.5, 0.5, 1.0))
    """
    if not arrays:
        raise VoxrayError("from_pyramid needs at least one array (the finest level first)")
    base_s = [float(v) for v in spacing]
    base_o = [float(v) for v in origin]
    if len(base_s) != 3 or len(base_o) != 3:
        raise VoxrayError(f"spacing {tuple(spacing)} and origin {tuple(origin)} must be 3 numbers (x, y, z)")
    axes = _plain_axes(3, name)
    levels = []
    for n, array in enumerate(arrays):
        if len(array.shape) != 3:
            raise VoxrayError(f"{name} level {n} has shape {tuple(array.shape)}; from_pyramid takes 3-D (z, y, x) arrays")
        f = 2.0**n
        levels.append(_level(n, str(n), _lazy(array), axes, [s * f for s in base_s],
                             [o + s * (f - 1) / 2 for o, s in zip(base_o, base_s)], name))
    _check_levels(levels, axes, name)
    return Multiscale(name=name, source=name, levels=levels, axes=axes, channels=["0"], channel_colors=[None],
                      channel_windows=[None], time=None, channel=None, level=level, memory_limit=parse_bytes(memory_limit),
                      lod_bias=lod_bias, brick_ranges=brick_ranges)


def _plain_axes(ndim: int, source: str) -> List[Tuple[str, str, str]]:
    names = {3: "zyx", 4: "czyx", 5: "tczyx"}.get(ndim)
    if names is None:
        raise VoxrayError(f"{source} has {ndim} axes; without OME-Zarr axes voxray reads 3 (z, y, x), 4 (c, z, y, x) "
                          "or 5 (t, c, z, y, x)")
    kinds = {"t": "time", "c": "channel"}
    return [(n, kinds.get(n, "space"), "") for n in names]


def _lazy(array: Any) -> Any:
    import dask.array as da

    if type(array).__module__.startswith("dask."):
        return array
    return da.from_zarr(array)


def _from_arrays(array: Any, source: str, *, name: str = "", **choices: Any) -> Multiscale:
    """A single-level volume of a plain array (unit spacing, origin 0)."""
    axes = _plain_axes(len(array.shape), source)
    lazy = _lazy(array)
    lv = _level(0, "", lazy, axes, (1.0, 1.0, 1.0), (0.0, 0.0, 0.0), source)
    nch = int(lazy.shape[1 if axes[0][1] == "time" else 0]) if any(t == "channel" for _, t, _ in axes) else 1
    return Multiscale(name=name or "array", source=source, levels=[lv], axes=axes, channels=[str(c) for c in range(nch)],
                      channel_colors=[None] * nch, channel_windows=[None] * nch, **choices)


def _level(index: int, path: str, lazy: Any, axes: Sequence[Tuple[str, str, str]], spacing: Sequence[float],
           origin: Sequence[float], source: str) -> Level:
    from .volume import SUPPORTED_DTYPES

    dtype = np.dtype(lazy.dtype)
    where = f"{source} level {index}" + (f" ({path!r})" if path else "")
    if dtype.newbyteorder("=") not in SUPPORTED_DTYPES:
        raise VoxrayError(f"{where}: voxel type {dtype} is not one voxray renders "
                          f"({', '.join(str(d) for d in SUPPORTED_DTYPES)})")
    space = [n for n, (_, t, _) in enumerate(axes) if t == "space"]
    shape = tuple(int(lazy.shape[n]) for n in space)
    if 0 in shape:
        raise VoxrayError(f"{where}: a zero-sized axis (shape {tuple(lazy.shape)})")
    chunks = tuple(int(lazy.chunksize[n]) for n in space)
    if any(not (math.isfinite(s) and s > 0) for s in spacing):
        raise VoxrayError(f"{where}: the scale gives the spacing {tuple(spacing)}; it must be finite and > 0")
    if any(not math.isfinite(o) for o in origin):
        raise VoxrayError(f"{where}: the translation {tuple(origin)} is not finite")
    return Level(index=index, path=path, shape=shape, chunks=chunks, dtype=dtype,  # type: ignore[arg-type]
                 spacing=tuple(float(s) for s in spacing), origin=tuple(float(o) for o in origin), array=lazy)  # type: ignore[arg-type]


def _ome_attrs(group: Any) -> Tuple[Dict[str, Any], str]:
    """The OME metadata of a group and its NGFF version: 0.5 keeps it under ``ome`` (Zarr v3),
    0.4 at the top level with the version in each multiscale."""
    attrs = dict(group.attrs)
    if isinstance(attrs.get("ome"), dict):
        ome = dict(attrs["ome"])
        return ome, str(ome.get("version", "0.5"))
    multiscales = attrs.get("multiscales")
    version = "0.4"
    if isinstance(multiscales, list) and multiscales and isinstance(multiscales[0], dict):
        version = str(multiscales[0].get("version", "0.4"))
    return attrs, version


def _from_group(group: Any, source: str, name: str, choices: Dict[str, Any]) -> Multiscale:
    import zarr

    ome, version = _ome_attrs(group)
    if "multiscales" not in ome:
        arrays = sorted(k for k, v in group.members() if isinstance(v, zarr.Array))
        if len(arrays) == 1:
            return _from_arrays(group[arrays[0]], f"{source}/{arrays[0]}", name=name, **choices)
        listed = ", ".join(arrays) if arrays else "none"
        raise VoxrayError(f"{source}: a Zarr group without OME-Zarr 'multiscales' metadata, holding the arrays "
                          f"{listed}; open one array (e.g. {source}/<name>)")
    return _multiscale(group, ome, version, source, name, choices)


def _axes(ms: Mapping[str, Any], version: str, source: str) -> List[Tuple[str, str, str]]:
    from ome_zarr.axes import Axes
    from ome_zarr.format import format_from_version

    try:
        fmt = format_from_version(version)
    except ValueError:
        raise VoxrayError(f"{source}: OME-Zarr version {version!r} is not one voxray reads (0.4, 0.5)") from None
    raw = ms.get("axes")
    if not isinstance(raw, list) or not raw:
        raise VoxrayError(f"{source}: multiscales[0].axes is missing or empty")
    try:
        checked = Axes(raw, fmt=fmt).to_list(fmt)
    except (ValueError, TypeError, AttributeError) as exc:
        raise VoxrayError(f"{source}: multiscales[0].axes {raw!r} is not valid OME-Zarr ({exc})") from None
    out = []
    for ax in checked:
        name, kind = ax.get("name"), ax.get("type")
        if kind not in ("space", "time", "channel"):
            raise VoxrayError(f"{source}: axis {name!r} has the type {kind!r}; voxray reads axes of type space, "
                              "time and channel")
        out.append((str(name), str(kind), str(ax.get("unit", ""))))
    kinds = [k for _, k, _ in out]
    if kinds.count("space") != 3 or kinds.count("time") > 1 or kinds.count("channel") > 1:
        raise VoxrayError(f"{source}: axes {[n for n, _, _ in out]} ({', '.join(kinds)}): voxray needs 3 space axes "
                          "and at most one time and one channel axis")
    if kinds[-3:] != ["space"] * 3:
        raise VoxrayError(f"{source}: axes {[n for n, _, _ in out]}: the space axes must come last (NGFF)")
    return out


def _scale_translation(transforms: Any, ndim: int, where: str) -> Tuple[List[float], List[float]]:
    """The (scale, translation) of an NGFF transformation list (checked by ome-zarr before)."""
    scale, shift = [1.0] * ndim, [0.0] * ndim
    for t in transforms or []:
        if t.get("type") == "scale":
            scale = [float(v) for v in t["scale"]]
        elif t.get("type") == "translation":
            shift = [float(v) for v in t["translation"]]
        elif t.get("type") != "identity":
            raise VoxrayError(f"{where}: coordinateTransformations of type {t.get('type')!r} are not supported "
                              "(scale and translation are)")
    return scale, shift


def _multiscale(group: Any, ome: Mapping[str, Any], version: str, source: str, name: str,
                choices: Dict[str, Any], read_labels: bool = True) -> Multiscale:
    import zarr
    from ome_zarr.format import format_from_version

    multiscales = ome["multiscales"]
    if not isinstance(multiscales, list) or not multiscales or not isinstance(multiscales[0], dict):
        raise VoxrayError(f"{source}: 'multiscales' must be a non-empty list of objects")
    ms = multiscales[0]
    axes = _axes(ms, version, source)
    datasets = ms.get("datasets")
    if not isinstance(datasets, list) or not datasets:
        raise VoxrayError(f"{source}: multiscales[0].datasets is missing or empty")
    ndim = len(axes)
    transforms = [d.get("coordinateTransformations") for d in datasets]
    try:
        format_from_version(version).validate_coordinate_transformations(ndim, len(datasets), transforms)
    except (ValueError, AssertionError, AttributeError, TypeError) as exc:
        raise VoxrayError(f"{source}: the datasets' coordinateTransformations are not valid OME-Zarr ({exc})") from None
    # A transformation of the whole multiscale applies after each dataset's own (NGFF 0.4, 0.5).
    top_scale, top_shift = _scale_translation(ms.get("coordinateTransformations"), ndim, f"{source} multiscales[0]")
    space = [n for n, (_, t, _) in enumerate(axes) if t == "space"]
    levels: List[Level] = []
    for n, d in enumerate(datasets):
        path = str(d.get("path", ""))
        node = _zarr_node(group.store, source, _join(group.path, path))
        if not isinstance(node, zarr.Array):
            raise VoxrayError(f"{source}: dataset {n} ({path!r}) is a group, not an array")
        if len(node.shape) != ndim:
            raise VoxrayError(f"{source}: dataset {n} ({path!r}) has {len(node.shape)} dimensions but the axes "
                              f"{[a for a, _, _ in axes]} give {ndim}")
        scale, shift = _scale_translation(transforms[n], ndim, f"{source} dataset {n}")
        scale = [s * ts for s, ts in zip(scale, top_scale)]
        shift = [v * ts + tt for v, ts, tt in zip(shift, top_scale, top_shift)]
        levels.append(_level(n, path, _lazy(node), axes, [scale[i] for i in space[::-1]],
                             [shift[i] for i in space[::-1]], source))
    _check_levels(levels, axes, source)
    nch = 1
    if any(t == "channel" for _, t, _ in axes):
        nch = int(levels[0].array.shape[[t for _, t, _ in axes].index("channel")])
    names, colors, windows = _omero(ome.get("omero"), nch)
    labels: Dict[str, Multiscale] = {}
    if read_labels:
        labels = _labels(group, source, choices)
    label_table = None
    if "image-label" in ome:
        label_table = _label_table(ome.get("image-label"), source)
    title = ms.get("name")  # ome-zarr's writer names the root image "/"
    title = title if isinstance(title, str) and title.strip("/") else name
    return Multiscale(name=title, source=source, levels=levels, axes=axes, channels=names,
                      channel_colors=colors, channel_windows=windows, labels=labels, label_table=label_table,
                      brick_ranges=_stored_brick_ranges(group, datasets, axes, source), **choices)


def _stored_brick_ranges(group: Any, datasets: Sequence[Any], axes: Sequence[Tuple[str, str, str]],
                         source: str) -> Optional[List[Any]]:
    """The brick ranges ``voxray convert`` wrote (attribute ``voxray.brick_ranges``: per dataset
    path, the path of a ``(bricks along z, y, x, 2)`` array in the group), opened lazily; None
    for other stores and for stores with time or channel axes (3-D ranges cannot bound those)."""
    import zarr

    info = dict(group.attrs).get("voxray")
    table = info.get("brick_ranges") if isinstance(info, dict) else None
    if not isinstance(table, dict) or len(axes) != 3:
        return None
    out: List[Any] = []
    for d in datasets:
        where = table.get(str(d.get("path", "")))
        if not isinstance(where, str):
            out.append(None)
            continue
        node = _zarr_node(group.store, source, _join(group.path, where))
        if not isinstance(node, zarr.Array):
            raise VoxrayError(f"{source}: voxray.brick_ranges names {where!r}, which is not an array")
        out.append(node)
    return out


def _join(base: str, path: str) -> str:
    return "/".join(p for p in (base.strip("/"), path.strip("/")) if p)


def _check_levels(levels: Sequence[Level], axes: Sequence[Tuple[str, str, str]], source: str) -> None:
    """The levels of one pyramid must agree: one voxel type, the same time points and channels,
    and each level no finer than the one before with about the same physical extent (within one
    of its voxels per axis)."""
    first = levels[0]
    other = [n for n, (_, t, _) in enumerate(axes) if t != "space"]
    for lv in levels[1:]:
        where = f"{source}: level {lv.index} ({lv.path!r})"
        if lv.dtype != first.dtype:
            raise VoxrayError(f"{where} holds {lv.dtype}, level 0 holds {first.dtype}")
        for n in other:
            if lv.array.shape[n] != first.array.shape[n]:
                raise VoxrayError(f"{where} has {lv.array.shape[n]} entries on axis {axes[n][0]!r}, level 0 has "
                                  f"{first.array.shape[n]}")
        prev = levels[lv.index - 1]
        for axis in range(3):  # x, y, z
            n_prev, n_this = prev.shape[2 - axis], lv.shape[2 - axis]
            s_prev, s_this = prev.spacing[axis], lv.spacing[axis]
            if n_this > n_prev or s_this < s_prev:
                raise VoxrayError(f"{where} is finer than level {prev.index} along {'xyz'[axis]} ({n_this} voxels of "
                                  f"{s_this:g}, against {n_prev} of {s_prev:g}): levels go from finest to coarsest")
            extent_prev, extent_this = n_prev * s_prev, n_this * s_this
            if abs(extent_this - extent_prev) > s_this * (1 + 1e-6):
                raise VoxrayError(f"{where} spans {n_this} x {s_this:g} = {extent_this:g} along {'xyz'[axis]}, level "
                                  f"{prev.index} spans {n_prev} x {s_prev:g} = {extent_prev:g}: the shapes and scales of "
                                  "the levels disagree")


def _hex_rgb(text: Any) -> Optional[Tuple[float, float, float]]:
    if isinstance(text, str) and re.fullmatch(r"[0-9a-fA-F]{6}", text):
        return tuple(int(text[i:i + 2], 16) / 255.0 for i in (0, 2, 4))  # type: ignore[return-value]
    return None


_RGB = Tuple[float, float, float]


def _omero(omero: Any, nch: int) -> Tuple[List[str], List[Optional[_RGB]], List[Optional[Tuple[float, float]]]]:
    """Channel names, colours and display windows from ``omero`` metadata (transitional in NGFF,
    so anything missing or malformed falls back to plain numbers, white and the data range)."""
    names = [str(c) for c in range(nch)]
    colors: List[Optional[Tuple[float, float, float]]] = [None] * nch
    windows: List[Optional[Tuple[float, float]]] = [None] * nch
    entries = omero.get("channels") if isinstance(omero, dict) else None
    if isinstance(entries, list) and len(entries) == nch:
        for c, entry in enumerate(entries):
            if not isinstance(entry, dict):
                continue
            if isinstance(entry.get("label"), str) and entry["label"] and entry["label"] not in names[:c]:
                names[c] = entry["label"]
            colors[c] = _hex_rgb(entry.get("color"))
            w = entry.get("window")
            if isinstance(w, dict) and all(isinstance(w.get(k), (int, float)) for k in ("start", "end")):
                if math.isfinite(w["start"]) and math.isfinite(w["end"]) and w["end"] > w["start"]:
                    windows[c] = (float(w["start"]), float(w["end"]))
    return names, colors, windows


def _label_table(image_label: Any, source: str) -> Any:
    """The :class:`voxray.LabelTable` of an ``image-label`` object: its ``colors`` (0-255 RGBA;
    the alpha becomes the label's opacity) and the names in ``properties`` where given."""
    from .transfer import LabelTable

    if not isinstance(image_label, dict):
        raise VoxrayError(f"{source}: 'image-label' must be an object, got {image_label!r}")
    colors: Dict[int, Tuple[int, int, int]] = {}
    alphas: Dict[int, float] = {}
    for n, entry in enumerate(image_label.get("colors") or []):
        value = entry.get("label-value") if isinstance(entry, dict) else None
        rgba = entry.get("rgba") if isinstance(entry, dict) else None
        if not isinstance(value, int) or isinstance(value, bool):
            raise VoxrayError(f"{source}: image-label colors[{n}] has label-value {value!r}; it must be an integer")
        if not (isinstance(rgba, list) and len(rgba) == 4 and all(isinstance(v, int) and 0 <= v <= 255 for v in rgba)):
            raise VoxrayError(f"{source}: image-label colors[{n}] (label {value}) has rgba {rgba!r}; it must be 4 "
                              "integers in 0..255")
        colors[value] = (rgba[0], rgba[1], rgba[2])
        alphas[value] = rgba[3] / 255.0
    names: Dict[int, str] = {}
    for entry in image_label.get("properties") or []:
        if isinstance(entry, dict) and isinstance(entry.get("label-value"), int):
            for key in ("name", "label", "class"):
                if isinstance(entry.get(key), str):
                    names[entry["label-value"]] = entry[key]
                    break
    table = LabelTable(colors, names=names, scale=255)
    for value, alpha in alphas.items():
        if value != 0:
            table.set_opacity(value, alpha)
    return table


def _labels(group: Any, source: str, choices: Dict[str, Any]) -> Dict[str, Multiscale]:
    """The label images listed in the group's ``labels/`` (each a multiscale image of its own)."""
    import zarr

    try:
        node = zarr.open(store=group.store, path=_join(group.path, "labels"), mode="r")
    except (FileNotFoundError, KeyError, ValueError):
        return {}
    if not isinstance(node, zarr.Group):
        return {}
    ome, _ = _ome_attrs(node)
    out: Dict[str, Multiscale] = {}
    for name in ome.get("labels") or []:
        where = f"{source}/labels/{name}"
        child = _zarr_node(group.store, where, _join(node.path, str(name)))
        if not isinstance(child, zarr.Group):
            raise VoxrayError(f"{where}: a label image must be a group")
        child_ome, child_version = _ome_attrs(child)
        if "multiscales" not in child_ome:
            raise VoxrayError(f"{where}: a label image without 'multiscales' metadata")
        label_choices = dict(choices, channel=None, level=None)  # its own pyramid
        out[str(name)] = _multiscale(child, child_ome, child_version, where, str(name), label_choices, read_labels=False)
    return out
