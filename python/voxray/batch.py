"""Batch rendering of whole datasets on dask.distributed: ``voxray.batch`` and ``voxray batch``.

A manifest (CSV or JSON) lists one row per input; each row becomes one Dask task that writes the
row's outputs (a still, a turntable, a montage of orthogonal views) atomically and then a small
sidecar (``.<name>.done.json``) holding a hash of the row and of its inputs' sizes and modification
times. A rerun skips every row whose sidecar matches and whose outputs exist, so a batch stopped by
a crash or Ctrl-C resumes where it was. A row that fails (a missing file, a bad table, a bad value)
is reported in the summary with its reason; the other rows go on. Dask reschedules the rows of a
worker that dies. The outputs are indexed in ``index.html`` (thumbnails) and ``index.csv``.

Workers must be able to import voxray and read the inputs by the manifest's paths (a shared file
system, or URLs): the rows travel to the workers, never the voxels.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import hashlib
import html
import io
import json
import math
import os
import re
import sys
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from ._atomic import atomic_path, write_text
from .errors import VoxrayError

__all__ = ["batch", "BatchResult", "ManifestError", "read_manifest", "MANIFEST_COLUMNS", "VIEWS"]

PathLike = Union[str, "os.PathLike[str]"]

#: The views a row may ask for, and the file each writes (``<name>`` is the row's name).
VIEWS = {
    "still": "<name>.png: one image",
    "turntable": "<name>.turntable.gif: frames over one turn about the vertical axis",
    "montage": "<name>.montage.png: front, side and top views side by side",
}

#: Manifest columns (CSV header names, JSON keys) and what they hold.
MANIFEST_COLUMNS = {
    "volume": "the volume file (or DICOM folder, or Zarr store); required",
    "name": "the outputs' base name (default the volume's file name without its extension)",
    "labels": "a label image drawn over the volume (needs colortable)",
    "colortable": "a label colour table: of labels, or of the volume itself when labels is empty",
    "label_opacity": "opacity of every label, in [0, 1] (default 1)",
    "preset": "a named transfer function (voxray presets)",
    "cmap": "a colour map name for the volume (over its value range)",
    "scene": "a scene-file template; its strings {volume} and {labels} become the row's paths",
    "views": "still, turntable, montage, separated by ';' or '|' (default still)",
    "size": "WxH (default 256x256)",
    "azimuth": "degrees (default 0)",
    "elevation": "degrees (default 20 for turntables, else 0)",
    "frames": "turntable frames (default 12)",
    "blend": "composite, mip, minip, average, additive",
}

_SIDE_CAR = ".{name}.done.json"


class ManifestError(VoxrayError):
    """A manifest that cannot be read, or a bad value in it (names the file, row, column, value)."""


@dataclasses.dataclass
class BatchResult:
    """What :func:`batch` did.

    Attributes
    ----------
    done : list of str
        Names of the rows rendered by this run.
    skipped : list of str
        Names of the rows complete from an earlier run (same row, same inputs).
    failed : list of dict
        One per failed row: ``row`` (1-based, in the manifest's order), ``name``, ``input`` (the
        volume as written in the manifest) and ``error`` (the message).
    index : Path
        The ``index.html`` written (``index.csv`` beside it).
    """

    done: List[str]
    skipped: List[str]
    failed: List[Dict[str, Any]]
    index: Path

    def __str__(self) -> str:
        lines = [f"{len(self.done)} rendered, {len(self.skipped)} already complete, {len(self.failed)} failed"]
        lines += [f"  row {f['row']} ({f['input']}): {f['error']}" for f in self.failed]
        return "\n".join(lines)


# --- the manifest -------------------------------------------------------------------------------

def _stem(path: str) -> str:
    name = Path(path.rstrip("/")).name
    for ext in (".nii.gz", ".ome.zarr", ".tar.gz"):
        if name.lower().endswith(ext):
            return name[: -len(ext)]
    return Path(name).stem or name


def read_manifest(path: PathLike) -> List[Dict[str, Any]]:
    """The rows of a CSV or JSON manifest, as dicts of the given columns (empty cells left out).

    A JSON manifest is a list of objects, or ``{"defaults": {...}, "rows": [...]}`` whose defaults
    apply to every row. An unknown column is an error naming it; values are checked per row when
    the row renders, so that one bad row does not stop the others.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> path = pathlib.Path(tempfile.mkdtemp(), "m.csv")
    >>> _ = path.write_text("volume,views\\na.nii.gz,still;montage\\nb.mha,\\n")
    >>> read_manifest(path)
    [{'volume': 'a.nii.gz', 'views': 'still;montage'}, {'volume': 'b.mha'}]
    """
    path = Path(os.fspath(path))
    if path.suffix.lower() not in (".json", ".csv", ".tsv"):
        raise ManifestError(f"{path}: a manifest is .csv, .tsv or .json, got {path.suffix or 'no extension'!r}")
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ManifestError(f"{path}: no such manifest") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ManifestError(f"{path}: cannot read the manifest ({exc})") from None
    rows: List[Dict[str, Any]] = []
    if path.suffix.lower() == ".json":
        try:
            spec = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ManifestError(f"{path}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
        defaults: Mapping[str, Any] = {}
        if isinstance(spec, dict):
            extra = sorted(set(spec) - {"defaults", "rows"})
            if extra:
                raise ManifestError(f"{path}: unknown key {extra[0]!r}; a JSON manifest has 'rows' and 'defaults'")
            defaults, spec = spec.get("defaults", {}), spec.get("rows")
            if not isinstance(defaults, dict):
                raise ManifestError(f"{path}: defaults must be an object, got {type(defaults).__name__}")
        if not isinstance(spec, list):
            raise ManifestError(f"{path}: a JSON manifest is a list of rows (objects) or {{\"rows\": [...]}}")
        for n, row in enumerate(spec, 1):
            if not isinstance(row, dict):
                raise ManifestError(f"{path}: row {n} must be an object, got {type(row).__name__}")
            rows.append({**defaults, **{k: v for k, v in row.items() if v is not None and v != ""}})
        where = "key"
    else:
        reader = csv.DictReader(io.StringIO(text), delimiter="\t" if path.suffix.lower() == ".tsv" else ",")
        if not reader.fieldnames:
            raise ManifestError(f"{path}: empty manifest; the first line names the columns (volume, ...)")
        for n, row in enumerate(reader, 1):
            if None in row:
                raise ManifestError(f"{path}: row {n} (line {reader.line_num}) has more cells than the header has columns")
            rows.append({k.strip(): v.strip() for k, v in row.items() if v is not None and v.strip() != ""})
        where = "column"
    for n, row in enumerate(rows, 1):
        for key in row:
            if key not in MANIFEST_COLUMNS:
                raise ManifestError(f"{path}: row {n}: unknown {where} {key!r}; the columns are "
                                    f"{', '.join(MANIFEST_COLUMNS)}")
        if "volume" not in row:
            raise ManifestError(f"{path}: row {n}: the {where} 'volume' is empty; every row names its volume")
    return rows


@dataclasses.dataclass
class _Row:
    """One manifest row, its paths resolved, ready to travel to a worker."""

    number: int
    name: str
    spec: Dict[str, Any]  # the row as given (for the hash and the index)
    paths: Dict[str, str]  # volume, labels, colortable, scene: resolved
    source: str  # the manifest, for messages


def _rows(manifest: PathLike) -> List[_Row]:
    path = Path(os.fspath(manifest))
    base = path.parent
    out: List[_Row] = []
    names: Dict[str, int] = {}
    for n, spec in enumerate(read_manifest(path), 1):
        paths = {}
        for key in ("volume", "labels", "colortable", "scene"):
            if key in spec:
                value = str(spec[key])
                paths[key] = value if "://" in value or os.path.isabs(value) else str(base / value)
        name = str(spec.get("name") or _stem(str(spec["volume"])))
        if not name or any(c in name for c in "/\\\0") or name.startswith("."):
            raise ManifestError(f"{path}: row {n}: name {name!r} must be a plain file name (no '/', not starting with '.')")
        if name in names:
            raise ManifestError(f"{path}: rows {names[name]} and {n} both write outputs named {name!r}; "
                                "give one of them a 'name'")
        names[name] = n
        out.append(_Row(n, name, spec, paths, str(path)))
    return out


# --- one row ------------------------------------------------------------------------------------

def _input_stamp(path: str) -> List[Any]:
    """What says an input changed: its size and modification time (every file of a folder)."""
    if "://" in path:
        return [path]
    p = Path(path)
    try:
        if p.is_dir():
            return [path] + [[str(f.relative_to(p)), f.stat().st_size, f.stat().st_mtime_ns]
                             for f in sorted(p.rglob("*")) if f.is_file()]
        st = p.stat()
    except OSError:
        return [path, None]
    return [path, st.st_size, st.st_mtime_ns]


def _row_hash(row: _Row) -> str:
    from . import __version__

    stamp = {"row": row.spec, "inputs": {k: _input_stamp(v) for k, v in sorted(row.paths.items())}, "voxray": __version__}
    return hashlib.sha256(json.dumps(stamp, sort_keys=True, default=str).encode()).hexdigest()


class _BadValue(VoxrayError):
    pass


def _value(row: _Row, column: str, parse: Any, default: Any) -> Any:
    if column not in row.spec:
        return default
    raw = row.spec[column]
    try:
        return parse(raw)
    except (TypeError, ValueError) as exc:
        raise _BadValue(f"{row.source}: row {row.number}, column {column!r}: bad value {raw!r} ({exc})") from None


def _parse_size(raw: Any) -> Tuple[int, int]:
    if isinstance(raw, (list, tuple)) and len(raw) == 2:
        w, h = (int(v) for v in raw)
    else:
        parts = str(raw).lower().split("x")
        if len(parts) != 2:
            raise ValueError("give WxH, like 256x256")
        w, h = (int(p) for p in parts)
    if not (1 <= w <= 16384 and 1 <= h <= 16384):
        raise ValueError("width and height must lie in 1..16384")
    return w, h


def _parse_views(raw: Any) -> List[str]:
    items = raw if isinstance(raw, list) else str(raw).replace("|", ";").split(";")
    views = [str(v).strip().lower() for v in items if str(v).strip()]
    for v in views:
        if v not in VIEWS:
            raise ValueError(f"unknown view {v!r}; the views are {', '.join(VIEWS)}")
    if not views:
        raise ValueError("no view given")
    return list(dict.fromkeys(views))


def _parse_float(raw: Any) -> float:
    value = float(raw)
    if not math.isfinite(value):
        raise ValueError("must be finite")
    return value


def _parse_frames(raw: Any) -> int:
    if isinstance(raw, float) and raw.is_integer():
        raw = int(raw)
    value = int(raw) if not isinstance(raw, bool) else -1
    if not 1 <= value <= 3600:
        raise ValueError("must be an integer in 1..3600")
    return value


def _parse_opacity(raw: Any) -> float:
    value = float(raw)
    if not 0.0 <= value <= 1.0:
        raise ValueError("must lie in [0, 1]")
    return value


def _subject(row: _Row) -> Any:
    """What the row draws: a Scene (template), a list of layers, or a Volume/Multiscale with keywords."""
    import voxray

    from .multiscale import is_zarr
    from .scene import parse_scene_text

    if "scene" in row.paths:
        for column in ("preset", "cmap", "colortable", "blend"):
            if column in row.spec:
                raise _BadValue(f"{row.source}: row {row.number}, column {column!r}: a scene template draws its own "
                                f"volumes; leave {column!r} empty")
        template = Path(row.paths["scene"])
        try:
            text = template.read_text(encoding="utf-8")
        except OSError as exc:
            raise VoxrayError(f"{template}: cannot read the scene template ({exc.strerror or exc})") from None
        spec = parse_scene_text(text, format="toml" if template.suffix.lower() == ".toml" else "json",
                                source=str(template))

        def fill(value: Any) -> Any:
            if isinstance(value, str):
                for key in ("volume", "labels"):
                    if "{" + key + "}" in value:
                        if key not in row.paths:
                            raise _BadValue(f"{row.source}: row {row.number}: the scene template {template} uses "
                                            f"{{{key}}} but the column {key!r} is empty")
                        value = value.replace("{" + key + "}", row.paths[key])
                return value
            if isinstance(value, list):
                return [fill(v) for v in value]
            if isinstance(value, dict):
                return {k: fill(v) for k, v in value.items()}
            return value

        return voxray.Scene.from_dict(fill(spec), base_dir=template.parent, source=str(template)), {}
    path = row.paths["volume"]
    vol = voxray.open(path) if is_zarr(path) else voxray.read(path)
    drawing: Dict[str, Any] = {}
    opacity = _value(row, "label_opacity", _parse_opacity, 1.0)
    if "preset" in row.spec and "cmap" in row.spec:
        raise _BadValue(f"{row.source}: row {row.number}: give 'preset' or 'cmap', not both")
    if "preset" in row.spec:
        named = voxray.preset(str(row.spec["preset"]))
        given = named.render_kwargs(range=vol.range if named.units == "normalized" else None)
        drawing.update(given)
    elif "cmap" in row.spec:
        drawing.update(cmap=str(row.spec["cmap"]), range=vol.range)
    if "blend" in row.spec:
        drawing["blend"] = str(row.spec["blend"])
    if "labels" in row.paths:
        if "colortable" not in row.paths:
            raise _BadValue(f"{row.source}: row {row.number}: column 'labels' needs a 'colortable'")
        table = voxray.LabelTable.from_file(row.paths["colortable"], opacity=opacity)
        labels = voxray.read(row.paths["labels"])
        return [voxray.Layer(vol, **drawing), voxray.Layer(labels, labels=table)], {}
    if "colortable" in row.paths:
        if drawing:
            raise _BadValue(f"{row.source}: row {row.number}: a volume drawn with a 'colortable' (a label field) "
                            "takes no 'preset', 'cmap' or 'blend'")
        drawing["labels"] = voxray.LabelTable.from_file(row.paths["colortable"], opacity=opacity)
    return vol, drawing


def _rgb8(img: Any) -> np.ndarray:
    """An image's opaque uint8 RGB (over its background; black for a transparent one)."""
    premultiplied = np.asarray(img.premultiplied, dtype=np.float32)
    rgb = premultiplied[..., :3]
    background = getattr(img, "background", None)
    if background is not None:
        rgb = rgb + (1.0 - premultiplied[..., 3:4]) * np.asarray(background, np.float32)
    return np.round(np.clip(rgb, 0.0, 1.0) * 255.0).astype(np.uint8)


