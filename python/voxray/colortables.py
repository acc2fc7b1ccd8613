"""Label colour tables: readers and writers for the common formats.

A colour table gives each integer label id (a segmentation or atlas value) a name, a colour and,
depending on the format, an opacity and a visibility. Four formats are read and written:

``"colorfile"``
    The plain ``index,name,R,G,B`` file (optional sixth column ``A``; RGB and A 0-255, A is opacity,
    255 = opaque), with an optional header line naming the columns and comma, semicolon, tab or
    whitespace delimiters (:func:`read_colorfile`). Extension ``.csv``.
``"slicer"``
    3D Slicer's colour table (``.ctbl``, ``vtkMRMLColorTableStorageNode``): lines ``id name R G B A``,
    all of R, G, B, A in 0-255 (A is opacity, 255 = opaque, as Slicer divides every value by 255 into
    its lookup table), ``#`` comments. Names cannot hold spaces: Slicer's writer replaces them with
    ``_`` (``GetColorNameWithoutSpaces(i, "_")``) and shows ``_`` as a space. Slicer writes the
    values as doubles, so fractional values are accepted. (Source: Slicer/Slicer
    ``Libs/MRML/Core/vtkMRMLColorTableStorageNode.cxx``, commit 46345e8a3dba.)
``"itksnap"``
    ITK-SNAP's label description file: lines ``IDX -R- -G- -B- -A-- VIS MSH "LABEL"``, RGB 0-255,
    ``A`` a float in 0..1, ``VIS`` and ``MSH`` (mesh visibility) 0 or 1, the label between double
    quotes (it may hold spaces; it cannot hold a double quote). The file's own header calls ``A``
    "Label transparency", but ITK-SNAP reads it as *opacity*: ``SetAlpha(255 * alpha)``, the clear
    label 0 is written with ``A = 0`` and ordinary labels with ``A = 1``. (Source:
    pyushkevich/itksnap ``Logic/Common/ColorLabelTable.cxx``, ``LoadFromFile``/``SaveToFile``,
    commit 303b8c807d9a.)
``"freesurfer"``
    FreeSurfer's ``FreeSurferColorLUT.txt`` layout: lines ``id name R G B T`` and an optional
    seventh integer (tissue type), ``#`` comments, names without spaces. The fourth colour column
    is a **transparency**, 0 = opaque: FreeSurfer reads it as ``alpha = 255 - T``
    (``CTABreadASCII2`` in freesurfer/freesurfer ``utils/colortab.cpp``, commit 0a9851d4ecc:
    ``ai = (255 - t); /* alpha = 255-trans */``), and every entry of the shipped LUT has ``T = 0``.

Every format reads into one model, :class:`ColorTableEntry` (colours 0-1 floats, ``alpha`` an
opacity in 0-1 or None); :meth:`voxray.LabelTable.from_file` (and ``from_colorfile``, the same
with ``format="colorfile"``) and :meth:`voxray.LabelTable.to_file` convert to and from a
:class:`~voxray.LabelTable`.

Opacity, one rule for every format: a label's opacity is the file's alpha for it (1 where the
format or the line has none) times the ``opacity`` argument of ``from_file``/``from_colorfile``.

Errors are :class:`voxray.ColorFileError` naming the file, the 1-based line, the field and the
value; a duplicated id names both lines. Writers format everything first and then write a
temporary file in the same folder that is renamed over the target, so a failure never leaves a
partial file.

Examples
--------
>>> import os, pathlib, tempfile, voxray
>>> table = voxray.LabelTable({1: (250, 128, 114), 2: (245, 245, 220)}, names={1: "blood", 2: "brain"},
...                           scale=255)
>>> folder = tempfile.mkdtemp()
>>> table.to_file(os.path.join(folder, "frog.ctbl"))
>>> print(pathlib.Path(folder, "frog.ctbl").read_text().splitlines()[-1])
2 brain 245 245 220 255
>>> voxray.LabelTable.from_file(os.path.join(folder, "frog.ctbl")).names[1]
'blood'
"""

from __future__ import annotations

import csv
import os
import re
import shlex
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Dict, Iterable, List, Optional, Sequence, Tuple, Union

from ._atomic import write_text
from ._paths import input_problem
from .errors import ColorFileError, VoxrayError, VoxrayWarning
from .transfer import MAX_LABEL_ID

if TYPE_CHECKING:  # pragma: no cover
    from .transfer import LabelTable

