"""Scene files: ``voxray.Scene.load`` / ``Scene.from_dict`` / ``Scene.save`` and
``voxray render --scene FILE -o OUT.png``.

Every key of the schema is checked for effect: the scene renders the same pixels as the
equivalent call of the Python API, and differently from the scene without that key. Bad files
are errors that name the key (``volumes[1].transform``), the file or the index, and the CLI writes
nothing for them.

The volumes are small files written with SimpleITK into a temporary folder (plus links to
``examples/data`` for the real frog labels and CT); the scene files live in another folder, so
relative paths must resolve against the scene file, not the working directory.
"""

from __future__ import annotations

import copy
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import SimpleITK as sitk
from PIL import Image as PILImage
from typer.testing import CliRunner

import voxray
from voxray import LabelTable, Layer, Mask, OpacityTF, Scene, SceneError, VoxrayError
from voxray.cli import app

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "data"


# --------------------------------------------------------------------------
# Test data: small volumes and colour tables, written once per module
# --------------------------------------------------------------------------


def _write(arr: np.ndarray, path: Path, spacing=(1, 1, 1), origin=(0, 0, 0), direction=None) -> None:
    img = sitk.GetImageFromArray(arr)
    img.SetSpacing([float(s) for s in spacing])
    img.SetOrigin([float(o) for o in origin])
    if direction is not None:
        img.SetDirection([float(v) for v in np.asarray(direction, float).reshape(-1)])
    sitk.WriteImage(img, str(path))


def _blob(shape, centre, scale=1000.0) -> np.ndarray:
    z, y, x = np.meshgrid(*(np.arange(n, dtype=np.float64) for n in shape), indexing="ij")
    c = np.asarray(centre) * (np.asarray(shape) - 1)
    r2 = ((z - c[0]) ** 2 + (y - c[1]) ** 2 + (x - c[2]) ** 2) / (min(shape) ** 2 * 0.08)
    return scale * np.exp(-r2) + 2.0 * x


