"""Weighted least squares of the Gauss-Markov model with reliability (thesis ch. 2, eq 6).

Model: y + v = A x, weights P = diag(p) (p_i = sigma0^2 / sigma_i^2).

    x = (A'PA)^-1 A'Py,   Qxx = (A'PA)^-1,   v = y - A x   (here v is the residual y - A x),
    sigma0^2 = v'Pv / f,  f = m - n,
    R = I - A Qxx A' P,   r_i = R_ii,  sum r_i = f,
    Qvv = P^-1 - A Qxx A',  w_i = v_i / (sigma0 sqrt(qvv_ii)),
    MDB_i = delta0 sigma_i / sqrt(r_i).

Everything is computed without m x m matrices unless asked (:meth:`LSResult.redundancy_matrix`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tmmkit.adjustment.reliability import delta0, mdb, w_test_critical
from tmmkit.errors import InputError, RankDeficientError, SingularMatrixError

RCOND_LIMIT = 1e-12
"""Reciprocal condition number below which a normal matrix is called singular."""


def _lapack():
    """scipy.linalg.lapack, imported on first use (importing scipy.linalg takes ~0.5 s)."""
    from scipy.linalg import lapack

    return lapack


def check_design(
    A: np.ndarray, y: np.ndarray, name: str = "design"
) -> tuple[np.ndarray, np.ndarray]:
    """Return A (m, n) and y (m,) as float arrays, or raise :class:`InputError` saying what is off."""
    A = np.asarray(A, dtype=float)
    y = np.asarray(y, dtype=float)
    if A.ndim == 1:
        A = A[:, None]
    if A.ndim != 2:
        raise InputError(f"{name} matrix must be 2-D (m observations x n unknowns), got {A.ndim}-D")
    if y.ndim == 2 and y.shape[1] == 1:
        y = y[:, 0]
    if y.ndim != 1 or y.shape[0] != A.shape[0]:
        raise InputError(
            f"{name} matrix has {A.shape[0]} rows but the observations have shape {y.shape}"
        )
    m, n = A.shape
    if m < n:
        raise InputError(f"fewer observations ({m}) than unknowns ({n})")
    bad = ~np.isfinite(A).all(axis=1) | ~np.isfinite(y)
    if bad.any():
        raise InputError(
            f"non-finite value (NaN or inf) in observation {int(np.flatnonzero(bad)[0])} (0-based)"
        )
    return A, y


RESIDUAL_RTOL = 1e-11
"""A residual below RESIDUAL_RTOL (|y_i| + |a_i||x|) is rounding noise (an exact fit)."""


def check_rank(A: np.ndarray, weights: np.ndarray | None = None, name: str = "design") -> None:
    """Raise :class:`RankDeficientError` when the rows of A with non-zero weight do not determine
    every unknown (rank by SVD of the column-scaled matrix, relative tolerance RCOND_LIMIT)."""
    rows = A if weights is None else A[np.asarray(weights) > 0]
    n = A.shape[1]
    d = np.sqrt(np.mean(rows * rows, axis=0)) if rows.size else np.zeros(n)
    if not np.all(d > 0):
        k = int(np.flatnonzero(~(d > 0))[0])
        raise RankDeficientError(f"{name} matrix: column {k} is all zero (unknown {k} is not "
                                 "determined)")
    sv = np.linalg.svd(rows / d, compute_uv=False)
    rank = int(np.sum(sv > np.sqrt(RCOND_LIMIT) * sv[0]))
    if rank < n:
        raise RankDeficientError(
            f"{name} matrix is rank-deficient (rank {rank} < {n} unknowns: a datum defect or "
            "linearly dependent columns)"
        )


def solve_normal(
    N: np.ndarray, rhs: np.ndarray, *, what: str = "normal matrix", inverse: bool = False
) -> tuple[np.ndarray, np.ndarray | None]:
    """Solve N x = rhs for a symmetric positive definite N by Cholesky.

    Raises :class:`SingularMatrixError` when N is not positive definite or its reciprocal
    condition number is below :data:`RCOND_LIMIT` (a rank-deficient design, a datum defect).
    Returns (x, N^-1 or None).
    """
    N = np.asarray(N, dtype=float)
    d = np.sqrt(np.clip(np.diag(N), 0.0, None))
    if not np.all(d > 0):
        k = int(np.flatnonzero(~(d > 0))[0])
        raise SingularMatrixError(f"{what} is singular: unknown {k} is not determined")
    # Jacobi scaling makes the condition estimate independent of the units of the unknowns.
    Ns = N / np.outer(d, d)
    try:
        L = np.linalg.cholesky(Ns)
    except np.linalg.LinAlgError:
        raise SingularMatrixError(f"{what} is singular (rank-deficient design)") from None
    diag = np.diag(L)
    rcond = (np.min(diag) / np.max(diag)) ** 2
    if not rcond >= RCOND_LIMIT:
        raise SingularMatrixError(
            f"{what} is singular or ill-conditioned (reciprocal condition ~{rcond:.1e})"
        )
    rhs = np.asarray(rhs, dtype=float)
    scale = d if rhs.ndim == 1 else d[:, None]
    # two triangular solves with the Cholesky factor, straight through LAPACK (no wrapper
    # overhead, no threads) for the small systems of the iterative estimators
    if inverse:
        # LAPACK's triangular inverse: a few microseconds for the small normal matrices, where a
        # triangular solve against the identity wakes OpenBLAS threads (0.1-7 ms on 2 cores)
        Linv, info = _lapack().dtrtri(L, lower=1)
        if info != 0:
            raise SingularMatrixError(f"{what} is singular (triangular factor not invertible)")
        Nsinv = Linv.T @ Linv
        x = (Nsinv @ (rhs / scale)) / scale
        inv = Nsinv / np.outer(d, d)
        return x, 0.5 * (inv + inv.T)
    z, info = _lapack().dtrtrs(L, rhs / scale, lower=1)
    if info == 0:
        z, info = _lapack().dtrtrs(L, z, lower=1, trans=1)
    if info != 0:
        raise SingularMatrixError(f"{what} is singular (triangular factor not invertible)")
    return z / scale, None


def wls(A: np.ndarray, y: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """Weighted least-squares parameters x = (A'WA)^-1 A'Wy (the inner step of every IRLS)."""
    if w is None:
        N = A.T @ A
        rhs = A.T @ y
    else:
        Aw = A * w[:, None]
        N = Aw.T @ A
        rhs = Aw.T @ y
    x, _ = solve_normal(N, rhs)
    return x


@dataclass
class LSResult:
    """Result of :func:`least_squares`. Units: those of y and of the unknowns."""

    params: np.ndarray
    """x, estimated unknowns (n,)."""
    cofactor: np.ndarray
    """Qxx = (A'PA)^-1 (n, n); the covariance is sigma0^2 Qxx."""
    residuals: np.ndarray
    """v = y - A x (m,)."""
    sigma0: float
    """A posteriori standard deviation of unit weight, sqrt(v'Pv / f)."""
    redundancy: int
    """f = m - n (observations with zero weight not counted)."""
    redundancy_numbers: np.ndarray
    """r_i, diagonal of R = I - A Qxx A' P (eq 6); sum r_i = f."""
    qvv: np.ndarray
    """Diagonal of the residual cofactor matrix Qvv = P^-1 - A Qxx A'."""
    w: np.ndarray
    """Standardised residuals v_i / (sigma sqrt(qvv_ii)) (w-test or tau-test statistics)."""
    w_critical: float
    """Critical value of |w| at the chosen alpha."""
    mdb: np.ndarray
    """Minimal detectable bias of each observation."""
    weights: np.ndarray
    """The weights p_i used."""
    test: str
    """'w-test' (a priori sigma0, normal) or 'tau-test' (a posteriori sigma0, Pope)."""
    delta0: float
    A: np.ndarray = field(repr=False)

    @property
    def covariance(self) -> np.ndarray:
        """sigma0^2 Qxx."""
        return self.sigma0**2 * self.cofactor

    @property
    def std_params(self) -> np.ndarray:
        """Standard deviations of the unknowns, sigma0 sqrt(diag Qxx)."""
        return self.sigma0 * np.sqrt(np.diag(self.cofactor))

    @property
    def flagged(self) -> np.ndarray:
        """Boolean mask of |w_i| > critical value (one pass, before any rejection)."""
        return np.abs(self.w) > self.w_critical

    def redundancy_matrix(self) -> np.ndarray:
        """R = I - A Qxx A' P (m x m), eq 6; the rows of observations with zero weight (which
        take no part) are zero, consistent with their redundancy number 0."""
        A = self.A
        R = np.eye(A.shape[0]) - (A @ self.cofactor @ A.T) * self.weights[None, :]
        R[self.weights == 0] = 0.0
        return R


def least_squares(
    A: np.ndarray,
    y: np.ndarray,
    *,
    sigma: np.ndarray | None = None,
    weights: np.ndarray | None = None,
    sigma0_apriori: float | None = None,
    alpha: float = 0.001,
    power: float = 0.80,
    mdb_variant: str = "standard",
) -> LSResult:
    """Weighted least squares of the Gauss-Markov model with reliability diagnostics.

    Parameters
    ----------
    A, y : design matrix (m, n) and observations (m,).
    sigma : a priori standard deviations of the observations (m,); weights p_i = 1 / sigma_i^2.
    weights : the weights p_i directly (exclusive with ``sigma``). Default: P = I.
    sigma0_apriori : a priori sigma0. Given, the standardised residuals use it and are tested with
        Baarda's w-test (normal quantile); None (default), they use the a posteriori sigma0 and
        Pope's tau-test.
    alpha, power : significance level and power of the test; they give delta0 for the MDB
        (0.1 % and 80 %: delta0 = 4.13).
    mdb_variant : 'standard' (delta0 sigma_i / sqrt r_i) or 'thesis' (4.75 sqrt(S) / sqrt r_i).
    """
    A, y = check_design(A, y)
    m, n = A.shape
    if sigma is not None and weights is not None:
        raise InputError("give either sigma or weights, not both")
    if sigma is not None:
        s = np.asarray(sigma, dtype=float)
        if s.shape != (m,) or not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise InputError(f"sigma must be {m} positive finite values")
        p = 1.0 / s**2
    elif weights is not None:
        p = np.asarray(weights, dtype=float)
        if p.shape != (m,) or not np.all(np.isfinite(p)) or np.any(p < 0):
            raise InputError(f"weights must be {m} non-negative finite values")
    else:
        p = np.ones(m)
    used = p > 0
    f = int(used.sum()) - n
    if f < 0:
        raise InputError(
            f"fewer observations with non-zero weight ({int(used.sum())}) than unknowns ({n})"
        )
    Ap = A * p[:, None]
    x, Qxx = solve_normal(Ap.T @ A, Ap.T @ y, inverse=True)
    v = y - A @ x
    # an exact fit: every residual at rounding level, |v_i| <= RESIDUAL_RTOL (|y_i| + |a_i||x|);
    # its "residuals" are rounding noise, never outliers: sigma0 = 0 and w = 0
    exact = bool(np.all((np.abs(v) <= RESIDUAL_RTOL * (np.abs(y) + np.abs(A) @ np.abs(x)))[used]))
    sigma0 = float(np.sqrt((p * v * v).sum() / f)) if f > 0 else float("nan")
    if exact and f > 0:
        sigma0 = 0.0
    h = np.einsum("ij,jk,ik->i", A, Qxx, A)  # diag(A Qxx A')
    r = np.where(used, 1.0 - h * p, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        qvv = np.where(used, 1.0 / np.where(used, p, 1.0) - h, np.nan)
    s0 = sigma0 if sigma0_apriori is None else float(sigma0_apriori)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(
            used & (qvv > 1e-14 / np.where(used, p, 1.0)) & (s0 > 0),
            v / (s0 * np.sqrt(np.abs(qvv))),
            0.0,
        )
    if sigma0_apriori is None:
        crit = w_test_critical(alpha, f) if f >= 2 else float("inf")
        test = "tau-test"
    else:
        crit = w_test_critical(alpha)
        test = "w-test"
    with np.errstate(divide="ignore"):
        sigma_obs = np.where(used, s0 / np.sqrt(np.where(used, p, 1.0)), np.inf)
    mdbs = mdb(sigma_obs, r, alpha=alpha, power=power, variant=mdb_variant, scale=s0)
    return LSResult(
        params=x,
        cofactor=Qxx,
        residuals=v,
        sigma0=sigma0,
        redundancy=f,
        redundancy_numbers=r,
        qvv=qvv,
        w=w,
        w_critical=crit,
        mdb=mdbs,
        weights=p,
        test=test,
        delta0=delta0(alpha, power),
        A=A,
    )


def data_snooping(
    A: np.ndarray,
    y: np.ndarray,
    *,
    sigma: np.ndarray | None = None,
    sigma0_apriori: float | None = None,
    alpha: float = 0.001,
    power: float = 0.80,
    max_rejections: int | None = None,
) -> tuple[LSResult, np.ndarray]:
    """Baarda's iterative data snooping: reject the largest |w| above the critical value, refit.

    Stops when no |w| exceeds the critical value, when the redundancy would fall below 2, or after
    ``max_rejections``. Returns the final fit (rejected observations carry weight 0) and the
    rejected observations in rejection order (0-based indices).
    """
    A, y = check_design(A, y)
    m, n = A.shape
    p = np.ones(m) if sigma is None else 1.0 / np.asarray(sigma, dtype=float) ** 2
    rejected: list[int] = []
    limit = m - n - 2 if max_rejections is None else max_rejections
    while True:
        res = least_squares(
            A, y, weights=p, sigma0_apriori=sigma0_apriori, alpha=alpha, power=power
        )
        if len(rejected) >= limit or res.redundancy - 1 < 2:  # a rejection would leave f < 2
            break
        score = np.abs(res.w)
        i = int(np.argmax(score))
        if not score[i] > res.w_critical:
            break
        rejected.append(i)
        p = p.copy()
        p[i] = 0.0
    return res, np.asarray(rejected, dtype=int)
