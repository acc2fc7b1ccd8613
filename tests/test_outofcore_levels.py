"""Per-brick levels: a frame whose view spans depths draws its near bricks from fine levels and
its far ones from coarse levels (outofcore.plan_bricks), each sample from exactly one level."""

from __future__ import annotations

import numpy as np
import pytest

import voxray
from voxray.convert import convert
from voxray.outofcore import plan_bricks

# Looking down the long (z) axis of a 32x32x256 volume from just before its first slice: at 32x32
# pixels a voxel of level 0 projects to a pixel 60 voxels in, one of level 1 at 120, of level 2 at 240.
CAMERA = dict(position=(15.5, 15.5, -20.0), focal_point=(15.5, 15.5, 128.0), view_up=(0, 1, 0))
FAINT = dict(cmap="viridis", range=(0, 255), opacity=voxray.OpacityTF.ramp(0, 255, hi_opacity=0.01))


@pytest.fixture(scope="module")
def long_store(tmp_path_factory):
    z, y, x = np.mgrid[0:256, 0:32, 0:32]
    a = np.clip(128 + 100 * np.sin(z / 9.0) * np.cos(x / 5.0) * np.cos(y / 4.0), 0, 255).astype(np.uint8)
    vol = voxray.Volume(a)
    return convert(vol, tmp_path_factory.mktemp("levels") / "long.ome.zarr", chunks=8), vol


def _err(a, b):
    d = np.abs(np.asarray(a, float) - np.asarray(b, float))
    return d.mean(), d.max()


def test_near_bricks_fine_far_bricks_coarse(long_store):
    path, _ = long_store
    ms = voxray.open(path)
    plan = plan_bricks(ms, voxray.Camera(**CAMERA), 32, 32)
    along_z = plan.owner[:, 1, 1].astype(int) - 1  # the level drawing each level-0 brick along the axis
    assert along_z[0] == 0 and along_z[-1] >= 2 and np.all(np.diff(along_z) >= 0)
    # Each brick from the coarsest level whose voxel projects to at most a pixel at the brick's
    # nearest point (its box grown by the apron of 3 voxels, 8b + 20 - 3 away; level 0 where
    # even its voxels are larger), as choose_level's rule says for the whole view.
    pixel = 2 * np.tan(np.radians(30 / 2)) * (8 * np.arange(32) - 3 + 20) / 32
    assert np.all(2.0 ** along_z <= np.maximum(pixel, 1.0) + 1e-9) and np.all(2.0 ** (along_z + 1) > pixel)
    # Fewer bytes than drawing the whole view from level 0.
    level0 = voxray.open(path, level=0)
    voxray.render(level0, camera=voxray.Camera(**CAMERA), size=(32, 32), **FAINT)
    assert plan.nbytes < level0.last_frame["bytes_in_view"] / 1.5


@pytest.mark.parametrize("drawing", [FAINT, dict(cmap="viridis", range=(0, 255), blend="mip")], ids=["composite", "mip"])
def test_a_mixed_frame_lies_within_its_levels_errors(long_store, drawing):
    path, vol = long_store
    cam = voxray.Camera(**CAMERA)
    ms = voxray.open(path)
    img = voxray.render(ms, camera=cam, size=(32, 32), **drawing)
    assert sorted(ms.last_frame["levels_drawn"]) == [0, 1, 2]
    # A hidden owner layer masks each level to the bricks it draws: each sample from one level.
    layers = ms.frame_layers(cam, 32, 32, **drawing)
    assert [layer.visible for layer in layers] == [True, True, True, False]
    truth = voxray.render(vol, camera=cam, size=(32, 32), **drawing)
    mean, top = _err(img, truth)
    mean1, _ = _err(voxray.render(voxray.open(path, level=1), camera=cam, size=(32, 32), **drawing), truth)
    _, top2 = _err(voxray.render(voxray.open(path, level=2), camera=cam, size=(32, 32), **drawing), truth)
    # The seam bound: no pixel further from the level-0 image than the coarsest level drawn is,
    # and on the whole closer than level 1 alone.
    assert top <= top2 and mean < 0.5 * mean1


