"""Shared pytest fixtures for voxray's tests."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

#: Folder with the shared real-world test volumes (each sub-folder has a README).
#: Override with the VOXRAY_DATA environment variable.
DATA = Path(
    os.environ.get("VOXRAY_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")
)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The shared test-data folder; skips the test when it is not available."""
    if not DATA.is_dir():
        pytest.skip(f"voxray test data not found at {DATA} (set VOXRAY_DATA to its folder)")
    return DATA
