"""The one result type shared by every robust estimator."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tmmkit.robust.inference import Inference, confidence_intervals, standard_errors


@dataclass
class RobustResult:
    """Outcome of a robust fit of y = A x + e.

    Units: ``params`` in the units of the unknowns, ``residuals`` and ``scale`` in those of y.
    Every method fills the common fields; what is its own goes into ``extras`` (documented by the
    method: e.g. ``h`` and ``objective`` for LMS/LTS, the monitoring curve for the Forward Search).
    ``cov_params`` is the covariance of ``params`` by the method's own formula (``cov_kind``, see
    :mod:`tmmkit.robust.inference`), None where the method gives none (an exact fit).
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
    extras: dict[str, Any] = field(default_factory=dict)
    cov_params: np.ndarray | None = None
    """(n, n) covariance of ``params``, in the units of the unknowns squared."""
    cov_kind: str | None = None
    """The formula of ``cov_params`` (e.g. ``"huber-H1"``, ``"lmrob-avar1"``, ``"ls-inliers"``)."""
    ci_df: int | None = None
    """Degrees of freedom of Student t for :meth:`conf_int`; None: normal quantiles."""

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
        return ~self.outliers

    def predict(self, A: np.ndarray) -> np.ndarray:
        return np.asarray(A, dtype=float) @ self.params

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dictionary (numpy arrays as lists, outliers as 0-based indices)."""

        def plain(v: Any) -> Any:
            if isinstance(v, np.ndarray):
                return v.tolist()
            if isinstance(v, np.generic):
                return v.item()
            if isinstance(v, dict):
                return {k: plain(x) for k, x in v.items()}
            if isinstance(v, list | tuple):
                return [plain(x) for x in v]
            return v

        out = {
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
        }
        for k, v in self.extras.items():
            out.setdefault(k, plain(v))
        return out
