"""The a priori weights p_i (m,) of every robust estimator: one check and one meaning.

p_i = sigma0^2 / sigma_i^2, dimensionless; default (None) ones. A weight must be finite and
>= 0 (anything else is bad input: :class:`~tmmkit.errors.InputError`, a ValueError naming
``weights``). A weight 0 means, for every method, that the observation is excluded: it is removed
before the estimation (:func:`excludes_zero_weights`), so a fit with some zero weights is the fit
of the data without those rows, bit for bit (the random subsets of LMS/LTS, the Forward Search
and RANSAC are drawn among the rows kept, and h, the subset sizes and the trimming fractions count
those rows). The result reports the excluded observations back (``RobustResult.excluded``):
weight 0, never outliers, their residuals those of the final fit.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import numpy as np

from tmmkit.adjustment.gauss_markov import check_design
from tmmkit.errors import InputError
from tmmkit.robust.subsets import given_subset


def check_weights(weights: np.ndarray | None, m: int) -> np.ndarray:
    """A priori weights p (m,) checked finite and >= 0.

    Parameters
    ----------
    weights : array_like (m,) or None
        p_i = sigma0^2 / sigma_i^2 (dimensionless); None: ones.
    m : int
        Number of observations.

    Returns
    -------
    numpy.ndarray
        p as floats (m,).

    Raises
    ------
    tmmkit.errors.InputError
        When the shape is not (m,), or a weight is negative, NaN or infinite (the CLI's exit 2).
    """
    if weights is None:
        return np.ones(m)
    p = np.asarray(weights, dtype=float)
    if p.shape != (m,) or not bool(np.all(np.isfinite(p))) or not bool(np.all(p >= 0)):
        raise InputError(f"weights must be {m} finite non-negative numbers (0: observation "
                         "excluded)")
    if not np.any(p > 0):
        raise InputError("weights: every observation has weight 0")
    return p


def _local_subset(start: Any, rows: np.ndarray, m: int, n: int) -> np.ndarray:
    """A start subset of the m observations (indices or mask) as indices into ``rows``."""
    s = given_subset(start, m, n)
    if not np.all(np.isin(s, rows)):
        raise InputError("the start subset holds observations of weight 0 (excluded)")
    return np.searchsorted(rows, s)


def _final_residuals(A: np.ndarray, y: np.ndarray, x: np.ndarray, hooks: Any) -> np.ndarray:
    """y - A x of every row at the final estimate x: of the model linearised at x when the
    ``hooks`` linearise a nonlinear one (y_l - A_l x = -g(x), the misclosures at x, not the
    start linearisation's prediction of them)."""
    if hooks is not None and hooks.linearise is not None:
        A, y = check_design(*hooks.linearise(x))
    return y - A @ x


def excludes_zero_weights(method: Callable[..., Any]) -> Callable[..., Any]:
    """Give a robust estimator ``method(A, y, *, weights=None, **options)`` the one meaning of a
    zero weight: the rows of weight 0 are removed, ``method`` fits the others, and the result is
    re-expressed over all rows (:meth:`~tmmkit.robust.result.RobustResult.on_rows`: residuals
    y - A x of the excluded rows from the final fit; with ``hooks`` that linearise a nonlinear
    model, of its linearisation at the final estimate, :func:`_final_residuals`).

    Options that refer to rows follow them: a ``start`` subset (indices or a mask of the m rows)
    is renumbered, and ``hooks`` (:class:`~tmmkit.robust.hooks.ModelHooks`) see only the rows
    kept (:meth:`~tmmkit.robust.hooks.ModelHooks.on_rows`).
    """

    @functools.wraps(method)
    def fit_kept_rows(A: np.ndarray, y: np.ndarray, *, weights: np.ndarray | None = None,
                      **options: Any):
        A, y = check_design(A, y)
        m, n = A.shape
        p = check_weights(weights, m)
        if weights is None or np.all(p > 0):
            return method(A, y, weights=weights if weights is None else p, **options)
        rows = np.flatnonzero(p > 0)
        start = options.get("start")
        if start is not None and not isinstance(start, str):
            options["start"] = _local_subset(start, rows, m, n)
        hooks = options.get("hooks")
        if hooks is not None:
            options["hooks"] = hooks.on_rows(rows, m)
        res = method(A[rows], y[rows], weights=p[rows], **options)
        return res.on_rows(rows, _final_residuals(A, y, res.params, hooks))

    return fit_kept_rows


__all__ = ["check_weights", "excludes_zero_weights"]
