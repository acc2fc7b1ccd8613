"""Rescaled volumes: stored integers with ``value = stored * slope + intercept``.

The renderer reads the stored integers and maps the user's values (transfer functions, iso
values, gradient opacity) into stored units once per render. These tests hold it to the image of
the decoded float volume, on both backends, and check that ``voxray.read`` finds the integers of
a scaled NIfTI only when they give back every float32 value exactly."""

import struct
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import voxray
from voxray.cli import app
from voxray.errors import VoxrayError
from voxray.io import read_image, stored_form
from voxray.render import gpu_adapters

ADAPTERS, _ = gpu_adapters()
needs_gpu = pytest.mark.skipif(not ADAPTERS, reason="no GPU adapter at all (install mesa-vulkan-drivers for lavapipe)")

SLOPE, INTERCEPT = 7.25, -300.0  # far from the identity: a missed mapping changes the image


def stored_blob(n=36, dtype=np.uint8):
    """Smooth blob in stored units (0..200) with noise, so gradients and skipping both matter."""
    c = np.arange(n, dtype=np.float64) - (n - 1) / 2
    z, y, x = np.meshgrid(c, c * 1.1, c * 0.9, indexing="ij")
    noise = np.random.default_rng(3).integers(0, 6, size=z.shape)
    return np.clip(200 * np.exp(-(x * x + y * y + z * z) / (2 * (n / 5) ** 2)) + noise, 0, 255).astype(dtype)


def pair(raw, slope=SLOPE, intercept=INTERCEPT, **geometry):
    """The rescaled volume and the volume of its decoded float32 values."""
    geometry.setdefault("spacing", (1.0, 0.8, 1.2))
    rescaled = voxray.Volume(raw, rescale_slope=slope, rescale_intercept=intercept, **geometry)
    decoded = voxray.Volume((raw.astype(np.float64) * slope + intercept).astype(np.float32), **geometry)
    return rescaled, decoded


def value(s):
    return s * SLOPE + INTERCEPT


# Value units per mean voxel spacing: the blob's gradients reach ~200 stored units per voxel, so
# the ramp is not saturated and its scale shows.
GRADIENT_END = 300.0
OPACITY = voxray.OpacityTF([(value(20), 0.0), (value(120), 0.08), (value(200), 0.5)])
CASES = {
    "composite": dict(opacity=OPACITY),
    "shaded-gradient-opacity": dict(opacity=OPACITY, shade=True,
                                    gradient_opacity=voxray.OpacityTF([(0.0, 0.0), (GRADIENT_END, 1.0)])),
    "classify-first": dict(opacity=OPACITY, classify_first=True),
    "nearest": dict(opacity=OPACITY, interpolation="nearest"),
    "mip": dict(blend="mip"),
    "minip": dict(blend="minip", crop=((3, 30), (2, 32), (4, 33))),
    "average": dict(blend="average"),
    "additive": dict(blend="additive", opacity=OPACITY),
    "iso": dict(blend="iso", iso=[value(60), value(150)], shade=True),
}


def render_both(case, backend, raw=None):
    rescaled, decoded = pair(stored_blob() if raw is None else raw)
    kw = dict(size=(48, 40), azimuth=30, elevation=20, cmap="viridis", range=(value(0), value(210)), backend=backend)
    kw.update(CASES[case])
    return voxray.render(rescaled, **kw).premultiplied, voxray.render(decoded, **kw).premultiplied


@pytest.mark.parametrize("case", list(CASES))
def test_rescaled_renders_the_decoded_image_on_the_cpu(case):
    a, b = render_both(case, "cpu")
    assert b[..., 3].max() > 0.1, "the scene draws something"
    # Only the rounding of the table positions and iso values in stored units differs.
    assert np.abs(a - b).max() <= 2e-5, (case, np.abs(a - b).max())


@needs_gpu
@pytest.mark.parametrize("case", ["composite", "shaded-gradient-opacity", "mip", "iso"])
def test_rescaled_renders_the_decoded_image_on_the_gpu(case):
    a, b = render_both(case, "gpu")
    assert b[..., 3].max() > 0.1
    assert np.abs(a - b).max() <= 2e-5, (case, np.abs(a - b).max())


