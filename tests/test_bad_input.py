"""The Python API on bad input: a clear exception naming the problem, or the documented result.

Never a crash, never a Rust panic (a RuntimeError "internal error in voxray"), never a silently
wrong image.  File-reading errors are covered by test_io.py.
"""

from __future__ import annotations

import math
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import voxray
from voxray import Camera, ColorFileError, ColorTF, LabelTable, OpacityTF, Volume, VoxrayError, render

RNG = np.random.default_rng(7)
ARRAY = RNG.random((8, 9, 10)).astype(np.float32)  # (nz, ny, nx)
SMALL = dict(size=(16, 12))


@pytest.fixture(scope="module")
def vol():
    return Volume(ARRAY)


def raises(fn, *fragments, types=(VoxrayError,)):
    """Calls fn, expects one of ``types`` whose message contains every fragment; returns the message."""
    with pytest.raises(Exception) as info:
        fn()
    exc = info.value
    message = str(exc)
    assert isinstance(exc, types), f"{type(exc).__name__}: {message}"
    assert not isinstance(exc, RuntimeError), message
    assert "internal error" not in message, message  # a Rust panic
    for fragment in fragments:
        assert fragment in message, (fragment, message)
    return message


def test_voxray_error_is_a_value_error():
    assert issubclass(VoxrayError, ValueError)
    assert issubclass(ColorFileError, VoxrayError)


# --------------------------------------------------------------------------
# Arrays
# --------------------------------------------------------------------------


# bool and 64-bit integers are accepted when they fit (tests/test_adopt.py).
@pytest.mark.parametrize("dtype", ["complex64", "complex128", "float16", "object", "U2"])
def test_unsupported_pixel_types(dtype):
    array = np.zeros((3, 4, 5), dtype=dtype)
    message = raises(lambda: Volume(array), "unsupported voxel type", str(np.dtype(dtype)), types=(VoxrayError, TypeError))
    assert "float32" in message  # says what is supported


@pytest.mark.parametrize("shape", [(0, 4, 5), (3, 0, 5), (3, 4, 0)])
def test_zero_sized_axis(shape):
    raises(lambda: Volume(np.zeros(shape, np.float32)), "zero-sized", str(shape))


@pytest.mark.parametrize("shape", [(4, 5), (2, 3, 4, 5), (5,), ()])
def test_not_3d(shape):
    raises(lambda: Volume(np.zeros(shape, np.float32)), "3D", str(shape))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nan_and_inf_voxels(dtype, bad):
    array = ARRAY.astype(dtype)
    array[1, 2, 3] = bad  # (k, j, i): i = 3, j = 2, k = 1
    array[5, 0, 0] = bad
    array[7, 8, 9] = bad
    message = raises(lambda: Volume(array), "3 voxel(s)", "(3, 2, 1)")
    assert "NaN" in message or "inf" in message


def test_non_contiguous_array_is_made_contiguous(vol):
    reference = np.asarray(render(vol, **SMALL))
    big = np.zeros((8, 9, 20), np.float32)
    big[:, :, ::2] = ARRAY
    strided = big[:, :, ::2]
    assert not strided.flags.c_contiguous
    np.testing.assert_array_equal(np.asarray(render(Volume(strided), **SMALL)), reference)
    fortran = np.asfortranarray(ARRAY)
    assert not fortran.flags.c_contiguous
    np.testing.assert_array_equal(np.asarray(render(Volume(fortran), **SMALL)), reference)
    transposed = np.ascontiguousarray(ARRAY.transpose(2, 1, 0)).transpose(2, 1, 0)
    np.testing.assert_array_equal(np.asarray(render(Volume(transposed), **SMALL)), reference)


@pytest.mark.parametrize("dtype", ["float32", "float64", "int16", "uint16", "int32", "uint32"])
def test_big_endian_array_renders_like_native(dtype):
    native = (ARRAY * 1000).astype(dtype)
    swapped = native.astype(np.dtype(dtype).newbyteorder(">"))
    assert not swapped.dtype.isnative and np.array_equal(swapped, native)
    vn = Volume(native)
    vs = Volume(swapped)  # must work: the voxels are byte-swapped to native order
    assert vs.range == vn.range
    assert vs.dtype == native.dtype
    np.testing.assert_array_equal(np.asarray(render(vs, **SMALL)), np.asarray(render(vn, **SMALL)))


