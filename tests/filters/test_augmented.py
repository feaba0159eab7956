"""Augmented UKF (eq 70-72): exact for linear models, where it must equal a Kalman filter with
the piecewise-constant noise Gamma Qc/T Gamma'."""

from __future__ import annotations

import numpy as np

from tmmkit.filters import EKF, AugmentedUKF, MeasurementSequence, smooth
from tmmkit.motion import model, position


def test_augmented_ukf_is_exact_on_cv():
    m = model("cv")
    pm = position(m)
    rng = np.random.default_rng(8)
    t = np.cumsum(rng.uniform(0.3, 1.7, 60))
    z = np.column_stack([4 * t, -2 * t]) + rng.standard_normal((60, 2))
    seq = MeasurementSequence.from_streams([(pm, t, z, np.eye(2))])
    Qc = m.spectral_densities(sigma_accel=0.4)

    def q_dwna(x, dt):
        G = m.noise_gain(x, dt)
        return G @ (Qc / dt) @ G.T

    x0, P0 = np.array([0.0, 4.0, 0.0, -2.0]), np.eye(4) * 5
    a = smooth(
        AugmentedUKF(m, dict(sigma_accel=0.4), alpha=0.7, kappa=1.0).run(seq, x0, P0, t0=t[0] - 1)
    )
    k = smooth(EKF(m, q_dwna).run(seq, x0, P0, t0=t[0] - 1))
    np.testing.assert_allclose(a.x, k.x, atol=1e-8)
    np.testing.assert_allclose(a.P, k.P, atol=1e-8)
    np.testing.assert_allclose(a.x_smooth, k.x_smooth, atol=1e-8)
    # DWNA closed form: q [T^3/4, T^2/2; T^2/2, T] (Bar-Shalom et al. 2001, 6.3.3)
    T = 1.3
    Qd = q_dwna(x0, T)
    np.testing.assert_allclose(
        Qd[:2, :2], 0.16 * np.array([[T**3 / 4, T**2 / 2], [T**2 / 2, T]]), rtol=1e-12
    )