def _rot_z(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    """``root/data``: the volumes and tables; ``root/scenes``: where scene files go."""
    root = tmp_path_factory.mktemp("scenes")
    data = root / "data"
    data.mkdir()
    (root / "scenes").mkdir()
    # A float CT-like blob with anisotropic spacing, an origin and a rotated direction.
    _write(_blob((20, 24, 22), (0.5, 0.45, 0.55)).astype(np.float32), data / "ct.nrrd",
           spacing=(1.0, 0.8, 1.5), origin=(5.0, -3.0, 2.0), direction=_rot_z(20.0))
    _write(_blob((18, 16, 20), (0.3, 0.6, 0.5), scale=800.0).astype(np.int16), data / "ct2.mha", spacing=(1.2, 1.2, 1.2),
           origin=(4.0, -2.0, 3.0))
    # Labels 0..3 in blocks, overlapping the CT in the world.
    lab = np.zeros((14, 18, 16), np.uint8)
    lab[2:12, 2:9, 2:14] = 1
    lab[2:12, 9:16, 2:8] = 2
    lab[2:12, 9:16, 8:14] = 3
    _write(lab, data / "labels.mha", spacing=(1.2, 1.2, 1.2), origin=(8.0, 0.0, 4.0))
    (data / "colors.txt").write_text("0,background,0,0,0\n1,red,255,0,0\n2,green,0,255,0\n3,blue,0,0,255\n")
    (data / "colors2.txt").write_text("0,background,0,0,0\n1,yellow,255,255,0\n2,cyan,0,255,255\n3,white,255,255,255\n")
    # A colour file whose sixth column is the label's alpha (0-255).
    (data / "colors_alpha.txt").write_text("0,background,0,0,0\n1,red,255,0,0,64\n2,green,0,255,0,200\n3,blue,0,0,255\n")
    (data / "wrong_colors.txt").write_text("50,liver,255,0,0\n51,spleen,0,255,0\n")
    # Float volumes: integer-valued labels (fine) and non-integer values (not labels).
    _write(lab.astype(np.float32), data / "float_int_labels.nrrd", spacing=(1.2, 1.2, 1.2), origin=(8.0, 0.0, 4.0))
    _write(lab.astype(np.float32) * 0.5 + 0.25, data / "float_values.nrrd")
    return root


def scene_file(root: Path, spec, name: str = "scene.json", folder: str = "scenes") -> Path:
    """Writes a scene (a dict, or raw text) into ``root/folder`` and returns its path."""
    path = root / folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(spec if isinstance(spec, str) else json.dumps(spec, indent=1), encoding="utf-8")
    return path


def run_cli(args) -> "object":
    return CliRunner().invoke(app, [str(a) for a in args])


def load_png(path: Path) -> np.ndarray:
    with PILImage.open(path) as im:
        assert im.mode == "RGBA"
        return np.asarray(im).copy()


def base_spec() -> dict:
    """Two overlapping volumes: a CT with the default grey ramp and a label field."""
    return {"volumes": [{"path": "../data/ct.nrrd", "name": "ct"},
                        {"path": "../data/labels.mha", "labels": "../data/colors.txt", "name": "seg"}],
            "size": [40, 32]}


# --------------------------------------------------------------------------
# 1. Every key takes effect, and means what the Python API means
# --------------------------------------------------------------------------

T = [[0.8, -0.6, 0.0, 3.0], [0.6, 0.8, 0.0, -4.0], [0.0, 0.0, 1.0, 2.5], [0.0, 0.0, 0.0, 1.0]]

# name: (change to the scene dict, the same change to the API's per-layer kwargs and render kwargs)
KEY_CASES = {
    "path": (lambda s: s["volumes"][0].update(path="../data/ct2.mha"), lambda v, r, d: v[0].update(path=d / "ct2.mha")),
    "labels": (lambda s: s["volumes"][1].update(labels="../data/colors2.txt"),
               lambda v, r, d: v[1].update(labels=LabelTable.from_colorfile(d / "colors2.txt"))),
    "label_opacity": (lambda s: s["volumes"][1].update(label_opacity=0.2),
                      lambda v, r, d: v[1].update(labels=LabelTable.from_colorfile(d / "colors.txt", opacity=0.2))),
    "label_background": (lambda s: s["volumes"][1].update(label_background=1),
                         lambda v, r, d: v[1].update(labels=LabelTable.from_colorfile(d / "colors.txt", background=1))),
    "cmap": (lambda s: s["volumes"][0].update(cmap="magma"), lambda v, r, d: v[0].update(cmap="magma")),
    "range": (lambda s: s["volumes"][0].update(range=[300, 900]), lambda v, r, d: v[0].update(range=(300, 900))),
    "opacity": (lambda s: s["volumes"][0].update(range=[100, 900], opacity=0.3),
                lambda v, r, d: v[0].update(range=(100, 900), opacity=OpacityTF.ramp(100, 900, hi_opacity=0.3))),
    "blend iso": (lambda s: s["volumes"][0].update(blend="iso", iso=500),
                  lambda v, r, d: v[0].update(blend="iso", iso=500)),
    "blend mip": (lambda s: [vol.update(blend="mip") for vol in s["volumes"]],
                  lambda v, r, d: [kw.update(blend="mip") for kw in v]),
    "transform": (lambda s: s["volumes"][1].update(transform=T), lambda v, r, d: v[1].update(transform=T)),
    "shade": (lambda s: s["volumes"][0].update(shade=True), lambda v, r, d: v[0].update(shade=True)),
    "interpolation": (lambda s: s["volumes"][1].update(interpolation="nearest", classify_first=False),
                      lambda v, r, d: v[1].update(interpolation="nearest", classify_first=False)),
    "volume crop": (lambda s: s["volumes"][0].update(crop=[[0, 10], [0, 23], [0, 19]]),
                    lambda v, r, d: v[0].update(crop=((0, 10), (0, 23), (0, 19)))),
    "volume clip_planes": (lambda s: s["volumes"][1].update(clip_planes=[[15, 0, 0, -1, 0, 0]]),
                           lambda v, r, d: v[1].update(clip_planes=[((15, 0, 0), (-1, 0, 0))])),
    "visible": (lambda s: s["volumes"][0].update(visible=False), lambda v, r, d: v[0].update(visible=False)),
    "mask by name": (lambda s: s["volumes"][0].update(mask={"volume": "seg", "hide": [1, 2]}),
                     lambda v, r, d: v[0].update(mask=Mask(1, hide=[1, 2]))),
    "mask by index": (lambda s: s["volumes"][0].update(mask={"volume": 1, "show": [3]}),
                      lambda v, r, d: v[0].update(mask=Mask(1, show=[3]))),
    "overlap": (lambda s: s.update(overlap="over"), lambda v, r, d: r.update(overlap="over")),
    "camera.azimuth": (lambda s: s.update(camera={"azimuth": 40}), lambda v, r, d: r.update(azimuth=40)),
    "camera.elevation": (lambda s: s.update(camera={"elevation": -25}), lambda v, r, d: r.update(elevation=-25)),
    "camera.zoom": (lambda s: s.update(camera={"zoom": 1.7}), lambda v, r, d: r.update(zoom=1.7)),
    "camera all": (lambda s: s.update(camera={"azimuth": 30, "elevation": 20, "zoom": 1.3, "roll": 15, "parallel": True}),
                   lambda v, r, d: r.update(azimuth=30, elevation=20, zoom=1.3, roll=15, parallel=True)),
    "camera position": (lambda s: s.update(camera={"position": [60, -40, 50], "focal_point": [14, 8, 12],
                                                   "view_up": [0, 0, 1], "view_angle": 25}),
                        lambda v, r, d: r.update(camera=voxray.Camera(position=(60, -40, 50), focal_point=(14, 8, 12),
                                                                      view_up=(0, 0, 1), view_angle=25))),
    "preset": (lambda s: s["volumes"][0].update(preset="mr-default", range=[0, 1000]),
               lambda v, r, d: v[0].update(**voxray.preset("mr-default").render_kwargs(range=[0, 1000]))),
    "size": (lambda s: s.update(size=[48, 20]), lambda v, r, d: r.update(size=(48, 20))),
    "background": (lambda s: s.update(background=[0.2, 0.4, 0.6]), lambda v, r, d: r.update(background=(0.2, 0.4, 0.6))),
    "sample_distance": (lambda s: s.update(sample_distance=2.5), lambda v, r, d: r.update(sample_distance=2.5)),
    "clip_planes": (lambda s: s.update(clip_planes=[[12, 4, 0, 1, 1, 0]]),
                    lambda v, r, d: r.update(clip_planes=[((12, 4, 0), (1, 1, 0))])),
    "crop": (lambda s: s.update(crop=[0, 16, -10, 40, 0, 40]), lambda v, r, d: r.update(world_crop=(0, 16, -10, 40, 0, 40))),
}


def api_render(root: Path, change=None) -> voxray.Image:
    d = root / "data"
    vols = [dict(path=d / "ct.nrrd", name="ct"), dict(path=d / "labels.mha", labels=LabelTable.from_colorfile(d / "colors.txt"))]
    kw = dict(size=(40, 32))
    if change is not None:
        change(vols, kw, d)
    layers = [Layer(voxray.read(v.pop("path")), **v) for v in vols]
    return voxray.render(layers, threads=2, **kw)


@pytest.mark.parametrize("key", list(KEY_CASES))
def test_every_key_renders_like_the_python_api_and_takes_effect(root, key):
    change_spec, change_api = KEY_CASES[key]
    spec = base_spec()
    change_spec(spec)
    scene = Scene.load(scene_file(root, spec, name=f"{key.replace(' ', '_')}.json"))
    got = scene.render(threads=2)
    expected = api_render(root, change_api)
    assert got.premultiplied.shape == expected.premultiplied.shape
    np.testing.assert_array_equal(got.premultiplied, expected.premultiplied)
    np.testing.assert_array_equal(got.rgba, expected.rgba)
    assert got.premultiplied[..., 3].max() > 0.2, "empty test image"
    # Without the key the image is another one: the key has an effect.
    without = Scene.from_dict(base_spec(), base_dir=root / "scenes").render(threads=2)
    assert without.rgba.shape != got.rgba.shape or np.abs(without.rgba.astype(int) - got.rgba).max() > 4


def test_the_base_scene_is_the_api_render_and_the_cli_png(root, tmp_path):
    path = scene_file(root, base_spec(), name="base.json")
    scene = Scene.load(path)
    img = scene.render(threads=2)
    np.testing.assert_array_equal(img.premultiplied, api_render(root).premultiplied)
    out = tmp_path / "out" / "base.png"
    result = run_cli(["render", "--scene", path, "-o", out, "--threads", 2])
    assert result.exit_code == 0, result.output
    assert "2 volumes" in result.output and "40x32" in result.output
    np.testing.assert_array_equal(load_png(out), img.rgba)
    # CLI view options apply on top of the scene's view.
    spec = base_spec()
    spec["camera"] = {"azimuth": 30, "zoom": 1.2}
    path2 = scene_file(root, spec, name="base_cam.json")
    out2 = tmp_path / "cam.png"
    result = run_cli(["render", "--scene", path2, "-o", out2, "--azimuth", 15, "--size", "36x30", "--zoom", 1.5])
    assert result.exit_code == 0, result.output
    expected = api_render(root, lambda v, r, d: r.update(azimuth=45, zoom=1.8, size=(36, 30)))
    np.testing.assert_array_equal(load_png(out2), expected.rgba)


def test_the_examples_frog_labels_and_ct_as_a_scene(root, tmp_path):
    """The real example data through symbolic links, with the console script as a subprocess."""
    ex = tmp_path / "example-data"
    ex.mkdir()
    for name in ("frogtissue.mhd", "frogtissue.zraw", "colorfile.txt", "CT_AVM.nii.gz"):
        try:
            os.symlink(EXAMPLES / name, ex / name)
        except OSError:
            shutil.copy(EXAMPLES / name, ex / name)
    place = [[1, 0, 0, 650], [0, 1, 0, 150], [0, 0, 1, 0], [0, 0, 0, 1]]
    spec = {
        "volumes": [
            {"path": "../example-data/frogtissue.mhd", "labels": "../example-data/colorfile.txt", "label_opacity": 0.3},
            {"path": "../example-data/CT_AVM.nii.gz", "cmap": "bone", "range": [100, 500], "transform": place},
        ],
        "camera": {"azimuth": 20, "elevation": 15, "zoom": 1.1},
        "size": [64, 40],
    }
    path = scene_file(tmp_path, spec, name="frog_ct.json", folder="scenes")
    frog, ct = voxray.read(EXAMPLES / "frogtissue.mhd"), voxray.read(EXAMPLES / "CT_AVM.nii.gz")
    expected = voxray.render(
        [Layer(frog, labels=LabelTable.from_colorfile(EXAMPLES / "colorfile.txt", opacity=0.3)),
         Layer(ct, cmap="bone", range=(100, 500), transform=place)],
        azimuth=20, elevation=15, zoom=1.1, size=(64, 40))
    img = Scene.load(path).render()
    np.testing.assert_array_equal(img.premultiplied, expected.premultiplied)
    # Both volumes are in the picture (the default camera frames the union).
    left, right = expected.premultiplied[..., 3][:, :32], expected.premultiplied[..., 3][:, 32:]
    assert (left > 0.2).sum() > 30 and (right > 0.2).sum() > 30
    out = tmp_path / "frog_ct.png"
    exe = Path(sys.executable).with_name("voxray")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "voxray.cli"]
    done = subprocess.run(cmd + ["render", "--scene", str(path), "-o", str(out)], capture_output=True, text=True,
                          timeout=120, cwd=tmp_path / "example-data")
    assert done.returncode == 0, done.stderr
    np.testing.assert_array_equal(load_png(out), expected.rgba)


