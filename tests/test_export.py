"""Tests of point-cloud and mesh export (``voxray.export``), against analytic truth.

Every volume here is placed obliquely (a rotated direction matrix, anisotropic spacing, an origin
and a user transform with rotation, scale and translation), so a point or a vertex only lands
where the test expects if spacing, origin, direction and ``world_from_volume`` are all applied.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Dict, Tuple

import numpy as np
import pytest

import voxray
from voxray import export as vx_export
from voxray.errors import VoxrayError

laspy = pytest.importorskip("laspy")
trimesh = pytest.importorskip("trimesh")
plyfile = pytest.importorskip("plyfile")
pytest.importorskip("skimage")

REPO = Path(__file__).resolve().parents[1]


def rotation(ax: float, ay: float, az: float) -> np.ndarray:
    ax, ay, az = np.radians([ax, ay, az])
    rx = np.array([[1, 0, 0], [0, math.cos(ax), -math.sin(ax)], [0, math.sin(ax), math.cos(ax)]])
    ry = np.array([[math.cos(ay), 0, math.sin(ay)], [0, 1, 0], [-math.sin(ay), 0, math.cos(ay)]])
    rz = np.array([[math.cos(az), -math.sin(az), 0], [math.sin(az), math.cos(az), 0], [0, 0, 1]])
    return rz @ ry @ rx


SPACING = (0.7, 1.1, 1.9)
ORIGIN = (-3.0, 5.0, 12.0)
DIRECTION = rotation(20, -35, 50)
USER = np.eye(4)
USER[:3, :3] = rotation(0, 0, 30) * 1.5
USER[:3, 3] = (5.0, -2.0, 7.0)
MIRROR = np.diag([1.0, -1.0, 1.0])  # a direction with determinant -1 (a left-handed scan)


def oriented(array: np.ndarray, *, mirrored: bool = False, name: str = "oriented") -> voxray.Volume:
    direction = DIRECTION @ MIRROR if mirrored else DIRECTION
    return voxray.Volume(array, spacing=SPACING, origin=ORIGIN, direction=direction, world_from_volume=USER, name=name)


def label_array(shape=(7, 9, 11)) -> np.ndarray:
    """A small label field (k, j, i) with labels 0..4 in blocks of different sizes."""
    k, j, i = np.indices(shape)
    a = np.zeros(shape, np.int16)
    a[(i >= 2) & (i < 6) & (j >= 1) & (j < 5)] = 1
    a[(i >= 6) & (k >= 3)] = 2
    a[(j >= 6) & (k < 2)] = 3
    a[0, 0, 0] = 4
    return a


TABLE = voxray.LabelTable({1: (255, 0, 0), 2: (0, 128, 255), 3: (10, 200, 30)}, names={1: "one", 2: "two", 3: "three"},
                          scale=255)


def to_index(volume: voxray.Volume, xyz: np.ndarray) -> np.ndarray:
    """Continuous (i, j, k) of world points: the inverse of world_from_index."""
    inv = np.linalg.inv(volume.world_from_index)
    return xyz @ inv[:3, :3].T + inv[:3, 3]


def expected_ijk(mask: np.ndarray) -> np.ndarray:
    """(i, j, k) of the selected voxels in memory order (x fastest), as numpy finds them."""
    k, j, i = np.nonzero(mask)
    return np.stack([i, j, k], axis=1).astype(np.float64)


# -- readers used by the tests (independent of the writers) --------------------------------------


def read_points(path: Path) -> Dict[str, np.ndarray]:
    ext = path.suffix
    if ext == ".ply":
        v = plyfile.PlyData.read(str(path))["vertex"].data
        return {name: np.asarray(v[name]) for name in v.dtype.names}
    if ext == ".las":
        las = laspy.read(str(path))
        out = {"x": np.asarray(las.x), "y": np.asarray(las.y), "z": np.asarray(las.z)}
        for name in las.point_format.extra_dimension_names:
            out[name] = np.asarray(las[name])
        if "red" in las.point_format.dimension_names:
            out.update(red=np.asarray(las.red), green=np.asarray(las.green), blue=np.asarray(las.blue))
        return out
    if ext == ".csv":
        header = path.read_text().splitlines()[0].split(",")
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        return {name: data[:, n] for n, name in enumerate(header)}
    if ext in (".xyz", ".pts"):
        data = np.loadtxt(path, skiprows=1 if ext == ".pts" else 0, ndmin=2)
        names = ["x", "y", "z", "attr", "red", "green", "blue"][: data.shape[1]]
        return {name: data[:, n] for n, name in enumerate(names)}
    if ext == ".pcd":
        lines = path.read_text().splitlines()
        header = {ln.split()[0]: ln.split()[1:] for ln in lines[:11] if not ln.startswith("#")}
        data = np.loadtxt(lines[11:], ndmin=2)
        out = {name: data[:, n] for n, name in enumerate(header["FIELDS"])}
        out["_header"] = header  # type: ignore[assignment]
        return out
    raise AssertionError(ext)


def xyz_of(cols: Dict[str, np.ndarray]) -> np.ndarray:
    return np.stack([cols["x"], cols["y"], cols["z"]], axis=1).astype(np.float64)


# -- point clouds -------------------------------------------------------------------------------


@pytest.mark.parametrize("ext", [".ply", ".csv", ".xyz", ".pts", ".pcd", ".las"])
def test_points_at_voxel_centres_map_back_to_the_selected_voxels(tmp_path, ext):
    a = label_array()
    vol = oriented(a)
    mask = (a == 1) | (a == 3)
    out = tmp_path / f"sel{ext}"
    n = voxray.export_points(vol, out, labels=[1, "three"], label_table=TABLE)
    assert n == int(np.count_nonzero(mask)) > 0
    cols = read_points(out)
    ijk = to_index(vol, xyz_of(cols))
    # float64 in PLY; 10 significant digits in text; float32 in PCD; LAS's scale (1/1000 voxel)
    tol = {".ply": 1e-9, ".pcd": 1e-4, ".las": 1e-3}.get(ext, 1e-6)
    np.testing.assert_allclose(ijk, expected_ijk(mask), atol=tol)
    # each point is on a selected voxel's centre
    idx = np.round(ijk).astype(int)
    assert mask[idx[:, 2], idx[:, 1], idx[:, 0]].all()


def test_point_attributes_are_the_labels_and_their_colours(tmp_path):
    a = label_array()
    vol = oriented(a)
    out = tmp_path / "labels.ply"
    voxray.export_points(vol, out, labels=[1, 2, 4], label_table=TABLE)
    cols = read_points(out)
    ijk = np.round(to_index(vol, xyz_of(cols))).astype(int)
    labels = a[ijk[:, 2], ijk[:, 1], ijk[:, 0]]
    np.testing.assert_array_equal(cols["label"], labels)
    rgb = np.stack([cols["red"], cols["green"], cols["blue"]], axis=1)
    np.testing.assert_array_equal(rgb[labels == 1], np.tile([255, 0, 0], ((labels == 1).sum(), 1)))
    np.testing.assert_array_equal(rgb[labels == 2], np.tile([0, 128, 255], ((labels == 2).sum(), 1)))
    # label 4 is not in the table: the renderer's fallback colour (golden-angle hue)
    # (hue frac(4 * 0.618034) * 6 = 2.833: sector 2, s 0.65, v 0.95, as crates/voxray-core's fallback_color)
    np.testing.assert_array_equal(rgb[labels == 4], [[85, 242, 216]])
    assert len(set(map(tuple, rgb.tolist()))) == 3
    # another PLY reader sees the same cloud
    cloud = trimesh.load(str(out))
    assert isinstance(cloud, trimesh.PointCloud) and len(cloud.vertices) == len(labels)
    np.testing.assert_allclose(cloud.vertices, xyz_of(cols))
    np.testing.assert_array_equal(np.asarray(cloud.colors)[:, :3], rgb)


def test_range_selection_counts_and_values_match_numpy(tmp_path):
    rng = np.random.default_rng(3)
    a = rng.normal(100, 30, size=(6, 8, 10)).astype(np.float32)
    vol = oriented(a)
    out = tmp_path / "range.csv"
    n = voxray.export_points(vol, out, range=(90, 120))
    mask = (a >= 90) & (a <= 120)
    assert n == int(mask.sum())
    cols = read_points(out)
    assert list(cols) == ["x", "y", "z", "value"]  # no colour without a table or cmap
    np.testing.assert_allclose(to_index(vol, xyz_of(cols)), expected_ijk(mask), atol=1e-6)
    np.testing.assert_array_equal(cols["value"].astype(np.float32), a[mask])


def test_random_jitter_stays_within_half_a_voxel(tmp_path):
    a = label_array()
    vol = oriented(a)
    mask = a == 2
    out = tmp_path / "jitter.ply"
    n = voxray.export_points(vol, out, labels=[2], jitter="random", seed=5)
    assert n == int(mask.sum())
    offset = to_index(vol, xyz_of(read_points(out))) - expected_ijk(mask)
    assert np.abs(offset).max() <= 0.5 + 1e-9
    assert np.abs(offset).max() > 0.4  # it does move points, over most of the cell
    assert abs(offset.mean()) < 0.05
    # the same seed gives the same cloud; another seed another
    voxray.export_points(vol, tmp_path / "again.ply", labels=[2], jitter="random", seed=5)
    voxray.export_points(vol, tmp_path / "other.ply", labels=[2], jitter="random", seed=6)
    np.testing.assert_array_equal(xyz_of(read_points(tmp_path / "again.ply")), xyz_of(read_points(out)))
    assert not np.allclose(xyz_of(read_points(tmp_path / "other.ply")), xyz_of(read_points(out)))


def test_subsampling_every_nth_and_fraction(tmp_path):
    a = label_array()
    vol = oriented(a)
    mask = a == 2
    all_ijk = expected_ijk(mask)
    n = voxray.export_points(vol, tmp_path / "step.ply", labels=[2], subsample=7)
    assert n == math.ceil(len(all_ijk) / 7)
    np.testing.assert_allclose(to_index(vol, xyz_of(read_points(tmp_path / "step.ply"))), all_ijk[::7], atol=1e-9)

    n = voxray.export_points(vol, tmp_path / "frac.ply", labels=[2], subsample=0.25, seed=1)
    assert n == round(0.25 * len(all_ijk))
    got = np.round(to_index(vol, xyz_of(read_points(tmp_path / "frac.ply")))).astype(int)
    assert len({tuple(p) for p in got.tolist()}) == n  # distinct voxels, no repeats
    assert mask[got[:, 2], got[:, 1], got[:, 0]].all()
    with pytest.raises(VoxrayError, match="fraction"):
        voxray.export_points(vol, tmp_path / "bad.ply", labels=[2], subsample=1.5)
    with pytest.raises(VoxrayError, match="step"):
        voxray.export_points(vol, tmp_path / "bad.ply", labels=[2], subsample=0)
    assert not (tmp_path / "bad.ply").exists()


def test_las_round_trip_with_extra_dimensions_and_colours(tmp_path):
    a = label_array()
    vol = oriented(a)
    out = tmp_path / "labels.las"
    n = voxray.export_points(vol, out, labels=[1, 2, 3], label_table=TABLE)
    las = laspy.read(str(out))
    umask = os.umask(0o022)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask  # a normal file, not a private temporary
    assert las.header.point_count == n == int(np.isin(a, [1, 2, 3]).sum())
    assert las.header.version.major == 1 and las.header.version.minor == 4
    assert las.point_format.id == 7 and list(las.point_format.extra_dimension_names) == ["label"]
    xyz = np.stack([las.x, las.y, las.z], axis=1)
    ijk = to_index(vol, xyz)
    scale = float(las.header.scales[0])
    assert scale <= 1e-3 * np.linalg.norm(vol.world_from_index[:3, :3], axis=0).min()  # 1/1000 world voxel
    np.testing.assert_allclose(ijk, expected_ijk(np.isin(a, [1, 2, 3])), atol=1e-3)
    idx = np.round(ijk).astype(int)
    labels = a[idx[:, 2], idx[:, 1], idx[:, 0]]
    np.testing.assert_array_equal(np.asarray(las["label"]), labels)
    red = np.asarray(las.red)
    assert set(red[labels == 1].tolist()) == {65535} and set(np.asarray(las.blue)[labels == 2].tolist()) == {65535}
    assert set(np.asarray(las.green)[labels == 2].tolist()) == {128 * 257}

    # a value export keeps the voxel type in the extra dimension, and has no colour
    f = np.random.default_rng(0).random((4, 5, 6)).astype(np.float32)
    fv = oriented(f)
    m = voxray.export_points(fv, tmp_path / "values.las", range=(0.25, 0.75))
    las = laspy.read(str(tmp_path / "values.las"))
    assert las.point_format.id == 6 and las.header.point_count == m
    assert np.asarray(las["value"]).dtype == np.float32
    np.testing.assert_array_equal(np.asarray(las["value"]), f[(f >= 0.25) & (f <= 0.75)])


def test_pcd_header_follows_pcl_and_packs_rgb(tmp_path):
    a = label_array()
    vol = oriented(a)
    out = tmp_path / "cloud.pcd"
    n = voxray.export_points(vol, out, labels=[1, 3], label_table=TABLE)
    cols = read_points(out)
    h = cols.pop("_header")
    assert h["VERSION"] == ["0.7"] and h["FIELDS"] == ["x", "y", "z", "label", "rgb"]
    assert h["SIZE"] == ["4"] * 5 and h["TYPE"] == ["F", "F", "F", "U", "U"] and h["COUNT"] == ["1"] * 5
    assert h["WIDTH"] == [str(n)] and h["HEIGHT"] == ["1"] and h["POINTS"] == [str(n)] and h["DATA"] == ["ascii"]
    rgb = cols["rgb"].astype(np.uint32)
    unpacked = np.stack([(rgb >> 16) & 255, (rgb >> 8) & 255, rgb & 255], axis=1)
    labels = cols["label"].astype(int)
    np.testing.assert_array_equal(unpacked[labels == 1], [[255, 0, 0]] * int((labels == 1).sum()))
    np.testing.assert_array_equal(unpacked[labels == 3], [[10, 200, 30]] * int((labels == 3).sum()))


def test_cmap_colours_values(tmp_path):
    a = np.arange(60, dtype=np.float32).reshape(3, 4, 5)
    vol = oriented(a)
    voxray.export_points(vol, tmp_path / "c.csv", range=(0, 59), cmap="gray")
    cols = read_points(tmp_path / "c.csv")
    np.testing.assert_allclose(cols["red"], np.round(cols["value"] / 59 * 255), atol=1)
    assert cols["red"][0] == 0 and cols["red"][-1] == 255


def test_frog_label_cloud_counts_match_numpy(tmp_path):
    frog = voxray.read(REPO / "examples" / "data" / "frogtissue.mhd")
    table = voxray.LabelTable.from_colorfile(REPO / "examples" / "data" / "colorfile.txt")
    out = tmp_path / "frog_heart.las"
    n = voxray.export_points(frog, out, labels=["heart"], label_table=table, subsample=3)
    heart = [k for k, v in table.names.items() if v == "heart"][0]
    assert n == math.ceil(int(np.count_nonzero(frog.array == heart)) / 3)
    las = laspy.read(str(out))
    assert set(np.asarray(las["label"]).tolist()) == {heart}
    ijk = to_index(frog, np.stack([las.x, las.y, las.z], axis=1))
    idx = np.round(ijk).astype(int)
    assert (frog.array[idx[:, 2], idx[:, 1], idx[:, 0]] == heart).all()


# -- meshes --------------------------------------------------------------------------------------

CENTER = np.array([4.0, -1.0, 3.0])


def world_sphere_volume(radius: float, *, mirrored: bool = False, shape=(40, 44, 48)) -> Tuple[voxray.Volume, np.ndarray]:
    """An oriented volume sampling ``radius - |p - c|`` at each voxel's world position p."""
    spacing = (0.5, 0.45, 0.6)
    direction = rotation(20, -35, 50) @ (MIRROR if mirrored else np.eye(3))
    user = np.eye(4)
    user[:3, :3] = rotation(0, 10, 30)
    user[:3, 3] = (1.0, 2.0, 3.0)
    probe = voxray.Volume(np.zeros(shape, np.uint8), spacing=spacing, direction=direction, world_from_volume=user)
    # put the volume's centre on CENTER
    w = probe.world_from_index
    mid = np.array([(shape[2] - 1) / 2, (shape[1] - 1) / 2, (shape[0] - 1) / 2])
    origin_shift = np.linalg.solve(user[:3, :3], CENTER - (w[:3, :3] @ mid + w[:3, 3]))
    vol0 = voxray.Volume(np.zeros(shape, np.uint8), spacing=spacing, origin=origin_shift, direction=direction,
                         world_from_volume=user)
    k, j, i = np.indices(shape)
    ijk = np.stack([i, j, k], axis=-1).reshape(-1, 3).astype(np.float64)
    w = vol0.world_from_index
    p = ijk @ w[:3, :3].T + w[:3, 3]
    dist = np.linalg.norm(p - CENTER, axis=1).reshape(shape)
    field = (radius - dist).astype(np.float32)
    vol = voxray.Volume(field, spacing=spacing, origin=origin_shift, direction=direction, world_from_volume=user)
    return vol, dist


