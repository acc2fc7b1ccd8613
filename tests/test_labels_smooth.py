"""The smooth label mode (interpolation="smooth"): smooth, correctly coloured label boundaries.

Truth: analytic shapes (two spheres and a torus) voxelised at low resolution and at 4x; the smooth
mode must come closest to the 4x rendering, and a two-label scene must never show a colour that
belongs to neither label."""

import numpy as np
import pytest

import voxray

EXTENT = 32.0  # world size of the shapes' box


def shapes(n: int) -> voxray.Volume:
    """Labels 1, 2 (spheres) and 3 (a torus) in a 32-unit box sampled by n voxel centres per axis."""
    s = EXTENT / n
    c = (np.arange(n) + 0.5) * s
    z, y, x = np.meshgrid(c, c, c, indexing="ij")
    lab = np.zeros((n, n, n), np.uint8)
    lab[(x - 12) ** 2 + (y - 14) ** 2 + (z - 16) ** 2 < 7.3 ** 2] = 1
    lab[(x - 21) ** 2 + (y - 18) ** 2 + (z - 15) ** 2 < 6.1 ** 2] = 2
    q = np.sqrt((x - 16) ** 2 + (z - 17) ** 2) - 8.0
    lab[q ** 2 + (y - 25) ** 2 < 2.6 ** 2] = 3
    return voxray.Volume(lab, spacing=(s, s, s), origin=(s / 2,) * 3)


TABLE = voxray.LabelTable({1: (0.9, 0.25, 0.2), 2: (0.2, 0.8, 0.3), 3: (0.25, 0.3, 0.9)}, opacity=1.0)
CAMERA = voxray.Camera.looking_at((0, EXTENT, 0, EXTENT, 0, EXTENT), azimuth=30, elevation=20, zoom=1.8)
MODES = {
    "nearest": dict(interpolation="nearest"),
    "classify-first": dict(interpolation="linear", classify_first=True),
    "interpolate-first": dict(interpolation="linear", classify_first=False),
    "smooth": dict(interpolation="smooth"),
}


def picture(volume, *, shade, size=128, **mode):
    img = voxray.render(volume, labels=TABLE, camera=CAMERA, size=(size, size), shade=shade, **mode)
    return np.asarray(img).astype(np.float64)[..., :3]


@pytest.mark.parametrize("shade", [False, True])
@pytest.mark.parametrize("reference_mode", ["nearest", "smooth"])
def test_smooth_mode_is_closest_to_the_4x_voxelisation(shade, reference_mode):
    low, high = shapes(24), shapes(96)
    reference = picture(high, shade=shade, **MODES[reference_mode])
    errors = {name: float(np.abs(picture(low, shade=shade, **mode) - reference).mean()) for name, mode in MODES.items()}
    others = min(v for k, v in errors.items() if k != "smooth")
    # The margin, stated: at least 10% less error than the best other mode.
    assert errors["smooth"] < 0.9 * others, errors


