"""Named transfer functions for intensity data, and their exchange with ParaView and VTK.

Presets
-------
:data:`PRESETS` maps a name to a :class:`Preset`: colour and opacity functions, an optional
gradient opacity, the shading coefficients and the blend mode, with the source of every number.
Use one with ``voxray.render(vol, **preset("ct-bone").render_kwargs())`` or ``voxray render
--preset ct-bone`` on the command line; ``voxray presets`` lists them.

All presets but ``mip-gray`` are 3D Slicer's volume-rendering presets, parsed from the
``VolumeProperty`` elements of Slicer's ``Modules/Loadable/VolumeRendering/Resources/presets.xml``
(Slicer/Slicer, file version at commit 1a889b0d8dc3b034ac11631a237a54ada115ef7e) exactly as that
file writes them: ``scalarOpacity`` and ``gradientOpacity`` are ``N x0 y0 x1 y1 ...`` and
``colorTransfer`` is ``N x0 r0 g0 b0 ...``, where ``N`` counts the numbers that follow; the
attributes ``shade``, ``ambient``, ``diffuse``, ``specular`` and ``specularPower`` are copied. The
file has no midpoint or sharpness (so they are VTK's defaults, 0.5 and 0, i.e. linear), no blend
mode (voxray uses ``composite``, and ``mip`` for the two MIP presets) and no scalar opacity unit
distance (voxray's default of 1 world unit applies, which is also VTK's default). Slicer's
gradient opacity is 1 everywhere in all of these presets (``4 0 1 255 1`` and the like), which
changes nothing; :meth:`Preset.render_kwargs` then passes ``gradient_opacity=None`` (the same
image, faster).

Units: the CT presets are in Hounsfield units and fit a CT in HU as they are. MR intensities have
no absolute scale: Slicer's MR presets are laid out over an arbitrary range (``mr-default`` has
its points from 0 to 1024) and Slicer's documentation has the user move a preset along the
intensity axis with the "Offset" slider of the Volume Rendering module. voxray offers both that
shift (:meth:`Preset.shifted`) and a linear rescale of the preset's point range onto a data range
(:meth:`Preset.scaled_to`, what ParaView does when it applies a colour-map preset to data:
``vtkSMTransferFunctionProxy::ApplyPreset`` normalises the control points and rescales them to
the data range). ``voxray render --preset NAME --range LO HI`` applies ``scaled_to((LO, HI))``.
``mip-gray`` is defined on [0, 1] and is always scaled (to ``--range`` or the data range).

ParaView colour maps
--------------------
ParaView's "Export" of a colour map writes a JSON list of presets, each an object with ``Name``,
``ColorSpace`` and ``RGBPoints`` (``x, r, g, b`` repeated) and, when the opacity is exported with
it, ``Points`` (``x, y, midpoint, sharpness`` repeated); optional keys include ``UseLogScale``,
``HSVWrap``, ``NanColor``, ``IndexedColors`` and ``Annotations`` (ParaView
``Remoting/Views/vtkSMTransferFunctionProxy.cxx``: ``ExportTransferFunction``,
``GetStateAsPreset``). :func:`color_from_paraview` / :func:`opacity_from_paraview` read them
(``ColorTF.from_paraview_json``, ``OpacityTF.from_paraview_json``) and
:func:`write_paraview_json` writes them (``ColorTF.to_paraview_json``).

VTK
---
:func:`color_from_vtk`, :func:`color_to_vtk`, :func:`opacity_from_vtk` and :func:`opacity_to_vtk`
(``ColorTF.from_vtk``/``to_vtk``, ``OpacityTF.from_vtk``/``to_vtk``) convert node by node
(``GetNodeValue``/``AddRGBPoint``/``AddPoint``), midpoint and sharpness included, so the
functions evaluate the same as VTK's ``GetColor``/``GetValue``. vtk is imported only when used.

Examples
--------
>>> import voxray
>>> p = voxray.preset("ct-bone")
>>> p.opacity.points[2][:2], p.source.split(":")[0]
((641.385, 0.715686), '3D Slicer presets.xml')
>>> sorted(p.render_kwargs())[:3]
['ambient', 'blend', 'color']
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, replace
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from ._atomic import write_text
from ._paths import input_problem
from .errors import VoxrayError
from .transfer import ColorTF, OpacityTF, _evaluate

__all__ = [
    "PRESETS",
    "Preset",
    "preset",
    "parse_slicer_points",
    "read_paraview_json",
    "color_from_paraview",
    "opacity_from_paraview",
    "write_paraview_json",
]

PathLike = Union[str, "os.PathLike[str]"]

_SLICER_SOURCE = ("3D Slicer presets.xml: Slicer/Slicer Modules/Loadable/VolumeRendering/Resources/presets.xml "
                  "(commit 1a889b0d8dc3), VolumeProperty name=\"{}\"")


def parse_slicer_points(text: str, per_point: int, *, what: str = "points") -> List[Tuple[float, ...]]:
    """Parses Slicer's ``N v0 v1 ...`` transfer-function strings into points of ``per_point`` numbers.

    ``N`` is the count of numbers that follow (so ``4 0 1 255 1`` is the two points (0, 1) and
    (255, 1)); it must match the numbers given and be a multiple of ``per_point``.

    Examples
    --------
    >>> parse_slicer_points("8 -3024 0 -16.4458 0 641.385 0.715686 3071 0.705882", 2)[2]
    (641.385, 0.715686)
    >>> parse_slicer_points("4 0 1 255", 2)
    Traceback (most recent call last):
    ...
    voxray.errors.VoxrayError: points '4 0 1 255': the count 4 says 4 numbers follow, but 3 do
    """
    parts = text.split()
    try:
        values = [float(v) for v in parts]
    except ValueError:
        raise VoxrayError(f"{what} {text!r}: not a list of numbers") from None
    if not values or values[0] != int(values[0]):
        raise VoxrayError(f"{what} {text!r}: must start with the count of numbers that follow")
    count = int(values[0])
    if count != len(values) - 1:
        raise VoxrayError(f"{what} {text!r}: the count {count} says {count} numbers follow, but {len(values) - 1} do")
    if count == 0 or count % per_point:
        raise VoxrayError(f"{what} {text!r}: {count} numbers do not make points of {per_point}")
    rest = values[1:]
    return [tuple(rest[i:i + per_point]) for i in range(0, count, per_point)]


@dataclass(frozen=True)
class Preset:
    """A named transfer function with its shading, blend mode and source.

    Attributes
    ----------
    name, description, source : str
        ``source`` says where every number comes from.
    color : ColorTF
    opacity : OpacityTF
    gradient_opacity : OpacityTF or None
    shade : bool
    ambient, diffuse, specular, specular_power : float
    blend : str
        One of :data:`voxray.BLEND_MODES`.
    units : {"HU", "arbitrary", "normalized"}
        What the ``x`` of the points are: Hounsfield units (use as is on a CT in HU), arbitrary
        (MR; shift or scale to the data), or [0, 1] (always scaled to a range).

    Examples
    --------
    >>> p = preset("mr-default").scaled_to((0, 255))
    >>> p.opacity.points[-1][:2]
    (255.0, 0.5)
    """

    name: str
    description: str
    source: str
    color: ColorTF
    opacity: OpacityTF
    gradient_opacity: Optional[OpacityTF] = None
    shade: bool = False
    ambient: float = 0.1
    diffuse: float = 0.7
    specular: float = 0.2
    specular_power: float = 10.0
    blend: str = "composite"
    units: str = "HU"
    extra: Dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    @property
    def value_range(self) -> Tuple[float, float]:
        """The range of ``x`` the colour and opacity points span."""
        xs = [p[0] for p in self.color.points] + [p[0] for p in self.opacity.points]
        return (min(xs), max(xs))

    def shifted(self, offset: float) -> "Preset":
        """A copy with every colour and opacity point moved by ``offset`` (Slicer's "Offset" slider).

        Examples
        --------
        >>> preset("ct-bone").shifted(1024).opacity.points[1][0]
        1007.5542
        """
        offset = float(offset)
        if not math.isfinite(offset):
            raise VoxrayError(f"offset {offset} must be finite")
        return replace(self, color=ColorTF([(p[0] + offset, *p[1:]) for p in self.color.points]),
                       opacity=OpacityTF([(p[0] + offset, *p[1:]) for p in self.opacity.points]))

    def scaled_to(self, range: Sequence[float]) -> "Preset":
        """A copy whose points are rescaled linearly from :attr:`value_range` onto ``range``.

        ParaView's rescale of a preset to the data range. The gradient opacity's ``x`` (a gradient
        magnitude) is multiplied by the same factor.

        Examples
        --------
        >>> preset("mip-gray").scaled_to((0, 563.2)).color.points[-1][:2]
        (563.2, 1.0)
        """
        try:
            lo, hi = (float(v) for v in range)
        except (TypeError, ValueError):
            raise VoxrayError(f"range {range!r} must be two numbers (lo, hi)") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise VoxrayError(f"range ({lo}, {hi}) must be finite with lo < hi")
        a, b = self.value_range
        if b <= a:
            return self.shifted(lo - a)
        k = (hi - lo) / (b - a)

        def move(points: Sequence[Sequence[float]]) -> list:
            # The range's ends land exactly on lo and hi (no rounding).
            return [(hi if p[0] == b else lo + (p[0] - a) * k, *p[1:]) for p in points]

        go = self.gradient_opacity
        if go is not None:
            go = OpacityTF([(p[0] * k, *p[1:]) for p in go.points])
        units = "arbitrary" if self.units == "normalized" else self.units
        return replace(self, color=ColorTF(move(self.color.points)), opacity=OpacityTF(move(self.opacity.points)),
                       gradient_opacity=go, units=units)

    def render_kwargs(self, *, range: Optional[Sequence[float]] = None) -> Dict[str, Any]:
        """The keyword arguments of :func:`voxray.render` for this preset.

        Parameters
        ----------
        range : (lo, hi), optional
            Rescale the preset onto this value range first (:meth:`scaled_to`); required for
            ``units="normalized"`` presets (pass ``volume.range``).

        Returns
        -------
        dict
            ``color``, ``opacity``, ``gradient_opacity`` (None when it is 1 everywhere),
            ``shade``, ``ambient``, ``diffuse``, ``specular``, ``specular_power``, ``blend``.

        Examples
        --------
        >>> import numpy as np, voxray
        >>> vol = voxray.Volume(np.linspace(-1000, 1500, 16 ** 3, dtype=np.float32).reshape(16, 16, 16))
        >>> img = voxray.render(vol, size=(32, 32), **voxray.preset("ct-bone").render_kwargs())
        >>> np.asarray(img).shape
        (32, 32, 4)
        """
        p = self
        if range is not None:
            p = self.scaled_to(range)
        elif self.units == "normalized":
            raise VoxrayError(f"preset {self.name!r} is defined on [0, 1]; pass range= (for example the "
                              "volume's range) to scale it to the data")
        go = p.gradient_opacity
        if go is not None and all(pt[1] == 1.0 for pt in go.points):
            go = None  # 1 everywhere multiplies nothing
        return dict(color=p.color, opacity=p.opacity, gradient_opacity=go, shade=p.shade, ambient=p.ambient,
                    diffuse=p.diffuse, specular=p.specular, specular_power=p.specular_power, blend=p.blend)

    def to_paraview_json(self, path: PathLike) -> None:
        """Writes the colour and opacity as a ParaView colour-map JSON file named after the preset."""
        write_paraview_json(path, self.color, name=self.name, opacity=self.opacity)

    def __repr__(self) -> str:
        return (f"Preset({self.name!r}, {len(self.color.points)} colour / {len(self.opacity.points)} opacity points "
                f"over [{self.value_range[0]:g}, {self.value_range[1]:g}] ({self.units}), blend={self.blend!r}, "
                f"shade={self.shade})")


def _slicer(name: str, slicer_name: str, description: str, *, units: str, scalar_opacity: str,
            color_transfer: str, gradient_opacity: str, shade: int, ambient: float, diffuse: float,
            specular: float, specular_power: float, blend: str = "composite") -> Preset:
    """A preset from the attributes of one ``VolumeProperty`` of Slicer's presets.xml."""
    what = f"Slicer preset {slicer_name}"
    return Preset(
        name=name,
        description=description,
        source=_SLICER_SOURCE.format(slicer_name),
        color=ColorTF(parse_slicer_points(color_transfer, 4, what=f"{what} colorTransfer")),
        opacity=OpacityTF(parse_slicer_points(scalar_opacity, 2, what=f"{what} scalarOpacity")),
        gradient_opacity=OpacityTF(parse_slicer_points(gradient_opacity, 2, what=f"{what} gradientOpacity")),
        shade=bool(shade), ambient=ambient, diffuse=diffuse, specular=specular, specular_power=specular_power,
        blend=blend, units=units,
        extra={"slicer_name": slicer_name, "scalarOpacity": scalar_opacity, "colorTransfer": color_transfer,
               "gradientOpacity": gradient_opacity},
    )


# The attribute strings below are the numbers of Slicer's presets.xml (commit 1a889b0d8dc3), one
# VolumeProperty each: scalarOpacity, colorTransfer, gradientOpacity, shade, ambient, diffuse,
# specular, specularPower.
_PRESET_LIST = [
    _slicer(
        "ct-bone", "CT-Bone", "CT: bone (and contrast) as a shaded surface, soft tissue faint and reddish.",
        units="HU",
        scalar_opacity="8 -3024 0 -16.4458 0 641.385 0.715686 3071 0.705882",
        color_transfer="16 -3024 0 0 0 -16.4458 0.729412 0.254902 0.301961 641.385 0.905882 0.815686 0.552941 "
                       "3071 1 1 1",
        gradient_opacity="4 0 1 255 1", shade=1, ambient=0.1, diffuse=0.9, specular=0.2, specular_power=10),
    _slicer(
        "ct-soft-tissue", "CT-Soft-Tissue",
        "CT: everything above -160 HU opaque, grey from -160 to 240 HU, unshaded (a skin surface).",
        units="HU",
        scalar_opacity="10 -2048 0 -167.01 0 -160 1 240 1 3661 1",
        color_transfer="20 -2048 0 0 0 -167.01 0 0 0 -160 0.0556356 0.0556356 0.0556356 240 1 1 1 3661 1 1 1",
        gradient_opacity="4 0 1 255 1", shade=0, ambient=0.2, diffuse=1, specular=0, specular_power=1),
    _slicer(
        "ct-muscle", "CT-Muscle", "CT: muscle and bone, shaded; air transparent, fat faint.",
        units="HU",
        scalar_opacity="10 -3024 0 -155.407 0 217.641 0.676471 419.736 0.833333 3071 0.803922",
        color_transfer="20 -3024 0 0 0 -155.407 0.54902 0.25098 0.14902 217.641 0.882353 0.603922 0.290196 "
                       "419.736 1 0.937033 0.954531 3071 0.827451 0.658824 1",
        gradient_opacity="4 0 1 255 1", shade=1, ambient=0.1, diffuse=0.9, specular=0.2, specular_power=10),
    _slicer(
        "ct-lung", "CT-Lung",
        "CT: lung tissue (-599 to -400 HU) at opacity 0.15 in green to orange, everything else transparent.",
        units="HU",
        scalar_opacity="12 -1000 0 -600 0 -599 0.15 -400 0.15 -399 0 2952 0",
        color_transfer="24 -1000 0.3 0.3 1 -600 0 0 1 -530 0.134704 0.781726 0.0724558 -460 0.929244 1 0.109473 "
                       "-400 0.888889 0.254949 0.0240258 2952 1 0.3 0.3",
        gradient_opacity="6 0 1 985.12 1 988 1", shade=1, ambient=0.2, diffuse=1, specular=0, specular_power=1),
    _slicer(
        "ct-angio", "CT-AAA",
        "CT angiography (Slicer's CT-AAA, abdominal aortic aneurysm): contrast-filled vessels and bone from "
        "about 150 HU, shaded.",
        units="HU",
        scalar_opacity="12 -3024 0 143.556 0 166.222 0.686275 214.389 0.696078 419.736 0.833333 3071 0.803922",
        color_transfer="24 -3024 0 0 0 143.556 0.615686 0.356863 0.184314 166.222 0.882353 0.603922 0.290196 "
                       "214.389 1 1 1 419.736 1 0.937033 0.954531 3071 0.827451 0.658824 1",
        gradient_opacity="4 0 1 255 1", shade=1, ambient=0.1, diffuse=0.9, specular=0.2, specular_power=10),
    _slicer(
        "ct-coronary-arteries", "CT-Coronary-Arteries",
        "CT coronary angiography: grey ramp from 136 HU, unshaded.",
        units="HU",
        scalar_opacity="12 -2048 0 136.47 0 159.215 0.258929 318.43 0.571429 478.693 0.776786 3661 1",
        color_transfer="24 -2048 0 0 0 136.47 0 0 0 159.215 0.159804 0.159804 0.159804 318.43 0.764706 0.764706 "
                       "0.764706 478.693 1 1 1 3661 1 1 1",
        gradient_opacity="4 0 1 255 1", shade=0, ambient=0.2, diffuse=1, specular=0, specular_power=1),
    _slicer(
        "ct-mip", "CT-MIP", "CT maximum intensity projection: white, opacity ramp from -638 to 700 HU.",
        units="HU",
        scalar_opacity="8 -3024 0 -637.62 0 700 1 3071 1",
        color_transfer="16 -3024 0 0 0 -637.62 1 1 1 700 1 1 1 3071 1 1 1",
        gradient_opacity="4 0 1 255 1", shade=1, ambient=0.1, diffuse=0.9, specular=0.2, specular_power=10,
        blend="mip"),
    _slicer(
        "mr-default", "MR-Default",
        "MR (arbitrary units, points over 0..1024): tissue from dark red to white, opacity up to 0.5, shaded.",
        units="arbitrary",
        scalar_opacity="12 0 0 20 0 40 0.15 120 0.3 220 0.375 1024 0.5",
        color_transfer="24 0 0 0 0 20 0.168627 0 0 40 0.403922 0.145098 0.0784314 120 0.780392 0.607843 0.380392 "
                       "220 0.847059 0.835294 0.788235 1024 1 1 1",
        gradient_opacity="4 0 1 255 1", shade=1, ambient=0.2, diffuse=1, specular=0, specular_power=1),
    _slicer(
        "mr-angio", "MR-Angio",
        "MR angiography (arbitrary units): bright vessels from about 150 in orange to white, shaded.",
        units="arbitrary",
        scalar_opacity="12 -2048 0 151.354 0 158.279 0.4375 190.112 0.580357 200.873 0.732143 3661 0.741071",
        color_transfer="24 -2048 0 0 0 151.354 0 0 0 158.279 0.74902 0.376471 0 190.112 1 0.866667 0.733333 "
                       "200.873 0.937255 0.937255 0.937255 3661 1 1 1",
        gradient_opacity="4 0 1 255 1", shade=1, ambient=0.2, diffuse=1, specular=0, specular_power=1),
    _slicer(
        "mr-mip", "MR-MIP", "MR maximum intensity projection (arbitrary units): white, opacity ramp 98 to 417.",
        units="arbitrary",
        scalar_opacity="8 0 0 98.3725 0 416.637 1 2800 1",
        color_transfer="16 0 1 1 1 98.3725 1 1 1 416.637 1 1 1 2800 1 1 1",
        gradient_opacity="4 0 1 255 1", shade=0, ambient=0.2, diffuse=1, specular=0, specular_power=1,
        blend="mip"),
    _slicer(
        "mr-t2-brain", "MR-T2-Brain",
        "T2-weighted brain MR (arbitrary units, points over 0..641): yellow to blue to white, shaded.",
        units="arbitrary",
        scalar_opacity="10 0 0 36.05 0 218.302 0.171429 412.406 1 641 1",
        color_transfer="16 0 0 0 0 98.7223 0.956863 0.839216 0.192157 412.406 0 0.592157 0.807843 641 1 1 1",
        gradient_opacity="4 0 1 160.25 1", shade=1, ambient=0.3, diffuse=0.6, specular=0.5, specular_power=40),
    Preset(
        name="mip-gray",
        description="Maximum intensity projection in grey: black at the low end of the range, white at the high "
                    "end, opacity 1 (defined on [0, 1], scaled to the data range).",
        source="voxray: the same as voxray.render(vol, cmap='gray', blend='mip') (matplotlib's 'gray' is a linear "
               "black-to-white ramp; opacity 1 so the classified maximum shows as is)",
        color=ColorTF([(0.0, 0.0, 0.0, 0.0), (1.0, 1.0, 1.0, 1.0)]),
        opacity=OpacityTF([(0.0, 1.0), (1.0, 1.0)]),
        gradient_opacity=None, shade=False, blend="mip", units="normalized"),
]

#: The presets by name (see the module docstring for their sources).
PRESETS: Dict[str, Preset] = {p.name: p for p in _PRESET_LIST}
del _PRESET_LIST


def preset(name: str) -> Preset:
    """The preset called ``name`` (case-insensitive; ``_`` and spaces read as ``-``).

    Slicer's own names (``CT-Bone``, ``CT-AAA``, ...) are accepted too.

    Examples
    --------
    >>> preset("CT-AAA").name
    'ct-angio'
    >>> preset("ct-boen")
    Traceback (most recent call last):
    ...
    voxray.errors.VoxrayError: unknown preset 'ct-boen' (did you mean ct-bone?); valid presets: ct-bone, ...
    """
    import difflib

    key = str(name).strip().lower().replace("_", "-").replace(" ", "-")
    if key in PRESETS:
        return PRESETS[key]
    for p in PRESETS.values():
        if str(p.extra.get("slicer_name", "")).lower() == key:
            return p
    close = difflib.get_close_matches(key, list(PRESETS), n=3, cutoff=0.6)
    hint = f" (did you mean {' or '.join(close)}?)" if close else ""
    raise VoxrayError(f"unknown preset {name!r}{hint}; valid presets: {', '.join(PRESETS)}")


# --------------------------------------------------------------------------
# ParaView colour-map JSON
# --------------------------------------------------------------------------

_PV_COLOR_SPACES = {"rgb": "RGB", "hsv": "HSV", "lab": "Lab", "diverging": "Diverging",
                    "lab/ciede2000": "LabCIEDE2000", "ciede2000": "LabCIEDE2000", "step": "Step"}


def read_paraview_json(source: Union[PathLike, Mapping, Sequence]) -> List[Dict[str, Any]]:
    """The presets of a ParaView colour-map JSON file (a list of objects), or of a dict/list given.

    Examples
    --------
    >>> read_paraview_json({"Name": "gray", "RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1]})[0]["Name"]
    'gray'
    """
    where = "<given object>"
    if isinstance(source, Mapping):
        data: Any = dict(source)
    elif isinstance(source, (list, tuple)):
        data = list(source)
    else:
        where = os.fspath(source)
        problem = input_problem(where, "ParaView JSON file")
        if problem is not None:
            raise VoxrayError(f"{where}: {problem}")
        try:
            with open(where, encoding="utf-8-sig") as f:
                data = json.load(f)
        except RecursionError:
            raise VoxrayError(f"{where}: the JSON nests too deeply to be a ParaView colour map") from None
        except json.JSONDecodeError as exc:
            raise VoxrayError(f"{where}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
        except UnicodeDecodeError as exc:
            raise VoxrayError(f"{where}: not a UTF-8 text file (byte {exc.start}: {exc.reason})") from None
    presets = [data] if isinstance(data, dict) else data
    if not isinstance(presets, list) or not presets:
        raise VoxrayError(f"{where}: a ParaView colour map is a JSON list of presets (objects), got {type(data).__name__}")
    for n, p in enumerate(presets):
        if not isinstance(p, dict):
            raise VoxrayError(f"{where}: preset {n} is a {type(p).__name__}, not an object")
    for p in presets:
        p.setdefault("__where__", where)
    return presets


def _select(presets: List[Dict[str, Any]], name: Optional[str]) -> Dict[str, Any]:
    where = presets[0].get("__where__", "<given object>")
    names = [str(p.get("Name", f"#{n}")) for n, p in enumerate(presets)]
    if name is None:
        if len(presets) == 1:
            return presets[0]
        raise VoxrayError(f"{where}: {len(presets)} presets; pass name= one of {', '.join(names)}")
    for p, pname in zip(presets, names):
        if pname == name:
            return p
    for p, pname in zip(presets, names):
        if pname.lower() == str(name).lower():
            return p
    import difflib

    close = difflib.get_close_matches(str(name), names, n=3, cutoff=0.5)
    hint = f" (did you mean {' or '.join(map(repr, close))}?)" if close else ""
    raise VoxrayError(f"{where}: no preset named {name!r}{hint}; presets: {', '.join(names)}")


def _numbers(p: Dict[str, Any], key: str, label: str) -> List[float]:
    values = p[key]
    if not isinstance(values, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        raise VoxrayError(f"{label}: {key} must be a list of numbers")
    if not values or len(values) % 4:
        raise VoxrayError(f"{label}: {key} has {len(values)} numbers; it needs groups of 4")
    out = [float(v) for v in values]
    bad = [v for v in out if not math.isfinite(v)]
    if bad:
        raise VoxrayError(f"{label}: {key} holds {bad[0]}; values must be finite")
    return out


def _rescale_x(xs: np.ndarray, range: Optional[Sequence[float]], log: bool) -> np.ndarray:
    """ParaView's rescale: normalise the points' x to [0, 1], then map onto ``range``."""
    if range is None:
        return xs
    try:
        lo, hi = (float(v) for v in range)
    except (TypeError, ValueError):
        raise VoxrayError(f"range {range!r} must be two numbers (lo, hi)") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise VoxrayError(f"range ({lo}, {hi}) must be finite with lo < hi")
    a, b = float(xs.min()), float(xs.max())
    if log:
        if min(a, lo) <= 0:
            raise VoxrayError(f"range ({lo}, {hi}) and points must be positive for a UseLogScale preset")
        xs, a, b, lo, hi = np.log10(xs), math.log10(a), math.log10(b), math.log10(lo), math.log10(hi)
    t = (xs - a) / (b - a) if b > a else np.zeros_like(xs)
    out = lo + t * (hi - lo)
    return 10.0 ** out if log else out


def color_from_paraview(source: Union[PathLike, Mapping, Sequence], *, name: Optional[str] = None,
                        range: Optional[Sequence[float]] = None, n: int = 256) -> ColorTF:
    """A :class:`~voxray.ColorTF` from a ParaView colour-map preset's ``RGBPoints``.

    Parameters
    ----------
    source : path, dict or list
        A JSON file as ParaView exports it, or the decoded object.
    name : str, optional
        Which preset of a list (needed when there are several).
    range : (lo, hi), optional
        Rescale the points from their own range onto this one, as ParaView does when it applies a
        preset to data.
    n : int
        ``ColorSpace`` other than ``RGB`` (``Lab``, ``Diverging``, ``HSV``, ``Step``, ...) and
        ``UseLogScale`` are evaluated by VTK (needs the ``vtk`` package) at the points and ``n``
        samples between the ends, and stored as RGB points. A missing ``ColorSpace`` is taken as RGB.

    Examples
    --------
    >>> color_from_paraview([{"Name": "a", "RGBPoints": [0, 1, 0, 0, 1, 0, 0, 1]},
    ...                      {"Name": "b", "RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1]}], name="b").points[1][:4]
    (1.0, 1.0, 1.0, 1.0)
    """
    p = _select(read_paraview_json(source), name)
    label = f"{p['__where__']}: preset {p.get('Name', '(unnamed)')!r}"
    if "RGBPoints" not in p:
        if "IndexedColors" in p:
            raise VoxrayError(f"{label} is a categorical map (IndexedColors, no RGBPoints); "
                              "use a LabelTable for label colours")
        raise VoxrayError(f"{label} has no RGBPoints")
    values = np.array(_numbers(p, "RGBPoints", label)).reshape(-1, 4)
    values = values[np.argsort(values[:, 0], kind="stable")]  # ParaView sorts the points by x
    log = bool(p.get("UseLogScale", False))
    values[:, 0] = _rescale_x(values[:, 0], range, log)
    space_key = str(p.get("ColorSpace", "RGB")).lower()
    if space_key not in _PV_COLOR_SPACES:
        raise VoxrayError(f"{label}: unknown ColorSpace {p.get('ColorSpace')!r}; ParaView's are "
                          "RGB, HSV, Lab, Lab/CIEDE2000, Diverging, Step")
    space = _PV_COLOR_SPACES[space_key]
    from .interop import _sample_vtk_color, _vtk_color_class

    try:
        if space == "RGB" and not log:
            return ColorTF([tuple(row) for row in values])
        try:
            vtk_ctf = _vtk_color_class()()
        except ImportError as exc:
            raise VoxrayError(f"{label}: ColorSpace {p.get('ColorSpace')!r}"
                              f"{' with UseLogScale' if log else ''} is evaluated with VTK, which is not "
                              f"installed ({exc}); pip install vtk") from None
        getattr(vtk_ctf, f"SetColorSpaceTo{space}")()
        vtk_ctf.SetHSVWrap(int(bool(p.get("HSVWrap", 0))))
        if log:
            vtk_ctf.SetScaleToLog10()
        for x, r, g, b in values:
            vtk_ctf.AddRGBPoint(float(x), float(r), float(g), float(b))
        return _sample_vtk_color(vtk_ctf, values[:, 0], n, log)
    except VoxrayError as exc:
        if str(exc).startswith(label):
            raise
        raise VoxrayError(f"{label}: {exc}") from None


def opacity_from_paraview(source: Union[PathLike, Mapping, Sequence], *, name: Optional[str] = None,
                          range: Optional[Sequence[float]] = None) -> OpacityTF:
    """An :class:`~voxray.OpacityTF` from a ParaView preset's ``Points`` (x, y, midpoint, sharpness).

    ``name`` and ``range`` as for :func:`color_from_paraview`.

    Examples
    --------
    >>> opacity_from_paraview({"Name": "r", "RGBPoints": [0, 0, 0, 0], "Points": [0, 0, 0.5, 0, 10, 0.8, 0.5, 0]},
    ...                       range=(0, 100)).points[1]
    (100.0, 0.8, 0.5, 0.0)
    """
    p = _select(read_paraview_json(source), name)
    label = f"{p['__where__']}: preset {p.get('Name', '(unnamed)')!r}"
    if "Points" not in p:
        raise VoxrayError(f"{label} has no opacity Points (ParaView writes them when the opacity is exported "
                          "with the colour map)")
    values = np.array(_numbers(p, "Points", label)).reshape(-1, 4)
    values = values[np.argsort(values[:, 0], kind="stable")]
    values[:, 0] = _rescale_x(values[:, 0], range, bool(p.get("UseLogScale", False)))
    try:
        return OpacityTF([tuple(row) for row in values])
    except VoxrayError as exc:
        raise VoxrayError(f"{label}: {exc}") from None


def _linear_color_points(color: ColorTF, n: int = 256) -> List[Tuple[float, ...]]:
    """(x, r, g, b) points: the nodes, or dense samples when midpoint/sharpness shape a segment."""
    pts = color.points
    if all(p[4] == 0.5 and p[5] == 0.0 for p in pts[:-1]):
        return [p[:4] for p in pts]
    xs = np.union1d([p[0] for p in pts], np.linspace(pts[0][0], pts[-1][0], n))
    rgb = _evaluate(pts, xs, 3)
    return [(float(x), *map(float, c)) for x, c in zip(xs, rgb)]


def write_paraview_json(path: PathLike, color: ColorTF, *, name: str, opacity: Optional[OpacityTF] = None) -> None:
    """Writes a ParaView colour-map JSON file (what ParaView's colour-map "Export" writes).

    One preset: ``Name``, ``ColorSpace: "RGB"``, ``RGBPoints`` and, with ``opacity``, ``Points``.
    ParaView's ``RGBPoints`` have no midpoint or sharpness, so a colour function that uses them
    is written as dense samples (the nodes plus 256 points); the opacity keeps them. The file is
    written atomically.

    Examples
    --------
    >>> import json, os, pathlib, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "ramp.json")
    >>> write_paraview_json(path, ColorTF([(0, 0, 0, 0), (1, 1, 0.5, 0)]), name="ramp",
    ...                     opacity=OpacityTF([(0, 0.0), (1, 1.0)]))
    >>> json.loads(pathlib.Path(path).read_text())[0]["RGBPoints"]
    [0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.5, 0.0]
    """
    if not isinstance(color, ColorTF):
        raise VoxrayError(f"color must be a voxray.ColorTF, got {type(color).__name__}")
    if opacity is not None and not isinstance(opacity, OpacityTF):
        raise VoxrayError(f"opacity must be a voxray.OpacityTF, got {type(opacity).__name__}")
    if not isinstance(name, str) or not name:
        raise VoxrayError(f"name {name!r} must be a non-empty string")
    preset: Dict[str, Any] = {"Name": name, "ColorSpace": "RGB",
                              "RGBPoints": [v for p in _linear_color_points(color) for v in p]}
    if opacity is not None:
        preset["Points"] = [v for p in opacity.points for v in p]
    write_text(path, json.dumps([preset], indent=2) + "\n")


_INTEROP = ("color_from_vtk", "color_to_vtk", "opacity_from_vtk", "opacity_to_vtk")


def __getattr__(name: str) -> Any:
    # The VTK transfer-function converters live in voxray.interop (which imports the modules this
    # one does); these names stay importable from here, looked up on first use.
    if name in _INTEROP:
        from . import interop

        return getattr(interop, name)
    raise AttributeError(f"module 'voxray.presets' has no attribute {name!r}")
