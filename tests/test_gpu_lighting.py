"""``lighting="shadows"`` and ``"ao"`` from Python stay on the CPU engine for now: the GPU crate
has the lighting rays (crates/voxray-gpu/tests/it/lighting.rs holds them to the CPU on small
scenes), but on the CT its shadowed frames lose view-ray opacity on lavapipe (bench/RESULTS.md,
Session 18), so the bindings do not hand them to a GPU engine yet: ``auto`` draws them on the CPU
without a warning, and a GPU engine named raises an error naming ``lighting``."""

import warnings

import numpy as np
import pytest

import voxray
from voxray import Light, OpacityTF
from voxray.errors import VoxrayError
from voxray.render import gpu_adapters

ADAPTERS, _ = gpu_adapters()


def draw(backend: str, **kw) -> voxray.Image:
    z, y, x = np.mgrid[:12, :12, :12].astype(np.float32)
    ball = voxray.Volume((((x - 5.5) ** 2 + (y - 5.5) ** 2 + (z - 5.5) ** 2) < 16).astype(np.float32))
    return voxray.render(ball, opacity=OpacityTF([(0.0, 0.0), (1.0, 0.3)]), size=(8, 8), backend=backend, **kw)


def test_auto_draws_shadows_and_ao_on_the_cpu_without_a_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        img = draw("auto", lighting="shadows", lights=[Light.directional((1.0, 0.0, 0.0))])
        assert img.backend == "cpu" and img.premultiplied[..., 3].max() > 0.1
        assert draw("auto", lighting="ao").backend == "cpu"


@pytest.mark.skipif(not any(a["software"] for a in ADAPTERS), reason="no software GPU adapter (install mesa-vulkan-drivers)")
def test_a_gpu_engine_named_refuses_them():
    for lighting, lights in (("shadows", [Light.directional((1.0, 0.0, 0.0))]), ("ao", None)):
        with pytest.raises(VoxrayError, match="lighting"):
            draw("gpu-software", lighting=lighting, lights=lights)