def _save_png(array: np.ndarray, path: Path) -> None:
    from PIL import Image as PILImage

    with atomic_path(path) as tmp:
        PILImage.fromarray(array).save(tmp, format="PNG")


def render_row(row: _Row, outdir: str, *, backend: str = "cpu", threads: Optional[int] = 1) -> Dict[str, Any]:
    """Renders one row's outputs into ``outdir`` (then its sidecar); never raises for the row's own
    errors: returns ``{"name", "row", "status": "done" | "failed", "outputs", "error"}``."""
    import voxray

    out = Path(outdir)
    result: Dict[str, Any] = {"name": row.name, "row": row.number, "input": str(row.spec.get("volume")), "outputs": []}
    try:
        views = _value(row, "views", _parse_views, ["still"])
        size = _value(row, "size", _parse_size, (256, 256))
        azimuth = _value(row, "azimuth", _parse_float, 0.0)
        frames = _value(row, "frames", _parse_frames, 12)
        elevation = _value(row, "elevation", _parse_float, None)
        digest = _row_hash(row)
        subject, drawing = _subject(row)
        common = dict(backend=backend, threads=threads, **drawing)
        for view in views:
            if view == "still":
                target = out / f"{row.name}.png"
                img = voxray.render(subject, size=size, azimuth=azimuth, elevation=elevation or 0.0, **common)
                _save_png(_rgb8(img), target)
            elif view == "montage":
                target = out / f"{row.name}.montage.png"
                tiles = [_rgb8(voxray.render(subject, size=size, azimuth=azimuth + a, elevation=e, **common))
                         for a, e in ((0.0, 0.0), (90.0, 0.0), (0.0, 90.0))]
                _save_png(np.concatenate(tiles, axis=1), target)
            else:
                target = out / f"{row.name}.turntable.gif"
                voxray.turntable(subject, target, frames=frames, size=size, azimuth=azimuth,
                                 elevation=20.0 if elevation is None else elevation, progress=False, **common)
            result["outputs"].append(target.name)
        # Written last: its presence says every output above is complete.
        write_text(out / _SIDE_CAR.format(name=row.name),
                   json.dumps({"hash": digest, "row": row.number, "outputs": result["outputs"]}, indent=1))
        result["status"] = "done"
    except (VoxrayError, OSError, ValueError, KeyError) as exc:
        message = str(exc)
        if isinstance(exc, FileNotFoundError) and exc.filename is not None:
            message = f"{exc.filename}: no such file or directory"
        result.update(status="failed", error=message or type(exc).__name__)
    return result


