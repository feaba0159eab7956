"""The one result type shared by every robust estimator."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class RobustResult:
    """Outcome of a robust fit of y = A x + e.

    Units: ``params`` in the units of the unknowns, ``residuals`` and ``scale`` in those of y.
    Every method fills the common fields; what is its own goes into ``extras`` (documented by the
    method: e.g. ``h`` and ``objective`` for LMS/LTS, the monitoring curve for the Forward Search).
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
        }
        for k, v in self.extras.items():
            out.setdefault(k, plain(v))
        return out
