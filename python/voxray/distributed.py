"""One volume rendered across the workers of a dask.distributed cluster (sort-last).

``voxray.render(volume, cluster=client)`` partitions a chunked volume (an OME-Zarr / Zarr store
opened with :func:`voxray.open`, or a Dask array) into brick groups: a k-d tree of boxes whose
faces lie on chunk borders. Each group is one Dask task that reads its own bricks, plus an apron
of :data:`APRON` voxels, from the store on its worker (the client sends the store's path and the
box, never voxels), and renders a partial premultiplied RGBA image of the samples it owns. The
partials are composited pairwise up the k-d tree, as Dask tasks on the workers, in visibility
order (the child on the camera's side of a split in front): ``over`` for composite, the larger
(smaller) extreme scalar for MIP (MinIP), clamped sums for additive. Only the final image
reaches the client.

**Why the image is the single-process one.** A group renders its box alone with the core's
partial render (``_core.render_partial``; ``crates/voxray-core/src/render/partial.rs`` for one
layer, ``scene/partial.rs`` for a scene): every ray keeps the whole scene's anchor, interval,
sample positions and segment lengths, and draws only the samples whose position lies in the box's
half-open region (voxel ``cut`` is the first of a split's high child), so each sample is drawn by
exactly one group and reads the same voxels with the same weights (the apron gives it its cell
and gradient neighbours). A scene's layers (a data layer, a label layer, the label field a mask
reads) are all cut to the same box of their one grid and read by the group's worker; a mask
reads the nearest label of the same whole-grid position from the box's array. Each group carries
every layer's whole value range (found by a first pass over the groups, or the store's brick
ranges), so the lookup tables are the same. An isosurface box owns the crossings from each of its
samples to the next: it reads the sample after its last one (one step's voxels more apron, 3 at
the default step). MIP/MinIP scenes of several visible layers take the older path: full-shape
arrays (zero pages outside the group's bricks) and a hidden ownership layer masking the samples
whose nearest voxel another group owns (no masks of their own there).

What may differ, and by how much (``tests/test_distributed.py`` checks it):

* composite and isosurfaces (masked and label layers included): ``over`` of partials is the
  per-sample ``over`` regrouped (float rounding; an isosurface hit's depth and shading are
  computed in the box's index space), and a ray that reaches the early-termination opacity (0.99)
  in a front group keeps the little light of the groups behind, where the single-process ray
  stops and fills the rest with its mean colour: at most 1/255 on the images tested, 1% of the
  light in the worst case;
* MIP / MinIP (one visible layer, masked or not): the same bits (the partials carry the extreme
  scalar; on the full-shape path several layers combine by luminance, the same pixel when the
  luminance rises with the value);
* not supported: ``average`` (a partial mean lacks its sample count), masks in scenes of several
  visible MIP/MinIP layers (the scene picks among the layers' extreme pixels), layers
  on different grids (a box is a range of one grid's voxels), per-layer transforms and clip
  planes of a Scene, shadows and ambient occlusion, several channels at once, and the GPU
  engine's parity (partials render on the CPU engine).
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
import uuid
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from .errors import VoxrayError

__all__ = ["Chunked", "render_on_cluster", "scene_layers", "partition", "connect", "APRON"]

#: Voxels read beyond a group's own bricks on every side: trilinear cells and central-difference
#: gradients need 2, label-aware smooth interpolation one more.
APRON = 3

#: Stores opened on this (worker) process: (source, level, time) -> the level's lazy array.
_OPENED: Dict[Tuple[Any, ...], Any] = {}

#: The boxes (with apron) this worker read in a frame's range pass, kept for the same frame's
#: partial render: (frame, group) -> voxels. Only the latest frame's are kept.
_BOXES: Dict[Tuple[str, int], List[np.ndarray]] = {}

Box = Tuple[Tuple[int, int], Tuple[int, int], Tuple[int, int]]  # (z0, z1), (y0, y1), (x0, x1), ends exclusive


class Chunked:
    """One layer of a distributed render: a chunked volume read on the workers, and its drawing
    keywords (those of :class:`voxray.Layer`).

    Parameters
    ----------
    source : Multiscale, str or dask array
        A :func:`voxray.open` volume of a store (its path or URL is what travels), a store's
        path/URL, or a Dask array (its task graph travels: one built from numpy arrays carries
        their voxels; use a store).
    level : int, optional
        The pyramid level (default the Multiscale's pinned level, else 0, the finest).
    **drawing
        ``cmap``, ``range``, ``labels``, ``opacity``, ``blend``, ``shade``... as for
        :class:`voxray.Layer`.
    """

    def __init__(self, source: Any, *, level: Optional[int] = None, **drawing: Any):
        from .multiscale import Multiscale, is_zarr
        from .multiscale import open as open_multiscale

        if isinstance(source, (str, bytes)) or hasattr(source, "__fspath__"):
            if not is_zarr(source):
                raise VoxrayError(f"{source}: a distributed render reads a Zarr/OME-Zarr store; this is not one")
            source = open_multiscale(str(source), level=level)
        if isinstance(source, Multiscale):
            ms = source
            chosen = level if level is not None else (ms.level or 0)
            if len(ms.channels) > 1:
                raise VoxrayError(f"{ms.source} has {len(ms.channels)} channels; a distributed render draws one "
                                  "(open it with channel=...)")
            lv = ms.levels[ms._level(chosen)]
            #: The pyramid level drawn (0 for a Dask array).
            self.level = lv.index
            # The level's value range from its bricks' ranges where the store gives them (voxray
            # convert writes them): the frame then needs no range pass over the voxels.
            self.value_range: Optional[Tuple[float, float]] = None
            if ms.has_brick_ranges(chosen):
                ranges = ms.brick_ranges(chosen)
                if ranges is not None and np.isfinite(ranges).all():
                    self.value_range = (float(ranges[..., 0].min()), float(ranges[..., 1].max()))
            self.shape = tuple(int(n) for n in lv.shape)
            self.chunks = tuple(int(c) for c in lv.chunks)
            self.dtype = np.dtype(lv.dtype)
            self.spacing, self.origin = tuple(lv.spacing), tuple(lv.origin)
            self.where = f"{ms.source} level {chosen}"
            if isinstance(ms.source, str) and ms.source and not ms.source.startswith("<"):
                from .multiscale import _is_url

                # A local store holding the 3-D level as one array is read with zarr directly
                # (one call per box); otherwise through the Multiscale's lazy array.
                direct = not _is_url(ms.source) and lv.array.ndim == 3
                self._read: Tuple[Any, ...] = ("zarr" if direct else "store", ms.source, chosen, ms.time, lv.path)
            else:
                self._read = ("dask", ms.array(chosen))
        elif hasattr(source, "dask") and hasattr(source, "chunks") and getattr(source, "ndim", 0) == 3:
            self.value_range = None
            self.level = 0
            self.shape = tuple(int(n) for n in source.shape)
            self.chunks = tuple(int(c[0]) for c in source.chunks)
            self.dtype = np.dtype(source.dtype)
            self.spacing, self.origin = (1.0, 1.0, 1.0), (0.0, 0.0, 0.0)
            self.where = f"dask array {source.name}"
            self._read = ("dask", source)
        else:
            raise VoxrayError("a distributed render takes a voxray.open(...) volume, a Zarr store's path or a 3-D Dask "
                              f"array; got {type(source).__name__}")
        if any(n < 2 for n in self.shape):
            raise VoxrayError(f"{self.where}: shape {self.shape} has an axis under 2 voxels")
        self.drawing = drawing

    @property
    def bounds(self) -> Tuple[float, ...]:
        out: List[float] = []
        for axis in range(3):
            n = self.shape[2 - axis]
            out += [self.origin[axis], self.origin[axis] + (n - 1) * self.spacing[axis]]
        return tuple(out)

    def read(self, box: Box) -> np.ndarray:
        """The voxels of ``box`` (on a worker), straight from the store."""
        sl = tuple(slice(lo, hi) for lo, hi in box)
        if self._read[0] == "zarr":
            key = self._read[1:]
            array = _OPENED.get(key)
            if array is None:
                import zarr

                array = _OPENED[key] = zarr.open_array(self._read[1], path=self._read[4], mode="r")
            return np.ascontiguousarray(array[sl])
        if self._read[0] == "store":
            key = self._read[1:]
            array = _OPENED.get(key)
            if array is None:
                from .multiscale import open as open_multiscale

                _, source, level, t, _ = self._read
                # Metadata only (no voxels): kept per worker process, so that the range pass and
                # the render, and the next frame, open the store once.
                array = _OPENED[key] = open_multiscale(source, level=level, time=t).array(level)
        else:
            array = self._read[1]
        import dask

        with dask.config.set(scheduler="synchronous"):
            return np.ascontiguousarray(np.asarray(array[sl].compute()))

    @property
    def path(self) -> str:
        return self._read[1] if self._read[0] in ("zarr", "store") else self.where


def connect(workers: Optional[int], scheduler: Any, *, what: str = "a distributed render") -> Tuple[Any, List[Any]]:
    """A Client of the scheduler at ``scheduler`` (an address, or a Client used as it is), else
    of a new ``LocalCluster`` of ``workers`` processes with one thread each (default one per
    core); and what to close after (the new Client and cluster, or nothing)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise VoxrayError(f"{what} needs dask.distributed: pip install 'voxray[distributed]'") from None
    if scheduler is not None:
        if isinstance(scheduler, Client):
            return scheduler, []
        if not isinstance(scheduler, str):
            raise VoxrayError(f"scheduler must be an address like 'tcp://host:8786' or a distributed.Client, "
                              f"got {type(scheduler).__name__}")
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise VoxrayError(f"scheduler {scheduler}: cannot connect ({exc})") from None
        return client, [client]
    n = workers if workers is not None else (os.cpu_count() or 1)
    # Loopback only, and the dashboard on a free port (None would still take 8787, and a second
    # cluster would warn that it is taken).
    cluster = LocalCluster(n_workers=n, processes=True, threads_per_worker=1, host="127.0.0.1",
                           dashboard_address="127.0.0.1:0")
    client = Client(cluster)
    return client, [client, cluster]


def partition(shape: Sequence[int], chunks: Sequence[int], groups: int) -> "_Node":
    """A k-d tree of ``groups`` boxes (fewer if the volume has fewer chunks) over a volume of
    ``shape`` (z, y, x): each split cuts the longest box across its longest axis at the chunk
    border nearest its middle.

    Examples
    --------
    >>> [leaf.box for leaf in partition((64, 64, 64), (16, 16, 16), 4).leaves()]
    [((0, 32), (0, 32), (0, 64)), ((0, 32), (32, 64), (0, 64)), ((32, 64), (0, 32), (0, 64)), ((32, 64), (32, 64), (0, 64))]
    """
    if isinstance(groups, bool) or not isinstance(groups, int) or groups < 1:
        raise VoxrayError(f"groups={groups!r} must be an integer >= 1")
    root = _Node(tuple((0, int(n)) for n in shape))  # type: ignore[arg-type]
    leaves = [root]
    while len(leaves) < groups:
        best = None
        for leaf in leaves:
            for axis in range(3):
                lo, hi = leaf.box[axis]
                c = int(chunks[axis])
                cuts = [k for k in range(lo + c - lo % c if lo % c else lo + c, hi, c)]
                if cuts:
                    cut = min(cuts, key=lambda k: abs(2 * k - lo - hi))
                    key = (hi - lo, -axis)
                    if best is None or key > best[0]:
                        best = (key, leaf, axis, cut)
        if best is None:
            break
        _, leaf, axis, cut = best
        leaf.split(axis, cut)
        leaves = root.leaves()
    return root


@dataclasses.dataclass
class _Node:
    box: Box
    axis: int = -1
    cut: int = 0
    low: Optional["_Node"] = None
    high: Optional["_Node"] = None

    def split(self, axis: int, cut: int) -> None:
        lo_box, hi_box = list(self.box), list(self.box)
        lo_box[axis] = (self.box[axis][0], cut)
        hi_box[axis] = (cut, self.box[axis][1])
        self.axis, self.cut = axis, cut
        self.low, self.high = _Node(tuple(lo_box)), _Node(tuple(hi_box))  # type: ignore[arg-type]

    def leaves(self) -> List["_Node"]:
        if self.low is None or self.high is None:
            return [self]
        return self.low.leaves() + self.high.leaves()


def _grow(box: Box, shape: Sequence[int], apron: int) -> Box:
    return tuple((max(0, lo - apron), min(int(n), hi + apron)) for (lo, hi), n in zip(box, shape))  # type: ignore[return-value]


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return "this process"


def _read_box(layer: Chunked, box: Box, n: int) -> np.ndarray:
    try:
        return layer.read(box)
    except Exception as exc:  # any store or network failure, named with where it happened
        raise VoxrayError(f"worker {_worker_name()}: brick group {n} (voxels z {box[0][0]}:{box[0][1]}, "
                          f"y {box[1][0]}:{box[1][1]}, x {box[2][0]}:{box[2][1]}) of {layer.path}: cannot read it "
                          f"({type(exc).__name__}: {exc})") from None


def _group_range(layers: Sequence[Chunked], box: Box, n: int) -> List[Tuple[float, float]]:
    """Per layer, the (min, max) of the group's own voxels."""
    out = []
    for layer in layers:
        voxels = _read_box(layer, box, n)
        out.append((float(voxels.min()), float(voxels.max())))
    return out


def _box_range(layers: Sequence[Chunked], box: Box, n: int, frame: str,
               apron: int = APRON) -> Tuple[List[Tuple[float, float]], float]:
    """Per layer, the (min, max) of the group's own voxels, and the seconds its reads took. Every
    layer's box is read with its apron and kept on this worker for the frame's partial (one read
    per layer and frame)."""
    t0 = time.perf_counter()
    for key in [k for k in _BOXES if k[0] != frame]:
        del _BOXES[key]
    grown = _grow(box, layers[0].shape, apron)
    arrays = [_read_box(layer, grown, n) for layer in layers]
    _BOXES[(frame, n)] = arrays
    own = tuple(slice(lo - g0, hi - g0) for (lo, hi), (g0, _) in zip(box, grown))
    return [(float(a[own].min()), float(a[own].max())) for a in arrays], time.perf_counter() - t0


def _full_array(layer: Chunked, box: Box, grown: Box, n: int, value_range: Tuple[float, float]) -> np.ndarray:
    """The layer's full-shape array holding the group's bricks and apron, and the whole volume's
    value range (two voxels outside them, which no owned sample reads)."""
    lo, hi = value_range
    dtype = layer.dtype
    # np.zeros maps untouched pages to the kernel's zero page: the full shape costs only what is
    # written. A fill that is not 0 would touch every page, so 0 is used whenever it lies in range.
    fill = 0 if lo <= 0 <= hi else lo
    arr = np.zeros(layer.shape, dtype) if fill == 0 else np.full(layer.shape, fill, dtype)
    arr[tuple(slice(a, b) for a, b in grown)] = _read_box(layer, grown, n)
    outside = [(axis, 0 if grown[axis][0] > 0 else layer.shape[axis] - 1)
               for axis in range(3) if grown[axis][0] > 0 or grown[axis][1] < layer.shape[axis]]
    if outside:
        axis, plane = outside[0]
        first, second = [0, 0, 0], [0, 0, 0]
        first[axis] = second[axis] = plane
        other = (axis + 1) % 3
        second[other] = 1
        arr[tuple(first)] = dtype.type(lo)
        arr[tuple(second)] = dtype.type(hi)
    return arr


def _render_group(layers: Sequence[Chunked], box: Box, n: int, ranges: Sequence[Tuple[float, float]], camera: Tuple,
                  size: Tuple[int, int], options: Dict[str, Any]) -> Dict[str, Any]:
    """A group's partial image: premultiplied RGBA of the samples whose nearest voxel it owns."""
    import voxray

    t0 = time.perf_counter()
    grown = _grow(box, layers[0].shape, APRON)
    arrays = [_full_array(layer, box, grown, n, r) for layer, r in zip(layers, ranges)]
    owner = np.zeros(layers[0].shape, np.uint8)
    owner[tuple(slice(a, b) for a, b in box)] = 1
    t1 = time.perf_counter()
    first = layers[0]
    mask_layer = voxray.Layer(voxray.Volume(owner, spacing=first.spacing, origin=first.origin), cmap="gray",
                              visible=False)
    drawn = [voxray.Layer(voxray.Volume(a, spacing=layer.spacing, origin=layer.origin),
                          mask=voxray.Mask(mask_layer, show=[1]), **layer.drawing) for a, layer in zip(arrays, layers)]
    position, focal, up, angle, parallel, scale = camera
    cam = voxray.Camera(position=position, focal_point=focal, view_up=up, view_angle=angle,
                        parallel_projection=parallel, parallel_scale=scale)
    img = voxray.render(drawn + [mask_layer], camera=cam, size=size, background=None, **options)
    t2 = time.perf_counter()
    return {"image": np.asarray(img.premultiplied, np.float32), "read_s": t1 - t0, "render_s": t2 - t1, "combine_s": 0.0,
            "groups": 1}


def _render_box(layers: Sequence[Chunked], box: Box, n: int, value_ranges: Sequence[Tuple[float, float]],
                camera: Tuple, size: Tuple[int, int], options: Dict[str, Any], frame: str,
                apron: int = APRON) -> Dict[str, Any]:
    """A group's partial image from its own voxels and apron only: the core's partial render of
    the box (the scene's sample grid, the samples in the box's half-open region), every layer
    (masks and the label fields they read included) cut to the same box."""
    import voxray

    from ._engine import render_partial

    t0 = time.perf_counter()
    first = layers[0]
    grown = _grow(box, first.shape, apron)
    arrays = _BOXES.pop((frame, n), None)
    if arrays is None:  # rendered on another worker than its range pass (one was lost, say)
        arrays = [_read_box(layer, grown, n) for layer in layers]
    t1 = time.perf_counter()
    parts = []
    for layer, voxels, value_range in zip(layers, arrays, value_ranges):
        drawing = dict(layer.drawing)
        if drawing.get("range") is None and drawing.get("cmap") is not None:
            # A colour map spans the whole volume's values, not the box's.
            drawing["range"] = value_range
        # The box's array carries the whole volume's placement; `offset` says where it sits. A
        # mask names its label layer by index (render_on_cluster), which the box's list keeps.
        parts.append(voxray.Layer(voxray.Volume(voxels, spacing=layer.spacing, origin=layer.origin), **drawing))
    position, focal, up, angle, parallel, scale = camera
    cam = voxray.Camera(position=position, focal_point=focal, view_up=up, view_angle=angle,
                        parallel_projection=parallel, parallel_scale=scale)
    rgba, extreme = render_partial(parts, full_shape=first.shape, offset=[lo for lo, _ in grown], owned=box,
                                   value_ranges=value_ranges, camera=cam, size=size, **options)
    t2 = time.perf_counter()
    return {"image": rgba, "extreme": extreme, "read_s": t1 - t0, "render_s": t2 - t1, "combine_s": 0.0, "groups": 1}


def _luminance(p: np.ndarray) -> np.ndarray:
    return 0.2126 * p[..., 0] + 0.7152 * p[..., 1] + 0.0722 * p[..., 2]


def _combine(front: Dict[str, Any], back: Dict[str, Any], mode: str) -> Dict[str, Any]:
    """Two partials into one: ``front`` is nearer the camera."""
    t0 = time.perf_counter()
    f, b = front["image"], back["image"]
    extreme = None
    if mode == "over":
        out = f + (1.0 - f[..., 3:4]) * b
    elif mode == "sum":
        # Additive pixels are grey min(sum, 1) with alpha 1 on every ray that meets the volume;
        # the terms are never negative, so clamping the partial sums first changes nothing.
        out = np.concatenate([np.minimum(f[..., :3] + b[..., :3], 1.0), np.maximum(f[..., 3:], b[..., 3:])], axis=-1)
    elif front.get("extreme") is not None and back.get("extreme") is not None:
        # Partials of the core's box render: the pixel of the larger (smaller) extreme scalar,
        # which is the single-process pixel bit for bit (±inf where a box drew nothing).
        ef, eb = front["extreme"], back["extreme"]
        take_back = (eb > ef) if mode == "max" else (eb < ef)
        out = np.where(take_back[..., None], b, f)
        extreme = np.where(take_back, eb, ef)
    else:
        lf, lb = _luminance(f), _luminance(b)
        empty_f, empty_b = f[..., 3] <= 0, b[..., 3] <= 0
        take_back = (lb > lf) if mode == "max" else (lb < lf)
        take_back = (take_back & ~empty_b) | (empty_f & ~empty_b)
        out = np.where(take_back[..., None], b, f)
    out = out.astype(np.float32)
    return {"image": out, "extreme": extreme, "read_s": front["read_s"] + back["read_s"],
            "render_s": front["render_s"] + back["render_s"],
            "combine_s": front["combine_s"] + back["combine_s"] + time.perf_counter() - t0,
            "groups": front["groups"] + back["groups"]}


_MODES = {"composite": "over", "iso": "over", "mip": "max", "minip": "min", "additive": "sum"}


def _check_mask(mask: Any, n: int, count: int) -> None:
    """A distributed layer's mask names its label layer by index in the list (what travels to the
    workers, where each box's layers keep the list's order)."""
    from .layer import Mask

    if not isinstance(mask, Mask) or isinstance(mask.source, bool) or not isinstance(mask.source, int):
        raise VoxrayError(f"layer {n}: a distributed layer's mask is voxray.Mask(index, show=... or hide=...), the "
                          "index of its label layer in the list (a Scene's masks are translated so)")
    if not 0 <= mask.source < count or mask.source == n:
        raise VoxrayError(f"layer {n}: its mask refers to layer {mask.source}; the scene has {count} layers "
                          "(and a layer cannot mask itself)")


def scene_layers(scene: Any, *, level: Optional[Callable[[Any], int]] = None) -> List[Chunked]:
    """A :class:`voxray.Scene`'s layers as distributed layers: each must be a Zarr/OME-Zarr store
    (a scene file's store path, or a layer of ``voxray.open(...).proxy()``), drawn at its pinned
    level (else the finest; ``level``, a function of the layer's Multiscale, picks another), masks
    kept, and the hidden layers a mask reads (a mask names its label layer by its index in the
    list returned); other hidden layers are left out, so that no worker reads their boxes.

    Examples
    --------
    >>> import dask.array as da, voxray
    >>> from voxray.distributed import scene_layers
    >>> seg = voxray.Layer(voxray.open(da.ones((8, 8, 8), dtype="uint8", chunks=4)).proxy(), visible=False)
    >>> ct = voxray.Layer(voxray.open(da.ones((8, 8, 8), dtype="float32", chunks=4)).proxy(), cmap="gray",
    ...                   mask=voxray.Mask(seg, hide=[1]))
    >>> [(layer.drawing.get("visible", True), layer.drawing["mask"].source if "mask" in layer.drawing else None)
    ...  for layer in scene_layers(voxray.Scene([ct, seg]))]
    [(True, 1), (False, None)]
    """
    from .layer import DRAWING_KEYWORDS, Mask

    defaults = {k.name: k.default for k in DRAWING_KEYWORDS}
    masks = {n: layer.mask._resolve(scene.layers, n) for n, layer in enumerate(scene.layers) if layer.mask is not None}
    read = {index for index, _, _ in masks.values()}
    # Each kept layer's index in the list returned (what the masks name).
    kept = {n: i for i, n in enumerate(n for n, layer in enumerate(scene.layers) if layer.visible or n in read)}
    out = []
    for n, layer in enumerate(scene.layers):
        source = layer._frame_source
        if source is None:
            raise VoxrayError(f"scene layer {n} ({layer.name or 'unnamed'}) is not a Zarr/OME-Zarr store: a cluster "
                              "renders stores, whose bricks its workers read themselves (voxray convert FILE -o OUT.ome.zarr)")
        ms, drawing, options = source
        for key in ("transform", "clip_planes"):
            if options.get(key) not in (None, (), []):
                raise VoxrayError(f"scene layer {n} ({layer.name or 'unnamed'}): a distributed render takes no "
                                  f"per-layer {key} (one grid is partitioned; give the scene's clip planes)")
        if n not in kept:
            continue
        # The keywords given (a layer fills in every default).
        drawing = {k: v for k, v in drawing.items() if k not in defaults or v is not defaults[k]}
        if not layer.visible:
            drawing["visible"] = False
        if n in masks:
            index, ids, show_inside = masks[n]
            drawing["mask"] = Mask(kept[index], show=ids) if show_inside else Mask(kept[index], hide=ids)
        out.append(Chunked(ms, level=level(ms) if level is not None else None, **drawing))
    return out


def render_on_cluster(
    volume: Any,
    client: Any,
    *,
    groups: Optional[int] = None,
    camera: Any = None,
    azimuth: float = 0.0,
    elevation: float = 0.0,
    roll: float = 0.0,
    zoom: float = 1.0,
    dolly: float = 1.0,
    parallel: bool = False,
    size: Optional[Tuple[int, int]] = None,
    background: Optional[Sequence[float]] = (0.0, 0.0, 0.0),
    threads: Optional[int] = 1,
    stats: bool = False,
    **options: Any,
) -> Any:
    """Renders one chunked volume (or several on its grid) across a Dask cluster, sort-last.

    What :func:`voxray.render` does with ``cluster=client``; see the module's notes for what
    the image shares with the single-process render and what does not work.

    Parameters
    ----------
    volume : Chunked, Multiscale, store path, Dask array, or a list of them
        The layers; all on the first one's grid (shape, spacing, origin). Anything but a
        :class:`Chunked` is drawn with the keywords in ``options``.
    client : distributed.Client
        The cluster's client.
    groups : int, optional
        Brick groups (leaves of the k-d tree; default two per worker).
    camera, azimuth, elevation, roll, zoom, dolly, parallel, size, background
        As for :func:`voxray.render`.
    threads : int, optional
        Threads per partial render (default 1: one per Dask worker thread).
    stats : bool
        Also return a dict of seconds: ``read`` and ``render`` (summed over groups; ``range_read``:
        the part of ``read`` done in the range pass, which keeps the boxes for the partials), ``combine``
        (summed over the tree), ``range_pass`` and ``total`` (wall clock on the client, the first
        pass and the whole frame), and ``groups``.
    **options
        Drawing keywords of non-Chunked layers, and ``sample_distance``, ``clip_planes``,
        ``world_crop``, ``preview``, ``empty_space_skipping``, ``simd``, ``overlap``.

    Returns
    -------
    Image, or (Image, dict) with ``stats=True``
    """
    from ._engine import _size
    from .camera import Camera
    from .image import Image

    t_start = time.perf_counter()
    passthrough = {k: options.pop(k) for k in list(options) if k in (
        "sample_distance", "clip_planes", "world_crop", "preview", "empty_space_skipping", "simd", "overlap")}
    for key in ("backend", "cancel", "cluster"):
        if key in options:
            value = options.pop(key)
            if key == "backend" and value not in ("auto", "cpu"):
                raise VoxrayError(f"backend={value!r}: a distributed render's partials render on the CPU engine")
            if key == "cancel" and value is not None:
                raise VoxrayError("cancel= does not reach a distributed render; cancel its Dask futures instead")
    from .scene import Scene

    if isinstance(volume, Scene):
        # The scene's own view and options, where the call gives none.
        scene = volume
        camera = camera if camera is not None else scene.camera
        view = scene.view
        azimuth, elevation, roll = view["azimuth"] + azimuth, view["elevation"] + elevation, view["roll"] + roll
        zoom, dolly, parallel = view["zoom"] * zoom, view["dolly"] * dolly, parallel or view["parallel"]
        size = scene.size if size is None else size
        for key, value in (("sample_distance", scene.sample_distance), ("clip_planes", scene.clip_planes),
                           ("world_crop", scene.world_crop), ("overlap", scene.overlap)):
            if passthrough.get(key) in (None, (), [], "mix"):
                passthrough[key] = value
        volume = scene_layers(scene)
    items = list(volume) if isinstance(volume, (list, tuple)) else [volume]
    if not items:
        raise VoxrayError("render needs at least one volume; got an empty list")
    layers = [item if isinstance(item, Chunked) else Chunked(item, **options) for item in items]
    first = layers[0]
    for n, layer in enumerate(layers[1:], 1):
        if (layer.shape, layer.spacing, layer.origin) != (first.shape, first.spacing, first.origin):
            raise VoxrayError(f"layer {n} ({layer.where}, shape {layer.shape}) is not on layer 0's grid "
                              f"({first.where}, shape {first.shape}); a distributed render partitions one grid "
                              "(a box is a range of one grid's voxels, read with the same apron for every layer)")
    modes, visible_blends, masked = set(), [], False
    for n, layer in enumerate(layers):
        mask = layer.drawing.get("mask")
        if mask is not None:
            _check_mask(mask, n, len(layers))
            masked = True
        if layer.drawing.get("visible", True) is False:
            continue
        blend = layer.drawing.get("blend") or "composite"
        if blend not in _MODES:
            raise VoxrayError(f"blend={blend!r} has no sort-last compositing here (a partial mean lacks its sample "
                              f"count); use one of {', '.join(_MODES)}")
        modes.add(_MODES[blend])
        visible_blends.append(blend)
    if not visible_blends:
        raise VoxrayError(f"all {len(layers)} layers are hidden; nothing to draw")
    if len(modes) > 1:
        raise VoxrayError("a distributed scene is either depth-composited or one projection mode")
    mode = modes.pop()
    # The box path (the core's partial scene render: every layer's box and apron only) draws all
    # but MIP/MinIP of several visible layers; those take the full-shape path, whose one mask per
    # layer is the group's ownership.
    full_shape_only = mode in ("max", "min") and len(visible_blends) > 1
    if full_shape_only and masked:
        raise VoxrayError("this distributed scene cannot take masks: MIP/MinIP of several visible layers render on "
                          "the full-shape path (the scene picks among the layers' own extreme pixels by luminance, "
                          "and a box's partial carries one extreme per pixel), where each layer's one mask is its "
                          "brick group's ownership")
    apron = APRON
    if "iso" in visible_blends:
        # An isosurface box reads the sample after its last one: one step's voxels more than the
        # cells and gradients need (the core's render::partial::apron_for).
        step = passthrough.get("sample_distance") or min(first.spacing)
        apron = max(APRON, 2 + math.ceil(step * passthrough.get("preview", 1) / min(first.spacing) - 1e-9))
    width, height = _size((512, 512) if size is None else size)
    if camera is None:
        camera = Camera.looking_at(first.bounds, aspect=width / height, azimuth=azimuth, elevation=elevation, roll=roll,
                                   zoom=zoom, dolly=dolly, parallel=parallel)
    else:
        camera = camera.copy().orbit(azimuth=azimuth, elevation=elevation, roll=roll, zoom=zoom, dolly=dolly)
    cam = (tuple(camera.position), tuple(camera.focal_point), tuple(camera.view_up), float(camera.view_angle),
           bool(camera.parallel_projection), float(camera.parallel_scale))
    if groups is None:
        groups = 2 * max(1, len(client.scheduler_info().get("workers", {})))
    tree = partition(first.shape, first.chunks, groups)
    leaves = tree.leaves()
    render_opts = dict(passthrough, threads=threads, backend="cpu")

    # Pass 1: the whole volume's value range per layer (a few numbers per group reach the client).
    # The box path: the pass reads each layer's box with its apron and keeps them on its worker,
    # where the group's partial is then asked to render (any other worker reads the boxes again).
    boxed = not full_shape_only
    frame = uuid.uuid4().hex
    known = [layer.value_range for layer in layers]
    if boxed and all(r is not None for r in known):
        # The store gave the range (its bricks' ranges): no first pass, and each group's task
        # reads its box, renders it and lets it go, so a worker holds one box at a time, however
        # large the volume (its share of it is never held at once).
        per_group, range_reads, homes = [list(known)], 0.0, [[] for _ in leaves]
    elif boxed:
        from distributed import wait as distributed_wait

        range_futures = [client.submit(_box_range, layers, leaf.box, n, frame, apron, pure=False)
                         for n, leaf in enumerate(leaves)]
        # Every read ends first, then the first group's error in order is raised: an apron reads
        # its neighbours' bricks too, and a bad brick is named by its own group where it can be.
        distributed_wait(range_futures)
        gathered = [f.result() for f in range_futures]
        per_group = [g for g, _ in gathered]
        range_reads = sum(r for _, r in gathered)
        where = client.who_has(range_futures)
        homes = [list(where.get(f.key, ())) for f in range_futures]
    else:
        per_group = client.gather([client.submit(_group_range, layers, leaf.box, n, pure=False)
                                   for n, leaf in enumerate(leaves)])
        range_reads, homes = 0.0, [[] for _ in leaves]
    t_ranges = time.perf_counter() - t_start
    ranges = [(min(g[i][0] for g in per_group), max(g[i][1] for g in per_group)) for i in range(len(layers))]

    # Pass 2: partials, composited up the tree on the workers.
    numbers = {id(leaf): n for n, leaf in enumerate(leaves)}
    eye = np.asarray(camera.position, float)
    look = np.asarray(camera.focal_point, float) - eye

    # The box path: the core renders each box from its layers' own voxels (the whole ray's samples
    # in the box's half-open region, voxel `cut` the first of the high child's). MIP/MinIP of
    # several visible layers take the full-shape arrays and the ownership mask (module notes).
    preview = passthrough.get("preview", 1)
    box_opts = dict(passthrough, threads=threads)

    def submit(node: _Node) -> Any:
        if node.low is None or node.high is None:
            if boxed:
                n = numbers[id(node)]
                # Where the range pass left the box, if it did (any worker will do).
                placed = dict(workers=homes[n], allow_other_workers=True) if homes[n] else {}
                return client.submit(_render_box, layers, node.box, n, ranges, cam, (width, height), box_opts, frame,
                                     apron, pure=False, **placed)
            return client.submit(_render_group, layers, node.box, numbers[id(node)], ranges, cam, (width, height),
                                 render_opts, pure=False)
        axis_xyz = 2 - node.axis  # the box's (z, y, x) axis as a world axis
        # The ownership border: at the high child's first voxel (boxes), or half a voxel below it
        # (the nearest-voxel mask).
        plane = first.origin[axis_xyz] + (node.cut - (0.0 if boxed else 0.5)) * first.spacing[axis_xyz]
        if camera.parallel_projection:
            low_in_front = look[axis_xyz] > 0
        else:
            low_in_front = eye[axis_xyz] < plane
        low, high = submit(node.low), submit(node.high)
        front, back = (low, high) if low_in_front else (high, low)
        return client.submit(_combine, front, back, mode, pure=False)

    result = submit(tree).result()
    image = result["image"]
    if boxed and preview != 1:
        from ._engine import _upsample

        image = _upsample(image, width, height)
    img = Image(image, background=background)
    if not stats:
        return img
    return img, {"read": result["read_s"] + range_reads, "range_read": range_reads, "render": result["render_s"],
                 "combine": result["combine_s"],
                 "range_pass": t_ranges, "total": time.perf_counter() - t_start, "groups": result["groups"]}