# --------------------------------------------------------------------------
# Geometry
# --------------------------------------------------------------------------


@pytest.mark.parametrize("spacing, shown", [((-1, 1, 1), "-1"), ((1, 0, 1), "0"), ((1, 1, math.nan), "NaN"),
                                            ((1, math.inf, 1), "inf")])
def test_bad_spacing(spacing, shown):
    raises(lambda: Volume(ARRAY, spacing=spacing), "spacing", shown)


def test_spacing_wrong_length():
    raises(lambda: Volume(ARRAY, spacing=(1, 1)), "spacing")


def test_singular_direction():
    raises(lambda: Volume(ARRAY, direction=[[1, 0, 0], [1, 0, 0], [0, 0, 1]]), "direction", "singular")
    raises(lambda: Volume(ARRAY, direction=np.zeros((3, 3))), "direction", "singular")
    raises(lambda: Volume(ARRAY, direction=np.eye(2)), "direction", "3x3")


def test_bad_world_from_volume():
    projective = np.eye(4)
    projective[3, 2] = 1.0
    raises(lambda: Volume(ARRAY, world_from_volume=projective), "world_from_volume", "affine")
    raises(lambda: Volume(ARRAY, world_from_volume=np.diag([1.0, 0.0, 1.0, 1.0])), "world_from_volume", "singular")
    nan = np.eye(4)
    nan[0, 3] = math.nan
    raises(lambda: Volume(ARRAY, world_from_volume=nan), "world_from_volume")
    raises(lambda: Volume(ARRAY, world_from_volume=np.eye(3)), "world_from_volume", "4x4")


# --------------------------------------------------------------------------
# Transfer functions, label tables, colour files
# --------------------------------------------------------------------------


def test_tf_points_out_of_order():
    raises(lambda: OpacityTF([(0, 0), (10, 1), (5, 0.5)]), "opacity", "point 2", "increasing")
    raises(lambda: ColorTF([(10, 0, 0, 0), (0, 1, 1, 1)]), "color", "point 1", "increasing")


def test_tf_points_duplicated():
    raises(lambda: OpacityTF([(0, 0), (3, 0.5), (3, 1)]), "opacity", "x = 3", "distinct")


@pytest.mark.parametrize("points", [[(0, 0), (math.nan, 1)], [(math.nan, 0), (1, 1)], [(0, 0), (1, math.nan)],
                                    [(0, 0), (math.inf, 1)]])
def test_tf_points_nan(points):
    message = raises(lambda: OpacityTF(points), "opacity", "point")
    assert "NaN" in message or "nan" in message or "infinite" in message


def test_tf_values_outside_unit_interval():
    raises(lambda: OpacityTF([(0, 0), (100, 1.5)]), "opacity", "point 1", "1.5", "[0, 1]")
    raises(lambda: OpacityTF([(0, -0.1)]), "opacity", "point 0", "-0.1")
    raises(lambda: ColorTF([(0, 0, 0, 0), (100, 1, 2, 1)]), "color", "point 1", "2.0", "[0, 1]")
    raises(lambda: ColorTF([(0, 0, 0, 255)]), "color", "point 0", "255")


def test_tf_empty_and_malformed():
    raises(lambda: OpacityTF([]), "opacity", "at least one point")
    raises(lambda: ColorTF([]), "color", "at least one point")
    raises(lambda: ColorTF([(0, 1, 1)]), "color", "point 0")
    raises(lambda: OpacityTF([("a", 1)]), "opacity", "point 0")


