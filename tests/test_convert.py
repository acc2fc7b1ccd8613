"""voxray convert / voxray.convert.convert: OME-Zarr pyramids (mean for data, mode for labels),
their placement, bounded memory, atomic writes; voxray info of a store."""

from __future__ import annotations

import os
import tracemalloc

import numpy as np
import pytest

import voxray
from voxray.convert import convert, downsample_mean, downsample_mode
from voxray.errors import VoxrayError


def reference_half(a: np.ndarray, reduce) -> np.ndarray:
    """Level l+1 of ``a`` computed directly: edge-pad each odd axis, reduce every 2x2x2 cell."""
    a = np.pad(a, [(0, n % 2) for n in a.shape], mode="edge")
    z, y, x = (n // 2 for n in a.shape)
    out = np.empty((z, y, x), a.dtype)
    for k, j, i in np.ndindex(z, y, x):
        out[k, j, i] = reduce(a[2 * k:2 * k + 2, 2 * j:2 * j + 2, 2 * i:2 * i + 2].ravel())
    return out


def mean_of(cell):
    return np.rint(cell.astype(np.float64).mean())


def mode_of(cell):
    values, counts = np.unique(cell, return_counts=True)
    return values[counts.argmax()]  # np.unique sorts: the smallest among ties


def test_downsampling_rules():
    rng = np.random.default_rng(3)
    data = rng.integers(0, 60000, size=(7, 6, 5), dtype=np.uint16)
    np.testing.assert_array_equal(downsample_mean(data), reference_half(data, mean_of))
    labels = rng.integers(0, 4, size=(9, 4, 7), dtype=np.uint8)
    got = downsample_mode(labels)
    np.testing.assert_array_equal(got, reference_half(labels, mode_of))
    assert set(np.unique(got)) <= set(np.unique(labels))  # never an averaged id
    floats = rng.random((4, 4, 4), dtype=np.float32)
    assert downsample_mean(floats).dtype == np.float32


def test_pyramid_levels_placement_and_labels(tmp_path):
    rng = np.random.default_rng(0)
    a = rng.integers(0, 1000, size=(13, 10, 9), dtype=np.uint16)
    vol = voxray.Volume(a, spacing=(0.5, 1.0, 2.0), origin=(10.0, -5.0, 3.0))
    out = convert(vol, tmp_path / "a.ome.zarr", chunks=4)
    ms = voxray.open(out)
    assert [lv.shape for lv in ms.levels] == [(13, 10, 9), (7, 5, 5), (4, 3, 3)]  # until 4 voxels
    assert all(lv.chunks == tuple(min(4, n) for n in lv.shape) for lv in ms.levels)
    level = a
    for lv in ms.levels:
        f = 2 ** lv.index
        assert lv.spacing == (0.5 * f, 1.0 * f, 2.0 * f)
        # The first voxel of level l is the centre of level 0's first 2^l cell.
        assert lv.origin == pytest.approx((10.0 + 0.5 * (f - 1) / 2, -5.0 + (f - 1) / 2, 3.0 + 2.0 * (f - 1) / 2))
        np.testing.assert_array_equal(ms.volume(lv.index).array, level)
        level = reference_half(level, mean_of)
    assert ms.volume(0).bounds == vol.bounds
    assert ms.label_table is None
    seg = (a % 5).astype(np.uint8)
    labels = voxray.open(convert(voxray.Volume(seg), tmp_path / "l.ome.zarr", chunks=8, levels=2, labels=True))
    assert len(labels.levels) == 2 and labels.label_table is not None
    np.testing.assert_array_equal(labels.volume(1).array, reference_half(seg, mode_of))


def test_streaming_holds_chunks_not_the_volume(tmp_path):
    a = np.random.default_rng(1).random((128, 128, 128), dtype=np.float32)  # 8 MiB
    (tmp_path / "a.raw").write_bytes(a.tobytes())
    (tmp_path / "a.mhd").write_text("NDims = 3\nDimSize = 128 128 128\nElementType = MET_FLOAT\nElementSpacing = 1 1 1\n"
                                    "ElementByteOrderMSB = False\nElementDataFile = a.raw\n")
    source = voxray.read(tmp_path / "a.mhd")  # memory-mapped
    convert(voxray.Volume(np.zeros((2, 2, 2), np.float32)), tmp_path / "warm.ome.zarr")  # the imports, outside the measure
    tracemalloc.start()
    try:
        convert(source, tmp_path / "a.ome.zarr", chunks=32)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < a.nbytes / 2, peak  # a 32^3 chunk (128 KiB) and its 64^3 source at a time
    np.testing.assert_array_equal(voxray.open(tmp_path / "a.ome.zarr").volume(0).array, a)


def test_atomic_and_overwrite(tmp_path):
    vol = voxray.Volume(np.arange(512, dtype=np.uint16).reshape(8, 8, 8))
    target = tmp_path / "v.ome.zarr"

    def fail_half_way(done, total):
        if done == total // 2:
            raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError, match="interrupted"):
        convert(vol, target, chunks=2, progress=fail_half_way)
    assert os.listdir(tmp_path) == []  # neither the target nor a temporary
    convert(vol, target, chunks=4)
    with pytest.raises(VoxrayError, match="exists; remove it first"):
        convert(vol, target)
    with pytest.raises(RuntimeError):
        convert(voxray.Volume(np.zeros((8, 8, 8), np.uint8)), target, chunks=2, overwrite=True, progress=fail_half_way)
    np.testing.assert_array_equal(voxray.read(target).array, vol.array)  # the old store is intact
    convert(voxray.Volume(np.zeros((8, 8, 8), np.uint8)), target, overwrite=True)
    assert voxray.read(target).dtype == np.uint8 and os.listdir(tmp_path) == ["v.ome.zarr"]
    with pytest.raises(VoxrayError, match="chunks=0"):
        convert(vol, tmp_path / "w.ome.zarr", chunks=0)
    with pytest.raises(VoxrayError, match="direction other than the identity"):
        convert(voxray.Volume(vol.array, direction=np.diag([-1.0, 1, 1])), tmp_path / "w.ome.zarr")


