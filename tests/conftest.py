"""Shared pytest fixtures for voxray's tests (the CI rule on skips is in the root conftest.py)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

#: Folder with the real-world test volumes (each sub-folder has a README): the small copies kept in
#: the repository (tests/data), so a clone runs every test. Override with VOXRAY_DATA.
DATA = Path(os.environ.get("VOXRAY_DATA") or Path(__file__).resolve().parent / "data")


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The test-data folder; skips the test when it is not available (a failure under CI)."""
    if not DATA.is_dir():
        pytest.skip(f"voxray test data not found at {DATA} (set VOXRAY_DATA to its folder)")
    return DATA


#: Debian's Chromium, which the viewer's page tests drive through Playwright.
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="session")
def browser():
    """One headless Chromium for every page test of the run (test_viewer*.py)."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        if os.environ.get("CI"):
            raise
        pytest.skip("playwright is not installed (pip install playwright)")
    if CHROMIUM is None:
        if os.environ.get("CI"):
            raise AssertionError("Debian's chromium is missing: scripts/system-deps.sh installs it")
        pytest.skip("chromium is not installed (apt-get install chromium)")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox", "--disable-dev-shm-usage"])
        try:
            yield b
        finally:
            b.close()
