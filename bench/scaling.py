"""Scaling: voxray's CPU time against image size, volume size and thread count.

Usage (from the repository root)::

    .venv/bin/python bench/scaling.py                # 5 orbit frames per cell
    .venv/bin/python bench/scaling.py --frames 3 --scene synth-shaded

The volume is bench/run.py's synthetic blob shell at 128^3, 256^3 and 512^3 (the same generator, so
the structure scales with the grid), with its transfer functions and camera path. Each row prints the
median ms/frame and the ratio to the row above: ~4x per doubling of the image side is linear in
pixels, ~2x per doubling of the volume side is linear in samples per ray, and 1 -> 2 threads ideally
halves the time.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import run  # noqa: E402

import voxray  # noqa: E402


def frames_ms(vol, kw, size, threads, frames):
    cam = voxray.Camera.looking_at(vol.bounds, azimuth=run.AZIMUTH0, elevation=run.ELEVATION0)
    voxray.render(vol, camera=cam, size=(16, 16), **kw)  # builds the skip grid once
    out = []
    for _ in range(frames):
        start = time.perf_counter()
        voxray.render(vol, camera=cam, size=(size, size), threads=threads, **kw)
        out.append((time.perf_counter() - start) * 1000)
        cam.azimuth(run.ORBIT_STEP)
    return statistics.median(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scene", default="synth-composite", choices=[k for k in run.SCENES if k.startswith("synth")])
    parser.add_argument("--frames", type=int, default=5)
    args = parser.parse_args()
    scene = run.SCENES[args.scene]
    _, tf = run.scene_tf(scene)
    kw = dict(blend=scene["blend"], shade=scene["shade"], **tf)
    vols = {n: voxray.Volume(run._synthetic_blobs(n), spacing=(256 / n,) * 3) for n in (128, 256, 512)}
    print(f"{args.scene}, median of {args.frames} frames (ms); spacing 256/n so the world size is fixed")
    print("\nimage size (256^3, 2 threads)")
    prev = None
    for size in (256, 512, 1024):
        t = frames_ms(vols[256], kw, size, 2, args.frames)
        print(f"  {size:>5}^2 {t:8.1f}" + (f"  x{t / prev:.2f}" if prev else ""))
        prev = t
    print("\nvolume size (512^2, 2 threads; the sample distance is one voxel, so samples per ray double)")
    prev = None
    for n in (128, 256, 512):
        t = frames_ms(vols[n], kw, 512, 2, args.frames)
        print(f"  {n:>5}^3 {t:8.1f}" + (f"  x{t / prev:.2f}" if prev else ""))
        prev = t
    print("\nthreads (256^3, 512^2)")
    one = frames_ms(vols[256], kw, 512, 1, args.frames)
    two = frames_ms(vols[256], kw, 512, 2, args.frames)
    print(f"  1 {one:8.1f}\n  2 {two:8.1f}  speed-up x{one / two:.2f}")


if __name__ == "__main__":
    main()
