"""Tests of sort-last rendering across Dask workers (``voxray.render(..., cluster=client)``):
the image against the single-process render (composite within 1/255 and bit for bit where no ray
reaches the early-termination opacity; MIP/MinIP bit for bit), a label layer, crops and clip
planes, a worker killed mid-frame, a store a worker cannot read."""

from __future__ import annotations

import os
import shutil
import signal
import threading
import time

import numpy as np
import pytest

import voxray
from voxray.distributed import APRON, Chunked, partition, render_on_cluster

distributed = pytest.importorskip("distributed")
zarr = pytest.importorskip("zarr")
da = pytest.importorskip("dask.array")

SIZE = (40, 36)


def _field(shape, seed=1):
    rng = np.random.default_rng(seed)
    z, y, x = np.mgrid[:shape[0], :shape[1], :shape[2]].astype(np.float32)
    a = np.sin(x / 5) * np.cos(y / 7) * np.sin(z / 4) * 100 + 120 + rng.normal(0, 5, shape)
    return np.clip(a, 0, 255).astype(np.uint8)


def _store(path, array, chunks=(16, 16, 16)):
    zarr.open_array(str(path), mode="w", shape=array.shape, chunks=chunks, dtype=array.dtype)[...] = array
    return str(path)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    folder = tmp_path_factory.mktemp("distributed")
    a = _field((40, 40, 36))
    labels = ((a > 150).astype(np.uint8) + (a > 185).astype(np.uint8))
    (folder / "colors.txt").write_text("0,background,0,0,0\n1,core,250,128,114\n2,rim,90,200,90\n")
    return {"a": a, "labels": labels, "store": _store(folder / "a.zarr", a), "labels_store": _store(folder / "l.zarr", labels),
            "table": voxray.LabelTable.from_file(folder / "colors.txt", opacity=0.4), "folder": folder}


@pytest.fixture(scope="module")
def client():
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address="127.0.0.1:0",
                                  host="127.0.0.1") as cluster, distributed.Client(cluster) as c:
        yield c


COMPOSITE = dict(cmap="viridis", range=(0, 255))


def _compare(img, ref, *, exact_below=0.99):
    """The distributed image against the single-process one: within 1/255 everywhere, and the
    same within float rounding on every ray that stays below the early-termination opacity."""
    got, want = img.premultiplied, ref.premultiplied
    diff = np.abs(got - want).max(axis=-1)
    assert diff.max() <= 1 / 255, diff.max() * 255
    below = want[..., 3] < exact_below
    assert below.sum() > 0.2 * below.size  # the comparison below means something
    assert diff[below].max() <= 2e-6, diff[below].max()
    assert np.abs(np.asarray(img).astype(int) - np.asarray(ref).astype(int)).max() <= 1


@pytest.mark.parametrize("view, extra", [
    ((0, 0), dict(opacity=voxray.OpacityTF.ramp(0, 255, hi_opacity=0.3))),  # samples on the brick borders
    ((30, 20), dict(opacity=voxray.OpacityTF.ramp(0, 255, hi_opacity=0.3), shade=True)),
])
def test_composite_equals_the_single_process_render(data, client, view, extra):
    ms = voxray.open(data["store"])
    img = voxray.render(ms, cluster=client, size=SIZE, azimuth=view[0], elevation=view[1], **COMPOSITE, **extra)
    ref = voxray.render(voxray.Volume(data["a"]), size=SIZE, azimuth=view[0], elevation=view[1], backend="cpu",
                        **COMPOSITE, **extra)
    _compare(img, ref)


@pytest.mark.parametrize("blend", ["mip", "minip", "additive"])
def test_projections_equal_the_single_process_render(data, client, blend):
    kw = dict(cmap="gray", range=(0, 255), blend=blend, size=SIZE, azimuth=40, elevation=-15)
    if blend == "additive":
        kw["opacity"] = voxray.OpacityTF.ramp(0, 255, hi_opacity=0.01)
    # MIP reads through a Dask array's graph, the others from the store's path.
    source = da.from_zarr(data["store"]) if blend == "mip" else voxray.open(data["store"])
    img = voxray.render(source, cluster=client, **kw)
    ref = voxray.render(voxray.Volume(data["a"]), backend="cpu", **kw)
    if blend == "additive":  # sums regrouped: float rounding only
        assert np.abs(img.premultiplied - ref.premultiplied).max() <= 1e-5
    else:
        assert np.array_equal(img.premultiplied, ref.premultiplied)


