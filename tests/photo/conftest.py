"""Synthetic tie point files and camera files for the photo tests."""

from pathlib import Path

import numpy as np
import pytest

from tmmkit.photo.synthetic import add_wrong_matches, synthetic_pair
from tmmkit.photo.tiepoints import TiePoints, write_tiepoints

CAMERA = """[camera]
width = 1920
height = 1080
focal_px = 1400.0
cx = 960.0
cy = 540.0
model = "brown"
"""


def to_pixels(xe: np.ndarray) -> np.ndarray:
    """Image coordinates (y up, from the principal point) to pixels of CAMERA."""
    return np.column_stack([xe[:, 0] + 960.0, 540.0 - xe[:, 1]])


def write_pair(path: Path, xe1, xe2, sigma: float = 0.15) -> Path:
    n = len(xe1)
    tp = TiePoints([str(i) for i in range(n)], [str(i) for i in range(n)], to_pixels(xe1),
                   to_pixels(xe2), np.full((n, 4), sigma), np.arange(n), np.arange(n) + 1)
    write_tiepoints(path, tp, header="synthetic pair")
    return path


@pytest.fixture
def camera_file(tmp_path) -> Path:
    p = tmp_path / "cam.toml"
    p.write_text(CAMERA)
    return p


@pytest.fixture
def contaminated_pair(tmp_path):
    pair = synthetic_pair(150, scene="relief", base="sideways", noise_px=0.15, seed=31)
    x1, x2, out = add_wrong_matches(pair, 0.3, seed=32)
    return write_pair(tmp_path / "pair.txt", x1, x2), pair, out


@pytest.fixture
def pair_writer():
    """write_pair(path, xe1, xe2[, sigma]) as a fixture (test modules here are not a package)."""
    return write_pair
