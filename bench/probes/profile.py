"""Where a bench scene's render time goes, by part of the engine: a timer-sampled profile.

This machine's guest has no hardware counters, but ``perf record -e cpu-clock`` samples work.
For each scene this renders the bench's camera path (10 orbit frames at 512², one thread, the
data as ``bench/run.py`` gives voxray) ``--orbits`` times under ``perf record``, then maps every
sample in the native module back to the engine's source through the debug line tables
(``addr2line -i``: the innermost frame in ``crates/voxray-core/src``) and sums the samples per
part: ray and frame set-up, skip tests, sample positions, voxel reads, trilinear blend, table lookups,
gradients and shading, compositing, MIP's bounds and folds.

A sample lands on the instruction after the one the core was waiting for, so a part's share
includes the waits on what it reads (a table lookup's share is mostly its gather's latency).

It needs ``perf`` (Debian's linux-perf) and a build with line tables, made beside the normal one::

    CARGO_PROFILE_RELEASE_DEBUG=line-tables-only CARGO_TARGET_DIR=/tmp/voxray-prof \\
        cargo build --release -p voxray-py
    .venv/bin/python bench/probes/profile.py --lib /tmp/voxray-prof/release/lib_core.so
    .venv/bin/python bench/probes/profile.py --lib ... --scenes mni-composite ct-mip --orbits 5

Prints a markdown table: one row per scene, the parts' shares of the samples in the native
module (the render; Python and the image conversion are left out), and the ms per frame.
"""

from __future__ import annotations

import argparse
import collections
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1]
REPO = BENCH.parent
SRC = REPO / "crates" / "voxray-core" / "src"
sys.path.insert(0, str(BENCH))

import run as B  # noqa: E402

WORKER = r"""
import sys, time
sys.path.insert(0, sys.argv[1]); sys.path.insert(0, sys.argv[2])
import run as B, voxray
scene = B.SCENES[sys.argv[3]]
arr, spacing, origin, (slope, intercept) = B.load_stored(scene["data"])
_, xk = B.scene_tf(scene)
vol = voxray.Volume(arr, spacing=spacing, origin=origin, direction=B.data_direction(scene["data"]),
                    rescale_slope=slope, rescale_intercept=intercept)
# The settings bench/run.py gives voxray (opacity unit distance, interpolation, background).
kw = dict(sample_distance=float(min(spacing)), blend=scene["blend"], interpolation=B.scene_interpolation(scene),
          shade=scene["shade"], opacity_unit_distance=B.opacity_unit_distance(spacing), background=(0.0, 0.0, 0.0),
          size=(int(sys.argv[5]), int(sys.argv[5])), threads=1, backend="cpu", **xk)
cam = voxray.Camera.looking_at(vol.bounds, aspect=1.0, azimuth=B.AZIMUTH0, elevation=B.ELEVATION0)
voxray.render(vol, camera=cam, **kw)  # the per-volume skip data and bounds, built once
print("ready", flush=True)
sys.stdin.readline()  # perf is attached: the profile starts here
n = 0
t = time.process_time()
for _ in range(int(sys.argv[4])):
    for k in range(10):
        cam.azimuth(B.ORBIT_STEP)
        voxray.render(vol, camera=cam, **kw)
        n += 1
print((time.process_time() - t) / n * 1e3)
"""

