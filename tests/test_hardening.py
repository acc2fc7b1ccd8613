"""Issue 23's findings on bad input, each a clear error naming the field and value (or, for
in-place edits, an explicit contract), never another exception or a silently wrong image."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

import voxray
from voxray.errors import VoxrayError
from voxray.scene import SceneError


@pytest.fixture
def vol():
    return voxray.Volume(np.arange(64, dtype=np.uint8).reshape(4, 4, 4))


def _error(fn, *needles, kind=VoxrayError):
    with pytest.raises(kind) as err:
        fn()
    message = str(err.value)
    assert "\n" not in message.strip(), message
    for needle in needles:
        assert needle in message, f"{needle!r} not in {message!r}"
    return message


@pytest.mark.parametrize("make", [
    lambda: voxray.LabelTable({10**30: (1, 0, 0)}),
    lambda: voxray.LabelTable({1: (1, 0, 0)}, background=10**30),
    lambda: voxray.LabelTable({1: (1, 0, 0)}).only(ids=[10**30]),
])
def test_huge_label_ids_are_named(make):
    _error(make, "1000000000000000000000000000000", "out of range", "2^53")


def test_huge_mask_id_is_named(vol):
    _error(lambda: voxray.Mask(voxray.Layer(vol), hide=[10**30]), "Mask label", "out of range")
    _error(lambda: voxray.Mask(voxray.Layer(vol), hide=[1.5]), "Mask label 1.5", "integer")


def test_huge_id_in_a_colour_file_names_the_line(tmp_path):
    path = tmp_path / "big.txt"
    path.write_text("1 ok 1 0 0 1\n99999999999999999999 big 1 0 0 1\n")
    _error(lambda: voxray.LabelTable.from_colorfile(path), f"{path}, line 2", "99999999999999999999", "out of range")


def test_scene_size_past_the_image_limit(tmp_path):
    spec = {"volumes": [{"path": "HeadMRVolume.mhd"}], "size": [1e300, 1e300]}
    _error(lambda: voxray.Scene.from_dict(spec, base_dir="tests/data/vtk-headmr"), "size", "at most 16384",
           kind=SceneError)


@pytest.mark.parametrize("suffix, text", [(".json", '{"volumes": ' + "[" * 100_000 + "]" * 100_000 + "}"),
                                          (".toml", "a = " + "[" * 100_000 + "]" * 100_000)])
def test_deeply_nested_scene_file(tmp_path, suffix, text):
    path = tmp_path / f"deep{suffix}"
    path.write_text(text)
    _error(lambda: voxray.Scene.load(path), str(path), "nests too deeply", kind=SceneError)


def test_a_range_wider_than_floats(vol):
    _error(lambda: voxray.render(vol, range=(-1e308, 1e308), size=(8, 8)), "range", "wider than the largest float")


@pytest.mark.parametrize("key, value", [("zoom", 1e-6), ("dolly", 0.0), ("zoom", float("nan"))])
def test_zoom_and_dolly_name_themselves(vol, key, value):
    _error(lambda: voxray.render(vol, size=(8, 8), **{key: value}), f"{key}=")


@pytest.mark.parametrize("kw, needle", [(dict(size=(8.5, 8)), "size[0]=8.5"), (dict(size=(8, 8), threads=1.5), "threads=1.5"),
                                         (dict(size=(8, True)), "size[1]=True"), (dict(size=(8, 8), threads=0), "threads=0")])
def test_fractional_sizes_and_threads_are_refused_not_truncated(vol, kw, needle):
    _error(lambda: voxray.render(vol, **kw), needle)


def test_whole_float_sizes_still_work(vol):
    assert np.asarray(voxray.render(vol, size=(8.0, 6.0))).shape == (6, 8, 4)


def test_labels_need_integer_values_in_the_api_as_in_scene_files():
    vol = voxray.Volume(np.full((3, 3, 3), 1.5, np.float32))
    _error(lambda: voxray.render(vol, labels=voxray.LabelTable({1: (1, 0, 0)}), size=(8, 8)), "non-integer values")
    ok = voxray.Volume(np.full((3, 3, 3), 2.0, np.float32))  # integer-valued floats are labels (the D99 atlas)
    assert np.asarray(voxray.render(ok, labels=voxray.LabelTable({2: (1, 0, 0)}), size=(8, 8)))[..., 3].max() > 0


def test_a_table_with_none_of_the_volume_ids_is_an_error_everywhere(vol, tmp_path):
    wrong = voxray.LabelTable({200: (1, 0, 0), 201: (0, 1, 0)})
    _error(lambda: voxray.render(vol, labels=wrong, size=(8, 8)), "none of the 2 ids", "(200, 201)", "right table")
    # An empty table asks for the fallback palette on purpose.
    img = np.asarray(voxray.render(vol, labels=voxray.LabelTable({}), size=(8, 8)))
    assert img[..., 3].max() > 0


def test_in_place_edits_take_effect_after_modified():
    a = np.zeros((8, 8, 8), np.float32)
    a[2:6, 2:6, 2:6] = 1.0
    vol = voxray.Volume(a)
    kw = dict(size=(16, 16), range=(0, 2), blend="mip")
    before = np.asarray(voxray.render(vol, **kw)).copy()
    a[2:6, 2:6, 2:6] = 2.0
    after = np.asarray(voxray.render(vol.modified(), **kw))
    fresh = np.asarray(voxray.render(voxray.Volume(a.copy()), **kw))
    assert np.array_equal(after, fresh) and not np.array_equal(after, before)
    assert vol.range == (0.0, 2.0)


def test_nan_written_in_place_is_caught_by_modified():
    a = np.zeros((4, 4, 4), np.float32)
    vol = voxray.Volume(a)
    a[1, 2, 3] = np.nan
    _error(vol.modified, "NaN")


def test_label_ids_follow_modified():
    a = np.zeros((4, 4, 4), np.uint8)
    a[1] = 3
    vol = voxray.Volume(a)
    table = voxray.LabelTable({5: (1, 0, 0)})
    _error(lambda: voxray.render(vol, labels=table, size=(8, 8)), "right table")
    a[2] = 5
    assert np.asarray(voxray.render(vol.modified(), labels=table, size=(8, 8)))[..., 3].max() > 0


def test_scene_mask_with_a_huge_id(tmp_path):
    spec = {"volumes": [{"path": "HeadMRVolume.mhd", "name": "a"},
                        {"path": "HeadMRVolume.mhd", "mask": {"volume": "a", "hide": [10**30]}}]}
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(spec).replace("HeadMRVolume.mhd", str(__import__("pathlib").Path(
        "tests/data/vtk-headmr/HeadMRVolume.mhd").resolve())))
    with pytest.raises(VoxrayError, match="out of range"):
        voxray.Scene.load(path).render()


# --------------------------------------------------------------------------
# Files: names SimpleITK would abort on, files that never end, headers larger than their data
# --------------------------------------------------------------------------

def _in_child(code: str, timeout: float = 60):
    """Runs ``code`` in a fresh interpreter: an abort (or a hang) there fails this test, not the run."""
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, errors="replace",
                          timeout=timeout)


def test_a_file_name_that_is_not_utf8_is_refused_not_an_abort(tmp_path):
    import shutil

    src = Path("tests/data/vtk-headmr")
    name = os.fsdecode(b"\xff.mha")
    shutil.copy(src / "HeadMRVolume.mhd", tmp_path / "h.mhd")
    shutil.copy(src / "HeadMRVolume.raw", tmp_path / "HeadMRVolume.raw")
    from voxray.io import write_image

    write_image(str(tmp_path / "plain.mha"), voxray.read(str(tmp_path / "h.mhd")).array)
    os.rename(tmp_path / "plain.mha", os.path.join(os.fsencode(tmp_path), b"\xff.mha"))
    code = ("import os, voxray\n"
            f"p = os.path.join({str(tmp_path)!r}, {name!r})\n"
            "for f in (lambda: voxray.read(p), lambda: voxray.Scene.load(p + '.json'),\n"
            "          lambda: voxray.LabelTable.from_file(p)):\n"
            "    try:\n"
            "        f()\n"
            "    except voxray.VoxrayError as e:\n"
            "        print('clear:', e)\n"
            "    except FileNotFoundError as e:\n"
            "        print('missing:', e.filename is not None)\n")
    proc = _in_child(code)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("clear:") and "not valid UTF-8" in lines[0], proc.stdout
    assert lines[2].startswith("clear:") and "not valid UTF-8" in lines[2], proc.stdout


@pytest.mark.parametrize("reader", ["read", "scene", "colortable", "paraview"])
def test_a_fifo_is_refused_not_read_forever(tmp_path, reader):
    fifo = tmp_path / ("fifo.json" if reader in ("scene", "paraview") else "fifo.mha")
    os.mkfifo(fifo)
    call = {"read": "voxray.read(p)", "scene": "voxray.Scene.load(p)", "colortable": "voxray.LabelTable.from_file(p)",
            "paraview": "voxray.ColorTF.from_paraview_json(p)"}[reader]
    proc = _in_child(f"import voxray\np = {str(fifo)!r}\ntry:\n    {call}\nexcept voxray.VoxrayError as e:\n"
                     "    print(e)\n", timeout=30)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "FIFO" in proc.stdout and "regular file" in proc.stdout, proc.stdout


def test_a_device_is_refused():
    _error(lambda: voxray.read("/dev/zero"), "/dev/zero", "a device")


def test_a_header_larger_than_its_data_is_refused_before_allocating(tmp_path):
    import resource

    hdr = tmp_path / "huge.mhd"
    hdr.write_text("NDims = 3\nDimSize = 1000 1000 1000\nElementType = MET_UCHAR\nElementDataFile = huge.raw\n")
    (tmp_path / "huge.raw").write_bytes(b"\0" * 1024)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    _error(lambda: voxray.read(hdr), str(hdr), "1000000000 bytes of voxel data", "has only 1024")
    grown_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before
    assert grown_kib < 200_000, f"the read grew the peak RSS by {grown_kib} KiB before failing"


def test_a_negative_size_says_so(tmp_path):
    hdr = tmp_path / "neg.mhd"
    hdr.write_text("NDims = 3\nDimSize = -1 2 2\nElementType = MET_UCHAR\nElementDataFile = neg.raw\n")
    (tmp_path / "neg.raw").write_bytes(b"\0" * 16)
    _error(lambda: voxray.read(hdr), "axis 0", "negative size")


def test_a_header_beyond_the_machine_memory(tmp_path):
    hdr = tmp_path / "big.mha"
    hdr.write_text("NDims = 3\nDimSize = 100000 100000 100000\nElementType = MET_DOUBLE\nElementDataFile = LOCAL\n")
    _error(lambda: voxray.read(hdr), "GiB", "more than this machine's memory")


@pytest.mark.parametrize("text, want", [("0,0,1", (0.0, 0.0, 1.0)), ("#ff8000", (1.0, 128 / 255, 0.0)),
                                         ("none", None), (" 0.5, 0.5 ,0.5 ", (0.5, 0.5, 0.5))])
def test_background_forms(text, want):
    from voxray import cli

    got = cli._background(text)
    assert got == want or np.allclose(got, want)


@pytest.mark.parametrize("text, needle", [("2,0,0", "#020000"), ("255,128,0", "#ff8000"), ("#12345", "6 digits"),
                                           ("-1,0,0", "[0, 1]")])
def test_background_out_of_range_is_an_error_not_0_255(text, needle, capsys):
    import typer

    from voxray import cli

    with pytest.raises(typer.Exit) as exc:
        cli._background(text)
    assert exc.value.exit_code == 2
    assert needle in capsys.readouterr().err


def test_sigterm_during_a_turntable_leaves_no_temporary(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "spin.gif"
    out.write_bytes(b"the previous turntable")
    proc = subprocess.Popen([sys.executable, "-m", "voxray.cli", "turntable", "tests/data/vtk-headmr/HeadMRVolume.mhd",
                             "-o", str(out), "--frames", "400", "--size", "96x96", "--no-progress"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and proc.poll() is None:
            if any(p.name.endswith(".tmp.gif") for p in tmp_path.iterdir()):
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the turntable ended before it could be interrupted"
        assert any(p.name.endswith(".tmp.gif") for p in tmp_path.iterdir()), "no temporary was ever written"
        time.sleep(0.3)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
        proc.communicate()
    assert proc.returncode == 128 + signal.SIGTERM, err.decode(errors="replace")[-2000:]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["spin.gif"]
    assert out.read_bytes() == b"the previous turntable"
    assert b"Traceback" not in err


@pytest.mark.parametrize("spacing", ["0 1 1", "nan 1 1", "1 inf 1"])
def test_a_header_spacing_of_zero_or_nan_is_named(tmp_path, spacing):
    (tmp_path / "r.raw").write_bytes(bytes(8))
    hdr = tmp_path / "z.mhd"
    hdr.write_text(f"NDims = 3\nDimSize = 2 2 2\nElementSpacing = {spacing}\nElementType = MET_UCHAR\nElementDataFile = r.raw\n")
    _error(lambda: voxray.read(hdr), str(hdr), "spacing (", "finite and non-zero")


def test_a_negative_header_spacing_flips_the_axis_as_itk_does(tmp_path):
    (tmp_path / "r.raw").write_bytes(bytes(range(8)))
    hdr = tmp_path / "n.mhd"
    hdr.write_text("NDims = 3\nDimSize = 2 2 2\nElementSpacing = -1 1 1\nElementType = MET_UCHAR\nElementDataFile = r.raw\n")
    vol = voxray.read(hdr)
    assert vol.spacing == (1.0, 1.0, 1.0) and vol.direction[0, 0] == -1.0


@pytest.mark.parametrize("suffix", [".nii", ".nii.gz"])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_nan_or_inf_in_a_nifti_is_refused_not_read_as_zero(tmp_path, suffix, dtype):
    import SimpleITK as sitk

    a = np.ones((3, 4, 5), dtype)
    a[0, 1, 2], a[2, 3, 4] = np.nan, -np.inf
    path = tmp_path / f"bad{suffix}"
    sitk.WriteImage(sitk.GetImageFromArray(a), str(path))
    _error(lambda: voxray.read(path), str(path), "holds 2 NaN or infinite voxel values", "nan_to_num")
    a = np.nan_to_num(a, nan=0.0, neginf=0.0)
    sitk.WriteImage(sitk.GetImageFromArray(a), str(path))
    assert voxray.read(path).range == (0.0, 1.0)


def test_a_colour_file_of_0_1_components_warns(tmp_path):
    path = tmp_path / "fractions.txt"
    path.write_text("0,bg,0,0,0\n1,bone,1,1,1\n2,liver,1,0,0\n")
    with pytest.warns(voxray.VoxrayWarning, match="every colour component is 0 or 1"):
        table = voxray.LabelTable.from_colorfile(path)
    assert table.rgba(1)[:3] == pytest.approx((1 / 255,) * 3)  # read as written, and said
    (tmp_path / "bytes.txt").write_text("0,bg,0,0,0\n1,bone,255,255,255\n")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        voxray.LabelTable.from_colorfile(tmp_path / "bytes.txt")


@pytest.mark.parametrize("kw", [
    dict(opacity=voxray.OpacityTF([(-1e308, 0), (1e308, 1)])),
    dict(color=voxray.ColorTF([(-1e308, 0, 0, 0), (1e308, 1, 1, 1)])),
    dict(color=voxray.ColorTF([(-1e308, 0, 0, 0), (0, 1, 1, 1)]), opacity=voxray.OpacityTF([(0, 0), (1e308, 1)])),
])
def test_transfer_functions_wider_than_a_float_are_errors_not_panics(vol, kw):
    # A Rust panic (index out of bounds in the table build) and a hang before.
    _error(lambda: voxray.render(vol, size=(8, 8), **kw), "wider than the largest float")


def test_label_values_beyond_2_53_are_an_error():
    vol = voxray.Volume(np.array([0, 1e30], np.float64).reshape(1, 1, 2))
    with pytest.raises(VoxrayError, match="2\\^53"):
        voxray.render(vol, labels=voxray.LabelTable({}), size=(8, 8))


def test_modified_reuploads_the_gpu_copy():
    from voxray import _core

    if not _core.gpu_adapters()[0]:
        pytest.skip("no GPU adapter (CI installs lavapipe, where this runs)")
    # One voxel between the GPU cache key's sampled voxels (every 8th of 32^3), inside the range:
    # the address, the range and the fingerprint all stay; only modified() says the voxels moved.
    a = np.zeros((32, 32, 32), np.float32)
    a[0, 0, 0], a[31, 31, 31] = 1.0, 1.0
    vol = voxray.Volume(a)
    kw = dict(size=(32, 32), blend="mip", range=(0, 1), backend="gpu-software", parallel=True)
    before = np.asarray(voxray.render(vol, **kw)).copy()
    a[16, 16, 17] = 1.0
    after = np.asarray(voxray.render(vol.modified(), **kw))
    fresh = np.asarray(voxray.render(voxray.Volume(a.copy()), **kw))
    assert not np.array_equal(fresh, before), "the edit must show"
    assert np.array_equal(after, fresh)
