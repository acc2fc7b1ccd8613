"""Tests of voxray.io: image reading (real data), DICOM, errors, colour files, VTK/pyvista."""

from __future__ import annotations

import gzip
import pickle
import shutil
import zlib
from pathlib import Path

import numpy as np
import pytest
import SimpleITK as sitk

from voxray.colortables import ColorTableEntry
from voxray.errors import ColorFileError, ImageReadError, VoxrayError
from voxray.io import (
    ImageData,
    from_vtk_image,
    read_colorfile,
    read_image,
    to_pyvista,
    to_vtk_image,
    write_image,
)


def sitk_direction(img: sitk.Image) -> np.ndarray:
    return np.asarray(img.GetDirection(), dtype=np.float64).reshape(3, 3)


def assert_short_error(exc: BaseException, path: Path) -> None:
    """First line names the file and says what is wrong; no 30-line ITK dump."""
    text = str(exc)
    first = text.splitlines()[0]
    assert str(path) in first
    assert len(first) < 250, first
    assert len(text.splitlines()) <= 10, text
    assert "Exception thrown in SimpleITK" not in text
    assert ".cxx" not in text


# --------------------------------------------------------------------------
# Real data (values from each folder's README)
# --------------------------------------------------------------------------


def test_headmr_metaimage(shared_data):
    img = read_image(shared_data / "vtk-headmr" / "HeadMRVolume.mhd")
    assert img.dims == (48, 62, 42)
    assert img.array.shape == (42, 62, 48)
    assert img.spacing == (4.0, 4.0, 4.0)
    assert img.origin == (0.0, 0.0, 0.0)  # header has no Offset: default
    np.testing.assert_array_equal(img.direction, np.eye(3))
    assert img.dtype == np.uint8
    # A detached raw MetaImage is memory-mapped (read-only), not copied out of ITK.
    assert img.array.flags.c_contiguous and not img.array.flags.owndata and not img.array.flags.writeable
    assert isinstance(img.array.base, np.memmap)
    assert (img.array.min(), img.array.max()) == (0, 255)
    assert np.unique(img.array).size == 255
    assert img.path == str(shared_data / "vtk-headmr" / "HeadMRVolume.mhd")


def test_headsq_nrrd_detached_slices(shared_data):
    folder = shared_data / "vtk-headsq-ct"
    img = read_image(folder / "quarter.nhdr")
    assert img.dims == (64, 64, 93)
    assert img.spacing == pytest.approx((3.2, 3.2, 1.5))
    assert img.dtype == np.int16
    assert img.origin == (0.0, 0.0, 0.0)
    np.testing.assert_array_equal(img.direction, np.eye(3))
    # The same voxels read directly from the 93 headerless little-endian slices.
    raw = np.stack(
        [np.fromfile(folder / f"quarter.{k}", dtype="<i2").reshape(64, 64) for k in range(1, 94)]
    )
    np.testing.assert_array_equal(img.array, raw)
    assert (img.array.min(), img.array.max()) == (0, 3926)
    assert np.unique(img.array).size == 2987


def test_frog_labels_mhd_zraw(shared_data):
    img = read_image(shared_data / "vtk-frogtissue-labels" / "frogtissue.mhd")
    assert img.dims == (500, 470, 136)
    assert img.spacing == (1.0, 1.0, 1.5)
    assert img.dtype == np.uint8
    # The header declares CompressedDataSize 260020 but the .zraw holds a 262087-byte zlib stream;
    # ITK alone would leave the last slices undefined. The whole stream is the truth.
    zraw = (shared_data / "vtk-frogtissue-labels" / "frogtissue.zraw").read_bytes()
    truth = np.frombuffer(zlib.decompress(zraw), np.uint8).reshape(136, 470, 500)
    np.testing.assert_array_equal(img.array, truth)
    values, counts = np.unique(img.array, return_counts=True)
    assert values.size == 26
    assert (values.min(), values.max()) == (0, 29)
    assert counts[0] == 30_803_043
    assert set(range(16)) <= set(values.tolist())
    assert {16, 17, 20, 21, 23, 24, 25, 26, 27, 29} <= set(values.tolist())


def test_ironprot_legacy_vtk(shared_data):
    img = read_image(shared_data / "vtk-ironprot" / "ironProt.vtk")
    assert img.dims == (68, 68, 68)
    assert img.spacing == (1.0, 1.0, 1.0)
    assert img.origin == (0.0, 0.0, 0.0)
    assert img.dtype == np.uint8


