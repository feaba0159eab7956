"""Robust scales of residuals (thesis eq 3, eq 12).

- ``mad``: S = median|r - median(r)| / 0.6745 (the thesis's eq 3; consistent for the normal);
- ``mad0``: S = median|r| / 0.6745 (the MAD about zero, as MASS::rlm's default);
- :func:`lms_scale`: the Rousseeuw-Leroy first scale of LMS/LTS,
  S0 = 1.4826 (1 + 5 / (m - n)) sqrt(median(r^2)) (eq 12, corrected: the factor is outside the root).
"""

from __future__ import annotations

import numpy as np

from tmmkit.errors import InputError

MAD_CONSTANT = 0.6744897501960817
"""Phi^-1(3/4): the MAD of a standard normal."""

SCALES = ("mad", "mad0")


def mad(r: np.ndarray) -> float:
    """MAD about the median, divided by Phi^-1(3/4) (eq 3)."""
    r = np.asarray(r, dtype=float)
    return float(np.median(np.abs(r - np.median(r))) / MAD_CONSTANT)


def mad0(r: np.ndarray) -> float:
    """MAD about zero, divided by Phi^-1(3/4) (MASS::rlm's scale)."""
    return float(np.median(np.abs(np.asarray(r, dtype=float))) / MAD_CONSTANT)


def robust_scale(r: np.ndarray, kind: str = "mad") -> float:
    """Dispatch on ``kind`` in :data:`SCALES`."""
    if kind == "mad":
        return mad(r)
    if kind == "mad0":
        return mad0(r)
    raise InputError(f"unknown scale {kind!r}; expected one of {', '.join(SCALES)}")


def lms_scale(r: np.ndarray, n_params: int) -> float:
    """Rousseeuw & Leroy (1987) preliminary scale of LMS: 1.4826 (1 + 5/(m - n)) sqrt(med r^2)."""
    r = np.asarray(r, dtype=float)
    m = r.size
    corr = 1.0 + 5.0 / (m - n_params) if m > n_params else 1.0
    return float(1.4826 * corr * np.sqrt(np.median(r * r)))