def test_a_colour_files_alpha_column_means_the_same_in_a_scene_and_on_the_cli(root, tmp_path):
    """``voxray render VOL --labels FILE --label-opacity X`` and a scene with ``labels``/``label_opacity``
    read the same colour file the same way (the file's alpha column times the opacity, as in
    :meth:`LabelTable.from_colorfile`)."""
    d = root / "data"
    out = tmp_path / "cli.png"
    result = run_cli(["render", d / "labels.mha", "--labels", d / "colors_alpha.txt", "--label-opacity", 0.5,
                      "--size", "40x32", "-o", out])
    assert result.exit_code == 0, result.output
    spec = {"volumes": [{"path": "../data/labels.mha", "labels": "../data/colors_alpha.txt", "label_opacity": 0.5}],
            "size": [40, 32]}
    img = Scene.load(scene_file(root, spec, name="alpha.json")).render()
    expected = voxray.render(voxray.read(d / "labels.mha"), size=(40, 32),
                             labels=LabelTable.from_colorfile(d / "colors_alpha.txt", opacity=0.5))
    np.testing.assert_array_equal(load_png(out), expected.rgba)
    np.testing.assert_array_equal(img.rgba, expected.rgba)


def test_volumes_named_twice_share_one_array(root):
    spec = {"volumes": [{"path": "../data/ct.nrrd", "cmap": "gray"},
                        {"path": "../data/./ct.nrrd", "cmap": "magma", "transform": [[1, 0, 0, 30], [0, 1, 0, 0],
                                                                                      [0, 0, 1, 0], [0, 0, 0, 1]]}]}
    scene = Scene.from_dict(spec, base_dir=root / "scenes")
    a, b = scene.layers
    assert a.volume is b.volume
    assert np.shares_memory(a.volume.array, b.volume.array)
    assert b.bounds[0] == pytest.approx(a.bounds[0] + 30)
    assert scene.render(size=(32, 16)).premultiplied[..., 3].max() > 0.2


