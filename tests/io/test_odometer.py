"""Odometer: calibration (Tab 15 / eq 16), readers, resampling cubic vs linear."""

from __future__ import annotations

import numpy as np
import pytest

from tmmkit.errors import InputError
from tmmkit.io.odometer import (
    OdometerSeries,
    calibrate_odometer,
    check_overlap,
    read_odometer,
    resample,
    resampling_difference,
)
from tmmkit.io.smartloc import read_smartloc


def test_calibration_thesis_tab15():
    # Tab 15: mean readings at gain 1 and the lathe rates of the four 2-minute sessions.
    cal = calibrate_odometer([780, 872, 1343, 1713], [3.03, 3.39, 5.24, 6.68], 1.89)
    np.testing.assert_allclose(
        cal.pulses_per_rev_sessions, [257.43, 257.23, 256.30, 256.44], atol=5e-3
    )
    assert cal.pulses_per_rev == pytest.approx(256.85, abs=5e-3)
    assert cal.gain == pytest.approx(135.90, abs=5e-3)
    assert cal.pulses_per_rev_std == pytest.approx(
        np.std([257.43, 257.23, 256.30, 256.44], ddof=1), abs=1e-2
    )
    with pytest.raises(InputError, match="same number"):
        calibrate_odometer([1, 2], [1], 1.89)
    with pytest.raises(InputError, match="circumference"):
        calibrate_odometer([1], [1], 0.0)


def test_read_smartloc_odometry(shared_data):
    p = shared_data / "smartloc-berlin-potsdamer-platz" / "Berlin_Potsdamer_Platz_Input.txt"
    odo = read_odometer(p)
    raw = read_smartloc(p).odometry
    assert len(odo) == raw.t.size
    np.testing.assert_array_equal(odo.speed, raw.velocity[:, 0])
    np.testing.assert_array_equal(odo.yaw_rate, raw.turn_rate[:, 2])
    np.testing.assert_array_equal(odo.speed_var, raw.var[:, 0])
    gt = shared_data / "smartloc-berlin-potsdamer-platz" / "Berlin_Potsdamer_Platz_GT.txt"
    with pytest.raises(InputError, match="no odom3"):
        read_odometer(gt)


def test_odometer_csv_speed_and_pulses(tmp_path):
    p = tmp_path / "odo.csv"
    p.write_text("time,speed,yaw_rate\n0,1.0,0.1\n0.5,1.5,0.2\n1.0,2.0,0.0\n")
    odo = read_odometer(p)
    np.testing.assert_array_equal(odo.speed, [1.0, 1.5, 2.0])
    np.testing.assert_array_equal(odo.yaw_rate, [0.1, 0.2, 0.0])
    # Constant acceleration a = 0.8 m/s^2 from v0 = 2 m/s: pulses per 0.1 s interval at 135.9
    # pulses/m; the mean interval speed is the speed at the interval midpoint, exactly.
    gain, a, v0 = 135.9, 0.8, 2.0
    t = np.arange(0, 2.01, 0.1)
    s = v0 * t + 0.5 * a * t**2
    pulses = np.concatenate([[0.0], np.diff(s) * gain])
    q = tmp_path / "pulses.csv"
    q.write_text(
        "time,pulses\n" + "\n".join(f"{a_:.3f},{b:.12g}" for a_, b in zip(t, pulses, strict=True))
    )
    odo = read_odometer(q, gain=gain)
    np.testing.assert_allclose(odo.t, t[:-1] + 0.05, atol=1e-12)
    np.testing.assert_allclose(odo.speed, v0 + a * odo.t, atol=1e-9)
    with pytest.raises(InputError, match="gain"):
        read_odometer(q)


def test_odometer_csv_bad_input(tmp_path):
    p = tmp_path / "back.csv"
    p.write_text("time,speed\n0,1\n1,1\n0.5,1\n")
    with pytest.raises(InputError, match=r"back\.csv, line 4: time 0\.5 s does not increase"):
        read_odometer(p)
    q = tmp_path / "nospeed.csv"
    q.write_text("time,velocity\n0,1\n")
    with pytest.raises(InputError, match="unknown format"):
        read_odometer(q)
    with pytest.raises(InputError, match=r"nospeed\.csv, line 1: .*'speed' or a 'pulses'"):
        read_odometer(q, format="odometer-csv")


def test_resampling_exactness_and_difference():
    t = np.arange(0, 20.0001, 0.1)
    odo = OdometerSeries(t, 3.0 + 0.5 * t - 0.01 * t**3 / 3, yaw_rate=0.02 * t)
    ti = np.linspace(0.05, 19.95, 50)
    c = resample(odo, ti, "cubic")
    np.testing.assert_allclose(c["speed"], 3.0 + 0.5 * ti - 0.01 * ti**3 / 3, atol=1e-10)
    lin = resample(odo, ti, "linear")
    np.testing.assert_allclose(lin["yaw_rate"], 0.02 * ti, atol=1e-12)
    out = resample(odo, [-1.0, 25.0], "linear")
    assert np.all(np.isnan(out["speed"])) and not out["inside"].any()
    # sin(t) at 10 Hz, resampled at the midpoints: linear is off by h^2/8 |f''| = 1.25e-3 at
    # most (closed form 1 - cos(h/2) ~ 1.2497e-3), the cubic spline by < 1e-6.
    odo = OdometerSeries(t, np.sin(t))
    mid = t[:-1] + 0.05
    d = resampling_difference(odo, mid)
    assert d["speed_max_abs_diff"] == pytest.approx(1 - np.cos(0.05), rel=2e-3)
    assert d["n_epochs"] == mid.size


def test_overlap():
    assert check_overlap([0, 10], [5, 20], "gnss.txt", "odo.csv") == (5.0, 10.0)
    with pytest.raises(InputError, match=r"gnss\.txt .* and odo\.csv .* do not overlap"):
        check_overlap([0, 10], [11, 20], "gnss.txt", "odo.csv")
