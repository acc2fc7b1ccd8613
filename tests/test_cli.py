"""Tests of the ``voxray`` command line, run as a subprocess on the real shared data.

Every ``voxray render`` image is compared pixel for pixel with :func:`voxray.render` called from
Python with the same options, and each option's visible effect is checked.  To stay fast, all
renders of this module are run once, in parallel, by the ``cli`` fixture.
"""

from __future__ import annotations

import functools
import os
import re
import shutil
import subprocess
import sys
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Dict, List, Sequence

import numpy as np
import pytest
import SimpleITK as sitk
from PIL import Image as PILImage

import voxray

FROG = "vtk-frogtissue-labels/frogtissue.mhd"
FROG_COLORS = "vtk-frogtissue-labels/colorfile.txt"
CT = "vtk-headsq-ct/quarter.nhdr"  # int16, 64 x 64 x 93, spacing 3.2 3.2 1.5
SIZE = (96, 80)  # width x height, deliberately not square
SIZE_ARG = "96x80"

ENV = dict(os.environ, NO_COLOR="1", TERM="dumb", COLUMNS="200", PYTHONDONTWRITEBYTECODE="1")


def voxray_cmd() -> List[str]:
    """The console script next to the interpreter, else ``python -m voxray.cli``."""
    exe = Path(sys.executable).with_name("voxray")
    if exe.exists():
        return [str(exe)]
    return [sys.executable, "-m", "voxray.cli"]


def run_cli(args: Sequence[str], module: bool = True) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "voxray.cli"] if module else voxray_cmd()
    return subprocess.run(cmd + [str(a) for a in args], capture_output=True, text=True, encoding="utf-8", env=ENV, timeout=120)


@functools.cache
def read_volume(path: Path) -> voxray.Volume:
    """Each volume is read once per test session."""
    return voxray.read(path)


def load_png(path: Path) -> np.ndarray:
    with PILImage.open(path) as im:
        assert im.format == "PNG"
        assert im.mode == "RGBA"
        return np.asarray(im).copy()


# --------------------------------------------------------------------------
# All renders of this module: name -> (volume, CLI options, voxray.render kwargs).
# Options are grouped to keep the number of CLI processes small; test_each_option_matters shows
# that every option of a group changes the image, so CLI == API proves the CLI applied it.
# --------------------------------------------------------------------------


def _render_cases(data: Path) -> Dict[str, tuple]:
    frog = read_volume(data / FROG)
    fc = frog.center
    ct = read_volume(data / CT)
    cc = ct.center
    colors = str(data / FROG_COLORS)
    frog_view = ["--azimuth", "30", "--elevation", "20", "--size", "160x120"]
    frog_kw = dict(azimuth=30, elevation=20, size=(160, 120))
    ct_kw = dict(size=SIZE)
    return {
        # the frog, as in the brief
        "frog": (FROG, ["--labels", colors, "--label-opacity", "0.25", *frog_view],
                 dict(labels=0.25, **frog_kw)),
        "frog_clip": (FROG, ["--labels", colors, "--label-opacity", "0.25", *frog_view,
                             "--clip-plane", f"{fc[0]},{fc[1]},{fc[2]},0,0,-1"],
                      dict(labels=0.25, clip_planes=[(fc, (0, 0, -1))], **frog_kw)),
        "frog_opaque": (FROG, ["--labels", colors, "--label-opacity", "1", *frog_view, "--background", "none"],
                        dict(labels=1.0, background=None, **frog_kw)),
        # the CT head
        "ct": (CT, ["--size", SIZE_ARG], ct_kw),
        "ct_none": (CT, ["--size", SIZE_ARG, "--background", "none"], dict(background=None, **ct_kw)),
        "ct_zoom_half": (CT, ["--size", SIZE_ARG, "--zoom", "0.5", "--background", "none"],
                         dict(zoom=0.5, background=None, **ct_kw)),
        "ct_view": (CT, ["--size", SIZE_ARG, "--azimuth", "90", "--elevation", "-35", "--zoom", "1.5",
                         "--interp", "nearest", "--no-shade"],
                    dict(azimuth=90, elevation=-35, zoom=1.5, interpolation="nearest", shade=False, **ct_kw)),
        "ct_look": (CT, ["--size", SIZE_ARG, "--cmap", "viridis", "--range", "0", "1000", "--classify-first", "--shade",
                         "--sample-distance", "4", "--background", "0,0,1"],
                    dict(cmap="viridis", range=(0, 1000), classify_first=True, shade=True, sample_distance=4.0,
                         background=(0, 0, 1), **ct_kw)),
        "ct_clip2": (CT, ["--size", SIZE_ARG, "--background", "none", "--clip-plane", f"{cc[0]},{cc[1]},{cc[2]},1,0,0",
                          "--clip-plane", f"{cc[0]}, {cc[1]}, {cc[2]}, 0, 1, 0"],
                     dict(clip_planes=[(cc, (1, 0, 0)), (cc, (0, 1, 0))], background=None, **ct_kw)),
        "ct_iso_500": (CT, ["--size", SIZE_ARG, "--blend", "iso", "--iso", "500"], dict(blend="iso", iso=500, **ct_kw)),
        "ct_iso_two": (CT, ["--size", SIZE_ARG, "--blend", "iso", "--iso", "500", "--iso", "1500"],
                       dict(blend="iso", iso=[500, 1500], **ct_kw)),
        **{f"ct_{blend}": (CT, ["--size", SIZE_ARG, "--blend", blend], dict(blend=blend, **ct_kw))
           for blend in ("mip", "minip", "average", "additive")},
    }