def test_tf_midpoint_and_sharpness_ranges(vol):
    raises(lambda: render(vol, color=ColorTF([(0, 0, 0, 0, 2.0, 0.0), (1, 1, 1, 1)]), **SMALL), "color", "midpoint")
    raises(lambda: render(vol, opacity=OpacityTF([(0, 0, 0.5, -1.0), (1, 1)]), **SMALL), "opacity", "sharpness")


def test_tf_checks_also_in_the_core(vol):
    """The Rust core validates points itself (no panic when the Python checks are bypassed)."""
    color = [[0, 0, 0, 0, 0.5, 0], [1, 1, 1, 1, 0.5, 0]]
    ok = [[0, 0, 0.5, 0], [1, 1, 0.5, 0]]
    for opacity, fragment in [([[1, 0, 0.5, 0], [0, 1, 0.5, 0]], "increasing"), ([[0, 0, 0.5, 0], [0, 1, 0.5, 0]], "distinct"),
                              ([[0, math.nan, 0.5, 0]], "NaN"), ([[0, 2, 0.5, 0]], "[0, 1]"), ([], "at least one")]:
        raises(lambda opacity=opacity: voxray._core.Layer(vol._vol, color=color, opacity=opacity), "opacity", fragment)
    raises(lambda: voxray._core.Layer(vol._vol, color=color, opacity=ok, blend="iso"), "iso")
    # The scene-level checks are in the core too.
    cam = Camera.looking_at(vol.bounds)
    layer = voxray._core.Layer(vol._vol, color=color, opacity=ok)
    raises(lambda: voxray._core.render_scene([], width=4, height=4, camera=cam), "at least one")
    raises(lambda: voxray._core.render_scene([layer], width=4, height=4, camera=cam, overlap="under"), "overlap", "mix")
    hidden = voxray._core.Layer(vol._vol, color=color, opacity=ok, visible=False)
    raises(lambda: voxray._core.render_scene([hidden], width=4, height=4, camera=cam), "hidden")
    masked = voxray._core.Layer(vol._vol, color=color, opacity=ok, mask=(3, [1], True))
    raises(lambda: voxray._core.render_scene([masked], width=4, height=4, camera=cam), "layers[0].mask", "3")


def test_label_table_bad_values():
    raises(lambda: LabelTable({1: (1, 0, 0)}, opacity=1.5), "opacity", "1.5")
    raises(lambda: LabelTable({1: (1, 0, 0)}, opacity=math.nan), "opacity", "nan")
    raises(lambda: LabelTable({1: (1, 2, 0)}), "label 1", "colour")
    raises(lambda: LabelTable({1: (300, 0, 0)}, scale=255), "label 1", "300")
    raises(lambda: LabelTable({1: (1, 0, 0)}, missing="skip"), "missing", "skip")


def test_colorfile_malformed_line(tmp_path):
    path = tmp_path / "labels.txt"
    path.write_text("0,background,0,0,0\n1,blood,250,128,114\n# comment\n2,brain,245,245\n")
    with pytest.raises(ColorFileError) as info:
        LabelTable.from_colorfile(path, opacity=0.25)
    assert info.value.line == 4
    assert f"{path}, line 4" in str(info.value)


# --------------------------------------------------------------------------
# Image size, camera
# --------------------------------------------------------------------------


@pytest.mark.parametrize("size, shown", [((0, 10), "0x10"), ((10, 0), "10x0"), ((-5, 10), "-5x10"), ((10, -1), "10x-1")])
def test_size_zero_or_negative(vol, size, shown):
    raises(lambda: render(vol, size=size), "size", shown)


@pytest.mark.parametrize("size", [(100000, 100000), (10**9, 10**9), (2**40, 2), (16385, 1)])
def test_absurd_size_fails_fast(vol, size):
    t0 = time.perf_counter()
    raises(lambda: render(vol, size=size), "size", f"{size[0]}x{size[1]}", "too large")
    assert time.perf_counter() - t0 < 1.0


@pytest.mark.parametrize("size", ["16x12", 16, (16,), (16, 12, 3), (16, None)])
def test_size_not_a_pair(vol, size):
    raises(lambda: render(vol, size=size), "size")


