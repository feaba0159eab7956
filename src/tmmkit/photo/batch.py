"""The coplanarity model solved on many 5-point subsets at once (stacked arrays).

Each subset s has its own unknowns x_s (asymmetric parametrisation, R1 = I, one base component
fixed); Newton's method on the 5 coplanarity equations g_s(x_s) = 0 (5 equations, 5 unknowns:
the exact solution of the minimal problem) runs on all subsets simultaneously with batched
5 x 5 solves. Residuals of every tie point under every subset's solution follow from the same
stacked geometry. Units: image coordinates and c in pixels, angles in rad.
"""

from __future__ import annotations

import numpy as np

from tmmkit.photo.coplanarity import Parametrisation


def _base(param: Parametrisation, x: np.ndarray) -> np.ndarray:
    b = np.empty((len(x), 3))
    b[:, param.fixed_axis] = param.b_fixed
    j, k = param.free_axes
    b[:, j], b[:, k] = x[:, 0], x[:, 1]
    return b


def _newton_terms(param: Parametrisation, x: np.ndarray, v1: np.ndarray, v2: np.ndarray):
    """g (S, n) and A = dg/dx (S, n, 5), written out component-wise on (S, n) arrays.

    With q = p2 x (p1 x b): dg/domega = e_x . q, dg/dphi = (Rx e_y) . q, dg/dkappa = (R e_z) . q
    (rotations preserve cross products); dg/db = p2 x p1.
    """
    j, k = param.free_axes
    R = batch_matrix(x[:, 2:])
    b = _base(param, x)
    P = R @ v2.transpose(0, 2, 1)  # (S, 3, n): p2
    p0, p1_, p2_ = P[:, 0], P[:, 1], P[:, 2]
    a0, a1, a2 = v1[..., 0], v1[..., 1], v1[..., 2]
    b0, b1, b2 = b[:, 0:1], b[:, 1:2], b[:, 2:3]
    g = a0 * (b1 * p2_ - b2 * p1_) + a1 * (b2 * p0 - b0 * p2_) + a2 * (b0 * p1_ - b1 * p0)
    c = (p1_ * a2 - p2_ * a1, p2_ * a0 - p0 * a2, p0 * a1 - p1_ * a0)  # p2 x p1
    d0, d1, d2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0  # p1 x b
    q0, q1, q2 = p1_ * d2 - p2_ * d1, p2_ * d0 - p0 * d2, p0 * d1 - p1_ * d0
    A = np.empty((len(x), v1.shape[1], 5))
    A[:, :, 0] = c[j]
    A[:, :, 1] = c[k]
    A[:, :, 2] = q0
    cw, sw = np.cos(x[:, 2:3]), np.sin(x[:, 2:3])
    A[:, :, 3] = cw * q1 + sw * q2
    A[:, :, 4] = R[:, 0, 2:3] * q0 + R[:, 1, 2:3] * q1 + R[:, 2, 2:3] * q2
    return g, A


def batch_matrix(angles: np.ndarray) -> np.ndarray:
    """R = Rx Ry Rz (S, 3, 3) of angles (S, 3) [rad]."""
    c, s = np.cos(angles), np.sin(angles)
    cw, cp, ck = c[:, 0], c[:, 1], c[:, 2]
    sw, sp, sk = s[:, 0], s[:, 1], s[:, 2]
    R = np.empty((len(angles), 3, 3))
    R[:, 0, 0] = cp * ck
    R[:, 0, 1] = -cp * sk
    R[:, 0, 2] = sp
    R[:, 1, 0] = cw * sk + sw * sp * ck
    R[:, 1, 1] = cw * ck - sw * sp * sk
    R[:, 1, 2] = -sw * cp
    R[:, 2, 0] = sw * sk - cw * sp * ck
    R[:, 2, 1] = sw * ck + cw * sp * sk
    R[:, 2, 2] = cw * cp
    return R


def solve_subsets(
    param: Parametrisation, v1: np.ndarray, v2: np.ndarray, x0: np.ndarray, *,
    max_iter: int = 7, tol: float = 1e-9,
) -> tuple[np.ndarray, np.ndarray]:
    """Newton on g_s(x_s) = 0 for all subsets; v1, v2 (S, 5, 3) image vectors, x0 (5,).

    Only the subsets not yet converged are iterated. Returns (x (S, 5), ok (S,)): ok is False
    where Newton did not converge in ``max_iter`` steps (typically a subset with a wrong match
    or a degenerate one), or the 5 x 5 system was singular.
    """
    S = len(v1)
    x = np.broadcast_to(np.asarray(x0, dtype=float), (S, 5)).copy()
    active = np.arange(S)
    done = np.zeros(S, dtype=bool)
    failed = np.zeros(S, dtype=bool)
    for _ in range(max_iter):
        if len(active) == 0:
            break
        xa = x[active]
        g, A = _newton_terms(param, xa, v1[active], v2[active])
        with np.errstate(all="ignore"):
            try:
                dx = np.linalg.solve(A, -g[..., None])[..., 0]
            except np.linalg.LinAlgError:
                dx = batched_solve(A, -g)
        xa = xa + dx
        bad = ~np.all(np.isfinite(xa), axis=1) | np.any(np.abs(xa[:, 2:]) > 1.5, axis=1)
        conv = ~bad & (np.max(np.abs(dx), axis=1) < tol * (1 + np.max(np.abs(xa), axis=1)))
        x[active] = np.where(bad[:, None], x[active], xa)
        failed[active[bad]] = True
        done[active[conv]] = True
        active = active[~bad & ~conv]
    return x, done & ~failed


