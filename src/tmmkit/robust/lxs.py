"""Hard trimming: Least Median (LMS) and Least Trimmed Squares (LTS) (thesis 2.1.3, eq 11-14).

Model y = A x + e, A (m x n) with the intercept column already in it, residuals e = y - A x in the
units of y.

- h, the number of observations kept: [m/2] + 1 <= h <= [(3m + n + 1)/4] (eq 11, with integer
  parts as Rousseeuw & Leroy 1987), default [(m + n + 1)/2]. ``h`` may be an integer or a fraction
  alpha in (0, 1) read as robustbase::ltsReg's alpha: h = [2 n2 - m + 2 alpha (m - n2)] with
  n2 = [(m + n + 1)/2] (alpha = 0.5 gives n2).
- LMS (Rousseeuw 1984) minimises the h-th smallest squared residual over elemental fits
  (all C(m, n) of them when there are at most ``exhaustive_limit``, else ``n_subsets`` = 3000
  random ones), with the intercept adjustment of Rousseeuw & Leroy (1987, p. 201; MASS::lqs's
  ``adjust``): for each elemental slope vector the intercept is the LMS of location of
  y - A_slopes b (the midpoint of the shortest window holding h values). ``chebyshev=True``
  then improves the result locally (:func:`lms_exchange`): the LMS fit is the Chebyshev fit of
  p + 1 observations on the edges of its h-subset (Stromberg 1993), so the ``n_improve`` = 5 best
  elemental fits have their p + 1 edge observations exchanged one at a time with the 40 ranked
  next to the h-th while that lowers the criterion (at most 100 rounds each, (p + 1) 40 exact
  minimax fits per round), then 4 rounds of 250 elemental subsets drawn among the h units of the
  best fit so far, the best 2 of each exchanged likewise. Subset budget, all counted: the
  elemental fits (enumerated, or 3000 random) + 1000 drawn among the inliers + at most
  (5 + 8) x 100 x 40 (p + 1) Chebyshev (p+1)-subsets (a few hundred to a few thousand used in
  practice). Every step only accepts a lower criterion, so the result is never worse than the
  best elemental fit. MASS::lqs (5000 random subsets or exhaustive, with ``adjust``) is matched
  or beaten on the nine reference sets (``tests/robust/test_lxs.py``; the settings were chosen
  on hbk and NOxEmissions, seeds 0-5, the two sets where lqs is not exhaustive).
- LTS minimises the sum of the h smallest squared residuals by FAST-LTS (Rousseeuw & Van Driessen
  2006): elemental starts, two concentration steps (C-steps: LS on the h units with the smallest
  squared residuals, which never increases the objective) on each, the best ``n_best`` iterated
  to convergence. Above ``nested_threshold`` (600) observations the starts are drawn and
  concentrated in up to 5 disjoint groups of 300, pooled in the merged set of up to 1500, and
  only the best ``n_best`` are concentrated on the full data. The nested stage is repeated on
  ``n_partitions`` independent random partitions (default 3 up to m = 20000, where it is cheap
  next to the final stage, else 1) and all their finalists are concentrated to convergence: one
  partition is a lottery on data like NOxEmissions (objectives 138.707-138.731 over seeds), three
  reach 138.7073 for most seeds. Between the merged set and the full data the finalists are
  concentrated to convergence on nested random samples 10, 100, ... times the merged set's size
  while the data are at least 4 times larger (:func:`_sample_ladder`; m = 1e5: one sample of
  15000, m = 1e6: 15000 and 150000), the best ``n_best`` distinct ones passed on: they reach the
  full data near their optimum. The normal equations of many C-steps are formed at once as W Q
  with Q the rows [a_i a_i', a_i y_i]; from 5000 observations on each fit's normal equations are
  updated by the rows entering and leaving its h-subset. n = 1e5, p = 5 takes 0.4-1.0 s,
  n = 1e6 3.4-9.3 s on the shared 2-core machine (benchmarks/bench_lts.py, docs/robust.md).
- Reweighting (eq 12-14, errata): S0 = 1.4826 (1 + 5/(m - n)) sqrt(med e^2) of the raw fit; weight
  0 (exactly) when |e/S| >= ``cutoff`` (2.5, Draper & Smith; the thesis's 2015 paper used 2.2),
  else 1; S = sqrt(sum p e^2 / (sum p - n)), iterated until the weights (hence S) stop changing;
  ``params`` is then the LS fit on the units of weight 1 and ``outliers`` the units of weight 0.

``details`` (:class:`~tmmkit.robust.details.LXSDetails`): ``h``, ``objective`` (LTS: sum of the h
smallest squared raw residuals; LMS: the h-th smallest squared raw residual), ``raw_params``,
``raw_scale`` (LMS: S0; LTS: robustbase's raw scale without its small-sample factor,
sqrt(objective / h / c) with the normal consistency factor c = 1 - 2 (m/h) q phi(q),
q = Phi^-1((h + m) / (2 m))), ``reweight_scale`` (S), ``n_subsets``, ``exhaustive`` (bool),
``cutoff``, ``best_subset`` (LMS).

``cov_params``: least squares on the inliers, s^2 (A_in' A_in)^-1 with s = ``scale``
(:func:`tmmkit.robust.inference.inlier_covariance`, as robustbase's summary.lts; t intervals).

A priori weights w are applied by whitening (rows of A and y times sqrt(w)); residuals are
reported in the units of y. Rows of weight 0 are excluded before the search
(:func:`tmmkit.robust.weights.excludes_zero_weights`): h counts the rows kept.
"""

