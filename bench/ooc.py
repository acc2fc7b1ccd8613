"""Out-of-core rendering of a virtual multiscale volume: peak memory, time to the first image and
bricks read per frame, against the volume size and the image size.

Usage (from the repository root)::

    .venv/bin/python bench/ooc.py                       # the tables of bench/RESULTS.md
    .venv/bin/python bench/ooc.py --sides 512 2048 --images 1024
    .venv/bin/python bench/ooc.py --one 16384 1024      # one configuration (what each row runs)
    .venv/bin/python bench/ooc.py --first-only          # only the first image of each row
    .venv/bin/python bench/ooc.py --dolly 1 3 6         # mixed-level frames, closer and closer

The source is procedural: one Dask array per level built with ``map_blocks``, each chunk computed
on demand from an analytic phantom (a shell and a ball, empty around them) evaluated at that
level's own voxel centres (level ``l``'s voxel ``i`` at level 0's index ``2^l i + (2^l - 1) / 2``,
as ``voxray convert`` places them), uint8, chunks of 128^3, levels down to one chunk, as
``voxray convert`` writes them (8 levels for 16384^3, a virtual 4 TiB). Each configuration runs in
its own process, so that its peak RSS is its own: the imports (voxray and Dask, timed apart), then
the first image as a viewer shows it (open, then the coarsest level), the full-quality frame
(the reset camera, ``lod_bias`` 0) and a second frame 20 degrees further (what the orbit reads
anew).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))

CHUNK = 128
COARSEST = CHUNK  # as voxray convert: the coarsest level fits one chunk


def phantom(u: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The analytic volume at normalised positions in [0, 1]^3: a shell of radius 0.35 and a ball."""
    r = np.sqrt((u - 0.5) ** 2 + (v - 0.5) ** 2 + (w - 0.5) ** 2)
    shell = 230.0 * np.exp(-(((r - 0.35) / 0.03) ** 2))
    ball = np.where((u - 0.62) ** 2 + (v - 0.45) ** 2 + (w - 0.5) ** 2 < 0.1**2, 180.0, 0.0)
    value = np.maximum(shell, ball)
    return np.where(value < 8, 0, value).astype(np.uint8)


