"""Gauss-Helmert adjustment: a straight line with errors in both coordinates (closed form) and a
circle (independent orthogonal-distance fit with scipy), dense vs blocked, Monte Carlo spread."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares as scipy_lsq

from tmmkit.adjustment import gauss_helmert
from tmmkit.errors import SingularMatrixError


def line_conditions(x, l):
    a, b = x
    return l[:, 1] - a - b * l[:, 0]


def line_jacobians(x, l):
    b = x[1]
    r = l.shape[0]
    A = np.column_stack([-np.ones(r), -l[:, 0]])
    B = np.column_stack([np.full(r, -b), np.ones(r)])
    return A, B


def orthogonal_regression(px, py):
    """Closed form of the line minimising perpendicular distances (Deming, delta = 1)."""
    sxx, syy = np.var(px), np.var(py)
    sxy = np.mean((px - px.mean()) * (py - py.mean()))
    b = (syy - sxx + np.sqrt((syy - sxx) ** 2 + 4 * sxy**2)) / (2 * sxy)
    return py.mean() - b * px.mean(), b


def test_line_with_errors_in_both_coordinates_equals_orthogonal_regression():
    rng = np.random.default_rng(1)
    t = np.linspace(0, 10, 40)
    l = np.column_stack([t, 1.5 + 0.7 * t]) + 0.2 * rng.normal(size=(40, 2))
    res = gauss_helmert(
        line_conditions, line_jacobians, np.zeros(2), l, np.ones((40, 2)), tol=1e-13
    )
    a, b = orthogonal_regression(l[:, 0], l[:, 1])
    assert res.converged
    np.testing.assert_allclose(res.params, [a, b], rtol=1e-10)
    np.testing.assert_allclose(res.misclosure, 0, atol=1e-10)
    # v'v equals the sum of squared perpendicular distances.
    d = (l[:, 1] - a - b * l[:, 0]) / np.sqrt(1 + b * b)
    assert res.sigma0**2 * res.redundancy == pytest.approx(np.sum(d * d), rel=1e-10)


def test_dense_and_blocked_forms_agree():
    rng = np.random.default_rng(2)
    t = np.linspace(0, 5, 15)
    l = np.column_stack([t, -1 + 2 * t]) + 0.1 * rng.normal(size=(15, 2))
    q = rng.uniform(0.5, 2, size=(15, 2))
    blocked = gauss_helmert(line_conditions, line_jacobians, np.zeros(2), l, q)

    def g(x, lf):
        return line_conditions(x, lf.reshape(-1, 2))

    def jac(x, lf):
        A, B = line_jacobians(x, lf.reshape(-1, 2))
        Bd = np.zeros((15, 30))
        Bd[np.arange(15), 2 * np.arange(15)] = B[:, 0]
        Bd[np.arange(15), 2 * np.arange(15) + 1] = B[:, 1]
        return A, Bd

    dense = gauss_helmert(g, jac, np.zeros(2), l.ravel(), q.ravel())
    np.testing.assert_allclose(dense.params, blocked.params, rtol=1e-10)
    np.testing.assert_allclose(dense.cofactor, blocked.cofactor, rtol=1e-8)
    np.testing.assert_allclose(dense.residuals.reshape(-1, 2), blocked.residuals, atol=1e-12)
    assert dense.sigma0 == pytest.approx(blocked.sigma0, rel=1e-10)


def circle_conditions(x, l):
    xc, yc, r = x
    return (l[:, 0] - xc) ** 2 + (l[:, 1] - yc) ** 2 - r**2


def circle_jacobians(x, l):
    xc, yc, r = x
    dx, dy = l[:, 0] - xc, l[:, 1] - yc
    A = np.column_stack([-2 * dx, -2 * dy, np.full(len(l), -2 * r)])
    B = np.column_stack([2 * dx, 2 * dy])
    return A, B


def test_circle_fit_matches_orthogonal_distance_fit():
    rng = np.random.default_rng(4)
    phi = rng.uniform(0, 2 * np.pi, 30)
    l = np.column_stack([3 + 5 * np.cos(phi), -2 + 5 * np.sin(phi)]) + 0.05 * rng.normal(
        size=(30, 2)
    )
    res = gauss_helmert(
        circle_conditions,
        circle_jacobians,
        np.array([2.0, -1.0, 4.0]),
        l,
        np.ones((30, 2)),
        tol=1e-13,
    )
    ref = scipy_lsq(
        lambda p: np.hypot(l[:, 0] - p[0], l[:, 1] - p[1]) - p[2],
        [2.0, -1.0, 4.0],
        xtol=1e-15,
        ftol=1e-15,
        gtol=1e-15,
    )
    # The GH solution minimises v'v subject to the exact condition: the geometric (orthogonal) fit.
    np.testing.assert_allclose(res.params, ref.x, rtol=1e-9)


def test_monte_carlo_spread_matches_formal_covariance():
    rng = np.random.default_rng(7)
    t = np.linspace(0, 10, 25)
    truth = np.column_stack([t, 1.0 + 0.5 * t])
    sig = 0.1
    est, formal = [], None
    for _ in range(1500):
        l = truth + sig * rng.normal(size=truth.shape)
        res = gauss_helmert(line_conditions, line_jacobians, np.zeros(2), l, np.ones((25, 2)))
        est.append(res.params)
        formal = sig * np.sqrt(np.diag(res.cofactor))
    ratio = np.std(est, axis=0) / formal
    np.testing.assert_allclose(ratio, 1.0, atol=0.08)


def test_singular_parametrisation_is_reported():
    l = np.column_stack([np.ones(5), np.arange(5.0)])  # vertical line: slope is undetermined
    with pytest.raises(SingularMatrixError):
        gauss_helmert(line_conditions, line_jacobians, np.zeros(2), l, np.ones((5, 2)), max_iter=3)


def test_error_free_observation_and_iteration_limit():
    # a zero in Qll (an error-free coordinate) is valid in the Gauss-Helmert model: x exact
    rng = np.random.default_rng(9)
    t = np.linspace(0, 10, 15)
    l = np.column_stack([t, 0.5 + 0.9 * t + 0.1 * rng.normal(size=15)])
    q = np.column_stack([np.zeros(15), np.ones(15)])  # x error-free: ordinary least squares
    res = gauss_helmert(line_conditions, line_jacobians, np.zeros(2), l, q, tol=1e-13)
    ols = np.polyfit(l[:, 0], l[:, 1], 1)[::-1]
    np.testing.assert_allclose(res.params, ols, rtol=1e-10)
    resid = l[:, 1] - ols[0] - ols[1] * l[:, 0]
    assert res.sigma0 == pytest.approx(np.sqrt(resid @ resid / 13), rel=1e-10)
    with pytest.raises(ValueError, match="max_iter"):
        gauss_helmert(line_conditions, line_jacobians, np.zeros(2), l, q, max_iter=0)
