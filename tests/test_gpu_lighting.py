"""``lighting="shadows"`` and ``"ao"`` on the GPU ray caster from Python (Mesa's software Vulkan
here, as in CI): the same image as the CPU engine within the lighting parity bound, ``auto``
drawing them on the GPU as it draws the headlight (pointed at lavapipe, since on its own it never
takes a software adapter), and what the GPU still refuses: a shadow rig beyond its 8 lights, drawn
by the CPU with one warning under ``auto`` and an error naming ``lights`` under ``"gpu"``. The
GPU crate's tests (crates/voxray-gpu/tests/it/lighting.rs) check scenes, label fields and the
closed form of a sphere's shadow."""

import warnings

import numpy as np
import pytest

import voxray
from voxray import Light, OpacityTF, _engine
from voxray.errors import VoxrayError
from voxray.lighting import AmbientOcclusion, Shadows
from voxray.render import gpu_adapters

ADAPTERS, _ = gpu_adapters()
pytestmark = pytest.mark.skipif(not any(a["software"] for a in ADAPTERS),
                                reason="no software GPU adapter (install mesa-vulkan-drivers for lavapipe)")

N = 24
# Set on lavapipe: the GPU marches the lighting rays in f32, the CPU in f64.
MEAN_BOUND, MAX_BOUND = 1 / 255, 8 / 255


def ball() -> voxray.Volume:
    """A soft ball, uint16 (the GPU crate's tests compile the same lit pipeline, which Mesa's shader
    cache then keeps)."""
    z, y, x = np.mgrid[:N, :N, :N].astype(np.float32)
    c = (N - 1) / 2
    r = np.sqrt((x - c) ** 2 + (y - c) ** 2 + (z - c) ** 2)
    return voxray.Volume(np.rint(1000 * np.clip(8.5 - r, 0, 1)).astype(np.uint16))


def draw(backend: str, **kw) -> voxray.Image:
    cam = voxray.Camera.looking_at(ball().bounds, azimuth=30, elevation=20)
    return voxray.render(ball(), cmap="viridis", opacity=OpacityTF([(0.0, 0.0), (1000.0, 0.3)]), range=(0, 1000),
                         camera=cam, size=(24, 24), backend=backend, **kw)


SIDE = Light.directional((1.0, 0.3, -0.2))


@pytest.mark.parametrize("lighting,lights", [
    (Shadows(), [SIDE]),
    (Shadows(step_factor=1, ambient=False), [SIDE, Light.point((-20.0, 30.0, 12.0), color=(1.0, 0.7, 0.5))]),
    (AmbientOcclusion(), None),
], ids=["shadows", "shadows-point", "ao"])
def test_gpu_matches_cpu(lighting, lights):
    cpu = draw("cpu", lighting=lighting, lights=lights)
    gpu = draw("gpu-software", lighting=lighting, lights=lights)
    assert gpu.backend.startswith("gpu: ") and cpu.backend == "cpu"
    a, b = (np.asarray(i.premultiplied, np.float64) for i in (cpu, gpu))
    assert a[..., 3].max() > 0.5
    d = np.abs(a - b).reshape(-1, 4)
    assert (d.mean(axis=0) <= MEAN_BOUND).all() and (d.max(axis=0) <= MAX_BOUND).all(), (d.mean(0) * 255, d.max(0) * 255)
    # The lighting changes the picture (the GPU did not draw the headlight instead).
    head = np.asarray(draw("gpu-software").premultiplied, np.float64)
    assert np.abs(head - b).max() > 0.05


def test_auto_draws_shadows_on_the_gpu_and_more_lights_than_it_holds_on_the_cpu(monkeypatch):
    monkeypatch.setitem(_engine._ENGINES, "auto", ("gpu-software", "cpu"))
    monkeypatch.setattr(_engine, "_WARNED", set())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert draw("auto", lighting="shadows", lights=[SIDE]).backend.startswith("gpu: ")
        assert draw("auto", lighting="ao").backend.startswith("gpu: ")
    nine = [Light.directional((1.0, 0.1 * n, -0.2), intensity=0.1) for n in range(9)]
    with pytest.warns(voxray.VoxrayWarning, match="at most 8"):
        img = draw("auto", lighting="shadows", lights=nine)
    assert img.backend == "cpu"
    with pytest.raises(VoxrayError, match="lights"):
        draw("gpu-software", lighting="shadows", lights=nine)