def test_render_of_a_scene_object_keeps_the_scenes_view(root):
    """``voxray.render(scene)`` draws the scene as ``scene.render()`` does (its size, camera and
    background), keywords given overriding them."""
    spec = base_spec()
    spec.update(camera={"azimuth": 35, "zoom": 1.4}, size=[44, 28], background=[0.1, 0.2, 0.3])
    scene = Scene.from_dict(spec, base_dir=root / "scenes")
    own = scene.render(threads=2)
    assert own.premultiplied.shape == (28, 44, 4)
    via_render = voxray.render(scene, threads=2)
    assert via_render.premultiplied.shape == own.premultiplied.shape
    np.testing.assert_array_equal(via_render.rgba, own.rgba)
    np.testing.assert_array_equal(voxray.render(scene, elevation=10, threads=2).rgba,
                                  scene.render(elevation=10, threads=2).rgba)


# --------------------------------------------------------------------------
# 2. Paths, TOML, saving
# --------------------------------------------------------------------------


def test_relative_paths_resolve_against_the_scene_files_folder(root, tmp_path, monkeypatch):
    nested = scene_file(root, base_spec(), name="deep.json", folder="scenes")
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    expected = api_render(root)
    np.testing.assert_array_equal(Scene.load(nested).render(threads=2).premultiplied, expected.premultiplied)
    # A relative path to the scene file itself works too.
    rel = os.path.relpath(nested, elsewhere)
    np.testing.assert_array_equal(voxray.load_scene(rel).render(threads=2).premultiplied, expected.premultiplied)
    # from_dict resolves against base_dir, else the working directory.
    with pytest.raises(SceneError, match=r"volumes\[0\]\.path: .*cwd.*ct\.nrrd: no such file"):
        Scene.from_dict(base_spec())
    monkeypatch.chdir(root / "scenes")
    np.testing.assert_array_equal(Scene.from_dict(base_spec()).render(threads=2).premultiplied, expected.premultiplied)
    # Absolute paths are used as given.
    spec = base_spec()
    spec["volumes"][0]["path"] = str(root / "data" / "ct.nrrd")
    spec["volumes"][1].update(path=str(root / "data" / "labels.mha"), labels=str(root / "data" / "colors.txt"))
    np.testing.assert_array_equal(Scene.from_dict(spec, base_dir=elsewhere).render(threads=2).premultiplied,
                                  expected.premultiplied)


