"""Self-checks of tests/vtk_reference.py: does the VTK reference render what we think?

These tests check the reference against facts stated in shared/VTK-SEMANTICS.md
(slab alpha 1-(1-a)^n, MIP, ResetCamera numbers, clipping side, orientation),
so a voxray-vs-VTK mismatch can be blamed on voxray, not on the harness.
Readback is 8 bit, hence tolerances of a few 1/255.
"""

import os

import numpy as np
import pytest

from vtk_reference import vtk_available, vtk_render

_OK, _WHY = vtk_available()
pytestmark = [pytest.mark.vtk, pytest.mark.skipif(not _OK, reason=_WHY)]

TOL = 2.5 / 255  # 8-bit framebuffer, plus FP's 15-bit fixed point
MAPPERS = ("gpu", "fixed")


def _top_view(nx, ny, z_center, *, pixels_per_voxel=2):
    """Parallel camera looking down -z at a unit-spaced nx x ny grid.

    With size = (nx * ppv, ny * ppv), pixel column c covers world
    x = -0.5 + (c + 0.5) / ppv and row r (from the top) y = ny - 0.5 - (r + 0.5) / ppv.
    """
    cam = dict(
        position=((nx - 1) / 2, (ny - 1) / 2, z_center + 200.0),
        focal_point=((nx - 1) / 2, (ny - 1) / 2, z_center),
        view_up=(0, 1, 0),
        parallel_projection=True,
        parallel_scale=ny / 2,
    )
    return cam, (nx * pixels_per_voxel, ny * pixels_per_voxel)


def _pixel(x, y, ny, ppv=2):
    """(row, col) of the pixel whose centre is nearest world (x, y) in _top_view."""
    col = int(round((x + 0.5) * ppv - 0.5))
    row = int(round((ny - 0.5 - y) * ppv - 0.5))
    return row, col


def _slab(thickness, value=100, dtype=np.uint8, nxy=16):
    """A homogeneous box: thickness+1 points in z, so `thickness` world units thick."""
    return np.full((thickness + 1, nxy, nxy), value, dtype=dtype)


WHITE = [(0, 1, 1, 1), (255, 1, 1, 1)]


@pytest.mark.parametrize("mapper", MAPPERS)
@pytest.mark.parametrize(
    "thickness,alpha,unit,expected",
    [
        (20, 0.1, 1.0, 1 - 0.9**20),  # 0.878, measured on both mappers in VTK-SEMANTICS §2
        (15, 0.02, 1.0, 1 - 0.98**15),  # 0.263
        (20, 0.1, 2.0, 1 - 0.9**10),  # opacity unit distance: exponent step/u
    ],
)
def test_homogeneous_slab_alpha(mapper, thickness, alpha, unit, expected):
    a = _slab(thickness)
    cam, size = _top_view(16, 16, thickness / 2)
    out = vtk_render(
        a,
        color_points=WHITE,
        opacity_points=[(0, alpha), (255, alpha)],
        opacity_unit_distance=unit,
        sample_distance=1.0,
        camera=cam,
        size=size,
        mapper=mapper,
        background=(0, 0, 1),
    )
    r, c = _pixel(7.5, 7.5, 16)
    rgba = out["image"][r, c]
    # Premultiplied white over blue with background alpha 0: (a, a, 1, a).
    np.testing.assert_allclose(rgba, [expected, expected, 1.0, expected], atol=TOL)


@pytest.mark.parametrize("dtype", ["uint8", "int8", "uint16", "int16", "uint32", "int32", "float32", "float64"])
def test_every_dtype_renders_the_same_slab(dtype):
    a = _slab(20, value=100, dtype=np.dtype(dtype))
    a[0, 0, 0] = 0  # a data range wider than one value, as TF tables need
    cam, size = _top_view(16, 16, 10)
    out = vtk_render(a, color_points=WHITE, opacity_points=[(0, 0.1), (255, 0.1)],
                     camera=cam, size=size, sample_distance=1.0)
    r, c = _pixel(7.5, 7.5, 16)
    np.testing.assert_allclose(out["image"][r, c, 3], 1 - 0.9**20, atol=TOL)