def _complete(row: _Row, outdir: Path) -> Optional[List[str]]:
    """The outputs of an earlier run of the same row on the same inputs, if all are there."""
    try:
        side = json.loads((outdir / _SIDE_CAR.format(name=row.name)).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(side, dict) or side.get("hash") != _row_hash(row):
        return None
    outputs = side.get("outputs")
    if not isinstance(outputs, list) or not all(isinstance(o, str) and (outdir / o).is_file() for o in outputs):
        return None
    return outputs


# --- the index ----------------------------------------------------------------------------------

def _write_index(outdir: Path, rows: Sequence[_Row], results: Mapping[int, Dict[str, Any]]) -> Path:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["row", "name", "volume", "status", "outputs", "error"])
    cells = []
    for row in rows:
        r = results[row.number]
        writer.writerow([row.number, row.name, row.spec.get("volume", ""), r["status"], ";".join(r.get("outputs", [])),
                         r.get("error", "")])
        outputs = r.get("outputs", [])
        thumb = next((o for o in outputs if o.endswith(".png")), None) or next(iter(outputs), None)
        links = " ".join(f'<a href="{html.escape(o)}">{html.escape(o.split(".", 1)[-1])}</a>' for o in outputs)
        picture = (f'<a href="{html.escape(thumb)}"><img src="{html.escape(thumb)}" alt="{html.escape(row.name)}" '
                   'loading="lazy"></a>' if thumb else f'<div class="err">{html.escape(r.get("error", ""))}</div>')
        cells.append(f'<figure class="{r["status"]}">{picture}<figcaption>{row.number}. {html.escape(row.name)} '
                     f'{links}</figcaption></figure>')
    write_text(outdir / "index.csv", buf.getvalue())
    failed = sum(1 for r in results.values() if r["status"] == "failed")
    page = ("<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>voxray batch</title><style>"
            "body{font-family:sans-serif;background:#222;color:#ddd}figure{display:inline-block;margin:6px;"
            "vertical-align:top;max-width:260px}img{max-width:256px;max-height:256px}figcaption{font-size:12px}"
            "a{color:#9cf}.failed{outline:2px solid #c33}.err{color:#f99;font-size:12px;width:256px}</style></head>"
            f"<body><h1>voxray batch: {len(rows)} rows, {failed} failed</h1>\n" + "\n".join(cells) +
            "\n<p><a href=\"index.csv\">index.csv</a></p></body></html>\n")
    index = outdir / "index.html"
    write_text(index, page)
    return index


