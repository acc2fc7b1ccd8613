"""Reading and writing volumes.

Images are read with SimpleITK (MetaImage ``.mha/.mhd``, NRRD ``.nrrd/.nhdr``,
NIfTI ``.nii/.nii.gz``, legacy VTK structured points ``.vtk``, TIFF stacks,
DICOM series given as a folder, ...).  The result is an :class:`ImageData`:
a C-contiguous numpy array indexed ``[k, j, i]`` (x fastest, the order of
``SimpleITK.GetArrayFromImage``) plus the index-to-world geometry::

    world = origin + direction @ (spacing * [i, j, k])

Conversions to and from VTK (``vtkImageData``) and pyvista (``pyvista.ImageData``) are in
:mod:`voxray.interop`, label colour files in :mod:`voxray.colortables`; ``read_colorfile``,
``from_vtk_image``, ``to_vtk_image`` and ``to_pyvista`` stay importable from here.

Examples
--------
>>> from voxray.io import read_image, read_colorfile
>>> image = read_image("examples/data/frogtissue.mhd")
>>> image.array.shape, image.spacing
((136, 470, 500), (1.0, 1.0, 1.5))
>>> labels = read_colorfile("examples/data/colorfile.txt")
>>> labels[1].name, labels[1].rgb255
('blood', (250, 128, 114))
"""

from __future__ import annotations

import contextlib
import errno
import gzip
import locale
import math
import os
import re
import tempfile
import zlib
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Dict, Iterator, List, Optional, Sequence, Tuple, Union

import numpy as np

from ._atomic import atomic_folder, check_target
from ._paths import input_problem
from .errors import ImageReadError, VoxrayError

if TYPE_CHECKING:  # pragma: no cover
    import SimpleITK as sitk

__all__ = [
    "ImageData",
    "SUPPORTED_DTYPES",
    "read_image",
    "write_image",
    "read_colorfile",
]

PathLike = Union[str, "os.PathLike[str]"]

#: Voxel types voxray accepts (numpy dtypes).
SUPPORTED_DTYPES: Tuple[np.dtype, ...] = tuple(
    np.dtype(t)
    for t in ("uint8", "int8", "uint16", "int16", "uint32", "int32", "float32", "float64")
)

_INT32 = np.iinfo(np.int32)
_UINT32 = np.iinfo(np.uint32)


def _not_found(path: str) -> FileNotFoundError:
    return FileNotFoundError(errno.ENOENT, os.strerror(errno.ENOENT), path)


def _dtype_list() -> str:
    return ", ".join(str(d) for d in SUPPORTED_DTYPES)


# --------------------------------------------------------------------------
# ImageData
# --------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ImageData:
    """A 3-D scalar volume and its index-to-world geometry.

    Parameters
    ----------
    array : numpy.ndarray
        Voxel values, shape ``(nz, ny, nx)`` (x fastest, as returned by
        ``SimpleITK.GetArrayFromImage``), one of :data:`SUPPORTED_DTYPES`.
        A non-C-contiguous array is copied into C order; a C-contiguous one
        is kept as is (no copy).
    spacing : tuple of 3 float
        Voxel size along x, y, z (index axes i, j, k); positive.
    origin : tuple of 3 float
        World position of voxel ``(0, 0, 0)``.
    direction : numpy.ndarray
        ``(3, 3)`` float64 matrix; column ``c`` is the world direction of
        index axis ``c`` (SimpleITK's ``GetDirection()`` reshaped row-major).
    path : str or None
        The file or folder the volume was read from, if any.
    anatomical : bool
        The world is a patient's (LPS, as ITK reads DICOM, NIfTI with a qform or sform, and NRRD
        with an anatomical ``space``): the file says how the image lies in the body.

    Notes
    -----
    ``world = origin + direction @ (spacing * [i, j, k])`` for the voxel
    ``array[k, j, i]``.  Note that nibabel arrays are ordered ``(x, y, z)``:
    pass ``arr.T`` (no copy) to get voxray's ``(z, y, x)`` order.

    Examples
    --------
    >>> import numpy as np
    >>> img = ImageData(np.zeros((4, 3, 2), np.uint8), spacing=(0.5, 0.5, 2.0))
    >>> img.dims
    (2, 3, 4)
    >>> img.to_world([1, 2, 3]).tolist()
    [0.5, 1.0, 6.0]
    """

    array: np.ndarray
    spacing: Tuple[float, float, float] = (1.0, 1.0, 1.0)
    origin: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    direction: np.ndarray = field(default_factory=lambda: np.eye(3))
    path: Optional[str] = None
    anatomical: bool = False

    def __post_init__(self) -> None:
        arr = np.asarray(self.array)
        if arr.ndim != 3:
            raise VoxrayError(
                f"ImageData needs a 3-D array (nz, ny, nx), got shape {arr.shape}"
            )
        if 0 in arr.shape:
            raise VoxrayError(f"ImageData array has a zero-sized axis: shape {arr.shape}")
        if arr.dtype.newbyteorder("=") in SUPPORTED_DTYPES and not arr.dtype.isnative:
            arr = arr.astype(arr.dtype.newbyteorder("="))  # byte-swapped input: copy
        if arr.dtype not in SUPPORTED_DTYPES:
            raise VoxrayError(
                f"unsupported voxel type {arr.dtype}; voxray supports {_dtype_list()}"
            )
        if not arr.flags.c_contiguous:
            arr = np.ascontiguousarray(arr)

        spacing = _vec3("spacing", self.spacing)
        if not all(s > 0 for s in spacing):
            raise VoxrayError(f"spacing must be positive, got {spacing}")
        origin = _vec3("origin", self.origin)

        direction = np.array(self.direction, dtype=np.float64)  # small: always copy
        if direction.shape == (9,):
            direction = direction.reshape(3, 3)
        if direction.shape != (3, 3) or not np.all(np.isfinite(direction)):
            raise VoxrayError(f"direction must be a finite 3x3 matrix, got {self.direction!r}")
        if abs(np.linalg.det(direction)) < 1e-12:
            raise VoxrayError(f"direction matrix is singular: {direction.tolist()}")
        direction.setflags(write=False)

        path = None if self.path is None else os.fspath(self.path)
        object.__setattr__(self, "array", arr)
        object.__setattr__(self, "spacing", spacing)
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "direction", direction)
        object.__setattr__(self, "path", path)

    def __repr__(self) -> str:
        return (
            f"ImageData(dims={self.dims}, dtype={self.array.dtype}, spacing={self.spacing}, "
            f"origin={self.origin}, direction={self.direction.tolist()}, path={self.path!r})"
        )

    @property
    def dims(self) -> Tuple[int, int, int]:
        """Number of voxels along x, y, z: ``(nx, ny, nz)``."""
        nz, ny, nx = self.array.shape
        return (nx, ny, nz)

    @property
    def dtype(self) -> np.dtype:
        """The voxel dtype."""
        return self.array.dtype

    @property
    def world_from_index(self) -> np.ndarray:
        """4x4 matrix from continuous voxel index ``(i, j, k, 1)`` to world coordinates:
        ``[[direction * spacing, origin], [0, 0, 0, 1]]``.

        The same matrix as :attr:`voxray.Volume.world_from_index` of a volume made from this
        image with no ``world_from_volume`` (a Volume's includes its ``world_from_volume``:
        ``world_from_volume @ image.world_from_index``). A new array each time.

        Examples
        --------
        >>> ImageData(np.zeros((1, 1, 1), np.uint8), spacing=(2, 3, 4), origin=(1, 0, 0)).world_from_index.tolist()
        [[2.0, 0.0, 0.0, 1.0], [0.0, 3.0, 0.0, 0.0], [0.0, 0.0, 4.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
        """
        m = np.eye(4)
        m[:3, :3] = self.direction * np.asarray(self.spacing)[None, :]
        m[:3, 3] = self.origin
        return m

    @property
    def affine(self) -> np.ndarray:
        """:attr:`world_from_index` under nibabel's name."""
        return self.world_from_index

    def to_world(self, index: Any) -> np.ndarray:
        """World coordinates of (continuous) voxel indices ``(i, j, k)``: :attr:`world_from_index`
        applied to points.

        Parameters
        ----------
        index : array_like, shape (..., 3)
            Indices in x, y, z order (``array[k, j, i]``).

        Returns
        -------
        numpy.ndarray, shape (..., 3)

        Examples
        --------
        >>> ImageData(np.zeros((2, 2, 2), np.uint8), origin=(1, 1, 1)).to_world([1, 0, 0])
        array([2., 1., 1.])
        """
        m = self.world_from_index
        return np.asarray(index, dtype=np.float64) @ m[:3, :3].T + m[:3, 3]

    def to_index(self, point: Any) -> np.ndarray:
        """Continuous voxel indices ``(i, j, k)`` of world points (the inverse of :meth:`to_world`).

        Examples
        --------
        >>> ImageData(np.zeros((2, 2, 2), np.uint8), spacing=(2, 2, 2)).to_index([2, 4, 0])
        array([1., 2., 0.])
        """
        m = self.world_from_index
        return (np.asarray(point, dtype=np.float64) - m[:3, 3]) @ np.linalg.inv(m[:3, :3]).T


