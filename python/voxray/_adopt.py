"""The user's data as it is: the voxels and the geometry of an object from another library.

:class:`voxray.Volume` (and so :func:`voxray.render`) takes, besides a numpy array, the images of
SimpleITK, nibabel, xarray and VTK/PyVista, each with the geometry it carries. Every adapter
returns a :class:`Source`: the array in voxray's ``(nz, ny, nx)`` order and the geometry in
voxray's world, which is ITK's (LPS for medical images): nibabel's RAS+ affine is turned into it,
so that ``Volume(nib.load(f))`` and ``voxray.read(f)`` are placed alike.

Another input type (Dask or Zarr arrays, read lazily) plugs in with :func:`register`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, List, Optional, Sequence, Tuple

import numpy as np

from .errors import VoxrayError

__all__ = ["Source", "adopt", "register", "exact_voxels"]


@dataclass
class Source:
    """What an adapter found: voxels ``(nz, ny, nx)`` and the geometry they carry (None: not given)."""

    array: Any
    spacing: Optional[Tuple[float, float, float]] = None
    origin: Optional[Tuple[float, float, float]] = None
    direction: Optional[np.ndarray] = None
    rescale: Optional[Tuple[float, float]] = None
    name: Optional[str] = None
    #: The world is a patient's (LPS): the file or library said how the image lies in the body.
    anatomical: bool = False
    #: What the input was, for messages ("a SimpleITK image").
    what: str = "the array"


#: (test, adapter) pairs, tried in order; the first whose test is true converts the object.
_ADAPTERS: List[Tuple[Callable[[Any], bool], Callable[..., Source]]] = []


def register(test: Callable[[Any], bool], adapter: Callable[..., Source]) -> None:
    """Adds an input type: ``adapter(obj, dims=..., scalars=...)`` makes a :class:`Source` of any
    ``obj`` for which ``test(obj)`` is true (tried before the built-in adapters)."""
    _ADAPTERS.insert(0, (test, adapter))


def _module_of(obj: Any) -> str:
    return type(obj).__module__.split(".")[0]


def _class_names(obj: Any) -> List[str]:
    return [c.__name__ for c in type(obj).__mro__]


def adopt(obj: Any, *, dims: Optional[Sequence[str]] = None, scalars: Optional[str] = None) -> Source:
    """The :class:`Source` of ``obj``: a numpy array (no geometry) or an image of another library."""
    for test, adapter in _ADAPTERS:
        if test(obj):
            return adapter(obj, dims=dims, scalars=scalars)
    if dims is not None:
        raise VoxrayError(f"dims={tuple(dims)!r} names the dimensions of an xarray.DataArray; got a {type(obj).__name__}")
    if scalars is not None:
        raise VoxrayError(f"scalars={scalars!r} names a point array of a VTK/PyVista image; got a {type(obj).__name__}")
    from .multiscale import materialize

    # A Dask or Zarr array is read chunk by chunk into one array; numpy arrays pass through.
    return Source(materialize(obj, "the volume's array"))


def exact_voxels(arr: np.ndarray, what: str) -> np.ndarray:
    """``arr`` in a type the renderer reads, with the same values: bool as uint8 (a view), 64-bit
    integers as int32/uint32 (a copy) when every value fits; otherwise an error naming the values."""
    if arr.dtype == np.bool_:
        return arr.view(np.uint8)
    if arr.dtype.kind in "iu" and arr.dtype.itemsize == 8:
        from .io import _narrow_64bit

        narrowed = _narrow_64bit(arr)
        if narrowed is None:
            raise VoxrayError(f"{what} holds {arr.dtype} values {arr.min()}..{arr.max()}, outside the int32/uint32 range "
                              "voxray renders; rescale them or pass float32 values")
        return narrowed
    return arr


# --------------------------------------------------------------------------
# SimpleITK
# --------------------------------------------------------------------------


def _is_sitk(obj: Any) -> bool:
    return _module_of(obj) == "SimpleITK" and "Image" in _class_names(obj)


def _from_sitk(obj: Any, **_: Any) -> Source:
    import SimpleITK as sitk

    from .io import _from_sitk as image_data

    # A shallow copy shares the buffer (no copy) and is ours: an edit of the caller's image later
    # (SetPixel, ...) copies on their side (ITK's copy-on-write) instead of changing our voxels
    # under the volume's cached range and skipping grids.
    image = image_data(sitk.Image(obj), "the SimpleITK image")
    return Source(image.array, image.spacing, image.origin, image.direction, what="the SimpleITK image",
                  anatomical=image.anatomical)


# --------------------------------------------------------------------------
# nibabel
# --------------------------------------------------------------------------

#: nibabel's world is RAS+, ITK's (voxray's) LPS: x and y change sign.
_RAS_TO_LPS = np.diag([-1.0, -1.0, 1.0])


def _is_nibabel_image(obj: Any) -> bool:
    return _module_of(obj) == "nibabel" and hasattr(obj, "affine") and hasattr(obj, "dataobj")


def _is_nibabel_proxy(obj: Any) -> bool:
    return _module_of(obj) == "nibabel" and "ArrayProxy" in _class_names(obj)


def _from_nibabel_proxy(obj: Any, **_: Any) -> Source:
    raise VoxrayError("a nibabel dataobj has no geometry, and its axes are (x, y, z), not voxray's (z, y, x): pass the "
                      "image itself, voxray.Volume(nib.load(path)), which brings its affine and scaling along")


def _from_nibabel(obj: Any, **_: Any) -> Source:
    what = f"the nibabel {type(obj).__name__}"
    shape = tuple(obj.shape)
    if len(shape) > 3 and all(n == 1 for n in shape[3:]):
        shape = shape[:3]
    if len(shape) != 3:
        raise VoxrayError(f"{what} has shape {tuple(obj.shape)}; a volume needs 3 axes (x, y, z)")
    proxy = obj.dataobj
    slope = float(getattr(proxy, "slope", 1.0))
    inter = float(getattr(proxy, "inter", 0.0))
    rescale = None
    if hasattr(proxy, "get_unscaled") and (slope, inter) != (1.0, 0.0):
        raw = np.asarray(proxy.get_unscaled())
        if raw.dtype.kind in "iu" and raw.dtype.itemsize <= 2 and np.isfinite(slope) and slope > 0 and np.isfinite(inter):
            # The stored integers and the header's scaling, exactly (value = stored * slope + inter).
            data, rescale = raw, (slope, inter)
        else:
            data = np.asanyarray(proxy)
    else:
        data = np.asanyarray(proxy)  # a memory map for an uncompressed file
    data = np.asarray(data).reshape(shape)
    affine = _RAS_TO_LPS @ np.asarray(obj.affine, dtype=np.float64)[:3, :4]
    columns = affine[:, :3]
    spacing = np.linalg.norm(columns, axis=0)
    if np.any(spacing == 0):
        raise VoxrayError(f"{what} has a singular affine {np.asarray(obj.affine).tolist()}")
    name = obj.get_filename() if hasattr(obj, "get_filename") else None
    # (x, y, z) -> (z, y, x): the transpose of nibabel's Fortran-ordered data is C-ordered, no copy.
    return Source(data.T, tuple(spacing), tuple(affine[:, 3]), columns / spacing, rescale=rescale, name=name, what=what,
                  anatomical=True)


# --------------------------------------------------------------------------
# xarray
# --------------------------------------------------------------------------


def _is_xarray(obj: Any) -> bool:
    return _module_of(obj) == "xarray" and "DataArray" in _class_names(obj)


def _axis_geometry(coord: Any, dim: str, what: str) -> Tuple[float, float]:
    """(origin, step) of an evenly spaced coordinate (a negative step when it decreases)."""
    values = np.asarray(coord, dtype=np.float64)
    if values.ndim != 1 or not np.all(np.isfinite(values)):
        raise VoxrayError(f"{what}: the coordinate of dimension {dim!r} must be 1D and finite")
    if values.size == 1:
        return float(values[0]), 1.0
    steps = np.diff(values)
    step = float(steps.mean())
    if step == 0 or not np.allclose(steps, step, rtol=1e-6, atol=0):
        raise VoxrayError(f"{what}: the coordinate of dimension {dim!r} is not evenly spaced (steps {steps.min():g} to "
                          f"{steps.max():g}); voxray renders regular grids")
    return float(values[0]), step


def _from_xarray(obj: Any, *, dims: Optional[Sequence[str]] = None, **_: Any) -> Source:
    what = "the xarray.DataArray"
    names = tuple(obj.dims)
    if obj.ndim != 3:
        raise VoxrayError(f"{what} has dimensions {names}; a volume needs 3")
    if dims is None:
        if set(names) != {"z", "y", "x"}:
            raise VoxrayError(f"{what} has dimensions {names}: name them z, y, x (da.rename(...)) or say which is which, "
                              "Volume(da, dims=(z_name, y_name, x_name))")
        order = ("z", "y", "x")
    else:
        order = tuple(dims)
        if len(order) != 3 or set(order) != set(names):
            raise VoxrayError(f"dims={order!r} must name each of the DataArray's dimensions {names} once, in z, y, x order")
    da = obj.transpose(*order)
    origin, step = [], []
    for dim in reversed(order):  # x, y, z
        if dim in da.coords:
            o, s = _axis_geometry(da.coords[dim].values, dim, what)
        else:
            o, s = 0.0, 1.0
        origin.append(o)
        step.append(s)
    spacing = np.abs(step)
    # A decreasing coordinate is a flipped axis, as VTK folds a negative spacing into the direction.
    direction = np.diag(np.sign(step))
    name = obj.name if isinstance(obj.name, str) else None
    return Source(np.asarray(da.values), tuple(spacing), tuple(origin), direction, name=name, what=what)


# --------------------------------------------------------------------------
# VTK and PyVista
# --------------------------------------------------------------------------


def _is_vtk_image(obj: Any) -> bool:
    return hasattr(obj, "IsA") and hasattr(obj, "GetPointData") and bool(obj.IsA("vtkImageData"))


def _from_vtk(obj: Any, *, scalars: Optional[str] = None, **_: Any) -> Source:
    from .interop import from_vtk_image

    image = from_vtk_image(obj, scalars)
    return Source(image.array, image.spacing, image.origin, image.direction, what=f"the {type(obj).__name__}")


_ADAPTERS.extend([
    (_is_sitk, _from_sitk),
    (_is_nibabel_proxy, _from_nibabel_proxy),
    (_is_nibabel_image, _from_nibabel),
    (_is_xarray, _from_xarray),
    (_is_vtk_image, _from_vtk),
])
