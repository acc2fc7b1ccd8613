"""Interleaved single-thread A/B of two voxray builds, with an image check.

This 2-core machine is too noisy for one run against another: the two builds run here in
alternating subprocesses, round after round, each rendering the bench camera's first frames of a
scene (512² unless ``--size``) on one thread, with the scene's interpolation, opacity unit
distance and direction as ``bench/run.py`` gives them, and the best round of each counts. Every
frame of both builds is hashed: different hashes mean the change altered the image.

Usage (each DIR holds a ``voxray`` package with its built ``_core.abi3.so``, e.g. a copy of
``python/voxray`` with ``target/release/lib_core.so`` copied in as ``voxray/_core.abi3.so``)::

    .venv/bin/python bench/ab.py DIR_A DIR_B --scenes ct-composite frog --rounds 3

The CT is rendered from its decoded float32 values here (``run.load_data``), not from the bytes
``bench/run.py`` gives voxray since session 12, so that builds from before volumes had a rescale
can be compared too.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parent

WORKER = r"""
import hashlib, sys, time
sys.path.insert(0, sys.argv[1]); sys.path.insert(0, sys.argv[2])
import numpy as np, run as B, voxray
scene = B.SCENES[sys.argv[3]]
arr, spacing, origin = B.load_data(scene["data"])
_, xk = B.scene_tf(scene)
vol = voxray.Volume(arr, spacing=spacing, origin=origin, direction=B.data_direction(scene["data"]))
cam = voxray.Camera.looking_at(vol.bounds, aspect=1.0, azimuth=30, elevation=20)
times, h = [], hashlib.md5()
for i in range(int(sys.argv[4])):
    if i:
        cam.azimuth(36)
    t = time.process_time()
    img = voxray.render(vol, camera=cam, sample_distance=min(spacing), blend=scene["blend"],
                        interpolation=B.scene_interpolation(scene), opacity_unit_distance=B.opacity_unit_distance(spacing),
                        shade=scene["shade"], size=(int(sys.argv[5]), int(sys.argv[5])), threads=1, backend="cpu", **xk)
    times.append(time.process_time() - t)
    h.update(np.ascontiguousarray(img.to_float()).tobytes())
best = sorted(times)[:3]
print(sum(best) / len(best) * 1e3, h.hexdigest()[:12])
"""


def main() -> None:
    sys.path.insert(0, str(BENCH))
    import run

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("builds", nargs=2, metavar="DIR", help="directories holding a built voxray package")
    ap.add_argument("--scenes", nargs="+", default=run.DEFAULT_SCENES, choices=run.DEFAULT_SCENES, metavar="SCENE")
    ap.add_argument("--rounds", type=int, default=3, help="alternating rounds per scene (default 3)")
    ap.add_argument("--frames", type=int, default=5, help="frames per round; the best 3 count (default 5)")
    ap.add_argument("--size", type=int, default=512, help="image width = height (default 512)")
    args = ap.parse_args()
    a, b = (str(Path(d).resolve()) for d in args.builds)
    print(f"A = {a}\nB = {b}\nms: mean of the best 3 of {args.frames} frames, best of {args.rounds} rounds, one thread")
    print("| scene | A ms | B ms | A/B | images |\n|---|---|---|---|---|")
    for scene in args.scenes:
        ms: dict[str, list[float]] = {a: [], b: []}
        hashes: dict[str, set[str]] = {a: set(), b: set()}
        for _ in range(args.rounds):
            for build in (a, b):
                out = subprocess.run([sys.executable, "-c", WORKER, build, str(BENCH), scene, str(args.frames), str(args.size)],
                                     capture_output=True, text=True)
                if out.returncode != 0:
                    sys.exit(f"{scene} with {build} failed:\n{out.stderr[-2000:]}")
                t, h = out.stdout.split()[-2:]
                ms[build].append(float(t))
                hashes[build].add(h)
        same = "same" if hashes[a] == hashes[b] and len(hashes[a]) == 1 else "DIFFERENT"
        print(f"| {scene} | {min(ms[a]):.1f} | {min(ms[b]):.1f} | x{min(ms[a]) / min(ms[b]):.2f} | {same} |", flush=True)


if __name__ == "__main__":
    main()
