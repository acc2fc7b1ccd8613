"""Bricks that draw nothing are not read: per-brick value ranges written by ``voxray convert``,
and a frame that leaves unread the bricks in view whose neighbourhood the colouring shows nothing
of, with the image of the in-memory render, bit for bit."""

from __future__ import annotations

import itertools

import dask.array as da
import numpy as np
import pytest

import voxray
from voxray.convert import convert
from voxray.errors import VoxrayError
from voxray.multiscale import from_pyramid
from voxray.outofcore import _neighbourhood_ranges


def phantom(n: int) -> np.ndarray:
    """A bright shell and an off-centre ball in an empty (0) box, uint8 (z, y, x)."""
    z, y, x = np.mgrid[0:n, 0:n, 0:n] / (n - 1) - 0.5
    r = np.sqrt(x**2 + y**2 + z**2)
    shell = 220 * np.exp(-(((r - 0.22) / 0.03) ** 2))
    ball = 180 * (np.sqrt((x - 0.1) ** 2 + (y + 0.05) ** 2 + z**2) < 0.06)
    out = np.maximum(shell, ball)
    return np.where(out < 4, 0, out).astype(np.uint8)


def chunk_ranges(a: np.ndarray, c: int) -> np.ndarray:
    counts = [-(-n // c) for n in a.shape]
    out = np.empty(counts + [2])
    for b in np.ndindex(*counts):
        block = a[tuple(slice(c * i, c * i + c) for i in b)]
        out[b] = block.min(), block.max()
    return out


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    a = phantom(32)
    vol = voxray.Volume(a, spacing=(0.5, 0.75, 1.0), origin=(-3.0, 2.0, 1.0))
    # Bricks of 4 voxels: a brick's neighbourhood is small next to the shell's radius.
    return convert(vol, tmp_path_factory.mktemp("ranges") / "p.ome.zarr", chunks=4, levels=2), vol


def test_convert_writes_each_levels_chunk_ranges(store):
    path, vol = store
    ms = voxray.open(path)
    assert len(ms.levels) == 2 and ms.has_brick_ranges(1)
    for lv in ms.levels:
        level = np.asarray(lv.array)
        np.testing.assert_array_equal(ms.brick_ranges(lv.index), chunk_ranges(level, 4))
    # A mean-downsampled level's values lie within its finer cells' values: the coarse brick's
    # range lies within the union of the fine bricks it covers.
    fine, coarse = ms.brick_ranges(0), ms.brick_ranges(1)
    assert coarse[..., 0].min() >= fine[..., 0].min() and coarse[..., 1].max() <= fine[..., 1].max()


def test_neighbourhood_ranges():
    r = np.zeros((3, 1, 2, 2))
    r[0, 0, 0] = (5, 9)
    r[2, 0, 1] = (-1, 0)
    hull = _neighbourhood_ranges(r)
    np.testing.assert_array_equal(hull[1, 0, 1], (-1, 9))  # touches both
    np.testing.assert_array_equal(hull[0, 0, 1], (0, 9))  # (2, 0, 1) is two bricks away
    np.testing.assert_array_equal(hull[2, 0, 0], (-1, 0))


CASES = [
    dict(range=(120, 255), zoom=1.5, azimuth=25, elevation=15),
    dict(range=(120, 255), zoom=2.5, azimuth=-60, elevation=-30, shade=True),
    dict(range=(0, 255), opacity=[(0, 0), (150, 0), (200, 0.8)], gradient_opacity=[(0, 0.2), (40, 1)], zoom=1.2,
         classify_first=True),
    dict(range=(60, 255), zoom=1.3, parallel=True, elevation=80, interpolation="nearest"),
]


@pytest.mark.parametrize("case", CASES)
def test_transparent_bricks_are_not_read_and_the_image_is_the_same(store, case):
    path, vol = store
    ms = voxray.open(path, level=0)
    kw = dict(size=(48, 40), cmap="magma", **case)
    got = np.asarray(voxray.render(ms, **kw))
    frame = ms.last_frame
    assert frame["bricks_skipped"] > 0.25 * frame["bricks"]
    assert frame["bricks_read"] + frame["bricks_skipped"] == frame["bricks"]
    want = np.asarray(voxray.render(vol, **kw))
    assert want[..., 3].any()
    np.testing.assert_array_equal(got, want)


def test_the_rule_looks_at_the_neighbours(store):
    """A brick whose own values are transparent but whose neighbour's are not is read: its voxels
    blend into the neighbour's samples. With only the bricks' own ranges, the image would differ."""
    path, vol = store
    ms = voxray.open(path, level=0)
    voxray.render(ms, size=(48, 40), cmap="magma", range=(120, 255), zoom=1.5)
    _, filled, _, _ = ms._frames._frames[(0, 0)]
    own = ms.brick_ranges(0)
    hull = _neighbourhood_ranges(own)
    assert filled and all(hull[b][1] < 120 for b in filled)
    lonely = [b for b in itertools.product(range(8), repeat=3) if own[b][1] < 120 <= hull[b][1]]
    assert lonely and not set(lonely) & set(filled)


def test_labels_skip_bricks_of_hidden_ids(tmp_path):
    a = np.zeros((32, 32, 32), np.uint8)
    a[4:14, 6:20, 5:15] = 3
    a[18:28, 16:26, 12:30] = 7
    vol = voxray.Volume(a)
    path = convert(vol, tmp_path / "l.ome.zarr", chunks=8, labels=True)
    table = voxray.LabelTable({3: (1, 0, 0), 7: (0, 1, 0)})
    ms = voxray.open(path, level=0)
    got = np.asarray(voxray.render(ms, labels=table, size=(48, 48), azimuth=30, elevation=20))
    # Every brick is in view; those whose neighbourhood holds only the hidden background 0 are
    # left unread.
    empty = _neighbourhood_ranges(chunk_ranges(a, 8))[..., 1] == 0
    assert ms.last_frame["bricks"] == 64 and ms.last_frame["bricks_skipped"] == empty.sum() > 0
    np.testing.assert_array_equal(got, np.asarray(voxray.render(vol, labels=table, size=(48, 48), azimuth=30,
                                                                elevation=20)))


def test_what_is_not_skipped(store):
    """MIP reads transparent values too; a colouring that depends on the voxels read (colour
    only) is not known before reading; a store without ranges reads every brick in view."""
    path, vol = store
    ms = voxray.open(path, level=0)
    voxray.render(ms, size=(32, 32), cmap="magma", range=(120, 255), blend="mip")
    assert ms.last_frame["bricks_skipped"] == 0
    voxray.render(ms, size=(32, 32), color=[(0, 0, 0, 0), (255, 1, 1, 1)], azimuth=90)
    assert ms.last_frame["bricks_skipped"] == 0
    plain = voxray.open(da.from_array(vol.array, chunks=8))
    voxray.render(plain, size=(32, 32), cmap="magma", range=(120, 255))
    assert plain.brick_ranges(0) is None and plain.last_frame["bricks_skipped"] == 0
    assert plain.last_frame["bricks_read"] == plain.last_frame["bricks"]


def test_from_pyramid_ranges_and_bad_ones():
    a = phantom(32)
    ranges = chunk_ranges(a, 4)
    ms = from_pyramid([da.from_array(a, chunks=4)], brick_ranges=[lambda: ranges], level=0)
    voxray.render(ms, size=(32, 32), cmap="gray", range=(150, 255))
    assert ms.last_frame["bricks_skipped"] > 0
    bad = from_pyramid([da.from_array(a, chunks=4)], brick_ranges=[ranges[:2]])
    with pytest.raises(VoxrayError, match=r"brick_ranges has shape \(2, 8, 8, 2\).*need \(8, 8, 8, 2\)"):
        bad.brick_ranges(0)
    with pytest.raises(VoxrayError, match="brick_ranges has 2 entries for 1 level"):
        from_pyramid([da.from_array(a, chunks=4)], brick_ranges=[None, None])
