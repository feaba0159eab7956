"""Bundled data sets (see ATTRIBUTION.md) and helpers to locate them."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

import numpy as np


def path(*parts: str) -> Path:
    """Path of a bundled data file, e.g. ``path("robust", "stackloss.csv")``."""
    return Path(str(files("tmmkit.data").joinpath(*parts)))


LEVELLING_PLANTED: dict[str, tuple[int, ...]] = {
    "no_outlier": (),
    "one_outlier": (0,),
    "two_outliers": (0, 5),
    "three_outliers": (0, 5, 7),
    "leverage": (2, 5),
}
"""The outliers planted in each case of :func:`levelling_network` (0-based; thesis appendix 2:
observations 1; 1, 6; 1, 6, 8; 3 and 6 swapped)."""


def levelling_network() -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The levelling network of the thesis's appendix 2: design A (9 x 4) and the five y cases [m]."""
    from tmmkit.io.tables import read_table

    A = read_table(path("levelling", "design.csv")).data
    cases = read_table(path("levelling", "cases.csv"))
    return A, {name: cases.data[:, j] for j, name in enumerate(cases.columns)}
