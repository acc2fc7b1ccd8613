"""The scene-file text is decoded in one place (voxray.scene.parse_scene_text), for Scene.load and
the viewer's scene loading alike: the same spec and the same error message from the same text."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from voxray import Scene, SceneError
from voxray.io import write_image
from voxray.scene import parse_scene_text
from voxray.viewer.session import ViewerError, ViewerSession

GOOD_JSON = '{"volumes": [{"path": "v.mha", "cmap": "magma"}], "size": [24, 16]}'
GOOD_TOML = 'size = [24, 16]\n[[volumes]]\npath = "v.mha"\ncmap = "magma"\n'
BAD = {
    "json": ('{"volumes": [{"path": "v.mha"},]}', "not valid JSON: Expecting value at line 1, column 32"),
    "toml": ('[[volumes]\npath = "v.mha"\n', "not valid TOML"),
}


@pytest.fixture
def folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the viewer resolves relative paths against its working folder
    z, y, x = np.mgrid[:8, :8, :8]
    write_image(tmp_path / "v.mha", (x + y + z).astype(np.uint8))
    return tmp_path


def session(folder):
    return ViewerSession.from_files([folder / "v.mha"], size=(24, 16))


@pytest.mark.parametrize("fmt, text", [("json", GOOD_JSON), ("toml", GOOD_TOML)])
def test_same_spec_from_the_file_and_from_the_viewer(folder, fmt, text):
    if fmt == "toml" and sys.version_info < (3, 11):
        pytest.skip("TOML scene files need Python 3.11 (tomllib)")
    path = folder / f"s.{fmt}"
    path.write_text(text)
    spec = parse_scene_text(text, format=fmt, source=str(path))
    assert spec == {"volumes": [{"path": "v.mha", "cmap": "magma"}], "size": [24, 16]}
    assert Scene.load(path).to_dict() == spec
    loaded = session(folder).load({"text": text, "format": fmt, "source": path.name})
    assert loaded["scene"]["size"] == [24, 16] and len(loaded["scene"]["volumes"]) == 1


@pytest.mark.parametrize("fmt", ["json", "toml"])
def test_same_error_from_the_file_and_from_the_viewer(folder, fmt):
    if fmt == "toml" and sys.version_info < (3, 11):
        pytest.skip("TOML scene files need Python 3.11 (tomllib)")
    text, message = BAD[fmt]
    path = folder / f"bad.{fmt}"
    path.write_text(text)
    with pytest.raises(SceneError) as from_file:
        Scene.load(path)
    with pytest.raises(ViewerError) as from_viewer:
        session(folder).load({"text": text, "format": fmt, "source": str(path)})
    assert str(from_file.value) == str(from_viewer.value)
    assert str(from_file.value).startswith(f"{path}: {message}")


def test_unknown_format_is_named():
    with pytest.raises(SceneError, match=r"x: scene format 'yaml'; choose 'json' or 'toml'"):
        parse_scene_text("a: 1", format="yaml", source="x")
