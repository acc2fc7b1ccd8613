"""voxray's GPU path against VTK's vtkGPUVolumeRayCastMapper (EGL), same scene, same run.

Usage (from the repository root; meant for a machine with a real GPU, e.g. an H100)::

    .venv/bin/python bench/gpu.py                          # 256^3 and 512^3 at 1024^2, 10 frames
    .venv/bin/python bench/gpu.py --n 64 --size 128 --frames 3 --backend gpu   # smoke run anywhere

The volume is bench/run.py's synthetic blob shell (float32) with its composite transfer functions
and camera path (reset, azimuth 30, elevation 20, then +36 degrees a frame), sample distance one
voxel, linear interpolation. For each renderer it prints the first frame (which includes the
volume upload) and the median (min, max) ms of the following frames, and the ratio VTK/voxray.
``--backend gpu`` takes a hardware GPU, else a software one (Mesa lavapipe: a correctness run, not
a speed figure); VTK renders through whatever OpenGL EGL gives it (the script prints both).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "tests"))
import run  # noqa: E402

import voxray  # noqa: E402


def voxray_frames(arr, frames, size, backend):
    vol = voxray.Volume(arr)
    tf = run.SYNTH_TF
    kw = dict(color=voxray.ColorTF(tf["color_points"]), opacity=voxray.OpacityTF(tf["opacity_points"]),
              size=(size, size), sample_distance=1.0, backend=backend)
    cam = voxray.Camera.looking_at(vol.bounds, azimuth=run.AZIMUTH0, elevation=run.ELEVATION0)
    seconds = []
    for k in range(frames + 1):
        if k > 1:
            cam.azimuth(run.ORBIT_STEP)
        start = time.perf_counter()
        img = voxray.render(vol, camera=cam, **kw)
        seconds.append(time.perf_counter() - start)
    return seconds, img.backend


def vtk_frames(arr, frames, size):
    from vtk_reference import vtk_available, vtk_render

    ok, why = vtk_available()
    if not ok:
        return None, f"VTK unavailable: {why}"
    tf = run.SYNTH_TF
    out = vtk_render(arr, spacing=(1.0, 1.0, 1.0), origin=(0.0, 0.0, 0.0), direction=None, blend="composite",
                     interpolation="linear", shade=False, sample_distance=1.0, azimuth=run.AZIMUTH0,
                     elevation=run.ELEVATION0, size=(size, size), mapper="gpu", frames=frames + 1,
                     orbit_step_deg=run.ORBIT_STEP, color_points=tf["color_points"], opacity_points=tf["opacity_points"])
    return list(out["seconds"]), out["gl_renderer"]


def fmt(seconds):
    rest = [s * 1000 for s in seconds[1:]]
    return f"first {seconds[0] * 1000:8.1f}  then {statistics.median(rest):8.2f} ({min(rest):.2f}-{max(rest):.2f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n", nargs="*", type=int, default=[256, 512], help="volume sides")
    parser.add_argument("--size", type=int, default=1024)
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--backend", default="gpu", choices=["gpu", "gpu-software", "auto", "cpu"])
    args = parser.parse_args()
    for n in args.n:
        arr = run._synthetic_blobs(n)
        ours, adapter = voxray_frames(arr, args.frames, args.size, args.backend)
        theirs, gl = vtk_frames(arr, args.frames, args.size)
        print(f"{n}^3 float32 at {args.size}^2, ms per frame")
        print(f"  voxray ({adapter}): {fmt(ours)}")
        if theirs is None:
            print(f"  vtk: {gl}")
            continue
        print(f"  vtk GPU mapper ({gl}): {fmt(theirs)}")
        ratio = statistics.median(theirs[1:]) / statistics.median(ours[1:])
        print(f"  VTK/voxray (frames after the first): {ratio:.2f}")


if __name__ == "__main__":
    main()
