"""Noise from the data (tmmkit.fusion.noise_tuning) and the NIS consistency block
(tmmkit.fusion.consistency): the likelihood against its closed form, the factors recovered on a
simulation with known noise, the consistency of a filter with the true noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tmmkit import motion
from tmmkit.filters import EKF, MeasurementSequence
from tmmkit.fusion.consistency import chi2_band, nis_consistency
from tmmkit.fusion.noise_tuning import neg_log_likelihood, tune_noise

DT = 0.5
SIGMA_ACCEL_TRUE = 0.5  # [m/s^2/sqrt(Hz)]
SIGMA_GNSS_TRUE = 0.8  # [m]


def cv_drive(n: int, seed: int):
    """A CV truth with white acceleration of density SIGMA_ACCEL_TRUE, fixes every DT s."""
    rng = np.random.default_rng(seed)
    cv = motion.model("cv")
    Q = cv.process_noise(DT, sigma_accel=SIGMA_ACCEL_TRUE)
    L = np.linalg.cholesky(Q)
    x = np.array([0.0, 10.0, 0.0, 2.0])
    X = []
    for _ in range(n):
        x = cv.f(x, DT) + L @ rng.standard_normal(4)
        X.append(x)
    X = np.array(X)
    t = DT * np.arange(1, n + 1)
    z = X[:, [0, 2]] + rng.normal(0.0, SIGMA_GNSS_TRUE, (n, 2))
    return cv, t, z


def streams_declared(cv, t, z, sigma_declared):
    R = np.broadcast_to(sigma_declared**2 * np.eye(2), (t.size, 2, 2)).copy()
    return [(motion.position(cv, name="gnss"), t, z, R)]


def test_likelihood_is_the_prediction_error_decomposition():
    cv, t, z = cv_drive(200, seed=3)
    streams = streams_declared(cv, t, z, 1.0)
    seq = MeasurementSequence.from_streams(streams)
    x0, P0 = np.array([0.0, 10.0, 0.0, 2.0]), np.diag([1.0, 1.0, 1.0, 1.0])
    res = EKF(cv, cv.noise(sigma_accel=0.5)).run(seq, x0, P0, 0.0)
    direct = 0.0
    for k in range(len(seq)):
        nu, S = res.innovation[k, :2], res.S[k, :2, :2]
        direct += 0.5 * (math.log(np.linalg.det(S)) + nu @ np.linalg.solve(S, nu))
    assert neg_log_likelihood(res, np.array([2])) == pytest.approx(direct, rel=1e-12)


def test_factors_recovered_on_a_simulation_with_known_noise():
    """Declared sigma 2.0 m (true 0.8: s_R = 0.16) and density 1.0 (true 0.5: s_Q = 0.25):
    the maximum-likelihood factors come back within 20 % (a seeded 4000-fix drive; the
    sampling spread of the estimates is ~5 % there)."""
    cv, t, z = cv_drive(4000, seed=11)
    streams = streams_declared(cv, t, z, 2.0)
    x0, P0 = np.array([0.0, 10.0, 0.0, 2.0]), np.diag([4.0, 1.0, 4.0, 1.0])
    tun = tune_noise(lambda s_q: EKF(cv, cv.noise(sigma_accel=1.0 * math.sqrt(s_q))),
                     streams, x0, P0, 0.0, "gnss")
    assert tun.gnss_factor == pytest.approx((SIGMA_GNSS_TRUE / 2.0) ** 2, rel=0.2)
    assert tun.process_factor == pytest.approx((SIGMA_ACCEL_TRUE / 1.0) ** 2, rel=0.2)
    assert tun.evaluations <= 30 and tun.events == 4000


def test_consistency_of_a_filter_with_the_true_noise():
    cv, t, z = cv_drive(3000, seed=5)
    streams = streams_declared(cv, t, z, SIGMA_GNSS_TRUE)
    seq = MeasurementSequence.from_streams(streams)
    x0, P0 = np.array([0.0, 10.0, 0.0, 2.0]), np.diag([4.0, 1.0, 4.0, 1.0])
    res = EKF(cv, cv.noise(sigma_accel=SIGMA_ACCEL_TRUE)).run(seq, x0, P0, 0.0)
    c = nis_consistency(res, seq.models)["gnss"]
    assert c["n"] == 3000 and c["dim"] == 2
    # mean of 3000 chi2(2) values: 2 +- 0.052 (1 sigma); 5 % outside the band +- 0.4 %
    assert c["nis_mean_ratio"] == pytest.approx(1.0, abs=0.08)
    assert c["outside_95"] == pytest.approx(0.05, abs=0.015)
    lo, hi = chi2_band(2)
    assert lo == pytest.approx(-2 * math.log(0.975), rel=1e-9)  # chi2(2) is exponential
    assert hi == pytest.approx(-2 * math.log(0.025), rel=1e-9)
