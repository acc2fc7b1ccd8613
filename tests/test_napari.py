"""The napari plugin (python/voxray/napari): reader, label colormaps, the render dock widget.

Headless, with napari's own ``make_napari_viewer`` fixture (pytest-qt). napari's canvas needs OpenGL,
which Qt's ``offscreen`` platform does not give, so without a display the module starts an X
server of its own (Xvfb, with Mesa's software OpenGL: scripts/system-deps.sh installs both).
"""

from __future__ import annotations

import atexit
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import tomllib
from PIL import Image as PILImage

import voxray
from voxray.errors import VoxrayError

napari = pytest.importorskip("napari")
npe2 = pytest.importorskip("npe2")

from voxray import napari as vnapari  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples" / "data"
MANIFEST = Path(vnapari.__file__).with_name("napari.yaml")
# napari 0.9 with PyQt5 (what the venv has) warns that it cannot read the desktop's theme.
# An oblique volume in a 2D view: napari says it slices without the rotation (its documented limit).
pytestmark = [pytest.mark.filterwarnings("ignore:System theme detection requires a Qt6 backend:UserWarning"),
              pytest.mark.filterwarnings("ignore:Non-orthogonal slicing is being requested:UserWarning")]


_XVFB: list = []


def _die_with_parent() -> None:
    # Xvfb must outlive napari's QApplication (pytest-qt keeps it to the end of the session; Qt exits
    # the process when its display goes away), so it ends with this process rather than a fixture.
    import ctypes
    import signal

    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


