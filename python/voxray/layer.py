"""A :class:`Layer` is one volume of a scene with how it is drawn; a :class:`Mask` hides a layer
by the labels of another.

Several layers render together with :func:`voxray.render` (a list) or a :class:`voxray.Scene`:
each keeps its own grid, transfer functions, blend mode and transform, and they are composited
sample by sample along each ray (see ``docs/multi-volume.md``).
"""

from __future__ import annotations

import functools
import inspect
import textwrap
from typing import Any, Callable, Iterable, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np

from . import _core
from .errors import VoxrayError
from .transfer import ColorTF, LabelTable, OpacityTF, _check_range, label_id
from .volume import Volume

__all__ = ["Layer", "Mask", "BLEND_MODES", "DRAWING_KEYWORDS"]

BLEND_MODES = ("composite", "mip", "minip", "average", "additive", "iso")
INTERPOLATIONS = ("linear", "nearest", "smooth")


class _Keyword(NamedTuple):
    name: str
    annotation: str
    default: Any
    kind: str  # the numpy-doc type line
    doc: str


#: The drawing keywords, declared once: :class:`Layer` and :func:`voxray.render` both take them
#: (keyword-only), with these defaults and this documentation (see :func:`_drawing_keywords`).
DRAWING_KEYWORDS: Tuple[_Keyword, ...] = (
    _Keyword("labels", "Optional[LabelTable]", None, "LabelTable, optional",
             "Draw the volume as a label field with these colours (classify-first by default)."),
    _Keyword("cmap", "Optional[str]", None, "str, optional",
             "Quick colouring of continuous data: a colour-map name (default ``\"gray\"``; viridis, magma, "
             "bone and the other maps of the viewer's menu are bundled, any matplotlib name works with "
             "matplotlib installed) over "
             "``range``, with an opacity ramp from 0 to 1 over the same range for composite blending "
             "(constant 1 for the other modes) unless ``opacity`` is given. With none of ``labels``, "
             "``cmap``, ``range``, ``color`` and ``opacity``, composite blending takes the automatic "
             "transfer function of :func:`voxray.auto_transfer` (transparent background, a grey ramp "
             "over the object's values)."),
    _Keyword("range", "Optional[Sequence[float]]", None, "(lo, hi), optional",
             "The value range of ``cmap`` and of its opacity ramp; default the data range."),
    _Keyword("color", "Optional[ColorTF]", None, "ColorTF, optional",
             "Explicit colour transfer function (VTK semantics); overrides ``cmap``."),
    _Keyword("opacity", "Optional[OpacityTF]", None, "OpacityTF, optional",
             "Explicit opacity transfer function (VTK semantics); overrides the ramp of ``cmap``."),
    _Keyword("gradient_opacity", "Optional[OpacityTF]", None, "OpacityTF, optional",
             "Opacity factor by gradient magnitude (scalar units per mean voxel spacing)."),
    _Keyword("blend", "str", "composite", '{"composite", "mip", "minip", "average", "additive", "iso"}',
             "How samples along a ray combine. MIP/MinIP classify the extreme value; average and "
             "additive give VTK's grey images; ``iso`` draws the surfaces at ``iso`` values."),
    _Keyword("iso", "Union[float, Sequence[float], None]", None, "float or sequence of float",
             'Iso values for ``blend="iso"``.'),
    _Keyword("interpolation", "str", "linear", '{"linear", "nearest", "smooth"}',
             '``"smooth"`` is for label fields: smooth, correctly coloured region boundaries (the '
             "dominant label of the 8 neighbouring voxels by trilinear weight; see "
             "``docs/labels.md``), instead of nearest's staircases or classify-first's blurred colours."),
    _Keyword("classify_first", "Optional[bool]", None, "bool, optional",
             "Classify the 8 neighbouring voxels, then interpolate colours (default for labels), "
             "instead of interpolating the scalar first (default for continuous data)."),
    _Keyword("shade", "bool", False, "bool", "Phong shading with a headlight."),
    _Keyword("ambient", "float", 0.1, "float", "Phong ambient coefficient (VTK's default 0.1)."),
    _Keyword("diffuse", "float", 0.7, "float", "Phong diffuse coefficient (VTK's default 0.7)."),
    _Keyword("specular", "float", 0.2, "float", "Phong specular coefficient (VTK's default 0.2)."),
    _Keyword("specular_power", "float", 10.0, "float", "Phong specular exponent (VTK's default 10)."),
    _Keyword("opacity_unit_distance", "float", 1.0, "float",
             "World distance over which opacity is the transfer function's value (VTK default 1)."),
    _Keyword("crop", "Any", None, "((i0, i1), (j0, j1), (k0, k1)), optional",
             "Only the part inside this box of the volume's voxel index coordinates is drawn."),
)

