"""Every code block of README.md and docs/*.md runs, as a reader would run it.

The blocks run from the repository root as the docs say (here: a temporary folder that links the
repository's ``examples/`` and ``tests/data``, so nothing is written into the clone). The blocks of
one document share one namespace, in order, as a reader pasting them into one session would.

- ```python blocks run (warnings are errors, as in the rest of the suite);
- ```console blocks: each ``voxray ...`` line runs as the command (a subprocess), with the same
  working folder; a console block with other commands is listed in :data:`NOT_RUN` with the reason;
- ```json blocks must parse; ```text and ```glsl blocks are not code (synopses, formulas, shaders).

A fence without a language fails the test: say what the block is.

Every picture a document shows exists (and is small), and every script or module it names exists:
the pictures' scripts (``scripts/make_*.py``) run by hand, not here.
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


#: A picture's link in Markdown (``![alt](path)``, optionally with a title) or HTML (``<img src="path">``).
PICTURE = re.compile(r"!\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)|<img\s[^>]*\bsrc=[\"']([^\"']+)[\"']")
#: A repository file a document names: a top-level folder of the repository, then a path ending .py or .sh.
SCRIPT = re.compile(r"(?<![\w./-])((?:scripts|examples|bench|tests|python|crates|frontend)/[\w./-]*\.(?:py|sh))\b")
#: Pictures over the size limit, and why they may be.
LARGE_PICTURES: Dict[str, str] = {
    "docs/images/labels-smooth-frog.png": "three noisy RGBA panels, made by hand (no script); 446 KiB",
}
PICTURE_LIMIT = 300 * 1024


def _pictures(doc: Path) -> List[Tuple[str, Path]]:
    """The local pictures a document shows: (link as written, path in the repository)."""
    text = doc.read_text(encoding="utf-8")
    links = [m.group(1) or m.group(2) for m in PICTURE.finditer(text)]
    return [(link, (doc.parent / link.split("#")[0]).resolve()) for link in links
            if not re.match(r"[a-z]+:", link)]


def test_picture_and_script_patterns() -> None:
    """The patterns find the forms of link and script name the docs use, and nothing else."""
    sample = '![a](images/a.png) ![t](images/t.png "title") <img src="images/h.png" width=9> [not](images/n.png)'
    assert [m.group(1) or m.group(2) for m in PICTURE.finditer(sample)] == ["images/a.png", "images/t.png", "images/h.png"]
    assert (ROOT / "docs" / "images" / "viewer.png") in [path for _, path in _pictures(ROOT / "README.md")]
    assert SCRIPT.findall("run `python scripts/make_gallery.py` or bench/probes/first_frame.py, "
                          "not ../shared/scripts/x.py") == ["scripts/make_gallery.py", "bench/probes/first_frame.py"]


@pytest.mark.parametrize("doc", DOCS, ids=[d.name for d in DOCS])
def test_every_picture_shown_exists_and_is_small(doc: Path) -> None:
    missing, large = [], []
    for link, path in _pictures(doc):
        if not path.is_file():
            missing.append(link)
            continue
        rel = path.relative_to(ROOT).as_posix()
        if path.stat().st_size > PICTURE_LIMIT and rel not in LARGE_PICTURES:
            large.append(f"{rel}: {path.stat().st_size // 1024} KiB")
    assert not missing, f"{doc.name} shows pictures that do not exist (run the script that makes them): {missing}"
    assert not large, f"{doc.name}: pictures over {PICTURE_LIMIT // 1024} KiB (save them smaller): {large}"


def test_large_picture_list_is_current() -> None:
    stale = [p for p in LARGE_PICTURES if not (ROOT / p).is_file() or (ROOT / p).stat().st_size <= PICTURE_LIMIT]
    assert not stale, f"LARGE_PICTURES lists pictures that are gone or small now: {stale}"


@pytest.mark.parametrize("doc", DOCS, ids=[d.name for d in DOCS])
def test_every_script_named_exists(doc: Path) -> None:
    named = sorted(set(SCRIPT.findall(doc.read_text(encoding="utf-8"))))
    missing = [p for p in named if not (ROOT / p).is_file()]
    assert not missing, f"{doc.name} names scripts that do not exist: {missing}"


def test_picture_scripts_named_in_the_docs() -> None:
    """Each script that writes a picture of the docs is named by a document (with its command)."""
    text = "\n".join(doc.read_text(encoding="utf-8") for doc in DOCS)
    makers = [p for p in sorted((ROOT / "scripts").glob("*.py")) if "docs/images" in p.read_text(encoding="utf-8")]
    assert len(makers) >= 5, makers  # gallery, napari, viewer, exports, montage
    unnamed = [p.name for p in makers if f"scripts/{p.name}" not in text]
    assert not unnamed, f"scripts writing docs/images that no document names: {unnamed}"
