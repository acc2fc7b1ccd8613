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
from typing import Any, Dict, Iterable, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import _colormaps
from ._numbers import exact_int
from .errors import ColorFileError, VoxrayError

__all__ = ["ColorTF", "OpacityTF", "LabelTable"]

RGB = Tuple[float, float, float]

#: Label ids are integers of at most 53 bits: every voxel type's values (up to 32-bit integers and
#: integer-valued floats) fit, they convert to the engine's 64-bit ids and to float64 exactly.
MAX_LABEL_ID = 2**53


def label_id(value: Any, what: str = "label id") -> int:
    """``value`` as a label id: an integer (or an integer-valued float) within ±2^53.

    Examples
    --------
    >>> label_id(3), label_id(4.0)
    (3, 4)
    >>> label_id(10**30)
    Traceback (most recent call last):
    ...
    voxray.errors.VoxrayError: label id 1000000000000000000000000000000 is out of range: ids are integers within ±2^53
    """
    out = exact_int(value)
    if out is None:
        raise VoxrayError(f"{what} {value!r} must be an integer id")
    if abs(out) > MAX_LABEL_ID:
        raise VoxrayError(f"{what} {out} is out of range: ids are integers within ±2^53")
    return out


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
    if not math.isfinite(hi - lo):
        raise VoxrayError(f"range ({lo:g}, {hi:g}) is wider than the largest float; narrow it")
    return lo, hi


