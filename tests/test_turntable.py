"""Tests of ``voxray.turntable``: GIF and MP4 read back with imageio, the camera path, bad input."""

from __future__ import annotations

import gc
import warnings
from pathlib import Path

import numpy as np
import pytest

import voxray
from voxray.errors import VoxrayError

iio = pytest.importorskip("imageio.v3")
pytest.importorskip("imageio_ffmpeg")

REPO = Path(__file__).resolve().parents[1]


def read_mp4(path: Path):
    """(frames (n, h, w, 3), metadata) of an MP4, read with imageio's FFMPEG plugin.

    imageio-ffmpeg 0.8 leaves ffmpeg's pipes open when ffmpeg has already exited at the end of a
    read (its ``read_frames`` closes them only for a process still running); the ResourceWarning
    that this raises at garbage collection is silenced here, around the read only.
    """
    import imageio.v2 as iio2

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ResourceWarning)
        reader = iio2.get_reader(path, format="FFMPEG")
        try:
            meta = reader.get_meta_data()
            frames = np.stack([reader.get_data(n) for n in range(reader.count_frames())])
        finally:
            reader.close()
            del reader
            gc.collect()
    return frames, meta


def asymmetric_volume() -> voxray.Volume:
    """An L-shaped block with a bright arm: every view around the vertical axis differs."""
    a = np.zeros((16, 16, 16), np.uint8)
    a[3:13, 4:8, 2:14] = 120
    a[3:7, 8:13, 2:6] = 250
    return voxray.Volume(a, spacing=(1.0, 1.0, 1.2))


def test_gif_has_the_frames_and_size_asked_for(tmp_path):
    out = tmp_path / "spin.gif"
    path = voxray.turntable(asymmetric_volume(), out, frames=6, size=(48, 30), cmap="viridis", progress=False)
    assert path == out
    frames = iio.imread(out, index=None)
    assert frames.shape[:3] == (6, 30, 48)
    # consecutive frames differ: the camera turns
    assert all(not np.array_equal(frames[n], frames[n + 1]) for n in range(5))
    meta = iio.immeta(out, index=0)
    assert meta.get("loop") == 0 and meta.get("duration") == pytest.approx(1000 / 12, abs=10)


def test_mp4_has_the_frames_and_size_asked_for(tmp_path):
    out = tmp_path / "spin.mp4"
    # 50x34: even but not a multiple of 16, so nothing may be rescaled (and no warning raised)
    voxray.turntable(asymmetric_volume(), out, frames=5, size=(50, 34), fps=10, cmap="gray", progress=False)
    frames, meta = read_mp4(out)
    assert frames.shape == (5, 34, 50, 3)
    assert meta["size"] == (50, 34) and meta["fps"] == pytest.approx(10)
    assert all(not np.array_equal(frames[n], frames[n + 1]) for n in range(4))


def test_frames_are_renders_at_evenly_spaced_azimuths(tmp_path, monkeypatch):
    calls = []
    real = voxray.render

    def spy(scene, **kwargs):
        calls.append(kwargs)
        return real(scene, **kwargs)

    monkeypatch.setattr(voxray, "render", spy)
    vol = asymmetric_volume()
    voxray.turntable(vol, tmp_path / "s.gif", frames=8, size=(32, 32), elevation=15, azimuth=10, cmap="gray",
                     blend="mip", progress=False)
    assert [c["azimuth"] for c in calls] == pytest.approx([10 + 45 * n for n in range(8)])
    assert {c["elevation"] for c in calls} == {15.0}
    assert all(c["size"] == (32, 32) and c["blend"] == "mip" and c["cmap"] == "gray" for c in calls)
    # the first frame is that render, exactly (GIF quantisation aside, compared on an exact-colour scene)
    first = np.asarray(real(vol, azimuth=10, elevation=15, size=(32, 32), cmap="gray", blend="mip"))[..., :3]
    got = iio.imread(tmp_path / "s.gif", index=0)[..., :3]
    assert np.abs(got.astype(int) - first.astype(int)).max() <= 8


def test_progress_bar_reports_every_frame(tmp_path, capsys):
    voxray.turntable(asymmetric_volume(), tmp_path / "p.gif", frames=3, size=(16, 16), progress=True)
    err = capsys.readouterr().err
    assert "3/3" in err


