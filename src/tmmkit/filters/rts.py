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
from tmmkit.motion.angles import wrap


def smoother_gains(P_pred: np.ndarray, cross: np.ndarray) -> np.ndarray:
    """B_k = C_{k+1} P_{k+1|k}^-1 for k = 0..K-2, shape (K-1, n, n)."""
    try:
        return np.swapaxes(np.linalg.solve(P_pred[1:], np.swapaxes(cross[1:], -1, -2)), -1, -2)
    except np.linalg.LinAlgError:
        raise NumericalError("smoother: a predicted covariance is singular") from None


def rts_smooth(result: FilterResult) -> FilterResult:
    """Smooth a filter result in place (fills ``x_smooth``, ``P_smooth``) and return it."""
    if result.cross is None:
        raise InputError("smoother: the filter run kept no cross-covariances")
    x, P, xp, Pp = result.x, result.P, result.x_pred, result.P_pred
    K = x.shape[0]
    B = smoother_gains(Pp, result.cross)
    Bt = np.swapaxes(B, -1, -2)
    xs = x.copy()
    Ps = P.copy()
    angle = np.flatnonzero(result.angle_mask)
    for k in range(K - 2, -1, -1):
        d = xs[k + 1] - xp[k + 1]
        if angle.size:
            d[angle] = wrap(d[angle])
        xs[k] = x[k] + B[k] @ d
        Pk = P[k] + B[k] @ (Ps[k + 1] - Pp[k + 1]) @ Bt[k]
        Ps[k] = 0.5 * (Pk + Pk.T)
    if angle.size:
        xs[:, angle] = wrap(xs[:, angle])
    result.x_smooth = xs
    result.P_smooth = Ps
    return result