def newton_step_common(
    param: Parametrisation, v1: np.ndarray, v2: np.ndarray, subsets: np.ndarray, x0: np.ndarray
) -> np.ndarray:
    """One Newton step of every subset from the same start x0: the first iterate of
    :func:`solve_subsets` (x0 kept where the step fails), for subsets given as indices (S, 5)
    into the image vectors v1, v2 (n, 3).

    At a common start the condition and its gradient of each tie point do not depend on the
    subset: they are computed once per point and gathered into the 5 x 5 systems.
    """
    x0 = np.asarray(x0, dtype=float)
    g, A = _newton_terms(param, x0[None], v1[None], v2[None])
    gs, As = g[0][subsets], A[0][subsets]
    with np.errstate(all="ignore"):
        try:
            dx = np.linalg.solve(As, -gs[..., None])[..., 0]
        except np.linalg.LinAlgError:
            dx = batched_solve(As, -gs)
    x = x0 + dx
    bad = ~np.all(np.isfinite(x), axis=1) | np.any(np.abs(x[:, 2:]) > 1.5, axis=1)
    x[bad] = x0
    return x


def batched_solve(A: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Solve A_s x_s = y_s for stacked small systems A (S, n, n), y (S, n) by Gaussian elimination
    with partial pivoting, vectorised over S, after column equilibration. Singular systems (a
    pivot below 1e-12 of the equilibrated scale) give NaN. Used when LAPACK refuses a stack
    that contains a singular system."""
    S, n, _ = A.shape
    cs = np.linalg.norm(A, axis=1)  # (S, n) column norms
    cs[cs == 0] = 1.0
    M = np.empty((S, n, n + 1))
    M[:, :, :n] = A / cs[:, None, :]
    M[:, :, n] = y
    rows = np.arange(S)
    sing = np.zeros(S, dtype=bool)
    for k in range(n):
        piv = k + np.argmax(np.abs(M[:, k:, k]), axis=1)
        top = M[rows, k].copy()
        M[:, k] = M[rows, piv]
        M[rows, piv] = top
        d = M[:, k, k]
        sing |= np.abs(d) < 1e-12
        d = np.where(sing, 1.0, d)
        f = M[:, k + 1:, k] / d[:, None]
        M[:, k + 1:, k:] -= f[:, :, None] * M[:, None, k, k:]
    x = np.empty((S, n))
    for k in range(n - 1, -1, -1):
        d = np.where(sing, 1.0, M[:, k, k])
        x[:, k] = (M[:, k, n] - np.einsum("sj,sj->s", M[:, k, k + 1:n], x[:, k + 1:])) / d
    x /= cs
    x[sing] = np.nan
    return x


BLOCK_MULTIPLY_ADDS = 131072
"""Matrix products here are split into row blocks of at most this many multiply-adds: BLAS
(OpenBLAS) runs larger products on several threads, whose start-up costs more than these thin
products on a small machine and delays the small solves that follow."""


def row_blocks_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a (r, k) @ b (k, n), computed in row blocks of at most ``BLOCK_MULTIPLY_ADDS``."""
    r, k = a.shape
    step = max(1, BLOCK_MULTIPLY_ADDS // max(k * b.shape[1], 1))
    if r <= step:
        return a @ b
    out = np.empty((r, b.shape[1]))
    for i in range(0, r, step):
        np.matmul(a[i:i + step], b, out=out[i:i + step])
    return out


def essential_forms(param: Parametrisation, x: np.ndarray) -> np.ndarray:
    """E = [b]x R (S, 3, 3) of the solutions x (S, 5): g = v1' E v2 for every tie point."""
    R = batch_matrix(x[:, 2:])
    b = _base(param, x)
    b0, b1, b2 = b[:, 0:1], b[:, 1:2], b[:, 2:3]
    E = np.empty_like(R)
    E[:, 0] = b1 * R[:, 2] - b2 * R[:, 1]
    E[:, 1] = b2 * R[:, 0] - b0 * R[:, 2]
    E[:, 2] = b0 * R[:, 1] - b1 * R[:, 0]
    return E


def subset_residuals(param: Parametrisation, x: np.ndarray, v1: np.ndarray,
                     v2: np.ndarray, *, squared: bool = False) -> np.ndarray:
    """|g| / |dg/dl| [px] of all tie points (n) under each solution x (S, 5): (S, n); with
    ``squared`` their squares g^2 / |dg/dl|^2.

    With E = [b]x R: g = v1' E v2 = vec(E) . (v1 (x) v2); dg/d(xi1, eta1) = (E v2)_(x, y) (the
    base times the ray p2) and dg/d(xi2, eta2) = (E' v1)_(x, y). Each is one matrix product over
    all subsets and points.
    """
    E = essential_forms(param, x)
    S, n = len(x), len(v1)
    O = (v1[:, :, None] * v2[:, None, :]).reshape(n, 9)
    g = row_blocks_product(E.reshape(S, 9), O.T)
    H2 = row_blocks_product(E[:, :2].reshape(2 * S, 3), v2.T).reshape(S, 2, n)
    H1 = row_blocks_product(E[:, :, :2].transpose(0, 2, 1).reshape(2 * S, 3), v1.T)
    H1 = H1.reshape(S, 2, n)
    den = np.einsum("skn,skn->sn", H2, H2) + np.einsum("skn,skn->sn", H1, H1)
    if squared:
        return g * g / den
    return np.abs(g) / np.sqrt(den)
