"""Multi-volume scenes (:class:`voxray.Layer`, :class:`voxray.Mask`, ``voxray.render([...])``)
checked against closed-form truth and against single-volume renders.

The Rust tests (``crates/voxray-cpu/tests/it/scene.rs``) cover the integrator itself; these go
through the Python API with the things a user combines: several grids with their own spacing,
origin, direction and ``Layer(transform=...)``, per-layer and scene-wide crops and clipping planes,
label tables, isosurfaces, masks and the projection modes.

The workhorse is :func:`down_view`: a parallel camera looking down -z with one pixel per world
unit, so pixel ``(row, col)`` is the vertical ray through ``x = X[col], y = Y[row]`` and a
homogeneous slab of thickness ``L`` and opacity ``a`` shows ``1 - (1 - a) ** L`` exactly
(opacity unit distance 1).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

import voxray
from voxray import Camera, ColorTF, LabelTable, Layer, Mask, OpacityTF, Volume, VoxrayError

# --------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------

ATOL = 1e-4  # far below one 8-bit step


def down_view(x0: float, x1: float, y0: float, y1: float, z_top: float, ppu: int = 1):
    """(camera, size, X, Y): a parallel camera down -z over the window [x0, x1] x [y0, y1].

    ``X`` (W,) and ``Y`` (H,) are the world coordinates of the pixel centres (rows from the top).
    """
    w, h = round((x1 - x0) * ppu), round((y1 - y0) * ppu)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    cam = Camera(position=(cx, cy, z_top + 100.0), focal_point=(cx, cy, z_top), view_up=(0, 1, 0),
                 parallel_projection=True, parallel_scale=(y1 - y0) / 2)
    X = x0 + (np.arange(w) + 0.5) / ppu
    Y = y1 - (np.arange(h) + 0.5) / ppu
    return cam, (w, h), X, Y


def flat(rgb, a: float) -> dict:
    """Layer keywords of a constant colour and a constant opacity."""
    return dict(color=ColorTF([(-1e9, *rgb), (1e9, *rgb)]), opacity=OpacityTF.constant(a))


def slab(shape_zyx, **kw) -> Volume:
    """A volume of ones (every value classifies the same with :func:`flat`)."""
    return Volume(np.ones(shape_zyx, np.float32), **kw)


def translate(tx=0.0, ty=0.0, tz=0.0) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = (tx, ty, tz)
    return m


def rotation(axis, deg: float) -> np.ndarray:
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    x, y, z = axis
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    C = 1 - c
    return np.array([[c + x * x * C, x * y * C - z * s, x * z * C + y * s],
                     [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
                     [z * x * C - y * s, z * y * C + x * s, c + z * z * C]])


def rigid(axis, deg, t) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rotation(axis, deg)
    m[:3, 3] = t
    return m


def blob(n: int, seed: int = 0, centre=(0.45, 0.5, 0.55)) -> np.ndarray:
    """A smooth field on an n^3 grid, (z, y, x) order: a Gaussian blob plus a gentle ramp."""
    g = np.arange(n, dtype=np.float64)
    z, y, x = np.meshgrid(g, g, g, indexing="ij")
    c = (n - 1) * np.asarray(centre)
    r2 = ((x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2) / (n * n * 0.06)
    rng = np.random.default_rng(seed)
    return (1000.0 * np.exp(-r2) + 3.0 * x + 20.0 * rng.random()).astype(np.float32)


def render(items, **kw) -> np.ndarray:
    """Premultiplied RGBA float of a render with a transparent background."""
    kw.setdefault("background", None)
    kw.setdefault("threads", 2)
    return voxray.render(items, **kw).premultiplied.astype(np.float64)


def straight(p: np.ndarray) -> np.ndarray:
    a = p[..., 3:4]
    out = np.full(p[..., :3].shape, np.nan)
    np.divide(p[..., :3], a, out=out, where=a > 0)
    return out


def over(front: np.ndarray, back: np.ndarray) -> np.ndarray:
    """Premultiplied front-to-back compositing."""
    return front + (1.0 - front[..., 3:4]) * back


def luminance(p: np.ndarray) -> np.ndarray:
    return 0.2126 * p[..., 0] + 0.7152 * p[..., 1] + 0.0722 * p[..., 2]


def mad8(a: np.ndarray, b: np.ndarray) -> float:
    """Mean absolute difference of two premultiplied images, in units of 1/255."""
    return float(np.abs(a - b).mean() * 255.0)


def orbit(bounds, azimuth=30.0, elevation=20.0, zoom=1.0, aspect=1.0) -> Camera:
    return Camera.looking_at(bounds, aspect=aspect, azimuth=azimuth, elevation=elevation, zoom=zoom)


COLOURS = [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 1.0, 0.0),
           (0.0, 1.0, 1.0), (1.0, 0.0, 1.0), (1.0, 0.5, 0.25), (0.3, 0.6, 0.9)]


# --------------------------------------------------------------------------
# 1. N volumes: disjoint cubes in a row, identical layers stacked
# --------------------------------------------------------------------------


def row_cube(k: int):
    """Cube ``k`` of a row: footprint x in [6k, 6k+4], y in [0, 4], z in [0, L_k], each placed by a
    different mechanism (origin, spacing, flipped or rotated direction, layer transform)."""
    L = [4.0, 3.0, 6.0, 2.5, 5.0, 3.5, 4.5, 2.0][k]
    a = [0.10, 0.20, 0.05, 0.30, 0.08, 0.15, 0.12, 0.25][k]
    x0 = 6.0 * k
    mode = k % 4
    transform = None
    if mode == 0:  # plain origin, 5 voxels per axis
        vol = slab((5, 5, 5), spacing=(1, 1, L / 4), origin=(x0, 0, 0))
    elif mode == 1:  # anisotropic spacing, placed by the layer's transform (x and z)
        vol = slab((3, 9, 3), spacing=(2.0, 0.5, L / 2), origin=(0, 0, -7.0))
        transform = translate(x0, 0, 7.0)
    elif mode == 2:  # flipped x and y axes: the origin is the far corner
        vol = slab((5, 5, 5), spacing=(1, 1, L / 4), origin=(x0 + 4, 4, 0), direction=np.diag([-1.0, -1.0, 1.0]))
    else:  # index axis i runs along +y, j along -x; then a half-turn about the cube's vertical axis
        d = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        vol = slab((3, 5, 5), spacing=(1, 1, L / 2), origin=(4, 0, 0), direction=d)
        centre = np.array([2.0, 2.0, 0.0])
        transform = translate(*(centre + [x0, 0, 0])) @ rigid((0, 0, 1), 180.0, (0, 0, 0)) @ translate(*-centre)
    layer = Layer(vol, transform=transform, name=f"cube{k}", **flat(COLOURS[k], a))
    return layer, L, a


@pytest.mark.parametrize("n", range(1, 9))
def test_disjoint_cubes_in_a_row_show_their_own_colour_and_slab_alpha(n):
    cubes = [row_cube(k) for k in range(n)]
    for k, (layer, _, _) in enumerate(cubes):
        np.testing.assert_allclose(layer.bounds[:4], (6 * k, 6 * k + 4, 0, 4), atol=1e-9)
    cam, size, X, Y = down_view(-1, 6 * n - 1, -1, 5, z_top=10.0)
    p = render([c[0] for c in cubes], camera=cam, size=size)
    rgb = straight(p)
    for row, y in enumerate(Y):
        for col, x in enumerate(X):
            k = int(x // 6)
            inside = 0 < y < 4 and 0 <= k < n and 6 * k < x < 6 * k + 4
            if not inside:
                assert p[row, col, 3] == 0.0, (x, y, p[row, col])
                continue
            _, L, a = cubes[k]
            assert p[row, col, 3] == pytest.approx(1 - (1 - a) ** L, abs=ATOL), (k, x, y)
            np.testing.assert_allclose(rgb[row, col], COLOURS[k], atol=ATOL)


@pytest.mark.parametrize("overlap", ["mix", "over"])
@pytest.mark.parametrize("n", [1, 2, 3, 5, 8])
def test_n_identical_layers_are_one_layer_with_combined_opacity(n, overlap):
    a, L = 0.06, 5.0
    vol = slab((6, 6, 6), spacing=(1, 1, L / 5))
    cam, size, X, Y = down_view(-1, 6, -1, 6, z_top=6.0)
    stacked = render([Layer(vol, **flat((0.9, 0.3, 0.1), a)) for _ in range(n)], camera=cam, size=size, overlap=overlap)
    inside = (np.abs(Y - 2.5) < 2.5)[:, None] & (np.abs(X - 2.5) < 2.5)[None, :]
    np.testing.assert_allclose(stacked[inside, 3], 1 - (1 - a) ** (n * L), atol=ATOL)
    np.testing.assert_allclose(straight(stacked)[inside], np.broadcast_to((0.9, 0.3, 0.1), (inside.sum(), 3)), atol=ATOL)
    assert np.all(stacked[~inside] == 0.0)
    one = render(Layer(vol, **flat((0.9, 0.3, 0.1), 1 - (1 - a) ** n)), camera=cam, size=size)
    np.testing.assert_allclose(stacked, one, atol=ATOL)


@pytest.mark.parametrize("n", [2, 4, 8])
def test_n_identical_layers_of_a_field_in_perspective_are_one_layer(n):
    """The same with a colour map over a real field and a perspective orbit: per sample, n equal
    colours mix to that colour with opacity 1 - (1 - a)^n."""
    arr = blob(20)
    vol = Volume(arr, spacing=(1.0, 0.9, 1.3), origin=(-4, 2, 1))
    a = 0.02
    color = ColorTF.from_cmap("viridis", (arr.min(), arr.max()))
    cam = orbit(vol.bounds, azimuth=35, elevation=25)
    stacked = render([Layer(vol, color=color, opacity=OpacityTF.constant(a)) for _ in range(n)], camera=cam, size=(40, 40))
    one = render(Layer(vol, color=color, opacity=OpacityTF.constant(1 - (1 - a) ** n)), camera=cam, size=(40, 40))
    assert (one[..., 3] > 0.3).sum() > 200
    np.testing.assert_allclose(stacked, one, atol=2e-4)


# --------------------------------------------------------------------------
# 2. Rays cover the union; the default camera frames it
# --------------------------------------------------------------------------


def test_a_volume_far_behind_the_first_still_renders():
    """Layer 0 is small and near; layer 1 lies 400 units further along the rays (and half off to
    the side). Rays continue past layer 0's bounds (VTK clips them to the first volume's)."""
    a0, a1 = 0.2, 0.1
    near = Layer(slab((5, 5, 5), origin=(0, 0, 0)), **flat((1, 0, 0), a0))
    far = Layer(slab((4, 5, 9)), transform=translate(2, 0, -400), **flat((0, 0, 1), a1))  # x in [2, 10], z in [-400, -397]
    cam, size, X, Y = down_view(-1, 11, -1, 5, z_top=4.0)
    p = render([near, far], camera=cam, size=size)
    in_y = (0 < Y) & (Y < 4)
    al0, al1 = 1 - (1 - a0) ** 4, 1 - (1 - a1) ** 3
    for col, x in enumerate(X):
        in0, in1 = 0 < x < 4, 2 < x < 10
        f = np.array([al0, 0, 0, al0]) if in0 else np.zeros(4)
        b = np.array([0, 0, al1, al1]) if in1 else np.zeros(4)
        expected = over(f, b)
        np.testing.assert_allclose(p[in_y, col], np.broadcast_to(expected, (in_y.sum(), 4)), atol=ATOL, err_msg=f"x={x}")
        assert np.all(p[~in_y, col] == 0.0)
    # The same with the far one first in the list: depth, not list order, decides.
    np.testing.assert_allclose(render([far, near], camera=cam, size=size), p, atol=1e-6)


def test_the_default_camera_frames_the_union_of_far_apart_volumes():
    arr = blob(12)
    vol = Volume(arr)
    left = Layer(vol, cmap="magma")
    right = Layer(vol, cmap="magma", transform=translate(60, 0, 0))
    size = (96, 40)
    img = voxray.render([left, right], size=size, background=None, threads=2)
    union = (0.0, 71.0, 0.0, 11.0, 0.0, 11.0)
    expected_cam = Camera.looking_at(union, aspect=size[0] / size[1])
    np.testing.assert_allclose(img.camera.position, expected_cam.position, atol=1e-9)
    np.testing.assert_allclose(img.camera.focal_point, expected_cam.focal_point, atol=1e-9)
    np.testing.assert_allclose(voxray.Scene([left, right]).bounds, union, atol=1e-12)
    p = img.premultiplied.astype(np.float64)
    # Everything is in view (empty border) and both volumes show, about equally large.
    assert np.all(p[0] == 0) and np.all(p[-1] == 0) and np.all(p[:, 0] == 0) and np.all(p[:, -1] == 0)
    shown = p[..., 3] > 0.05
    n_left, n_right = shown[:, : size[0] // 2].sum(), shown[:, size[0] // 2:].sum()
    assert n_left > 20 and n_right > 20 and abs(n_left - n_right) <= 0.3 * n_left, (n_left, n_right)
    # Each pixel sees one of them: the scene is the sum of the two rendered alone with that camera.
    alone_l = render(left, camera=img.camera, size=size)
    alone_r = render(right, camera=img.camera, size=size)
    assert not np.any((alone_l[..., 3] > 0) & (alone_r[..., 3] > 0))
    np.testing.assert_allclose(p, alone_l + alone_r, atol=1e-6)


# --------------------------------------------------------------------------
# 3. Non-overlapping volumes are the depth-ordered composite; a volume cut in two is the whole
# --------------------------------------------------------------------------


def test_stacked_volumes_with_aligned_samples_are_exactly_the_composite():
    """Front and back volumes of different spacing, colour maps and shading; with one sample
    distance for every render the samples of the scene are those of each volume alone."""
    front = Layer(Volume(blob(14, seed=1), spacing=(1.0, 1.0, 0.5), origin=(0, 0, 20)), cmap="viridis", shade=True)
    back = Layer(Volume(blob(12, seed=2, centre=(0.6, 0.4, 0.5)), spacing=(1.25, 1.0, 1.0), origin=(3, 1, 0)),
                 cmap="magma", opacity=OpacityTF.ramp(200, 900, hi_opacity=0.4))
    cam, size, _, _ = down_view(-1, 18, -1, 15, z_top=26.5)
    kw = dict(camera=cam, size=size, sample_distance=0.5)
    both = render([back, front], **kw)
    composite = over(render(front, **kw), render(back, **kw))
    assert (both[..., 3] > 0.2).sum() > 50
    np.testing.assert_allclose(both, composite, atol=1e-5)


@pytest.mark.parametrize("parallel", [False, True])
def test_disjoint_volumes_in_perspective_equal_the_depth_ordered_composite(parallel):
    """A tilted view (perspective or parallel): every ray crosses the front volume before the
    back one. Samples of the back volume sit on the scene's shared grid rather than its own, so
    the match is to well under one 8-bit step on average."""
    front_vol = Volume(blob(16, seed=3), spacing=(1.0, 1.2, 0.8), origin=(0, 0, 30),
                       direction=rotation((0, 0, 1), 25.0))
    back_vol = Volume(blob(18, seed=4, centre=(0.5, 0.5, 0.4)), spacing=(0.9, 0.9, 1.0), origin=(-5, 3, 0))
    front = Layer(front_vol, cmap="viridis", opacity=OpacityTF.ramp(0, 1000, lo_opacity=0.03, hi_opacity=0.5))
    back = Layer(back_vol, cmap="inferno", opacity=OpacityTF.ramp(0, 1000, lo_opacity=0.05, hi_opacity=1.0), shade=True)
    bounds = voxray.Scene([front, back]).bounds
    cam = Camera.looking_at(bounds, elevation=10.0, azimuth=20.0, parallel=parallel)  # from above the stack
    kw = dict(camera=cam, size=(48, 48))
    f, b = render(front, **kw), render(back, **kw)
    both = render([back, front], **kw)
    both_show = (f[..., 3] > 0.2) & (b[..., 3] > 0.2)
    assert both_show.sum() > 50, "the test needs pixels where both show"
    assert mad8(both, over(f, b)) < 0.25
    assert np.abs(both - over(f, b)).max() < 6 / 255
    assert mad8(both[both_show], over(f, b)[both_show]) < 0.5
    # The wrong depth order is far off: the comparison has the power to fail.
    assert mad8(both[both_show], over(b, f)[both_show]) > 5.0


def split_i(arr: np.ndarray, m: int, spacing, origin, direction):
    """Two volumes of ``arr`` cut at index slice i = m (both keep slice m)."""
    d = np.asarray(direction, float)
    a = Volume(arr[:, :, : m + 1], spacing=spacing, origin=origin, direction=d)
    shift = d @ (np.asarray(spacing) * [m, 0, 0])
    b = Volume(arr[:, :, m:], spacing=spacing, origin=tuple(np.asarray(origin) + shift), direction=d)
    return a, b


def ct_block():
    ct = voxray.read("examples/data/CT_AVM.nii.gz")
    k0, j0, i0 = 70, 90, 100
    arr = np.ascontiguousarray(ct.array[k0:k0 + 36, j0:j0 + 40, i0:i0 + 44])
    origin = np.asarray(ct.origin) + ct.direction @ (np.asarray(ct.spacing) * [i0, j0, k0])
    return arr, ct.spacing, tuple(origin), ct.direction


@pytest.mark.parametrize("blend", ["composite", "mip", "iso"])
@pytest.mark.parametrize("data", ["blob", "ct"])
def test_a_volume_cut_in_two_renders_like_the_whole(data, blend):
    if data == "blob":
        arr = blob(30, seed=5)
        spacing, origin, direction = (0.7, 1.0, 1.4), (-3.0, 2.0, 1.0), rotation((1, 2, 0.5), 35.0)
        m, lo, hi = 13, 100.0, 900.0
    else:
        arr, spacing, origin, direction = ct_block()  # anisotropic, RAS-flipped direction from the file
        m, lo, hi = 19, 100.0, 500.0
    whole = Volume(arr, spacing=spacing, origin=origin, direction=direction)
    a, b = split_i(arr, m, spacing, origin, direction)
    kw = dict(cmap="plasma", range=(lo, hi), blend=blend)
    if blend == "iso":
        kw["iso"] = [0.5 * (lo + hi)]
    if blend == "composite":
        kw["opacity"] = OpacityTF.ramp(lo, hi, hi_opacity=0.3)
    cam = orbit(whole.bounds, azimuth=40, elevation=25, zoom=1.2)
    for overlap in ("mix", "over"):
        ref = render(Layer(whole, **kw), camera=cam, size=(48, 48), overlap=overlap)
        cut = render([Layer(a, **kw), Layer(b, **kw)], camera=cam, size=(48, 48), overlap=overlap)
        swapped = render([Layer(b, **kw), Layer(a, **kw)], camera=cam, size=(48, 48), overlap=overlap)
        assert (ref[..., 3] > 0.1).sum() > 50, "empty test image"
        assert mad8(ref, cut) <= 1.0, (overlap, mad8(ref, cut))
        assert mad8(ref, swapped) <= 1.0, (overlap, mad8(ref, swapped))
        assert np.abs(ref - cut).max() < 8 / 255
        # Either half alone is visibly not the whole.
        halves = [mad8(ref, render(Layer(h, **kw), camera=cam, size=(48, 48))) for h in (a, b)]
        assert max(halves) > 1.0, halves


# --------------------------------------------------------------------------
# 4. Overlap rules: mix is symmetric, over is ordered
# --------------------------------------------------------------------------


def three_overlapping_layers():
    red = Layer(Volume(blob(14, seed=6), spacing=(1.0, 1.0, 1.0)), color=ColorTF([(0, 1, 0, 0), (1000, 1, 0.5, 0.5)]),
                opacity=OpacityTF.ramp(0, 1000, hi_opacity=0.25))
    green = Layer(Volume(blob(12, seed=7), spacing=(1.1, 0.9, 1.2), origin=(3.3, 1.7, 0.4),
                         direction=rotation((0, 1, 0), 20.0)),
                  color=ColorTF([(0, 0, 1, 0), (1000, 0.3, 1, 0.3)]), opacity=OpacityTF.ramp(0, 800, hi_opacity=0.3))
    blue = Layer(slab((8, 8, 8), spacing=(1.5, 1.5, 1.5)), transform=rigid((1, 0, 1), 30.0, (4, 3, 2)), **flat((0, 0, 1), 0.12))
    return [red, green, blue]


def test_mix_does_not_depend_on_layer_order_and_over_does():
    layers = three_overlapping_layers()
    cam = orbit(voxray.Scene(layers).bounds, azimuth=-30, elevation=15)
    kw = dict(camera=cam, size=(40, 40))
    mix = {perm: render([layers[i] for i in perm], overlap="mix", **kw) for perm in itertools.permutations(range(3))}
    ref = mix[(0, 1, 2)]
    assert (ref[..., 3] > 0.2).sum() > 200
    for perm, img in mix.items():
        np.testing.assert_allclose(img, ref, atol=1e-5, err_msg=str(perm))
    over_a = render(layers, overlap="over", **kw)
    over_b = render(layers[::-1], overlap="over", **kw)
    # Over: the same transmittance either way, but the front layer's colour leads.
    np.testing.assert_allclose(over_a[..., 3], over_b[..., 3], atol=1e-5)
    assert np.abs(over_a[..., :3] - over_b[..., :3]).max() > 0.02
    assert mad8(over_a, over_b) > 0.2
    assert mad8(over_a, ref) > 0.1 and mad8(over_b, ref) > 0.1


def test_two_coincident_slabs_mix_and_over_in_closed_form():
    a_r, a_b, L = 0.3, 0.2, 4.0
    vol = slab((5, 4, 4))
    cam, size, _, _ = down_view(0.5, 2.5, 0.5, 2.5, z_top=L)
    red, blue = Layer(vol, **flat((1, 0, 0), a_r)), Layer(vol, **flat((0, 0, 1), a_b))
    alpha = 1 - ((1 - a_r) * (1 - a_b)) ** L
    tau_r, tau_b = -math.log(1 - a_r), -math.log(1 - a_b)
    mix = render([red, blue], camera=cam, size=size)
    np.testing.assert_allclose(mix[..., 3], alpha, atol=ATOL)
    np.testing.assert_allclose(straight(mix)[..., [0, 2]], np.broadcast_to(
        [tau_r / (tau_r + tau_b), tau_b / (tau_r + tau_b)], (2, 2, 2)), atol=ATOL)
    for order in ((red, (1, 0, 0), a_r), (blue, (0, 0, 1), a_b)), ((blue, (0, 0, 1), a_b), (red, (1, 0, 0), a_r)):
        p = render([order[0][0], order[1][0]], camera=cam, size=size, overlap="over")
        np.testing.assert_allclose(p[..., 3], alpha, atol=ATOL)
        # At every sample the first layer is "just in front" of the second. The samples lie on
        # the voxels (z = 4, 3, ..., 0), each standing for the segment half-way to its neighbours.
        acc = np.zeros(4)
        for seg in (0.5, 1, 1, 1, 0.5):
            for _, rgb, a in order:
                s_a = 1 - (1 - a) ** seg
                acc = acc + (1 - acc[3]) * s_a * np.array([*rgb, 1.0])
        np.testing.assert_allclose(p, np.broadcast_to(acc, p.shape), atol=ATOL)


# --------------------------------------------------------------------------
# 5. Moving a volume equals moving the camera
# --------------------------------------------------------------------------


def moved_camera(cam: Camera, T: np.ndarray) -> Camera:
    p = T[:3, :3] @ np.asarray(cam.position) + T[:3, 3]
    f = T[:3, :3] @ np.asarray(cam.focal_point) + T[:3, 3]
    u = T[:3, :3] @ np.asarray(cam.view_up)
    return Camera(position=tuple(p), focal_point=tuple(f), view_up=tuple(u), view_angle=cam.view_angle,
                  parallel_projection=cam.parallel_projection, parallel_scale=cam.parallel_scale)


@pytest.mark.parametrize("parallel", [False, True])
def test_a_layer_transform_equals_moving_the_camera(parallel):
    T = rigid((1, -2, 0.7), 50.0, (12.0, -30.0, 7.5))
    vol = Volume(blob(20, seed=8), spacing=(1.0, 0.8, 1.2), origin=(5, -3, 2), direction=rotation((0, 0, 1), 15.0))
    other = Volume(blob(14, seed=9), spacing=(1.1, 1.1, 1.1), origin=(14, 4, 6))
    kw_a = dict(cmap="viridis", range=(100, 1000), shade=True)
    kw_b = dict(cmap="magma", range=(100, 1000), opacity=OpacityTF.ramp(100, 1000, hi_opacity=0.5))
    still = [Layer(vol, **kw_a), Layer(other, **kw_b)]
    # One moved by the layer transform, the other by the volume's own world_from_volume.
    moved = [Layer(vol, transform=T, **kw_a), Layer(other.with_transform(T), **kw_b)]
    cam = orbit(voxray.Scene(still).bounds, azimuth=30, elevation=20)
    if parallel:
        cam = Camera.looking_at(voxray.Scene(still).bounds, azimuth=30, elevation=20, parallel=True)
    a = render(still, camera=cam, size=(40, 40))
    b = render(moved, camera=moved_camera(cam, T), size=(40, 40))
    assert (a[..., 3] > 0.2).sum() > 150
    assert np.abs(a - b).max() < 1e-3, np.abs(a - b).max()
    # The moved scene seen from the unmoved camera is different (the check can fail).
    assert mad8(a, render(moved, camera=cam, size=(40, 40))) > 5.0


def test_a_layer_transform_goes_on_top_of_the_volumes_own():
    A = rigid((0, 0, 1), 90.0, (10.0, 0.0, 0.0))
    B = rigid((1, 0, 0), 90.0, (0.0, 5.0, 0.0))
    vol = Volume(blob(8), spacing=(1.0, 2.0, 3.0), world_from_volume=A)
    layer = Layer(vol, transform=B)
    corners = np.array(list(itertools.product((0, 7), (0, 14), (0, 21))), float)
    world = (B @ A @ np.c_[corners, np.ones(8)].T).T[:, :3]
    expected = [world[:, 0].min(), world[:, 0].max(), world[:, 1].min(), world[:, 1].max(), world[:, 2].min(), world[:, 2].max()]
    np.testing.assert_allclose(layer.bounds, expected, atol=1e-9)
    cam = orbit(layer.bounds)
    np.testing.assert_allclose(render(layer, camera=cam, size=(24, 24)),
                               render(Layer(vol.with_transform(B @ A)), camera=cam, size=(24, 24)), atol=1e-5)


# --------------------------------------------------------------------------
# 6. Projection modes across volumes
# --------------------------------------------------------------------------


def projection_layers(blend: str):
    """Three layers whose z ranges share one sample grid (sample distance 1, integer z origins)
    and whose footprints overlap partially."""
    v1 = Volume(blob(12, seed=10), origin=(0, 0, 0))
    v2 = Volume(blob(12, seed=11, centre=(0.3, 0.6, 0.5)), spacing=(1.5, 0.75, 1.0), origin=(20, 2, 3),
                direction=np.diag([-1.0, 1.0, 1.0]))  # x in [3.5, 20]
    v3 = Volume(blob(10, seed=12), spacing=(1.0, 1.0, 1.0), origin=(0, 0, 0))
    kw = dict(blend=blend)
    if blend in ("average", "additive"):
        kw.update(opacity=OpacityTF.constant(0.02 if blend == "additive" else 1.0))
    return [
        Layer(v1, color=ColorTF([(0, 0, 0, 0), (1100, 1, 0.2, 0.1)]), **kw),
        Layer(v2, color=ColorTF([(0, 0, 0, 0), (1100, 0.1, 1, 0.3)]), **kw),
        Layer(v3, transform=translate(6, 5, -2), color=ColorTF([(0, 0, 0, 0), (1100, 0.2, 0.3, 1)]), **kw),
    ]


@pytest.mark.parametrize("blend", ["mip", "minip"])
def test_mip_across_volumes_is_the_brightest_layer_pixel(blend):
    layers = projection_layers(blend)
    if blend == "minip":  # MinIP of the ramp is dim everywhere; let opacity rise too
        layers = [Layer(layer.volume, transform=(translate(6, 5, -2) if n == 2 else None), blend=blend,
                        color=ColorTF([(0, 0.1, 0.1, 0.1), (1100, *COLOURS[n])]), opacity=OpacityTF.ramp(0, 1100))
                  for n, layer in enumerate(layers)]
    cam, size, _, _ = down_view(-1, 21, -1, 15, z_top=12.0)
    kw = dict(camera=cam, size=size, sample_distance=1.0)
    both = render(layers, **kw)
    alone = np.stack([render(layer, **kw) for layer in layers])
    lum = np.where(alone[..., 3] > 0, luminance(alone), np.nan)
    covered = alone[..., 3] > 0
    assert (covered.sum(axis=0) >= 2).sum() > 40, "the test needs pixels where layers overlap"
    pick = np.nanargmax(np.where(covered, lum, -np.inf), axis=0) if blend == "mip" else \
        np.nanargmin(np.where(covered, lum, np.inf), axis=0)
    expected = np.take_along_axis(alone, pick[None, ..., None], axis=0)[0]
    expected[~covered.any(axis=0)] = 0.0
    np.testing.assert_allclose(both, expected, atol=1e-6)
    # Never a channel-by-channel blend: every covered pixel is one layer's pixel.
    if blend == "mip":
        assert np.abs(alone.max(axis=0) - both).max() > 0.05


@pytest.mark.parametrize("blend", ["average", "additive"])
def test_average_and_additive_across_volumes(blend):
    # Two layers of equal depth (the same number of samples per ray): the average of the scene
    # is the mean of the two averages where both are hit; additive is the sum.
    v1 = Volume(blob(12, seed=13), origin=(0, 0, 0))
    v2 = Volume(blob(12, seed=14, centre=(0.6, 0.3, 0.5)), spacing=(1.25, 1.0, 1.0), origin=(5, 2, 0))
    op = OpacityTF.constant(0.02 if blend == "additive" else 1.0)
    layers = [Layer(v1, blend=blend, color=ColorTF([(0, 0, 0, 0), (1100, 1, 1, 1)]), opacity=op),
              Layer(v2, blend=blend, color=ColorTF([(0, 0, 0, 0), (1200, 1, 1, 1)]), opacity=op)]
    cam, size, X, Y = down_view(-1, 20, -1, 13, z_top=11.0)
    kw = dict(camera=cam, size=size, sample_distance=1.0)
    both = render(layers, **kw)
    a, b = render(layers[0], **kw), render(layers[1], **kw)
    in_a, in_b = a[..., 3] > 0, b[..., 3] > 0
    assert (in_a & in_b).sum() > 40 and (in_a & ~in_b).sum() > 20 and (in_b & ~in_a).sum() > 20
    if blend == "average":
        expected = np.where((in_a & in_b)[..., None], (a + b) / 2, a + b)
    else:
        assert (a + b)[..., 0].max() < 1.0, "no clamping in this test"
        expected = a + b
    expected[..., 3] = np.where(in_a | in_b, 1.0, 0.0)
    np.testing.assert_allclose(both, expected, atol=1e-5)


# --------------------------------------------------------------------------
# 7. Cropping and clipping in scenes remove exactly their box / half-space
# --------------------------------------------------------------------------


def z_interval(x: float, y: float, box, planes):
    """The interval of z on the vertical line (x, y) inside ``box`` (x0, x1, y0, y1, z0, z1) and
    on the kept side of every plane (origin, normal)."""
    x0, x1, y0, y1, z0, z1 = box
    if not (x0 <= x <= x1 and y0 <= y <= y1):
        return 0.0
    lo, hi = z0, z1
    for o, n in planes:
        o, n = np.asarray(o, float), np.asarray(n, float)
        rest = n[0] * (x - o[0]) + n[1] * (y - o[1]) - n[2] * o[2]  # keep: rest + n_z z >= 0
        if n[2] == 0:
            if rest < 0:
                return 0.0
        elif n[2] > 0:
            lo = max(lo, -rest / n[2])
        else:
            hi = min(hi, -rest / n[2])
    return max(0.0, hi - lo)


def crop_scene():
    """Red: x in [0, 12], y in [0, 8], z in [0, 4] (x spacing 2). Blue: x in [10, 22] with a
    flipped x axis (index 0 at x = 22), z spacing 0.5. They overlap in x in [10, 12]."""
    red = dict(volume=slab((5, 9, 7), spacing=(2, 1, 1)), box=(0, 12, 0, 8, 0, 4), a=0.1, rgb=(1, 0, 0))
    blue = dict(volume=slab((9, 9, 13), origin=(22, 0, 0), spacing=(1, 1, 0.5), direction=np.diag([-1.0, 1, 1])),
                box=(10, 22, 0, 8, 0, 4), a=0.2, rgb=(0, 0, 1))
    return red, blue


CROP_CASES = {
    # name: (per-layer kwargs for red, for blue, scene kwargs, red's and blue's effective box and planes)
    "layer crop": (
        dict(crop=((1.5, 4.6), (-1, 100), (-1, 100))),  # x in [3, 9.2]
        dict(crop=((2.2, 9.7), (2, 6), (0, 4))),  # x in [12.3, 19.8], y in [2, 6], z in [0, 2]
        {},
        ((3, 9.2, 0, 8, 0, 4), []), ((12.3, 19.8, 2, 6, 0, 2), []),
    ),
    "world crop": (
        {}, {}, dict(world_crop=(1.0, 20.0, 2.0, 7.0, 1.0, 3.5)),
        ((1, 12, 2, 7, 1, 3.5), []), ((10, 20, 2, 7, 1, 3.5), []),
    ),
    "scene planes": (
        {}, {}, dict(clip_planes=[((7.5, 0, 0), (1, 1, 0)), ((0, 0, 1.0), (0.3, 0, 1))]),
        ((0, 12, 0, 8, 0, 4), [((7.5, 0, 0), (1, 1, 0)), ((0, 0, 1.0), (0.3, 0, 1))]),
        ((10, 22, 0, 8, 0, 4), [((7.5, 0, 0), (1, 1, 0)), ((0, 0, 1.0), (0.3, 0, 1))]),
    ),
    "layer planes": (
        dict(clip_planes=[((0, 0, 3.0), (0, 0, -1))]),  # red: z <= 3
        dict(clip_planes=[((0, 5.0, 0), (0, -1, 0)), ((16.0, 0, 0), (-1, 0, 0.5))]),  # blue: y <= 5, and a tilted cut
        {},
        ((0, 12, 0, 8, 0, 4), [((0, 0, 3.0), (0, 0, -1))]),
        ((10, 22, 0, 8, 0, 4), [((0, 5.0, 0), (0, -1, 0)), ((16.0, 0, 0), (-1, 0, 0.5))]),
    ),
    "everything": (
        dict(crop=((0.5, 5.5), (-1, 100), (0, 3.5)), clip_planes=[((0, 6.0, 0), (0, -1, 0))]),
        dict(crop=((0, 10), (0, 8), (1, 8))),
        dict(world_crop=(-5, 19.0, 1.0, 50, -5, 50), clip_planes=[((0, 0, 3.2), (0, 0, -1))]),
        ((1, 11, 1, 6, 0, 3.2), []),
        ((12, 19, 1, 8, 0.5, 3.2), []),
    ),
}


@pytest.mark.parametrize("case", list(CROP_CASES))
def test_crops_and_clipping_planes_remove_exactly_their_region(case):
    red, blue = crop_scene()
    kw_r, kw_b, scene_kw, (box_r, planes_r), (box_b, planes_b) = CROP_CASES[case]
    layers = [Layer(red["volume"], **kw_r, **flat(red["rgb"], red["a"])),
              Layer(blue["volume"], **kw_b, **flat(blue["rgb"], blue["a"]))]
    np.testing.assert_allclose(layers[1].bounds, blue["box"], atol=1e-12)
    cam, size, X, Y = down_view(-1, 23, -1, 9, z_top=5.0)
    p = render(layers, camera=cam, size=size, **scene_kw)
    rgb = straight(p)
    n_shown = 0
    for row, y in enumerate(Y):
        for col, x in enumerate(X):
            L_r = z_interval(x, y, box_r, planes_r)
            L_b = z_interval(x, y, box_b, planes_b)
            alpha = 1 - (1 - red["a"]) ** L_r * (1 - blue["a"]) ** L_b
            assert p[row, col, 3] == pytest.approx(alpha, abs=ATOL), (case, x, y, L_r, L_b)
            if alpha == 0:
                assert np.all(p[row, col] == 0.0)
            elif L_b == 0 or L_r == 0:
                n_shown += 1
                np.testing.assert_allclose(rgb[row, col], red["rgb"] if L_b == 0 else blue["rgb"], atol=ATOL)
    assert n_shown > 30
    # Without the cuts the image is different (the regions really are removed).
    full = render([Layer(red["volume"], **flat(red["rgb"], red["a"])), Layer(blue["volume"], **flat(blue["rgb"], blue["a"]))],
                  camera=cam, size=size)
    assert np.abs(full - p).max() > 0.1


def test_the_crop_keyword_crops_the_plain_volumes_of_a_list():
    """``crop`` of :func:`voxray.render` colours plain volumes of a list; a Layer brings its own."""
    red, _ = crop_scene()
    cam, size, X, Y = down_view(-1, 13, -1, 9, z_top=5.0)
    cropped = render([red["volume"]], crop=((1.5, 4.6), (-1, 100), (-1, 100)), camera=cam, size=size, **flat((1, 0, 0), 0.1))
    kept = (X > 3) & (X < 9.2)
    assert np.all(cropped[:, ~kept] == 0.0)
    assert np.all(cropped[(Y > 0) & (Y < 8)][:, kept, 3] > 0.3)


# --------------------------------------------------------------------------
# 8. Label tables, classify orders, isosurfaces inside scenes
# --------------------------------------------------------------------------


LABEL_COLOURS = {1: (1.0, 0.0, 0.0), 2: (0.0, 1.0, 0.0), 3: (0.0, 0.0, 1.0), 4: (1.0, 1.0, 0.0)}


def label_volume():
    """uint8 labels (5, 8, 12): label 1 + i // 3 along x (ids 1..4), 0 on the row j = 0."""
    lab = np.broadcast_to((1 + np.arange(12) // 3).astype(np.uint8), (5, 8, 12)).copy()
    lab[:, 0, :] = 0
    return Volume(lab)


@pytest.mark.parametrize("classify_first", [True, False])
@pytest.mark.parametrize("interpolation", ["linear", "nearest"])
def test_label_layer_in_a_scene_shows_its_table(classify_first, interpolation):
    op = 0.3
    table = LabelTable(LABEL_COLOURS, opacity=op).hide(4)
    labels = Layer(label_volume(), labels=table, classify_first=classify_first, interpolation=interpolation)
    ct = Layer(Volume(blob(10)), cmap="bone", transform=translate(16, 0, 0))
    # Pixel centres on voxel centres (integers): every interpolation reads one label.
    cam, size, X, Y = down_view(0.5, 26.5, 0.5, 7.5, z_top=10.0)
    p = render([labels, ct], camera=cam, size=size)
    rgb = straight(p)
    for row, y in enumerate(Y):
        for col, x in enumerate(X):
            if x > 11:
                continue
            label = 0 if y == 0 else 1 + int(x) // 3
            if label in (0, 4):  # background and the hidden label are transparent
                assert p[row, col, 3] == 0.0, (x, y)
            else:
                assert p[row, col, 3] == pytest.approx(1 - (1 - op) ** 4, abs=ATOL)
                np.testing.assert_allclose(rgb[row, col], LABEL_COLOURS[label], atol=ATOL)
    # The CT on the right is what it is alone.
    right = X > 14
    np.testing.assert_allclose(p[:, right], render(ct, camera=cam, size=size)[:, right], atol=1e-6)


@pytest.mark.parametrize("classify_first", [True, False])
def test_label_layer_mixes_with_an_overlapping_volume_by_extinction(classify_first):
    op, a = 0.25, 0.1
    labels = Layer(label_volume(), labels=LabelTable(LABEL_COLOURS, opacity=op), classify_first=classify_first)
    white = Layer(slab((5, 8, 12)), **flat((1, 1, 1), a))
    cam, size, X, Y = down_view(0.5, 10.5, 0.5, 6.5, z_top=5.0)
    p = render([white, labels], camera=cam, size=size)
    tau_l, tau_w = -math.log(1 - op), -math.log(1 - a)
    for row in range(len(Y)):
        for col, x in enumerate(X):
            c = np.asarray(LABEL_COLOURS[1 + int(x) // 3])
            np.testing.assert_allclose(p[row, col, 3], 1 - ((1 - op) * (1 - a)) ** 4, atol=ATOL)
            np.testing.assert_allclose(straight(p)[row, col], (tau_l * c + tau_w) / (tau_l + tau_w), atol=ATOL)


def z_ramp(origin_z: float, nz: int = 6, n: int = 6) -> Volume:
    """Values equal to the z index: an isosurface at value v is the plane z = origin_z + v."""
    arr = np.broadcast_to(np.arange(nz, dtype=np.float32)[:, None, None], (nz, n, n)).copy()
    return Volume(arr, origin=(0, 0, origin_z))


def iso_layer(origin_z, rgb, opacity=1.0, x=0.0, iso=2.5):
    return Layer(z_ramp(origin_z), transform=translate(x, 0, 0), blend="iso", iso=iso, **flat(rgb, opacity))


def test_the_nearest_isosurface_is_in_front_whatever_the_layer_order():
    near = iso_layer(10, (1, 0, 0))  # plane z = 12.5, x in [0, 5]
    far = iso_layer(2, (0, 1, 0), x=3.0)  # plane z = 4.5, x in [3, 8]
    cam, size, X, Y = down_view(-1, 9, 0.5, 4.5, z_top=16.0)
    for layers in ([near, far], [far, near]):
        p = render(layers, camera=cam, size=size)
        for col, x in enumerate(X):
            expected = [1, 0, 0, 1] if 0 < x < 5 else [0, 1, 0, 1] if 3 < x < 8 else [0, 0, 0, 0]
            np.testing.assert_allclose(p[:, col], np.broadcast_to(expected, (len(Y), 4)), atol=1e-6, err_msg=f"x={x}")


@pytest.mark.parametrize("overlap", ["mix", "over"])
def test_isosurface_and_composite_layers_composite_in_depth_order(overlap):
    a_s = 0.2
    surface = iso_layer(10, (1, 0, 0))  # opaque red plane at z = 12.5, x in [0, 5]
    glass = iso_layer(10, (0, 1, 0), opacity=0.5, x=6.0)  # half-transparent green plane at z = 12.5, x in [6, 11]
    above = Layer(slab((3, 6, 12)), transform=translate(0, 0, 20), **flat((0, 0, 1), a_s))  # z in [20, 22], x in [0, 11]
    below = Layer(slab((3, 6, 12)), **flat((1, 1, 1), a_s))  # z in [0, 2]
    cam, size, X, Y = down_view(-1, 12, 0.5, 4.5, z_top=25.0)
    al = 1 - (1 - a_s) ** 2
    blue, white, red, green = (np.array([0, 0, al, al]), np.array([al, al, al, al]),
                               np.array([1.0, 0, 0, 1]), np.array([0, 0.5, 0, 0.5]))
    p_above = render([surface, glass, above], camera=cam, size=size, overlap=overlap)
    p_below = render([below, surface, glass], camera=cam, size=size, overlap=overlap)
    for col, x in enumerate(X):
        iso = red if 0 < x < 5 else green if 6 < x < 11 else np.zeros(4)
        slab_in = 0 < x < 11
        exp_above = over(blue, iso) if slab_in else iso
        exp_below = over(iso, white) if slab_in else iso
        np.testing.assert_allclose(p_above[:, col], np.broadcast_to(exp_above, (len(Y), 4)), atol=ATOL, err_msg=f"x={x}")
        np.testing.assert_allclose(p_below[:, col], np.broadcast_to(exp_below, (len(Y), 4)), atol=ATOL, err_msg=f"x={x}")


# --------------------------------------------------------------------------
# 9. Masks
# --------------------------------------------------------------------------


def mask_label_layer(visible=False, table=None):
    """Labels on a coarser grid: spacing (2, 2, 1), origin (2, 0, 0), 7 x 5 x 5 voxels, label
    (i + j) % 3 + 1 with a 0 at voxel (i, j) = (3, 2)."""
    i, j = np.meshgrid(np.arange(7), np.arange(5), indexing="xy")
    lab = ((i + j) % 3 + 1).astype(np.uint8)
    lab[2, 3] = 0
    arr = np.broadcast_to(lab, (5, 5, 7)).copy()
    kw = dict(labels=table) if table is not None else dict(**flat((1, 0, 1), 1.0))
    return Layer(Volume(arr, spacing=(2, 2, 1), origin=(2, 0, 0)), visible=visible, interpolation="nearest", **kw), lab


def nearest_label(lab: np.ndarray, x: float, y: float):
    """The label at (x, y) by the nearest voxel, or None outside the label grid (+ half a voxel)."""
    ix, iy = math.floor((x - 2) / 2 + 0.5), math.floor(y / 2 + 0.5)
    if 0 <= ix < lab.shape[1] and 0 <= iy < lab.shape[0]:
        return int(lab[iy, ix])
    return None


@pytest.mark.parametrize("how", ["hide", "show"])
@pytest.mark.parametrize("by", ["layer", "index"])
def test_a_mask_hides_exactly_its_label_region(how, by):
    a = 0.2
    seg, lab = mask_label_layer()
    ids = [1, 3] if how == "hide" else [2, 0]
    source = seg if by == "layer" else 0
    masked = Layer(slab((5, 13, 17)), mask=Mask(source, **{how: ids}), **flat((1, 1, 1), a))
    other = Layer(slab((5, 13, 4)), transform=translate(20, 0, 0), **flat((0, 1, 0), a))  # not masked
    cam, size, X, Y = down_view(-1, 25, -1, 13, z_top=5.0)
    p = render([seg, masked, other], camera=cam, size=size)
    seen = {True: 0, False: 0}
    for row, y in enumerate(Y):
        for col, x in enumerate(X):
            if not (0 < y < 12):
                assert np.all(p[row, col] == 0)
                continue
            if 20 < x < 23:
                assert p[row, col, 3] == pytest.approx(1 - (1 - a) ** 4, abs=ATOL)
                continue
            if not 0 < x < 16:
                assert np.all(p[row, col] == 0)
                continue
            label = nearest_label(lab, x, y)
            in_set = label is not None and label in ids
            hidden = in_set if how == "hide" else not in_set
            seen[hidden] += 1
            expected = 0.0 if hidden else 1 - (1 - a) ** 4
            assert p[row, col, 3] == pytest.approx(expected, abs=ATOL), (x, y, label)
            if not hidden:
                np.testing.assert_allclose(straight(p)[row, col], (1, 1, 1), atol=ATOL)  # the label layer is not drawn
    assert seen[True] > 20 and seen[False] > 20


def test_a_visible_label_layer_is_drawn_and_masks():
    a, op = 0.2, 0.3
    table = LabelTable({1: (1, 0, 0), 2: (0, 1, 0), 3: (0, 0, 1)}, opacity=op)
    seg, lab = mask_label_layer(visible=True, table=table)
    masked = Layer(slab((5, 13, 17)), mask=Mask(seg, hide=[2]), **flat((1, 1, 1), a))
    cam, size, X, Y = down_view(0, 16, 0, 12, z_top=5.0)
    p = render([masked, seg], camera=cam, size=size)
    for row, y in enumerate(Y):
        for col, x in enumerate(X):
            label = nearest_label(lab, x, y)
            drawn = 2 < x < 14 and 0 < y < 8 and label not in (None, 0)  # the label layer's own (point) bounds
            t = 1.0
            if drawn:
                t *= (1 - op) ** 4
            if label != 2:
                t *= (1 - a) ** 4
            assert p[row, col, 3] == pytest.approx(1 - t, abs=ATOL), (x, y, label)
            if drawn and label == 2:
                np.testing.assert_allclose(straight(p)[row, col], (0, 1, 0), atol=ATOL)


def test_mask_errors_name_the_layer():
    seg, _ = mask_label_layer()
    vol = slab((4, 4, 4))
    with pytest.raises(VoxrayError, match="exactly one of show"):
        Mask(seg, show=[1], hide=[2])
    with pytest.raises(VoxrayError, match="exactly one of show"):
        Mask(seg)
    with pytest.raises(VoxrayError, match="integer id"):
        Mask(seg, hide=[1.5])
    with pytest.raises(VoxrayError, match="at least one label"):
        Mask(seg, show=[])
    with pytest.raises(VoxrayError, match="Layer of the scene or its index"):
        Mask("seg", show=[1])
    with pytest.raises(VoxrayError, match=r"layer 0: its mask's source layer is not part of the scene"):
        voxray.render([Layer(vol, mask=Mask(seg, hide=[1]))], size=(8, 8))
    with pytest.raises(VoxrayError, match=r"layer 1: mask refers to layer 5 but the scene has 2 layers"):
        voxray.render([seg, Layer(vol, mask=Mask(5, hide=[1]))], size=(8, 8))
    with pytest.raises(VoxrayError, match=r"layer 1: a layer cannot mask itself"):
        voxray.render([seg, Layer(vol, mask=Mask(1, hide=[1]))], size=(8, 8))
    me = Layer(vol)
    me.mask = Mask(me, hide=[1])
    with pytest.raises(VoxrayError, match=r"layer 0: a layer cannot mask itself"):
        voxray.render([me], size=(8, 8))


# --------------------------------------------------------------------------
# 10. Shared volumes; errors of whole scenes
# --------------------------------------------------------------------------


def test_layers_share_the_volumes_voxels_and_render():
    arr = blob(16, seed=15)
    vol = Volume(arr)
    a = Layer(vol, cmap="viridis")
    b = Layer(vol, cmap="magma", transform=translate(20, 0, 0))
    c = Layer(vol.with_transform(translate(0, 20, 0)), cmap="gray")
    assert a.volume is vol and b.volume is vol
    for layer in (a, b, c):
        assert np.shares_memory(layer.volume.array, arr)
    assert np.shares_memory(a.volume.array, c.volume.array)
    cam = orbit(voxray.Scene([a, b, c]).bounds, azimuth=0, elevation=0)
    kw = dict(camera=cam, size=(48, 48))
    scene = render([a, b, c], **kw)
    alone = [render(layer, **kw) for layer in (a, b, c)]
    assert all((img[..., 3] > 0.2).sum() > 30 for img in alone)
    np.testing.assert_allclose(scene, sum(alone), atol=1e-6)
    # The voxels were not copied or changed by rendering.
    assert np.shares_memory(vol.array, arr) and np.array_equal(vol.array, blob(16, seed=15))


@pytest.mark.parametrize("first,second", [("composite", "mip"), ("iso", "average"), ("mip", "composite"),
                                          ("minip", "mip"), ("additive", "iso")])
def test_mixing_depth_and_projection_layers_is_an_error_naming_the_layer(first, second):
    vol = Volume(blob(8))
    kw = lambda blend: dict(blend=blend, iso=500.0) if blend == "iso" else dict(blend=blend)  # noqa: E731
    # Layer 1 is of layer 0's family (the same mode); layer 2 is not.
    layers = [Layer(vol, **kw(first)), Layer(vol, transform=translate(3, 0, 0), **kw(first)), Layer(vol, **kw(second))]
    with pytest.raises(VoxrayError) as err:
        voxray.render(layers, size=(8, 8))
    message = str(err.value)
    assert message.startswith("layers[2].blend:"), message
    assert f'"{second}" cannot be combined with layer 0\'s "{first}"' in message, message


def test_compatible_families_and_hidden_layers_render():
    vol = Volume(blob(8))
    # Composite and iso layers are one family; a hidden layer of another mode is not drawn.
    voxray.render([Layer(vol), Layer(vol, blend="iso", iso=500.0), Layer(vol, blend="mip", visible=False)], size=(8, 8))
    voxray.render([Layer(vol, blend="mip"), Layer(vol, blend="mip", transform=translate(9, 0, 0))], size=(8, 8))
    with pytest.raises(VoxrayError, match="all 2 layers are hidden"):
        voxray.render([Layer(vol, visible=False), Layer(vol, visible=False)], size=(8, 8))
    with pytest.raises(VoxrayError, match="at least one volume"):
        voxray.render([], size=(8, 8))
    with pytest.raises(VoxrayError, match="overlap='under'"):
        voxray.render([vol, vol], overlap="under", size=(8, 8))