def _vec3(name: str, value: Any) -> Tuple[float, float, float]:
    try:
        vals = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise VoxrayError(f"{name} must be 3 numbers, got {value!r}") from None
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise VoxrayError(f"{name} must be 3 finite numbers, got {value!r}")
    return vals  # type: ignore[return-value]


# --------------------------------------------------------------------------
# read_image
# --------------------------------------------------------------------------

_FORMAT_NAMES = {
    ".nii": "NIfTI",
    ".nii.gz": "NIfTI",
    ".hdr": "NIfTI/Analyze",
    ".img": "NIfTI/Analyze",
    ".mha": "MetaImage",
    ".mhd": "MetaImage",
    ".nrrd": "NRRD",
    ".nhdr": "NRRD",
    ".vtk": "legacy VTK",
    ".dcm": "DICOM",
    ".tif": "TIFF",
    ".tiff": "TIFF",
    ".png": "PNG",
    ".jpg": "JPEG",
    ".jpeg": "JPEG",
    ".gipl": "GIPL",
    ".hdf5": "HDF5",
    ".mnc": "MINC",
}


def _format_name(path: str) -> Optional[str]:
    low = path.lower()
    if low.endswith(".nii.gz"):
        return "NIfTI"
    if low.endswith(".img.gz") or low.endswith(".hdr.gz"):
        return "NIfTI/Analyze"
    return _FORMAT_NAMES.get(os.path.splitext(low)[1])


def _itk_detail(exc: BaseException, max_lines: int = 8) -> Optional[str]:
    """The useful part of an ITK exception text, indented, at most *max_lines* lines."""
    lines = []
    for line in str(exc).splitlines():
        line = line.strip()
        if not line or line.startswith("Exception thrown in SimpleITK"):
            continue
        line = re.sub(r"^\S+\.(?:cxx|cpp|h|hxx):\d+:\s*", "", line)
        line = re.sub(r"^(?:itk::|sitk::)?(?:ITK )?ERROR:\s*", "", line)
        line = re.sub(r"^\w+\(0x[0-9a-fA-F]+\):\s*", "", line)
        if line:
            lines.append(line)
    if not lines:
        return None
    if len(lines) > max_lines:
        lines = lines[:max_lines] + ["..."]
    return "SimpleITK said: " + "\n  ".join(lines)


def _pixel_info() -> Tuple[Dict[int, np.dtype], set]:
    import SimpleITK as sitk

    scalar = {
        sitk.sitkUInt8: np.dtype(np.uint8),
        sitk.sitkInt8: np.dtype(np.int8),
        sitk.sitkUInt16: np.dtype(np.uint16),
        sitk.sitkInt16: np.dtype(np.int16),
        sitk.sitkUInt32: np.dtype(np.uint32),
        sitk.sitkInt32: np.dtype(np.int32),
        sitk.sitkFloat32: np.dtype(np.float32),
        sitk.sitkFloat64: np.dtype(np.float64),
        sitk.sitkUInt64: np.dtype(np.uint64),
        sitk.sitkInt64: np.dtype(np.int64),
    }
    complex_ids = {sitk.sitkComplexFloat32, sitk.sitkComplexFloat64}
    return scalar, complex_ids


#: The core's limit per axis (voxray-core's MAX_AXIS_VOXELS).
MAX_AXIS_VOXELS = 1 << 24


def _check_layout(
    display: str, dim: int, size: Sequence[int], ncomp: int, pixel_id: int
) -> None:
    """Reject images voxray cannot render, before their voxels are read."""
    import SimpleITK as sitk

    type_name = sitk.GetPixelIDValueAsString(pixel_id)
    size_txt = " x ".join(str(s) for s in size)
    for axis, n in enumerate(size):
        if n > MAX_AXIS_VOXELS:
            hint = " (a negative size in the header, read as unsigned?)" if n >= 2**31 else ""
            raise ImageReadError(display, f"the header gives axis {axis} {n} voxels, more than the "
                                          f"{MAX_AXIS_VOXELS} voxray renders per axis{hint}")
    # Multi-component (RGB, vector, tensor) volumes: voxray renders one scalar
    # per voxel for now.  Keep the door open: a future RGB(A) mode would return
    # arrays of shape (nz, ny, nx, ncomp) here instead of raising.
    scalar, complex_ids = _pixel_info()
    if pixel_id in complex_ids:
        raise ImageReadError(
            display,
            f"has complex-valued voxels ({type_name}); voxray renders real scalar volumes",
        )
    if ncomp > 1:
        raise ImageReadError(
            display,
            f"has {ncomp} components per voxel ({type_name}); voxray renders scalar volumes",
        )
    if pixel_id not in scalar and not type_name.startswith("vector of"):
        raise ImageReadError(display, f"has unsupported voxel type {type_name}")
    if dim < 3:
        raise ImageReadError(
            display, f"is a {dim}-D image ({size_txt}); voxray needs a 3-D volume"
        )
    if dim > 3 and any(s != 1 for s in size[3:]):
        raise ImageReadError(
            display,
            f"is a {dim}-D image ({size_txt}); voxray renders one 3-D volume "
            "(extract one first, e.g. with SimpleITK: image[:, :, :, t])",
        )
    if 0 in tuple(size[:3]):
        raise ImageReadError(display, f"has a zero-sized axis (size {size_txt})")