from __future__ import annotations

import math

import numpy as np

from tmmkit.adjustment.gauss_markov import check_design, wls
from tmmkit.errors import InputError, SingularMatrixError
from tmmkit.robust.details import LXSDetails
from tmmkit.robust.inference import inlier_covariance
from tmmkit.robust.result import RobustResult
from tmmkit.robust.scale import lms_scale
from tmmkit.robust.subsets import (
    EXHAUSTIVE_LIMIT,
    GROUP_SIZE,
    MAX_GROUPS,
    NESTED_MIN_ROWS,
    SUBSET_RCOND,
    candidate_fits,
    check_rank,
    random_subsets,
    solve_subsets,
)
from tmmkit.robust.weights import check_weights, excludes_zero_weights

LMS_IMPROVE = 5
"""LMS: the elemental fits of the lowest criteria improved by basis exchanges (lms_exchange)."""

LMS_ROUNDS = 4
"""LMS: rounds of elemental subsets drawn among the h units of the best fit so far."""

LMS_ROUND_SUBSETS = 250
"""LMS: elemental subsets per such round."""

LMS_ROUND_EXCHANGED = 2
"""LMS: fits of each round improved by basis exchanges."""

EXCHANGE_NEAR = 40
"""LMS exchanges: candidates to enter the basis, the observations ranked next to the h-th."""

EXCHANGE_ROUNDS = 100
"""LMS exchanges: at most this many rounds per fit."""

CHUNK_ELEMENTS = 2_000_000
"""Residual matrices of (candidates x observations) are processed in chunks of this many cells."""

Q_CELLS = 50_000_000
"""The C-steps' table Q of [a_i a_i', a_i y_i] rows is built when it has at most this many cells."""

LADDER_FACTOR = 10
"""Growth factor of the nested samples between FAST-LTS's merged set and the full data."""

LADDER_MIN_RATIO = 4
"""A nested sample is used when the data have at least this many times its size."""

INCREMENTAL_MIN_ROWS = 5_000
"""From this many observations on, C-steps update the normal equations by the rows that change."""


def h_bounds(m: int, n: int) -> tuple[int, int]:
    """Bounds of eq 11 with integer parts: ([m/2] + 1, [(3m + n + 1)/4])."""
    return m // 2 + 1, (3 * m + n + 1) // 4


def resolve_h(h: int | float | None, m: int, n: int, *, check: bool = True) -> int:
    """The integer h from an integer, an ltsReg-style fraction alpha in (0, 1), or None (default).

    Raises :class:`InputError` naming h and the bounds of eq 11 when h is outside them (unless
    ``check`` is False, e.g. to reproduce MASS::lqs's LMS quantile [(m + 1)/2]).
    """
    n2 = (m + n + 1) // 2
    if h is None:
        hh = n2
    elif isinstance(h, float) and not float(h).is_integer():
        if not 0.0 < h < 1.0:
            raise InputError(f"h = {h}: a fraction alpha must lie in (0, 1)")
        hh = math.floor(2 * n2 - m + 2 * h * (m - n2))
    else:
        hh = int(h)
    lo, hi = h_bounds(m, n)
    if check and not lo <= hh <= hi:
        raise InputError(
            f"h = {hh} is outside the bounds of eq 11 for m = {m}, n = {n}: {lo} <= h <= {hi}"
        )
    if not n <= hh <= m:
        raise InputError(f"h = {hh} must lie between n = {n} and m = {m}")
    return hh


