"""Volumes and label tables to napari layers and back.

napari orders a layer's axes like its array, ``(z, y, x)`` for voxray's ``array[k, j, i]``, and maps
data to world as ``affine @ (translate + rotate @ (scale * index))``; voxray's
``world_from_volume @ (origin + direction @ (spacing * index))`` in ``(x, y, z)``. So ``scale`` and
``translate`` are the spacing and origin reversed, ``rotate`` the direction with its rows and columns
reversed, and ``affine`` the extra transform likewise: the same world position for every voxel.
"""

from __future__ import annotations

from typing import Any, Dict, Iterable, List, Optional, Tuple

import numpy as np

from ..errors import VoxrayError
from ..transfer import LabelTable
from ..volume import Volume

#: Where a layer from voxray keeps its label table (names and opacities napari has no place for).
LABELS_KEY = "voxray_labels"
#: (the values shown, the stored voxels, (slope, intercept)) of a rescaled volume (see layer_data).
RESCALE_KEY = "voxray_rescale"
#: Set on the layer of a patient image (``Volume.anatomical``: the default camera is Slicer's view).
ANATOMICAL_KEY = "voxray_anatomical"
_REVERSE3 = np.eye(3)[::-1]
_REVERSE4 = np.block([[_REVERSE3, np.zeros((3, 1))], [np.zeros((1, 3)), np.ones((1, 1))]])


def _rgba(table: LabelTable, label: int) -> Tuple[float, float, float, float]:
    if label not in table._colors:  # an id of the volume the table lacks: as voxray draws it
        if table.missing == "hide":
            return (0.0, 0.0, 0.0, 0.0)
        return (*LabelTable.fallback_color(label), 1.0)
    r, g, b, a = table.rgba(label)
    # napari's alpha is how strongly it displays a label, not voxray's opacity per unit distance:
    # a label voxray draws is fully coloured, a hidden one transparent.
    return (r, g, b, 1.0 if a > 0 else 0.0)


def to_napari_colormap(table: LabelTable, *, ids: Optional[Iterable[int]] = None) -> Any:
    """The napari ``DirectLabelColormap`` of a label table.

    Parameters
    ----------
    table : LabelTable
    ids : iterable of int, optional
        The ids in the volume. Those missing from the table get the colour voxray draws them with
        (:meth:`LabelTable.fallback_color`, or transparent with ``missing="hide"``); without ``ids``
        napari shows them transparent.

    Returns
    -------
    napari.utils.colormaps.DirectLabelColormap
        Hidden labels (the background included) are transparent, the others opaque.

    Examples
    --------
    >>> import voxray
    >>> from voxray.napari import to_napari_colormap
    >>> t = voxray.LabelTable({1: (1, 0, 0), 2: (0, 0, 1)})
    >>> cmap = to_napari_colormap(t, ids=[0, 1, 2, 7])
    >>> cmap.map(1).tolist(), cmap.map(0)[3].item()
    ([1.0, 0.0, 0.0, 1.0], 0.0)
    """
    from napari.utils.colormaps import DirectLabelColormap

    colors: Dict[Optional[int], Tuple[float, ...]] = {None: (0.0, 0.0, 0.0, 0.0)}
    for label in table.labels():
        colors[label] = _rgba(table, label)
    for label in ids if ids is not None else ():
        label = int(label)
        if label not in colors:
            colors[label] = _rgba(table, label)
    background = table._background if table._background is not None else 0
    return DirectLabelColormap(color_dict=colors, background_value=background)