@pytest.mark.parametrize("mapper", MAPPERS)
def test_mip_of_known_volume(mapper):
    # f(x, y) in blocks of 8 voxels, times a z profile whose maximum 1 is a
    # 4-voxel plateau: the maximum along every z ray is f, wherever the samples fall.
    nx = ny = 32
    bx, by = np.meshgrid(np.arange(nx) // 8, np.arange(ny) // 8)
    f = 40.0 + 40.0 * bx + 10.0 * by  # 40 .. 190
    g = np.full(12, 0.5)
    g[4:8] = 1.0
    a = (g[:, None, None] * f[None]).astype(np.uint8)
    cam, size = _top_view(nx, ny, 5.5)
    out = vtk_render(a, color_points=[(0, 0, 0, 0), (255, 1, 1, 1)],
                     opacity_points=[(0, 1), (255, 1)], blend="mip",
                     camera=cam, size=size, mapper=mapper)
    img = out["image"]
    for ix in range(4):
        for iy in range(4):
            r, c = _pixel(8 * ix + 3.5, 8 * iy + 3.5, ny)
            want = (40 + 40 * ix + 10 * iy) / 255
            np.testing.assert_allclose(img[r, c], [want, want, want, 1.0], atol=TOL)
    assert out["image"].dtype == np.float32 and out["image"].shape == (64, 64, 4)


@pytest.mark.parametrize("mapper", MAPPERS)
def test_orientation_row0_is_top(mapper):
    # Default camera looks down -z with view up +y: index row j = ny-1 must be at
    # the top of the picture and i = nx-1 at the right.
    a = np.zeros((6, 32, 32), np.uint8)
    a[:, 28:, 2:10] = 255  # top-left in the picture
    a[:, :4, 22:30] = 128  # bottom-right
    out = vtk_render(a, color_points=[(0, 0, 0, 0), (128, 0, 1, 0), (255, 1, 0, 0)],
                     opacity_points=[(0, 0), (100, 1), (255, 1)], size=(128, 128),
                     interpolation="nearest", mapper=mapper)
    img = out["image"]
    red = np.argwhere(img[..., 0] > 0.5).mean(axis=0)
    green = np.argwhere(img[..., 1] > 0.5).mean(axis=0)
    assert red[0] < 64 and red[1] < 64, red  # (row, col) top-left
    assert green[0] > 64 and green[1] > 64, green  # bottom-right
    cam = out["camera"]
    assert cam["view_up"] == pytest.approx((0, 1, 0))
    assert cam["position"][2] > cam["focal_point"][2]  # looking down -z


def test_direction_matrix_mirrors_on_gpu():
    # direction diag(-1,-1,1): index axes x and y point to -x and -y in world;
    # seen from +z the marker at (high j, low i) lands bottom-right (§10).
    a = np.zeros((6, 32, 32), np.uint8)
    a[:, 28:, 2:10] = 255
    out = vtk_render(a, direction=np.diag([-1.0, -1.0, 1.0]), color_points=WHITE,
                     opacity_points=[(0, 0), (100, 1), (255, 1)], size=(128, 128))
    red = np.argwhere(out["image"][..., 3] > 0.5).mean(axis=0)
    assert red[0] > 64 and red[1] > 64, red
    # ResetCamera uses the directed bounds (-31..0, -31..0, 0..5).
    assert out["camera"]["focal_point"] == pytest.approx((-15.5, -15.5, 2.5))


def test_direction_as_user_matrix_places_the_same_scene_on_both_mappers():
    # FP ignores vtkImageData's direction (§10); folding direction and origin
    # into the vtkVolume user matrix gives both mappers the same world scene.
    a = np.zeros((6, 32, 32), np.uint8)
    a[:, 28:, 2:10] = 255
    kw = dict(direction=np.diag([-1.0, -1.0, 1.0]), origin=(5.0, 0.0, -3.0), color_points=WHITE,
              opacity_points=[(0, 0), (100, 1), (255, 1)], size=(128, 128))
    gpu = vtk_render(a, **kw)["image"]
    gpu_um = vtk_render(a, direction_as_user_matrix=True, **kw)["image"]
    fp_um = vtk_render(a, direction_as_user_matrix=True, mapper="fixed", **kw)["image"]
    np.testing.assert_allclose(gpu_um, gpu, atol=1.5 / 255)
    red = np.argwhere(fp_um[..., 3] > 0.5).mean(axis=0)
    assert red[0] > 64 and red[1] > 64, red
    assert np.mean(np.abs(fp_um[..., 3] - gpu[..., 3]) > 0.5) < 0.01  # same footprint


def test_reset_camera_matches_vtk_semantics():
    # VTK-SEMANTICS §8: bounds (0,63,0,63,0,31) -> position (31.5, 31.5, 197.740),
    # ParallelScale 47.167, clipping range (149.573, 223.801).
    a = np.zeros((32, 64, 64), np.uint8)
    a[0, 0, 0] = 1
    out = vtk_render(a, size=(128, 128))
    cam = out["camera"]
    assert cam["position"] == pytest.approx((31.5, 31.5, 197.740), abs=1e-3)
    assert cam["focal_point"] == pytest.approx((31.5, 31.5, 15.5))
    assert cam["parallel_scale"] == pytest.approx(47.167, abs=1e-3)
    assert cam["clipping_range"] == pytest.approx((149.573, 223.801), abs=1e-3)
    assert cam["view_angle"] == 30.0 and cam["parallel_projection"] is False

    # Azimuth(90) swings the camera about view-up to +x (§8).
    cam90 = vtk_render(a, size=(128, 128), azimuth=90)["camera"]
    d = 197.740 - 15.5
    assert cam90["position"] == pytest.approx((31.5 + d, 31.5, 15.5), abs=1e-3)

    # A camera dict is used as is, and the returned one can be passed back in.
    again = vtk_render(a, size=(128, 128), camera=cam90)["camera"]
    for key in ("position", "focal_point", "view_up", "clipping_range"):
        assert again[key] == pytest.approx(cam90[key])


def test_world_from_volume_moves_the_volume():
    a = np.zeros((8, 8, 8), np.uint8)
    a[0, 0, 0] = 1
    m = np.eye(4)
    m[:3, 3] = (100.0, -50.0, 10.0)
    cam = vtk_render(a, world_from_volume=m, size=(32, 32))["camera"]
    assert cam["focal_point"] == pytest.approx((103.5, -46.5, 13.5))


@pytest.mark.parametrize("mapper", MAPPERS)
def test_clip_plane_keeps_the_side_the_normal_points_to(mapper):
    a = _slab(10, nxy=32)
    cam, size = _top_view(32, 32, 5)
    out = vtk_render(a, color_points=WHITE, opacity_points=[(0, 0.2), (255, 0.2)],
                     clip_planes=[((15.5, 0, 0), (1, 0, 0))], camera=cam, size=size,
                     mapper=mapper)
    alpha = out["image"][..., 3]
    r, left = _pixel(7.5, 15.5, 32)
    _, right = _pixel(23.5, 15.5, 32)
    assert alpha[r, left] == 0.0
    assert alpha[r, right] == pytest.approx(1 - 0.8**10, abs=TOL)


@pytest.mark.parametrize("mapper", MAPPERS)
def test_cropping_subvolume(mapper):
    a = _slab(10, nxy=32)
    cam, size = _top_view(32, 32, 5)
    out = vtk_render(a, color_points=WHITE, opacity_points=[(0, 1), (255, 1)],
                     cropping=((8, 24), (0, 31), (0, 10)), camera=cam, size=size,
                     mapper=mapper)
    alpha = out["image"][..., 3]
    r, c_out = _pixel(3.5, 15.5, 32)
    _, c_in = _pixel(15.5, 15.5, 32)
    assert alpha[r, c_out] == 0.0 and alpha[r, c_in] > 0.99


def test_labels_classify_exactly():
    # Labels 1..3 listed, 4 not listed (transparent), 0 background not listed.
    a = np.zeros((6, 32, 32), np.uint8)
    a[:, :, 0:8] = 1
    a[:, :, 8:16] = 2
    a[:, :, 16:24] = 4
    a[:, :, 24:32] = 3
    colors = {1: (1, 0, 0, 1), 2: (0, 1, 0, 1), 3: (0.2, 0.4, 0.6, 1)}
    cam, size = _top_view(32, 32, 2.5)
    img = vtk_render(a, labels=colors, interpolation="nearest", camera=cam, size=size)["image"]
    for x, want in ((3.5, (1, 0, 0, 1)), (11.5, (0, 1, 0, 1)), (19.5, (0, 0, 0, 0)),
                    (27.5, (0.2, 0.4, 0.6, 1))):
        r, c = _pixel(x, 15.5, 32)
        np.testing.assert_allclose(img[r, c], want, atol=TOL)


def test_frames_and_timings():
    a = _slab(8)
    out = vtk_render(a, color_points=WHITE, opacity_points=[(0, 0.1), (255, 0.1)],
                     size=(64, 64), frames=4, orbit_step_deg=10.0)
    assert len(out["seconds"]) == 4 and all(s > 0 for s in out["seconds"])
    # Last frame is 30 degrees from the first, and the clipping range follows.
    first = vtk_render(a, color_points=WHITE, opacity_points=[(0, 0.1), (255, 0.1)],
                       size=(64, 64), azimuth=30.0)
    assert out["camera"]["position"] == pytest.approx(first["camera"]["position"])
    assert out["camera"]["clipping_range"] == pytest.approx(first["camera"]["clipping_range"])
    np.testing.assert_array_equal(out["image"], first["image"])


def test_bad_arguments_raise():
    a = _slab(4)
    with pytest.raises(ValueError):
        vtk_render(a, blend="iso", mapper="fixed", iso_values=(50,))
    with pytest.raises(ValueError):
        vtk_render(a, blend="bogus")
    with pytest.raises(ValueError):
        vtk_render(a, labels={1: (1, 1, 1, 1)}, opacity_points=[(0, 1)])
    with pytest.raises(TypeError):
        vtk_render(a.astype(np.complex64))


def test_many_calls_in_one_process():
    # One window per call, finalized: 30 calls must neither crash nor leak
    # file descriptors (each EGL context opens a few).
    a = _slab(6, nxy=8)
    kw = dict(color_points=WHITE, opacity_points=[(0, 0.3), (255, 0.3)], size=(32, 32))
    ref = vtk_render(a, **kw)["image"]
    fds0 = len(os.listdir("/proc/self/fd")) if os.path.isdir("/proc/self/fd") else 0
    for i in range(30):
        out = vtk_render(a, mapper=MAPPERS[i % 2], **kw)
        if i % 2 == 0:
            np.testing.assert_array_equal(out["image"], ref)
    fds1 = len(os.listdir("/proc/self/fd")) if os.path.isdir("/proc/self/fd") else 0
    assert fds1 - fds0 < 10


def test_no_vtk_render_after_a_qt_gl_context(monkeypatch):
    """After napari's viewer ran in this process (a QApplication, vispy's OpenGL context), VTK's
    EGL renders come out wrong: the harness refuses, naming the cause, instead of failing every
    comparison."""
    import sys
    import types

    class App:
        @staticmethod
        def instance():
            return object()

    monkeypatch.setitem(sys.modules, "PyQt5.QtWidgets", types.SimpleNamespace(QApplication=App))
    with pytest.raises(RuntimeError, match="Qt application.*separate pytest processes"):
        vtk_render(np.full((4, 4, 4), 100, np.uint8), color_points=[(0, 1, 1, 1), (255, 1, 1, 1)],
                   opacity_points=[(0, 1.0), (255, 1.0)], size=(8, 8))
