"""Lazy inputs (voxray.open): OME-Zarr 0.4 and 0.5, plain Zarr, Dask, np.memmap, memory-mapped
.mhd/.nhdr, a store served over HTTP; and the errors of bad stores."""

from __future__ import annotations

import http.server
import json
import os
import shutil
import socket
import threading
import time
import warnings
from functools import partial
from pathlib import Path

import dask.array as da
import numpy as np
import pytest
import zarr
from ome_zarr.format import FormatV04

import voxray
from voxray import io as vio
from voxray.errors import VoxrayError

with warnings.catch_warnings():  # ome-zarr 0.18's writer makes a deprecated Scaler when imported
    warnings.simplefilter("ignore", DeprecationWarning)
    from ome_zarr.writer import write_multiscale, write_multiscale_labels

SMALL = dict(size=(40, 32), azimuth=30, elevation=20)
# Level 0 (z, y, x) of the test pyramid, and its transformations: anisotropic, shifted.
A0 = (np.arange(16 * 12 * 8, dtype=np.uint16).reshape(16, 12, 8) * 7) % 1000
A1 = A0[::2, ::2, ::2].copy()
SCALES = ([2.0, 0.5, 0.25], [4.0, 1.0, 0.5])  # z, y, x
SHIFTS = ([1.0, 2.0, 3.0], [2.0, 2.25, 3.125])
COLORS = [{"label-value": 1, "rgba": [255, 0, 0, 128]}, {"label-value": 2, "rgba": [0, 255, 0, 255]}]


def transforms(n=2):
    return [[{"type": "scale", "scale": SCALES[i]}, {"type": "translation", "translation": SHIFTS[i]}] for i in range(n)]


def write_v04(path: Path) -> Path:
    """An NGFF 0.4 pyramid (Zarr v2) of A0 with a label image, by ome-zarr's own writer."""
    group = zarr.open_group(str(path), mode="w", zarr_format=2)
    with warnings.catch_warnings():  # explicit transformations (deprecated for `scale` in 0.18) give a translation
        warnings.simplefilter("ignore", DeprecationWarning)
        _write_v04(group)
    return path


def _write_v04(group) -> None:
    write_multiscale([A0, A1], group, fmt=FormatV04(), axes=["z", "y", "x"], coordinate_transformations=transforms(),
                     storage_options={"chunks": (4, 4, 4)})
    labels = (A0 % 3).astype(np.uint8)
    write_multiscale_labels([labels, labels[::2, ::2, ::2]], group, "cells", fmt=FormatV04(), axes=["z", "y", "x"],
                            coordinate_transformations=transforms(), label_metadata={"colors": COLORS})


def write_v05(path: Path, data: np.ndarray) -> Path:
    """An NGFF 0.5 image (Zarr v3, metadata under "ome"), written by hand: ome-zarr 0.18 does not
    write 0.5. ``data`` is (t, c, z, y, x); one level."""
    root = zarr.open_group(str(path), mode="w", zarr_format=3)
    arr = root.create_array("0", shape=data.shape, dtype=data.dtype, chunks=(1, 1, 4, 4, 4), fill_value=0)
    arr[...] = data
    axes = [{"name": "t", "type": "time", "unit": "second"}, {"name": "c", "type": "channel"},
            {"name": "z", "type": "space", "unit": "micrometer"}, {"name": "y", "type": "space", "unit": "micrometer"},
            {"name": "x", "type": "space", "unit": "micrometer"}]
    root.attrs["ome"] = {
        "version": "0.5",
        "multiscales": [{"name": "cells5d", "axes": axes, "datasets": [{"path": "0", "coordinateTransformations": [
            {"type": "scale", "scale": [1.0, 1.0, 1.5, 0.5, 0.25]},
            {"type": "translation", "translation": [0.0, 0.0, -1.0, 0.0, 10.0]}]}]}],
        "omero": {"channels": [{"label": "nuclei", "color": "0000FF", "window": {"start": 0, "end": 500}},
                               {"label": "membrane", "color": "FF8000", "window": {"start": 100, "end": 900}}]},
    }
    return path


