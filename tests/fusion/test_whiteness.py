"""The whiteness part of the run's self-assessment (tmmkit.fusion.consistency): the lag-one
correlation of standardised residuals and the AR(1) variance inflation, checked against a Monte
Carlo of the variance of a mean of correlated errors."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from tmmkit.fusion.consistency import RHO_MAX, lag1_correlation, variance_inflation


def ar1(rng, rho: float, size: tuple[int, ...]) -> np.ndarray:
    """Stationary AR(1) sequences of unit variance along axis 0."""
    w = rng.standard_normal(size) * np.sqrt(1.0 - rho**2)
    x = lfilter([1.0], [1.0, -rho], w, axis=0)
    return x[200:]  # past the start transient (rho^200 ~ 0 for rho <= 0.95)


@pytest.mark.parametrize("rho", [0.0, 0.5, 0.9])
def test_lag1_correlation_of_ar1_sequences(rho):
    rng = np.random.default_rng(7)
    z = ar1(rng, rho, (20200, 2))
    assert lag1_correlation(z) == pytest.approx(rho, abs=0.02)


def test_missing_values_break_the_pairs():
    z = np.array([[1.0], [1.0], [np.nan], [-1.0], [-1.0]])
    assert lag1_correlation(z) == pytest.approx(1.0)  # (1, 1) and (-1, -1); NaN pairs left out
    assert np.isnan(lag1_correlation(np.full((3, 2), np.nan)))


def test_variance_inflation_is_the_ar1_effective_sample_size():
    # closed form: (1 + rho) / (1 - rho); clipped at 0 (no deflation) and at RHO_MAX
    assert variance_inflation(0.0) == 1.0
    assert variance_inflation(0.5) == pytest.approx(3.0)
    assert variance_inflation(-0.4) == 1.0
    assert variance_inflation(1.0) == pytest.approx((1 + RHO_MAX) / (1 - RHO_MAX))
    assert variance_inflation(float("nan")) == 1.0
    # Monte Carlo: the mean of N = 400 AR(1) errors (rho 0.8) has the variance 1/N times the
    # inflation to within the (1 - 1/N-order) finite-sample correction: 9 / 400
    rng = np.random.default_rng(3)
    z = ar1(rng, 0.8, (600, 4000))[:400]
    var_mean = float(np.var(z.mean(axis=0)))
    assert var_mean == pytest.approx(variance_inflation(0.8) / 400, rel=0.08)
