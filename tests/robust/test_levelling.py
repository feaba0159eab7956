"""The levelling network of the thesis's appendix 2 (A 9 x 4, f = 5, no intercept), every method.

What is checked is what the source and docs/robust.md say of each method, not a recording of
its output: the planted outliers are found, the only false alarms are the documented ones, every
iterative method converges, and the flags do not depend on the order of the observations or on
the sigmas. (The table in docs/robust.md is generated from the code; tests/report checks that it
is up to date.)

Why there are false alarms at all: the observations are given to 1 mm and in most cases five or
more of the nine are fitted exactly by some heights. High-breakdown methods (S, MM, LMS, LTS,
Forward Search, RANSAC) then find a near-exact fit whose scale collapses, and the 1 mm residual of
observation 9 (0-based 8) is flagged too, in the no-outlier case also observation 1 (RANSAC also
5 and 8, 0-based 4 and 7). The three-outlier
case (1, 6, 8) exceeds what 9 observations with f = 5 can resolve: no method finds observation 8.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from tmmkit.adjustment.gauss_markov import least_squares
from tmmkit.data import LEVELLING_PLANTED, levelling_network
from tmmkit.robust import METHODS, fit
from tmmkit.robust.irls import ConvergenceWarning
from tmmkit.robust.mcd import mcd
from tmmkit.robust.mestimators import HUBER_K, huber, mallows, mallows_mcd
from tmmkit.robust.scale import mad

ROBUST = [m for m in METHODS if m != "ls"]
RESOLVABLE = ("one_outlier", "two_outliers", "leverage")
"""Cases whose planted outliers the network can resolve (one or two outliers, f = 5)."""

HB = {0, 8}
"""The 1 mm misclosure sits on observations 1 and 9 (0-based 0, 8) of the no-outlier case."""

DOCUMENTED_FALSE_ALARMS: dict[str, set[int]] = {
    "ls": {8}, "huber": set(), "hampel": {8}, "mallows": set(), "mallows-mcd": set(),
    "s": HB, "mm": HB, "lms": HB, "lts": HB, "forward-search": HB, "ransac": {*HB, 4, 7},
    # rank (Jaeckel, no scale beyond the residual ranks): 2 and 4 on the swapped pair's
    # neighbours, 3 with three outliers (docs/robust.md)
    "rank": {1, 2, 3},
}
"""Observations (0-based) that each method may flag beyond the planted ones, with the reason in
the module docstring: the exact-fit 1 mm residual for the high-breakdown methods."""


def _fit(case: str, method: str, **options):
    A, cases = levelling_network()
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConvergenceWarning)  # no method may stop unconverged
        return fit(A, cases[case], method, **options)


def test_every_method_has_documented_false_alarms():
    assert set(DOCUMENTED_FALSE_ALARMS) == set(METHODS)


@pytest.mark.parametrize("case", list(LEVELLING_PLANTED))
@pytest.mark.parametrize("method", METHODS)
def test_converges_and_flags_only_planted_or_documented(case, method):
    r = _fit(case, method)
    assert r.converged
    extra = set(r.outlier_indices.tolist()) - set(LEVELLING_PLANTED[case])
    assert extra <= DOCUMENTED_FALSE_ALARMS[method]


MALLOWS_MISS = pytest.mark.xfail(
    strict=True,
    reason="Mallows with the spec's k = 2 misses the single outlier: at the LS start u_0 = 2.03, "
    "barely above k; the larger leverage weight of obs 0 (sqrt(0.6) vs sqrt(0.533)) pulls the "
    "fit to a fixed point with u_0 = 1.95 < k (variant='thesis', k = 1.8 as the thesis's "
    "script, flags it)",
)


@pytest.mark.parametrize(
    ("case", "method"),
    [
        pytest.param(c, m, marks=MALLOWS_MISS) if (m, c) == ("mallows", "one_outlier") else (c, m)
        for c in RESOLVABLE
        for m in ROBUST
    ],
)
def test_planted_outliers_are_found(case, method):
    assert set(LEVELLING_PLANTED[case]) <= set(_fit(case, method).outlier_indices.tolist())


@pytest.mark.parametrize("case", ("two_outliers", "leverage"))
def test_mallows_finds_two_outliers_and_the_swap(case):
    assert _fit(case, "mallows").outlier_indices.tolist() == list(LEVELLING_PLANTED[case])


def test_three_outliers_exceed_the_network():
    # the documented limit: with f = 5 no method finds observation 8 (0-based 7)
    for method in METHODS:
        assert 7 not in _fit("three_outliers", method).outlier_indices


@pytest.mark.parametrize("method", ["huber", "hampel", "mallows-mcd", "lts", "s", "ls"])
def test_flags_do_not_depend_on_the_order_of_the_observations(method):
    A, cases = levelling_network()
    perm = np.array([8, 3, 0, 6, 1, 7, 4, 2, 5])
    for case, y in cases.items():
        base = set(_fit(case, method).outlier_indices.tolist())
        with warnings.catch_warnings():
            warnings.simplefilter("error", ConvergenceWarning)
            permuted = fit(A[perm], y[perm], method)
        assert {int(perm[i]) for i in permuted.outlier_indices} == base, case


@pytest.mark.parametrize("sigma", [1.0, 0.01, 0.001, 100.0])
def test_data_snooping_does_not_reject_rounding_noise(sigma):
    # after 1 and 9 (0-based 0, 8) are removed the other seven fit to 1e-16: an exact fit, whose
    # residuals are rounding noise and are never tested (was [0,8] + one of 2, 3, 6 by sigma)
    A, cases = levelling_network()
    r = fit(A, cases["one_outlier"], "ls", weights=np.full(9, sigma**-2))
    assert r.outlier_indices.tolist() == [0, 8]
    ls = least_squares(A[[1, 2, 3, 4, 5, 6, 7]], cases["one_outlier"][[1, 2, 3, 4, 5, 6, 7]],
                       sigma=np.full(7, sigma))
    assert ls.sigma0 == 0.0 and np.all(ls.w == 0.0)


def test_mallows_mcd_leverage_from_tied_mcd_optima():
    # the 0/+-1 rows give several h-subsets (h = 7 of 9) with the same smallest determinant;
    # their mixture leaves every robust distance below sqrt(chi2_{4, 0.975}) = 3.34: l_i = 1
    A, _ = levelling_network()
    est = mcd(A)
    assert est.n_optima >= 3
    assert np.all(est.distances < np.sqrt(11.1433))
    r = _fit("two_outliers", "mallows-mcd")
    np.testing.assert_array_equal(r.details.robust_distances < r.details.distance_cutoff, True)
    A, cases = levelling_network()
    for y in cases.values():
        np.testing.assert_allclose(mallows_mcd(A, y).params, huber(A, y).params, rtol=0, atol=1e-12)


@pytest.mark.parametrize("case", list(LEVELLING_PLANTED))
def test_huber_solution_is_a_fixed_point_of_its_scale(case):
    # the converged estimate satisfies its definition: S = MAD(e) and omega-weighted normal
    # equations sum l_i psi(u_i) a_i = 0 at that S (to the tolerance 1e-8 relative)
    A, cases = levelling_network()
    r = huber(A, cases[case])
    assert r.converged
    if r.scale == 0.0:
        pytest.skip("exact fit")
    assert mad(r.residuals) == pytest.approx(r.scale, rel=1e-7)
    u = r.residuals / r.scale
    psi = np.clip(u, -HUBER_K, HUBER_K)
    np.testing.assert_allclose(A.T @ psi, 0.0, atol=1e-6 * np.abs(A).sum())


def test_mallows_one_outlier_diagnosis():
    A, cases = levelling_network()
    y = cases["one_outlier"]
    ls = least_squares(A, y)
    assert ls.residuals[0] / mad(ls.residuals) == pytest.approx(2.03, abs=0.01)
    r = mallows(A, y)
    assert r.converged and r.details.u[0] == pytest.approx(1.95, abs=0.01)
    # the thesis's own script runs Mallows with k = 1.8 and the redundancy numbers recomputed
    # from the current weights at every step (variant="thesis"): observation 1 alone
    assert mallows(A, y, tuning=1.8).outlier_indices.tolist() == [0]
    assert mallows(A, y, variant="thesis").outlier_indices.tolist() == [0]
    assert 0 in mallows(A, y, tuning=1.5).outlier_indices


def test_mallows_thesis_variant_on_every_case():
    A, cases = levelling_network()
    got = {n: mallows(A, y, variant="thesis").outlier_indices.tolist() for n, y in cases.items()}
    assert got == {"no_outlier": [], "one_outlier": [0], "two_outliers": [0, 5],
                   "three_outliers": [0, 5], "leverage": [2, 5]}