def test_camera_at_focal_point(vol):
    cam = Camera(position=(1, 2, 3), focal_point=(1, 2, 3))
    raises(lambda: render(vol, camera=cam, **SMALL), "camera", "focal point")


@pytest.mark.parametrize("up", [(0, 0, 1), (0, 0, -3), (0, 0, 0)])
def test_camera_view_up_parallel_to_view_direction(vol, up):
    cam = Camera(position=(4.5, 4, 50), focal_point=(4.5, 4, 3.5), view_up=up)
    raises(lambda: render(vol, camera=cam, **SMALL), "camera", "view up", "parallel")


def test_camera_bad_numbers(vol):
    raises(lambda: render(vol, camera=Camera(position=(0, math.nan, 10)), **SMALL), "camera", "finite")
    raises(lambda: render(vol, camera=Camera(position=(0, 0, 10), view_angle=0), **SMALL), "camera", "view angle")
    raises(lambda: render(vol, camera=Camera(position=(0, 0, 10), view_angle=180), **SMALL), "camera", "view angle")
    raises(lambda: render(vol, camera=Camera(position=(0, 0, 10), parallel_projection=True, parallel_scale=0), **SMALL),
           "camera", "parallel scale")


@pytest.mark.parametrize("zoom, shown", [(0, "0"), (-1, "-1"), (-0.5, "-0.5"), (math.nan, "NaN"), (math.inf, "inf")])
def test_zoom_zero_or_negative(vol, zoom, shown):
    raises(lambda: render(vol, zoom=zoom, **SMALL), "zoom", shown)
    cam = Camera.looking_at(vol.bounds)
    raises(lambda: render(vol, camera=cam, zoom=zoom, **SMALL), "zoom", shown)


def test_dolly_zero(vol):
    raises(lambda: render(vol, dolly=0, **SMALL), "dolly", "0")


# --------------------------------------------------------------------------
# Render settings
# --------------------------------------------------------------------------


@pytest.mark.parametrize("distance, shown", [(0, "0"), (-1, "-1"), (math.nan, "NaN"), (math.inf, "inf")])
def test_sample_distance_invalid(vol, distance, shown):
    raises(lambda: render(vol, sample_distance=distance, **SMALL), "sample_distance", shown)


@pytest.mark.parametrize("distance", [1e-9, 1e-12, 5e-324])
def test_sample_distance_absurdly_small_fails_fast(vol, distance):
    t0 = time.perf_counter()
    message = raises(lambda: render(vol, sample_distance=distance, **SMALL), "sample_distance", "samples")
    assert time.perf_counter() - t0 < 1.0
    assert any(ch.isdigit() for ch in message.split("samples")[0])  # names the sample count


def test_opacity_unit_distance_invalid(vol):
    for value, shown in [(0, "0"), (-2, "-2"), (math.nan, "NaN")]:
        raises(lambda value=value: render(vol, opacity_unit_distance=value, **SMALL), "opacity_unit_distance", shown)


def test_iso_without_values(vol):
    raises(lambda: render(vol, blend="iso", **SMALL), "iso")
    raises(lambda: render(vol, blend="iso", iso=[], **SMALL), "iso")
    raises(lambda: render(vol, blend="iso", iso=math.nan, **SMALL), "iso", "NaN")


@pytest.mark.parametrize("blend", ["MIP", "max", "", "isosurface"])
def test_unknown_blend(vol, blend):
    message = raises(lambda: render(vol, blend=blend, **SMALL), "blend", repr(blend))
    assert "composite" in message and "mip" in message  # lists the choices


@pytest.mark.parametrize("interp", ["cubic", "Linear", "trilinear"])
def test_unknown_interpolation(vol, interp):
    message = raises(lambda: render(vol, interpolation=interp, **SMALL), "interpolation", repr(interp))
    assert "nearest" in message