@pytest.mark.parametrize("mirrored", [False, True])
def test_iso_sphere_encloses_the_analytic_volume_with_outward_normals(tmp_path, mirrored):
    r = 8.0
    vol, _ = world_sphere_volume(r, mirrored=mirrored)
    assert (np.linalg.det(vol.world_from_index[:3, :3]) < 0) == mirrored
    rep = voxray.export_mesh(vol, tmp_path / "sphere.stl", iso=0.0)
    truth = 4 / 3 * math.pi * r ** 3
    assert rep.watertight
    assert abs(rep.volume - truth) / truth < 0.02
    mesh = rep.mesh
    # vertices lie on the world sphere (so the mesh is in world coordinates)
    radii = np.linalg.norm(mesh.vertices - CENTER, axis=1)
    assert np.abs(radii - r).max() < 0.1
    # every face's normal points away from the centre
    outward = np.einsum("ij,ij->i", mesh.face_normals, mesh.triangles_center - CENTER)
    assert (outward > 0).mean() > 0.999


def test_label_sphere_volume_within_two_percent_and_smoothing_keeps_it(tmp_path):
    r = 7.0
    vol, dist = world_sphere_volume(r)
    ball = (dist <= r).astype(np.uint8) * 5
    labels = voxray.Volume(ball, spacing=vol.spacing, origin=vol.origin, direction=vol.direction,
                           world_from_volume=vol.world_from_volume)
    truth = 4 / 3 * math.pi * r ** 3
    raw = voxray.export_mesh(labels, tmp_path / "raw.ply", labels=[5])
    smooth = voxray.export_mesh(labels, tmp_path / "smooth.ply", labels=[5], smooth=20)
    for rep in (raw, smooth):
        assert rep.watertight and len(rep.parts) == 1 and rep.parts[0].label == 5
        assert abs(rep.volume - truth) / truth < 0.02
    # smoothing removes the staircase: the vertices get closer to the sphere
    dev = lambda rep: np.abs(np.linalg.norm(rep.mesh.vertices - CENTER, axis=1) - r).mean()  # noqa: E731
    assert dev(smooth) < 0.7 * dev(raw)


