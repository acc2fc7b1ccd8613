"""Point clouds and surface meshes from volumes, in world coordinates.

:func:`export_points` writes the voxels selected by a value range or by labels as a point cloud
(XYZ, CSV, PTS, PLY, LAS, PCD) with the voxel value or label, and the label colour, as attributes.
:func:`export_mesh` extracts iso-value or per-label surfaces with scikit-image's marching cubes,
optionally smoothed (trimesh's Taubin filter) and decimated (``fast-simplification``), and writes
STL, PLY or OBJ through trimesh.

Both place everything with the volume's ``world_from_index`` (spacing, origin, direction and the
user transform ``world_from_volume``), so oblique and mirrored volumes come out where the renderer
draws them. Both write atomically: the file appears complete or not at all (a temporary file in the
same folder, renamed at the end), and an unsupported extension or an empty selection raises
:class:`~voxray.errors.VoxrayError` before anything is written. ``docs/export.md`` has the formats
and conventions.

The optional libraries (scikit-image, trimesh, fast-simplification, plyfile, laspy) are imported
only by the functions that need them: ``pip install voxray[export]``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from ._atomic import atomic_paths, check_target
from .errors import VoxrayError
from .transfer import LabelTable
from .volume import Volume

__all__ = ["export_points", "export_mesh", "MeshReport", "MeshPart", "POINT_FORMATS", "MESH_FORMATS",
           "select_voxels"]

PathLike = Union[str, "os.PathLike[str]"]
Label = Union[int, str]

#: Point-cloud formats by extension.
POINT_FORMATS: Dict[str, str] = {
    ".xyz": "ASCII x y z attribute [r g b], no header",
    ".csv": "comma-separated with a header line",
    ".pts": "Leica PTS: point count, then x y z intensity [r g b]",
    ".ply": "binary little-endian PLY (plyfile): double x, y, z, value or label, uchar red, green, blue",
    ".las": "ASPRS LAS 1.4 (laspy): point format 6/7, extra dimension value or label, 16-bit RGB",
    ".pcd": "PCL PCD v0.7, ASCII: x y z intensity|label rgb",
}
#: Mesh formats by extension (written by trimesh).
MESH_FORMATS: Dict[str, str] = {
    ".stl": "binary STL (no colours)",
    ".ply": "binary PLY with vertex colours",
    ".obj": "Wavefront OBJ with vertex colours",
}

_COORD_FMT = "%.10g"
# Marching cubes levels are offset by this (in value units, or of a label's 0/1 mask) from an exact
# tie: a 0/1 mask at 0.5 makes every ambiguous face's saddle test exactly 0, and skimage's
# Lewiner tables then resolve neighbouring cubes differently, leaving non-manifold edges. 2^-10
# is exact in float32 and moves the surface by at most a thousandth of a voxel.
_TIE = 2.0 ** -10


# ---------------------------------------------------------------------------------------------
# shared helpers


def _extension(path: PathLike, formats: Dict[str, str], what: str) -> str:
    ext = Path(os.fspath(path)).suffix.lower()
    if ext not in formats:
        got = f"extension {ext!r}" if ext else "no extension"
        raise VoxrayError(f"{os.fspath(path)}: {got} is not a supported {what} format; "
                          f"use one of {', '.join(formats)}")
    return ext


def _need(module: str, package: str) -> Any:
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise VoxrayError(f"this needs the {package!r} package: pip install {package} "
                          "(or pip install 'voxray[export]')") from None


def _fallback_rgb(label: int) -> Tuple[float, float, float]:
    """The renderer's colour for a label a table lacks (golden-angle hue, as the Rust core)."""
    h = math.fmod(label * 0.618033988749895, 1.0)
    h = (h + 1.0 if h < 0 else h) * 6.0
    s, v = 0.65, 0.95
    c = v * s
    x = c * (1.0 - abs(math.fmod(h, 2.0) - 1.0))
    r, g, b = [(c, x, 0.0), (x, c, 0.0), (0.0, c, x), (0.0, x, c), (x, 0.0, c), (c, 0.0, x)][min(int(h), 5)]
    m = v - c
    return (r + m, g + m, b + m)


def _label_rgb8(table: Optional[LabelTable], label: int) -> Tuple[int, int, int]:
    if table is not None and label in table.labels():
        rgb = table.rgba(label)[:3]
    else:
        rgb = _fallback_rgb(label)
    return tuple(int(round(c * 255.0)) for c in rgb)  # type: ignore[return-value]


