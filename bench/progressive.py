"""Progressive rendering: frame rate and image error of preview frames while the camera moves.

Usage (from the repository root)::

    .venv/bin/python bench/progressive.py                 # synthetic 256^3, 512x512, 10 frames per mode
    .venv/bin/python bench/progressive.py --frames 5 --scenes synth-composite

The scene, transfer functions and camera path are bench/run.py's (orbit by 36 degrees a frame).
For each preview factor n (1 = full quality) it prints the median ms/frame, the frame rate, and the
mean absolute RGB difference (1/255 units) of the preview frame against the full-quality frame
of the same camera: what the viewer shows while the camera moves, and how far that is from the
still frame that replaces it.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import run  # noqa: E402  (bench/run.py: data, transfer functions, camera path)

import voxray  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", nargs="*", default=["synth-composite", "synth-shaded", "synth-mip"])
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--previews", nargs="*", type=int, default=[1, 2, 3, 4])
    args = parser.parse_args()
    loaded = {}
    print(f"{args.size}x{args.size}, median of {args.frames} orbit frames; error vs the full-quality frame (1/255)")
    print(f"{'scene':18} {'preview':>7} {'ms/frame':>9} {'fps':>6} {'error':>6}")
    for name in args.scenes:
        scene = run.SCENES[name]
        if scene["data"] not in loaded:
            loaded[scene["data"]] = run.load_data(scene["data"])
        array, spacing, origin = loaded[scene["data"]]
        vol = voxray.Volume(array, spacing=spacing, origin=origin)
        _, tf = run.scene_tf(scene)
        kw = dict(blend=scene["blend"], shade=scene["shade"], size=(args.size, args.size), **tf)
        cameras = []
        cam = voxray.Camera.looking_at(vol.bounds, azimuth=run.AZIMUTH0, elevation=run.ELEVATION0)
        for _ in range(args.frames):
            cameras.append(cam.copy())
            cam.azimuth(run.ORBIT_STEP)
        voxray.render(vol, camera=cameras[0], **kw)  # builds the skip grid once
        full = [np.asarray(voxray.render(vol, camera=c, **kw))[..., :3].astype(np.float64) for c in cameras]
        for n in args.previews:
            times, errors = [], []
            for c, ref in zip(cameras, full):
                start = time.perf_counter()
                img = voxray.render(vol, camera=c, preview=n, **kw)
                times.append(time.perf_counter() - start)
                errors.append(np.abs(np.asarray(img)[..., :3] - ref).mean())
            med = statistics.median(times)
            print(f"{name:18} {n:>7} {med * 1000:9.1f} {1 / med:6.1f} {statistics.mean(errors):6.2f}")


if __name__ == "__main__":
    main()
