"""The exact mode's packed cells on a software adapter (voxray-gpu's packed.rs: each texel holds the
2 x 2 voxels of a cell face, so a trilinear cell is 2 texel reads instead of 8): the same image as
one voxel a texel, and the testing hook that turns them off (bench/gpu.py's ``voxray-unpacked``)
refuses what it does not know. That packing is the same bits for every texel kind and mode is
tested in the GPU crate, tests/it/packed.rs."""

import numpy as np
import pytest

import voxray
from voxray import _core
from voxray.render import gpu_adapters

ADAPTERS, _ = gpu_adapters()
pytestmark = pytest.mark.skipif(not any(a["software"] for a in ADAPTERS),
                                reason="no software GPU adapter (install mesa-vulkan-drivers for lavapipe)")

KW = dict(size=(24, 20), azimuth=30, elevation=20, cmap="viridis", range=(0, 1000),
          opacity=voxray.OpacityTF.ramp(100, 1000, hi_opacity=0.4), shade=True, backend="gpu-software", exact=True)


@pytest.fixture
def software_gpu():
    yield lambda **options: _core._gpu_testing("gpu-software", **options)
    _core._gpu_testing("gpu-software")


def test_unpacked_cells_give_the_same_image(software_gpu):
    z, y, x = np.meshgrid(*(np.linspace(-1, 1, n, dtype=np.float32) for n in (18, 20, 22)), indexing="ij")
    vol = voxray.Volume(np.round(1000 * np.exp(-(x * x + y * y + z * z) / 0.3)).astype(np.uint16))
    packed = voxray.render(vol, **KW)
    software_gpu(packing="never")
    unpacked = voxray.render(vol, **KW)
    assert packed.premultiplied[..., 3].max() > 0.1
    np.testing.assert_array_equal(packed.to_float(), unpacked.to_float())


def test_an_unknown_packing_is_refused_with_the_choices_named():
    with pytest.raises(ValueError, match="packing.*auto, never, always"):
        _core._gpu_testing("gpu-software", packing="sometimes")
