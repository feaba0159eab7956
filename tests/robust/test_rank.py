"""R-estimation (Jaeckel's dispersion) against Rfit's optimum, an L1 peer and convexity checks."""

from __future__ import annotations

import numpy as np
import pytest
import statsmodels.api as sm

from tmmkit.data import levelling_network
from tmmkit.errors import InputError, SingularMatrixError
from tmmkit.io.tables import read_table
from tmmkit.robust.rank import dispersion, rank, rank_scores

RFIT_STACKLOSS_D = 54.771733
"""Rfit: disp(rfit(stack.loss ~ ., stackloss)) with Wilcoxon scores (the exact optimum)."""


def stackloss(shared_data):
    d = read_table(shared_data / "robust" / "stackloss.csv").data
    return np.column_stack([np.ones(len(d)), d[:, :-1]]), d[:, -1]


def test_scores_and_pairwise_identity():
    a = rank_scores(9)
    assert a.sum() == pytest.approx(0, abs=1e-14)
    assert a[0] == pytest.approx(np.sqrt(12) * (1 / 10 - 0.5))
    rng = np.random.default_rng(0)
    e = rng.normal(size=15)
    pair = np.abs(e[:, None] - e[None, :]).sum() / 2
    assert dispersion(e) == pytest.approx(np.sqrt(12) / (2 * 16) * pair, rel=1e-12)
    assert dispersion(e, "sign") == pytest.approx(np.abs(e - np.median(e)).sum(), rel=1e-12)


def test_stackloss_reaches_the_rfit_optimum(shared_data):
    A, y = stackloss(shared_data)
    r = rank(A, y)
    D = r.details.dispersion
    assert D <= RFIT_STACKLOSS_D * (1 + 1e-6)
    assert D == pytest.approx(RFIT_STACKLOSS_D, rel=1e-6)
    assert r.details.exact and r.details.intercept_shift is not None
    assert np.median(r.residuals) == pytest.approx(0, abs=1e-12)
    # no direction lowers D (convex: a local minimum is global)
    rng = np.random.default_rng(1)
    for _ in range(200):
        dx = rng.normal(size=4) * [0, 1e-3, 1e-3, 1e-3]
        assert dispersion(y - A @ (r.params + dx)) >= D - 1e-9


@pytest.mark.parametrize("name", ["stackloss", "hbk", "coleman", "aircraft"])
def test_cutting_planes_reach_the_lp_optimum(shared_data, name):
    # beyond max_pairs: IRLS (Tab 6 weights) + Kelley's cutting planes with an LP lower bound
    d = read_table(shared_data / "robust" / f"{name}.csv").data
    A, y = np.column_stack([np.ones(len(d)), d[:, :-1]]), d[:, -1]
    lp = rank(A, y)
    kc = rank(A, y, max_pairs=0)
    assert kc.details.exact is True
    D = lp.details.dispersion
    assert kc.details.gap <= 1e-10 * D
    assert kc.details.dispersion == pytest.approx(D, rel=1e-10)


def test_large_data_set_is_certified(shared_data):
    d = read_table(shared_data / "robust" / "NOxEmissions.csv").data  # m = 8088
    A, y = np.column_stack([np.ones(len(d)), d[:, :-1]]), d[:, -1]
    r = rank(A, y)
    assert r.details.exact is True
    assert r.details.gap <= 1e-10 * r.details.dispersion


def test_sign_scores_equal_least_absolute_deviations(shared_data):
    A, y = stackloss(shared_data)
    r = rank(A, y, scores="sign")
    q = sm.QuantReg(y, A).fit(q=0.5, max_iter=5000, p_tol=1e-10)
    lad = np.abs(y - A @ q.params).sum()
    assert np.abs(r.residuals).sum() <= lad * (1 + 1e-9)
    assert np.abs(r.residuals).sum() == pytest.approx(lad, rel=1e-6)


def test_outliers_no_intercept_and_weights(shared_data):
    A, y = stackloss(shared_data)
    r = rank(A, y)
    u = r.details.u
    np.testing.assert_array_equal(r.outliers, np.abs(u) > 2.5)
    np.testing.assert_array_equal(r.weights, (~r.outliers).astype(float))
    # the levelling network has no intercept direction: all four heights from D alone
    Al, cases = levelling_network()
    rl = rank(Al, cases["no_outlier"])
    assert rl.details.intercept_shift is None
    D = rl.details.dispersion
    rng = np.random.default_rng(2)
    for _ in range(200):
        dx = rng.normal(size=4) * 1e-4
        assert dispersion(cases["no_outlier"] - Al @ (rl.params + dx)) >= D - 1e-12
    # a priori weights scale the rows
    p = np.linspace(0.5, 2.0, A.shape[0])
    rw = rank(A, y, weights=p)
    ref = rank(A * np.sqrt(p)[:, None], y * np.sqrt(p))
    np.testing.assert_allclose(rw.params, ref.params, rtol=1e-7, atol=1e-9)


def test_bad_input():
    A = np.column_stack([np.ones(8), np.arange(8.0), np.arange(8.0) * 3])
    y = np.arange(8.0) ** 1.5
    with pytest.raises(SingularMatrixError):
        rank(A, y)
    with pytest.raises(InputError):
        rank(A[:2], y[:2])
    y[0] = np.inf
    with pytest.raises(InputError):
        rank(A[:, :2], y)
    with pytest.raises(InputError):
        rank(A[:, :2], np.arange(8.0), scores="normal")
