"""Self-calibrating states (tmmkit.motion.calibrated): the augmented transition, its Jacobian
and process noise against closed forms and numerical derivatives, the raw odometer and gyro
measurement models, and a filter that recovers a known odometer scale and gyro bias."""

from __future__ import annotations

import numpy as np
import pytest

from tmmkit import motion
from tmmkit.errors import InputError
from tmmkit.filters import UKF, MeasurementSequence
from tmmkit.motion.calibrated import Calibrated, gyro_yaw_rate, odometer_speed

X = np.array([3.0, -2.0, 0.4, 12.0, 0.5, 0.08, 0.97, 0.002])  # ctra + k_odo + b_yaw


def numerical_jacobian(f, x, eps=1e-6):
    cols = []
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = eps
        cols.append((f(x + d) - f(x - d)) / (2 * eps))
    return np.stack(cols, axis=-1)


@pytest.fixture
def cal():
    return Calibrated(motion.model("ctra"), scale=True, yaw_rate_bias=True)


def test_states_and_transition(cal):
    assert cal.state_names == ("x", "y", "theta", "v", "a", "omega", "k_odo", "b_yaw")
    assert cal.angle_indices == (2,)
    x1 = cal.f(X, 0.1)
    np.testing.assert_array_equal(x1[:6], motion.model("ctra").f(X[:6], 0.1))
    np.testing.assert_array_equal(x1[6:], X[6:])  # random walks: mean unchanged
    # vectorised over leading axes as every model
    X2 = np.stack([X, X + 0.1])
    np.testing.assert_allclose(cal.f(X2, 0.1)[1], cal.f(X + 0.1, 0.1), rtol=0, atol=1e-15)


def test_jacobian_matches_numerical(cal):
    J = cal.jacobian(X, 0.2)
    Jn = numerical_jacobian(lambda x: cal.f(x, 0.2), X)
    np.testing.assert_allclose(J, Jn, rtol=0, atol=1e-7)


def test_process_noise_is_blockdiag_with_random_walks(cal):
    d = {"sigma_jerk": 0.8, "sigma_yaw_accel": 0.2, "sigma_odometer_scale": 1e-4,
         "sigma_yaw_rate_bias": 3e-5}
    Q = cal.noise(**d)(X, 0.5)
    Qb = motion.model("ctra").process_noise(0.5, X[:6], sigma_jerk=0.8, sigma_yaw_accel=0.2)
    np.testing.assert_allclose(Q[:6, :6], Qb, rtol=1e-14, atol=0)
    np.testing.assert_allclose(np.diag(Q)[6:], [1e-8 * 0.5, 9e-10 * 0.5], rtol=1e-14)
    assert np.all(Q[:6, 6:] == 0) and Q[6, 7] == 0
    np.testing.assert_allclose(cal.process_noise(0.5, X, **d), Q, rtol=1e-14, atol=0)
    with pytest.raises(InputError, match="sigma_odometer_scale"):
        cal.noise(sigma_jerk=1.0, sigma_yaw_accel=0.2, sigma_yaw_rate_bias=0.0)


def test_conversions(cal):
    c = cal.to_common(X)
    np.testing.assert_array_equal(c, X[:6])
    x = cal.from_common(c)
    np.testing.assert_array_equal(x, np.r_[X[:6], 1.0, 0.0])  # nominal calibration
    assert cal.to_common_jacobian(X).shape == (6, 8)
    assert cal.from_common_jacobian(c).shape == (8, 6)


def test_measurements_and_jacobians(cal):
    spd = odometer_speed(cal, lever_arm=(0.0, 0.8))
    gyro = gyro_yaw_rate(cal)
    # z = (v - omega l_left) / k ;  z = omega + b
    np.testing.assert_allclose(spd.h(X), [(12.0 - 0.08 * 0.8) / 0.97], rtol=1e-15)
    np.testing.assert_allclose(gyro.h(X), [0.08 + 0.002], rtol=1e-15)
    for mm in (spd, gyro):
        np.testing.assert_allclose(mm.jacobian(X), numerical_jacobian(mm.h, X), rtol=0,
                                   atol=1e-8)
        assert mm.linear_index is None
    with pytest.raises(InputError, match="Calibrated"):
        odometer_speed(motion.model("ctra"))
    with pytest.raises(InputError, match="yaw-rate"):
        Calibrated(motion.model("cv"), yaw_rate_bias=True)


def test_ukf_recovers_scale_and_bias():
    """A circle driven at 10 m/s, fixes at 1 Hz (1 m), odometer reading 3 % high and a gyro
    biased by 0.01 rad/s at 10 Hz: the filter's scale and bias converge from 1.0 and 0.0 to the
    truth within 3 of their own sigmas, and those sigmas shrink below 0.5 % and 1 mrad/s."""
    rng = np.random.default_rng(7)
    base = motion.model("ctra")
    cal = Calibrated(base, scale=True, yaw_rate_bias=True)
    v, w, k_true, b_true = 10.0, 0.05, 1 / 1.03, 0.01
    t_odo = np.arange(0.1, 300.0, 0.1)
    t_gnss = np.arange(1.0, 300.0, 1.0)

    def pos(t):
        r = v / w
        return np.column_stack([r * np.sin(w * t), r * (1 - np.cos(w * t))])

    z_gnss = pos(t_gnss) + rng.normal(0, 1.0, (t_gnss.size, 2))
    z_spd = v / k_true + rng.normal(0, 0.05, t_odo.size)
    z_gyro = w + b_true + rng.normal(0, 0.002, t_odo.size)
    seq = MeasurementSequence.from_streams([
        (motion.position(cal), t_gnss, z_gnss, np.broadcast_to(np.eye(2), (t_gnss.size, 2, 2))),
        (odometer_speed(cal), t_odo, z_spd, np.full((t_odo.size, 1, 1), 0.05**2)),
        (gyro_yaw_rate(cal), t_odo, z_gyro, np.full((t_odo.size, 1, 1), 0.002**2)),
    ])
    Q = cal.noise(sigma_jerk=0.5, sigma_yaw_accel=0.05, sigma_odometer_scale=1e-5,
                  sigma_yaw_rate_bias=1e-6)
    x0 = np.array([0.0, 0.0, 0.0, v, 0.0, w, 1.0, 0.0])
    P0 = np.diag([1.0, 1.0, 0.01, 1.0, 0.1, 0.01, 0.05**2, 0.01**2])
    res = UKF(cal, Q).run(seq, x0, P0, 0.0)
    k, b = res.x[-1, 6], res.x[-1, 7]
    sk, sb = np.sqrt(res.P[-1, 6, 6]), np.sqrt(res.P[-1, 7, 7])
    assert abs(k - k_true) < 3 * sk and sk < 0.005, (k, k_true, sk)
    assert abs(b - b_true) < 3 * sb and sb < 1e-3, (b, b_true, sb)