def test_one_level_in_view_is_that_levels_render_bit_for_bit(long_store):
    path, vol = long_store
    # From the side, 400 away: every brick at 384-416, level 2 throughout.
    cam = voxray.Camera(position=(415.5, 15.5, 128.0), focal_point=(15.5, 15.5, 128.0), view_up=(0, 1, 0))
    ms = voxray.open(path)
    img = voxray.render(ms, camera=cam, size=(32, 32), **FAINT)
    (level,) = ms.last_frame["levels_drawn"]
    assert level > 0
    same = voxray.render(ms.volume(level), camera=cam, size=(32, 32), **FAINT)
    assert np.array_equal(np.asarray(img), np.asarray(same))


def test_a_level_too_large_for_one_array_is_held_as_the_window_of_its_bricks(long_store, monkeypatch):
    # A level larger than FULL_LEVEL_BYTES (a quarter of the machine's memory: 16384^3 uint8 is 4 TiB,
    # which the OS refuses to reserve even untouched) is held as the bounding box of its bricks.
    import voxray.outofcore as outofcore

    path, _ = long_store
    side = voxray.Camera(position=(15.5, 90.0, 100.0), focal_point=(15.5, 15.5, 100.0), view_up=(0, 0, 1))
    for cam, level in ((voxray.Camera(**CAMERA), None), (side, 0)):
        whole = voxray.render(voxray.open(path, level=level), camera=cam, size=(32, 32), **FAINT)
        monkeypatch.setattr(outofcore, "FULL_LEVEL_BYTES", 1000)
        ms = voxray.open(path, level=level)
        img = voxray.render(ms, camera=cam, size=(32, 32), **FAINT)
        drawn = [layer.volume for layer in ms.frame_layers(cam, 32, 32, **FAINT) if layer.visible]
        assert any(v.dims[2] < 256 for v in drawn)  # windows, not the levels' shapes
        # The rays enter these windows where they entered the whole level (the same sample grid).
        assert np.array_equal(np.asarray(img), np.asarray(whole))
        monkeypatch.undo()


def test_each_level_reads_the_bricks_its_leaves_meet(long_store):
    """plan_bricks (one vectorised pass per level) against the definition, leaf by leaf: a brick
    of the leaf's level is read when its box grown by the apron meets the leaf's block (in the
    level's voxel indices) and the frustum."""
    from voxray.outofcore import APRON, visible_bricks

    path, _ = long_store
    ms = voxray.open(path)
    cam = voxray.Camera(position=(40.0, 30.0, -20.0), focal_point=(15.5, 15.5, 128.0), view_up=(0, 1, 0))
    plan = plan_bricks(ms, cam, 32, 32)
    assert len(plan.levels) >= 2
    fine = ms.levels[0]
    for level, frame in plan.plans.items():
        lv = ms.levels[level]
        in_view = set(visible_bricks(lv, cam, 32, 32))
        expected = set()
        for block, leaf_level in plan.leaves:
            if leaf_level != level:
                continue
            # The block's extent in world units (x, y, z), from its first voxel's lower face to
            # its last voxel's upper face, in the level's voxel indices, grown by the apron.
            first = [fine.origin[a] + (block[4 - 2 * a] * fine.chunks[2 - a] - 0.5) * fine.spacing[a] for a in range(3)]
            end = [fine.origin[a] + (min(block[5 - 2 * a] * fine.chunks[2 - a], fine.shape[2 - a]) - 0.5) * fine.spacing[a]
                   for a in range(3)]
            lo = [np.floor((first[a] - lv.origin[a]) / lv.spacing[a]) - APRON for a in range(3)]
            hi = [np.ceil((end[a] - lv.origin[a]) / lv.spacing[a]) + APRON for a in range(3)]
            for brick in in_view:  # (z, y, x)
                meets = all(brick[2 - a] * lv.chunks[2 - a] <= hi[a] and (brick[2 - a] + 1) * lv.chunks[2 - a] - 1 >= lo[a]
                            for a in range(3))
                if meets:
                    expected.add(brick)
        assert frame.bricks == sorted(expected), level