_DRAWING_MARKER = "<drawing keywords>"


def _drawing_doc(doc: str) -> str:
    """``doc`` with its ``<drawing keywords>`` line replaced by the keywords' numpy-doc entries,
    at that line's indentation."""
    out = []
    for line in doc.splitlines():
        if line.strip() != _DRAWING_MARKER:
            out.append(line)
            continue
        indent = line[: len(line) - len(line.lstrip())]
        for k in DRAWING_KEYWORDS:
            out.append(f"{indent}{k.name} : {k.kind}")
            out.extend(f"{indent}    {text}" for text in textwrap.wrap(k.doc, 96 - len(indent)))
    return "\n".join(out) + ("\n" if doc.endswith("\n") else "")


def _drawing_keywords(func: Callable[..., Any]) -> Callable[..., Any]:
    """Gives ``func`` (which takes the drawing keywords as ``**drawing``) the keywords of
    :data:`DRAWING_KEYWORDS` as keyword-only parameters in its signature (after its positional
    ones) and its docstring (at its ``<drawing keywords>`` line), and calls it with every one of
    them filled in (the defaults where not given); an unknown keyword is a TypeError as usual."""
    sig = inspect.signature(func)
    params = list(sig.parameters.values())
    positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    own = [p for p in params if p.kind is p.KEYWORD_ONLY]
    drawing = [inspect.Parameter(k.name, inspect.Parameter.KEYWORD_ONLY, default=k.default, annotation=k.annotation)
               for k in DRAWING_KEYWORDS]
    accepted = {p.name for p in own} | {k.name for k in DRAWING_KEYWORDS}
    defaults = {k.name: k.default for k in DRAWING_KEYWORDS}

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        for key in kwargs:
            if key not in accepted:
                raise TypeError(f"{func.__qualname__}() got an unexpected keyword argument {key!r}")
        return func(*args, **{**defaults, **kwargs})

    wrapper.__signature__ = sig.replace(parameters=positional + drawing + own)  # type: ignore[attr-defined]
    if func.__doc__:
        wrapper.__doc__ = _drawing_doc(func.__doc__)
    return wrapper


