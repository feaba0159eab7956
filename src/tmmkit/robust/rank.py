"""R-estimation of regression: Jaeckel's rank dispersion (thesis 2.1.2, Tab 6).

Jaeckel (1972): minimise over x the dispersion of the residuals e = y - A x,

    D(x) = sum_i a(R(e_i)) e_i,

R(e_i) the rank of e_i among the m residuals and a(.) nondecreasing scores summing to zero:
- Wilcoxon (default): a(i) = sqrt(12) (i/(m+1) - 1/2) (Hettmansperger & McKean 2011; R's Rfit);
- sign: a(i) = sign(i - (m+1)/2), for which D = sum |e_i - med(e)| (L1 regression).
D is invariant to a shift of all residuals, so the location ("intercept") is not determined by
it: when the column space of A contains the constant vector (an intercept column), the estimate
is the dispersion minimiser shifted along that direction so that the median of the residuals is
0 (Hettmansperger & McKean). Without it every unknown is estimated by D alone.

D is convex and piecewise linear in x, so its minimum is reached exactly:
- up to ``max_pairs`` pairs (default 1000, i.e. m <= 45), by one linear program (HiGHS): with
  Wilcoxon scores D = sqrt(12)/(2(m+1)) sum_{i<j} |e_i - e_j|, an L1 fit of the pairwise
  differences (m(m-1)/2 rows); with sign scores D is the L1 fit with an intercept (m rows);
- beyond, with Wilcoxon scores: IRLS with the weights of Tab 6, w_i = a(R(e_i)) / (e_i - med(e))
  (Sievers & Abebe 2004), from LS, as a start, then Kelley's cutting planes on D, whose LP lower
  bound certifies the optimum: ``details.gap`` (D - lower bound) and ``details.exact``
  (gap <= 1e-10 D reached within ``max_cuts``).
The thesis's Tab 7 "Wilcoxon" weights (independent of the residuals) do not minimise any
dispersion: they are not implemented.

Scale and outliers: the scale is the MAD of the residuals about their median (eq 3) and the
outliers are |u| > ``cutoff`` (default 2.5), u = (e - med(e)) / scale (in ``details.u``); the
weights are 1 for inliers and 0 for outliers (R-estimation has no weights of its own).
A priori weights p_i scale the rows by sqrt(p_i); rows of weight 0 are excluded
(:func:`tmmkit.robust.weights.excludes_zero_weights`).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from tmmkit.adjustment.gauss_markov import wls
from tmmkit.errors import InputError, NumericalError, SingularMatrixError
from tmmkit.robust.details import RankDetails
from tmmkit.robust.inference import rank_covariance, sign_covariance
from tmmkit.robust.irls import check_inputs, check_iteration_options, snap_zero, zero_tolerance
from tmmkit.robust.result import RobustResult
from tmmkit.robust.scale import mad
from tmmkit.robust.weights import excludes_zero_weights

SCORES = ("wilcoxon", "sign")
DEFAULT_CUTOFF = 2.5
MAX_PAIRS = 1_000


def rank_scores(m: int, kind: str = "wilcoxon") -> np.ndarray:
    """Scores a(1..m) (nondecreasing, summing to zero)."""
    i = np.arange(1, m + 1)
    if kind == "wilcoxon":
        return np.sqrt(12.0) * (i / (m + 1) - 0.5)
    if kind == "sign":
        return np.sign(i - (m + 1) / 2.0)
    raise InputError(f"unknown scores {kind!r}; expected one of {', '.join(SCORES)}")


def dispersion(e: np.ndarray, kind: str = "wilcoxon") -> float:
    """Jaeckel's dispersion D = sum a(R(e_i)) e_i (ties broken by order; D is unaffected)."""
    e = np.asarray(e, dtype=float)
    return float(rank_scores(e.size, kind) @ np.sort(e))


def _intercept_direction(A: np.ndarray) -> np.ndarray | None:
    """t with A t = 1 when the constant vector is in the column space of A, else None."""
    t, *_ = np.linalg.lstsq(A, np.ones(A.shape[0]), rcond=None)
    if np.linalg.norm(A @ t - 1.0) <= 1e-9 * np.sqrt(A.shape[0]):
        return t
    return None


