"""Rauch-Tung-Striebel smoothing of a Gaussian filter run (thesis eq 32-34; Särkkä 2008 for the
unscented form).

With C_{k+1} = cov(x_k, x_{k+1|k}) kept by the forward pass (P F' for the EKF, the sigma-point
cross-covariance for the UKF), the gain is B_k = C_{k+1} P_{k+1|k}^-1 and

    x_k|N = x_k|k + B_k (x_k+1|N - x_k+1|k),   P_k|N = P_k|k + B_k (P_k+1|N - P_k+1|k) B_k'.

For the EKF this is eq 32-34 exactly (B = P F' P_pred^-1); for the UKF it is the unscented RTS
smoother (URTS). The per-step Q and the true predicted mean of each step are used (FilterPy's
UKF smoother uses one Q; its KF smoother re-predicts with F x). Heading differences are wrapped.
All gains are computed in one batched solve.
"""

from __future__ import annotations

import numpy as np

from tmmkit.errors import InputError, NumericalError
from tmmkit.filters.result import FilterResult
from tmmkit.motion.angles import wrap, wrap_float


def _gains(P_pred: np.ndarray, cross: np.ndarray) -> np.ndarray:
    """The smoother gains B = C P_pred^-1 of a stack of steps (one batched solve)."""
    try:
        return np.swapaxes(np.linalg.solve(P_pred, np.swapaxes(cross, -1, -2)), -1, -2)
    except np.linalg.LinAlgError:
        raise NumericalError("smoother: a predicted covariance is singular") from None


def _step(x, P, B, x_pred_next, P_pred_next, x_next, P_next, heading: list[int]):
    """One RTS step (module docstring): (x_k|N, P_k|N) from the step's filtered state, gain and
    the next event's prediction and smoothed state; the heading difference wrapped as one float
    (:func:`tmmkit.motion.angles.wrap_float`)."""
    d = x_next - x_pred_next
    for i in heading:
        d[i] = wrap_float(float(d[i]))
    Pk = P + B @ (P_next - P_pred_next) @ B.T
    return x + B @ d, 0.5 * (Pk + Pk.T)


def rts_backward(x, P, x_pred, P_pred, cross, angle, after=None) -> tuple[np.ndarray, np.ndarray]:
    """The RTS recursion (module docstring) over events 0..K-1 of one run or window; returns
    (x_smooth, P_smooth), headings wrapped at the state indices ``angle``.

    ``after``: (x_k+1|N, P_k+1|N, x_k+1|k, P_k+1|k, C_k+1) of the event following the last one
    (the first event of the next window, :mod:`tmmkit.filters.windowed`); None: the last event
    is its own smoothed state (the end of the drive)."""
    K = x.shape[0]
    xs = x.copy()
    Ps = P.copy()
    xp, Pp = x_pred[1:], P_pred[1:]
    B = _gains(Pp, cross[1:])
    heading = [int(i) for i in angle]
    if after is None:
        x_next, P_next = xs[K - 1], Ps[K - 1]
    else:  # the last event's step, with the next window's first event
        xs_n, Ps_n, xp_n, Pp_n, C_n = after
        B_n = _gains(Pp_n[None], C_n[None])[0]
        xs[K - 1], Ps[K - 1] = _step(x[K - 1], P[K - 1], B_n, xp_n, Pp_n, xs_n, Ps_n, heading)
        x_next, P_next = xs[K - 1], Ps[K - 1]
    for k in range(K - 2, -1, -1):
        xs[k], Ps[k] = _step(x[k], P[k], B[k], xp[k], Pp[k], x_next, P_next, heading)
        x_next, P_next = xs[k], Ps[k]
    if angle.size:
        xs[:, angle] = wrap(xs[:, angle])
    return xs, Ps


def rts_smooth(result: FilterResult) -> FilterResult:
    """Smooth a filter result in place (fills ``x_smooth``, ``P_smooth``) and return it."""
    if result.cross is None:
        raise InputError("smoother: the filter run kept no cross-covariances")
    result.x_smooth, result.P_smooth = rts_backward(
        result.x, result.P, result.x_pred, result.P_pred, result.cross,
        np.flatnonzero(result.angle_mask))
    return result