def test_labels_together_with_color(vol):
    labels = LabelTable({1: (1, 0, 0)})
    raises(lambda: render(vol, labels=labels, color=ColorTF([(0, 1, 1, 1)]), **SMALL), "labels")
    raises(lambda: render(vol, labels=labels, opacity=OpacityTF([(0, 1)]), **SMALL), "labels")
    raises(lambda: render(vol, labels=labels, cmap="viridis", **SMALL), "labels")
    raises(lambda: render(vol, labels={1: (1, 0, 0)}, **SMALL), "labels", "LabelTable")


def test_not_a_volume():
    raises(lambda: render("head.nii", **SMALL), "Volume", "numpy array", "str")
    raises(lambda: render([ARRAY, None], **SMALL), "item 1", "NoneType")


def test_reversed_range_is_an_error(vol):
    # range=(hi, lo) must not be silently replaced by another range (a wrong image)
    raises(lambda: render(vol, range=(1.0, 0.0), **SMALL), "range")
    raises(lambda: render(vol, range=(math.nan, 1.0), **SMALL), "range")


def test_bad_background(vol):
    for bg in [(0, 0, 0, 0), (1.5, 0, 0), (-0.1, 0, 0), (math.nan, 0, 0)]:
        raises(lambda bg=bg: render(vol, background=bg, **SMALL), "background")


def test_bad_clip_planes(vol):
    raises(lambda: render(vol, clip_planes=[((0, 0, 0), (0, 0, 0))], **SMALL), "plane 0", "normal")
    raises(lambda: render(vol, clip_planes=[((0, 0, math.nan), (0, 0, 1))], **SMALL), "plane 0", "finite")
    raises(lambda: render(vol, clip_planes=[(0, 0, 1)], **SMALL), "plane 0")


def test_clip_that_removes_everything(vol):
    away = [((0, 0, 1000), (0, 0, 1))]  # keeps only z > 1000: nothing of the volume
    img = np.asarray(render(vol, clip_planes=away, background=None, **SMALL))
    assert img.shape == (12, 16, 4)
    assert not img.any()
    blue = np.asarray(render(vol, clip_planes=away, background=(0, 0, 1), **SMALL))
    assert (blue.reshape(-1, 4) == (0, 0, 255, 255)).all()
    # two half-spaces that do not overlap
    c = vol.center
    disjoint = [(c, (1, 0, 0)), ((c[0] - 1, c[1], c[2]), (-1, 0, 0))]
    assert not np.asarray(render(vol, clip_planes=disjoint, background=None, **SMALL)).any()


def test_crop(vol):
    outside = ((100, 200), (100, 200), (100, 200))
    img = np.asarray(render(vol, crop=outside, background=None, **SMALL))
    assert img.shape == (12, 16, 4) and not img.any()
    blue = np.asarray(render(vol, crop=outside, background=(0, 0, 1), **SMALL))
    assert (blue.reshape(-1, 4) == (0, 0, 255, 255)).all()
    raises(lambda: render(vol, crop=((5, 2), (0, 8), (0, 7)), **SMALL), "crop", "axis 0", "min <= max")
    raises(lambda: render(vol, crop=((0, 9), (0, 8), (7, 0)), **SMALL), "crop", "axis 2")
    raises(lambda: render(vol, crop=((0, math.nan), (0, 8), (0, 7)), **SMALL), "crop", "NaN")
    raises(lambda: render(vol, crop=((0, 9), (0, 8)), **SMALL), "crop")
    whole = np.asarray(render(vol, crop=((-10, 100), (-10, 100), (-10, 100)), **SMALL))
    np.testing.assert_array_equal(whole, np.asarray(render(vol, **SMALL)))


@pytest.mark.parametrize("threads", [0, -1])
def test_threads_invalid(vol, threads):
    raises(lambda: render(vol, threads=threads, **SMALL), "threads", str(threads))


def test_threads_absurdly_many_fail_fast():
    # threads=1_000_000 must be refused (or capped) at once, not spawn a million OS threads
    code = (
        "import numpy as np, voxray\n"
        "v = voxray.Volume(np.ones((4, 4, 4), np.float32))\n"
        "try:\n"
        "    voxray.render(v, size=(8, 8), threads=1_000_000)\n"
        "except voxray.VoxrayError as e:\n"
        "    assert 'threads' in str(e), e\n"
        "print('done')\n"
    )
    try:
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=5)
    except subprocess.TimeoutExpired:
        pytest.fail("render(threads=1_000_000) did not return within 5 s")
    assert proc.returncode == 0, proc.stderr
    assert "done" in proc.stdout