def test_a_store_with_brick_ranges_needs_no_range_pass(data, client, tmp_path):
    # voxray convert writes every chunk's range: the frame takes the volume's range from them, so
    # each group's task reads its box once, renders and lets it go (no box held across passes).
    from voxray.convert import convert

    store = convert(voxray.Volume(data["a"]), tmp_path / "ranged.ome.zarr", chunks=16, levels=1)
    ms = voxray.open(store, level=0)
    assert ms.has_brick_ranges(0)
    for blend in ("mip", "composite"):
        kw = dict(cmap="viridis", blend=blend, size=SIZE, azimuth=-30, elevation=25)
        img, stats = render_on_cluster(ms, client, stats=True, **kw)
        ref = voxray.render(voxray.Volume(data["a"]), backend="cpu", **kw)
        assert stats["range_read"] == 0 and stats["read"] > 0
        if blend == "mip":
            assert np.array_equal(img.premultiplied, ref.premultiplied)
        else:
            _compare(img, ref)


def test_a_label_layer_crop_and_clip_plane(data, client):
    kw = dict(size=SIZE, azimuth=-35, elevation=25, world_crop=(2, 33, 0, 39, 3, 39),
              clip_planes=[((0, 0, 20), (0.3, 0.2, 1.0))])
    layers = [Chunked(voxray.open(data["store"]), **COMPOSITE, opacity=voxray.OpacityTF.ramp(0, 255, hi_opacity=0.2)),
              Chunked(voxray.open(data["labels_store"]), labels=data["table"])]
    img = voxray.render(layers, cluster=client, **kw)
    ref = voxray.render([voxray.Layer(voxray.Volume(data["a"]), **COMPOSITE,
                                      opacity=voxray.OpacityTF.ramp(0, 255, hi_opacity=0.2)),
                         voxray.Layer(voxray.Volume(data["labels"]), labels=data["table"])], backend="cpu", **kw)
    _compare(img, ref)
    # Each layer alone takes the box render (its own voxels only), crops and planes included.
    for layer, volume in zip(layers, (data["a"], data["labels"])):
        alone = voxray.render(layer, cluster=client, **kw)
        ref = voxray.render(voxray.Layer(voxray.Volume(volume), **layer.drawing), backend="cpu", **kw)
        _compare(alone, ref)


def test_partition_follows_the_chunks():
    leaves = [leaf.box for leaf in partition((40, 40, 36), (8, 8, 8), 4).leaves()]
    assert len(leaves) == 4
    cover = np.zeros((40, 40, 36), int)
    for box in leaves:
        assert all(lo % 8 == 0 and (hi % 8 == 0 or hi == n) for (lo, hi), n in zip(box, (40, 40, 36)))
        cover[tuple(slice(lo, hi) for lo, hi in box)] += 1
    assert (cover == 1).all()
    assert len(partition((16, 16, 16), (16, 16, 16), 8).leaves()) == 1  # one chunk: one group
    assert APRON >= 2


def test_a_worker_lost_mid_frame_gives_the_same_bytes(data, client):
    ms = voxray.open(data["store"])
    # A larger frame than the others: a group renders its own box only, in a few milliseconds at
    # SIZE, and the loop below must find one still rendering.
    kw = dict(size=(96, 88), azimuth=30, elevation=20, opacity=voxray.OpacityTF.ramp(0, 255, hi_opacity=0.3), **COMPOSITE)
    want = render_on_cluster(ms, client, groups=8, **kw)
    pids = client.run(os.getpid)
    result: dict = {}
    runner = threading.Thread(target=lambda: result.update(img=render_on_cluster(ms, client, groups=8, **kw)))
    runner.start()
    killed = None
    deadline = time.monotonic() + 30
    while killed is None and runner.is_alive() and time.monotonic() < deadline:
        busy = [w for w, keys in client.processing().items() if w in pids and any("_render_box" in str(k) for k in keys)]
        if busy:
            killed = busy[0]
            os.kill(pids[killed], signal.SIGKILL)
        time.sleep(0.002)
    runner.join(timeout=60)
    assert not runner.is_alive()
    assert killed is not None, "the frame ended before a worker could be killed"
    assert np.array_equal(result["img"].premultiplied, want.premultiplied)
    client.wait_for_workers(2, timeout=30)  # the nanny restarts it, for the tests after this one