TOML = """
overlap = "over"
size = [40, 32]

[camera]
azimuth = 25
elevation = 10
zoom = 1.2

[[volumes]]
path = "../data/ct.nrrd"
cmap = "viridis"
range = [200, 900]

[[volumes]]
path = "../data/labels.mha"
labels = "../data/colors.txt"
label_opacity = 0.4
transform = [[1, 0, 0, 2], [0, 1, 0, 0], [0, 0, 1, 1], [0, 0, 0, 1]]
"""


@pytest.mark.skipif(sys.version_info < (3, 11), reason="TOML scene files need Python 3.11 (tomllib)")
def test_a_toml_scene_is_the_same_scene_as_json(root, tmp_path):
    import tomllib

    toml_path = scene_file(root, TOML, name="scene.toml")
    json_path = scene_file(root, tomllib.loads(TOML), name="from_toml.json")
    a, b = Scene.load(toml_path).render(threads=2), Scene.load(json_path).render(threads=2)
    np.testing.assert_array_equal(a.premultiplied, b.premultiplied)
    expected = api_render(root, lambda v, r, d: (
        v[0].update(cmap="viridis", range=(200, 900)),
        v[1].update(labels=LabelTable.from_colorfile(d / "colors.txt", opacity=0.4),
                    transform=[[1, 0, 0, 2], [0, 1, 0, 0], [0, 0, 1, 1], [0, 0, 0, 1]]),
        r.update(overlap="over", azimuth=25, elevation=10, zoom=1.2)))
    np.testing.assert_array_equal(a.premultiplied, expected.premultiplied)
    out = tmp_path / "toml.png"
    result = run_cli(["render", "--scene", toml_path, "-o", out])
    assert result.exit_code == 0, result.output
    np.testing.assert_array_equal(load_png(out), a.rgba)
    bad = scene_file(root, TOML.replace('overlap = "over"', "overlap = "), name="bad.toml")
    with pytest.raises(SceneError, match=r"bad\.toml: not valid TOML"):
        Scene.load(bad)


def test_save_round_trips(root, tmp_path):
    spec = base_spec()
    spec.update(camera={"azimuth": 20, "zoom": 1.3}, overlap="over", description="two volumes")
    spec["volumes"][1]["transform"] = T
    original = Scene.load(scene_file(root, spec, name="to_save.json"))
    image = original.render(threads=2)
    # In the same folder: the file is the dict, and it loads to the same scene.
    same = root / "scenes" / "saved.json"
    original.save(same)
    assert json.loads(same.read_text()) == spec
    again = Scene.load(same)
    assert again.to_dict() == spec
    np.testing.assert_array_equal(again.render(threads=2).premultiplied, image.premultiplied)
    # Saved again from the loaded copy: the same bytes.
    again.save(root / "scenes" / "saved2.json")
    assert (root / "scenes" / "saved2.json").read_text() == same.read_text()
    # No temporary file is left behind.
    assert not list((root / "scenes").glob("*.tmp"))


def test_a_scene_saved_into_another_folder_still_finds_its_volumes(root, tmp_path):
    original = Scene.load(scene_file(root, base_spec(), name="move_me.json"))
    other = tmp_path / "elsewhere" / "deeper"
    other.mkdir(parents=True)
    original.save(other / "moved.json")
    moved = Scene.load(other / "moved.json")
    np.testing.assert_array_equal(moved.render(threads=2).premultiplied, original.render(threads=2).premultiplied)


def test_a_scene_saved_as_toml_loads_again(root, tmp_path):
    """``Scene.load`` reads ``.toml`` files as TOML; ``save`` must not write JSON under that name."""
    original = Scene.load(scene_file(root, base_spec(), name="as_toml.json"))
    target = root / "scenes" / "saved.toml"
    try:
        original.save(target)
    except SceneError as exc:  # refusing is fine, if it says why and writes nothing
        assert "json" in str(exc).lower()
        assert not target.exists()
        return
    np.testing.assert_array_equal(Scene.load(target).render(threads=2).premultiplied,
                                  original.render(threads=2).premultiplied)


