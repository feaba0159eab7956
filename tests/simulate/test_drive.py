"""The drive simulator's sensors have the statistics their spec promises (seeded)."""

from __future__ import annotations

import numpy as np
import pytest

from tmmkit.io.formats import read_track
from tmmkit.io.odometer import read_odometer
from tmmkit.simulate.drive import DriveSpec, simulate_drive


def test_gnss_errors_white_plus_gauss_markov():
    spec = DriveSpec(duration=3600.0, gnss_rate=1.0, gnss_white=0.5, gnss_correlated=1.5,
                     gnss_tau=10.0, seed=3)
    d = simulate_drive(spec)
    te, _ = d.truth_at(d.gnss_t)
    err = d.gnss_e - te
    # stationary variance 0.5^2 + 1.5^2 = 2.5 m^2 (3600 samples, tau = 10 s: ~180 independent)
    assert np.var(err) == pytest.approx(2.5, rel=0.25)
    # lag-1 autocovariance: only the Gauss-Markov part, 1.5^2 exp(-1/10) = 2.036 m^2
    lag1 = np.mean((err[1:] - err.mean()) * (err[:-1] - err.mean()))
    assert lag1 == pytest.approx(2.25 * np.exp(-0.1), rel=0.3)
    assert d.gnss_sigma == pytest.approx(np.hypot(0.5, 1.5))


def test_odometer_scale_error_bias_and_truth_consistency():
    spec = DriveSpec(duration=300.0, speed_scale_error=0.03, yaw_rate_bias=0.002, seed=4)
    d = simulate_drive(spec)
    v_true = np.interp(d.odo_t, d.t, d.speed)
    moving = v_true > 1.0
    ratio = d.odo_speed[moving].sum() / v_true[moving].sum()
    assert ratio == pytest.approx(1.03, abs=2e-3)
    w_true = np.interp(d.odo_t, d.t, d.yaw_rate)
    assert np.mean(d.odo_yaw_rate - w_true) == pytest.approx(0.002, abs=5e-4)
    # the path is the integral of the speed: length of the polyline = integral of v (1e-4)
    length = np.sum(np.hypot(np.diff(d.e), np.diff(d.n)))
    assert length == pytest.approx(np.trapezoid(d.speed, d.t), rel=1e-4)
    assert d.speed.min() == 0.0 and spec.speed_range[1] >= d.speed.max()  # the stop


def test_files_read_back_and_seed_reproduces(tmp_path):
    spec = DriveSpec(duration=60.0, yaw_rate=False, seed=5)
    d = simulate_drive(spec)
    paths = d.write(tmp_path)
    g = read_track(paths["gnss"], frame=d.frame)
    np.testing.assert_allclose(g.e, d.gnss_e, atol=2e-4)
    np.testing.assert_allclose(g.sigma_e, d.gnss_sigma, atol=1e-4)
    o = read_odometer(paths["odometer"])
    assert o.yaw_rate is None and o.t.size == d.odo_t.size
    ref = read_track(paths["reference"], frame=d.frame)
    te, tn = d.truth_at(ref.t)
    np.testing.assert_allclose(np.c_[ref.e, ref.n], np.c_[te, tn], atol=2e-4)
    again = simulate_drive(spec)
    np.testing.assert_array_equal(again.gnss_e, d.gnss_e)
