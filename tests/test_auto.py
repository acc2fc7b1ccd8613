"""A useful picture with no options (python/voxray/auto.py and the anatomical default camera): the
automatic transfer function on the repository's data, and 3D Slicer's anterior view of a head."""

from __future__ import annotations

import numpy as np
import pytest
import SimpleITK as sitk

import voxray
from voxray.auto import auto_transfer, background_threshold

DATASETS = [
    "vtk-headsq-ct/quarter.nhdr",
    "vtk-headmr/HeadMRVolume.mhd",
    "vtk-ironprot/ironProt.vtk",
    "stroke-mri/T1.nii.gz",
    "ct-avm/CT_AVM.nii.gz",
]


@pytest.mark.parametrize("name", DATASETS)
def test_background_is_clear_and_the_object_is_not(shared_data, name):
    vol = voxray.read(shared_data / name)
    auto = auto_transfer(vol)
    a = vol.array
    lo, hi = vol.range
    assert lo <= auto.lo < auto.hi <= hi
    # The most common value (air, the zeros around a brain) is background: fully transparent.
    values, counts = np.unique(a[::2, ::2, ::2], return_counts=True)
    assert float(auto.opacity(values[np.argmax(counts)])) == 0.0
    # The object's typical value is visible, and the brightest voxels are fully opaque.
    foreground = a[a > auto.lo]
    assert foreground.size > 0.01 * a.size
    assert float(auto.opacity(np.median(foreground))) > 0.05
    assert float(auto.opacity(hi)) == 1.0
    # No options at all draws this same function: corners transparent, the object covers pixels.
    img = np.asarray(voxray.render(vol, size=(48, 48), background=None))
    same = np.asarray(voxray.render(vol, size=(48, 48), background=None, color=auto.color, opacity=auto.opacity))
    np.testing.assert_array_equal(img, same)
    assert img[0, 0, 3] == img[-1, -1, 3] == 0
    assert (img[..., 3] > 128).mean() > 0.05


def test_background_threshold_splits_two_populations():
    rng = np.random.default_rng(0)
    air = rng.normal(0, 10, 50_000)
    tissue = rng.normal(1000, 50, 20_000)
    t = background_threshold(np.concatenate([air, tissue]))
    assert 100 < t < 850


def test_an_explicit_colouring_keeps_the_ramp_over_the_data_range():
    a = np.zeros((8, 8, 8), np.float32)
    a[2:6, 2:6, 2:6] = 10.0
    vol = voxray.Volume(a)
    given = np.asarray(voxray.render(vol, cmap="gray", size=(16, 16)))
    ramp = np.asarray(voxray.render(vol, color=voxray.ColorTF.from_cmap("gray", (0, 10)),
                                    opacity=voxray.OpacityTF.ramp(0, 10), size=(16, 16)))
    np.testing.assert_array_equal(given, ramp)


def _headsq_in_patient_space(shared_data, tmp_path):
    """VTK's headsq written as NIfTI in its patient orientation: as VTK's Medical examples show it,
    the face is at -y and the top of the head at -z of its index grid, and the patient's left at -x."""
    head = voxray.read(shared_data / "vtk-headsq-ct" / "quarter.nhdr")  # ITK alone refuses its header
    img = sitk.GetImageFromArray(head.array)
    img.SetSpacing(head.spacing)
    img.SetDirection((-1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0))
    path = tmp_path / "headsq.nii.gz"
    sitk.WriteImage(img, str(path))
    return voxray.read(path)


def test_a_head_ct_is_seen_from_the_front_superior_up(shared_data, tmp_path):
    vol = _headsq_in_patient_space(shared_data, tmp_path)
    assert vol.anatomical
    assert not voxray.read(shared_data / "vtk-headsq-ct" / "quarter.nhdr").anatomical  # "3D-left-handed"
    size = 128
    img = voxray.render(vol, size=(size, size), parallel=True, background=None)
    cam = img.camera
    direction = np.subtract(cam.focal_point, cam.position)
    np.testing.assert_allclose(direction / np.linalg.norm(direction), (0, 1, 0), atol=1e-12)  # towards posterior
    np.testing.assert_allclose(cam.view_up, (0, 0, 1), atol=1e-12)  # superior up

    # World positions of the skin voxels, and their pixels in the parallel projection.
    k, j, i = np.nonzero(vol.array > auto_transfer(vol).lo)
    world = (vol.world_from_index @ np.stack([i, j, k, np.ones_like(i)]).astype(float))[:3].T
    up = np.asarray(cam.view_up)
    right = np.cross(direction / np.linalg.norm(direction), up)
    scale = size / 2 / cam.parallel_scale
    col = size / 2 + (world - cam.focal_point) @ right * scale
    row = size / 2 - (world - cam.focal_point) @ up * scale
    alpha = np.asarray(img)[..., 3]

    # The nose: the most anterior skin voxel of the face, in the middle of the image, drawn.
    nose = np.argmin(world[:, 1])
    r, c = int(row[nose]), int(col[nose])
    assert alpha[r, c] > 200
    assert size * 0.3 < c < size * 0.7
    # The top of the head is at the top of the image, the neck at the bottom.
    top, bottom = np.argmax(world[:, 2]), np.argmin(world[:, 2])
    assert row[top] < size * 0.3 and row[bottom] > size * 0.6
    # The patient's left (+x in LPS) is on the image's right, as when facing the patient.
    assert col[np.argmax(world[:, 0])] > size * 0.7
    # The silhouette is the head from the front: as wide as its left-right extent and as tall as
    # its superior-inferior one (a view from the top would be square).
    rows, cols = np.nonzero(alpha > 128)
    width, height = cols.max() - cols.min() + 1, rows.max() - rows.min() + 1
    extent_x, extent_y, extent_z = (np.ptp(world[:, a]) * scale for a in range(3))
    assert abs(width - extent_x) < 0.1 * extent_x and abs(height - extent_z) < 0.1 * extent_z
    assert abs(height - extent_y) > 0.2 * extent_y
