"""A simulated vehicle (truth known) written to the generic formats and read back: positions in
lat/lon, UTM and local CSV, an ECEF reference at another lever arm, odometer CSVs (speed and
pulses); the evaluation recovers exact numbers."""

from __future__ import annotations

import numpy as np
import pytest

from tmmkit.errors import InputError
from tmmkit.fusion.evaluate import compare, error_metrics, evaluate, speed_vs_odometer
from tmmkit.io.formats import detect_format, read_track
from tmmkit.io.odometer import (
    check_overlap,
    read_odometer,
    resample,
    resampling_difference,
)
from tmmkit.io.trajectory import LocalFrame, Trajectory

ORIGIN = (45.0625, 7.6784, 240.0)  # Turin, the thesis's survey area
FRAME = LocalFrame.enu(*ORIGIN)
LEVER_GNSS = np.array([0.80, 0.30])  # body (forward, left) [m] of the antenna
LEVER_REF = np.array([-0.50, 0.00])  # body (forward, left) [m] of the reference (INS) point
GAIN = 135.90  # [pulses/m], Tab 15


def _simulate():
    """Reference point of the vehicle at 1 kHz: straight at 8 m/s, a left turn at 0.2 rad/s,
    a stop (decelerate, wait, accelerate), a right turn. Speed is piecewise linear in time with
    its kinks on whole seconds; heading from east counter-clockwise."""
    t = np.arange(0.0, 60.0 + 1e-9, 0.001)
    v = np.interp(t, [0, 20, 30, 35, 40, 45, 60], [8, 8, 8, 0, 0, 6, 6])
    w = np.interp(t, [0, 20, 20.001, 30, 30.001, 48, 48.001, 55, 55.001, 60],
                  [0, 0, 0.2, 0.2, 0, 0, -0.15, -0.15, 0, 0])
    dt = np.diff(t)
    th = np.radians(30.0) + np.concatenate([[0], np.cumsum(0.5 * (w[1:] + w[:-1]) * dt)])
    ve, vn = v * np.cos(th), v * np.sin(th)
    e = 100.0 + np.concatenate([[0], np.cumsum(0.5 * (ve[1:] + ve[:-1]) * dt)])
    n = -50.0 + np.concatenate([[0], np.cumsum(0.5 * (vn[1:] + vn[:-1]) * dt)])
    u = 2.0 + 0.01 * e
    return t, e, n, u, th, v, w


def _at(sim, step):
    t, e, n, u, th, v, w = sim
    k = slice(None, None, step)
    return t[k], e[k], n[k], u[k], th[k], v[k], w[k]


