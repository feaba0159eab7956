"""RANSAC for y = A x + e (thesis 2.1.5; Fischler & Bolles 1981; Hartley & Zisserman 2003, 4.7).

A reference fit from a reference subset, a distance of every unit to it, a threshold; the units
within the threshold are the consensus set (inliers); the final parameters are the LS refit on the
inliers (OpenCV's classic RANSAC does not refit; ``refit=False`` reproduces that).

- ``start="random"`` (standard RANSAC): minimal random samples of n units, kept when their
  consensus set is larger (ties: smaller sum of squared inlier distances); the number of trials
  adapts to the best inlier ratio w: N = log(1 - confidence) / log(1 - w^n), capped by
  ``max_trials``. Samples are drawn and scored in vectorised batches.
- ``start="lms"`` / ``"lts"`` (the thesis's choice): the reference subset is the clean subset of
  the LMS / LTS raw fit (its h units with the smallest squared residuals), fitted by LS.
- ``start=subset`` (indices or a mask): that reference subset, fitted (LS, or the ``fit`` hook);
  ``max_refits=k`` then refits on the consensus set and reclassifies until the set is stable
  (at most k times: the thesis's RANSAC of the tie points, from the LMS reference subset).
- Hooks (:class:`~tmmkit.robust.hooks.ModelHooks`, for a nonlinear model): ``fit`` replaces LS,
  ``distances`` the distance below, ``is_model_valid`` discards a fit (scikit-learn's hook),
  ``unit_valid`` removes the units it rejects from every consensus set (cheirality).
- ``max_outlier_fraction=T`` (the thesis's loop): if more than T m units fall outside, the
  reference subset is redrawn (a random minimal sample) and the analysis restarts, up to
  ``max_trials`` times; otherwise stop. Without T, a start from LMS/LTS is a single pass.
- Distances (units of y unless stated): ``"residual"``: |y_i - a_i' x|; ``"orthogonal"``: the
  point-line distance |y_i - a - b x_i| / sqrt(1 + b^2) for straight lines y = a + b x (A = [1, x];
  the thesis's choice: vertical residuals flag too many points on steep lines); ``"mahalanobis"``:
  the dimensionless |e_i| / (s sqrt(1 + h_i)), h_i = a_i' (A_S' A_S)^-1 a_i w.r.t. the reference
  subset S — the Mahalanobis distance of the prediction error, whose variance is s^2 (1 + h_i).
- Threshold: given (``threshold``, in the units of the distance), or t_q(m - n) times a robust
  scale s (``scale``, default the Rousseeuw-Leroy S0 of an LMS fit, eq 12), with the two-sided
  quantile q = (1 + ``prob``) / 2, ``prob`` = 0.999 (for ``"orthogonal"`` the default scale is
  S0 / sqrt(1 + b^2), the orthogonal spread about the LMS line); for ``"mahalanobis"`` the
  threshold is t_q(m - n) itself.

``details`` (:class:`~tmmkit.robust.details.RansacDetails`): ``n_trials``, ``n_refits``,
``threshold``, ``inlier_ratio``, ``distance``, ``start``, ``scale_used``, ``reference_subset``.
Rows of a priori weight 0 are excluded before the search
(:func:`tmmkit.robust.weights.excludes_zero_weights`): samples are drawn among the rows kept.
"""

from __future__ import annotations

import math

import numpy as np

from tmmkit.adjustment.gauss_markov import check_design, wls
from tmmkit.errors import InputError, SingularMatrixError
from tmmkit.robust.details import RansacDetails
from tmmkit.robust.hooks import NO_HOOKS, ModelHooks
from tmmkit.robust.inference import inlier_covariance
from tmmkit.robust.lxs import fast_lts, lms_search, resolve_h
from tmmkit.robust.result import RobustResult
from tmmkit.robust.scale import lms_scale
from tmmkit.robust.subsets import check_rank, given_subset, random_subsets, solve_subsets
from tmmkit.robust.weights import check_weights, excludes_zero_weights

DISTANCES = ("residual", "mahalanobis", "orthogonal")


def _distances(A, y, coef, distance, scale, Pinv=None):
    """Distances (k, m) of every unit to each fit in coef (k, n)."""
    e = np.abs(y[None, :] - coef @ A.T)
    if distance == "residual":
        return e
    if distance == "orthogonal":
        return e / np.sqrt(1.0 + coef[:, 1:2] ** 2)
    lev = np.einsum("ij,kjl,il->ki", A, Pinv, A)
    return e / (scale * np.sqrt(1.0 + lev))


