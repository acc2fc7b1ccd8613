"""``lighting="shadows"`` and ``"ao"`` on the GPU ray caster from Python: the software adapter
draws them as the CPU engine does (within 1/255 mean and 8/255 at most per channel, as the Rust
parity tests bound them), and what the GPU refuses under lighting rays raises a ``VoxrayError``
naming the cause when a GPU engine is named (``auto`` then draws the frame on the CPU)."""

import warnings

import numpy as np
import pytest

import voxray
from voxray import Light, OpacityTF
from voxray.errors import VoxrayError
from voxray.render import gpu_adapters

ADAPTERS, _ = gpu_adapters()
SOFTWARE = pytest.mark.skipif(not any(a["software"] for a in ADAPTERS),
                              reason="no software GPU adapter (install mesa-vulkan-drivers)")


def ball() -> voxray.Volume:
    """A 20³ ball of radius 7 with a one-voxel soft edge, and a smaller one beside it."""
    z, y, x = np.mgrid[:20, :20, :20].astype(np.float32)
    big = np.clip(7.5 - np.sqrt((x - 8.5) ** 2 + (y - 9.5) ** 2 + (z - 9.5) ** 2), 0, 1)
    small = np.clip(3.5 - np.sqrt((x - 16.5) ** 2 + (y - 9.5) ** 2 + (z - 9.5) ** 2), 0, 1)
    return voxray.Volume(np.minimum(0.8 * big + small, 1.0).astype(np.float32))


def draw(backend: str, **kw) -> voxray.Image:
    return voxray.render(ball(), opacity=OpacityTF([(0.0, 0.0), (1.0, 0.4)]), size=(24, 24), azimuth=30,
                         elevation=20, backend=backend, **kw)


CASES = {
    "shadows, directional": dict(lighting="shadows", lights=[Light.directional((1.0, 0.2, -0.3))]),
    "shadows, point + directional": dict(
        lighting="shadows",
        lights=[Light.point((-10.0, 30.0, 14.0), color=(1.0, 0.8, 0.6), intensity=0.8),
                Light.directional((1.0, 0.2, -0.3))]),
    "ao": dict(lighting="ao"),
}


@SOFTWARE
@pytest.mark.parametrize("case", list(CASES))
def test_the_software_adapter_draws_them_as_the_cpu(case):
    cpu = draw("cpu", **CASES[case])
    gpu = draw("gpu-software", **CASES[case])
    assert cpu.backend == "cpu" and gpu.backend.startswith("gpu")
    a, b = cpu.premultiplied, gpu.premultiplied
    assert (a[..., 3] > 0).mean() > 0.2, "the ball covers the image"
    diff = np.abs(a.astype(np.float64) - b.astype(np.float64)).reshape(-1, 4)
    mean, worst = diff.mean(axis=0) * 255, diff.max(axis=0) * 255
    assert (mean <= 1.0).all() and (worst <= 8.0).all(), f"{case}: mean {mean} max {worst} (/255) per channel"
    # The lighting is there: shadows darken the ball against the headlight's image.
    if case.startswith("shadows"):
        head = draw("gpu-software")
        assert np.abs(head.premultiplied[..., :3] - b[..., :3]).max() > 0.05


@SOFTWARE
def test_a_gpu_engine_named_raises_what_the_gpu_refuses():
    # The GPU's lights record holds 8.
    nine = [Light.directional((1.0, 0.1 * n, -0.3)) for n in range(9)]
    with pytest.raises(VoxrayError, match="at most 8"):
        draw("gpu-software", lighting="shadows", lights=nine)
    # The CPU draws the same frame.
    assert draw("cpu", lighting="shadows", lights=nine).premultiplied[..., 3].max() > 0.1


def test_auto_never_takes_the_software_adapter():
    # `auto` is a hardware GPU or the CPU, and a frame the GPU draws raises no warning.
    hardware = any(not a["software"] for a in ADAPTERS)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        img = draw("auto", lighting="shadows", lights=[Light.directional((1.0, 0.0, 0.0))])
    assert img.backend.startswith("gpu") if hardware else img.backend == "cpu"
    assert img.premultiplied[..., 3].max() > 0.1