# The engine's functions, by part. A sample is counted for the innermost engine function its
# inline chain names; functions not listed count as "other".
PARTS = {
    "ray, frame set-up": {"slab", "entry", "clip_ray", "span_from", "sample_grid", "ceil_i64", "drawn_interval",
                   "drawn_range", "ray", "inverse", "index_ray", "at", "transform_vector", "transform_point",
                   "norm", "scale", "normalize", "cross", "dot", "sub", "add", "cursor_within", "new"},
    "skip tests": {"cells_drawn", "coarse_indices", "next_piece", "next_run", "next_visible_run", "march_runs",
                   "next_extreme_run", "take", "stop", "covers", "pass_from"},
    "positions": {"positions", "positions_every", "sample"},
    "voxel reads": {"cells", "gather_pair", "gather", "gather_ends_u8", "pairs_along_i", "gathers", "lane",
                    "uniform", "differing", "cell"},
    "blend": {"blend", "trilinear_blend_batch", "trilinear", "trilinear_weights"},
    "table lookups": {"lookup_step_if_visible", "lookup_step_batch_if_visible", "lookup_step_batch", "locate",
                      "lookup_step_lanes", "lookup_step", "classify_first_sums", "classify_first_label_sums",
                      "label_entry"},
    "gradients, shading": {"interior_gradients", "cell_gradients", "world_gradient", "finish_batch",
                           "shade_batch", "powi_batch", "powi_inline", "shade", "finish_sample",
                           "gradient_opacity_factor", "scalar_gradient", "cell_gradient", "interior_cell_gradient"},
    "compositing": {"over", "composite_lanes", "composite_some", "composite_step", "finish_opaque",
                    "classify", "classify_cell", "classify_first_lanes", "composite_run_batched"},
    "MIP bounds, folds": {"extreme_packet", "fold_packet", "extreme_guessed", "extreme_batched", "extreme_from",
                          "extreme_serial", "cells_beating_each", "near_beating_each", "blocks_may_beat",
                          "lanes_beating", "corner_extreme", "fold_extreme", "lowered_guess", "saturated",
                          "packet_near", "extreme_pixel", "extreme_value"},
    "block loop": {"composite_block", "extreme_block", "render_block_avx2", "render_block_any", "render_block"},
}
PART_OF = {f: part for part, fs in PARTS.items() for f in fs}


def function_lines() -> dict[str, list[str]]:
    """For each engine source file (by its path under ``src``, e.g. ``render/mod.rs``), the
    enclosing function's name for each line (by the last ``fn`` line above it: enough to
    attribute the hot lines)."""
    out = {}
    for path in SRC.rglob("*.rs"):
        names, cur = [], "?"
        for line in path.read_text().splitlines():
            m = re.match(r"\s*(?:pub(?:\([a-z]+\))? )?(?:const )?(?:unsafe )?fn ([a-z_0-9]+)", line)
            if m:
                cur = m.group(1)
            names.append(cur)
        out[path.relative_to(SRC).as_posix()] = names
    return out


def module_symbols(data: Path) -> list[tuple[str, float]]:
    """(symbol, share of all samples in %) for the native module's symbols."""
    rep = subprocess.run(["perf", "report", "-i", str(data), "--no-children", "--dso", "_core.abi3.so",
                          "--sort", "symbol", "--stdio", "-q"], capture_output=True, text=True).stdout
    syms = []
    for line in rep.splitlines():
        m = re.match(r"\s*([0-9.]+)%\s+\[\.\]\s+(.+?)(?:\s+-\s+-)?\s*$", line)
        if m:
            syms.append((m.group(2), float(m.group(1))))
    return syms


def annotated(data: Path, symbol: str) -> list[tuple[float, int]]:
    """(local %, address) of each sampled instruction of ``symbol``."""
    ann = subprocess.run(["perf", "annotate", "-i", str(data), "--stdio", "--no-source", "-s", symbol],
                         capture_output=True, text=True).stdout
    rows = []
    for line in ann.splitlines():
        m = re.match(r"\s+([0-9.]+) :\s+([0-9a-f]+):", line)
        if m and float(m.group(1)) > 0:
            rows.append((float(m.group(1)), int(m.group(2), 16)))
    return rows


def attribute(lib: Path, addresses: list[int], fn_lines) -> dict[int, tuple[str, str]]:
    """Address -> (part, function), through ``addr2line -i`` (innermost engine frame)."""
    out = subprocess.run(["addr2line", "-a", "-i", "-e", str(lib)] + [hex(a) for a in addresses],
                         capture_output=True, text=True).stdout.splitlines()
    frames: dict[int, list[str]] = {}
    cur = None
    for line in out:
        if line.startswith("0x"):
            cur = int(line, 16)
            frames[cur] = []
        elif cur is not None:
            # The path under the core's src (files of folder modules share names: mod.rs, avx2.rs).
            frames[cur].append(line.rsplit("voxray-core/src/", 1)[-1].split(" ")[0])
    parts = {}
    for a in addresses:
        part, function = "other", "?"
        for loc in frames.get(a, []):
            file, _, ln = loc.partition(":")
            if file in fn_lines and ln.isdigit() and 0 < int(ln) <= len(fn_lines[file]):
                function = f"{file[:-3]}::{fn_lines[file][int(ln) - 1]}"
                part = PART_OF.get(fn_lines[file][int(ln) - 1], "other")
                break
        parts[a] = (part, function)
    return parts


