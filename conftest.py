"""pytest's root configuration: under CI a skipped test fails (for the tests and the doctests alike).

It lives at the repository root so that it covers ``tests/`` and ``--doctest-modules python/voxray``.
"""

from __future__ import annotations

import os

import pytest

#: Under ``CI=true`` a skipped test fails, unless its node id starts with a key here; the value says
#: why the skip is legitimate on a CI machine. Keep this list short: a skip that hides a broken
#: install (a missing wheel, no lavapipe, no EGL) must fail CI, not pass it.
CI_MAY_SKIP: dict[str, str] = {}

#: True where the suite runs as CI (``.ci/run`` exports ``CI=true``).
IN_CI = os.environ.get("CI", "").strip().lower() in {"1", "true", "yes"}


def _allowed(nodeid: str) -> bool:
    return any(nodeid.startswith(prefix) for prefix in CI_MAY_SKIP)


def _fail_skip(report: pytest.BaseReport, nodeid: str) -> None:
    reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
    reason = reason.removeprefix("Skipped: ")
    report.outcome = "failed"
    report.longrepr = (
        f"{nodeid} was skipped under CI=true ({reason}); CI allows no skip outside "
        "conftest.py's CI_MAY_SKIP. Install what it needs in the Makefile / scripts/system-deps.sh."
    )


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo) -> object:
    outcome = yield
    report = outcome.get_result()
    if IN_CI and report.skipped and not hasattr(report, "wasxfail") and not _allowed(item.nodeid):
        _fail_skip(report, item.nodeid)


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector: pytest.Collector) -> object:
    # A module-level ``pytest.importorskip`` skips the whole file at collection.
    outcome = yield
    report = outcome.get_result()
    if IN_CI and report.skipped and not _allowed(report.nodeid):
        _fail_skip(report, report.nodeid)


@pytest.fixture(autouse=True)
def _environment_restored() -> object:
    """Each test leaves ``os.environ`` as it found it. dask.distributed's LocalCluster sets
    PYTHONHASHSEED, OMP_NUM_THREADS and others in the parent process when it starts workers, and
    every later subprocess (the fuzz runs, the next cluster's workers) would inherit them."""
    saved = dict(os.environ)
    yield
    if dict(os.environ) != saved:
        os.environ.clear()
        os.environ.update(saved)
