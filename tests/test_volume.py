"""The public Volume API (tests mirror python/voxray/volume.py): numpy, VTK and PyVista in and out,
transforms that share the voxels, and ``world_from_index`` meaning one thing everywhere: the 4x4
from continuous voxel index to world (an ImageData, a file's geometry, has no user matrix; a
Volume's includes its world_from_volume)."""

from __future__ import annotations

import numpy as np
import pytest

import voxray
from voxray.io import ImageData, read_image, write_image


def _oriented_volume():
    rng = np.random.default_rng(3)
    arr = rng.integers(0, 1000, size=(5, 6, 7)).astype(np.int16)
    direction = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    return voxray.Volume(arr, spacing=(0.5, 0.7, 2.0), origin=(10.0, -3.0, 4.0), direction=direction)


def test_world_from_index_is_origin_plus_direction_times_spacing():
    vol = _oriented_volume()
    ijk = np.array([2.0, 3.0, 1.0])
    expected = np.array(vol.origin) + vol.direction @ (np.array(vol.spacing) * ijk)
    np.testing.assert_allclose((vol.world_from_index @ np.append(ijk, 1.0))[:3], expected)
    # Bounds are the transformed corners (VTK's GetBounds with the direction applied).
    far = np.array(vol.dims) - 1
    corners = [np.array(vol.origin) + vol.direction @ (np.array(vol.spacing) * np.array(c) * far)
               for c in np.ndindex(2, 2, 2)]
    lo, hi = np.min(corners, axis=0), np.max(corners, axis=0)
    np.testing.assert_allclose(vol.bounds, [lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]])


def test_with_transform_shares_voxels_and_moves_the_bounds():
    vol = _oriented_volume()
    shift = np.eye(4)
    shift[:3, 3] = (100.0, 0.0, -50.0)
    moved = vol.with_transform(shift)
    assert np.shares_memory(moved.array, vol.array)
    np.testing.assert_allclose(np.array(moved.bounds), np.array(vol.bounds) + [100, 100, 0, 0, -50, -50])


def test_vtk_round_trip_keeps_values_and_geometry():
    pytest.importorskip("vtk")
    vol = _oriented_volume()
    back = voxray.Volume.from_vtk(vol.to_vtk())
    np.testing.assert_array_equal(back.array, vol.array)
    assert back.dtype == vol.dtype
    np.testing.assert_allclose(back.spacing, vol.spacing)
    np.testing.assert_allclose(back.origin, vol.origin)
    np.testing.assert_allclose(back.direction, vol.direction)


def test_pyvista_round_trip_renders_the_same_image():
    pytest.importorskip("pyvista")
    vol = _oriented_volume()
    grid = vol.to_pyvista()
    back = voxray.Volume.from_vtk(grid)
    kw = dict(cmap="viridis", size=(48, 40), azimuth=20, elevation=10)
    np.testing.assert_array_equal(np.asarray(voxray.render(back, **kw)), np.asarray(voxray.render(vol, **kw)))


def test_image_outputs():
    vol = _oriented_volume()
    img = voxray.render(vol, cmap="gray", size=(40, 30), background=None)
    rgba = np.asarray(img)
    assert rgba.shape == (30, 40, 4) and rgba.dtype == np.uint8
    png = img._repr_png_()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    import io

    from PIL import Image as PILImage

    with PILImage.open(io.BytesIO(png)) as decoded:  # the notebook shows exactly the image's pixels
        assert decoded.format == "PNG" and decoded.mode == "RGBA" and decoded.size == (40, 30)
        np.testing.assert_array_equal(np.asarray(decoded), rgba)
    assert rgba[..., 3].max() > 0 and rgba[..., 3].min() == 0  # covered and transparent pixels both
    f = img.to_float()
    assert f.dtype == np.float32 and f.shape == (30, 40, 4)
    # Straight alpha: where a pixel is covered, colour = premultiplied / alpha.
    cov = img.premultiplied[..., 3] > 0.05
    assert cov.any()
    np.testing.assert_allclose(f[cov][:, :3] * f[cov][:, 3:], img.premultiplied[cov][:, :3], atol=1e-5)




def geometry():
    c, s = np.cos(0.4), np.sin(0.4)
    direction = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, -1.0]])  # oblique and mirrored
    user = np.array([[1.0, 0, 0, 5], [0, 2.0, 0, -3], [0, 0, 1.0, 1], [0, 0, 0, 1]])
    return dict(spacing=(0.5, 1.5, 2.0), origin=(1.0, -2.0, 3.0), direction=direction), user


def test_imagedata_and_volume_share_the_meaning(tmp_path):
    geo, user = geometry()
    a = np.arange(4 * 3 * 2, dtype=np.int16).reshape(4, 3, 2)
    img = ImageData(a, **geo)
    expected = np.eye(4)
    expected[:3, :3] = geo["direction"] * np.array(geo["spacing"])
    expected[:3, 3] = geo["origin"]
    np.testing.assert_allclose(img.world_from_index, expected, atol=1e-15)
    np.testing.assert_array_equal(img.affine, img.world_from_index)

    plain = voxray.Volume(a, **geo)
    np.testing.assert_allclose(plain.world_from_index, img.world_from_index, atol=1e-12)
    moved = voxray.Volume(a, world_from_volume=user, **geo)
    np.testing.assert_allclose(moved.world_from_index, user @ img.world_from_index, atol=1e-12)

    # read from a file: the same matrix as the ImageData the reader returns
    write_image(tmp_path / "v.nrrd", a, **geo)
    read = read_image(tmp_path / "v.nrrd")
    np.testing.assert_allclose(read.world_from_index, img.world_from_index, atol=1e-12)
    np.testing.assert_allclose(voxray.read(tmp_path / "v.nrrd").world_from_index, img.world_from_index, atol=1e-12)


def test_points_through_the_matrix():
    geo, _ = geometry()
    img = ImageData(np.zeros((4, 3, 2), np.uint8), **geo)
    ijk = np.array([[0, 0, 0], [1, 2, 3], [0.5, 0.25, 1.5]])
    world = img.to_world(ijk)
    np.testing.assert_allclose(world, (img.world_from_index @ np.c_[ijk, np.ones(3)].T).T[:, :3], atol=1e-12)
    np.testing.assert_allclose(world[1], np.array(geo["origin"]) + geo["direction"] @ (np.array(geo["spacing"]) * [1, 2, 3]))
    np.testing.assert_allclose(img.to_index(world), ijk, atol=1e-12)