def _resolve_labels(labels: Sequence[Label], table: Optional[LabelTable]) -> List[int]:
    out: List[int] = []
    for item in [labels] if isinstance(labels, (int, str, np.integer)) else labels:
        if isinstance(item, str):
            if table is None:
                raise VoxrayError(f"label {item!r} is a name; give a label table (a colour file) to name labels")
            matches = [k for k, v in table.names.items() if v == item]
            if not matches:
                raise VoxrayError(f"no label is named {item!r}; names: {', '.join(sorted(table.names.values()))}")
            out.extend(matches)
        elif isinstance(item, (bool, np.bool_)):
            raise VoxrayError(f"label {item!r} must be an integer id or a name")
        else:
            try:
                value = float(item)
            except (TypeError, ValueError):
                raise VoxrayError(f"label {item!r} must be an integer id or a name") from None
            if not value.is_integer():
                raise VoxrayError(f"label {item!r} must be an integer id")
            out.append(int(value))
    if not out:
        raise VoxrayError("labels is empty; give at least one label id or name")
    return sorted(set(out))


def _check_range(range: Sequence[float]) -> Tuple[float, float]:
    try:
        lo, hi = (float(v) for v in range)
    except (TypeError, ValueError):
        raise VoxrayError(f"range {range!r} must be two numbers (lo, hi)") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise VoxrayError(f"range ({lo:g}, {hi:g}) must be finite with lo <= hi")
    return lo, hi


def _volume(volume: Any) -> Volume:
    if not isinstance(volume, Volume):
        raise VoxrayError(f"volume must be a voxray.Volume (see voxray.read), got {type(volume).__name__}")
    return volume


def _describe(volume: Volume) -> str:
    return f"volume {volume.name!r}" if volume.name else "the volume"


# ---------------------------------------------------------------------------------------------
# selection


def select_voxels(volume: Volume, *, range: Optional[Sequence[float]] = None,
                  labels: Optional[Sequence[Label]] = None,
                  label_table: Optional[LabelTable] = None) -> np.ndarray:
    """The voxels a point export selects, as a boolean mask shaped like ``volume.array`` (k, j, i).

    ``range=(lo, hi)`` selects ``lo <= value <= hi``; ``labels`` selects voxels equal to any of
    the ids (names are looked up in ``label_table``); with neither, every non-zero voxel.

    Examples
    --------
    >>> import numpy as np, voxray
    >>> vol = voxray.Volume(np.arange(24, dtype=np.uint8).reshape(2, 3, 4))
    >>> int(select_voxels(vol, range=(5, 9)).sum()), int(select_voxels(vol, labels=[0, 23]).sum())
    (5, 2)
    """
    volume = _volume(volume)
    a = volume.array
    if range is not None and labels is not None:
        raise VoxrayError("give either range or labels, not both")
    if range is not None:
        lo, hi = _check_range(range)
        return (a >= lo) & (a <= hi)
    if labels is not None:
        ids = _resolve_labels(labels, label_table)
        return np.isin(a, np.asarray(ids, dtype=np.float64) if a.dtype.kind == "f" else ids)
    return a != 0


def _selection_text(volume: Volume, range: Optional[Sequence[float]], labels: Optional[Sequence[Label]]) -> str:
    lo, hi = volume.range
    if range is not None:
        r = _check_range(range)
        return f"no voxel of {_describe(volume)} lies in the range [{r[0]:g}, {r[1]:g}] (its values span [{lo:g}, {hi:g}])"
    if labels is not None:
        shown = labels if not isinstance(labels, (int, str)) else [labels]
        return f"no voxel of {_describe(volume)} has label {', '.join(map(str, shown))} (its values span [{lo:g}, {hi:g}])"
    return f"every voxel of {_describe(volume)} is 0; give range=(lo, hi) or labels=[...] to select voxels"


def _subsample(idx: np.ndarray, subsample: Union[int, float, None], rng: np.random.Generator) -> np.ndarray:
    if subsample is None:
        return idx
    if isinstance(subsample, (bool, np.bool_)):
        raise VoxrayError(f"subsample={subsample!r}: give a fraction in (0, 1] or an integer step N >= 1")
    if isinstance(subsample, (int, np.integer)):
        if subsample < 1:
            raise VoxrayError(f"subsample={subsample}: an integer step must be >= 1 (every N-th voxel)")
        return idx[::int(subsample)]
    try:
        f = float(subsample)
    except (TypeError, ValueError):
        raise VoxrayError(f"subsample={subsample!r}: give a fraction in (0, 1] or an integer step N >= 1") from None
    if not 0.0 < f <= 1.0:
        raise VoxrayError(f"subsample={subsample!r}: a fraction must lie in (0, 1]; give an int for every N-th voxel")
    n = max(1, int(round(f * idx.size)))
    if n >= idx.size:
        return idx
    return np.sort(rng.choice(idx, size=n, replace=False))