def test_gradient_opacity_is_in_values_per_voxel():
    """With the slope left out of the gradient magnitudes, the rescaled volume would render as the
    decoded one does with a gradient-opacity ramp SLOPE times longer; that image is far off."""
    a, b = render_both("shaded-gradient-opacity", "cpu")
    _, decoded = pair(stored_blob())
    kw = dict(size=(48, 40), azimuth=30, elevation=20, cmap="viridis", range=(value(0), value(210)), backend="cpu")
    kw.update(CASES["shaded-gradient-opacity"], gradient_opacity=voxray.OpacityTF([(0.0, 0.0), (GRADIENT_END * SLOPE, 1.0)]))
    wrong = voxray.render(decoded, **kw).premultiplied
    assert np.abs(a - b).max() <= 2e-5
    assert np.abs(wrong - b).max() > 0.05, "the ramp's scale matters, so the test can fail"


def test_mip_of_a_rescaled_volume_is_its_largest_value():
    """Analytic: a grey ramp from value 0 to value 100 shows the MIP's value as its grey level."""
    raw = np.zeros((20, 20, 20), np.uint16)
    raw[5:15, 5:15, 5:15] = 1000
    raw[9:11, 9:11, 9:11] = 3000  # the largest stored value, inside the box
    vol = voxray.Volume(raw, rescale_slope=0.025, rescale_intercept=10.0)
    assert vol.range == (10.0, 85.0)
    img = voxray.render(vol, blend="mip", size=(32, 32), backend="cpu", interpolation="nearest",
                        color=voxray.ColorTF([(0, 0, 0, 0), (100, 1, 1, 1)]),
                        opacity=voxray.OpacityTF([(0, 1.0), (100, 1.0)]), camera=None)
    grey, alpha = img.premultiplied[..., 0], img.premultiplied[..., 3]
    assert grey.max() == pytest.approx(0.85, abs=1e-5)  # 3000 * 0.025 + 10 = 85
    # Rays through the volume but past the box see only stored zeros: value 10.
    assert grey[alpha > 0].min() == pytest.approx(0.10, abs=1e-5)
    assert np.isclose(grey[alpha > 0], 0.35, atol=1e-5).any()  # the box: 1000 * 0.025 + 10


def test_label_table_on_a_rescaled_volume():
    """Label ids stored as offsets from 1000 (slope 1): the table is read by the values."""
    raw = np.zeros((16, 18, 20), np.uint8)
    raw[3:12, 4:14, 2:9] = 1
    raw[5:10, 6:12, 10:18] = 2
    # Id 1000 (the stored zeros) is not in the table and hidden.
    table = voxray.LabelTable({1001: (1.0, 0.2, 0.1), 1002: (0.1, 0.4, 1.0)}, opacity=0.6, missing="hide")
    rescaled, decoded = pair(raw, slope=1.0, intercept=1000.0, spacing=(1, 1, 1))
    for interpolation in ("nearest", "smooth"):
        kw = dict(labels=table, size=(40, 36), azimuth=25, elevation=15, backend="cpu", interpolation=interpolation)
        a, b = voxray.render(rescaled, **kw).premultiplied, voxray.render(decoded, **kw).premultiplied
        assert b[..., 3].max() > 0.3
        assert np.abs(a - b).max() <= 1e-6, interpolation


def test_volume_api_of_a_rescaled_volume():
    raw = np.arange(2 * 3 * 4, dtype=np.int16).reshape(2, 3, 4) - 5
    vol = voxray.Volume(raw, spacing=(1, 2, 3), rescale_slope=0.5, rescale_intercept=100)
    assert vol.is_rescaled and vol.rescale == (0.5, 100.0)
    with pytest.raises(AttributeError):
        vol.rescale = (1.0, 0.0)  # fixed with the voxels: the renderer's volume holds it too
    assert vol.stored_dtype == np.int16 and vol.dtype == np.float32
    assert vol.range == (97.5, 109.0)
    np.testing.assert_array_equal(vol.array, (raw * 0.5 + 100).astype(np.float32))
    assert vol.stored_array.base is not None and np.shares_memory(vol.stored_array, raw)
    assert not vol.array.flags.writeable
    moved = vol.with_transform(np.diag([2.0, 1, 1, 1]))
    assert moved.rescale == vol.rescale and np.shares_memory(moved.stored_array, raw)
    assert "stored as int16 * 0.5 + 100" in repr(vol)
    plain = voxray.Volume(raw)
    assert not plain.is_rescaled and plain.dtype == np.int16 and np.shares_memory(plain.array, raw)


@pytest.mark.parametrize("kw, field", [(dict(rescale_slope=0.0), "rescale_slope"),
                                       (dict(rescale_slope=-2.0), "rescale_slope"),
                                       (dict(rescale_slope=float("nan")), "rescale_slope"),
                                       (dict(rescale_intercept=float("inf")), "rescale_intercept")])
