"""Many asymmetric relative orientations at once: the Gauss-Helmert adjustment of
:mod:`tmmkit.photo.relor` vectorised over a batch of pairs (Monte Carlo runs x pairs).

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


def _evaluate(x: np.ndarray, bx: np.ndarray, lh: np.ndarray, c: float):
    """g (M, n), A (M, n, 5), B (M, n, 4) at x and the observations lh (M, n, 4)."""
    M, n, _ = lh.shape
    E = _forms(x, bx)
    v1 = np.concatenate([lh[..., :2], np.full((M, n, 1), -c)], axis=-1)
    v2 = np.concatenate([lh[..., 2:], np.full((M, n, 1), -c)], axis=-1)
    rows = np.empty((M, n, 15))
    rows[..., :9] = (v1[..., :, None] * v2[..., None, :]).reshape(M, n, 9)
    rows[..., 9:12], rows[..., 12:] = v1, v2
    C = np.zeros((M, 15, 10))
    C[:, :9, :6] = E.reshape(M, 6, 9).transpose(0, 2, 1)
    C[:, 12:, 6:8] = E[:, 0, :2, :].transpose(0, 2, 1)
    C[:, 9:12, 8:] = E[:, 0, :, :2]
    out = rows @ C
    return out[..., 0], out[..., 1:6], out[..., 6:]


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
    lh = np.array(l, dtype=float)
    q = sigma * sigma
    dx = np.zeros_like(x)
    for _ in range(max(1, iterations)):
        g, A, B = _evaluate(x, bx, lh, c)
        w = g + np.einsum("mnj,mnj->mn", B, l - lh)
        m = q * np.einsum("mnj,mnj->mn", B, B)
        Aw = A / m[..., None]
        N = np.einsum("mni,mnj->mij", Aw, A)
        dx = -np.linalg.solve(N, np.einsum("mni,mn->mi", Aw, w)[..., None])[..., 0]
        k = -(np.einsum("mni,mi->mn", A, dx) + w) / m
        lh = l + q * B * k[..., None]
        x = x + dx
    g, A, B = _evaluate(x, bx, lh, c)
    m = q * np.einsum("mnj,mnj->mn", B, B)
    Aw = A / m[..., None]
    Ninv = np.linalg.inv(np.einsum("mni,mnj->mij", Aw, A))
    sd = np.sqrt(np.abs(np.diagonal(Ninv, axis1=1, axis2=2)))
    conv = np.all(np.isfinite(x), axis=1) & (np.max(np.abs(dx) / sd, axis=1) < TOLERANCE)
    S = None
    if sensitivity:  # dx = -N^-1 A' M^-1 B dl
        S = -np.einsum("mij,mnj,mnk->mink", Ninv, Aw, B)
    return BatchResult(x, Ninv, conv, S)