# ---------------------------------------------------------------------------------------------
# point clouds


@dataclass
class _Cloud:
    xyz: np.ndarray                 # (n, 3) float64 world
    attr_name: str                  # "value" or "label"
    attr: np.ndarray                # (n,) in the volume's type (value) or int64 (label)
    rgb: Optional[np.ndarray]       # (n, 3) uint8 or None


def export_points(
    volume: Volume,
    path: PathLike,
    *,
    range: Optional[Sequence[float]] = None,
    labels: Optional[Sequence[Label]] = None,
    label_table: Optional[LabelTable] = None,
    cmap: Optional[str] = None,
    subsample: Union[int, float, None] = None,
    jitter: str = "center",
    seed: int = 0,
) -> int:
    """Writes the selected voxels as a point cloud in world coordinates; returns the point count.

    Parameters
    ----------
    volume : Volume
    path : str or os.PathLike
        The output; its extension picks the format: ``.xyz``, ``.csv``, ``.pts``, ``.ply``,
        ``.las`` or ``.pcd`` (see :data:`POINT_FORMATS` and ``docs/export.md``).
    range : (lo, hi), optional
        Select voxels with ``lo <= value <= hi`` (inclusive).
    labels : sequence of int or str, optional
        Select voxels whose value is one of these label ids (names are looked up in
        ``label_table``). With neither ``range`` nor ``labels``, every non-zero voxel is selected.
    label_table : LabelTable, optional
        Names and colours of the labels. A point's colour is its label's colour here; ids the table
        lacks (or all ids, without a table) get the renderer's fallback colour. Giving a table (or
        ``labels``) makes the attribute a ``label`` (integer) instead of a ``value``.
    cmap : str, optional
        For value exports: colour the points with this matplotlib colormap over ``range`` (or the
        data range). Without it (and without labels) the points carry no colour.
    subsample : int or float, optional
        An ``int`` N >= 1 keeps every N-th selected voxel in memory order (x fastest; deterministic);
        a ``float`` in (0, 1] keeps that fraction, drawn at random without replacement with
        ``seed`` (at least one point). ``None`` keeps all.
    jitter : {"center", "random"}
        ``"center"`` puts each point exactly on its voxel centre (voxels are point samples at
        integer indices); ``"random"`` moves it uniformly within the voxel's cell, up to half a
        voxel along each index axis (so within the oblique cell for a tilted volume).
    seed : int
        Seed of the random subsampling and jitter.

    Returns
    -------
    int
        The number of points written.

    Raises
    ------
    VoxrayError
        Unsupported extension (the message lists the supported ones), an empty selection, or bad
        options; nothing is written then.

    Examples
    --------
    >>> import numpy as np, voxray, tempfile, os
    >>> a = np.zeros((4, 5, 6), np.uint8); a[1:3, 2:4, 1:5] = 7
    >>> vol = voxray.Volume(a, spacing=(0.5, 0.5, 2.0), origin=(10, 0, 0))
    >>> out = os.path.join(tempfile.mkdtemp(), "label7.csv")
    >>> voxray.export_points(vol, out, labels=[7])
    16
    >>> from pathlib import Path
    >>> Path(out).read_text().splitlines()[0]
    'x,y,z,label,red,green,blue'
    """
    volume = _volume(volume)
    path = Path(os.fspath(path))
    ext = _extension(path, POINT_FORMATS, "point-cloud")
    if jitter not in ("center", "random"):
        raise VoxrayError(f"jitter={jitter!r}; choose 'center' or 'random'")
    if label_table is not None and not isinstance(label_table, LabelTable):
        raise VoxrayError(f"label_table must be a voxray.LabelTable, got {type(label_table).__name__}")
    if cmap is not None and (labels is not None or label_table is not None):
        raise VoxrayError("cmap colours value exports; labels take their colours from the label table")
    check_target(path)
    if ext == ".las":
        _need("laspy", "laspy")
    elif ext == ".ply":
        _need("plyfile", "plyfile")

    mask = select_voxels(volume, range=range, labels=labels, label_table=label_table)
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        raise VoxrayError(f"{path}: {_selection_text(volume, range, labels)}; nothing was written")
    rng = np.random.default_rng(seed)
    idx = _subsample(idx, subsample, rng)

    a = volume.array
    k, j, i = np.unravel_index(idx, a.shape)
    ijk = np.stack([i, j, k], axis=1).astype(np.float64)
    if jitter == "random":
        ijk += rng.uniform(-0.5, 0.5, size=ijk.shape)
    w = volume.world_from_index
    xyz = ijk @ w[:3, :3].T + w[:3, 3]

    values = a.reshape(-1)[idx]
    rgb: Optional[np.ndarray] = None
    if labels is not None or label_table is not None:
        if a.dtype.kind == "f" and not np.all(np.mod(values, 1) == 0):
            raise VoxrayError("label exports need integer voxel values; this selection has fractional values")
        attr_name, attr = "label", values.astype(np.int64)
        ids, inverse = np.unique(attr, return_inverse=True)
        palette = np.array([_label_rgb8(label_table, int(v)) for v in ids], dtype=np.uint8).reshape(-1, 3)
        rgb = palette[inverse.reshape(-1)]
    else:
        attr_name, attr = "value", values
        if cmap is not None:
            from .transfer import ColorTF

            lo, hi = _check_range(range) if range is not None else volume.range
            if hi <= lo:
                hi = lo + 1.0
            tf = ColorTF.from_cmap(cmap, (lo, hi))
            rgb = np.round(np.clip(tf(values.astype(np.float64)), 0, 1) * 255).astype(np.uint8)
    cloud = _Cloud(xyz=xyz, attr_name=attr_name, attr=attr, rgb=rgb)
    writer = _POINT_WRITERS[ext]
    with atomic_paths([path]) as (tmp,):
        writer(tmp, cloud, volume)
    return int(xyz.shape[0])


