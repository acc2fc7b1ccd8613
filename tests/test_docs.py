"""Every code block of README.md and docs/*.md runs, as a reader would run it.

The blocks run from the repository root as the docs say (here: a temporary folder that links the
repository's ``examples/`` and ``tests/data``, so nothing is written into the clone). The blocks of
one document share one namespace, in order, as a reader pasting them into one session would.

- ```python blocks run (warnings are errors, as in the rest of the suite);
- ```console blocks: each ``voxray ...`` line runs as the command (a subprocess), with the same
  working folder; a console block with other commands is listed in :data:`NOT_RUN` with the reason;
- ```json blocks must parse; ```text and ```glsl blocks are not code (synopses, formulas, shaders).

A fence without a language fails the test: say what the block is.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Dict, List, Tuple

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```([^\n`]*)\n(.*?)^```[ \t]*$", re.M | re.S)
NOT_CODE = {"text", "glsl"}

#: Blocks that are not run, by (document, first line of the block), and why. Keep it short.
NOT_RUN: Dict[Tuple[str, str], str] = {
    ("README.md", "pip install voxray"): "installs packages; tests/test_packaging.py installs the wheel in a clean venv",
    ("README.md", "cd voxray"): "the clone, make demo and make test: "
    "what CI (.ci/run) runs",
    ("export.md", "pip install 'voxray[export]'"): "installs packages (the test environment has them)",
    ("viewer.md", "voxray view examples/data/CT_AVM.nii.gz"): "starts a server and waits for the browser "
    "(tests/test_viewer.py drives it)",
    ("napari.md", "import napari"): "opens a napari window; tests/test_napari.py runs the same calls under Xvfb",
    ("vtk-multivolume.md", "mapper = vtkGPUVolumeRayCastMapper()"): "abridged VTK code; the full code is "
    "tests/vtk_reference.py",
}

#: The CLI as the docs call it: the console script beside this Python, else its module.
ENV = dict(os.environ, NO_COLOR="1", TERM="dumb", COLUMNS="200", MPLBACKEND="Agg")


def _blocks(doc: Path) -> List[Tuple[int, str, str]]:
    text = doc.read_text(encoding="utf-8")
    return [(text.count("\n", 0, m.start()) + 1, m.group(1).strip(), m.group(2)) for m in FENCE.finditer(text)]


def _first_line(code: str) -> str:
    """The block's first line without its trailing comment (the key of NOT_RUN)."""
    line = next((line for line in code.splitlines() if line.strip()), "")
    return line.split("  #")[0].rstrip()


@pytest.fixture
def workdir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "data").symlink_to(ROOT / "tests" / "data")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _voxray_cmd() -> List[str]:
    exe = Path(sys.executable).with_name("voxray")
    return [str(exe)] if exe.exists() and "PYTHONPATH" not in os.environ else [sys.executable, "-m", "voxray.cli"]


def _run_console(doc: Path, line_no: int, code: str, cwd: Path) -> None:
    for offset, line in enumerate(code.splitlines()):
        words = shlex.split(line, comments=True)
        if not words:
            continue
        assert words[0] == "voxray", (f"{doc.name}:{line_no + 1 + offset}: a console block runs voxray commands only; "
                                      f"list it in NOT_RUN with a reason: {line!r}")
        out = subprocess.run(_voxray_cmd() + words[1:], cwd=cwd, env=ENV, capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, f"{doc.name}:{line_no + 1 + offset}: {line}\n{out.stdout}\n{out.stderr}"


@pytest.mark.parametrize("doc", DOCS, ids=[d.name for d in DOCS])
def test_every_block_runs(doc: Path, workdir: Path) -> None:
    namespace: dict = {"__name__": f"docs.{doc.stem}"}
    for line_no, lang, code in _blocks(doc):
        where = f"{doc.name}:{line_no}"
        assert lang, f"{where}: a code fence without a language (python, console, json, text, glsl)"
        reason = NOT_RUN.get((doc.name, _first_line(code)))
        if reason is not None or lang in NOT_CODE:
            continue
        if lang == "python":
            exec(compile(code, where, "exec"), namespace)
        elif lang == "console":
            _run_console(doc, line_no, code, workdir)
        elif lang == "json":
            json.loads(code)
        else:
            raise AssertionError(f"{where}: unknown block language {lang!r}")


def test_not_run_list_names_real_blocks() -> None:
    present = {(doc.name, _first_line(code)) for doc in DOCS for _, _, code in _blocks(doc)}
    stale = [key for key in NOT_RUN if key not in present]
    assert not stale, f"NOT_RUN lists blocks that are gone (edit the key to the block's first line): {stale}"


def test_gallery_shows_every_preset_and_blend_mode() -> None:
    import voxray

    page = (ROOT / "docs" / "gallery.md").read_text(encoding="utf-8")
    pictures = set(re.findall(r"\]\((images/gallery/[^)]+\.png)\)", page))
    expected = {f"images/gallery/preset-{name}.png" for name in voxray.PRESETS}
    expected |= {f"images/gallery/blend-{mode}.png" for mode in voxray.BLEND_MODES}
    assert expected <= pictures, f"run python scripts/make_gallery.py: missing {sorted(expected - pictures)}"
    missing = [p for p in pictures if not (ROOT / "docs" / p).is_file()]
    assert not missing, f"run python scripts/make_gallery.py: pictures missing {missing}"
