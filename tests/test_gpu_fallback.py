"""``backend="auto"`` never fails where the CPU engine would succeed: each way the GPU refuses a
frame (more layers or textures than it binds, a volume past its texture limit, an image or table
past its buffer limits, a lost device, a device that does not open) is provoked here cheaply, on
Mesa's software Vulkan (``auto`` is pointed at it, since on its own it never takes a software
adapter), with the adapter's limits lowered through ``_core._gpu_testing`` rather than with huge
volumes. The CPU then draws the frame, ``img.backend`` says so, and one VoxrayWarning names why."""

import warnings

import numpy as np
import pytest

import voxray
from voxray import _core, _engine
from voxray.render import gpu_adapters

ADAPTERS, _ = gpu_adapters()
needs_software_gpu = pytest.mark.skipif(not any(a["software"] for a in ADAPTERS),
                                        reason="no software GPU adapter (install mesa-vulkan-drivers for lavapipe)")
pytestmark = needs_software_gpu


@pytest.fixture(autouse=True)
def auto_on_lavapipe(monkeypatch):
    """``auto`` as on a machine with a GPU (this one's is lavapipe), each test warned afresh."""
    monkeypatch.setitem(_engine._ENGINES, "auto", ("gpu-software", "cpu"))
    monkeypatch.setattr(_engine, "_WARNED", set())


@pytest.fixture
def limited():
    """Sets the software renderer's limits for one test, and gives it the adapter's back after."""
    yield lambda **limits: _core._gpu_testing("gpu-software", limits=limits)
    _core._gpu_testing("gpu-software")


def blob(n=12, dtype=np.float32, scale=1.0):
    c = np.arange(n, dtype=np.float64) - (n - 1) / 2
    z, y, x = np.meshgrid(c, c, c, indexing="ij")
    return voxray.Volume((scale * 1000 * np.exp(-(x * x + y * y + z * z) / (2 * (n / 4) ** 2))).astype(dtype))


KW = dict(cmap="viridis", opacity=voxray.OpacityTF.ramp(100, 1000, hi_opacity=0.5), range=(0, 1000))


def drawn_by_cpu_with_one_warning(render, why):
    """Renders twice: both on the CPU, the same image as ``backend="cpu"`` draws, and one warning
    (the second frame refused for the same reason says nothing)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        first = render("auto")
        second = render("auto")
    assert first.backend == second.backend == "cpu"
    assert [str(w.message) for w in caught if issubclass(w.category, voxray.VoxrayWarning)] == [
        str(caught[0].message)], [str(w.message) for w in caught]
    assert len(caught) == 1 and why in str(caught[0].message), str(caught[0].message)
    assert "CPU engine drew it" in str(caught[0].message)
    np.testing.assert_array_equal(first.premultiplied, render("cpu").premultiplied)
    assert first.premultiplied[..., 3].max() > 0.1
    return str(caught[0].message)


def test_auto_renders_on_the_gpu_when_it_can():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        img = voxray.render(blob(), size=(16, 16), **KW)
    assert img.backend.startswith("gpu: ")


def test_more_layers_than_the_gpu_binds():
    vol = blob()
    shifts = [[[1, 0, 0, 2 * i], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]] for i in range(9)]
    layers = [voxray.Layer(vol, transform=t, **KW) for t in shifts]
    message = drawn_by_cpu_with_one_warning(lambda b: voxray.render(layers, size=(24, 16), backend=b), "9 layers")
    assert "at most 8" in message
    # A scene the GPU can take still goes to it.
    assert voxray.render(layers[:2], size=(8, 8)).backend.startswith("gpu: ")


def test_more_textures_of_one_type_than_the_gpu_binds():
    # Five different float32 volumes: a scene binds four textures of each sample type.
    layers = [voxray.Layer(blob(scale=1 + i / 10), transform=[[1, 0, 0, 3 * i], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
                           **KW) for i in range(5)]
    message = drawn_by_cpu_with_one_warning(lambda b: voxray.render(layers, size=(24, 16), backend=b), "texture")
    assert "at most 4" in message


def test_a_volume_past_the_largest_3d_texture(limited):
    limited(max_texture_dimension_3d=8)
    message = drawn_by_cpu_with_one_warning(lambda b: voxray.render(blob(12), size=(16, 16), backend=b, **KW),
                                            "max_texture_dimension_3d = 8")
    assert "12" in message


def test_an_image_past_the_storage_buffer_limit(limited):
    # The 4096-entry table (64 KiB) fits, a 128x128 image of float RGBA (256 KiB) does not.
    limited(max_storage_buffer_binding_size=1 << 17)
    drawn_by_cpu_with_one_warning(lambda b: voxray.render(blob(), size=(128, 128), backend=b, **KW),
                                  "max_storage_buffer_binding_size")
    assert voxray.render(blob(), size=(32, 32), **KW).backend.startswith("gpu: ")


def test_a_table_past_the_storage_buffer_limit(limited):
    limited(max_storage_buffer_binding_size=1 << 15)
    message = drawn_by_cpu_with_one_warning(lambda b: voxray.render(blob(), size=(8, 8), backend=b, **KW),
                                            "max_storage_buffer_binding_size")
    assert "table" in message


def test_fewer_sampled_textures_than_a_scene_binds(limited):
    # The scene's ray caster binds 12 texture slots: a device with 4 cannot build it.
    limited(max_sampled_textures_per_shader_stage=4)
    layers = [voxray.Layer(blob(), **KW), voxray.Layer(blob(scale=0.5), transform=[[1, 0, 0, 4], [0, 1, 0, 0], [0, 0, 1, 0],
                                                                                   [0, 0, 0, 1]], **KW)]
    drawn_by_cpu_with_one_warning(lambda b: voxray.render(layers, size=(16, 16), backend=b), "ray caster")


def test_a_device_that_does_not_open(limited):
    limited(max_texture_dimension_3d=1 << 30)
    drawn_by_cpu_with_one_warning(lambda b: voxray.render(blob(), size=(16, 16), backend=b, **KW), "cannot open a device")
    with pytest.raises(voxray.VoxrayError, match="cannot open a device"):
        voxray.render(blob(), size=(16, 16), backend="gpu-software", **KW)


def test_a_lost_device_falls_back_once_then_a_new_device_draws():
    vol = blob()
    assert voxray.render(vol, size=(16, 16), **KW).backend.startswith("gpu: ")
    _core._gpu_testing("gpu-software", lose_device=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        img = voxray.render(vol, size=(16, 16), **KW)
    assert img.backend == "cpu"
    assert len(caught) == 1 and "lost" in str(caught[0].message), [str(w.message) for w in caught]
    np.testing.assert_array_equal(img.premultiplied, voxray.render(vol, size=(16, 16), backend="cpu", **KW).premultiplied)
    # The lost renderer was dropped: the next frame opens a new device.
    assert voxray.render(vol, size=(16, 16), **KW).backend.startswith("gpu: ")


def test_no_adapter_is_the_cpu_in_silence(monkeypatch):
    """Without an adapter ``auto`` is the CPU engine, as on any machine without a GPU: no warning."""
    monkeypatch.setitem(_engine._ENGINES, "auto", ("gpu-hardware", "cpu"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        img = voxray.render(blob(), size=(8, 8), **KW)
    assert img.backend == ("cpu" if not any(not a["software"] for a in ADAPTERS) else img.backend)


def test_a_frame_the_cpu_refuses_too_is_the_cpus_error_and_no_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(voxray.VoxrayError, match="sample_distance"):
            voxray.render(blob(), size=(8, 8), sample_distance=-1.0, **KW)
