"""Shared fixtures: where the shared real data lives."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def shared_data_dir() -> Path:
    """The project's shared/data folder: $TMMKIT_SHARED_DATA, or ../shared/data beside the repo."""
    env = os.environ.get("TMMKIT_SHARED_DATA")
    return Path(env) if env else ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    d = shared_data_dir()
    if not d.is_dir():
        pytest.skip(
            f"needs the project's shared data: not found at {d} "
            "(set TMMKIT_SHARED_DATA to the shared/data folder)"
        )
    return d


@pytest.fixture
def kitti(shared_data) -> Path:
    """The KITTI odometry sample kitti-odometry-seq1 (51 frames, calib.txt, poses.txt; KITTI,
    Geiger et al., CC BY-NC-SA 3.0: it stays in the shared folder)."""
    d = shared_data / "kitti-odometry-seq1"
    if not d.is_dir():
        pytest.skip(f"KITTI sample not found at {d} (shared data: set TMMKIT_SHARED_DATA)")
    return d