def _planes(clip_planes: Iterable[Any], what: str = "clip plane") -> list:
    out = []
    for n, plane in enumerate(clip_planes):
        try:
            flat = np.asarray(plane, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            flat = np.zeros(0)
        if flat.shape != (6,):
            raise VoxrayError(f"{what} {n} = {plane!r} must be (origin, normal) or 6 numbers ox,oy,oz,nx,ny,nz")
        if not np.all(np.isfinite(flat)):
            raise VoxrayError(f"{what} {n} = {plane!r} has non-finite values (NaN or infinity)")
        out.append(flat.tolist())
    return out


def _box(box: Any, what: str, hint: str) -> Optional[list]:
    if box is None:
        return None
    try:
        flat = np.asarray(box, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        flat = np.zeros(0)
    if flat.shape != (6,):
        raise VoxrayError(f"{what} {box!r} must be {hint}")
    if not np.all(np.isfinite(flat)):
        raise VoxrayError(f"{what} {box!r} has non-finite values (NaN or infinity)")
    return flat.tolist()


def _transform(transform: Any) -> Optional[list]:
    if transform is None:
        return None
    try:
        m = np.asarray(transform, dtype=np.float64)
    except (TypeError, ValueError):
        raise VoxrayError(f"transform {transform!r} must be a 4x4 matrix of numbers") from None
    if m.shape != (4, 4):
        raise VoxrayError(f"transform must be a 4x4 matrix (row-major), got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise VoxrayError(f"transform has non-finite entries: {m.tolist()}")
    if not np.allclose(m[3], (0, 0, 0, 1)):
        raise VoxrayError(f"transform must be affine: its last row is {m[3].tolist()}, not [0, 0, 0, 1]")
    if abs(np.linalg.det(m[:3, :3])) < 1e-12:
        raise VoxrayError(f"transform is singular (its 3x3 part has determinant {np.linalg.det(m[:3, :3]):.3g})")
    return m.tolist()


def check_labels_fit(volume: Volume, table: LabelTable, *, table_name: str = "the label table") -> None:
    """The one rule for a label table on a volume (the API, the CLI and scene files): the volume
    holds integer ids, and when the table lists ids (other than its background) at least one of
    them occurs in the volume: a table with none is the wrong table, not a request for fallback
    colours (a table listing no ids draws every label in the fallback palette, on purpose).

    Examples
    --------
    >>> import numpy as np, voxray
    >>> vol = voxray.Volume(np.array([0, 1, 2, 2], np.uint8).reshape(1, 2, 2))
    >>> check_labels_fit(vol, voxray.LabelTable({2: (1, 0, 0)}))
    >>> check_labels_fit(vol, voxray.LabelTable({7: (1, 0, 0), 9: (0, 1, 0)}))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    voxray.errors.VoxrayError: none of the 2 ids in the label table (7, 9) occur in the 2x2x1 volume (its ids: 0, 1, 2)...
    """
    present = volume._label_values()
    listed = set(table.labels()) - ({table._background} if table._background is not None else set())
    if listed and not listed & set(present.tolist()):
        ids = sorted(listed)
        shown = ", ".join(map(str, ids[:8])) + (", ..." if len(ids) > 8 else "")
        values = ", ".join(map(str, present[:8].tolist())) + (", ..." if len(present) > 8 else "")
        raise VoxrayError(f"none of the {len(ids)} ids in {table_name} ({shown}) occur in {volume._describe()} "
                          f"(its ids: {values}): is it the right table?")


class Mask:
    """Hides a layer where another layer's label is (or is not) in a set.

    Parameters
    ----------
    source : Layer or int
        The label layer (an entry of the same scene, visible or not), or its index in the list.
    show : iterable of int, optional
        Show the masked layer only where the label is one of these.
    hide : iterable of int, optional
        Hide the masked layer where the label is one of these. Give exactly one of ``show``/``hide``.

    The label at a point is the nearest voxel's; outside the label layer no label is in the set.

    Examples
    --------
    >>> import numpy as np, voxray
    >>> seg = voxray.Layer(voxray.Volume(np.ones((4, 4, 4), np.uint8)), visible=False)
    >>> ct = voxray.Layer(voxray.Volume(np.random.default_rng(0).random((4, 4, 4))), mask=voxray.Mask(seg, hide=[1]))
    >>> ct.mask.hide_ids
    (1,)
    """

    def __init__(self, source: Union["Layer", int], *, show: Optional[Iterable[int]] = None,
                 hide: Optional[Iterable[int]] = None):
        if (show is None) == (hide is None):
            raise VoxrayError("Mask needs exactly one of show=[ids] or hide=[ids]")
        if not isinstance(source, (Layer, int)) or isinstance(source, bool):
            raise VoxrayError(f"Mask source must be a voxray.Layer of the scene or its index, got {type(source).__name__}")
        ids = list(show if show is not None else hide)  # type: ignore[arg-type]
        if not ids:
            raise VoxrayError("Mask needs at least one label id")
        clean = []
        for v in ids:
            clean.append(label_id(v, "Mask label"))
        self.source = source
        self.show_inside = show is not None
        self.ids: Tuple[int, ...] = tuple(clean)

    @property
    def show_ids(self) -> Optional[Tuple[int, ...]]:
        return self.ids if self.show_inside else None

    @property
    def hide_ids(self) -> Optional[Tuple[int, ...]]:
        return None if self.show_inside else self.ids

    def _resolve(self, layers: Sequence["Layer"], own: int) -> Tuple[int, list, bool]:
        if isinstance(self.source, Layer):
            # A frame's layer of a multiscale proxy stands for the proxy's layer (voxray._engine).
            matches = [n for n, layer in enumerate(layers)
                       if layer is self.source or getattr(layer, "_stands_for", None) is self.source]
            if not matches:
                raise VoxrayError(
                    f"layer {own}: its mask's source layer is not part of the scene; add it (visible=False to only mask)"
                )
            index = matches[0]
        else:
            index = self.source
            if not 0 <= index < len(layers):
                raise VoxrayError(f"layer {own}: mask refers to layer {index} but the scene has {len(layers)} layers")
        if index == own:
            raise VoxrayError(f"layer {own}: a layer cannot mask itself")
        return index, list(self.ids), self.show_inside

    def __repr__(self) -> str:
        kind = "show" if self.show_inside else "hide"
        return f"Mask({kind}={list(self.ids)})"


class Layer:
    """One volume of a scene and how it is drawn.

    The drawing keywords (``labels`` to ``crop``) are those of :func:`voxray.render`, declared once
    in :data:`DRAWING_KEYWORDS`.

    Parameters
    ----------
    volume : Volume
        The voxels (shared, never copied: several layers may use one volume).
    <drawing keywords>
    clip_planes : iterable of (origin, normal)
        World planes for this layer only; the half-space the normal points into is kept.
    transform : 4x4, optional
        A ``world_from_volume`` applied on top of the volume's own (row-major, affine).
    mask : Mask, optional
        Hide this layer by the labels of another layer.
    visible : bool
        A hidden layer is not drawn but can still be a mask.
    name : str, optional

    Examples
    --------
    >>> import numpy as np, voxray
    >>> vol = voxray.Volume(np.random.default_rng(0).random((16, 16, 16), dtype=np.float32))
    >>> moved = voxray.Layer(vol, cmap="magma", transform=[[1, 0, 0, 20], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    >>> [round(b) for b in moved.bounds]
    [20, 35, 0, 15, 0, 15]
    """

    @_drawing_keywords
    def __init__(
        self,
        volume: Volume,
        *,
        clip_planes: Iterable[Any] = (),
        transform: Any = None,
        mask: Optional[Mask] = None,
        visible: bool = True,
        name: Optional[str] = None,
        **drawing: Any,
    ):
        # A multiscale volume's proxy: the layer is checked and coloured as the frames of its
        # Multiscale are (`frame_layers`), which draw it in its place (voxray._engine).
        ms = getattr(volume, "_multiscale", None)
        self._frame_source: Optional[Tuple[Any, dict, dict]] = None
        if ms is not None:
            self._frame_source = (ms, dict(drawing), dict(clip_planes=clip_planes, transform=transform,
                                                          visible=visible, name=name))
            c = ms._drawn_channels(None)[0]
            fixed = lambda: ms._value_range(c)  # noqa: E731
            drawing = ms._layer_kwargs(c, 1, drawing, fixed, fixed)
        labels, cmap, range, color, opacity = (drawing[k] for k in ("labels", "cmap", "range", "color", "opacity"))
        blend, iso, interpolation, classify_first = (drawing[k] for k in ("blend", "iso", "interpolation",
                                                                          "classify_first"))
        gradient_opacity = drawing["gradient_opacity"]
        if not isinstance(volume, Volume):
            raise VoxrayError(f"volume must be a voxray.Volume (see voxray.read), got {type(volume).__name__}")
        if blend not in BLEND_MODES:
            raise VoxrayError(f"blend={blend!r}; choose one of {', '.join(BLEND_MODES)}")
        if interpolation not in INTERPOLATIONS:
            raise VoxrayError(f"interpolation={interpolation!r}; choose {', '.join(map(repr, INTERPOLATIONS))}")
        if interpolation == "smooth" and labels is None:
            raise VoxrayError("interpolation='smooth' is the label-aware mode: it needs labels=LabelTable(...)")
        if mask is not None and not isinstance(mask, Mask):
            raise VoxrayError(f"mask must be a voxray.Mask, got {type(mask).__name__}")
        iso_values = [] if iso is None else [float(v) for v in np.atleast_1d(np.asarray(iso, dtype=np.float64))]
        if blend == "iso" and not iso_values:
            raise VoxrayError("blend='iso' needs iso values, e.g. iso=500")

        kwargs: dict = {}
        if labels is not None:
            if not isinstance(labels, LabelTable):
                raise VoxrayError(f"labels must be a voxray.LabelTable, got {type(labels).__name__}")
            if color is not None or opacity is not None or cmap is not None or range is not None:
                raise VoxrayError("give either labels or color/opacity/cmap/range, not both")
            check_labels_fit(volume, labels)
            kwargs["labels"] = labels._entries()
            kwargs["label_missing_opacity"] = labels._missing_opacity()
            kwargs["label_gradient_opacity"] = labels._gradient_entries()
            if classify_first is None:
                classify_first = True
        elif cmap is None and range is None and color is None and opacity is None and blend == "composite":
            # Nothing says how to colour it: the automatic rule (voxray.auto), as everywhere.
            from .auto import auto_transfer

            auto = auto_transfer(volume)
            kwargs["color"] = [list(p) for p in auto.color.points]
            kwargs["opacity"] = [list(p) for p in auto.opacity.points]
        else:
            if range is not None:
                lo, hi = _check_range(range)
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
            color, opacity = _as_function(color, ColorTF, "color"), _as_function(opacity, OpacityTF, "opacity")
            kwargs["color"] = [list(p) for p in color.points]
            kwargs["opacity"] = [list(p) for p in opacity.points]
        if gradient_opacity is not None:
            gradient_opacity = _as_function(gradient_opacity, OpacityTF, "gradient_opacity")
            kwargs["gradient_opacity"] = [list(p) for p in gradient_opacity.points]
        kwargs.update(
            blend=blend,
            iso_values=iso_values,
            interpolation=interpolation,
            classify_first=bool(classify_first),
            shade=bool(drawing["shade"]),
            ambient=float(drawing["ambient"]),
            diffuse=float(drawing["diffuse"]),
            specular=float(drawing["specular"]),
            specular_power=float(drawing["specular_power"]),
            opacity_unit_distance=float(drawing["opacity_unit_distance"]),
            crop=_box(drawing["crop"], "crop", "((i0, i1), (j0, j1), (k0, k1)) in voxel index coordinates"),
            clip_planes=_planes(clip_planes),
            transform=_transform(transform),
            visible=bool(visible),
        )
        self.volume = volume
        self.labels = labels
        self.blend = blend
        self.mask = mask
        self.visible = bool(visible)
        self._stands_for: Optional["Layer"] = None  # the proxy layer a frame's layer replaces (voxray._engine)
        self.name = name if name is not None else volume.name
        self._kwargs = kwargs
        # Built now so that bad inputs fail here, naming the field; rebuilt with the mask's index
        # once the layer's place in a scene is known.
        self._layer = _core.Layer(volume._vol, **kwargs)

    @property
    def bounds(self) -> Tuple[float, ...]:
        """World bounds (xmin, xmax, ymin, ymax, zmin, zmax), the layer's transform applied."""
        if self._frame_source is not None:
            # A proxy's layer: the finest level's box (the coarsest level's voxel centres differ).
            from .outofcore import _level_bounds

            box = _level_bounds(self._frame_source[0].levels[0])
            corners = np.array([[x, y, z, 1.0] for x in box[0:2] for y in box[2:4] for z in box[4:6]])
            transform = self._kwargs["transform"]
            if transform is not None:
                corners = corners @ np.asarray(transform, dtype=np.float64).reshape(4, 4).T
            lo, hi = corners[:, :3].min(axis=0), corners[:, :3].max(axis=0)
            return (lo[0], hi[0], lo[1], hi[1], lo[2], hi[2])
        return tuple(self._layer.world_bounds)

    def _core_layer(self, layers: Sequence["Layer"], own: int) -> Any:
        if self.mask is None:
            return self._layer
        return _core.Layer(self.volume._vol, mask=self.mask._resolve(layers, own), **self._kwargs)

    def __repr__(self) -> str:
        what = f"labels={len(self.labels)}" if self.labels is not None else f"blend={self.blend!r}"
        name = f"{self.name!r}, " if self.name else ""
        return f"Layer({name}{self.volume.dims[0]}x{self.volume.dims[1]}x{self.volume.dims[2]} {self.volume.dtype}, {what})"


Layer.__doc__ = _drawing_doc(Layer.__doc__ or "")


def _as_function(value: Any, cls: type, name: str) -> Any:
    """A ColorTF/OpacityTF as given, or one made from its points (``[(x, r, g, b), ...]`` /
    ``[(x, a), ...]``); anything else is named."""
    if isinstance(value, cls):
        return value
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple, np.ndarray)):
        raise VoxrayError(f"{name} must be a voxray.{cls.__name__} or a list of its points, got {type(value).__name__}")
    return cls(value)
