"""Rauch-Tung-Striebel smoothing of a Gaussian filter run (thesis eq 32-34; Särkkä 2008 for the
unscented form).

With C_{k+1} = cov(x_k, x_{k+1|k}) kept by the forward pass (P F' for the EKF, the sigma-point
cross-covariance for the UKF), the gain is B_k = C_{k+1} P_{k+1|k}^-1 and

    x_k|N = x_k|k + B_k (x_k+1|N - x_k+1|k),   P_k|N = P_k|k + B_k (P_k+1|N - P_k+1|k) B_k'.

For the EKF this is eq 32-34 exactly (B = P F' P_pred^-1); for the UKF it is the unscented RTS
smoother (URTS). The per-step Q and the true predicted mean of each step are used (FilterPy's
UKF smoother uses one Q; its KF smoother re-predicts with F x). Heading differences are wrapped.
All gains are computed in one batched solve (numpy); the backward recursion itself is one
compiled loop (:func:`rts_steps`, numba: about 1 s to compile on first use, cached).
"""

from __future__ import annotations

import numpy as np

from tmmkit._jit import jit
from tmmkit.errors import InputError, NumericalError
from tmmkit.filters.kernels import wrap_angle
from tmmkit.filters.result import FilterResult
from tmmkit.motion.angles import wrap


def _gains_t(P_pred: np.ndarray, cross: np.ndarray) -> np.ndarray:
    """The transposed smoother gains B' = P_pred^-1 C' of a stack of steps (one batched solve;
    C-contiguous, as :func:`rts_steps` reads them)."""
    try:
        return np.linalg.solve(P_pred, np.swapaxes(cross, -1, -2))
    except np.linalg.LinAlgError:
        raise NumericalError("smoother: a predicted covariance is singular") from None


@jit
def rts_steps(x, P, x_pred_next, P_pred_next, Bt, heading, x_next, P_next, xs, Ps):
    """The RTS steps (module docstring) k = L-1 .. 0 of L events, in place into ``xs``, ``Ps``
    (L, n) / (L, n, n): step k takes the filtered ``x[k]``, ``P[k]``, the gain ``Bt[k]'`` and the
    prediction ``x_pred_next[k]``, ``P_pred_next[k]`` of the event after k, whose smoothed state
    is (``x_next``, ``P_next``) for k = L-1 and (``xs[k+1]``, ``Ps[k+1]``) otherwise. The
    heading differences (state indices ``heading``) are wrapped to [-pi, pi) by
    :func:`tmmkit.filters.kernels.wrap_angle` (the operations of :func:`tmmkit.motion.angles.wrap`); P_k|N is symmetrised as 0.5 (P + P'). Products are
    plain sums in index order (numpy's BLAS sums in its own order: equal to rounding)."""
    L, n = x.shape
    d = np.empty(n)
    D = np.empty((n, n))
    M = np.empty((n, n))
    for k in range(L - 1, -1, -1):
        xn = x_next if k == L - 1 else xs[k + 1]
        Pn = P_next if k == L - 1 else Ps[k + 1]
        for i in range(n):
            d[i] = xn[i] - x_pred_next[k, i]
            for j in range(n):
                D[i, j] = Pn[i, j] - P_pred_next[k, i, j]
        for i in heading:
            d[i] = wrap_angle(d[i])
        for i in range(n):  # M = B_k (P_k+1|N - P_k+1|k)
            for j in range(n):
                s = 0.0
                for m in range(n):
                    s += Bt[k, m, i] * D[m, j]
                M[i, j] = s
        for i in range(n):  # D = P_k|k + M B_k'
            for j in range(n):
                s = 0.0
                for m in range(n):
                    s += M[i, m] * Bt[k, m, j]
                D[i, j] = P[k, i, j] + s
        for i in range(n):
            Ps[k, i, i] = D[i, i]
            for j in range(i):
                v = 0.5 * (D[i, j] + D[j, i])
                Ps[k, i, j] = v
                Ps[k, j, i] = v
        for i in range(n):
            s = 0.0
            for m in range(n):
                s += Bt[k, m, i] * d[m]
            xs[k, i] = x[k, i] + s


def rts_backward(x, P, x_pred, P_pred, cross, angle, after=None) -> tuple[np.ndarray, np.ndarray]:
    """The RTS recursion (module docstring, :func:`rts_steps`) over events 0..K-1 of one run or
    window; returns (x_smooth, P_smooth), headings wrapped at the state indices ``angle``.

    ``after``: (x_k+1|N, P_k+1|N, x_k+1|k, P_k+1|k, C_k+1) of the event following the last one
    (the first event of the next window, :mod:`tmmkit.filters.windowed`); None: the last event
    is its own smoothed state (the end of the drive)."""
    c = np.ascontiguousarray
    x, P, x_pred, P_pred = c(x, float), c(P, float), c(x_pred, float), c(P_pred, float)
    K = x.shape[0]
    xs = x.copy()
    Ps = P.copy()
    heading = np.asarray(angle, dtype=np.int64)
    if after is not None:  # the last event's step, with the next window's first event
        xs_n, Ps_n, xp_n, Pp_n, C_n = (c(v, float) for v in after)
        Bt_n = _gains_t(Pp_n[None], C_n[None])
        rts_steps(x[K - 1:], P[K - 1:], xp_n[None], Pp_n[None], Bt_n, heading, xs_n, Ps_n,
                  xs[K - 1:], Ps[K - 1:])
    if K > 1:
        Bt = _gains_t(P_pred[1:], cross[1:])
        rts_steps(x[:K - 1], P[:K - 1], x_pred[1:], P_pred[1:], Bt, heading, xs[K - 1],
                  Ps[K - 1], xs[:K - 1], Ps[:K - 1])
    if heading.size:
        xs[:, heading] = wrap(xs[:, heading])
    return xs, Ps


def rts_smooth(result: FilterResult) -> FilterResult:
    """Smooth a filter result in place (fills ``x_smooth``, ``P_smooth``) and return it."""
    if result.cross is None:
        raise InputError("smoother: the filter run kept no cross-covariances")
    result.x_smooth, result.P_smooth = rts_backward(
        result.x, result.P, result.x_pred, result.P_pred, result.cross,
        np.flatnonzero(result.angle_mask))
    return result