def expected_bounds(shape_zyx, scale_zyx, shift_zyx):
    out = []
    for axis in (2, 1, 0):  # x, y, z
        lo = shift_zyx[axis]
        out += [lo, lo + (shape_zyx[axis] - 1) * scale_zyx[axis]]
    return tuple(out)


# --------------------------------------------------------------------------
# OME-Zarr 0.4 (ome-zarr's writer) and 0.5 (by hand)
# --------------------------------------------------------------------------


def test_ngff04_levels_geometry_and_labels(tmp_path):
    ms = voxray.open(write_v04(tmp_path / "img.ome.zarr"))
    assert [lv.shape for lv in ms.levels] == [A0.shape, A1.shape]
    assert ms.levels[0].chunks == (4, 4, 4) and ms.levels[0].dtype == np.uint16
    for n, lv in enumerate(ms.levels):
        assert lv.spacing == tuple(SCALES[n][::-1]) and lv.origin == tuple(SHIFTS[n][::-1])
        vol = ms.volume(n)
        assert vol.bounds == pytest.approx(expected_bounds(lv.shape, SCALES[n], SHIFTS[n]), abs=0)
        np.testing.assert_array_equal(vol.array, [A0, A1][n])
    # The finest level within the budget: A0 holds 3072 bytes, A1 384.
    assert voxray.open(tmp_path / "img.ome.zarr", memory_limit=3072).pick_level() == 0
    assert voxray.open(tmp_path / "img.ome.zarr", memory_limit=3071).pick_level() == 1
    with pytest.raises(VoxrayError, match="memory_limit=100 bytes"):
        voxray.open(tmp_path / "img.ome.zarr", memory_limit=100).volume()
    # The label image, with its image-label colours (alpha -> opacity; 0 is the background).
    cells = ms.labels["cells"]
    assert cells.label_table.rgba(1) == (1.0, 0.0, 0.0, pytest.approx(128 / 255))
    assert cells.label_table.rgba(2) == (0.0, 1.0, 0.0, 1.0)
    assert cells.label_table.rgba(0)[3] == 0.0
    np.testing.assert_array_equal(cells.volume().array, A0 % 3)


def test_ngff04_render_equals_in_memory_volume(tmp_path):
    ms = voxray.open(write_v04(tmp_path / "img.ome.zarr"), level=0)
    mem = voxray.Volume(A0, spacing=SCALES[0][::-1], origin=SHIFTS[0][::-1])
    want = np.asarray(voxray.render(mem, cmap="viridis", range=(0, 999), **SMALL))
    assert want[..., 3].any()
    np.testing.assert_array_equal(np.asarray(voxray.render(ms, cmap="viridis", range=(0, 999), **SMALL)), want)
    assert ms.last_frame["level"] == 0
    # Without a range a frame colours over the coarsest level's value range (stable as bricks
    # come and go); a whole level read with Multiscale.layers colours over its own.
    lo, hi = float(A1.min()), float(A1.max())
    np.testing.assert_array_equal(np.asarray(voxray.render(ms, cmap="viridis", **SMALL)),
                                  np.asarray(voxray.render(mem, cmap="viridis", range=(lo, hi), **SMALL)))
    np.testing.assert_array_equal(np.asarray(voxray.render(ms.layers(0, cmap="viridis"), **SMALL)),
                                  np.asarray(voxray.render(mem, cmap="viridis", **SMALL)))
    # read() of the store is the finest level.
    np.testing.assert_array_equal(voxray.read(tmp_path / "img.ome.zarr").array, A0)
    # The label image renders with its own colours by default.
    labels = voxray.LabelTable({1: (255, 0, 0), 2: (0, 255, 0)}, scale=255).set_opacity(1, 128 / 255)
    want = np.asarray(voxray.render(voxray.Volume((A0 % 3).astype(np.uint8), spacing=SCALES[0][::-1],
                                                  origin=SHIFTS[0][::-1]), labels=labels, **SMALL))
    np.testing.assert_array_equal(np.asarray(voxray.render(ms.labels["cells"].layers(0), **SMALL)), want)
    # Unpinned, this view draws level 1 (a pixel is wider than level 1's smallest spacing): the
    # image of level 1 in memory under the same camera (the reset camera of level 0's bounds).
    free = voxray.open(tmp_path / "img.ome.zarr")
    got = voxray.render(free, cmap="viridis", range=(0, 999), **SMALL)
    assert free.last_frame["level"] == 1
    level1 = voxray.Volume(A1, spacing=SCALES[1][::-1], origin=SHIFTS[1][::-1])
    np.testing.assert_array_equal(np.asarray(got), np.asarray(voxray.render(level1, cmap="viridis", range=(0, 999),
                                                                            camera=got.camera, size=SMALL["size"])))


