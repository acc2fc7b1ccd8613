"""Volumes beyond the GPU's 3D texture limit render on the GPU as a brick pool and a page table
(voxray-gpu's bricks.rs): the same image as the CPU engine within the parity bound (that it is
the same bits as the volume in one texture is tested in the GPU crate, tests/it/bricks.rs).
Mesa's software Vulkan here, with the device's limit lowered through ``_core._gpu_testing``
rather than with a huge volume (one new device: its pipeline compiles once)."""

import warnings

import numpy as np
import pytest

import voxray
from voxray import _core, _engine
from voxray.render import gpu_adapters

ADAPTERS, _ = gpu_adapters()
pytestmark = pytest.mark.skipif(not any(a["software"] for a in ADAPTERS),
                                reason="no software GPU adapter (install mesa-vulkan-drivers for lavapipe)")

KW = dict(size=(32, 28), azimuth=30, elevation=20, cmap="viridis", range=(0, 1000),
          opacity=voxray.OpacityTF.ramp(100, 1000, hi_opacity=0.4), shade=True)


@pytest.fixture
def software_gpu():
    """Replaces the software renderer for one test (lowered limits), and gives it the adapter's
    own limits after."""
    yield lambda **options: _core._gpu_testing("gpu-software", **options)
    _core._gpu_testing("gpu-software")


def blob(shape):
    z, y, x = (np.arange(n, dtype=np.float32) - (n - 1) / 2 for n in shape)
    z, y, x = np.meshgrid(z, y, x, indexing="ij")
    r2 = (x / shape[2]) ** 2 + (y / shape[1]) ** 2 + (z / shape[0]) ** 2
    # uint16, as the GPU crate's bricked cases: the same pipeline (Mesa's shader cache may hold it).
    return voxray.Volume(np.round(1000 * np.exp(-r2 / (2 * 0.2 ** 2))).astype(np.uint16))


def within_parity(cpu, gpu):
    d = np.abs(cpu.premultiplied.astype(np.float64) - gpu.premultiplied.astype(np.float64))
    mean, p99 = d.mean(), np.percentile(d, 99)
    assert cpu.premultiplied[..., 3].max() > 0.1
    assert mean <= 1 / 255 and p99 <= 4 / 255, (mean * 255, p99 * 255)


def test_a_volume_past_the_devices_limit_renders_on_the_gpu_under_auto(software_gpu, monkeypatch):
    # A device whose 3D textures stop at 32: 40 voxels along x no longer fit one texture, and
    # bricks of 8 (5 x 3 x 3) fit a pool within 32^3.
    monkeypatch.setitem(_engine._ENGINES, "auto", ("gpu-software", "cpu"))
    monkeypatch.setattr(_engine, "_WARNED", set())
    software_gpu(limits={"max_texture_dimension_3d": 32})
    vol = blob((20, 24, 40))
    with warnings.catch_warnings():
        warnings.simplefilter("error", voxray.VoxrayWarning)
        img = voxray.render(vol, backend="auto", **KW)
    assert img.backend.startswith("gpu: ")
    within_parity(voxray.render(vol, backend="cpu", **KW), img)