def _ascii(f: Any, cloud: _Cloud, sep: str, *, packed_rgb: bool = False) -> None:
    """Writes the rows ``x y z attribute [r g b]`` (or ``[rgb]`` packed into one integer)."""
    cols = [cloud.xyz, cloud.attr.reshape(-1, 1).astype(np.float64)]
    if cloud.attr.dtype.kind in "iub":
        attr_fmt = "%d"
    else:
        attr_fmt = "%.9g" if cloud.attr.dtype.itemsize <= 4 else "%.17g"
    fmts = [_COORD_FMT] * 3 + [attr_fmt]
    if cloud.rgb is not None:
        c = cloud.rgb.astype(np.int64)
        if packed_rgb:
            cols.append(((c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]).reshape(-1, 1).astype(np.float64))
            fmts.append("%d")
        else:
            cols.append(c.astype(np.float64))
            fmts += ["%d"] * 3
    table = np.hstack(cols)
    chunk = 1 << 16
    for start in range(0, table.shape[0], chunk):
        np.savetxt(f, table[start:start + chunk], fmt=fmts, delimiter=sep)


def _write_xyz(tmp: Path, cloud: _Cloud, volume: Volume) -> None:
    with open(tmp, "w", encoding="ascii", newline="\n") as f:
        _ascii(f, cloud, " ")


def _write_csv(tmp: Path, cloud: _Cloud, volume: Volume) -> None:
    header = ["x", "y", "z", cloud.attr_name] + (["red", "green", "blue"] if cloud.rgb is not None else [])
    with open(tmp, "w", encoding="ascii", newline="\n") as f:
        f.write(",".join(header) + "\n")
        _ascii(f, cloud, ",")


def _write_pts(tmp: Path, cloud: _Cloud, volume: Volume) -> None:
    with open(tmp, "w", encoding="ascii", newline="\n") as f:
        f.write(f"{cloud.xyz.shape[0]}\n")
        _ascii(f, cloud, " ")


def _write_pcd(tmp: Path, cloud: _Cloud, volume: Volume) -> None:
    # PCL's PCD v0.7, ASCII. x, y, z as F 4 (PCL's point types); the attribute as 'intensity'
    # (F 4, as pcl::PointXYZI) or 'label' (U 4, or I 4 with negative ids, as pcl::PointXYZRGBL);
    # the colour as one 'rgb' field packed 0x00RRGGBB. In ASCII it is the unsigned integer
    # (TYPE U 4), which PCL, Open3D and CloudCompare unpack; PCL's float 'rgb' would need the
    # integer's bits as a (mostly denormal) float in text.
    n = cloud.xyz.shape[0]
    if cloud.attr_name == "label":
        attr_field, attr_type = "label", ("I" if cloud.attr.min() < 0 else "U")
        out = cloud
    else:
        attr_field, attr_type = "intensity", "F"
        out = _Cloud(xyz=cloud.xyz, attr_name=attr_field, attr=cloud.attr.astype(np.float32), rgb=cloud.rgb)
    fields, types = ["x", "y", "z", attr_field], ["F", "F", "F", attr_type]
    if cloud.rgb is not None:
        fields.append("rgb")
        types.append("U")
    header = [
        "# .PCD v0.7 - Point Cloud Data file format (written by voxray)",
        "VERSION 0.7",
        "FIELDS " + " ".join(fields),
        "SIZE " + " ".join(["4"] * len(fields)),
        "TYPE " + " ".join(types),
        "COUNT " + " ".join(["1"] * len(fields)),
        f"WIDTH {n}",
        "HEIGHT 1",
        "VIEWPOINT 0 0 0 1 0 0 0",
        f"POINTS {n}",
        "DATA ascii",
    ]
    with open(tmp, "w", encoding="ascii", newline="\n") as f:
        f.write("\n".join(header) + "\n")
        _ascii(f, out, " ", packed_rgb=True)


