"""Do both renderers take the same samples? The settings check of issue 27, per bench scene.

For each scene this prints, at the bench's settings (``bench/run.py``: sample distance = the
smallest spacing, opacity unit distance = the mean spacing, the first frame's camera):

- what VTK's ``vtkFixedPointVolumeRayCastMapper`` was left with after a render: its
  ``SampleDistance``, ``AutoAdjustSampleDistances``, ``LockSampleDistanceToInputSpacing``,
  ``ImageSampleDistance``, ``InteractiveSampleDistance`` and thread count, and the image size;
- the samples per ray of each renderer over the pixels whose ray meets the volume, counted with
  each renderer's own rule (vtkFixedPointVolumeRayCastMapper::ComputeRayInfo: the box of voxel
  centres moved in by 0.01 voxel, samples at ``k`` world steps from the near plane; voxray
  (``render/ray.rs``, ``render/samples.rs``): the box ``[0, n - 1]``, samples at ``k`` steps from
  the entry), and the ray's interval in world units and in voxels of the smallest spacing.

Both counts use the camera the bench gives voxray, which ``bench/run.py`` checks against the one
VTK returns. Usage::

    VOXRAY_DATA=/work/shared/data .venv/bin/python bench/probes/samples.py --scenes headmr-composite ...
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

BENCH = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(BENCH))
sys.path.insert(0, str(BENCH.parent / "tests"))

import run as B  # noqa: E402


def _rays(cam, size):
    """World origin and unit directions of the pixel-centre rays (voxray's RayGenerator)."""
    pos, fp, up = (np.asarray(v, float) for v in (cam.position, cam.focal_point, cam.view_up))
    fwd = (fp - pos) / np.linalg.norm(fp - pos)
    right = np.cross(fwd, up)
    right /= np.linalg.norm(right)
    upv = np.cross(right, fwd)
    half = np.tan(np.radians(cam.view_angle) / 2.0)
    ndc = (np.arange(size) + 0.5) / size * 2.0 - 1.0
    nx, ny = np.meshgrid(ndc, -ndc)
    d = fwd + nx[..., None] * half * right + ny[..., None] * half * upv
    return pos, d / np.linalg.norm(d, axis=-1, keepdims=True), fwd


def _slab(oi, di, lo, hi):
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / di
        t_a = (lo - oi) * inv
        t_b = (hi - oi) * inv
    t0 = np.nanmax(np.minimum(t_a, t_b), axis=-1)
    t1 = np.nanmin(np.maximum(t_a, t_b), axis=-1)
    return t0, t1


def counts(arr, spacing, origin, direction, cam, size, step, near):
    """(voxray samples, VTK samples, interval length in world units) per pixel that meets the box."""
    dims = np.asarray(arr.shape[::-1], float)
    rot = np.eye(3) if direction is None else np.asarray(direction, float)
    pos, dirs, fwd = _rays(cam, size)
    # index = R^T (world - origin) / spacing
    oi = (rot.T @ (pos - np.asarray(origin, float))) / np.asarray(spacing, float)
    di = (dirs @ rot) / np.asarray(spacing, float)
    t0, t1 = _slab(oi, di, np.zeros(3), dims - 1.0)
    hit = t1 > np.maximum(t0, 0.0)
    ta = np.maximum(t0, 0.0)
    vox = np.where(hit, np.floor((t1 - ta) / step + 1e-4) + 1.0, 0.0)
    # VTK: the inset box, samples at k steps from the near plane (t_near = near / cos).
    u0, u1 = _slab(oi, di, np.full(3, 0.01), dims - 1.01)
    t_near = near / (dirs @ fwd)
    vhit = u1 > np.maximum(u0, t_near)
    k_first = np.ceil((np.maximum(u0, t_near) - t_near) / step)
    k_last = np.floor((u1 - t_near) / step)
    vtk = np.where(vhit, np.maximum(k_last - k_first + 1.0, 0.0), 0.0)
    return vox[hit], vtk[vhit], (t1 - ta)[hit]


def vtk_settings(scene_name, size):
    """The FP mapper's settings after one bench render of the scene, and its clipping range."""
    import vtk_reference

    grabbed = {}
    real = vtk_reference._vtk

    def spy():
        v = dict(real())
        cls = v["fixed"]

        def make():
            m = cls()
            grabbed["mapper"] = m
            return m

        v["fixed"] = make
        return v

    scene = B.SCENES[scene_name]
    arr, spacing, origin = B.load_data(scene["data"])
    direction = B.data_direction(scene["data"])
    vk, _ = B.scene_tf(scene)
    sd = float(min(spacing))
    vtk_reference._vtk = spy
    try:
        out = vtk_reference.vtk_render(
            arr, spacing=spacing, origin=origin, direction=direction, blend=scene["blend"],
            interpolation=B.scene_interpolation(scene), shade=scene["shade"], sample_distance=sd,
            opacity_unit_distance=B.opacity_unit_distance(spacing), direction_as_user_matrix=direction is not None,
            azimuth=B.AZIMUTH0, elevation=B.ELEVATION0, size=(size, size), mapper="fixed", frames=1, **vk)
    finally:
        vtk_reference._vtk = real
    m = grabbed["mapper"]
    return dict(
        SampleDistance=m.GetSampleDistance(), AutoAdjust=m.GetAutoAdjustSampleDistances(),
        LockToSpacing=m.GetLockSampleDistanceToInputSpacing(), ImageSampleDistance=m.GetImageSampleDistance(),
        InteractiveSampleDistance=m.GetInteractiveSampleDistance(), threads=m.GetNumberOfThreads(),
        camera=out["camera"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", nargs="+", default=["headmr-composite", "headsq-composite", "ironprot-composite",
                                                    "stroke-composite", "stroke-oriented-composite", "ct-composite"])
    ap.add_argument("--size", type=int, default=512)
    a = ap.parse_args(argv)
    import voxray

    print("| scene | dims | spacing | step (world) | VTK SampleDistance, auto, lock, image sd, threads | "
          "rays | voxray samples/ray | VTK samples/ray | interval (world; voxels of min spacing) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in a.scenes:
        scene = B.SCENES[name]
        arr, spacing, origin, _ = B.load_stored(scene["data"])
        direction = B.data_direction(scene["data"])
        sd = float(min(spacing))
        vol = voxray.Volume(arr, spacing=spacing, origin=origin, direction=direction)
        cam = voxray.Camera.looking_at(vol.bounds, aspect=1.0, azimuth=B.AZIMUTH0, elevation=B.ELEVATION0)
        s = vtk_settings(name, a.size)
        near = float(s["camera"]["clipping_range"][0]) if "clipping_range" in s["camera"] else 0.0
        vox, vtk, length = counts(arr, spacing, origin, direction, cam, a.size, sd, near)
        print(f"| {name} | {'x'.join(str(n) for n in arr.shape[::-1])} | {'x'.join(f'{v:g}' for v in spacing)} "
              f"| {sd:g} | {s['SampleDistance']:g}, {s['AutoAdjust']}, {s['LockToSpacing']}, "
              f"{s['ImageSampleDistance']:g}, {s['threads']} | {vox.size} vs {vtk.size} | {vox.mean():.1f} "
              f"| {vtk.mean():.1f} | {length.mean():.1f}; {length.mean() / sd:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