__all__ = [
    "FORMATS",
    "ColorTableEntry",
    "detect_format",
    "read_colortable",
    "read_colorfile",
    "write_colortable",
    "table_from_entries",
    "entries_from_table",
]

PathLike = Union[str, "os.PathLike[str]"]

#: The colour-table formats voxray reads and writes (see the module docstring).
FORMATS: Tuple[str, ...] = ("colorfile", "slicer", "itksnap", "freesurfer")

_ALIASES = {
    "colorfile": "colorfile", "csv": "colorfile", "txt": "colorfile",
    "slicer": "slicer", "ctbl": "slicer", "3dslicer": "slicer",
    "itksnap": "itksnap", "itk-snap": "itksnap", "snap": "itksnap", "itk_snap": "itksnap",
    "freesurfer": "freesurfer", "fs": "freesurfer", "lut": "freesurfer", "freesurfer-lut": "freesurfer",
}


@dataclass(frozen=True)
class ColorTableEntry:
    """One label of a colour table.

    Attributes
    ----------
    index : int
        The label id (voxel value), >= 0.
    name : str
        The label's name (may be empty).
    rgb : tuple of 3 float
        Colour in [0, 1] (the files' 0-255 values divided by 255).
    alpha : float or None
        Opacity in [0, 1] as the file gives it (FreeSurfer's transparency already turned into
        opacity), or None when the format or line has no alpha.
    visible : bool
        ITK-SNAP's ``VIS`` flag; True for the other formats.
    line : int or None
        The 1-based line the entry was read from (not part of equality).

    Examples
    --------
    >>> ColorTableEntry(1, "blood", (1.0, 0.5, 0.0), 1.0).rgb255
    (255, 128, 0)
    """

    index: int
    name: str
    rgb: Tuple[float, float, float]
    alpha: Optional[float] = None
    visible: bool = True
    line: Optional[int] = field(default=None, compare=False)

    @property
    def rgb255(self) -> Tuple[int, int, int]:
        """The colour as 0-255 integers (rounded)."""
        return tuple(int(round(c * 255.0)) for c in self.rgb)  # type: ignore[return-value]


# --------------------------------------------------------------------------
# format detection
# --------------------------------------------------------------------------


def _normalise_format(format: Optional[str]) -> Optional[str]:
    if format is None:
        return None
    key = str(format).strip().lower()
    if key not in _ALIASES:
        raise VoxrayError(f"unknown colour-table format {format!r}; choose one of {', '.join(FORMATS)}")
    return _ALIASES[key]


def _format_from_name(path: str) -> Optional[str]:
    low = os.path.basename(path).lower()
    if low.endswith(".ctbl"):
        return "slicer"
    if low.endswith(".csv"):
        return "colorfile"
    if low.endswith("lut.txt") or low.endswith(".lut"):
        return "freesurfer"
    return None


def _content_lines(text: str) -> List[Tuple[int, str]]:
    return [(n, line) for n, line in enumerate(text.splitlines(), start=1)
            if line.strip() and not line.lstrip().startswith("#")]


def _format_from_text(path: str, text: str) -> str:
    comments = "\n".join(line for line in text.splitlines() if line.lstrip().startswith("#")).lower()
    if "itk-snap label description" in comments:
        return "itksnap"
    if "# color table file" in comments:
        return "slicer"
    if "freesurfer" in comments:
        return "freesurfer"
    lines = _content_lines(text)
    if not lines:
        raise ColorFileError(path, None, "no label entries (the file is empty or only has comments)")
    first = lines[0][1]
    if any(d in first for d in (",", ";", "\t")):
        return "colorfile"
    if '"' in first:
        return "itksnap"
    fields = first.split()
    if len(fields) == 5:
        return "colorfile"
    if len(fields) in (6, 7):
        # Slicer (`id name R G B A`, A = opacity) and FreeSurfer (`id name R G B T`, T =
        # transparency) share the layout. A FreeSurfer LUT has T = 0 (opaque) everywhere; a Slicer
        # table with A = 0 everywhere would draw nothing, so all-zero means FreeSurfer.
        sixth = [ln.split()[5] if len(ln.split()) >= 6 else "" for _, ln in lines]
        if all(_is_number(v) and float(v) == 0.0 for v in sixth):
            return "freesurfer"
        return "slicer"
    raise ColorFileError(
        path, lines[0][0],
        f"cannot tell the colour-table format from this line ({len(fields)} fields); "
        f"pass format= one of {', '.join(FORMATS)}",
    )