def _lever(e, n, th, la):
    c, s = np.cos(th), np.sin(th)
    return e + c * la[0] - s * la[1], n + s * la[0] + c * la[1]


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    d = tmp_path_factory.mktemp("drive")
    sim = _simulate()
    tg, eg, ng, ug, thg, vg, _wg = _at(sim, 1000)  # GNSS at 1 Hz
    ea, na = _lever(eg, ng, thg, LEVER_GNSS)
    lat, lon, h = FRAME.to_geodetic(ea, na, ug)
    rows = [f"{a:.3f},{b:.10f},{c:.10f},{x:.4f},1.5,1.5" for a, b, c, x in
            zip(tg, lat, lon, h, strict=True)]
    (d / "gnss_ll.csv").write_text("time,lat,lon,h,sigma_e,sigma_n\n" + "\n".join(rows) + "\n")
    utm = LocalFrame.projected(32632)
    ue, un, _ = utm.from_geodetic(lat, lon, h)
    rows = [f"{a:.3f},{b:.4f},{c:.4f},{x:.4f}" for a, b, c, x in zip(tg, ue, un, h, strict=True)]
    (d / "gnss_utm.csv").write_text("time,e,n,u\n" + "\n".join(rows) + "\n")
    rows = [f"{a:.3f},{b:.4f},{c:.4f},{x:.4f}" for a, b, c, x in zip(tg, ea, na, ug, strict=True)]
    (d / "gnss_local.csv").write_text("time,e,n,u\n" + "\n".join(rows) + "\n")
    tr, er, nr, ur, thr, _, _ = _at(sim, 100)  # reference at 10 Hz, ECEF
    er, nr = _lever(er, nr, thr, LEVER_REF)
    xyz = FRAME.to_ecef(er, nr, ur)
    rows = [f"{a:.3f},{x:.4f},{y:.4f},{z:.4f}" for a, (x, y, z) in zip(tr, xyz, strict=True)]
    (d / "reference.csv").write_text("time,x,y,z\n" + "\n".join(rows) + "\n")
    to, _, _, _, _, vo, wo = _at(sim, 20)  # odometer at 50 Hz
    rows = [f"{a:.3f},{b:.9f},{c:.9f}" for a, b, c in zip(to, vo, wo, strict=True)]
    (d / "odometer.csv").write_text("time,speed,yaw_rate\n" + "\n".join(rows) + "\n")
    # Pulses per 0.1 s interval: distance travelled (trapezoid at 1 kHz) times the gain.
    t, _, _, _, _, v, _ = sim
    s = np.concatenate([[0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])[::100]
    pulses = np.concatenate([[0.0], np.diff(s) * GAIN])
    rows = [f"{a:.3f},{b:.9f}" for a, b in zip(t[::100], pulses, strict=True)]
    (d / "pulses.csv").write_text("time,pulses\n" + "\n".join(rows) + "\n")
    truth = dict(t=tg, e=ea, n=na, u=ug, heading=thg, speed=vg)
    return d, truth


def test_formats_detected(drive):
    d, _ = drive
    assert [detect_format(d / f) for f in ("gnss_ll.csv", "gnss_utm.csv", "reference.csv",
                                           "odometer.csv", "pulses.csv")] == [
        "csv", "csv", "ecef-csv", "odometer-csv", "odometer-csv"]


def test_gnss_in_every_crs_reads_back_exactly(drive):
    d, truth = drive
    ll = read_track(d / "gnss_ll.csv", frame=FRAME)
    utm = read_track(d / "gnss_utm.csv", crs="32632", frame=FRAME)
    loc = read_track(d / "gnss_local.csv", crs="local", origin=ORIGIN)
    assert loc.frame == FRAME
    # lat/lon at 1e-10 deg (1e-5 m), UTM (with u = ellipsoidal height) and local at 0.1 mm.
    for tr, tol in ((ll, 2e-5), (utm, 2e-4), (loc, 1e-4)):
        np.testing.assert_allclose(tr.e, truth["e"], atol=tol)
        np.testing.assert_allclose(tr.n, truth["n"], atol=tol)
    np.testing.assert_allclose(ll.u, truth["u"], atol=1e-4)
    np.testing.assert_array_equal(ll.sigma_e, 1.5)


def test_lever_arms_exact(drive):
    d, truth = drive
    ref = read_track(d / "reference.csv", frame=FRAME, name="reference")
    gnss = Trajectory(t=truth["t"], e=truth["e"], n=truth["n"], u=truth["u"], frame=FRAME,
                      heading=truth["heading"], name="gnss")
    # GNSS epochs are reference epochs (1 Hz of 10 Hz): with the lever arm from the antenna to
    # the reference point the difference is the 0.1 mm rounding of the files.
    c = compare(gnss, ref, lever_arm=LEVER_REF - LEVER_GNSS)
    assert c.n_skipped == 0 and c.t.size == 61
    assert c.delta2d.max() < 2e-4
    assert np.abs(c.du).max() < 2e-4
    # Without it the rigid body keeps the antenna |a_ref - a_gnss| = 1.3342 m from the reference.
    c0 = compare(gnss, ref)
    np.testing.assert_allclose(c0.delta2d, np.hypot(1.3, 0.3), atol=2e-4)


def test_noise_metrics_exact(drive):
    d, truth = drive
    ref = read_track(d / "reference.csv", frame=FRAME)
    rng = np.random.default_rng(2016)
    de, dn = rng.normal(0, 2.0, 61), rng.normal(0, 2.0, 61)
    gnss = Trajectory(t=truth["t"], e=truth["e"] + de, n=truth["n"] + dn, frame=FRAME,
                      heading=truth["heading"])
    m = evaluate(gnss, ref, lever_arm=LEVER_REF - LEVER_GNSS)
    expect = error_metrics(np.hypot(de, dn))
    for k, v in expect.items():
        assert m[k] == pytest.approx(v, abs=3e-4), k


def test_odometer_speed_pulses_and_resampling(drive):
    d, truth = drive
    odo = read_odometer(d / "odometer.csv")
    # Resampled at the GNSS epochs (on odometer samples: exact) and between them.
    r = resample(odo, truth["t"], "linear")
    np.testing.assert_allclose(r["speed"], truth["speed"], atol=1e-9)
    ti = truth["t"][:-1] + 0.371
    sim = _simulate()
    vt = np.interp(ti, sim[0], sim[5])
    np.testing.assert_allclose(resample(odo, ti, "linear")["speed"], vt, atol=1e-9)
    # Between odometer samples the cubic spline rings near the kinks of the speed profile
    # (2.5 mm/s at most here; the thesis found <= 8 cm/s on its drive).
    diff = resampling_difference(odo, odo.t[:-1] + 0.01)
    assert 1e-4 < diff["speed_max_abs_diff"] < 0.02
    pul = read_odometer(d / "pulses.csv", gain=GAIN)
    # Mean speed of each 0.1 s interval at its midpoint: the true speed there, exactly, since
    # the speed is linear inside every interval (its kinks are on whole seconds).
    vm = np.interp(pul.t, sim[0], sim[5])
    np.testing.assert_allclose(pul.speed, vm, atol=1e-9)
    sv = speed_vs_odometer(Trajectory(t=truth["t"], e=truth["e"], n=truth["n"], frame=FRAME,
                                      speed=truth["speed"]), odo.scaled(1.0065))
    assert sv["speed_diff_mean"] == pytest.approx(-0.0065 * truth["speed"].mean(), abs=1e-9)


def test_no_time_overlap(drive, tmp_path):
    d, truth = drive
    odo = read_odometer(d / "odometer.csv")
    with pytest.raises(InputError, match=r"gnss_ll\.csv .* and odometer\.csv .* do not overlap"):
        check_overlap(truth["t"] + 1000.0, odo.t, "gnss_ll.csv", "odometer.csv")
