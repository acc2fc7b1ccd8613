"""The :class:`Volume`: a 3D scalar grid in its own type, placed in the world."""

from __future__ import annotations

import os
from typing import Any, Optional, Sequence, Tuple, Union

import numpy as np

from . import _core
from ._adopt import adopt, exact_voxels
from .errors import VoxrayError

__all__ = ["Volume", "read", "SUPPORTED_DTYPES"]

SUPPORTED_DTYPES = tuple(np.dtype(t) for t in ("uint8", "int8", "uint16", "int16", "uint32", "int32", "float32", "float64"))


def _matrix(name: str, value: Any, n: int) -> np.ndarray:
    m = np.asarray(value, dtype=np.float64)
    if m.shape != (n, n):
        raise VoxrayError(f"{name} must be a {n}x{n} matrix, got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise VoxrayError(f"{name} has NaN or infinite entries: {m.tolist()}")
    return m


def _shown(value: Any) -> str:
    try:
        return repr(np.asarray(value, dtype=np.float64).tolist())
    except (TypeError, ValueError):
        return repr(value)


def _vec3(name: str, value: Any) -> Tuple[float, float, float]:
    v = np.asarray(value, dtype=np.float64).reshape(-1)
    if v.shape != (3,):
        raise VoxrayError(f"{name} must have 3 values (x, y, z), got {np.asarray(value).tolist()!r}")
    return (float(v[0]), float(v[1]), float(v[2]))


class Volume:
    """A 3D scalar volume: voxels in their own numpy type plus where they sit in the world.

    ``world = world_from_volume @ (origin + direction @ (spacing * [i, j, k]))`` for voxel index
    ``(i, j, k)``; voxels are point samples (VTK/ITK). The array is indexed ``array[k, j, i]``
    (shape ``(nz, ny, nx)``, x fastest), as SimpleITK's ``GetArrayFromImage`` returns it.

    Parameters
    ----------
    array : numpy.ndarray, numpy.memmap, Dask or Zarr array, or an image of SimpleITK, nibabel, xarray, VTK or PyVista
        A 3D array of uint8, int8, uint16, int16, uint32, int32, float32 or float64, shape
        ``(nz, ny, nx)``. A numpy array (a ``np.memmap`` too) is referenced, not copied (a
        non-contiguous array is made contiguous once); a Dask or Zarr array is read once into
        one numpy array, chunk by chunk (see :func:`voxray.open` for volumes larger than
        memory). Values must be finite. A bool mask is read as uint8 (no copy); int64/uint64 (what
        ``skimage.measure.label`` returns) as int32/uint32 when every value fits, else an error
        naming the values.

        An image of another library brings its own geometry, in voxray's world (ITK's: LPS for
        patient images): a ``SimpleITK.Image`` its origin, spacing and direction; a nibabel image
        (``nib.load(path)``) its affine, turned from RAS+ into LPS as ITK reads the same file, and
        its stored integers with their scaling (a bare ``img.dataobj`` is refused: it has no
        affine and its axes are x, y, z); an ``xarray.DataArray`` dimensions named z, y, x (or
        ``dims``) with evenly spaced coordinates for spacing and origin (1 and 0 where there are
        none); a ``vtkImageData``/``pyvista.ImageData`` its origin, spacing, direction matrix and
        point array (``scalars``). Its geometry cannot also be given as keywords.
    spacing : (sx, sy, sz), optional
        Distance between voxel centres along x, y, z (default 1).
    origin : (ox, oy, oz), optional
        World position of voxel (0, 0, 0) (default 0).
    direction : 3x3, optional
        Column ``c`` is the world direction of index axis ``c`` (identity by default).
    world_from_volume : 4x4, optional
        An extra affine transform applied on top (like ``vtkVolume.SetUserMatrix``).
    rescale_slope, rescale_intercept : float, optional
        The voxel values are ``array * rescale_slope + rescale_intercept`` (NIfTI's
        ``scl_slope``/``scl_inter``, DICOM's RescaleSlope/RescaleIntercept); transfer functions,
        iso values, gradient opacity and :attr:`range` are in those values. The renderer reads
        the stored integers and never decodes them, so a CT of bytes with a slope takes a quarter
        of the memory of its float32 values and renders the same image (up to float rounding of
        the table positions). The slope must be > 0. :func:`read` sets them for scaled NIfTI
        files.
    dims : (z_name, y_name, x_name), optional
        For an ``xarray.DataArray`` whose dimensions are not named z, y, x: which is which.
    scalars : str, optional
        For a VTK/PyVista image: the point array to render (default the active scalars).

    Attributes
    ----------
    anatomical : bool
        The world is a patient's (LPS): true for DICOM, NIfTI (qform/sform set), NRRD with a
        patient ``space``, and nibabel images. :func:`voxray.render`'s default camera then shows
        3D Slicer's default view (anterior, superior up).

    Examples
    --------
    >>> import numpy as np, voxray
    >>> vol = voxray.Volume(np.zeros((4, 5, 6), np.uint8), spacing=(1, 1, 2))
    >>> vol.dims, vol.bounds
    ((6, 5, 4), (0.0, 5.0, 0.0, 4.0, 0.0, 6.0))
    >>> ct = voxray.Volume(np.arange(24, dtype=np.uint8).reshape(2, 3, 4), rescale_slope=2.5,
    ...                    rescale_intercept=-10)
    >>> ct.range, ct.stored_dtype, ct.dtype
    ((-10.0, 47.5), dtype('uint8'), dtype('float32'))
    """


    #: The Multiscale this volume stands for (:meth:`voxray.multiscale.Multiscale.proxy`), or None.
    _multiscale: Any = None
    def __init__(
        self,
        array: Any,
        *,
        spacing: Optional[Sequence[float]] = None,
        origin: Optional[Sequence[float]] = None,
        direction: Optional[Any] = None,
        world_from_volume: Optional[Any] = None,
        name: Optional[str] = None,
        rescale_slope: Optional[float] = None,
        rescale_intercept: Optional[float] = None,
        dims: Optional[Sequence[str]] = None,
        scalars: Optional[str] = None,
    ):
        source = adopt(array, dims=dims, scalars=scalars)
        given = {"spacing": spacing, "origin": origin, "direction": direction}
        carried = {"spacing": source.spacing, "origin": source.origin, "direction": source.direction}
        for key, value in given.items():
            if value is not None and carried[key] is not None:
                raise VoxrayError(f"{source.what} brings its own {key}; {key}={_shown(value)} would replace it: "
                                  "give the geometry to one of the two (world_from_volume= moves the volume)")
        if source.rescale is not None and (rescale_slope is not None or rescale_intercept is not None):
            raise VoxrayError(f"{source.what} brings its own scaling {source.rescale}; rescale_slope/rescale_intercept "
                              "would replace it")
        spacing = spacing if spacing is not None else (source.spacing or (1.0, 1.0, 1.0))
        origin = origin if origin is not None else (source.origin or (0.0, 0.0, 0.0))
        direction = direction if direction is not None else source.direction
        if source.rescale is not None:
            rescale_slope, rescale_intercept = source.rescale
        rescale_slope = 1.0 if rescale_slope is None else rescale_slope
        rescale_intercept = 0.0 if rescale_intercept is None else rescale_intercept
        name = name if name is not None else source.name
        #: Whether the world is a patient's (LPS), as a medical file or SimpleITK/nibabel image says:
        #: the default camera then takes 3D Slicer's anterior view (see voxray.camera).
        self.anatomical = source.anatomical
        arr = np.asarray(source.array)
        if arr.ndim != 3:
            hint = ""
            if arr.ndim == 0 and arr.dtype == object:
                hint = (f" ({type(array).__name__} is not an array voxray knows: a numpy array, a SimpleITK, nibabel, "
                        "VTK or PyVista image or an xarray.DataArray)")
            raise VoxrayError(f"a volume needs a 3D array (nz, ny, nx); got shape {arr.shape}{hint}")
        arr = exact_voxels(arr, source.what)
        if arr.dtype.newbyteorder("=") not in SUPPORTED_DTYPES:
            hint = ""
            if arr.dtype.kind in "iub":
                hint = " (cast it, e.g. array.astype(np.int32), if its values fit)"
            raise VoxrayError(
                f"unsupported voxel type {arr.dtype}; voxray renders "
                f"{', '.join(str(d) for d in SUPPORTED_DTYPES)}{hint}"
            )
        if 0 in arr.shape:
            raise VoxrayError(f"the array has a zero-sized axis: shape {arr.shape}")
        arr = np.ascontiguousarray(arr)
        if not arr.dtype.isnative:
            arr = arr.astype(arr.dtype.newbyteorder("="))
        self._array = arr
        self.spacing = _vec3("spacing", spacing)
        self.origin = _vec3("origin", origin)
        self.direction = np.eye(3) if direction is None else _matrix("direction", direction, 3)
        self.world_from_volume = np.eye(4) if world_from_volume is None else _matrix("world_from_volume", world_from_volume, 4)
        self.name = name
        slope, intercept = float(rescale_slope), float(rescale_intercept)
        if not (np.isfinite(slope) and slope > 0):
            raise VoxrayError(f"rescale_slope = {rescale_slope!r}; it must be finite and > 0")
        if not np.isfinite(intercept):
            raise VoxrayError(f"rescale_intercept = {rescale_intercept!r}; it must be finite")
        self._rescale = (slope, intercept)
        self._labels: Optional[np.ndarray] = None
        self._vol = self._core_volume()

    def _core_volume(self) -> Any:
        # Checks every value (finite), takes the range and starts an empty cache of skip data.
        slope, intercept = self._rescale
        return _core.Volume(self._array, self.spacing, self.origin, self.direction.tolist(),
                            self.world_from_volume.tolist(), slope, intercept)

    def modified(self) -> "Volume":
        """Says that the voxels were changed in place; returns the volume (VTK's ``Modified()``).

        A volume references its array without copying it and keeps what it derived from the
        voxels: the value range (and the check that every value is finite), the empty-space
        skipping grids, the label ids present, and the copy on the GPU. Writing into the array
        after creating the volume leaves those stale, so the next image could be the old one:
        call ``modified()`` after every such edit (each volume made by :meth:`with_transform`
        shares the voxels and needs its own call). It checks the values again, so a NaN written
        in place is an error here, as it is in ``Volume()``.

        Examples
        --------
        >>> import numpy as np, voxray
        >>> a = np.zeros((4, 4, 4), np.float32)
        >>> vol = voxray.Volume(a)
        >>> a[1, 2, 3] = 7.0
        >>> vol.range, vol.modified().range
        ((0.0, 0.0), (0.0, 7.0))
        """
        self._labels = None
        self._vol = self._core_volume()
        _core.forget_gpu_volumes()  # the GPU's copy is keyed by the voxels' address, which is unchanged
        return self

    def _label_values(self) -> np.ndarray:
        """The sorted distinct label ids in the volume (int64), computed once (until
        :meth:`modified`); a VoxrayError when a float volume holds non-integer values."""
        if self._labels is None:
            a = self.array
            if a.dtype.kind == "f" and not np.all(np.mod(a, 1) == 0):
                raise VoxrayError(f"{self._describe()} holds non-integer values ({a.dtype}); labels need integer ids")
            lo, hi = self.range
            if a.dtype.kind == "f" and max(abs(lo), abs(hi)) > 2**53:
                raise VoxrayError(f"{self._describe()} holds values up to {max(abs(lo), abs(hi)):g}, beyond the label ids "
                                  "of +-2^53; is this really a label volume?")
            if a.dtype.kind in "iu" and a.dtype.itemsize <= 2:
                # One counting pass instead of a sort: np.unique on a large atlas takes seconds.
                lo = int(a.min())
                counts = np.bincount((a.ravel().astype(np.int64) - lo) if lo else a.ravel())
                self._labels = np.flatnonzero(counts).astype(np.int64) + lo
            else:
                self._labels = np.unique(a).astype(np.int64)
        return self._labels

    def _describe(self) -> str:
        return f"volume {self.name!r}" if self.name else f"the {'x'.join(map(str, self.dims))} volume"

    @property
    def rescale(self) -> Tuple[float, float]:
        """``(slope, intercept)``: the values are ``stored_array * slope + intercept``."""
        return self._rescale

    @property
    def is_rescaled(self) -> bool:
        """Whether the stored voxels are decoded by a rescale other than the identity."""
        return self.rescale != (1.0, 0.0)

    @property
    def array(self) -> np.ndarray:
        """The voxel values, shape (nz, ny, nx), read-only.

        The stored array itself (a view) unless the volume is rescaled; then a decoded copy,
        ``float32(float64(stored) * slope + intercept)`` (float64 for 32-bit and float stored
        types), made on each call: the volume keeps only :attr:`stored_array`.
        """
        if not self.is_rescaled:
            return self.stored_array
        slope, intercept = self.rescale
        values = (self._array.astype(np.float64) * slope + intercept).astype(self.dtype)
        values.flags.writeable = False
        return values

    @property
    def stored_array(self) -> np.ndarray:
        """The voxels as stored (and rendered), shape (nz, ny, nx) (read-only view)."""
        view = self._array.view()
        view.flags.writeable = False
        return view

    @property
    def dtype(self) -> np.dtype:
        """The type of :attr:`array` (the values): the stored type, or for a rescaled volume
        float32 (8- and 16-bit integers, whose values float32 holds exactly enough) or float64."""
        if not self.is_rescaled:
            return self._array.dtype
        small = self._array.dtype.itemsize <= 2 and self._array.dtype.kind in "iu"
        return np.dtype(np.float32 if small else np.float64)

    @property
    def stored_dtype(self) -> np.dtype:
        """The type of :attr:`stored_array`, which the renderer reads."""
        return self._array.dtype

    @property
    def dims(self) -> Tuple[int, int, int]:
        """(nx, ny, nz)."""
        return tuple(self._vol.dims)  # type: ignore[return-value]

    @property
    def range(self) -> Tuple[float, float]:
        """(min, max) of the voxel values (after the rescale, rounded as :attr:`array` holds them)."""
        lo, hi = self._vol.range
        if self.is_rescaled:
            lo, hi = (float(self.dtype.type(v)) for v in (lo, hi))
        return (lo, hi)

    @property
    def world_from_index(self) -> np.ndarray:
        """4x4 matrix from continuous voxel index ``(i, j, k, 1)`` to world coordinates, the user
        transform included: ``world_from_volume @ [[direction * spacing, origin], [0, 0, 0, 1]]``
        (the second factor is :attr:`voxray.io.ImageData.world_from_index`, the file's geometry).
        Every placement in voxray (rendering, export, the viewer) uses this matrix."""
        return np.array(self._vol.world_from_index)

    @property
    def bounds(self) -> Tuple[float, ...]:
        """World bounds (xmin, xmax, ymin, ymax, zmin, zmax) of the point grid (VTK's GetBounds)."""
        return tuple(self._vol.world_bounds)

    @property
    def center(self) -> Tuple[float, float, float]:
        b = self.bounds
        return ((b[0] + b[1]) / 2, (b[2] + b[3]) / 2, (b[4] + b[5]) / 2)

    def with_transform(self, world_from_volume: Any) -> "Volume":
        """The same voxels (shared, not copied) with another ``world_from_volume``."""
        moved = Volume(self._array, spacing=self.spacing, origin=self.origin, direction=self.direction,
                       world_from_volume=world_from_volume, name=self.name, rescale_slope=self.rescale[0],
                       rescale_intercept=self.rescale[1])
        moved.anatomical = self.anatomical
        return moved

    @classmethod
    def from_vtk(cls, image: Any, *, scalars: Optional[str] = None) -> "Volume":
        """A volume from a ``vtkImageData`` or ``pyvista.ImageData`` (point scalars, no copy)."""
        from .interop import from_vtk_image

        return cls._from_image_data(from_vtk_image(image, scalars))

    def to_vtk(self) -> Any:
        """This volume as a ``vtkImageData`` (needs the ``vtk`` package)."""
        from .interop import to_vtk_image

        return to_vtk_image(self._image_data())

    def to_pyvista(self) -> Any:
        """This volume as a ``pyvista.ImageData`` (needs ``pyvista``)."""
        from .interop import to_pyvista

        return to_pyvista(self._image_data())

    def _image_data(self):
        from .io import ImageData

        # VTK and PyVista images carry no rescale: they get the values.
        return ImageData(array=self.array, spacing=self.spacing, origin=self.origin, direction=self.direction, path=self.name)

    @classmethod
    def _from_image_data(cls, image: Any, rescale: Optional[Tuple[float, float]] = None) -> "Volume":
        slope, intercept = rescale if rescale is not None else (None, None)
        vol = cls(image.array, spacing=image.spacing, origin=image.origin, direction=image.direction, name=image.path,
                  rescale_slope=slope, rescale_intercept=intercept)
        vol.anatomical = image.anatomical
        return vol

    def __repr__(self) -> str:
        name = f" {self.name!r}" if self.name else ""
        stored = f", stored as {self.stored_dtype} * {self.rescale[0]:g} + {self.rescale[1]:g}" if self.is_rescaled else ""
        return (f"Volume{name}(dims={self.dims}, dtype={self.dtype}{stored}, spacing={self.spacing}, "
                f"origin={self.origin}, range={self.range})")


def read(path: Union[str, "os.PathLike[str]"]) -> Volume:
    """Reads a volume with SimpleITK: .mha/.mhd/.nrrd/.nii(.gz)/.vtk/... or a DICOM series folder;
    or an OME-Zarr/Zarr store or URL (one channel, the finest level within 2 GiB: see
    :func:`voxray.open` for the choices).

    Spacing, origin and direction are kept, and so is the voxel type. A NIfTI file of 8- or
    16-bit integers with a ``scl_slope``/``scl_inter`` keeps its integers, with the scaling as
    the volume's ``rescale_slope``/``rescale_intercept``, when they reproduce every float32
    value SimpleITK decodes (:func:`voxray.io.stored_form`): the same image from a quarter
    (bytes) or half (16 bits) of the memory. ``vol.array`` still gives the float32 values.

    Examples
    --------
    >>> import voxray
    >>> vol = voxray.read("examples/data/frogtissue.mhd")
    >>> ct = voxray.read("examples/data/CT_AVM.nii.gz")
    >>> ct.stored_dtype, ct.rescale
    (dtype('uint8'), (2.208627462387085, 0.0))
    """
    from .io import _read_scaled
    from .multiscale import is_zarr

    if is_zarr(path):
        from .multiscale import open as open_lazy

        ms = open_lazy(path)
        if len(ms.channels) > 1:
            raise VoxrayError(f"{os.fspath(path)} has {len(ms.channels)} channels ({', '.join(ms.channels)}): read one with "
                              "voxray.open(path, channel=...).volume(), or render them all with voxray.render(voxray.open(path))")
        return ms.volume()
    image, rescale = _read_scaled(path)
    return Volume._from_image_data(image, rescale)