@pytest.fixture(scope="session", autouse=True)
def display() -> None:
    """An X display for Qt's xcb platform: the one there is, or an Xvfb started for these tests.

    Session-scoped and autouse, so that it comes before pytest-qt's session-scoped ``qapp``."""
    if os.environ.get("DISPLAY"):
        return
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        pytest.skip("no DISPLAY and no Xvfb (scripts/system-deps.sh installs xvfb)")
    server = subprocess.Popen([xvfb, "-displayfd", "1", "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
                              stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                              preexec_fn=_die_with_parent)
    _XVFB.append(server)  # kept (not collected) until the process ends
    # It ends with this process (PR_SET_PDEATHSIG), after Qt; Popen would call that a leak at shutdown.
    atexit.register(setattr, server, "returncode", 0)
    number = server.stdout.readline().strip()
    server.stdout.close()
    assert number.isdigit(), f"Xvfb gave no display number (exit {server.poll()})"
    os.environ["DISPLAY"] = f":{number}"
    os.environ["QT_QPA_PLATFORM"] = "xcb"


@pytest.fixture(scope="module", autouse=True)
def voxray_plugin() -> None:
    # A clone run from PYTHONPATH has no installed entry point: register the manifest it would point at.
    pm = npe2.PluginManager.instance()
    if "voxray" not in pm._manifests:
        pm.register(npe2.PluginManifest.from_file(MANIFEST))


def _world_corners(volume: voxray.Volume) -> np.ndarray:
    """voxray's world positions (x, y, z) of the 8 corner voxels, in the order of _index_corners."""
    ijk1 = np.array([[i, j, k, 1.0] for i in (0, volume.dims[0] - 1) for j in (0, volume.dims[1] - 1)
                     for k in (0, volume.dims[2] - 1)])
    return (volume.world_from_index @ ijk1.T).T[:, :3]


def _napari_corners(layer, volume: voxray.Volume) -> np.ndarray:
    kji = np.array([[k, j, i] for i in (0, volume.dims[0] - 1) for j in (0, volume.dims[1] - 1)
                    for k in (0, volume.dims[2] - 1)], dtype=np.float64)
    return np.array([layer.data_to_world(p) for p in kji])[:, ::-1]


def test_manifest_is_valid_and_declared() -> None:
    manifest = npe2.PluginManifest.from_file(MANIFEST)
    assert {c.id for c in manifest.contributions.commands} == {"voxray.read", "voxray.render_widget"}
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert pyproject["project"]["entry-points"]["napari.manifest"] == {"voxray": "voxray.napari:napari.yaml"}


def test_reader_places_an_oblique_image_where_voxray_draws_it(make_napari_viewer) -> None:
    path = EXAMPLES / "T1.nii.gz"
    volume = voxray.read(path)
    assert not np.allclose(volume.direction, np.eye(3))  # oblique, non-zero origin: the hard case
    viewer = make_napari_viewer()
    layers = viewer.open(str(path), plugin="voxray")
    assert len(layers) == 1 and isinstance(layers[0], napari.layers.Image)
    np.testing.assert_allclose(_napari_corners(layers[0], volume), _world_corners(volume), atol=1e-9)
    np.testing.assert_array_equal(layers[0].data, volume.array)
    # ... and back: the same placement for voxray.
    back, table = vnapari.volume_from_layer(layers[0])
    assert table is None
    np.testing.assert_allclose(back.world_from_index, volume.world_from_index, atol=1e-12)


def test_reader_opens_labels_with_their_table(make_napari_viewer) -> None:
    path = EXAMPLES / "CT_AVM_labels.nii.gz"
    table = voxray.LabelTable.from_file(EXAMPLES / "CT_AVM_labels.txt")
    viewer = make_napari_viewer()
    (layer,) = viewer.open(str(path), plugin="voxray")
    assert isinstance(layer, napari.layers.Labels)
    assert layer.metadata[vnapari._convert.LABELS_KEY].labels() == table.labels()
    for label in table.labels():
        r, g, b, a = table.rgba(label)
        np.testing.assert_allclose(layer.colormap.map(label), [r, g, b, 1.0 if a > 0 else 0.0])
    assert layer.colormap.map(0)[3] == 0  # the background
    volume = voxray.read(path)
    np.testing.assert_allclose(_napari_corners(layer, volume), _world_corners(volume), atol=1e-9)


def test_reader_declines_other_files(tmp_path: Path) -> None:
    assert vnapari.get_reader(str(tmp_path / "photo.png")) is None
    assert vnapari.get_reader(str(EXAMPLES / "T1.nii.gz")) is not None
    (tmp_path / "store.zarr").mkdir()
    (tmp_path / "store.zarr" / "zarr.json").write_text("{}")
    assert vnapari.get_reader(str(tmp_path / "store.zarr")) is None  # a folder, but no DICOM in it
    dicom = tmp_path / "series"
    dicom.mkdir()
    (dicom / "IM0001").write_bytes(b"\0" * 128 + b"DICM" + b"\0" * 16)
    assert vnapari.get_reader(str(dicom)) is not None


def test_label_table_round_trip_and_fallback_colours() -> None:
    table = voxray.LabelTable({1: (1, 0, 0), 2: (0, 0.5, 1), 3: (0.2, 0.4, 0.6)}, names={1: "a"}).hide(3)
    cmap = vnapari.to_napari_colormap(table, ids=[0, 1, 2, 3, 9])
    np.testing.assert_allclose(cmap.map(9), [*voxray.LabelTable.fallback_color(9), 1.0])  # voxray's colour for 9
    assert cmap.map(3)[3] == 0 and cmap.map(0)[3] == 0
    back = vnapari.from_napari_colormap(cmap, opacity=0.5)
    assert back.rgba(1) == (1.0, 0.0, 0.0, 0.5) and back.rgba(2) == (0.0, 0.5, 1.0, 0.5)
    assert back.rgba(3)[3] == 0 and back.rgba(0)[3] == 0


def test_cyclic_colormap_needs_ids(make_napari_viewer) -> None:
    viewer = make_napari_viewer()
    layer = viewer.add_labels(np.arange(27, dtype=np.int64).reshape(3, 3, 3) % 5)
    with pytest.raises(VoxrayError, match="pass ids="):
        vnapari.from_napari_colormap(layer.colormap)
    table = vnapari.from_napari_colormap(layer.colormap, ids=range(5))
    for label in range(1, 5):
        np.testing.assert_allclose(table.rgba(label)[:3], layer.colormap.map(label)[:3])


def test_dock_widget_renders_the_layers_as_voxray_does(make_napari_viewer, tmp_path: Path) -> None:
    viewer = make_napari_viewer()
    ct_path, seg_path = EXAMPLES / "CT_AVM.nii.gz", EXAMPLES / "CT_AVM_labels.nii.gz"
    viewer.open(str(ct_path), plugin="voxray")
    viewer.open(str(seg_path), plugin="voxray")
    _, widget = viewer.window.add_plugin_dock_widget("voxray", "Render with voxray")
    widget.smooth_labels.value = True
    widget.width_px.value, widget.height_px.value = 64, 48
    widget.elevation.value = 20.0
    image = widget.render()
    assert image is not None, widget.status.value
    out = viewer.layers["voxray render"]
    assert out.rgb and out.data.shape == (48, 64, 4)

    # The same scene through voxray's own API: the same pixels.
    ct, seg = voxray.read(ct_path), voxray.read(seg_path)
    lo, hi = ct.range
    table = voxray.LabelTable.from_file(EXAMPLES / "CT_AVM_labels.txt")
    expected = voxray.render([voxray.Layer(ct, cmap="gray", range=(lo, hi), shade=True),
                              voxray.Layer(seg, labels=table, shade=True, interpolation="smooth")],
                             size=(64, 48), elevation=20.0)
    np.testing.assert_array_equal(out.data, np.asarray(expected))
    assert np.asarray(expected)[..., :3].std() > 0  # not a blank frame

    # A preset, into a file.
    widget.preset.value = "ct-bone"
    widget.path.value = str(tmp_path / "bone.png")
    assert widget.render() is not None
    saved = np.asarray(PILImage.open(tmp_path / "bone.png"))
    expected = voxray.render([voxray.Layer(ct, **voxray.preset("ct-bone").render_kwargs()),
                              voxray.Layer(seg, labels=table, shade=True, interpolation="smooth")],
                             size=(64, 48), elevation=20.0)
    np.testing.assert_array_equal(saved, np.asarray(expected))


def test_int64_labels_from_a_user_render() -> None:
    # What skimage.measure.label returns: int64, in a napari Labels layer with napari's own colours.
    labels = np.zeros((8, 8, 8), np.int64)
    labels[2:6, 2:6, 2:6] = 1
    layer = napari.layers.Labels(labels, scale=(2, 1, 1))
    volume, table = vnapari.volume_from_layer(layer)
    assert volume.dtype == np.uint8 and volume.spacing == (1.0, 1.0, 2.0)
    np.testing.assert_allclose(table.rgba(1)[:3], layer.colormap.map(1)[:3])
    img = np.asarray(vnapari.render_layers([layer], size=(32, 32), backend="cpu"))
    assert img[16, 16, 3] == 255 and img[0, 0, 3] == 255  # a black background, a drawn centre
    assert tuple(img[16, 16, :3]) != (0, 0, 0)


def test_widget_says_when_there_is_nothing_to_render() -> None:
    with pytest.raises(VoxrayError, match="no visible 3D"):
        vnapari.render_layers([napari.layers.Image(np.zeros((4, 4)))])
