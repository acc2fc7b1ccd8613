"""Property tests of the public API (hypothesis): random transfer functions, cameras, transforms,
crops, clip planes and voxel types give either a clear ``VoxrayError`` or an image — never a panic
(a ``RuntimeError`` from Rust), never another exception — and the same bytes on 1 and 2 threads."""

from __future__ import annotations

import os

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, example, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import voxray  # noqa: E402
from voxray.errors import VoxrayError  # noqa: E402

DTYPES = [np.uint8, np.int8, np.uint16, np.int16, np.int32, np.uint32, np.float32, np.float64]
#: VOXRAY_PROPERTY_EXAMPLES raises the count for a long run (bench/RESULTS.md, "Fuzzing").
PROFILE = settings(max_examples=int(os.environ.get("VOXRAY_PROPERTY_EXAMPLES", "80")), deadline=None,
                   suppress_health_check=[HealthCheck.too_slow], derandomize="VOXRAY_PROPERTY_EXAMPLES" not in os.environ)

any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
sane = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
#: The magnitudes that break arithmetic: spans that overflow, steps that underflow.
extreme = st.sampled_from([1e308, -1e308, 1.7976931348623157e308, 1e-308, -5e-324, 0.0, -0.0, 1e38, 3.5e38, 1e154])
wild = st.one_of(sane, extreme, any_float)


@st.composite
def volumes(draw) -> voxray.Volume:
    dtype = draw(st.sampled_from(DTYPES))
    shape = tuple(draw(st.lists(st.integers(1, 9), min_size=3, max_size=3)))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    info = np.iinfo(dtype) if np.issubdtype(dtype, np.integer) else None
    if info is not None:
        lo, hi = max(info.min, -1000), min(info.max, 1000)
        arr = rng.integers(lo, hi, size=shape, endpoint=True).astype(dtype)
    else:
        arr = (rng.standard_normal(shape) * draw(st.floats(1e-3, 1e3))).astype(dtype)
    spacing = draw(st.lists(st.floats(0.01, 100), min_size=3, max_size=3))
    origin = draw(st.lists(sane, min_size=3, max_size=3))
    return voxray.Volume(arr, spacing=spacing, origin=origin)


def points(n_values: int, value: st.SearchStrategy) -> st.SearchStrategy:
    return st.lists(st.tuples(wild, *([value] * n_values)), min_size=0, max_size=6)


def _render(vol, threads, **kw):
    return np.asarray(voxray.render(vol, size=(12, 10), threads=threads, backend="cpu", **kw))


def _image_or_clear_error(vol, **kw) -> None:
    try:
        one = _render(vol, 1, **kw)
    except VoxrayError as exc:
        assert str(exc).strip() and "Traceback" not in str(exc), exc
        return
    two = _render(vol, 2, **kw)
    assert one.shape == (10, 12, 4) and one.dtype == np.uint8
    assert np.array_equal(one, two), "1 and 2 threads gave different bytes"


@PROFILE
@given(vol=volumes(), color=points(3, st.floats(0, 1)), opacity=points(1, st.one_of(st.floats(0, 1), wild)),
       blend=st.sampled_from(["composite", "mip", "minip", "average", "additive"]),
       interpolation=st.sampled_from(["nearest", "linear"]), shade=st.booleans())
@example(vol=voxray.Volume(np.arange(27, dtype=np.float32).reshape(3, 3, 3)), color=[],
         opacity=[(-1e308, 0.0), (1e308, 1.0)], blend="composite", interpolation="linear", shade=False)
def test_random_transfer_functions(vol, color, opacity, blend, interpolation, shade):
    try:
        ctf = voxray.ColorTF(color) if color else None
        otf = voxray.OpacityTF(opacity) if opacity else None
    except VoxrayError:
        return
    _image_or_clear_error(vol, color=ctf, opacity=otf, blend=blend, interpolation=interpolation, shade=shade)


@PROFILE
@given(vol=volumes(), azimuth=wild, elevation=wild, roll=wild, zoom=wild, dolly=wild, parallel=st.booleans())
def test_random_cameras(vol, azimuth, elevation, roll, zoom, dolly, parallel):
    _image_or_clear_error(vol, azimuth=azimuth, elevation=elevation, roll=roll, zoom=zoom, dolly=dolly,
                          parallel=parallel)


@PROFILE
@given(vol=volumes(), planes=st.lists(st.lists(wild, min_size=6, max_size=6), max_size=3),
       crop=st.one_of(st.none(), st.lists(wild, min_size=6, max_size=6)),
       sample_distance=st.one_of(st.none(), st.floats(1e-3, 1e3), wild))
def test_random_clipping_and_crops(vol, planes, crop, sample_distance):
    planes = [(tuple(p[:3]), tuple(p[3:])) for p in planes]
    _image_or_clear_error(vol, clip_planes=planes, crop=crop, sample_distance=sample_distance)


@PROFILE
@given(vol=volumes(), matrix=st.lists(wild, min_size=16, max_size=16), blend=st.sampled_from(["composite", "mip"]))
def test_random_transforms(vol, matrix, blend):
    m = np.array(matrix, dtype=np.float64).reshape(4, 4)
    try:
        layer = voxray.Layer(vol, transform=m, blend=blend)
    except VoxrayError:
        return
    _image_or_clear_error([layer, voxray.Layer(vol)])


@PROFILE
@given(dtype=st.sampled_from(DTYPES + [np.int64, np.uint64, np.float16, np.bool_, np.complex64]),
       values=st.lists(wild, min_size=1, max_size=8))
def test_random_arrays_are_a_volume_or_a_clear_error(dtype, values):
    with np.errstate(all="ignore"):
        arr = np.resize(np.array(values, dtype=np.float64), (2, 2, 2)).astype(dtype)
    try:
        vol = voxray.Volume(arr)
    except VoxrayError:
        return
    _image_or_clear_error(vol)