def test_d99_float32_labels(shared_data):
    img = read_image(shared_data / "d99-macaque-atlas" / "D99_atlas_v2.0_right.nii.gz")
    assert img.dims == (275, 347, 245)
    assert img.spacing == pytest.approx((0.25, 0.25, 0.25))
    assert img.dtype == np.float32
    values = np.unique(img.array)
    assert values.size == 366
    assert (values.min(), values.max()) == (0.0, 522.0)
    np.testing.assert_array_equal(values, np.round(values))  # integer label ids


def test_ct_avm_scl_slope_gives_float32(shared_data):
    path = shared_data / "ct-avm" / "CT_AVM.nii.gz"
    img = read_image(path)
    assert img.dims == (256, 242, 154)
    assert img.spacing == pytest.approx((0.71994, 0.72091, 1.0), abs=1e-5)
    # Stored uint8 with scl_slope 2.208627: SimpleITK applies it and gives float32.
    assert sitk.ReadImage(str(path)).GetPixelID() == sitk.sitkFloat32
    assert img.dtype == np.float32
    assert img.array.min() == 0.0
    assert img.array.max() == pytest.approx(563.2, abs=0.01)
    stored = img.array / np.float32(2.208627)
    np.testing.assert_allclose(stored, np.round(stored), atol=1e-3)
    assert np.unique(img.array).size == 256


def test_stroke_mri_uint8(shared_data):
    img = read_image(shared_data / "stroke-mri" / "T1.nii.gz")
    assert img.dims == (124, 160, 140)
    assert img.spacing == pytest.approx((1.0, 1.0, 1.0))
    assert img.dtype == np.uint8
    assert (img.array.min(), img.array.max()) == (0, 252)


@pytest.mark.parametrize(
    "relpath",
    ["stroke-mri/T1.nii.gz", "ct-avm/CT_AVM.nii.gz", "d99-macaque-atlas/D99_atlas_v2.0_right.nii.gz"],
)
def test_nifti_direction_and_world_coordinates(shared_data, relpath):
    path = shared_data / relpath
    ref = sitk.ReadImage(str(path))
    img = read_image(path)
    np.testing.assert_array_equal(img.direction, sitk_direction(ref))
    assert img.origin == ref.GetOrigin()
    assert img.spacing == ref.GetSpacing()
    # NIfTI RAS is flipped to ITK's LPS: x and y axes point the other way.
    assert img.direction[0, 0] < 0 and img.direction[1, 1] < 0 and img.direction[2, 2] > 0
    nx, ny, nz = img.dims
    for ijk in [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (nx - 1, ny - 1, nz - 1), (17, 42, 63)]:
        expected = ref.TransformIndexToPhysicalPoint(ijk)
        np.testing.assert_allclose(img.to_world(ijk), expected, atol=1e-9)
        np.testing.assert_allclose(img.to_index(expected), ijk, atol=1e-9)
    ijks = np.array([(3, 5, 7), (10.5, 2.25, 1.0)])
    expected = [ref.TransformContinuousIndexToPhysicalPoint(tuple(p)) for p in ijks]
    np.testing.assert_allclose(img.to_world(ijks), expected, atol=1e-9)
    m = img.affine
    np.testing.assert_allclose(m[:3, :3] @ ijks[0] + m[:3, 3], expected[0], atol=1e-9)


def test_stroke_mri_oblique_direction(shared_data):
    img = read_image(shared_data / "stroke-mri" / "T1.nii.gz")
    d = img.direction
    assert abs(d[0, 1]) > 0.01 and abs(d[1, 2]) > 0.1  # oblique, not just flips
    np.testing.assert_allclose(d.T @ d, np.eye(3), atol=1e-6)


# --------------------------------------------------------------------------
# DICOM series
# --------------------------------------------------------------------------


