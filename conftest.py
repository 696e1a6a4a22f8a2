"""Shared pytest fixtures: where the real data is, and the repository root."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent
SHARED_DATA = REPO_ROOT.parent / "shared" / "data"
SHARED_CAPTURES = REPO_ROOT.parent / "shared" / "captures"
SAMPLE_DIR = REPO_ROOT / "gdgaco_mav" / "data"


def _require(path: Path) -> Path:
    if path.exists():
        return path
    if os.environ.get("CI"):
        pytest.fail(f"{path} is missing: CI must have ../shared beside the clone")
    pytest.skip(f"{path} not found (tests on real shared data need ../shared beside the repository)")


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO_ROOT


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` (real SRTM tiles, DEMs, DSMs); skipped outside CI when absent."""
    return _require(SHARED_DATA)


@pytest.fixture(scope="session")
def shared_captures() -> Path:
    """``../shared/captures`` (real ArduPilot SITL tlog)."""
    return _require(SHARED_CAPTURES)


@pytest.fixture(scope="session")
def sample_dir() -> Path:
    """Real terrain shipped inside the package (always present)."""
    return SAMPLE_DIR
