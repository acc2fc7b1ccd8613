"""bench/abuse.py's catalogue of bad input (issue 23), held at zero crashes, hangs and losses."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_no_crash_no_hang_no_data_loss(tmp_path):
    out = tmp_path / "abuse.json"
    env = dict(os.environ, PYTHONPATH=str(ROOT / "python"))
    proc = subprocess.run([sys.executable, str(ROOT / "bench" / "abuse.py"), "--json", str(out), "--timeout", "60"],
                          capture_output=True, text=True, errors="replace", env=env, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(out.read_text())
    bad = [row for row in result["rows"] if row[2] in ("crash", "hang", "data loss")]
    assert not bad, "\n".join(f"{r[2]}: {r[0]} {r[1]}: {r[3]}" for r in bad)
    assert result["counts"]["clear"] >= 79, result["counts"]
