"""The levelling network of the thesis's appendix 2 (A 9 x 4, f = 5, no intercept), every method.

A record of which observations (0-based) each method flags with its default settings, in each of
the five cases, and the acceptance check that in the one-outlier case every robust method flags
observation 1 (0-based 0).

Why the table looks as it does: the observations are given to 1 mm, and in most cases 5 or more
of the 9 are fitted exactly by some heights. High-breakdown methods (S, MM, LMS, LTS, Forward
Search, RANSAC) then find a near-exact fit whose scale collapses, and 1 mm residuals are flagged
too (observation 8, and 4/7 for RANSAC). The three-outlier case (1, 6, 8) exceeds what 9
observations with f = 5 can resolve: no method finds observation 8 (0-based 7).
"""

from __future__ import annotations

import warnings

import pytest

from tmmkit.adjustment.gauss_markov import least_squares
from tmmkit.data import levelling_network
from tmmkit.robust import METHODS, fit
from tmmkit.robust.irls import ConvergenceWarning
from tmmkit.robust.mestimators import mallows
from tmmkit.robust.scale import mad

FLAGS = {
    "no_outlier": {
        "ls": [], "huber": [], "hampel": [], "mallows": [], "mallows-mcd": [], "s": [0, 8],
        "mm": [0, 8], "rank": [], "lms": [0, 8], "lts": [0, 8], "forward-search": [0, 8],
        "ransac": [0, 4, 7, 8],
    },
    "one_outlier": {
        "ls": [0, 8], "huber": [0], "hampel": [0, 8], "mallows": [], "mallows-mcd": [0],
        "s": [0, 8], "mm": [0, 8], "rank": [0], "lms": [0, 8], "lts": [0, 8],
        "forward-search": [0, 8], "ransac": [0, 4, 7, 8],
    },
    "two_outliers": {
        "ls": [], "huber": [0, 5], "hampel": [0, 5], "mallows": [0, 5],
        "mallows-mcd": [0, 3, 5, 8], "s": [0, 5], "mm": [0, 5], "rank": [0, 5], "lms": [0, 5],
        "lts": [0, 5], "forward-search": [0, 5, 8], "ransac": [0, 5],
    },
    "three_outliers": {
        "ls": [], "huber": [0, 5], "hampel": [0, 5], "mallows": [0, 5], "mallows-mcd": [0],
        "s": [], "mm": [], "rank": [0, 2, 5], "lms": [], "lts": [0], "forward-search": [],
        "ransac": [],
    },
    "leverage": {
        "ls": [], "huber": [2, 5], "hampel": [2, 5], "mallows": [2, 5], "mallows-mcd": [2, 5],
        "s": [2, 5], "mm": [2, 5], "rank": [1, 2, 3, 5], "lms": [2, 5], "lts": [2, 5],
        "forward-search": [2, 5], "ransac": [2, 5],
    },
}

ROBUST = [m for m in METHODS if m != "ls"]


def _fit(case, method):
    A, cases = levelling_network()
    with warnings.catch_warnings():
        # Mallows-MCD ends in a 2-cycle of the MAD (relative change ~5e-4) in some cases
        warnings.simplefilter("ignore", ConvergenceWarning)
        return fit(A, cases[case], method)


def test_the_record_covers_every_method():
    assert all(set(v) == set(METHODS) for v in FLAGS.values())


@pytest.mark.parametrize("case", list(FLAGS))
@pytest.mark.parametrize("method", METHODS)
def test_flags_recorded(case, method):
    assert _fit(case, method).outlier_indices.tolist() == FLAGS[case][method]


@pytest.mark.parametrize(
    "method",
    [
        pytest.param(m, marks=pytest.mark.xfail(
            strict=True,
            reason="Mallows with the spec's k = 2: at the LS start u_0 = 2.03, barely above k; "
            "the larger leverage weight of obs 0 (sqrt(0.6) vs sqrt(0.533)) pulls the fit to a "
            "fixed point with u_0 = 1.95 < k (variant='thesis', k = 1.8 as the thesis's script, flags it)",
        )) if m == "mallows" else m
        for m in ROBUST
    ],
)
def test_one_outlier_is_found_by_every_robust_method(method):
    assert 0 in _fit("one_outlier", method).outlier_indices


def test_mallows_one_outlier_diagnosis():
    A, cases = levelling_network()
    y = cases["one_outlier"]
    ls = least_squares(A, y)
    assert ls.residuals[0] / mad(ls.residuals) == pytest.approx(2.03, abs=0.01)
    r = mallows(A, y)
    assert r.converged and r.extras["u"][0] == pytest.approx(1.95, abs=0.01)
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
