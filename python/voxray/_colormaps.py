"""Colour maps by name, without matplotlib for the ones voxray offers.

The tables of :data:`BUNDLED` ship with voxray (``colormaps.npz``, written from matplotlib by
``scripts/make_colormaps.py``, which states their licences) and are sampled with matplotlib's own
rule, so ``cmap="viridis"`` gives the same colours whether matplotlib is installed or not. Any other
name is looked up in matplotlib when it is installed (``pip install matplotlib``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict

import numpy as np

from .errors import VoxrayError

__all__ = ["BUNDLED", "table", "sample"]

#: The colour maps bundled with voxray (the viewer's colour-map menu, in its order). ``NAME_r``, the
#: reversed map, works for each of them too.
BUNDLED = ("gray", "bone", "viridis", "magma", "inferno", "plasma", "cividis", "turbo", "hot", "copper",
           "coolwarm", "RdBu_r", "jet", "Greens", "Reds", "Blues")

_TABLES_FILE = Path(__file__).with_name("colormaps.npz")
_TABLES: Dict[str, np.ndarray] = {}


def _bundled(name: str) -> "np.ndarray | None":
    if not _TABLES:
        with np.load(_TABLES_FILE) as npz:
            _TABLES.update({key: npz[key] for key in BUNDLED})
    if name in _TABLES:
        return _TABLES[name]
    if name.endswith("_r") and name[:-2] in _TABLES:
        return _TABLES[name[:-2]][::-1]
    if name + "_r" in _TABLES:  # RdBu is bundled as RdBu_r
        return _TABLES[name + "_r"][::-1]
    return None


def table(name: str) -> np.ndarray:
    """The colour map's lookup table, shape ``(N, 3)`` float64 RGB in [0, 1] (``N`` is 256 when bundled).

    Raises :class:`VoxrayError` naming the map when neither voxray nor an installed matplotlib knows it.

    Examples
    --------
    >>> table("gray")[[0, -1]].tolist()
    [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]
    """
    if not isinstance(name, str):
        raise VoxrayError(f"cmap must be a colour-map name (a str); got {type(name).__name__}")
    lut = _bundled(name)
    if lut is not None:
        return lut
    try:
        import matplotlib
    except ImportError:
        raise VoxrayError(
            f"unknown colormap {name!r}: voxray bundles {', '.join(BUNDLED)} (and their _r reverses); "
            "install matplotlib for its other colormaps") from None
    try:
        cmap = matplotlib.colormaps[name]
    except KeyError:
        raise VoxrayError(f"unknown colormap {name!r}; see matplotlib.colormaps for names") from None
    return np.asarray(cmap(np.arange(cmap.N)), dtype=np.float64)[:, :3]


def sample(name: str, xs: np.ndarray) -> np.ndarray:
    """The colours at ``xs`` in [0, 1] (shape ``xs.shape + (3,)``), as matplotlib's ``Colormap.__call__``.

    Entry ``floor(x * N)`` of the table, with ``x = 1`` taking the last one (matplotlib's rule, so the
    bundled tables give matplotlib's colours exactly).

    Examples
    --------
    >>> sample("gray", np.array([0.0, 0.5, 1.0]))[:, 0].round(4).tolist()
    [0.0, 0.502, 1.0]
    """
    lut = table(name)
    n = lut.shape[0]
    index = np.clip(np.floor(np.asarray(xs, dtype=np.float64) * n), 0, n - 1).astype(np.intp)
    return lut[index]
