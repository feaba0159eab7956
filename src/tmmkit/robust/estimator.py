"""A scikit-learn style estimator over every tmmkit robust method.

``RobustRegressor(method="lts", fit_intercept=True, **options).fit(X, y)`` then ``predict``,
``score``, ``coef_``, ``intercept_``, ``inlier_mask_``, ``scale_``, ``result_`` (the full
:class:`~tmmkit.robust.result.RobustResult`). It follows scikit-learn's estimator conventions
(``get_params`` / ``set_params``, trailing-underscore fitted attributes, ``fit`` returns self);
where scikit-learn is installed it derives from its ``BaseEstimator`` and ``RegressorMixin``, so
it works in its pipelines and model selection tools. scikit-learn is not needed otherwise.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tmmkit.errors import InputError
from tmmkit.robust import fit, method_function

try:  # scikit-learn is optional: with it, the estimator is a genuine sklearn regressor
    from sklearn.base import BaseEstimator, RegressorMixin

    _BASES: tuple[type, ...] = (RegressorMixin, BaseEstimator)
except ImportError:  # pragma: no cover - exercised only without scikit-learn
    _BASES = (object,)


class RobustRegressor(*_BASES):
    """Robust linear regression y = intercept + X coef with ``method`` (see :data:`METHODS`).

    The method's own options go in ``options`` (a dict) or as extra keywords:
    ``RobustRegressor("huber", tuning=1.345)`` equals
    ``RobustRegressor("huber", options={"tuning": 1.345})``.
    """

    def __init__(
        self,
        method: str = "lts",
        fit_intercept: bool = True,
        options: dict[str, Any] | None = None,
        **kwargs: Any,
    ):
        self.method = method
        self.fit_intercept = fit_intercept
        self.options = options if not kwargs else {**(options or {}), **kwargs}

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        return {"method": self.method, "fit_intercept": self.fit_intercept, "options": self.options}

    def set_params(self, **params: Any) -> RobustRegressor:
        for key, value in params.items():
            if key in ("method", "fit_intercept", "options"):
                setattr(self, key, value)
            else:
                self.options = {**(self.options or {}), key: value}
        return self

    def _design(self, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        if X.ndim == 1:
            X = X[:, None]
        if X.ndim != 2:
            raise InputError(f"X must be 2-D (samples x features), got {X.ndim}-D")
        return np.column_stack([np.ones(X.shape[0]), X]) if self.fit_intercept else X

    def fit(
        self, X: np.ndarray, y: np.ndarray, sample_weight: np.ndarray | None = None
    ) -> RobustRegressor:
        method_function(self.method)  # a clear error for an unknown method
        A = self._design(X)
        res = fit(
            A,
            np.asarray(y, dtype=float).ravel(),
            self.method,
            weights=sample_weight,
            **(self.options or {}),
        )
        self.result_ = res
        if self.fit_intercept:
            self.intercept_, self.coef_ = float(res.params[0]), res.params[1:].copy()
        else:
            self.intercept_, self.coef_ = 0.0, res.params.copy()
        self.inlier_mask_ = ~res.outliers
        self.scale_ = res.scale
        self.n_features_in_ = A.shape[1] - int(self.fit_intercept)
        return self

    def predict(self, X: np.ndarray) -> np.ndarray:
        if not hasattr(self, "coef_"):
            raise InputError("RobustRegressor: call fit before predict")
        X = np.asarray(X, dtype=float)
        if X.ndim == 1:
            X = X[:, None]
        if X.shape[1] != self.n_features_in_:
            raise InputError(
                f"X has {X.shape[1]} features, the model was fitted with {self.n_features_in_}"
            )
        return self.intercept_ + X @ self.coef_

    def score(self, X: np.ndarray, y: np.ndarray) -> float:
        """Coefficient of determination R^2 of the prediction (as scikit-learn's regressors)."""
        y = np.asarray(y, dtype=float).ravel()
        r = y - self.predict(X)
        return float(1.0 - (r @ r) / np.sum((y - y.mean()) ** 2))

    def __repr__(self) -> str:
        opts = "".join(f", {k}={v!r}" for k, v in (self.options or {}).items())
        return f"RobustRegressor(method={self.method!r}, fit_intercept={self.fit_intercept}{opts})"
