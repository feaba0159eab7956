"""Truth simulation for the Monte Carlo tests (seeded by the caller's generator)."""

from __future__ import annotations

import numpy as np


def simulate_model(m, x0, times, Q, rng):
    """Truth from the model's own discrete process: x+ = f(x, dt) + N(0, Q(x, dt))."""
    X = np.empty((times.size, m.dim))
    x = np.asarray(x0, float)
    X[0] = x
    for k in range(1, times.size):
        dt = times[k] - times[k - 1]
        Qk = Q(x, dt) if callable(Q) else Q
        lam, V = np.linalg.eigh(Qk)
        x = m.f(x, dt) + V @ (np.sqrt(np.maximum(lam, 0)) * rng.standard_normal(m.dim))
        X[k] = x
    return X