def test_ngff05_time_and_channels_as_layers(tmp_path):
    data = np.random.default_rng(1).integers(0, 1000, size=(3, 2, 8, 8, 8), dtype=np.uint16)
    path = write_v05(tmp_path / "t.ome.zarr", data)
    ms = voxray.open(path, time=2)
    assert ms.channels == ("nuclei", "membrane") and ms.time_points == 3
    assert [a[:2] for a in ms.axes] == [("t", "time"), ("c", "channel"), ("z", "space"), ("y", "space"), ("x", "space")]
    vol = ms.volume(channel="membrane")
    np.testing.assert_array_equal(vol.array, data[2, 1])
    assert vol.spacing == (0.25, 0.5, 1.5) and vol.origin == (10.0, 0.0, -1.0)
    assert vol.bounds == pytest.approx(expected_bounds((8, 8, 8), [1.5, 0.5, 0.25], [-1.0, 0.0, 10.0]), abs=0)
    # Every channel a layer of one scene, coloured by its omero colour over its window.
    layers = []
    for c, (lo, hi, rgb) in enumerate([(0, 500, (0, 0, 1)), (100, 900, (1, 128 / 255, 0))]):
        v = voxray.Volume(data[2, c], spacing=vol.spacing, origin=vol.origin)
        layers.append(voxray.Layer(v, color=voxray.ColorTF([(lo, 0, 0, 0), (hi, *rgb)]), opacity=voxray.OpacityTF.ramp(lo, hi)))
    want = np.asarray(voxray.render(layers, **SMALL))
    assert want[..., 2].any() and want[..., 0].any()
    np.testing.assert_array_equal(np.asarray(voxray.render(ms, **SMALL)), want)
    with pytest.raises(VoxrayError, match="3 time point"):
        voxray.open(path, time=3)
    with pytest.raises(VoxrayError, match="'nuclei', 'membrane'"):
        voxray.open(path, channel="dapi")
    with pytest.raises(VoxrayError, match="2 channels"):
        voxray.read(path)


# --------------------------------------------------------------------------
# Plain Zarr, Dask, memmap
# --------------------------------------------------------------------------


def test_plain_zarr_array_and_group(tmp_path):
    a = zarr.create_array(str(tmp_path / "plain.zarr"), shape=(6, 5, 4), chunks=(2, 2, 2), dtype="float32", zarr_format=2)
    a[...] = np.arange(120, dtype=np.float32).reshape(6, 5, 4)
    ms = voxray.open(tmp_path / "plain.zarr")
    assert len(ms.levels) == 1 and ms.levels[0].spacing == (1.0, 1.0, 1.0)
    np.testing.assert_array_equal(voxray.read(tmp_path / "plain.zarr").array, a[...])
    group = zarr.open_group(str(tmp_path / "g.zarr"), mode="w", zarr_format=3)
    group.create_array("only", shape=(3, 3, 3), dtype="uint8")[...] = 5
    assert voxray.read(tmp_path / "g.zarr").range == (5.0, 5.0)
    group.create_array("second", shape=(3, 3, 3), dtype="uint8")
    with pytest.raises(VoxrayError, match="only, second"):
        voxray.open(tmp_path / "g.zarr")
    # A Zarr array given directly to Volume is read once.
    np.testing.assert_array_equal(voxray.Volume(zarr.open_array(str(tmp_path / "plain.zarr"), mode="r")).array, a[...])