def from_napari_colormap(colormap: Any, *, ids: Optional[Iterable[int]] = None, opacity: float = 1.0,
                         names: Optional[Dict[int, str]] = None) -> LabelTable:
    """A label table from a napari label colormap (direct or cyclic).

    Parameters
    ----------
    colormap : napari.utils.colormaps.LabelColormapBase
        A Labels layer's ``colormap``.
    ids : iterable of int, optional
        The ids to take colours for; required for a cyclic colormap (napari's default), which has no
        list of its own. A direct colormap gives the ids it names.
    opacity : float
        voxray's opacity (per unit distance) of every label napari shows; a label napari shows
        transparent is hidden.
    names : dict of int to str, optional

    Examples
    --------
    >>> import voxray
    >>> from voxray.napari import from_napari_colormap, to_napari_colormap
    >>> t = voxray.LabelTable({1: (1, 0, 0), 2: (0, 0.5, 1)}).hide(2)
    >>> back = from_napari_colormap(to_napari_colormap(t), opacity=0.5)
    >>> back.rgba(1), back.rgba(2)[3]
    ((1.0, 0.0, 0.0, 0.5), 0.0)
    """
    from napari.utils.colormaps import DirectLabelColormap

    background = int(getattr(colormap, "background_value", 0))
    if isinstance(colormap, DirectLabelColormap):
        wanted = sorted({int(k) for k in colormap.color_dict if k is not None} | {int(i) for i in ids or ()})
    elif ids is None:
        raise VoxrayError(f"a {type(colormap).__name__} lists no label ids; pass ids= (the volume's labels)")
    else:
        wanted = sorted({int(i) for i in ids})
    rgba = np.asarray(colormap.map(np.asarray(wanted, dtype=np.int64)), dtype=np.float64).reshape(-1, 4)
    colors = {label: tuple(float(c) for c in rgba[n, :3]) for n, label in enumerate(wanted)}
    table = LabelTable(colors, opacity=opacity, names=names, background=background)
    hidden = [label for n, label in enumerate(wanted) if rgba[n, 3] == 0 and label != background]
    return table.hide(hidden) if hidden else table


def layer_data(volume: Volume, *, labels: Optional[LabelTable] = None, name: Optional[str] = None) -> Tuple[Any, dict, str]:
    """napari's layer-data tuple ``(data, kwargs, "image" | "labels")`` for a volume.

    The layer sits where voxray draws the volume: ``scale``, ``translate``, ``rotate`` and ``affine``
    from its spacing, origin, direction and ``world_from_volume`` (module docstring). With ``labels``
    it is a Labels layer in the table's colours, the table kept in ``metadata["voxray_labels"]``.

    Examples
    --------
    >>> import numpy as np, voxray
    >>> from voxray.napari import layer_data
    >>> vol = voxray.Volume(np.zeros((2, 3, 4), np.uint8), spacing=(0.5, 1, 2), origin=(10, 20, 30))
    >>> data, kwargs, kind = layer_data(vol)
    >>> kind, kwargs["scale"], kwargs["translate"]
    ('image', (2.0, 1.0, 0.5), (30.0, 20.0, 10.0))
    """
    kwargs: Dict[str, Any] = {
        "name": name or volume.name or "volume",
        "scale": tuple(float(s) for s in volume.spacing[::-1]),
        "translate": tuple(float(o) for o in volume.origin[::-1]),
        "metadata": {},
    }
    if not np.array_equal(volume.direction, np.eye(3)):
        kwargs["rotate"] = _REVERSE3 @ volume.direction @ _REVERSE3
    if not np.array_equal(volume.world_from_volume, np.eye(4)):
        kwargs["affine"] = _REVERSE4 @ volume.world_from_volume @ _REVERSE4
    data = volume.stored_array if labels is not None else volume.array
    if getattr(volume, "anatomical", False):
        # A patient image: voxray's default camera is then 3D Slicer's anterior view; the volume
        # made back from the layer keeps it.
        kwargs["metadata"][ANATOMICAL_KEY] = True
    if labels is not None:
        kwargs["colormap"] = to_napari_colormap(labels, ids=volume._label_values())
        kwargs["metadata"][LABELS_KEY] = labels
        return data, kwargs, "labels"
    if volume.is_rescaled:
        # napari shows the values; voxray renders the stored integers with their scaling (its
        # classification differs from one of float values by rounding), so the layer keeps both.
        kwargs["metadata"][RESCALE_KEY] = (data, volume.stored_array, volume.rescale)
    lo, hi = volume.range
    kwargs["contrast_limits"] = (lo, hi if hi > lo else lo + 1)
    kwargs["colormap"] = "gray"
    kwargs["rendering"] = "mip"
    return data, kwargs, "image"


