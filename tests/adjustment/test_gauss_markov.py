"""Gauss-Markov least squares and reliability, against closed forms and numpy/scipy."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from tmmkit.adjustment import delta0, least_squares, mdb, w_test_critical
from tmmkit.adjustment.gauss_markov import data_snooping
from tmmkit.data import levelling_network
from tmmkit.errors import InputError, SingularMatrixError


def test_delta0_classic_value():
    # Baarda's B-method: alpha = 0.1 %, power 80 % -> delta0 = 4.13 (Baarda 1968).
    assert delta0(0.001, 0.80) == pytest.approx(4.1321, abs=1e-4)
    assert w_test_critical(0.001) == pytest.approx(3.2905, abs=1e-4)


def test_tau_critical_matches_its_definition_by_simulation():
    # Pope's tau: w_i / sigma0_hat for an unbiased model; its quantile from the closed form.
    rng = np.random.default_rng(3)
    A = np.column_stack([np.ones(12), np.arange(12.0)])
    crit = w_test_critical(0.05, redundancy=10)
    Y = A @ [1.0, 0.5] + rng.normal(size=(4000, 12))
    exceed = 0
    for y in Y:
        exceed += np.abs(least_squares(A, y).w[0]) > crit
    assert exceed / len(Y) == pytest.approx(0.05, abs=0.012)


def test_weighted_ls_matches_numpy_and_redundancy_identities():
    rng = np.random.default_rng(0)
    m, n = 30, 4
    A = rng.normal(size=(m, n))
    sigma = rng.uniform(0.5, 2.0, m)
    y = A @ rng.normal(size=n) + sigma * rng.normal(size=m)
    res = least_squares(A, y, sigma=sigma)
    x_ref = np.linalg.lstsq(A / sigma[:, None], y / sigma, rcond=None)[0]
    np.testing.assert_allclose(res.params, x_ref, rtol=1e-12)
    assert res.redundancy_numbers.sum() == pytest.approx(m - n, abs=1e-10)
    R = res.redundancy_matrix()
    np.testing.assert_allclose(R @ R, R, atol=1e-12)  # idempotent
    np.testing.assert_allclose(np.diag(R), res.redundancy_numbers, atol=1e-12)
    np.testing.assert_allclose(R @ y, res.residuals, atol=1e-10)  # v = R y
    Qvv = np.diag(sigma**2) - A @ res.cofactor @ A.T
    np.testing.assert_allclose(np.diag(Qvv), res.qvv, rtol=1e-10)
    np.testing.assert_allclose(
        res.w, res.residuals / (res.sigma0 * np.sqrt(np.diag(Qvv))), rtol=1e-10
    )
    assert res.sigma0 == pytest.approx(np.sqrt(np.sum((res.residuals / sigma) ** 2) / (m - n)))


def test_levelling_network_ls_and_mdb():
    A, cases = levelling_network()
    res = least_squares(A, cases["no_outlier"])
    assert res.redundancy == 5
    # Redundancy numbers r_i = 1 - a_i (A'A)^-1 a_i' (closed form, exact fractions): the network
    # is the complete graph on {datum, H1..H4} less the edge H2-H4, so by its symmetry the
    # three observations among {datum, H1, H3} (H1, H3, H3-H1) share one value, 3/5, the six
    # touching H2 or H4 another, 8/15 (1 - the edge's effective resistance); their sum is f = 5.
    r_exact = np.where(np.isin(np.arange(9), [0, 2, 5]), 3 / 5, 8 / 15)
    np.testing.assert_allclose(res.redundancy_numbers, r_exact, rtol=0, atol=1e-12)
    assert res.redundancy_numbers.sum() == pytest.approx(5.0)
    expected_mdb = 4.1321 * res.sigma0 / np.sqrt(res.redundancy_numbers)
    np.testing.assert_allclose(res.mdb, expected_mdb, rtol=1e-4)
    thesis = least_squares(A, cases["no_outlier"], mdb_variant="thesis")
    np.testing.assert_allclose(
        thesis.mdb, 4.75 * np.sqrt(res.sigma0) / np.sqrt(res.redundancy_numbers)
    )
    # Data snooping finds the gross error of the one-outlier case first.
    _, rejected = data_snooping(A, cases["one_outlier"])
    assert rejected[0] == 0


def test_w_test_with_apriori_sigma_is_standard_normal():
    rng = np.random.default_rng(5)
    A = np.column_stack([np.ones(20), np.linspace(0, 1, 20)])
    ws = np.array(
        [
            least_squares(
                A,
                A @ [2, 3] + 0.1 * rng.normal(size=20),
                sigma=np.full(20, 0.1),
                sigma0_apriori=1.0,
            ).w
            for _ in range(500)
        ]
    )
    # w_i ~ N(0, 1) exactly when sigma0 is known.
    assert stats.kstest(ws[:, 7], "norm").pvalue > 0.01
    assert ws.std() == pytest.approx(1.0, abs=0.05)


def test_mdb_standard_formula():
    r = np.array([0.5, 0.25, 0.0])
    out = mdb(np.array([1.0, 2.0, 1.0]), r)
    assert out[0] == pytest.approx(delta0() / np.sqrt(0.5))
    assert out[1] == pytest.approx(2 * delta0() / 0.5)
    assert np.isinf(out[2])


def test_bad_input_is_reported():
    A = np.column_stack([np.ones(5), np.ones(5)])
    with pytest.raises(SingularMatrixError, match="singular"):
        least_squares(A, np.arange(5.0))
    with pytest.raises(InputError, match="fewer observations"):
        least_squares(np.ones((2, 3)), np.ones(2))
    with pytest.raises(InputError, match="non-finite"):
        least_squares(np.ones((3, 1)), np.array([1.0, np.nan, 2.0]))
    with pytest.raises(InputError, match="sigma"):
        least_squares(np.ones((3, 1)), np.ones(3), sigma=np.array([1.0, -1.0, 1.0]))
    with pytest.raises(InputError, match="sigma must be 3"):
        least_squares(np.ones((3, 1)), np.ones(3), sigma=np.array([1.0, 1.0]))
    with pytest.raises(InputError, match="sigma must be 3"):
        least_squares(np.ones((3, 1)), np.ones(3), sigma=np.array([1.0, np.inf, 1.0]))


def test_covariance_and_zero_weight_observations():
    # peer: statsmodels' WLS; covariance = sigma0^2 Qxx (its definition), std = sqrt(diag)
    import statsmodels.api as sm

    rng = np.random.default_rng(11)
    A = np.column_stack([np.ones(15), np.linspace(0, 3, 15), np.linspace(0, 3, 15) ** 2])
    sigma = rng.uniform(0.5, 2.0, 15)
    y = A @ [1.0, -2.0, 0.5] + sigma * rng.normal(size=15)
    res = least_squares(A, y, sigma=sigma)
    peer = sm.WLS(y, A, weights=1 / sigma**2).fit()
    np.testing.assert_allclose(res.covariance, peer.cov_params(), rtol=1e-9)
    np.testing.assert_allclose(res.covariance, res.sigma0**2 * res.cofactor, rtol=1e-12)
    np.testing.assert_allclose(res.std_params, peer.bse, rtol=1e-9)
    # a zero weight: the observation takes no part (the fit equals the one without it), its
    # redundancy number is 0 and its row of R is zero
    p = 1 / sigma**2
    p[4] = 0.0
    zero = least_squares(A, y, weights=p)
    without = least_squares(np.delete(A, 4, 0), np.delete(y, 4), sigma=np.delete(sigma, 4))
    np.testing.assert_allclose(zero.params, without.params, rtol=1e-10)
    assert zero.redundancy_numbers[4] == 0.0 and zero.w[4] == 0.0
    np.testing.assert_allclose(np.delete(zero.redundancy_numbers, 4), without.redundancy_numbers)
    assert zero.redundancy == without.redundancy == 11
    np.testing.assert_array_equal(zero.redundancy_matrix()[4], 0.0)


@pytest.mark.parametrize("bad", [0.0, -0.1, 1.0, 1.5])
def test_probabilities_outside_the_open_unit_interval_are_refused(bad):
    with pytest.raises(InputError, match="alpha must be in"):
        delta0(bad, 0.8)
    with pytest.raises(InputError, match="power must be in"):
        delta0(0.001, bad)
    with pytest.raises(InputError, match="alpha"):
        w_test_critical(bad)


def test_data_snooping_keeps_a_redundancy_of_two():
    # the mean of 6 values with 3 gross errors and a 1 m one (w-test, sigma0 = 1 cm known):
    # snooping rejects the largest |w| first (90, 50, 30) and then stops, as documented, because
    # one more rejection (the 11.0) would leave f = 1 < 2, whatever max_rejections
    y = np.array([10.0, 10.01, 30.0, 11.0, 50.0, 90.0])
    A = np.ones((6, 1))
    for limit in (None, 10):
        res, rejected = data_snooping(A, y, sigma0_apriori=0.01, max_rejections=limit)
        assert res.redundancy == 2
        assert list(rejected) == [5, 4, 2]
        assert res.params[0] == pytest.approx((10.0 + 10.01 + 11.0) / 3, abs=1e-12)
    # the same with the 1 cm as a priori sigmas and sigma0 = 1
    res_s, rejected_s = data_snooping(A, y, sigma=np.full(6, 0.01), sigma0_apriori=1.0)
    assert list(rejected_s) == [5, 4, 2]
    np.testing.assert_allclose(res_s.w, res.w, rtol=1e-9)