RENDER_CASES = ["frog", "frog_clip", "frog_opaque", "ct", "ct_none", "ct_zoom_half", "ct_view", "ct_look", "ct_clip2",
                "ct_iso_500", "ct_iso_two", "ct_mip", "ct_minip", "ct_average", "ct_additive"]


def api_render(data: Path, rel: str, kwargs: dict) -> np.ndarray:
    kwargs = dict(kwargs)
    if "labels" in kwargs:
        kwargs["labels"] = voxray.LabelTable.from_colorfile(data / FROG_COLORS, opacity=kwargs["labels"])
    return np.asarray(voxray.render(read_volume(data / rel), **kwargs))


@pytest.fixture(scope="module")
def cases(shared_data):
    return _render_cases(shared_data)


@pytest.fixture(scope="module")
def cli(shared_data, cases, tmp_path_factory):
    """Runs every render of this module through the CLI (in parallel) and through the Python API."""
    assert list(cases) == RENDER_CASES
    tmp = tmp_path_factory.mktemp("cli_renders")

    def one(item):
        name, (rel, options, _) = item
        out = tmp / f"{name}.png"
        # the first case goes through the console script, the others through python -m voxray.cli
        proc = run_cli(["render", shared_data / rel, "-o", out, *options], module=(name != "frog"))
        return name, (proc, out)

    with ThreadPoolExecutor(max_workers=max(2, min(6, (os.cpu_count() or 2) + 1))) as pool:
        procs = dict(pool.map(one, cases.items()))

    results = {}
    for name, (rel, _, kwargs) in cases.items():
        proc, out = procs[name]
        assert proc.returncode == 0, (name, proc.stderr)
        assert proc.stderr == "", proc.stderr
        assert f"wrote {out}" in proc.stdout
        results[name] = (load_png(out), api_render(shared_data, rel, kwargs))
    return results


def png(cli, name) -> np.ndarray:
    return cli[name][0]


def footprint(rgba: np.ndarray) -> int:
    return int((rgba[..., 3] > 0).sum())


# --------------------------------------------------------------------------
# voxray render
# --------------------------------------------------------------------------


@pytest.mark.parametrize("name", RENDER_CASES)
def test_cli_png_equals_python_api(cli, name):
    got, api = cli[name]
    assert got.dtype == np.uint8
    assert got.shape == api.shape
    np.testing.assert_array_equal(got, api, err_msg=f"CLI render {name!r} differs from voxray.render()")


@pytest.mark.parametrize("name, key", [
    ("ct_view", "azimuth"), ("ct_view", "elevation"), ("ct_view", "zoom"), ("ct_view", "interpolation"),
    ("ct_look", "cmap"), ("ct_look", "range"), ("ct_look", "classify_first"), ("ct_look", "shade"),
    ("ct_look", "sample_distance"), ("ct_look", "background"), ("ct_clip2", "clip_planes"), ("frog_clip", "clip_planes"),
    ("frog_opaque", "labels"),
])
def test_each_option_matters(shared_data, cases, cli, name, key):
    """Without the option the image differs, so the CLI image (== API image with it) used it."""
    rel, _, kwargs = cases[name]
    kwargs = dict(kwargs)
    if key == "labels":
        kwargs["labels"] = 0.25
    elif key == "clip_planes":
        kwargs["clip_planes"] = kwargs["clip_planes"][:-1]
    else:
        del kwargs[key]
    without = api_render(shared_data, rel, kwargs)
    assert not np.array_equal(without, png(cli, name)), f"{name}: the image does not depend on {key}"