def test_bad_rescale_is_refused_by_name(kw, field):
    with pytest.raises(VoxrayError, match=field):
        voxray.Volume(np.zeros((2, 2, 2), np.uint8), **kw)


def test_to_vtk_gets_the_values():
    pytest.importorskip("vtk")
    from vtk.util.numpy_support import vtk_to_numpy

    raw = stored_blob(12)
    vol = voxray.Volume(raw, rescale_slope=2.5, rescale_intercept=-1.0)
    image = vol.to_vtk()
    got = vtk_to_numpy(image.GetPointData().GetScalars()).reshape(raw.shape)
    np.testing.assert_array_equal(got, vol.array)


# ----------------------------------------------------------------------------------- reading


def test_stored_form_finds_the_exact_integers():
    raw = np.random.default_rng(0).integers(-1024, 3000, size=(20, 30, 40)).astype(np.int16)
    a32, b32 = np.float32(0.3712), np.float32(-1024.5)
    values = (raw.astype(np.float64) * float(a32) + float(b32)).astype(np.float32)
    # The header's slope as printed (6 digits) is enough: the exact float32 is found.
    found = stored_form(values, 0.3712, -1024.5, np.int16)
    assert found is not None
    stored, slope, intercept = found
    np.testing.assert_array_equal(stored, raw)
    assert (slope, intercept) == (float(a32), float(b32))


@pytest.mark.parametrize("change", ["perturbed", "out-of-range", "negative-slope", "float64", "int32"])
def test_stored_form_keeps_the_floats_when_it_is_not_exact(change):
    raw = np.random.default_rng(1).integers(0, 255, size=(8, 9, 10)).astype(np.uint8)
    values = (raw.astype(np.float64) * 1.5 + 2.0).astype(np.float32)
    slope, stored = 1.5, np.uint8
    if change == "perturbed":
        values[4, 4, 4] += np.float32(0.25)  # no longer on the grid of steps
    elif change == "out-of-range":
        values[0, 0, 0] = np.float32(256 * 1.5 + 2.0)
    elif change == "negative-slope":
        slope = -1.5
    elif change == "float64":
        values = values.astype(np.float64)
    else:
        stored = np.int32
    assert stored_form(values, slope, 2.0, stored) is None


def write_nifti(path: Path, raw: np.ndarray, slope: float, intercept: float, code: int):
    """A minimal NIfTI-1 file (sform = scaled identity) with a scale factor: test data only, for
    the headers SimpleITK reads with ``scl_slope`` (it writes none)."""
    nz, ny, nx = raw.shape
    header = bytearray(352)
    struct.pack_into("<i", header, 0, 348)
    struct.pack_into("<8h", header, 40, 3, nx, ny, nz, 1, 1, 1, 1)
    struct.pack_into("<hh", header, 70, code, raw.dtype.itemsize * 8)
    struct.pack_into("<8f", header, 76, 1, 0.8, 0.9, 1.5, 1, 1, 1, 1)
    struct.pack_into("<3f", header, 108, 352, slope, intercept)
    struct.pack_into("<hh", header, 252, 0, 1)  # qform_code, sform_code
    struct.pack_into("<12f", header, 280, 0.8, 0, 0, 0, 0, 0.9, 0, 0, 0, 0, 1.5, 0)
    header[344:348] = b"n+1\0"
    path.write_bytes(bytes(header) + raw.astype(raw.dtype.newbyteorder("<")).tobytes())


@pytest.mark.parametrize("dtype, code, slope, intercept", [(np.uint8, 2, 2.208627, 0.0),
                                                            (np.int16, 4, 0.3712, -1024.0),
                                                            (np.uint16, 512, 1.75, 12.5)])
def test_read_keeps_the_integers_of_a_scaled_nifti(tmp_path, dtype, code, slope, intercept):
    info = np.iinfo(dtype)
    raw = np.random.default_rng(2).integers(max(info.min, -2000), min(info.max, 4000), size=(6, 7, 8)).astype(dtype)
    path = tmp_path / "scaled.nii"
    write_nifti(path, raw, slope, intercept, code)
    floats = read_image(path)
    assert floats.array.dtype == np.float32, "SimpleITK decodes the scaling"
    vol = voxray.read(path)
    assert vol.stored_dtype == dtype
    np.testing.assert_array_equal(vol.stored_array, raw)
    np.testing.assert_array_equal(vol.array, floats.array)  # bit for bit
    assert vol.rescale[0] == float(np.float32(slope)) and vol.rescale[1] == float(np.float32(intercept))
    assert vol.spacing == floats.spacing and vol.origin == floats.origin
    np.testing.assert_array_equal(vol.direction, floats.direction)