def test_threads_do_not_change_the_image(vol):
    ref = np.asarray(render(vol, threads=1, **SMALL))
    np.testing.assert_array_equal(np.asarray(render(vol, threads=3, **SMALL)), ref)


# --------------------------------------------------------------------------
# Threads and the GIL
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def heavy():
    rng = np.random.default_rng(3)
    z, y, x = np.mgrid[0:48, 0:48, 0:48]
    array = (np.sqrt((x - 24.0) ** 2 + (y - 24.0) ** 2 + (z - 24.0) ** 2) < 20) * 100.0 + rng.random((48, 48, 48)) * 50
    vol = Volume(array.astype(np.float32))
    kw = dict(size=(160, 128), sample_distance=0.25, threads=1, azimuth=30, elevation=20, shade=True)
    return vol, kw


def test_concurrent_renders_give_identical_images(heavy):
    vol, kw = heavy
    reference = np.asarray(render(vol, **kw))
    results = [None, None]
    errors = []

    def work(n):
        try:
            results[n] = np.asarray(render(vol, **kw))
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    workers = [threading.Thread(target=work, args=(n,)) for n in range(2)]
    for w in workers:
        w.start()
    for w in workers:
        w.join(timeout=60)
    assert not any(w.is_alive() for w in workers), "concurrent renders did not finish"
    assert not errors, errors
    for result in results:
        np.testing.assert_array_equal(result, reference)


def test_render_releases_the_gil(heavy):
    vol, kw = heavy
    # A render long enough to watch this thread tick: the step shrinks until one render takes
    # 0.2 s on this machine (a fixed size was too quick on a fast one).
    kw = dict(kw, size=(320, 256), sample_distance=0.1)
    for _ in range(6):
        t0 = time.perf_counter()
        render(vol, **kw)
        if time.perf_counter() - t0 > 0.2:
            break
        kw["sample_distance"] /= 2
    span = {}

    def work():
        span["start"] = time.perf_counter()
        render(vol, **kw)
        span["end"] = time.perf_counter()

    worker = threading.Thread(target=work)
    worker.start()
    ticks = []
    while worker.is_alive():
        ticks.append(time.perf_counter())
        time.sleep(0.002)
    worker.join()
    start, end = span["start"], span["end"]
    duration = end - start
    middle = [t for t in ticks if start + 0.25 * duration < t < start + 0.75 * duration]
    # while the Rust core renders, this (Python) thread keeps running
    assert duration > 0.05
    assert len(middle) >= 3, (duration, len(ticks), len(middle))


# --------------------------------------------------------------------------
# A file whose header lies about its compressed size
# --------------------------------------------------------------------------


def test_metaimage_with_wrong_compressed_size_is_read_completely(shared_data):
    """frogtissue.mhd says CompressedDataSize = 260020; the .zraw is one complete 262087-byte zlib
    stream. The reader must decode all of it (or fail), never return undefined voxels."""
    import zlib

    raw = (shared_data / "vtk-frogtissue-labels" / "frogtissue.zraw").read_bytes()
    d = zlib.decompressobj()
    truth = np.frombuffer(d.decompress(raw), np.uint8)
    assert d.eof and truth.size == 500 * 470 * 136
    truth = truth.reshape(136, 470, 500)
    for _ in range(2):  # undefined memory shows up as different values from one read to the next
        got = voxray.read(shared_data / "vtk-frogtissue-labels" / "frogtissue.mhd").array
        bad = np.argwhere(got != truth)
        first = tuple(int(v) for v in bad[0]) if bad.size else None
        assert bad.size == 0, f"{len(bad)} voxels differ from the zlib stream, the first at (k, j, i) = {first}"