def detect_format(path: PathLike, text: Optional[str] = None) -> str:
    """The format of a colour-table file, from its name, then its content.

    ``.ctbl`` is Slicer, ``.csv`` the colour file, ``*LUT.txt``/``.lut`` FreeSurfer. Otherwise the
    content decides: a header comment naming ITK-SNAP, FreeSurfer or Slicer ("# Color table
    file"); a first entry line with commas/semicolons/tabs or five fields is a colour file; one
    with a quoted name is ITK-SNAP; ``id name R G B A`` lines are FreeSurfer when every fourth
    colour value is 0 (FreeSurfer's "opaque"), else Slicer. Pass ``format=`` to the readers to
    skip the guess.

    Examples
    --------
    >>> detect_format("GenericColors.ctbl")
    'slicer'
    >>> detect_format("labels.txt", text='0 0 0 0 0 0 0 "Clear Label"\\n')
    'itksnap'
    """
    p = os.fspath(path)
    by_name = _format_from_name(p)
    if by_name is not None:
        return by_name
    if text is None:
        text = _read_text(p)
    return _format_from_text(p, text)


# --------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------


def _read_text(path: str) -> str:
    problem = input_problem(path, "colour table")
    if problem is not None:
        raise ColorFileError(path, None, problem)
    try:
        with open(path, encoding="utf-8-sig", newline="") as f:
            return f.read()
    except UnicodeDecodeError as exc:
        raise ColorFileError(path, None, f"not a UTF-8 text file (byte {exc.start}: {exc.reason})") from None


_NUMBER_RE = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")


def _is_number(text: str) -> bool:
    return bool(_NUMBER_RE.fullmatch(text))


def _int_field(path: str, line: int, name: str, text: str, lo: Optional[int] = None,
               hi: Optional[int] = None) -> int:
    if not re.fullmatch(r"[+-]?\d+", text):
        raise ColorFileError(path, line, f"{name} value {text!r} is not an integer")
    value = int(text)
    if hi is None and value > MAX_LABEL_ID:  # an id: within the label range
        hi = MAX_LABEL_ID
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        rng = f"{lo}..{hi}" if hi is not None else f">= {lo}"
        raise ColorFileError(path, line, f"{name} value {text!r} is not in {rng}")
    return value


def _float_field(path: str, line: int, name: str, text: str, lo: float, hi: float) -> float:
    if not _is_number(text):
        raise ColorFileError(path, line, f"{name} value {text!r} is not a number")
    value = float(text)
    if not lo <= value <= hi:
        raise ColorFileError(path, line, f"{name} value {text!r} is not in {lo:g}..{hi:g}")
    return value


def _check_duplicates(path: str, entries: List[ColorTableEntry]) -> None:
    seen: Dict[int, Optional[int]] = {}
    for e in entries:
        if e.index in seen:
            raise ColorFileError(path, e.line, f"duplicate id {e.index} (already defined on line {seen[e.index]})")
        seen[e.index] = e.line


_INDEX_KEYS = ("index", "idx", "id", "label_id", "labelid", "label_index", "value", "no", "no.", "label")
_NAME_KEYS = ("name", "label_name", "labelname", "structure", "structure_name", "abbreviation", "label")
_CHANNEL_KEYS = {"R": ("r", "red"), "G": ("g", "green"), "B": ("b", "blue")}
_ALPHA_KEYS = ("a", "alpha", "opacity")


def _as_int(text: str) -> Optional[int]:
    return int(text) if re.fullmatch(r"[+-]?\d+", text) else None


def _split_fields(line: str, delimiter: Optional[str]) -> List[str]:
    if delimiter is None:
        return shlex.split(line, posix=True)
    row = next(csv.reader([line], delimiter=delimiter, skipinitialspace=True, strict=True))
    return [f.strip() for f in row]


def _detect_delimiter(line: str) -> Optional[str]:
    for d in (",", ";", "\t"):
        if d in line:
            return d
    return None  # whitespace


def _channel(path: str, line: int, name: str, text: Optional[str]) -> int:
    value = _as_int(text or "")
    if value is None or not 0 <= value <= 255:
        raise ColorFileError(path, line, f"{name} value {text!r} is not an integer in 0..255")
    return value


