"""Renders checked against closed-form truth: slabs, projections, clipping, gradient opacity,
isosurfaces, interpolation, classify-first, shading, determinism, transfer functions, orientation
and the camera.

Every expected value here is computed independently of voxray (numpy, geometry, the formulas of
shared/VTK-SEMANTICS.md). Tolerances are far below one 8-bit step unless a comment says why.

The workhorse is :func:`top_view`: a parallel camera looking down -z (VTK's default direction,
+y up) whose pixel centres land exactly on voxel centres, so pixel column ``c`` is voxel ``i = c``
and pixel row ``r`` (from the top) is voxel ``j = ny - 1 - r``; ``shift`` moves the pixel grid by
a fraction of a voxel.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import voxray
from voxray import Camera, ColorTF, LabelTable, OpacityTF, Volume

WHITE = ColorTF([(0.0, 1.0, 1.0, 1.0), (1.0, 1.0, 1.0, 1.0)])


# --------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------


def top_view(vol: Volume, *, ppv: int = 1, shift=(0.0, 0.0), above: float = 50.0):
    """(camera, size, I, J): a parallel camera down -z over ``vol`` (identity direction, sx == sy).

    With ``ppv`` pixels per voxel the image is (nx*ppv, ny*ppv); ``I``/``J`` are the (H, W)
    continuous voxel indices that the pixel centres' rays run along.
    """
    nx, ny, nz = vol.dims
    sx, sy, sz = vol.spacing
    assert sx == sy, "square pixels need sx == sy"
    ox, oy, oz = vol.origin
    cx = ox + ((nx - 1) / 2 + shift[0]) * sx
    cy = oy + ((ny - 1) / 2 + shift[1]) * sy
    ztop = oz + (nz - 1) * sz
    cam = Camera(position=(cx, cy, ztop + above), focal_point=(cx, cy, ztop), view_up=(0, 1, 0),
                 parallel_projection=True, parallel_scale=ny / 2 * sy)
    w, h = nx * ppv, ny * ppv
    c = np.arange(w)
    r = np.arange(h)
    i = (nx - 1) / 2 + shift[0] + ((c + 0.5) / w * 2 - 1) * nx / 2
    j = (ny - 1) / 2 + shift[1] + (1 - (r + 0.5) / h * 2) * ny / 2
    J, I = np.meshgrid(j, i, indexing="ij")
    return cam, (w, h), I, J


def straight(img) -> np.ndarray:
    """Straight (un-premultiplied) RGB of pixels with alpha > 0; NaN elsewhere."""
    p = img.premultiplied.astype(np.float64)
    a = p[..., 3:4]
    out = np.full(p[..., :3].shape, np.nan)
    np.divide(p[..., :3], a, out=out, where=a > 0)
    return out


def slab_alpha(length: float, a: float, u: float) -> float:
    return 1.0 - (1.0 - a) ** (length / u)


def grey_ramp(lo: float, hi: float) -> ColorTF:
    return ColorTF([(lo, 0.0, 0.0, 0.0), (hi, 1.0, 1.0, 1.0)])


def slab_volume(nz: int, sz: float, n: int = 8) -> Volume:
    return Volume(np.full((nz, n, n), 1.0, np.float32), spacing=(1.0, 1.0, sz))


def rotation(axis, deg: float) -> np.ndarray:
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    x, y, z = axis
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    C = 1 - c
    return np.array([[c + x * x * C, x * y * C - z * s, x * z * C + y * s],
                     [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
                     [z * x * C - y * s, z * y * C + x * s, c + z * z * C]])


# --------------------------------------------------------------------------
# 1. Homogeneous slab: 1 - (1 - a)^(L/u) for any sample distance
# --------------------------------------------------------------------------


@pytest.mark.parametrize("sample_distance", [1.0, 0.5, 0.3, 0.7, 2.0])
@pytest.mark.parametrize("unit", [1.0, 2.5, 0.6])
@pytest.mark.parametrize("sz", [1.0, 0.6])
def test_slab_alpha_axis_aligned(sample_distance, unit, sz):
    a = 0.08
    nz = 17
    vol = slab_volume(nz, sz)
    cam, size, _, _ = top_view(vol)
    img = voxray.render(vol, color=WHITE, opacity=OpacityTF.constant(a), camera=cam, size=size,
                        sample_distance=sample_distance, opacity_unit_distance=unit, background=None)
    L = (nz - 1) * sz
    expected = slab_alpha(L, a, unit)
    alpha = img.premultiplied[2:6, 2:6, 3]
    np.testing.assert_allclose(alpha, expected, atol=1e-4, rtol=0)
    # White colour: premultiplied rgb equals alpha.
    np.testing.assert_allclose(img.premultiplied[2:6, 2:6, :3], expected, atol=1e-4, rtol=0)


@pytest.mark.parametrize("theta", [20.0, 40.0, 60.0])
@pytest.mark.parametrize("sample_distance", [1.0, 0.3, 0.7])
def test_slab_alpha_oblique_ray(theta, sample_distance):
    """A parallel view tilted by theta from the slab normal: every ray crosses the top and the
    bottom face, so its path is L / cos(theta)."""
    a, unit = 0.05, 1.0
    nz, n = 9, 32
    vol = Volume(np.full((nz, n, n), 1.0, np.float32))
    L = nz - 1
    th, ph = math.radians(theta), math.radians(30.0)
    d = np.array([math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), -math.cos(th)])
    centre = np.array([(n - 1) / 2, (n - 1) / 2, L / 2])
    cam = Camera(position=tuple(centre - 100 * d), focal_point=tuple(centre), view_up=(0, 1, 0),
                 parallel_projection=True, parallel_scale=1.5)
    img = voxray.render(vol, color=WHITE, opacity=OpacityTF.constant(a), camera=cam, size=(6, 6),
                        sample_distance=sample_distance, opacity_unit_distance=unit, background=None)
    expected = slab_alpha(L / math.cos(th), a, unit)
    np.testing.assert_allclose(img.premultiplied[..., 3], expected, atol=1e-4, rtol=0)


# --------------------------------------------------------------------------
# 2. MIP / MinIP / average equal numpy along the axis
# --------------------------------------------------------------------------


def _random_volume(spacing, shape=(12, 20, 24), seed=1):
    arr = (np.random.default_rng(seed).random(shape, dtype=np.float32) * 200.0 - 50.0).astype(np.float32)
    return arr, Volume(arr, spacing=spacing)


@pytest.mark.parametrize("interpolation", ["nearest", "linear"])
@pytest.mark.parametrize("spacing", [(1.0, 1.0, 1.0), (0.5, 0.5, 0.5), (1.0, 1.0, 2.0)])
@pytest.mark.parametrize("blend", ["mip", "minip"])
def test_mip_minip_equal_numpy(interpolation, spacing, blend):
    arr, vol = _random_volume(spacing)
    lo, hi = vol.range
    cam, size, _, _ = top_view(vol)
    img = voxray.render(vol, blend=blend, color=grey_ramp(lo, hi), opacity=OpacityTF.constant(1.0),
                        interpolation=interpolation, sample_distance=spacing[2], camera=cam, size=size,
                        background=None)
    ext = arr.max(axis=0) if blend == "mip" else arr.min(axis=0)
    expected = np.flipud((ext.astype(np.float64) - lo) / (hi - lo))
    p = img.premultiplied
    np.testing.assert_allclose(p[..., 3], 1.0, atol=1e-6)
    for ch in range(3):
        np.testing.assert_allclose(p[..., ch], expected, atol=1e-4, rtol=0)


@pytest.mark.parametrize("interpolation", ["nearest", "linear"])
@pytest.mark.parametrize("spacing", [(1.0, 1.0, 1.0), (0.5, 0.5, 0.5), (1.0, 1.0, 2.0)])
@pytest.mark.parametrize("ramp", [False, True])
def test_average_equals_numpy(interpolation, spacing, ramp):
    """VTK GPU average: v = mean(opacity(s) * s_n), grey with alpha 1."""
    arr, vol = _random_volume(spacing)
    lo, hi = vol.range
    opacity = OpacityTF.ramp(lo, hi) if ramp else OpacityTF.constant(1.0)
    cam, size, _, _ = top_view(vol)
    img = voxray.render(vol, blend="average", color=grey_ramp(lo, hi), opacity=opacity,
                        interpolation=interpolation, sample_distance=spacing[2], camera=cam, size=size,
                        background=None)
    s_n = (arr.astype(np.float64) - lo) / (hi - lo)
    weight = s_n if ramp else 1.0
    expected = np.flipud((weight * s_n).mean(axis=0))
    p = img.premultiplied
    np.testing.assert_allclose(p[..., 3], 1.0, atol=1e-6)
    for ch in range(3):
        np.testing.assert_allclose(p[..., ch], expected, atol=1e-4, rtol=0)


@pytest.mark.parametrize("spacing", [(1.0, 1.0, 1.0), (1.0, 1.0, 2.0)])
def test_additive_is_segment_weighted_sum(spacing):
    """Additive: v = clamp(sum alpha(s) * (segment / u) * s_n, 0, 1); with samples on the voxels
    and half segments at both ends this is the trapezoid rule along z."""
    arr, vol = _random_volume(spacing)
    lo, hi = vol.range
    a, unit = 0.01, 1.5
    cam, size, _, _ = top_view(vol)
    img = voxray.render(vol, blend="additive", color=grey_ramp(lo, hi), opacity=OpacityTF.constant(a),
                        sample_distance=spacing[2], opacity_unit_distance=unit, camera=cam, size=size,
                        background=None)
    s_n = (arr.astype(np.float64) - lo) / (hi - lo)
    seg = np.full(arr.shape[0], spacing[2])
    seg[0] = seg[-1] = spacing[2] / 2
    expected = np.clip(np.flipud(np.tensordot(seg, a / unit * s_n, axes=(0, 0))), 0, 1)
    assert expected.max() < 1
    p = img.premultiplied
    np.testing.assert_allclose(p[..., 3], 1.0, atol=1e-6)
    np.testing.assert_allclose(p[..., 0], expected, atol=1e-4, rtol=0)


# --------------------------------------------------------------------------
# 3. Clipping planes remove exactly their half-space
# --------------------------------------------------------------------------


def _clip_scene():
    arr, vol = _random_volume((1.0, 1.0, 1.0), shape=(16, 20, 24), seed=3)
    cam, size, I, J = top_view(vol)
    kw = dict(cmap="gray", camera=cam, size=size, background=None)
    return vol, kw, I, J


@pytest.mark.parametrize("blend", ["composite", "mip", "average"])
def test_clip_plane_axis_half_space(blend):
    vol, kw, I, _ = _clip_scene()
    c = 9.3
    full = voxray.render(vol, blend=blend, **kw).premultiplied
    clipped = voxray.render(vol, blend=blend, clip_planes=[((c, 0, 0), (1, 0, 0))], **kw).premultiplied
    removed = I < c
    assert removed.any() and (~removed).any()
    assert np.all(clipped[removed] == 0.0)
    np.testing.assert_array_equal(clipped[~removed], full[~removed])
    assert np.all(full[~removed][..., 3] > 0)


def test_clip_plane_oblique_parallel_to_rays():
    """An oblique plane containing the view direction: each pixel is kept or removed whole."""
    vol, kw, I, J = _clip_scene()
    o, n = np.array([10.3, 9.1, 4.0]), np.array([1.0, 2.0, 0.0])  # unnormalised on purpose
    full = voxray.render(vol, **kw).premultiplied
    clipped = voxray.render(vol, clip_planes=[(tuple(o), tuple(n))], **kw).premultiplied
    side = n[0] * (I - o[0]) + n[1] * (J - o[1])
    assert np.abs(side).min() > 1e-3  # no pixel on the plane
    assert np.all(clipped[side < 0] == 0.0)
    np.testing.assert_array_equal(clipped[side > 0], full[side > 0])


@pytest.mark.parametrize("sample_distance", [1.0, 0.45, 0.7])
def test_clip_plane_oblique_through_slab(sample_distance):
    """Plane through (cx, ., cz) with normal (1, 0, 1): a ray at x keeps z >= cz + cx - x, so
    its remaining thickness is L' = L - clamp(cz + cx - x, 0, L), partial segments included."""
    a, unit, nz, nx = 0.1, 1.0, 11, 24
    L = nz - 1
    vol = Volume(np.full((nz, 4, nx), 1.0, np.float32))
    cam, size, I, _ = top_view(vol)
    cx, cz = 12.37, 5.0
    img = voxray.render(vol, color=WHITE, opacity=OpacityTF.constant(a), camera=cam, size=size,
                        clip_planes=[((cx, 0, cz), (1, 0, 1))], sample_distance=sample_distance,
                        opacity_unit_distance=unit, background=None)
    remaining = L - np.clip(cz + cx - I, 0, L)
    expected = 1.0 - (1.0 - a) ** (remaining / unit)
    assert (remaining > 0).any() and (remaining < L).any() and ((remaining > 0) & (remaining < 1)).any()
    np.testing.assert_allclose(img.premultiplied[..., 3], expected, atol=1e-4, rtol=0)


