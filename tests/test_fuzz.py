"""The fuzz targets' oracle on their corpora, and a short coverage-guided run of each.

``bench/fuzz/targets.py`` defines the targets (every parser a user's file or option reaches) and
the oracle: a valid result or a clear ``VoxrayError``, nothing else. Every file of
``tests/fuzz_corpus/TARGET/`` (the seeds, and each crashing input a long run found) is replayed
here; the long runs themselves (``bench/fuzz/run.py``, 10^6 executions each) are recorded in
``bench/RESULTS.md``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench" / "fuzz"))

import targets  # noqa: E402

CASES = sorted((name, f) for name in targets.TARGETS for f in (targets.CORPUS / name).glob("*")
               if (targets.CORPUS / name).is_dir())


def test_every_target_has_seeds():
    assert {name for name, _ in CASES} == set(targets.TARGETS)


@pytest.mark.parametrize("name,path", CASES, ids=[f"{n}/{p.name}" for n, p in CASES])
def test_corpus_meets_the_oracle(name, path):
    targets.check(name, path.read_bytes())


def test_the_oracle_catches_a_stray_exception(monkeypatch):
    def broken(data: bytes) -> None:
        raise KeyError("not a voxray error")

    monkeypatch.setitem(targets.TARGETS, "broken", broken)
    with pytest.raises(targets.Finding, match="KeyError"):
        targets.check("broken", b"")


@pytest.mark.parametrize("name", sorted(targets.TARGETS))
def test_short_fuzz_run(name, tmp_path):
    pytest.importorskip("atheris")
    env = dict(os.environ, PYTHONPATH=str(ROOT / "python"))
    if env.get("VOXRAY_DATA"):
        # The run starts in tmp_path: a relative data folder would point nowhere there.
        env["VOXRAY_DATA"] = str(Path(env["VOXRAY_DATA"]).resolve())
    proc = subprocess.run([sys.executable, str(ROOT / "bench" / "fuzz" / "run.py"), name, "-runs=100",
                           "-max_total_time=6", "-timeout=20"], capture_output=True, text=True, cwd=tmp_path,
                          env=env, timeout=180)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Done " in proc.stderr, proc.stderr[-2000:]