def test_scenes_built_in_python_render_but_cannot_be_saved(root, tmp_path):
    vol = voxray.read(root / "data" / "ct.nrrd")
    scene = Scene([vol, Layer(vol, cmap="magma", transform=T)], overlap="over", azimuth=30, size=(32, 24))
    assert repr(scene) == "Scene(2 layers, overlap='over', size=32x24)"
    np.testing.assert_array_equal(
        scene.render(threads=2).premultiplied,
        voxray.render([vol, Layer(vol, cmap="magma", transform=T)], overlap="over", azimuth=30, size=(32, 24),
                      threads=2).premultiplied)
    with pytest.raises(SceneError, match="in-memory volumes"):
        scene.save(tmp_path / "x.json")
    assert not (tmp_path / "x.json").exists()
    with pytest.raises(SceneError, match="at least one volume"):
        Scene([])
    with pytest.raises(SceneError, match="overlap='both'"):
        Scene([vol], overlap="both")


# --------------------------------------------------------------------------
# 3. Bad input: a clear error naming the key, file or index; nothing written
# --------------------------------------------------------------------------


def _patch(fn):
    def make():
        spec = base_spec()
        fn(spec)
        return spec
    return make


def _raw(text):
    return lambda: text


GOOD_VOL = '{"path": "../data/ct.nrrd"}'

