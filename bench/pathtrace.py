"""Path tracing: samples per second and time to a converged image, for the frog and the CT.

Usage (from the repository root)::

    .venv/bin/python bench/pathtrace.py                          # 128x128, reference 1024 spp
    .venv/bin/python bench/pathtrace.py --size 512 --reference 4096

For each scene it renders a reference at ``--reference`` spp (seed 1), then accumulates passes
(seed 0, independent of the reference) and reports the samples per second (pixel samples over
wall time) and the spp and time at which the RMSE of the tone-mapped RGB (0..1 units, over the
pixels the volume covers in the reference) first drops below ``--threshold``, and the RMSE and
time at each power-of-4 spp up to ``--max-spp``. The reference's own noise sets a floor on that
RMSE: about the RMSE at ``--reference`` spp, which the run prints.

References are cached under ``bench/.cache/`` (git-ignored), keyed by the scene, size, spp, the
settings, the lights and a hash of the core extension, so a rerun with the same build reuses them;
``--no-cache`` recomputes. ``--backends cpu gpu-software`` measures each engine (a row per scene
and engine; the reference is always the CPU's, so the GPU rows also show that the GPU converges
to the CPU's image).
"""

from __future__ import annotations

import argparse
import hashlib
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


CACHE = os.path.join(os.path.dirname(os.path.abspath(__file__)), ".cache")


def shown(img) -> np.ndarray:
    return img.premultiplied[..., :3].astype(np.float64)


def _build_hash() -> str:
    """A hash of the compiled core, so a cached reference goes stale when the estimator changes."""
    with open(voxray._core.__file__, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()[:16]


def reference_image(name: str, tracer: PathTracer, *, use_cache: bool) -> tuple:
    """(reference RGB, covered mask, seconds spent or None when read from the cache)."""
    key = repr((name, tracer.width, tracer.height, tracer.settings, [repr(light) for light in tracer.lights],
                _build_hash()))
    path = os.path.join(CACHE, f"{name}-{tracer.width}-{tracer.settings.spp}-"
                               f"{hashlib.sha256(key.encode()).hexdigest()[:12]}.npz")
    if use_cache and os.path.exists(path):
        with np.load(path) as cached:
            return cached["rgb"], cached["covered"], None
    start = time.perf_counter()
    img = tracer.render()
    seconds = time.perf_counter() - start
    rgb, covered = shown(img), img.linear[..., 3] > 0.01
    os.makedirs(CACHE, exist_ok=True)
    tmp = path + ".tmp.npz"
    np.savez_compressed(tmp, rgb=rgb, covered=covered, seconds=seconds)
    os.replace(tmp, path)
    return rgb, covered, seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", nargs="*", default=["frog", "ct"])
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--reference", type=int, default=1024)
    parser.add_argument("--threshold", type=float, default=0.02)
    parser.add_argument("--max-spp", type=int, default=256)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--images", default=None, help="write <dir>/<scene>-path.png at the reference spp")
    parser.add_argument("--no-cache", action="store_true", help="recompute the references")
    parser.add_argument("--backends", nargs="*", default=["cpu"], help="cpu, gpu, gpu-software, gpu-hardware")
    args = parser.parse_args()
    layers = scenes()
    sun = voxray.Light.directional((1.0, 1.0, -1.0), intensity=2.5)
    sky = voxray.Light.environment(np.full((8, 16, 3), 0.35, np.float32))
    size = (args.size, args.size)
    print(f"{args.size}x{args.size}, reference {args.reference} spp, RMSE threshold {args.threshold}")
    rows = []
    references = {}
    for name, backend in [(n, b) for n in args.scenes for b in args.backends]:
        layer = layers[name]
        common = dict(lights=[sun, sky], camera=None, size=size, threads=args.threads)
        if name not in references:  # the CPU's, for every engine
            ref_tracer = PathTracer([layer], settings=PathTracing(spp=args.reference, seed=1, gradient_blend=0.6),
                                    **common, backend="cpu")
            reference, covered, ref_seconds = reference_image(name, ref_tracer, use_cache=not args.no_cache)
            ref_note = "cached" if ref_seconds is None else f"{ref_seconds:.0f} s"
            print(f"{name}: reference {args.reference} spp ({ref_note})", flush=True)
            if args.images:
                os.makedirs(args.images, exist_ok=True)
                from PIL import Image as PILImage  # the reference over black, as the viewer shows it
                pixels = np.clip(np.rint(reference * 255.0), 0, 255).astype(np.uint8)
                PILImage.fromarray(pixels).save(os.path.join(args.images, f"{name}-path.png"))
            references[name] = (reference, covered, ref_note)
        reference, covered, ref_note = references[name]
        tracer = PathTracer([layer], settings=PathTracing(spp=args.max_spp, seed=0, gradient_blend=0.6), **common,
                            backend=backend)
        start = time.perf_counter()
        reached = None
        last = None
        marks = []
        next_mark = 1
        while tracer.samples < args.max_spp:
            # Passes end on the powers of 4, so the RMSE-vs-spp table has exact rows.
            tracer.add(next_mark - tracer.samples)
            img = tracer.image()
            err = float(np.sqrt(np.mean((shown(img) - reference)[covered] ** 2)))
            last = (img.samples, err)
            marks.append((img.samples, time.perf_counter() - start, err))
            if reached is None and err < args.threshold:
                reached = (img.samples, time.perf_counter() - start)
            next_mark = min(next_mark * 4, args.max_spp)
        elapsed = time.perf_counter() - start
        rate = args.size * args.size * tracer.samples / elapsed
        # The reference's noise: at spp = reference the accumulation error is about the floor
        # (the RMSE of two independent estimates of that many samples is sqrt(2) times either's).
        floor = last[1] * np.sqrt(last[0] / args.reference)
        spp_at, s_at = (f"{reached[0]}", f"{reached[1]:.1f}") if reached else (f">{last[0]}", "-")
        engine = tracer.backend or backend
        for spp, seconds, err in marks:
            print(f"  {name:6} {engine:.24} {spp:5d} spp {seconds:8.1f} s  RMSE {err:.4f}")
        rows.append(f"{name:6} {engine:24.24} {rate:10.0f} {spp_at:>8} {s_at:>8} {floor:7.4f} {ref_note:>9}")
    print(f"{'scene':6} {'backend':24} {'samples/s':>10} {'spp@thr':>8} {'s@thr':>8} {'floor':>7} {'reference':>9}")
    for row in rows:
        print(row)


if __name__ == "__main__":
    main()
