"""voxray CPU engine vs VTK's vtkFixedPointVolumeRayCastMapper: same scenes, same run.

Usage (from the repository root)::

    .venv/bin/python bench/run.py                       # full: 10 frames, 512x512, all scenes
    .venv/bin/python bench/run.py --quick               # smoke run: 3 frames, 256x256
    .venv/bin/python bench/run.py --scenes ct-composite frog --frames 5 --size 384

Each scene is rendered by both renderers with the same data, transfer functions, camera path,
sample distance and image size. Camera path: VTK's ResetCamera on the volume bounds, Azimuth(30),
Elevation(20), OrthogonalizeViewUp, then Azimuth(36) before every further frame. voxray gets the
same camera (Camera.looking_at(bounds, azimuth=30, elevation=20), then .azimuth(36) per frame),
checked against the camera VTK returns. Sample distance: 1 voxel (the smallest spacing, in world
units), VTK's AutoAdjustSampleDistances off; opacity unit distance: the mean voxel spacing; the
scene's interpolation (nearest or linear) on both. A full run is the matrix of issue 27: every
scene at 512x512 and a few also at 256x256 and 1024x1024 (``SIZE_SWEEP``), one row per cell.

Every (scene, renderer) runs in its own subprocess, one after the other (never in parallel: timings),
so that peak RSS (``resource.getrusage``) is per renderer. A third subprocess renders the converged
reference: voxray at sample distance 0.1 voxel, at the camera of the last frame. The image error of
each renderer is the mean absolute difference of its last frame against that reference, over RGB,
in 1/255 units, over all pixels and over the "foreground" (pixels where either image is not black).

See bench/README.md for the scenes and how to read the table.
"""

from __future__ import annotations

import argparse
import datetime
import hashlib
import json
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, "tests"))  # vtk_reference.py lives there

DATA = os.environ.get("VOXRAY_DATA") or os.path.join(ROOT, "tests", "data")

AZIMUTH0, ELEVATION0, ORBIT_STEP = 30.0, 20.0, 36.0
REF_FACTOR = 0.1  # reference sample distance, in voxels