def _header_columns(path: str, line: int, raw: List[str], header: List[str]) -> Dict[str, Optional[int]]:
    def find(keys: Sequence[str], exclude: Optional[int] = None) -> Optional[int]:
        for key in keys:
            for i, h in enumerate(header):
                if h == key and i != exclude:
                    return i
        return None

    cols: Dict[str, Optional[int]] = {}
    cols["index"] = find(_INDEX_KEYS)
    cols["name"] = find(_NAME_KEYS, exclude=cols["index"])
    for ch, keys in _CHANNEL_KEYS.items():
        cols[ch] = find(keys)
    cols["A"] = find(_ALPHA_KEYS)
    missing = [k for k in ("index", "R", "G", "B") if cols[k] is None]
    if missing:
        raise ColorFileError(
            path, line,
            f"first field {raw[0]!r} is not an integer index, so the line was taken as a header, "
            f"but it has no {'/'.join(missing)} column (header: {','.join(raw)})",
        )
    return cols


def _read_colorfile(path: str, text: str) -> List[ColorTableEntry]:
    """The colour file: ``index,name,R,G,B[,A]`` lines, an optional header naming the columns,
    comma/semicolon/tab/whitespace delimiters (see :func:`read_colorfile`)."""
    lines = _content_lines(text)
    if not lines:
        raise ColorFileError(path, None, "no label entries (the file is empty or only has comments)")
    delimiter = _detect_delimiter(lines[0][1])
    rows: List[Tuple[int, List[str]]] = []
    for n, line in lines:
        try:
            rows.append((n, _split_fields(line, delimiter)))
        except (csv.Error, ValueError) as exc:
            raise ColorFileError(path, n, f"cannot split the line into fields ({exc})") from None

    # Column positions: header-defined, or the fixed index,name,R,G,B[,A] layout.
    first_line, first = rows[0]
    header: Optional[List[str]] = None
    cols: Dict[str, Optional[int]] = {}
    if first and _as_int(first[0]) is None:
        header = [re.sub(r"[\s\-]+", "_", h.strip().lower()) for h in first]
        rows = rows[1:]
        cols = _header_columns(path, first_line, first, header)

    entries: List[ColorTableEntry] = []
    seen: Dict[int, int] = {}
    for n, fields in rows:
        if header is not None:
            if len(fields) != len(header):
                raise ColorFileError(
                    path, n, f"expected {len(header)} fields as in the header on line {first_line}, got {len(fields)}"
                )
            got = {key: None if col is None else fields[col] for key, col in cols.items()}
            idx_s, name, rs, gs, bs, as_ = (got[k] for k in ("index", "name", "R", "G", "B", "A"))
        else:
            if len(fields) not in (5, 6):
                raise ColorFileError(
                    path, n, f"expected 5 fields (index,name,R,G,B) or 6 (index,name,R,G,B,A), got {len(fields)}"
                )
            idx_s, name, rs, gs, bs = fields[:5]
            as_ = fields[5] if len(fields) == 6 else None
        index = _as_int(idx_s or "")
        if index is None:
            raise ColorFileError(path, n, f"index {idx_s!r} is not an integer")
        if index < 0:
            raise ColorFileError(path, n, f"index {index} is negative")
        if index > MAX_LABEL_ID:
            raise ColorFileError(path, n, f"index {index} is out of range: ids are integers up to 2^53")
        rgb = tuple(_channel(path, n, ch, v) / 255.0 for ch, v in (("R", rs), ("G", gs), ("B", bs)))
        alpha = None if as_ is None else _channel(path, n, "A", as_) / 255.0
        if index in seen:
            raise ColorFileError(path, n, f"duplicate index {index} (already defined on line {seen[index]})")
        seen[index] = n
        entries.append(ColorTableEntry(index, name or "", rgb, alpha, True, n))  # type: ignore[arg-type]
    if not entries:
        raise ColorFileError(path, None, f"no label entries (only the header on line {first_line})")
    lit = [e for e in entries if any(e.rgb)]
    if lit and all(c * 255.0 in (0.0, 1.0) for e in entries for c in e.rgb):
        warnings.warn(VoxrayWarning(
            f"{path}: every colour component is 0 or 1; the colour file's R, G, B are 0-255, so these labels "
            "draw near black. If they are 0-1 fractions, multiply them by 255"), stacklevel=3)
    return entries