def _write_ply(tmp: Path, cloud: _Cloud, volume: Volume) -> None:
    from plyfile import PlyData, PlyElement

    attr = cloud.attr if cloud.attr_name == "value" else cloud.attr.astype(np.int32)
    dtype = [("x", "f8"), ("y", "f8"), ("z", "f8"), (cloud.attr_name, attr.dtype.newbyteorder("<").str)]
    if cloud.rgb is not None:
        dtype += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    rec = np.empty(cloud.xyz.shape[0], dtype=dtype)
    rec["x"], rec["y"], rec["z"] = cloud.xyz[:, 0], cloud.xyz[:, 1], cloud.xyz[:, 2]
    rec[cloud.attr_name] = attr
    if cloud.rgb is not None:
        rec["red"], rec["green"], rec["blue"] = cloud.rgb[:, 0], cloud.rgb[:, 1], cloud.rgb[:, 2]
    comments = ["written by voxray: voxel centres in world coordinates"]
    if volume.name:
        comments.append(f"source {os.path.basename(str(volume.name))}")
    PlyData([PlyElement.describe(rec, "vertex")], text=False, byte_order="<", comments=comments).write(str(tmp))


def _las_scale(xyz: np.ndarray, volume: Volume) -> Tuple[np.ndarray, float]:
    """Offset (floor of the minimum) and one scale for LAS's int32 coordinates: 1/1000 of the
    smallest world voxel spacing rounded down to a power of ten, coarser only if the extent needs it."""
    offset = np.floor(xyz.min(axis=0))
    extent = float(np.max(xyz.max(axis=0) - offset)) if xyz.size else 0.0
    w = volume.world_from_index[:3, :3]
    spacing = float(np.min(np.linalg.norm(w, axis=0)))
    scale = 10.0 ** math.floor(math.log10(spacing * 1e-3)) if spacing > 0 else 1e-3
    while extent / scale > 2.0e9:
        scale *= 10.0
    return offset, scale


def _write_las(tmp: Path, cloud: _Cloud, volume: Volume) -> None:
    import laspy

    has_rgb = cloud.rgb is not None
    header = laspy.LasHeader(point_format=7 if has_rgb else 6, version="1.4")
    header.generating_software = "voxray"
    if cloud.attr_name == "label":
        attr = cloud.attr.astype(np.int32)
        header.add_extra_dim(laspy.ExtraBytesParams(name="label", type=np.int32, description="voxel label id"))
    else:
        attr = cloud.attr
        header.add_extra_dim(laspy.ExtraBytesParams(name="value", type=attr.dtype, description="voxel value"))
    offset, scale = _las_scale(cloud.xyz, volume)
    header.offsets = offset
    header.scales = np.array([scale, scale, scale])
    las = laspy.LasData(header)
    las.x, las.y, las.z = cloud.xyz[:, 0], cloud.xyz[:, 1], cloud.xyz[:, 2]
    las[cloud.attr_name] = attr
    if has_rgb:
        c16 = cloud.rgb.astype(np.uint16) * 257  # type: ignore[union-attr]
        las.red, las.green, las.blue = c16[:, 0], c16[:, 1], c16[:, 2]
    with open(tmp, "wb") as f:
        las.write(f, do_compress=False)


_POINT_WRITERS = {".xyz": _write_xyz, ".csv": _write_csv, ".pts": _write_pts, ".ply": _write_ply,
                  ".las": _write_las, ".pcd": _write_pcd}


# ---------------------------------------------------------------------------------------------
# meshes


@dataclass(frozen=True)
class MeshPart:
    """One surface of a mesh export: a label's or an iso value's.

    Attributes
    ----------
    label : int or None
        The label id (label surfaces).
    iso : float or None
        The iso value (iso surfaces; label surfaces use 0.5 on the label's mask).
    name : str or None
        The label's name from the table.
    vertices, faces : int
    watertight : bool
        Every edge is shared by exactly two faces with consistent winding (a closed surface).
    volume : float
        Enclosed volume in world units³ (positive: the normals point outward). Meaningful when
        ``watertight``.
    area : float
        Surface area in world units².
    path : Path or None
        The file this part was written to, when parts go to separate files.
    """

    label: Optional[int]
    iso: Optional[float]
    name: Optional[str]
    vertices: int
    faces: int
    watertight: bool
    volume: float
    area: float
    path: Optional[Path] = None