def _lad_lp(M: sp.spmatrix | np.ndarray, z: np.ndarray) -> np.ndarray:
    """min_x sum |z - M x| by LP: M x + u+ - u- = z, u+, u- >= 0."""
    k, n = M.shape
    M = sp.csr_matrix(M)
    eye = sp.identity(k, format="csr")
    A_eq = sp.hstack([M, eye, -eye], format="csr")
    cost = np.concatenate([np.zeros(n), np.ones(2 * k)])
    bounds = [(None, None)] * n + [(0, None)] * (2 * k)
    res = linprog(cost, A_eq=A_eq, b_eq=z, bounds=bounds, method="highs")
    if res.status != 0:
        raise NumericalError(f"rank: the linear program failed ({res.message})")
    return res.x[:n]


def _pairs(m: int) -> tuple[np.ndarray, np.ndarray]:
    i, j = np.triu_indices(m, k=1)
    return i, j


def _irls_wilcoxon(
    A: np.ndarray, y: np.ndarray, a: np.ndarray, tol: float, max_iter: int
) -> tuple[np.ndarray, int]:
    """IRLS with the weights of Tab 6, w_i = a(R(e_i)) / (e_i - med(e)) (Sievers & Abebe 2004)."""
    x = wls(A, y)
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 - reported
        e = y - A @ x
        c = e - np.median(e)
        ranks = np.empty(e.size, dtype=int)
        ranks[np.argsort(e, kind="stable")] = np.arange(e.size)
        floor = 1e-8 * max(np.max(np.abs(c)), 1e-300)
        w = a[ranks] / np.where(np.abs(c) > floor, c, np.where(c >= 0, floor, -floor))
        w = np.maximum(w, 0.0)
        try:
            x_new = wls(A, y, w + 1e-12 * w.max())
        except SingularMatrixError:
            break
        if np.linalg.norm(x_new - x) <= tol * max(np.linalg.norm(x_new), 1e-300):
            x = x_new
            break
        x = x_new
    return x, it


def _kelley(
    A: np.ndarray,
    y: np.ndarray,
    x0: np.ndarray,
    kind: str,
    max_iter: int,
    flat: np.ndarray | None = None,
) -> tuple[np.ndarray, float, int, bool]:
    """Minimise the convex piecewise-linear D by Kelley's cutting planes from x0.

    x = x0 + Z z, Z an orthonormal basis of the directions D depends on (``flat``, the intercept
    direction t with A t = 1, is removed). Each cut is D(x_k) + g_k'(z - z_k), g_k = -Z'A' a(R(e_k))
    a subgradient; the LP over the cuts in a box around z = 0 gives a lower bound, so the result
    carries a certified gap (best D - bound). The box grows when the LP optimum touches it.
    Returns (x, gap, iterations, certified): certified when gap <= 1e-10 D inside the box.
    """
    m, n = A.shape
    a = rank_scores(m, kind)
    if flat is None:
        Z = np.eye(n)
    else:
        q, _ = np.linalg.qr(np.column_stack([flat, np.eye(n)]))
        Z = q[:, 1:n]
    k = Z.shape[1]
    AZ = A @ Z
    e0 = y - A @ x0

    def value_and_subgradient(z: np.ndarray) -> tuple[float, np.ndarray]:
        e = e0 - AZ @ z
        aR = np.empty(m)
        aR[np.argsort(e, kind="stable")] = a
        return float(aR @ e), -(AZ.T @ aR)

    radius = 10.0 * max(np.abs(x0).max(), 1e-3)
    best_z = np.zeros(k)
    best, g = value_and_subgradient(best_z)
    G, rhs = [g], [-best]
    gap = np.inf
    for it in range(1, max_iter + 1):
        res = linprog(
            np.r_[np.zeros(k), 1.0],
            A_ub=np.column_stack([np.array(G), -np.ones(len(G))]),
            b_ub=np.array(rhs),
            bounds=[(-radius, radius)] * k + [(None, None)],
            method="highs",
        )
        if res.status != 0:
            break
        z, bound = res.x[:k], float(res.x[k])
        on_box = bool(np.any(np.abs(z) >= radius * (1 - 1e-9)))
        val, g = value_and_subgradient(z)
        if val < best:
            best, best_z = val, z
        gap = best - bound
        if gap <= 1e-10 * max(abs(best), 1e-300):
            if not on_box:
                return x0 + Z @ best_z, max(gap, 0.0), it, True
            radius *= 10.0
        G.append(g)
        rhs.append(float(g @ z) - val)
    return x0 + Z @ best_z, max(gap, 0.0), max_iter, False