# --- the batch ----------------------------------------------------------------------------------

def batch(
    manifest: PathLike,
    outdir: PathLike,
    *,
    workers: Optional[int] = None,
    scheduler: Any = None,
    backend: str = "cpu",
    progress: Optional[bool] = None,
    retries: int = 0,
) -> BatchResult:
    """Renders every row of a manifest on dask.distributed; returns what was done, skipped and failed.

    Parameters
    ----------
    manifest : str or os.PathLike
        A ``.csv``/``.tsv`` (a header line of column names) or ``.json`` manifest
        (:func:`read_manifest`); columns in :data:`MANIFEST_COLUMNS`. Relative paths resolve against
        the manifest's folder.
    outdir : str or os.PathLike
        Where the outputs go (created if missing): per row the files of :data:`VIEWS`, a hidden
        sidecar, and ``index.html`` / ``index.csv`` for the whole batch.
    workers : int, optional
        Worker processes of a new ``distributed.LocalCluster`` (one thread each; default: one per
        core), closed at the end. ``0`` renders in this process, one row after another, without
        Dask. Not with ``scheduler``.
    scheduler : str or distributed.Client, optional
        A running scheduler's address (``tcp://host:8786``) or a Client to use instead of a local
        cluster. Its workers must import voxray and see the inputs at the manifest's paths.
    backend : str
        The engine of every row (default ``"cpu"``: the same bytes on every worker).
    progress : bool, optional
        Dask's progress bar on stderr; default: when stderr is a terminal.
    retries : int
        Dask's retries of a row whose task raised (a row's own errors do not raise: they are
        reported); a lost worker's rows are rescheduled by Dask regardless.

    Returns
    -------
    BatchResult

    Examples
    --------
    >>> import pathlib, tempfile, numpy as np, voxray, voxray.io
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> a = np.zeros((16, 16, 16), np.uint8); a[4:12, 4:12, 4:12] = 200
    >>> voxray.io.write_image(folder / "cube.mha", a)
    >>> _ = (folder / "m.csv").write_text("volume,cmap,views,size\\ncube.mha,gray,still,32x32\\nmissing.mha,gray,still,32x32\\n")
    >>> result = voxray.batch(folder / "m.csv", folder / "out", workers=0)
    >>> result.done, [f["row"] for f in result.failed]
    (['cube'], [2])
    >>> voxray.batch(folder / "m.csv", folder / "out", workers=0).skipped
    ['cube']
    """
    rows = _rows(manifest)
    if workers is not None and scheduler is not None:
        raise VoxrayError("give workers= (a new local cluster) or scheduler= (a running one), not both")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise VoxrayError(f"workers={workers!r} must be an integer >= 0 (0: in this process, without Dask)")
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise VoxrayError(f"retries={retries!r} must be an integer >= 0")
    out = Path(os.fspath(outdir))
    if out.exists() and not out.is_dir():
        raise VoxrayError(f"{out}: the output folder is a file")
    out.mkdir(parents=True, exist_ok=True)
    if progress is None:
        progress = bool(getattr(sys.stderr, "isatty", lambda: False)())

    results: Dict[int, Dict[str, Any]] = {}
    todo: List[_Row] = []
    skipped: List[str] = []
    for row in rows:
        outputs = _complete(row, out)
        if outputs is None:
            todo.append(row)
        else:
            skipped.append(row.name)
            results[row.number] = {"name": row.name, "row": row.number, "status": "skipped", "outputs": outputs}
    if todo:
        if workers == 0:
            for row in todo:
                try:
                    results[row.number] = render_row(row, str(out), backend=backend)
                except Exception as exc:  # as a Dask task that raised past render_row is reported
                    results[row.number] = _raised(row, exc)
        else:
            for r in _on_dask(todo, out, workers=workers, scheduler=scheduler, backend=backend, progress=progress,
                              retries=retries):
                results[r["row"]] = r
    _remove_stale_temporaries(out, [r.name for r in todo])
    index = _write_index(out, rows, results)
    done = [results[r.number]["name"] for r in todo if results[r.number]["status"] == "done"]
    failed = [{"row": r.number, "name": r.name, "input": str(r.spec.get("volume")), "error": results[r.number]["error"]}
              for r in rows if results[r.number]["status"] == "failed"]
    return BatchResult(done=done, skipped=skipped, failed=failed, index=index)


