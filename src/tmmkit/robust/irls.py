"""The iteratively reweighted least-squares (IRLS) engine shared by the M-type estimators.

Model y = A x + e with a priori weights p_i (thesis 2, eq 2-3). Observations are standardised
with their a priori weight, so with sigma_i = 1 / sqrt(p_i):

    u_i = sqrt(p_i) e_i / S                       (eq 2, robust standardised residual)
    w_i = p_i * l_i * omega(u_i)                  (total weight of the next WLS step)

where omega(u) = psi(u)/u is the robust weight function, l_i an optional fixed leverage weight
(Mallows GM) and S the robust scale of the standardised residuals sqrt(p) e (in the units of y
for unit weight), either re-estimated at every step (eq 3, MAD) or held fixed (MM).

One iteration, in the order of MASS::rlm (Venables & Ripley 2002, sec 8.3):
  1. S_k = scale(sqrt(p) e_{k-1})        (unless fixed)
  2. u = sqrt(p) e_{k-1} / S_k,  w = p l omega(u)
  3. x_k = (A' W A)^-1 A' W y,  e_k = y - A x_k
Stopping rule, ``criterion="scale-params"`` (default): the relative change of the scale,
|S_k - S_{k-1}| / S_{k-1}, and of the parameters, ||x_k - x_{k-1}|| / max(||x_k||, tiny), are
both <= ``tol`` (the thesis stops on the absolute change of S, 0.01 in its units; here it is
relative and configurable). ``criterion="residuals"`` is MASS::rlm's rule (``test.vec =
"resid"``): ||e_k - e_{k-1}|| / ||e_{k-1}|| <= tol (rlm: acc = 1e-4, maxit = 20). After ``max_iter``
steps without meeting it, or when the robust weights leave a singular normal matrix, the result
(the last fit) carries ``converged=False`` and a :class:`ConvergenceWarning` is issued; no
exception.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from tmmkit.adjustment.gauss_markov import check_design, wls
from tmmkit.errors import InputError, SingularMatrixError
from tmmkit.robust.scale import robust_scale
from tmmkit.robust.weights import check_weights

WeightFunction = Callable[[np.ndarray], np.ndarray]
"""omega(u) = psi(u)/u, vectorised over the standardised residuals u."""


CRITERIA = ("scale-params", "residuals")
RLM_SCALE = "rlm"
"""MAD about zero with MASS::rlm's rounded constant: median(|e|) / 0.6745 (MAD0 uses 0.67449)."""


class ConvergenceWarning(UserWarning):
    """An iterative robust estimator stopped at ``max_iter`` before meeting its tolerance."""


@dataclass
class IRLSOutcome:
    """What :func:`irls` returns; residuals e = y - A x in the units of y."""

    params: np.ndarray
    residuals: np.ndarray
    u: np.ndarray
    """Robust standardised residuals sqrt(p) e / S of the final fit (eq 2)."""
    robust_weights: np.ndarray
    """omega(u) of the final fit (without a priori and leverage weights), in [0, 1]."""
    total_weights: np.ndarray
    """p * l * omega(u) recomputed at the final fit."""
    step_weights: np.ndarray
    """omega(u) used in the last WLS step (from the previous residuals; MASS::rlm's ``w``)."""
    scale: float
    iterations: int
    converged: bool


