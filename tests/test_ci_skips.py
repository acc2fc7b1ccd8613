"""Under CI=true a skipped test fails (the root conftest.py), so a broken install cannot pass as skips."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

CONFTEST = Path(__file__).resolve().parents[1] / "conftest.py"

INNER = '''
import pytest

def test_passes():
    assert 1 + 1 == 2

def test_skips():
    pytest.skip("needs something this machine lacks")

@pytest.mark.skipif(True, reason="a marker skip")
def test_marked():
    pass

@pytest.mark.xfail(reason="an expected failure is not a skip")
def test_xfails():
    assert False
'''

INNER_MODULE_SKIP = '''
import pytest
pytest.importorskip("a_module_that_does_not_exist_here")

def test_never_runs():
    pass
'''


def _run(tmp_path: Path, ci: str, allow: str = "", module: str = INNER) -> subprocess.CompletedProcess:
    tmp_path = tmp_path / ("inner" if module is INNER else "module")
    tmp_path.mkdir()
    (tmp_path / "conftest.py").write_text(CONFTEST.read_text().replace(
        "CI_MAY_SKIP: dict[str, str] = {}", f"CI_MAY_SKIP: dict[str, str] = {{{allow}}}"))
    (tmp_path / ("test_inner.py" if module is INNER else "test_module_skip.py")).write_text(module)
    env = {"PATH": "/usr/bin:/bin", "CI": ci, "VOXRAY_DATA": str(tmp_path)}
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rA", str(tmp_path)],
                          capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)


def _summary(proc: subprocess.CompletedProcess) -> str:
    return proc.stdout.strip().splitlines()[-1]


def test_outside_ci_skips_are_skips(tmp_path):
    proc = _run(tmp_path, ci="")
    assert proc.returncode == 0, proc.stdout
    assert "1 passed" in _summary(proc) and "2 skipped" in _summary(proc) and "1 xfailed" in _summary(proc)
    proc = _run(tmp_path, ci="", module=INNER_MODULE_SKIP)
    assert proc.returncode == 5 and "1 skipped" in _summary(proc), proc.stdout  # 5: no test ran


def test_under_ci_every_skip_fails_and_names_itself(tmp_path):
    proc = _run(tmp_path, ci="true")
    assert proc.returncode == 1, proc.stdout
    summary = _summary(proc)
    assert "1 passed" in summary and "1 xfailed" in summary and "skipped" not in summary, summary
    assert "1 failed" in summary and "1 error" in summary, summary  # the marker skips in set-up: an error
    assert "test_inner.py::test_skips was skipped under CI=true (needs something this machine lacks)" in proc.stdout
    assert "test_inner.py::test_marked was skipped under CI=true (a marker skip)" in proc.stdout


def test_under_ci_a_skipped_module_is_a_collection_error(tmp_path):
    proc = _run(tmp_path, ci="true", module=INNER_MODULE_SKIP)
    assert proc.returncode != 0 and "1 error" in _summary(proc), proc.stdout
    assert "test_module_skip.py was skipped under CI=true" in proc.stdout


def test_the_allow_list_lets_a_named_test_skip(tmp_path):
    proc = _run(tmp_path, ci="true", allow='"test_inner.py::test_skips": "a reason"')
    summary = _summary(proc)
    assert "1 skipped" in summary and "1 error" in summary and " failed" not in summary, summary
    assert "test_inner.py::test_marked was skipped under CI=true" in proc.stdout
