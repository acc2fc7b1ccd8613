"""Transfer functions with VTK semantics, and label tables.

A :class:`ColorTF` and an :class:`OpacityTF` are piecewise functions of the voxel value, exactly as
``vtkColorTransferFunction`` and ``vtkPiecewiseFunction`` define them: points ``(x, value)``,
optionally with VTK's ``midpoint`` and ``sharpness`` per point, linear in between by default,
clamped to the end values outside the points. Scalar opacity is *per opacity unit distance*
(``opacity_unit_distance`` in :func:`voxray.render`): a segment of length ``d`` gets
``1 - (1 - a) ** (d / unit)``.

A :class:`LabelTable` colours integer label ids (segmentations, atlases), each with its own colour,
opacity and visibility.
"""

from __future__ import annotations

import math
import os
from typing import Dict, Iterable, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from .errors import VoxrayError

__all__ = ["ColorTF", "OpacityTF", "LabelTable"]

RGB = Tuple[float, float, float]


def _check_points(kind: str, points: Sequence[Sequence[float]], nvalues: int) -> Tuple[Tuple[float, ...], ...]:
    """Normalises points to ``(x, *values, midpoint, sharpness)`` and checks their shape.

    Order, duplicates, NaN and value ranges are checked here, at construction, so a bad function
    fails where it is written rather than at the first render; the Rust core checks the same again
    because it is also a boundary (the native module can be called directly).
    """
    out = []
    for n, p in enumerate(points):
        try:
            p = tuple(float(v) for v in p)
        except (TypeError, ValueError) as exc:
            raise VoxrayError(f"{kind}: point {n} = {p!r} is not a sequence of numbers") from exc
        if len(p) == 1 + nvalues:
            p = p + (0.5, 0.0)
        if len(p) != 3 + nvalues:
            shape = "(x, r, g, b)" if nvalues == 3 else "(x, a)"
            raise VoxrayError(f"{kind}: point {n} = {p!r} must be {shape}, optionally followed by midpoint and sharpness")
        out.append(p)
    if not out:
        raise VoxrayError(f"{kind}: needs at least one point")
    for n in range(1, len(out)):
        if math.isnan(out[n][0]) or math.isnan(out[n - 1][0]):
            continue  # the core names NaN points
        if out[n][0] == out[n - 1][0]:
            raise VoxrayError(f"{kind}: points {n - 1} and {n} share x = {out[n][0]}; x values must be distinct")
        if out[n][0] < out[n - 1][0]:
            raise VoxrayError(
                f"{kind}: point {n} has x = {out[n][0]} after point {n - 1} with x = {out[n - 1][0]}; "
                "points must be in increasing x"
            )
    for n, p in enumerate(out):
        if any(not math.isfinite(v) for v in p):
            raise VoxrayError(f"{kind}: point {n} = {p[:1 + nvalues]} has a value that is NaN or infinite")
        if any(not 0.0 <= v <= 1.0 for v in p[1:1 + nvalues]):
            raise VoxrayError(f"{kind}: point {n} (x = {p[0]}) has values {p[1:1 + nvalues]}; values must lie in [0, 1]")
    return tuple(out)


def _check_range(range: Sequence[float]) -> Tuple[float, float]:
    try:
        lo, hi = (float(v) for v in range)
    except (TypeError, ValueError) as exc:
        raise VoxrayError(f"range {range!r} must be two numbers (lo, hi)") from exc
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise VoxrayError(f"range ({lo}, {hi}) must be finite with lo < hi")
    return lo, hi


class ColorTF:
    """A colour transfer function: RGB points over the voxel value (``vtkColorTransferFunction``).

    Parameters
    ----------
    points : sequence of (x, r, g, b) or (x, r, g, b, midpoint, sharpness)
        In increasing ``x``; ``r, g, b`` in [0, 1].

    Examples
    --------
    >>> ctf = ColorTF([(0, 0, 0, 0), (500, 1, 0.5, 0.3), (1150, 1, 1, 0.9)])
    >>> ctf.points[1][:4]
    (500.0, 1.0, 0.5, 0.3)
    """

    def __init__(self, points: Sequence[Sequence[float]]):
        self.points = _check_points("color", points, 3)

    @classmethod
    def from_cmap(cls, name: str, range: Sequence[float], *, n: int = 256) -> "ColorTF":
        """Samples a matplotlib colormap at ``n`` points spread over ``range``.

        Examples
        --------
        >>> ColorTF.from_cmap("viridis", (0, 255)).points[0][0]
        0.0
        """
        lo, hi = _check_range(range)
        import matplotlib

        try:
            cmap = matplotlib.colormaps[name]
        except KeyError:
            raise VoxrayError(f"unknown colormap {name!r}; see matplotlib.colormaps for names") from None
        xs = np.linspace(0.0, 1.0, n)
        rgba = cmap(xs)
        return cls([(lo + x * (hi - lo), *map(float, c[:3])) for x, c in zip(xs, rgba)])

    @classmethod
    def from_window_level(cls, window: float, level: float, *, cmap: str = "gray") -> "ColorTF":
        """The colormap stretched over ``[level - window/2, level + window/2]`` (radiology W/L).

        Examples
        --------
        >>> ColorTF.from_window_level(400, 40).points[0][0]
        -160.0
        """
        window, level = float(window), float(level)
        if not (math.isfinite(window) and window > 0 and math.isfinite(level)):
            raise VoxrayError(f"window {window} must be > 0 and level {level} finite")
        return cls.from_cmap(cmap, (level - window / 2, level + window / 2))

    def __call__(self, x: Union[float, np.ndarray]) -> np.ndarray:
        """Evaluates the function with linear segments (midpoint 0.5, sharpness 0 assumed)."""
        xs = np.array([p[0] for p in self.points])
        return np.stack([np.interp(x, xs, [p[c] for p in self.points]) for c in (1, 2, 3)], axis=-1)

    def __repr__(self) -> str:
        return f"ColorTF({len(self.points)} points over [{self.points[0][0]}, {self.points[-1][0]}])"