def write_dicom_series(folder: Path, volume: np.ndarray, spacing, origin, series: str) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    img = sitk.GetImageFromArray(volume)
    img.SetSpacing(spacing)
    img.SetOrigin(origin)
    writer = sitk.ImageFileWriter()
    writer.KeepOriginalImageUIDOn()
    series_uid = f"1.2.826.0.1.3680043.2.1125.{series}"
    for k in range(volume.shape[0]):
        s = img[:, :, k]
        s.SetMetaData("0008|0060", "CT")
        s.SetMetaData("0020|000d", "1.2.826.0.1.3680043.2.1125.1")
        s.SetMetaData("0020|000e", series_uid)
        s.SetMetaData("0008|0018", f"{series_uid}.{k + 1}")
        s.SetMetaData("0020|0037", "1\\0\\0\\0\\1\\0")
        s.SetMetaData("0020|0032", "\\".join(str(v) for v in img.TransformIndexToPhysicalPoint((0, 0, k))))
        s.SetMetaData("0020|0013", str(k + 1))
        s.SetMetaData("0018|0050", str(spacing[2]))
        writer.SetFileName(str(folder / f"s{series}_{k:03d}.dcm"))
        writer.Execute(s)


def test_dicom_series_folder(tmp_path):
    volume = ((np.arange(6 * 7 * 8) * 37) % 2000 - 1000).astype(np.int16).reshape(6, 7, 8)
    folder = tmp_path / "dicom"
    write_dicom_series(folder, volume, (0.7, 0.8, 2.5), (10.0, -20.0, 30.0), series="2")
    write_dicom_series(folder, volume[:3].copy(), (0.7, 0.8, 2.5), (10.0, -20.0, 30.0), series="3")
    (folder / "notes.txt").write_text("not dicom")
    img = read_image(folder)  # largest series: 6 slices
    assert img.dims == (8, 7, 6)
    assert img.spacing == pytest.approx((0.7, 0.8, 2.5))
    assert img.origin == pytest.approx((10.0, -20.0, 30.0))
    np.testing.assert_allclose(img.direction, np.eye(3))
    assert img.dtype == np.int16
    np.testing.assert_array_equal(img.array, volume)
    assert img.path == str(folder)


def test_folder_without_dicom(tmp_path):
    (tmp_path / "a.txt").write_text("hello")
    with pytest.raises(ImageReadError, match="no DICOM series in folder") as info:
        read_image(tmp_path)
    assert info.value.path == str(tmp_path)
    assert_short_error(info.value, tmp_path)


# --------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------


def test_missing_file(tmp_path):
    path = tmp_path / "nope.mha"
    with pytest.raises(FileNotFoundError) as info:
        read_image(path)
    assert info.value.filename == str(path)
    assert str(path) in str(info.value)


def test_truncated_raw_metaimage(shared_data, tmp_path):
    src = shared_data / "vtk-headmr"
    shutil.copy(src / "HeadMRVolume.mhd", tmp_path / "HeadMRVolume.mhd")
    (tmp_path / "HeadMRVolume.raw").write_bytes((src / "HeadMRVolume.raw").read_bytes()[:50_000])
    path = tmp_path / "HeadMRVolume.mhd"
    with pytest.raises(ImageReadError) as info:
        read_image(path)
    assert_short_error(info.value, path)
    first = str(info.value).splitlines()[0]
    assert "voxel data" in first and "truncated" in first and "124992 bytes" in first
    assert info.value.path == str(path)


def test_missing_raw_metaimage(shared_data, tmp_path):
    shutil.copy(shared_data / "vtk-headmr" / "HeadMRVolume.mhd", tmp_path / "h.mhd")
    with pytest.raises(ImageReadError, match="data file missing") as info:
        read_image(tmp_path / "h.mhd")
    assert_short_error(info.value, tmp_path / "h.mhd")


def test_text_file_named_nii_gz(tmp_path):
    path = tmp_path / "fake.nii.gz"
    path.write_text("this is not an image\n")
    with pytest.raises(ImageReadError, match="not a valid NIfTI file") as info:
        read_image(path)
    assert_short_error(info.value, path)


def test_unknown_extension(tmp_path):
    path = tmp_path / "volume.xyz"
    path.write_bytes(b"\x00" * 100)
    with pytest.raises(ImageReadError, match="unknown or unsupported image format") as info:
        read_image(path)
    assert_short_error(info.value, path)


