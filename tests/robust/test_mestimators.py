"""M- and GM-estimators (Huber, Hampel, Mallows) against MASS::rlm, statsmodels RLM, closed forms.

References: the JSON files of /shared/data/robust (R 4.2, MASS 7.3: rlm(psi.huber, k = 2) and
rlm(psi.hampel, a = 1.7, b = 3.4, c = 8.5), scale.est = "MAD", LS start) and statsmodels' RLM
(an independent IRLS, run to 1e-12).
"""

from __future__ import annotations

import numpy as np
import pytest
import statsmodels.api as sm

from robust_refs import DATASETS, load
from tmmkit.adjustment.gauss_markov import least_squares
from tmmkit.errors import InputError, SingularMatrixError
from tmmkit.robust import fit
from tmmkit.robust.irls import ConvergenceWarning
from tmmkit.robust.mestimators import hampel, huber, mallows, mallows_mcd
from tmmkit.robust.norms import Hampel, Huber


def test_weight_functions_closed_form():
    u = np.array([0.0, 1.0, -2.0, 3.0, -8.0])
    np.testing.assert_allclose(Huber(2.0).weights(u), [1, 1, 1, 2 / 3, 0.25])
    a, b, c = 1.7, 3.4, 8.5
    u = np.array([0.0, 1.7, -2.0, 3.4, 5.0, -8.5, 9.0])
    expected = [1, 1, 1.7 / 2, 0.5, 1.7 * 3.5 / (5.1 * 5), 0, 0]
    np.testing.assert_allclose(Hampel(a, b, c).weights(u), expected, atol=1e-15)
    # psi = u * omega is continuous at a, b, c
    for knot in (a, b, c):
        lo, hi = knot * (1 - 1e-12), knot * (1 + 1e-12)
        assert lo * Hampel().weights(np.array([lo]))[0] == pytest.approx(
            hi * Hampel().weights(np.array([hi]))[0], abs=1e-9)


@pytest.mark.parametrize("name", DATASETS)
@pytest.mark.parametrize("method,key", [(huber, "rlm_huber_k2"), (hampel, "rlm_hampel")])
def test_replays_mass_rlm_on_every_dataset(shared_data, name, method, key):
    # rlm's own algorithm: LS start, scale median|e|/0.6745 each step, stop on the relative
    # change of the residuals <= acc = 1e-4. The reference was made with maxit >= 50 (salinity's
    # Hampel fit needs 46 steps; with rlm's default maxit = 20 it stops unconverged).
    A, y, ref = load(shared_data, name)
    r = method(A, y, scale="rlm", criterion="residuals", tol=1e-4, max_iter=100)
    coef = np.array(ref[key]["coef"])
    np.testing.assert_allclose(r.params, coef, rtol=1e-4, atol=1e-10 * np.abs(coef).max())
    assert r.scale == pytest.approx(ref[key]["s"], rel=1e-4)
    # rlm's w are the weights of its last WLS step (from the previous residuals). Measured:
    # coefficients and weights equal to <= 3e-13; the 1e-4 bound on coefficients is the brief's
    np.testing.assert_allclose(r.details.step_weights, ref[key]["w"], atol=1e-8)
    assert r.converged
    # the same stopping rule with scale="mad0" (Phi^-1(3/4) instead of 0.6745): per-coefficient
    # relative difference <= 1e-4 (measured <= 5.2e-5, hbk Huber)
    r0 = method(A, y, scale="mad0", criterion="residuals", tol=1e-4, max_iter=100)
    np.testing.assert_allclose(r0.params, coef, rtol=1e-4)
    np.testing.assert_allclose(r0.details.step_weights, ref[key]["w"], atol=2e-4)


@pytest.mark.parametrize("name", DATASETS)
@pytest.mark.parametrize("method,key", [(huber, "rlm_huber_k2"), (hampel, "rlm_hampel")])
def test_converged_fit_close_to_rlm_and_equal_to_statsmodels(shared_data, name, method, key):
    # Run to tol = 1e-10 the fixed point moves from rlm's acc = 1e-4 stop by up to ~6e-4 of the
    # largest coefficient (salinity, Hampel: rlm's criterion stops early on a slow iteration).
    A, y, ref = load(shared_data, name)
    r = method(A, y, scale="mad0", tol=1e-10, max_iter=2000)
    assert r.converged
    coef = np.array(ref[key]["coef"])
    assert np.abs(r.params - coef).max() <= 1e-3 * np.abs(coef).max()
    norms = sm.robust.norms
    norm = norms.HuberT(t=2.0) if method is huber else norms.Hampel(1.7, 3.4, 8.5)
    sm_fit = sm.RLM(y, A, M=norm).fit(conv="coefs", tol=1e-13, maxiter=3000, scale_est="mad")
    assert np.abs(r.params - sm_fit.params).max() <= 1e-8 * np.abs(coef).max()
    # statsmodels' MAD uses 0.6745 rounded as rlm; ours Phi^-1(3/4)
    assert r.scale == pytest.approx(sm_fit.scale, rel=2e-5)