class OpacityTF:
    """A piecewise-linear opacity function of the voxel value (``vtkPiecewiseFunction``).

    Also used for gradient opacity, where ``x`` is the gradient magnitude in scalar units per mean
    voxel spacing (VTK's convention).

    Parameters
    ----------
    points : sequence of (x, a) or (x, a, midpoint, sharpness)
        In increasing ``x``; ``a`` in [0, 1].

    Examples
    --------
    >>> OpacityTF([(0, 0.0), (255, 0.3)]).points[1][:2]
    (255.0, 0.3)
    """

    def __init__(self, points: Sequence[Sequence[float]]):
        self.points = _check_points("opacity", points, 1)

    @classmethod
    def ramp(cls, lo: float, hi: float, *, lo_opacity: float = 0.0, hi_opacity: float = 1.0) -> "OpacityTF":
        """A linear ramp from ``lo_opacity`` at ``lo`` to ``hi_opacity`` at ``hi``.

        Examples
        --------
        >>> OpacityTF.ramp(0, 100, hi_opacity=0.2).points[-1][:2]
        (100.0, 0.2)
        """
        lo, hi = _check_range((lo, hi))
        return cls([(lo, lo_opacity), (hi, hi_opacity)])

    @classmethod
    def constant(cls, opacity: float) -> "OpacityTF":
        """The same opacity for every value."""
        return cls([(0.0, opacity)])

    @classmethod
    def from_window_level(cls, window: float, level: float, *, opacity: float = 1.0) -> "OpacityTF":
        """A ramp from 0 at ``level - window/2`` to ``opacity`` at ``level + window/2``."""
        window, level = float(window), float(level)
        if not (math.isfinite(window) and window > 0 and math.isfinite(level)):
            raise VoxrayError(f"window {window} must be > 0 and level {level} finite")
        return cls.ramp(level - window / 2, level + window / 2, hi_opacity=opacity)

    def __call__(self, x: Union[float, np.ndarray]) -> np.ndarray:
        """Evaluates the function with linear segments (midpoint 0.5, sharpness 0 assumed)."""
        return np.interp(x, [p[0] for p in self.points], [p[1] for p in self.points])

    def __repr__(self) -> str:
        return f"OpacityTF({len(self.points)} points over [{self.points[0][0]}, {self.points[-1][0]}])"