def _read_slicer(path: str, text: str) -> List[ColorTableEntry]:
    for n, line in enumerate(text.splitlines(), start=1):
        if line.startswith("# Color procedural file"):
            raise ColorFileError(path, n, "is a Slicer procedural colour file, not a colour table")
    entries = []
    for n, line in _content_lines(text):
        fields = line.split()
        if len(fields) not in (5, 6):
            raise ColorFileError(
                path, n, f"expected 6 fields 'id name R G B A' (Slicer .ctbl; names without spaces), got {len(fields)}"
            )
        index = _int_field(path, n, "id", fields[0], lo=0)
        name = fields[1]
        if len(name) > 1 and name.startswith("'") and name.endswith("'"):
            name = name.strip("'")  # Slicer trims ticks around names copied from a MRML file
        rgb = tuple(_float_field(path, n, ch, v, 0.0, 255.0) / 255.0 for ch, v in zip("RGB", fields[2:5]))
        alpha = _float_field(path, n, "A", fields[5], 0.0, 255.0) / 255.0 if len(fields) == 6 else None
        entries.append(ColorTableEntry(index, name, rgb, alpha, True, n))  # type: ignore[arg-type]
    return entries


def _read_itksnap(path: str, text: str) -> List[ColorTableEntry]:
    names = ("IDX", "-R-", "-G-", "-B-", "-A-", "VIS", "MSH")
    entries = []
    for n, line in _content_lines(text):
        q = line.find('"')
        if q < 0:
            raise ColorFileError(path, n, 'expected IDX -R- -G- -B- -A- VIS MSH "LABEL": no quoted label')
        end = line.find('"', q + 1)
        if end < 0:
            raise ColorFileError(path, n, f"the label {line[q:]!r} has no closing double quote")
        if line[end + 1:].strip():
            raise ColorFileError(path, n, f"unexpected text {line[end + 1:].strip()!r} after the quoted label")
        fields = line[:q].split()
        if len(fields) != 7:
            raise ColorFileError(path, n, f'expected 7 fields before the label (IDX -R- -G- -B- -A- VIS MSH), got {len(fields)}')
        index = _int_field(path, n, names[0], fields[0], lo=0)
        rgb = tuple(_int_field(path, n, ch, v, 0, 255) / 255.0 for ch, v in zip(names[1:4], fields[1:4]))
        alpha = _float_field(path, n, "-A-", fields[4], 0.0, 1.0)
        visible = _int_field(path, n, "VIS", fields[5], 0, 1) == 1
        _int_field(path, n, "MSH", fields[6], 0, 1)
        entries.append(ColorTableEntry(index, line[q + 1:end], rgb, alpha, visible, n))  # type: ignore[arg-type]
    return entries


def _read_freesurfer(path: str, text: str) -> List[ColorTableEntry]:
    entries = []
    for n, line in _content_lines(text):
        fields = line.split()
        if len(fields) not in (6, 7):
            raise ColorFileError(
                path, n, f"expected 6 fields 'id name R G B T' (and an optional tissue type), got {len(fields)}"
            )
        index = _int_field(path, n, "id", fields[0], lo=0)
        rgb = tuple(_int_field(path, n, ch, v, 0, 255) / 255.0 for ch, v in zip("RGB", fields[2:5]))
        transparency = _int_field(path, n, "T (transparency)", fields[5], 0, 255)
        if len(fields) == 7:
            _int_field(path, n, "tissue type", fields[6])
        entries.append(ColorTableEntry(index, fields[1], rgb, (255 - transparency) / 255.0, True, n))  # type: ignore[arg-type]
    return entries


_READERS = {"colorfile": _read_colorfile, "slicer": _read_slicer, "itksnap": _read_itksnap,
            "freesurfer": _read_freesurfer}