def _voxel_bytes(size: Sequence[int], pixel_id: int, ncomp: int) -> Optional[int]:
    scalar, _ = _pixel_info()
    dt = scalar.get(pixel_id)
    if dt is None:
        return None
    return int(np.prod([int(s) for s in size], dtype=np.int64)) * dt.itemsize * max(ncomp, 1)


def _gzip_uncompressed_at_least(path: str, need: int, display: str) -> int:
    """Length of the decompressed gzip stream, or *need* as soon as that many bytes exist."""
    with open(path, "rb") as f:
        f.seek(0, os.SEEK_END)
        if f.tell() >= 18:
            # Fast path: an intact single-member gzip file ends with the
            # uncompressed size mod 2**32.
            f.seek(-4, os.SEEK_END)
            if int.from_bytes(f.read(4), "little") == need % (1 << 32):
                return need
        f.seek(0)
        d = zlib.decompressobj(16 + zlib.MAX_WBITS)
        total = 0
        try:
            while total < need:
                chunk = d.unconsumed_tail or f.read(1 << 20)
                if not chunk:
                    break
                total += len(d.decompress(chunk, 1 << 24))
                if d.eof:
                    rest = d.unused_data + f.read()
                    if not rest.lstrip(b"\0"):
                        break
                    d = zlib.decompressobj(16 + zlib.MAX_WBITS)  # next gzip member
                    total += len(d.decompress(rest.lstrip(b"\0"), 1 << 24))
        except zlib.error as exc:
            raise ImageReadError(display, f"corrupt gzip data ({exc})") from None
    return min(total, need)


#: NIfTI datatype codes of float voxels: their numpy type.
_NIFTI_FLOATS = {"16": np.float32, "64": np.float64}


