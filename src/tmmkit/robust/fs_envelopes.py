"""Envelopes of the minimum deletion residual and FSR's signal rules (thesis 2.1.4).

Envelopes (Atkinson & Riani 2006, JCGS 15; Riani & Atkinson 2007, ADAC 1; FSDA's ``FSRenvmdr``):
for a subset of size m out of N, the minimum deletion residual among the N - m units outside is
the (m + 1)-th order statistic of N; its gamma-quantile is approximated through the equivalence of
order statistics with the incomplete beta (F) distribution,

    f = F^-1(1 - gamma; 2 (N - m), 2 (m + 1)),  q = (m + 1) / (m + 1 + (N - m) f),
    r_gamma(m, N) = |t^-1((1 + q) / 2; m - p)| / sqrt(c(m, N)),

with c(m, N) = 1 - 2 (N/m) a phi(a), a = Phi^-1((1 + m/N) / 2), the consistency correction for
the variance estimated on a truncated (central m of N) normal sample.

Signal rules: :func:`fsr_signal` reproduces FSDA's ``FSRcore`` (Riani, Atkinson & Cerioli 2009,
JRSS B 71, sect. 3, adapted to regression): stage 1 detects a signal (central part of the
search, m < N - [13 (N/200)^0.5]: three consecutive r_min above the 99.99 % envelope, or one
above 99.999 %, or one above the final 99 % value; final part: two consecutive above 99.9 % next
to one above 99 %, or one above 99.999 % or above the final 99 % value; the penultimate step above
99.9 %; the last above 99 %) and validates it (incontrovertible, peak followed by a dip below 1 %,
or not below the 1 % envelope for N = m + 1); stage 2 resuperimposes envelopes for
n* = m_dagger - 1, m_dagger, ... until r_min(m, n*) exceeds the 99 % envelope in one of the
last three steps, or the 99.9 % one before; stage 2a checks the homogeneity of the n* - 1 units.
The outliers are the units outside the subset of size n* - 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

QUANTILES = (0.01, 0.5, 0.99, 0.999, 0.9999, 0.99999)
"""The quantiles (as probabilities) of the envelopes reported by the Forward Search."""


def init_default(N: int, p: int) -> int:
    """FSDA's first monitored subset size: p + 1 below 40 units, else min(3p + 1, [(N + p + 1)/2])."""
    return p + 1 if N < 40 else min(3 * p + 1, (N + p + 1) // 2)


def _consistency(m: np.ndarray, N: int) -> np.ndarray:
    from scipy import special  # imported when used (the command line's start-up)

    a = special.ndtri(0.5 * (1.0 + m / N))
    return 1.0 - 2.0 * (N / m) * a * np.exp(-0.5 * a * a) / np.sqrt(2.0 * np.pi)


def mdr_envelopes(N: int, p: int, init: int, probs) -> np.ndarray:
    """Envelopes (len(m), len(probs)) of r_min(m, N) for m = init ... N - 1 (module doc).

    q = (m + 1) / (m + 1 + (N - m) f) with f the F quantile is the gamma-quantile of
    Beta(m + 1, N - m) (the (m + 1)-th of N uniform order statistics), computed as such.
    """
    from scipy import special  # imported when used (the command line's start-up)

    probs = np.atleast_1d(np.asarray(probs, dtype=float))
    m = np.arange(init, N, dtype=float)[:, None]
    q = special.betaincinv(m + 1.0, N - m, probs[None, :])
    t = np.abs(special.stdtrit(m - p, 0.5 * (1.0 + q)))
    return t / np.sqrt(_consistency(m, N))


def mdr_levels(r: np.ndarray, N, p: int, m: np.ndarray) -> np.ndarray:
    """Probability level G(r) of observed r_min(m, N): r > envelope_gamma(m, N) iff G(r) > gamma.

    The inverse of :func:`mdr_envelopes`, G = I_{2 T(r sqrt(c)) - 1}(m + 1, N - m), with T the
    Student t c.d.f. with m - p d.o.f. — monotone, and cheaper than the quantiles. ``N`` may be
    an array (one sample size per element).
    """
    from scipy import special  # imported when used (the command line's start-up)

    m = np.asarray(m, dtype=float)
    N = np.asarray(N, dtype=float)
    u = 2.0 * special.stdtr(m - p, np.asarray(r) * np.sqrt(_consistency(m, N))) - 1.0
    return special.betainc(m + 1.0, N - m, np.clip(u, 0.0, 1.0))


@dataclass
class FSRSignal:
    """Outcome of :func:`fsr_signal` (subset sizes m, not indices)."""

    signal_m: int | None
    """m_dagger, the subset size of the validated signal (None: no signal)."""
    stop_m: int
    """Size of the subset judged homogeneous (N if no signal); outliers are the units outside."""
    reason: str


FAST_RATIO = 0.6
"""Use the monotone shortcut of the resuperimposition when m_dagger - 1 >= FAST_RATIO N."""


def _resuperimpose(r, msteps, lo, mdag, N, p, init):
    """FSDA's stage 2 literally: n* = m_dagger - 1, ..., N; the first step m (from m_dagger - 1)
    above the 99 % envelope among the last three, or above 99.9 % before. -> (n*, index, level)."""
    nm = r.size
    ii, tr = lo, N
    for tr in range(mdag - 1, N + 1):
        L = min(tr - init, nm)
        if L <= lo:
            continue
        pos = np.arange(lo, L)
        Gc = mdr_levels(r[lo:L], tr, p, msteps[lo:L])
        hit = np.where(pos >= L - 3, Gc > 0.99, Gc > 0.999)
        if hit.any():
            ii = int(pos[np.argmax(hit)])
            return tr, ii, ("99%" if ii >= L - 3 else "99.9%")
        ii = L - 1
    return tr, ii, ""


def _resuperimpose_fast(r, msteps, lo, mdag, N, p, init):
    """Same result as :func:`_resuperimpose` in O(K log K) envelope evaluations instead of K^2/2.

    For m / n* above about 0.45 the envelope r_gamma(m, n*) decreases as n* grows (its minimum
    over n* lies at m / n* < 0.42 for the 99 and 99.9 % levels), so once step m exceeds the
    99.9 % envelope for some n* it does so for every larger n*. The first n* at which each step
    exceeds is then found by bisection; the final-three-steps rule (99 %) is evaluated for every
    n* in one vectorised call.
    Used only when m_dagger - 1 >= FAST_RATIO N, where every m / n* met is at least 0.6.
    """
    nm = r.size
    rows = np.arange(lo, nm)
    first_tr = np.full(rows.size, N + 1)
    if rows.size:
        start = np.maximum(mdag - 1, msteps[rows] + 4)
        ok = start <= N
        at_n = np.zeros(rows.size, dtype=bool)
        at_n[ok] = mdr_levels(r[rows[ok]], N, p, msteps[rows[ok]]) > 0.999
        cand = np.flatnonzero(ok & at_n)
        a = start[cand].astype(float)
        b = np.full(cand.size, float(N))
        while cand.size and np.any(b - a > 0):
            mid = np.floor(0.5 * (a + b))
            live = b > a
            hit = np.zeros(cand.size, dtype=bool)
            hit[live] = mdr_levels(r[rows[cand[live]]], mid[live], p, msteps[rows[cand[live]]]) > 0.999
            b = np.where(live & hit, mid, b)
            a = np.where(live & ~hit, mid + 1, a)
        first_tr[cand] = b.astype(int)
    # every n* at once: the 99.9 % rule holds at n* for a step m < L - 3 exceeding it at n*,
    # the 99 % rule for one of the last three steps L - 3 ... L - 1 (L = n* - init)
    trs = np.arange(mdag - 1, N + 1)
    L = np.minimum(trs - init, nm)
    live = L > lo
    trs, L = trs[live], L[live]
    tr999 = np.maximum(first_tr, rows + init + 4)  # first n* with the row exceeding and m < L - 3
    cand999 = np.flatnonzero(tr999 <= N)
    tr_a = int(tr999[cand999].min()) if cand999.size else N + 1
    last = L[:, None] - 3 + np.arange(3)[None, :]
    ok = last >= lo
    safe = np.where(ok, last, lo)
    g = ok & (mdr_levels(r[safe], trs[:, None], p, msteps[safe]) > 0.99)
    hit = np.flatnonzero(g.any(axis=1))
    tr_b = int(trs[hit[0]]) if hit.size else N + 1
    if tr_a <= tr_b and tr_a <= N:
        return tr_a, int(rows[cand999][tr999[cand999] <= tr_a].min()), "99.9%"
    if tr_b <= N:
        return tr_b, int(safe[hit[0]][np.argmax(g[hit[0]])]), "99%"
    return N, nm - 1, ""


def fsr_signal(
    mdr: np.ndarray, N: int, p: int, init: int, *, fast: bool = True
) -> FSRSignal:
    """FSR's two-stage rule on r_min(m, N), m = init ... N - 1 (``mdr`` in that order).

    Exceedances are tested in probability space (:func:`mdr_levels`), which is exact and lets
    the resuperimposition of envelopes for n* = m_dagger - 1 ... N cost O(N) per n*.
    """
    r = np.asarray(mdr, dtype=float)
    nm = r.size
    if nm < 4:
        return FSRSignal(None, N, "too few monitored steps for the signal rules")
    msteps = np.arange(init, N)
    G = mdr_levels(r, N, p, msteps)
    final99 = float(mdr_envelopes(N, p, N - 1, [0.99])[0, 0])
    no_false = int(np.sum(G > 0.9999)) >= 10
    istep = N - int(np.floor(13.0 * np.sqrt(N / 200.0)))
    signal = False
    i = -1
    reason = ""
    for i in range(2, nm):
        m = int(msteps[i])
        if m < istep and i + 1 < nm:
            triple = G[i - 1] > 0.9999 and G[i] > 0.9999 and G[i + 1] > 0.9999
            if triple or r[i] > final99 or G[i] > 0.99999:
                signal = True
                reason = f"r_min({m},{N}) " + (
                    "> 99.999%" if G[i] > 0.99999 else "and neighbours > 99.99%" if triple
                    else "> final 99% value"
                )
                if r[i] > final99:
                    no_false = True
        elif i < nm - 2:
            c1 = G[i] > 0.999 and G[i + 1] > 0.999 and G[i - 1] > 0.99
            c2 = G[i - 1] > 0.999 and G[i] > 0.999 and G[i + 1] > 0.99
            if c1 or c2 or r[i] > final99 or G[i] > 0.99999:
                signal = True
                no_false = True
                reason = f"final part: r_min({m},{N}) exceedance"
        elif i == nm - 2 and (G[i] > 0.999 or r[i] > final99):
            signal = True
            reason = f"penultimate step: r_min({m},{N}) > 99.9%"
        elif i == nm - 1 and G[i] > 0.99:
            signal = True
            reason = f"last step: r_min({m},{N}) > 99%"
        if signal:
            mdag = m
            if m < N - 2:
                if i + 1 < nm and G[i] > 0.99999 and G[i - 1] > 0.99999 and G[i + 1] > 0.99999:
                    no_false = True
            else:
                no_false = True
            tail = slice(i + 1, min(nm, i + 32)) if nm > mdag - init + 31 else slice(i + 1, nm)
            if np.sum(G[tail] < 0.01) >= 2:
                no_false = True
            if not no_false and mdr_levels(r[i : i + 1], mdag + 1, p, msteps[i : i + 1])[0] >= 0.01:
                no_false = True
            if no_false:
                break
    if not signal or not no_false:
        return FSRSignal(None, N, "no signal")
    mdag = int(msteps[i])
    lo = max(i - 1, 0)
    if fast and (mdag - 1) >= FAST_RATIO * N:
        tr, ii, level = _resuperimpose_fast(r, msteps, lo, mdag, N, p, init)
    else:
        tr, ii, level = _resuperimpose(r, msteps, lo, mdag, N, p, init)
    if level:
        reason += f"; stop: r_min({msteps[ii]},{tr}) > {level}"
    L = min(tr - init, nm)
    if msteps[ii] < tr - 1 and ii + 1 < L:
        below = mdr_levels(r[ii + 1 : L], tr, p, msteps[ii + 1 : L]) < 0.01
        if below.any():
            gfind = msteps[ii + 1 : L][below]
            if gfind.size == 1:
                tr = int(gfind[0])
            elif gfind[0] - init >= i + 1:
                seg = slice(i, gfind[0] - init)
                tr = int(msteps[seg][np.argmax(r[seg])])
            else:
                tr = mdag
            tr += 1
            reason += "; two overlapping groups: maximum criterion"
    return FSRSignal(mdag, tr - 1, reason)


def t_signal(mdr: np.ndarray, N: int, p: int, init: int, prob: float = 0.999) -> FSRSignal:
    """The thesis's rule: first m with r_min(m) > t_prob(m - p - 1 d.o.f.); clean subset = m."""
    from scipy import stats  # imported when used (the command line's start-up)

    m = np.arange(init, N)
    dof = m - p - 1
    thr = np.where(dof > 0, stats.t.ppf(prob, np.maximum(dof, 1)), np.inf)
    hit = np.flatnonzero(np.asarray(mdr) > thr)
    if hit.size == 0:
        return FSRSignal(None, N, "no exceedance of the Student t threshold")
    k = int(m[hit[0]])
    return FSRSignal(k, k, f"r_min({k}) > t_{prob}({k - p - 1})")
