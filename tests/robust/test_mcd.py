"""FAST-MCD against exhaustive search, sklearn's MinCovDet and robustbase's covMcd.

sklearn and our default convention share the estimator definition (ML divisor, asymptotic
consistency factors c(p, h/m) and c(p, 0.975)): given the same h-subset they agree to rounding,
so the tolerance is 1e-10. robustbase's covMcd(use.correction = FALSE) is matched by
``convention="robustbase"`` (divisor n - 1, reweighting factor of the kept fraction); its default
small-sample factors (Pison et al. 2002) are not implemented.
"""

from __future__ import annotations

import json
from itertools import combinations
from pathlib import Path

import numpy as np
import pytest
from sklearn.covariance import MinCovDet

from tmmkit.errors import InputError, SingularMatrixError
from tmmkit.io.tables import read_table
from tmmkit.robust.mcd import consistency_factor, mcd


def hbk(shared_data):
    return read_table(shared_data / "robust" / "hbk.csv").data[:, :3]


def test_consistency_factor_matches_robustbase_values():
    # robustbase 0.95: covMcd(hbk)$raw.cnp2[1] and covMcd(hbk, use.correction=FALSE)$cnp2[1]
    assert consistency_factor(3, 39 / 75) == pytest.approx(2.36792847083621, rel=1e-12)
    assert consistency_factor(3, 60 / 75) == pytest.approx(1.48467235645325, rel=1e-12)
    assert consistency_factor(2, 1.0) == 1.0


@pytest.mark.parametrize("m,p,seed", [(12, 2, 0), (11, 3, 1), (14, 1, 2)])
def test_finds_the_exhaustive_optimum(m, p, seed):
    rng = np.random.default_rng(seed)
    X = rng.standard_t(3, size=(m, p))
    h = (m + p + 1) // 2
    best = min(combinations(range(m), h),
               key=lambda c: np.linalg.det(np.atleast_2d(np.cov(X[list(c)].T, bias=True))))
    r = mcd(X)
    assert np.flatnonzero(r.raw_support).tolist() == sorted(best)


def test_equals_sklearn_on_synthetic_contaminated_data():
    rng = np.random.default_rng(7)
    C = np.array([[2.0, 0.6, 0.2], [0.6, 1.0, -0.3], [0.2, -0.3, 0.5]])
    good = rng.multivariate_normal([1.0, -2.0, 0.5], C, size=200)
    bad = rng.multivariate_normal([6.0, 3.0, -4.0], 0.1 * np.eye(3), size=40)
    X = np.vstack([good, bad])
    # default h = 122: both search the innermost half of the good points, a flat objective with
    # many near-optimal subsets; ours is at least as good
    r = mcd(X)
    sk = MinCovDet(random_state=0).fit(X)
    assert sk.raw_support_.sum() == r.h == 122
    assert r.raw_logdet <= np.linalg.slogdet(sk.raw_covariance_)[1] + 1e-12
    assert not r.raw_support[200:].any() and not sk.raw_support_[200:].any()
    # h = 200 (sklearn support_fraction 200.5 / 240, truncated to 200): the optimum is unique,
    # the 200 good points; then every estimate must agree with sklearn's to rounding
    r = mcd(X, h=200)
    sk = MinCovDet(random_state=0, support_fraction=200.5 / 240).fit(X)
    assert sk.raw_support_.sum() == 200
    np.testing.assert_array_equal(r.raw_support, sk.raw_support_)
    np.testing.assert_allclose(r.raw_location, sk.raw_location_, rtol=1e-10)
    # sklearn stores the raw covariance before its consistency factor
    np.testing.assert_allclose(r.raw_covariance,
                               consistency_factor(3, 200 / 240) * sk.raw_covariance_, rtol=1e-10)
    np.testing.assert_array_equal(r.support, sk.support_)
    np.testing.assert_allclose(r.location, sk.location_, rtol=1e-10)
    np.testing.assert_allclose(r.covariance, sk.covariance_, rtol=1e-10)
    np.testing.assert_allclose(r.distances**2, sk.dist_, rtol=1e-9)
    assert not r.support[200:].any()


def test_hbk_against_sklearn_and_robustbase(shared_data):
    X = hbk(shared_data)
    r = mcd(X)
    # robustbase covMcd(hbk)$best (1-based in R), the h = 39 subset of least determinant
    best_r = [15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 26, 27, 31, 32, 33, 35, 36, 37, 38, 40, 43,
              49, 50, 51, 54, 55, 56, 58, 59, 61, 63, 64, 66, 67, 70, 71, 72, 73, 74]
    assert np.flatnonzero(r.raw_support).tolist() == [i - 1 for i in best_r]
    # sklearn with the same h ends in a worse local optimum (log det -1.016 vs -1.126)
    sk = MinCovDet(random_state=0, support_fraction=0.52).fit(X)
    assert sk.raw_support_.sum() == 39
    assert r.raw_logdet <= np.linalg.slogdet(sk.raw_covariance_)[1] - 0.1
    # the 14 planted outliers (0-13) are outside the reweighted support
    assert not r.support[:14].any()
    # robustbase covMcd(hbk, use.correction = FALSE): center, cov, raw.cov (R 4.2, 0.95)
    rb = mcd(X, convention="robustbase")
    np.testing.assert_allclose(rb.location, [1.55833333333333, 1.80333333333333, 1.66], rtol=1e-12)
    np.testing.assert_allclose(
        rb.covariance,
        [[1.6700257315759941, 0.0329228192038362, 0.228236919881881],
         [0.0329228192038362, 1.6909998741031771, 0.269455450727142],
         [0.2282369198818810, 0.2694554507271424, 1.549192694113355]], rtol=1e-10)
    np.testing.assert_allclose(
        rb.raw_covariance,
        [[2.8170040282000581, 0.0110087902591508, 0.514712872871239],
         [0.0110087902591508, 0.8908332251214707, 0.431403972419552],
         [0.5147128728712389, 0.4314039724195523, 2.156540524350628]], rtol=1e-10)


