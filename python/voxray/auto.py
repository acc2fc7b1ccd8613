"""The picture with no options: an automatic transfer function from the volume's histogram.

One rule, used wherever a volume is drawn without colouring options: :func:`voxray.render` and
:class:`voxray.Layer` (so scene files and the viewer's default) and ``voxray render`` /
``voxray turntable`` with no ``--cmap``, ``--range``, ``--opacity``, ``--preset`` or ``--labels``.
See ``docs/defaults.md``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .errors import VoxrayError
from .transfer import ColorTF, OpacityTF

__all__ = ["AutoTransfer", "auto_transfer", "background_threshold"]

#: At most this many voxels are looked at (a regular subsample of larger volumes).
SAMPLE_VOXELS = 1 << 21
#: The top of the colour and opacity ramp: this percentile of the foreground's values, so that a
#: few bright voxels (metal in a CT, a vessel in an MRI) do not squeeze the rest into the dark.
TOP_PERCENTILE = 99.5
BINS = 256


class AutoTransfer(NamedTuple):
    """What :func:`auto_transfer` chose: the ramp's ends and the functions over them."""

    #: The background threshold: values at or below it are transparent.
    lo: float
    #: The foreground's :data:`TOP_PERCENTILE` percentile: full opacity and the top colour from here up.
    hi: float
    color: ColorTF
    opacity: OpacityTF


def _sample(volume: Any) -> np.ndarray:
    """The volume's values (after its rescale) on a regular subsample of at most ~SAMPLE_VOXELS voxels."""
    a = volume.stored_array
    step = max(1, int(np.ceil((a.size / SAMPLE_VOXELS) ** (1.0 / 3.0))))
    s = a[::step, ::step, ::step].reshape(-1).astype(np.float64)
    slope, intercept = volume.rescale
    return s * slope + intercept if (slope, intercept) != (1.0, 0.0) else s


def background_threshold(values: np.ndarray) -> float:
    """Otsu's threshold of ``values`` (a 256-bin histogram): the value that best splits them into
    a dark background (air around a head, the zeros around a brain) and the object.

    Examples
    --------
    >>> import numpy as np
    >>> v = np.concatenate([np.zeros(900), np.full(100, 80.0), np.full(50, 200.0)])
    >>> 0 < background_threshold(v) < 80
    True
    """
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    lo, hi = float(v.min()), float(v.max())
    if hi <= lo:
        return lo
    counts, edges = np.histogram(v, bins=BINS, range=(lo, hi))
    # Otsu's split depends on the bins' positions only up to an affine map: bin indices, not
    # value centres, so a range near the float64 limit cannot overflow.
    centres = np.arange(BINS, dtype=np.float64) + 0.5
    w0 = np.cumsum(counts).astype(np.float64)
    m0 = np.cumsum(counts * centres)
    total, mean = w0[-1], m0[-1]
    w1 = total - w0
    with np.errstate(divide="ignore", invalid="ignore"):
        between = (mean * w0 - total * m0) ** 2 / (w0 * w1)
    between[~np.isfinite(between)] = -1.0
    between = between[:-1]
    # Every split inside an empty gap between the populations scores the same: take the middle of
    # those, not the first (which would sit on the background's noisy upper tail).
    best = np.flatnonzero(between >= between.max() * (1 - 1e-12))
    k = int(best[len(best) // 2])  # the split after bin k: the background is bins 0..k
    return float(edges[k + 1])


def auto_transfer(volume: Any, *, cmap: str = "gray") -> AutoTransfer:
    """The automatic transfer function of ``volume``: transparent background, a ramp over the object.

    The background is what lies at or below Otsu's threshold of the histogram
    (:func:`background_threshold`): opacity 0 there, so air and padding are clear. From there
    the opacity rises linearly to 1 at the :data:`TOP_PERCENTILE` th percentile of the voxels
    above the threshold, and ``cmap`` spans the same range. A constant volume gets the range
    ``(v, v + 1)``. The histogram is taken on a regular subsample of at most
    :data:`SAMPLE_VOXELS` voxels, so a large volume costs no more than a small one.

    Parameters
    ----------
    volume : Volume
    cmap : str
        The colour map over the ramp.

    Returns
    -------
    AutoTransfer
        ``(lo, hi, color, opacity)``.

    Examples
    --------
    >>> import numpy as np, voxray
    >>> a = np.zeros((20, 20, 20), np.int16); a[5:15, 5:15, 5:15] = 100; a[8:12, 8:12, 8:12] = 400
    >>> auto = voxray.auto_transfer(voxray.Volume(a))
    >>> 0 < auto.lo < 100, auto.hi
    (True, 400.0)
    >>> float(auto.opacity(0)), float(auto.opacity(400))
    (0.0, 1.0)
    """
    from .volume import Volume

    if not isinstance(volume, Volume):
        raise VoxrayError(f"auto_transfer needs a voxray.Volume, got {type(volume).__name__}")
    values = _sample(volume)
    vmin, vmax = float(values.min()), float(values.max())
    lo, hi = volume.range
    if vmax <= vmin or hi <= lo:
        lo, hi = float(lo), float(lo) + 1.0
    else:
        lo = background_threshold(values)
        above = values[values > lo]
        hi = float(np.percentile(above, TOP_PERCENTILE)) if above.size else vmax
        if hi <= lo:
            hi = float(volume.range[1]) if volume.range[1] > lo else lo + 1.0
    color = ColorTF.from_cmap(cmap, (lo, hi))
    opacity = OpacityTF.ramp(lo, hi)
    return AutoTransfer(lo, hi, color, opacity)