# ============================================================================ data
def _synthetic_blobs(n: int = 256, seed: int = 20240601) -> np.ndarray:
    """Smooth Gaussian blobs in a spherical shell 0.6 < r < 0.9 (r in units of the half-size).

    Deterministic (seeded numpy). 80 blobs with centres in the shell, sigma 0.04..0.12 half-sizes,
    amplitude 0.4..1; each blob is evaluated separably inside its 3.5-sigma box. The sum is
    multiplied by a shell window with 0.03-wide linear edges, normalised to max 1. float32, (n, n, n).
    """
    rng = np.random.default_rng(seed)
    h = (n - 1) / 2.0
    c = (np.arange(n, dtype=np.float32) - h) / h  # [-1, 1] along each axis
    out = np.zeros((n, n, n), np.float32)
    nblob = 80
    dirs = rng.normal(size=(nblob, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    radii = rng.uniform(0.62, 0.88, nblob)
    sigmas = rng.uniform(0.04, 0.12, nblob)
    amps = rng.uniform(0.4, 1.0, nblob)
    for d, r, s, a in zip(dirs, radii, sigmas, amps):
        ctr = d * r  # (x, y, z)
        sl, g = [], []
        for ax in range(3):
            lo = max(0, int(np.floor((ctr[ax] - 3.5 * s) * h + h)))
            hi = min(n, int(np.ceil((ctr[ax] + 3.5 * s) * h + h)) + 1)
            sl.append(slice(lo, hi))
            g.append(np.exp(-0.5 * ((c[lo:hi] - ctr[ax]) / s) ** 2).astype(np.float32))
        gx, gy, gz = g
        out[sl[2], sl[1], sl[0]] += a * gz[:, None, None] * gy[None, :, None] * gx[None, None, :]
    zz, yy, xx = np.meshgrid(c, c, c, indexing="ij", sparse=True)
    r = np.sqrt(xx * xx + yy * yy + zz * zz)
    w = np.clip((r - 0.6) / 0.03, 0, 1) * np.clip((0.9 - r) / 0.03, 0, 1)
    out *= w.astype(np.float32)
    out /= out.max()
    return np.ascontiguousarray(out, dtype=np.float32)


def _mni152():
    """MNI152 T1 1 mm template from nilearn, as uint8 (nz, ny, nx) = (189, 233, 197)."""
    from nilearn.datasets import load_mni152_template

    img = load_mni152_template(resolution=1)
    a = np.asanyarray(img.dataobj)
    if tuple(a.shape) != (197, 233, 189):
        raise RuntimeError(f"MNI152 template has shape {a.shape}, expected (197, 233, 189)")
    aff = np.asarray(img.affine, float)
    if not np.allclose(aff[:3, :3], np.diag(np.diag(aff[:3, :3]))) or np.any(np.diag(aff)[:3] <= 0):
        raise RuntimeError(f"MNI152 affine is not diagonal-positive: {aff}")
    if a.dtype != np.uint8:
        a = a.astype(np.float64)
        lo, hi = float(a.min()), float(a.max())
        a = np.round((a - lo) / (hi - lo) * 255.0).astype(np.uint8)
    arr = np.ascontiguousarray(np.transpose(a, (2, 1, 0)))  # nibabel (x, y, z) -> (z, y, x)
    spacing = tuple(float(s) for s in np.diag(aff)[:3])
    origin = tuple(float(o) for o in aff[:3, 3])
    return arr, spacing, origin


def _read(path, stored=False):
    import voxray

    v = voxray.read(path)
    # Direction dropped (see `data_direction`): the fixed-point mapper ignores it, so both
    # renderers get the raw array with spacing and origin only.
    if stored:
        return np.ascontiguousarray(v.stored_array), tuple(v.spacing), tuple(v.origin), v.rescale
    return np.ascontiguousarray(v.array), tuple(v.spacing), tuple(v.origin)


def data_direction(key: str):
    """The direction matrix of an oriented data key (None: identity). The fixed-point mapper
    ignores an image's direction, so VTK gets it, with the origin, as the vtkVolume's user matrix
    (``vtk_render(direction_as_user_matrix=True)``), which places the same world scene."""
    if key != "stroke-oriented":
        return None
    import voxray

    return np.asarray(voxray.read(os.path.join(DATA, DATA_FILES[key])).direction, float)


def _cache_path(name: str) -> str:
    """Where a generated field is kept between the subprocesses of a run (and between runs)."""
    d = os.path.join(tempfile.gettempdir(), "voxray-bench-cache")
    os.makedirs(d, exist_ok=True)
    return os.path.join(d, name + ".npy")


def _voronoi_labels(shape, ids, fill, seed, coarse=2):
    """A label field like a segmented atlas: Voronoi regions of ``len(ids)`` seeds, the seed
    regions numbered with ``ids``, inside an ellipsoid holding ``fill`` of the box (0 outside).

    Deterministic (seeded numpy). The regions are built on a grid ``coarse`` times coarser (scipy's
    exact Euclidean distance transform gives each cell its nearest seed) and upsampled by
    repetition, so a region boundary is a staircase of ``coarse`` voxels, like a resampled atlas.
    """
    from scipy.ndimage import distance_transform_edt

    rng = np.random.default_rng(seed)
    nz, ny, nx = shape
    small = tuple(-(-n // coarse) for n in shape)
    # Semi-axes (as fractions of the half-sizes) that give the ellipsoid `fill` of the box.
    f = (fill * 6.0 / np.pi) ** (1.0 / 3.0)
    marks = np.zeros(small, np.int32)
    seeds = []
    while len(seeds) < len(ids):
        u = rng.uniform(-1.0, 1.0, 3)
        if (u * u).sum() <= 1.0:
            seeds.append(tuple(int((u[a] * f * 0.5 + 0.5) * (small[a] - 1)) for a in range(3)))
    for n, (z, y, x) in enumerate(seeds):
        marks[z, y, x] = n + 1
    _, (iz, iy, ix) = distance_transform_edt(marks == 0, return_indices=True)
    region = marks[iz, iy, ix] - 1
    del iz, iy, ix
    region = np.repeat(np.repeat(np.repeat(region, coarse, 0), coarse, 1), coarse, 2)[:nz, :ny, :nx]
    lut = np.asarray(ids)
    out = lut[region].astype(np.uint8 if lut.max() < 256 else np.uint16)
    zz, yy, xx = np.meshgrid(*((np.arange(n) - (n - 1) / 2.0) / ((n - 1) / 2.0 * f) for n in shape),
                             indexing="ij", sparse=True)
    out[(zz * zz + yy * yy + xx * xx) > 1.0] = 0
    return np.ascontiguousarray(out)


def _generated(name, build):
    path = _cache_path(name)
    if os.path.exists(path):
        return np.load(path)
    arr = build()
    tmp = path + f".{os.getpid()}.npy"
    np.save(tmp, arr)
    os.replace(tmp, path)
    return arr


def atlas142():
    """The issue's brain-atlas stand-in: 318x388x310 uint8, 142 labels (ids 1..142), 0.5 mm,
    36% of the voxels non-zero."""
    arr = _generated("atlas142-v1", lambda: _voronoi_labels((310, 388, 318), np.arange(1, 143), 0.36, 142))
    return arr, (0.5, 0.5, 0.5), (0.0, 0.0, 0.0)


def sparse_labels():
    """1200 sparse label ids (drawn from 1..60000 without repeats) as Voronoi regions filling a
    third of a 256^3 uint16 field, unit spacing: a table that spans 60000 ids, 2% of them used."""
    def build():
        ids = np.sort(np.random.default_rng(1200).choice(np.arange(1, 60001), 1200, replace=False))
        return _voronoi_labels((256, 256, 256), ids, 0.33, 1201)

    return _generated("sparse1200-v1", build), (1.0, 1.0, 1.0), (0.0, 0.0, 0.0)


DATA_FILES = {
    "ct": "ct-avm/CT_AVM.nii.gz",
    "frog": "vtk-frogtissue-labels/frogtissue.mhd",
    "headsq": "vtk-headsq-ct/quarter.nhdr",
    "headmr": "vtk-headmr/HeadMRVolume.mhd",
    "ironprot": "vtk-ironprot/ironProt.vtk",
    "stroke": "stroke-mri/T1.nii.gz",
    "stroke-oriented": "stroke-mri/T1.nii.gz",
}


def load_stored(key: str):
    """(array, spacing, origin, (slope, intercept)): the data as ``voxray.read`` keeps it. The CT
    file holds bytes with ``scl_slope`` = 2.2086, which voxray keeps as bytes with a rescale; its
    values (``load_data``) are what SimpleITK decodes, float32."""
    if key == "ct":
        return _read(os.path.join(DATA, DATA_FILES[key]), stored=True)
    return (*load_data(key), (1.0, 0.0))


def load_data(key: str):
    """(array (nz, ny, nx), spacing, origin) for a data key (see `data_direction`)."""
    if key == "synth":
        return _synthetic_blobs(), (1.0, 1.0, 1.0), (0.0, 0.0, 0.0)
    if key == "mni":
        return _mni152()
    if key == "ct16":
        # A 16-bit CT: the CT's decoded values x 100 as uint16 (0..56320).
        arr, spacing, origin = _read(os.path.join(DATA, DATA_FILES["ct"]))
        return np.ascontiguousarray(np.round(arr * 100.0).astype(np.uint16)), spacing, origin
    if key == "d99":
        # Integer ids stored as float32 in the file; atlases like it are usually uint16.
        arr, spacing, origin = _read(os.path.join(DATA, "d99-macaque-atlas", "D99_atlas_v2.0_right.nii.gz"))
        return np.ascontiguousarray(arr.astype(np.uint16)), spacing, origin
    if key == "atlas142":
        return atlas142()
    if key == "sparse1200":
        return sparse_labels()
    if key in DATA_FILES:
        return _read(os.path.join(DATA, DATA_FILES[key]))
    raise KeyError(key)


def frog_labels():
    """The frog LabelTable (colorfile.txt, opacity 0.25, stray ids hidden) and its VTK label dict."""
    return label_table("frog")


def label_table(key: str):
    """(voxray LabelTable, VTK label dict {id: rgba}) of a label data key: the frog's colour file
    (stray ids hidden); every other atlas from the fallback palette (no colour file: each id
    present gets the table's golden-angle hue). Opacity 0.25, label 0 transparent."""
    import voxray

    if key == "frog":
        table = voxray.LabelTable.from_colorfile(
            os.path.join(DATA, "vtk-frogtissue-labels", "colorfile.txt"), opacity=0.25, missing="hide"
        )
        ids = table.labels()
    else:
        table = voxray.LabelTable({}, opacity=0.25, missing="color")
        arr = load_data(key)[0]
        ids = [int(i) for i in np.flatnonzero(np.bincount(arr.ravel()))]
    labels = {}
    for lab in ids:
        # An id the table lacks is drawn with its fallback colour at the table's opacity.
        rgba = table.rgba(lab) if lab in table.labels() else (*table.fallback_color(lab), table.default_opacity)
        if rgba[3] > 0:
            labels[lab] = rgba
    return table, labels


# ============================================================================ scenes
# Transfer functions: (x, r, g, b) colour nodes and (x, a) opacity nodes, VTK semantics.
SYNTH_TF = dict(
    color_points=[(0.0, 0.35, 0.35, 0.35), (0.5, 0.8, 0.6, 0.4), (1.0, 1.0, 0.55, 0.1)],  # grey -> orange
    opacity_points=[(0.15, 0.0), (1.0, 0.35)],
)
MNI_TF = dict(
    color_points=[(0, 0, 0, 0), (110, 0.45, 0.4, 0.38), (170, 0.85, 0.7, 0.65), (230, 1.0, 0.97, 0.92), (255, 1, 1, 1)],
    opacity_points=[(90, 0.0), (160, 0.04), (230, 0.25), (255, 0.3)],
)
CT_TF = dict(
    color_points=[(0, 0, 0, 0), (90, 0.6, 0.3, 0.2), (300, 1.0, 0.85, 0.7), (563.2, 1, 1, 1)],
    opacity_points=[(70, 0.0), (120, 0.02), (300, 0.1), (450, 0.6), (563.2, 0.8)],
)
CT16_TF = {k: [(x * 100.0, *rest) for x, *rest in v] for k, v in CT_TF.items()}
HEADSQ_TF = dict(  # headsq: air 0, skin ~500-1000, bone 1150+ (the VTK examples' ramps)
    color_points=[(0, 0, 0, 0), (500, 0.55, 0.25, 0.15), (1150, 1.0, 0.9, 0.8), (3926, 1, 1, 1)],
    opacity_points=[(500, 0.0), (1000, 0.05), (1150, 0.3), (3926, 0.85)],
)
MR_TF = dict(  # HeadMR and ironProt (uint8 0..255)
    color_points=[(0, 0, 0, 0), (64, 0.8, 0.5, 0.3), (128, 0.9, 0.8, 0.6), (255, 1, 1, 1)],
    opacity_points=[(40, 0.0), (90, 0.05), (160, 0.2), (255, 0.4)],
)

SCENES = {}
for _key, _tf, _title in (("synth", SYNTH_TF, "synthetic blobs 256^3 f32"),
                          ("mni", MNI_TF, "MNI152 T1 197x233x189 u8"),
                          ("ct", CT_TF, "CT_AVM 256x242x154 u8 + rescale")):
    SCENES[f"{_key}-composite"] = dict(data=_key, title=_title, blend="composite", shade=False, tf=_tf)
    SCENES[f"{_key}-mip"] = dict(data=_key, title=_title, blend="mip", shade=False, tf=_tf)
    SCENES[f"{_key}-shaded"] = dict(data=_key, title=_title, blend="composite", shade=True, tf=_tf)
SCENES["ct-composite-nearest"] = dict(SCENES["ct-composite"], interpolation="nearest")
# Frog: VTK gets the label plateaus of vtk_reference._label_points (interpolate-first, linear);
# "frog" gives voxray exactly those TF nodes (identical work), "frog-labeltable" gives voxray the
# LabelTable (its label path, classify-first) against the same VTK render.
SCENES["frog"] = dict(data="frog", title="frog labels 500x470x136 u8", blend="composite", shade=False, tf="labels")
SCENES["frog-labeltable"] = dict(data="frog", title="frog labels, voxray LabelTable", blend="composite",
                                 shade=False, tf="labeltable")
# The widened matrix (issue 27). Every label scene in both interpolations, each renderer with its
# label path: voxray the LabelTable (nearest: one voxel per sample; linear: classify-first),
# VTK the label plateaus with the same interpolation (nearest: the same picture; linear: VTK
# interpolates the ids first, so its picture differs at region boundaries).
for _key, _title in (("frog", "frog labels 500x470x136 u8, 16 labels"),
                     ("d99", "D99 atlas 275x347x245 u16, 365 labels, 0.25 mm"),
                     ("atlas142", "atlas stand-in 318x388x310 u8, 142 labels, 0.5 mm, 36% non-zero"),
                     ("sparse1200", "label field 256^3 u16, 1200 sparse ids in 1..60000")):
    for _interp in ("nearest", "linear"):
        SCENES[f"{_key}-{_interp}"] = dict(data=_key, title=_title, blend="composite", shade=False, tf="labeltable",
                                            interpolation=_interp)
for _key, _tf, _title in (("headsq", HEADSQ_TF, "headsq CT 64x64x93 i16, 3.2x3.2x1.5"),
                          ("ct16", CT16_TF, "CT_AVM as u16 (values x 100)"),
                          ("headmr", MR_TF, "HeadMR 48x62x42 u8 (.mhd), 4 mm"),
                          ("ironprot", MR_TF, "ironProt 68^3 u8"),
                          ("stroke", MNI_TF, "stroke T1 124x160x140 u8"),
                          ("stroke-oriented", MNI_TF, "stroke T1 with its oblique direction")):
    SCENES[f"{_key}-composite"] = dict(data=_key, title=_title, blend="composite", shade=False, tf=_tf)
SCENES["headsq-mip"] = dict(SCENES["headsq-composite"], blend="mip")
SCENES["headsq-shaded"] = dict(SCENES["headsq-composite"], shade=True)
DEFAULT_SCENES = list(SCENES)
# The cells of the matrix: every scene at the default size, and these also at 256^2 and 1024^2.
SIZE_SWEEP = ["ct-composite", "ct-mip", "frog-nearest", "d99-nearest", "d99-linear"]
QUICK_SCENES = ["ct-composite", "ct-composite-nearest", "frog-nearest", "frog-linear", "d99-nearest",
                "headsq-composite", "stroke-oriented-composite", "sparse1200-nearest"]


def scene_interpolation(scene) -> str:
    return scene.get("interpolation", "linear")


def opacity_unit_distance(spacing) -> float:
    """The opacity unit distance both renderers get: the mean voxel spacing (as VTK's harness
    sets it), so that a label's opacity is per voxel whatever the spacing."""
    return float(sum(spacing) / 3.0)


def scene_tf(scene):
    """Returns (vtk kwargs, voxray kwargs) for the scene's classification."""
    import voxray

    tf = scene["tf"]
    if isinstance(tf, dict):
        vk = dict(color_points=tf["color_points"], opacity_points=tf["opacity_points"])
        xk = dict(color=voxray.ColorTF(tf["color_points"]), opacity=voxray.OpacityTF(tf["opacity_points"]))
        return vk, xk
    from vtk_reference import _label_points

    table, labels = label_table(scene["data"])
    vk = dict(labels=labels)
    if tf == "labels":
        cpts, opts = _label_points(labels)
        xk = dict(color=voxray.ColorTF(cpts), opacity=voxray.OpacityTF(opts))
    else:
        xk = dict(labels=table)
    return vk, xk


# ============================================================================ worker
def _status_mib(field: str):
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024.0  # kB
    except OSError:
        pass
    return None


def _rss_mib() -> float:
    """Peak RSS: VmHWM (reset after loading, see _reset_peak), else ru_maxrss (whole process)."""
    hwm = _status_mib("VmHWM")
    return hwm if hwm is not None else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _reset_peak() -> float:
    """Resets the peak-RSS mark to the current RSS (Linux clear_refs 5); returns the current RSS.

    So the peak reported after rendering is the render's own peak on top of the loaded data,
    not the transient peak of loading/generating it. Without clear_refs it stays the process peak.
    """
    import gc

    gc.collect()
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        pass
    now = _status_mib("VmRSS")
    return now if now is not None else _rss_mib()


def _cam_dict(cam):
    return dict(position=list(cam.position), focal_point=list(cam.focal_point), view_up=list(cam.view_up),
                view_angle=float(cam.view_angle))


def worker(name: str, renderer: str, frames: int, size: int, out_npy: str) -> dict:
    import voxray

    scene = SCENES[name]
    t0 = time.perf_counter()
    # voxray renders the data as voxray.read keeps it (the CT: its bytes and their rescale). VTK
    # gets the decoded values, as SimpleITK gives them, unless VOXRAY_BENCH_VTK_STORED=1
    # (--vtk-stored): then the stored integers too, with the transfer functions' nodes moved into
    # stored units (what a vtkNIFTIImageReader user, who gets the bytes, would do).
    vtk_stored = os.environ.get("VOXRAY_BENCH_VTK_STORED") == "1"
    if renderer != "vtk" or vtk_stored:
        arr, spacing, origin, rescale = load_stored(scene["data"])
    else:
        (arr, spacing, origin), rescale = load_data(scene["data"]), (1.0, 0.0)
    direction = data_direction(scene["data"])
    load_s = time.perf_counter() - t0
    sd = float(min(spacing))
    unit = opacity_unit_distance(spacing)
    interpolation = scene_interpolation(scene)
    vk, xk = scene_tf(scene)
    if renderer == "vtk" and rescale != (1.0, 0.0):
        slope, intercept = rescale
        vk = {k: [((p[0] - intercept) / slope, *p[1:]) for p in v] for k, v in vk.items()}
    res = dict(scene=name, renderer=renderer, sample_distance=sd, load_s=load_s, dims=list(arr.shape[::-1]),
               dtype=str(arr.dtype), rescale=list(rescale), opacity_unit_distance=unit, interpolation=interpolation,
               oriented=direction is not None)
    rss_before = _reset_peak()
    if renderer == "vtk":
        import vtk_reference
        from vtk_reference import vtk_render

        # vtk_render times each frame with time.perf_counter(); give it a clock that also records
        # the process CPU time (all threads) at the same instants, for the CPU-time columns.
        class _Clock:
            marks = []

            @staticmethod
            def perf_counter():
                w, c = time.perf_counter(), time.process_time()
                _Clock.marks.append(c)
                return w

        vtk_reference.time = _Clock
        out = vtk_render(arr, spacing=spacing, origin=origin, direction=direction, blend=scene["blend"],
                         interpolation=interpolation, shade=scene["shade"], sample_distance=sd,
                         opacity_unit_distance=unit, direction_as_user_matrix=direction is not None,
                         azimuth=AZIMUTH0, elevation=ELEVATION0, size=(size, size), mapper="fixed",
                         frames=frames, orbit_step_deg=ORBIT_STEP, **vk)
        seconds = list(out["seconds"])
        m = _Clock.marks
        cpu = [m[2 * k + 1] - m[2 * k] for k in range(frames)] if len(m) == 2 * frames else None
        image = np.clip(np.round(out["image"] * 255.0), 0, 255).astype(np.uint8)
        cam = {k: list(v) if isinstance(v, tuple) else v for k, v in out["camera"].items()
               if k in ("position", "focal_point", "view_up", "view_angle")}
        res.update(window=out["window"], gl_renderer=out["gl_renderer"])
    else:
        vol = voxray.Volume(arr, spacing=spacing, origin=origin, direction=direction, rescale_slope=rescale[0],
                            rescale_intercept=rescale[1])
        cam = voxray.Camera.looking_at(vol.bounds, aspect=1.0, azimuth=AZIMUTH0, elevation=ELEVATION0)
        # backend="cpu": this is the CPU engine's benchmark. ("auto" would also probe for a GPU on
        # the first frame, which loads the Vulkan drivers: ~50 MiB of RSS and a slower first frame.)
        common = dict(blend=scene["blend"], interpolation=interpolation, shade=scene["shade"], size=(size, size),
                      opacity_unit_distance=unit,
                      background=(0.0, 0.0, 0.0), backend="cpu", **xk)
        if renderer == "voxray":
            seconds, cpu = [], []
            for k in range(frames):
                if k:
                    cam.azimuth(ORBIT_STEP)
                t, c = time.perf_counter(), time.process_time()
                img = voxray.render(vol, camera=cam, sample_distance=sd, **common)
                seconds.append(time.perf_counter() - t)
                cpu.append(time.process_time() - c)
            # Alternative construction, for the report: looking_at with the summed azimuth.
            alt = voxray.Camera.looking_at(vol.bounds, aspect=1.0, azimuth=AZIMUTH0 + ORBIT_STEP * (frames - 1),
                                           elevation=ELEVATION0)
            res["camera_looking_at_summed"] = _cam_dict(alt)
        else:  # "ref": the converged reference at the last frame's camera
            for _ in range(1, frames):
                cam.azimuth(ORBIT_STEP)
            t = time.perf_counter()
            img = voxray.render(vol, camera=cam, sample_distance=sd * REF_FACTOR, **common)
            seconds, cpu = [time.perf_counter() - t], None
        image = np.asarray(img)
        cam = _cam_dict(cam)
    res.update(seconds=seconds, cpu_seconds=cpu, camera=cam, rss_before_mib=rss_before, rss_peak_mib=_rss_mib(),
               voxray_path=os.path.dirname(voxray.__file__), loadavg=os.getloadavg()[0])
    np.save(out_npy, image)
    return res


# ============================================================================ driver
def run_worker(name, renderer, frames, size, tmp, timeout):
    npy = os.path.join(tmp, f"{name}.{size}.{renderer}.npy")
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", name, renderer, str(frames), str(size), npy]
    try:
        # One BLAS thread: numpy's OpenBLAS threads otherwise keep spinning after the data is
        # generated and steal a core from whichever renderer runs next (both get the same).
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    except subprocess.TimeoutExpired:
        return dict(error=f"timed out after {timeout} s"), None
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    if p.returncode != 0 or not lines:
        tail = (p.stderr or p.stdout or "").strip().splitlines()[-3:]
        return dict(error=f"exit {p.returncode}: " + " | ".join(tail)), None
    return json.loads(lines[-1]), np.load(npy)


def expects_same_picture(scene) -> bool:
    """Whether voxray and VTK classify alike in this scene, so their pictures must agree: not for
    a LabelTable drawn linearly (voxray classifies the 8 corners first; VTK interpolates the ids
    and classifies the blend, which gives other colours at region boundaries: only the covered
    pixels must agree there)."""
    return not (scene["tf"] == "labeltable" and scene_interpolation(scene) == "linear")


def picture_check(a, b, same: bool, vtk_vs_ref=None):
    """(verdict, foreground IoU, fg error) of voxray's last frame `a` against VTK's `b`.

    Coverage: the IoU of the pixels each draws (any RGB channel above 8/255, so that faint edge
    pixels do not decide it) must be at least 0.9. Colour (only where the classifications agree,
    `same`): the mean |RGB diff| over the pixels either draws must be at most 8/255, or at most
    VTK's own error against the converged reference (`vtk_vs_ref`, fg) plus 2/255: then the two
    pictures differ by what VTK's fixed-point sampling changes, not by voxray's."""
    fa, fb = a[..., :3].max(axis=-1) > 8, b[..., :3].max(axis=-1) > 8
    union = (fa | fb).sum()
    iou = float((fa & fb).sum() / union) if union else 1.0
    _, fg = img_err(a, b)
    colour_ok = not same or fg <= 8.0 or (vtk_vs_ref is not None and fg <= vtk_vs_ref + 2.0)
    ok = iou >= 0.9 and colour_ok
    return ("same picture" if ok else "DIFFERENT PICTURE") + ("" if same else " (coverage only)"), iou, fg


def img_err(a, ref):
    """Mean |a - ref| over RGB in 1/255 units: (all pixels, foreground pixels)."""
    d = np.abs(a[..., :3].astype(np.int32) - ref[..., :3].astype(np.int32))
    fg = (a[..., :3].max(axis=-1) > 0) | (ref[..., :3].max(axis=-1) > 0)
    return float(d.mean()), float(d[fg].mean()) if fg.any() else 0.0


def _ms(sec):
    ms = [s * 1000.0 for s in sec]
    return statistics.median(ms), min(ms), max(ms)


def _fmt_ms(sec):
    if not sec:
        return "n/a"
    med, lo, hi = _ms(sec)
    return f"{med:.0f} ({lo:.0f}, {hi:.0f})"


def _cam_diff(a, b):
    return max(max(abs(x - y) for x, y in zip(a[k], b[k])) for k in ("position", "focal_point", "view_up"))


def machine_info():
    model = "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return dict(nproc=os.cpu_count(), cpu=model, python=platform.python_version(), platform=platform.platform())


def code_state() -> str:
    """git HEAD, dirty files, and the built extension's mtime (the code changes while we run)."""
    parts = []
    try:
        head = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
        dirty = subprocess.run(["git", "-C", ROOT, "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True)
        parts.append(f"git {head.stdout.strip()}")
        n = len([ln for ln in dirty.stdout.splitlines() if ln.strip()])
        parts.append(f"{n} modified tracked files" if n else "clean")
    except OSError:
        parts.append("git unavailable")
    try:
        import voxray._core as core

        parts.append("_core built " + datetime.datetime.fromtimestamp(os.path.getmtime(core.__file__))
                     .astimezone().isoformat(timespec="seconds"))
    except Exception:
        pass
    return ", ".join(parts)


def _pool(a: dict, b: dict) -> dict:
    """Two rounds of one renderer on one scene as one result: all frames, the larger peak RSS."""
    out = dict(b)
    for key in ("seconds", "cpu_seconds"):
        out[key] = list(a.get(key) or []) + list(b.get(key) or [])
    out["rss_peak_mib"] = max(a["rss_peak_mib"], b["rss_peak_mib"])
    out["rss_before_mib"] = min(a["rss_before_mib"], b["rss_before_mib"])
    out["loadavg"] = (a["loadavg"] + b["loadavg"]) / 2
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="smoke run: a subset of the scenes (" + " ".join(QUICK_SCENES) + "), 3 frames, 256x256")
    ap.add_argument("--frames", type=int, default=None, help="frames per scene (default 10, --quick 3)")
    ap.add_argument("--size", type=int, default=None, help="image width = height (default 512, --quick 256)")
    ap.add_argument("--no-sweep", action="store_true",
                    help="leave out the size sweep (" + " ".join(SIZE_SWEEP) + " also at 256^2 and 1024^2), "
                         "which a full run (no --scenes, no --quick) adds")
    ap.add_argument("--scenes", nargs="+", default=None, choices=DEFAULT_SCENES, metavar="SCENE",
                    help="subset of: " + " ".join(DEFAULT_SCENES))
    ap.add_argument("--no-vtk", action="store_true", help="voxray only")
    ap.add_argument("--no-ref", action="store_true", help="skip the converged reference (no image errors)")
    ap.add_argument("--save-images", metavar="DIR", default=None, help="keep the last frames as .npy/.png here")
    ap.add_argument("--json", metavar="FILE", default=None, help="also write all raw results as JSON")
    ap.add_argument("--rounds", type=int, default=1,
                    help="per scene, run voxray and VTK alternately this many times and pool their frames "
                         "(default 1): on a noisy machine the load then falls on both renderers alike")
    ap.add_argument("--timeout", type=float, default=1800.0, help="per-subprocess timeout in seconds")
    ap.add_argument("--no-snapshot", action="store_true",
                    help="import voxray from the tree in each subprocess instead of a copy frozen at the start")
    ap.add_argument("--vtk-stored", action="store_true",
                    help="give VTK the stored integers of rescaled data (the CT's bytes) with the transfer "
                         "functions moved into stored units, as voxray renders them; default: the decoded floats")
    ap.add_argument("--worker", nargs=5, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.vtk_stored:
        os.environ["VOXRAY_BENCH_VTK_STORED"] = "1"

    if args.worker:
        name, renderer, frames, size, npy = args.worker
        print(json.dumps(worker(name, renderer, int(frames), int(size), npy)))
        return 0

    frames = args.frames or (3 if args.quick else 10)
    size = args.size or (256 if args.quick else 512)
    names = args.scenes or (QUICK_SCENES if args.quick else DEFAULT_SCENES)
    cells = [(n, size) for n in names]
    if not (args.scenes or args.quick or args.no_sweep):
        cells += [(n, s) for s in (256, 1024) for n in SIZE_SWEEP if s != size]

    import voxray

    vtk_ok, vtk_why = (False, "--no-vtk given") if args.no_vtk else __import__("vtk_reference").vtk_available()
    info = machine_info()
    print(f"voxray {voxray.__version__} | {info['nproc']} CPUs, {info['cpu']} | Python {info['python']}")
    print(f"code: {code_state()}")
    print(f"date {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}")
    print(f"command: {' '.join([sys.executable] + sys.argv)}")
    rounds = f" x {args.rounds} rounds (voxray and VTK alternating, frames pooled)" if args.rounds > 1 else ""
    print(f"settings: {frames} frames{rounds}, {len(cells)} cells, orbit ResetCamera+Az{AZIMUTH0:g}+El{ELEVATION0:g} "
          f"then +{ORBIT_STEP:g} deg azimuth/frame; both renderers: sample distance 1 voxel (the smallest spacing, "
          f"AutoAdjustSampleDistances off), opacity unit distance = the mean voxel spacing, the scene's "
          f"interpolation (printed per cell; label scenes: VTK the label plateaus, voxray the LabelTable); "
          f"reference: voxray at {REF_FACTOR:g} voxel; threads: each renderer's default (all cores)")
    print("data: voxray renders each file as voxray.read keeps it (the CT: uint8 bytes with rescale slope 2.2086); "
          + ("VTK the same stored integers, transfer-function nodes moved into stored units (--vtk-stored)"
             if args.vtk_stored else "VTK the decoded values, float32 for the CT (as SimpleITK gives them)")
          + "; oriented scenes: voxray the direction, VTK the direction and origin as the vtkVolume user matrix")
    if vtk_ok:
        import vtk

        print(f"VTK {vtk.vtkVersion.GetVTKVersion()}: vtkFixedPointVolumeRayCastMapper, "
              f"AutoAdjustSampleDistances off ({vtk_why})")
    else:
        print(f"VTK NOT AVAILABLE ({vtk_why}): voxray numbers only")
    print()

    tmp = args.save_images or tempfile.mkdtemp(prefix="voxray-bench-")
    os.makedirs(tmp, exist_ok=True)
    snap_dir = None
    if not args.no_snapshot:
        # Freeze the build for the whole run: other people rebuild _core while we measure.
        snap_dir = tempfile.mkdtemp(prefix="voxray-snap-")
        shutil.copytree(os.path.dirname(voxray.__file__), os.path.join(snap_dir, "voxray"),
                        ignore=shutil.ignore_patterns("__pycache__"))
        os.environ["PYTHONPATH"] = snap_dir + os.pathsep + os.environ.get("PYTHONPATH", "")
        so = [f for f in os.listdir(os.path.join(snap_dir, "voxray")) if f.startswith("_core") and f.endswith((".so", ".pyd"))]
        digest = hashlib.sha256(open(os.path.join(snap_dir, "voxray", so[0]), "rb").read()).hexdigest()[:12] if so else "?"
        print(f"voxray package frozen for this run: {snap_dir}/voxray ({so[0] if so else 'no _core'} sha256 {digest})")
        print()
    rows, raw = [], {}
    renderers = ["voxray"] + (["vtk"] if vtk_ok else []) + ([] if args.no_ref else ["ref"])
    for name, cell_size in cells:
        sc = SCENES[name]
        cell = f"{name}@{cell_size}"
        print(f"== {cell}: {sc['title']}, {cell_size}x{cell_size}, blend {sc['blend']}"
              f"{', shaded' if sc['shade'] else ''}, {scene_interpolation(sc)}", flush=True)
        results, images = {}, {}
        timed = [r for r in renderers if r != "ref"]
        order = timed * max(args.rounds, 1) + [r for r in renderers if r == "ref"]
        for i, r in enumerate(order):
            res, img = run_worker(name, r, frames, cell_size, tmp, args.timeout)
            prev = results.get(r)
            if prev is not None:
                # Pool the rounds; a round that failed makes the renderer's result that error.
                ok = "error" not in prev and "error" not in res
                res = _pool(prev, res) if ok else (prev if "error" in prev else res)
            results[r], images[r] = res, img
            if r in order[i + 1:]:
                continue  # more rounds of this renderer to come: report the pooled result once
            if snap_dir and "voxray_path" in res and not res["voxray_path"].startswith(snap_dir):
                print(f"   WARNING: {r} imported voxray from {res['voxray_path']}, not the frozen copy", flush=True)
            if "error" in res:
                print(f"   {r}: ERROR {res['error']}", flush=True)
            elif r == "ref":
                print(f"   ref: {res['seconds'][0]:.1f} s (sample distance {res['sample_distance'] * REF_FACTOR:g})",
                      flush=True)
            else:
                print(f"   {r}: {_fmt_ms(res['seconds'])} ms/frame wall, {_fmt_ms(res.get('cpu_seconds') or [])} "
                      f"ms/frame CPU, load avg {res['loadavg']:.1f}, "
                      f"peak RSS {res['rss_peak_mib']:.0f} MiB "
                      f"(data loaded: {res['rss_before_mib']:.0f}), frames ms "
                      + " ".join(f"{s * 1000:.0f}" for s in res["seconds"]), flush=True)
        xv, vt = results.get("voxray", {}), results.get("vtk", {})
        if "sample_distance" in xv:
            print(f"   settings: {xv['dims'][0]}x{xv['dims'][1]}x{xv['dims'][2]} {xv['dtype']}, sample distance "
                  f"{xv['sample_distance']:g}, opacity unit distance {xv['opacity_unit_distance']:g}, interpolation "
                  f"{xv['interpolation']}{', oriented' if xv['oriented'] else ''}")
        row = dict(scene=name, size=cell_size, interpolation=scene_interpolation(sc), vox=xv.get("seconds"),
                   vtk=vt.get("seconds"), vox_cpu=xv.get("cpu_seconds"), vtk_cpu=vt.get("cpu_seconds"))
        if images.get("voxray") is not None and images.get("vtk") is not None:
            a, f = img_err(images["voxray"], images["vtk"])
            vtk_vs_ref = img_err(images["vtk"], images["ref"])[1] if images.get("ref") is not None else None
            verdict, iou, _ = picture_check(images["voxray"], images["vtk"], expects_same_picture(sc), vtk_vs_ref)
            row["picture"] = (verdict, iou, f)
            print(f"   voxray vs VTK (last frame): mean |RGB diff| {a:.2f} all / {f:.2f} fg (1/255), "
                  f"foreground IoU {iou:.3f}: {verdict}")
        raw[cell] = results
        if "camera" in xv and "camera" in vt:
            d = _cam_diff(xv["camera"], vt["camera"])
            d_alt = _cam_diff(xv["camera_looking_at_summed"], vt["camera"])
            row["cam"] = d
            print(f"   camera check (last frame) voxray vs VTK: max |diff| {d:.2e} "
                  f"{'OK' if d < 1e-6 * max(1.0, max(map(abs, vt['camera']['position']))) else 'MISMATCH'}; "
                  f"(looking_at(azimuth={AZIMUTH0 + ORBIT_STEP * (frames - 1):g}, elevation={ELEVATION0:g}) "
                  f"would differ by {d_alt:.3g})")
        if images.get("ref") is not None:
            for r in ("voxray", "vtk"):
                if images.get(r) is not None:
                    row[f"err_{r}"] = img_err(images[r], images["ref"])
            if images.get("vtk") is not None and images.get("voxray") is not None:
                row["err_vox_vtk"] = img_err(images["voxray"], images["vtk"])
        row["rss"] = xv.get("rss_peak_mib"), xv.get("rss_before_mib")
        row["rss_vtk"] = vt.get("rss_peak_mib"), vt.get("rss_before_mib")
        rows.append(row)
        if args.save_images:
            try:
                from PIL import Image as PILImage

                for r, im in images.items():
                    if im is not None:
                        PILImage.fromarray(im).save(os.path.join(tmp, f"{name}.{cell_size}.{r}.png"))
            except ImportError:
                pass
        print(flush=True)

    # ---------------------------------------------------------------- summary table
    def e(row, key):
        v = row.get(key)
        return "n/a" if v is None else f"{v[0]:.2f} / {v[1]:.2f}"

    hdr = ("| scene | size | interp | voxray ms/frame median (min, max) | VTK FP ms/frame median (min, max) "
           "| VTK/voxray | voxray CPU ms/frame | VTK CPU ms/frame | VTK/voxray CPU "
           "| err voxray vs ref (all / fg) | err VTK vs ref (all / fg) | voxray vs VTK: fg IoU, fg err "
           "| voxray peak RSS MiB (data loaded) |")
    print(hdr)
    print("|---" * 13 + "|")

    def ratio(a, b):
        return f"{_ms(a)[0] / _ms(b)[0]:.2f}" if a and b else "n/a"

    def med(sec):
        return f"{_ms(sec)[0]:.0f}" if sec else "n/a"

    for row in rows:
        rss = row["rss"]
        rss_s = "n/a" if rss[0] is None else f"{rss[0]:.0f} ({rss[1]:.0f})"
        pic = row.get("picture")
        pic_s = "n/a" if pic is None else f"{pic[1]:.3f}, {pic[2]:.2f}{'' if pic[0].startswith('same') else ' DIFFERENT'}"
        print(f"| {row['scene']} | {row['size']} | {row['interpolation']} | {_fmt_ms(row.get('vox') or [])} | "
              f"{_fmt_ms(row.get('vtk') or []) if vtk_ok else 'VTK n/a'} | {ratio(row.get('vtk'), row.get('vox'))} | "
              f"{med(row.get('vox_cpu'))} | {med(row.get('vtk_cpu'))} | "
              f"{ratio(row.get('vtk_cpu'), row.get('vox_cpu'))} | "
              f"{e(row, 'err_voxray')} | {e(row, 'err_vtk')} | {pic_s} | {rss_s} |")
    print()
    print("ratio > 1: voxray faster (wall: median ms/frame; CPU: median process CPU time per frame, all "
          "threads, less sensitive to other load on the machine). err: mean |RGB diff| in 1/255 of the last "
          "frame against voxray at "
          f"sample distance {REF_FACTOR:g} voxel; all pixels / foreground pixels (either image non-black). "
          "voxray vs VTK: IoU of the pixels each draws and the mean |RGB diff| over them (see picture_check; "
          "DIFFERENT: the two renderers did not draw the same picture).")
    if not vtk_ok:
        print(f"VTK was not available ({vtk_why}); only voxray was timed.")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dict(machine=info, frames=frames, size=size, cells=[f"{n}@{s}" for n, s in cells], results=raw,
                           rows=[{k: v for k, v in r.items()} for r in rows]), f, indent=1)
    if not args.save_images:
        for fn in os.listdir(tmp):
            os.remove(os.path.join(tmp, fn))
        os.rmdir(tmp)
    if snap_dir:
        shutil.rmtree(snap_dir, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