@dataclass(frozen=True)
class MeshReport:
    """What :func:`export_mesh` wrote.

    Attributes
    ----------
    paths : tuple of Path
        The file(s) written.
    parts : tuple of MeshPart
        One per label or iso value, in order.
    vertices, faces : int
        Totals over the parts.
    watertight : bool
        Every part is watertight.
    volume, area : float
        Totals over the parts (world units).
    bounds : (xmin, xmax, ymin, ymax, zmin, zmax)
        World bounds of all parts.
    missing : tuple of int
        Requested labels that do not occur in the volume (no surface).
    mesh : trimesh.Trimesh
        The parts together, as written (one mesh, parts not merged).
    """

    paths: Tuple[Path, ...]
    parts: Tuple[MeshPart, ...]
    vertices: int
    faces: int
    watertight: bool
    volume: float
    area: float
    bounds: Tuple[float, float, float, float, float, float]
    missing: Tuple[int, ...] = ()
    mesh: Any = field(default=None, repr=False, compare=False)


def _marching_cubes_capped(field_kji: np.ndarray, level: float, pad_value: float) -> Tuple[np.ndarray, np.ndarray]:
    """Marching cubes of ``field_kji`` (k, j, i) at ``level``, closed at the array's faces.

    The field is padded by one voxel of ``pad_value`` (< level) so surfaces that reach the
    boundary get a cap; the cap's vertices, which lie between the pad and the first voxel, are
    moved onto the boundary voxels (clamped into [0, n-1]), so the surface never leaves the volume
    and a region filling the volume becomes exactly its box. Returns vertices in continuous
    index coordinates (i, j, k) and faces wound counter-clockwise seen from outside (the side
    below ``level``).
    """
    from skimage.measure import marching_cubes

    padded = np.pad(field_kji, 1, mode="constant", constant_values=pad_value)
    verts, faces, _normals, _values = marching_cubes(padded, level=level, allow_degenerate=False)
    verts = np.clip(verts.astype(np.float64) - 1.0, 0.0, np.array(field_kji.shape, dtype=np.float64) - 1.0)
    # skimage's faces enclose the higher values with a negative signed volume in (k, j, i) order;
    # reversing the axes to (i, j, k), an odd permutation, makes them outward (positive volume).
    return verts[:, ::-1].copy(), faces.astype(np.int64)


def _clean(trimesh: Any, verts: np.ndarray, faces: np.ndarray) -> Any:
    mesh = trimesh.Trimesh(vertices=verts, faces=faces, process=True)  # merges the clamped duplicates
    f = mesh.faces
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    if not keep.all():
        mesh.update_faces(keep)
        mesh.remove_unreferenced_vertices()
    return mesh


