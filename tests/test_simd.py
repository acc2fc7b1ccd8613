"""The CPU engine's speed paths change no bit of the image.

``simd=True`` (the default) runs batched sample loops (8 samples at a time, AVX2 kernels chosen at
run time where the CPU has them), interleaves neighbouring rays, merges runs of drawn blocks, walks
only the box of blocks a transfer function can draw, and starts MIP/MinIP rays from their
neighbours' values. ``simd=False`` runs the plain per-sample loops. The promise is the same bytes
(premultiplied float32), with skipping on or off and for any thread count; speed is measured in
``bench/``, not here.
"""

from __future__ import annotations

import numpy as np
import pytest

import voxray
from voxray import ColorTF, LabelTable, OpacityTF, Volume


def _premultiplied_variants(vol, **kw):
    """(simd, skipping, threads) -> premultiplied bytes for the scene ``kw``."""
    out = {}
    for simd, skip, threads in [(True, True, None), (False, True, 1), (True, False, 1), (False, False, 2),
                                (True, True, 1), (True, True, 3)]:
        img = voxray.render(vol, simd=simd, empty_space_skipping=skip, threads=threads, background=None, **kw)
        out[(simd, skip, threads)] = img.premultiplied
    return out


def _assert_all_equal(variants):
    ref = variants[(False, True, 1)]
    assert ref[..., 3].max() > 0, "the test scene is empty"
    for key, img in variants.items():
        assert img.tobytes() == ref.tobytes(), f"simd, skipping, threads = {key} differs from the per-sample loop"


@pytest.fixture(scope="module")
def ct(shared_data):
    """The CT head cropped to 96x96x64 voxels (float32 after the NIfTI slope), spacing kept."""
    full = voxray.read(shared_data / "ct-avm" / "CT_AVM.nii.gz")
    a = np.ascontiguousarray(full.array[40:104, 70:166, 80:176])
    return Volume(a, spacing=full.spacing)


CT_COLOR = ColorTF([(0, 0, 0, 0), (90, 0.6, 0.3, 0.2), (300, 1.0, 0.85, 0.7), (563.2, 1, 1, 1)])
CT_OPACITY = OpacityTF([(70, 0.0), (120, 0.02), (300, 0.1), (450, 0.6), (563.2, 0.8)])


@pytest.mark.parametrize("kw", [
    dict(),
    dict(shade=True),
    dict(shade=True, gradient_opacity=OpacityTF([(0, 0.2), (40, 1.0)])),
    dict(classify_first=True, shade=True),
    dict(blend="mip"),
    dict(blend="minip"),
    dict(blend="average"),
    dict(blend="additive"),
    dict(interpolation="nearest", shade=True),
    dict(blend="mip", interpolation="nearest"),
    dict(clip_planes=[(0, 30, 0, 0.3, -1, 0.2)], shade=True),
    dict(sample_distance=0.37),
    dict(crop=((10.5, 80), (5, 90.25), (3, 50)), shade=True),
    dict(crop=((10.5, 80), (5, 90.25), (3, 50)), blend="mip"),
    dict(sample_distance=1.9, shade=True),
    dict(parallel=True, zoom=1.7),
    dict(sample_distance=2.5, blend="mip"),
])
def test_ct_is_the_same_bytes_with_every_speed_path_on_or_off(ct, kw):
    _assert_all_equal(_premultiplied_variants(ct, color=CT_COLOR, opacity=CT_OPACITY, size=(61, 47),
                                              azimuth=37, elevation=21, **kw))


@pytest.mark.parametrize("dtype", [np.uint8, np.int8, np.uint16, np.int16, np.int32, np.uint32, np.float32,
                                   np.float64])