def test_the_budget_counts_the_pages_a_frames_bricks_touch():
    """A level's frame array is z-y-x across its whole width, so a brick written into it touches
    the pages of its rows across that width (and the bricks beside it along x share them): the
    plan counts those bytes, not the bricks' own, against memory_limit."""
    from types import SimpleNamespace

    from voxray.outofcore import _held_bytes

    lv = SimpleNamespace(shape=(64, 64, 64), chunks=(16, 16, 16), dtype=np.dtype(np.uint16), nbytes=64**3 * 2)
    row_slab = 16 * 16 * 64 * 2  # one (z, y) row of bricks across the width
    assert _held_bytes(lv, [(0, 0, 0)]) == row_slab
    assert _held_bytes(lv, [(0, 0, 0), (0, 0, 3)]) == row_slab  # side by side along x: the same pages
    assert _held_bytes(lv, [(0, 0, 0), (0, 1, 0), (2, 1, 1)]) == 3 * row_slab
    every = [(z, y, x) for z in range(4) for y in range(4) for x in range(4)]
    assert _held_bytes(lv, every) == 64**3 * 2  # at most the array



def test_a_new_frame_is_built_after_the_last_ones_arrays_are_dropped(long_store, monkeypatch):
    """Two frames' arrays never coexist: when the view moves, every last-frame array that is not
    reused as it is gets dropped (its kept bricks copied out, the others cached) before any new one is made;
    the new frame equals a fresh render bit for bit."""
    import types
    import weakref

    from voxray import outofcore

    path, _ = long_store
    ms = voxray.open(path)
    cam = voxray.Camera(**CAMERA)
    voxray.render(ms, camera=cam, size=(32, 32), **FAINT)
    def root(a):  # the array that owns the memory (stored_array may be a view of it)
        while isinstance(a.base, np.ndarray):
            a = a.base
        return a

    old = [weakref.ref(root(v[2].stored_array)) for v in ms._frames._frames.values()]
    assert all(r() is not None for r in old)
    assert len(old) >= 2
    alive_at_alloc = []

    def zeros(*args, **kwargs):
        import sys

        if sys._getframe(1).f_code.co_name == "_volume":  # a frame's array (not the plan's grids)
            alive_at_alloc.append({id(r()) for r in old if r() is not None})
        return np.zeros(*args, **kwargs)

    monkeypatch.setattr(outofcore, "np", types.SimpleNamespace(**{**vars(np), "zeros": zeros}))
    moved = voxray.Camera(position=(18.0, 12.0, -24.0), focal_point=(15.5, 15.5, 128.0), view_up=(0, 1, 0))
    img = voxray.render(ms, camera=moved, size=(32, 32), **FAINT)
    monkeypatch.undo()
    # Alive while a new array is made: only the old arrays the new frame reuses as they are.
    reused = {id(root(v[2].stored_array)) for v in ms._frames._frames.values()}
    assert alive_at_alloc and all(alive <= reused for alive in alive_at_alloc), (alive_at_alloc, reused)
    fresh = voxray.render(voxray.open(path), camera=moved, size=(32, 32), **FAINT)
    assert np.array_equal(np.asarray(img), np.asarray(fresh))


def test_an_orbit_keeps_the_seam_bound_in_every_frame(long_store):
    """Popping: along an orbit the bricks change level from frame to frame; every frame stays
    within the seam bound of a static one (no pixel further from level 0's image than level 2's
    image is, the mean under half of level 1's), and consecutive frames differ from each other no
    more than the level-0 renders of the same two views do plus that bound."""
    path, vol = long_store
    ms = voxray.open(path)
    previous = None
    for azimuth in (0.0, 6.0, 12.0, 18.0):
        cam = voxray.Camera(**CAMERA).orbit(azimuth=azimuth)
        img = np.asarray(voxray.render(ms, camera=cam, size=(32, 32), **FAINT), float)
        assert len(ms.last_frame["levels_drawn"]) >= 2
        truth = np.asarray(voxray.render(vol, camera=cam, size=(32, 32), **FAINT), float)
        mean, top = _err(img, truth)
        mean1, _ = _err(voxray.render(voxray.open(path, level=1), camera=cam, size=(32, 32), **FAINT), truth)
        _, top2 = _err(voxray.render(voxray.open(path, level=2), camera=cam, size=(32, 32), **FAINT), truth)
        assert top <= top2 and mean < 0.5 * mean1, azimuth
        if previous is not None:
            step, step_truth = np.abs(img - previous[0]).max(), np.abs(truth - previous[1]).max()
            assert step <= step_truth + top2, azimuth
        previous = (img, truth)
