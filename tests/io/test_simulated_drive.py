"""A simulated vehicle (truth known) written to the generic formats and read back: positions in
lat/lon, UTM and local CSV, an ECEF reference at another lever arm, odometer CSVs (speed and
pulses); the evaluation recovers exact numbers."""

from __future__ import annotations

import numpy as np
import pytest

from simdrive import FRAME, GAIN, LEVER_GNSS, LEVER_REF, ORIGIN, simulate, write_drive
from tmmkit.errors import InputError
from tmmkit.fusion.evaluate import compare, error_metrics, evaluate, speed_vs_odometer
from tmmkit.io.formats import detect_format, read_track
from tmmkit.io.odometer import (
    check_overlap,
    read_odometer,
    resample,
    resampling_difference,
)
from tmmkit.io.trajectory import Trajectory


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    return write_drive(tmp_path_factory.mktemp("drive"))


def test_formats_detected(drive):
    d, _ = drive
    assert [
        detect_format(d / f)
        for f in ("gnss_ll.csv", "gnss_utm.csv", "reference.csv", "odometer.csv", "pulses.csv")
    ] == ["csv", "csv", "ecef-csv", "odometer-csv", "odometer-csv"]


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
    gnss = Trajectory(
        t=truth["t"],
        e=truth["e"],
        n=truth["n"],
        u=truth["u"],
        frame=FRAME,
        heading=truth["heading"],
        name="gnss",
    )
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
    gnss = Trajectory(
        t=truth["t"], e=truth["e"] + de, n=truth["n"] + dn, frame=FRAME, heading=truth["heading"]
    )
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
    sim = simulate()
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
    sv = speed_vs_odometer(
        Trajectory(t=truth["t"], e=truth["e"], n=truth["n"], frame=FRAME, speed=truth["speed"]),
        odo.scaled(1.0065),
    )
    assert sv["speed_diff_mean"] == pytest.approx(-0.0065 * truth["speed"].mean(), abs=1e-9)


def test_no_time_overlap(drive, tmp_path):
    d, truth = drive
    odo = read_odometer(d / "odometer.csv")
    with pytest.raises(InputError, match=r"gnss_ll\.csv .* and odometer\.csv .* do not overlap"):
        check_overlap(truth["t"] + 1000.0, odo.t, "gnss_ll.csv", "odometer.csv")