def _subset_inverse(A, idx):
    As = A[idx]
    N = np.einsum("kpi,kpj->kij", As, As)
    return np.linalg.pinv(N)


def required_trials(inlier_ratio: float, n: int, confidence: float) -> float:
    """log(1 - confidence) / log(1 - w^n): trials for one all-inlier sample with that confidence."""
    good = inlier_ratio**n
    if good >= 1.0:
        return 1.0
    if good <= 0.0:
        return math.inf
    return math.log(1.0 - confidence) / math.log(1.0 - good)


@excludes_zero_weights
def ransac(
    A: np.ndarray,
    y: np.ndarray,
    *,
    weights: np.ndarray | None = None,
    start: str | np.ndarray = "random",
    distance: str = "residual",
    threshold: float | None = None,
    prob: float = 0.999,
    scale: float | None = None,
    confidence: float = 0.99,
    max_trials: int = 1000,
    batch: int = 64,
    max_outlier_fraction: float | None = None,
    refit: bool = True,
    max_refits: int = 0,
    hooks: ModelHooks = NO_HOOKS,
    h: int | float | None = None,
    seed: int | None = 0,
) -> RobustResult[RansacDetails]:
    """RANSAC (standard or the thesis's loop); see the module docstring.

    ``start`` may also be the reference subset itself (indices or a boolean mask: e.g. the clean
    subset of a nonlinear model's own LMS). ``max_refits``: refit on the consensus set and
    reclassify until it no longer changes, at most this many times (the thesis's variant for the
    tie points; 0: one classification). ``hooks``: a nonlinear model's fit, distances and
    validity checks (:mod:`tmmkit.robust.hooks`); A and y are then its linearisation at a start.
    """
    A, y = check_design(A, y)
    m, n = A.shape
    if m <= n:
        raise InputError(f"need more observations (m = {m}) than unknowns (n = {n})")
    if distance not in DISTANCES:
        raise InputError(f"distance must be one of {', '.join(DISTANCES)}, got {distance!r}")
    given = None
    if not isinstance(start, str):
        given = given_subset(start, m, n)
        start = "given"
    elif start not in ("random", "lms", "lts"):
        raise InputError(f"start must be 'random', 'lms', 'lts' or a subset, got {start!r}")
    if distance == "orthogonal" and not (n == 2 and np.all(A[:, 0] == 1.0)):
        raise InputError("distance='orthogonal' needs a straight line: A = [1, x] (n = 2)")
    if not 0.0 < prob < 1.0 or not 0.0 < confidence < 1.0:
        raise InputError("prob and confidence must lie in (0, 1)")
    if max_outlier_fraction is not None and not 0.0 < max_outlier_fraction < 1.0:
        raise InputError("max_outlier_fraction must lie in (0, 1)")
    if max_refits < 0:
        raise InputError(f"max_refits must be >= 0, got {max_refits}")
    if start == "random" and hooks.fit is not None:
        raise InputError("random samples need the linear model: give the reference subset as "
                         "start with a fit hook")
    sw = np.sqrt(check_weights(weights, m))
    Aw, yw = A * sw[:, None], y * sw
    check_rank(Aw)
    rng = np.random.default_rng(seed)
    hh = resolve_h(h, m, n)

    raw = None
    if start == "lts":
        raw, *_ = fast_lts(Aw, yw, hh, rng)
    elif start == "lms" or (scale is None and (threshold is None or distance == "mahalanobis")):
        raw, *_ = lms_search(Aw, yw, hh, rng)
    if scale is None:
        scale = lms_scale(yw - Aw @ raw, n) if raw is not None else 1.0
        if distance == "orthogonal" and raw is not None:
            scale /= math.sqrt(1.0 + raw[1] ** 2)
    from scipy import stats  # imported when used (the command line's start-up)

    tq = float(stats.t.ppf(0.5 * (1.0 + prob), m - n))
    if threshold is None:
        threshold = tq if distance == "mahalanobis" else tq * scale
    if scale <= 0 and distance == "mahalanobis":
        raise InputError("the robust scale is 0 (exact fit of most data): give `scale`")

    def fit_units(units: np.ndarray) -> np.ndarray:
        if hooks.fit is not None:
            mask = np.zeros(m, dtype=bool)
            mask[units] = True
            return np.asarray(hooks.fit(mask), dtype=float)
        return wls(Aw[units], yw[units])

    def score(coef, idx):
        if hooks.distances is not None:
            d = np.array([hooks.distances(c) for c in coef])
        else:
            Pinv = _subset_inverse(Aw, idx) if distance == "mahalanobis" else None
            d = _distances(Aw, yw, coef, distance, scale, Pinv)
        inl = d <= threshold
        if hooks.unit_valid is not None:
            inl &= np.array([hooks.valid_units(c, m) for c in coef])
        if hooks.is_model_valid is not None:
            inl &= np.array([hooks.model_valid(c, i) for c, i in zip(coef, idx, strict=True)])[:, None]
        cnt = inl.sum(axis=1)
        cost = np.where(inl, d * d, 0.0).sum(axis=1)
        return inl, cnt, cost

    n_trials = 0
    n_refits = 0
    best_inl, best_cnt, best_cost, best_ref = None, -1, np.inf, None
    last_fit = None  # (units, parameters) of the last fit of the reference route
    if start != "random":
        if given is not None:
            ref = given
        else:
            ref = np.sort(np.argpartition((yw - Aw @ raw) ** 2, hh - 1)[:hh])
        coef = fit_units(ref)
        inl, cnt, cost = score(coef[None, :], ref[None, :])
        n_trials = 1
        best_inl, best_cnt, best_cost, best_ref = inl[0], int(cnt[0]), float(cost[0]), ref
        last_fit = (ref, coef)
        while n_refits < max_refits and best_cnt >= n:
            units = np.flatnonzero(best_inl)
            coef = fit_units(units)
            n_refits += 1
            last_fit = (units, coef)
            inl, cnt, cost = score(coef[None, :], units[None, :])
            if np.array_equal(inl[0], best_inl) or cnt[0] < n:
                break
            best_inl, best_cnt, best_cost = inl[0], int(cnt[0]), float(cost[0])
        need_more = (
            max_outlier_fraction is not None and m - best_cnt > max_outlier_fraction * m
        )
    else:
        need_more = True
    needed = float(max_trials)
    while need_more and n_trials < max_trials:
        k = int(min(batch, max_trials - n_trials))
        idx = random_subsets(m, n, k, rng)
        coef, ok = solve_subsets(Aw, yw, idx)
        n_trials += k
        if coef.shape[0] == 0:
            continue
        idx = idx[ok]
        inl, cnt, cost = score(coef, idx)
        order = np.lexsort((cost, -cnt))
        j = int(order[0])
        if max_outlier_fraction is not None:
            acceptable = np.flatnonzero(m - cnt <= max_outlier_fraction * m)
            if acceptable.size:
                j = int(acceptable[0])
                best_inl, best_cnt, best_cost, best_ref = inl[j], int(cnt[j]), float(cost[j]), idx[j]
                break
            if cnt[j] > best_cnt:
                best_inl, best_cnt, best_cost, best_ref = inl[j], int(cnt[j]), float(cost[j]), idx[j]
            continue
        if cnt[j] > best_cnt or (cnt[j] == best_cnt and cost[j] < best_cost):
            best_inl, best_cnt, best_cost, best_ref = inl[j], int(cnt[j]), float(cost[j]), idx[j]
            needed = min(needed, required_trials(best_cnt / m, n, confidence))
        if n_trials >= needed:
            break
    if best_inl is None or best_cnt < n:
        raise SingularMatrixError("RANSAC found no non-singular sample with enough inliers")

    inliers = best_inl.copy()
    units = np.flatnonzero(inliers) if refit else np.asarray(best_ref)
    if last_fit is not None and np.array_equal(last_fit[0], units):
        params = last_fit[1]
    else:
        params = fit_units(units)
    res_w = yw - Aw @ params
    dof = int(inliers.sum()) - n
    s_fit = float(np.sqrt(np.sum(res_w[inliers] ** 2) / dof)) if dof > 0 else 0.0
    res = RobustResult(
        method="ransac",
        params=params,
        residuals=y - A @ params,
        weights=inliers.astype(float),
        outliers=~inliers,
        scale=s_fit,
        iterations=n_trials,
        converged=bool(
            max_outlier_fraction is None or m - best_cnt <= max_outlier_fraction * m
        ),
        details=RansacDetails(
            n_trials=n_trials,
            n_refits=n_refits,
            threshold=float(threshold),
            inlier_ratio=best_cnt / m,
            distance=distance,
            start=start,
            scale_used=float(scale),
            reference_subset=np.asarray(best_ref),
        ),
    )
    if refit and hooks.fit is None:  # params are least squares on the inliers
        res.with_inference(inlier_covariance(Aw, yw, params, inliers))
    return res