def test_two_labels_never_show_a_third_colour():
    """Labels 1 and 3 touch; label 2 (green) is in the table but not in the volume. Averaging ids
    (interpolate-first) invents green on the 1|3 boundary; the smooth mode never does: every
    pixel is a non-negative mix of the two labels' colours (over a transparent background)."""
    n = 24
    c = np.arange(n) + 0.5
    z, y, x = np.meshgrid(c, c, c, indexing="ij")
    lab = np.zeros((n, n, n), np.uint8)
    lab[(x - 9) ** 2 + (y - 12) ** 2 + (z - 12) ** 2 < 6.5 ** 2] = 1
    lab[(x - 15.5) ** 2 + (y - 12) ** 2 + (z - 12) ** 2 < 6.5 ** 2] = 3
    vol = voxray.Volume(lab)
    colors = {1: (0.9, 0.5, 0.1), 2: (0.0, 1.0, 0.0), 3: (0.1, 0.2, 0.9)}
    table = voxray.LabelTable(colors, opacity=0.6)
    basis = np.array([colors[1], colors[3]]).T  # 3x2

    def off_segment(**mode):
        img = voxray.render(vol, labels=table, size=(96, 96), azimuth=20, elevation=30, background=None, **mode)
        rgb = img.premultiplied[..., :3].reshape(-1, 3).astype(np.float64)
        coef, *_ = np.linalg.lstsq(basis, rgb.T, rcond=None)
        residual = np.abs(basis @ coef - rgb.T).max(axis=0)
        return int(np.sum((residual > 2e-3) | (coef.min(axis=0) < -2e-3))), int(np.sum(rgb.max(axis=1) > 0.02))

    bad, drawn = off_segment(interpolation="smooth")
    assert drawn > 1000 and bad == 0, (bad, drawn)
    bad_if, _ = off_segment(interpolation="linear", classify_first=False)
    assert bad_if > 20, "the test scene should show interpolate-first's wrong colours"


def test_per_label_gradient_opacity_draws_only_that_labels_boundary():
    vol = shapes(32)
    plain = TABLE.copy()
    shell = TABLE.copy().set_gradient_opacity(1, voxray.OpacityTF([(0.0, 0.0), (0.3, 1.0)]))
    kw = dict(interpolation="smooth", size=(96, 96), camera=CAMERA, background=None)
    a = voxray.render(vol, labels=plain, **kw).premultiplied
    b = voxray.render(vol, labels=shell, **kw).premultiplied
    # Label 1's interior no longer counts, but its boundary does: with opacity 1 per unit the
    # sphere was opaque, and its shell alone still covers the same pixels.
    assert (b[..., 3] > 0.5).sum() > 0.8 * (a[..., 3] > 0.5).sum()
    # Label 2 and 3 are unchanged where label 1 does not cover them: the image differs only on
    # label 1's pixels (red dominant in the plain image).
    red = a[..., 0] > 1.5 * np.maximum(a[..., 1], a[..., 2])
    assert red.sum() > 200
    assert np.abs(a - b)[~red].max() < 0.35
    # A transparent interior: a semi-transparent sphere with the shell function lets more through.
    half = TABLE.copy().set_opacity(1, 0.08)
    half_shell = half.copy().set_gradient_opacity(1, voxray.OpacityTF([(0.0, 0.0), (0.3, 1.0)]))
    pa = voxray.render(vol, labels=half, **kw).premultiplied[..., 3]
    pb = voxray.render(vol, labels=half_shell, **kw).premultiplied[..., 3]
    assert pb[red].mean() < pa[red].mean() - 0.05


def test_smooth_mode_is_exact_under_skipping_and_threads_and_in_scenes():
    vol = shapes(40)
    kw = dict(labels=TABLE, interpolation="smooth", shade=True, size=(64, 64), camera=CAMERA)
    ref = voxray.render(vol, threads=1, **kw).premultiplied
    assert np.array_equal(ref, voxray.render(vol, threads=2, **kw).premultiplied)
    assert np.array_equal(ref, voxray.render(vol, threads=2, empty_space_skipping=False, **kw).premultiplied)
    # In a multi-volume scene, next to a continuous volume elsewhere: the label layer's pixels
    # are unchanged where the other volume is not.
    other = voxray.Volume(np.ones((8, 8, 8), np.float32), origin=(100, 100, 100))
    layer = voxray.Layer(vol, labels=TABLE, interpolation="smooth", shade=True)
    both = voxray.render([layer, voxray.Layer(other, cmap="gray")], camera=CAMERA, size=(64, 64)).premultiplied
    assert np.array_equal(ref, both)


def test_smooth_needs_a_label_table():
    vol = voxray.Volume(np.zeros((4, 4, 4), np.float32))
    with pytest.raises(voxray.VoxrayError, match="smooth.*label"):
        voxray.render(vol, interpolation="smooth")
