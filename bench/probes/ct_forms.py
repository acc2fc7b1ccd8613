"""The CT rendered from its float32 values and from its bytes (voxray.read's form), interleaved.

The CT file holds bytes with scl_slope 2.2086; SimpleITK decodes them to float32 (36 MiB), while
``voxray.read`` keeps the bytes (9 MiB) with the slope as the volume's rescale. Both render the
same image (to ~6e-7). This times both on the bench's camera path in one process, all threads,
round after round, and prints the medians (the first frame of each round, which builds the skip
data, left out). ``--vtk`` times VTK's fixed-point mapper on both forms the same way.

Usage (repository root)::

    .venv/bin/python bench/probes/ct_forms.py --rounds 5
    .venv/bin/python bench/probes/ct_forms.py --rounds 2 --vtk
"""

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

SCENES = ("ct-composite", "ct-mip", "ct-shaded")


def voxray_times(rounds):
    floats, spacing, origin = B.load_data("ct")
    stored, _, _, (slope, intercept) = B.load_stored("ct")
    volumes = {"float32": voxray.Volume(floats, spacing=spacing, origin=origin),
               "uint8": voxray.Volume(stored, spacing=spacing, origin=origin, rescale_slope=slope,
                                      rescale_intercept=intercept)}
    times = {}
    for _ in range(rounds):
        for scene in SCENES:
            sc = B.SCENES[scene]
            _, xk = B.scene_tf(sc)
            for form, vol in volumes.items():
                cam = voxray.Camera.looking_at(vol.bounds, aspect=1.0, azimuth=B.AZIMUTH0, elevation=B.ELEVATION0)
                for k in range(10):
                    if k:
                        cam.azimuth(B.ORBIT_STEP)
                    t = time.perf_counter()
                    voxray.render(vol, camera=cam, blend=sc["blend"], interpolation="linear", shade=sc["shade"],
                                  size=(512, 512), background=(0.0, 0.0, 0.0), backend="cpu",
                                  sample_distance=min(spacing), **xk)
                    if k:
                        times.setdefault((scene, form), []).append(time.perf_counter() - t)
    return times


def vtk_times(rounds):
    from vtk_reference import vtk_render

    floats, spacing, origin = B.load_data("ct")
    stored, _, _, (slope, intercept) = B.load_stored("ct")
    times = {}
    for _ in range(rounds):
        for scene in SCENES:
            sc = B.SCENES[scene]
            vk, _ = B.scene_tf(sc)
            moved = {k: [((p[0] - intercept) / slope, *p[1:]) for p in v] for k, v in vk.items()}
            for form, arr, tf in (("float32", floats, vk), ("uint8", stored, moved)):
                out = vtk_render(arr, spacing=spacing, origin=origin, direction=None, blend=sc["blend"],
                                 interpolation="linear", shade=sc["shade"], sample_distance=min(spacing),
                                 azimuth=B.AZIMUTH0, elevation=B.ELEVATION0, size=(512, 512), mapper="fixed",
                                 frames=10, orbit_step_deg=B.ORBIT_STEP, **tf)
                times.setdefault((scene, form), []).extend(list(out["seconds"])[1:])
    return times


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--vtk", action="store_true", help="time VTK's fixed-point mapper instead of voxray")
    args = ap.parse_args()
    times = (vtk_times if args.vtk else voxray_times)(args.rounds)
    who = "VTK FP" if args.vtk else "voxray"
    for scene in SCENES:
        a, b = statistics.median(times[(scene, "float32")]), statistics.median(times[(scene, "uint8")])
        print(f"{who} {scene}: float32 {1000 * a:.1f} ms, uint8 {1000 * b:.1f} ms, float32/uint8 x{a / b:.2f}")


if __name__ == "__main__":
    main()