def check_inputs(
    A: np.ndarray, y: np.ndarray, weights: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate A, y (via :func:`check_design`) and the a priori weights; returns (A, y, p)."""
    A, y = check_design(A, y)
    p = check_weights(weights, A.shape[0])
    if int((p > 0).sum()) < A.shape[1]:
        raise InputError(
            f"fewer observations with non-zero weight ({int((p > 0).sum())}) than unknowns "
            f"({A.shape[1]})"
        )
    return A, y, p


def check_iteration_options(tol: float, max_iter: int) -> None:
    """Refuse iteration options that cannot stop an iteration.

    Parameters
    ----------
    tol : float
        Convergence tolerance (relative change of the estimate); must be finite and > 0.
    max_iter : int
        Iteration limit; a positive integer.

    Raises
    ------
    tmmkit.errors.InputError
        When either is out of range (the CLI's exit code 2).
    """
    if not (np.isfinite(tol) and tol > 0):
        raise InputError(f"tol must be a positive number, got {tol!r}")
    if int(max_iter) != max_iter or max_iter < 1:
        raise InputError(f"max_iter must be a positive integer, got {max_iter!r}")


ZERO_RTOL = 1e-10
"""Residuals below ZERO_RTOL * max|sqrt(p) y| are rounding noise: treated as exact zeros."""


def zero_tolerance(y: np.ndarray, sqrt_p: np.ndarray | None = None) -> float:
    """Absolute size below which a (standardised) residual counts as exactly zero."""
    z = np.abs(y) if sqrt_p is None else np.abs(sqrt_p * y)
    return ZERO_RTOL * float(z.max()) if z.size else 0.0


def snap_zero(r: np.ndarray, zero_tol: float) -> np.ndarray:
    """r with the entries |r| <= zero_tol set to 0 (so an exact fit gives a zero scale)."""
    return np.where(np.abs(r) <= zero_tol, 0.0, r)


def weighted_scale(
    e: np.ndarray,
    sqrt_p: np.ndarray,
    kind: str | Callable[[np.ndarray], float],
    zero_tol: float = 0.0,
) -> float:
    """Robust scale (``mad``/``mad0``) of the standardised residuals of observations with p > 0."""
    used = sqrt_p > 0
    r = snap_zero((sqrt_p * e)[used], zero_tol)
    if callable(kind):
        return float(kind(r))
    if kind == RLM_SCALE:
        return float(np.median(np.abs(r)) / 0.6745)
    return robust_scale(r, kind)


SIMULTANEOUS_STEPS = 50
"""WLS solves of the plain simultaneous iteration before the scale equation is solved instead."""
SCALE_STEP_CLAMP = 10.0
"""A trial scale step stays within [S / SCALE_STEP_CLAMP, S * SCALE_STEP_CLAMP]."""


class _Budget(Exception):
    """The WLS-solve budget ``max_iter`` ran out (internal control flow)."""


@dataclass
class _Fit:
    x: np.ndarray
    e: np.ndarray
    w: np.ndarray
    """Total weights p * l * omega(u) of the last WLS step."""
    step_weights: np.ndarray


class _Engine:
    """The fixed-scale M-step and its bookkeeping (WLS solves counted against ``max_iter``)."""

    def __init__(self, A, y, omega, p, leverage, tol, max_iter):
        self.A, self.y, self.omega, self.p = A, y, omega, p
        self.sqrt_p = np.sqrt(p)
        self.lev_of = leverage if callable(leverage) else None
        self.lev = np.ones_like(p) if leverage is None or self.lev_of is not None else leverage
        self.tol, self.max_iter = tol, int(max_iter)
        self.solves = 0
        self.inner_ok = True

    def step(self, fit: _Fit, s: float) -> _Fit:
        """One IRLS step at scale s: weights from the residuals of ``fit``, then WLS."""
        if self.solves >= self.max_iter:
            raise _Budget
        sw = self.omega(self.sqrt_p * fit.e / s)
        if self.lev_of is not None:
            self.lev = self.lev_of(fit.w)
        w = self.p * self.lev * sw
        self.solves += 1
        x = wls(self.A, self.y, w)  # SingularMatrixError propagates
        return _Fit(x, self.y - self.A @ x, w, sw)

    def m_step(self, fit: _Fit, s: float) -> _Fit:
        """The M-estimate at the FIXED scale s, by IRLS from ``fit`` until the standardised
        fitted values move by at most tol * s (a descent method for psi(u)/u non-increasing in
        |u|, as Huber, Hampel and bisquare: it cannot cycle)."""
        for _ in range(self.max_iter):
            new = self.step(fit, s)
            moved = float(np.max(np.abs(self.sqrt_p * (new.e - fit.e)), initial=0.0))
            fit = new
            if moved <= self.tol * s:
                return fit
        self.inner_ok = False  # pragma: no cover - the budget is checked in step()
        return fit


def irls(
    A: np.ndarray,
    y: np.ndarray,
    omega: WeightFunction,
    *,
    p: np.ndarray,
    scale: str | float | Callable[[np.ndarray], float] = "mad",
    leverage: np.ndarray | Callable[[np.ndarray], np.ndarray] | None = None,
    x0: np.ndarray | None = None,
    tol: float = 1e-8,
    max_iter: int = 500,
    method: str = "irls",
    criterion: str = "scale-params",
) -> IRLSOutcome:
    """Iteratively reweighted least squares (see the module docstring for the algorithm).

    Parameters
    ----------
    A, y, p : checked design (m, n), observations (m,), a priori weights (m,).
    omega : robust weight function psi(u)/u.
    scale : re-estimated from the standardised residuals sqrt(p) e of the observations with
        p > 0: ``"mad"`` (eq 3, about the median), ``"mad0"`` (about zero, MASS::rlm), ``"rlm"``
        (MAD0 with rlm's rounded 0.6745, to replay rlm's iterates) or a callable; or a positive
        number: a FIXED scale (the M-step of MM).
    leverage : fixed leverage weights l_i (Mallows GM), default ones; or a callable
        l(w) of the previous step's total weights w (the thesis's Mallows recomputes the
        redundancy numbers from the current weights at every step).
    x0 : start; default the weighted least-squares fit (P0 = a priori weights).
    tol : relative tolerance on the scale and on the standardised fitted values.
    max_iter : budget of weighted least-squares solves.
    criterion : ``"scale-params"`` (the scale equation solved by bracketing, default) or
        ``"residuals"`` (MASS::rlm's simultaneous iteration; see the module docstring).
    """
    check_iteration_options(tol, max_iter)
    if criterion not in CRITERIA:
        raise InputError(f"unknown criterion {criterion!r}; expected one of {', '.join(CRITERIA)}")
    fixed = not (isinstance(scale, str) or callable(scale))
    if fixed and not (np.isfinite(scale) and scale > 0):
        raise InputError(f"a fixed scale must be a positive number, got {scale!r}")
    eng = _Engine(A, y, omega, p, leverage, tol, max_iter)
    x = wls(A, y, p) if x0 is None else np.asarray(x0, dtype=float)
    start = _Fit(x, y - A @ x, p, np.ones_like(p))
    ztol = zero_tolerance(y, eng.sqrt_p)
    reason = None
    if not fixed:
        fit, s, done, reason = _simultaneous(eng, start, scale, ztol, criterion)
        if done or criterion == "residuals" or reason is not None:
            return _outcome(eng, fit, s, ztol, method, reason)
    else:
        fit, s = start, float(scale)
    try:
        if fixed:
            fit = eng.m_step(start, s)
        else:  # slow or cycling: solve the scale equation from where the iteration is
            fit, s = _solve_scale_equation(eng, fit, s, scale, ztol)
    except _Budget:
        reason = f"no convergence in {max_iter} weighted least-squares solves (tol {tol:g})"
    except SingularMatrixError:
        reason = "the weighted normal matrix became singular (too many zero weights)"
    except _NoRoot as exc:
        fit, s = exc.fit, exc.s
        reason = str(exc)
    return _outcome(eng, fit, s, ztol, method, reason)


class _NoRoot(Exception):
    """The scale equation changes sign without a root (a jump of a redescending M-step)."""

    def __init__(self, message: str, fit: _Fit, s: float):
        super().__init__(message)
        self.fit, self.s = fit, s


def _solve_scale_equation(
    eng: _Engine, start: _Fit, s0: float, kind, ztol: float
) -> tuple[_Fit, float]:
    """The self-consistent scale S* = scale(e(S*)), e(S) the residuals of the M-step at fixed S.

    h(S) = scale(e(S)) - S is continuous where the M-step is (convex rho: always); h > 0 below
    a root, h < 0 above it. From S0 (the start's scale) the fixed-point steps S <- scale(e(S))
    (each a converged M-step, warm-started), lengthened 2x while h keeps its sign and clamped
    (SCALE_STEP_CLAMP), run until h changes sign; Brent's method (scipy.optimize.brentq) then
    finds the root in that bracket to ``tol`` relative. The trial scales move monotonically
    until the bracket, so there is no 2-cycle and no slow geometric tail. When a step leaves the scale at or below
    ``ztol`` (more than half the data fitted exactly), S* = 0: an exact fit, refitted on the
    observations it fits.
    """
    from scipy.optimize import brentq

    state = {"fit": start}

    def h(s: float) -> float:
        state["fit"] = eng.m_step(state["fit"], s)
        return weighted_scale(state["fit"].e, eng.sqrt_p, kind, ztol) - s

    lo = hi = None  # h(lo) > 0 > h(hi)
    s, mult = s0, 1.0
    while True:
        hs = h(s)
        if abs(hs) <= eng.tol * s:
            return state["fit"], s
        if hs > 0:
            lo = s if lo is None else max(lo, s)
        else:
            hi = s if hi is None else min(hi, s)
        if lo is not None and hi is not None and lo < hi:
            break
        if s + hs <= ztol:
            return _exact_fit(eng, state["fit"], ztol), 0.0
        # the fixed-point step S + h(S), lengthened 2x each time h keeps its sign: the trial
        # scales move monotonically, so they cannot cycle, and reach a bracket in few steps
        s = float(np.clip(s + mult * hs, s / SCALE_STEP_CLAMP, s * SCALE_STEP_CLAMP))
        mult *= 2.0
    root = brentq(h, lo, hi, xtol=eng.tol * lo, rtol=max(eng.tol, 4 * np.finfo(float).eps))
    g = h(root) + root
    if abs(g - root) > max(10 * eng.tol, 1e-6) * root:
        raise _NoRoot(
            f"the scale equation has no root near S = {root:.6g} (the M-step jumps there: "
            f"scale of the residuals {g:.6g})",
            state["fit"],
            root,
        )
    return state["fit"], root


def _exact_fit(eng: _Engine, fit: _Fit, ztol: float) -> _Fit:
    """Refit by WLS on the observations that the (near-)exact fit leaves at |r| <= ztol, so
    their residuals are rounding noise; kept as it is if they do not determine the unknowns."""
    r = eng.sqrt_p * fit.e
    keep = (np.abs(r) <= max(ztol, 1e3 * ztol)) & (eng.p > 0)
    try:
        x = wls(eng.A, eng.y, np.where(keep, eng.p, 0.0))
    except SingularMatrixError:
        return fit
    return _Fit(x, eng.y - eng.A @ x, fit.w, fit.step_weights)


def _simultaneous(
    eng: _Engine, fit: _Fit, kind, ztol: float, criterion: str
) -> tuple[_Fit, float, bool, str | None]:
    """The plain iteration (MASS::rlm's order): scale, weights and WLS in turn.

    ``criterion="residuals"``: rlm's rule, for up to ``max_iter`` solves. ``"scale-params"``:
    relative changes of scale and parameters <= tol, for up to SIMULTANEOUS_STEPS solves (then
    the caller solves the scale equation). Returns (fit, scale, done, failure reason or None).
    """
    rlm = criterion == "residuals"
    steps = eng.max_iter if rlm else min(eng.max_iter, SIMULTANEOUS_STEPS)
    s_prev = s = weighted_scale(fit.e, eng.sqrt_p, kind, ztol)
    for _ in range(steps):
        s = weighted_scale(fit.e, eng.sqrt_p, kind, ztol)
        if not s > 0:  # an exact fit of at least half the data: nothing left to reweight
            return fit, 0.0, True, None
        try:
            new = eng.step(fit, s)
        except SingularMatrixError:
            return fit, s, False, "the weighted normal matrix became singular (too many zero weights)"
        if rlm:
            done = np.linalg.norm(new.e - fit.e) <= eng.tol * max(np.linalg.norm(fit.e), 1e-10)
        else:
            dx = np.linalg.norm(new.x - fit.x) / max(np.linalg.norm(new.x), 1e-300)
            done = dx <= eng.tol and abs(s - s_prev) <= eng.tol * s_prev
        fit, s_prev = new, s
        if done:
            return fit, s, True, None
    if rlm or eng.solves >= eng.max_iter:
        return fit, s, False, f"no convergence in {eng.max_iter} iterations (tol {eng.tol:g})"
    return fit, s, False, None


def _outcome(eng: _Engine, fit: _Fit, s: float, ztol: float, method: str, reason) -> IRLSOutcome:
    if reason is not None:
        warnings.warn(f"{method}: {reason}", ConvergenceWarning, stacklevel=4)
    if s > 0:
        u = eng.sqrt_p * fit.e / s
        rw = eng.omega(u)
    else:  # exact fit: more than half the residuals are zero; the others are outliers
        r0 = snap_zero(eng.sqrt_p * fit.e, ztol)
        u = np.where(r0 != 0, np.copysign(np.inf, r0), 0.0)
        rw = np.where(r0 != 0, 0.0, 1.0)
    lev = eng.lev_of(fit.w) if eng.lev_of is not None else eng.lev
    return IRLSOutcome(
        params=fit.x,
        residuals=fit.e,
        u=u,
        robust_weights=rw,
        total_weights=eng.p * lev * rw,
        step_weights=fit.step_weights,
        scale=float(s),
        iterations=eng.solves,
        converged=reason is None,
    )
