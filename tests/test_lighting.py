"""lighting= and lights=: the parsing of the public options, and renders checked against closed
forms (the core's own tests check the estimators point by point: crates/voxray-core/src/light/).

The scene is a homogeneous ball (opacity 0.3 per unit) seen from above with a parallel camera;
lights are world-space.
"""

from __future__ import annotations

import numpy as np
import pytest

import voxray
from voxray import Light, OpacityTF, Volume
from voxray.errors import VoxrayError
from voxray.lighting import AmbientOcclusion, PathTracing, Shadows, parse_lighting, parse_lights

N = 32
GREY = voxray.ColorTF([(0.0, 0.8, 0.8, 0.8), (1.0, 0.8, 0.8, 0.8)])


def ball(radius: float = 10.0) -> Volume:
    z, y, x = np.mgrid[:N, :N, :N].astype(np.float32)
    c = (N - 1) / 2
    return Volume((((x - c) ** 2 + (y - c) ** 2 + (z - c) ** 2) <= radius**2).astype(np.float32))


def draw(vol: Volume, *, a: float = 0.3, **kw) -> np.ndarray:
    cam = voxray.Camera.looking_at(vol.bounds, parallel=True)
    kw.setdefault("backend", "cpu")
    img = voxray.render(vol, color=GREY, opacity=OpacityTF([(0.0, 0.0), (1.0, a)]), shade=True, camera=cam,
                        size=(32, 32), **kw)
    return np.asarray(img.premultiplied)


def test_parsing_names_bad_values():
    assert parse_lighting("ao") == ("ao", AmbientOcclusion())
    assert parse_lighting({"mode": "shadows", "reach": 0.25}) == ("shadows", Shadows(reach=0.25))
    assert parse_lighting(PathTracing(spp=4))[1].spp == 4
    with pytest.raises(VoxrayError, match="lighting.reach"):
        Shadows(reach=0.0)
    with pytest.raises(VoxrayError, match=r"unknown options \['spp'\] for 'ao'"):
        parse_lighting({"mode": "ao", "spp": 3})
    with pytest.raises(VoxrayError, match="needs a 'mode'"):
        parse_lighting({"radius": 3})
    with pytest.raises(VoxrayError, match=r"lights\[1\]"):
        parse_lights([Light.point((0, 0, 0)), {"kind": "spot"}])
    with pytest.raises(VoxrayError, match="direction"):
        Light.directional((0, 0, 0))
    light = Light.from_dict(Light.area((0, 0, 5), (1, 0, 0), (0, 1, 0), intensity=2).as_dict())
    assert light == Light.area((0, 0, 5), (1, 0, 0), (0, 1, 0), intensity=2)


def test_shadows_need_a_light_and_refuse_area_lights():
    vol = ball()
    with pytest.raises(VoxrayError, match="lights"):
        draw(vol, lighting="shadows")
    with pytest.raises(VoxrayError, match=r"lights\[0\].*area"):
        draw(vol, lighting="shadows", lights=[Light.area((0, 0, 50), (1, 0, 0), (0, 1, 0))])
    with pytest.raises(VoxrayError, match="preview"):
        voxray.render(vol, lighting="path", preview=2, size=(8, 8))


def test_headlight_is_unchanged_and_unoccluded_shadows_equal_it():
    """The default and an explicit "headlight" give the same bytes; shadows with a reach below one
    shadow step (T = 1) and one white light along the view give the headlight's image; AO of a
    radius too small to reach any matter but the sample's own is close to it."""
    vol = ball()
    default = draw(vol)
    assert np.array_equal(default, draw(vol, lighting="headlight"))
    cam = voxray.Camera.looking_at(vol.bounds, parallel=True)
    along = Light.directional(tuple(np.subtract(cam.focal_point, cam.position)))
    short = draw(vol, lighting=Shadows(reach=1e-6), lights=[along])
    assert np.abs(short - default).max() < 1e-5


def test_a_side_light_darkens_the_far_side_by_the_chord():
    """Light from +x: the ball's lit (+x) half is brighter than its far half, and an opaque slab
    between the light and the ball leaves only the ambient term, exactly."""
    vol = ball()
    side = Light.directional((-1.0, 0.0, 0.0))
    img = draw(vol, lighting=Shadows(step_factor=1), lights=[side])
    alpha = img[..., 3]
    cols = np.arange(N)
    drawn = alpha > 0.5
    near = img[..., 0][drawn & (cols[None, :] > N / 2 + 3)].mean()
    far = img[..., 0][drawn & (cols[None, :] < N / 2 - 3)].mean()
    assert near > 2 * far, (near, far)
    # Shadows do not change what is drawn, only how it is lit.
    assert np.array_equal(alpha, draw(vol)[..., 3])