def _chunks(k: int, m: int):
    step = max(1, CHUNK_ELEMENTS // max(m, 1))
    for s in range(0, k, step):
        yield slice(s, min(k, s + step))


CRITERIA = ("lms", "lts")


def trimmed_criterion(r2: np.ndarray, h: int, kind: str) -> np.ndarray:
    """The LMS / LTS criterion of squared residuals r2 along the last axis (eq 13-14):
    ``"lms"`` the h-th smallest, ``"lts"`` the sum of the h smallest. Any model's residuals
    (e.g. a nonlinear one's: :mod:`tmmkit.photo.cleaning`)."""
    if kind not in CRITERIA:
        raise InputError(f"criterion must be one of {', '.join(CRITERIA)}, got {kind!r}")
    part = np.partition(r2, h - 1, axis=-1)
    if kind == "lms":
        return part[..., h - 1]
    return part[..., :h].sum(axis=-1)


def lts_objective(A: np.ndarray, y: np.ndarray, coef: np.ndarray, h: int) -> np.ndarray:
    """Sum of the h smallest squared residuals of each fit in ``coef`` (k, n) -> (k,)."""
    out = np.empty(coef.shape[0])
    for sl in _chunks(coef.shape[0], y.size):
        out[sl] = trimmed_criterion((y[None, :] - coef[sl] @ A.T) ** 2, h, "lts")
    return out


def _solve_stacked(N: np.ndarray, rhs: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Solve stacked normal equations; systems that are singular keep their ``fallback`` rows."""
    d = np.sqrt(np.einsum("kii->ki", N))
    d = np.where(d > 0, d, 1.0)
    Ns = N / (d[:, :, None] * d[:, None, :])
    ev = np.linalg.eigvalsh(Ns)  # ascending; N is symmetric positive semi-definite
    ok = ev[:, 0] > 1e-12 * ev[:, -1]
    out = fallback.copy()
    if ok.any():
        out[ok] = np.linalg.solve(Ns[ok], (rhs[ok] / d[ok])[..., None])[..., 0] / d[ok]
    return out


def _normal_equations(A, y, Q, masks):
    """A' W A and A' W y of each 0/1 row selection in ``masks`` (k, m) bool."""
    n = A.shape[1]
    if Q is not None:
        WQ = masks.astype(float) @ Q
        return WQ[:, : n * n].reshape(-1, n, n), WQ[:, n * n :]
    N = np.empty((masks.shape[0], n, n))
    rhs = np.empty((masks.shape[0], n))
    for i, mk in enumerate(masks):
        As = A[mk]
        N[i], rhs[i] = As.T @ As, As.T @ y[mk]
    return N, rhs


def _smallest_h(r2: np.ndarray, h: int) -> tuple[np.ndarray, np.ndarray]:
    """Boolean masks (k, m) of the h smallest entries of each row of r2 (ties cut at h) and
    their sums (k,), the LTS objectives."""
    part = np.partition(r2, h - 1, axis=1)
    mask = r2 <= part[:, h - 1 : h]
    for i in np.flatnonzero(np.count_nonzero(mask, axis=1) != h):  # ties at the threshold
        mask[i] = False
        mask[i, np.argpartition(r2[i], h - 1)[:h]] = True
    return mask, part[:, :h].sum(axis=1)


def c_steps(
    A: np.ndarray,
    y: np.ndarray,
    coef: np.ndarray,
    h: int,
    n_steps: int | None,
    *,
    tol: float = 1e-12,
    max_steps: int = 500,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Concentration steps of FAST-LTS on every fit of ``coef`` (k, n).

    Each step refits LS on the h units with the smallest squared residuals (which never
    increases the objective); ``n_steps=None`` iterates each fit until its objective decreases
    by no more than ``tol`` relatively (at most ``max_steps``). The normal equations of many fits
    are formed at once as W Q with the 0/1 selection matrix W and Q the rows
    [a_i a_i', a_i y_i] (batched BLAS, no gathers); above :data:`INCREMENTAL_MIN_ROWS`
    observations a fit's normal equations are updated by the rows that enter and leave its
    subset (few, once the fit is near its optimum: tens of the 1e5 rows), so a step costs the
    residuals and one selection. Returns (coefficients, objectives of those coefficients, steps
    taken).
    """
    coef = np.array(coef, dtype=float, copy=True)
    k = coef.shape[0]
    obj = np.full(k, np.inf)
    active = np.ones(k, dtype=bool)
    limit = max_steps if n_steps is None else n_steps
    steps = 0
    At = np.ascontiguousarray(A.T)
    m, n = A.shape
    incremental = m >= INCREMENTAL_MIN_ROWS
    Q = None
    if not incremental and m * n * (n + 1) <= Q_CELLS:
        Q = np.hstack([(A[:, :, None] * A[:, None, :]).reshape(m, n * n), A * y[:, None]])
    masks = np.zeros((k, m), dtype=bool) if incremental else None
    N_all, rhs_all = np.empty((k, n, n)), np.empty((k, n))
    have = np.zeros(k, dtype=bool)
    twin = np.arange(k)
    while active.any():
        act = np.flatnonzero(active)
        if n_steps is None and act.size > 1:
            # fits that reached the same subset are identical from here on: follow one of them
            _, first, inv = np.unique(coef[act], axis=0, return_index=True, return_inverse=True)
            twin[act] = act[first[inv.ravel()]]
            dup = np.setdiff1d(np.arange(act.size), first)
            active[act[dup]] = False
            act = np.sort(act[first])
        for sl in _chunks(act.size, y.size * (A.shape[1] + 2)):
            rows = act[sl]
            r2 = coef[rows] @ At
            np.subtract(y[None, :], r2, out=r2)
            np.square(r2, out=r2)
            sel, cur = _smallest_h(r2, h)
            if n_steps is None:
                done = ~(cur < obj[rows] * (1.0 - tol))
            else:
                done = np.zeros(rows.size, dtype=bool)
            obj[rows] = np.minimum(obj[rows], cur)
            if steps >= limit:
                done[:] = True
            active[rows[done]] = False
            todo = ~done
            if not todo.any():
                continue
            rt, st = rows[todo], sel[todo]
            if incremental:
                full = ~have[rt]
                for j in np.flatnonzero(have[rt]):
                    i = rt[j]
                    ch = np.flatnonzero(np.not_equal(st[j], masks[i]))
                    if ch.size > m // 8:
                        full[j] = True
                        continue
                    Ac = A[ch]
                    sg = np.where(st[j, ch], 1.0, -1.0)[:, None]
                    N_all[i] += (Ac * sg).T @ Ac
                    rhs_all[i] += (Ac * sg).T @ y[ch]
                masks[rt] = st
            else:
                full = np.ones(rt.size, dtype=bool)
            if full.any():
                N_all[rt[full]], rhs_all[rt[full]] = _normal_equations(A, y, Q, st[full])
            have[rt] = incremental
            coef[rt] = _solve_stacked(N_all[rt], rhs_all[rt], coef[rt])
        steps += 1
    while np.any(twin[twin] != twin):
        twin = twin[twin]
    return coef[twin], obj[twin], steps - 1


def _best(coef: np.ndarray, obj: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    order = np.argsort(obj, kind="stable")[:k]
    return coef[order], obj[order]


def _nested_candidates(
    A: np.ndarray,
    y: np.ndarray,
    h: int,
    rng: np.random.Generator,
    n_starts: int,
    n_csteps: int,
    n_best: int,
) -> tuple[np.ndarray, int]:
    """FAST-LTS's nested stage: starts concentrated in up to MAX_GROUPS disjoint groups of
    GROUP_SIZE, pooled and concentrated in their merged set; returns the best ``n_best`` fits
    and the starts used."""
    m, n = A.shape
    n_groups = max(1, min(MAX_GROUPS, m // GROUP_SIZE))
    g_size = min(GROUP_SIZE, m // n_groups)
    perm = rng.permutation(m)[: n_groups * g_size]
    per_group = max(1, n_starts // n_groups)
    pooled, n_cand = [], 0
    for g in perm.reshape(n_groups, g_size):
        Ag, yg = A[g], y[g]
        hg = max(n, math.ceil(h * g_size / m))
        try:
            cg, _, _ = candidate_fits(Ag, yg, per_group, rng, exhaustive_limit=0)
        except SingularMatrixError:
            continue
        n_cand += cg.shape[0]
        cg, og, _ = c_steps(Ag, yg, cg, hg, n_csteps)
        pooled.append(_best(cg, og, n_best)[0])
    if not pooled:
        raise SingularMatrixError("every elemental subset drawn is singular (rank-deficient?)")
    Am, ym = A[perm], y[perm]
    hm = max(n, math.ceil(h * perm.size / m))
    coef, obj, _ = c_steps(Am, ym, np.vstack(pooled), hm, n_csteps)
    return _best(coef, obj, n_best)[0], n_cand


def _distinct_best(coef: np.ndarray, obj: np.ndarray, k: int) -> np.ndarray:
    """The best ``k`` distinct fits (identical rows: the same subset, kept once)."""
    coef, obj = _best(coef, obj, coef.shape[0])
    _, first = np.unique(coef, axis=0, return_index=True)
    return coef[np.sort(first)[:k]]


def _sample_ladder(
    A: np.ndarray,
    y: np.ndarray,
    h: int,
    rng: np.random.Generator,
    coef: np.ndarray,
    n_best: int,
) -> np.ndarray:
    """Finalists of the merged set concentrated to convergence on nested random samples of
    LADDER_FACTOR^j times the merged size (j = 1, 2, ...) while those are at most m /
    LADDER_MIN_RATIO, the best ``n_best`` distinct ones passed on at each rung; returns the fits for
    the full data. Fits converged on a sample arrive near their full-data optimum, so the
    expensive full-data C-steps are few (n = 1e5: a rung of 15000; n = 1e6: rungs of 15000
    and 150000)."""
    m = A.shape[0]
    perm = None
    size = GROUP_SIZE * MAX_GROUPS * LADDER_FACTOR
    while LADDER_MIN_RATIO * size <= m:
        if perm is None:
            perm = rng.permutation(m)
        s = perm[:size]
        hs = max(A.shape[1], math.ceil(h * size / m))
        coef, obj, _ = c_steps(A[s], y[s], coef, hs, None)
        coef = _distinct_best(coef, obj, n_best)
        size *= LADDER_FACTOR
    return coef


def fast_lts(
    A: np.ndarray,
    y: np.ndarray,
    h: int,
    rng: np.random.Generator,
    *,
    n_starts: int = 500,
    n_csteps: int = 2,
    n_best: int = 10,
    nested_threshold: int = NESTED_MIN_ROWS,
    exhaustive_limit: int = EXHAUSTIVE_LIMIT,
    n_partitions: int | None = None,
) -> tuple[np.ndarray, float, int, bool]:
    """FAST-LTS raw fit: (coefficients (n,), objective, number of starts, exhaustive)."""
    m = A.shape[0]
    if m <= nested_threshold:
        coef, _, exhaustive = candidate_fits(A, y, n_starts, rng, exhaustive_limit=exhaustive_limit)
        n_cand = coef.shape[0]
        coef, obj, _ = c_steps(A, y, coef, h, n_csteps)
        coef, obj = _best(coef, obj, n_best)
    else:
        exhaustive = False
        if n_partitions is None:
            n_partitions = 3 if m <= 20_000 else 1
        pooled, n_cand = [], 0
        for _ in range(max(1, n_partitions)):
            c, nc = _nested_candidates(A, y, h, rng, n_starts, n_csteps, n_best)
            pooled.append(c)
            n_cand += nc
        coef = _sample_ladder(A, y, h, rng, np.vstack(pooled), n_best)
    coef, obj, _ = c_steps(A, y, coef, h, None)
    i = int(np.argmin(obj))
    return coef[i], float(obj[i]), n_cand, exhaustive


def _intercept_column(A: np.ndarray) -> int | None:
    const = np.flatnonzero(np.all(A == A[:1], axis=0) & (A[0] != 0))
    return int(const[0]) if const.size else None


def lms_criterion(
    A: np.ndarray, y: np.ndarray, coef: np.ndarray, h: int, intercept: int | None
) -> tuple[np.ndarray, np.ndarray]:
    """h-th smallest squared residual of each fit (k, n); with ``intercept`` (a column index)
    the intercept is first re-optimised (LMS of location). Returns (criteria, adjusted coef)."""
    coef = np.array(coef, dtype=float, copy=True)
    crit = np.empty(coef.shape[0])
    m = y.size
    for sl in _chunks(coef.shape[0], m):
        if intercept is None:
            crit[sl] = trimmed_criterion((y[None, :] - coef[sl] @ A.T) ** 2, h, "lms")
            continue
        c = coef[sl].copy()
        c[:, intercept] = 0.0
        s = np.sort(y[None, :] - c @ A.T, axis=1)
        width = s[:, h - 1 :] - s[:, : m - h + 1]
        j = np.argmin(width, axis=1)
        rows = np.arange(s.shape[0])
        half = 0.5 * width[rows, j]
        coef[sl, intercept] = (s[rows, j] + half) / A[0, intercept]
        crit[sl] = half * half
    return crit, coef


def chebyshev_basis_fits(A: np.ndarray, y: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """Minimax (Chebyshev) fits of (p+1)-subsets ``basis`` (k, p+1) of the rows of A (m, p).

    The fit equioscillates on its p + 1 rows (de la Vallee Poussin): y_B - A_B x = sigma d with
    sigma the signs of the null vector lambda of A_B' (A_B' lambda = 0), so x and the deviation
    d solve the (p+1) x (p+1) system [A_B, sigma] [x; d] = y_B. Singular systems (reciprocal
    condition number of the row-scaled matrix below SUBSET_RCOND) are dropped; returns the
    fits (k', p)."""
    AB = A[basis]
    _, _, vt = np.linalg.svd(np.swapaxes(AB, 1, 2))
    sig = np.sign(vt[:, -1, :])
    sig[sig == 0] = 1.0
    M = np.concatenate([AB, sig[:, :, None]], axis=2)
    sv = np.linalg.svd(M / np.maximum(np.linalg.norm(M, axis=1, keepdims=True), 1e-300),
                       compute_uv=False)
    ok = sv[:, -1] > SUBSET_RCOND * sv[:, 0]
    if not ok.any():
        return np.empty((0, A.shape[1]))
    return np.linalg.solve(M[ok], y[basis[ok]][..., None])[..., 0][:, :-1]


def lms_exchange(
    A: np.ndarray,
    y: np.ndarray,
    coef: np.ndarray,
    crit: float,
    h: int,
    intercept: int | None,
    *,
    n_near: int = EXCHANGE_NEAR,
    max_rounds: int = EXCHANGE_ROUNDS,
) -> tuple[np.ndarray, float, int]:
    """Local improvement of an LMS fit by exchanges of its Chebyshev basis.

    The LMS fit is the Chebyshev fit of p + 1 observations (Stromberg 1993, SIAM J. Sci.
    Comput. 14:1289-1299), those on the edges of the h-subset: here the p + 1 largest |e_i|
    among the h smallest. Each round replaces one of them by one of the ``n_near``
    observations whose |e_i| ranks next to the h-th ((p+1) n_near trial bases: the exchange
    step of Stiefel's minimax algorithm and of Hawkins's feasible-set algorithm for LMS, 1993,
    CSDA 16:81-101), fits each trial basis exactly in the minimax sense
    (:func:`chebyshev_basis_fits`), re-optimises the intercept (``intercept``: its column, or
    None) and keeps the best trial if it lowers the criterion; it stops when no exchange does
    or after ``max_rounds``. Each accepted round lowers the criterion, so the result is never
    worse than the start. Returns (fit, criterion, rounds).
    """
    m, p = A.shape
    if h < p + 1:
        return coef, crit, 0
    for rounds in range(max_rounds):
        order = np.argsort(np.abs(y - A @ coef), kind="stable")
        base = order[h - p - 1 : h]
        near = np.setdiff1d(order[max(0, h - n_near // 2) : min(m, h + n_near // 2)], base)
        trials = np.repeat(base[None, :], (p + 1) * near.size, axis=0)
        trials[np.arange(trials.shape[0]), np.repeat(np.arange(p + 1), near.size)] = np.tile(
            near, p + 1)
        fits = chebyshev_basis_fits(A, y, np.vstack([base[None, :], trials]))
        if fits.shape[0] == 0:
            return coef, crit, rounds
        cc, adj = lms_criterion(A, y, fits, h, intercept)
        i = int(np.argmin(cc))
        if not cc[i] < crit * (1 - 1e-12):
            return coef, crit, rounds
        coef, crit = adj[i], float(cc[i])
    return coef, crit, max_rounds


def _lms_improve(A, y, h, icol, rng, coef, crit, best, best_crit, n_improve):
    """The local improvement of lms_search: basis exchanges (:func:`lms_exchange`) from the
    ``n_improve`` elemental fits of lowest criteria, then LMS_ROUNDS rounds of LMS_ROUND_SUBSETS
    elemental subsets drawn among the h units of the best fit so far (likely clean: an iterated
    local search), the LMS_ROUND_EXCHANGED best of each round exchanged. Never worse than the
    best elemental fit: a candidate replaces it only when its criterion is lower."""
    p = A.shape[1]
    for j in np.argsort(crit, kind="stable")[:n_improve]:
        cand, cc, _ = lms_exchange(A, y, coef[j], float(crit[j]), h, icol)
        if cc < best_crit * (1 - 1e-12):
            best, best_crit = cand, cc
    for _ in range(LMS_ROUNDS if h > p else 0):
        inside = np.argpartition(np.abs(y - A @ best), h - 1)[:h]
        co, _ = solve_subsets(A, y, inside[random_subsets(h, p, LMS_ROUND_SUBSETS, rng)])
        if co.shape[0] == 0:
            break
        cc, co = lms_criterion(A, y, co, h, icol)
        for j in np.argsort(cc, kind="stable")[:LMS_ROUND_EXCHANGED]:
            cand, c2, _ = lms_exchange(A, y, co[j], float(cc[j]), h, icol)
            if c2 < best_crit * (1 - 1e-12):
                best, best_crit = cand, c2
    return best, best_crit


def lms_search(
    A: np.ndarray,
    y: np.ndarray,
    h: int,
    rng: np.random.Generator,
    *,
    n_subsets: int = 3000,
    exhaustive_limit: int = EXHAUSTIVE_LIMIT,
    intercept_adjust: bool = True,
    chebyshev: bool = True,
    n_improve: int = LMS_IMPROVE,
) -> tuple[np.ndarray, float, int, bool, np.ndarray]:
    """Raw LMS fit: (coefficients, h-th smallest squared residual, subsets tried, exhaustive,
    best elemental subset (p,) — the Forward Search's starting units). ``chebyshev``: the local
    improvement (basis exchanges from the ``n_improve`` best elemental fits, then rounds of
    subsets among the best fit's h units; module doc); the best elemental subset returned is
    that of the first stage either way."""
    coef, idx, exhaustive = candidate_fits(A, y, n_subsets, rng, exhaustive_limit=exhaustive_limit)
    icol = _intercept_column(A) if intercept_adjust else None
    crit, coef = lms_criterion(A, y, coef, h, icol)
    # first subset (in enumeration order) within rounding of the minimum: ties are common
    i = int(np.flatnonzero(crit <= crit.min() * (1 + 1e-12))[0])
    best, best_crit, best_subset = coef[i], float(crit[i]), idx[i]
    if chebyshev:
        best, best_crit = _lms_improve(A, y, h, icol, rng, coef, crit, best, best_crit, n_improve)
    return best, best_crit, coef.shape[0], exhaustive, best_subset


def reweight(
    A: np.ndarray, y: np.ndarray, raw: np.ndarray, *, cutoff: float = 2.5, max_iter: int = 100
) -> tuple[np.ndarray, np.ndarray, float, float, int]:
    """Reweighting of eq 12-14: (params, 0/1 weights, final scale, S, iterations)."""
    m, n = A.shape
    r = y - A @ raw
    s0 = lms_scale(r, n)
    if s0 <= 0:
        w = np.abs(r) <= 1e-12 * max(1.0, float(np.max(np.abs(y))))
        s = 0.0
        it = 0
    else:
        w = np.abs(r) < cutoff * s0
        s = s0
        it = 0
        while it < max_iter:
            it += 1
            dof = w.sum() - n
            if dof <= 0:
                break
            s = float(np.sqrt(np.sum(r[w] ** 2) / dof))
            if s <= 0:
                break
            w_new = np.abs(r) < cutoff * s
            if np.array_equal(w_new, w):
                break
            w = w_new
    if w.sum() < n:
        w = np.ones(m, dtype=bool)
    params = wls(A[w], y[w])
    e = y - A @ params
    dof = w.sum() - n
    scale = float(np.sqrt(np.sum(e[w] ** 2) / dof)) if dof > 0 else 0.0
    return params, w, scale, s, it


def _prepare(A, y, weights):
    A, y = check_design(A, y)
    m, n = A.shape
    if m <= n:
        raise InputError(f"need more observations (m = {m}) than unknowns (n = {n})")
    sw = np.sqrt(check_weights(weights, m))
    Aw, yw = A * sw[:, None], y * sw
    check_rank(Aw)
    return A, y, Aw, yw, sw


def _result(method, A, y, sw, Aw, yw, raw, objective, raw_scale, h, n_sub, exhaustive, cutoff,
            best_subset: np.ndarray | None) -> RobustResult[LXSDetails]:
    params, w, scale, s_rew, it = reweight(Aw, yw, raw, cutoff=cutoff)
    details = LXSDetails(h=h, objective=objective, raw_params=raw, raw_scale=raw_scale,
                         reweight_scale=s_rew, n_subsets=n_sub, exhaustive=exhaustive,
                         cutoff=cutoff, best_subset=best_subset)
    return RobustResult(
        method=method,
        params=params,
        residuals=y - A @ params,
        weights=w.astype(float),
        outliers=~w,
        scale=scale,
        iterations=it,
        converged=True,
        details=details,
    ).with_inference(inlier_covariance(Aw, yw, params, w))


@excludes_zero_weights
def lms(
    A: np.ndarray,
    y: np.ndarray,
    *,
    weights: np.ndarray | None = None,
    h: int | float | None = None,
    check_h: bool = True,
    n_subsets: int = 3000,
    exhaustive_limit: int = EXHAUSTIVE_LIMIT,
    intercept_adjust: bool = True,
    chebyshev: bool = True,
    cutoff: float = 2.5,
    seed: int | None = 0,
) -> RobustResult[LXSDetails]:
    """Least Median of Squares with Rousseeuw-Leroy reweighting (eq 11-14); see module doc.

    Subset budget: every elemental subset when there are at most ``exhaustive_limit``, else
    ``n_subsets`` random ones; with ``chebyshev`` (default) then the local improvement of the
    module doc (basis exchanges of the best 5 fits, 4 x 250 subsets among the best fit's
    inliers). ``details.n_subsets`` counts the elemental fits of the first stage.
    """
    A, y, Aw, yw, sw = _prepare(A, y, weights)
    m, n = A.shape
    hh = resolve_h(h, m, n, check=check_h)
    rng = np.random.default_rng(seed)
    raw, crit, n_sub, exhaustive, subset = lms_search(
        Aw, yw, hh, rng, n_subsets=n_subsets, exhaustive_limit=exhaustive_limit,
        intercept_adjust=intercept_adjust, chebyshev=chebyshev,
    )
    s0 = lms_scale(yw - Aw @ raw, n)
    return _result("lms", A, y, sw, Aw, yw, raw, crit, s0, hh, n_sub, exhaustive, cutoff,
                   subset)


def lts_raw_scale(objective: float, h: int, m: int) -> float:
    """sqrt(objective / h / c), c = 1 - 2 (m/h) q phi(q), q = Phi^-1((h + m)/(2m)) (ltsReg's
    consistency factor for the normal, without its small-sample correction)."""
    if h >= m:  # every observation kept: q = inf, q phi(q) -> 0, c -> 1 (least squares)
        return float(np.sqrt(objective / h))
    from scipy import stats  # imported when used (the command line's start-up)

    q = stats.norm.ppf((h + m) / (2.0 * m))
    c = 1.0 - 2.0 * (m / h) * q * stats.norm.pdf(q)
    return float(np.sqrt(objective / h / c))


@excludes_zero_weights
def lts(
    A: np.ndarray,
    y: np.ndarray,
    *,
    weights: np.ndarray | None = None,
    h: int | float | None = None,
    n_starts: int | None = None,
    n_csteps: int = 2,
    n_best: int = 10,
    nested_threshold: int = NESTED_MIN_ROWS,
    exhaustive_limit: int = EXHAUSTIVE_LIMIT,
    cutoff: float = 2.5,
    seed: int | None = 0,
) -> RobustResult[LXSDetails]:
    """Least Trimmed Squares by FAST-LTS with Rousseeuw-Leroy reweighting; see module doc.

    ``n_starts`` (random elemental starts) defaults to FAST-LTS's 500 above ``nested_threshold``
    observations and to 3000 below it, where the extra starts cost milliseconds and make hitting
    the global optimum of small awkward data sets (aircraft, hbk) far more likely.
    """
    A, y, Aw, yw, sw = _prepare(A, y, weights)
    m, n = A.shape
    hh = resolve_h(h, m, n)
    rng = np.random.default_rng(seed)
    if n_starts is None:
        n_starts = 500 if m > nested_threshold else 3000
    raw, obj, n_sub, exhaustive = fast_lts(
        Aw, yw, hh, rng, n_starts=n_starts, n_csteps=n_csteps, n_best=n_best,
        nested_threshold=nested_threshold, exhaustive_limit=exhaustive_limit,
    )
    return _result("lts", A, y, sw, Aw, yw, raw, obj, lts_raw_scale(obj, hh, m), hh, n_sub,
                   exhaustive, cutoff, None)


__all__ = [
    "c_steps",
    "chebyshev_basis_fits",
    "fast_lts",
    "h_bounds",
    "lms",
    "lms_criterion",
    "lms_exchange",
    "lms_search",
    "lts",
    "lts_objective",
    "lts_raw_scale",
    "random_subsets",
    "resolve_h",
    "reweight",
    "trimmed_criterion",
]