@pytest.mark.parametrize("blend", ["composite", "mip", "minip", "average", "additive"])
def test_clip_everything_is_transparent(blend):
    vol, kw, _, _ = _clip_scene()
    img = voxray.render(vol, blend=blend, clip_planes=[((1000.0, 0, 0), (1, 0, 0))], **kw)
    assert img.premultiplied.shape == (20, 24, 4)
    assert np.all(img.premultiplied == 0.0)
    # Two planes that keep disjoint half-spaces also leave nothing.
    img2 = voxray.render(vol, blend=blend, clip_planes=[((5.0, 0, 0), (1, 0, 0)), ((4.0, 0, 0), (-1, 0, 0))], **kw)
    assert np.all(img2.premultiplied == 0.0)


# --------------------------------------------------------------------------
# 4 and 8. Gradient opacity; clipped slab with partial segments
# --------------------------------------------------------------------------


def test_gradient_opacity_constant_volume_is_transparent():
    vol = Volume(np.full((8, 16, 16), 5.0, np.float32))
    cam, size, _, _ = top_view(vol)
    kw = dict(color=WHITE, opacity=OpacityTF.constant(0.5), camera=cam, size=size, background=None)
    plain = voxray.render(vol, **kw).premultiplied
    np.testing.assert_allclose(plain[..., 3], slab_alpha(7, 0.5, 1.0), atol=1e-4)
    for shade in (False, True):
        go = voxray.render(vol, gradient_opacity=OpacityTF([(0.0, 0.0), (1.0, 1.0)]), shade=shade, **kw)
        assert np.all(go.premultiplied == 0.0)


