"""napari's reader: the files :func:`voxray.read` reads, with their label tables beside them."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable, List, Optional, Sequence, Tuple, Union

from ..transfer import LabelTable
from ..volume import read as read_volume
from ._convert import layer_data

PathLike = Union[str, "os.PathLike[str]"]
LayerData = Tuple[Any, dict, str]

_SUFFIXES = (".nii.gz", ".nii", ".mha", ".mhd", ".nrrd", ".nhdr", ".dcm")
#: The names of a colour table that makes an integer volume ``<stem><suffix>`` a Labels layer.
TABLE_SUFFIXES = (".txt", ".ctbl", ".csv", "_labels.txt", "_labels.csv")


def _stem(path: Path) -> str:
    name = path.name
    for suffix in _SUFFIXES:
        if name.lower().endswith(suffix):
            return name[: -len(suffix)]
    return path.stem


def label_table_beside(path: PathLike) -> Optional[Path]:
    """The colour table next to a volume file (``seg.nii.gz`` -> ``seg.txt``, ``seg.ctbl``, ``seg.csv``,
    ``seg_labels.txt``, ``seg_labels.csv``), or None."""
    path = Path(path)
    if path.is_dir():
        return None
    stem = _stem(path)
    for suffix in TABLE_SUFFIXES:
        candidate = path.with_name(stem + suffix)
        if candidate.is_file():
            return candidate
    return None


def read(path: PathLike) -> List[LayerData]:
    """Reads one volume file (or DICOM folder) as napari layer data.

    An integer volume with a colour table beside it (:func:`label_table_beside`) becomes a Labels layer
    in the table's colours; anything else an Image layer. Both are placed by the file's geometry.

    Examples
    --------
    >>> from voxray.napari import read
    >>> [(kind, kwargs["name"]) for _, kwargs, kind in read("examples/data/CT_AVM_labels.nii.gz")]
    [('labels', 'CT_AVM_labels')]
    """
    volume = read_volume(path)
    table_path = label_table_beside(path)
    name = _stem(Path(path))
    if table_path is not None and volume.stored_dtype.kind in "iu" and not volume.is_rescaled:
        labels = LabelTable.from_file(table_path)
        return [layer_data(volume, labels=labels, name=name)]
    return [layer_data(volume, name=name)]


def _read_paths(paths: Union[PathLike, Sequence[PathLike]]) -> List[LayerData]:
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    layers: List[LayerData] = []
    for path in paths:
        layers.extend(read(path))
    return layers


def _is_dicom_folder(folder: Path, *, probe: int = 8) -> bool:
    """Whether the folder holds DICOM files: a ``.dcm`` name, or the ``DICM`` marker at byte 128 of one of
    its first files (DICOM files often have no extension). Other folders (Zarr stores, say) are left to
    other readers."""
    files = sorted(p for p in folder.iterdir() if p.is_file())
    if any(p.suffix.lower() == ".dcm" for p in files):
        return True
    for p in files[:probe]:
        with open(p, "rb") as f:
            if f.read(132)[128:132] == b"DICM":
                return True
    return False


def get_reader(path: Union[PathLike, Sequence[PathLike]]) -> Optional[Callable[..., List[LayerData]]]:
    """npe2's reader command: the reading function for the paths voxray reads, None for the others.

    Examples
    --------
    >>> from voxray.napari import get_reader
    >>> get_reader("photo.png") is None, callable(get_reader("examples/data/T1.nii.gz"))
    (True, True)
    """
    paths = [path] if isinstance(path, (str, os.PathLike)) else list(path)
    for p in paths:
        p = Path(p)
        if not (p.name.lower().endswith(_SUFFIXES) or (p.is_dir() and _is_dicom_folder(p))):
            return None
    return _read_paths


__all__ = ["get_reader", "read", "label_table_beside", "TABLE_SUFFIXES"]