def test_huber_outlier_flags_and_u(shared_data):
    A, y, _ = load(shared_data, "stackloss")
    r = huber(A, y)
    u = r.details.u
    np.testing.assert_allclose(u, r.residuals / r.scale)
    np.testing.assert_array_equal(r.outliers, np.abs(u) > 2.0)
    np.testing.assert_array_equal(r.outliers, r.weights < 1)
    rc = huber(A, y, flag="cutoff", cutoff=1.5)
    np.testing.assert_array_equal(rc.outliers, np.abs(rc.details.u) > 1.5)
    # scale "mad" (thesis eq 3) differs from "mad0" only by the median of the residuals
    s_mad, s_mad0 = huber(A, y, scale="mad").scale, huber(A, y, scale="mad0").scale
    assert s_mad != pytest.approx(s_mad0, rel=1e-9)


def test_a_priori_weights_equal_row_scaling():
    rng = np.random.default_rng(5)
    m = 40
    A = np.column_stack([np.ones(m), rng.normal(size=m)])
    p = rng.uniform(0.3, 3.0, m)
    y = A @ [1.0, 2.0] + rng.normal(size=m) / np.sqrt(p)
    y[[3, 17]] += 8.0
    sp = np.sqrt(p)
    for f in (huber, hampel, mallows):
        r = f(A, y, weights=p)
        ref = f(A * sp[:, None], y * sp)
        np.testing.assert_allclose(r.params, ref.params, rtol=1e-10)
        assert r.scale == pytest.approx(ref.scale, rel=1e-10)
        np.testing.assert_allclose(r.details.total_weights, p * r.weights, rtol=1e-12)


def test_zero_a_priori_weight_removes_the_observation():
    rng = np.random.default_rng(8)
    m = 30
    A = np.column_stack([np.ones(m), rng.normal(size=m)])
    y = A @ [1.0, 2.0] + rng.normal(size=m)
    y[4] += 50.0
    p = np.ones(m)
    p[4] = 0.0
    keep = np.arange(m) != 4
    for method in ("huber", "hampel", "mallows", "mallows-mcd", "s", "mm", "rank"):
        r = fit(A, y, method, weights=p)
        ref = fit(A[keep], y[keep], method)
        np.testing.assert_allclose(r.params, ref.params, rtol=1e-8, atol=1e-10)
        assert r.weights[4] == 0.0 and not r.outliers[4]


def test_mallows_leverage_is_sqrt_redundancy_and_reduces_to_huber_for_equal_r():
    rng = np.random.default_rng(1)
    m = 25
    A = np.column_stack([np.ones(m), rng.normal(size=m)])
    y = A @ [0.5, -1.0] + rng.normal(size=m)
    y[0] += 10
    r = mallows(A, y)
    red = least_squares(A, y).redundancy_numbers
    np.testing.assert_allclose(r.details.leverage, np.sqrt(red))
    assert red.sum() == pytest.approx(m - 2)
    # location model: every r_i = 1 - 1/m, a constant leverage weight: Mallows = Huber
    A1 = np.ones((m, 1))
    np.testing.assert_allclose(mallows(A1, y).params, huber(A1, y).params, rtol=1e-12)


def test_mallows_mcd_downweights_hbk_leverage_points(shared_data):
    A, y, _ = load(shared_data, "hbk")
    r = mallows_mcd(A, y)
    lev = r.details.leverage
    # the 14 high-leverage rows of hbk (0-13) are far out in the MCD metric; the others are not
    assert np.all(lev[:14] < 0.25)
    assert np.mean(lev[14:] == 1.0) > 0.9
    cut = r.details.distance_cutoff
    assert cut == pytest.approx(np.sqrt(9.348404), rel=1e-6)  # sqrt(chi2_{3, 0.975})
    np.testing.assert_allclose(lev, np.minimum(1, cut / r.details.robust_distances))


def test_bad_input_and_non_convergence():
    A = np.column_stack([np.ones(6), np.arange(6.0), 2 * np.arange(6.0)])
    y = np.arange(6.0) + 0.1 * np.array([1, -1, 2, 0, 1, -2])
    for f in (huber, hampel, mallows, mallows_mcd):
        with pytest.raises(SingularMatrixError):
            f(A, y)
        with pytest.raises(InputError):
            f(A[:2], y[:2])
        yn = y.copy()
        yn[2] = np.nan
        with pytest.raises(InputError, match="observation 2"):
            f(A[:, :2], yn)
        with pytest.raises(InputError):
            f(A[:, :2], y, scale="bogus")
    with pytest.raises(InputError):
        hampel(A[:, :2], y, tuning=(3.0, 2.0, 1.0))
    with pytest.raises(InputError):
        huber(A[:, :2], y, tuning=-1)
    with pytest.raises(InputError):
        huber(A[:, :2], y, weights=-np.ones(6))
    rng = np.random.default_rng(2)
    x = rng.normal(size=30)
    yy = 1 + 2 * x + rng.standard_t(2, size=30)
    with pytest.warns(ConvergenceWarning):
        r = huber(np.column_stack([np.ones(30), x]), yy, max_iter=1)
    assert r.converged is False and r.iterations == 1
    # Hampel with a tiny c zeroes all but one weight: singular normal matrix -> not converged
    with pytest.warns(ConvergenceWarning, match="singular"):
        r = hampel(np.column_stack([np.ones(30), x]), yy, tuning=(0.01, 0.02, 0.03))
    assert r.converged is False and np.all(np.isfinite(r.params))