def test_dask_and_memmap_volumes(tmp_path):
    a = np.random.default_rng(0).random((10, 9, 8), dtype=np.float32)
    lazy = da.from_array(a, chunks=(3, 4, 5))
    vol = voxray.Volume(lazy, spacing=(1, 2, 3))
    np.testing.assert_array_equal(vol.array, a)
    want = np.asarray(voxray.render(voxray.Volume(a, spacing=(1, 2, 3)), **SMALL))
    np.testing.assert_array_equal(np.asarray(voxray.render(vol, **SMALL)), want)
    a.tofile(tmp_path / "a.raw")
    mm = np.memmap(tmp_path / "a.raw", dtype=np.float32, mode="r", shape=a.shape)
    vol = voxray.Volume(mm, spacing=(1, 2, 3))
    assert np.shares_memory(vol.stored_array, mm)  # referenced, not copied
    np.testing.assert_array_equal(np.asarray(voxray.render(vol, **SMALL)), want)
    # 5-D Dask: time and channel picked.
    five = da.from_array(np.stack([np.stack([a, a * 2])] * 2), chunks=(1, 1, 5, 5, 5))
    np.testing.assert_array_equal(voxray.open(five, time=1, channel=1).volume().array, a * 2)


# --------------------------------------------------------------------------
# Detached raw headers are memory-mapped, with ITK's geometry and values
# --------------------------------------------------------------------------


@pytest.mark.parametrize("suffix,big", [(".mhd", False), (".mhd", True), (".nhdr", False), (".nhdr", True)])
def test_detached_raw_is_memory_mapped_like_itk(tmp_path, suffix, big):
    a = (np.arange(5 * 6 * 7, dtype=np.int16).reshape(5, 6, 7) * 97 - 1500)
    raw = tmp_path / "v.raw"
    (a.astype(">i2") if big else a.astype("<i2")).tofile(raw)
    if suffix == ".mhd":
        text = ("ObjectType = Image\nNDims = 3\nBinaryData = True\n"
                f"BinaryDataByteOrderMSB = {big}\nCompressedData = False\nTransformMatrix = 0 1 0 -1 0 0 0 0 1\n"
                "Offset = 1 -2 3\nElementSpacing = 0.5 0.75 2\nDimSize = 7 6 5\nElementType = MET_SHORT\n"
                "ElementDataFile = v.raw\n")
    else:
        text = ("NRRD0004\ntype: short\ndimension: 3\nspace: left-posterior-superior\nsizes: 7 6 5\n"
                "space directions: (0,0.5,0) (-0.75,0,0) (0,0,2)\nspace origin: (1,-2,3)\n"
                f"endian: {'big' if big else 'little'}\nencoding: raw\ndata file: v.raw\n")
    header = tmp_path / f"v{suffix}"
    header.write_text(text)
    mapped = vio.read_image(header)
    itk = vio._from_sitk(vio._read_sitk(str(header)), str(header))
    np.testing.assert_array_equal(mapped.array, itk.array)
    np.testing.assert_array_equal(mapped.array, a)
    assert mapped.spacing == itk.spacing and mapped.origin == itk.origin
    np.testing.assert_array_equal(mapped.direction, itk.direction)
    if not big:  # the machine's byte order: mapped, not copied (a swapped file is copied once)
        assert isinstance(mapped.array.base, np.memmap) and not mapped.array.flags.writeable
    # Short data: the same clear error as through ITK.
    raw.write_bytes(raw.read_bytes()[:100])
    with pytest.raises(vio.ImageReadError, match="has only 100"):
        vio.read_image(header)


