"""The dead-reckoning calibration of the odometer (scale, yaw-rate bias; fusion.calibration):
the closed-form Gauss-Newton solver against scipy's least_squares on the same objective (the
implementation before issue 10 item 8, kept here as the independent reference), on the Berlin
drive and on a simulated drive of known scale."""

from __future__ import annotations

import numpy as np
import pytest

from tmmkit.fusion.calibration import (
    OdometerCorrection,
    _dead_reckoning_jacobian,
    calibrate_by_dead_reckoning,
    cumulative_trapezoid,
    dead_reckoning,
)
from tmmkit.fusion.config import make_config
from tmmkit.fusion.inputs import load_inputs
from tmmkit.fusion.pipeline import filter_model, initial_state
from tmmkit.simulate.drive import DriveSpec, simulate_drive


def scipy_reference(fixes_t, fixes_en, odo_t, v, w, *, theta0, lever_arm=(0.0, 0.0),
                    scale_prior_sigma=0.01, robust_scale=10.0):
    """The same fit by scipy's least_squares (soft-L1, finite-difference Jacobian over every
    odometer epoch: the dense matrix the closed-form solver avoids)."""
    from scipy.optimize import least_squares

    G = np.column_stack([np.interp(odo_t, fixes_t, fixes_en[:, i], left=np.nan, right=np.nan)
                         for i in range(2)])
    spacing = float(np.median(np.diff(fixes_t)))
    j = np.clip(np.searchsorted(fixes_t, odo_t), 1, fixes_t.size - 1)
    nearest = np.minimum(np.abs(odo_t - fixes_t[j - 1]), np.abs(fixes_t[j] - odo_t))
    ok = np.isfinite(G).all(axis=1) & (nearest <= 1.5 * spacing + 1e-9)
    sp = robust_scale / scale_prior_sigma

    def residuals(p):
        r = (dead_reckoning(odo_t, v, w, p, lever_arm) - G)[ok].ravel()
        return np.append(r, sp * (p[3] - 1.0))

    i0 = int(np.flatnonzero(ok)[0])
    p0 = np.array([G[i0, 0], G[i0, 1], theta0, 1.0, 0.0])
    sol = least_squares(residuals, p0, loss="soft_l1", f_scale=robust_scale,
                        x_scale=[10, 10, 0.1, 0.01, 1e-3])
    J = sol.jac
    s2 = 2.0 * sol.cost / (J.shape[0] - J.shape[1])
    sd = np.sqrt(np.diag(np.linalg.inv(J.T @ J) * s2))
    return OdometerCorrection(scale=float(sol.x[3]), yaw_rate_bias=float(sol.x[4]),
                              scale_std=float(sd[3]), bias_std=float(sd[4]),
                              n_epochs=int(ok.sum()))


def assert_same(a: OdometerCorrection, b: OdometerCorrection) -> None:
    assert a.n_epochs == b.n_epochs
    assert a.scale == pytest.approx(b.scale, abs=1e-7)
    assert a.yaw_rate_bias == pytest.approx(b.yaw_rate_bias, abs=1e-9)
    assert a.scale_std == pytest.approx(b.scale_std, rel=0.01)
    assert a.bias_std == pytest.approx(b.bias_std, rel=0.01)


def test_closed_form_jacobian_against_finite_differences():
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.005, 0.015, 400))
    v = 10 + rng.normal(0, 0.5, t.size)
    w = 0.05 * np.sin(t) + rng.normal(0, 0.01, t.size)
    p = np.array([3.0, -2.0, 0.4, 1.02, 0.003])
    lever = (1.2, -0.4)
    _, Jth, Jk, Jb = _dead_reckoning_jacobian(t, v, w, p, lever)
    for i, J in ((2, Jth), (3, Jk), (4, Jb)):
        h = np.zeros(5)
        h[i] = 1e-6
        fd = (dead_reckoning(t, v, w, p + h, lever) - dead_reckoning(t, v, w, p - h, lever)) / 2e-6
        np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-7)


def test_simulated_drive_of_known_scale():
    # 10 min, speed 2 % high (true scale 1 / 1.02), yaw rate without bias, lever arm 0
    d = simulate_drive(DriveSpec(duration=600.0, gnss_white=2.0, gnss_correlated=0.0,
                                 speed_scale_error=0.02, seed=10))
    args = (d.gnss_t, np.column_stack([d.gnss_e, d.gnss_n]), d.odo_t, d.odo_speed,
            d.odo_yaw_rate)
    theta0 = float(d.heading[0])
    ours = calibrate_by_dead_reckoning(*args, theta0=theta0)
    assert_same(ours, scipy_reference(*args, theta0=theta0))
    # within 0.2 % of the truth (this drive: 0.98151 against 0.98039); its own sigma (5e-6)
    # is optimistic: ten odometer rows per fix interval are not independent
    assert ours.scale == pytest.approx(1 / 1.02, abs=2e-3)
    assert abs(ours.yaw_rate_bias) < 1e-4


def test_berlin_drive(shared_data):
    d = shared_data / "smartloc-berlin-potsdamer-platz"
    cfg = make_config(gnss=d / "Berlin_Potsdamer_Platz_Input.txt")
    inputs = load_inputs(cfg)
    fixes, odo = inputs.fixes, inputs.odometer
    m = filter_model(cfg, odo)
    x0, _, _ = initial_state(cfg, m, fixes, odo, OdometerCorrection())
    args = (fixes.t, np.column_stack([fixes.e, fixes.n]), odo.t, odo.speed, odo.yaw_rate)
    kw = dict(theta0=float(m.to_common(x0)[2]), lever_arm=cfg.lever_gnss)
    ours = calibrate_by_dead_reckoning(*args, **kw)
    assert_same(ours, scipy_reference(*args, **kw))
    # the yaw-rate bias of this drive's odometry (truth-fitted dead reckoning: 9.9e-4 rad/s)
    assert ours.yaw_rate_bias == pytest.approx(9.9e-4, abs=1.5e-4)


def test_cumulative_trapezoid_is_scipys_to_the_bit():
    from scipy.integrate import cumulative_trapezoid as scipy_cumtrapz

    rng = np.random.default_rng(21)
    t = np.cumsum(rng.uniform(0.001, 0.05, 5000))
    for y in (rng.normal(size=5000) * 1e3, np.cos(t), np.zeros(5000)):
        np.testing.assert_array_equal(cumulative_trapezoid(y, t), scipy_cumtrapz(y, t, initial=0.0))
    np.testing.assert_array_equal(cumulative_trapezoid(np.array([2.0]), np.array([1.0])), [0.0])
