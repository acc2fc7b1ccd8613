"""Every output is written atomically (voxray._atomic): a write that fails, by an exception in the
middle, a full disk at the flush or an unsupported format, leaves an existing target byte for
byte and no temporary file beside it."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

import voxray
from voxray import _atomic
from voxray.errors import VoxrayError
from voxray.image import Image
from voxray.io import read_image, write_image

OLD = b"old bytes \x00\x01\x02, not to be lost\n"


def existing(folder: Path, name: str) -> Path:
    path = folder / name
    path.write_bytes(OLD)
    return path


def assert_untouched(path: Path) -> None:
    assert path.read_bytes() == OLD
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name], "a temporary file was left behind"


@pytest.fixture
def disk_full(monkeypatch):
    """The flush to disk fails after the data is written (as on a full disk)."""

    def fail(path):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(_atomic, "_fsync", fail)


def small_volume() -> voxray.Volume:
    z, y, x = np.mgrid[:12, :12, :12]
    return voxray.Volume(((x - 6) ** 2 + (y - 6) ** 2 + (z - 6) ** 2 < 16).astype(np.uint8))


# --- the helpers ---------------------------------------------------------------------------------


def test_an_exception_in_the_block_keeps_the_target(tmp_path):
    path = existing(tmp_path, "out.bin")
    with pytest.raises(RuntimeError, match="mid-write"):
        with _atomic.atomic_open(path, "wb") as f:
            f.write(b"partial")
            raise RuntimeError("mid-write")
    assert_untouched(path)


def test_keyboard_interrupt_in_the_block_keeps_the_target(tmp_path):
    path = existing(tmp_path, "out.txt")
    with pytest.raises(KeyboardInterrupt):
        with _atomic.atomic_path(path) as tmp:
            tmp.write_text("partial")
            raise KeyboardInterrupt
    assert_untouched(path)


def test_success_replaces_and_keeps_no_temporary(tmp_path):
    path = existing(tmp_path, "out.txt")
    _atomic.write_text(path, "new\r\n")
    assert path.read_bytes() == b"new\r\n"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_missing_folder_and_folder_target(tmp_path):
    with pytest.raises(FileNotFoundError, match="folder to write into, .* does not exist") as info:
        _atomic.write_bytes(tmp_path / "no" / "x.bin", b"")
    assert isinstance(info.value, VoxrayError)
    (tmp_path / "d").mkdir()
    with pytest.raises(VoxrayError, match="is a folder"):
        _atomic.write_bytes(tmp_path / "d", b"")
    assert [p.name for p in tmp_path.iterdir()] == ["d"]


def test_atomic_folder_renames_every_file_and_fails_cleanly(tmp_path):
    path = existing(tmp_path, "vol.mhd")
    with pytest.raises(RuntimeError):
        with _atomic.atomic_folder(path) as inner:
            inner.write_text("header")
            inner.with_suffix(".raw").write_bytes(b"data")
            raise RuntimeError("mid-write")
    assert_untouched(path)
    with _atomic.atomic_folder(path) as inner:
        inner.write_text("header")
        inner.with_suffix(".raw").write_bytes(b"data")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["vol.mhd", "vol.raw"]
    assert path.read_text() == "header"


# --- Image.save and the CLI ---------------------------------------------------------------------


def test_image_save_to_jpeg_of_a_transparent_image_is_refused_before_writing(tmp_path):
    path = existing(tmp_path, "existing.jpg")
    img = Image(np.full((4, 5, 4), 0.25, np.float32), background=None)
    with pytest.raises(VoxrayError, match=r"existing\.jpg: JPEG keeps no alpha channel .* use \.png, \.tif"):
        img.save(path)
    assert_untouched(path)


def test_image_save_to_jpeg_flattens_an_opaque_image(tmp_path):
    from PIL import Image as PILImage

    path = existing(tmp_path, "existing.jpg")
    premultiplied = np.zeros((8, 8, 4), np.float32)
    premultiplied[..., 0] = premultiplied[..., 3] = 0.5  # half-opaque red over the background
    Image(premultiplied, background=(0.0, 0.0, 1.0)).save(path)
    with PILImage.open(path) as f:
        assert f.format == "JPEG" and f.mode == "RGB"
        pixel = np.asarray(f)[4, 4].astype(int)
    np.testing.assert_allclose(pixel, [128, 0, 128], atol=3)  # 0.5 red + 0.5 * blue background


@pytest.mark.parametrize("name", ["existing.xyz", "existing"])
def test_image_save_with_an_unknown_extension_keeps_the_file(tmp_path, name):
    path = existing(tmp_path, name)
    with pytest.raises(VoxrayError, match="is not an image format voxray writes"):
        Image(np.zeros((2, 2, 4), np.float32)).save(path)
    assert_untouched(path)


def test_image_save_failing_at_the_flush_keeps_the_png(tmp_path, disk_full):
    path = existing(tmp_path, "existing.png")
    with pytest.raises(OSError, match="No space left"):
        Image(np.zeros((2, 2, 4), np.float32)).save(path)
    assert_untouched(path)


def test_cli_render_to_an_existing_jpeg_with_a_transparent_background(tmp_path):
    from typer.testing import CliRunner

    from voxray.cli import app

    vol = tmp_path / "in" / "v.mha"
    vol.parent.mkdir()
    write_image(vol, small_volume().array)
    (tmp_path / "out").mkdir()
    path = existing(tmp_path / "out", "existing.jpg")
    result = CliRunner().invoke(app, ["render", str(vol), "--size", "16x16", "--background", "none", "-o", str(path)])
    assert result.exit_code == 2, result.output
    assert "JPEG keeps no alpha channel" in result.output and "Traceback" not in result.output
    assert_untouched(path)


# --- turntable, export, colour tables, scenes, volumes --------------------------------------------


@pytest.mark.parametrize("name", ["spin.gif", "spin.mp4"])
def test_turntable_failing_mid_animation_keeps_the_file(tmp_path, monkeypatch, name):
    pytest.importorskip("imageio")
    if name.endswith(".mp4"):
        pytest.importorskip("imageio_ffmpeg")
    path = existing(tmp_path, name)
    real = voxray.render
    calls = []

    def render_then_fail(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("frame 3 failed")
        return real(*args, **kwargs)

    monkeypatch.setattr(voxray, "render", render_then_fail)
    with pytest.raises(RuntimeError, match="frame 3"):
        voxray.turntable(small_volume(), path, frames=4, size=(16, 16), progress=False, cmap="gray")
    assert len(calls) == 3
    assert_untouched(path)


def test_export_points_failing_at_the_flush_keeps_the_file(tmp_path, disk_full):
    path = existing(tmp_path, "cloud.xyz")
    with pytest.raises(OSError, match="No space left"):
        voxray.export_points(small_volume(), path, range=(1, 1))
    assert_untouched(path)


def test_export_mesh_failing_mid_write_keeps_the_file(tmp_path, monkeypatch):
    pytest.importorskip("trimesh")
    pytest.importorskip("skimage")
    from voxray import export

    path = existing(tmp_path, "mesh.stl")

    def broken(mesh, tmp, ext):
        Path(tmp).write_bytes(b"partial")
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(export, "_write_mesh", broken)
    with pytest.raises(OSError, match="Input/output"):
        voxray.export_mesh(small_volume(), path, labels=[1])
    assert_untouched(path)


def test_colour_table_failing_at_the_flush_keeps_the_file(tmp_path, disk_full):
    path = existing(tmp_path, "labels.ctbl")
    with pytest.raises(OSError, match="No space left"):
        voxray.LabelTable({1: (1, 0, 0)}, names={1: "one"}).to_file(path)
    assert_untouched(path)


def test_scene_save_failing_at_the_flush_keeps_the_file(tmp_path, monkeypatch):
    vol = tmp_path / "v.mha"
    write_image(vol, small_volume().array)
    scene_file = tmp_path / "scene.json"
    scene_file.write_text(json.dumps({"volumes": [{"path": "v.mha"}]}))
    scene = voxray.Scene.load(scene_file)
    out = tmp_path / "out"
    out.mkdir()
    path = existing(out, "saved.json")

    def fail(p):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(_atomic, "_fsync", fail)
    with pytest.raises(OSError, match="No space left"):
        scene.save(path)
    assert_untouched(path)
    monkeypatch.undo()
    scene.save(path)
    assert json.loads(path.read_text())["volumes"][0]["path"] == "../v.mha"


def test_write_image_with_an_unsupported_extension_keeps_the_file(tmp_path):
    path = existing(tmp_path, "vol.xyz")
    with pytest.raises(VoxrayError, match=r"vol\.xyz: cannot write image"):
        write_image(path, small_volume().array)
    assert_untouched(path)


def test_write_image_detached_header_is_renamed_with_its_data_file(tmp_path, disk_full):
    path = existing(tmp_path, "vol.mhd")
    with pytest.raises(OSError, match="No space left"):
        write_image(path, small_volume().array)
    assert_untouched(path)


def test_write_image_detached_header_reads_back(tmp_path):
    a = small_volume().array
    write_image(tmp_path / "vol.mhd", a, spacing=(0.5, 1, 2))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["vol.mhd", "vol.raw"]
    img = read_image(tmp_path / "vol.mhd")
    np.testing.assert_array_equal(img.array, a)
    assert img.spacing == (0.5, 1.0, 2.0)
    os.remove(tmp_path / "vol.raw")


def test_paraview_json_failing_at_the_flush_keeps_the_file(tmp_path, disk_full):
    path = existing(tmp_path, "gray.json")
    with pytest.raises(OSError, match="No space left"):
        voxray.ColorTF([(0, 0, 0, 0), (1, 1, 1, 1)]).to_paraview_json(path, name="gray")
    assert_untouched(path)