def _segments(L: float, step: float):
    """Segment lengths of the core's sampling (render/samples.rs) of [0, L] anchored at 0."""
    k1 = math.floor(L / step + 1e-4)
    if k1 < 0:
        return [L]
    segs = []
    for k in range(0, k1 + 1):
        t = k * step
        s0 = 0.0 if k == 0 else t - step / 2
        s1 = L if k == k1 else t + step / 2
        segs.append(s1 - s0)
    return segs


@pytest.mark.parametrize("spacing", [(1.0, 1.0, 1.0), (1.0, 1.0, 2.0), (2.0, 2.0, 2.0)])
def test_gradient_opacity_step_edge(spacing):
    """x < 8: 0, x >= 8: 100. Central differences one voxel either side see the edge only in
    columns 7 and 8, where |grad| = 50 per voxel along x = (50 / sx) * mean_spacing in VTK's
    units. With GO = ramp 0..100 the factor is that / 100 and it multiplies the corrected opacity
    of every sample (so no closed form in L only: the product over segments)."""
    nx, nz, a = 16, 7, 0.3
    arr = np.zeros((nz, 6, nx), np.float32)
    arr[:, :, 8:] = 100.0
    vol = Volume(arr, spacing=spacing)
    cam, size, I, _ = top_view(vol)
    img = voxray.render(vol, color=WHITE, opacity=OpacityTF.constant(a),
                        gradient_opacity=OpacityTF([(0.0, 0.0), (100.0, 1.0)]), camera=cam, size=size,
                        background=None)
    alpha = img.premultiplied[..., 3]
    edge = (np.abs(I - 7) < 1e-9) | (np.abs(I - 8) < 1e-9)
    assert np.all(alpha[~edge] == 0.0), np.unique(np.round(I[alpha > 0], 3))
    mean_spacing = sum(spacing) / 3
    factor = min(50.0 / spacing[0] * mean_spacing / 100.0, 1.0)
    L = (nz - 1) * spacing[2]
    step = min(spacing)
    trans = 1.0
    for seg in _segments(L, step):
        trans *= 1.0 - factor * (1.0 - (1.0 - a) ** seg)
    np.testing.assert_allclose(alpha[edge], 1.0 - trans, atol=1e-4, rtol=0)


