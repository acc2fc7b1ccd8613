"""Interoperability with VTK and PyVista: images (``vtkImageData``, ``pyvista.ImageData``) and
transfer functions (``vtkColorTransferFunction``, ``vtkPiecewiseFunction``).

vtk and pyvista are optional: they are imported only when one of these functions is called.

Images share memory both ways (no copy): :func:`from_vtk_image` wraps a VTK image's point scalars
as an :class:`voxray.io.ImageData`, :func:`to_vtk_image` and :func:`to_pyvista` wrap an
ImageData's array. Transfer functions convert node by node (midpoint and sharpness kept) where
VTK's function is in RGB space, and are sampled otherwise (see :func:`color_from_vtk`).
The same conversions are methods too: ``Volume.from_vtk``/``to_vtk``/``to_pyvista``,
``ColorTF.from_vtk``/``to_vtk``, ``OpacityTF.from_vtk``/``to_vtk``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Optional

import numpy as np

from .errors import VoxrayError
from .io import SUPPORTED_DTYPES, ImageData, _dtype_list, _narrow_64bit
from .transfer import ColorTF, OpacityTF

if TYPE_CHECKING:  # pragma: no cover
    import pyvista
    from vtkmodules.vtkCommonDataModel import vtkImageData

__all__ = [
    "from_vtk_image",
    "to_vtk_image",
    "to_pyvista",
    "color_from_vtk",
    "color_to_vtk",
    "opacity_from_vtk",
    "opacity_to_vtk",
]


# --------------------------------------------------------------------------
# images
# --------------------------------------------------------------------------


def _import_vtk(func: str):
    try:
        from vtkmodules.util import numpy_support
        from vtkmodules.vtkCommonDataModel import vtkImageData
    except ImportError as exc:
        raise ImportError(f"{func} needs the 'vtk' package: pip install vtk") from exc
    return vtkImageData, numpy_support


def from_vtk_image(obj: "vtkImageData", scalars: Optional[str] = None) -> ImageData:
    """Wrap a ``vtkImageData`` (or ``pyvista.ImageData``) as :class:`ImageData` without copying.

    Parameters
    ----------
    obj : vtkImageData or pyvista.ImageData
        The image; its point data holds the voxels.
    scalars : str, optional
        Name of the point array to use.  Default: the active scalars, or the
        only point array if there is exactly one.

    Returns
    -------
    ImageData
        ``array`` is a view of the VTK array (no copy), reshaped to
        ``(nz, ny, nx)``; changing the VTK data changes it.  The geometry
        includes the extent's start (``origin`` is the world position of the
        first point) and folds negative VTK spacings into ``direction``.
        64-bit integer arrays (pyvista's default for integer data) are copied
        exactly to int32/uint32 if their values fit.

    Raises
    ------
    TypeError
        *obj* is not a vtkImageData.
    VoxrayError
        No point scalars, several components, or an unsupported type.
    ImportError
        vtk is not installed.

    Examples
    --------
    >>> import pyvista as pv, numpy as np
    >>> grid = pv.ImageData(dimensions=(4, 3, 2), spacing=(1, 1, 2))
    >>> grid.point_data["density"] = np.arange(24, dtype=np.float32)
    >>> from_vtk_image(grid).array.shape
    (2, 3, 4)
    """
    vtkImageData, numpy_support = _import_vtk("from_vtk_image")
    if not isinstance(obj, vtkImageData):
        raise TypeError(f"expected a vtkImageData or pyvista.ImageData, got {type(obj).__name__}")
    what = f"{type(obj).__name__}"
    pd = obj.GetPointData()
    names = [pd.GetArrayName(i) for i in range(pd.GetNumberOfArrays())]
    if scalars is not None:
        arr = pd.GetAbstractArray(scalars)
        if arr is None:
            raise VoxrayError(f"{what} has no point array named {scalars!r} (point arrays: {names})")
    else:
        arr = pd.GetScalars()
        if arr is None and len(names) == 1:
            arr = pd.GetAbstractArray(0)
        if arr is None:
            if names:
                raise VoxrayError(
                    f"{what} has several point arrays {names} and none is the active scalars; "
                    "pass scalars=<name>"
                )
            cd = obj.GetCellData()
            cell = [cd.GetArrayName(i) for i in range(cd.GetNumberOfArrays())]
            hint = (
                f" (it has cell data {cell}: convert with vtkCellDataToPointData or "
                "pyvista's cell_data_to_point_data())"
                if cell else ""
            )
            raise VoxrayError(f"{what} has no point scalars{hint}")
    name = arr.GetName()
    if not arr.IsA("vtkDataArray"):
        raise VoxrayError(f"{what} point array {name!r} is a {arr.GetClassName()}, not numeric")
    if arr.GetNumberOfComponents() != 1:
        raise VoxrayError(
            f"{what} point array {name!r} has {arr.GetNumberOfComponents()} components per "
            "point; voxray renders scalar volumes"
        )
    dims = tuple(int(d) for d in obj.GetDimensions())
    if 0 in dims:
        raise VoxrayError(f"{what} is empty (dimensions {dims})")
    npts = int(np.prod(dims))
    if arr.GetNumberOfTuples() != npts:
        raise VoxrayError(
            f"{what} point array {name!r} has {arr.GetNumberOfTuples()} values, "
            f"dimensions {dims} need {npts}"
        )
    try:
        flat = numpy_support.vtk_to_numpy(arr)
    except Exception as exc:  # e.g. vtkBitArray
        raise VoxrayError(
            f"{what} point array {name!r} has unsupported type {arr.GetDataTypeAsString()} ({exc})"
        ) from None
    if flat.dtype in (np.dtype(np.int64), np.dtype(np.uint64)):
        narrowed = _narrow_64bit(flat)
        if narrowed is None:
            raise VoxrayError(
                f"{what} point array {name!r} has 64-bit integers with values "
                f"{flat.min()}..{flat.max()}, outside the int32/uint32 range voxray supports"
            )
        flat = narrowed
    if flat.dtype not in SUPPORTED_DTYPES:
        raise VoxrayError(
            f"{what} point array {name!r} has unsupported type {flat.dtype}; "
            f"voxray supports {_dtype_list()}"
        )
    nx, ny, nz = dims
    volume = flat.reshape(nz, ny, nx)  # a view: vtk_to_numpy shares the VTK buffer

    m = obj.GetDirectionMatrix()
    direction = np.array([[m.GetElement(r, c) for c in range(3)] for r in range(3)], dtype=np.float64)
    spacing = np.array(obj.GetSpacing(), dtype=np.float64)
    if np.any(spacing == 0):
        raise VoxrayError(f"{what} has a zero spacing {tuple(spacing)}")
    extent = obj.GetExtent()
    start = np.array(extent[0::2], dtype=np.float64)
    origin = np.array(obj.GetOrigin(), dtype=np.float64) + direction @ (spacing * start)
    negative = spacing < 0
    direction[:, negative] *= -1.0
    direction += 0.0  # no negative zeros
    spacing = np.abs(spacing)
    return ImageData(volume, tuple(spacing), tuple(origin), direction, path=None)


def to_vtk_image(image: ImageData, name: str = "scalars") -> "vtkImageData":
    """Make a ``vtkImageData`` that shares the voxel memory of *image*.

    Parameters
    ----------
    image : ImageData
    name : str
        Name of the point-scalar array.

    Returns
    -------
    vtkImageData
        Dimensions, spacing, origin and direction matrix from *image*; the
        point scalars are a no-copy view of ``image.array`` (keep in mind that
        writes through either side are visible in the other).

    Examples
    --------
    >>> import numpy as np
    >>> vimg = to_vtk_image(ImageData(np.zeros((2, 3, 4), np.int16)))
    >>> vimg.GetDimensions()
    (4, 3, 2)
    """
    vtkImageData, numpy_support = _import_vtk("to_vtk_image")
    if not isinstance(image, ImageData):
        raise TypeError(f"expected ImageData, got {type(image).__name__}")
    out = vtkImageData()
    nx, ny, nz = image.dims
    out.SetDimensions(nx, ny, nz)
    out.SetSpacing(*image.spacing)
    out.SetOrigin(*image.origin)
    out.SetDirectionMatrix(*(float(v) for v in image.direction.ravel()))
    flat = image.array.reshape(-1)  # C-contiguous: a view
    varr = numpy_support.numpy_to_vtk(flat, deep=False)  # keeps a reference to flat
    varr.SetName(name)
    out.GetPointData().SetScalars(varr)
    return out


def to_pyvista(image: ImageData, name: str = "scalars") -> "pyvista.ImageData":
    """Make a ``pyvista.ImageData`` sharing the voxel memory of *image*.

    Parameters
    ----------
    image : ImageData
    name : str
        Name of the point-scalar array (made the active scalars).

    Returns
    -------
    pyvista.ImageData

    Examples
    --------
    >>> import numpy as np
    >>> grid = to_pyvista(ImageData(np.zeros((2, 3, 4), np.uint8)))
    >>> grid.dimensions
    (4, 3, 2)
    """
    try:
        import pyvista
    except ImportError as exc:
        raise ImportError("to_pyvista needs the 'pyvista' package: pip install pyvista") from exc
    return pyvista.wrap(to_vtk_image(image, name=name))


# --------------------------------------------------------------------------
# VTK transfer functions
# --------------------------------------------------------------------------


def _vtk_color_class():
    try:
        from vtkmodules.vtkRenderingCore import vtkColorTransferFunction
    except ImportError as exc:  # pragma: no cover - vtk is a test dependency
        raise ImportError("converting to or from VTK needs the 'vtk' package: pip install vtk") from exc
    return vtkColorTransferFunction


def _vtk_piecewise_class():
    try:
        from vtkmodules.vtkCommonDataModel import vtkPiecewiseFunction
    except ImportError as exc:  # pragma: no cover
        raise ImportError("converting to or from VTK needs the 'vtk' package: pip install vtk") from exc
    return vtkPiecewiseFunction


def _check_vtk(function: Any, cls_name: str) -> None:
    if not (hasattr(function, "IsA") and function.IsA(cls_name)):
        raise VoxrayError(f"expected a {cls_name}, got {type(function).__name__}")
    if function.GetSize() == 0:
        raise VoxrayError(f"the {cls_name} has no points")
    if not function.GetClamping():
        raise VoxrayError(f"the {cls_name} has clamping off (0 outside its points); voxray's functions clamp "
                          "to the end values like VTK's default: call SetClamping(True) first if that is intended")


def _sample_xs(nodes: np.ndarray, n: int, log: bool) -> np.ndarray:
    n = int(n)
    if n < 2:
        raise VoxrayError(f"n={n}: at least 2 samples are needed")
    lo, hi = float(nodes.min()), float(nodes.max())
    if hi <= lo:
        return np.array([lo])
    grid = np.geomspace(lo, hi, n) if log and lo > 0 else np.linspace(lo, hi, n)
    return np.union1d(nodes, grid)


def _sample_vtk_color(function: Any, nodes: np.ndarray, n: int, log: bool) -> ColorTF:
    xs = _sample_xs(np.asarray(nodes, dtype=np.float64), n, log)
    # VTK's HSV/Lab conversions can land a rounding error outside [0, 1]
    return ColorTF([(float(x), *(min(max(float(c), 0.0), 1.0) for c in function.GetColor(float(x)))) for x in xs])


def color_from_vtk(function: Any, *, n: int = 256) -> ColorTF:
    """A :class:`~voxray.ColorTF` from a ``vtkColorTransferFunction``.

    RGB functions with linear scale convert node by node (``GetNodeValue``: x, r, g, b, midpoint,
    sharpness), exactly. Other colour spaces (HSV, Lab, Diverging, Step), log scale and
    ``Discretize`` are evaluated by VTK (``GetColor``) at the nodes and ``n`` samples between the
    ends. A function with clamping off is refused (voxray's clamp).

    Examples
    --------
    >>> from vtkmodules.vtkRenderingCore import vtkColorTransferFunction
    >>> f = vtkColorTransferFunction(); _ = f.AddRGBPoint(0, 1, 0, 0, 0.3, 0.2); _ = f.AddRGBPoint(9, 0, 0, 1)
    >>> color_from_vtk(f).points[0]
    (0.0, 1.0, 0.0, 0.0, 0.3, 0.2)
    """
    _check_vtk(function, "vtkColorTransferFunction")
    nodes = []
    for i in range(function.GetSize()):
        node = [0.0] * 6
        function.GetNodeValue(i, node)
        nodes.append(tuple(float(v) for v in node))
    discretize = getattr(function, "GetDiscretize", lambda: 0)()  # vtkDiscretizableColorTransferFunction
    plain = function.GetColorSpace() == 0 and function.GetScale() == 0 and not discretize
    if plain:
        return ColorTF(nodes)
    return _sample_vtk_color(function, np.array([p[0] for p in nodes]), n, function.GetScale() == 1)


def color_to_vtk(color: ColorTF) -> Any:
    """A ``vtkColorTransferFunction`` (RGB, clamping on) with the nodes of ``color``, midpoint and sharpness kept.

    Examples
    --------
    >>> color_to_vtk(ColorTF([(0, 0, 0, 0), (2, 1, 1, 1)])).GetColor(1.0)
    (0.5, 0.5, 0.5)
    """
    if not isinstance(color, ColorTF):
        raise VoxrayError(f"expected a voxray.ColorTF, got {type(color).__name__}")
    out = _vtk_color_class()()
    out.SetColorSpaceToRGB()
    out.SetClamping(True)
    for x, r, g, b, mid, sharp in color.points:
        out.AddRGBPoint(x, r, g, b, mid, sharp)
    return out


def opacity_from_vtk(function: Any, *, n: int = 256) -> OpacityTF:
    """An :class:`~voxray.OpacityTF` from a ``vtkPiecewiseFunction`` (x, y, midpoint, sharpness per node).

    A function with ``UseLogScale`` on is evaluated by VTK (``GetValue``) at the nodes and ``n``
    log-spaced samples. Clamping off is refused.

    Examples
    --------
    >>> from vtkmodules.vtkCommonDataModel import vtkPiecewiseFunction
    >>> f = vtkPiecewiseFunction(); _ = f.AddPoint(0, 0); _ = f.AddPoint(100, 0.8, 0.3, 0.9)
    >>> opacity_from_vtk(f).points[1]
    (100.0, 0.8, 0.3, 0.9)
    """
    _check_vtk(function, "vtkPiecewiseFunction")
    nodes = []
    for i in range(function.GetSize()):
        node = [0.0] * 4
        function.GetNodeValue(i, node)
        nodes.append(tuple(float(v) for v in node))
    if getattr(function, "GetUseLogScale", lambda: False)():
        xs = _sample_xs(np.array([p[0] for p in nodes]), n, True)
        return OpacityTF([(float(x), min(max(float(function.GetValue(float(x))), 0.0), 1.0)) for x in xs])
    return OpacityTF(nodes)


def opacity_to_vtk(opacity: OpacityTF) -> Any:
    """A ``vtkPiecewiseFunction`` (clamping on) with the nodes of ``opacity``, midpoint and sharpness kept.

    Examples
    --------
    >>> opacity_to_vtk(OpacityTF([(0, 0.0), (4, 1.0)])).GetValue(1.0)
    0.25
    """
    if not isinstance(opacity, OpacityTF):
        raise VoxrayError(f"expected a voxray.OpacityTF, got {type(opacity).__name__}")
    out = _vtk_piecewise_class()()
    out.SetClamping(True)
    for x, y, mid, sharp in opacity.points:
        out.AddPoint(x, y, mid, sharp)
    return out
