"""Adaptive hard trimming: the Forward Search for regression (thesis 2.1.4, eq 15).

Atkinson & Riani (2000), Robust Diagnostic Regression Analysis; Riani, Atkinson & Cerioli (2009);
the procedure of FSDA's ``FSR`` / ``FSRmdr`` / ``FSRcore`` (University of Parma / JRC).

Model y = A x + e, A (m x n) with its intercept column; residuals in the units of y.

1. Start (``start="lms"``, FSDA's default): the elemental LMS fit (h = [(m + n + 1)/2], plain
   h-th ordered squared residual, no intercept adjustment, as FSDA's ``LXS``) and its best
   p-subset ``bs`` as the initial subset (``m0 = n``; a larger ``m0`` adds the units with the
   next smallest squared residuals). All C(m, n) subsets are enumerated when there are at most
   ``exhaustive_limit`` (default 100000, far above LMS's own default, because the early steps of
   the search depend on the start) and the first best subset in lexicographic order is taken:
   the LMS optimum is often tied on designed experiments (wool: four elemental subsets share it,
   and two of them lead to a spurious early signal at m = 8), so this makes the start
   deterministic and equal to FSDA's ``LXS(..., 'nsamp', 0)``. ``start="lts"`` uses the FAST-LTS
   raw fit and its ``m0`` smallest squared residuals. A singular start is extended by the next
   units until it has full rank.
2. Progression: at subset size k, LS on the subset gives b_k and s_k^2 = RSS_k / (k - n); every
   unit is ranked by its squared residual e_i^2 = (y_i - a_i' b_k)^2 and the next subset is the
   k + 1 smallest (units may also leave: interchanges).
3. Monitoring (eq 15): r_min(k) = min over units i outside of |e_i| / (s_k sqrt(1 + h_i)),
   h_i = a_i' (A_k' A_k)^-1 a_i, for k = init ... m - 1.
4. Stop: FSR's envelopes and two-stage signal rules (:mod:`tmmkit.robust.fs_envelopes`, default
   ``rule="fsr"``), or the thesis's Student t with k - n - 1 d.o.f. at ``t_prob`` = 99.9 %
   (``rule="t"``). The outliers are the units outside the subset judged homogeneous; as FSDA,
   units identical (in a_i and y_i) to an outlier are outliers too.

Nonlinear models (:class:`~tmmkit.robust.hooks.ModelHooks`): ``start`` may be the initial
subset itself (FSDA's ``bsb``; monitoring then starts at its size at the earliest); ``linearise``
re-linearises the model at the subset's estimate every ``relinearise_every`` steps and at the
stop (A and y are its linearisation at the start; residuals are those of the last
linearisation); ``unit_valid`` restricts the search to the units admissible under the start fit
(the envelopes are those of that number of units) and flags as outliers the units not admissible
under the start or the final estimate (``details.inadmissible``). Rows of a priori weight 0 are
excluded before the search (:func:`tmmkit.robust.weights.excludes_zero_weights`): subset sizes
count the rows kept.

The search is incremental and compiled (:mod:`tmmkit.robust.fs_kernels`): (A_k' A_k)^-1 and b_k
follow each unit that enters or leaves by Sherman-Morrison rank-one updates (additions first,
then removals), RSS_k by RSS_{k+1} = RSS_k + e_j^2 / (1 + h_j) (and - e_i^2 / (1 - h_i) for a
unit leaving); the inverse is refactorised from scratch every ``refactor_every`` steps and
whenever a downdate is ill-conditioned. A step does not visit every unit: the residuals of a
reference estimate and the Cauchy-Schwarz bound |e_i(b) - e_i(b_ref)| <= ||a_i|| ||b - b_ref||
select the few hundred units near the boundary of the subset that can be the next to enter or
leave or give r_min, and only those are evaluated (exactly); the reference is renewed when b has
moved too far or the candidates run out. The subsets and r_min are those of the plain search
(every unit's residual and leverage at every step, ``tests/robust``), at O(sqrt(m)) work per
step instead of O(m n^2). As FSDA's ``FSRmdr``, r_min is monitored at every step; FSDA's
``bsbsteps`` (which steps' subsets are stored) is ``subset_steps`` here (none by default).

``details`` (:class:`~tmmkit.robust.details.ForwardSearchDetails`): ``monitoring`` (array
(k, r_min)), ``envelopes`` (dict quantile -> array over k = init ... m - 1, for the quantiles
of :data:`~tmmkit.robust.fs_envelopes.QUANTILES`), ``entry_order`` (units in the order in
which they last entered the subset),
``coef_trajectory`` (rows (k, b_k)), ``scale_trajectory`` (rows (k, s_k)), ``signal_m``,
``stop_m``, ``init``, ``reason``, ``start``, ``start_subset`` and ``subsets`` ({k: the units
of the subset of size k} for the sizes in ``subset_steps``). ``cov_params``: least squares
on the units judged homogeneous (:func:`tmmkit.robust.inference.inlier_covariance`).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path

import numpy as np

from tmmkit.adjustment.gauss_markov import check_design
from tmmkit.errors import InputError
from tmmkit.robust.details import ForwardSearchDetails
from tmmkit.robust.fs_envelopes import (
    QUANTILES,
    fsr_signal,
    init_default,
    mdr_envelopes,
    t_signal,
)
from tmmkit.robust.fs_kernels import DONE, PAUSE, REFACTOR, grow_steps, subset_normal
from tmmkit.robust.hooks import NO_HOOKS, ModelHooks
from tmmkit.robust.inference import inlier_covariance
from tmmkit.robust.lxs import fast_lts, lms_search, resolve_h
from tmmkit.robust.result import RobustResult
from tmmkit.robust.subsets import check_rank, given_subset
from tmmkit.robust.weights import check_weights, excludes_zero_weights


def _inverse(As: np.ndarray) -> np.ndarray | None:
    """(As' As)^-1 or None when As is rank-deficient (relative to its column scale)."""
    return _inverse_normal(As.T @ As)


def _inverse_normal(N: np.ndarray) -> np.ndarray | None:
    """N^-1 of a normal matrix N = A' A, or None when A is rank-deficient (relative to its column
    scale)."""
    d = np.sqrt(np.diag(N))
    if not np.all(d > 0):
        return None
    Ns = N / np.outer(d, d)
    w = np.linalg.eigvalsh(Ns)
    if w[0] <= 1e-12 * w[-1]:
        return None
    return np.linalg.inv(Ns) / np.outer(d, d)


def _start_subset(A: np.ndarray, r2: np.ndarray, m0: int) -> np.ndarray:
    """The m0 units with smallest r2, extended in that order until the subset has full rank."""
    order = np.argsort(r2, kind="stable")
    k = m0
    while k <= A.shape[0] and _inverse(A[order[:k]]) is None:
        k += 1
    return np.sort(order[:k])


def _smallest(v: np.ndarray, k: int) -> np.ndarray:
    """Indices of the k smallest values of v; ties at the boundary go to the lowest indices (as a
    stable sort, FSDA's ordering) at O(m) cost."""
    if k >= v.size:
        return np.arange(v.size)
    part = np.argpartition(v, k)
    first = part[:k]
    edge = v[first].max()
    if np.count_nonzero(v <= edge) == k:
        return first
    below = np.flatnonzero(v < edge)
    tied = np.flatnonzero(v == edge)
    return np.concatenate([below, tied[: k - below.size]])


class _Subset:
    """LS fit on a subset: P = (A_S' A_S)^-1 and b, refactorised here, updated by rank one in
    :func:`~tmmkit.robust.fs_kernels.grow_steps`."""

    def __init__(self, A: np.ndarray, y: np.ndarray, ins: np.ndarray):
        self.A, self.y = A, y
        self.ins = ins.copy()
        self.updates = 0
        self.refactor()

    def refactor(self) -> None:
        N, Ay, _ = subset_normal(self.A, self.y, self.ins, np.zeros(self.A.shape[1]))
        P = _inverse_normal(N)
        if P is None:
            P = np.linalg.pinv(N)
        self.P = np.ascontiguousarray(P)
        self.b = np.ascontiguousarray(P @ Ay)
        self.updates = 0

    def rss(self) -> float:
        """The residual sum of squares of the subset at b, recomputed."""
        return float(subset_normal(self.A, self.y, self.ins, self.b)[2])


@excludes_zero_weights
def forward_search(
    A: np.ndarray,
    y: np.ndarray,
    *,
    weights: np.ndarray | None = None,
    start: str | np.ndarray = "lms",
    m0: int | None = None,
    init: int | None = None,
    rule: str = "fsr",
    t_prob: float = 0.999,
    h: int | float | None = None,
    n_subsets: int = 1000,
    exhaustive_limit: int = 100_000,
    refactor_every: int = 200,
    subset_steps: Iterable[int] | None = None,
    hooks: ModelHooks = NO_HOOKS,
    seed: int | None = 0,
) -> RobustResult[ForwardSearchDetails]:
    """Forward Search with FSR's envelopes and signal rules; see the module docstring.

    ``start`` may also be the initial subset itself (indices or a boolean mask: FSDA's ``bsb``),
    e.g. the best elemental subset of a nonlinear model's own LMS; ``init`` is then at least its
    size. ``hooks`` (:class:`~tmmkit.robust.hooks.ModelHooks`): ``linearise`` re-linearises a
    nonlinear model (A, y are its linearisation at the start), ``unit_valid`` restricts the
    search to the units admissible under the start fit; units not admissible under it or under
    the final estimate are outliers (``details.inadmissible``). ``subset_steps``: the subset
    sizes k whose units are returned in ``details.subsets`` (FSDA's ``bsbsteps``; e.g.
    ``range(m + 1)`` for every step).
    """
    A, y = check_design(A, y)
    m, n = A.shape
    sw = np.sqrt(check_weights(weights, m))
    if m < n + 3:
        raise InputError(f"the Forward Search needs m >= n + 3 observations (m = {m}, n = {n})")
    check_rank(A * sw[:, None])
    if rule not in ("fsr", "t"):
        raise InputError(f"rule must be 'fsr' or 't', got {rule!r}")
    given = None
    if not isinstance(start, str):
        if m0 is not None:
            raise InputError("give either m0 or the initial subset as start, not both")
        given = given_subset(start, m, n)
        start = "given"
    elif start not in ("lms", "lts"):
        raise InputError(f"start must be 'lms', 'lts' or a subset, got {start!r}")
    search = dict(rule=rule, t_prob=t_prob, h=h, n_subsets=n_subsets,
                  exhaustive_limit=exhaustive_limit, refactor_every=refactor_every,
                  subset_steps=subset_steps, seed=seed)
    if hooks.unit_valid is None:
        return _search(A, y, sw, start, given, m0, init, hooks, **search)
    # the search runs over the units admissible under the start fit
    ins0, x0 = _start_fit(A * sw[:, None], y * sw, start, given, m0, n, h, n_subsets,
                          exhaustive_limit, seed)
    keep = np.flatnonzero(hooks.valid_units(x0, m))
    if keep.size < n + 3:
        raise InputError(f"the Forward Search needs n + 3 = {n + 3} admissible units, "
                         f"{keep.size} are")
    sub = replace(hooks.on_rows(keep, m), unit_valid=None)
    pos = np.searchsorted(keep, ins0[np.isin(ins0, keep)])
    res = _search(A[keep], y[keep], sw[keep], "given", pos if pos.size >= n else None,
                  None, init, sub, **search)
    bad = ~hooks.valid_units(res.params, m)
    bad[np.setdiff1d(np.arange(m), keep)] = True
    outliers = bad.copy()
    outliers[keep] |= res.outliers
    details = replace(res.details.on_rows(keep, m), inadmissible=np.flatnonzero(bad))
    residuals = np.full(m, np.nan)
    residuals[keep] = res.residuals
    if hooks.linearise is None:
        residuals = y - A @ res.params
    return RobustResult(method=res.method, params=res.params, residuals=residuals,
                        weights=(~outliers).astype(float), outliers=outliers, scale=res.scale,
                        iterations=res.iterations, converged=res.converged, details=details,
                        cov_params=res.cov_params, cov_kind=res.cov_kind, ci_df=res.ci_df)


def _start_fit(Aw, yw, start, given, m0, n, h, n_subsets, exhaustive_limit, seed):
    """(initial subset, its fit): the given subset, or the LMS / LTS start (module docstring)."""
    m = Aw.shape[0]
    if given is not None:
        x = np.linalg.lstsq(Aw[given], yw[given], rcond=None)[0]
        r2 = np.where(np.isin(np.arange(m), given), -1.0, (yw - Aw @ x) ** 2)
        ins0 = _start_subset(Aw, r2, given.size)
        if ins0.size > given.size:
            x = np.linalg.lstsq(Aw[ins0], yw[ins0], rcond=None)[0]
        return ins0, x
    hh = resolve_h(h, m, n)
    m0 = n if m0 is None else int(m0)
    rng = np.random.default_rng(seed)
    if start == "lms":
        raw, _, _, _, best_subset = lms_search(
            Aw, yw, hh, rng, n_subsets=n_subsets, exhaustive_limit=exhaustive_limit,
            intercept_adjust=False, chebyshev=False,
        )
        if m0 == n:
            return _start_subset(Aw, np.where(np.isin(np.arange(m), best_subset), -1.0,
                                              (yw - Aw @ raw) ** 2), m0), raw
        return _start_subset(Aw, (yw - Aw @ raw) ** 2, m0), raw
    raw, *_ = fast_lts(Aw, yw, hh, rng)
    return _start_subset(Aw, (yw - Aw @ raw) ** 2, m0), raw


def _candidate_lists(Aw, yw, anorm, a_mean, ins, b, d_cap, size):
    """The reference of :func:`~tmmkit.robust.fs_kernels.grow_steps` at b: the bounds lo_i and
    hi_i, the ``size`` first units outside (by lo) and inside (by hi, descending), the bounds of
    the first units left out and max ||a_i||^2 outside. A margin of 1e-12 (|y_i| + ||a_i|| ||b||)
    covers the rounding of the residuals."""
    e = np.abs(yw - Aw @ b)
    out, inside = np.flatnonzero(~ins), np.flatnonzero(ins)
    if out.size > size:  # at most ``size`` units within the slack of the boundary
        e_out = e[out]
        spread = np.partition(e_out, size)[size] - e_out.min()
        d_cap = min(d_cap, spread / (4.0 * a_mean))
    slack = anorm * d_cap + 1e-12 * (np.abs(yw) + anorm * np.linalg.norm(b))
    key_lo, key_hi = e - slack, e + slack
    out_list, lo_next = _first(out, key_lo[out], size)
    in_list, hi_next = _first(inside, -key_hi[inside], size)
    amax2 = float(np.max(anorm[out] ** 2)) if out.size else 0.0
    bounds = np.array([d_cap, lo_next, -hi_next, amax2])
    return key_lo, key_hi, out_list, in_list, bounds


def _first(idx: np.ndarray, key: np.ndarray, size: int) -> tuple[np.ndarray, float]:
    """The ``size`` units of idx with the smallest key, sorted by it, and the smallest key left
    out (inf if none)."""
    if idx.size <= size:
        return idx[np.argsort(key)], np.inf
    part = np.argpartition(key, size)
    sel = part[:size]
    return idx[sel[np.argsort(key[sel])]], float(key[part[size]])


def _progress(fit, k0, init, every, relinearise, refactor_every, subset_steps):
    """Steps k = k0 ... m of the search (module docstring): the compiled growth of
    :func:`~tmmkit.robust.fs_kernels.grow_steps` between interchanges, refactorisations,
    re-linearisations (every ``every`` steps) and the sizes of ``subset_steps``.

    Returns coefs (rows b_k), s2 (s_k^2), rmin (k = init ... m - 1), entered (size at which each
    unit last entered), subsets ({k: units}) and the final (A, y)."""
    Aw, yw = fit.A, fit.y
    m, n = Aw.shape
    coefs = np.empty((m + 1 - k0, n))
    s2 = np.full(m + 1 - k0, np.nan)
    rmin = np.full(m - init, np.nan)
    entered = np.full(m, m + 1, dtype=np.intp)
    entered[fit.ins] = k0
    record = np.unique(np.asarray([] if subset_steps is None else subset_steps, dtype=np.intp))
    subsets = {}
    reach = int(np.ceil(np.sqrt(m)))
    size0 = 4 * reach + 64
    size, rate, lists, handled = size0, 0.0, None, -1
    anorm = np.sqrt(np.einsum("ij,ij->i", Aw, Aw))
    a_mean = float(anorm.mean())
    recent, left = np.empty(m, dtype=np.intp), np.empty(m, dtype=np.intp)
    listed = np.zeros(m, dtype=np.int8)
    state = np.array([k0, m + 1, 0, 0, refactor_every, fit.rss(), 0, 0], dtype=float)
    state[7] = state[5]
    k = k0
    while True:
        if k != handled:
            handled = k
            if k > k0 and (k - k0) % every == 0:
                Aw, yw = relinearise(fit.b)
                fit.A, fit.y = Aw, yw
                fit.refactor()
                anorm = np.sqrt(np.einsum("ij,ij->i", Aw, Aw))
                a_mean = float(anorm.mean())
                state[5] = state[7] = fit.rss()
                lists = None
            if k in record:
                subsets[k] = np.flatnonzero(fit.ins)
        if lists is None:
            b_ref, k_ref = fit.b.copy(), k
            key_lo, key_hi, out_list, in_list, bounds = _candidate_lists(
                Aw, yw, anorm, a_mean, fit.ins, b_ref, rate * reach, size)
            lists = True
            listed[:] = 0
            listed[out_list] = 1
            listed[in_list] = 2
            state[3] = state[6] = 0
        later = record[record > k]
        state[0] = k
        state[1] = min(k0 + every * ((k - k0) // every + 1), later[0] if later.size else m + 1)
        state[2] = fit.updates
        code = grow_steps(Aw, yw, fit.ins, fit.P, fit.b, b_ref, key_lo, out_list, key_hi,
                          in_list, recent, left, listed, bounds, state, coefs, s2, rmin,
                          entered, k0, init)
        k = int(state[0])
        fit.updates = int(state[2])
        if code == DONE:
            break
        if code == REFACTOR:
            fit.refactor()
            state[5] = state[7] = fit.rss()
            continue
        if code == PAUSE:
            continue
        if k > k_ref:
            rate = float(np.linalg.norm(fit.b - b_ref)) / (k - k_ref)
            size = size0
        else:  # the lists ran out at the reference itself: longer lists
            size *= 2
        lists = None
    return coefs, s2, rmin, entered, subsets, Aw, yw


def _search(A, y, sw, start, given, m0, init, hooks, *, rule, t_prob, h, n_subsets,
            exhaustive_limit, refactor_every, subset_steps, seed
            ) -> RobustResult[ForwardSearchDetails]:
    """The search itself (module docstring) on the whitened rows, from the start subset."""
    m, n = A.shape
    Aw, yw = A * sw[:, None], y * sw
    k_given = None if given is None else given.size
    init = init_default(m, n) if init is None else int(init)
    if k_given is not None:
        init = max(init, k_given)
    m_first = n if m0 is None else int(m0)
    if (k_given is None and not n <= m_first <= init) or not n + 1 <= init < m:
        raise InputError(f"need n = {n} <= m0 = {m_first} <= init = {init} < m = {m}, init > n")
    if start == "given" and given is None:  # an admissible start too small: the LMS start
        start = "lms"
    ins0, _ = _start_fit(Aw, yw, start, given, m0, n, h, n_subsets, exhaustive_limit, seed)
    k0 = ins0.size
    if k0 > init:
        raise InputError(f"the initial subset ({k0} units) is larger than init = {init}")
    ins = np.zeros(m, dtype=bool)
    ins[ins0] = True
    fit = _Subset(Aw, yw, ins)
    every = int(hooks.relinearise_every) if hooks.linearise is not None else m + 1

    def relinearise(x):
        Al, yl = hooks.linearise(x)
        Al, yl = check_design(Al, yl)
        return Al * sw[:, None], yl * sw

    ks = np.arange(k0, m + 1)
    coefs, s2, rmin, entered, subsets, Aw, yw = _progress(
        fit, k0, init, every, relinearise, refactor_every, subset_steps)

    if rule == "fsr":
        sig = fsr_signal(rmin, m, n, init)
    else:
        sig = t_signal(rmin, m, n, init, t_prob)
    stop = sig.stop_m
    jstop = stop - k0
    if stop < m and stop > k0 and hooks.linearise is not None:
        # classify on the model linearised at the estimate of the homogeneous subset
        Aw, yw = relinearise(coefs[jstop - 1])
    if stop >= m:
        clean = np.ones(m, dtype=bool)
    elif stop <= k0:
        clean = np.zeros(m, dtype=bool)
        clean[ins0] = True
    else:
        e2 = (yw - Aw @ coefs[jstop - 1]) ** 2
        clean = np.zeros(m, dtype=bool)
        clean[_smallest(e2, stop)] = True
    outliers = ~clean
    if outliers.any() and clean.any():
        _, group = np.unique(np.column_stack([A, y]), axis=0, return_inverse=True)
        outliers |= np.isin(group.ravel(), group.ravel()[outliers])
    params = coefs[min(jstop, ks.size - 1)] if stop > k0 else coefs[0]
    if outliers.sum() != m - stop:
        keep = ~outliers
        params = np.linalg.lstsq(Aw[keep], yw[keep], rcond=None)[0]
    res_w = yw - Aw @ params
    dof = int((~outliers).sum()) - n
    scale = float(np.sqrt(np.sum(res_w[~outliers] ** 2) / dof)) if dof > 0 else 0.0
    residuals = y - A @ params if hooks.linearise is None else res_w / sw

    mgrid = np.arange(init, m)
    env = mdr_envelopes(m, n, init, QUANTILES)
    sel = ks >= init
    return RobustResult(
        method="forward-search",
        params=params,
        residuals=residuals,
        weights=(~outliers).astype(float),
        outliers=outliers,
        scale=scale,
        iterations=int(ks.size),
        converged=True,
        details=ForwardSearchDetails(
            monitoring=np.column_stack([mgrid, rmin]),
            envelopes={q: env[:, i] for i, q in enumerate(QUANTILES)},
            entry_order=np.argsort(entered, kind="stable"),
            coef_trajectory=np.column_stack([ks[sel], coefs[sel]]),
            scale_trajectory=np.column_stack([ks[sel], np.sqrt(s2[sel])]),
            signal_m=sig.signal_m,
            stop_m=stop,
            init=init,
            reason=sig.reason,
            rule=rule,
            start=start,
            start_subset=ins0,
            subsets=subsets,
        ),
    ).with_inference(inlier_covariance(Aw, yw, params, ~outliers))


def plot_monitoring(result: RobustResult[ForwardSearchDetails], path: str | Path) -> Path:
    """Draw r_min(k) with its envelopes (Agg backend) into ``path``; returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fs = result.details
    mon = np.asarray(fs.monitoring)
    fig, ax = plt.subplots(figsize=(7, 4))
    for q, env in fs.envelopes.items():
        ax.plot(mon[:, 0], env, "--", lw=1, label=f"{100 * q:g} %")
    ax.plot(mon[:, 0], mon[:, 1], "k-", lw=1.5, label="r_min")
    if fs.signal_m is not None:
        ax.axvline(fs.signal_m, color="r", lw=0.8, label="signal")
    ax.set_xlabel("subset size k")
    ax.set_ylabel("minimum deletion residual")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