def test_full_volume_iso_surface_is_the_world_box(tmp_path):
    a = np.full((5, 6, 7), 10, np.int16)
    for mirrored in (False, True):
        vol = oriented(a, mirrored=mirrored)
        rep = voxray.export_mesh(vol, tmp_path / "box.obj", iso=5)
        np.testing.assert_allclose(rep.bounds, vol.bounds, atol=1e-9)
        assert rep.watertight
        # the enclosed volume is the parallelepiped spanned by the voxel centres
        expect = abs(np.linalg.det(vol.world_from_index[:3, :3])) * 6 * 5 * 4
        assert rep.volume == pytest.approx(expect, rel=1e-9)


def test_iso_surface_cut_by_the_boundary_is_capped(tmp_path):
    # a ramp along x: the region above iso is a box from x = 4.25 to the last voxel
    a = np.broadcast_to(np.arange(10, dtype=np.float32), (6, 8, 10)).copy()
    vol = oriented(a)
    rep = voxray.export_mesh(vol, tmp_path / "ramp.stl", iso=4.25)
    assert rep.watertight
    expect = abs(np.linalg.det(vol.world_from_index[:3, :3])) * (9 - 4.25) * 7 * 5
    assert rep.volume == pytest.approx(expect, rel=1e-5)


@pytest.mark.parametrize("ext", [".stl", ".ply", ".obj"])
def test_mesh_files_load_back_with_trimesh(tmp_path, ext):
    a = label_array()
    vol = oriented(a)
    out = tmp_path / f"labels{ext}"
    rep = voxray.export_mesh(vol, out, labels=[1], label_table=TABLE)
    loaded = trimesh.load(str(out), force="mesh")
    assert len(loaded.faces) == rep.faces
    assert len(loaded.vertices) == rep.vertices
    np.testing.assert_allclose(loaded.bounds.T.reshape(-1), rep.bounds, atol=1e-5)
    assert loaded.is_watertight
    assert loaded.volume == pytest.approx(rep.volume, rel=1e-5)
    assert rep.volume == pytest.approx(abs(np.linalg.det(vol.world_from_index[:3, :3])) * (a == 1).sum(), rel=0.3)
    if ext in (".ply", ".obj"):
        colors = np.asarray(loaded.visual.vertex_colors)[:, :3]
        assert (colors == [255, 0, 0]).all()


