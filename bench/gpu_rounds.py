"""Interleaved rounds of bench/gpu.py: GPU renderers (or shader variants) timed against each other.

This 2-core machine is too noisy for one run against another, and VTK's GPU mapper slows more
than voxray under load, so a comparison is only as good as its interleaving. Each round runs one
``bench/gpu.py`` process per variant, in the order given; a cell is the median over the rounds
of each round's median frame (the frames after the first), with the rounds listed, and the first
frames (upload, packing and the pipeline's build) as their range over the rounds. The table ends
with each variant's ratio to the first: with ``vtk`` first, VTK / voxray.

A variant is ``NAME=RENDERER[:WGSL_DIR][|VAR=VALUE...]``: a ``bench/gpu.py`` renderer (``vtk``,
``voxray-exact``, ``voxray-fast``, ``pygfx``, ...), optionally with edited shaders read from
``WGSL_DIR`` (``VOXRAY_WGSL_DIR``: a cut or a variant of one ``.wgsl`` file, timed without a
rebuild) and environment settings (``PYTHONPATH=dir`` runs another build of the package).
``--once NAME`` runs a variant in the first round only (pygfx, slow and only a reference)::

    .venv/bin/python bench/gpu_rounds.py vtk=vtk exact=voxray-exact fast=voxray-fast \\
        --scenes synth-mip synth-composite --n 128 --size 256 --rounds 5 --frames 8
    .venv/bin/python bench/gpu_rounds.py vtk=vtk exact=voxray-exact pygfx=pygfx --once pygfx \\
        --scenes synth-composite synth-mip synth-shaded mni-composite mni-mip ct-composite ct-mip frog \\
        --n 256,512 --size 1024 --rounds 3 --frames 3
    .venv/bin/python bench/gpu_rounds.py main=voxray-exact cut=voxray-exact:/tmp/cut --scenes ct-mip --size 512

Runs on the software adapter (``--backend gpu-software``) unless ``--backend gpu``; the data as
``bench/gpu.py`` finds it (``VOXRAY_DATA``).
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def parse_variant(text: str) -> tuple[str, str, dict[str, str]]:
    """(name, renderer, environment changes) of ``NAME=RENDERER[:WGSL_DIR][|VAR=VALUE...]``."""
    name, sep, spec = text.partition("=")
    if not sep or not name or not spec:
        raise argparse.ArgumentTypeError(f"variant {text!r}: write NAME=RENDERER[:WGSL_DIR][|VAR=VALUE...]")
    spec, *settings = spec.split("|")
    renderer, _, wgsl_dir = spec.partition(":")
    env = {"VOXRAY_WGSL_DIR": wgsl_dir} if wgsl_dir else {}
    for setting in settings:
        key, sep, value = setting.partition("=")
        if not sep or not key:
            raise argparse.ArgumentTypeError(f"variant {name}: setting {setting!r} is not VAR=VALUE")
        env[key] = value
    return name, renderer, env


def run_once(renderer: str, env_changes: dict[str, str], args: argparse.Namespace) -> dict[str, tuple[float, float]]:
    """{scene title: (first frame ms, median ms)} of one bench/gpu.py process."""
    env = dict(os.environ, PYTHONPATH=str(ROOT / "python"))
    env.pop("VOXRAY_WGSL_DIR", None)
    env.update(env_changes)
    cmd = [sys.executable, str(ROOT / "bench" / "gpu.py"), "--backend", args.backend, "--size", str(args.size),
           "--frames", str(args.frames), "--renderers", renderer, "--scenes", *args.scenes]
    if args.n:
        cmd += ["--n", args.n]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT)
    if done.returncode != 0:
        sys.exit(f"gpu_rounds: {renderer} failed ({done.returncode}):\n{done.stderr[-2000:]}")
    times, title = {}, None
    for line in done.stdout.splitlines():
        if m := re.match(r"(\S+ \(.*\)) at \d+\^2", line):
            title = m.group(1)
        elif (m := re.search(r"first\s+([\d.]+)\s+then\s+([\d.]+)", line)) and title:
            times[title] = (float(m.group(1)), float(m.group(2)))
        elif line.startswith("  ") and title and "/voxray" not in line:
            print(f"  {title}: {line.strip()}", file=sys.stderr)
    return times


def ms(value: float) -> str:
    """Milliseconds to 3-4 significant figures."""
    return f"{value:.2f}" if value < 10 else f"{value:.1f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("variants", nargs="+", type=parse_variant, help="NAME=RENDERER[:WGSL_DIR][|VAR=VALUE...]")
    parser.add_argument("--scenes", nargs="+", default=["synth-mip"], help="bench/gpu.py's scenes")
    parser.add_argument("--n", default=None, help="synthetic volume sides, comma-separated (bench/gpu.py --n)")
    parser.add_argument("--size", type=int, default=512, help="image side (default 512)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--frames", type=int, default=4, help="frames after the first, per process")
    parser.add_argument("--backend", default="gpu-software", choices=["gpu-software", "gpu"])
    parser.add_argument("--once", nargs="*", default=[], help="variants run in the first round only")
    args = parser.parse_args()
    names = [v[0] for v in args.variants]
    if len(set(names)) != len(names):
        parser.error(f"variant names repeat: {names}")
    if unknown := set(args.once) - set(names):
        parser.error(f"--once names no variant: {sorted(unknown)}")
    rounds: dict[tuple[str, str], list[tuple[float, float]]] = {}
    titles: list[str] = []
    for r in range(args.rounds):
        for name, renderer, env in args.variants:
            if r > 0 and name in args.once:
                continue
            print(f"round {r + 1}/{args.rounds}: {name}", file=sys.stderr, flush=True)
            for title, t in run_once(renderer, env, args).items():
                rounds.setdefault((title, name), []).append(t)
                if title not in titles:
                    titles.append(title)
    print(f"| scene, {args.size}², ms | " + " | ".join(names) + " | " + " | ".join(f"{names[0]} / {n}" for n in names[1:])
          + " | first frames, " + " / ".join(names) + " |")
    print("|---" * (2 * len(names) + 1) + "|")
    for title in titles:
        medians = {n: statistics.median(t[1] for t in rounds[(title, n)]) for n in names if (title, n) in rounds}
        cells = [f"{ms(medians[n])} ({', '.join(ms(t[1]) for t in rounds[(title, n)])})" if n in medians else "-"
                 for n in names]
        base = medians.get(names[0])
        ratios = [f"{base / medians[n]:.2f}" if base and n in medians else "-" for n in names[1:]]
        firsts = ["-".join(f"{f:.0f}" for f in sorted({min(t[0] for t in rounds[(title, n)]),
                                                         max(t[0] for t in rounds[(title, n)])}))
                  if n in medians else "-" for n in names]
        print(f"| {title} | " + " | ".join(cells) + " | " + " | ".join(ratios) + " | " + " / ".join(firsts) + " |")


if __name__ == "__main__":
    main()