@pytest.mark.parametrize("sample_distance", [1.0, 0.5, 0.3, 0.7, 2.0])
@pytest.mark.parametrize("keep", ["above", "below", "both"])
def test_slab_clipped_at_non_grid_position(sample_distance, keep):
    a, unit, nz = 0.15, 1.3, 13
    L = nz - 1
    vol = slab_volume(nz, 1.0)
    c0, c1 = 3.37, 9.81
    planes = {"above": [((0, 0, c0), (0, 0, 1))], "below": [((0, 0, c0), (0, 0, -1))],
              "both": [((0, 0, c0), (0, 0, 1)), ((0, 0, c1), (0, 0, -1))]}[keep]
    remaining = {"above": L - c0, "below": c0, "both": c1 - c0}[keep]
    cam, size, _, _ = top_view(vol)
    img = voxray.render(vol, color=WHITE, opacity=OpacityTF.constant(a), camera=cam, size=size,
                        clip_planes=planes, sample_distance=sample_distance, opacity_unit_distance=unit,
                        background=None)
    np.testing.assert_allclose(img.premultiplied[2:6, 2:6, 3], slab_alpha(remaining, a, unit), atol=1e-4, rtol=0)


@pytest.mark.parametrize("sample_distance", [1.0, 0.7, 2.0])
def test_slab_cropped_at_non_grid_position(sample_distance):
    a, unit, nz = 0.15, 1.0, 13
    vol = slab_volume(nz, 1.0)
    cam, size, _, _ = top_view(vol)
    img = voxray.render(vol, color=WHITE, opacity=OpacityTF.constant(a), camera=cam, size=size,
                        crop=((0, 7), (0, 7), (2.4, 8.9)), sample_distance=sample_distance, background=None)
    np.testing.assert_allclose(img.premultiplied[2:6, 2:6, 3], slab_alpha(8.9 - 2.4, a, unit), atol=1e-4, rtol=0)


# --------------------------------------------------------------------------
# 5. Isosurface of a sphere
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sphere():
    n = 64
    k, j, i = np.meshgrid(*(np.arange(n, dtype=np.float64),) * 3, indexing="ij")
    c = (n - 1) / 2
    dist = np.sqrt((i - c) ** 2 + (j - c) ** 2 + (k - c) ** 2).astype(np.float32)
    return Volume(dist), c


def test_isosurface_silhouette_radius(sphere):
    vol, c = sphere
    R = 20.0
    cam, size, I, J = top_view(vol)
    img = voxray.render(vol, blend="iso", iso=R, color=WHITE, opacity=OpacityTF.constant(1.0), camera=cam,
                        size=size, background=None)
    alpha = img.premultiplied[..., 3]
    rho = np.hypot(I - c, J - c)
    assert np.all(alpha[rho < R - 1] > 0.99)
    assert np.all(alpha[rho > R + 1] == 0.0)
    r_equiv = math.sqrt((alpha > 0).sum() / math.pi)
    assert abs(r_equiv - R) < 0.25, r_equiv


def test_isosurface_shading_is_cosine(sphere):
    """Ambient 0, diffuse 1, specular 0 and a headlight down -z: intensity = n_z = sqrt(1-(r/R)^2)."""
    vol, c = sphere
    R = 20.0
    cam, size, I, J = top_view(vol)
    img = voxray.render(vol, blend="iso", iso=R, color=WHITE, opacity=OpacityTF.constant(1.0), camera=cam,
                        size=size, background=None, shade=True, ambient=0.0, diffuse=1.0, specular=0.0)
    rho = np.hypot(I - c, J - c)
    inside = rho < 0.9 * R
    expected = np.sqrt(1.0 - (rho[inside] / R) ** 2)
    got = img.premultiplied[..., 0][inside]
    np.testing.assert_allclose(got, expected, atol=0.01, rtol=0)
    # And at a few radii explicitly (the pixel nearest each radius along the row through the centre).
    for frac in (0.0, 0.3, 0.6, 0.8):
        sel = np.argmin(np.abs(rho - frac * R) + 10 * (np.abs(J - c) > 0.6))
        r = rho.flat[sel]
        assert abs(img.premultiplied[..., 0].flat[sel] - math.sqrt(1 - (r / R) ** 2)) < 0.01


# --------------------------------------------------------------------------
# 6. Nearest vs linear on a checkerboard
# --------------------------------------------------------------------------

RED, BLUE = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])


def _checker():
    nz, ny, nx = 4, 8, 8
    k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    arr = (((i + j) % 2) * 100).astype(np.float32)
    vol = Volume(arr)
    tf = dict(blend="mip", color=ColorTF([(0, *RED), (100, *BLUE)]), opacity=OpacityTF.constant(1.0), background=None)
    return arr, vol, tf


def _checker_value(I, J):
    """The checkerboard's value at integer voxel (I, J)."""
    return ((np.rint(I).astype(int) + np.rint(J).astype(int)) % 2) * 100.0


@pytest.mark.parametrize("interpolation", ["nearest", "linear"])
def test_checkerboard_at_voxel_centres(interpolation):
    _, vol, tf = _checker()
    cam, size, I, J = top_view(vol)
    img = voxray.render(vol, camera=cam, size=size, interpolation=interpolation, **tf)
    v = _checker_value(I, J)[..., None] / 100.0
    np.testing.assert_allclose(img.premultiplied[..., :3], (1 - v) * RED + v * BLUE, atol=1e-6)


