"""Matrix square roots for sigma points, with detection and repair of lost definiteness.

``cholesky``: lower L with L L' = P (the classic choice). ``eigen``: V diag(sqrt(lambda)), the
principal-axes sigma points of eq 38 (thesis 3.3.2), the same as the SVD of a symmetric PSD
matrix (``svd``). When a Cholesky fails (the thesis's crash: small alpha, few states, P losing
positive definiteness), :func:`sqrt_factor` symmetrises, retries, and falls back to the eigen
square root with negative eigenvalues clipped to zero, appending what it did to ``repairs``.
The algebra is the compiled :func:`tmmkit.filters.kernels.sqrt_into`; :func:`sqrt_factor` calls
its first step alone when that is all it takes (a Cholesky that succeeds, an eigen square root),
so that a run compiles the repairs only when it needs them; the results are sqrt_into's.
"""

from __future__ import annotations

import numpy as np

from tmmkit.errors import InputError, NumericalError
from tmmkit.filters.kernels import (
    SQRT_CHOLESKY,
    SQRT_CLIPPED,
    SQRT_EIGEN,
    SQRT_EIGEN_FALLBACK,
    SQRT_IDS,
    SQRT_NONFINITE,
    SQRT_OK,
    SQRT_SYMMETRISED,
    all_finite,
    cholesky_into,
    eigen_sqrt_into,
    sqrt_into,
)

METHODS = tuple(SQRT_IDS)


def as_c(a) -> np.ndarray:
    """``a`` as a writable C-contiguous float64 array (a copy only if needed): the one array
    type the compiled kernels are built for."""
    if (
        type(a) is np.ndarray
        and a.dtype == np.float64
        and a.flags.c_contiguous
        and a.flags.writeable
    ):
        return a
    return np.array(a, dtype=float, order="C")


def eigen_sqrt(P: np.ndarray) -> tuple[np.ndarray, int]:
    """V diag(sqrt(max(lambda, 0))) and the number of clipped negative eigenvalues."""
    P = as_c(P)
    S = np.empty_like(P)
    neg = eigen_sqrt_into(P, S)
    return S, int(neg)


def repair_message(code: int, neg: int) -> str | None:
    """What :func:`tmmkit.filters.kernels.sqrt_into` did (None: nothing to record)."""
    if code == SQRT_SYMMETRISED:
        return "cholesky failed: symmetrised the covariance"
    if code == SQRT_EIGEN_FALLBACK:
        return f"cholesky failed: eigen square root, {neg} negative eigenvalue(s) clipped to 0"
    if code == SQRT_CLIPPED:
        return f"eigen square root: {neg} negative eigenvalue(s) clipped"
    return None


def check_sqrt(code: int, neg: int, epoch: int, repairs: list) -> None:
    """Record a square-root repair, or raise on a covariance with non-finite entries."""
    if code == SQRT_OK:
        return
    if code == SQRT_NONFINITE:
        raise NumericalError(f"epoch {epoch}: covariance has non-finite entries")
    repairs.append((epoch, repair_message(code, neg)))


def sqrt_factor(P: np.ndarray, method: str, epoch: int, repairs: list) -> np.ndarray:
    """Square root S of P (S S' = P) by ``method``; repairs are recorded, never silent."""
    if method not in SQRT_IDS:
        raise InputError(f"sqrt: unknown method {method!r}; expected one of {METHODS}")
    P = as_c(P)
    S = np.empty_like(P)
    mid = SQRT_IDS[method]
    if mid == SQRT_CHOLESKY and cholesky_into(P, S):  # sqrt_into's first step
        return S
    if mid == SQRT_EIGEN:  # sqrt_into's eigen branch
        if not all_finite(P):
            code, neg = SQRT_NONFINITE, 0
        else:
            neg = eigen_sqrt_into(P, S)
            code = SQRT_CLIPPED if neg else SQRT_OK
    else:
        code, neg = sqrt_into(P, mid, S)
    check_sqrt(code, neg, epoch, repairs)
    return S