# name: (a function giving the scene dict or raw JSON text, substrings the error must contain)
BAD = {
    "unknown top key": (_patch(lambda s: s.update(sise=[4, 4])), ["sise: unknown key", "did you mean 'size'?"]),
    "unknown top key, no hint": (_patch(lambda s: s.update(zzz=1)), ["zzz: unknown key", "allowed:", "volumes"]),
    "unknown volume key": (_patch(lambda s: s["volumes"][1].update(lables="x")),
                           ["volumes[1].lables: unknown key", "did you mean 'labels'?"]),
    "unknown volume key 2": (_patch(lambda s: s["volumes"][0].update(trasnform=T)),
                             ["volumes[0].trasnform: unknown key", "did you mean 'transform'?"]),
    "unknown camera key": (_patch(lambda s: s.update(camera={"azimut": 10})),
                           ["camera.azimut: unknown key", "did you mean 'azimuth'?"]),
    "unknown mask key": (_patch(lambda s: s["volumes"][0].update(mask={"volume": 1, "hid": [1]})),
                         ["volumes[0].mask.hid: unknown key", "did you mean 'hide'?"]),
    "missing volume file": (_patch(lambda s: s["volumes"][1].update(path="../data/nope.nrrd")),
                            ["volumes[1].path", "nope.nrrd", "no such file"]),
    "missing labels file": (_patch(lambda s: s["volumes"][1].update(labels="../data/nope.txt")),
                            ["volumes[1].labels", "nope.txt", "no such file"]),
    "missing path": (_patch(lambda s: s["volumes"][0].pop("path")), ["volumes[0].path", "missing"]),
    "not an image": (_patch(lambda s: s["volumes"][0].update(path="../data/colors.txt")), ["volumes[0].path", "colors.txt"]),
    "singular transform": (_patch(lambda s: s["volumes"][1].update(transform=[[1, 0, 0, 0], [0, 0, 0, 0], [0, 0, 1, 0],
                                                                                [0, 0, 0, 1]])),
                           ["volumes[1].transform", "singular"]),
    "projective transform": (_patch(lambda s: s["volumes"][0].update(transform=[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0],
                                                                                  [0, 0.5, 0, 1]])),
                             ["volumes[0].transform", "affine", "[0.0, 0.5, 0.0, 1.0]"]),
    "3x4 transform": (_patch(lambda s: s["volumes"][0].update(transform=T[:3])), ["volumes[0].transform", "4x4"]),
    "string in transform": (_patch(lambda s: s["volumes"][0].update(transform=[[1, 0, 0, "a"], *T[1:]])),
                            ["volumes[0].transform[0][3]", "'a' must be a number"]),
    "NaN in transform": (_raw('{"volumes": [{"path": "../data/ct.nrrd", "transform": [[1, 0, 0, 0], [0, 1, 0, NaN], '
                              '[0, 0, 1, 0], [0, 0, 0, 1]]}]}'), ["volumes[0].transform[1][3]", "nan must be finite"]),
    "NaN in range": (_raw('{"volumes": [{"path": "../data/ct.nrrd", "range": [NaN, 500]}]}'),
                     ["volumes[0].range[0]", "must be finite"]),
    "Infinity in camera": (_raw('{"volumes": [' + GOOD_VOL + '], "camera": {"zoom": Infinity}}'),
                           ["camera.zoom", "must be finite"]),
    "NaN in camera": (_raw('{"volumes": [' + GOOD_VOL + '], "camera": {"azimuth": NaN}}'), ["camera.azimuth", "finite"]),
    "NaN in size": (_raw('{"volumes": [' + GOOD_VOL + '], "size": [NaN, 32]}'), ["size[0]", "finite"]),
    "NaN label opacity": (_raw('{"volumes": [{"path": "../data/labels.mha", "labels": "../data/colors.txt", '
                               '"label_opacity": NaN}]}'), ["volumes[0].label_opacity", "finite"]),
    "NaN clip plane": (_raw('{"volumes": [' + GOOD_VOL + '], "clip_planes": [[0, 0, 0, NaN, 0, 1]]}'),
                       ["clip_planes[0][3]", "finite"]),
    "NaN background": (_raw('{"volumes": [' + GOOD_VOL + '], "background": [0, NaN, 0]}'), ["background[1]", "finite"]),
    "label table of other ids": (_patch(lambda s: s["volumes"][1].update(labels="../data/wrong_colors.txt")),
                                 ["volumes[1].labels", "none of the 2 ids in wrong_colors.txt (50, 51) occur", "labels.mha",
                                  "0, 1, 2, 3"]),
    "labels on non-integer floats": (_patch(lambda s: s["volumes"][1].update(path="../data/float_values.nrrd")),
                                     ["volumes[1].labels", "float_values.nrrd", "non-integer values"]),
    "labels with a cmap": (_patch(lambda s: s["volumes"][1].update(cmap="magma")), ["volumes[1].cmap", "labels"]),
    "label opacity without labels": (_patch(lambda s: s["volumes"][0].update(label_opacity=0.5)),
                                     ["volumes[0].label_opacity", "only applies with a 'labels' table"]),
    "zero volumes": (_patch(lambda s: s.update(volumes=[])), ["volumes: is empty"]),
    "no volumes key": (_patch(lambda s: s.pop("volumes")), ["volumes: missing"]),
    "volumes not a list": (_patch(lambda s: s.update(volumes={"path": "x"})), ["volumes: must be a list"]),
    "volume not an object": (_patch(lambda s: s["volumes"].append("ct.nrrd")), ["volumes[2]: must be an object"]),
    "not an object": (_raw("[1, 2]"), ["a scene is a JSON object"]),
    "bad JSON": (_raw('{"volumes": [' + GOOD_VOL + '],}'), ["not valid JSON", "line 1"]),
    "mask of unknown name": (_patch(lambda s: s["volumes"][0].update(mask={"volume": "segg", "hide": [1]})),
                             ["volumes[0].mask.volume", "no volume is named 'segg'", "ct, seg"]),
    "mask of unknown index": (_patch(lambda s: s["volumes"][0].update(mask={"volume": 7, "hide": [1]})),
                              ["volumes[0].mask.volume", "7 is not a volume index (0..1)"]),
    "mask of itself by index": (_patch(lambda s: s["volumes"][1].update(mask={"volume": 1, "hide": [1]})),
                                ["volumes[1].mask.volume", "cannot mask itself"]),
    "mask of itself by name": (_patch(lambda s: s["volumes"][0].update(mask={"volume": "ct", "hide": [1]})),
                               ["volumes[0].mask.volume", "cannot mask itself"]),
    "mask with show and hide": (_patch(lambda s: s["volumes"][0].update(mask={"volume": 1, "hide": [1], "show": [2]})),
                                ["volumes[0].mask", "exactly one of 'show' or 'hide'"]),
    "mask of no ids": (_patch(lambda s: s["volumes"][0].update(mask={"volume": 1, "hide": []})),
                       ["volumes[0].mask.hide", "non-empty list of integer label ids"]),
    "mask of float ids": (_patch(lambda s: s["volumes"][0].update(mask={"volume": 1, "show": [1.5]})),
                          ["volumes[0].mask.show", "integer label ids"]),
    "mask not an object": (_patch(lambda s: s["volumes"][0].update(mask=1)), ["volumes[0].mask", "must be"]),
    "duplicate names": (_patch(lambda s: s["volumes"][1].update(name="ct")),
                        ["volumes[1].name", "'ct' is also the name of volumes[0]"]),
    "size of one number": (_patch(lambda s: s.update(size=[32])), ["size", "needs 2 numbers, got 1"]),
    "size of three numbers": (_patch(lambda s: s.update(size=[32, 32, 3])), ["size", "needs 2 numbers, got 3"]),
    "size zero": (_patch(lambda s: s.update(size=[0, 32])), ["size", "two positive whole numbers"]),
    "size negative": (_patch(lambda s: s.update(size=[32, -4])), ["size", "two positive whole numbers"]),
    "size fractional": (_patch(lambda s: s.update(size=[32.5, 32])), ["size", "two positive whole numbers"]),
    "size as text": (_patch(lambda s: s.update(size="64x64")), ["size", "must be a list of numbers"]),
    "size of booleans": (_patch(lambda s: s.update(size=[True, 4])), ["size[0]", "must be a number"]),
    "bad overlap": (_patch(lambda s: s.update(overlap="under")), ["overlap", "'under'", "choose 'mix' or 'over'"]),
    "overlap not text": (_patch(lambda s: s.update(overlap=1)), ["overlap", "choose 'mix' or 'over'"]),
    "bad blend": (_patch(lambda s: s["volumes"][0].update(blend="maximum")), ["volumes[0].blend", "'maximum'", "mip"]),
    "iso without values": (_patch(lambda s: s["volumes"][0].update(blend="iso")), ["volumes[0]", "iso values"]),
    "range reversed": (_patch(lambda s: s["volumes"][0].update(range=[500, 100])), ["volumes[0].range", "lo < hi"]),
    "unknown cmap": (_patch(lambda s: s["volumes"][0].update(cmap="nocmap")), ["volumes[0]", "nocmap"]),
    "opacity out of range": (_patch(lambda s: s["volumes"][0].update(opacity=1.5)), ["volumes[0].opacity", "[0, 1]"]),
    "camera not an object": (_patch(lambda s: s.update(camera=[1, 2])), ["camera", "must be an object"]),
    "camera zoom zero": (_patch(lambda s: s.update(camera={"zoom": 0})), ["camera.zoom", "> 0"]),
    "camera view_up alone": (_patch(lambda s: s.update(camera={"view_up": [0, 0, 1]})),
                             ["camera.view_up", "position and focal_point"]),
    "camera position alone": (_patch(lambda s: s.update(camera={"position": [0, 0, 100]})),
                              ["camera", "both position and focal_point"]),
    "zero clip normal": (_patch(lambda s: s["volumes"][0].update(clip_planes=[[0, 0, 0, 0, 0, 0]])),
                         ["volumes[0].clip_planes[0]", "zero normal"]),
    "reversed world crop": (_patch(lambda s: s.update(crop=[10, 0, 0, 10, 0, 10])), ["crop", "min <= max"]),
    "bad crop": (_patch(lambda s: s["volumes"][0].update(crop=[[0, 5], [0, 5]])), ["volumes[0].crop", "needs 6 numbers"]),
    "visible not bool": (_patch(lambda s: s["volumes"][0].update(visible="no")), ["volumes[0].visible", "true or false"]),
    "description not text": (_patch(lambda s: s.update(description=3)), ["description", "string"]),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_scene_files_are_clear_errors_and_the_cli_writes_nothing(root, tmp_path, case):
    make, needles = BAD[case]
    spec = make()
    path = scene_file(root, spec, name=f"bad_{case.replace(' ', '_')}.json")
    with pytest.raises(SceneError) as err:
        Scene.load(path)
    message = str(err.value)
    assert message.startswith(f"{path}: "), message  # the file
    for needle in needles:
        assert needle in message, f"{needle!r} not in {message!r}"
    if not isinstance(spec, str):  # from_dict gives the same error, naming its source
        with pytest.raises(SceneError) as err2:
            Scene.from_dict(spec, base_dir=path.parent, source="my-scene")
        assert str(err2.value) == message.replace(str(path), "my-scene", 1)
    out = tmp_path / "out" / "x.png"
    result = run_cli(["render", "--scene", path, "-o", out])
    assert result.exit_code == 2, result.output
    assert result.output.startswith("error: ") and needles[0] in result.output, result.output
    assert not out.exists() and not out.parent.exists()