@excludes_zero_weights
def rank(
    A: np.ndarray,
    y: np.ndarray,
    *,
    weights: np.ndarray | None = None,
    scores: str = "wilcoxon",
    cutoff: float = DEFAULT_CUTOFF,
    max_pairs: int = MAX_PAIRS,
    tol: float = 1e-10,
    max_iter: int = 200,
    max_cuts: int = 2000,
) -> RobustResult[RankDetails]:
    """R-estimate of y = A x minimising Jaeckel's dispersion (see the module docstring).

    Parameters
    ----------
    scores : ``"wilcoxon"`` (default) or ``"sign"`` (L1).
    cutoff : outliers are |e - med(e)| / MAD > cutoff.
    max_pairs : largest m(m-1)/2 solved exactly by LP with Wilcoxon scores.
    tol, max_iter : of the IRLS used beyond ``max_pairs``.
    max_cuts : cutting planes allowed to certify the optimum beyond ``max_pairs``.

    ``details`` (:class:`~tmmkit.robust.details.RankDetails`): ``dispersion`` (D at the
    estimate), ``u``, ``exact`` (True when certified), ``gap``, ``intercept_shift`` (median shift
    applied, or None without intercept direction).
    ``cov_params``: Rfit's tau-based covariance (:func:`tmmkit.robust.inference.rank_covariance`).
    """
    A, y, p = check_inputs(A, y, weights)
    check_iteration_options(tol, max_iter)
    if scores not in SCORES:
        raise InputError(f"unknown scores {scores!r}; expected one of {', '.join(SCORES)}")
    if not (np.isfinite(cutoff) and cutoff > 0):
        raise InputError(f"cutoff must be a positive number, got {cutoff!r}")
    sq = np.sqrt(p)
    Au, yu = A * sq[:, None], y * sq
    m, n = Au.shape
    wls(Au, yu)  # rank check: SingularMatrixError on a rank-deficient design
    t = _intercept_direction(Au)
    a = rank_scores(m, scores)
    exact = True
    gap = 0.0
    iterations = 1
    if scores == "sign":
        if t is None:
            # L1 with a free location: augment by a constant column, drop it afterwards
            x = _lad_lp(np.column_stack([Au, np.ones(m)]), yu)[:n]
        else:
            x = _lad_lp(Au, yu)
    elif m * (m - 1) // 2 <= max_pairs:
        i, j = _pairs(m)
        x = _lad_lp(Au[i] - Au[j], yu[i] - yu[j])
    else:
        x, iterations = _irls_wilcoxon(Au, yu, a, tol, max_iter)
        x, gap, kel_it, exact = _kelley(Au, yu, x, scores, max_cuts, flat=t)
        iterations += kel_it
    shift = None
    if t is not None:
        shift = float(np.median(yu - Au @ x))
        x = x + shift * t
    e = y - A @ x
    eu = yu - Au @ x
    centred = snap_zero(eu - np.median(eu), zero_tolerance(yu))
    s = mad(centred)
    if s > 0:
        u = centred / s
    else:  # more than half the residuals equal: those off the common value are outliers
        u = np.where(centred != 0, np.copysign(np.inf, centred), 0.0)
    outliers = np.abs(u) > cutoff
    if scores == "wilcoxon":
        inference = rank_covariance(Au, eu, t is not None)
    else:
        inference = sign_covariance(Au, eu)
    return RobustResult(
        method="rank",
        params=x,
        residuals=e,
        weights=np.where(outliers, 0.0, 1.0),
        outliers=outliers,
        scale=float(s),
        iterations=iterations,
        converged=True,
        details=RankDetails(
            dispersion=dispersion(eu, scores),
            u=u,
            exact=exact,
            gap=gap,
            scores=scores,
            intercept_shift=shift,
            cutoff=cutoff,
        ),
    ).with_inference(inference)