def test_per_label_files_and_missing_labels(tmp_path):
    a = label_array()
    vol = oriented(a)
    rep = voxray.export_mesh(vol, tmp_path / "part_{label}_{name}.ply", labels=[1, 2, 9], label_table=TABLE)
    assert rep.missing == (9,)
    assert [p.label for p in rep.parts] == [1, 2]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["part_1_one.ply", "part_2_two.ply"]
    for part in rep.parts:
        loaded = trimesh.load(str(part.path), force="mesh")
        assert len(loaded.faces) == part.faces
    # label 2 fills the volume's corner: its surface is capped on the boundary voxels, closed
    assert all(p.watertight for p in rep.parts)


def test_decimation_reduces_faces_and_keeps_the_shape(tmp_path):
    r = 7.0
    vol, dist = world_sphere_volume(r)
    ball = (dist <= r).astype(np.uint8)
    labels = voxray.Volume(ball, spacing=vol.spacing, origin=vol.origin, direction=vol.direction,
                           world_from_volume=vol.world_from_volume)
    full = voxray.export_mesh(labels, tmp_path / "full.stl", labels=[1], smooth=10)
    dec = voxray.export_mesh(labels, tmp_path / "dec.stl", labels=[1], smooth=10, decimate=0.75)
    assert dec.faces <= 0.3 * full.faces
    assert dec.watertight
    assert dec.volume == pytest.approx(full.volume, rel=0.02)


