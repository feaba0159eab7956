"""LMS and LTS against R: robustbase::ltsReg (FAST-LTS) and MASS::lqs (exhaustive LMS).

References: /shared/data/robust/*.json (R 4.2, robustbase 0.95, MASS 7.3). ltsReg's raw_objective
is the sum of its h smallest squared residuals; MASS's lms_crit is the q-th smallest squared
residual with q = [(m + 1)/2] (recomputed below from lqs's own coefficients to pin the definition).
"""

from __future__ import annotations

import numpy as np
import pytest

from robust_refs import DATASETS, load
from tmmkit.errors import InputError, SingularMatrixError
from tmmkit.robust import fit
from tmmkit.robust.lxs import c_steps, h_bounds, lms, lts, lts_objective, lts_raw_scale, resolve_h
from tmmkit.robust.subsets import candidate_fits, elemental_subsets, random_subsets


@pytest.mark.parametrize("name", DATASETS)
def test_lts_reaches_ltsreg_objective(shared_data, name):
    A, y, ref = load(shared_data, name)
    h = ref["ltsReg"]["h"]
    assert resolve_h(0.5, *A.shape) == h  # ltsReg's alpha = 0.5
    r = lts(A, y, h=h, seed=0)
    assert r.details.h == h
    assert r.details.objective <= ref["ltsReg"]["raw_objective"] * (1 + 1e-9)
    # the reported objective is what it says: the sum of the h smallest squared raw residuals
    raw_r2 = np.sort((y - A @ r.details.raw_params) ** 2)
    assert r.details.objective == pytest.approx(raw_r2[:h].sum(), rel=1e-12)


@pytest.mark.parametrize("name", DATASETS)
def test_lms_no_worse_than_lqs(shared_data, name):
    # every set: lqs exhaustive ("exact") on seven, 5000 random subsets on hbk and NOxEmissions;
    # ours exhaustive where lqs is, else its default random budget (seed 0) + local improvement.
    # Tolerance 1e-9 relative: rounding of the criterion, not a margin.
    A, y, ref = load(shared_data, name)
    q = ref["lqs"]
    m = A.shape[0]
    quantile = (m + 1) // 2
    # pin MASS's criterion: the [(m+1)/2]-th smallest squared residual of lqs's own fit
    r2 = np.sort((y - A @ np.array(q["lms_coef"])) ** 2)
    assert r2[quantile - 1] == pytest.approx(q["lms_crit"], rel=1e-9)
    r = lms(A, y, h=quantile, check_h=False, exhaustive_limit=50_000 if q["exact"] else 10_000)
    assert r.details.exhaustive == q["exact"]
    assert r.details.objective <= q["lms_crit"] * (1 + 1e-9)
    mine = np.sort((y - A @ r.details.raw_params) ** 2)
    assert r.details.objective == pytest.approx(mine[quantile - 1], rel=1e-12)


def test_chebyshev_basis_fits_equal_the_minimax_linear_programme():
    # peer: the L-infinity fit of the p + 1 rows as a linear programme (scipy HiGHS)
    from scipy.optimize import linprog

    from tmmkit.robust.lxs import chebyshev_basis_fits

    rng = np.random.default_rng(3)
    A = np.column_stack([np.ones(30), rng.normal(size=(30, 3))])
    y = rng.normal(size=30)
    basis = np.array([random_subsets(30, 5, 1, rng)[0] for _ in range(20)])
    fits = chebyshev_basis_fits(A, y, basis)
    assert fits.shape == (20, 4)
    for b, x in zip(basis, fits, strict=True):
        Ab, yb = A[b], y[b]
        one = np.ones((5, 1))
        lp = linprog(np.r_[np.zeros(4), 1.0], A_ub=np.block([[Ab, -one], [-Ab, -one]]),
                     b_ub=np.r_[yb, -yb], bounds=[(None, None)] * 4 + [(0, None)],
                     method="highs")
        assert np.max(np.abs(yb - Ab @ x)) == pytest.approx(lp.fun, rel=1e-9)
        e = yb - Ab @ x  # equioscillation: all five residuals of one magnitude
        np.testing.assert_allclose(np.abs(e), lp.fun, rtol=1e-9)