def _check_nifti_finite(path: str, display: str, datatype: str, vox_offset: int, nbytes: int) -> None:
    """Refuse a float NIfTI holding NaN or Inf, which ITK's NIfTI reader turns into 0 without a
    word (every other reader path of voxray refuses non-finite values). The stored bytes are
    streamed once in slabs, so the check holds no second copy of the volume."""
    kind = _NIFTI_FLOATS.get(datatype.strip())
    if kind is None:
        return
    opener = gzip.open if path.lower().endswith(".gz") else open
    with opener(path, "rb") as f:
        order = "<" if int.from_bytes(f.read(4), "little") in (348, 540) else ">"
        f.seek(vox_offset)
        dtype = np.dtype(kind).newbyteorder(order)
        bad = seen = 0
        slab = (16 << 20) // dtype.itemsize * dtype.itemsize
        while seen < nbytes:
            chunk = f.read(min(slab, nbytes - seen))
            if not chunk:
                break
            values = np.frombuffer(chunk[: len(chunk) // dtype.itemsize * dtype.itemsize], dtype)
            bad += int(values.size - np.count_nonzero(np.isfinite(values)))
            seen += len(chunk)
    if bad:
        raise ImageReadError(display, f"holds {bad} NaN or infinite voxel values, which the NIfTI reader would "
                                      "silently read as 0; replace them (e.g. numpy.nan_to_num) and save again")


def _check_complete(reader: "sitk.ImageFileReader", path: str, display: str) -> None:
    """Catch truncated files that SimpleITK would read silently (NIfTI, legacy VTK).

    MetaImage and NRRD readers already fail on short data; ITK's NIfTI and
    VTK readers do not, and would return partly undefined voxels.
    """
    low = path.lower()
    if low.endswith(".nii") or low.endswith(".nii.gz"):
        keys = ["vox_offset", "bitpix", "dim[0]"]
        if not all(reader.HasMetaDataKey(k) for k in keys):
            return
        try:
            vox_offset = int(float(reader.GetMetaData("vox_offset")))
            bitpix = int(reader.GetMetaData("bitpix"))
            ndim = int(reader.GetMetaData("dim[0]"))
            dims = [int(reader.GetMetaData(f"dim[{i}]")) for i in range(1, ndim + 1)]
        except (ValueError, RuntimeError):
            return
        data = int(np.prod(dims, dtype=np.int64)) * bitpix // 8
        need = vox_offset + data
        if low.endswith(".gz"):
            have = _gzip_uncompressed_at_least(path, need, display)
            what = "decompressed data"
        else:
            have = os.path.getsize(path)
            what = "file"
        if have < need:
            raise ImageReadError(
                display,
                f"file is truncated: the NIfTI header needs {need} bytes "
                f"({vox_offset} header + {data} voxel data) but the {what} has only {have}",
            )
        if reader.HasMetaDataKey("datatype"):
            _check_nifti_finite(path, display, reader.GetMetaData("datatype"), vox_offset, data)
    elif low.endswith(".mhd") or low.endswith(".mha") or low.endswith(".nhdr"):
        need = _voxel_bytes(reader.GetSize(), reader.GetPixelID(), reader.GetNumberOfComponents())
        data = _raw_data_file(path)
        if need is not None and data is not None:
            data_path, offset = data
            check_input_path(data_path, "data file", folder_ok=False)
            have = os.path.getsize(data_path) - offset
            if have < need:
                raise ImageReadError(
                    display,
                    f"the header needs {need} bytes of voxel data, but its uncompressed data file "
                    f"{os.path.basename(data_path)} has only {max(have, 0)}",
                )
    elif low.endswith(".vtk"):
        # Lower bound only (binary data cannot be shorter than the voxel data).
        need = _voxel_bytes(reader.GetSize(), reader.GetPixelID(), reader.GetNumberOfComponents())
        have = os.path.getsize(path)
        if need is not None and have < need:
            raise ImageReadError(
                display,
                f"file is truncated: {need} bytes of voxel data expected, the file has only {have}",
            )


def _read_file(path: str, display: str, allow_nrrd_fix: bool = True) -> "sitk.Image":
    import SimpleITK as sitk

    reader = sitk.ImageFileReader()
    reader.SetFileName(path)
    try:
        reader.ReadImageInformation()
    except RuntimeError as exc:
        if allow_nrrd_fix and "nrrdSpacingStatusScalarWithSpace" in str(exc):
            return _read_nrrd_spacings_with_space(path, display, exc)
        fmt = _format_name(path)
        if "Unable to determine ImageIO reader" in str(exc):
            if fmt:
                reason = (
                    f"not a valid {fmt} file (no SimpleITK reader accepts it; "
                    "corrupt, truncated or misnamed?)"
                )
            else:
                reason = "unknown or unsupported image format (no SimpleITK reader accepts it)"
            raise ImageReadError(display, reason) from None
        what = f"{fmt} " if fmt else ""
        raise ImageReadError(
            display,
            f"cannot read the {what}image header (corrupt file or unsupported variant)",
            _itk_detail(exc),
        ) from None

    size = reader.GetSize()
    ncomp = reader.GetNumberOfComponents()
    _check_layout(display, reader.GetDimension(), size, ncomp, reader.GetPixelID())
    spacing = reader.GetSpacing()
    if not all(math.isfinite(v) and v != 0 for v in spacing):  # a negative one: ITK flips the axis
        shown = ", ".join(f"{v:g}" for v in spacing)
        raise ImageReadError(display, f"the header gives spacing ({shown}); spacing must be finite and non-zero")
    _check_complete(reader, path, display)
    _check_fits_in_memory(size, reader.GetPixelID(), ncomp, display)
    if allow_nrrd_fix:
        fixed = _metaimage_with_true_compressed_size(path)
        if fixed is not None:
            with tempfile.TemporaryDirectory(prefix="voxray-mhd-") as tmp:
                header = os.path.join(tmp, "header.mhd")
                with open(header, "w", encoding="latin-1") as f:
                    f.write(fixed)
                return _read_file(header, display, allow_nrrd_fix=False)
    try:
        return reader.Execute()
    except RuntimeError as exc:
        nbytes = _voxel_bytes(size, reader.GetPixelID(), ncomp)
        expected = f"; {nbytes} bytes of voxel data expected" if nbytes else ""
        raise ImageReadError(
            display,
            "cannot read the voxel data (file truncated, data file missing, or corrupt"
            f"{expected})",
            _itk_detail(exc),
        ) from None


def _check_fits_in_memory(size: Sequence[int], pixel_id: int, ncomp: int, display: str) -> None:
    """Refuse a header whose voxels could never be held, before ITK tries to allocate them."""
    need = _voxel_bytes(size, pixel_id, ncomp)
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # not POSIX: let ITK's allocation decide
        return
    if need is not None and total > 0 and need > total:
        raise ImageReadError(display, f"its header declares {' x '.join(map(str, size))} voxels ({need / 2**30:.1f} GiB), "
                                      f"more than this machine's memory ({total / 2**30:.1f} GiB)")


def _header_fields(path: str, sep: str) -> Optional[Dict[str, str]]:
    """A MetaImage (``key = value``) or NRRD (``key: value``) header's fields, lower-cased keys."""
    try:
        with open(path, encoding="latin-1") as f:
            text = f.read(1 << 16)
    except OSError:
        return None
    fields: Dict[str, str] = {}
    for line in text.splitlines():
        if sep == ":" and not line.strip():
            break  # a NRRD header ends at its first blank line
        key, found, value = line.partition(sep)
        if found:
            fields.setdefault(key.strip().lower(), value.strip())
        if sep == "=" and key.strip().lower() == "elementdatafile":
            break  # MetaImage: the last header field
    return fields


def _raw_data_file(path: str) -> Optional[Tuple[str, int]]:
    """(data file, bytes before the voxels) of a detached MetaImage/NRRD whose voxels are stored
    uncompressed in one file (see :func:`_raw_layout`); None for anything else."""
    layout = _raw_layout(path)
    return None if layout is None else (layout[0], max(layout[1], 0))


def _metaimage_with_true_compressed_size(path: str) -> Optional[str]:
    """A corrected header for a MetaImage whose ``CompressedDataSize`` understates its data file.

    ITK's MetaIO inflates exactly ``CompressedDataSize`` bytes. Some files in the wild (VTK's
    ``frogtissue.mhd``: 260020 declared, 262087 in the file) declare less than the zlib stream
    they hold, and ITK then leaves the last slices undefined (different on every read) without
    an error. For a detached ``.mhd`` whose data file is larger than declared, return the header
    text with the true size and an absolute data-file path, for ITK to read instead; otherwise
    None. Only those two fields are touched: the format is still parsed by ITK.
    """
    if not path.lower().endswith(".mhd"):
        return None
    fields = _header_fields(path, "=")
    if not fields or fields.get("compresseddata", "").lower() != "true" or "compresseddatasize" not in fields:
        return None
    data_file = fields.get("elementdatafile", "")
    if not data_file or data_file.upper() in ("LOCAL", "LIST") or "%" in data_file:
        return None
    data_path = data_file if os.path.isabs(data_file) else os.path.join(os.path.dirname(os.path.abspath(path)), data_file)
    try:
        declared = int(fields["compresseddatasize"])
        actual = os.path.getsize(data_path)
    except (ValueError, OSError):
        return None
    if actual <= declared:
        return None
    try:
        with open(path, encoding="latin-1") as f:
            lines = f.read(1 << 20).splitlines()
    except OSError:
        return None
    out = []
    for line in lines:
        key = line.partition("=")[0].strip().lower()
        if key == "compresseddatasize":
            line = f"CompressedDataSize = {actual}"
        elif key == "elementdatafile":
            line = f"ElementDataFile = {data_path}"
        out.append(line)
    return "\n".join(out) + "\n"


def _read_nrrd_spacings_with_space(path: str, display: str, exc: RuntimeError) -> "sitk.Image":
    """Read a NRRD whose header has both ``spacings`` and ``space`` (e.g. VTK's headsq).

    The NRRD format allows per-axis ``spacings`` only without a ``space`` field;
    ITK rejects the combination (``nrrdSpacingStatusScalarWithSpace``).  VTK's
    ``headsq/quarter.nhdr`` has ``space: 3D-left-handed`` (no anatomical meaning)
    with ``spacings``.  We drop the ``space:`` line in a temporary copy of the
    header (data file names made absolute; voxels are still read by ITK from
    the original files), which gives the spacing and an identity direction,
    as VTK's own reader does.  Nothing else in the header is interpreted.
    """
    base = os.path.dirname(os.path.abspath(path))

    def absolute(name: str) -> str:
        return name if os.path.isabs(name) else os.path.join(base, name)

    try:
        with open(path, "rb") as f:
            raw_lines = f.read(1 << 22).split(b"\n")
    except OSError:
        raise ImageReadError(display, "cannot read the NRRD header", _itk_detail(exc)) from None

    out: List[str] = []
    header_lines = None  # number of lines before the data of an attached NRRD
    has_data_file = False
    in_list = False
    for n, raw in enumerate(raw_lines):
        line = raw.decode("latin-1").rstrip("\r")
        if in_list:
            if line.strip():
                out.append(absolute(line.strip()))
            continue
        if line == "":
            header_lines = n + 1
            break
        key, sep, value = line.partition(":")
        key_l = key.strip().lower()
        is_field = bool(sep) and not value.startswith("=") and not line.startswith("#")
        if is_field and key_l == "space":
            continue
        if is_field and key_l in ("data file", "datafile"):
            has_data_file = True
            value = value.strip()
            parts = value.split()
            if parts and parts[0] == "LIST":
                in_list = True
            elif len(parts) >= 4 and "%" in parts[0]:
                fmt = absolute(parts[0])
                d, b = os.path.split(fmt)
                value = " ".join([os.path.join(d.replace("%", "%%"), b)] + parts[1:])
            else:
                value = absolute(value)
            line = f"{key}: {value}"
        out.append(line)

    if not has_data_file:
        # Attached data: point a detached header at the same file, skipping the header lines.
        if header_lines is None or any(
            line.partition(":")[0].strip().lower() in ("line skip", "lineskip", "byte skip", "byteskip")
            for line in out
        ):
            raise ImageReadError(
                display, "cannot read the NRRD header (spacings given together with space)",
                _itk_detail(exc),
            )
        out.append(f"data file: {os.path.abspath(path)}")
        out.append(f"line skip: {header_lines}")

    with tempfile.TemporaryDirectory(prefix="voxray-nrrd-") as tmp:
        fixed = os.path.join(tmp, "header.nhdr")
        with open(fixed, "w", encoding="latin-1") as f:
            f.write("\n".join(out) + "\n")
        return _read_file(fixed, display, allow_nrrd_fix=False)


def _read_dicom_folder(folder: str) -> "sitk.Image":
    import SimpleITK as sitk

    warn = sitk.ProcessObject.GetGlobalWarningDisplay()
    sitk.ProcessObject.SetGlobalWarningDisplay(False)  # "No Series were found" noise
    try:
        series_ids = sitk.ImageSeriesReader.GetGDCMSeriesIDs(folder)
        files_per_series = [
            sitk.ImageSeriesReader.GetGDCMSeriesFileNames(folder, sid) for sid in series_ids
        ]
    finally:
        sitk.ProcessObject.SetGlobalWarningDisplay(warn)
    if not series_ids:
        raise ImageReadError(
            folder,
            "no DICOM series in folder (a folder is read as a DICOM series; "
            "pass a file path for other formats)",
        )
    best = max(range(len(series_ids)), key=lambda i: len(files_per_series[i]))
    files = files_per_series[best]
    reader = sitk.ImageSeriesReader()
    reader.SetFileNames(files)
    try:
        img = reader.Execute()
    except RuntimeError as exc:
        raise ImageReadError(
            folder,
            f"cannot read DICOM series {series_ids[best]} ({len(files)} files)",
            _itk_detail(exc),
        ) from None
    _check_layout(
        folder, img.GetDimension(), img.GetSize(), img.GetNumberOfComponentsPerPixel(),
        img.GetPixelID(),
    )
    img.SetMetaData(_DICOM_SERIES, "1")  # the series reader keeps no tags: what anatomical() reads
    return img


def _narrow_64bit(arr: np.ndarray) -> Optional[np.ndarray]:
    """Exact copy of a 64-bit integer array as int32/uint32, or None if values do not fit."""
    if arr.size == 0:
        return arr.astype(np.int32 if arr.dtype == np.int64 else np.uint32)
    lo, hi = int(arr.min()), int(arr.max())
    if lo >= _INT32.min and hi <= _INT32.max and arr.dtype == np.int64:
        return arr.astype(np.int32)
    if lo >= 0 and hi <= _UINT32.max:
        return arr.astype(np.uint32)
    return None


def _from_sitk(img: "sitk.Image", display: str) -> ImageData:
    import SimpleITK as sitk

    if img.GetDimension() > 3:  # 4-D with a single volume: drop the extra axes
        size = list(img.GetSize()[:3]) + [0] * (img.GetDimension() - 3)
        img = sitk.Extract(
            img, size, [0] * img.GetDimension(),
            sitk.ExtractImageFilter.DIRECTIONCOLLAPSETOSUBMATRIX,
        )
    scalar, _ = _pixel_info()
    if img.GetPixelID() not in scalar and img.GetNumberOfComponentsPerPixel() == 1:
        img = sitk.VectorIndexSelectionCast(img, 0)  # 1-component "vector" image
    if img.GetPixelID() in (sitk.sitkInt64, sitk.sitkUInt64):
        view = sitk.GetArrayViewFromImage(img)  # img stays alive in this frame
        arr = _narrow_64bit(view)
        if arr is None:
            raise ImageReadError(
                display,
                f"has 64-bit integer voxels with values {view.min()}..{view.max()}, outside "
                "the int32/uint32 range voxray supports",
            )
    else:
        arr = _view_keeping(img)
    return _with_geometry(img, arr, display)


class _ItkBuffer:
    """The voxels of a SimpleITK image as numpy's array interface, holding the image: an array made
    from it references this object (its ``base``), so the image's buffer lives as long as the array."""

    def __init__(self, img: "sitk.Image"):
        import SimpleITK as sitk

        self._image = img
        view = sitk.GetArrayViewFromImage(img)
        self.__array_interface__ = dict(view.__array_interface__)
        self.__array_interface__["data"] = (view.__array_interface__["data"][0], False)  # writable, as a copy was


def _view_keeping(img: "sitk.Image") -> np.ndarray:
    """The voxels of ``img`` without a copy: reading a volume needs its size once, not twice."""
    arr = np.asarray(_ItkBuffer(img))
    return arr


_DICOM_SERIES = "voxray|dicom-series"

#: NRRD ``space`` values that name patient axes (the others, such as VTK's ``3D-left-handed``, do not).
_NRRD_PATIENT_SPACES = {"right-anterior-superior", "ras", "left-anterior-superior", "las", "left-posterior-superior",
                        "lps", "scanner-xyz"}


def anatomical(img: "sitk.Image") -> bool:
    """Whether a SimpleITK image's world is a patient's: read from DICOM (an image orientation
    tag), from NIfTI with a qform or sform code other than 0 (unknown), or from NRRD with a
    patient ``space``. An image made from an array has none of these."""
    keys = set(img.GetMetaDataKeys())
    if "0020|0037" in keys or _DICOM_SERIES in keys:
        return True
    for code in ("qform_code", "sform_code"):
        if code in keys and img.GetMetaData(code).strip() not in ("", "0"):
            return True
    return "NRRD_space" in keys and img.GetMetaData("NRRD_space").strip().lower() in _NRRD_PATIENT_SPACES


def _with_geometry(img: "sitk.Image", arr: np.ndarray, display: str) -> ImageData:
    """``arr`` (voxels in ``img``'s layout) placed where ``img`` is."""
    return ImageData(
        array=arr,
        spacing=img.GetSpacing(),
        origin=img.GetOrigin(),
        direction=np.asarray(img.GetDirection(), dtype=np.float64).reshape(3, 3),
        path=display,
        anatomical=anatomical(img),
    )


@contextlib.contextmanager
def _locale_kept() -> Iterator[None]:
    """Restores the process's C locale after an ITK read: ITK's legacy VTK reader sets it to "C"
    and leaves it so, after which Python's open() decodes text files as ASCII."""
    saved = locale.setlocale(locale.LC_ALL)
    try:
        yield
    finally:
        if locale.setlocale(locale.LC_ALL) != saved:
            locale.setlocale(locale.LC_ALL, saved)


def _read_sitk(p: str) -> "sitk.Image":
    """The SimpleITK image of a file, or of a folder read as a DICOM series."""
    if not os.path.exists(p):
        raise _not_found(p)
    check_input_path(p, "image")
    with _locale_kept():
        return _read_dicom_folder(p) if os.path.isdir(p) else _read_file(p, p)


def check_input_path(path: PathLike, what: str = "file", *, folder_ok: bool = True) -> str:
    """``path`` as a str that the native readers can open safely, else a clear error.

    - SimpleITK's C++ aborts the whole process (``std::logic_error``: in a notebook the kernel
      dies) on a file name that is not valid UTF-8, such as a Latin-1 byte decoded by Python as
      a lone surrogate: refused here before any native call.
    - A FIFO, a socket or a device is not a file: reading one blocks forever (or never ends), so
      only regular files (and folders, for DICOM series) are read.

    Examples
    --------
    >>> import os
    >>> check_input_path(os.fsdecode(b"/tmp/\\xff.nii"))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    voxray.errors.ImageReadError: /tmp/\\udcff.nii: the file name is not valid UTF-8, ...
    """
    p = os.fspath(path)
    if isinstance(p, bytes):
        p = os.fsdecode(p)
    problem = input_problem(p, what, folder_ok=folder_ok)
    if problem is not None:
        raise ImageReadError(p, problem)
    return p


def _raw_layout(path: str) -> Optional[Tuple[str, int, bool]]:
    """(data file, byte offset of the voxels or -1 for "the last bytes", big-endian?) of a detached
    MetaImage (``.mhd``, ``.mha``) or NRRD (``.nhdr``) header whose voxels lie uncompressed in one
    file, or None for any other layout (compressed, attached, file lists and patterns, NRRD line
    skips), which SimpleITK reads instead."""
    low = path.lower()
    if low.endswith(".mhd") or low.endswith(".mha"):
        fields = _header_fields(path, "=")
        if not fields or fields.get("compresseddata", "false").lower() == "true":
            return None
        name = fields.get("elementdatafile", "")
        if not name or name.upper() in ("LOCAL", "LIST") or "%" in name or " " in name:
            return None
        skip = fields.get("headersize", "0")
        msb = fields.get("binarydatabyteordermsb", fields.get("elementbyteordermsb", "false"))
        big = msb.lower() == "true"
    else:  # NRRD (a detached .nhdr)
        fields = _header_fields(path, ":")
        if not fields or fields.get("encoding", "raw").lower() != "raw":
            return None
        name = fields.get("data file", fields.get("datafile", ""))
        if not name or name.upper().startswith("LIST") or "%" in name or " " in name:
            return None
        if fields.get("line skip", fields.get("lineskip", "0")).strip() != "0":
            return None
        skip = fields.get("byte skip", fields.get("byteskip", "0"))
        big = fields.get("endian", "little").lower() == "big"
    try:
        offset = int(skip)
    except ValueError:
        return None
    if offset < -1:
        return None
    data = name if os.path.isabs(name) else os.path.join(os.path.dirname(os.path.abspath(path)), name)
    return (data, offset, big) if os.path.exists(data) else None  # a FIFO too: check_input_path refuses it


def _header(path: str) -> "Optional[sitk.ImageFileReader]":
    """SimpleITK's reader of ``path`` with its header read (no voxels), or None where ITK cannot
    read the header (the full read then says why)."""
    import SimpleITK as sitk

    reader = sitk.ImageFileReader()
    reader.SetFileName(path)
    try:
        reader.ReadImageInformation()
    except RuntimeError:
        return None
    return reader


def _memmap_raw(path: str) -> Optional[ImageData]:
    """A detached raw ``.mhd``/``.nhdr`` volume with its voxels memory-mapped from the data file
    (read-only; pages are read when the renderer touches them) instead of copied into memory,
    or None where SimpleITK must read it (another layout, a header ITK refuses, several
    components, 64-bit integers, which are narrowed, or a negative spacing, which ITK resolves).
    The geometry and the voxel type are SimpleITK's reading of the header, so the volume is the
    one :func:`read_image` would give through ITK, bit for bit (tested)."""
    layout = _raw_layout(path)
    if layout is None:
        return None
    reader = _header(path)
    if reader is None:
        return None  # the ITK path gives the error
    size = reader.GetSize()
    dtype = _pixel_info()[0].get(reader.GetPixelID())
    spacing = reader.GetSpacing()
    if (reader.GetDimension() != 3 or reader.GetNumberOfComponents() != 1 or dtype is None or dtype.itemsize == 8
            and dtype.kind in "iu" or not all(math.isfinite(s) and s > 0 for s in spacing)):
        return None
    _check_layout(path, 3, size, 1, reader.GetPixelID())
    data_path, offset, big = layout
    check_input_path(data_path, "data file", folder_ok=False)
    need = int(np.prod(size, dtype=np.int64)) * dtype.itemsize
    have = os.path.getsize(data_path)
    if offset == -1:  # the voxels are the file's last bytes
        offset = max(have - need, 0)
    if have - offset < need:
        raise ImageReadError(path, f"the header needs {need} bytes of voxel data, but its uncompressed data file "
                                   f"{os.path.basename(data_path)} has only {max(have - offset, 0)}")
    stored = dtype.newbyteorder(">" if big else "<") if dtype.itemsize > 1 else dtype
    voxels = np.memmap(data_path, dtype=stored, mode="r", offset=offset, shape=tuple(int(n) for n in size[::-1]))
    return ImageData(array=voxels, spacing=spacing, origin=reader.GetOrigin(),
                     direction=np.asarray(reader.GetDirection(), dtype=np.float64).reshape(3, 3), path=path)


def read_image(path: PathLike) -> ImageData:
    """Read a 3-D scalar volume with SimpleITK.

    Parameters
    ----------
    path : str or os.PathLike
        An image file (``.mha``, ``.mhd``, ``.nrrd``, ``.nhdr``, ``.nii``,
        ``.nii.gz``, legacy ``.vtk`` structured points, ``.tif`` stack, ...:
        anything ``SimpleITK.ReadImage`` reads) or a folder, which is read as a
        DICOM series.  If the folder holds several series, the one with the
        most files is read.

    Returns
    -------
    ImageData
        The voxels keep their stored type (after the format's own scaling: a
        NIfTI with ``scl_slope`` != 1 comes back as float32, as SimpleITK gives
        it).  64-bit integer voxels are copied exactly to int32 (or uint32 when
        all values are non-negative and exceed int32); values outside both
        ranges raise :class:`ImageReadError`.  A 4-D image holding a single
        volume is read as 3-D.

    Raises
    ------
    FileNotFoundError
        *path* does not exist.
    ImageReadError
        The file is unreadable, of unknown format, truncated, not 3-D, has
        several components per voxel, or has an unsupported voxel type.  The
        first line of the message names the file and the problem; ITK's
        detail, if any, follows.

    Notes
    -----
    A detached, uncompressed MetaImage (``.mhd`` + ``.raw``) or NRRD (``.nhdr``
    + raw data file) is memory-mapped, not read: the array is a read-only
    ``numpy.memmap`` of the data file (byte-swapped into memory only when the
    file's byte order is not the machine's), whose pages are read when the
    renderer touches them. Everything else is SimpleITK's buffer itself
    (``GetArrayViewFromImage``, the image kept alive by the array), not a copy:
    peak memory while reading is about the volume's size (``bench/memory.py``).

    VTK's ``headsq/quarter.nhdr`` style NRRD headers, which combine
    ``spacings`` with a ``space`` field (rejected by ITK), are read by ignoring
    the ``space`` field (identity direction, origin 0).

    Truncated NIfTI (``.nii``, ``.nii.gz``) and legacy VTK files, which ITK
    reads without complaint, are detected; for ``.nii.gz`` that can cost one
    extra decompression pass when the gzip trailer does not confirm the size.

    Examples
    --------
    >>> img = read_image("tests/data/vtk-headmr/HeadMRVolume.mhd")
    >>> img.dims, img.spacing, img.dtype
    ((48, 62, 42), (4.0, 4.0, 4.0), dtype('uint8'))
    >>> ct = read_image("dicom_folder/")                      # doctest: +SKIP
    """
    p = os.fspath(path)
    return _memmapped(p) or _from_sitk(_read_sitk(p), p)


def _memmapped(p: str) -> Optional[ImageData]:
    """:func:`_memmap_raw` of an existing, safe input path (None for a folder or another format)."""
    if not (p.lower().endswith(".mhd") or p.lower().endswith(".nhdr")) or not os.path.isfile(p):
        return None
    check_input_path(p, "image")
    return _memmap_raw(p)


# NIfTI ``datatype`` codes of the integer types whose scaled values SimpleITK hands over as float32
# (32-bit integers are left out: float32 cannot hold their values exactly).
_NIFTI_STORED = {2: np.uint8, 256: np.int8, 4: np.int16, 512: np.uint16}


def _float_neighbours(x: float, n: int) -> np.ndarray:
    """The float32 numbers within ``n`` steps of ``x`` (nearest first), as float64."""
    x32 = np.float32(x)
    up, down = [x32], [x32]
    for _ in range(n):
        up.append(np.nextafter(up[-1], np.float32(np.inf)))
        down.append(np.nextafter(down[-1], np.float32(-np.inf)))
    out = [x32] + [v for pair in zip(up[1:], down[1:]) for v in pair]
    return np.array(out, dtype=np.float64)


def stored_form(
    values: np.ndarray, slope: float, intercept: float, stored: "np.typing.DTypeLike"
) -> Optional[Tuple[np.ndarray, float, float]]:
    """The integers behind a scaled float32 volume, if they reproduce it exactly.

    A NIfTI file of bytes or 16-bit integers with ``scl_slope`` reaches numpy as float32:
    ``value = float32(stored * slope + intercept)``. Rendering from the integers gives the same
    image from a half or a quarter of the memory. The header's slope reaches Python only as
    printed text (6 digits), so the exact float32 slope and intercept are found among the
    neighbours of the printed ones; the decoded integers must then give back every voxel's
    float32 bits, or ``None`` is returned and the floats are kept.

    Parameters
    ----------
    values : numpy.ndarray
        float32 voxels (any shape).
    slope, intercept : float
        The scaling as the header gives it (approximately); ``slope`` > 0.
    stored : numpy dtype
        The file's integer type (8 or 16 bits).

    Returns
    -------
    (stored array, slope, intercept) or None
        ``value == float32(float64(stored) * slope + intercept)`` for every voxel.
    """
    stored = np.dtype(stored)
    if values.dtype != np.float32 or stored.kind not in "iu" or stored.itemsize > 2 or values.size == 0:
        return None
    if not (np.isfinite(slope) and slope > 0 and np.isfinite(intercept)):
        return None
    info = np.iinfo(stored)
    flat = values.reshape(-1)
    out = np.empty(flat.shape, dtype=stored)
    chunk = 1 << 20  # bounds the temporaries at 4 MiB each
    # A guess in float32 (off by far less than half a step for 16-bit integers); the check below
    # is exact.
    b32, inv32 = np.float32(intercept), np.float32(1.0 / slope)
    for start in range(0, flat.size, chunk):
        q = np.rint((flat[start:start + chunk] - b32) * inv32)
        if q.min() < info.min or q.max() > info.max:
            return None
        out[start:start + chunk] = q
    # One observed value per stored integer present, and which integers occur, in tables indexed
    # by the integers' bit patterns (no wider copy of the volume).
    unsigned = np.dtype(f"u{stored.itemsize}")
    index = out.view(unsigned)
    present = np.zeros(1 << (8 * stored.itemsize), dtype=bool)
    observed = np.zeros(present.shape, dtype=np.float32)
    present[index] = True
    observed[index] = flat
    ids = np.flatnonzero(present)
    ints = ids.astype(unsigned).view(stored).astype(np.float64)
    want = observed[ids]
    exact = None
    slopes = _float_neighbours(slope, 256)
    for b in _float_neighbours(intercept, 0 if intercept == 0 else 64):
        for part in np.array_split(slopes, max(1, slopes.size * ids.size // (1 << 22))):
            decoded = (ints[None, :] * part[:, None] + b).astype(np.float32)
            hits = np.flatnonzero((decoded == want[None, :]).all(axis=1))
            if hits.size:
                exact = (float(part[hits[0]]), float(b))
                break
        if exact is not None:
            break
    if exact is None:
        return None
    a, b = exact
    table = np.zeros(present.shape, dtype=np.float32)
    table[ids] = (ints * a + b).astype(np.float32)
    for start in range(0, flat.size, chunk):
        if not np.array_equal(table[index[start:start + chunk]], flat[start:start + chunk]):
            return None
    return out.reshape(values.shape), a, b


def _nifti_scaling(reader: Any) -> Optional[Tuple[float, float, int]]:
    """(slope, intercept, datatype) of a NIfTI header ITK decodes to float32 from 8/16-bit integers."""
    import SimpleITK as sitk

    keys = set(reader.GetMetaDataKeys()) if reader.GetDimension() == 3 else set()
    if reader.GetPixelID() != sitk.sitkFloat32 or not {"scl_slope", "scl_inter", "datatype"} <= keys:
        return None
    try:
        slope, intercept = float(reader.GetMetaData("scl_slope")), float(reader.GetMetaData("scl_inter"))
        code = int(reader.GetMetaData("datatype"))
    except ValueError:
        return None
    return (slope, intercept, code) if code in _NIFTI_STORED else None


def _nifti_stored(p: str) -> Optional[Tuple[ImageData, Tuple[float, float]]]:
    """A scaled NIfTI of 8- or 16-bit integers read with nibabel: its stored integers (memory-mapped
    from an uncompressed file) and the header's slope and intercept exactly, with ITK's geometry
    (a header read); None when the file is not one, nibabel is missing or cannot read it (the ITK
    path then reads it, or says what is wrong). ITK alone would hold the float32 values (4 bytes a
    voxel) while the integers are recovered from them."""
    if not p.lower().endswith((".nii", ".nii.gz")) or not os.path.isfile(p) or input_problem(p, "image") is not None:
        return None
    try:
        import nibabel
    except ImportError:
        return None
    reader = _header(p)
    if reader is None:
        return None
    scaling = _nifti_scaling(reader)
    if scaling is None or reader.GetNumberOfComponents() != 1:
        return None
    try:
        proxy = nibabel.load(p).dataobj
        raw = np.asarray(proxy.get_unscaled())
        slope, intercept = float(proxy.slope), float(proxy.inter)
    except Exception:  # nibabel's reasons (truncated, odd header): ITK's path reports them
        return None
    size = tuple(reader.GetSize())
    if raw.dtype.newbyteorder("=") != np.dtype(_NIFTI_STORED[scaling[2]]) or raw.shape[:3] != size:
        return None
    if any(n != 1 for n in raw.shape[3:]) or not (math.isfinite(slope) and slope > 0 and math.isfinite(intercept)):
        return None
    # nibabel's (x, y, z) array is Fortran-ordered: its transpose is voxray's (z, y, x), C-ordered, no copy.
    return _with_geometry(reader, raw.reshape(size, order="F").T, p), (slope, intercept)


def _read_scaled(path: PathLike) -> Tuple[ImageData, Optional[Tuple[float, float]]]:
    """:func:`read_image`, but a scaled NIfTI of 8- or 16-bit integers comes back as its stored
    integers with their ``(slope, intercept)``: read by nibabel when it is installed (the integers
    and the header's scaling as they are, :func:`_nifti_stored`), else recovered from SimpleITK's
    float32 values when they reproduce every one exactly (see :func:`stored_form`); otherwise
    ``(read_image(path), None)``."""
    import SimpleITK as sitk

    p = os.fspath(path)
    mapped = _memmapped(p)
    if mapped is not None:
        return mapped, None
    stored = _nifti_stored(p)
    if stored is not None:
        return stored
    img = _read_sitk(p)
    scaling = _nifti_scaling(img)
    if scaling is not None:
        slope, intercept, code = scaling
        found = stored_form(sitk.GetArrayViewFromImage(img), slope, intercept, _NIFTI_STORED[code])
        if found is not None:
            ints, a, b = found
            return _with_geometry(img, ints, p), (a, b)
    return _from_sitk(img, p), None


def write_image(
    path: PathLike,
    array: Union[np.ndarray, ImageData],
    *,
    spacing: Optional[Sequence[float]] = None,
    origin: Optional[Sequence[float]] = None,
    direction: Optional[Any] = None,
    compress: bool = False,
) -> None:
    """Write a 3-D volume with SimpleITK (format chosen by the file extension).

    Parameters
    ----------
    path : str or os.PathLike
        Output file, e.g. ``out.mha``, ``out.nrrd``, ``out.nii.gz``.
    array : numpy.ndarray or ImageData
        Voxels, shape ``(nz, ny, nx)``.  An :class:`ImageData` supplies its own
        geometry, which the keyword arguments override.
    spacing, origin : sequence of 3 float, optional
        Default ``(1, 1, 1)`` and ``(0, 0, 0)``.
    direction : array_like (3, 3) or 9 floats, optional
        Column ``c`` = world direction of index axis ``c``; default identity.
    compress : bool
        Ask the writer for compression (MetaImage, NRRD; ``.nii.gz`` is always
        compressed).

    Raises
    ------
    FileNotFoundError
        The output folder does not exist.
    VoxrayError
        Invalid array or geometry, or SimpleITK cannot write the file.

    Examples
    --------
    >>> import numpy as np
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "cube.mha")
    >>> write_image(path, np.zeros((8, 8, 8), np.int16), spacing=(0.5, 0.5, 1.0))
    >>> read_image(path).spacing
    (0.5, 0.5, 1.0)
    """
    import SimpleITK as sitk

    p = os.fspath(path)
    if isinstance(array, ImageData):
        base = array
        image = ImageData(
            base.array,
            spacing=base.spacing if spacing is None else spacing,
            origin=base.origin if origin is None else origin,
            direction=base.direction if direction is None else direction,
        )
    else:
        image = ImageData(
            np.asarray(array),
            spacing=(1.0, 1.0, 1.0) if spacing is None else spacing,
            origin=(0.0, 0.0, 0.0) if origin is None else origin,
            direction=np.eye(3) if direction is None else direction,
        )
    check_target(p)
    img = sitk.GetImageFromArray(image.array, isVector=False)
    img.SetSpacing(image.spacing)
    img.SetOrigin(image.origin)
    img.SetDirection(tuple(image.direction.ravel()))
    # In a temporary folder under the target's own name: a detached header (.mhd, .nhdr, .hdr)
    # names its data file after it, and both are renamed into place together.
    try:
        with atomic_folder(p) as inner:
            sitk.WriteImage(img, os.fspath(inner), useCompression=compress)
    except RuntimeError as exc:
        detail = _itk_detail(exc)
        raise VoxrayError(f"{p}: cannot write image" + (f"\n{detail}" if detail else "")) from None


# Colour files are read by voxray.colortables and VTK/pyvista images converted by voxray.interop;
# these names stay importable from voxray.io, where they were documented.
from .colortables import read_colorfile  # noqa: E402

_INTEROP = ("from_vtk_image", "to_vtk_image", "to_pyvista")


def __getattr__(name: str) -> Any:
    # interop imports this module, so its names are looked up on first use, not imported here.
    if name in _INTEROP:
        from . import interop

        return getattr(interop, name)
    raise AttributeError(f"module 'voxray.io' has no attribute {name!r}")