def export_mesh(
    volume: Volume,
    path: PathLike,
    *,
    iso: Union[float, Sequence[float], None] = None,
    labels: Union[Sequence[Label], str, None] = None,
    label_table: Optional[LabelTable] = None,
    smooth: int = 0,
    decimate: Optional[float] = None,
) -> MeshReport:
    """Extracts iso-value or per-label surfaces with marching cubes and writes STL, PLY or OBJ.

    Marching cubes runs in voxel index space and the vertices are then mapped with
    ``volume.world_from_index``, so spacing, origin, direction (oblique or mirrored) and
    ``world_from_volume`` are all applied exactly. Surfaces are closed where they meet the volume's
    boundary (capped on the boundary voxels), faces are wound so the normals point outward (out of
    the region above ``iso``, out of the label) whatever the sign of the transform's determinant,
    and each part's watertightness and enclosed volume are reported.

    Parameters
    ----------
    volume : Volume
    path : str or os.PathLike
        ``.stl``, ``.ply`` or ``.obj``. A path containing ``{label}`` (or ``{name}``, ``{iso}``)
        writes one file per part, e.g. ``"organs/{label}_{name}.stl"``; otherwise all parts go into
        one file.
    iso : float or sequence of float, optional
        Iso value(s): the surface enclosing the voxels with values above it (at or above it for
        integer voxel types).
    labels : sequence of int or str, or "all", optional
        Label ids (or names from ``label_table``): one surface per label, around its voxels (the
        0.5 level of its mask). ``"all"`` takes every non-zero value that occurs.
    label_table : LabelTable, optional
        Names and colours (vertex colours in PLY/OBJ; the renderer's fallback colour otherwise).
    smooth : int
        Iterations of Taubin smoothing (trimesh, lambda 0.5, mu -0.53), which smooths the staircase of
        label surfaces while keeping the volume; 0 (default) leaves the marching-cubes surface.
        10-30 suit label fields.
    decimate : float, optional
        Fraction of the faces to remove, in [0, 1), with ``fast-simplification`` (quadric edge
        collapse), e.g. 0.9 keeps about a tenth.

    Returns
    -------
    MeshReport
        Counts, watertightness, enclosed volume, area and bounds per part and in total.

    Raises
    ------
    VoxrayError
        Unsupported extension (listing the supported ones), nothing to extract (an iso value
        outside the data, labels that do not occur), or bad options; nothing is written then.

    Examples
    --------
    >>> import numpy as np, voxray, tempfile, os
    >>> z, y, x = np.mgrid[:32, :32, :32]
    >>> ball = (((x - 15.5) ** 2 + (y - 15.5) ** 2 + (z - 15.5) ** 2) <= 10 ** 2).astype(np.uint8)
    >>> vol = voxray.Volume(ball, spacing=(0.5, 0.5, 0.5))
    >>> rep = voxray.export_mesh(vol, os.path.join(tempfile.mkdtemp(), "ball.stl"), labels=[1], smooth=10)
    >>> rep.watertight, abs(rep.volume / (4 / 3 * np.pi * 5 ** 3) - 1) < 0.02
    (True, True)
    """
    volume = _volume(volume)
    path = Path(os.fspath(path))
    ext = _extension(path, MESH_FORMATS, "mesh")
    if (iso is None) == (labels is None):
        raise VoxrayError("give iso=VALUE (an iso surface) or labels=[ID, ...] (label surfaces), one of the two")
    if label_table is not None and not isinstance(label_table, LabelTable):
        raise VoxrayError(f"label_table must be a voxray.LabelTable, got {type(label_table).__name__}")
    if isinstance(smooth, (bool, np.bool_)) or not isinstance(smooth, (int, np.integer)) or smooth < 0:
        raise VoxrayError(f"smooth={smooth!r} must be a number of iterations >= 0")
    if decimate is not None:
        try:
            decimate = float(decimate)
        except (TypeError, ValueError):
            raise VoxrayError(f"decimate={decimate!r} must be a fraction of faces to remove in [0, 1)") from None
        if not 0.0 <= decimate < 1.0:
            raise VoxrayError(f"decimate={decimate} must be a fraction of faces to remove in [0, 1)")
    per_part = any(key in str(path.name) for key in ("{label}", "{name}", "{iso}"))
    if not per_part:
        check_target(path)
    trimesh = _need("trimesh", "trimesh")
    _need("skimage", "scikit-image")
    if decimate:
        _need("fast_simplification", "fast-simplification")

    a = volume.array
    w = volume.world_from_index
    flip = np.linalg.det(w[:3, :3]) < 0
    lo, hi = volume.range
    # (label, iso, field (k, j, i) or a function making it, level, pad value, index offset)
    jobs: List[Tuple[Optional[int], Optional[float], Any, float, float, Tuple[int, int, int]]] = []
    missing: List[int] = []
    if iso is not None:
        try:
            isos = [float(v) for v in np.atleast_1d(np.asarray(iso, dtype=np.float64))]
        except (TypeError, ValueError):
            raise VoxrayError(f"iso {iso!r} must be a number or a list of numbers") from None
        if not isos or any(not math.isfinite(v) for v in isos):
            raise VoxrayError(f"iso {iso!r} must be finite numbers")
        integral = a.dtype.kind != "f"
        for v in isos:
            if v > hi or (v == hi and not integral):
                raise VoxrayError(f"{path}: iso value {v:g} leaves no voxel inside (the surface encloses the values "
                                  f"{'at or above' if integral else 'above'} it; {_describe(volume)} spans "
                                  f"[{lo:g}, {hi:g}]); no surface, nothing was written")
        for v in isos:
            if a.dtype.kind == "f":
                low = min(lo, v)
                jobs.append((None, v, a, v, low - (abs(low) + 1.0), (0, 0, 0)))
            else:
                # Integer data: march ``value - iso`` at -TIE, i.e. enclose the values >= iso. The
                # offset breaks the exact ties of symmetric integer values around the iso value,
                # where marching cubes' ambiguous-face test is 0 and can leave non-manifold edges.
                ftype = np.float32 if a.dtype.itemsize <= 2 else np.float64
                def make(v=v, ftype=ftype):
                    return a.astype(ftype) - ftype(v)

                low = min(lo - v, -_TIE)
                jobs.append((None, v, make, -_TIE, low - (abs(low) + 1.0), (0, 0, 0)))
    else:
        if isinstance(labels, str) and labels == "all":
            if a.dtype.kind == "f" and not np.all(np.mod(a, 1) == 0):
                raise VoxrayError("labels='all' needs integer voxel values")
            ids = [int(v) for v in np.unique(a) if v != 0]
        else:
            ids = _resolve_labels(labels, label_table)  # type: ignore[arg-type]
        for label in ids:
            mask = a == label
            if not mask.any():
                missing.append(label)
                continue
            # Crop to the label's bounding box plus one voxel (inside the volume), so marching
            # cubes touches only that block; the cap (pad + clamp) then acts only where the label
            # reaches the volume's own faces.
            sl = []
            for axis in range(3):
                other = tuple(ax for ax in range(3) if ax != axis)
                nz = np.flatnonzero(mask.any(axis=other))
                sl.append(slice(max(int(nz[0]) - 1, 0), min(int(nz[-1]) + 2, a.shape[axis])))
            sub = mask[tuple(sl)].astype(np.float32)
            offset = (sl[2].start, sl[1].start, sl[0].start)  # (i, j, k)
            jobs.append((label, None, sub, 0.5 - _TIE, 0.0, offset))
        if not jobs:
            raise VoxrayError(f"{path}: no voxel of {_describe(volume)} has label "
                              f"{', '.join(map(str, ids))}; no surface, nothing was written")

    meshes = []
    parts = []
    for label, v, data, level, pad, offset in jobs:
        verts, faces = _marching_cubes_capped(data() if callable(data) else data, level, pad)
        if len(faces) == 0:
            continue
        verts += np.asarray(offset, dtype=np.float64)
        world = verts @ w[:3, :3].T + w[:3, 3]
        if flip:  # a mirroring transform turns the winding inside out
            faces = faces[:, ::-1]
        mesh = _clean(trimesh, world, faces)
        if smooth:
            trimesh.smoothing.filter_taubin(mesh, lamb=0.5, nu=0.53, iterations=int(smooth))
        if decimate:
            import fast_simplification

            pts, tri = fast_simplification.simplify(np.asarray(mesh.vertices), np.asarray(mesh.faces),
                                                    target_reduction=decimate)
            mesh = _clean(trimesh, pts, tri)
        name = None
        if label is not None:
            name = label_table.names.get(label) if label_table is not None else None
            rgb = _label_rgb8(label_table, label)
            mesh.visual.vertex_colors = np.tile(np.array([*rgb, 255], np.uint8), (len(mesh.vertices), 1))
        watertight = bool(mesh.is_watertight and mesh.is_winding_consistent)
        parts.append(MeshPart(label=label, iso=v, name=name, vertices=int(len(mesh.vertices)),
                              faces=int(len(mesh.faces)), watertight=watertight, volume=float(mesh.volume),
                              area=float(mesh.area)))
        meshes.append(mesh)

    if not meshes or sum(len(m.faces) for m in meshes) == 0:
        raise VoxrayError(f"{path}: the selection of {_describe(volume)} gives no surface; nothing was written")

    if per_part:
        targets = []
        for part in parts:
            name = part.name if part.name is not None else (str(part.label) if part.label is not None else "iso")
            target = Path(str(path).replace("{label}", str(part.label) if part.label is not None else "iso")
                          .replace("{name}", _safe(name)).replace("{iso}", f"{part.iso:g}" if part.iso is not None else ""))
            targets.append(target)
        if len(set(targets)) != len(targets):
            raise VoxrayError(f"{path}: the per-part file names are not unique ({', '.join(map(str, targets))})")
        for t in targets:
            check_target(t)
        with atomic_paths(targets) as temps:
            for mesh, tmp in zip(meshes, temps):
                _write_mesh(mesh, tmp, ext)
        parts = [MeshPart(**{**p.__dict__, "path": t}) for p, t in zip(parts, targets)]
        paths = tuple(targets)
    else:
        paths = (path,)
    combined = meshes[0] if len(meshes) == 1 else trimesh.util.concatenate(meshes)
    if not per_part:
        with atomic_paths([path]) as (tmp,):
            _write_mesh(combined, tmp, ext)
    b = combined.bounds
    return MeshReport(
        paths=paths, parts=tuple(parts), vertices=sum(p.vertices for p in parts), faces=sum(p.faces for p in parts),
        watertight=all(p.watertight for p in parts), volume=sum(p.volume for p in parts),
        area=sum(p.area for p in parts),
        bounds=(float(b[0, 0]), float(b[1, 0]), float(b[0, 1]), float(b[1, 1]), float(b[0, 2]), float(b[1, 2])),
        missing=tuple(missing), mesh=combined,
    )


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def _write_mesh(mesh: Any, tmp: Path, ext: str) -> None:
    data = mesh.export(file_type=ext[1:])
    mode = "wb" if isinstance(data, (bytes, bytearray)) else "w"
    with open(tmp, mode) as f:
        f.write(data)