class LabelTable:
    """Colours, opacities and visibility for integer label ids (segmentations, atlases).

    Parameters
    ----------
    colors : mapping of int to (r, g, b)
        Colours in [0, 1] floats, or 0-255 integers when ``scale=255``.
    opacity : float
        Opacity of every label (per opacity unit distance, like scalar opacity), default 1.
    names : mapping of int to str, optional
        Label names (for ``show``/``hide`` by name, and for display).
    background : int or None
        This label is hidden (transparent), default 0. ``None`` keeps every label.
    missing : {"color", "hide"}
        Ids found in a volume but not in the table: ``"color"`` (default) draws them with a
        deterministic fallback colour (golden-angle hue) at ``opacity``; ``"hide"`` makes them
        transparent.
    scale : {1, 255}
        The scale of the colour values given.

    Examples
    --------
    >>> t = LabelTable({0: (0, 0, 0), 1: (255, 0, 0), 2: (0, 255, 0)}, opacity=0.25, scale=255)
    >>> t.rgba(1)
    (1.0, 0.0, 0.0, 0.25)
    >>> t.rgba(0)[3]
    0.0
    """

    def __init__(
        self,
        colors: Mapping[int, Sequence[float]],
        *,
        opacity: float = 1.0,
        names: Optional[Mapping[int, str]] = None,
        background: Optional[int] = 0,
        missing: str = "color",
        scale: float = 1.0,
    ):
        if missing not in ("color", "hide"):
            raise VoxrayError(f"missing={missing!r}; choose 'color' or 'hide'")
        opacity = float(opacity)
        if not 0.0 <= opacity <= 1.0:
            raise VoxrayError(f"label opacity {opacity} must lie in [0, 1]")
        self._colors: Dict[int, RGB] = {}
        for label, rgb in colors.items():
            label = int(label)
            c = tuple(float(v) / scale for v in rgb)
            if len(c) != 3 or any(not (0.0 <= v <= 1.0) for v in c):
                raise VoxrayError(f"label {label}: colour {tuple(rgb)} must be 3 values in [0, {scale:g}]")
            self._colors[label] = c  # type: ignore[assignment]
        self._opacity: Dict[int, float] = {label: opacity for label in self._colors}
        self._visible: Dict[int, bool] = {label: True for label in self._colors}
        self.names: Dict[int, str] = dict(names or {})
        self.default_opacity = opacity
        self.missing = missing
        if background is not None:
            self._colors.setdefault(int(background), (0.0, 0.0, 0.0))
            self._opacity[int(background)] = 0.0
            self._visible[int(background)] = False

    @classmethod
    def from_colorfile(cls, path: Union[str, "os.PathLike[str]"], *, opacity: float = 1.0, background: Optional[int] = 0,
                       missing: str = "color") -> "LabelTable":
        """Reads a label colour file: lines ``index,name,R,G,B`` with RGB 0-255 (optional header).

        An optional sixth column gives the label's alpha (0-255) and overrides ``opacity``.

        Examples
        --------
        >>> import voxray
        >>> t = voxray.LabelTable.from_colorfile("colorfile.txt", opacity=0.25)  # doctest: +SKIP
        """
        from .io import read_colorfile

        entries = read_colorfile(path)
        table = cls({e.index: e.rgb for e in entries}, opacity=opacity, names={e.index: e.name for e in entries},
                    background=background, missing=missing, scale=255.0)
        for e in entries:
            if e.alpha is not None and e.index != background:
                table.set_opacity(e.index, float(e.alpha))
        return table

    def labels(self) -> Tuple[int, ...]:
        return tuple(sorted(self._colors))

    def _resolve(self, which: Union[int, str, Iterable[Union[int, str]]]) -> Tuple[int, ...]:
        items = [which] if isinstance(which, (int, str, np.integer)) else list(which)
        out = []
        for item in items:
            if isinstance(item, str):
                matches = [k for k, v in self.names.items() if v == item]
                if not matches:
                    raise VoxrayError(f"no label is named {item!r}; names: {', '.join(sorted(self.names.values()))}")
                out.extend(matches)
            else:
                label = int(item)
                if label not in self._colors:
                    raise VoxrayError(f"label {label} is not in the table (labels: {list(self.labels())})")
                out.append(label)
        return tuple(out)

    def set_opacity(self, which: Union[int, str, Iterable[Union[int, str]]], opacity: float) -> "LabelTable":
        """Sets the opacity of one or more labels (by id or name); returns the table."""
        opacity = float(opacity)
        if not 0.0 <= opacity <= 1.0:
            raise VoxrayError(f"label opacity {opacity} must lie in [0, 1]")
        for label in self._resolve(which):
            self._opacity[label] = opacity
        return self

    def set_color(self, which: Union[int, str, Iterable[Union[int, str]]], rgb: Sequence[float]) -> "LabelTable":
        """Sets the colour (floats in [0, 1]) of one or more labels; returns the table."""
        c = tuple(float(v) for v in rgb)
        if len(c) != 3 or any(not 0.0 <= v <= 1.0 for v in c):
            raise VoxrayError(f"colour {tuple(rgb)} must be 3 values in [0, 1]")
        for label in self._resolve(which):
            self._colors[label] = c  # type: ignore[assignment]
        return self

    def hide(self, which: Union[int, str, Iterable[Union[int, str]]]) -> "LabelTable":
        """Makes labels invisible; returns the table."""
        for label in self._resolve(which):
            self._visible[label] = False
        return self

    def show(self, which: Union[int, str, Iterable[Union[int, str]]]) -> "LabelTable":
        """Makes labels visible again; returns the table."""
        for label in self._resolve(which):
            self._visible[label] = True
        return self

    def rgba(self, label: int) -> Tuple[float, float, float, float]:
        """The (r, g, b, a) a label is drawn with (a = 0 when hidden)."""
        label = int(label)
        r, g, b = self._colors[label]
        return (r, g, b, self._opacity[label] if self._visible[label] else 0.0)

    def _entries(self) -> list:
        return [(label, self.rgba(label)) for label in sorted(self._colors)]

    def _missing_opacity(self) -> Optional[float]:
        return self.default_opacity if self.missing == "color" else None

    def __len__(self) -> int:
        return len(self._colors)

    def __repr__(self) -> str:
        return f"LabelTable({len(self)} labels, opacity={self.default_opacity}, missing={self.missing!r})"
