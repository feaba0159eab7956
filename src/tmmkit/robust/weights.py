"""The one check of the a priori weights p_i (m,) that every robust estimator takes.

Two meanings, by the family of the estimator (stated by ``zero_allowed``):

- the M-type, S/MM and rank estimators (IRLS on sqrt(p)-scaled rows) accept p_i = 0: the
  observation takes no part (weight 0, never flagged);
- the hard-trimming ones (LMS/LTS, Forward Search, RANSAC) whiten by sqrt(p) and need every
  p_i > 0 (their subsets and h count observations).

Default (None): ones. Units: p_i = sigma0^2 / sigma_i^2, dimensionless.
"""

from __future__ import annotations

import numpy as np

from tmmkit.errors import InputError


def check_weights(weights: np.ndarray | None, m: int, *, zero_allowed: bool) -> np.ndarray:
    """A priori weights p (m,), checked finite and >= 0 (``zero_allowed``) or > 0."""
    if weights is None:
        return np.ones(m)
    p = np.asarray(weights, dtype=float)
    ok = p.shape == (m,) and bool(np.all(np.isfinite(p)))
    ok = ok and bool(np.all(p >= 0) if zero_allowed else np.all(p > 0))
    if not ok:
        what = "non-negative finite values" if zero_allowed else "finite positive numbers"
        raise InputError(f"weights must be {m} {what}")
    return p