def read_colortable(path: PathLike, *, format: Optional[str] = None) -> List[ColorTableEntry]:
    """Reads a label colour table in any of :data:`FORMATS`.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    format : {"colorfile", "slicer", "itksnap", "freesurfer"}, optional
        The format; default: :func:`detect_format`.

    Returns
    -------
    list of ColorTableEntry
        In file order.

    Raises
    ------
    FileNotFoundError
        No such file.
    ColorFileError
        A bad line (the message names the file, the line, the field and the value), a duplicated
        id (naming both lines), or no entries at all.

    Examples
    --------
    >>> import os, pathlib, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "lut.txt")
    >>> _ = pathlib.Path(path).write_text("0  Unknown  0 0 0 0\\n17 Left-Hippocampus 220 216 20 0\\n")
    >>> entry = read_colortable(path)[1]
    >>> entry.index, entry.name, entry.rgb255, entry.alpha, entry.visible, entry.line
    (17, 'Left-Hippocampus', (220, 216, 20), 1.0, True, 2)
    """
    p = os.fspath(path)
    fmt = _normalise_format(format)
    text = _read_text(p)
    if fmt is None:
        fmt = detect_format(p, text)
    entries = _READERS[fmt](p, text)
    if not entries:
        raise ColorFileError(p, None, "no label entries (the file is empty or only has comments)")
    _check_duplicates(p, entries)
    return entries


def read_names(path: PathLike) -> Optional[Dict[int, str]]:
    """The ``{id: name}`` of a label table that names its labels and gives no colours, such as
    the D99 atlas's ``id;abbreviation;full name;...`` lines, or None when the file is not one.

    Every entry line must be ``id<delimiter>name[<delimiter>...]`` (comma, semicolon or tab)
    with an integer id, a name that is not a number and no colour among the next three fields;
    the name is the second field. :meth:`voxray.LabelTable.from_file` (and so the CLI's
    ``--labels``) gives such a table the fallback palette.

    Examples
    --------
    >>> import os, pathlib, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "atlas.txt")
    >>> _ = pathlib.Path(path).write_text("1;pu;putamen\\n2;cd;caudate nucleus\\n")
    >>> read_names(path)
    {1: 'pu', 2: 'cd'}
    """
    p = os.fspath(path)
    lines = _content_lines(_read_text(p))
    if not lines:
        return None
    delimiter = _detect_delimiter(lines[0][1])
    if delimiter is None:
        return None
    names: Dict[int, str] = {}
    for _, line in lines:
        try:
            fields = _split_fields(line, delimiter)
        except csv.Error:
            return None
        label = _as_int(fields[0]) if fields else None
        if label is None or len(fields) < 2 or not fields[1] or _is_number(fields[1]) or label in names:
            return None
        if len(fields) >= 5 and all(_as_int(f) is not None for f in fields[2:5]):
            return None  # R, G, B: a colour file
        names[label] = fields[1]
    return names


def read_colorfile(path: PathLike) -> List[ColorTableEntry]:
    """Reads a colour file (``index,name,R,G,B``, RGB 0..255): :func:`read_colortable` with
    ``format="colorfile"``.

    Format
    ------
    * One label per line: ``index,name,R,G,B`` or ``index,name,R,G,B,A``; ``index`` is an
      integer >= 0, R, G, B (and A) are integers 0..255. ``A`` is opacity (255 = opaque, the 3D
      Slicer colour-table convention); it is stored as ``alpha = A / 255``. FreeSurfer's LUT,
      whose 4th colour column is a transparency, is a format of its own (``"freesurfer"``).
    * Optional header: if the first entry line's first field is not an integer, the line is a
      header naming the columns (case-insensitive). Then the columns used are the index
      (``index``/``id``/``idx``/``value`` or ``label``), the name (``name``, or ``label`` when
      another column is the index), ``R``/``red``, ``G``/``green``, ``B``/``blue`` and
      optionally ``A``/``alpha``/``opacity`` (0..255); extra columns are ignored.
    * Blank lines and lines starting with ``#`` are ignored; whitespace around fields is
      stripped; names may be quoted (CSV rules).
    * Delimiter: the first entry line decides: comma if it has one, else semicolon, else tab,
      else whitespace (shell-like quoting).

    Returns
    -------
    list of ColorTableEntry
        In file order; ``rgb`` in [0, 1] (the file's values / 255).

    Raises
    ------
    FileNotFoundError
        The file does not exist.
    ColorFileError
        Wrong number of fields, non-integer or negative index, RGB/A not an integer in 0..255,
        duplicate index (both lines are named), a header without the needed columns, or no
        entries at all. ``.line`` is the 1-based line number (None for whole-file problems).

    Examples
    --------
    >>> import os, pathlib, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "colors.txt")
    >>> _ = pathlib.Path(path).write_text("0,background,0,0,0\\n2,brain,255,255,0,128\\n")
    >>> entry = read_colorfile(path)[1]
    >>> entry.name, entry.rgb255, round(entry.alpha, 3)
    ('brain', (255, 255, 0), 0.502)
    """
    return read_colortable(path, format="colorfile")