def test_bad_input_clear_errors_and_no_file(tmp_path, monkeypatch):
    vol = asymmetric_volume()
    with pytest.raises(VoxrayError, match=r"'\.avi' is not a supported animation format; use one of \.gif, \.mp4"):
        voxray.turntable(vol, tmp_path / "spin.avi", frames=4)
    with pytest.raises(VoxrayError, match="needs an even width and height; got 33x32"):
        voxray.turntable(vol, tmp_path / "spin.mp4", frames=4, size=(33, 32))
    with pytest.raises(VoxrayError, match="frames=0 must be an integer"):
        voxray.turntable(vol, tmp_path / "spin.gif", frames=0)
    with pytest.raises(VoxrayError, match="fps=0.0 must be a number > 0"):
        voxray.turntable(vol, tmp_path / "spin.gif", frames=2, fps=0)
    with pytest.raises(VoxrayError, match="blend='nope'"):  # render's own errors come through
        voxray.turntable(vol, tmp_path / "spin.gif", frames=2, size=(8, 8), blend="nope", progress=False)

    # a render that fails on the third frame leaves nothing behind, for either format
    real = voxray.render
    count = {"n": 0}

    def flaky(scene, **kwargs):
        count["n"] += 1
        if count["n"] == 3:
            raise VoxrayError("render failed")
        return real(scene, **kwargs)

    monkeypatch.setattr(voxray, "render", flaky)
    for name in ("spin.gif", "spin.mp4"):
        count["n"] = 0
        with pytest.raises(VoxrayError, match="render failed"):
            voxray.turntable(vol, tmp_path / name, frames=5, size=(16, 16), progress=False)
    assert list(tmp_path.iterdir()) == []


def test_cli_turntable(tmp_path):
    from typer.testing import CliRunner

    from voxray.cli import app

    frog = REPO / "examples" / "data" / "frogtissue.mhd"
    colors = REPO / "examples" / "data" / "colorfile.txt"
    out = tmp_path / "frog.gif"
    res = CliRunner().invoke(app, ["turntable", str(frog), "-o", str(out), "--frames", "4", "--size", "40x32",
                                   "--labels", str(colors), "--label-opacity", "0.3", "--no-progress"])
    assert res.exit_code == 0, res.output
    assert iio.imread(out, index=None).shape[:3] == (4, 32, 40)
    ct = REPO / "examples" / "data" / "CT_AVM.nii.gz"
    res = CliRunner().invoke(app, ["turntable", str(ct), "-o", str(tmp_path / "ct.mp4"), "--frames", "3",
                                   "--size", "32x32", "--blend", "mip", "--cmap", "bone", "--no-progress"])
    assert res.exit_code == 0, res.output
    assert read_mp4(tmp_path / "ct.mp4")[0].shape[:3] == (3, 32, 32)
    res = CliRunner().invoke(app, ["turntable", str(ct), "-o", str(tmp_path / "ct.mp4x"), "--frames", "3"])
    assert res.exit_code == 2 and "use one of .gif, .mp4" in res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ct.mp4", "frog.gif"]


def test_cli_turntable_from_a_scene_file(tmp_path):
    """`voxray turntable --scene`: frames of the scene's layers, starting at the scene's view."""
    import json

    import imageio.v3 as iio
    from typer.testing import CliRunner

    from voxray.cli import app

    root = Path(__file__).resolve().parents[1] / "examples" / "data"
    scene = {"volumes": [{"path": str(root / "frogtissue.mhd"), "labels": str(root / "colorfile.txt")},
                         {"path": str(root / "frogtissue.mhd"), "labels": str(root / "colorfile.txt"),
                          "transform": [[1, 0, 0, 600], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}],
             "camera": {"azimuth": 30, "elevation": 10}}
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(scene))
    out = tmp_path / "spin.gif"
    res = CliRunner().invoke(app, ["turntable", "--scene", str(path), "-o", str(out), "--frames", "4", "--size", "48x32",
                                   "--no-progress"])
    assert res.exit_code == 0, res.output
    frames = iio.imread(out, index=None)
    assert frames.shape[:3] == (4, 32, 48)
    # Frame 0 is the scene's own view.
    first = np.asarray(voxray.Scene.load(path).render(size=(48, 32)))[..., :3]
    assert np.abs(frames[0][..., :3].astype(int) - first.astype(int)).mean() < 3.0
    res = CliRunner().invoke(app, ["turntable", str(root / "frogtissue.mhd"), "--scene", str(path), "-o",
                                   str(tmp_path / "x.gif")])
    assert res.exit_code != 0 and "one of them" in res.output
    assert not (tmp_path / "x.gif").exists()
