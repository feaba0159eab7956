"""Covariance, standard errors and intervals of every robust estimate (tmmkit.robust.inference)
against their peers.

References: statsmodels RLM (HuberT, scale MAD about zero, run to 1e-12); R 4.2 robustbase 0.95
(lmrob's ``.vcov.avar1`` for MM, ``.vcov.w`` for S, and summary.lts of ltsReg, made by scripts/r_inference_refs.R into
tests/robust/data/r_inference.json); statsmodels OLS on the same inliers; a seeded Monte Carlo of
the rank estimator (Rfit is not packaged for Debian).

Measured (this machine): Huber H1/H2/H3 se equal statsmodels' to <= 3e-12 relative on all 9 sets;
MM se equal lmrob's to <= 1.0e-5 relative (delivery; lmrob stops its IRWLS at 1e-7), <= 2e-6 on
the others; S se equal lmrob(method = "S")'s to <= 8.1e-6; the LS-on-inliers formula at ltsReg's weights equals summary.lts to <= 1.4e-9; the
rank se are 3-14 % above the Monte Carlo spread at m = 40 (Koul-Sievers-McKean's tau is
conservative in small samples).
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
import statsmodels.api as sm

from robust_refs import DATASETS, load
from tmmkit.errors import InputError
from tmmkit.robust import fit
from tmmkit.robust.inference import (
    SANDWICHES,
    confidence_intervals,
    inlier_covariance,
    m_covariance,
    rank_tau,
    standard_errors,
)
from tmmkit.robust.norms import Hampel, Huber
from tmmkit.robust.rank import rank

R_REFS = json.loads((Path(__file__).parent / "data" / "r_inference.json").read_text())
RLM_SETS = ["stackloss", "salinity", "delivery"]


def rel(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) / np.asarray(b) - 1.0)))


@pytest.mark.parametrize("name", RLM_SETS)
@pytest.mark.parametrize("cov", SANDWICHES)
def test_huber_sandwich_equals_statsmodels_rlm(shared_data, name, cov):
    A, y, _ = load(shared_data, name)
    ours = fit(A, y, "huber", tuning=2.0, scale="mad0", tol=1e-12, cov=cov)
    sm_fit = sm.RLM(y, A, M=sm.robust.norms.HuberT(t=2.0)).fit(
        cov=cov, tol=1e-12, maxiter=1000, conv="coefs")
    np.testing.assert_allclose(ours.params, sm_fit.params, rtol=1e-9, atol=1e-9)
    assert rel(ours.bse, sm_fit.bse) <= 1e-9  # measured <= 4.4e-13
    np.testing.assert_allclose(ours.cov_params, sm_fit.bcov_scaled, rtol=1e-8, atol=1e-12)
    assert ours.cov_kind == f"huber-{cov}" and ours.ci_df is None
    # the intervals are statsmodels' (normal quantiles)
    np.testing.assert_allclose(ours.conf_int(), sm_fit.conf_int(), rtol=1e-8)


@pytest.mark.parametrize("cov", SANDWICHES)
def test_hampel_sandwich_formula_equals_statsmodels(shared_data, cov):
    """The formula itself at statsmodels' own fit (residuals and scale), Hampel's norm."""
    A, y, _ = load(shared_data, "stackloss")
    s = sm.RLM(y, A, M=sm.robust.norms.Hampel(1.7, 3.4, 8.5)).fit(cov=cov, tol=1e-12,
                                                                  maxiter=1000)
    inf = m_covariance(A, s.resid, s.scale, Hampel(), kind=cov)
    np.testing.assert_allclose(inf.cov_params, s.bcov_scaled, rtol=1e-10,
                               atol=1e-12 * float(np.abs(s.bcov_scaled).max()))


@pytest.mark.parametrize("name", DATASETS)
def test_mm_covariance_equals_lmrob(shared_data, name):
    A, y, _ = load(shared_data, name)
    ref = R_REFS[name]["lmrob_mm"]
    ours = fit(A, y, "mm")
    scale = max(abs(c) for c in ref["coef"])
    np.testing.assert_allclose(ours.params, ref["coef"], rtol=0, atol=1e-5 * scale)
    assert ours.cov_kind == "lmrob-avar1"
    assert rel(ours.bse, ref["se"]) <= 5e-5  # measured <= 1.0e-5 (delivery)
    np.testing.assert_allclose(ours.cov_params, ref["cov"], rtol=2e-4,
                               atol=1e-4 * float(np.max(np.abs(ref["cov"]))))


@pytest.mark.parametrize("name", DATASETS)
def test_s_covariance_equals_lmrob_s(shared_data, name):
    A, y, _ = load(shared_data, name)
    ref = R_REFS[name]["lmrob_s"]
    ours = fit(A, y, "s")
    assert ours.scale <= ref["scale"] * (1 + 1e-6)
    assert ours.cov_kind == "lmrob-vcov-w"
    assert rel(ours.bse, ref["se"]) <= 5e-5  # measured <= 8.1e-6 (delivery)


@pytest.mark.parametrize("name", DATASETS)
def test_inlier_covariance_equals_summary_lts(shared_data, name):
    """LS on ltsReg's reweighted inliers (its weights and coefficients): summary.lts's se."""
    A, y, _ = load(shared_data, name)
    ref = R_REFS[name]["ltsReg"]
    inf = inlier_covariance(A, y, np.array(ref["coef"]), np.array(ref["weights"], dtype=bool))
    assert rel(standard_errors(inf.cov_params), ref["se"]) <= 1e-8  # measured <= 1.4e-9
    assert inf.df == int(np.sum(ref["weights"])) - A.shape[1]


@pytest.mark.parametrize("name", ["hbk", "starsCYG", "wood"])
def test_lts_se_equal_ltsreg_where_the_inliers_agree(shared_data, name):
    A, y, _ = load(shared_data, name)
    ref = R_REFS[name]["ltsReg"]
    ours = fit(A, y, "lts")
    np.testing.assert_array_equal(ours.weights, ref["weights"])
    assert rel(ours.bse, ref["se"]) <= 1e-9  # measured <= 1.7e-13


@pytest.mark.parametrize("method", ["lts", "lms", "forward-search", "ransac"])
@pytest.mark.parametrize("name", ["stackloss", "salinity", "coleman"])
def test_hard_trimming_se_equal_statsmodels_ols_on_the_inliers(shared_data, method, name):
    A, y, _ = load(shared_data, name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ours = fit(A, y, method)
    keep = ours.inliers
    ols = sm.OLS(y[keep], A[keep]).fit()
    np.testing.assert_allclose(ours.params, ols.params, rtol=1e-9, atol=1e-10)
    assert rel(ours.bse, ols.bse) <= 1e-9
    assert ours.ci_df == int(keep.sum()) - A.shape[1]
    np.testing.assert_allclose(ours.conf_int(), ols.conf_int(), rtol=1e-9)


def test_rank_se_against_a_seeded_monte_carlo():
    """The Rfit-style se against the spread of 300 seeded replications (m = 40, n = 3, normal
    and t3 errors): predicted RMS se / empirical sd within [0.9, 1.25] for every coefficient
    (measured 1.03-1.14; the Monte Carlo sd itself is uncertain by ~4 %)."""
    rng = np.random.default_rng(20261217)
    m = 40
    A = np.column_stack([np.ones(m), rng.normal(size=(m, 2))])
    x = np.array([1.0, 2.0, -0.5])
    for draw in (lambda: rng.normal(size=m), lambda: rng.standard_t(3, size=m)):
        P, S = [], []
        for _ in range(300):
            r = rank(A, A @ x + draw())
            P.append(r.params)
            S.append(r.bse)
        ratio = np.sqrt(np.mean(np.square(S), axis=0)) / np.std(P, axis=0, ddof=1)
        assert np.all((ratio > 0.9) & (ratio < 1.25)), ratio


def test_rank_tau_is_consistent_at_the_normal():
    # tau = 1 / (sqrt(12) int f^2) = sqrt(pi/3) sigma for normal errors
    e = np.random.default_rng(3).normal(size=4000) * 2.0
    assert rank_tau(e, 2) == pytest.approx(2.0 * np.sqrt(np.pi / 3), rel=0.05)
    # ties: the walk over blocks of equal differences ends
    assert np.isfinite(rank_tau(np.repeat(np.arange(10.0), 5), 1))


def test_every_method_reports_a_covariance_in_dict_and_json(shared_data):
    A, y, _ = load(shared_data, "stackloss")
    for method in ("ls", "huber", "hampel", "mallows", "mallows-mcd", "s", "mm", "rank", "lms",
                   "lts", "forward-search", "ransac"):
        r = fit(A, y, method)
        assert r.cov_params.shape == (4, 4) and np.all(np.isfinite(r.bse)), method
        np.testing.assert_array_equal(r.cov_params, r.cov_params.T)
        assert np.all(np.linalg.eigvalsh(r.cov_params) > -1e-12), method
        d = r.to_dict()
        assert len(d["bse"]) == 4 and len(d["cov_params"]) == 4 and d["cov_kind"], method
    ls = fit(A, y, "ls")
    np.testing.assert_allclose(ls.bse, ls.details.std_params, rtol=1e-14)


def test_undefined_covariance_is_nan_never_an_exception():
    rng = np.random.default_rng(5)
    for m in (4, 5):  # m = n, m = n + 1: no or one degree of freedom
        A = np.column_stack([np.ones(m), rng.normal(size=(m, 3))])
        y = rng.normal(size=m)
        for method in ("rank", "huber", "hampel", "mallows", "ls"):
            r = fit(A, y, method)
            assert r.bse is None or r.bse.shape == (4,), method
        assert np.all(np.isnan(fit(A, y, "rank", scores="sign").bse)) or m > 4
    # every residual beyond Huber's corner: psi' = 0 everywhere
    inf = m_covariance(np.ones((5, 1)), np.full(5, 10.0), 1.0, Huber(1.0))
    assert np.all(np.isnan(inf.cov_params))


def test_intervals_and_bad_options(shared_data):
    cov = np.diag([4.0, 1.0])
    ci = confidence_intervals(np.array([1.0, 0.0]), cov, None, 0.95)
    np.testing.assert_allclose(ci, [[1 - 1.959963985 * 2, 1 + 1.959963985 * 2],
                                    [-1.959963985, 1.959963985]], rtol=1e-9)
    with pytest.raises(InputError, match="confidence level"):
        confidence_intervals(np.zeros(2), cov, None, 1.5)
    A, y, _ = load(shared_data, "stackloss")
    with pytest.raises(InputError, match="unknown covariance"):
        fit(A, y, "huber", cov="H4")
    with pytest.raises(InputError, match="unknown covariance"):
        m_covariance(A, y, 1.0, Huber(), kind="H0")
