"""Progressive rendering (preview=n): fewer pixels and longer steps, upsampled; close to the still
frame, and exactly the full render at n=1."""

import numpy as np
import pytest

import voxray


def blob(n=48):
    c = np.arange(n, dtype=np.float32) - (n - 1) / 2
    z, y, x = np.meshgrid(c, c, c, indexing="ij")
    return voxray.Volume(np.exp(-(x * x + y * y + z * z) / (2 * (n / 6) ** 2)).astype(np.float32))


def test_preview_frames_are_close_to_the_still_frame_and_sized_alike():
    vol = blob()
    kw = dict(cmap="viridis", opacity=voxray.OpacityTF.ramp(0.1, 1.0, hi_opacity=0.3), azimuth=30, elevation=20,
              size=(96, 80))
    still = np.asarray(voxray.render(vol, **kw)).astype(np.float64)
    assert np.array_equal(still, np.asarray(voxray.render(vol, preview=1, **kw)))
    previous = 0.0
    for n in (2, 4):
        frame = np.asarray(voxray.render(vol, preview=n, **kw)).astype(np.float64)
        assert frame.shape == still.shape
        err = np.abs(frame - still)[..., :3].mean()
        # Smooth data: the preview is a blurred, slightly differently sampled image of the same.
        assert 0.0 < err < 2.0 * n, (n, err)
        assert err > previous
        previous = err


def test_preview_applies_to_scenes_and_is_validated():
    vol = blob(24)
    scene = voxray.Scene([voxray.Layer(vol, cmap="gray")], size=(40, 30))
    assert np.asarray(scene.render(preview=3)).shape == (30, 40, 4)
    for bad in (0, 17, 1.5, True):
        with pytest.raises(voxray.VoxrayError, match="preview"):
            voxray.render(vol, preview=bad, size=(8, 8))