def test_lms_exchange_never_worse_and_reaches_a_local_optimum():
    from tmmkit.robust.lxs import lms_criterion, lms_exchange

    rng = np.random.default_rng(8)
    A = np.column_stack([np.ones(200), rng.normal(size=(200, 2))])
    y = A @ [1.0, 2.0, -1.0] + rng.normal(size=200)
    y[:50] += 15
    coef, _, _ = candidate_fits(A, y, 30, rng)
    crit, coef = lms_criterion(A, y, coef, 101, 0)
    for c0, k0 in zip(coef, crit, strict=True):
        c1, k1, _ = lms_exchange(A, y, c0, float(k0), 101, 0)
        assert k1 <= k0
        # the reported criterion is that of the returned fit, which no exchange improves
        assert lms_criterion(A, y, c1[None], 101, 0)[0][0] == pytest.approx(k1, rel=1e-12)
        assert lms_exchange(A, y, c1, k1, 101, 0)[2] == 0


def test_lts_raw_scale_matches_ltsreg_at_large_n(shared_data):
    # robustbase's raw scale = sqrt(obj/h) x normal consistency x small-sample factor; at
    # n = 8088 the small-sample factor is below 1 %, so the consistency factor is what is tested.
    A, _y, ref = load(shared_data, "NOxEmissions")
    lr = ref["ltsReg"]
    s = lts_raw_scale(lr["raw_objective"], lr["h"], A.shape[0])
    assert s == pytest.approx(lr["raw_scale"], rel=0.01)


def test_h_bounds_and_errors():
    assert h_bounds(20, 3) == (11, 16)
    assert resolve_h(None, 20, 3) == 12
    rng = np.random.default_rng(0)
    A = np.column_stack([np.ones(20), rng.normal(size=(20, 2))])
    y = rng.normal(size=20)
    with pytest.raises(InputError, match=r"h = 10 is outside.*11 <= h <= 16"):
        lts(A, y, h=10)
    with pytest.raises(InputError, match="h = 17"):
        lms(A, y, h=17)
    with pytest.raises(InputError):
        lts(A[:3], y[:3])
    B = np.column_stack([np.ones(20), A[:, 1], 2 * A[:, 1]])
    with pytest.raises(SingularMatrixError):
        lts(B, y)
    with pytest.raises(SingularMatrixError):
        lms(B, y)


def test_subsets_enumeration_and_random():
    idx, exh = elemental_subsets(8, 3, 10, np.random.default_rng(0))
    assert exh and idx.shape == (56, 3)
    assert len({tuple(r) for r in idx}) == 56
    r = random_subsets(1000, 4, 500, np.random.default_rng(1))
    assert r.shape == (500, 4) and all(len(set(row)) == 4 for row in r)
    # singular subsets are filtered: a duplicated design row makes pairs singular
    A = np.column_stack([np.ones(6), [0.0, 0.0, 1.0, 2.0, 3.0, 4.0]])
    _coef, idx, exh = candidate_fits(A, np.arange(6.0), 100, np.random.default_rng(0))
    assert exh and idx.shape[0] == 14  # C(6,2) = 15 minus the pair {0, 1}


def test_csteps_never_increase_objective():
    rng = np.random.default_rng(5)
    A = np.column_stack([np.ones(300), rng.normal(size=(300, 3))])
    y = A @ [1.0, 2.0, -1.0, 0.5] + rng.normal(size=300)
    y[:60] += 10
    coef, _, _ = candidate_fits(A, y, 50, rng)
    before = lts_objective(A, y, coef, 152)
    after_coef, after, _ = c_steps(A, y, coef, 152, 3)
    assert np.all(after <= before * (1 + 1e-12))
    assert np.allclose(after, lts_objective(A, y, after_coef, 152))


def _truncated_fixed_point(c=2.5):
    """x with x^2 = var of N(0,1) truncated at +-c x: the limit of iterating eq 14 (no
    consistency factor), S -> x sigma."""
    from scipy import optimize, stats

    def g(x):
        t = c * x
        return x * x - (1 - 2 * t * stats.norm.pdf(t) / (2 * stats.norm.cdf(t) - 1))

    return optimize.brentq(g, 0.5, 1.0)


