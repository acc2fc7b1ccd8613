"""The rendered Image's conversions (to float over a background or straight alpha, to uint8):
band by band, they give the whole-image formulas' bits."""

import numpy as np
import pytest

from voxray.image import _BAND_ROWS, Image


def whole_image_float(p, background):
    """The definition, on the whole image at once."""
    alpha = p[..., 3:4]
    if background is not None:
        rgb = p[..., :3] + (1.0 - alpha) * np.asarray(background, np.float32)
        return np.concatenate([rgb, np.ones_like(alpha)], axis=-1).clip(0.0, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        rgb = np.where(alpha > 0, p[..., :3] / np.maximum(alpha, 1e-12), 0.0)
    return np.concatenate([rgb, alpha], axis=-1).clip(0.0, 1.0).astype(np.float32)


@pytest.mark.parametrize("height", [1, _BAND_ROWS - 1, _BAND_ROWS, _BAND_ROWS + 1, 3 * _BAND_ROWS + 5])
@pytest.mark.parametrize("background", [(0.0, 0.0, 0.0), (0.2, 0.5, 1.0), None])
def test_banded_conversions_match_the_whole_image_formulas(height, background):
    rng = np.random.default_rng(height)
    alpha = rng.random((height, 7, 1), dtype=np.float32) * 1.02 - 0.01  # a little outside [0, 1]
    alpha[rng.random(alpha.shape) < 0.2] = 0.0
    rgb = (rng.random((height, 7, 3), dtype=np.float32) * np.clip(alpha, 0, None) * 1.05).astype(np.float32)
    p = np.concatenate([rgb, alpha], axis=-1)
    img = Image(p, background=background)
    want = whole_image_float(p, background)
    got = img.to_float()
    assert got.dtype == np.float32 and got.shape == p.shape
    np.testing.assert_array_equal(got.view(np.uint32), want.view(np.uint32))
    np.testing.assert_array_equal(img.rgba, np.round(want * 255.0).astype(np.uint8))
    np.testing.assert_array_equal(np.asarray(img), img.rgba)


def test_over_a_background_is_opaque_and_exact():
    p = np.zeros((2, 2, 4), np.float32)
    p[0, 0] = (0.25, 0.0, 0.0, 0.5)  # half-transparent red over blue
    rgba = Image(p, background=(0, 0, 1)).rgba
    assert rgba[0, 0].tolist() == [64, 0, 128, 255]
    assert rgba[1, 1].tolist() == [0, 0, 255, 255]
    straight = Image(p, background=None).rgba
    assert straight[0, 0].tolist() == [128, 0, 0, 128] and straight[1, 1].tolist() == [0, 0, 0, 0]
