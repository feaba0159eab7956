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

import math

import numpy as np

from tmmkit.errors import InputError, NumericalError
from tmmkit.filters.result import FilterResult
from tmmkit.motion.angles import INV_TWO_PI, TWO_PI, wrap


def rts_backward(x, P, x_pred, P_pred, cross, angle, after=None) -> tuple[np.ndarray, np.ndarray]:
    """The RTS recursion (module docstring) over events 0..K-1 of one run or window; returns
    (x_smooth, P_smooth), headings wrapped at the state indices ``angle``.

    ``after``: (x_k+1|N, P_k+1|N, x_k+1|k, P_k+1|k, C_k+1) of the event following the last one
    (the first event of the next window, :mod:`tmmkit.filters.windowed`); None: the last event
    is its own smoothed state (the end of the drive)."""
    K = x.shape[0]
    xs = x.copy()
    Ps = P.copy()
    xp, Pp, C = x_pred[1:], P_pred[1:], cross[1:]
    if after is not None:
        xs_n, Ps_n, xp_n, Pp_n, C_n = after
        xp, Pp, C = (np.concatenate([a, b[None]]) for a, b in ((xp, xp_n), (Pp, Pp_n), (C, C_n)))
    try:
        B = np.swapaxes(np.linalg.solve(Pp, np.swapaxes(C, -1, -2)), -1, -2)
    except np.linalg.LinAlgError:
        raise NumericalError("smoother: a predicted covariance is singular") from None
    Bt = np.swapaxes(B, -1, -2)
    last = K - 1 if after is not None else K - 2
    x_next, P_next = (xs_n, Ps_n) if after is not None else (xs[K - 1], Ps[K - 1])
    heading = [int(i) for i in angle]
    for k in range(last, -1, -1):
        d = x_next - xp[k]
        for i in heading:  # wrap() of one number: the same floating-point operations
            a = float(d[i])
            d[i] = a - TWO_PI * math.floor((a + math.pi) * INV_TWO_PI)
        Bk = B[k]
        xs[k] = x[k] + Bk @ d
        Pk = P[k] + Bk @ (P_next - Pp[k]) @ Bt[k]
        Ps[k] = 0.5 * (Pk + Pk.T)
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
