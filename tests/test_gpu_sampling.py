"""``render(..., exact=...)``: the GPU's two sampling modes from Python (docs/gpu.md, "Sampling
modes"): trilinear samples blended by hand as on the CPU, or by the texture unit."""

import numpy as np
import pytest

import voxray
from voxray.errors import VoxrayError
from voxray.render import gpu_adapters

ADAPTERS, _ = gpu_adapters()
needs_gpu = pytest.mark.skipif(not ADAPTERS, reason="no GPU adapter at all (install mesa-vulkan-drivers for lavapipe)")


def blob(n=32):
    c = np.arange(n, dtype=np.float32) - (n - 1) / 2
    z, y, x = np.meshgrid(c, c * 1.1, c * 0.9, indexing="ij")
    return voxray.Volume(1000 * np.exp(-(x * x + y * y + z * z) / (2 * (n / 5) ** 2)).astype(np.float32))


def test_exact_is_a_bool_or_none():
    with pytest.raises(VoxrayError, match="exact='yes'"):
        voxray.render(blob(8), size=(8, 8), exact="yes")


@needs_gpu
def test_fast_and_exact_sampling_against_the_cpu():
    kw = dict(size=(40, 36), azimuth=30, elevation=20, cmap="viridis", range=(0, 1000), shade=True,
              opacity=voxray.OpacityTF.ramp(100, 1000, hi_opacity=0.4))
    vol = blob()
    cpu = voxray.render(vol, backend="cpu", **kw).premultiplied.astype(np.float64)
    exact = voxray.render(vol, backend="gpu-software", exact=True, **kw)
    fast = voxray.render(vol, backend="gpu-software", exact=False, **kw)
    default = voxray.render(vol, backend="gpu-software", **kw)
    assert fast.backend.startswith("gpu: ") and exact.backend == fast.backend
    assert cpu[..., 3].max() > 0.1
    d_exact = np.abs(exact.premultiplied - cpu)
    d_fast = np.abs(fast.premultiplied - cpu)
    # The exact mode is the CPU's interpolation (rounding apart); the fast one is held to the
    # bound docs/gpu.md states, and is not the exact image (the texture unit drew it).
    assert d_exact.mean() <= 0.05 / 255, d_exact.mean() * 255
    assert d_fast.mean() <= 0.5 / 255 and np.percentile(d_fast, 99) <= 4 / 255, (d_fast.mean() * 255,
                                                                                  np.percentile(d_fast, 99) * 255)
    assert not np.array_equal(fast.premultiplied, exact.premultiplied)
    # On a software adapter the default is the exact mode.
    np.testing.assert_array_equal(default.premultiplied, exact.premultiplied)