def test_read_keeps_the_floats_of_a_negative_slope(tmp_path):
    raw = np.arange(6 * 7 * 8, dtype=np.uint16).reshape(6, 7, 8)
    path = tmp_path / "flipped.nii"
    write_nifti(path, raw, -0.5, 100.0, 512)
    vol = voxray.read(path)
    assert not vol.is_rescaled and vol.stored_dtype == np.float32
    np.testing.assert_array_equal(vol.array, read_image(path).array)


def test_read_the_ct_as_its_bytes(shared_data):
    path = shared_data / "ct-avm" / "CT_AVM.nii.gz"
    vol = voxray.read(path)
    floats = read_image(path)
    assert vol.stored_dtype == np.uint8 and vol.stored_array.nbytes * 4 == floats.array.nbytes
    assert vol.rescale == (pytest.approx(2.208627, abs=1e-6), 0.0)
    np.testing.assert_array_equal(vol.array, floats.array)
    result = CliRunner().invoke(app, ["info", str(path)])
    assert result.exit_code == 0, result.output
    assert "stored:    uint8, value = stored * 2.20862746 + 0" in result.output


@pytest.mark.parametrize("backend", ["cpu", pytest.param("gpu", marks=needs_gpu)])
def test_a_mask_reads_the_values_of_a_rescaled_label_layer(backend):
    """Mask ids are label values: ids 1000-1002 stored as 0-2 hide what the decoded ids hide."""
    seg = np.zeros((36, 36, 36), np.uint8)
    seg[:, :, 18:] = 1
    seg[:, 24:, :] = 2
    rescaled_seg, decoded_seg = pair(seg, slope=1.0, intercept=1000.0)
    blob = pair(stored_blob())[0]
    kw = dict(size=(40, 36), azimuth=30, elevation=20, backend=backend)
    images = []
    for seg_volume in (rescaled_seg, decoded_seg):
        labels = voxray.Layer(seg_volume, labels=voxray.LabelTable({1001: (1, 0, 0), 1002: (0, 1, 0)}), visible=False)
        masked = voxray.Layer(blob, cmap="viridis", range=(value(0), value(210)), opacity=OPACITY,
                              mask=voxray.Mask(labels, hide=[1001]))
        images.append(voxray.render([labels, masked], **kw).premultiplied)
    unmasked = voxray.render(blob, cmap="viridis", range=(value(0), value(210)), opacity=OPACITY, **kw).premultiplied
    assert np.abs(images[0] - images[1]).max() <= 1e-6
    assert np.abs(images[1] - unmasked).max() > 0.05, "the mask hides part of the blob"


@pytest.mark.parametrize("backend", ["cpu", pytest.param("gpu", marks=needs_gpu)])
def test_per_label_gradient_opacity_on_a_rescaled_label_volume(backend):
    """Ids 1000, 1002, 1004 stored as 0, 1, 2 (slope 2): per-label settings are found through the
    table's domain in stored units (`ScalarLut::label_entry` and its WGSL port), on both backends
    the decoded volume's image."""
    seg = np.zeros((30, 32, 34), np.uint8)
    seg[6:24, 6:26, 4:16] = 1
    seg[8:22, 8:24, 18:30] = 2
    rescaled, decoded = pair(seg, slope=2.0, intercept=1000.0, spacing=(1, 1, 1))
    table = voxray.LabelTable({1002: (1.0, 0.3, 0.1), 1004: (0.2, 0.5, 1.0)}, opacity=0.7, missing="hide")
    table.set_gradient_opacity(1004, voxray.OpacityTF([(0.0, 0.0), (0.5, 1.0)]))  # label 1004: its shell only
    kw = dict(labels=table, interpolation="smooth", shade=True, size=(40, 36), azimuth=25, elevation=15, backend=backend)
    a, b = voxray.render(rescaled, **kw).premultiplied, voxray.render(decoded, **kw).premultiplied
    plain = voxray.render(decoded, **dict(kw, labels=voxray.LabelTable(
        {1002: (1.0, 0.3, 0.1), 1004: (0.2, 0.5, 1.0)}, opacity=0.7, missing="hide"))).premultiplied
    assert b[..., 3].max() > 0.3
    assert np.abs(b - plain).max() > 0.05, "label 1004's gradient opacity changes the image"
    assert np.abs(a - b).max() <= 1e-6
