"""Path tracing: samples per second and time to a converged image, for the frog and the CT.

Usage (from the repository root)::

    .venv/bin/python bench/pathtrace.py                          # 128x128, reference 1024 spp
    .venv/bin/python bench/pathtrace.py --size 512 --reference 4096

For each scene it renders a reference at ``--reference`` spp (seed 1), then accumulates passes
(seed 0, independent of the reference) and reports the samples per second (pixel samples over
wall time) and the spp and time at which the RMSE of the tone-mapped RGB (0..1 units, over the
pixels the volume covers in the reference) first drops below ``--threshold``. The reference's
own noise sets a floor on that RMSE: about the RMSE at ``--reference`` spp, which the run prints.
``--backends cpu gpu-software`` measures each engine (a row per scene and engine; the reference
is always the CPU's, so the GPU rows also show that the GPU converges to the CPU's image).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import run  # noqa: E402  (bench/run.py: data and transfer functions)

import voxray  # noqa: E402
from voxray.lighting import PathTracing  # noqa: E402
from voxray.pathtrace import PathTracer  # noqa: E402


def scenes():
    ct, spacing, origin, (slope, intercept) = run.load_stored("ct")
    ct_vol = voxray.Volume(ct, spacing=spacing, origin=origin, rescale_slope=slope, rescale_intercept=intercept)
    tf = run.CT_TF
    ct_layer = voxray.Layer(ct_vol, color=tf["color_points"], opacity=tf["opacity_points"])
    frog, fspacing, forigin = run.load_data("frog")
    table, _ = run.frog_labels()
    frog_layer = voxray.Layer(voxray.Volume(frog, spacing=fspacing, origin=forigin), labels=table)
    return {"ct": ct_layer, "frog": frog_layer}


def shown(img) -> np.ndarray:
    return img.premultiplied[..., :3].astype(np.float64)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", nargs="*", default=["frog", "ct"])
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--reference", type=int, default=1024)
    parser.add_argument("--threshold", type=float, default=0.02)
    parser.add_argument("--max-spp", type=int, default=256)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--backends", nargs="*", default=["cpu"], help="cpu, gpu, gpu-software, gpu-hardware")
    parser.add_argument("--images", default=None, help="write <dir>/<scene>-path.png at the reference spp")
    args = parser.parse_args()
    layers = scenes()
    sun = voxray.Light.directional((1.0, 1.0, -1.0), intensity=2.5)
    sky = voxray.Light.environment(np.full((8, 16, 3), 0.35, np.float32))
    size = (args.size, args.size)
    print(f"{args.size}x{args.size}, reference {args.reference} spp, RMSE threshold {args.threshold}")
    print(f"{'scene':6} {'backend':24} {'samples/s':>10} {'spp@thr':>8} {'s@thr':>8} {'floor':>7}")
    references = {}
    for name, backend in [(n, b) for n in args.scenes for b in args.backends]:
        layer = layers[name]
        common = dict(lights=[sun, sky], camera=None, size=size, threads=args.threads)
        if name not in references:
            ref_tracer = PathTracer([layer], settings=PathTracing(spp=args.reference, seed=1, gradient_blend=0.6),
                                    **common, backend="cpu")
            reference = shown(ref_tracer.render())
            if args.images:
                os.makedirs(args.images, exist_ok=True)
                ref_tracer.image().save(os.path.join(args.images, f"{name}-path.png"))
            references[name] = (reference, ref_tracer.image().linear[..., 3] > 0.01)
        reference, covered = references[name]
        tracer = PathTracer([layer], settings=PathTracing(spp=args.max_spp, seed=0, gradient_blend=0.6), **common,
                            backend=backend)
        start = time.perf_counter()
        reached = None
        last = None
        for img in tracer.passes(1 if args.max_spp <= 16 else 4):
            err = float(np.sqrt(np.mean((shown(img) - reference)[covered] ** 2)))
            last = (img.samples, err)
            if reached is None and err < args.threshold:
                reached = (img.samples, time.perf_counter() - start)
                break
        elapsed = time.perf_counter() - start
        rate = args.size * args.size * tracer.samples / elapsed
        # The reference's noise: the RMSE of a second reference-sized estimate would be about
        # sqrt(2) times either's; at spp = reference the accumulation error is ~ that floor.
        floor = last[1] * np.sqrt(last[0] / args.reference)
        spp_at, s_at = (f"{reached[0]}", f"{reached[1]:.1f}") if reached else (f">{last[0]}", "-")
        print(f"{name:6} {tracer.backend or backend:24.24} {rate:10.0f} {spp_at:>8} {s_at:>8} {floor:7.4f}")


if __name__ == "__main__":
    main()