# --------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------


def _name_without_spaces(entry: ColorTableEntry, fmt: str) -> str:
    name = re.sub(r"\s+", "_", entry.name.strip())
    if not name:
        name = f"label_{entry.index}"
    if name.startswith("#"):
        raise VoxrayError(f"label {entry.index}: name {entry.name!r} starts with '#', which {fmt} reads as a comment")
    return name


def _effective_alpha(e: ColorTableEntry) -> float:
    """The opacity the label is drawn with (0 when hidden; 1 when the entry has none)."""
    if not e.visible:
        return 0.0
    return 1.0 if e.alpha is None else e.alpha


def _fmt255(value: float) -> int:
    return int(round(min(max(value, 0.0), 1.0) * 255.0))


def _write_colorfile_text(entries: Sequence[ColorTableEntry], background: Optional[int]) -> str:
    import csv
    import io

    with_alpha = any(abs(_effective_alpha(e) - 1.0) > 1e-9 for e in entries if e.index != background)
    buf = io.StringIO()  # no header or comment: the plain layout other tools read
    writer = csv.writer(buf, lineterminator="\n")
    for e in entries:
        if "\n" in e.name or "\r" in e.name:
            raise VoxrayError(f"label {e.index}: name {e.name!r} holds a line break")
        row: List[Union[int, str]] = [e.index, e.name, *e.rgb255]
        if with_alpha:
            row.append(_fmt255(_effective_alpha(e)))
        writer.writerow(row)
    return buf.getvalue()


def _write_slicer_text(entries: Sequence[ColorTableEntry], filename: str) -> str:
    out = [f"# Color table file {filename}", f"# {len(entries)} values"]
    for e in entries:
        r, g, b = e.rgb255
        out.append(f"{e.index} {_name_without_spaces(e, 'Slicer')} {r} {g} {b} {_fmt255(_effective_alpha(e))}")
    return "\n".join(out) + "\n"


_ITKSNAP_HEADER = """\
################################################
# ITK-SnAP Label Description File
# File format:
# IDX   -R-  -G-  -B-  -A--  VIS MSH  LABEL
# Fields:
#    IDX:   Zero-based index
#    -R-:   Red color component (0..255)
#    -G-:   Green color component (0..255)
#    -B-:   Blue color component (0..255)
#    -A-:   Label transparency (0.00 .. 1.00)
#    VIS:   Label visibility (0 or 1)
#    IDX:   Label mesh visibility (0 or 1)
#  LABEL:   Label description
################################################
"""


def _write_itksnap_text(entries: Sequence[ColorTableEntry]) -> str:
    out = [_ITKSNAP_HEADER.rstrip("\n")]
    for e in entries:
        if '"' in e.name or "\n" in e.name or "\r" in e.name:
            raise VoxrayError(f"label {e.index}: name {e.name!r} holds a double quote or line break, "
                              "which an ITK-SNAP label description cannot hold")
        r, g, b = e.rgb255
        alpha = 1.0 if e.alpha is None else min(max(e.alpha, 0.0), 1.0)
        vis = 1 if e.visible else 0
        out.append(f"{e.index:>5} {r:>5} {g:>4} {b:>4} {alpha:>8.6g} {vis:>2} {vis:>2}    \"{e.name}\"")
    return "\n".join(out) + "\n"


def _write_freesurfer_text(entries: Sequence[ColorTableEntry]) -> str:
    out = ["# FreeSurfer colour lookup table written by voxray (T = transparency: 0 = opaque, alpha = 255 - T)",
           f"{'#No.':<4}{' Label Name:':<40} {'R':>3} {'G':>3} {'B':>3} {'T':>3}"]
    for e in entries:
        r, g, b = e.rgb255
        t = 255 - _fmt255(_effective_alpha(e))
        out.append(f"{e.index:<4d}{_name_without_spaces(e, 'FreeSurfer'):<40} {r:>3d} {g:>3d} {b:>3d} {t:>3d}")
    return "\n".join(out) + "\n"


