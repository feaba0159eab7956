"""Robust estimation and outlier detection (thesis ch. 2 and appendix 2).

Every method works on the same model y = A x + e (A: m x n design, optional a priori weights) and
returns a :class:`RobustResult`. Use :func:`fit` with a method name, or the method's own function.

Methods: ``ls`` (least squares + Baarda data snooping), ``huber``, ``hampel``, ``mallows``,
``mallows-mcd``, ``s``, ``mm``, ``rank``, ``lms``, ``lts``, ``forward-search``, ``ransac``.
"""

from __future__ import annotations

import importlib
from typing import Any

import numpy as np

from tmmkit.errors import InputError
from tmmkit.robust.result import RobustResult

# method name -> (module, function); imported lazily so each estimator stays in its own module.
METHODS: dict[str, tuple[str, str]] = {
    "ls": ("tmmkit.robust.ls", "ls"),
    "huber": ("tmmkit.robust.mestimators", "huber"),
    "hampel": ("tmmkit.robust.mestimators", "hampel"),
    "mallows": ("tmmkit.robust.mestimators", "mallows"),
    "mallows-mcd": ("tmmkit.robust.mestimators", "mallows_mcd"),
    "s": ("tmmkit.robust.s_mm", "s_estimator"),
    "mm": ("tmmkit.robust.s_mm", "mm_estimator"),
    "rank": ("tmmkit.robust.rank", "rank"),
    "lms": ("tmmkit.robust.lxs", "lms"),
    "lts": ("tmmkit.robust.lxs", "lts"),
    "forward-search": ("tmmkit.robust.forward_search", "forward_search"),
    "ransac": ("tmmkit.robust.ransac", "ransac"),
}


def method_function(method: str):
    """The function implementing ``method`` (see :data:`METHODS`)."""
    try:
        module, name = METHODS[method]
    except KeyError:
        raise InputError(
            f"unknown method {method!r}; expected one of: {', '.join(METHODS)}"
        ) from None
    return getattr(importlib.import_module(module), name)


def fit(
    A: np.ndarray,
    y: np.ndarray,
    method: str = "lts",
    *,
    weights: np.ndarray | None = None,
    **options: Any,
) -> RobustResult:
    """Fit y = A x robustly with ``method``; ``options`` are the method's own keyword arguments.

    ``weights``: a priori weights p_i >= 0, 0 excluding the observation
    (:mod:`tmmkit.robust.weights`). A design whose rows with non-zero weight do not determine the
    unknowns raises :class:`~tmmkit.errors.RankDeficientError` (bad input) before any
    estimation."""
    from tmmkit.adjustment.gauss_markov import check_design, check_rank
    from tmmkit.robust.weights import check_weights

    function = method_function(method)
    A_, _ = check_design(A, y)
    check_rank(A_, None if weights is None else check_weights(weights, A_.shape[0]))
    return function(A, y, weights=weights, **options)


def __getattr__(name: str):
    # RobustRegressor on first use: its module imports scikit-learn (~1.5 s), which the
    # estimators and the command line do not need
    if name == "RobustRegressor":
        from tmmkit.robust.estimator import RobustRegressor

        return RobustRegressor
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["METHODS", "RobustRegressor", "RobustResult", "fit", "method_function"]
