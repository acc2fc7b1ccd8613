"""Writing OME-Zarr pyramids: :func:`convert` (``voxray convert``) from any volume voxray reads.

Level ``l + 1`` halves level ``l`` on every axis (an odd axis is padded by repeating its last
voxel): data by the mean of each 2x2x2 block, rounded to the nearest value of the type, labels
by its most frequent id (the smallest among ties), never by averaging ids. The pyramid is written
level by level, one output chunk at a time, each coarser level read back from the finer one just
written, so memory holds a few chunks, not the volume. The store is written into a hidden
temporary folder beside the target and renamed onto the target's name at the end: a failed or
interrupted conversion leaves nothing under that name.
"""

from __future__ import annotations

import itertools
import os
import secrets
import shutil
import warnings
from pathlib import Path
from typing import Any, Callable, List, Optional, Tuple, Union

import numpy as np

from ._numbers import exact_int
from .errors import VoxrayError

__all__ = ["convert", "downsample_mean", "downsample_mode"]

PathLike = Union[str, "os.PathLike[str]"]


def _pad_even(block: np.ndarray) -> np.ndarray:
    """``block`` with each odd axis extended by its last slice (edge padding)."""
    pad = [(0, n % 2) for n in block.shape]
    return np.pad(block, pad, mode="edge") if any(p for _, p in pad) else block


