"""Shared pytest fixtures for voxray's tests (the CI rule on skips is in the root conftest.py)."""

from __future__ import annotations

import os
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