def test_an_unreadable_store_names_the_worker_brick_and_path(data, client, tmp_path):
    bad = tmp_path / "bad.zarr"
    shutil.copytree(data["store"], bad)
    chunk = next(p for p in sorted((bad / "c").rglob("*")) if p.is_file())
    chunk.write_bytes(b"not a compressed chunk")
    with pytest.raises(voxray.VoxrayError) as info:
        voxray.render(voxray.open(str(bad)), cluster=client, size=SIZE, **COMPOSITE)
    message = str(info.value)
    assert "worker tcp://127.0.0.1:" in message and "brick group 0 (voxels z 0:" in message
    assert str(bad) in message and "cannot read it" in message


def test_bad_requests(data, client):
    ms = voxray.open(data["store"])
    with pytest.raises(voxray.VoxrayError, match="blend='average' has no sort-last compositing"):
        voxray.render(ms, cluster=client, blend="average", size=SIZE)
    with pytest.raises(voxray.VoxrayError, match="is not on layer 0's grid"):
        voxray.render([ms, da.zeros((8, 8, 8), chunks=4, dtype="uint8")], cluster=client, size=SIZE)
    with pytest.raises(voxray.VoxrayError, match="partials render on the CPU engine"):
        voxray.render(ms, cluster=client, backend="gpu", size=SIZE)
    with pytest.raises(voxray.VoxrayError, match="a distributed render reads a Zarr/OME-Zarr store"):
        Chunked(str(data["folder"] / "colors.txt"))


def test_cli_render_on_a_scheduler(data, client, tmp_path):
    from PIL import Image as PILImage
    from typer.testing import CliRunner

    from voxray.cli import app

    out = tmp_path / "out.png"
    result = CliRunner().invoke(app, ["render", data["store"], "-o", str(out), "--scheduler", client.scheduler.address,
                                      "--size", "40x36", "--cmap", "gray", "--range", "0", "255", "--blend", "mip"])
    assert result.exit_code == 0, result.output
    ref = voxray.render(voxray.Volume(data["a"]), size=SIZE, cmap="gray", range=(0, 255), blend="mip", backend="cpu")
    assert np.array_equal(np.asarray(PILImage.open(out)), np.asarray(ref))
    result = CliRunner().invoke(app, ["render", str(data["folder"] / "colors.txt"), "-o", str(out), "--workers", "2"])
    assert result.exit_code == 2 and "this input is not one" in result.output


def test_a_scene_with_a_label_layer_and_a_mask_equals_the_serial_render(data, client):
    # The box path (the core's partial scene): every group reads the data and label boxes only;
    # the data layer hides the label-2 rim, the label layer draws both labels over it.
    opacity = voxray.OpacityTF.ramp(0, 255, hi_opacity=0.25)
    kw = dict(size=SIZE, azimuth=25, elevation=-20)
    layers = [Chunked(voxray.open(data["store"]), **COMPOSITE, opacity=opacity, mask=voxray.Mask(1, hide=[2])),
              Chunked(voxray.open(data["labels_store"]), labels=data["table"])]
    img, stats = render_on_cluster(layers, client, stats=True, **kw)
    seg = voxray.Layer(voxray.Volume(data["labels"]), labels=data["table"])
    ref = voxray.render([voxray.Layer(voxray.Volume(data["a"]), **COMPOSITE, opacity=opacity,
                                      mask=voxray.Mask(seg, hide=[2])), seg], backend="cpu", **kw)
    _compare(img, ref)
    assert stats["range_read"] > 0  # the boxes of both layers were read by the range pass and kept
    unmasked = voxray.render([voxray.Layer(voxray.Volume(data["a"]), **COMPOSITE, opacity=opacity), seg],
                             backend="cpu", **kw)
    assert np.abs(unmasked.premultiplied - ref.premultiplied).max() > 0.05  # the mask shows