def test_checkerboard_between_voxels():
    _, vol, tf = _checker()
    # 0.3 voxel off the centres in x: nearest is voxel round(i) = floor(i); linear mixes 0.7 / 0.3.
    cam, size, I, J = top_view(vol, shift=(0.3, 0.0))
    inside = I <= 7.0
    near = voxray.render(vol, camera=cam, size=size, interpolation="nearest", **tf).premultiplied
    lin = voxray.render(vol, camera=cam, size=size, interpolation="linear", **tf).premultiplied
    v_near = _checker_value(np.floor(I), J)[..., None] / 100.0
    np.testing.assert_allclose(near[inside][..., :3], ((1 - v_near) * RED + v_near * BLUE)[inside], atol=1e-6)
    v_lin = (0.7 * _checker_value(np.floor(I), J) + 0.3 * _checker_value(np.floor(I) + 1, J))[..., None] / 100.0
    np.testing.assert_allclose(lin[inside][..., :3], ((1 - v_lin) * RED + v_lin * BLUE)[inside], atol=1e-4)
    assert np.all(near[~inside] == 0) and np.all(lin[~inside] == 0)  # the last column is outside the box

    # Half a voxel off in x and y: linear is the average (0.5, 0, 0.5) everywhere, nearest only
    # ever the two TF colours.
    cam, size, I, J = top_view(vol, shift=(0.5, 0.5))
    inside = (I <= 7.0) & (J <= 7.0)
    near = voxray.render(vol, camera=cam, size=size, interpolation="nearest", **tf).premultiplied[inside][..., :3]
    lin = voxray.render(vol, camera=cam, size=size, interpolation="linear", **tf).premultiplied[inside][..., :3]
    np.testing.assert_allclose(lin, np.broadcast_to(0.5 * (RED + BLUE), lin.shape), atol=1e-4)
    is_red = np.all(np.abs(near - RED) < 1e-6, axis=1)
    is_blue = np.all(np.abs(near - BLUE) < 1e-6, axis=1)
    assert np.all(is_red | is_blue)
    assert is_red.any() and is_blue.any()


# --------------------------------------------------------------------------
# 7. Classify-first stays in the convex hull of the label colours
# --------------------------------------------------------------------------

C1, C2, C3 = (0.9, 0.1, 0.1), (0.1, 0.8, 0.1), (0.1, 0.2, 0.9)


def _blob_labels(nlabels: int, seed: int, background: bool) -> np.ndarray:
    rng = np.random.default_rng(seed)
    field = rng.random((12, 12, 12))
    # Upsample a coarse random field so the labels form blobs with many interfaces.
    field = np.kron(field, np.ones((2, 2, 2)))[:20, :20, :20]
    lo = 0 if background else 1
    count = nlabels + 1 - lo
    edges = np.quantile(field, np.linspace(0, 1, count + 1)[1:-1])
    return (np.digitize(field, edges) + lo).astype(np.uint8)


@pytest.mark.parametrize("background", [False, True])
def test_classify_first_two_labels_on_segment(background):
    arr = _blob_labels(2, seed=5, background=background)
    assert set(np.unique(arr)) == ({0, 1, 2} if background else {1, 2})
    table = LabelTable({1: C1, 2: C2}, opacity=0.4)
    img = voxray.render(Volume(arr), labels=table, size=(48, 40), azimuth=30, elevation=20, background=None)
    rgb = straight(img)
    hit = img.premultiplied[..., 3] > 1e-6
    assert hit.sum() > 500
    c1, c2 = np.array(C1), np.array(C2)
    d = c2 - c1
    t = ((rgb[hit] - c1) @ d) / (d @ d)
    resid = rgb[hit] - (c1 + t[:, None] * d)
    assert np.abs(resid).max() < 1e-3
    assert t.min() > -1e-3 and t.max() < 1 + 1e-3
    assert t.min() < 0.05 and t.max() > 0.95  # both colours do appear


def test_classify_first_three_labels_in_triangle():
    arr = _blob_labels(3, seed=7, background=True)
    assert set(np.unique(arr)) == {0, 1, 2, 3}
    table = LabelTable({1: C1, 2: C2, 3: C3}, opacity=0.3)
    img = voxray.render(Volume(arr), labels=table, size=(48, 40), azimuth=-40, elevation=25, background=None)
    rgb = straight(img)
    hit = img.premultiplied[..., 3] > 1e-6
    assert hit.sum() > 500
    M = np.array([C1, C2, C3]).T  # columns are the colours (linearly independent)
    lam = np.linalg.solve(M, rgb[hit].T).T
    assert np.abs(lam.sum(axis=1) - 1).max() < 1e-3
    assert lam.min() > -1e-3


def test_interpolate_first_invents_the_middle_label():
    """Labels 1 | 3 side by side. A ray between them at x = 7.5: interpolate-first reads the value
    2 there and so draws label 2's colour (the failure classify-first exists to avoid);
    classify-first gives the mean of labels 1 and 3 and never label 2's colour."""
    arr = np.ones((6, 4, 16), np.uint8)
    arr[:, :, 8:] = 3
    vol = Volume(arr)
    table = LabelTable({1: C1, 2: C2, 3: C3}, opacity=0.4)
    cam, size, I, _ = top_view(vol, shift=(0.5, 0.0))
    col = np.abs(I[0] - 7.5) < 1e-9
    assert col.sum() == 1
    kw = dict(labels=table, camera=cam, size=size, background=None, interpolation="linear")
    interp_first = straight(voxray.render(vol, classify_first=False, **kw))
    classify_first = straight(voxray.render(vol, classify_first=True, **kw))
    np.testing.assert_allclose(interp_first[:, col, :], np.broadcast_to(C2, (4, 1, 3)), atol=1e-3)
    mid = (np.array(C1) + np.array(C3)) / 2
    np.testing.assert_allclose(classify_first[:, col, :], np.broadcast_to(mid, (4, 1, 3)), atol=1e-3)
    # Away from the interface both orders agree with the labels' own colours.
    left, right = np.abs(I[0] - 3.5) < 1e-9, np.abs(I[0] - 11.5) < 1e-9
    for img in (interp_first, classify_first):
        np.testing.assert_allclose(img[:, left, :], np.broadcast_to(C1, (4, 1, 3)), atol=1e-3)
        np.testing.assert_allclose(img[:, right, :], np.broadcast_to(C3, (4, 1, 3)), atol=1e-3)


# --------------------------------------------------------------------------
# 9. Shading of a planar ramp
# --------------------------------------------------------------------------


