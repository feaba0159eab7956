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
    from sklearn.utils.validation import _check_sample_weight, check_is_fitted, validate_data

    _BASES: tuple[type, ...] = (RegressorMixin, BaseEstimator)
except ImportError:  # pragma: no cover - exercised only without scikit-learn
    _BASES = (object,)
    validate_data = None

EXPECTED_FAILED_CHECKS = {
    "check_sample_weight_equivalence_on_dense_data": (
        "sample_weight are a priori precision weights p_i = sigma0^2 / sigma_i^2, not frequency "
        "weights: a robust fit of a duplicated row is not that of a row of weight 2 (LTS and the "
        "Forward Search count observations in h; the S and MAD scales are order statistics)"
    ),
}
"""The scikit-learn estimator checks that :class:`RobustRegressor` fails on purpose, and why
(``check_estimator(RobustRegressor(), expected_failed_checks=EXPECTED_FAILED_CHECKS)``)."""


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
        # no validation here (scikit-learn's rule): a bad ``options`` is reported by fit
        merge = kwargs and (options is None or isinstance(options, dict))
        self.options = {**(options or {}), **kwargs} if merge else options

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        return {"method": self.method, "fit_intercept": self.fit_intercept, "options": self.options}

    def set_params(self, **params: Any) -> RobustRegressor:
        for key, value in params.items():
            if key in ("method", "fit_intercept", "options"):
                setattr(self, key, value)
            elif self.options is None or isinstance(self.options, dict):
                self.options = {**(self.options or {}), key: value}
            else:  # a bad options value: reported by fit
                self.options = {key: value}
        return self

    def _checked(self, X, y=None, *, fitting: bool):
        """X (samples x features) and y (samples,) as float arrays, checked as scikit-learn
        checks its regressors' input when it is installed (2-D finite real X, the number of
        features of the fit, y numeric and 1-D), else checked 2-D and finite."""
        if validate_data is not None:
            if fitting:
                return validate_data(self, X, y, y_numeric=True, ensure_min_samples=2)
            return validate_data(self, X, reset=False), None
        X = np.asarray(X, dtype=float)
        if X.ndim != 2:
            raise InputError(f"X must be 2-D (samples x features), got {X.ndim}-D")
        if not np.isfinite(X).all():
            raise InputError("X contains NaN or infinity")
        if fitting:
            self.n_features_in_ = X.shape[1]
            y = np.asarray(y, dtype=float).ravel()
            if y.shape != (X.shape[0],) or not np.isfinite(y).all():
                raise InputError(f"y must be {X.shape[0]} finite numbers")
        elif X.shape[1] != self.n_features_in_:
            raise InputError(
                f"X has {X.shape[1]} features, the model was fitted with {self.n_features_in_}"
            )
        return X, y

    def fit(
        self, X: np.ndarray, y: np.ndarray, sample_weight: np.ndarray | None = None
    ) -> RobustRegressor:
        """Fit the robust regression to X (samples x features) and y (samples,);
        ``sample_weight``: a priori weights p_i = sigma0^2 / sigma_i^2, 0 excluding the sample
        (see :mod:`tmmkit.robust.weights`), not frequency weights."""
        method_function(self.method)  # a clear error for an unknown method
        if self.options is not None and not isinstance(self.options, dict):
            raise InputError(f"options must be a dict of {self.method}'s options, got "
                             f"{self.options!r}")
        X, y = self._checked(X, y, fitting=True)
        if sample_weight is not None and validate_data is not None:
            sample_weight = _check_sample_weight(sample_weight, X, dtype=float,
                                                 ensure_non_negative=True)
        if sample_weight is not None and not np.any(np.asarray(sample_weight) > 0):
            raise InputError("Sample weights must contain at least one non-zero number")
        A = np.column_stack([np.ones(X.shape[0]), X]) if self.fit_intercept else X
        res = fit(A, y, self.method, weights=sample_weight, **(self.options or {}))
        self.result_ = res
        if self.fit_intercept:
            self.intercept_, self.coef_ = float(res.params[0]), res.params[1:].copy()
        else:
            self.intercept_, self.coef_ = 0.0, res.params.copy()
        self.inlier_mask_ = res.inliers
        self.scale_ = res.scale
        return self

    def predict(self, X: np.ndarray) -> np.ndarray:
        """y = intercept_ + X coef_ for X (samples x features)."""
        if validate_data is not None:
            check_is_fitted(self)
        elif not hasattr(self, "coef_"):
            raise InputError("RobustRegressor: call fit before predict")
        X, _ = self._checked(X, fitting=False)
        return self.intercept_ + X @ self.coef_

    def score(self, X: np.ndarray, y: np.ndarray) -> float:
        """Coefficient of determination R^2 of the prediction (as scikit-learn's regressors)."""
        y = np.asarray(y, dtype=float).ravel()
        r = y - self.predict(X)
        return float(1.0 - (r @ r) / np.sum((y - y.mean()) ** 2))

    def __repr__(self) -> str:
        opts = self.options
        extra = (", " + ", ".join(f"{k}={v!r}" for k, v in opts.items()) if isinstance(opts, dict)
                 else f", options={opts!r}" if opts is not None else "")
        return f"RobustRegressor(method={self.method!r}, fit_intercept={self.fit_intercept}{extra})"