# -- bad input: clear errors, nothing left behind -------------------------------------------------


def test_empty_selections_raise_and_write_nothing(tmp_path):
    a = label_array()
    vol = oriented(a)
    with pytest.raises(VoxrayError, match=r"no voxel .* range \[500, 600\].*nothing was written"):
        voxray.export_points(vol, tmp_path / "empty.las", range=(500, 600))
    with pytest.raises(VoxrayError, match="no voxel .* label 7"):
        voxray.export_points(vol, tmp_path / "empty.ply", labels=[7])
    with pytest.raises(VoxrayError, match="every voxel .* is 0"):
        voxray.export_points(oriented(np.zeros((3, 3, 3), np.uint8)), tmp_path / "zeros.xyz")
    with pytest.raises(VoxrayError, match=r"iso value 50 leaves no voxel inside .* at or above it; .* spans \[0, 4\]"):
        voxray.export_mesh(vol, tmp_path / "none.stl", iso=50)
    f = oriented(np.linspace(0, 1, 27, dtype=np.float32).reshape(3, 3, 3))
    with pytest.raises(VoxrayError, match=r"iso value 1 leaves no voxel inside .* values above it"):
        voxray.export_mesh(f, tmp_path / "none.stl", iso=1.0)
    with pytest.raises(VoxrayError, match="no voxel .* label 7, 8"):
        voxray.export_mesh(vol, tmp_path / "none.stl", labels=[7, 8])
    with pytest.raises(VoxrayError, match="no label is named 'lung'"):
        voxray.export_mesh(vol, tmp_path / "none.stl", labels=["lung"], label_table=TABLE)
    assert list(tmp_path.iterdir()) == []


