"""The bench's profile probe names the engine's functions by hand: keep those names real.

``bench/probes/profile.py`` sums timer samples per part of the engine by the innermost engine
function of each sample. A function renamed in ``crates/voxray-core/src`` but not in the probe's
table would silently move its time to "other"; this catches that.
"""

import importlib.util
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "bench"


def _profile_probe():
    sys.path.insert(0, str(BENCH))
    try:
        spec = importlib.util.spec_from_file_location("bench_profile_probe", BENCH / "probes" / "profile.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(BENCH))
    return module


def test_every_function_the_profile_probe_names_is_in_the_engine():
    probe = _profile_probe()
    defined = {name for names in probe.function_lines().values() for name in names}
    listed = set(probe.PART_OF)
    assert "render_block_avx2" in defined and "cells_drawn" in defined  # the source was read
    assert sorted(listed - defined) == []


def test_the_profile_probe_gives_each_function_one_part():
    probe = _profile_probe()
    seen = {}
    for part, functions in probe.PARTS.items():
        for f in functions:
            assert f not in seen, f"{f} is in both {seen[f]!r} and {part!r}"
            seen[f] = part
