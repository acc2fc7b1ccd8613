"""The user's data as it is (python/voxray/_adopt.py): numpy straight into render, and the images of
SimpleITK, nibabel, xarray and VTK/PyVista with their own geometry. Each compares voxray's world
bounds with the source library's own placement of the voxels."""

from __future__ import annotations

import itertools

import nibabel as nib
import numpy as np
import pytest
import pyvista as pv
import SimpleITK as sitk
import xarray as xr

import voxray
from voxray.errors import VoxrayError

SMALL = dict(size=(24, 20))


def _bounds_of(points: np.ndarray) -> list:
    lo, hi = points.min(axis=0), points.max(axis=0)
    return [lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]]


def _corners(dims) -> np.ndarray:
    return np.array([[c[a] * (dims[a] - 1) for a in range(3)] for c in itertools.product((0, 1), repeat=3)], float)


def test_render_takes_a_numpy_array_with_spacing_one():
    arr = np.random.default_rng(0).random((6, 7, 8), dtype=np.float32)
    direct = np.asarray(voxray.render(arr, **SMALL))
    np.testing.assert_array_equal(direct, np.asarray(voxray.render(voxray.Volume(arr), **SMALL)))
    assert direct[..., :3].any()
    listed = np.asarray(voxray.render([arr, voxray.Volume(arr, origin=(20, 0, 0))], **SMALL))
    assert listed.shape == (20, 24, 4)
    with pytest.raises(VoxrayError, match="numpy array"):
        voxray.render("head.nii", **SMALL)


def test_an_unknown_object_is_refused_with_what_is_accepted():
    with pytest.raises(VoxrayError, match="SimpleITK, nibabel"):
        voxray.Volume(object())


def test_simpleitk_image_keeps_origin_spacing_and_direction(shared_data):
    path = shared_data / "stroke-mri" / "T1.nii.gz"
    img = sitk.ReadImage(str(path))
    vol = voxray.Volume(img)
    points = np.array([img.TransformContinuousIndexToPhysicalPoint(tuple(c)) for c in _corners(img.GetSize())])
    np.testing.assert_allclose(vol.bounds, _bounds_of(points), atol=1e-4)
    assert vol.origin != (0.0, 0.0, 0.0)
    np.testing.assert_allclose(vol.bounds, voxray.read(path).bounds)
    assert vol.anatomical and voxray.read(path).anatomical
    np.testing.assert_array_equal(vol.array, sitk.GetArrayViewFromImage(img))
    # ITK's buffer, shared (no copy), and an edit of the caller's image after does not reach it.
    view = sitk.GetArrayViewFromImage(img)
    assert vol.stored_array.__array_interface__["data"][0] == view.__array_interface__["data"][0]
    before = vol.array[0, 0, 0]
    img.SetPixel(0, 0, 0, int(before) + 1)
    assert vol.array[0, 0, 0] == before and img.GetPixel(0, 0, 0) == before + 1
    with pytest.raises(VoxrayError, match="brings its own spacing"):
        voxray.Volume(img, spacing=(1, 1, 1))


def test_an_oblique_simpleitk_image_is_placed_by_its_direction():
    img = sitk.GetImageFromArray(np.arange(60, dtype=np.int16).reshape(3, 4, 5))
    img.SetSpacing((0.5, 2.0, 3.0))
    img.SetOrigin((10.0, -4.0, 7.0))
    c, s = np.cos(0.3), np.sin(0.3)
    img.SetDirection((c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0))
    vol = voxray.Volume(img)
    points = np.array([img.TransformContinuousIndexToPhysicalPoint(tuple(p)) for p in _corners(img.GetSize())])
    np.testing.assert_allclose(vol.bounds, _bounds_of(points), atol=1e-9)
    assert not vol.anatomical  # made from an array: no patient orientation known


def test_nibabel_image_uses_its_affine_in_itk_world(shared_data):
    path = shared_data / "stroke-mri" / "T1.nii.gz"
    img = nib.load(path)
    vol = voxray.Volume(img)
    ras = nib.affines.apply_affine(img.affine, _corners(img.shape[:3]))
    lps = ras * [-1, -1, 1]
    np.testing.assert_allclose(vol.bounds, _bounds_of(lps), atol=1e-4)
    np.testing.assert_allclose(vol.bounds, voxray.read(path).bounds, atol=1e-4)
    # The voxel at nibabel index (i, j, k) is voxray's array[k, j, i], not transposed silently.
    data = np.asanyarray(img.dataobj)
    assert vol.array[3, 50, 60] == data[60, 50, 3]
    np.testing.assert_array_equal(vol.array, voxray.read(path).array)


