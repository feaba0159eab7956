"""Augmented UKF (thesis 3.3.2.2, eq 70-72; Wan & van der Merwe 2000, Table 7.3.1).

The sigma points are drawn once per epoch from the augmented state [x; w; v] of size
L = n + c + m with covariance blkdiag(P, Qw, R) (eq 70-72): w are the c white-noise channels of
the motion model held constant over the step (mean of the white noise over T, covariance
Qc / T), v the measurement noise of the epoch's measurement. Noise enters non-additively:

    x+ = f(x, T) + Gamma(x, T) w,   Gamma(x, T) = int_0^T Phi(s) L ds   (state dependent),
    z = h(x+) + v.

For the linear CV model Gamma Qw Gamma' is the piecewise-constant (DWNA) noise
q [T^3/4, T^2/2; T^2/2, T], not the continuous white-noise Q of the additive filters. Events at
the same time as the previous one (no prediction) use [x; v] only.
"""

from __future__ import annotations

import numpy as np

from tmmkit.errors import InputError
from tmmkit.filters.gaussian import GaussianFilter
from tmmkit.filters.sigma import deviations, sigma_points, sigma_weights, unscented_mean
from tmmkit.filters.sqrt import METHODS, sqrt_factor
from tmmkit.motion.base import MotionModel


class AugmentedUKF(GaussianFilter):
    """Augmented UKF over ``model`` with named spectral ``densities`` (e.g. sigma_jerk=0.5)."""

    noise_in_moments = True
    needs_upcoming = True

    def __init__(
        self,
        model: MotionModel,
        densities: dict,
        alpha: float = 1.0,
        beta: float = 2.0,
        kappa: float = 0.0,
        sqrt: str = "cholesky",
        gate: float | None = None,
        huber_k: float | None = None,
    ):
        self.Qc = model.spectral_densities(**densities)
        super().__init__(model, model.noise(**densities), gate, huber_k)
        if sqrt not in METHODS:
            raise InputError(f"sqrt: unknown method {sqrt!r}; expected one of {METHODS}")
        self.sqrt = sqrt
        self.params = (alpha, beta, kappa)
        self.c = self.Qc.shape[0]
        self._weights: dict[int, object] = {}
        self._sig = None

    def weights(self, L: int):
        """Sigma weights for an augmented dimension L (cached)."""
        if L not in self._weights:
            self._weights[L] = sigma_weights(L, *self.params)
        return self._weights[L]

    def _augmented_sigma(self, x, P, blocks, k):
        n = self.n
        L = n + sum(b.shape[0] for b in blocks)
        Pa = np.zeros((L, L))
        Pa[:n, :n] = P
        i = n
        for b in blocks:
            j = i + b.shape[0]
            Pa[i:j, i:j] = b
            i = j
        xa = np.zeros(L)
        xa[:n] = x
        w = self.weights(L)
        S = sqrt_factor(Pa, self.sqrt, k, self.repairs)
        return sigma_points(xa, S, w.eta), S, w

    def predict(self, x, P, dt, k):
        n, c = self.n, self.c
        blocks = [self.Qc / dt]
        if self._upcoming is not None:
            blocks.append(self._upcoming_R)
        Xa, S, w = self._augmented_sigma(x, P, blocks, k)
        X, W = Xa[:, :n], Xa[:, n : n + c]
        G = self.model.noise_gain(X, dt)
        Y = self.model.f(X, dt) + np.einsum("sic,sc->si", G, W)
        xp = unscented_mean(Y, w.Wm, self.angle)
        D = deviations(Y, xp, self.angle)
        Pp = (D.T * w.Wc) @ D
        L = w.L
        # cross-covariance cov(x_k, x_k+1|k) from the x part of the augmented square root
        C = (w.eta * w.Wc[1]) * (S[:n] @ (D[1 : L + 1] - D[L + 1 :]))
        self._sig = (Y, D, Xa[:, n + c :], w)
        return xp, 0.5 * (Pp + Pp.T), C

    def _moments(self, xp, Pp, mm, R, k):
        if self._sig is None:
            Xa, _, w = self._augmented_sigma(xp, Pp, [R], k)
            Y, V = Xa[:, : self.n], Xa[:, self.n :]
            D = Y - xp
        else:
            Y, D, V, w = self._sig
        self._sig = None
        Z = mm.h(Y) + V
        ang = np.flatnonzero(mm.angle_mask)
        zp = unscented_mean(Z, w.Wm, ang)
        Dz = deviations(Z, zp, ang)
        return zp, (D.T * w.Wc) @ Dz, (Dz.T * w.Wc) @ Dz
