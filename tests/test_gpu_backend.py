"""The GPU backend from Python and the CLI: the same image as the CPU engine (on Mesa's software
Vulkan here, as in CI), and the automatic choice that never takes a software adapter."""

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import voxray
from voxray.cli import app
from voxray.render import gpu_adapters

ADAPTERS, AUTO = gpu_adapters()
needs_gpu = pytest.mark.skipif(not ADAPTERS, reason="no GPU adapter at all (install mesa-vulkan-drivers for lavapipe)")


def blob(n=40):
    c = np.arange(n, dtype=np.float32) - (n - 1) / 2
    z, y, x = np.meshgrid(c, c * 1.1, c * 0.9, indexing="ij")
    return voxray.Volume(1000 * np.exp(-(x * x + y * y + z * z) / (2 * (n / 5) ** 2)).astype(np.float32),
                         spacing=(1.0, 0.8, 1.2))


def parity(a, b):
    d = np.abs(a.premultiplied.astype(np.float64) - b.premultiplied.astype(np.float64))
    return d.mean(), np.percentile(d, 99)


def test_auto_never_takes_a_software_adapter():
    assert AUTO is None or not ADAPTERS[AUTO]["software"]
    img = voxray.render(blob(16), size=(8, 8))
    assert img.backend == ("cpu" if AUTO is None else f"gpu: {ADAPTERS[AUTO]['name']}")
    assert voxray.render(blob(16), size=(8, 8), backend="cpu").backend == "cpu"


@needs_gpu
@pytest.mark.parametrize("case", ["composite-shaded", "classify-first", "mip", "minip", "average", "iso", "clipped"])
def test_gpu_matches_cpu(case):
    vol = blob()
    kw = dict(size=(64, 56), azimuth=30, elevation=20, cmap="viridis", range=(0, 1000))
    kw.update({
        "composite-shaded": dict(opacity=voxray.OpacityTF.ramp(100, 1000, hi_opacity=0.4), shade=True),
        "classify-first": dict(opacity=voxray.OpacityTF.ramp(100, 1000, hi_opacity=0.4), classify_first=True),
        "mip": dict(blend="mip"),
        "minip": dict(blend="minip", crop=((3, 30), (2, 35), (4, 36))),
        "average": dict(blend="average"),
        "iso": dict(blend="iso", iso=[300, 700], shade=True),
        "clipped": dict(opacity=voxray.OpacityTF.ramp(100, 1000, hi_opacity=0.4), clip_planes=[((19, 15, 23), (1, 0.3, 0))]),
    }[case])
    cpu = voxray.render(vol, backend="cpu", **kw)
    gpu = voxray.render(vol, backend="gpu", **kw)
    assert gpu.backend.startswith("gpu: ")
    assert cpu.premultiplied[..., 3].max() > 0.1
    mean, p99 = parity(cpu, gpu)
    assert mean <= 1 / 255 and p99 <= 4 / 255, (case, mean * 255, p99 * 255)


@needs_gpu
def test_gpu_matches_cpu_on_a_label_field_and_a_scene(shared_data):
    frog = voxray.read(shared_data / "vtk-frogtissue-labels" / "frogtissue.mhd")
    table = voxray.LabelTable.from_colorfile(shared_data / "vtk-frogtissue-labels" / "colorfile.txt", opacity=0.3)
    kw = dict(labels=table, size=(64, 64), azimuth=40, elevation=-50, shade=True)
    mean, p99 = parity(voxray.render(frog, backend="cpu", **kw), voxray.render(frog, backend="gpu", **kw))
    assert mean <= 1 / 255 and p99 <= 4 / 255, (mean * 255, p99 * 255)
    vol = blob()
    shift = [[1, 0, 0, 15], [0, 1, 0, 5], [0, 0, 1, 0], [0, 0, 0, 1]]
    layers = [voxray.Layer(vol, cmap="gray", opacity=voxray.OpacityTF.ramp(100, 1000, hi_opacity=0.3)),
              voxray.Layer(vol, cmap="magma", opacity=voxray.OpacityTF.ramp(100, 1000, hi_opacity=0.3), transform=shift,
                           shade=True)]
    for overlap in ("mix", "over"):
        a = voxray.render(layers, overlap=overlap, size=(64, 48), backend="cpu")
        b = voxray.render(layers, overlap=overlap, size=(64, 48), backend="gpu")
        mean, p99 = parity(a, b)
        assert mean <= 1 / 255 and p99 <= 4 / 255, (overlap, mean * 255, p99 * 255)