def test_a_scene_masked_by_a_hidden_label_field(data, client):
    # voxray.render(scene, cluster=...) of a Scene of stores: a MIP layer shown only inside
    # labels 1 and 2 of a hidden label field; the same bits as one process.
    seg_ms, a_ms = voxray.open(data["labels_store"]), voxray.open(data["store"])
    seg = voxray.Layer(seg_ms.proxy(), visible=False)
    scene = voxray.Scene([voxray.Layer(a_ms.proxy(), cmap="gray", range=(0, 255), blend="mip",
                                       mask=voxray.Mask(seg, show=[1, 2])), seg], size=SIZE, azimuth=-40, elevation=30)
    img = voxray.render(scene, cluster=client)
    seg_ref = voxray.Layer(voxray.Volume(data["labels"]), visible=False)
    ref = voxray.render([voxray.Layer(voxray.Volume(data["a"]), cmap="gray", range=(0, 255), blend="mip",
                                      mask=voxray.Mask(seg_ref, show=[1, 2])), seg_ref],
                        size=SIZE, azimuth=-40, elevation=30, backend="cpu")
    assert np.array_equal(img.premultiplied, ref.premultiplied)
    assert (ref.premultiplied[..., 3] > 0).mean() > 0.1
    # The viewer's cluster frames keep the mask and its hidden label layer.
    from types import SimpleNamespace

    from voxray.viewer.session import ViewerSession

    frame = ViewerSession.render_on_cluster(SimpleNamespace(cluster=client), scene, SIZE)
    assert np.array_equal(frame.premultiplied, ref.premultiplied)


def test_a_masked_isosurface_under_a_label_layer(data, client):
    # Each box owns the crossings from its samples to the next (it reads the sample after its
    # last, in its apron): every hit once; depths and shading in the box's index space.
    iso = dict(blend="iso", iso=150, cmap="viridis", range=(0, 255), opacity=voxray.OpacityTF.constant(0.8), shade=True)
    kw = dict(size=SIZE, azimuth=35, elevation=15)
    layers = [Chunked(voxray.open(data["store"]), **iso, mask=voxray.Mask(1, hide=[2])),
              Chunked(voxray.open(data["labels_store"]), labels=data["table"])]
    img = render_on_cluster(layers, client, **kw)
    seg = voxray.Layer(voxray.Volume(data["labels"]), labels=data["table"])
    ref = voxray.render([voxray.Layer(voxray.Volume(data["a"]), **iso, mask=voxray.Mask(seg, hide=[2])), seg],
                        backend="cpu", **kw)
    assert np.abs(img.premultiplied - ref.premultiplied).max() <= 1 / 255
    assert (ref.premultiplied[..., 3] > 0.5).mean() > 0.1  # the surfaces show


def test_what_the_box_path_refuses_says_why(data, client):
    from voxray._engine import render_partial

    ms, seg = voxray.open(data["store"]), voxray.open(data["labels_store"])
    two_mips = [Chunked(ms, blend="mip", cmap="gray", mask=voxray.Mask(1, hide=[2])), Chunked(seg, blend="mip")]
    with pytest.raises(voxray.VoxrayError, match="cannot take masks: MIP/MinIP of several visible layers"):
        render_on_cluster(two_mips, client, size=SIZE)
    with pytest.raises(voxray.VoxrayError, match=r"voxray.Mask\(index, show=... or hide=...\)"):
        render_on_cluster([Chunked(ms, mask=voxray.Mask(voxray.Layer(voxray.Volume(data["labels"])), hide=[1]))],
                          client, size=SIZE)
    with pytest.raises(voxray.VoxrayError, match="its mask refers to layer 3; the scene has 2 layers"):
        render_on_cluster([Chunked(ms, mask=voxray.Mask(3, hide=[1])), Chunked(seg)], client, size=SIZE)
    # The core's refusals: average, and layers on different grids.
    cam = voxray.Camera.looking_at((0, 35, 0, 39, 0, 39), aspect=1.0)
    box = dict(full_shape=(40, 40, 36), offset=(0, 0, 0), owned=((0, 40), (0, 40), (0, 36)),
               value_ranges=[(0, 255), (0, 2)], camera=cam, size=(8, 8))
    seg_layer = voxray.Layer(voxray.Volume(data["labels"]), visible=False)
    average = voxray.Layer(voxray.Volume(data["a"]), blend="average", mask=voxray.Mask(1, hide=[2]))
    with pytest.raises(voxray.VoxrayError, match="AverageIntensity has no partial render .a ray's mean needs its sample"):
        render_partial([average, seg_layer], **box)
    moved = voxray.Layer(voxray.Volume(data["labels"], origin=(0.5, 0, 0)), visible=False)
    with pytest.raises(voxray.VoxrayError, match="layers.1.: is not on layer 0's grid"):
        render_partial([voxray.Layer(voxray.Volume(data["a"]), cmap="gray", mask=voxray.Mask(1, hide=[2])), moved], **box)
