"""An OME-Zarr store in a scene file, a Scene and the viewer: a layer of the store's proxy is drawn
frame by frame from the level and the bricks in view (as ``voxray.render(voxray.open(...))``
draws it), never read whole; its masks, crops and bounds follow the finest level."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from PIL import Image as PILImage

import voxray
from voxray.convert import convert
from voxray.outofcore import FramePlan, choose_level
from voxray.viewer import ViewerSession


def phantom(n: int) -> np.ndarray:
    """A smooth blob with a bright off-centre ball, uint8 (z, y, x)."""
    z, y, x = np.mgrid[0:n, 0:n, 0:n] / (n - 1) - 0.5
    r = np.sqrt(x**2 + y**2 + z**2)
    ball = np.sqrt((x - 0.2) ** 2 + (y + 0.1) ** 2 + z**2) < 0.12
    return np.clip(200 * np.exp(-(r / 0.3) ** 2) + 55 * ball, 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    a = phantom(48)
    root = tmp_path_factory.mktemp("scene-ms")
    vol = voxray.Volume(a, spacing=(0.5, 0.75, 1.0), origin=(-3.0, 2.0, 1.0))
    seg = voxray.Volume((a > 120).astype(np.uint8) + (a > 200), spacing=vol.spacing, origin=vol.origin)
    return (convert(vol, root / "img.ome.zarr", chunks=8), convert(seg, root / "seg.ome.zarr", chunks=8, labels=True),
            vol)


def test_a_scene_file_draws_a_store_as_render_of_open_does(stores, tmp_path):
    path, _, vol = stores
    spec = {"volumes": [{"path": str(path), "cmap": "viridis", "opacity": 0.6}], "size": [40, 32], "camera": {"azimuth": 30}}
    scene_file = tmp_path / "s.json"
    scene_file.write_text(json.dumps(spec))
    scene = voxray.Scene.load(scene_file)
    img = scene.render()
    ms = scene.layers[0].volume._multiscale
    ms_ref = voxray.open(path)
    ref = voxray.render(ms_ref, size=(40, 32), azimuth=30, cmap="viridis",
                        opacity=voxray.OpacityTF.ramp(*ms_ref.range, hi_opacity=0.6))
    assert np.array_equal(np.asarray(img), np.asarray(ref))
    # The level is the one whose voxel projects to about a pixel: at 40x32 not the finest.
    level = choose_level(ms, img.camera, 40, 32)
    assert level > 0 and ms.last_frame["level"] == level == ms_ref.last_frame["level"]
    # The camera framed the finest level's box, not the proxy's (coarsest) voxel centres.
    assert scene.layers[0].bounds == pytest.approx(vol.bounds)
    assert scene.layers[0].volume.dims != vol.dims


def test_proxy_layers_at_level_0_mask_and_crop_as_the_in_memory_layers(stores):
    path, seg_path, vol = stores
    img_ms, seg_ms = voxray.open(path, level=0), voxray.open(seg_path, level=0)
    crop = ((4, 40), (0, 47), (6, 30))
    seg = voxray.Layer(seg_ms.proxy(), labels=voxray.LabelTable({1: (1, 0, 0), 2: (0, 1, 0)}), visible=False)
    data = voxray.Layer(img_ms.proxy(), cmap="magma", mask=voxray.Mask(seg, hide=[1]), crop=crop)
    got = voxray.Scene([data, seg], size=(36, 36), azimuth=40, elevation=20).render()
    seg_mem = voxray.Layer(seg_ms.volume(0), labels=voxray.LabelTable({1: (1, 0, 0), 2: (0, 1, 0)}), visible=False)
    data_mem = voxray.Layer(img_ms.volume(0), cmap="magma", range=img_ms.range, mask=voxray.Mask(seg_mem, hide=[1]),
                            crop=crop)
    want = voxray.Scene([data_mem, seg_mem], size=(36, 36), azimuth=40, elevation=20).render()
    assert np.array_equal(np.asarray(got), np.asarray(want))
    # The mask removed something: without it the core (label 1) is drawn.
    unmasked = voxray.Scene([voxray.Layer(img_ms.volume(0), cmap="magma", range=img_ms.range, crop=crop)],
                            size=(36, 36), azimuth=40, elevation=20).render()
    assert not np.array_equal(np.asarray(unmasked), np.asarray(want))


def test_a_crop_in_finest_indices_keeps_the_same_world_box_at_a_coarser_level(stores):
    path, _, _ = stores
    ms = voxray.open(path, level=1)
    lv0, lv1 = ms.levels[0], ms.levels[1]
    crop = ms._level_crop(((8, 40), (0, 47), (10, 20)), 1)
    for a in range(6):
        world0 = lv0.origin[a // 2] + [8, 40, 0, 47, 10, 20][a] * lv0.spacing[a // 2]
        assert lv1.origin[a // 2] + crop[a] * lv1.spacing[a // 2] == pytest.approx(world0)
    img = voxray.render(ms, size=(24, 24), crop=((8, 40), (0, 47), (10, 20)), cmap="gray")
    want = voxray.render(ms.volume(1), size=(24, 24), crop=crop, cmap="gray", range=ms.range, camera=img.camera)
    assert np.array_equal(np.asarray(img), np.asarray(want))


def test_the_viewer_opens_a_store_and_says_which_level_it_drew(stores):
    path, _, vol = stores
    session = ViewerSession.from_files([path], size=(40, 40))
    info = session.info()
    (vinfo,) = info["volumes"].values()
    levels = vinfo["multiscale"]["levels"]
    assert vinfo["dims"] == list(vol.dims) == levels[0]["shape"] and len(levels) >= 2
    assert vinfo["bounds"] == pytest.approx(vol.bounds)
    png, mime, meta = session.render(session.initial)
    assert mime == "image/png"
    (frame,) = meta["multiscale"]
    assert frame["layer"] == 0 and frame["levels"] == len(levels)
    assert 0 < frame["bricks"] <= frame["bricks_total"] and frame["level"] > 0


def _orbit_missing(path, azimuths, *, read_ahead: bool) -> int:
    """Bricks the first frame of the last step of a viewer orbit lacked. The viewer draws what is
    in memory (its stores are progressive) and reads the rest, which the page asks for again:
    each step is drawn again until nothing is missing, as the page does."""
    session = ViewerSession.from_files([path], size=(48, 48))
    spec = dict(session.initial)
    for az in azimuths:
        spec["camera"] = {"azimuth": az, "elevation": 10, "zoom": 3.0}
        if not read_ahead:
            session._last_camera.clear()  # no motion seen: no read-ahead of the next step
        _, _, meta = session.render(spec)
        first = meta["multiscale"][0]["missing"]
        for _ in range(5):
            session.wait_prefetch(30)
            if meta["multiscale"][0]["missing"] == 0:
                break
            _, _, meta = session.render(spec)
        assert meta["multiscale"][0]["missing"] == 0
        session.wait_prefetch(30)
    assert session.prefetch_error is None
    return first


def test_the_viewer_reads_ahead_along_the_orbit(stores):
    path, _, _ = stores
    # Without the read-ahead the third step of the orbit lacks bricks at first...
    assert _orbit_missing(path, [0, 25, 50], read_ahead=False) > 0
    # ...with it, they were read while the second step was shown.
    assert _orbit_missing(path, [0, 25, 50], read_ahead=True) == 0


def test_a_progressive_frame_draws_coarser_levels_for_what_is_missing_never_a_hole(stores):
    path, _, _ = stores
    cam = voxray.Camera(position=(9.0, 40.0, -40.0), focal_point=(9.0, 19.0, 24.0), view_up=(0, 1, 0))
    drawing = dict(cmap="viridis", range=(0, 255), size=(48, 48), background=None)
    final = voxray.render(voxray.open(path), camera=cam, **drawing)
    ms = voxray.open(path)
    ms.progressive = True
    first = voxray.render(ms, camera=cam, **drawing)
    coarsest = len(ms.levels) - 1
    assert ms.last_frame["missing"] > 0 and list(ms.last_frame["levels_drawn"]) == [coarsest]
    # Nothing resident yet: the whole view from the coarsest level, no brick left out.
    assert np.array_equal(np.asarray(first), np.asarray(voxray.render(ms.volume(coarsest), camera=cam, **drawing)))
    # Half the bricks the view wants read: those parts fine, the rest still coarse.
    (plan,) = ms._frame_plans(cam, 48, 48, 1, full_plan=True)[0].values()
    half = sorted(plan.bricks)[: len(plan.bricks) // 2]
    ms._frames.prefetch(FramePlan(level=plan.level, bricks=half, nbytes=0), 0)
    mixed = voxray.render(ms, camera=cam, **drawing)
    assert 0 < ms.last_frame["missing"] and 0 in ms.last_frame["levels_drawn"] and len(ms.last_frame["levels_drawn"]) > 1
    err = lambda img: np.abs(np.asarray(img, float) - np.asarray(final, float))  # noqa: E731
    assert err(mixed).max() <= err(first).max() and err(mixed).mean() < err(first).mean()
    # Everything read: the full frame, bit for bit.
    ms.prefetch(cam, 48, 48, cmap="viridis", range=(0, 255))
    again = voxray.render(ms, camera=cam, **drawing)
    assert ms.last_frame["missing"] == 0 and ms.last_frame["bricks_read"] == 0
    assert np.array_equal(np.asarray(again), np.asarray(final))


def test_next_camera_continues_an_orbit_and_a_pan():
    a = voxray.Camera(position=(0, -10, 0), focal_point=(0, 0, 0), view_up=(0, 0, 1))
    b = a.copy()
    b.azimuth(8)
    c = b.copy()
    c.azimuth(8)
    from voxray.outofcore import next_camera

    n = next_camera(a, b)
    assert np.allclose(n.focal_point, (0, 0, 0)) and np.linalg.norm(np.subtract(n.position, c.position)) < 0.05
    pan = voxray.Camera(position=(1, -10, 0), focal_point=(1, 0, 0), view_up=(0, 0, 1))
    n = next_camera(a, pan)
    assert np.allclose(n.position, (2, -10, 0)) and np.allclose(n.focal_point, (2, 0, 0))


def test_the_viewer_renders_on_a_cluster(stores):
    distributed = pytest.importorskip("distributed")
    path, _, _ = stores
    session = ViewerSession.from_files([path], size=(40, 32))
    spec = dict(session.initial, camera={"azimuth": 35, "elevation": 15})
    session.volume(str(path))._multiscale.progressive = False  # the reference waits for its bricks
    png_local, _, meta_local = session.render(spec)
    level = meta_local["multiscale"][0]["level"]
    # Threads, not processes: the same sort-last tasks and compositing, without a process start-up.
    with distributed.LocalCluster(n_workers=2, processes=False, threads_per_worker=1, dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        session.cluster = client
        png, mime, meta = session.render(spec)
        assert mime == "image/png" and meta["backend"] == f"dask: 2 workers, level {level}"
        fast, _, fast_meta = session.render(spec, quality="fast")
        assert fast_meta["backend"].startswith("dask: 2 workers") and fast_meta["size"][0] * fast_meta["size"][1] <= 40 * 32
    got = np.asarray(PILImage.open(io.BytesIO(png)), dtype=float)
    want = np.asarray(PILImage.open(io.BytesIO(png_local)), dtype=float)
    # The sort-last image is the single-process one within 1/255 (docs/distributed.md).
    assert got.shape == want.shape and np.abs(got - want).max() <= 1.0 and want[..., :3].max() > 50


def test_view_on_a_cluster_refuses_a_file_that_is_not_a_store(tmp_path):
    import subprocess
    import sys

    import SimpleITK as sitk

    vol = tmp_path / "v.mha"
    sitk.WriteImage(sitk.GetImageFromArray(phantom(8)), str(vol))
    proc = subprocess.run([sys.executable, "-m", "voxray.cli", "view", str(vol), "--workers", "2", "--no-browser"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert "not a Zarr/OME-Zarr store" in proc.stderr and "voxray convert" in proc.stderr