def test_unsupported_extensions_list_the_supported_ones(tmp_path):
    vol = oriented(label_array())
    with pytest.raises(VoxrayError, match=r"'\.vtk' is not a supported point-cloud format; "
                                          r"use one of \.xyz, \.csv, \.pts, \.ply, \.las, \.pcd"):
        voxray.export_points(vol, tmp_path / "cloud.vtk", labels=[1])
    with pytest.raises(VoxrayError, match=r"no extension is not a supported mesh format; use one of \.stl, \.ply, \.obj"):
        voxray.export_mesh(vol, tmp_path / "mesh", labels=[1])
    with pytest.raises(VoxrayError, match=r"'\.las' is not a supported mesh format"):
        voxray.export_mesh(vol, tmp_path / "mesh.las", labels=[1])
    assert list(tmp_path.iterdir()) == []


def test_a_writer_failing_midway_leaves_no_file(tmp_path, monkeypatch):
    vol = oriented(label_array())

    def broken(tmp, cloud, volume):
        Path(tmp).write_text("x,y,z\n1,2,")
        raise OSError("disk full")

    monkeypatch.setitem(vx_export._POINT_WRITERS, ".csv", broken)
    with pytest.raises(OSError, match="disk full"):
        voxray.export_points(vol, tmp_path / "cloud.csv", labels=[1])
    assert list(tmp_path.iterdir()) == []
    # an existing file is not touched by a failed export
    (tmp_path / "cloud.csv").write_text("old")
    with pytest.raises(OSError):
        voxray.export_points(vol, tmp_path / "cloud.csv", labels=[1])
    assert [p.name for p in tmp_path.iterdir()] == ["cloud.csv"] and (tmp_path / "cloud.csv").read_text() == "old"


