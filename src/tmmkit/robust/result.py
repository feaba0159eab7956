"""The one result type shared by every robust estimator."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Generic, TypeVar

import numpy as np

from tmmkit.robust.details import Details, plain
from tmmkit.robust.inference import Inference, confidence_intervals, standard_errors

D = TypeVar("D", bound=Details)


@dataclass
class RobustResult(Generic[D]):
    """Outcome of a robust fit of y = A x + e.

    Units: ``params`` in the units of the unknowns, ``residuals`` and ``scale`` in those of y.
    Every method fills the common fields; what is its own is ``details``, one typed dataclass per
    family (:mod:`tmmkit.robust.details`: e.g. ``res.details.objective`` for LMS/LTS, the
    monitoring curve ``res.details.monitoring`` of the Forward Search). ``cov_params`` is the
    covariance of ``params`` by the method's own formula (``cov_kind``, see
    :mod:`tmmkit.robust.inference`), None where the method gives none (an exact fit).
    Observations of a priori weight 0 are ``excluded``: not fitted, weight 0, never outliers,
    their residuals those of the final fit (:mod:`tmmkit.robust.weights`).
    """

    method: str
    params: np.ndarray
    """Estimated unknowns x (n,) — for a regression with intercept, the intercept first."""
    residuals: np.ndarray
    """e = y - A x (m,)."""
    weights: np.ndarray
    """Final weights in [0, 1] (m,); 0 for an observation trimmed or rejected."""
    outliers: np.ndarray
    """Boolean mask (m,) of the observations the method calls outliers."""
    scale: float
    """Robust scale of the residuals (the method's own definition, in the units of y)."""
    iterations: int
    converged: bool = True
    details: D | None = None
    """The family's own output (:mod:`tmmkit.robust.details`)."""
    cov_params: np.ndarray | None = None
    """(n, n) covariance of ``params``, in the units of the unknowns squared."""
    cov_kind: str | None = None
    """The formula of ``cov_params`` (e.g. ``"huber-H1"``, ``"lmrob-avar1"``, ``"ls-inliers"``)."""
    ci_df: int | None = None
    """Degrees of freedom of Student t for :meth:`conf_int`; None: normal quantiles."""
    excluded: np.ndarray | None = None
    """Boolean mask (m,) of the observations of a priori weight 0, left out of the fit (None is
    read as none: all False)."""

    def __post_init__(self) -> None:
        if self.excluded is None:
            self.excluded = np.zeros(np.shape(self.residuals)[0], dtype=bool)

    def on_rows(self, rows: np.ndarray, residuals: np.ndarray) -> RobustResult[D]:
        """This fit of the observations ``rows`` (sorted 0-based indices) over all of them: the
        others excluded (weight 0, not outliers), ``residuals`` (m,) theirs from the final fit
        (the fitted rows keep this result's residuals), ``details`` renumbered
        (:meth:`~tmmkit.robust.details.Details.on_rows`)."""
        m = residuals.shape[0]
        res = np.array(residuals, dtype=float, copy=True)
        res[rows] = self.residuals
        weights = np.zeros(m)
        weights[rows] = self.weights
        outliers = np.zeros(m, dtype=bool)
        outliers[rows] = self.outliers
        excluded = np.ones(m, dtype=bool)
        excluded[rows] = self.excluded
        details = None if self.details is None else self.details.on_rows(rows, m)
        return replace(self, residuals=res, weights=weights, outliers=outliers,
                       excluded=excluded, details=details)

    def with_inference(self, inference: Inference | None) -> RobustResult:
        """Store an :class:`~tmmkit.robust.inference.Inference` (or None); returns self."""
        if inference is not None:
            self.cov_params = inference.cov_params
            self.cov_kind = inference.kind
            self.ci_df = inference.df
        return self

    @property
    def bse(self) -> np.ndarray | None:
        """Standard errors of ``params``: sqrt(diag(cov_params)) (None without a covariance)."""
        if self.cov_params is None:
            return None
        return standard_errors(self.cov_params)

    def conf_int(self, level: float = 0.95) -> np.ndarray | None:
        """(n, 2) confidence intervals of ``params`` at ``level`` (t with ``ci_df``, or normal)."""
        if self.cov_params is None:
            return None
        return confidence_intervals(self.params, self.cov_params, self.ci_df, level)

    @property
    def outlier_indices(self) -> np.ndarray:
        """0-based indices of the outliers."""
        return np.flatnonzero(self.outliers)

    @property
    def inliers(self) -> np.ndarray:
        """Boolean mask of the observations fitted and not outliers."""
        return ~self.outliers & ~self.excluded

    def predict(self, A: np.ndarray) -> np.ndarray:
        return np.asarray(A, dtype=float) @ self.params

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dictionary (numpy arrays as lists, outliers and excluded observations as
        0-based indices, ``details`` as :meth:`~tmmkit.robust.details.Details.to_dict`)."""
        return {
            "method": self.method,
            "params": plain(self.params),
            "scale": float(self.scale),
            "weights": plain(self.weights),
            "residuals": plain(self.residuals),
            "outliers": [int(i) for i in self.outlier_indices],
            "iterations": int(self.iterations),
            "converged": bool(self.converged),
            "cov_params": plain(self.cov_params),
            "bse": plain(self.bse),
            "conf_int": plain(self.conf_int()),
            "cov_kind": self.cov_kind,
            "excluded": [int(i) for i in np.flatnonzero(self.excluded)],
            "details": None if self.details is None else self.details.to_dict(),
        }