def test_reweighting_monte_carlo():
    # 20 % gross outliers: all flagged; false alarms ~ P(|z| > 2.5 x) ~ 1.2-2 %; S -> x sigma
    rng = np.random.default_rng(11)
    m = 4000
    A = np.column_stack([np.ones(m), rng.normal(size=(m, 2))])
    e = rng.normal(scale=0.5, size=m)
    bad = np.zeros(m, dtype=bool)
    bad[: m // 5] = True
    e[bad] += rng.choice([-1, 1], bad.sum()) * rng.uniform(5, 20, bad.sum())
    y = A @ [3.0, 1.0, -2.0] + e
    for method in ("lts", "lms"):
        r = fit(A, y, method)
        assert r.outliers[bad].all()
        fa = r.outliers[~bad].mean()
        assert 0.004 < fa < 0.025, (method, fa)
        assert r.details.reweight_scale == pytest.approx(0.5 * _truncated_fixed_point(), rel=0.03)
        assert np.allclose(r.params, [3.0, 1.0, -2.0], atol=0.05)
        assert set(np.unique(r.weights)) <= {0.0, 1.0}


def test_lts_large_n_is_correct():
    # timing is measured in benchmarks/bench_lts.py, not here
    rng = np.random.default_rng(2)
    m = 100_000
    A = np.column_stack([np.ones(m), rng.normal(size=(m, 4))])
    beta = np.array([1.0, 2.0, -1.0, 0.5, 3.0])
    y = A @ beta + rng.normal(size=m)
    y[: m // 5] += rng.uniform(10, 30, m // 5)
    r = lts(A, y)
    assert np.allclose(r.params, beta, atol=0.03)
    assert r.outliers[: m // 5].mean() > 0.99


def test_common_weight_and_criterion_without_intercept():
    rng = np.random.default_rng(4)
    A = np.column_stack([np.ones(40), rng.normal(size=40)])
    y = A @ [1.0, 2.0] + 0.1 * rng.normal(size=40)
    y[:6] += 8.0
    # a weight common to all observations scales the problem, not the fit (closed form)
    for f in (lts, lms):
        a, b = f(A, y, seed=0), f(A, y, weights=np.full(40, 4.0), seed=0)
        np.testing.assert_allclose(b.params, a.params, rtol=1e-10)
    # the LMS criterion of fits with no intercept to re-optimise: the h-th smallest squared
    # residual of each (peer: a full sort)
    from tmmkit.robust.lxs import lms_criterion

    coef = rng.normal(size=(7, 2))
    crit, same = lms_criterion(A[:, 1:] * 1.0, y, coef[:, 1:], 23, None)
    ref = np.sort((y[None, :] - coef[:, 1:] @ A[:, 1:].T) ** 2, axis=1)[:, 22]
    np.testing.assert_array_equal(crit, ref)
    np.testing.assert_array_equal(same, coef[:, 1:])


def test_integral_float_h_and_an_exact_fit():
    # h = 30.0 is the integer 30, not a fraction
    assert resolve_h(30.0, 50, 2) == resolve_h(30, 50, 2) == 30
    # 30 of 40 points exactly on y = 1 + 2 x: the raw scale is 0, the reweighting keeps exactly
    # the 30 and the fit is the line to rounding
    x = np.linspace(0.0, 3.0, 40)
    A = np.column_stack([np.ones(40), x])
    y = 1.0 + 2.0 * x
    bad = np.arange(0, 40, 4)
    y[bad] += np.linspace(5.0, 14.0, bad.size)
    for f in (lts, lms):
        r = f(A, y, seed=0)
        np.testing.assert_allclose(r.params, [1.0, 2.0], rtol=0, atol=1e-10)
        np.testing.assert_array_equal(np.flatnonzero(r.weights == 0), bad)


def test_csteps_with_updated_normal_equations_equal_plain_refits():
    # m = 6000 >= 5000: the normal equations are updated by the rows entering / leaving the
    # h-subset; reference: LS refitted from scratch (numpy lstsq) on the h smallest at each step
    rng = np.random.default_rng(9)
    m = 6000
    A = np.column_stack([np.ones(m), rng.normal(size=(m, 3))])
    y = A @ [1.0, -2.0, 0.5, 3.0] + rng.normal(size=m)
    y[: m // 4] += rng.uniform(5, 15, m // 4)
    start, _, _ = candidate_fits(A, y, 3, rng)
    h = (m + 5) // 2
    coef, obj, _ = c_steps(A, y, start, h, 6)
    for c0, c, o in zip(start, coef, obj, strict=True):
        x = c0
        for _ in range(6):
            sel = np.argsort((y - A @ x) ** 2, kind="stable")[:h]
            x = np.linalg.lstsq(A[sel], y[sel], rcond=None)[0]
        np.testing.assert_allclose(c, x, rtol=1e-9, atol=1e-10)
        assert o == pytest.approx(np.sort((y - A @ c) ** 2)[:h].sum(), rel=1e-12)
