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
under the start or the final estimate (``extras["inadmissible"]``).

The search is incremental: (A_k' A_k)^-1 and b_k follow each unit that enters or leaves by
Sherman-Morrison rank-one updates (additions first, then removals); the inverse is refactorised
from scratch every ``refactor_every`` steps and whenever a downdate is ill-conditioned. The cost
per step is O(m n) for the residuals and leverages, not a refit.

``extras``: ``monitoring`` (array (k, r_min)), ``envelopes`` (dict quantile -> array over
k = init ... m - 1, for the quantiles of :data:`~tmmkit.robust.fs_envelopes.QUANTILES`),
``entry_order`` (units in the order in which they last entered the subset),
``coef_trajectory`` (rows (k, b_k)), ``scale_trajectory`` (rows (k, s_k)), ``signal_m``,
``stop_m``, ``init``, ``reason``, ``start`` and ``start_subset``. ``cov_params``: least squares
on the units judged homogeneous (:func:`tmmkit.robust.inference.inlier_covariance`).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from tmmkit.adjustment.gauss_markov import check_design
from tmmkit.errors import InputError
from tmmkit.robust.fs_envelopes import (
    QUANTILES,
    fsr_signal,
    init_default,
    mdr_envelopes,
    t_signal,
)
from tmmkit.robust.hooks import NO_HOOKS, ModelHooks
from tmmkit.robust.inference import inlier_covariance
from tmmkit.robust.lxs import fast_lts, lms_search, resolve_h
from tmmkit.robust.result import RobustResult
from tmmkit.robust.subsets import check_rank, given_subset
from tmmkit.robust.weights import check_weights


def _inverse(As: np.ndarray) -> np.ndarray | None:
    """(As' As)^-1 or None when As is rank-deficient (relative to its column scale)."""
    N = As.T @ As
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
    """LS fit on a subset kept up to date by rank-one updates of P = (A_S' A_S)^-1."""

    def __init__(self, A: np.ndarray, y: np.ndarray, ins: np.ndarray):
        self.A, self.y = A, y
        self.ins = ins.copy()
        self.insf = ins.astype(float)
        self.penalty = self.insf * 1e300
        self.updates = 0
        self.refactor()

    def refactor(self) -> None:
        As, ys = self.A[self.ins], self.y[self.ins]
        P = _inverse(As)
        if P is None:
            P = np.linalg.pinv(As.T @ As)
        self.P = P
        self.b = P @ (As.T @ ys)
        self.updates = 0

    def add(self, i: int) -> None:
        a = self.A[i]
        Pa = self.P @ a
        k = Pa / (1.0 + a @ Pa)
        self.b = self.b + k * (self.y[i] - a @ self.b)
        self.P = self.P - np.outer(k, Pa)
        self.updates += 1

    def remove(self, i: int) -> bool:
        a = self.A[i]
        Pa = self.P @ a
        den = 1.0 - a @ Pa
        if den < 1e-8:
            return False
        P = self.P + np.outer(Pa, Pa) / den
        self.b = self.b - (P @ a) * (self.y[i] - a @ self.b)
        self.P = P
        self.updates += 1
        return True

    def move(self, new_idx: np.ndarray, refactor_every: int) -> np.ndarray:
        """Make the subset the units ``new_idx`` (one more than now); returns those entering."""
        enter = new_idx[~self.ins[new_idx]]
        leave = np.empty(0, dtype=np.intp)
        if enter.size > 1:
            new = np.zeros(self.ins.size, dtype=bool)
            new[new_idx] = True
            leave = np.flatnonzero(self.ins & ~new)
        self.ins[enter] = True
        self.ins[leave] = False
        self.insf[enter] = 1.0
        self.insf[leave] = 0.0
        self.penalty[enter] = 1e300
        self.penalty[leave] = 0.0
        for i in enter:
            self.add(int(i))
        ok = True
        for i in leave:
            if not self.remove(int(i)):
                ok = False
                break
        if not ok or self.updates >= refactor_every:
            self.refactor()
        return enter

    def grow(self, e2: np.ndarray, refactor_every: int) -> int | None:
        """The usual step without interchange, at a fraction of :meth:`move`'s cost: if the k
        units inside and the best unit outside are the k + 1 smallest of ``e2`` (every unit
        inside is below the second best outside, strictly, so that ties take the general
        path), add that unit and return it; else return None and leave the subset as it is."""
        out = e2 + self.penalty
        j = int(np.argmin(out))
        out[j] = np.inf
        if not (e2 * self.insf).max() < out.min():
            return None
        self.ins[j] = True
        self.insf[j] = 1.0
        self.penalty[j] = 1e300
        self.add(j)
        if self.updates >= refactor_every:
            self.refactor()
        return j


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
    hooks: ModelHooks = NO_HOOKS,
    seed: int | None = 0,
) -> RobustResult:
    """Forward Search with FSR's envelopes and signal rules; see the module docstring.

    ``start`` may also be the initial subset itself (indices or a boolean mask: FSDA's ``bsb``),
    e.g. the best elemental subset of a nonlinear model's own LMS; ``init`` is then at least its
    size. ``hooks`` (:class:`~tmmkit.robust.hooks.ModelHooks`): ``linearise`` re-linearises a
    nonlinear model (A, y are its linearisation at the start), ``unit_valid`` restricts the
    search to the units admissible under the start fit; units not admissible under it or under
    the final estimate are outliers (``extras["inadmissible"]``).
    """
    A, y = check_design(A, y)
    m, n = A.shape
    sw = np.sqrt(check_weights(weights, m, zero_allowed=False))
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
                  exhaustive_limit=exhaustive_limit, refactor_every=refactor_every, seed=seed)
    if hooks.unit_valid is None:
        return _search(A, y, sw, start, given, m0, init, hooks, **search)
    # the search runs over the units admissible under the start fit
    ins0, x0 = _start_fit(A * sw[:, None], y * sw, start, given, m0, n, h, n_subsets,
                          exhaustive_limit, seed)
    keep = np.flatnonzero(hooks.valid_units(x0, m))
    if keep.size < n + 3:
        raise InputError(f"the Forward Search needs n + 3 = {n + 3} admissible units, "
                         f"{keep.size} are")
    lin = hooks.linearise
    sub = replace(hooks, unit_valid=None,
                  linearise=None if lin is None else lambda x: tuple(a[keep] for a in lin(x)))
    pos = np.searchsorted(keep, ins0[np.isin(ins0, keep)])
    res = _search(A[keep], y[keep], sw[keep], "given", pos if pos.size >= n else None,
                  None, init, sub, **search)
    bad = ~hooks.valid_units(res.params, m)
    bad[np.setdiff1d(np.arange(m), keep)] = True
    outliers = bad.copy()
    outliers[keep] |= res.outliers
    ex = dict(res.extras)
    ex["entry_order"] = keep[ex["entry_order"]]
    ex["start_subset"] = keep[ex["start_subset"]]
    ex["inadmissible"] = np.flatnonzero(bad)
    residuals = np.full(m, np.nan)
    residuals[keep] = res.residuals
    if lin is None:
        residuals = y - A @ res.params
    return RobustResult(method=res.method, params=res.params, residuals=residuals,
                        weights=(~outliers).astype(float), outliers=outliers, scale=res.scale,
                        iterations=res.iterations, converged=res.converged, extras=ex,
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


def _search(A, y, sw, start, given, m0, init, hooks, *, rule, t_prob, h, n_subsets,
            exhaustive_limit, refactor_every, seed) -> RobustResult:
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
    every = int(hooks.relinearise_every)

    def relinearise(x):
        Al, yl = hooks.linearise(x)
        Al, yl = check_design(Al, yl)
        return Al * sw[:, None], yl * sw

    ks = np.arange(k0, m + 1)
    coefs = np.empty((ks.size, n))
    s2 = np.full(ks.size, np.nan)
    rmin = np.full(m - init, np.nan)
    entered = np.full(m, k0, dtype=np.intp)
    entered[~ins] = m + 1
    # leverages a_i' P a_i as one matrix-vector product with the products a_ij a_il (j <= l)
    ju, lu = np.triu_indices(n)
    twice = np.where(ju == lu, 1.0, 2.0)
    quad = AF = None
    for j, k in enumerate(ks):
        if hooks.linearise is not None and j > 0 and j % every == 0:
            Aw, yw = relinearise(fit.b)
            fit.A, fit.y = Aw, yw
            fit.refactor()
            quad = None
        if quad is None:
            quad = Aw[:, ju] * Aw[:, lu] if m * ju.size <= 20_000_000 else False
            AF = np.asfortranarray(Aw)
        b = fit.b
        coefs[j] = b
        e = yw - AF @ b
        e2 = np.square(e, out=e)
        if k > n:
            s2[j] = np.dot(e2, fit.insf) / (k - n)
        if init <= k < m and s2[j] > 0:
            if quad is not False:
                lev = quad @ (fit.P[ju, lu] * twice)
            else:
                lev = np.einsum("ij,ij->i", Aw @ fit.P, Aw)
            lev += 1.0
            d = np.divide(e2, lev, out=lev)
            d += fit.penalty
            rmin[k - init] = np.sqrt(d.min() / s2[j])
        if k < m:
            j_new = fit.grow(e2, refactor_every)
            if j_new is not None:
                entered[j_new] = k + 1
            else:
                enter = fit.move(_smallest(e2, k + 1), refactor_every)
                entered[enter] = k + 1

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
        extras={
            "monitoring": np.column_stack([mgrid, rmin]),
            "envelopes": {q: env[:, i] for i, q in enumerate(QUANTILES)},
            "entry_order": np.argsort(entered, kind="stable"),
            "coef_trajectory": np.column_stack([ks[sel], coefs[sel]]),
            "scale_trajectory": np.column_stack([ks[sel], np.sqrt(s2[sel])]),
            "signal_m": sig.signal_m,
            "stop_m": stop,
            "init": init,
            "reason": sig.reason,
            "rule": rule,
            "start": start,
            "start_subset": ins0,
        },
    ).with_inference(inlier_covariance(Aw, yw, params, ~outliers))


def plot_monitoring(result: RobustResult, path: str | Path) -> Path:
    """Draw r_min(k) with its envelopes (Agg backend) into ``path``; returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mon = np.asarray(result.extras["monitoring"])
    fig, ax = plt.subplots(figsize=(7, 4))
    for q, env in result.extras["envelopes"].items():
        ax.plot(mon[:, 0], env, "--", lw=1, label=f"{100 * q:g} %")
    ax.plot(mon[:, 0], mon[:, 1], "k-", lw=1.5, label="r_min")
    if result.extras.get("signal_m") is not None:
        ax.axvline(result.extras["signal_m"], color="r", lw=0.8, label="signal")
    ax.set_xlabel("subset size k")
    ax.set_ylabel("minimum deletion residual")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