def level_array(n0: int, level: int):
    """Level ``level`` of the virtual ``n0``^3 volume, a lazy Dask array: the phantom mapped over
    three 1-D arrays of the voxel centres (a blockwise graph that is never built block by block,
    where ``block_info`` would build an entry per chunk: 2 million at 16384^3)."""
    import dask.array as da

    f = 2**level
    n = -(-n0 // f)
    centres = da.arange(n, chunks=CHUNK, dtype=np.float32) * np.float32(f / n0) + np.float32((f - 1) / 2 / n0)
    # The chunks are given: with one chunk per axis, map_blocks would take the first input's.
    return da.map_blocks(phantom, centres[None, None, :], centres[None, :, None], centres[:, None, None],
                         dtype=np.uint8, meta=np.empty((0, 0, 0), np.uint8), chunks=(centres.chunks[0],) * 3)


def brick_ranges(n0: int, level: int) -> np.ndarray:
    """Bounds of each brick's values of level ``level``, from the phantom's geometry (what a store
    written by ``voxray convert`` holds measured): (0, 0) for a brick whose voxel centres all lie
    clear of the shell and the ball (the phantom is 0 there), else (0, 255)."""
    f = 2**level
    n = -(-n0 // f)
    starts = np.arange(0, n, CHUNK)
    lo = starts * (f / n0) + (f - 1) / 2 / n0  # the first and last voxel centres of each brick
    hi = (np.minimum(starts + CHUNK, n) - 1) * (f / n0) + (f - 1) / 2 / n0
    margin = 2.0 / n0 * f  # float32 rounding of the centres, with room to spare

    def distances(centre):
        """Per brick (z, y, x): nearest and farthest distance from ``centre`` (x, y, z)."""
        near, far = [], []
        for axis in (2, 1, 0):  # z, y, x of the bricks; centre in x, y, z
            c = centre[axis]
            near.append(np.maximum(np.maximum(lo - c, c - hi), 0.0))
            far.append(np.maximum(np.abs(lo - c), np.abs(hi - c)))
        grid = lambda v: v[0][:, None, None] ** 2 + v[1][None, :, None] ** 2 + v[2][None, None, :] ** 2  # noqa: E731
        return np.sqrt(grid(near)), np.sqrt(grid(far))

    r_near, r_far = distances((0.5, 0.5, 0.5))
    b_near, _ = distances((0.62, 0.45, 0.5))
    # The shell is below 8 (stored as 0) farther than 0.03 sqrt(ln(230 / 8)) from r = 0.35.
    reach = 0.03 * math.sqrt(math.log(230 / 8)) + margin
    shell = (r_near <= 0.35 + reach) & (r_far >= 0.35 - reach)
    ball = b_near <= 0.1 + margin
    out = np.zeros(shell.shape + (2,))
    out[..., 1] = np.where(shell | ball, 255.0, 0.0)
    return out


def pyramid(n0: int, memory_limit: str, lod_bias: float = 0.0, level=None, ranges: bool = True):
    from voxray.multiscale import from_pyramid

    count = int(math.log2(n0 // COARSEST)) + 1 if n0 > COARSEST else 1
    s = 1.0 / n0
    known = [lambda lv=lv: brick_ranges(n0, lv) for lv in range(count)] if ranges else None
    return from_pyramid([level_array(n0, lv) for lv in range(count)], spacing=(s, s, s), name=f"phantom{n0}",
                        memory_limit=memory_limit, lod_bias=lod_bias, level=level, brick_ranges=known)


def one(n0: int, side: int, memory_limit: str, first_only: bool = False) -> dict:
    t = time.perf_counter()
    import dask.array  # noqa: F401  (the source's library: a viewer has it loaded before it opens a store)

    import voxray

    imports = time.perf_counter() - t
    kw = dict(size=(side, side), cmap="bone", range=(0, 255), elevation=25, azimuth=30)
    # The first image, as the viewer shows it: open, then the coarsest level (a brick or a few).
    t0 = time.perf_counter()
    ms = pyramid(n0, memory_limit, level=-1)
    voxray.render(ms, **kw)
    first = time.perf_counter() - t0
    coarse = dict(ms.last_frame)
    if first_only:
        return dict(side=n0, image=side, levels=len(ms.levels), coarse_level=coarse["level"],
                    coarse_bricks=coarse["bricks_read"], first_s=first, imports_s=imports,
                    peak_rss_mib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    # Then full quality: the level whose voxel projects to about a pixel (lod_bias 0).
    ms.level = None
    t1 = time.perf_counter()
    img = voxray.render(ms, **kw)
    full = time.perf_counter() - t1
    frame1 = dict(ms.last_frame)
    t2 = time.perf_counter()
    voxray.render(ms, **dict(kw, azimuth=50))
    second = time.perf_counter() - t2
    frame2 = dict(ms.last_frame)
    assert np.asarray(img)[..., 3].any()
    return dict(side=n0, image=side, levels=len(ms.levels), level=frame1["level"],
                level_shape=ms.levels[frame1["level"]].shape[0], bricks=frame1["bricks"], total=frame1["bricks_total"],
                read1=frame1["bricks_read"], read2=frame2["bricks_read"], skipped1=frame1["bricks_skipped"],
                full_s=full, second_s=second,
                coarse_level=coarse["level"], coarse_bricks=coarse["bricks_read"], first_s=first, imports_s=imports,
                peak_rss_mib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)


def one_dolly(n0: int, side: int, dolly: float, memory_limit: str) -> dict:
    """A frame of the camera ``dolly`` times closer than the reset one: the near bricks want fine
    levels, the far ones coarse, so the frame mixes levels (outofcore.plan_bricks)."""
    import voxray
    from voxray import outofcore

    ms = pyramid(n0, memory_limit)
    cam = voxray.Camera.looking_at(outofcore._level_bounds(ms.levels[0]), elevation=25, azimuth=30, dolly=dolly)
    t = time.perf_counter()
    plan = outofcore.plan_bricks(ms, cam, side, side)
    plan_s = time.perf_counter() - t
    kw = dict(size=(side, side), cmap="bone", range=(0, 255), camera=cam)
    t = time.perf_counter()
    img = voxray.render(ms, **kw)
    frame_s = time.perf_counter() - t
    first = dict(ms.last_frame)
    t = time.perf_counter()
    voxray.render(ms, **dict(kw, camera=cam.copy().orbit(azimuth=5)))
    second_s = time.perf_counter() - t
    second = dict(ms.last_frame)
    assert np.asarray(img)[..., 3].any()
    return dict(side=n0, image=side, dolly=dolly, leaves=len(plan.leaves), wanted_gib=plan.nbytes / 2**30,
                plan_s=plan_s, levels=first["levels_drawn"], read1=first["bricks_read"], skipped1=first["bricks_skipped"],
                frame_s=frame_s, read2=second["bricks_read"], second_s=second_s,
                peak_rss_mib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sides", nargs="*", type=int, default=[512, 2048, 8192, 16384])
    parser.add_argument("--images", nargs="*", type=int, default=[512, 1024, 2048])
    parser.add_argument("--memory-limit", default="2GiB")
    parser.add_argument("--one", nargs=2, type=int, metavar=("SIDE", "IMAGE"))
    parser.add_argument("--first-only", action="store_true", help="only the first image (open + coarsest level)")
    parser.add_argument("--dolly", nargs="*", type=float,
                        help="mixed-level frames of the largest side at 1024^2, the camera this much closer")
    parser.add_argument("--one-dolly", nargs=3, type=float, metavar=("SIDE", "IMAGE", "DOLLY"))
    args = parser.parse_args()
    if args.one_dolly:
        n, side, d = args.one_dolly
        print(json.dumps(one_dolly(int(n), int(side), d, args.memory_limit)))
        return
    if args.dolly:
        n = args.sides[-1]
        print(f"{n}^3 at 1024^2, memory_limit {args.memory_limit}, chunks {CHUNK}^3, azimuth 30, elevation 25, "
              "then dolly (second frame: 5 degrees further)")
        print(f"{'dolly':>5} {'leaves':>6} {'wanted':>9} {'plan s':>6} {'levels drawn (bricks)':>34} {'read':>5} "
              f"{'unread':>6} {'frame s':>7} {'read 2nd':>8} {'2nd s':>6} {'peak RSS':>9}")
        for d in args.dolly:
            out = subprocess.run([sys.executable, __file__, "--one-dolly", str(n), "1024", str(d),
                                  "--memory-limit", args.memory_limit], capture_output=True, text=True, check=True)
            r = json.loads(out.stdout.strip().splitlines()[-1])
            levels = " ".join(f"L{k}:{v}" for k, v in r["levels"].items())
            print(f"{r['dolly']:>5g} {r['leaves']:>6} {r['wanted_gib']:>5.1f} GiB {r['plan_s']:>6.2f} {levels:>34} "
                  f"{r['read1']:>5} {r['skipped1']:>6} {r['frame_s']:>7.2f} {r['read2']:>8} {r['second_s']:>6.2f} "
                  f"{r['peak_rss_mib']:>6.0f} MiB", flush=True)
        return
    if args.one:
        print(json.dumps(one(args.one[0], args.one[1], args.memory_limit, args.first_only)))
        return
    runs = [(n, 1024) for n in args.sides] + [(args.sides[-1], s) for s in args.images if s != 1024]
    if args.first_only:
        print(f"{'volume':>7} {'image':>6} {'levels':>6} {'first image':>16} {'imports s':>9} {'peak RSS':>9}")
        for n, side in runs:
            out = subprocess.run([sys.executable, __file__, "--one", str(n), str(side), "--first-only"],
                                 capture_output=True, text=True, check=True)
            r = json.loads(out.stdout.strip().splitlines()[-1])
            first = f"L{r['coarse_level']} ({r['coarse_bricks']}) {r['first_s']:.2f} s"
            print(f"{r['side']:>6}^3 {r['image']:>5}^2 {r['levels']:>6} {first:>16} {r['imports_s']:>9.2f} "
                  f"{r['peak_rss_mib']:>6.0f} MiB", flush=True)
        return
    print(f"memory_limit {args.memory_limit}, chunks {CHUNK}^3, camera: reset, azimuth 30, elevation 25 "
          "(second frame: azimuth 50)")
    print(f"{'volume':>7} {'image':>6} {'levels':>6} {'drawn':>11} {'bricks':>11} {'read 1st':>8} {'read 2nd':>8} "
          f"{'unread':>6} {'first image':>16} {'full s':>7} {'2nd s':>6} {'peak RSS':>9}")
    for n, side in runs:
        out = subprocess.run([sys.executable, __file__, "--one", str(n), str(side), "--memory-limit", args.memory_limit],
                             capture_output=True, text=True, check=True)
        r = json.loads(out.stdout.strip().splitlines()[-1])
        drawn = f"L{r['level']} {r['level_shape']}^3"
        bricks = f"{r['bricks']}/{r['total']}"
        first = f"L{r['coarse_level']} ({r['coarse_bricks']}) {r['first_s']:.2f} s"
        print(f"{r['side']:>6}^3 {r['image']:>5}^2 {r['levels']:>6} {drawn:>11} {bricks:>11} {r['read1']:>8} "
              f"{r['read2']:>8} {r['skipped1']:>6} "
              f"{first:>16} {r['full_s']:>7.2f} {r['second_s']:>6.2f} {r['peak_rss_mib']:>6.0f} MiB", flush=True)


if __name__ == "__main__":
    main()
