"""Angle helpers: wrapping and circular means (radians).

Every difference or mean of headings in tmmkit goes through these, so that 359 deg and 1 deg are
2 deg apart and average to 0 deg.
"""

from __future__ import annotations

import numpy as np

_TWO_PI = 2.0 * np.pi
_INV_TWO_PI = 1.0 / _TWO_PI


def wrap(angle: np.ndarray | float) -> np.ndarray:
    """Wrap angles [rad] to [-pi, pi)."""
    a = np.asarray(angle, dtype=float)
    return a - _TWO_PI * np.floor((a + np.pi) * _INV_TWO_PI)


def circular_mean(
    angles: np.ndarray, weights: np.ndarray | None = None, axis: int = 0
) -> np.ndarray:
    """Weighted circular mean [rad] of ``angles`` along ``axis``: atan2(sum w sin, sum w cos).

    Weights may be negative (unscented weights); the result is the direction of the weighted
    resultant vector.
    """
    angles = np.asarray(angles, dtype=float)
    if weights is None:
        s = np.sin(angles).mean(axis=axis)
        c = np.cos(angles).mean(axis=axis)
    else:
        w = np.moveaxis(np.asarray(weights, dtype=float), 0, 0)
        s = np.tensordot(w, np.moveaxis(np.sin(angles), axis, 0), axes=(0, 0))
        c = np.tensordot(w, np.moveaxis(np.cos(angles), axis, 0), axes=(0, 0))
    return np.arctan2(s, c)