@pytest.mark.parametrize("name", ["t.nii", "t.nii.gz", "t.vtk", "t.nrrd", "t.mha"])
def test_truncated_files(tmp_path, name):
    """ITK reads truncated NIfTI/VTK without complaint; voxray must not."""
    volume = (np.arange(40 * 50 * 60) % 251).astype(np.uint8).reshape(40, 50, 60)
    full = tmp_path / name
    write_image(full, volume, compress=name.endswith(".nrrd"))
    np.testing.assert_array_equal(read_image(full).array, volume)
    data = full.read_bytes()
    cut = tmp_path / ("cut_" + name)
    cut.write_bytes(data[: len(data) * 2 // 3])
    with pytest.raises(ImageReadError, match="truncated") as info:
        read_image(cut)
    assert_short_error(info.value, cut)


def test_nii_gz_fast_and_slow_size_check(tmp_path):
    volume = np.arange(3 * 4 * 5, dtype=np.int16).reshape(3, 4, 5)
    path = tmp_path / "v.nii.gz"
    write_image(path, volume)
    # Re-compress as two gzip members: the trailer no longer gives the total size.
    raw = gzip.decompress(path.read_bytes())
    path.write_bytes(gzip.compress(raw[:100]) + gzip.compress(raw[100:]))
    np.testing.assert_array_equal(read_image(path).array, volume)


def test_complex_image(tmp_path):
    path = tmp_path / "complex.nrrd"
    sitk.WriteImage(sitk.GetImageFromArray(np.zeros((3, 4, 5), np.complex64)), str(path))
    with pytest.raises(ImageReadError, match="complex") as info:
        read_image(path)
    assert_short_error(info.value, path)
    assert "complex of 32-bit float" in str(info.value)


def test_vector_image(tmp_path):
    path = tmp_path / "rgb.mha"
    sitk.WriteImage(sitk.GetImageFromArray(np.zeros((3, 4, 5, 3), np.uint8), isVector=True), str(path))
    with pytest.raises(ImageReadError) as info:
        read_image(path)
    assert "has 3 components per voxel" in str(info.value)
    assert "voxray renders scalar volumes" in str(info.value)
    assert_short_error(info.value, path)


def test_2d_image(tmp_path):
    path = tmp_path / "slice.mha"
    sitk.WriteImage(sitk.GetImageFromArray(np.zeros((4, 5), np.uint8)), str(path))
    with pytest.raises(ImageReadError, match=r"2-D image \(5 x 4\).*3-D volume") as info:
        read_image(path)
    assert_short_error(info.value, path)


def test_4d_images(tmp_path):
    vol = np.arange(3 * 4 * 5, dtype=np.float32).reshape(3, 4, 5)
    one = sitk.JoinSeries([sitk.GetImageFromArray(vol)])
    one.SetSpacing((0.5, 0.6, 0.7, 1.0))
    sitk.WriteImage(one, str(tmp_path / "one.mha"))
    img = read_image(tmp_path / "one.mha")
    np.testing.assert_array_equal(img.array, vol)
    assert img.spacing == pytest.approx((0.5, 0.6, 0.7))

    two = sitk.JoinSeries([sitk.GetImageFromArray(vol), sitk.GetImageFromArray(vol)])
    sitk.WriteImage(two, str(tmp_path / "two.mha"))
    with pytest.raises(ImageReadError, match="4-D image"):
        read_image(tmp_path / "two.mha")


def test_int64_narrowing(tmp_path):
    small = np.arange(60, dtype=np.int64).reshape(3, 4, 5) - 30
    sitk.WriteImage(sitk.GetImageFromArray(small), str(tmp_path / "i64.mha"))
    img = read_image(tmp_path / "i64.mha")
    assert img.dtype == np.int32
    np.testing.assert_array_equal(img.array, small)

    big_unsigned = small - small.min() + 3_000_000_000  # > int32 max, fits uint32
    sitk.WriteImage(sitk.GetImageFromArray(big_unsigned), str(tmp_path / "u.mha"))
    img = read_image(tmp_path / "u.mha")
    assert img.dtype == np.uint32
    np.testing.assert_array_equal(img.array, big_unsigned)

    u64 = np.arange(60, dtype=np.uint64).reshape(3, 4, 5)
    sitk.WriteImage(sitk.GetImageFromArray(u64), str(tmp_path / "u64.nrrd"))
    assert read_image(tmp_path / "u64.nrrd").dtype == np.uint32

    huge = small * 10**12
    sitk.WriteImage(sitk.GetImageFromArray(huge), str(tmp_path / "huge.mha"))
    with pytest.raises(ImageReadError, match="64-bit integer") as info:
        read_image(tmp_path / "huge.mha")
    assert_short_error(info.value, tmp_path / "huge.mha")


def test_nrrd_spacings_with_space_attached_and_list(tmp_path):
    """The headsq header quirk (spacings + space), also with attached and LIST data."""
    vol = np.arange(24, dtype="<i2").reshape(2, 3, 4)
    header = (
        "NRRD0004\ntype: short\ndimension: 3\nspace: 3D-left-handed\nsizes: 4 3 2\n"
        "spacings: 0.5 0.6 0.7\nendian: little\nencoding: {}\n"
    )
    (tmp_path / "att.nrrd").write_bytes(header.format("raw").encode() + b"\n" + vol.tobytes())
    (tmp_path / "gz.nrrd").write_bytes(
        header.format("gzip").encode() + b"\n" + gzip.compress(vol.tobytes())
    )
    (tmp_path / "sub").mkdir()
    for k in range(2):
        (tmp_path / "sub" / f"s{k}.raw").write_bytes(vol[k].tobytes())
    (tmp_path / "list.nhdr").write_text(
        header.format("raw") + "data file: LIST 2\nsub/s0.raw\nsub/s1.raw\n"
    )
    for name in ["att.nrrd", "gz.nrrd", "list.nhdr"]:
        img = read_image(tmp_path / name)
        np.testing.assert_array_equal(img.array, vol)
        assert img.spacing == pytest.approx((0.5, 0.6, 0.7))
        assert img.path == str(tmp_path / name)


def test_error_pickles():
    err = pickle.loads(pickle.dumps(ImageReadError("a.mha", "broken", "detail")))
    assert (err.path, err.reason, err.detail) == ("a.mha", "broken", "detail")
    err2 = pickle.loads(pickle.dumps(ColorFileError("c.txt", 4, "bad")))
    assert (err2.path, err2.line, str(err2)) == ("c.txt", 4, "c.txt, line 4: bad")
    assert issubclass(ImageReadError, ValueError) and issubclass(ColorFileError, VoxrayError)


# --------------------------------------------------------------------------
# ImageData and write_image
# --------------------------------------------------------------------------


def test_write_read_roundtrip_with_direction(tmp_path):
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    vol = np.random.default_rng(1).normal(size=(5, 6, 7)).astype(np.float32)
    for name in ["r.mha", "r.nrrd", "r.nii.gz"]:
        write_image(tmp_path / name, vol, spacing=(0.5, 1.5, 2.0), origin=(1, 2, 3), direction=rot)
        img = read_image(tmp_path / name)
        np.testing.assert_array_equal(img.array, vol)
        assert img.spacing == pytest.approx((0.5, 1.5, 2.0))
        assert img.origin == pytest.approx((1, 2, 3))
        np.testing.assert_allclose(img.direction, rot, atol=1e-6)
        ref = sitk.ReadImage(str(tmp_path / name))
        np.testing.assert_allclose(
            img.to_world((1, 2, 3)), ref.TransformIndexToPhysicalPoint((1, 2, 3)), atol=1e-6
        )
    # ImageData in, geometry carried.
    write_image(tmp_path / "again.mha", img)
    assert read_image(tmp_path / "again.mha").spacing == pytest.approx((0.5, 1.5, 2.0))


def test_write_image_missing_folder(tmp_path):
    with pytest.raises(FileNotFoundError):
        write_image(tmp_path / "no" / "x.mha", np.zeros((2, 2, 2), np.uint8))


def test_imagedata_validation():
    with pytest.raises(VoxrayError, match="3-D array"):
        ImageData(np.zeros((2, 2), np.uint8))
    with pytest.raises(VoxrayError, match="unsupported voxel type int64"):
        ImageData(np.zeros((2, 2, 2), np.int64))
    with pytest.raises(VoxrayError, match="zero-sized"):
        ImageData(np.zeros((0, 2, 2), np.uint8))
    with pytest.raises(VoxrayError, match="positive"):
        ImageData(np.zeros((2, 2, 2), np.uint8), spacing=(1, 0, 1))
    with pytest.raises(VoxrayError, match="singular"):
        ImageData(np.zeros((2, 2, 2), np.uint8), direction=np.zeros((3, 3)))
    a = np.zeros((2, 3, 4), np.int16)
    assert ImageData(a).array is a  # C-contiguous: no copy
    f = np.asfortranarray(a)
    assert ImageData(f).array.flags.c_contiguous
    img = ImageData(a, path=Path("x.mha"))
    assert img.path == "x.mha" and img.direction.dtype == np.float64
    with pytest.raises(AttributeError):
        img.spacing = (2, 2, 2)  # frozen


# --------------------------------------------------------------------------
# Colour files
# --------------------------------------------------------------------------


def entry(index, name, rgb255, alpha):
    """The ColorTableEntry of a colour-file line (colours given 0-255, as the file has them)."""
    return ColorTableEntry(index, name, tuple(c / 255.0 for c in rgb255), alpha)


def test_frog_colorfile(shared_data):
    labels = read_colorfile(shared_data / "vtk-frogtissue-labels" / "colorfile.txt")
    assert len(labels) == 16
    assert [e.index for e in labels] == list(range(16))
    assert labels[0] == entry(0, "background", (0, 0, 0), None)
    assert labels[1] == entry(1, "blood", (250, 128, 114), None)
    assert labels[7].name == "ileum" and labels[7].rgb255 == (135, 38, 87)
    assert labels[15] == entry(15, "stomach", (221, 160, 221), None)
    assert labels[1].rgb == pytest.approx((250 / 255, 128 / 255, 114 / 255)) and labels[1].alpha is None
    assert [e.line for e in labels[:3]] == [1, 2, 3]


def test_frog_csv_with_header(shared_data):
    folder = shared_data / "vtk-frogtissue-labels"
    csv_labels = read_colorfile(folder / "frogtissue_labels.csv")
    assert csv_labels == read_colorfile(folder / "colorfile.txt")
    assert csv_labels[13] == entry(13, "skeleton", (245, 222, 179), None)


def test_colorfile_features(tmp_path):
    path = tmp_path / "lut.txt"
    path.write_text(
        "# a comment\n"
        "\n"
        "  0 , background , 0, 0, 0, 0\n"
        '1,"left, lung",255,0,0,255\n'
        "   # indented comment\n"
        "7,bone,10,20,30,128\n"
    )
    labels = read_colorfile(path)
    assert [e.index for e in labels] == [0, 1, 7]
    assert labels[0] == entry(0, "background", (0, 0, 0), 0.0)
    assert labels[1].name == "left, lung" and labels[1].alpha == 1.0
    assert labels[2].alpha == pytest.approx(128 / 255)


def test_colorfile_header_with_extra_and_alpha_columns(tmp_path):
    path = tmp_path / "labels.csv"
    path.write_text("Name,ID,Group,Red,Green,Blue,Alpha\nliver,3,organ,200,100,50,255\nfat,4,x,1,2,3,0\n")
    assert read_colorfile(path) == [
        entry(3, "liver", (200, 100, 50), 1.0),
        entry(4, "fat", (1, 2, 3), 0.0),
    ]
    # "label" is the name when another column is the index.
    path.write_text("index,label,r,g,b\n5,kidney,1,2,3\n")
    assert read_colorfile(path) == [entry(5, "kidney", (1, 2, 3), None)]


@pytest.mark.parametrize("delimiter", [";", "\t", "   "])
def test_colorfile_other_delimiters(tmp_path, delimiter):
    path = tmp_path / "lut.txt"
    rows = [["0", "background", "0", "0", "0"], ["2", "brain", "245", "245", "220"]]
    path.write_text("".join(delimiter.join(r) + "\n" for r in rows))
    assert read_colorfile(path) == [
        entry(0, "background", (0, 0, 0), None),
        entry(2, "brain", (245, 245, 220), None),
    ]


@pytest.mark.parametrize(
    "text, line, fragment",
    [
        ("0,bg,0,0,0\n1,blood,250,128\n", 2, "expected 5 fields"),
        ("0,bg,0,0,0\n\n# c\n1,blood,250,128,114,255,9\n", 4, "got 7"),
        ("0,bg,0,0,0\n1.5,blood,250,128,114\n", 2, "index '1.5' is not an integer"),
        ("0,bg,0,0,0\nx,blood,250,128,114\n", 2, "index 'x' is not an integer"),
        ("-1,bg,0,0,0\n", 1, "index -1 is negative"),
        ("0,bg,0,0,0\n1,blood,256,128,114\n", 2, "R value '256' is not an integer in 0..255"),
        ("0,bg,0,0,0\n1,blood,250,-1,114\n", 2, "G value '-1'"),
        ("0,bg,0,0,0\n1,blood,250,128,0.5\n", 2, "B value '0.5'"),
        ("0,bg,0,0,0,300\n", 1, "A value '300'"),
        ("0,bg,0,0,0\n3,a,1,1,1\n\n3,b,2,2,2\n", 4, "duplicate index 3 (already defined on line 2)"),
        ("label,name,color\n0,bg,black\n", 1, "no R/G/B column"),
        ("id,name,r,g,b\n0,bg,0,0,0\n1,blood,1,2\n", 3, "as in the header on line 1"),
    ],
)
def test_colorfile_errors(tmp_path, text, line, fragment):
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(ColorFileError) as info:
        read_colorfile(path)
    err = info.value
    assert err.line == line
    assert err.path == str(path)
    assert f"{path}, line {line}: " in str(err)
    assert fragment in str(err)


@pytest.mark.parametrize("text", ["", "\n\n", "# only a comment\n", "index,name,R,G,B\n"])
def test_colorfile_without_entries(tmp_path, text):
    path = tmp_path / "empty.txt"
    path.write_text(text)
    with pytest.raises(ColorFileError, match="no label entries") as info:
        read_colorfile(path)
    assert info.value.line is None
    assert str(path) in str(info.value)


def test_colorfile_missing_and_binary(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_colorfile(tmp_path / "missing.txt")
    path = tmp_path / "binary.txt"
    path.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(ColorFileError, match="not a UTF-8 text file"):
        read_colorfile(path)


def test_d99_label_table_has_no_colours(shared_data):
    path = shared_data / "d99-macaque-atlas" / "D99_v2.0_labels_semicolon.txt"
    with pytest.raises(ColorFileError, match="R value 'putamen'") as info:
        read_colorfile(path)
    assert info.value.line == 1


# --------------------------------------------------------------------------
# VTK / pyvista
# --------------------------------------------------------------------------


def test_vtk_roundtrip_shares_memory(shared_data):
    pytest.importorskip("vtk")
    img = read_image(shared_data / "stroke-mri" / "T1.nii.gz")
    vimg = to_vtk_image(img)
    assert vimg.GetDimensions() == img.dims
    assert vimg.GetSpacing() == pytest.approx(img.spacing)
    assert vimg.GetOrigin() == pytest.approx(img.origin)
    m = vimg.GetDirectionMatrix()
    np.testing.assert_allclose([[m.GetElement(r, c) for c in range(3)] for r in range(3)], img.direction)
    # VTK's own index->world agrees with ours (point id = i + nx*(j + ny*k)).
    nx, ny, _ = img.dims
    for i, j, k in [(0, 0, 0), (5, 7, 9), (123, 159, 139)]:
        np.testing.assert_allclose(vimg.GetPoint(i + nx * (j + ny * k)), img.to_world((i, j, k)))
    back = from_vtk_image(vimg)
    assert np.shares_memory(back.array, img.array)
    np.testing.assert_array_equal(back.array, img.array)
    assert back.spacing == img.spacing and back.origin == img.origin
    np.testing.assert_array_equal(back.direction, img.direction)
    assert back.dtype == np.uint8 and back.path is None


@pytest.mark.parametrize("dtype", ["uint8", "int8", "uint16", "int16", "uint32", "int32", "float32", "float64"])
def test_vtk_roundtrip_dtypes(dtype):
    pytest.importorskip("vtk")
    a = (np.arange(2 * 3 * 4) % 100).astype(dtype).reshape(2, 3, 4)
    back = from_vtk_image(to_vtk_image(ImageData(a)))
    assert back.dtype == np.dtype(dtype)
    np.testing.assert_array_equal(back.array, a)
    assert np.shares_memory(back.array, a)


def test_from_vtk_extent_and_negative_spacing():
    vtk = pytest.importorskip("vtk")
    from vtkmodules.util.numpy_support import numpy_to_vtk

    v = vtk.vtkImageData()
    v.SetExtent(2, 5, 0, 2, 1, 2)  # does not start at 0
    v.SetSpacing(1.0, -2.0, 3.0)
    v.SetOrigin(1.0, 2.0, 3.0)
    v.SetDirectionMatrix(0, -1, 0, 1, 0, 0, 0, 0, 1)
    arr = numpy_to_vtk(np.arange(24, dtype=np.float32))
    arr.SetName("density")
    v.GetPointData().SetScalars(arr)
    img = from_vtk_image(v)
    assert img.spacing == (1.0, 2.0, 3.0)
    for pid in [0, 1, 5, 13, 23]:
        k, j, i = np.unravel_index(pid, img.array.shape)
        np.testing.assert_allclose(img.to_world((i, j, k)), v.GetPoint(pid))
        assert img.array[k, j, i] == pid


def test_pyvista_roundtrip(shared_data):
    pv = pytest.importorskip("pyvista")
    img = read_image(shared_data / "ct-avm" / "CT_AVM.nii.gz")
    grid = to_pyvista(img)
    assert isinstance(grid, pv.ImageData)
    assert grid.dimensions == img.dims
    assert grid.active_scalars_name == "scalars"
    assert np.shares_memory(grid.point_data["scalars"], img.array)
    np.testing.assert_allclose(grid.direction_matrix, img.direction)
    back = from_vtk_image(grid)
    assert np.shares_memory(back.array, img.array)
    assert back.spacing == img.spacing and back.origin == img.origin
    np.testing.assert_array_equal(back.direction, img.direction)


def test_from_pyvista_user_grid():
    pv = pytest.importorskip("pyvista")
    grid = pv.ImageData(dimensions=(4, 3, 2), spacing=(0.5, 1.0, 2.0), origin=(1.0, 2.0, 3.0))
    grid.point_data["density"] = np.arange(24, dtype=np.float32)
    img = from_vtk_image(grid)
    assert img.array.shape == (2, 3, 4)
    assert np.shares_memory(img.array, grid.point_data["density"])
    np.testing.assert_allclose(img.to_world((3, 2, 1)), grid.points[23])
    # pyvista stores Python ints as int64: copied exactly to int32.
    grid.point_data["ids"] = np.arange(24)
    ids = from_vtk_image(grid, scalars="ids")
    assert ids.dtype == np.int32
    np.testing.assert_array_equal(ids.array.ravel(), np.arange(24))


def test_from_vtk_errors():
    pv = pytest.importorskip("pyvista")
    with pytest.raises(TypeError):
        from_vtk_image(np.zeros((2, 2, 2)))
    with pytest.raises(VoxrayError, match="no point scalars$"):
        from_vtk_image(pv.ImageData(dimensions=(4, 3, 2)))
    cells = pv.ImageData(dimensions=(4, 3, 2))
    cells.cell_data["c"] = np.arange(6.0)
    with pytest.raises(VoxrayError, match="cell data"):
        from_vtk_image(cells)
    rgb = pv.ImageData(dimensions=(4, 3, 2))
    rgb.point_data["rgb"] = np.zeros((24, 3), np.uint8)
    with pytest.raises(VoxrayError, match="3 components per point"):
        from_vtk_image(rgb)
    two = pv.ImageData(dimensions=(4, 3, 2))
    two.point_data["a"] = np.zeros(24)
    two.point_data["b"] = np.zeros(24)
    two.set_active_scalars(None)
    with pytest.raises(VoxrayError, match="pass scalars="):
        from_vtk_image(two)
    with pytest.raises(VoxrayError, match="no point array named 'zz'"):
        from_vtk_image(two, scalars="zz")
    big = pv.ImageData(dimensions=(4, 3, 2))
    big.point_data["v"] = np.arange(24, dtype=np.int64) * 10**12
    with pytest.raises(VoxrayError, match="64-bit"):
        from_vtk_image(big)


def test_read_array_outlives_the_itk_image(shared_data):
    # The array is ITK's buffer (no second copy while reading): it must keep the image alive.
    import gc

    import SimpleITK as sitk

    path = shared_data / "vtk-headmr" / "HeadMRVolume.mhd"
    arr = read_image(path).array
    gc.collect()
    _ = [np.ones(arr.shape, arr.dtype) for _ in range(4)]  # reuse freed memory, if any was freed
    np.testing.assert_array_equal(arr, sitk.GetArrayFromImage(sitk.ReadImage(str(path))))


def test_reading_a_legacy_vtk_file_leaves_the_locale_as_it_was(shared_data):
    # ITK's VTK reader sets the C locale to "C" and leaves it: Python's open() would then decode
    # every text file as ASCII.
    import locale

    before = locale.setlocale(locale.LC_ALL)
    read_image(shared_data / "vtk-ironprot" / "ironProt.vtk")
    assert locale.setlocale(locale.LC_ALL) == before