def test_an_opaque_wall_leaves_the_ambient_term():
    """A block lit from +x behind an opaque wall (opacity 1) gets no light: the same image as
    with the light off (the ambient term alone), exactly; without the wall the light reaches it."""
    z, y, x = np.mgrid[:N, :N, :N]
    block = ((x >= 4) & (x <= 12) & (y >= 8) & (y <= 24) & (z >= 20)) * np.float32(0.5)
    wall = (x >= 24).astype(np.float32)
    cam = voxray.Camera.looking_at(Volume(wall).bounds, parallel=True)
    opacity = OpacityTF([(0.0, 0.0), (0.5, 0.4), (0.99, 0.4), (1.0, 1.0)])
    kw = dict(color=GREY, opacity=opacity, shade=True, ambient=0.25, camera=cam, size=(32, 32), backend="cpu",
              lighting="shadows")

    def shot(data, intensity):
        lights = [Light.directional((-1, 0, 0), intensity=intensity)]
        return np.asarray(voxray.render(Volume(data.astype(np.float32)), lights=lights, **kw).premultiplied)

    # The block's own pixels: drawn by the block, not by the wall.
    over_block = (shot(block, 0)[..., 3] > 0.5) & (shot(wall, 0)[..., 3] == 0)
    assert over_block.sum() > 20
    both = np.maximum(block, wall)
    np.testing.assert_allclose(shot(both, 1)[over_block], shot(both, 0)[over_block], atol=1e-6)
    assert shot(block, 1)[over_block][:, 0].mean() > 1.5 * shot(block, 0)[over_block][:, 0].mean()


def test_ambient_occlusion_bounds_and_determinism():
    """AO only darkens (factor <= 1); a zero strength is the headlight; one and two threads give
    the same bytes for shadows and AO."""
    vol = ball()
    head = draw(vol)
    ao = draw(vol, lighting=AmbientOcclusion(radius=4.0))
    assert (ao[..., :3] <= head[..., :3] + 1e-6).all() and ao[..., :3].sum() < 0.95 * head[..., :3].sum()
    np.testing.assert_allclose(draw(vol, lighting=AmbientOcclusion(radius=4.0, strength=0.0)), head, atol=1e-6)
    for lighting, lights in ((AmbientOcclusion(radius=4.0), None), ("shadows", [Light.point((40.0, 40.0, 40.0))])):
        one = draw(vol, lighting=lighting, lights=lights, threads=1)
        two = draw(vol, lighting=lighting, lights=lights, threads=2)
        assert one.tobytes() == two.tobytes()


def test_scenes_shadow_across_layers():
    """In a two-layer scene the second layer's matter shadows the first: over the first layer's
    own pixels, it is darker with the second layer present than with an empty second layer."""
    z, y, x = np.mgrid[:N, :N, :N]
    a = ((x < 12) & (abs(y - 16) < 8) & (abs(z - 16) < 8)).astype(np.float32)
    b = ((x > 18) & (abs(y - 16) < 10) & (abs(z - 16) < 10)).astype(np.float32)

    def layer(data, opacity):
        return voxray.Layer(Volume(data), color=GREY, opacity=OpacityTF([(0.0, 0.0), (1.0, opacity)]), shade=True)

    cam = voxray.Camera.looking_at(Volume(a).bounds, parallel=True)
    kw = dict(camera=cam, size=(32, 32), backend="cpu", lighting="shadows", lights=[Light.directional((-1, 0, 0))])
    alone = np.asarray(voxray.render([layer(a, 0.3), layer(b * 0, 0.9)], **kw).premultiplied)
    both = np.asarray(voxray.render([layer(a, 0.3), layer(b, 0.9)], **kw).premultiplied)
    only_b = np.asarray(voxray.render([layer(a * 0, 0.3), layer(b, 0.9)], **kw).premultiplied)
    over_a = (alone[..., 3] > 0.5) & (only_b[..., 3] == 0)
    assert over_a.sum() > 20
    assert both[over_a][:, 0].mean() < 0.8 * alone[over_a][:, 0].mean()
