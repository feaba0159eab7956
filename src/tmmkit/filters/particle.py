"""Particle filter: sequential importance resampling (thesis 3.3.4; Gordon, Salmond & Smith
1993; Arulampalam et al. 2002).

N particles (N, n) go through the vectorised motion model in one call; process noise is drawn
from N(0, Q) with Q evaluated at the weighted mean (exact for CV; for the turning models the
usual first-order choice); the log-weights add the measurement log-likelihood (Gaussian, angle
residuals wrapped), are normalised by log-sum-exp (no underflow), and when the effective sample
size ESS = 1 / sum w^2 drops below ``resample_threshold`` N (default N/2) the particles are
resampled systematically (Kitagawa 1996). The output per event is the conditional mean (circular
for headings) and covariance. Particle headings are not wrapped (they stay continuous); every
mean and difference of them is.
"""

from __future__ import annotations

import numpy as np

from tmmkit.errors import InputError, NumericalError
from tmmkit.filters.events import MeasurementSequence
from tmmkit.filters.gaussian import NoiseSpec, check_prior
from tmmkit.filters.result import SKIPPED_NAN, UPDATED, FilterResult, allocate
from tmmkit.filters.sqrt import sqrt_factor
from tmmkit.motion.angles import wrap
from tmmkit.motion.base import MotionModel
from tmmkit.motion.measurement import MeasurementModel


def systematic_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices of a systematic resampling of normalised ``weights`` (Kitagawa 1996)."""
    N = weights.size
    positions = (rng.random() + np.arange(N)) / N
    cs = np.cumsum(weights)
    cs[-1] = 1.0
    return np.searchsorted(cs, positions, side="right").clip(0, N - 1)


def weighted_moments(
    X: np.ndarray, w: np.ndarray, angle: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean (circular for ``angle`` columns) and covariance of samples X (N, n)."""
    m = w @ X
    D = X - m
    for a in angle.tolist():
        A = X[:, a]
        m[a] = np.arctan2(w @ np.sin(A), w @ np.cos(A))
        D[:, a] = wrap(A - m[a])
    P = (D * w[:, None]).T @ D
    return m, 0.5 * (P + P.T)


class ParticleFilter:
    """SIR particle filter with systematic resampling at ESS < threshold N."""

    def __init__(
        self,
        model: MotionModel,
        Q: NoiseSpec,
        n_particles: int = 1000,
        resample_threshold: float = 0.5,
        seed: int | None = 0,
    ):
        if not isinstance(model, MotionModel):
            raise InputError(f"model: a MotionModel is needed, got {model!r}")
        if int(n_particles) < 2:
            raise InputError(f"n_particles: at least 2 needed, got {n_particles}")
        if not 0.0 < resample_threshold <= 1.0:
            raise InputError(f"resample_threshold: in (0, 1], got {resample_threshold}")
        self.model = model
        self.n = model.dim
        self.N = int(n_particles)
        self.threshold = resample_threshold
        self.seed = seed
        self._Q = Q
        self.angle = np.array(model.angle_indices, dtype=int)
        self._bound: dict[int, MeasurementModel] = {}

    def Q(self, x, dt):
        """Process noise of a step of ``dt`` seconds at state ``x``."""
        return self._Q(x, dt) if callable(self._Q) else np.asarray(self._Q, dtype=float)

    def bind(self, mm: MeasurementModel) -> MeasurementModel:
        """Measurement model rebuilt for this filter's motion model if needed."""
        if type(mm.motion) is type(self.model):
            return mm
        if id(mm) not in self._bound:
            self._bound[id(mm)] = MeasurementModel(mm.kind, self.model, mm.lever_arm, mm.name)
        return self._bound[id(mm)]

    def _propagate(self, X, mean, dt, k, repairs, rng):
        St = np.ascontiguousarray(sqrt_factor(self.Q(mean, dt), "eigen", k, repairs).T)
        out = self.model.f(X, dt)
        out += rng.standard_normal(X.shape) @ St
        return out

    def run(
        self, measurements: MeasurementSequence, x0, P0, t0: float | None = None
    ) -> FilterResult:
        """Filter ``measurements``; particles start from N(x0, P0) at t0 (default first event)."""
        x0, P0 = check_prior(self.model, x0, P0)
        seq = measurements
        rng = np.random.default_rng(self.seed)
        repairs: list[tuple[int, str]] = []
        S0 = sqrt_factor(P0, "eigen", -1, repairs)
        X = x0 + rng.standard_normal((self.N, self.n)) @ S0.T
        logw = np.full(self.N, -np.log(self.N))
        w = np.exp(logw)
        models = [self.bind(mm) for mm in seq.models]
        Rinv = {}
        K = len(seq)
        out = allocate(K, self.n, seq.z.shape[1], cross=False)
        ess = np.empty(K)
        resampled = np.zeros(K, dtype=bool)
        mean = x0
        t_prev = float(seq.t[0]) if t0 is None else float(t0)
        for k in range(K):
            dt = seq.t[k] - t_prev
            t_prev = seq.t[k]
            if dt > 0.0:
                X = self._propagate(X, mean, dt, k, repairs, rng)
                xp, Pp = weighted_moments(X, w, self.angle)
            elif k > 0:
                xp, Pp = out["x"][k - 1], out["P"][k - 1]
            else:
                xp, Pp = weighted_moments(X, w, self.angle)
            out["x_pred"][k] = xp
            out["P_pred"][k] = Pp
            if seq.valid[k]:
                j = seq.kind[k]
                mm = models[j]
                m = mm.dim
                z, R = seq.z[k, :m], seq.R[k, :m, :m]
                Z = mm.h(X)
                nu = z - Z
                if mm.angle_mask.any():
                    nu[:, mm.angle_mask] = wrap(nu[:, mm.angle_mask])
                key = (j, R.tobytes())
                if key not in Rinv:
                    Rinv[key] = np.linalg.inv(R)
                logw = logw - 0.5 * np.sum((nu @ Rinv[key]) * nu, axis=1)
                zbar, Sz = weighted_moments(Z, w, np.flatnonzero(mm.angle_mask))
                innov = z - zbar
                if mm.angle_mask.any():
                    innov[mm.angle_mask] = wrap(innov[mm.angle_mask])
                S = Sz + R
                out["innovation"][k, :m] = innov
                out["S"][k, :m, :m] = S
                out["nis"][k] = innov @ np.linalg.solve(S, innov)
                out["status"][k] = UPDATED
                mx = logw.max()
                if not np.isfinite(mx):
                    raise NumericalError(f"epoch {k}: all particle weights vanished")
                w = np.exp(logw - mx)
                sw = w.sum()
                w /= sw
                logw -= mx + np.log(sw)
            else:
                out["status"][k] = SKIPPED_NAN
            mean, P = weighted_moments(X, w, self.angle)
            out["x"][k] = mean
            out["P"][k] = P
            ess[k] = 1.0 / np.sum(w * w)
            if ess[k] < self.threshold * self.N:
                idx = systematic_resample(w, rng)
                X = X[idx]
                w = np.full(self.N, 1.0 / self.N)
                logw = np.full(self.N, -np.log(self.N))
                resampled[k] = True
        return FilterResult(
            t=seq.t.copy(),
            kind=seq.kind.copy(),
            state_names=self.model.state_names,
            angle_mask=self.model.angle_mask,
            repairs=repairs,
            extras={"ess": ess, "resampled": resampled, "particles": X, "weights": w},
            **out,
        )