@pytest.mark.parametrize("theta", [0.0, 15.0, 30.0, 45.0, 60.0, 80.0])
@pytest.mark.parametrize("sign", [1.0, -1.0])
@pytest.mark.parametrize("coeffs", [(0.1, 0.6, 0.3, 10.0), (0.0, 0.0, 1.0, 1.0), (0.2, 0.8, 0.0, 10.0)])
def test_shading_planar_ramp(theta, sign, coeffs):
    """f = sign * (sin(theta) x + cos(theta) z): the normal is theta from the view direction (-z),
    so with VTK's GPU headlight the colour is Ka + Kd cos(theta) + Ks max(cos(2 theta), 0)^p."""
    ka, kd, ks, p = coeffs
    th = math.radians(theta)
    n = 16
    k, j, i = np.meshgrid(np.arange(n), np.arange(n), np.arange(n), indexing="ij")
    arr = (sign * (math.sin(th) * i + math.cos(th) * k)).astype(np.float32)
    vol = Volume(arr)
    cam, size, _, _ = top_view(vol)
    img = voxray.render(vol, color=WHITE, opacity=OpacityTF.constant(1.0), shade=True, ambient=ka, diffuse=kd,
                        specular=ks, specular_power=p, camera=cam, size=size, background=None)
    expected = min(ka + kd * math.cos(th) + ks * max(math.cos(2 * th), 0.0) ** p, 1.0)
    np.testing.assert_allclose(img.premultiplied[4:12, 4:12, :3], expected, atol=1e-3, rtol=0)
    np.testing.assert_allclose(img.premultiplied[4:12, 4:12, 3], 1.0, atol=1e-6)


# --------------------------------------------------------------------------
# 10. Determinism across thread counts
# --------------------------------------------------------------------------


def test_same_bytes_for_any_thread_count():
    rng = np.random.default_rng(11)
    arr = rng.random((24, 24, 24), dtype=np.float32)
    vol = Volume(arr)
    labels = Volume(_blob_labels(3, seed=2, background=True))
    table = LabelTable({1: C1, 2: C2, 3: C3}, opacity=0.3)
    cases = [
        (vol, dict(cmap="viridis", shade=True, gradient_opacity=OpacityTF([(0, 0.2), (0.5, 1.0)]))),
        (vol, dict(blend="mip", cmap="gray")),
        (labels, dict(labels=table, shade=True)),
    ]
    for v, kw in cases:
        imgs = [voxray.render(v, size=(45, 37), azimuth=30, elevation=20, background=None, threads=t, **kw)
                for t in (1, 2, None)]
        assert imgs[0].premultiplied.max() > 0
        assert imgs[0].premultiplied.tobytes() == imgs[1].premultiplied.tobytes() == imgs[2].premultiplied.tobytes()


@pytest.mark.parametrize("interpolation", ["nearest", "linear"])
@pytest.mark.parametrize("background_opacity", [0.0, 0.02])
def test_floating_cube_in_empty_volume(interpolation, background_opacity):
    """A cube of voxels 20..27 (value 1) in a 48^3 volume of zeros, seen down z with samples on
    the voxels: every sample reads exactly 0 or 1, so a column through the cube has 8 unit
    segments of value 1 and L - 8 of value 0 (L = 47), whatever empty-space skipping does."""
    n, a, unit = 48, 0.2, 1.3
    arr = np.zeros((n, n, n), np.float32)
    arr[20:28, 20:28, 20:28] = 1.0
    vol = Volume(arr)
    cam, size, I, J = top_view(vol)
    through = (I >= 20) & (I <= 27) & (J >= 20) & (J <= 27)
    b = background_opacity
    otf = OpacityTF([(0.0, b), (1.0, a)])
    expected = np.where(through, 1 - (1 - b) ** ((n - 1 - 8) / unit) * (1 - a) ** (8 / unit),
                        1 - (1 - b) ** ((n - 1) / unit))
    for skip in (True, False):
        img = voxray.render(vol, color=WHITE, opacity=otf, camera=cam, size=size, interpolation=interpolation,
                            opacity_unit_distance=unit, background=None, empty_space_skipping=skip)
        np.testing.assert_allclose(img.premultiplied[..., 3], expected, atol=1e-4, rtol=0)
        mip = voxray.render(vol, blend="mip", color=grey_ramp(0, 1), opacity=OpacityTF.constant(1.0), camera=cam,
                            size=size, interpolation=interpolation, background=None, empty_space_skipping=skip)
        np.testing.assert_allclose(mip.premultiplied[..., 0], through.astype(float), atol=1e-6)


@pytest.mark.parametrize("kw", [
    dict(cmap="viridis"),
    dict(cmap="viridis", shade=True, gradient_opacity=OpacityTF([(0, 0.3), (0.3, 1.0)])),
    dict(cmap="gray", interpolation="nearest"),
    dict(blend="mip", cmap="gray"),
    dict(blend="minip", cmap="gray"),
    dict(blend="additive"),
    dict(blend="average"),
    dict(blend="iso", iso=0.5, shade=True),
    dict(labels=LabelTable({1: C1, 2: C2}, opacity=0.5)),
])
def test_empty_space_skipping_changes_no_bit(kw):
    """Sparse features exactly on and next to the 8-voxel block borders, oblique perspective rays:
    the documented promise is the same bytes with skipping on and off."""
    arr = np.zeros((26, 25, 27), np.float32)
    arr[8, :, :] = 1.0                    # a sheet on a block border (k = 8)
    arr[:, 15, 3:20] = 2.0                # a wall just before a border (j = 15)
    arr[16:18, 16:18, 16:18] = 1.0        # a tiny cube straddling a border corner
    arr[24, 24, 24] = 2.0
    if "labels" in kw:
        arr = arr.astype(np.uint8)
    vol = Volume(arr)
    kw = dict(kw)
    if "labels" not in kw and kw.get("blend") == "minip":
        vol = Volume(2.0 - arr)
    imgs = [voxray.render(vol, size=(40, 34), azimuth=23, elevation=31, background=None, empty_space_skipping=s, **kw)
            for s in (True, False)]
    assert imgs[1].premultiplied[..., 3].max() > 0
    assert imgs[0].premultiplied.tobytes() == imgs[1].premultiplied.tobytes()


