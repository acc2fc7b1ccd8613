"""Presets (Slicer's numbers), ParaView colour-map JSON, VTK transfer-function conversion, the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import voxray
from voxray import ColorTF, OpacityTF, VoxrayError
from voxray.cli import app
from voxray.presets import PRESETS, parse_slicer_points, preset

CT_AVM = Path(__file__).resolve().parents[1] / "examples" / "data" / "CT_AVM.nii.gz"
REQUIRED = ["ct-bone", "ct-soft-tissue", "ct-lung", "ct-angio", "mr-default", "mr-angio", "mip-gray"]
VIEW = dict(size=(128, 128), elevation=-90, roll=180)  # the CT angiogram seen from above


@pytest.fixture(scope="module")
def ct():
    return voxray.read(CT_AVM)  # float32 0..563 (stored uint8 with scl_slope 2.2; not HU)


# --------------------------------------------------------------------------
# the presets and their numbers
# --------------------------------------------------------------------------


def test_required_presets_exist_with_a_source():
    for name in REQUIRED:
        p = PRESETS[name]
        assert p.name == name and p.description and p.source
    for p in PRESETS.values():
        if "slicer_name" in p.extra:
            assert "presets.xml" in p.source and p.extra["slicer_name"] in p.source


def test_ct_bone_is_slicers_ct_bone():
    # presets.xml, VolumeProperty name="CT-Bone"
    p = preset("ct-bone")
    assert [pt[:2] for pt in p.opacity.points] == [(-3024, 0), (-16.4458, 0), (641.385, 0.715686), (3071, 0.705882)]
    assert [pt[:4] for pt in p.color.points] == [(-3024, 0, 0, 0), (-16.4458, 0.729412, 0.254902, 0.301961),
                                                 (641.385, 0.905882, 0.815686, 0.552941), (3071, 1, 1, 1)]
    assert all(pt[-2:] == (0.5, 0.0) for pt in p.color.points + p.opacity.points)  # Slicer stores no midpoints
    assert (p.shade, p.ambient, p.diffuse, p.specular, p.specular_power) == (True, 0.1, 0.9, 0.2, 10.0)
    assert [pt[:2] for pt in p.gradient_opacity.points] == [(0, 1), (255, 1)]
    assert p.render_kwargs()["gradient_opacity"] is None  # 1 everywhere: no effect
    assert p.blend == "composite" and p.units == "HU"


def test_other_slicer_values():
    lung = preset("ct-lung")  # CT-Lung: a 0.15 plateau from -599 to -400 HU
    assert [pt[:2] for pt in lung.opacity.points] == [(-1000, 0), (-600, 0), (-599, 0.15), (-400, 0.15), (-399, 0),
                                                      (2952, 0)]
    assert preset("ct-angio").extra["slicer_name"] == "CT-AAA"
    assert preset("ct-angio").opacity.points[2][:2] == (166.222, 0.686275)
    soft = preset("ct-soft-tissue")
    assert soft.shade is False and soft.opacity.points[2][:2] == (-160, 1)
    mr = preset("mr-default")
    assert mr.units == "arbitrary" and mr.value_range == (0, 1024)
    assert mr.color.points[3][:4] == (120, 0.780392, 0.607843, 0.380392)
    assert preset("mr-angio").opacity.points[-1][:2] == (3661, 0.741071)
    t2 = preset("mr-t2-brain")
    assert (t2.ambient, t2.diffuse, t2.specular, t2.specular_power) == (0.3, 0.6, 0.5, 40.0)
    assert preset("ct-mip").blend == "mip" and preset("mip-gray").blend == "mip"


def test_parse_slicer_points():
    assert parse_slicer_points("4 0 1 255 1", 2) == [(0, 1), (255, 1)]
    assert parse_slicer_points("8 0 0 0 0 1 1 1 1", 4) == [(0, 0, 0, 0), (1, 1, 1, 1)]
    with pytest.raises(VoxrayError, match="the count 6 says 6 numbers follow, but 4 do"):
        parse_slicer_points("6 0 1 255 1", 2)
    with pytest.raises(VoxrayError, match="6 numbers do not make points of 4"):
        parse_slicer_points("6 0 1 2 3 4 5", 4)
    with pytest.raises(VoxrayError, match="not a list of numbers"):
        parse_slicer_points("4 0 one 255 1", 2)


def test_unknown_preset_lists_the_valid_names():
    with pytest.raises(VoxrayError) as info:
        preset("ct-bnoe")
    message = str(info.value)
    assert "unknown preset 'ct-bnoe'" in message and "did you mean ct-bone" in message
    assert message.endswith("valid presets: " + ", ".join(PRESETS))
    assert preset("CT-Bone") is preset("ct_bone") is PRESETS["ct-bone"]  # Slicer's names work too


def test_shift_and_scale():
    mr = preset("mr-default")
    shifted = mr.shifted(100)
    assert [pt[0] for pt in shifted.opacity.points] == [100, 120, 140, 220, 320, 1124]
    scaled = mr.scaled_to((0, 256))  # [0, 1024] -> [0, 256]: x / 4
    assert [pt[0] for pt in scaled.opacity.points] == [0, 5, 10, 30, 55, 256]
    assert [pt[1] for pt in scaled.opacity.points] == [pt[1] for pt in mr.opacity.points]
    assert scaled.gradient_opacity.points[1][0] == 255 / 4  # a gradient scales with the values
    gray = preset("mip-gray").scaled_to((-5, 5))
    assert gray.color.points[0][:4] == (-5, 0, 0, 0) and gray.color.points[1][:4] == (5, 1, 1, 1)
    with pytest.raises(VoxrayError, match="defined on \\[0, 1\\]; pass range="):
        preset("mip-gray").render_kwargs()
    with pytest.raises(VoxrayError, match="lo < hi"):
        mr.scaled_to((5, 5))


def test_render_kwargs_are_voxray_render_arguments():
    kw = preset("ct-angio").render_kwargs()
    assert set(kw) == {"color", "opacity", "gradient_opacity", "shade", "ambient", "diffuse", "specular",
                       "specular_power", "blend"}
    assert kw["color"] is PRESETS["ct-angio"].color and kw["shade"] is True and kw["diffuse"] == 0.9


# --------------------------------------------------------------------------
# rendering the CT angiogram
# --------------------------------------------------------------------------


def luminance(img) -> np.ndarray:
    return np.asarray(img)[..., :3].astype(float).mean(axis=-1)


def test_ct_angio_preset_shows_the_vessels(ct):
    img = voxray.render(ct, **preset("ct-angio").render_kwargs(), **VIEW)
    lum = luminance(img)
    assert (lum > 200).sum() > 60  # bright, shaded vessels (contrast 166+ in the data's units)
    assert lum[:8, :8].max() == 0 and lum[-8:, -8:].max() == 0  # air (0) transparent: black corners
    # the same transfer function without its opacity above 166 draws nothing bright
    faint = OpacityTF([(p[0], min(p[1], 0.01)) for p in preset("ct-angio").opacity.points])
    kw = dict(preset("ct-angio").render_kwargs(), opacity=faint)
    assert (luminance(voxray.render(ct, **kw, **VIEW)) > 200).sum() == 0


def test_ct_bone_and_mip_render(ct):
    bone = luminance(voxray.render(ct, **preset("ct-bone").render_kwargs(), **VIEW))
    assert bone.max() > 60 and (bone > 20).sum() > 500  # not empty (CT_AVM is not in HU: air is 0)
    mip = luminance(voxray.render(ct, **preset("mip-gray").render_kwargs(range=ct.range), **VIEW))
    assert mip.max() >= 250 and (mip > 200).sum() > 100
    # mip-gray is render(cmap="gray", blend="mip") scaled to the data range
    ref = luminance(voxray.render(ct, cmap="gray", range=ct.range, blend="mip", **VIEW))
    assert np.abs(mip - ref).max() <= 1


# --------------------------------------------------------------------------
# the CLI
# --------------------------------------------------------------------------


def test_cli_presets_lists_names_descriptions_sources():
    result = CliRunner().invoke(app, ["presets"])
    assert result.exit_code == 0, result.output
    for p in PRESETS.values():
        assert f"\n{p.name}\n    {p.description}\n" in "\n" + result.output
        assert p.source in result.output
    assert 'VolumeProperty name="CT-AAA"' in result.output


def test_cli_render_preset_equals_the_api(ct, tmp_path):
    out = tmp_path / "angio.png"
    args = ["render", str(CT_AVM), "-o", str(out), "--size", "128x128", "--elevation", "-90", "--roll", "180"]
    result = CliRunner().invoke(app, args + ["--preset", "ct-angio"])
    assert result.exit_code == 0, result.output
    from PIL import Image as PILImage

    with PILImage.open(out) as im:
        cli_img = np.asarray(im).copy()
    api_img = np.asarray(voxray.render(ct, **preset("ct-angio").render_kwargs(), **VIEW))
    assert np.array_equal(cli_img, api_img)
    # --range rescales the preset; --no-shade overrides the preset's shading
    out2 = tmp_path / "mr.png"
    result = CliRunner().invoke(app, args[:3] + [str(out2)] + args[4:] + ["--preset", "mr-default", "--range", "0",
                                                                         "563", "--no-shade"])
    assert result.exit_code == 0, result.output
    with PILImage.open(out2) as im:
        cli2 = np.asarray(im).copy()
    kw = dict(preset("mr-default").render_kwargs(range=(0, 563)), shade=False)
    assert np.array_equal(cli2, np.asarray(voxray.render(ct, **kw, **VIEW)))
    assert not np.array_equal(cli2, np.asarray(voxray.render(ct, **preset("mr-default").render_kwargs(), **VIEW)))


def test_cli_bad_preset_and_conflicts(tmp_path, shared_data):
    out = tmp_path / "x.png"
    result = CliRunner().invoke(app, ["render", str(CT_AVM), "-o", str(out), "--preset", "bone"])
    assert result.exit_code == 2
    assert "unknown preset 'bone'" in result.output and "valid presets: ct-bone, ct-soft-tissue" in result.output
    colors = shared_data / "vtk-frogtissue-labels" / "colorfile.txt"
    result = CliRunner().invoke(app, ["render", str(CT_AVM), "-o", str(out), "--preset", "ct-bone",
                                      "--labels", str(colors)])
    assert result.exit_code == 2 and "not both" in result.output
    result = CliRunner().invoke(app, ["render", str(CT_AVM), "-o", str(out), "--preset", "ct-bone", "--opacity", "0.5"])
    assert result.exit_code == 2 and "--opacity" in result.output
    assert not out.exists()


# --------------------------------------------------------------------------
# ParaView colour-map JSON
# --------------------------------------------------------------------------


def test_paraview_round_trip(tmp_path):
    color = ColorTF([(-100, 0, 0, 0), (0, 0.9, 0.2, 0.1), (250.5, 1, 1, 0.5)])
    opacity = OpacityTF([(-100, 0.0), (0, 0.2, 0.3, 0.6), (250.5, 0.9)])
    path = tmp_path / "map.json"
    color.to_paraview_json(path, name="test map", opacity=opacity)
    data = json.loads(path.read_text())
    assert data == [{"Name": "test map", "ColorSpace": "RGB",
                     "RGBPoints": [-100, 0, 0, 0, 0, 0.9, 0.2, 0.1, 250.5, 1, 1, 0.5],
                     "Points": [-100, 0, 0.5, 0, 0, 0.2, 0.3, 0.6, 250.5, 0.9, 0.5, 0]}]
    assert ColorTF.from_paraview_json(path).points == color.points
    assert OpacityTF.from_paraview_json(path).points == opacity.points
    assert [p.name for p in tmp_path.iterdir()] == ["map.json"]  # no temporary left


def test_paraview_rescale_and_select(tmp_path):
    # The layout ParaView exports (a list of presets), two of them
    presets = [{"ColorSpace": "RGB", "Name": "Grayscale", "NanColor": [1, 0, 0],
                "RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1]},
               {"ColorSpace": "RGB", "Name": "Warm", "RGBPoints": [-1, 0.2, 0, 0, 0, 0.8, 0.3, 0, 1, 1, 1, 0.6],
                "Points": [-1, 0, 0.5, 0, 1, 1, 0.5, 0]}]
    path = tmp_path / "two.json"
    path.write_text(json.dumps(presets))
    warm = ColorTF.from_paraview_json(path, name="Warm", range=(0, 500))  # ParaView's rescale to data
    assert [p[:4] for p in warm.points] == [(0, 0.2, 0, 0), (250, 0.8, 0.3, 0), (500, 1, 1, 0.6)]
    assert OpacityTF.from_paraview_json(path, name="warm", range=(0, 500)).points[1] == (500, 1, 0.5, 0)
    with pytest.raises(VoxrayError, match=r"two\.json: 2 presets; pass name= one of Grayscale, Warm"):
        ColorTF.from_paraview_json(path)
    with pytest.raises(VoxrayError, match=r"no preset named 'Warn' \(did you mean 'Warm'\?\)"):
        ColorTF.from_paraview_json(path, name="Warn")
    with pytest.raises(VoxrayError, match=r"preset 'Grayscale' has no opacity Points"):
        OpacityTF.from_paraview_json(path, name="Grayscale")


def test_paraview_non_rgb_color_space_is_evaluated_by_vtk():
    vtk = pytest.importorskip("vtkmodules.vtkRenderingCore")
    # ParaView's "Cool to Warm" (Diverging) end and middle points
    cool_warm = {"Name": "Cool to Warm", "ColorSpace": "Diverging",
                 "RGBPoints": [0, 0.231373, 0.298039, 0.752941, 0.5, 0.865003, 0.865003, 0.865003,
                               1, 0.705882, 0.0156863, 0.14902]}
    c = ColorTF.from_paraview_json(cool_warm, n=101)
    ref = vtk.vtkColorTransferFunction()
    ref.SetColorSpaceToDiverging()
    for x, r, g, b in np.reshape(cool_warm["RGBPoints"], (-1, 4)):
        ref.AddRGBPoint(x, r, g, b)
    xs = np.linspace(0, 1, 101)
    assert np.abs(c(xs) - [ref.GetColor(x) for x in xs]).max() < 1e-12  # at the samples: VTK's values
    mid = np.linspace(0.003, 0.997, 333)
    assert np.abs(c(mid) - [ref.GetColor(x) for x in mid]).max() < 0.01  # between them: close
    # it is not RGB interpolation
    rgb = ColorTF(np.reshape(cool_warm["RGBPoints"], (-1, 4)).tolist())
    assert np.abs(rgb(xs) - c(xs)).max() > 0.05


def test_paraview_bad_input(tmp_path):
    with pytest.raises(VoxrayError, match="RGBPoints has 6 numbers; it needs groups of 4"):
        ColorTF.from_paraview_json({"Name": "x", "RGBPoints": [0, 0, 0, 0, 1, 1]})
    with pytest.raises(VoxrayError, match="categorical map \\(IndexedColors"):
        ColorTF.from_paraview_json({"Name": "labels", "IndexedColors": [1, 0, 0, 0, 1, 0]})
    with pytest.raises(VoxrayError, match="unknown ColorSpace 'CMYK'"):
        ColorTF.from_paraview_json({"Name": "x", "ColorSpace": "CMYK", "RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1]})
    with pytest.raises(VoxrayError, match="values must lie in \\[0, 1\\]"):
        ColorTF.from_paraview_json({"Name": "x", "RGBPoints": [0, 0, 0, 0, 1, 255, 255, 255]})
    bad = tmp_path / "bad.json"
    bad.write_text('[{"Name": "x",\n "RGBPoints": [0, 0, 0, 0,]}]')
    with pytest.raises(VoxrayError, match=r"bad\.json: not valid JSON \(line 2, column"):
        ColorTF.from_paraview_json(bad)
    with pytest.raises(VoxrayError, match="non-empty string"):
        ColorTF([(0, 0, 0, 0)]).to_paraview_json(tmp_path / "out.json", name="")
    assert not (tmp_path / "out.json").exists()


def test_paraview_export_of_midpoints_samples_the_curve(tmp_path):
    color = ColorTF([(0, 0, 0, 0, 0.2, 0.7), (10, 1, 0.5, 0.25)])
    path = tmp_path / "curve.json"
    color.to_paraview_json(path, name="curve")
    back = ColorTF.from_paraview_json(path)
    assert len(back.points) > 200  # RGBPoints cannot hold midpoint/sharpness: written as samples
    xs = np.linspace(0, 10, 1001)
    assert np.abs(back(xs) - color(xs)).max() < 0.03


# --------------------------------------------------------------------------
# VTK transfer functions
# --------------------------------------------------------------------------


def random_vtk_functions(seed: int):
    vtk_core = pytest.importorskip("vtkmodules.vtkRenderingCore")
    vtk_data = pytest.importorskip("vtkmodules.vtkCommonDataModel")
    rng = np.random.default_rng(seed)
    ctf, pwf = vtk_core.vtkColorTransferFunction(), vtk_data.vtkPiecewiseFunction()
    xs = np.unique(rng.uniform(-1000, 3000, int(rng.integers(2, 9))))
    for x in xs:
        mid = float(rng.choice([0.5, rng.uniform(0, 1), 1e-6, 1 - 1e-6]))
        sharp = float(rng.choice([0.0, 1.0, rng.uniform(0, 1), 0.005, 0.995]))
        ctf.AddRGBPoint(x, *rng.random(3), mid, sharp)
        # Opacity sharpness stops at 0.99: above it VTK 9.7's vtkPiecewiseFunction::GetTable sets the
        # step value and then falls through into the Hermite curve (no `continue`), while its colour
        # function and voxray's core draw the documented step.
        pwf.AddPoint(x, rng.random(), mid, min(sharp, 0.99))
    return ctf, pwf, xs


@pytest.mark.parametrize("seed", range(12))
def test_from_vtk_agrees_with_vtk_evaluation(seed):
    ctf, pwf, xs = random_vtk_functions(seed)
    color, opacity = ColorTF.from_vtk(ctf), OpacityTF.from_vtk(pwf)
    assert len(color.points) == ctf.GetSize() and len(opacity.points) == pwf.GetSize()
    q = np.concatenate([np.random.default_rng(seed).uniform(-1500, 3500, 3000), xs])
    assert np.abs(color(q) - np.array([ctf.GetColor(x) for x in q])).max() < 1e-9
    assert np.abs(opacity(q) - np.array([pwf.GetValue(x) for x in q])).max() < 1e-9


@pytest.mark.parametrize("seed", range(4))
def test_to_vtk_keeps_every_node(seed):
    ctf, pwf, _ = random_vtk_functions(100 + seed)
    color, opacity = ColorTF.from_vtk(ctf), OpacityTF.from_vtk(pwf)
    c2, p2 = color.to_vtk(), opacity.to_vtk()
    for i in range(ctf.GetSize()):
        a, b = [0.0] * 6, [0.0] * 6
        ctf.GetNodeValue(i, a)
        c2.GetNodeValue(i, b)
        assert a == b
    for i in range(pwf.GetSize()):
        a, b = [0.0] * 4, [0.0] * 4
        pwf.GetNodeValue(i, a)
        p2.GetNodeValue(i, b)
        assert a == b
    q = np.linspace(-1500, 3500, 777)
    assert np.abs(np.array([c2.GetColor(x) for x in q]) - color(q)).max() < 1e-9


def test_from_vtk_other_color_spaces_and_bad_input():
    vtk_core = pytest.importorskip("vtkmodules.vtkRenderingCore")
    hsv = vtk_core.vtkColorTransferFunction()
    hsv.SetColorSpaceToHSV()
    hsv.HSVWrapOff()
    hsv.AddRGBPoint(0, 1, 0, 0)
    hsv.AddRGBPoint(100, 0, 0, 1)
    c = ColorTF.from_vtk(hsv, n=201)
    q = np.linspace(0, 100, 1001)
    assert np.abs(c(q) - [hsv.GetColor(x) for x in q]).max() < 0.02
    assert c(50.0)[1] > 0.9  # red to blue through green (hue 0 to 2/3), not through purple as in RGB
    off = vtk_core.vtkColorTransferFunction()
    off.AddRGBPoint(0, 1, 1, 1)
    off.ClampingOff()
    with pytest.raises(VoxrayError, match="clamping off"):
        ColorTF.from_vtk(off)
    with pytest.raises(VoxrayError, match="has no points"):
        ColorTF.from_vtk(vtk_core.vtkColorTransferFunction())
    with pytest.raises(VoxrayError, match="expected a vtkPiecewiseFunction"):
        OpacityTF.from_vtk(hsv)


def test_call_evaluates_midpoint_and_sharpness():
    # a step at the midpoint (sharpness 1), and a moved half-way point (midpoint 0.25)
    step = ColorTF([(0, 0, 0, 0, 0.3, 1.0), (10, 1, 1, 1)])
    assert step(2.9).tolist() == [0, 0, 0] and step(3.1).tolist() == [1, 1, 1]
    moved = OpacityTF([(0, 0.0, 0.25, 0.0), (100, 1.0)])
    assert moved(25.0) == pytest.approx(0.5) and moved(62.5) == pytest.approx(0.75)
    assert moved(np.array([[-5.0, 200.0]])).tolist() == [[0.0, 1.0]]