def test_frog_labels_png(cli):
    img = png(cli, "frog")
    assert img.shape == (120, 160, 4)  # rows x cols x RGBA
    assert (img[..., 3] == 255).all()  # opaque over the black background
    rgb = img[..., :3].reshape(-1, 3)
    lit = (rgb > 0).any(axis=1)
    assert 0.05 < lit.mean() < 0.95, lit.mean()  # a frog, not a blank or full frame
    assert len(np.unique(rgb[lit], axis=0)) > 50  # many tissue colours
    assert (img[0, 0] == (0, 0, 0, 255)).all()


def test_frog_clip_plane_through_centre(cli, shared_data, cases):
    full, clipped = png(cli, "frog"), png(cli, "frog_clip")
    assert not np.array_equal(full, clipped)
    lit = lambda img: int((img[..., :3] > 0).any(axis=-1).sum())  # noqa: E731
    assert lit(clipped) < lit(full)
    # the same renders over a transparent background (the CLI PNGs equal these renders over black)
    rel, _, kwargs = cases["frog_clip"]
    clipped_a = api_render(shared_data, rel, dict(kwargs, background=None))[..., 3]
    full_a = api_render(shared_data, rel, dict(kwargs, background=None, clip_planes=()))[..., 3]
    assert (clipped_a > 0).sum() < (full_a > 0).sum()
    assert (clipped_a == 255).sum() < (full_a == 255).sum()
    assert clipped_a.astype(np.int64).sum() < 0.8 * full_a.astype(np.int64).sum()


def test_label_opacity(cli, shared_data, cases):
    opaque = png(cli, "frog_opaque")  # --label-opacity 1 --background none
    rel, _, kwargs = cases["frog_opaque"]
    quarter = api_render(shared_data, rel, dict(kwargs, labels=0.25))
    assert opaque[..., 3].astype(np.int64).sum() > 1.05 * quarter[..., 3].astype(np.int64).sum()
    assert (opaque[..., 3] == 255).sum() > (quarter[..., 3] == 255).sum()
    assert (opaque[0, 0] == 0).all()  # transparent corner


def test_size(cli):
    for name in ("ct", "ct_mip", "ct_none", "ct_look"):
        assert png(cli, name).shape == (SIZE[1], SIZE[0], 4)


def test_zoom_footprint(cli):
    # zoom 0.5 -> 1: the view angle halves, the projected object is ~2x wider and ~2x taller
    small, normal = footprint(png(cli, "ct_zoom_half")), footprint(png(cli, "ct_none"))
    assert small > 100
    assert 3.5 < normal / small < 5.0, (small, normal)


def test_cmap(cli):
    gray, viridis = png(cli, "ct"), png(cli, "ct_look")
    assert (gray[..., 0] == gray[..., 1]).all() and (gray[..., 1] == gray[..., 2]).all()
    assert (viridis[..., 0] != viridis[..., 1]).mean() > 0.1  # coloured


def test_range(shared_data):
    # colour map and opacity ramp over 0..1000 instead of the data range 0..3926: brighter, more opaque
    ct = read_volume(shared_data / CT)
    full = np.asarray(voxray.render(ct, size=SIZE, background=None)).astype(np.int64)
    narrow = np.asarray(voxray.render(ct, size=SIZE, background=None, range=(0, 1000))).astype(np.int64)
    assert narrow[..., :3].mean() > 2 * full[..., :3].mean()
    assert narrow[..., 3].sum() > full[..., 3].sum()


