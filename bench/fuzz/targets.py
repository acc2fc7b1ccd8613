"""Fuzz targets: every parser a user's file or option reaches, with one oracle.

The oracle (issue 23): each input gives a valid result or a clear :class:`voxray.VoxrayError` (for
the CLI's option parsers: a one-line exit with status 2) — never another exception, a hang or a
crash. ``check(name, data)`` runs one input through one target and raises :class:`Finding` when the
oracle fails; the driver (``bench/fuzz/run.py``, atheris) and the regression replay
(``tests/test_fuzz.py``) share it.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import traceback
from pathlib import Path
from typing import Callable, Dict

import voxray
from voxray import colortables
from voxray.errors import VoxrayError

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(os.environ.get("VOXRAY_DATA") or ROOT / "tests" / "data")
CORPUS = ROOT / "tests" / "fuzz_corpus"


class Finding(Exception):
    """The oracle failed: an exception that is neither a result nor a clear voxray error."""


_WORK: Dict[str, Path] = {}


def workdir() -> Path:
    """A scratch folder holding one small volume and its colour file, for scene files to name."""
    if "dir" not in _WORK:
        # In memory where the system has it: the targets write one file per input.
        shm = "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else None
        d = Path(tempfile.mkdtemp(prefix="voxray-fuzz-", dir=shm))
        for name in ("HeadMRVolume.mhd", "HeadMRVolume.raw"):
            shutil.copy(DATA / "vtk-headmr" / name, d / name)
        shutil.copy(DATA / "vtk-frogtissue-labels" / "colorfile.txt", d / "colorfile.txt")
        _WORK["dir"] = d
    return _WORK["dir"]


def _memoise_reads() -> None:
    # Scene files name volumes; reading the same small volume on every input would make the scene
    # targets ~10x slower and fuzz the image reader, which is not their target (it has its own
    # tests). Reads of the scratch folder's files are served from memory; anything else is read.
    import voxray.volume as vmod

    if getattr(vmod.read, "_fuzz_memo", False):
        return
    real, memo = vmod.read, {}

    def read(path, *args, **kwargs):
        p = Path(path)
        if args or kwargs or p.parent != workdir() or p.suffix != ".mhd":
            return real(path, *args, **kwargs)
        if p not in memo:
            memo[p] = real(p)
        return memo[p]

    read._fuzz_memo = True
    vmod.read = read


def _text(data: bytes) -> str:
    return data.decode("utf-8", errors="surrogateescape")


def _file(data: bytes, name: str) -> Path:
    path = workdir() / name
    path.write_bytes(data)
    return path


def scene_json(data: bytes) -> None:
    _memoise_reads()
    voxray.Scene.load(_file(data, "fuzz_scene.json"))


def scene_toml(data: bytes) -> None:
    _memoise_reads()
    voxray.Scene.load(_file(data, "fuzz_scene.toml"))


def scene_dict(data: bytes) -> None:
    # Structure without the JSON syntax: a valid JSON document goes straight to the schema reader.
    try:
        spec = json.loads(data)
    except (ValueError, RecursionError):
        return
    _memoise_reads()
    voxray.Scene.from_dict(spec, base_dir=workdir(), source="fuzz")


def _colortable(fmt: str) -> Callable[[bytes], None]:
    def target(data: bytes) -> None:
        path = _file(data, f"fuzz_table_{fmt}.txt")
        colortables.read_colortable(path, format=fmt)
        voxray.LabelTable.from_file(path, format=fmt)

    target.__name__ = f"colortable_{fmt}"
    return target


def colortable_detect(data: bytes) -> None:
    voxray.LabelTable.from_file(_file(data, "fuzz_table_any.txt"))


def colorfile(data: bytes) -> None:
    voxray.LabelTable.from_colorfile(_file(data, "fuzz_colorfile.txt"))


def paraview_json(data: bytes) -> None:
    path = _file(data, "fuzz_paraview.json")
    voxray.ColorTF.from_paraview_json(path)
    voxray.OpacityTF.from_paraview_json(path)


def cli_values(data: bytes) -> None:
    # The CLI's option parsers: each input is a valid value or a clean exit(2), never a traceback.
    import typer

    from voxray import cli

    text = _text(data)
    for parse in (cli._size, cli._background, lambda t: cli._floats(t, 6, "--clip-plane"), cli._subsample_arg,
                  cli._label_list):
        try:
            parse(text if parse is not cli._label_list else text.split("\n"))
        except typer.Exit as exc:
            if exc.exit_code != 2:
                raise Finding(f"CLI parser exited with {exc.exit_code}") from exc


TARGETS: Dict[str, Callable[[bytes], None]] = {
    "scene_json": scene_json,
    "scene_toml": scene_toml,
    "scene_dict": scene_dict,
    "colorfile": colorfile,
    "colortable_detect": colortable_detect,
    **{f"colortable_{fmt}": _colortable(fmt) for fmt in ("colorfile", "slicer", "itksnap", "freesurfer")},
    "paraview_json": paraview_json,
    "cli_values": cli_values,
}


def check(name: str, data: bytes) -> None:
    """Runs ``data`` through target ``name``; raises :class:`Finding` when the oracle fails."""
    try:
        TARGETS[name](data)
    except VoxrayError as exc:
        if "\n" in str(exc).strip() and "Traceback" in str(exc):
            raise Finding(f"{name}: a voxray error carries a traceback: {exc}") from exc
    except Finding:
        raise
    except BaseException as exc:  # noqa: BLE001 - the oracle: anything else is a finding
        if isinstance(exc, KeyboardInterrupt):
            raise
        raise Finding(f"{name}: {type(exc).__name__}: {exc}\n{traceback.format_exc()}") from exc
