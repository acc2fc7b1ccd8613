"""Time to the first image: a new volume's first frame against the frames after it, voxray and VTK.

A one-shot render (``voxray render scan.nii.gz -o out.png``, a notebook cell) pays what a
volume's first frame builds: voxray checks the voxels and takes their range when the ``Volume``
is made, then builds its skip data on the first frame (the min/max blocks, then per transfer
function the drawn groups, per blend mode the MIP sample bounds); VTK's fixed-point mapper
builds its own tables on its first ``Render()``. ``bench/run.py``'s medians leave first frames
out; this times them. For each scene, ``--repeats`` times: voxray makes a new ``Volume`` and
renders the bench camera's first frame, then ``--frames`` more; VTK renders ``--frames`` + 1
frames in a new pipeline. The data forms are ``bench/run.py``'s (voxray the stored form, VTK the
decoded values). Medians over the repeats, all threads, 512².

Usage (repository root)::

    .venv/bin/python bench/probes/first_frame.py
    .venv/bin/python bench/probes/first_frame.py --scenes frog synth-mip --repeats 5 --no-vtk
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(BENCH))
sys.path.insert(0, str(BENCH.parent / "tests"))

import run as B  # noqa: E402

import voxray  # noqa: E402


def voxray_times(scene: str, repeats: int, frames: int):
    sc = B.SCENES[scene]
    arr, spacing, origin, (slope, intercept) = B.load_stored(sc["data"])
    _, xk = B.scene_tf(sc)
    kw = dict(sample_distance=float(min(spacing)), blend=sc["blend"], interpolation="linear", shade=sc["shade"],
              size=(512, 512), backend="cpu", **xk)
    make, first, steady = [], [], []
    for _ in range(repeats):
        t = time.perf_counter()
        vol = voxray.Volume(arr, spacing=spacing, origin=origin, rescale_slope=slope, rescale_intercept=intercept)
        make.append(time.perf_counter() - t)
        cam = voxray.Camera.looking_at(vol.bounds, aspect=1.0, azimuth=B.AZIMUTH0, elevation=B.ELEVATION0)
        t = time.perf_counter()
        voxray.render(vol, camera=cam, **kw)
        first.append(time.perf_counter() - t)
        for _ in range(frames):
            t = time.perf_counter()
            voxray.render(vol, camera=cam, **kw)
            steady.append(time.perf_counter() - t)
    return statistics.median(make), statistics.median(first), statistics.median(steady)


def vtk_times(scene: str, repeats: int, frames: int):
    from vtk_reference import vtk_render

    sc = B.SCENES[scene]
    arr, spacing, origin = B.load_data(sc["data"])
    vk, _ = B.scene_tf(sc)
    first, steady = [], []
    for _ in range(repeats):
        out = vtk_render(arr, spacing=spacing, origin=origin, direction=None, blend=sc["blend"], interpolation="linear",
                         shade=sc["shade"], sample_distance=float(min(spacing)), azimuth=B.AZIMUTH0,
                         elevation=B.ELEVATION0, size=(512, 512), mapper="fixed", frames=frames + 1,
                         orbit_step_deg=0.0, **vk)
        first.append(out["seconds"][0])
        steady.extend(out["seconds"][1:])
    return statistics.median(first), statistics.median(steady)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", nargs="+", default=B.DEFAULT_SCENES, choices=B.DEFAULT_SCENES, metavar="SCENE")
    ap.add_argument("--repeats", type=int, default=3, help="new volumes (pipelines) per scene (default 3)")
    ap.add_argument("--frames", type=int, default=5, help="frames after the first (default 5)")
    ap.add_argument("--no-vtk", action="store_true", help="voxray alone")
    args = ap.parse_args()
    print("| scene | voxray Volume() ms | voxray first frame ms | voxray later frames ms | voxray to first image ms "
          "| VTK first frame ms | VTK later frames ms | VTK/voxray to first image |")
    print("|---|---|---|---|---|---|---|---|")
    for scene in args.scenes:
        make, first, steady = voxray_times(scene, args.repeats, args.frames)
        to_image = make + first
        cells = [f"{make * 1e3:.1f}", f"{first * 1e3:.0f}", f"{steady * 1e3:.0f}", f"{to_image * 1e3:.0f}"]
        if args.no_vtk:
            cells += ["—", "—", "—"]
        else:
            vfirst, vsteady = vtk_times(scene, args.repeats, args.frames)
            cells += [f"{vfirst * 1e3:.0f}", f"{vsteady * 1e3:.0f}", f"{vfirst / to_image:.2f}"]
        print(f"| {scene} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
