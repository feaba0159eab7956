"""Many asymmetric relative orientations at once: the Gauss-Helmert adjustment of
:mod:`tmmkit.photo.relor` for a batch of pairs (Monte Carlo runs x pairs), its linearisation
and normal equations in one compiled loop (:mod:`tmmkit._jit`), the 5 x 5 solves batched.

Model (thesis eq 78-82, the conventions of :mod:`tmmkit.photo.coplanarity`): image vectors
v = (xi, eta, -c) [px]; unknowns x = (by, bz, omega, phi, kappa) with bx fixed (the scale is
known); g = v1' [b]x R2 v2 = 0 with R2 = Rx(omega) Ry(phi) Rz(kappa). The derivatives are the
bilinear forms of :class:`tmmkit.photo.coplanarity.CoplanarityModel`: dg/dby = v1' [e_y]x R2 v2,
dg/dbz = v1' [e_z]x R2 v2, dg/dtheta = v1' [b]x [u]x R2 v2 (u = e_x, Rx e_y, R2 e_z), and
dg/dl = ((E0 v2)_xy, (E0' v1)_xy).

Each iteration of the Gauss-Helmert model with the adjusted observations l^ (start l^ = l):
w = g(x, l^) + B (l - l^), M = B Qll B' (diagonal: one condition per tie point),
dx = -(A' M^-1 A)^-1 A' M^-1 w, k = -M^-1 (A dx + w), l^ = l + Qll B' k. The cofactor of x is
(A' M^-1 A)^-1; with Qll = sigma^2 I it is the a priori covariance [m^2, rad^2]. The result
equals :func:`tmmkit.photo.relor.adjust` on each pair (tests/simulate/test_relor_batch.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tmmkit._jit import jit
from tmmkit.errors import NumericalError

ITERATIONS = 4
"""Gauss-Helmert iterations from the true orientation (the correction shrinks about five-fold
per iteration on a near-planar facade; after four it is about 1e-3 of the a priori sigmas)."""
TOLERANCE = 1e-2
"""Largest |dx_j| / sigma(x_j) of the last iteration for a pair to count as converged."""


@dataclass
class BatchResult:
    x: np.ndarray
    """(M, 5) by, bz [m], omega, phi, kappa [rad]."""
    covariance: np.ndarray
    """(M, 5, 5) a priori covariance of x."""
    converged: np.ndarray
    """(M,) whether the last correction was below TOLERANCE of the sigmas."""
    sensitivity: np.ndarray | None = None
    """(M, 5, n, 4) dx/dl at the solution (``sensitivity=True``)."""


def skew(v: np.ndarray) -> np.ndarray:
    """(..., 3, 3) cross-product matrices of (..., 3) vectors."""
    S = np.zeros((*v.shape[:-1], 3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def opk_matrices(a: np.ndarray) -> np.ndarray:
    """(M, 3, 3) Rx(omega) Ry(phi) Rz(kappa) of (M, 3) angles [rad]."""
    cw, sw = np.cos(a[:, 0]), np.sin(a[:, 0])
    cp, sp = np.cos(a[:, 1]), np.sin(a[:, 1])
    ck, sk = np.cos(a[:, 2]), np.sin(a[:, 2])
    return np.stack([
        np.stack([cp * ck, -cp * sk, sp], -1),
        np.stack([cw * sk + sw * sp * ck, cw * ck - sw * sp * sk, -sw * cp], -1),
        np.stack([sw * sk - cw * sp * ck, sw * ck + cw * sp * sk, cw * cp], -1),
    ], -2)


def _forms(x: np.ndarray, bx: np.ndarray) -> np.ndarray:
    """(M, 6, 3, 3): E0 and the derivatives E_by, E_bz, E_omega, E_phi, E_kappa."""
    M = len(x)
    R2 = opk_matrices(x[:, 2:])
    b = np.column_stack([bx, x[:, 0], x[:, 1]])
    Sb = skew(b)
    u = np.zeros((M, 3, 3))  # rows: the rotated axes of omega, phi, kappa
    u[:, 0, 0] = 1.0
    u[:, 1, 1], u[:, 1, 2] = np.cos(x[:, 2]), np.sin(x[:, 2])
    u[:, 2] = R2[:, :, 2]
    F = np.empty((M, 6, 3, 3))
    F[:, 0] = Sb
    F[:, 1] = skew(np.array([0.0, 1.0, 0.0]))
    F[:, 2] = skew(np.array([0.0, 0.0, 1.0]))
    F[:, 3:] = Sb[:, None] @ skew(u)
    return F @ R2[:, None]


@jit
def _linearise(E, l, lh, c, q, A, B, w, m, N, u):  # pragma: no cover - compiled
    """For every pair p and tie point i at the forms E (P, 6, 3, 3) and the adjusted
    observations lh: A = dg/dx, B = dg/dl, the misclosure w = g + B (l - lh), m = q |B|^2, and
    the normal equations N = sum A A' / m, u = sum A w / m (filled in place)."""
    P, n = l.shape[0], l.shape[1]
    T = np.empty((6, 3))
    for p in range(P):
        for a in range(5):
            u[p, a] = 0.0
            for b in range(5):
                N[p, a, b] = 0.0
        for i in range(n):
            x1, y1, x2, y2 = lh[p, i, 0], lh[p, i, 1], lh[p, i, 2], lh[p, i, 3]
            for k in range(6):
                for r in range(3):
                    T[k, r] = E[p, k, r, 0] * x2 + E[p, k, r, 1] * y2 - E[p, k, r, 2] * c
            g = x1 * T[0, 0] + y1 * T[0, 1] - c * T[0, 2]
            for k in range(5):
                A[p, i, k] = x1 * T[k + 1, 0] + y1 * T[k + 1, 1] - c * T[k + 1, 2]
            B[p, i, 0], B[p, i, 1] = T[0, 0], T[0, 1]
            B[p, i, 2] = x1 * E[p, 0, 0, 0] + y1 * E[p, 0, 1, 0] - c * E[p, 0, 2, 0]
            B[p, i, 3] = x1 * E[p, 0, 0, 1] + y1 * E[p, 0, 1, 1] - c * E[p, 0, 2, 1]
            wi = g
            mi = 0.0
            for j in range(4):
                wi += B[p, i, j] * (l[p, i, j] - lh[p, i, j])
                mi += B[p, i, j] * B[p, i, j]
            mi *= q
            if not mi > 0.0:  # a degenerate pair (no base): NaN, caught by the callers
                mi = np.nan
            w[p, i], m[p, i] = wi, mi
            for a in range(5):
                Aa = A[p, i, a] / mi
                u[p, a] += Aa * wi
                for b in range(5):
                    N[p, a, b] += Aa * A[p, i, b]


