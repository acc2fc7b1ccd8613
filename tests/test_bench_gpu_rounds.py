"""bench/gpu_rounds.py, the interleaving driver bench/RESULTS.md's GPU tables come from: its
variant syntax and one real round on the software adapter, whose table must hold both variants'
times and their ratio."""

import argparse
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

from voxray.render import gpu_adapters

ROOT = Path(__file__).resolve().parents[1]


def _rounds():
    spec = importlib.util.spec_from_file_location("bench_gpu_rounds", ROOT / "bench" / "gpu_rounds.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_variant_names_its_renderer_shaders_and_settings():
    parse = _rounds().parse_variant
    assert parse("exact=voxray-exact") == ("exact", "voxray-exact", {})
    assert parse("cut=voxray-exact:/tmp/cut|PYTHONPATH=/tmp/old|A=1") == (
        "cut", "voxray-exact", {"VOXRAY_WGSL_DIR": "/tmp/cut", "PYTHONPATH": "/tmp/old", "A": "1"})
    for bad in ("voxray-exact", "=vtk", "x=", "x=vtk|NOEQUALS"):
        with pytest.raises(argparse.ArgumentTypeError, match="variant"):
            parse(bad)


@pytest.mark.skipif(not any(a["software"] for a in gpu_adapters()[0]),
                    reason="no software GPU adapter (install mesa-vulkan-drivers for lavapipe)")
def test_one_round_gives_a_table_with_both_variants_and_their_ratio():
    done = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "gpu_rounds.py"), "exact=voxray-exact", "fast=voxray-fast",
         "--scenes", "synth-mip", "--n", "16", "--size", "16", "--rounds", "1", "--frames", "1"],
        capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.returncode == 0, done.stderr
    rows = [line for line in done.stdout.splitlines() if line.startswith("| synth-mip (16x16x16 float32)")]
    assert len(rows) == 1, done.stdout
    cells = [c.strip() for c in rows[0].strip("|").split("|")]
    exact, fast, ratio = float(cells[1].split()[0]), float(cells[2].split()[0]), float(cells[3])
    assert exact > 0 and fast > 0 and ratio == pytest.approx(exact / fast, abs=0.02)