def test_bad_options_name_the_problem(tmp_path):
    vol = oriented(label_array())
    with pytest.raises(VoxrayError, match="either range or labels"):
        voxray.export_points(vol, tmp_path / "a.ply", range=(0, 1), labels=[1])
    with pytest.raises(VoxrayError, match="jitter='edge'"):
        voxray.export_points(vol, tmp_path / "a.ply", jitter="edge")
    with pytest.raises(VoxrayError, match="is a name; give a label table"):
        voxray.export_points(vol, tmp_path / "a.ply", labels=["liver"])
    with pytest.raises(VoxrayError, match=r"give iso=VALUE .* or labels="):
        voxray.export_mesh(vol, tmp_path / "a.stl")
    with pytest.raises(VoxrayError, match="decimate=1.0"):
        voxray.export_mesh(vol, tmp_path / "a.stl", labels=[1], decimate=1.0)
    with pytest.raises(VoxrayError, match="folder .* does not exist"):
        voxray.export_points(vol, tmp_path / "no" / "such" / "a.ply", labels=[1])
    assert list(tmp_path.iterdir()) == []


# -- the command line ----------------------------------------------------------------------------


def run_cli(*args: str):
    from typer.testing import CliRunner

    from voxray.cli import app

    return CliRunner().invoke(app, [str(a) for a in args])