@jit
def _update(A, B, w, m, dx, l, q, lh):  # pragma: no cover - compiled
    """The adjusted observations lh = l + q B k with k = -(A dx + w) / m (in place)."""
    P, n = l.shape[0], l.shape[1]
    for p in range(P):
        for i in range(n):
            k = w[p, i]
            for a in range(5):
                k += A[p, i, a] * dx[p, a]
            k = -k / m[p, i] * q
            for j in range(4):
                lh[p, i, j] = l[p, i, j] + B[p, i, j] * k


def _solve(N: np.ndarray, u: np.ndarray | None) -> np.ndarray:
    """N^-1 u (N^-1 when u is None) for the batch; NumericalError for a singular pair."""
    try:
        return np.linalg.inv(N) if u is None else np.linalg.solve(N, u[..., None])[..., 0]
    except np.linalg.LinAlgError:
        raise NumericalError("relative orientation: a pair's normal matrix is singular (its tie "
                             "points do not determine the orientation)") from None


def adjust_batch(l: np.ndarray, c: float, bx: np.ndarray, x0: np.ndarray, sigma: float, *,
                 iterations: int = ITERATIONS, sensitivity: bool = False) -> BatchResult:
    """Adjust M relative orientations (module docstring).

    Parameters
    ----------
    l : (M, n, 4) observations (xi1, eta1, xi2, eta2) [px] from the principal point, y up.
    c : principal distance [px].
    bx : (M,) fixed base component [m] (its sign orients the base).
    x0 : (M, 5) approximate (by, bz, omega, phi, kappa).
    sigma : standard deviation of every image coordinate [px].
    sensitivity : also return dx/dl at the solution (for linear propagation).
    """
    x = np.array(x0, dtype=float)
    l = np.ascontiguousarray(l, dtype=float)
    bx = np.asarray(bx, dtype=float)
    lh = l.copy()
    q = float(sigma) ** 2
    M, n, _ = l.shape
    A, B = np.empty((M, n, 5)), np.empty((M, n, 4))
    w, m = np.empty((M, n)), np.empty((M, n))
    N, u = np.empty((M, 5, 5)), np.empty((M, 5))
    dx = np.zeros_like(x)
    for it in range(max(1, iterations) + 1):
        _linearise(_forms(x, bx), l, lh, float(c), q, A, B, w, m, N, u)
        if it == max(1, iterations):
            break  # the last linearisation: at the solution, for the cofactor
        dx = -_solve(N, u)
        _update(A, B, w, m, dx, l, q, lh)
        x = x + dx
    Ninv = _solve(N, None)
    sd = np.sqrt(np.abs(np.diagonal(Ninv, axis1=1, axis2=2)))
    conv = np.all(np.isfinite(x), axis=1) & (np.max(np.abs(dx) / sd, axis=1) < TOLERANCE)
    S = None
    if sensitivity:  # dx = -N^-1 A' M^-1 B dl
        S = -np.einsum("mij,mnj,mnk->mink", Ninv, A / m[..., None], B)
    return BatchResult(x, Ninv, conv, S)
