"""Volumes beyond the GPU's 3D texture limit render on the GPU as a brick pool and a page table
(voxray-gpu's bricks.rs): the same image as the CPU engine within the parity bound, and the same
bits as the volume in one texture. Mesa's software Vulkan here, with bricking forced (or the
device's limit lowered) through ``_core._gpu_testing`` rather than with huge volumes."""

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
    """Replaces the software renderer for one test (forced bricking, lowered limits), and gives
    it the adapter's own limits after."""
    yield lambda **options: _core._gpu_testing("gpu-software", **options)
    _core._gpu_testing("gpu-software")


def blob(shape):
    z, y, x = (np.arange(n, dtype=np.float32) - (n - 1) / 2 for n in shape)
    z, y, x = np.meshgrid(z, y, x, indexing="ij")
    r2 = (x / shape[2]) ** 2 + (y / shape[1]) ** 2 + (z / shape[0]) ** 2
    return voxray.Volume((1000 * np.exp(-r2 / (2 * 0.2 ** 2))).astype(np.float32))


def within_parity(cpu, gpu):
    d = np.abs(cpu.premultiplied.astype(np.float64) - gpu.premultiplied.astype(np.float64))
    mean, p99 = d.mean(), np.percentile(d, 99)
    assert cpu.premultiplied[..., 3].max() > 0.1
    assert mean <= 1 / 255 and p99 <= 4 / 255, (mean * 255, p99 * 255)


def test_forced_bricks_draw_the_cpus_image_and_the_bits_of_one_texture(software_gpu):
    # 40 x 36 x 28 in bricks of 16: 3 x 3 x 2 bricks, each voxel fetched through the page table.
    vol = blob((28, 36, 40))
    software_gpu(brick_above=16, brick_voxels=16)
    bricked = voxray.render(vol, backend="gpu-software", **KW)
    assert bricked.backend.startswith("gpu: ")
    within_parity(voxray.render(vol, backend="cpu", **KW), bricked)
    software_gpu()
    whole = voxray.render(vol, backend="gpu-software", **KW)
    np.testing.assert_array_equal(bricked.premultiplied, whole.premultiplied)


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