def _raised(row: _Row, exc: BaseException) -> Dict[str, Any]:
    """The result of a row whose render raised something other than its own input errors."""
    return {"name": row.name, "row": row.number, "input": str(row.spec.get("volume")), "status": "failed",
            "outputs": [], "error": f"{type(exc).__name__}: {exc}"}


def _remove_stale_temporaries(out: Path, names: Sequence[str]) -> None:
    """Removes the temporaries (voxray._atomic's hidden ``.stem.<8 hex>.tmp.ext``) of these rows'
    outputs: a worker killed mid-write leaves its temporary behind, and every task of the batch has
    ended when this runs."""
    pattern = re.compile(r"^\.(.+)\.[0-9a-f]{8}\.tmp(\.[^.]*)?$")
    wanted = set(names)
    for p in out.iterdir():
        m = pattern.match(p.name)
        stem = m.group(1).lstrip(".") if m else ""  # a sidecar's own stem starts with a dot
        if m and p.is_file() and (stem in wanted or any(stem.startswith(n + ".") for n in wanted)):
            with contextlib.suppress(OSError):
                p.unlink()


def _on_dask(rows: Sequence[_Row], out: Path, *, workers: Optional[int], scheduler: Any, backend: str,
             progress: bool, retries: int) -> List[Dict[str, Any]]:
    from distributed import as_completed

    from .distributed import connect

    client, to_close = connect(workers, scheduler, what="batch rendering")
    try:
        futures = {client.submit(render_row, row, str(out), backend=backend, key=f"voxray-batch-{row.number}-{row.name}",
                                 pure=False, retries=retries): row for row in rows}
        if progress:
            from distributed.diagnostics.progressbar import progress as dask_progress

            dask_progress(list(futures), notebook=False)
        results = []
        for future in as_completed(futures):
            row = futures[future]
            try:
                results.append(future.result())
            except Exception as exc:  # a task that raised past render_row, or a worker killed too often
                results.append(_raised(row, exc))
        return results
    finally:
        for thing in to_close:
            thing.close()