def profile(scene: str, pkg: Path, orbits: int, tmp: Path, fn_lines, lib: Path, size: int = 512):
    data = tmp / f"{scene}.data"
    # perf attaches once the data is loaded and the first frame has built the per-volume data, so
    # the profile holds the orbit's frames only.
    worker = subprocess.Popen([sys.executable, "-c", WORKER, str(pkg), str(BENCH), scene, str(orbits), str(size)],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    if worker.stdout.readline().strip() != "ready":
        raise SystemExit(f"{scene}: the worker failed before rendering")
    rec = subprocess.Popen(["perf", "record", "-q", "-e", "cpu-clock", "-F", "4000", "-o", str(data),
                            "-p", str(worker.pid)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    time.sleep(1.0)
    worker.stdin.write("go\n")
    worker.stdin.flush()
    out, _ = worker.communicate()
    _, err = rec.communicate()
    if worker.returncode != 0 or rec.returncode not in (0, -2):
        raise SystemExit(f"{scene}: worker exit {worker.returncode}, perf exit {rec.returncode}: {err.strip()[-400:]}")
    ms = float(out.split()[-1])
    shares: collections.Counter[str] = collections.Counter()
    functions: collections.Counter[str] = collections.Counter()
    for symbol, pct in module_symbols(data):
        rows = annotated(data, symbol)
        if not rows:
            shares["other"] += pct
            functions[symbol] += pct
            continue
        parts = attribute(lib, [a for _, a in rows], fn_lines)
        local = sum(p for p, _ in rows)
        for p, a in rows:
            shares[parts[a][0]] += pct * p / local
            functions[parts[a][1]] += pct * p / local
    total = sum(shares.values())
    return ms, {k: 100.0 * v / total for k, v in shares.items()}, {k: 100.0 * v / total for k, v in functions.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lib", required=True, type=Path, help="lib_core.so built with line tables (see above)")
    ap.add_argument("--scenes", nargs="+", default=B.DEFAULT_SCENES, choices=B.DEFAULT_SCENES, metavar="SCENE")
    ap.add_argument("--orbits", type=int, default=3, help="times round the 10-frame camera path (default 3)")
    ap.add_argument("--size", type=int, default=512, help="image width and height (default 512)")
    ap.add_argument("--functions", type=int, default=0, metavar="N",
                    help="also print each scene's N largest engine functions (innermost frames)")
    args = ap.parse_args()
    if shutil.which("perf") is None:
        raise SystemExit("perf is not installed (Debian: apt-get install linux-perf)")
    fn_lines = function_lines()
    columns = list(PARTS) + ["other"]
    print("| scene | ms/frame (1 thread) | " + " | ".join(columns) + " |")
    print("|---|---|" + "---|" * len(columns))
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        pkg = tmp / "pkg"
        # The package from the repository, with the profiled build as its native module.
        shutil.copytree(REPO / "python" / "voxray", pkg / "voxray",
                        ignore=shutil.ignore_patterns("_core*.so", "__pycache__"))
        shutil.copy(args.lib, pkg / "voxray" / "_core.abi3.so")
        for scene in args.scenes:
            ms, shares, functions = profile(scene, pkg, args.orbits, tmp, fn_lines, args.lib, args.size)
            cells = " | ".join(f"{shares.get(c, 0.0):.0f}%" for c in columns)
            print(f"| {scene} | {ms:.1f} | {cells} |", flush=True)
            for name, share in sorted(functions.items(), key=lambda kv: -kv[1])[:args.functions]:
                print(f"    {share:5.1f}%  {name}", file=sys.stderr)


if __name__ == "__main__":
    main()