# --------------------------------------------------------------------------
# 11. Transfer-function semantics in a MIP render
# --------------------------------------------------------------------------


def _columns(values: np.ndarray):
    """A volume whose (j, i) column holds ``values[j, i]`` at every z, and its top view."""
    ny, nx = values.shape
    arr = np.repeat(values[None].astype(np.float32), 3, axis=0)
    vol = Volume(arr)
    cam, size, I, J = top_view(vol)
    return vol, cam, size, np.flipud(values.astype(np.float64))


def test_tf_clamped_outside_range():
    values = np.linspace(-20.0, 120.0, 12 * 10).reshape(12, 10)
    vol, cam, size, v = _columns(values)
    ctf = ColorTF([(20, 1.0, 0.0, 0.0), (80, 0.0, 0.2, 1.0)])
    otf = OpacityTF([(20, 0.3), (80, 0.8)])
    img = voxray.render(vol, blend="mip", color=ctf, opacity=otf, camera=cam, size=size, background=None)
    p = img.premultiplied.astype(np.float64)
    a = np.interp(v, [20, 80], [0.3, 0.8])
    np.testing.assert_allclose(p[..., 3], a, atol=1e-4)
    rgb = np.stack([np.interp(v, [20, 80], [1.0, 0.0]), np.interp(v, [20, 80], [0.0, 0.2]),
                    np.interp(v, [20, 80], [0.0, 1.0])], axis=-1)
    np.testing.assert_allclose(p[..., :3], rgb * a[..., None], atol=1e-4)
    below = v < 20
    assert below.any() and (v > 80).any()
    np.testing.assert_allclose(straight(img)[below], np.broadcast_to([1.0, 0.0, 0.0], (below.sum(), 3)), atol=1e-5)


def test_tf_sharpness_step_and_midpoint():
    values = np.linspace(0.37, 99.71, 12 * 10).reshape(12, 10)
    vol, cam, size, v = _columns(values)
    assert np.abs(v - 30).min() > 0.05 and np.abs(v - 70).min() > 0.05
    # Colour: a step at the midpoint (x = 30) with sharpness 1. Opacity: a step at x = 70.
    ctf = ColorTF([(0, 0.0, 0.0, 0.0, 0.3, 1.0), (100, 1.0, 1.0, 1.0)])
    otf = OpacityTF([(0, 0.2, 0.7, 1.0), (100, 0.9)])
    img = voxray.render(vol, blend="mip", color=ctf, opacity=otf, camera=cam, size=size, background=None)
    p = img.premultiplied.astype(np.float64)
    a = np.where(v < 70, 0.2, 0.9)
    np.testing.assert_allclose(p[..., 3], a, atol=1e-4)
    np.testing.assert_allclose(p[..., 0], np.where(v < 30, 0.0, 1.0) * a, atol=1e-4)

    # Midpoint 0.25 with sharpness 0: piecewise linear through half-way at x = 25.
    ctf = ColorTF([(0, 0.0, 0.0, 0.0, 0.25, 0.0), (100, 1.0, 1.0, 1.0)])
    img = voxray.render(vol, blend="mip", color=ctf, opacity=OpacityTF.constant(1.0), camera=cam, size=size,
                        background=None)
    s = v / 100
    grey = np.where(s < 0.25, 0.5 * s / 0.25, 0.5 + 0.5 * (s - 0.25) / 0.75)
    np.testing.assert_allclose(img.premultiplied[..., 1], grey, atol=1e-4)


# --------------------------------------------------------------------------
# 12. Oriented volumes and world_from_volume
# --------------------------------------------------------------------------


def _oriented_pair():
    rng = np.random.default_rng(13)
    arr = rng.random((12, 14, 16), dtype=np.float32)
    spacing = (1.0, 0.8, 1.2)
    origin = np.array([5.0, -3.0, 2.0])
    a = Volume(arr, spacing=spacing, origin=origin, direction=np.diag([-1.0, -1.0, 1.0]))
    nx, ny = 16, 14
    origin2 = origin - np.array([(nx - 1) * spacing[0], (ny - 1) * spacing[1], 0.0])
    b = Volume(np.ascontiguousarray(arr[:, ::-1, ::-1]), spacing=spacing, origin=origin2)
    return a, b


@pytest.mark.parametrize("kw", [dict(cmap="viridis"), dict(blend="mip", cmap="gray"),
                                dict(cmap="gray", shade=True), dict(blend="average")])
def test_direction_flip_equals_flipped_array(kw):
    a, b = _oriented_pair()
    np.testing.assert_allclose(a.bounds, b.bounds, atol=1e-12)
    # The world positions agree voxel by voxel.
    wa, wb = a.world_from_index, b.world_from_index
    np.testing.assert_allclose(wa @ [2, 3, 4, 1], wb @ [16 - 1 - 2, 14 - 1 - 3, 4, 1], atol=1e-12)
    ia = voxray.render(a, size=(40, 36), azimuth=35, elevation=25, background=None, **kw)
    ib = voxray.render(b, size=(40, 36), azimuth=35, elevation=25, background=None, **kw)
    assert ia.premultiplied[..., 3].max() > 0.1
    np.testing.assert_allclose(ia.premultiplied, ib.premultiplied, atol=1e-5, rtol=0)


def _perspective_camera(centre, offset=(30.0, 20.0, 60.0)):
    centre = np.asarray(centre, float)
    return Camera(position=tuple(centre + np.asarray(offset)), focal_point=tuple(centre), view_up=(0, 1, 0))


