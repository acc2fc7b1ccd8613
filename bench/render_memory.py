"""Transient memory of a render on a 1 GiB memory-mapped volume, per blend mode (issue 27).

Usage (from the repository root)::

    .venv/bin/python bench/render_memory.py              # 1 GiB uint8, every blend mode, 256x256
    .venv/bin/python bench/render_memory.py --side 512 --modes mip composite

The volume is a ``--side``^3 uint8 file (default 1024^3 = 1 GiB: the synthetic blob shell of
``bench/run.py`` at 256^3, repeated 4x along each axis, written once to ``$TMPDIR``) opened with
``np.memmap`` (read-only), so its pages are file-backed and shared with the page cache. Each mode
renders in its own subprocess: two frames (the first builds the skip data, the second reuses it).
A thread samples the process's anonymous resident memory (``RssAnon`` in ``/proc/self/status``)
every 2 ms; the transient is its peak during the frames minus its value before the first, i.e.
what the render allocates, not the mapped voxels it reads. The budget (docs/performance.md) is
0.3x the volume + 64 MiB.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
MODES = ("composite", "mip", "minip", "average", "additive", "shaded")


def volume_path(side: int) -> str:
    path = os.path.join(tempfile.gettempdir(), f"voxray-memory-{side}.u8")
    if os.path.exists(path) and os.path.getsize(path) == side ** 3:
        return path
    sys.path.insert(0, HERE)
    import run

    reps = max(1, side // 256)
    tile = np.round(run._synthetic_blobs(side // reps) * 255.0).astype(np.uint8)
    tmp = path + f".{os.getpid()}"
    out = np.memmap(tmp, dtype=np.uint8, mode="w+", shape=(side, side, side))
    n = side // reps
    for k in range(reps):
        for j in range(reps):
            for i in range(reps):
                out[k * n:(k + 1) * n, j * n:(j + 1) * n, i * n:(i + 1) * n] = tile
    out.flush()
    del out
    os.replace(tmp, path)
    return path


def _anon_mib() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("RssAnon:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("no RssAnon in /proc/self/status")


def worker(path: str, side: int, mode: str, size: int) -> dict:
    import voxray

    arr = np.memmap(path, dtype=np.uint8, mode="r", shape=(side, side, side))
    vol = voxray.Volume(arr)
    blend = {"shaded": "composite"}.get(mode, mode)
    kw = dict(blend=blend, shade=mode == "shaded", color=voxray.ColorTF([(0, 0.3, 0.3, 0.3), (255, 1, 0.6, 0.2)]),
              opacity=voxray.OpacityTF([(40, 0.0), (255, 0.35)]), size=(size, size), backend="cpu")
    base = _anon_mib()
    peak = [base]
    done = threading.Event()

    def sample():
        while not done.is_set():
            peak[0] = max(peak[0], _anon_mib())
            time.sleep(0.002)

    t = threading.Thread(target=sample, daemon=True)
    t.start()
    seconds = []
    for frame in range(2):
        t0 = time.perf_counter()
        voxray.render(vol, azimuth=30 + 36 * frame, elevation=20, **kw)
        seconds.append(time.perf_counter() - t0)
    done.set()
    t.join()
    peak[0] = max(peak[0], _anon_mib())
    return dict(mode=mode, base_mib=base, peak_mib=peak[0], transient_mib=peak[0] - base, seconds=seconds)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--side", type=int, default=1024, help="volume side in voxels (default 1024: 1 GiB of uint8)")
    ap.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES)
    ap.add_argument("--size", type=int, default=256, help="image side (default 256)")
    ap.add_argument("--worker", nargs=4, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        path, side, mode, size = args.worker
        print(json.dumps(worker(path, int(side), mode, int(size))))
        return 0
    path = volume_path(args.side)
    volume_mib = args.side ** 3 / 2 ** 20
    budget = 0.3 * volume_mib + 64.0
    print(f"volume {args.side}^3 uint8 = {volume_mib:.0f} MiB, memory-mapped from {path}; image {args.size}^2; "
          f"budget 0.3x volume + 64 MiB = {budget:.0f} MiB")
    print("| mode | transient MiB (peak RssAnon - before) | within budget | frame 1 s | frame 2 s |")
    print("|---|---|---|---|---|")
    worst = 0.0
    for mode in args.modes:
        cmd = [sys.executable, os.path.abspath(__file__), "--worker", path, str(args.side), mode, str(args.size)]
        p = subprocess.run(cmd, capture_output=True, text=True)
        lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
        if p.returncode != 0 or not lines:
            print(f"| {mode} | ERROR: {(p.stderr or p.stdout).strip().splitlines()[-1:]} | | | |")
            worst = float("inf")
            continue
        r = json.loads(lines[-1])
        worst = max(worst, r["transient_mib"])
        print(f"| {mode} | {r['transient_mib']:.0f} | {'yes' if r['transient_mib'] <= budget else 'NO'} | "
              f"{r['seconds'][0]:.1f} | {r['seconds'][1]:.1f} |", flush=True)
    return 0 if worst <= budget else 1


if __name__ == "__main__":
    sys.exit(main())