def _evaluate(points: Sequence[Sequence[float]], x: Union[float, np.ndarray], nvalues: int) -> np.ndarray:
    """VTK's evaluation of ``(x, *values, midpoint, sharpness)`` points at ``x``, shape ``x.shape + (nvalues,)``.

    The same as the core's ``Piecewise::eval`` and VTK's ``GetValue``/``GetColor`` (RGB space, clamping
    on): constant outside the points; in a segment, the left point's midpoint moves the half-way value and
    its sharpness bends the segment from linear (0) through VTK's compressed Hermite curve to a step (1).
    """
    pts = np.asarray(points, dtype=np.float64)
    xs, ys = pts[:, 0], pts[:, 1:1 + nvalues]
    mid, sharp = pts[:, 1 + nvalues], pts[:, 2 + nvalues]
    xq = np.asarray(x, dtype=np.float64)
    flat = xq.reshape(-1)
    out = np.empty((flat.size, nvalues))
    out[flat <= xs[0]] = ys[0]
    out[flat >= xs[-1]] = ys[-1]
    inner = (flat > xs[0]) & (flat < xs[-1])
    if inner.any():
        hi = np.searchsorted(xs, flat[inner], side="right")  # first point with X > x, as VTK searches
        lo = hi - 1
        s = (flat[inner] - xs[lo]) / (xs[hi] - xs[lo])
        m = np.clip(mid[lo], 1e-5, 1.0 - 1e-5)
        s = np.where(s < m, 0.5 * s / m, 0.5 + 0.5 * (s - m) / (1.0 - m))
        sh = sharp[lo]
        y1, y2 = ys[lo], ys[hi]
        linear = (1.0 - s)[:, None] * y1 + s[:, None] * y2
        step = np.where((s < 0.5)[:, None], y1, y2)
        p = 1.0 + 10.0 * sh
        with np.errstate(invalid="ignore"):
            t = np.where(s < 0.5, 0.5 * (2.0 * s) ** p, np.where(s > 0.5, 1.0 - 0.5 * (2.0 * (1.0 - s)) ** p, s))
        tt, ttt = t * t, t * t * t
        h1, h2, h3, h4 = 2 * ttt - 3 * tt + 1, -2 * ttt + 3 * tt, ttt - 2 * tt + t, ttt - tt
        slope = (y2 - y1) * (1.0 - sh)[:, None]
        hermite = h1[:, None] * y1 + h2[:, None] * y2 + (h3 + h4)[:, None] * slope
        hermite = np.clip(hermite, np.minimum(y1, y2), np.maximum(y1, y2))
        out[inner] = np.where((sh > 0.99)[:, None], step, np.where((sh < 0.01)[:, None], linear, hermite))
    return out.reshape(xq.shape + (nvalues,))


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
        """Samples a colour map at ``n`` points spread over ``range``.

        The maps of ``voxray._colormaps.BUNDLED`` (gray, bone, viridis, magma, inferno, plasma, cividis,
        turbo, hot, copper, coolwarm, RdBu_r, jet, Greens, Reds, Blues and their ``_r`` reverses) ship
        with voxray, with matplotlib's colours; any other matplotlib name works where matplotlib is
        installed.

        Examples
        --------
        >>> ColorTF.from_cmap("viridis", (0, 255)).points[0][0]
        0.0
        """
        lo, hi = _check_range(range)
        xs = np.linspace(0.0, 1.0, n)
        rgb = _colormaps.sample(name, xs)
        return cls([(lo + x * (hi - lo), *map(float, c)) for x, c in zip(xs, rgb)])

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
        """Evaluates the function as VTK does (midpoint and sharpness included): shape ``x.shape + (3,)``.

        Examples
        --------
        >>> ColorTF([(0, 0, 0, 0), (10, 1, 1, 1)])(2.5).tolist()
        [0.25, 0.25, 0.25]
        """
        return _evaluate(self.points, x, 3)

    @classmethod
    def from_paraview_json(cls, source: Union[str, "os.PathLike[str]", Mapping, Sequence], *, name: Optional[str] = None,
                           range: Optional[Sequence[float]] = None, n: int = 256) -> "ColorTF":
        """Reads the ``RGBPoints`` of a ParaView colour-map preset (JSON file, dict or list of presets).

        See :func:`voxray.presets.color_from_paraview` for ``name`` (which preset of a list),
        ``range`` (rescale onto a data range, as ParaView does) and ``n`` (samples for non-RGB
        colour spaces).

        Examples
        --------
        >>> ColorTF.from_paraview_json({"Name": "x", "ColorSpace": "RGB", "RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1]},
        ...                            range=(0, 255)).points[1][:4]
        (255.0, 1.0, 1.0, 1.0)
        """
        from .presets import color_from_paraview

        return color_from_paraview(source, name=name, range=range, n=n)

    def to_paraview_json(self, path: Union[str, "os.PathLike[str]"], *, name: str,
                         opacity: Optional["OpacityTF"] = None) -> None:
        """Writes the function (and optionally an opacity) as a ParaView colour-map JSON file.

        See :func:`voxray.presets.write_paraview_json`.

        Examples
        --------
        >>> import os, tempfile
        >>> path = os.path.join(tempfile.mkdtemp(), "gray.json")
        >>> ColorTF([(0, 0, 0, 0), (1, 1, 1, 1)]).to_paraview_json(path, name="gray")
        >>> ColorTF.from_paraview_json(path).points[-1][:4]
        (1.0, 1.0, 1.0, 1.0)
        """
        from .presets import write_paraview_json

        write_paraview_json(path, self, name=name, opacity=opacity)

    @classmethod
    def from_vtk(cls, function: Any, *, n: int = 256) -> "ColorTF":
        """Converts a ``vtkColorTransferFunction`` (nodes with midpoint and sharpness).

        See :func:`voxray.interop.color_from_vtk`.

        Examples
        --------
        >>> from vtkmodules.vtkRenderingCore import vtkColorTransferFunction
        >>> f = vtkColorTransferFunction(); _ = f.AddRGBPoint(0, 0, 0, 0); _ = f.AddRGBPoint(1, 1, 1, 1)
        >>> ColorTF.from_vtk(f).points[1]
        (1.0, 1.0, 1.0, 1.0, 0.5, 0.0)
        """
        from .interop import color_from_vtk

        return color_from_vtk(function, n=n)

    def to_vtk(self) -> Any:
        """A ``vtkColorTransferFunction`` with the same nodes (RGB space, clamping on).

        Examples
        --------
        >>> ColorTF([(0, 0, 0, 0), (1, 1, 1, 1)]).to_vtk().GetColor(0.5)
        (0.5, 0.5, 0.5)
        """
        from .interop import color_to_vtk

        return color_to_vtk(self)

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
        """Evaluates the function as VTK does (midpoint and sharpness included): the shape of ``x``.

        Examples
        --------
        >>> float(OpacityTF([(0, 0.0, 0.25, 0.0), (10, 1.0)])(2.5))
        0.5
        """
        return _evaluate(self.points, x, 1)[..., 0]

    @classmethod
    def from_paraview_json(cls, source: Union[str, "os.PathLike[str]", Mapping, Sequence], *, name: Optional[str] = None,
                           range: Optional[Sequence[float]] = None) -> "OpacityTF":
        """Reads the opacity ``Points`` (x, y, midpoint, sharpness) of a ParaView colour-map preset.

        See :func:`voxray.presets.opacity_from_paraview`.

        Examples
        --------
        >>> OpacityTF.from_paraview_json({"Name": "x", "RGBPoints": [0, 0, 0, 0], "Points": [0, 0, 0.5, 0, 1, 1, 0.5, 0]}
        ...                              ).points[1]
        (1.0, 1.0, 0.5, 0.0)
        """
        from .presets import opacity_from_paraview

        return opacity_from_paraview(source, name=name, range=range)

    @classmethod
    def from_vtk(cls, function: Any, *, n: int = 256) -> "OpacityTF":
        """Converts a ``vtkPiecewiseFunction`` (nodes with midpoint and sharpness).

        See :func:`voxray.interop.opacity_from_vtk`.

        Examples
        --------
        >>> from vtkmodules.vtkCommonDataModel import vtkPiecewiseFunction
        >>> f = vtkPiecewiseFunction(); _ = f.AddPoint(0, 0); _ = f.AddPoint(255, 0.3, 0.25, 0.5)
        >>> OpacityTF.from_vtk(f).points[1]
        (255.0, 0.3, 0.25, 0.5)
        """
        from .interop import opacity_from_vtk

        return opacity_from_vtk(function, n=n)

    def to_vtk(self) -> Any:
        """A ``vtkPiecewiseFunction`` with the same nodes (clamping on).

        Examples
        --------
        >>> OpacityTF([(0, 0.0), (1, 1.0)]).to_vtk().GetValue(0.25)
        0.25
        """
        from .interop import opacity_to_vtk

        return opacity_to_vtk(self)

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
            label = label_id(label)
            c = tuple(float(v) / scale for v in rgb)
            if len(c) != 3 or any(not (0.0 <= v <= 1.0) for v in c):
                raise VoxrayError(f"label {label}: colour {tuple(rgb)} must be 3 values in [0, {scale:g}]")
            self._colors[label] = c  # type: ignore[assignment]
        self._opacity: Dict[int, float] = {label: opacity for label in self._colors}
        self._visible: Dict[int, bool] = {label: True for label in self._colors}
        self.names: Dict[int, str] = dict(names or {})
        self.default_opacity = opacity
        self.missing = missing
        self._background = None if background is None else label_id(background, "background label")
        if background is not None:
            self._colors.setdefault(int(background), (0.0, 0.0, 0.0))
            self._opacity[int(background)] = 0.0
            self._visible[int(background)] = False

    @classmethod
    def from_colorfile(cls, path: Union[str, "os.PathLike[str]"], *, opacity: float = 1.0, background: Optional[int] = 0,
                       missing: str = "color") -> "LabelTable":
        """Reads a label colour file (lines ``index,name,R,G,B[,A]``, 0-255, optional header):
        :meth:`from_file` with ``format="colorfile"``.

        Each label's opacity is the file's ``A / 255`` (1 where there is no ``A`` column) times
        ``opacity``, the rule of every format.

        Examples
        --------
        >>> import voxray
        >>> t = voxray.LabelTable.from_colorfile("examples/data/colorfile.txt", opacity=0.25)
        >>> t.names[1], t.rgba(1)[3]
        ('blood', 0.25)
        """
        return cls.from_file(path, format="colorfile", opacity=opacity, background=background, missing=missing)

    @classmethod
    def from_file(cls, path: Union[str, "os.PathLike[str]"], *, format: Optional[str] = None, opacity: float = 1.0,
                  background: Optional[int] = 0, missing: str = "color") -> "LabelTable":
        """Reads a label colour table: the ``index,name,R,G,B`` colour file, 3D Slicer ``.ctbl``,
        an ITK-SNAP label description or a FreeSurfer ``LUT.txt`` (see :mod:`voxray.colortables`).
        A file that names its labels and gives no colours (``id;name;...`` lines, as the D99
        atlas's; :func:`voxray.colortables.read_names`) gets the fallback palette.

        Parameters
        ----------
        path : str or os.PathLike
        format : {"colorfile", "slicer", "itksnap", "freesurfer"}, optional
            Default: detected from the extension, then the content.
        opacity : float
            Multiplies each label's opacity from the file (1 where the file has none); the same
            rule for every format.
        background, missing
            As for :class:`LabelTable`.

        Examples
        --------
        >>> import os, pathlib, tempfile
        >>> path = os.path.join(tempfile.mkdtemp(), "FreeSurferColorLUT.txt")
        >>> _ = pathlib.Path(path).write_text("0 Unknown 0 0 0 0\\n17 Left-Hippocampus 220 216 20 0\\n")
        >>> t = LabelTable.from_file(path, opacity=0.5)
        >>> t.names[17], t.rgba(17)
        ('Left-Hippocampus', (0.8627..., 0.8470..., 0.0784..., 0.5))
        """
        from .colortables import read_colortable, read_names, table_from_entries

        try:
            entries = read_colortable(path, format=format)
        except ColorFileError:
            names = read_names(path) if format is None else None
            if not names:
                raise
            # Names and no colours: every label in the fallback palette, named.
            return cls({label: cls.fallback_color(label) for label in names}, names=names, opacity=opacity,
                       background=background, missing=missing)
        return table_from_entries(entries, opacity=opacity, background=background, missing=missing)

    def to_file(self, path: Union[str, "os.PathLike[str]"], *, format: Optional[str] = None) -> None:
        """Writes the table in one of the formats of :meth:`from_file`, atomically.

        ``format`` defaults to the extension's (``.ctbl``, ``.csv``, ``*LUT.txt``); colours become
        0-255 integers, a hidden label is written with opacity 0 (ITK-SNAP: ``VIS 0``). See
        :func:`voxray.colortables.write_colortable`.

        Examples
        --------
        >>> import os, tempfile
        >>> path = os.path.join(tempfile.mkdtemp(), "labels.ctbl")
        >>> LabelTable({1: (1, 0, 0)}, names={1: "bone"}).to_file(path)
        >>> LabelTable.from_file(path).names[1]
        'bone'
        """
        from .colortables import entries_from_table, write_colortable

        write_colortable(path, entries_from_table(self), format=format, background=self._background)

    def copy(self) -> "LabelTable":
        """An independent copy of the table."""
        import copy

        return copy.deepcopy(self)

    def only(self, ids: Union[int, Iterable[int], None] = None,
             names: Union[str, Iterable[str], None] = None) -> "LabelTable":
        """A copy in which only the given labels are visible.

        Parameters
        ----------
        ids : int or iterable of int, optional
            Label ids to keep. An id the table lacks is added with its :meth:`fallback_color`
            (the colour it would be drawn with anyway) at the table's opacity.
        names : str or iterable of str, optional
            Glob patterns (``fnmatch``: ``*``, ``?``, ``[...]``), matched case-insensitively
            against the label names. A pattern that matches no name is an error listing the
            closest names.

        Returns
        -------
        LabelTable
            Every other label is hidden, and so are ids missing from the table.

        Examples
        --------
        >>> t = LabelTable({1: (1, 0, 0), 2: (0, 1, 0), 3: (0, 0, 1)}, names={1: "l_lung", 2: "r_lung", 3: "heart"})
        >>> [label for label in t.only(names="*LUNG").labels() if t.only(names="*LUNG").rgba(label)[3] > 0]
        [1, 2]
        >>> t.only(names="hart")
        Traceback (most recent call last):
        ...
        voxray.errors.VoxrayError: no label name matches 'hart' (case-insensitive glob); closest names: heart
        """
        import difflib
        import fnmatch

        if ids is None and names is None:
            raise VoxrayError("only(): give ids=, names= or both")
        keep = set()
        out = self.copy()
        for label in ([ids] if isinstance(ids, (int, np.integer)) else list(ids or [])):
            label = label_id(label)
            if label not in out._colors:
                out._colors[label] = self.fallback_color(label)
                out._opacity[label] = self.default_opacity
            keep.add(label)
        patterns = [names] if isinstance(names, str) else list(names or [])
        for pattern in patterns:
            pat = str(pattern).lower()
            matched = [k for k, v in self.names.items() if fnmatch.fnmatchcase(v.lower(), pat)]
            if not matched:
                all_names = sorted(set(v for v in self.names.values() if v))
                plain = pat.replace("*", "").replace("?", "")
                by_lower = {v.lower(): v for v in all_names}
                close = [by_lower[c] for c in difflib.get_close_matches(plain, list(by_lower), n=5, cutoff=0.5)]
                close += [v for v in all_names if plain and plain in v.lower() and v not in close][:5]
                hint = f"closest names: {', '.join(close)}" if close else \
                    f"names: {', '.join(all_names[:20])}{', ...' if len(all_names) > 20 else ''}"
                raise VoxrayError(f"no label name matches {pattern!r} (case-insensitive glob); {hint}")
            keep.update(matched)
        for label in out._visible:
            out._visible[label] = label in keep
        for label in keep:
            out._visible[label] = True
        out.missing = "hide"
        return out

    @staticmethod
    def fallback_color(label: int) -> RGB:
        """The deterministic colour an id missing from a table is drawn with (``missing="color"``).

        The hue walks the golden angle with the id (consecutive ids differ strongly), saturation
        0.65, value 0.95: the same function as the core's ``LabelTable::fallback_color``, so this is
        the colour that appears in the image.

        Examples
        --------
        >>> [round(c, 4) for c in LabelTable.fallback_color(16)]
        [0.95, 0.3325, 0.7454]
        """
        golden = 0.618_033_988_749_895
        h = math.fmod(int(label) * golden, 1.0)
        if h < 0:
            h += 1.0
        h *= 6.0
        s, v = 0.65, 0.95
        c = v * s
        x = c * (1.0 - abs((h % 2.0) - 1.0))
        r, g, b = [(c, x, 0.0), (x, c, 0.0), (0.0, c, x), (0.0, x, c), (x, 0.0, c), (c, 0.0, x)][min(int(h), 5)]
        m = v - c
        return tuple(float(np.float32(val + m)) for val in (r, g, b))  # type: ignore[return-value]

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
                label = label_id(item)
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

    def set_gradient_opacity(self, which: Union[int, str, Iterable[Union[int, str]]],
                             function: Optional["OpacityTF"]) -> "LabelTable":
        """Gives one or more labels their own gradient-opacity function (None removes it); returns
        the table.

        Applies with ``interpolation="smooth"``, where each label has a boundary: ``x`` is the
        magnitude of the label's indicator gradient per mean voxel spacing, 0 inside the region
        and about 1 across its boundary. Labels without one use the render's ``gradient_opacity``.

        Examples
        --------
        >>> t = LabelTable({1: (1, 0, 0), 2: (0, 0, 1)})
        >>> _ = t.set_gradient_opacity(2, OpacityTF([(0, 0.0), (0.5, 1.0)]))  # only label 2's shell
        >>> sorted(t.gradient_opacities())
        [2]
        """
        if function is not None and not isinstance(function, OpacityTF):
            raise VoxrayError(f"gradient opacity must be a voxray.OpacityTF or None, got {type(function).__name__}")
        gradient = self.__dict__.setdefault("_gradient_opacity", {})
        for label in self._resolve(which):
            if function is None:
                gradient.pop(label, None)
            else:
                gradient[label] = function
        return self

    def gradient_opacities(self) -> Dict[int, "OpacityTF"]:
        """The per-label gradient-opacity functions, by id."""
        return dict(self.__dict__.get("_gradient_opacity", {}))

    def _gradient_entries(self) -> list:
        return [(label, [list(p) for p in f.points]) for label, f in sorted(self.gradient_opacities().items())]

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
