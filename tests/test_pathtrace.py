"""The path tracer from Python: the white furnace, determinism over threads and passes, the
progressive iterator, cancellation, and errors that name the field."""

import numpy as np
import pytest

import voxray
from voxray.errors import RenderCancelled, VoxrayError
from voxray.lighting import PathTracing
from voxray.pathtrace import PathTracer, render_path
from voxray.render import gpu_adapters

ADAPTERS, AUTO = gpu_adapters()
needs_gpu = pytest.mark.skipif(not ADAPTERS, reason="no GPU adapter at all (install mesa-vulkan-drivers for lavapipe)")


def ball_layer(n: int = 20, *, white: bool = False, peak: float = 0.99) -> voxray.Layer:
    z, y, x = np.mgrid[-1:1:n * 1j, -1:1:n * 1j, -1:1:n * 1j]
    density = np.clip(1 - np.sqrt(x**2 + y**2 + z**2), 0, 1).astype(np.float32)
    color = [(0, 1, 1, 1), (1, 1, 1, 1)] if white else [(0, 0.9, 0.4, 0.3), (1, 1, 1, 0.9)]
    return voxray.Layer(voxray.Volume(density), color=color, opacity=[(0.05, 0.0), (0.4, 0.9 * peak), (1.0, peak)])


SUN = voxray.Light.directional((1.0, 1.0, -1.0), color=(1.0, 0.95, 0.9), intensity=2.0)


def test_white_furnace_radiance_is_one():
    """Albedo 1 (a white colour table, phase-function scattering only: the surface model's
    specular lobe is not energy-conserving) under a uniform white environment: every path that
    enters leaves with weight 1, so the linear colour equals the coverage (alpha). The medium is
    thin enough (optical radius about 3) that no path reaches the bounce limit."""
    sky = voxray.Light.environment(np.ones((4, 8, 3), np.float32))
    settings = PathTracing(spp=8, max_bounces=1000, anisotropy=0.3, gradient_blend=0.0)
    layer = ball_layer(white=True, peak=0.3)
    img = render_path([layer], settings=settings, lights=[sky], camera=None, size=(24, 24))
    lin = img.linear
    assert lin[..., 3].max() > 0.9 and lin[..., 3].min() == 0.0
    np.testing.assert_allclose(lin[..., :3], np.repeat(lin[..., 3:], 3, axis=2), atol=1e-9)


def test_same_bytes_on_any_threads_and_passes():
    layer = ball_layer()
    settings = PathTracing(spp=4, seed=3, gradient_blend=0.7)
    common = dict(settings=settings, lights=[SUN], camera=None, size=(24, 20))
    one = render_path([layer], threads=1, **common)
    two = render_path([layer], threads=2, **common)
    assert np.array_equal(one.premultiplied, two.premultiplied)
    tracer = PathTracer([layer], **common)
    seen = [img.samples for img in tracer.passes(3)]
    assert seen == [3, 4]
    assert np.array_equal(tracer.image().premultiplied, one.premultiplied)
    assert one.samples == 4 and np.asarray(one).shape == (20, 24, 4)
    other = render_path([layer], **dict(common, settings=PathTracing(spp=4, seed=4, gradient_blend=0.7)))
    assert not np.array_equal(other.premultiplied, one.premultiplied)


def test_progress_and_cancel():
    layer = ball_layer(12)
    calls = []
    render_path([layer], settings=PathTracing(spp=20), lights=[SUN], camera=None, size=(8, 8),
                progress=lambda done, total: calls.append((done, total)))
    assert calls[-1] == (20, 20) and len(calls) == 10
    tracer = PathTracer([layer], settings=PathTracing(spp=4), lights=[SUN], camera=None, size=(8, 8))
    tracer.add(1)
    before = tracer.image().linear.copy()
    token = voxray.CancelToken()
    token.cancel()
    with pytest.raises(RenderCancelled):
        tracer.add(1, cancel=token)
    assert tracer.samples == 1
    assert np.array_equal(tracer.image().linear, before)


def test_bad_inputs_name_the_field():
    layer = ball_layer(8)
    with pytest.raises(VoxrayError, match="backend"):
        PathTracer([layer], settings=PathTracing(), lights=[SUN], camera=None, size=(8, 8), backend="vulkan")
    with pytest.raises(VoxrayError, match="settings"):
        PathTracer([layer], settings={"spp": 4}, lights=[SUN], camera=None, size=(8, 8))
    mask = voxray.Layer(voxray.Volume(np.ones((8, 8, 8), np.uint8)), visible=False)
    masked = voxray.Layer(layer.volume, mask=voxray.Mask(mask, hide=[1]), opacity=[(0, 0.5)], cmap="gray")
    with pytest.raises(VoxrayError, match="mask"):
        render_path([mask, masked], settings=PathTracing(spp=1), lights=[SUN], camera=None, size=(8, 8))


def test_render_with_lighting_path_is_the_path_tracer():
    """``voxray.render(lighting=PathTracing(...))`` draws the same bytes as ``render_path`` with the
    same camera, lights and seed (the one estimator behind both), and keeps the linear mean."""
    layer = ball_layer(12)
    settings = PathTracing(spp=3, seed=7)
    img = voxray.render(layer, lighting=settings, lights=[SUN], size=(12, 12))
    direct = render_path([layer], settings=settings, lights=[SUN], camera=img.camera, size=(12, 12))
    assert img.samples == 3
    assert np.array_equal(img.rgba, direct.rgba)
    assert np.array_equal(img.linear, direct.linear)
    assert img.rgba[6, 6, 3] > 0.5  # the ball is drawn, not an empty frame


@needs_gpu
def test_gpu_white_furnace_and_backend_choice():
    """``backend="gpu"`` runs the GPU port of the estimator: under the white furnace (as above) its
    linear colour equals its coverage up to f32 rounding of the path weights (1e-4; an absorbing
    or energy-creating port misses by more than 1e-2), the same seed gives the same bytes, and
    ``"auto"`` takes no software adapter for path tracing."""
    sky = voxray.Light.environment(np.ones((4, 8, 3), np.float32))
    settings = PathTracing(spp=8, max_bounces=1000, anisotropy=0.3, gradient_blend=0.0)
    layer = ball_layer(12, white=True, peak=0.3)
    kw = dict(settings=settings, lights=[sky], camera=None, size=(16, 16))
    img = render_path([layer], backend="gpu", **kw)
    assert img.backend.startswith("gpu: ")
    lin = img.linear
    assert lin[..., 3].max() > 0.9 and lin[..., 3].min() == 0.0
    np.testing.assert_allclose(lin[..., :3], np.repeat(lin[..., 3:], 3, axis=2), atol=1e-4)
    assert np.array_equal(render_path([layer], backend="gpu", **kw).rgba, img.rgba)
    auto = render_path([layer], backend="auto", **kw).backend
    assert auto == ("cpu" if AUTO is None else f"gpu: {ADAPTERS[AUTO]['name']}")