def test_world_translation_equals_inverse_camera_move():
    vol = Volume(np.random.default_rng(17).random((12, 14, 16), dtype=np.float32), spacing=(1.0, 0.8, 1.2))
    t = np.array([10.0, -5.0, 3.0])
    m = np.eye(4)
    m[:3, 3] = t
    moved = vol.with_transform(m)
    np.testing.assert_allclose(moved.bounds, np.array(vol.bounds) + np.repeat(t, 2), atol=1e-12)
    cam = _perspective_camera(vol.center)
    back = Camera(position=tuple(np.array(cam.position) - t), focal_point=tuple(np.array(cam.focal_point) - t),
                  view_up=cam.view_up)
    kw = dict(cmap="viridis", size=(40, 36), background=None, shade=True)
    i1 = voxray.render(moved, camera=cam, **kw).premultiplied
    i2 = voxray.render(vol, camera=back, **kw).premultiplied
    assert i1[..., 3].max() > 0.1
    np.testing.assert_allclose(i1, i2, atol=1e-5, rtol=0)
    # The default (reset) camera follows the bounds, so the translated volume looks the same.
    d1 = voxray.render(moved, azimuth=20, **kw).premultiplied
    d2 = voxray.render(vol, azimuth=20, **kw).premultiplied
    np.testing.assert_allclose(d1, d2, atol=1e-5, rtol=0)


def test_world_rotation_equals_rotated_camera():
    vol = Volume(np.random.default_rng(19).random((12, 14, 16), dtype=np.float32), spacing=(1.0, 0.8, 1.2))
    R = rotation((1.0, 2.0, 3.0), 37.0)
    m = np.eye(4)
    m[:3, :3] = R
    rotated = vol.with_transform(m)
    cam = _perspective_camera(vol.center)
    rcam = Camera(position=tuple(R @ cam.position), focal_point=tuple(R @ cam.focal_point),
                  view_up=tuple(R @ cam.view_up))
    kw = dict(cmap="viridis", size=(40, 36), background=None, shade=True)
    i1 = voxray.render(rotated, camera=rcam, **kw).premultiplied
    i2 = voxray.render(vol, camera=cam, **kw).premultiplied
    assert i1[..., 3].max() > 0.1
    np.testing.assert_allclose(i1, i2, atol=1e-4, rtol=0)


# --------------------------------------------------------------------------
# 13. Camera
# --------------------------------------------------------------------------


def test_reset_camera_matches_vtk():
    cam = Camera.looking_at((0, 63, 0, 63, 0, 31))
    np.testing.assert_allclose(cam.position, (31.5, 31.5, 197.740), atol=1e-3)
    np.testing.assert_allclose(cam.focal_point, (31.5, 31.5, 15.5), atol=1e-12)
    assert abs(cam.parallel_scale - 47.167) < 1e-3
    assert cam.view_angle == 30.0
    # VTK-SEMANTICS.md §8: a tall 200x400 window and the cube [-1, 1]^3.
    tall = Camera.looking_at((-1, 1, -1, 1, -1, 1), aspect=200 / 400)
    assert abs(tall.distance - 13.044) < 1e-3
    assert abs(tall.parallel_scale - 3.464) < 1e-3


def test_azimuth_elevation_roll():
    cam = Camera()
    cam.azimuth(90)
    np.testing.assert_allclose(cam.position, (1, 0, 0), atol=1e-12)
    cam = Camera()
    cam.roll(90)
    np.testing.assert_allclose(cam.view_up, (1, 0, 0), atol=1e-12)
    cam = Camera()
    cam.elevation(90)  # VTK: position (0, 1, 0), view up unchanged
    np.testing.assert_allclose(cam.position, (0, 1, 0), atol=1e-12)
    np.testing.assert_allclose(cam.view_up, (0, 1, 0), atol=1e-12)


def _project(cam: Camera, p, w: int, h: int):
    """(column, row) of world point p under a VTK perspective camera (vertical view angle)."""
    pos, fp, up = (np.asarray(v, float) for v in (cam.position, cam.focal_point, cam.view_up))
    fwd = (fp - pos) / np.linalg.norm(fp - pos)
    right = np.cross(fwd, up)
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    v = np.asarray(p, float) - pos
    depth = v @ fwd
    t = math.tan(math.radians(cam.view_angle) / 2)
    ndc_x = (v @ right) / (depth * t * (w / h))
    ndc_y = (v @ up) / (depth * t)
    return (ndc_x + 1) / 2 * w - 0.5, (1 - ndc_y) / 2 * h - 0.5


@pytest.mark.parametrize("view_angle", [30.0, 18.0])
@pytest.mark.parametrize("voxel", [(24, 8, 20), (5, 27, 9)])
def test_single_voxel_projects_to_pinhole_pixel(view_angle, voxel):
    i, j, k = voxel
    arr = np.zeros((32, 32, 32), np.float32)
    arr[k, j, i] = 1.0
    vol = Volume(arr, spacing=(1.0, 1.0, 1.0), origin=(-3.0, 2.0, 1.0))
    world = np.array(vol.origin) + np.array(voxel, float)
    cam = Camera(position=(45.0, 40.0, 95.0), focal_point=(12.5, 17.5, 16.5), view_up=(0.1, 1.0, 0.0),
                 view_angle=view_angle)
    w, h = 96, 64
    # Fine steps so that each ray's maximum is the trilinear tent at its closest approach.
    img = voxray.render(vol, blend="mip", color=grey_ramp(0, 1), opacity=OpacityTF.constant(1.0), camera=cam,
                        size=(w, h), background=None, sample_distance=0.1)
    g = img.premultiplied[..., 0].astype(np.float64)
    assert g.max() > 0.5
    col, row = _project(cam, world, w, h)
    r, c = np.unravel_index(np.argmax(g), g.shape)
    assert abs(c - col) <= 1.0 and abs(r - row) <= 1.0, ((c, r), (col, row))
    wgt = np.where(g > 0.05 * g.max(), g, 0.0)
    rows, cols = np.indices(g.shape)
    cc, rc = (wgt * cols).sum() / wgt.sum(), (wgt * rows).sum() / wgt.sum()
    assert abs(cc - col) < 0.2 and abs(rc - row) < 0.2, ((cc, rc), (col, row))
