"""``world_from_index`` means one thing everywhere: the 4x4 from continuous voxel index to world.
An ImageData (a file's geometry) has no user matrix; a Volume's includes its world_from_volume."""

from __future__ import annotations

import numpy as np

import voxray
from voxray.io import ImageData, read_image, write_image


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
