"""Matrix square roots for sigma points, with detection and repair of lost definiteness.

``cholesky``: lower L with L L' = P (the classic choice). ``eigen``: V diag(sqrt(lambda)), the
principal-axes sigma points of eq 38 (thesis 3.3.2), the same as the SVD of a symmetric PSD
matrix (``svd``). When a Cholesky fails (the thesis's crash: small alpha, few states, P losing
positive definiteness), :func:`sqrt_factor` symmetrises, retries, and falls back to the eigen
square root with negative eigenvalues clipped to zero, appending what it did to ``repairs``.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dpotrf

from tmmkit.errors import InputError, NumericalError

METHODS = ("cholesky", "eigen", "svd")


def eigen_sqrt(P: np.ndarray) -> tuple[np.ndarray, int]:
    """V diag(sqrt(max(lambda, 0))) and the number of clipped negative eigenvalues."""
    lam, V = np.linalg.eigh(0.5 * (P + P.T))
    neg = int(np.count_nonzero(lam < 0.0))
    return V * np.sqrt(np.maximum(lam, 0.0)), neg


def cholesky_lower(P: np.ndarray) -> np.ndarray | None:
    """Lower Cholesky factor of P (LAPACK dpotrf: a tenth of numpy's call overhead on a 6x6), or
    None if P is not numerically positive definite."""
    c, info = dpotrf(P, lower=1, clean=1)
    return c if info == 0 else None


def sqrt_factor(P: np.ndarray, method: str, epoch: int, repairs: list) -> np.ndarray:
    """Square root S of P (S S' = P) by ``method``; repairs are recorded, never silent."""
    if method == "cholesky":
        c = cholesky_lower(P)
        if c is not None:
            return c
        if not np.all(np.isfinite(P)):
            raise NumericalError(f"epoch {epoch}: covariance has non-finite entries")
        Ps = 0.5 * (P + P.T)
        try:
            S = np.linalg.cholesky(Ps)
            repairs.append((epoch, "cholesky failed: symmetrised the covariance"))
            return S
        except np.linalg.LinAlgError:
            S, neg = eigen_sqrt(Ps)
            repairs.append(
                (
                    epoch,
                    f"cholesky failed: eigen square root, {neg} negative "
                    "eigenvalue(s) clipped to 0",
                )
            )
            return S
    if method in ("eigen", "svd"):
        if not np.all(np.isfinite(P)):
            raise NumericalError(f"epoch {epoch}: covariance has non-finite entries")
        if method == "svd":
            U, s, _ = np.linalg.svd(0.5 * (P + P.T))
            return U * np.sqrt(s)
        S, neg = eigen_sqrt(P)
        if neg:
            repairs.append((epoch, f"eigen square root: {neg} negative eigenvalue(s) clipped"))
        return S
    raise InputError(f"sqrt: unknown method {method!r}; expected one of {METHODS}")