def test_nibabel_scaled_image_keeps_stored_integers_and_exact_scaling(shared_data):
    img = nib.load(shared_data / "ct-avm" / "CT_AVM.nii.gz")
    vol = voxray.Volume(img)
    assert vol.stored_dtype == np.uint8
    assert vol.rescale == (float(img.dataobj.slope), float(img.dataobj.inter))
    np.testing.assert_allclose(vol.array, np.asarray(img.dataobj).T, rtol=1e-6)


def test_nibabel_dataobj_alone_is_refused(shared_data):
    img = nib.load(shared_data / "stroke-mri" / "T1.nii.gz")
    with pytest.raises(VoxrayError, match=r"no geometry.*\(x, y, z\)"):
        voxray.Volume(img.dataobj)


def test_xarray_coordinates_give_spacing_and_origin():
    z, y, x = np.arange(4) * 2.5 - 3, np.arange(5) * 0.5 + 1, np.arange(6) * 0.25
    da = xr.DataArray(np.random.default_rng(1).random((4, 5, 6)), dims=("z", "y", "x"), coords={"z": z, "y": y, "x": x})
    vol = voxray.Volume(da)
    assert vol.bounds == pytest.approx((x.min(), x.max(), y.min(), y.max(), z.min(), z.max()))
    assert vol.spacing == pytest.approx((0.25, 0.5, 2.5))
    # Dimensions in another order are put in z, y, x order by name; a decreasing coordinate flips its axis.
    swapped = xr.DataArray(np.asarray(da.values).transpose(2, 0, 1), dims=("x", "z", "y"),
                           coords={"x": x[::-1], "z": z, "y": y})
    flipped = voxray.Volume(swapped)
    assert flipped.bounds == pytest.approx(vol.bounds)
    np.testing.assert_array_equal(flipped.array, np.asarray(swapped.transpose("z", "y", "x").values))
    renamed = da.rename({"z": "slice", "y": "row", "x": "col"})
    with pytest.raises(VoxrayError, match="name them z, y, x"):
        voxray.Volume(renamed)
    assert voxray.Volume(renamed, dims=("slice", "row", "col")).bounds == pytest.approx(vol.bounds)
    uneven = da.assign_coords(x=x ** 2)
    with pytest.raises(VoxrayError, match="'x' is not evenly spaced"):
        voxray.Volume(uneven)


def test_pyvista_image_with_direction_and_named_array():
    grid = pv.ImageData(dimensions=(6, 5, 4), spacing=(0.5, 1.5, 2.0), origin=(3.0, -2.0, 1.0))
    c, s = np.cos(0.4), np.sin(0.4)
    grid.direction_matrix = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    grid.point_data["density"] = np.arange(grid.n_points, dtype=np.float32)
    grid.point_data["mask"] = (np.arange(grid.n_points) % 3 == 0)
    vol = voxray.Volume(grid, scalars="density")
    np.testing.assert_allclose(vol.bounds, grid.bounds, atol=1e-9)
    assert vol.array[1, 2, 3] == grid.point_data["density"][3 + 6 * (2 + 5 * 1)]
    with pytest.raises(VoxrayError, match="brings its own origin"):
        voxray.Volume(grid, scalars="density", origin=(0, 0, 0))
    with pytest.raises(VoxrayError, match="no point array named 'nope'"):
        voxray.Volume(grid, scalars="nope")


def test_bool_masks_and_int64_labels_fit_losslessly():
    from skimage.measure import label

    mask = np.zeros((8, 9, 10), bool)
    mask[2:5, 2:6, 1:4] = True
    mask[6:, 7:, 6:] = True
    vol = voxray.Volume(mask)
    assert vol.stored_dtype == np.uint8 and vol.range == (0.0, 1.0)
    assert np.shares_memory(vol.stored_array, mask)
    labelled = label(mask).astype(np.int64)  # scikit-image's intp labels (int32 in some versions)
    lab = voxray.Volume(labelled)
    assert lab.stored_dtype == np.int32
    np.testing.assert_array_equal(lab.array, labelled)
    img = np.asarray(voxray.render(lab, labels=voxray.LabelTable({1: (1, 0, 0), 2: (0, 1, 0)}), **SMALL))
    assert img[..., 0].any() and img[..., 1].any()
    with pytest.raises(VoxrayError, match=r"int64 values 0\.\.8589934592"):
        voxray.Volume(labelled * 2**33 // labelled.max())
