"""Square-root UKF (van der Merwe & Wan 2001, additive noise).

The filter propagates a Cholesky factor S (P = S S') instead of P: the predicted factor is the
triangular factor of a QR decomposition of [sqrt(Wc_1) (Y_1..2L - x) , sqrt(Q)] followed by a
rank-one update (or downdate, when Wc_0 < 0) with Y_0 - x; the update downdates S by the columns
of K S_zz. No Cholesky of a full covariance is ever taken, which is what keeps it positive
definite where the plain UKF loses it. If a downdate fails (the factor would not be real: the
covariance has lost definiteness numerically), the factor is rebuilt from the covariance by the
eigen square root and the repair is recorded.
"""

from __future__ import annotations

import numpy as np

from tmmkit.errors import NumericalError
from tmmkit.filters.gaussian import GaussianFilter, NoiseSpec
from tmmkit.filters.result import DOWNWEIGHTED, GATED, UPDATED
from tmmkit.filters.sigma import deviations, sigma_points, sigma_weights, unscented_mean
from tmmkit.filters.sqrt import eigen_sqrt, sqrt_factor
from tmmkit.motion.angles import wrap
from tmmkit.motion.base import MotionModel


def cholupdate(S: np.ndarray, v: np.ndarray, sign: float) -> np.ndarray | None:
    """Lower factor of S S' + sign v v' (rank one); None if a downdate loses definiteness."""
    S = S.copy()
    v = v.copy()
    n = v.size
    for i in range(n):
        r2 = S[i, i] ** 2 + sign * v[i] ** 2
        if not r2 > 0.0:
            return None
        r = np.sqrt(r2)
        c = r / S[i, i]
        s = v[i] / S[i, i]
        S[i, i] = r
        if i + 1 < n:
            S[i + 1 :, i] = (S[i + 1 :, i] + sign * s * v[i + 1 :]) / c
            v[i + 1 :] = c * v[i + 1 :] - s * S[i + 1 :, i]
    return S


def qr_factor(A: np.ndarray) -> np.ndarray:
    """Lower triangular T with T T' = A' A (A of shape (rows, n)), by a QR decomposition."""
    R = np.linalg.qr(A, mode="r")
    T = R.T
    # make the diagonal positive (a proper Cholesky factor)
    sgn = np.sign(np.diag(T))
    sgn[sgn == 0] = 1.0
    return T * sgn


class SquareRootUKF(GaussianFilter):
    """Square-root UKF; parameters as :class:`~tmmkit.filters.UKF` (always redraws)."""

    def __init__(
        self,
        model: MotionModel,
        Q: NoiseSpec,
        alpha: float = 1.0,
        beta: float = 2.0,
        kappa: float = 0.0,
        gate: float | None = None,
        huber_k: float | None = None,
    ):
        super().__init__(model, Q, gate, huber_k)
        self.w = sigma_weights(self.n, alpha, beta, kappa)
        self._factor: tuple[np.ndarray, np.ndarray] | None = None  # (P, S) pair

    def _sqrt(self, P, k):
        if self._factor is not None and self._factor[0] is P:
            return self._factor[1]
        return sqrt_factor(P, "cholesky", k, self.repairs)

    def _weighted_factor(self, D, noise_sqrt, k, what):
        w = self.w
        A = np.vstack([np.sqrt(w.Wc[1]) * D[1:], noise_sqrt.T])
        T = qr_factor(A)
        sign = 1.0 if w.Wc[0] >= 0 else -1.0
        T2 = cholupdate(T, np.sqrt(abs(w.Wc[0])) * D[0], sign)
        if T2 is None:
            P = T @ T.T + w.Wc[0] * np.outer(D[0], D[0])
            T2, neg = eigen_sqrt(P)
            self.repairs.append(
                (
                    k,
                    f"square-root UKF {what}: rank-one downdate failed, factor "
                    f"rebuilt by eigen square root ({neg} eigenvalue(s) clipped)",
                )
            )
        return T2

    def predict(self, x, P, dt, k):
        w = self.w
        S = self._sqrt(P, k)
        X = sigma_points(x, S, w.eta)
        Y = self.model.f(X, dt)
        xp = unscented_mean(Y, w.Wm, self.angle)
        D = deviations(Y, xp, self.angle)
        Qs = sqrt_factor(self.Q(x, dt), "eigen", k, self.repairs)
        Sp = self._weighted_factor(D, Qs, k, "predict")
        n = self.n
        C = (w.eta * w.Wc[1]) * (S @ (D[1 : n + 1] - D[n + 1 :]))
        Pp = Sp @ Sp.T
        self._factor = (Pp, Sp)
        return xp, Pp, C

    def update(self, xp, Pp, mm, z, R, k):
        w = self.w
        Sp = self._sqrt(Pp, k)
        X = sigma_points(xp, Sp, w.eta)
        Dx = X - xp
        Z = mm.h(X)
        ang = np.flatnonzero(mm.angle_mask)
        zp = unscented_mean(Z, w.Wm, ang)
        Dz = deviations(Z, zp, ang)
        nu = z - zp
        if ang.size:
            nu[ang] = wrap(nu[ang])
        Pxz = (Dx.T * w.Wc) @ Dz
        Rs = sqrt_factor(R, "cholesky", k, self.repairs)
        Sz = self._weighted_factor(Dz, Rs, k, "update")
        S = Sz @ Sz.T
        try:
            e = np.linalg.solve(Sz, nu)
        except np.linalg.LinAlgError:
            raise NumericalError(
                f"epoch {k}: innovation covariance of {mm.name} is singular"
            ) from None
        nis = float(e @ e)
        status = UPDATED
        rb = self.robust
        if rb.active:
            if rb.gate is not None and nis > rb.threshold(mm.dim):
                self._factor = None
                return xp, Pp, nu, S, nis, GATED
            if rb.huber_k is not None:
                wts = rb.huber_weights(nu, S, R)
                if np.any(wts < 1.0):
                    d = 1.0 / np.sqrt(wts)
                    Rs = sqrt_factor(R * np.outer(d, d), "cholesky", k, self.repairs)
                    Sz = self._weighted_factor(Dz, Rs, k, "update")
                    status = DOWNWEIGHTED
        K = np.linalg.solve(Sz.T, np.linalg.solve(Sz, Pxz.T)).T
        x = xp + K @ nu
        U = K @ Sz
        Snew = Sp
        for j in range(U.shape[1]):
            nxt = cholupdate(Snew, U[:, j], -1.0)
            if nxt is None:
                P = Snew @ Snew.T - np.outer(U[:, j], U[:, j])
                nxt, neg = eigen_sqrt(P)
                self.repairs.append(
                    (
                        k,
                        "square-root UKF update: downdate failed, factor rebuilt "
                        f"by eigen square root ({neg} eigenvalue(s) clipped)",
                    )
                )
            Snew = nxt
        P = Snew @ Snew.T
        self._factor = (P, Snew)
        return x, P, nu, S, nis, status
