"""The Gauss-Helmert (implicit, mixed) least-squares model with iteration (thesis eq 82).

Conditions g(x, l_true) = 0 between u unknowns x and n observations l, r conditions.
Linearised at the current estimates (x0, l0) of the unknowns and the adjusted observations:

    g(x0, l0) + B (l - l0) + B v + A dx = 0,   A = dg/dx (r, u),  B = dg/dl (r, n),
    w = g(x0, l0) + B (l - l0)                  (misclosure at the observed values),
    M = B Qll B',   N = A' M^-1 A,
    dx = -N^-1 A' M^-1 w,   k = -M^-1 (A dx + w),   v = Qll B' k,

x = x0 + dx and l_hat = l + v; repeated until dx is negligible (the "rigorous" iteration of
Pope 1972 / Lenzmann & Lenzmann 2004, which re-linearises at the adjusted observations).
sigma0^2 = v' Qll^-1 v / (r - u), Cov(x) = sigma0^2 N^-1.

Two structures of B are supported:

- dense: ``B`` of shape (r, n) and ``Qll`` of shape (n, n) or (n,) (its diagonal);
- blocked: each condition i depends only on its own q observations (r groups of q, n = r q), as
  in the coplanarity condition of one tie point; then ``B`` has shape (r, q), ``l`` shape (r, q) and
  ``Qll`` shape (r, q, q) or (r, q). M is then diagonal and nothing of size r x r is formed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from tmmkit.adjustment.gauss_markov import solve_normal
from tmmkit.errors import InputError, NumericalError

Conditions = Callable[[np.ndarray, np.ndarray], np.ndarray]
Jacobians = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass
class GaussHelmertResult:
    """Result of :func:`gauss_helmert`."""

    params: np.ndarray
    """Adjusted unknowns x (u,)."""
    cofactor: np.ndarray
    """Qxx = N^-1 (u, u); the covariance is sigma0^2 Qxx."""
    residuals: np.ndarray
    """Observation residuals v (same shape as l): l_hat = l + v."""
    adjusted_observations: np.ndarray
    sigma0: float
    """A posteriori sigma0 = sqrt(v' Qll^-1 v / (r - u)); NaN if r = u."""
    redundancy: int
    iterations: int
    converged: bool
    misclosure: np.ndarray
    """g(x, l_hat) at the solution (should be ~0)."""
    condition_weights: np.ndarray
    """Diagonal of M^-1 (blocked form) — the weight of each condition — or M^-1 (dense)."""

    @property
    def covariance(self) -> np.ndarray:
        return self.sigma0**2 * self.cofactor

    @property
    def std_params(self) -> np.ndarray:
        return self.sigma0 * np.sqrt(np.diag(self.cofactor))

    @property
    def correlation(self) -> np.ndarray:
        d = np.sqrt(np.diag(self.cofactor))
        return self.cofactor / np.outer(d, d)


def _blocked_Qll(Qll: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    r, q = shape
    Q = np.asarray(Qll, dtype=float)
    if Q.shape == (r, q):
        return Q[:, :, None] * np.eye(q)[None]
    if Q.shape == (r, q, q):
        return Q
    raise InputError(
        f"Qll must have shape {(r, q)} or {(r, q, q)} for blocked observations, got {Q.shape}"
    )


def gauss_helmert(
    conditions: Conditions,
    jacobians: Jacobians,
    x0: np.ndarray,
    l: np.ndarray,
    Qll: np.ndarray,
    *,
    tol: float = 1e-10,
    max_iter: int = 50,
) -> GaussHelmertResult:
    """Adjust the implicit model g(x, l + v) = 0 by iterated linearisation.

    Parameters
    ----------
    conditions : g(x, l) -> (r,) condition values.
    jacobians : (x, l) -> (A, B): A = dg/dx (r, u); B = dg/dl, (r, n) dense or (r, q) blocked.
    x0 : approximate values of the unknowns (u,).
    l : observations, (n,) dense or (r, q) blocked.
    Qll : cofactor matrix of the observations (see the module docstring for shapes).
    tol : convergence when max |dx_j| <= tol (1 + |x_j|) and the adjusted observations change by
        at most tol (1 + max |l_hat|).

    Raises :class:`tmmkit.errors.SingularMatrixError` if the normal matrix is singular (a
    parametrisation with a datum defect, or too few conditions) and
    :class:`tmmkit.errors.NumericalError` if the iteration diverges to non-finite values.
    """
    if int(max_iter) < 1:
        raise InputError(f"max_iter must be at least 1, got {max_iter!r}")
    x = np.array(x0, dtype=float)
    l = np.asarray(l, dtype=float)
    blocked = l.ndim == 2
    diagonal = False
    if blocked:
        Qd = np.asarray(Qll, dtype=float)
        # diagonal blocks given as (r, q) are used as such: elementwise products, no q x q work
        diagonal = Qd.shape == l.shape
        Q = Qd if diagonal else _blocked_Qll(Qll, l.shape)
    else:
        Q = np.asarray(Qll, dtype=float)
        if Q.ndim == 1:
            Q = np.diag(Q)
        if Q.shape != (l.size, l.size):
            raise InputError(f"Qll must be ({l.size}, {l.size}), got {Q.shape}")
    lhat = l.copy()
    converged = False
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 - iteration count is reported
        g = np.asarray(conditions(x, lhat), dtype=float)
        A, B = jacobians(x, lhat)
        r, u = A.shape
        if r < u:
            raise InputError(f"{r} conditions cannot determine {u} unknowns")
        if blocked:
            w = g + np.einsum("iq,iq->i", B, l - lhat)
            QB = Q * B if diagonal else np.einsum("ipq,iq->ip", Q, B)  # Qll B' per block
            M = np.einsum("ip,ip->i", B, QB)
            if not np.all(M > 0):
                raise NumericalError("a condition has zero variance (B Qll B' = 0)")
            Minv = 1.0 / M
            N = (A * Minv[:, None]).T @ A
            dx, _ = solve_normal(N, -(A.T @ (Minv * w)), what="Gauss-Helmert normal matrix")
            k = -Minv * (A @ dx + w)
            v = QB * k[:, None]
        else:
            w = g + B @ (l - lhat)
            QB = Q @ B.T
            M = B @ QB
            Mi, _ = solve_normal(M, np.column_stack([A, w]), what="condition cofactor B Qll B'")
            MA, Mw = Mi[:, :-1], Mi[:, -1]
            N = A.T @ MA
            dx, _ = solve_normal(N, -(A.T @ Mw), what="Gauss-Helmert normal matrix")
            k = -(MA @ dx + Mw)
            v = QB @ k
        if not (np.all(np.isfinite(dx)) and np.all(np.isfinite(v))):
            raise NumericalError("the Gauss-Helmert iteration diverged (non-finite update)")
        x = x + dx
        dv = np.max(np.abs(l + v - lhat))
        lhat = l + v
        # Converged when neither the unknowns nor the adjusted observations move: dx alone can
        # vanish while the linearisation point of B (at l_hat) is still changing.
        if np.all(np.abs(dx) <= tol * (1.0 + np.abs(x))) and dv <= tol * (
            1.0 + np.max(np.abs(lhat))
        ):
            converged = True
            break
    # Quantities at the solution (Qxx from the normal matrix of the last linearisation).
    _, Qxx = solve_normal(N, np.zeros(u), what="Gauss-Helmert normal matrix", inverse=True)
    f = r - u
    # v' Qll^-1 v = k' B Qll B' k = k' M k: Qll itself is never inverted (an error-free
    # observation, a zero in Qll, is allowed)
    if blocked:
        vPv = float(np.sum(k * k * M))
        cw = Minv
    else:
        vPv = float(k @ M @ k)
        cw = np.linalg.inv(M)
    sigma0 = float(np.sqrt(vPv / f)) if f > 0 else float("nan")
    return GaussHelmertResult(
        params=x,
        cofactor=Qxx,
        residuals=v,
        adjusted_observations=lhat,
        sigma0=sigma0,
        redundancy=f,
        iterations=it,
        converged=converged,
        misclosure=np.asarray(conditions(x, lhat), dtype=float),
        condition_weights=cw,
    )