def test_projection_blends(cli):
    mip, minip = png(cli, "ct_mip").astype(int), png(cli, "ct_minip").astype(int)
    average, additive = png(cli, "ct_average").astype(int), png(cli, "ct_additive").astype(int)
    for img in (mip, minip, average, additive):
        assert (img[..., 0] == img[..., 2]).all()  # grey
    assert (minip <= mip).all()
    assert (minip[..., :3] <= average[..., :3] + 1).all() and (average[..., :3] <= mip[..., :3] + 1).all()
    assert mip[..., :3].mean() > average[..., :3].mean() > minip[..., :3].mean()
    assert (additive[..., :3] >= average[..., :3] - 1).all()
    assert len({a.tobytes() for a in (mip, minip, average, additive, png(cli, "ct").astype(int))}) == 5
    # the CLI's MIP equals the Python API's MIP exactly
    np.testing.assert_array_equal(*cli["ct_mip"])


def test_iso(cli, shared_data, cases):
    low, both = png(cli, "ct_iso_500"), png(cli, "ct_iso_two")
    assert not np.array_equal(low, both)
    rel, _, kwargs = cases["ct_iso_500"]
    high = api_render(shared_data, rel, dict(kwargs, iso=1500))
    assert not np.array_equal(low, high) and not np.array_equal(both, high)
    lit = lambda img: int((img[..., :3] > 0).any(axis=-1).sum())  # noqa: E731
    assert lit(low) >= lit(high) > 50  # the skin surface covers at least the bone surface


def test_clip_planes_repeatable(cli, shared_data, cases):
    rel, _, kwargs = cases["ct_clip2"]
    one = footprint(api_render(shared_data, rel, dict(kwargs, clip_planes=kwargs["clip_planes"][:1])))
    none, two = footprint(png(cli, "ct_none")), footprint(png(cli, "ct_clip2"))
    assert two < one < none, (none, one, two)


def test_sample_distance(shared_data, cases, cli):
    rel, _, kwargs = cases["ct_look"]
    fine = api_render(shared_data, rel, {k: v for k, v in kwargs.items() if k != "sample_distance"}).astype(int)
    coarse = png(cli, "ct_look").astype(int)
    assert not np.array_equal(fine, coarse)
    assert np.abs(fine - coarse).mean() < 20  # the same picture, sampled differently


def test_background(cli):
    blue, transparent, black = png(cli, "ct_look"), png(cli, "ct_none"), png(cli, "ct")
    h, w = blue.shape[:2]
    for y, x in [(0, 0), (0, w - 1), (h - 1, 0), (h - 1, w - 1)]:
        assert blue[y, x].tolist() == [0, 0, 255, 255]
        assert transparent[y, x, 3] == 0
        assert black[y, x].tolist() == [0, 0, 0, 255]
    assert (blue[..., 3] == 255).all()
    assert (transparent[..., 3] < 255).any() and (transparent[..., 3] > 0).any()


# --------------------------------------------------------------------------
# voxray info
# --------------------------------------------------------------------------


def parse_info(text: str) -> dict:
    out = {}
    fields = {}
    for line in text.splitlines():
        m = re.match(r"^(\w+):\s+(.*)$", line)
        if m:
            fields[m.group(1)] = m.group(2)
    num = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
    for key in ("dims", "spacing", "origin", "direction", "range"):
        assert key in fields, (key, text)
    out["dims"] = tuple(int(v) for v in re.findall(r"\d+", fields["dims"].split("(")[0]))
    out["spacing"] = [float(v) for v in re.findall(num, fields["spacing"])]
    out["origin"] = [float(v) for v in re.findall(num, fields["origin"])]
    out["direction"] = [float(v) for v in re.findall(num, fields["direction"])]
    out["range"] = [float(v) for v in re.findall(num, fields["range"])]
    out["type"] = fields.get("type", "").strip()
    out["labels_line"] = fields.get("labels")
    rows = []
    for line in text.splitlines():
        m = re.match(r"^\s+(-?\d+)\s+(\d+)(?:\s+(.*))?$", line)
        if m:
            rows.append((int(m.group(1)), int(m.group(2)), (m.group(3) or "").strip()))
    out["labels"] = rows
    return out


def sitk_reference(path: Path, array: "np.ndarray | None" = None) -> dict:
    """Geometry from SimpleITK's header read; voxels from SimpleITK unless given."""
    reader = sitk.ImageFileReader()
    reader.SetFileName(str(path))
    reader.ReadImageInformation()
    if array is None:
        array = sitk.GetArrayFromImage(reader.Execute())  # a copy: a view would outlive the image
    return dict(dims=reader.GetSize(), spacing=reader.GetSpacing(), origin=reader.GetOrigin(),
                direction=reader.GetDirection(), range=(float(array.min()), float(array.max())), dtype=array.dtype,
                array=array)