def test_a_missing_scene_file_is_named(tmp_path):
    missing = tmp_path / "nope.json"
    with pytest.raises(SceneError, match=r"nope\.json: no such scene file"):
        Scene.load(missing)
    out = tmp_path / "x.png"
    result = run_cli(["render", "--scene", missing, "-o", out])
    assert result.exit_code == 2 and "nope.json: no such scene file" in result.output
    assert not out.exists()
    result = run_cli(["render", tmp_path / "vol.nrrd", "--scene", missing, "-o", out])
    assert result.exit_code == 2 and "not both" in result.output
    assert not out.exists()


def test_mixing_composite_and_mip_volumes_names_the_volume_and_writes_nothing(root, tmp_path):
    spec = base_spec()
    spec["volumes"][1]["blend"] = "mip"
    path = scene_file(root, spec, name="mixed_blend.json")
    scene = Scene.load(path)
    with pytest.raises(VoxrayError) as err:
        scene.render(size=(16, 16))
    message = str(err.value)
    assert ("volumes[1]" in message or "layers[1]" in message) and '"mip"' in message and "composite" in message, message
    out = tmp_path / "mixed.png"
    result = run_cli(["render", "--scene", path, "-o", out])
    assert result.exit_code == 2 and "mip" in result.output, result.output
    assert not out.exists()


def test_errors_do_not_depend_on_dict_identity(root):
    """from_dict neither changes the caller's dict nor keeps a reference to it."""
    spec = base_spec()
    spec["camera"] = {"azimuth": 10}
    before = copy.deepcopy(spec)
    scene = Scene.from_dict(spec, base_dir=root / "scenes")
    assert spec == before
    spec["volumes"][0]["cmap"] = "magma"
    assert scene.to_dict() == before
