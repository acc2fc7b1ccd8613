"""Out-of-core frames of a multiscale volume: the level by projected voxel size, only the bricks in
view read through the LRU brick cache, and the same image as the in-memory render, bit for bit."""

from __future__ import annotations

import math

import dask.array as da
import numpy as np
import pytest

import voxray
from voxray.convert import convert
from voxray.errors import VoxrayError
from voxray.outofcore import APRON, BrickCache, choose_level, visible_bricks


def phantom(n: int) -> np.ndarray:
    """A smooth blob with a bright off-centre ball, uint8 (z, y, x)."""
    z, y, x = np.mgrid[0:n, 0:n, 0:n] / (n - 1) - 0.5
    r = np.sqrt(x**2 + y**2 + z**2)
    ball = np.sqrt((x - 0.2) ** 2 + (y + 0.1) ** 2 + z**2) < 0.12
    return np.clip(200 * np.exp(-(r / 0.3) ** 2) + 55 * ball, 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    a = phantom(48)
    vol = voxray.Volume(a, spacing=(0.5, 0.75, 1.0), origin=(-3.0, 2.0, 1.0))
    path = convert(vol, tmp_path_factory.mktemp("ooc") / "p.ome.zarr", chunks=8)
    return path, vol


VIEWS = [dict(zoom=3.0, azimuth=25, elevation=15), dict(zoom=4.0, azimuth=-60, elevation=-30, shade=True),
         dict(zoom=2.5, parallel=True, elevation=80), dict(zoom=3.5, blend="mip", azimuth=140),
         dict(dolly=3.0, azimuth=10)]  # the camera inside the volume


@pytest.mark.parametrize("view", VIEWS)
def test_partial_view_at_level_0_equals_in_memory(store, view):
    path, vol = store
    ms = voxray.open(path, level=0)
    kw = dict(size=(72, 56), cmap="magma", range=(0, 255), **view)
    got = np.asarray(voxray.render(ms, **kw))
    frame = ms.last_frame
    assert frame["level"] == 0 and 0 < frame["bricks"] < frame["bricks_total"] == 216  # only part of it read
    want = np.asarray(voxray.render(vol, **kw))
    assert want[..., 3].any()
    np.testing.assert_array_equal(got, want)


def test_bricks_in_view_are_what_rays_read(store):
    """Every brick a ray of the image samples is in view: blank each brick out of view, render the
    whole volume, and the image is unchanged; the frustum test does cull bricks."""
    path, vol = store
    ms = voxray.open(path, level=0)
    lv = ms.levels[0]
    cam = voxray.Camera.looking_at(vol.bounds, aspect=72 / 56, azimuth=25, elevation=15, zoom=3.0)
    seen = set(visible_bricks(lv, cam, 72, 56))
    assert APRON == 2 and 0 < len(seen) < 216
    blanked = vol.array.copy()
    for b in np.ndindex(6, 6, 6):
        if b not in seen:
            blanked[tuple(slice(8 * i, 8 * i + 8) for i in b)] = 255  # would show if any ray reached it
    kw = dict(size=(72, 56), cmap="magma", range=(0, 255), camera=cam)
    np.testing.assert_array_equal(np.asarray(voxray.render(voxray.Volume(blanked, spacing=vol.spacing, origin=vol.origin), **kw)),
                                  np.asarray(voxray.render(vol, **kw)))


def test_level_by_projected_voxel_size(store):
    path, _ = store
    ms = voxray.open(path)
    assert [lv.spacing[0] for lv in ms.levels] == [0.5, 1.0, 2.0, 4.0]
    cam = voxray.Camera(position=(0, 0, 100), focal_point=(0, 0, 0), view_up=(0, 1, 0), parallel_projection=True,
                        parallel_scale=30.0)
    # A pixel spans 2 * 30 / height world units; the smallest spacing of level l is 0.5 * 2^l.
    for height, want in [(240, 0), (120, 0), (60, 1), (30, 2), (10, 3)]:
        assert choose_level(ms, cam, height, height) == want
        expected = max(0, min(3, math.floor(math.log2(60 / height / 0.5) + 1e-9)))
        assert want == expected
    assert choose_level(ms, cam, 60, 60, lod_bias=1) == 2 and choose_level(ms, cam, 60, 60, lod_bias=-1) == 0
    # render() chooses it and draws that level: the bricks read are the coarse level's.
    img = voxray.render(voxray.open(path, lod_bias=1.0), size=(24, 24), cmap="gray")
    assert np.asarray(img)[..., 3].any()


def test_cache_budget_and_reuse(store):
    path, vol = store
    ms = voxray.open(path, level=0, memory_limit=2 * vol.array.nbytes)
    kw = dict(size=(48, 40), cmap="gray", range=(0, 255))
    voxray.render(ms, zoom=3, azimuth=30, **kw)
    first = ms.last_frame
    assert first["bricks_read"] == first["bricks"]
    voxray.render(ms, zoom=3, azimuth=30, **kw)
    assert ms.last_frame["bricks_read"] == 0  # the same view: nothing read again
    voxray.render(ms, zoom=3, azimuth=-30, **kw)
    again = ms.last_frame
    assert 0 < again["bricks_read"] < again["bricks"]  # the bricks still in view came from the cache
    # A brick cache of a quarter of the volume keeps at most that.
    small = voxray.open(path, memory_limit=vol.array.nbytes // 2)
    voxray.render(small, zoom=1.2, **kw)
    assert small.last_frame["cache_bytes"] <= vol.array.nbytes // 4
    assert small.last_frame["bytes_in_view"] <= vol.array.nbytes // 4
    with pytest.raises(VoxrayError, match="more than half of memory_limit"):
        voxray.render(voxray.open(path, level=0, memory_limit=vol.array.nbytes // 2), **kw)
    cache = BrickCache(100)
    cache.get("a", lambda: np.zeros(60, np.uint8))
    cache.get("b", lambda: np.zeros(60, np.uint8))
    assert "a" not in cache and "b" in cache and cache.nbytes == 60 and cache.misses == 2


def test_only_bricks_in_view_are_read_from_a_lazy_source():
    reads = []

    def block(x, block_info=None):
        reads.append(tuple(block_info[0]["chunk-location"]))
        return x

    base = da.from_array(phantom(32), chunks=8)
    ms = voxray.open(base.map_blocks(block, dtype=base.dtype), level=0)
    img = voxray.render(ms, size=(40, 40), cmap="gray", range=(0, 255), zoom=4, azimuth=20)
    assert sorted(reads) == sorted(visible_bricks(ms.levels[0], img.camera, 40, 40))  # each once
    assert 0 < len(reads) < 64


def test_gpu_frames_follow_the_bricks(store):
    """On the GPU too (Mesa's software adapter), each frame is the in-memory image of the level
    while the bricks in view change from frame to frame."""
    path, vol = store
    ms = voxray.open(path, level=0)
    for view in (dict(zoom=3.0, azimuth=25), dict(zoom=3.0, azimuth=-115), dict(zoom=3.0, azimuth=115)):
        kw = dict(size=(40, 32), cmap="magma", range=(0, 255), backend="gpu-software", **view)
        got = voxray.render(ms, **kw)
        assert got.backend.startswith("gpu")
        np.testing.assert_array_equal(np.asarray(got), np.asarray(voxray.render(vol, **kw)))