def frog_voxels(data: Path) -> np.ndarray:
    """The frog's voxels decoded straight from the .zraw (one complete zlib stream of 500*470*136 bytes).

    Not through SimpleITK: its MetaImage reader trusts the header's CompressedDataSize (260020, while
    the stream is 262087 bytes long) and leaves the last ~1M voxels undefined.
    """
    raw = (data / "vtk-frogtissue-labels" / "frogtissue.zraw").read_bytes()
    d = zlib.decompressobj()
    voxels = np.frombuffer(d.decompress(raw), np.uint8)
    assert d.eof and not d.unused_data and voxels.size == 500 * 470 * 136
    return voxels.reshape(136, 470, 500)


def assert_info_matches_sitk(info: dict, ref: dict) -> None:
    assert info["dims"] == tuple(ref["dims"])
    np.testing.assert_allclose(info["spacing"], ref["spacing"], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(info["origin"], ref["origin"], rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(info["direction"], ref["direction"], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(info["range"], ref["range"], rtol=1e-5, atol=1e-6)
    assert info["type"] == str(ref["dtype"])


def test_info_frog_label_counts_and_names(shared_data):
    path = shared_data / FROG
    proc = run_cli(["info", path, "--labels", shared_data / FROG_COLORS])
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    info = parse_info(proc.stdout)
    ref = sitk_reference(path, frog_voxels(shared_data))
    assert_info_matches_sitk(info, ref)
    assert info["dims"] == (500, 470, 136)
    assert info["type"] == "uint8"
    np.testing.assert_allclose(info["spacing"], (1, 1, 1.5))
    counts = np.bincount(ref["array"].ravel())  # numpy.unique(..., return_counts=True), faster on 32M voxels
    values = np.flatnonzero(counts)
    counts = counts[values]
    assert len(values) == 26
    assert "26 distinct" in info["labels_line"]
    printed = {v: c for v, c, _ in info["labels"]}
    expected = dict(zip(values.tolist(), counts.tolist()))
    wrong = {v: (printed.get(v), expected.get(v)) for v in set(printed) | set(expected) if printed.get(v) != expected.get(v)}
    assert not wrong, f"label: (printed count, true count): {wrong}"
    names = {v: n for v, _, n in info["labels"]}
    assert names[0] == "background" and names[1] == "blood" and names[13] == "skeleton" and names[15] == "stomach"
    assert names[16] == "" and names[29] == ""  # stray ids: no name in the colour file


@pytest.mark.parametrize("rel", ["ct-avm/CT_AVM.nii.gz", "stroke-mri/T1.nii.gz", "vtk-headmr/HeadMRVolume.mhd"])
def test_info_geometry_matches_simpleitk(shared_data, rel):
    path = shared_data / rel
    proc = run_cli(["info", path])
    assert proc.returncode == 0, proc.stderr
    info = parse_info(proc.stdout)
    ref = sitk_reference(path)
    assert_info_matches_sitk(info, ref)
    d = np.asarray(info["direction"]).reshape(3, 3)
    if rel.startswith("ct-avm"):
        np.testing.assert_allclose(d, np.diag([-1.0, -1.0, 1.0]), atol=1e-6)
        assert info["type"] == "float32"  # scl_slope applied
        np.testing.assert_allclose(info["range"], (0.0, 563.2), atol=0.05)
        assert info["labels"] == []  # scaled values are not integers: no label listing
    elif rel.startswith("stroke"):
        assert abs(d[0, 1]) > 0.01 and abs(d[1, 2]) > 0.1  # oblique
        # A uint8 MRI is not taken for a label field: counts only when asked.
        assert info["labels"] == [] and info["labels_line"] is None
        asked = run_cli(["info", path, "--counts"])
        assert asked.returncode == 0, asked.stderr
        values, counts = np.unique(ref["array"], return_counts=True)
        assert [(v, c) for v, c, _ in parse_info(asked.stdout)["labels"]] == list(zip(values.tolist(), counts.tolist()))


# --------------------------------------------------------------------------
# Errors: exit code, one "error:" line on stderr, no traceback, no output file
# --------------------------------------------------------------------------


def assert_cli_error(proc: subprocess.CompletedProcess, out: Path, *fragments: str) -> str:
    assert proc.returncode != 0, proc.stdout
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error:"), proc.stderr
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    assert not out.exists()
    return lines[0]


def _error_cases(data: Path, tmp: Path):
    bad_colors = tmp / "bad_colors.txt"
    bad_colors.write_text("0,background,0,0,0\n1,blood,250,128,114\n\n2,brain,245,x,220\n")
    ct = data / CT
    return [
        ("missing_file", ["render", tmp / "no_such_volume.mha"], [str(tmp / "no_such_volume.mha"), "no such file"]),
        ("unknown_blend", ["render", ct, "--blend", "maximum"], ["blend", "maximum"]),
        ("size_letters", ["render", ct, "--size", "96by80"], ["--size", "96by80"]),
        ("clip_short", ["render", ct, "--clip-plane", "1,2,3"], ["--clip-plane", "1,2,3"]),
        ("clip_text", ["render", ct, "--clip-plane", "1,2,3,a,b,c"], ["--clip-plane", "1,2,3,a,b,c"]),
        ("background_two", ["render", ct, "--background", "0,0"], ["--background", "0,0"]),
        ("colorfile_bad_line", ["render", ct, "--labels", bad_colors], [str(bad_colors), "line 4", "'x'"]),
        ("sample_distance_tiny", ["render", ct, "--sample-distance", "1e-9"], ["sample_distance", "samples"]),
        ("info_missing", ["info", tmp / "no_such_volume.nrrd"], ["no_such_volume.nrrd"]),
    ]


@pytest.fixture(scope="module")
def cli_errors(shared_data, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cli_errors")
    cases = _error_cases(shared_data, tmp)
    assert [c[0] for c in cases] == ERROR_CASES

    def one(case):
        name, args, fragments = case
        out = tmp / "out" / f"{name}.png"
        if args[0] == "render":
            args = [*args, "-o", out] + ([] if "--size" in args else ["--size", "32x24"])
        return name, (run_cli(args), out, fragments)

    with ThreadPoolExecutor(max_workers=max(2, min(6, (os.cpu_count() or 2) + 1))) as pool:
        return dict(pool.map(one, cases))


ERROR_CASES = ["missing_file", "unknown_blend", "size_letters", "clip_short", "clip_text", "background_two",
               "colorfile_bad_line", "sample_distance_tiny", "info_missing"]


@pytest.mark.parametrize("name", ERROR_CASES)
def test_cli_error(cli_errors, name):
    proc, out, fragments = cli_errors[name]
    assert_cli_error(proc, out, *fragments)
    assert not out.parent.exists() or not any(out.parent.iterdir())


def test_console_script_help():
    proc = subprocess.run(voxray_cmd() + ["--help"], capture_output=True, text=True, encoding="utf-8", env=ENV, timeout=60)
    assert proc.returncode == 0
    assert "render" in proc.stdout and "info" in proc.stdout
    assert shutil.which("voxray", path=str(Path(sys.executable).parent)) is not None


# --------------------------------------------------------------------------
# One CLI: --version, help at 80 columns, turntable's options are render's, names-only tables
# --------------------------------------------------------------------------


def test_version():
    proc = run_cli(["--version"])
    assert proc.returncode == 0 and proc.stdout.strip() == f"voxray {voxray.__version__}"


def _commands():
    import typer.main

    from voxray.cli import app

    group = typer.main.get_command(app)
    out = []
    for name, cmd in group.commands.items():
        subs = getattr(cmd, "commands", None)
        out.extend(((name, sub), c) for sub, c in subs.items()) if subs else out.append(((name,), cmd))
    return out


def test_help_at_80_columns_shows_every_option_name_whole():
    from typer.testing import CliRunner

    from voxray.cli import app

    commands = _commands()
    assert {c[0] for c, _ in commands} >= {"render", "info", "turntable", "export", "view", "presets"}
    for path, cmd in commands:
        res = CliRunner(env={"COLUMNS": "80"}).invoke(app, [*path, "--help"])
        assert res.exit_code == 0, res.output
        lines = res.output.splitlines()
        assert max(len(line) for line in lines) <= 80, (path, max(lines, key=len))
        assert "\u2026" not in res.output
        words = set(re.findall(r"--?[\w-]+", res.output))
        for param in cmd.params:
            if getattr(param, "hidden", False):
                continue
            for opt in (*param.opts, *param.secondary_opts):
                if opt.startswith("-"):
                    assert opt in words, (path, opt)


def test_turntable_takes_render_options_through_the_same_code(shared_data, tmp_path, monkeypatch):
    from typer.testing import CliRunner

    import voxray.cli as cli

    seen = {}
    monkeypatch.setattr(voxray, "turntable", lambda vol, path, **kw: seen.setdefault("turntable", kw))

    class _Img:
        def save(self, path):
            pass

    monkeypatch.setattr(voxray, "render", lambda vol, **kw: (seen.setdefault("render", kw), _Img())[1])
    ct = str(shared_data / CT)
    common = ["--preset", "ct-bone", "--interp", "nearest", "--zoom", "1.7", "--clip-plane", "0,0,60,0,0,1",
              "--size", "32x32"]
    res = CliRunner().invoke(cli.app, ["render", ct, "-o", str(tmp_path / "a.png"), *common])
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(cli.app, ["turntable", ct, "-o", str(tmp_path / "a.gif"), "--frames", "2", "--no-progress",
                                       *common])
    assert res.exit_code == 0, res.output
    r, t = seen["render"], seen["turntable"]
    assert t["zoom"] == r["zoom"] == 1.7
    assert t["interpolation"] == r["interpolation"] == "nearest"
    assert t["clip_planes"] == r["clip_planes"] == [((0.0, 0.0, 60.0), (0.0, 0.0, 1.0))]
    for key in ("color", "opacity", "gradient_opacity", "blend", "shade"):
        assert repr(t.get(key)) == repr(r.get(key)), key
    assert t["blend"] == voxray.preset("ct-bone").blend


def test_names_only_label_table_gets_the_fallback_palette(shared_data, tmp_path):
    atlas = shared_data / "d99-macaque-atlas" / "D99_atlas_v2.0_right.nii.gz"
    names = shared_data / "d99-macaque-atlas" / "D99_v2.0_labels_semicolon.txt"
    out = tmp_path / "d99.png"
    proc = run_cli(["render", atlas, "--labels", names, "-o", out, "--size", "48x40"])
    assert proc.returncode == 0, proc.stderr
    table = voxray.LabelTable.from_file(names)
    assert table.names[1] == "pu" and table.rgba(1)[:3] == pytest.approx(voxray.LabelTable.fallback_color(1))
    expected = np.asarray(voxray.render(read_volume(atlas), labels=table, size=(48, 40)))
    np.testing.assert_array_equal(load_png(out), expected)
    info = run_cli(["info", atlas, "--labels", names, "--max-labels", "400"])
    assert info.returncode == 0, info.stderr
    rows = {v: n for v, _, n in parse_info(info.stdout)["labels"]}
    assert rows[1] == "pu" and rows[2] == "cd"


def test_render_lighting_options_reach_the_renderer(tmp_path):
    """``--lighting path --spp N --light KIND:X,Y,Z`` draw what voxray.render draws with the same
    lighting; a bad light or spp is a one-line error (exit 2)."""
    from typer.testing import CliRunner

    import voxray.cli as cli
    from voxray.io import write_image
    from voxray.lighting import PathTracing

    z, y, x = np.mgrid[-1:1:12j, -1:1:12j, -1:1:12j]
    vol = voxray.Volume(np.clip(1 - np.sqrt(x**2 + y**2 + z**2), 0, 1).astype(np.float32))
    src = tmp_path / "ball.nrrd"
    write_image(src, vol.array)
    out = tmp_path / "a.png"
    args = ["render", str(src), "-o", str(out), "--size", "12x12", "--cmap", "gray", "--lighting", "path",
            "--spp", "2", "--light", "directional:1,1,-1"]
    res = CliRunner().invoke(cli.app, args)
    assert res.exit_code == 0, res.output
    want = voxray.render(voxray.read(src), size=(12, 12), cmap="gray", lighting=PathTracing(spp=2),
                         lights=[voxray.Light.directional((1, 1, -1))])
    assert np.array_equal(load_png(out), want.rgba)
    for bad, message in ((["--spp", "0"], "--spp 0"), (["--light", "spot:1,2,3"], "spot")):
        res = CliRunner().invoke(cli.app, [*args, *bad])
        assert res.exit_code == 2 and message in res.output, res.output
