"""RANSAC against scikit-learn's RANSACRegressor, closed forms and the thesis's options."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sklearn.linear_model import LinearRegression, RANSACRegressor

from tmmkit.errors import InputError
from tmmkit.robust import fit
from tmmkit.robust.ransac import ransac, required_trials


def line_data(seed=3, m=200, slope=2.0, frac=0.3):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 10, m)
    y = 1 + slope * x + rng.normal(0, 0.3, m)
    out = rng.random(m) < frac
    y[out] += rng.uniform(3, 20, out.sum())
    return np.column_stack([np.ones(m), x]), y, out


@pytest.mark.parametrize("start", ["random", "lms", "lts"])
def test_matches_sklearn_with_same_threshold(start):
    A, y, out = line_data()
    r = ransac(A, y, start=start, threshold=1.0)
    sk = RANSACRegressor(LinearRegression(), residual_threshold=1.0, random_state=0)
    sk.fit(A[:, 1:], y)
    assert np.array_equal(r.inliers, sk.inlier_mask_)
    assert np.allclose(r.params, [sk.estimator_.intercept_, sk.estimator_.coef_[0]], rtol=1e-10)
    assert np.array_equal(r.outliers, out)


def test_default_threshold_student_t_times_robust_scale():
    A, y, out = line_data(seed=5)
    r = fit(A, y, "ransac")
    from scipy import stats

    tq = stats.t.ppf(0.9995, A.shape[0] - 2)
    assert r.details.threshold == pytest.approx(tq * r.details.scale_used)
    # the scale is the Rousseeuw-Leroy S0 of the LMS fit (eq 12)
    assert r.details.scale_used == pytest.approx(fit(A, y, "lms").details.raw_scale, rel=1e-12)
    assert np.array_equal(r.outliers, out)
    assert r.details.inlier_ratio == pytest.approx(1 - out.mean())


def test_adaptive_trials():
    assert required_trials(0.5, 2, 0.99) == pytest.approx(math.log(0.01) / math.log(0.75))
    assert required_trials(1.0, 3, 0.99) == 1.0
    A, y, _out = line_data(seed=7)
    r = ransac(A, y, threshold=1.0, batch=8, max_trials=10_000)
    need = required_trials(r.details.inlier_ratio, 2, 0.99)
    assert r.details.n_trials <= math.ceil(need) + 8
    r2 = ransac(A, y, threshold=1.0, confidence=0.999999, batch=8, max_trials=10_000)
    assert r2.details.n_trials >= r.details.n_trials


def test_orthogonal_distance_on_steep_line():
    # steep line, isotropic point noise: vertical residuals ~ sigma sqrt(1 + b^2), orthogonal
    # distances ~ sigma; with a threshold of 3 sigma the vertical measure rejects good points.
    rng = np.random.default_rng(9)
    m, b, sigma = 400, 8.0, 0.2
    t = rng.uniform(-5, 5, m)
    d = np.array([1.0, b]) / math.hypot(1.0, b)
    normal = np.array([-d[1], d[0]])
    pts = t[:, None] * d + rng.normal(0, sigma, m)[:, None] * normal
    x, y = pts[:, 0], pts[:, 1] + 2.0
    A = np.column_stack([np.ones(m), x])
    ro = ransac(A, y, distance="orthogonal", threshold=3 * sigma)
    rv = ransac(A, y, distance="residual", threshold=3 * sigma)
    assert ro.outliers.mean() < 0.01
    assert rv.outliers.mean() > 0.5
    dist = np.abs(y - ro.params[0] - ro.params[1] * x) / math.sqrt(1 + ro.params[1] ** 2)
    assert np.array_equal(ro.inliers, dist <= 3 * sigma) or ro.outliers.sum() <= 3
    with pytest.raises(InputError):
        ransac(np.column_stack([A, x**2]), y, distance="orthogonal")


def test_mahalanobis_and_thesis_loop():
    A, y, out = line_data(seed=12)
    r = ransac(A, y, start="lms", distance="mahalanobis")
    assert np.array_equal(r.outliers, out)
    r = ransac(A, y, start="lms", max_outlier_fraction=0.5)
    assert r.converged and r.details.n_trials == 1
    assert np.array_equal(r.outliers, out)
    # a limit below the real contamination forces redraws and reports non-convergence
    r = ransac(A, y, threshold=1.0, max_outlier_fraction=0.1, max_trials=64)
    assert not r.converged and r.details.n_trials == 64
    with pytest.raises(InputError):
        ransac(A, y, distance="cosine")
    with pytest.raises(InputError):
        ransac(A, y, start="nope")