def test_cli_convert_info_render(tmp_path, shared_data):
    from typer.testing import CliRunner

    from voxray.cli import app

    src = shared_data / "vtk-headsq-ct" / "quarter.nhdr"
    out = tmp_path / "ct.ome.zarr"
    run = lambda *args: CliRunner().invoke(app, [str(a) for a in args])  # noqa: E731
    done = run("convert", src, "-o", out, "--chunks", "32", "--levels", "3")
    assert done.exit_code == 0, done.output
    assert f"wrote {out}" in done.output
    info = run("info", out)
    assert info.exit_code == 0, info.output
    assert "levels:    3" in info.output
    assert "0: 64 x 64 x 93" in info.output and "chunks 32 x 32 x 32" in info.output
    assert "(12 bricks, ranges)" in info.output and "(1 bricks, ranges)" in info.output
    assert "1: 32 x 32 x 47" in info.output and "2: 16 x 16 x 24" in info.output
    assert "spacing (6.4, 6.4, 3)  origin (1.6, 1.6, 0.75)" in info.output
    again = run("convert", src, "-o", out)
    assert again.exit_code == 2 and "exists" in again.output
    np.testing.assert_array_equal(voxray.read(out).array, voxray.read(src).array)
    # voxray render of the store at level 0 is the in-memory image (colours over the coarsest
    # level's range, the default of a frame).
    png = tmp_path / "ct.png"
    drawn = run("render", out, "-o", png, "--size", "48x40", "--level", "0", "--azimuth", "30", "--zoom", "2")
    assert drawn.exit_code == 0, drawn.output
    assert "level 0 of 3: 12 bricks in view, " in drawn.output
    want = voxray.render(voxray.read(src), cmap="gray", range=voxray.open(out).range, size=(48, 40), azimuth=30, zoom=2)
    from PIL import Image as PILImage

    with PILImage.open(png) as im:
        np.testing.assert_array_equal(np.asarray(im), np.asarray(want))
    refused = run("render", src, "-o", png, "--level", "1")
    assert refused.exit_code == 2 and "--level" in refused.output