@needs_gpu
def test_cli_backends_give_nearly_the_same_png(tmp_path, shared_data):
    from PIL import Image

    src = shared_data / "vtk-headmr" / "HeadMRVolume.mhd"
    outs = {}
    for backend in ("cpu", "gpu"):
        out = tmp_path / f"{backend}.png"
        res = CliRunner().invoke(app, ["render", str(src), "-o", str(out), "--size", "64x64", "--azimuth", "30",
                                       "--shade", "--opacity", "0.3", "--backend", backend])
        assert res.exit_code == 0, res.output
        outs[backend] = np.asarray(Image.open(out)).astype(np.float64)
    d = np.abs(outs["cpu"] - outs["gpu"])
    assert d.mean() <= 1.0 and np.percentile(d, 99) <= 4.0, (d.mean(), np.percentile(d, 99))


def test_info_gpu_lists_the_adapters_and_the_choice():
    res = CliRunner().invoke(app, ["info", "--gpu"])
    assert res.exit_code == 0, res.output
    assert "--backend auto uses:" in res.output
    for a in ADAPTERS:
        assert a["name"] in res.output
    if AUTO is None:
        assert "the CPU engine" in res.output


def test_bad_backend_is_a_clear_error():
    with pytest.raises(voxray.VoxrayError, match="backend.*auto"):
        voxray.render(blob(8), size=(8, 8), backend="cuda")
    with pytest.raises(voxray.SceneError, match="backend"):
        voxray.Scene.from_dict({"volumes": [{"path": "CT_AVM.nii.gz"}], "backend": "cuda"},
                               base_dir=Path(__file__).resolve().parents[1] / "examples" / "data")


def test_each_engine_is_one_primitive_and_a_missing_adapter_its_own_error():
    """The bindings render with the engine asked for and nothing else: an engine whose adapter
    is missing raises ``NoAdapterError`` (the fallback of ``backend="auto"`` is Python's)."""
    vol = blob(8)
    layer = voxray._core.Layer(vol._vol, color=[[0, 0, 0, 0, 0.5, 0], [1000, 1, 1, 1, 0.5, 0]],
                               opacity=[[0, 0, 0.5, 0], [1000, 1, 0.5, 0]])
    cam = voxray.Camera.looking_at(vol.bounds)
    rgba, used = voxray._core.render_scene([layer], width=6, height=5, camera=cam, engine="cpu")
    assert used == "cpu" and rgba.shape == (5, 6, 4) and rgba[..., 3].max() > 0
    assert issubclass(voxray._core.NoAdapterError, RuntimeError)
    with pytest.raises(voxray.VoxrayError, match="engine.*gpu-hardware"):
        voxray._core.render_scene([layer], width=6, height=5, camera=cam, engine="auto")
    hardware = any(not a["software"] for a in ADAPTERS)
    software = any(a["software"] for a in ADAPTERS)
    for engine, present in (("gpu-hardware", hardware), ("gpu-software", software), ("gpu", hardware or software)):
        if present:
            assert voxray._core.render_scene([layer], width=6, height=5, camera=cam, engine=engine)[1].startswith("gpu: ")
        else:
            with pytest.raises(voxray._core.NoAdapterError, match="needs"):
                voxray._core.render_scene([layer], width=6, height=5, camera=cam, engine=engine)
    # "auto" asks for a hardware GPU and falls back to the CPU engine without one.
    assert voxray.render(vol, size=(6, 5), camera=cam).backend == ("cpu" if not hardware else f"gpu: {ADAPTERS[AUTO]['name']}")