def write_colortable(path: PathLike, entries: Iterable[ColorTableEntry], *, format: Optional[str] = None,
                     background: Optional[int] = 0) -> None:
    """Writes label entries as a colour table, atomically (no partial file on failure).

    Parameters
    ----------
    path : str or os.PathLike
        The file to write (replaced if it exists).
    entries : iterable of ColorTableEntry
        The labels, written sorted by id.
    format : {"colorfile", "slicer", "itksnap", "freesurfer"}, optional
        Default: from the extension (``.ctbl`` Slicer, ``.csv`` colour file, ``*LUT.txt``
        FreeSurfer); other names need ``format=``.
    background : int or None
        For the colour file only: the id left out of the decision whether to write the ``A``
        column (the background is transparent anyway).

    Notes
    -----
    Colours are written as 0-255 integers (rounded). The opacity written is the label's opacity,
    0 when it is hidden (ITK-SNAP keeps opacity and visibility apart: ``-A-`` and ``VIS``/``MSH``).
    FreeSurfer gets ``T = 255 - round(255 * opacity)``. Slicer and FreeSurfer names lose their
    spaces (written as ``_``, Slicer's convention); empty names become ``label_<id>`` there. The
    colour file gets an ``A`` column only when some label is not fully opaque.

    Examples
    --------
    >>> import os, pathlib, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "labels.txt")
    >>> write_colortable(path, [ColorTableEntry(1, "left ventricle", (1, 0, 0), 1.0)], format="itksnap")
    >>> pathlib.Path(path).read_text().splitlines()[-1]
    '    1   255    0    0        1  1  1    "left ventricle"'
    """
    p = os.fspath(path)
    fmt = _normalise_format(format) or _format_from_name(p)
    if fmt is None:
        raise VoxrayError(
            f"{p}: cannot tell the colour-table format from the file name; pass format= one of {', '.join(FORMATS)} "
            "(.ctbl is Slicer, .csv the index,name,R,G,B colour file, *LUT.txt FreeSurfer)"
        )
    rows = sorted(entries, key=lambda e: e.index)
    if not rows:
        raise VoxrayError(f"{p}: no labels to write")
    seen = set()
    for e in rows:
        if e.index < 0:
            raise VoxrayError(f"label {e.index}: ids must be >= 0 in a colour table")
        if e.index in seen:
            raise VoxrayError(f"label {e.index} is listed twice")
        seen.add(e.index)
    if fmt == "colorfile":
        text = _write_colorfile_text(rows, background)
    elif fmt == "slicer":
        text = _write_slicer_text(rows, os.path.basename(p))
    elif fmt == "itksnap":
        text = _write_itksnap_text(rows)
    else:
        text = _write_freesurfer_text(rows)
    write_text(p, text)


# --------------------------------------------------------------------------
# LabelTable conversion
# --------------------------------------------------------------------------


def table_from_entries(entries: Sequence[ColorTableEntry], *, opacity: float = 1.0, background: Optional[int] = 0,
                       missing: str = "color") -> "LabelTable":
    """A :class:`~voxray.LabelTable` from colour-table entries.

    Each label's opacity is ``opacity`` times the entry's alpha (1 when the entry has none);
    ITK-SNAP's ``VIS = 0`` hides the label; ``background`` is hidden as always.

    Examples
    --------
    >>> t = table_from_entries([ColorTableEntry(3, "bone", (1.0, 1.0, 1.0), 0.5)], opacity=0.5)
    >>> t.rgba(3)
    (1.0, 1.0, 1.0, 0.25)
    """
    from .transfer import LabelTable

    opacity = float(opacity)
    table = LabelTable({e.index: e.rgb for e in entries}, opacity=opacity, names={e.index: e.name for e in entries},
                       background=background, missing=missing)
    for e in entries:
        if background is not None and e.index == int(background):
            continue
        if e.alpha is not None:
            table.set_opacity(e.index, opacity * e.alpha)
        if not e.visible:
            table.hide(e.index)
    return table


def entries_from_table(table: "LabelTable") -> List[ColorTableEntry]:
    """The entries of a :class:`~voxray.LabelTable`, sorted by id (alpha = the label's opacity).

    Examples
    --------
    >>> from voxray import LabelTable
    >>> entries_from_table(LabelTable({1: (1, 0, 0)}, opacity=0.5))[1]
    ColorTableEntry(index=1, name='', rgb=(1.0, 0.0, 0.0), alpha=0.5, visible=True, line=None)
    """
    out = []
    for label in table.labels():
        r, g, b = table._colors[label]
        out.append(ColorTableEntry(label, table.names.get(label, ""), (r, g, b), table._opacity[label],
                                   table._visible[label]))
    return out
