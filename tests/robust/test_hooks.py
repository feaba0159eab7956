"""The hooks of RANSAC and the Forward Search for nonlinear models (tmmkit.robust.hooks):
an initial / reference subset given, re-linearisation, model validity, admissible units."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.linear_model import LinearRegression, RANSACRegressor

from tmmkit.errors import InputError
from tmmkit.robust.forward_search import forward_search
from tmmkit.robust.hooks import ModelHooks
from tmmkit.robust.ransac import ransac


def load_fsda(shared_data, name):
    d = np.loadtxt(shared_data / "fsda" / f"{name}.txt")
    return np.column_stack([np.ones(len(d)), d[:, :-1]]), d[:, -1]


@pytest.mark.parametrize("name", ["wool", "stars"])
def test_given_start_and_identity_linearisation_reproduce_fsr(shared_data, name):
    # FSDA's FSRmdr takes the initial subset (bsb); the LMS start's own subset given as start
    # reproduces the default search, and a linear model "re-linearised" is the same model.
    A, y = load_fsda(shared_data, name)
    ref = forward_search(A, y)
    same = forward_search(A, y, start=ref.details.start_subset)
    lin = forward_search(A, y, hooks=ModelHooks(linearise=lambda x: (A, y), relinearise_every=3))
    for r in (same, lin):
        assert np.array_equal(r.outliers, ref.outliers)
        assert np.allclose(r.details.monitoring, ref.details.monitoring, rtol=1e-9)
        assert np.allclose(r.params, ref.params, rtol=1e-9)


def test_inadmissible_units_are_outliers_and_left_out_of_the_search(shared_data):
    # Units declared inadmissible (as tie points behind a camera) are outliers whatever their
    # residual, and the search runs over the others as if they were not there.
    A, y = load_fsda(shared_data, "stars")
    bad = np.array([3, 17, 40])
    ok = np.ones(len(y), dtype=bool)
    ok[bad] = False
    r = forward_search(A, y, hooks=ModelHooks(unit_valid=lambda x: ok))
    rest = forward_search(A[ok], y[ok])
    expect = np.ones(len(y), dtype=bool)
    expect[ok] = rest.outliers
    assert np.array_equal(r.outliers, expect)
    assert r.details.inadmissible.tolist() == bad.tolist()
    assert np.allclose(r.params, rest.params, rtol=1e-10)
    assert r.details.signal_m == rest.details.signal_m


def test_forward_search_on_a_nonlinear_model():
    # y = a exp(b x) + e, sigma 0.05, 12 of 80 shifted by 1-3; linearised at the current subset's
    # estimate every 5 steps (Gauss-Newton), from an initial subset of 5 clean units.
    rng = np.random.default_rng(7)
    x = np.sort(rng.uniform(0, 2, 80))
    a, b = 2.0, 0.8
    y = a * np.exp(b * x) + rng.normal(0, 0.05, 80)
    out = np.zeros(80, dtype=bool)
    out[rng.choice(80, 12, replace=False)] = True
    y[out] += rng.uniform(1.0, 3.0, out.sum())

    def linearise(p):
        e = np.exp(p[1] * x)
        J = np.column_stack([e, p[0] * x * e])
        return J, J @ p - (p[0] * e - y)

    p0 = np.array([1.5, 1.0])  # a rough start
    start = np.flatnonzero(~out)[[0, 20, 40, 55, 67]]
    A0, y0 = linearise(p0)
    r = forward_search(A0, y0, start=start, hooks=ModelHooks(linearise=linearise,
                                                             relinearise_every=5))
    assert np.array_equal(r.outliers, out)
    assert np.allclose(r.params, [a, b], atol=0.03)
    with pytest.raises(InputError, match="either m0"):
        forward_search(A0, y0, start=start, m0=5)


def two_lines(seed=11, m=200):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 10, m)
    on_b = rng.random(m) < 0.4
    y = np.where(on_b, 20.0 + 0.5 * x, 8.0 - 1.0 * x) + rng.normal(0, 0.2, m)
    return np.column_stack([np.ones(m), x]), y, on_b


def test_ransac_is_model_valid_as_scikit_learn():
    # 60 % on a falling line, 40 % on a rising one: RANSAC takes the falling line, with
    # is_model_valid (slope > 0, scikit-learn's hook) the rising one, as RANSACRegressor does.
    A, y, on_b = two_lines()
    plain = ransac(A, y, threshold=0.8)
    assert np.array_equal(plain.inliers, ~on_b)
    r = ransac(A, y, threshold=0.8, hooks=ModelHooks(is_model_valid=lambda p, idx: p[1] > 0))
    sk = RANSACRegressor(LinearRegression(), residual_threshold=0.8, random_state=0,
                         is_model_valid=lambda est, X, yy: est.coef_[0] > 0).fit(A[:, 1:], y)
    assert np.array_equal(r.inliers, on_b) and np.array_equal(r.inliers, sk.inlier_mask_)
    assert np.allclose(r.params, [20.0, 0.5], atol=0.1)


def test_ransac_reference_subset_refits_and_admissible_units():
    # The thesis's variant: from a reference subset, refit on the consensus set until it is
    # stable; inadmissible units never join it.
    A, y, on_b = two_lines(seed=12)
    ref = np.flatnonzero(on_b)[:6]
    one = ransac(A, y, start=ref, threshold=0.8)
    loop = ransac(A, y, start=ref, threshold=0.8, max_refits=10)
    assert np.array_equal(loop.inliers, on_b) and loop.details.n_refits >= 1
    assert one.inliers.sum() <= loop.inliers.sum()
    ok = np.ones(len(y), dtype=bool)
    ok[np.flatnonzero(on_b)[10:15]] = False
    r = ransac(A, y, start=ref, threshold=0.8, max_refits=10,
               hooks=ModelHooks(unit_valid=lambda p: ok))
    assert np.array_equal(r.inliers, on_b & ok)
    with pytest.raises(InputError, match="linear model"):
        ransac(A, y, hooks=ModelHooks(fit=lambda mask: np.zeros(2)))


def test_excluded_rows_of_a_nonlinear_model_take_its_residual_at_the_final_estimate():
    # y = a exp(b x) linearised at a rough start (1.5, 1.0): with weight 0, a row is left out
    # and its residual is the model's y_i - a exp(b x_i) at the final estimate, as the fitted
    # rows' are, not the start linearisation's y0_i - A0_i x (0.32 off here)
    rng = np.random.default_rng(7)
    x = np.sort(rng.uniform(0, 2, 60))
    y = 2.0 * np.exp(0.8 * x) + rng.normal(0, 0.05, 60)
    y[[10, 30]] += 2.0

    def linearise(p):
        e = np.exp(p[1] * x)
        J = np.column_stack([e, p[0] * x * e])
        return J, J @ p - (p[0] * e - y)

    A0, y0 = linearise(np.array([1.5, 1.0]))
    w = np.ones(60)
    w[[30, 45]] = 0.0
    hooks = ModelHooks(linearise=linearise, relinearise_every=5)
    r = forward_search(A0, y0, weights=w, start=np.array([0, 20, 40, 50, 55]), hooks=hooks)
    a, b = r.params
    assert abs(a - 2.0) < 0.05 and abs(b - 0.8) < 0.03
    assert r.excluded.tolist() == [i in (30, 45) for i in range(60)]
    np.testing.assert_allclose(r.residuals[[30, 45]], y[[30, 45]] - a * np.exp(b * x[[30, 45]]),
                               rtol=0, atol=1e-9)
    fitted = np.flatnonzero(w > 0)
    np.testing.assert_allclose(r.residuals[fitted], y[fitted] - a * np.exp(b * x[fitted]),
                               rtol=0, atol=1e-3)
