"""Forward Search against FSDA's documented results, its envelope formula and a naive search.

FSDA (FSR with its defaults: LMS start, envelopes of the minimum deletion residual, two-stage
signal rules): wool (untransformed) -> outliers 10 11 13 19 20 21 22 23 25 with a signal at
m = 17 (r_min(17, 27) above the 99.999 % envelope); stars -> 11 20 30 34 (1-based).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from tmmkit.errors import InputError, SingularMatrixError
from tmmkit.robust import fit
from tmmkit.robust.forward_search import forward_search, plot_monitoring
from tmmkit.robust.fs_envelopes import QUANTILES, mdr_envelopes, mdr_levels


def load_fsda(shared_data, name):
    d = np.loadtxt(shared_data / "fsda" / f"{name}.txt")
    return np.column_stack([np.ones(len(d)), d[:, :-1]]), d[:, -1]


def test_wool_fsda(shared_data):
    A, y = load_fsda(shared_data, "wool")
    r = fit(A, y, "forward-search")
    assert list(r.outlier_indices + 1) == [10, 11, 13, 19, 20, 21, 22, 23, 25]
    assert r.details.signal_m == 17
    assert r.details.stop_m == 18
    mon = r.details.monitoring
    k17 = np.flatnonzero(mon[:, 0] == 17)[0]
    assert mon[k17, 1] > r.details.envelopes[0.99999][k17]


def test_stars_fsda(shared_data):
    A, y = load_fsda(shared_data, "stars")
    r = forward_search(A, y)
    assert list(r.outlier_indices + 1) == [11, 20, 30, 34]
    # params = LS on the 43 clean units
    keep = ~r.outliers
    ls = np.linalg.lstsq(A[keep], y[keep], rcond=None)[0]
    assert np.allclose(r.params, ls, rtol=1e-10)


def test_envelopes_match_fsda_f_formula():
    # FSDA's FSRenvmdr written with the F quantile, against our beta-quantile form
    N, p, init = 150, 4, 13
    probs = np.array(QUANTILES)
    m = np.arange(init, N, dtype=float)[:, None]
    f = stats.f.ppf(1 - probs, 2 * (N - m), 2 * (m + 1))
    q = (m + 1) / (m + 1 + (N - m) * f)
    t = np.abs(stats.t.ppf(0.5 * (1 + q), m - p))
    a = stats.norm.ppf(0.5 * (1 + m / N))
    corr = 1 - 2 * (N / m) * a * stats.norm.pdf(a)
    ref = t / np.sqrt(corr)
    env = mdr_envelopes(N, p, init, probs)
    assert np.allclose(env, ref, rtol=1e-10)
    lv = mdr_levels(env[:, 2], N, p, m[:, 0])
    assert np.allclose(lv, probs[2], atol=1e-10)


def test_envelopes_monte_carlo():
    # median of r_min(m, N) over null searches vs the 50 % envelope
    N, _p, sims = 60, 2, 120
    rng = np.random.default_rng(4)
    x = rng.normal(size=N)
    A = np.column_stack([np.ones(N), x])
    curves = np.array([
        forward_search(A, rng.normal(size=N), seed=s).details.monitoring[:, 1]
        for s in range(sims)
    ])
    r = forward_search(A, rng.normal(size=N))
    env50 = r.details.envelopes[0.5]
    mgrid = r.details.monitoring[:, 0]
    sel = (mgrid >= 20) & (mgrid <= N - 3)
    med = np.median(curves, axis=0)
    assert np.allclose(med[sel], env50[sel], rtol=0.12)


def test_incremental_updates_equal_naive_refits():
    rng = np.random.default_rng(8)
    N = 120
    A = np.column_stack([np.ones(N), rng.normal(size=(N, 3))])
    y = A @ [1.0, -2.0, 0.5, 1.5] + rng.normal(size=N)
    y[:15] += 6
    r = forward_search(A, y, refactor_every=10_000)
    traj = r.details.coef_trajectory
    mon = dict(map(tuple, r.details.monitoring))
    for row in range(len(traj) - 1):
        k, b = int(traj[row, 0]), traj[row, 1:]
        e2 = (y - A @ b) ** 2
        nxt = np.argsort(e2, kind="stable")[: k + 1]
        b_naive = np.linalg.lstsq(A[nxt], y[nxt], rcond=None)[0]
        assert np.allclose(traj[row + 1, 1:], b_naive, rtol=1e-8, atol=1e-10)
        if k + 1 < N:
            s2 = np.sum((y[nxt] - A[nxt] @ b_naive) ** 2) / (k + 1 - 4)
            out = np.setdiff1d(np.arange(N), nxt)
            P = np.linalg.inv(A[nxt].T @ A[nxt])
            h = np.einsum("ij,jk,ik->i", A[out], P, A[out])
            d = np.abs(y[out] - A[out] @ b_naive) / np.sqrt(s2 * (1 + h))
            assert mon[k + 1] == pytest.approx(d.min(), rel=1e-8)
    assert r.outliers[:15].sum() >= 13 and r.outliers[15:].sum() <= 3


def test_t_rule_and_outputs(shared_data, tmp_path):
    A, y = load_fsda(shared_data, "stars")
    r = forward_search(A, y, rule="t", t_prob=0.999)
    k = r.details.stop_m
    mon = r.details.monitoring
    thr = stats.t.ppf(0.999, mon[:, 0] - 2 - 1)
    first = int(mon[np.flatnonzero(mon[:, 1] > thr)[0], 0])
    assert k == first
    assert r.outliers.sum() == A.shape[0] - k
    assert sorted(r.details.entry_order) == list(range(A.shape[0]))
    assert r.details.scale_trajectory.shape[1] == 2
    path = plot_monitoring(forward_search(A, y), tmp_path / "mon.png")
    assert path.stat().st_size > 1000


def test_lts_start_and_bad_input(shared_data):
    A, y = load_fsda(shared_data, "stars")
    r = forward_search(A, y, start="lts", m0=3)
    assert list(r.outlier_indices + 1) == [11, 20, 30, 34]
    with pytest.raises(InputError):
        forward_search(A[:4], y[:4])
    with pytest.raises(InputError):
        forward_search(A, y, rule="nope")
    B = np.column_stack([A, 2 * A[:, 1]])
    with pytest.raises(SingularMatrixError):
        forward_search(B, y)


def test_medium_n_outliers():
    # timing is measured in benchmarks/bench_forward_search.py, not here
    rng = np.random.default_rng(1)
    N = 2000
    A = np.column_stack([np.ones(N), rng.normal(size=(N, 4))])
    y = A @ [1.0, 2.0, -1.0, 0.5, 3.0] + rng.normal(size=N)
    y[:100] += 8
    r = forward_search(A, y)
    assert r.outliers[:100].all()
    assert r.outliers[100:].mean() < 0.01


@pytest.mark.parametrize("seed,n,frac,shift", [(0, 3000, 0.05, 8.0), (1, 1500, 0.2, 5.0)])
def test_fast_resuperimposition_equals_literal(seed, n, frac, shift):
    from tmmkit.robust.fs_envelopes import fsr_signal

    rng = np.random.default_rng(seed)
    A = np.column_stack([np.ones(n), rng.normal(size=(n, 3))])
    y = A @ [1.0, 2.0, -1.0, 0.5] + rng.normal(size=n)
    y[: int(frac * n)] += shift
    r = forward_search(A, y)
    mon, init = r.details.monitoring[:, 1], r.details.init
    slow = fsr_signal(mon, n, 4, init, fast=False)
    fast = fsr_signal(mon, n, 4, init, fast=True)
    assert slow.signal_m >= 0.6 * n + 1  # the fast path is in use
    assert (slow.signal_m, slow.stop_m, slow.reason) == (fast.signal_m, fast.stop_m, fast.reason)


def _direct_search(A, y, start_subset, init):
    """The Forward Search recomputed from scratch at every step (LS on the subset, every
    residual and leverage, the k + 1 smallest squared residuals, ties to the lowest index):
    the reference of the compiled, incremental search."""
    m, n = A.shape
    S = np.sort(start_subset)
    subsets, rmin = {}, {}
    for k in range(S.size, m + 1):
        subsets[k] = S
        b = np.linalg.lstsq(A[S], y[S], rcond=None)[0]
        e2 = (y - A @ b) ** 2
        if init <= k < m:
            out = np.setdiff1d(np.arange(m), S)
            P = np.linalg.inv(A[S].T @ A[S])
            h = np.einsum("ij,jk,ik->i", A[out], P, A[out])
            rmin[k] = np.sqrt(np.min(e2[out] / (1 + h)) / (e2[S].sum() / (k - n)))
        if k < m:
            S = np.sort(np.argsort(e2, kind="stable")[: k + 1])
    return subsets, rmin


def _planted(seed, m, p, frac, shift, leverage):
    rng = np.random.default_rng(seed)
    A = np.column_stack([np.ones(m), rng.normal(size=(m, p - 1))])
    y = A @ rng.normal(size=p) + rng.normal(size=m)
    bad = int(frac * m)
    y[:bad] += shift
    if leverage:  # a second, bad-leverage cluster: masking and interchanges
        A[bad : 2 * bad, 1:] += 4.0
        y[bad : 2 * bad] -= 2.0 * shift
    return A, y


@pytest.mark.parametrize(
    "seed,m,p,frac,shift,leverage",
    [(0, 150, 3, 0.1, 6.0, False), (1, 400, 5, 0.15, 4.0, True), (2, 300, 2, 0.3, 3.0, True),
     (3, 2000, 5, 0.05, 8.0, False)],
)
def test_compiled_search_equals_direct_recomputation(seed, m, p, frac, shift, leverage):
    # the candidate lists and rank-one updates must reproduce the plain search exactly: the same
    # subset at every step and the minimum deletion residuals to 1e-8
    A, y = _planted(seed, m, p, frac, shift, leverage)
    r = forward_search(A, y, subset_steps=range(m + 1))
    init = r.details.init
    subsets, rmin = _direct_search(A, y, r.details.start_subset, init)
    fast = r.details.subsets
    assert sorted(fast) == sorted(subsets)
    for k, S in subsets.items():
        assert np.array_equal(fast[k], S), k
    mon = r.details.monitoring
    ref = np.array([rmin[int(k)] for k in mon[:, 0]])
    assert np.allclose(mon[:, 1], ref, rtol=1e-8, atol=0)
    # the interchange path is exercised where there is masking
    swaps = sum(not np.isin(subsets[k], subsets[k + 1]).all() for k in range(min(subsets), m))
    assert swaps > 0 if leverage else swaps >= 0
