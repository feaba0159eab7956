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


def prepare_weights(weights: np.ndarray | None, m: int) -> np.ndarray:
    """A priori weights p (m,), checked: finite, >= 0, at least one positive. Default ones."""
    if weights is None:
        return np.ones(m)
    p = np.asarray(weights, dtype=float)
    if p.shape != (m,) or not np.all(np.isfinite(p)) or np.any(p < 0):
        raise InputError(f"weights must be {m} non-negative finite values")
    return p


def check_inputs(
    A: np.ndarray, y: np.ndarray, weights: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate A, y (via :func:`check_design`) and the a priori weights; returns (A, y, p)."""
    A, y = check_design(A, y)
    p = prepare_weights(weights, A.shape[0])
    if int((p > 0).sum()) < A.shape[1]:
        raise InputError(
            f"fewer observations with non-zero weight ({int((p > 0).sum())}) than unknowns "
            f"({A.shape[1]})"
        )
    return A, y, p


def check_iteration_options(tol: float, max_iter: int) -> None:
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
    scale : re-estimated at every step from the standardised residuals sqrt(p) e of the
        observations with p > 0: ``"mad"`` (eq 3, about the median), ``"mad0"`` (about zero,
        MASS::rlm), ``"rlm"`` (MAD0 with rlm's rounded 0.6745, to replay rlm's iterates) or a
        callable; or a positive number: a FIXED scale (the M-step of MM).
    leverage : fixed leverage weights l_i (Mallows GM), default ones; or a callable
        l(w) of the previous step's total weights w (the thesis's Mallows recomputes the
        redundancy numbers from the current weights at every step).
    x0 : start; default the weighted least-squares fit (P0 = a priori weights).
    criterion : ``"scale-params"`` or ``"residuals"`` (see the module docstring).
    """
    check_iteration_options(tol, max_iter)
    if criterion not in CRITERIA:
        raise InputError(f"unknown criterion {criterion!r}; expected one of {', '.join(CRITERIA)}")
    sqrt_p = np.sqrt(p)
    lev_of = leverage if callable(leverage) else None
    lev = np.ones_like(p) if leverage is None or lev_of is not None else leverage
    w = p
    fixed = not (isinstance(scale, str) or callable(scale))
    if fixed and not (np.isfinite(scale) and scale > 0):
        raise InputError(f"a fixed scale must be a positive number, got {scale!r}")
    x = wls(A, y, p) if x0 is None else np.asarray(x0, dtype=float)
    e = y - A @ x
    ztol = zero_tolerance(y, sqrt_p)
    s_prev = float(scale) if fixed else weighted_scale(e, sqrt_p, scale, ztol)
    converged = False
    reason = f"no convergence in {max_iter} iterations (tol {tol:g})"
    it = 0
    s = s_prev
    step_weights = np.ones_like(e)
    for it in range(1, int(max_iter) + 1):  # noqa: B007 - `it` is reported
        s = float(scale) if fixed else weighted_scale(e, sqrt_p, scale, ztol)
        if not s > 0:
            # an exact fit of at least half the data: nothing left to reweight
            converged = True
            break
        u = sqrt_p * e / s
        step_weights = omega(u)
        if lev_of is not None:
            lev = lev_of(w)
        w = p * lev * step_weights
        try:
            x_new = wls(A, y, w)
        except SingularMatrixError:
            # the robust weights zeroed too many observations: keep the last fit, not converged
            reason = "the weighted normal matrix became singular (too many zero weights)"
            break
        e_new = y - A @ x_new
        if criterion == "residuals":
            done = np.linalg.norm(e_new - e) <= tol * max(np.linalg.norm(e), 1e-10)
        else:
            dx = np.linalg.norm(x_new - x) / max(np.linalg.norm(x_new), 1e-300)
            ds = abs(s - s_prev) / s_prev if s_prev > 0 else 0.0
            done = dx <= tol and ds <= tol
        x, e, s_prev = x_new, e_new, s
        if done:
            converged = True
            break
    if not converged:
        warnings.warn(
            f"{method}: {reason}",
            ConvergenceWarning,
            stacklevel=3,
        )
    if s > 0:
        u = sqrt_p * e / s
        rw = omega(u)
    else:  # exact fit: more than half the residuals are zero; the others are outliers
        r0 = snap_zero(sqrt_p * e, ztol)
        u = np.where(r0 != 0, np.copysign(np.inf, r0), 0.0)
        rw = np.where(r0 != 0, 0.0, 1.0)
    return IRLSOutcome(
        params=x,
        residuals=e,
        u=u,
        robust_weights=rw,
        total_weights=p * lev * rw,
        step_weights=step_weights,
        scale=float(s),
        iterations=it,
        converged=converged,
    )