def test_consistent_at_the_normal():
    rng = np.random.default_rng(11)
    X = rng.normal(size=(4000, 3)) * [1.0, 2.0, 0.5]
    r = mcd(X)
    # sampling sd of the reweighted MCD variances at m = 4000 is ~3 %; 4 sd
    np.testing.assert_allclose(np.diag(r.covariance), [1.0, 4.0, 0.25], rtol=0.12)
    np.testing.assert_allclose(np.diag(r.raw_covariance), [1.0, 4.0, 0.25], rtol=0.15)


def test_errors():
    with pytest.raises(InputError):
        mcd(np.zeros((3, 3)))
    X = np.random.default_rng(0).normal(size=(20, 2))
    X[4, 1] = np.nan
    with pytest.raises(InputError, match="row 4"):
        mcd(X)
    with pytest.raises(InputError):
        mcd(np.ones((20, 2)) + np.arange(20)[:, None], h=5)
    # 15 of 20 points on a line: exact fit, the MCD scatter is singular
    t = np.arange(20.0)
    X = np.column_stack([t, 2 * t + 1])
    X[15:, 1] += np.random.default_rng(1).normal(size=5) * 10
    with pytest.raises(SingularMatrixError, match="exact fit"):
        mcd(X)


def test_tied_optima_do_not_depend_on_the_row_order():
    # the levelling network's design: 0/+-1 rows, several 7-of-9 subsets with the same
    # smallest determinant; the mixture of the tied optima is invariant under row permutations
    from tmmkit.data import levelling_network

    A, _ = levelling_network()
    base = mcd(A)
    assert base.n_optima >= 3
    for seed in range(5):
        perm = np.random.default_rng(seed).permutation(A.shape[0])
        r = mcd(A[perm])
        np.testing.assert_allclose(r.distances, base.distances[perm], rtol=1e-12)
        np.testing.assert_allclose(r.covariance, base.covariance, rtol=1e-12, atol=1e-15)


def test_subnormal_entries_are_rounding_dust_not_an_internal_error():
    # found by generated data: a 1e-300 entry made LAPACK's eigensolver fail to converge
    # ("Eigenvalues did not converge") inside the MCD of Mallows-MCD
    from tmmkit.robust import fit

    X = np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 1.0], [1.0, 1.0, 0.0], [1.0, 1e-300, 1.0],
                  [0.0, 0.0, 0.0]])
    A = np.column_stack([np.ones(5), X])
    y = np.array([0.3, -1.2, 0.8, 0.1, 2.0])
    # the points are in general position (covariance eigenvalues 0.062, 0.258, 0.4): the MAD of
    # the 1e-300 column is rounding-level and the column is scaled by its std instead
    r = fit(A, y, "mallows-mcd")
    assert np.all(np.isfinite(r.params)) and np.all(np.isfinite(r.details.robust_distances))
    ref = mcd(np.where(X < 1e-200, 0.0, X))  # the same points with the dust removed
    np.testing.assert_allclose(mcd(X).distances, ref.distances, rtol=1e-9)


R_MCD = Path(__file__).parent / "data" / "r_mcd.json"
"""robustbase 0.95 covMcd(X) (R 4.2, set.seed(1)) on all the columns of each shared set, made by
scripts/r_mcd_refs.R: h, the best h-subset and its log det (ML covariance)."""


@pytest.mark.parametrize("name", [k for k, v in json.loads(R_MCD.read_text()).items()
                                  if isinstance(v, dict)])
def test_objective_no_worse_than_covmcd(shared_data, name):
    # NOxEmissions (m = 8088) takes the partitioned path (m > 600); tolerance 1e-9 on the log
    # det is rounding (the sets where both find the same subset agree to 4e-13)
    ref = json.loads(R_MCD.read_text())[name]
    X = read_table(shared_data / "robust" / f"{name}.csv").data
    r = mcd(X, convention="robustbase")
    assert r.h == ref["h"]
    assert r.raw_logdet <= ref["raw_logdet"] + 1e-9
    # the reported objective is the log det of the ML covariance of the reported subset
    S = np.cov(X[r.raw_support].T, bias=True)
    assert r.raw_logdet == pytest.approx(np.linalg.slogdet(S)[1], abs=1e-10)
    if name != "NOxEmissions":  # the small sets: robustbase's subset exactly
        assert np.flatnonzero(r.raw_support).tolist() == ref["best"]


def test_partitioned_search_against_sklearn_and_the_planted_outliers():
    # m = 3000 > 600: groups of 300, merged set 1500 (sklearn's fast_mcd partitions too); 15 %
    # shifted points. Ours reaches a log det no larger than sklearn's and flags every shifted
    # point (closed form: they lie 8 sd away, chi2_3 quantile 0.975 is 3.06^2)
    rng = np.random.default_rng(21)
    X = rng.normal(size=(3000, 3))
    X[:450] += 8.0
    r = mcd(X)
    sk = MinCovDet(random_state=0).fit(X)
    assert r.raw_logdet <= np.linalg.slogdet(sk.raw_covariance_)[1] + 1e-12
    assert not r.support[:450].any()
    assert not r.raw_support[:450].any()
    np.testing.assert_allclose(r.location, 0.0, atol=0.08)  # 4 sd of the mean of ~2500 points