def _cells(block: np.ndarray) -> np.ndarray:
    """The 2x2x2 cells of an even-shaped block as a trailing axis of 8: shape (z/2, y/2, x/2, 8)."""
    z, y, x = (n // 2 for n in block.shape)
    return block.reshape(z, 2, y, 2, x, 2).transpose(0, 2, 4, 1, 3, 5).reshape(z, y, x, 8)


def downsample_mean(block: np.ndarray) -> np.ndarray:
    """Halves a (z, y, x) block by the mean of each 2x2x2 cell; integers round to nearest.

    Examples
    --------
    >>> downsample_mean(np.arange(8, dtype=np.uint8).reshape(2, 2, 2))
    array([[[4]]], dtype=uint8)
    """
    mean = _cells(_pad_even(block)).mean(axis=-1, dtype=np.float64)
    if block.dtype.kind in "iu":
        info = np.iinfo(block.dtype)
        return np.clip(np.rint(mean), info.min, info.max).astype(block.dtype)
    return mean.astype(block.dtype)


def downsample_mode(block: np.ndarray) -> np.ndarray:
    """Halves a (z, y, x) label block by the most frequent id of each 2x2x2 cell (the smallest
    id among ties).

    Examples
    --------
    >>> downsample_mode(np.array([7, 7, 3, 3, 3, 9, 9, 9], np.uint8).reshape(2, 2, 2))
    array([[[3]]], dtype=uint8)
    """
    cells = np.sort(_cells(_pad_even(block)), axis=-1)
    counts = (cells[..., :, None] == cells[..., None, :]).sum(axis=-1)
    # The first maximum of the sorted values is the smallest id among the most frequent ones.
    return np.take_along_axis(cells, counts.argmax(axis=-1)[..., None], axis=-1)[..., 0]


def _source_array(source: Any) -> Tuple[Any, Tuple[float, float, float], Tuple[float, float, float], np.ndarray, str]:
    """(3-D array read on demand, spacing, origin, direction, name) of anything voxray reads."""
    from .multiscale import Multiscale, is_zarr
    from .multiscale import open as open_lazy
    from .volume import Volume, read

    if isinstance(source, (str, os.PathLike)) and is_zarr(source):
        source = open_lazy(source)
    elif isinstance(source, (str, os.PathLike)):
        source = read(source)  # a detached raw file is memory-mapped, not read
    if isinstance(source, Multiscale):
        if len(source.channels) > 1:
            raise VoxrayError(f"{source.source} has {len(source.channels)} channels; convert one "
                              "(voxray.open(path, channel=...)): voxray convert writes 3-D volumes")
        lv = source.levels[source.level or 0]
        return source.array(lv.index), lv.spacing, lv.origin, np.eye(3), source.name
    if isinstance(source, Volume):
        if source.is_rescaled:
            raise VoxrayError(f"{source._describe()} is rescaled (slope {source.rescale[0]:g}); OME-Zarr has no "
                              "rescale: convert Volume(vol.array, ...) to store its values")
        return source.stored_array, source.spacing, source.origin, source.direction, os.path.basename(source.name or "volume")
    raise VoxrayError(f"convert takes a path, a voxray.Volume or a voxray.open(...) volume; got {type(source).__name__}")


def _level_count(shape: Tuple[int, int, int], chunks: int, levels: Optional[int]) -> int:
    if levels is None:
        n, size = 1, max(shape)
        while size > chunks:  # until one chunk holds the coarsest level along its longest axis
            size = -(-size // 2)
            n += 1
        return n
    n = exact_int(levels)
    if n is None or not 1 <= n <= 32:
        raise VoxrayError(f"levels={levels!r} must be a whole number from 1 to 32")
    return n


def _blocks(shape: Tuple[int, ...], chunks: Tuple[int, ...]) -> List[Tuple[slice, ...]]:
    ranges = [range(0, n, c) for n, c in zip(shape, chunks)]
    return [tuple(slice(s, min(s + c, n)) for s, c, n in zip(start, chunks, shape)) for start in itertools.product(*ranges)]


def convert(
    source: Any,
    target: PathLike,
    *,
    chunks: int = 128,
    levels: Optional[int] = None,
    labels: bool = False,
    overwrite: bool = False,
    progress: Optional[Callable[[int, int], None]] = None,
) -> Path:
    """Writes a volume as an OME-Zarr (NGFF 0.4, Zarr v2) pyramid.

    Parameters
    ----------
    source : str, os.PathLike, Volume or Multiscale
        Anything :func:`voxray.read` or :func:`voxray.open` reads (one channel, one time point).
    target : str or os.PathLike
        The store to write (a folder, by convention named ``*.ome.zarr``).
    chunks : int
        The chunk side of every level (cubes of ``chunks``\\ :sup:`3` voxels).
    levels : int, optional
        How many levels; default until the coarsest fits one chunk along its longest axis.
    labels : bool
        A label volume: levels by the most frequent id of each 2x2x2 cell (and written with
        ``image-label`` metadata); otherwise by the mean.
    overwrite : bool
        Replace an existing store at ``target`` (only once the new one is complete).
    progress : callable(done, total), optional
        Called after each chunk written, with the chunk counts over all levels.

    Returns
    -------
    pathlib.Path
        ``target``.

    Examples
    --------
    >>> import numpy as np, os, tempfile, voxray
    >>> from voxray.convert import convert
    >>> vol = voxray.Volume(np.arange(1000, dtype=np.uint16).reshape(10, 10, 10), spacing=(1, 1, 2))
    >>> out = convert(vol, os.path.join(tempfile.mkdtemp(), "v.ome.zarr"), chunks=4)
    >>> [lv.shape for lv in voxray.open(out).levels]
    [(10, 10, 10), (5, 5, 5), (3, 3, 3)]
    """
    import zarr

    array, spacing, origin, direction, name = _source_array(source)
    if not np.allclose(direction, np.eye(3)):
        raise VoxrayError(f"{name} has a direction other than the identity ({np.asarray(direction).tolist()}); "
                          "OME-Zarr 0.4 places voxels by scale and translation only")
    side = exact_int(chunks)
    if side is None or not 1 <= side <= 4096:
        raise VoxrayError(f"chunks={chunks!r} must be a whole number of voxels from 1 to 4096")
    shape0 = tuple(int(n) for n in array.shape)
    nlevels = _level_count(shape0, side, levels)  # type: ignore[arg-type]
    shapes = [shape0]
    for _ in range(nlevels - 1):
        shapes.append(tuple(-(-n // 2) for n in shapes[-1]))
    grid = (side, side, side)
    total = sum(len(_blocks(s, tuple(min(c, n) for c, n in zip(grid, s)))) for s in shapes)

    path = Path(os.fspath(target))
    if not path.parent.is_dir():
        raise VoxrayError(f"{path}: the folder {path.parent} does not exist")
    if path.exists() and not overwrite:
        raise VoxrayError(f"{path} exists; remove it first or convert with overwrite=True (--overwrite)")
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    done = 0
    reduce = downsample_mode if labels else downsample_mean
    try:
        root = zarr.open_group(str(tmp), mode="w-", zarr_format=2)
        written: List[Any] = []
        ranges: List[np.ndarray] = []
        for lv, shape in enumerate(shapes):
            lv_chunks = tuple(min(c, n) for c, n in zip(grid, shape))
            out = root.create_array(str(lv), shape=shape, chunks=lv_chunks, dtype=np.dtype(array.dtype),
                                    fill_value=0, chunk_key_encoding={"name": "v2", "separator": "/"})
            lv_ranges = np.empty(tuple(-(-n // c) for n, c in zip(shape, lv_chunks)) + (2,), dtype=np.float64)
            for where in _blocks(shape, lv_chunks):
                if lv == 0:
                    block = np.asarray(array[where])
                else:
                    finer = written[-1]
                    src = tuple(slice(2 * s.start, min(2 * s.stop, n)) for s, n in zip(where, finer.shape))
                    block = reduce(np.asarray(finer[src]))
                out[where] = block
                lv_ranges[tuple(s.start // c for s, c in zip(where, lv_chunks))] = _value_range(block)
                done += 1
                if progress is not None:
                    progress(done, total)
            written.append(out)
            ranges.append(lv_ranges)
        _write_metadata(root, shapes, spacing, origin, name, labels)
        _write_brick_ranges(root, ranges)
        if path.exists():  # overwrite: the old store goes only now that the new one is whole
            old = path.with_name(f".{path.name}.{secrets.token_hex(4)}.old")
            os.replace(path, old)
            os.replace(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return path


def _value_range(block: np.ndarray) -> Tuple[float, float]:
    """(min, max) of a block; NaN for both where a value is not finite (no bound then)."""
    lo, hi = float(block.min()), float(block.max())
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return (np.nan, np.nan)
    return (lo, hi)


def _write_brick_ranges(root: Any, ranges: List[np.ndarray]) -> None:
    """Each level's chunk (min, max) as a small array ``voxray/brick_ranges/<level>`` (bricks
    along z, y, x, 2), named by the group attribute ``voxray.brick_ranges`` (level path -> array
    path): a frame then leaves unread the bricks its colouring shows nothing of. An array, not
    the attribute itself, because a large level has millions of bricks."""
    group = root.create_group("voxray").create_group("brick_ranges")
    table = {}
    for lv, r in enumerate(ranges):
        arr = group.create_array(str(lv), shape=r.shape, chunks=r.shape, dtype=np.float64, fill_value=np.nan)
        arr[...] = r
        table[str(lv)] = f"voxray/brick_ranges/{lv}"
    root.attrs["voxray"] = {"version": 1, "brick_ranges": table}


def _write_metadata(root: Any, shapes: List[Tuple[int, ...]], spacing: Tuple[float, float, float],
                    origin: Tuple[float, float, float], name: str, labels: bool) -> None:
    """NGFF 0.4 multiscales (by ome-zarr's writer): level ``l``'s voxel is a 2^l cell of level 0,
    so its scale is ``2^l`` times level 0's and its first voxel's centre sits ``(2^l - 1) / 2``
    level-0 voxels in from level 0's."""
    from ome_zarr.format import FormatV04

    with warnings.catch_warnings():  # ome-zarr 0.18's writer module makes a deprecated Scaler on import
        warnings.simplefilter("ignore", DeprecationWarning)
        from ome_zarr.writer import write_multiscales_metadata

    s_zyx, o_zyx = spacing[::-1], origin[::-1]
    datasets = []
    for lv in range(len(shapes)):
        f = 2.0**lv
        datasets.append({"path": str(lv), "coordinateTransformations": [
            {"type": "scale", "scale": [s * f for s in s_zyx]},
            {"type": "translation", "translation": [o + s * (f - 1) / 2 for o, s in zip(o_zyx, s_zyx)]}]})
    axes = [{"name": a, "type": "space"} for a in "zyx"]
    write_multiscales_metadata(root, datasets, fmt=FormatV04(), axes=axes, name=name)
    if labels:
        # The image-label object marks the pyramid as labels (voxray draws it with a label table).
        root.attrs["image-label"] = {"version": "0.4", "colors": []}