_LABEL_TYPES = (np.uint8, np.int8, np.uint16, np.int16, np.uint32, np.int32)


def _fit_labels(data: np.ndarray, name: str) -> np.ndarray:
    """A napari Labels array in a voxel type voxray renders (napari makes int64/uint64 arrays)."""
    if data.dtype in _LABEL_TYPES:
        return data
    if data.dtype.kind == "b":
        return data.view(np.uint8)
    if data.dtype.kind in "iu":
        lo, hi = int(data.min()), int(data.max())
        for dtype in _LABEL_TYPES:
            info = np.iinfo(dtype)
            if info.min <= lo and hi <= info.max:
                return data.astype(dtype)
        raise VoxrayError(f"layer {name!r}: label ids {lo}..{hi} do not fit int32 or uint32")
    raise VoxrayError(f"layer {name!r}: a Labels layer of {data.dtype}; voxray needs integer label ids")


def volume_from_layer(layer: Any) -> Tuple[Volume, Optional[LabelTable]]:
    """The voxray volume of a 3D napari Image or Labels layer, in the layer's world placement.

    Returns the volume and, for a Labels layer, its label table: the one it was read with
    (``metadata["voxray_labels"]``) or one made from its colormap (:func:`from_napari_colormap`).
    napari's int64 label arrays become the smallest integer type that holds their ids.

    Examples
    --------
    >>> import numpy as np, napari
    >>> from voxray.napari import volume_from_layer
    >>> layer = napari.layers.Labels(np.eye(4, dtype=np.int64)[None].repeat(3, 0), scale=(2, 1, 1))
    >>> volume, table = volume_from_layer(layer)
    >>> volume.dtype, volume.spacing, table.labels()
    (dtype('uint8'), (1.0, 1.0, 2.0), (0, 1))
    """
    from napari.layers import Labels

    name = str(layer.name)
    if layer.ndim != 3 or getattr(layer, "rgb", False) or getattr(layer, "multiscale", False):
        raise VoxrayError(f"layer {name!r}: voxray renders single-scale 3D scalar layers; this one has "
                          f"{layer.ndim} dimensions{' (RGB)' if getattr(layer, 'rgb', False) else ''}")
    data = np.asarray(layer.data)
    is_labels = isinstance(layer, Labels)
    if is_labels:
        data = _fit_labels(data, name)
    elif data.dtype.kind == "b" or data.dtype in (np.int64, np.uint64):
        data = data.astype(np.float32 if data.dtype.kind == "b" else np.float64)
    affine = _REVERSE4 @ np.asarray(layer.affine.affine_matrix, dtype=np.float64) @ _REVERSE4
    scaling: dict = {}
    kept = layer.metadata.get(RESCALE_KEY)
    if not is_labels and kept is not None and kept[0] is layer.data:
        # The values voxray read and the layer still shows: render its stored integers as voxray does.
        data, (slope, intercept) = kept[1], kept[2]
        scaling = {"rescale_slope": slope, "rescale_intercept": intercept}
    volume = Volume(data, **scaling, spacing=np.asarray(layer.scale, dtype=np.float64)[::-1],
                    origin=np.asarray(layer.translate, dtype=np.float64)[::-1],
                    direction=_REVERSE3 @ np.asarray(layer.rotate, dtype=np.float64) @ _REVERSE3,
                    world_from_volume=affine, name=name)
    volume.anatomical = bool(layer.metadata.get(ANATOMICAL_KEY, False))
    if not is_labels:
        return volume, None
    table = layer.metadata.get(LABELS_KEY)
    if not isinstance(table, LabelTable):
        table = from_napari_colormap(layer.colormap, ids=volume._label_values())
    return volume, table


def layers_to_render(layers: Iterable[Any]) -> List[Any]:
    """The visible 3D Image and Labels layers, bottom first (napari's drawing order)."""
    from napari.layers import Image, Labels

    return [layer for layer in layers if isinstance(layer, (Image, Labels)) and layer.visible and layer.ndim == 3
            and not getattr(layer, "rgb", False)]