def test_cli_export_points_and_mesh(tmp_path):
    frog = REPO / "examples" / "data" / "frogtissue.mhd"
    colors = REPO / "examples" / "data" / "colorfile.txt"
    res = run_cli("export", "points", frog, "-o", tmp_path / "out" / "heart.pcd", "--label", "heart",
                  "--labels", colors, "--subsample", "10")
    assert res.exit_code == 0, res.output
    n = int(res.output.split("(")[1].split()[0])
    assert n == math.ceil(int((voxray.read(frog).array == 6).sum()) / 10)
    assert (tmp_path / "out" / "heart.pcd").read_text().count("\n") == n + 11

    res = run_cli("export", "mesh", frog, "-o", tmp_path / "frog_{name}.stl", "--label", "2,6", "--labels", colors,
                  "--smooth", "5")
    assert res.exit_code == 0, res.output
    assert "label 6 (heart)" in res.output and "watertight" in res.output
    assert "deprecated" not in res.output
    assert sorted(p.name for p in tmp_path.glob("*.stl")) == ["frog_brain.stl", "frog_heart.stl"]
    # The old spellings (--labels IDS, --colors FILE) still work, and say what to write instead.
    old = run_cli("export", "mesh", frog, "-o", tmp_path / "old" / "frog_{name}.stl", "--labels", "2,6", "--colors", colors,
                  "--smooth", "5")
    assert old.exit_code == 0, old.output
    assert "use --label 2,6" in old.output and "--colors is deprecated" in old.output
    for name in ("frog_brain.stl", "frog_heart.stl"):
        assert (tmp_path / "old" / name).read_bytes() == (tmp_path / name).read_bytes()


def test_cli_errors_leave_nothing(tmp_path):
    frog = REPO / "examples" / "data" / "frogtissue.mhd"
    res = run_cli("export", "points", frog, "-o", tmp_path / "new" / "x.ply", "--range", "300", "400")
    assert res.exit_code == 2 and "error:" in res.output and "nothing was written" in res.output
    res = run_cli("export", "mesh", frog, "-o", tmp_path / "new" / "x.3mf", "--label", "2")
    assert res.exit_code == 2 and "use one of .stl, .ply, .obj" in res.output
    res = run_cli("export", "mesh", frog, "-o", tmp_path / "x.stl", "--iso", "1", "--label", "2")
    assert res.exit_code == 2 and "one of the two" in res.output
    assert list(tmp_path.iterdir()) == []  # not even the folder "new"


def test_ambiguous_faces_give_closed_manifold_surfaces(tmp_path):
    # Random 0/1 voxels: full of faces with alternating corners, where marching cubes' saddle test
    # ties exactly at a 0.5 level. Every surface must still be watertight (each edge in two faces).
    noise = (np.random.default_rng(7).random((14, 15, 16)) < 0.5).astype(np.uint8)
    vol = oriented(noise)
    by_label = voxray.export_mesh(vol, tmp_path / "noise.ply", labels=[1])
    by_iso = voxray.export_mesh(vol, tmp_path / "noise.stl", iso=0.5)
    for rep in (by_label, by_iso):
        assert rep.faces > 1000 and rep.watertight
        # the enclosed volume is that of the voxels' share of the box, roughly
        box = abs(np.linalg.det(vol.world_from_index[:3, :3])) * 13 * 14 * 15
        assert 0.3 * box < rep.volume < 0.7 * box


def test_frog_organs_are_watertight(tmp_path):
    # spleen (14) and label 16 gave non-manifold edges with a plain 0.5 level
    frog = voxray.read(REPO / "examples" / "data" / "frogtissue.mhd")
    rep = voxray.export_mesh(frog, tmp_path / "frog.stl", labels=[14, 16])
    assert [p.label for p in rep.parts] == [14, 16]
    assert all(p.watertight for p in rep.parts)
    spleen = rep.parts[0]
    voxels = int((frog.array == 14).sum()) * 1.5  # spacing 1 x 1 x 1.5
    assert spleen.volume == pytest.approx(voxels, rel=0.05)