def test_every_voxel_type_is_the_same_bytes(ct, dtype):
    """Each type has its own AVX2 gather (u32 and f64 the portable loop)."""
    a = np.asarray(ct.array, np.float64)
    scaled = np.clip(a / 563.2 * 100.0, 0, 100)
    if np.issubdtype(dtype, np.signedinteger):
        scaled = scaled - 50.0
    arr = np.round(scaled).astype(dtype)
    lo = -50 if np.issubdtype(dtype, np.signedinteger) else 0
    vol = Volume(arr, spacing=ct.spacing)
    for blend in ("composite", "mip"):
        _assert_all_equal(_premultiplied_variants(
            vol, color=ColorTF([(lo, 0.2, 0.2, 0.2), (lo + 100, 1.0, 0.8, 0.5)]),
            opacity=OpacityTF([(lo + 15, 0.0), (lo + 100, 0.5)]), blend=blend, shade=blend == "composite",
            size=(43, 37), azimuth=-50, elevation=12))


def test_frog_labels_with_their_colour_file_are_the_same_bytes(shared_data):
    """The label path (classify-first, per-label colours, hidden labels), whole and shaded."""
    frog = voxray.read(shared_data / "vtk-frogtissue-labels" / "frogtissue.mhd")
    vol = Volume(np.ascontiguousarray(frog.array[30:100, 100:300, 150:350]), spacing=frog.spacing)
    table = LabelTable.from_colorfile(shared_data / "vtk-frogtissue-labels" / "colorfile.txt", opacity=0.3,
                                      missing="hide")
    for shade in (False, True):
        _assert_all_equal(_premultiplied_variants(vol, labels=table, shade=shade, size=(57, 41), azimuth=30,
                                                  elevation=20))


def test_mip_guesses_that_fail_are_recast():
    """MIP rays start from a guess taken from their neighbours; where a ray's own maximum is below
    its guess (a bright column next to dim ones) it is cast again. Checkerboard columns of very
    different maxima make most guesses fail."""
    rng = np.random.default_rng(5)
    arr = rng.random((20, 32, 32)).astype(np.float32) * 0.1
    jj, ii = np.meshgrid(np.arange(32), np.arange(32), indexing="ij")
    arr[:, ((jj // 3) + (ii // 3)) % 2 == 0] += 0.9
    vol = Volume(arr)
    for blend in ("mip", "minip"):
        variants = _premultiplied_variants(vol, blend=blend, cmap="gray", size=(64, 64), elevation=90,
                                           parallel=True)
        _assert_all_equal(variants)
        # The top view of the checkerboard alternates bright and dim pixels.
        grey = variants[(True, True, None)][..., 0]
        fg = grey[grey > 0]
        assert fg.size > 1000 and fg.max() > 1.5 * fg.min()


def test_a_transfer_function_change_draws_what_was_empty_before():
    """The min/max grid is built once per volume; which blocks can be drawn is worked out again for
    every transfer function, so a region that was transparent (and skipped) shows when it turns
    visible: stale skip data never hides voxels."""
    arr = np.zeros((40, 40, 40), np.float32)
    arr[5:12, 5:12, 5:12] = 50.0       # invisible under the first function
    arr[30:36, 30:36, 30:36] = 200.0   # the only visible region under the first function
    vol = Volume(arr)
    kw = dict(color=ColorTF([(0, 1, 1, 1)]), size=(48, 48), azimuth=0, elevation=0, background=None)
    first = voxray.render(vol, opacity=OpacityTF([(0, 0), (100, 0), (101, 0.3)]), **kw)
    second = voxray.render(vol, opacity=OpacityTF([(0, 0), (40, 0.3)]), **kw)
    slow = voxray.render(vol, opacity=OpacityTF([(0, 0), (40, 0.3)]), simd=False, empty_space_skipping=False, **kw)
    assert second.premultiplied.tobytes() == slow.premultiplied.tobytes()
    # The small cube shows up under the second function and only there.
    drawn_first = first.premultiplied[..., 3] > 0
    drawn_second = second.premultiplied[..., 3] > 0
    assert (drawn_second & ~drawn_first).sum() > 20