# --------------------------------------------------------------------------
# Bad stores
# --------------------------------------------------------------------------


def _edit_attrs(path: Path, edit) -> None:
    attrs_file = path / ".zattrs"
    attrs = json.loads(attrs_file.read_text())
    edit(attrs["multiscales"][0])
    attrs_file.write_text(json.dumps(attrs))


def test_bad_stores_give_clear_errors(tmp_path):
    base = write_v04(tmp_path / "base.zarr")

    def broken(name, edit):
        path = tmp_path / name
        shutil.copytree(base, path)
        _edit_attrs(path, edit)
        return path

    unknown = broken("axes.zarr", lambda ms: ms["axes"][0].update(type="wavelength"))
    with pytest.raises(VoxrayError, match="axis 'z' has the type 'wavelength'"):
        voxray.open(unknown)
    two = broken("two.zarr", lambda ms: ms["axes"][0].update(name="c", type="channel"))
    with pytest.raises(VoxrayError, match="needs 3 space axes"):
        voxray.open(two)
    swapped = broken("swapped.zarr", lambda ms: ms["datasets"].reverse())
    with pytest.raises(VoxrayError, match="level 1 .* is finer than level 0"):
        voxray.open(swapped)
    scale = broken("scale.zarr", lambda ms: ms["datasets"][1]["coordinateTransformations"][0].update(scale=[4.0, 1.0, 1.0]))
    with pytest.raises(VoxrayError, match="spans 4 x 1 = 4 along x, level 0 spans 8 x 0.25 = 2"):
        voxray.open(scale)
    missing = broken("missing.zarr", lambda ms: ms["datasets"][1].update(path="nowhere"))
    with pytest.raises(VoxrayError, match="nowhere"):
        voxray.open(missing)
    nodims = broken("noscale.zarr", lambda ms: ms["datasets"][0].pop("coordinateTransformations"))
    with pytest.raises(VoxrayError, match="coordinateTransformations"):
        voxray.open(nodims)
    with pytest.raises(FileNotFoundError):
        voxray.open(tmp_path / "absent.zarr")


def test_missing_chunk_reads_as_fill_value(tmp_path):
    path = write_v04(tmp_path / "img.zarr")
    os.remove(path / "s0" / "1" / "0" / "1")  # z 4..7, y 0..3, x 4..7 of level 0 (nested chunk keys)
    got = voxray.open(path).volume(0).array
    want = A0.copy()
    want[4:8, 0:4, 4:8] = zarr.open_array(str(path / "s0"), mode="r").fill_value
    np.testing.assert_array_equal(got, want)
    assert not np.array_equal(got, A0)


# --------------------------------------------------------------------------
# Over HTTP: a real server on 127.0.0.1
# --------------------------------------------------------------------------


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


def test_http_store_equals_local_and_a_stalled_server_times_out(tmp_path):
    path = write_v04(tmp_path / "img.ome.zarr")
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), partial(_Quiet, directory=str(tmp_path)))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        url = f"http://127.0.0.1:{server.server_address[1]}/img.ome.zarr"
        remote = voxray.open(url, timeout=10)
        assert [lv.shape for lv in remote.levels] == [A0.shape, A1.shape]
        assert remote.labels["cells"].label_table.rgba(2) == (0.0, 1.0, 0.0, 1.0)
        np.testing.assert_array_equal(np.asarray(voxray.render(remote, **SMALL)),
                                      np.asarray(voxray.render(voxray.open(path), **SMALL)))
    finally:
        server.shutdown()
        server.server_close()
    # A server that accepts the connection and never answers.
    stalled = socket.socket()
    stalled.bind(("127.0.0.1", 0))
    stalled.listen(8)
    try:
        start = time.monotonic()
        with pytest.raises(VoxrayError, match="no answer in time"):
            voxray.open(f"http://127.0.0.1:{stalled.getsockname()[1]}/img.ome.zarr", timeout=1)
        assert time.monotonic() - start < 20
    finally:
        stalled.close()
