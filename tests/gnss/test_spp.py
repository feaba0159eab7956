"""Single point positioning: exact recovery on simulated pseudoranges (with the exact Sagnac
rotation, independent of the first-order model used), robustness to gross errors, and the plain
fix on the real Berlin drive (smartLoc): median horizontal error ~28 m as documented."""

from __future__ import annotations

import numpy as np
import pytest

from tmmkit.frames.geodetic import ecef_to_enu, ecef_to_geodetic, geodetic_to_ecef
from tmmkit.gnss.spp import C_LIGHT, OMEGA_E, epochs_from_pseudoranges, single_point_positioning
from tmmkit.io.smartloc import Pseudoranges, read_smartloc


def simulated(rng, n_epochs=20, n_sats=10, bias=None):
    rx = np.asarray(geodetic_to_ecef(52.5096, 13.3760, 60.0))
    t, rho, sat, sys_, sid = [], [], [], [], []
    for k in range(n_epochs):
        pos = rx + np.array([k * 5.0, -k * 2.0, k * 1.0])
        # satellites on a 26,560 km sphere, above the horizon
        for s in range(n_sats):
            while True:
                d = rng.normal(size=3)
                d /= np.linalg.norm(d)
                X = 26_560e3 * d
                if np.dot(X - pos, pos / np.linalg.norm(pos)) > 0.2 * np.linalg.norm(X - pos):
                    break
            tau = np.linalg.norm(X - pos) / C_LIGHT
            th = OMEGA_E * tau  # exact Earth rotation during travel, then the plain range
            Rz = np.array([[np.cos(th), np.sin(th), 0], [-np.sin(th), np.cos(th), 0], [0, 0, 1]])
            system = 1 if s % 2 == 0 else 4
            clock = 1234.5 if system == 1 else -321.0
            r = np.linalg.norm(Rz @ X - pos) + clock
            t.append(float(k))
            rho.append(r)
            sat.append(X)
            sys_.append(system)
            sid.append(s)
    rho = np.array(rho)
    if bias is not None:
        rho = rho + bias(len(rho))
    n = len(rho)
    pr = Pseudoranges(
        np.array(t),
        rho,
        np.full(n, 1.0),
        np.array(sat),
        np.array(sid),
        np.array(sys_),
        np.full(n, 45.0),
        np.full(n, 45.0),
    )
    truth = rx + np.array([[k * 5.0, -k * 2.0, k * 1.0] for k in range(n_epochs)])
    return pr, truth


def test_exact_recovery_with_sagnac_and_two_clocks():
    pr, truth = simulated(np.random.default_rng(0))
    ep = epochs_from_pseudoranges(pr)
    assert ep.systems == ["GPS", "GLONASS"]
    res = single_point_positioning(ep, method="ls")
    # first-order Sagnac vs the exact rotation: well below a millimetre
    np.testing.assert_allclose(res.ecef, truth, atol=1e-3)
    np.testing.assert_allclose(res.clocks, np.tile([1234.5, -321.0], (20, 1)), atol=1e-3)
    assert np.all(res.dop["pdop"] > 0) and np.all(res.ok)


def test_robust_fix_survives_gross_errors():
    rng = np.random.default_rng(1)

    def bias(n):
        b = np.zeros(n)
        b[rng.choice(n, n // 5, replace=False)] = rng.uniform(
            50, 150, n // 5
        )  # NLOS-like, positive
        return b

    pr, truth = simulated(np.random.default_rng(2), n_sats=12, bias=bias)
    ep = epochs_from_pseudoranges(pr)
    ls = single_point_positioning(ep, method="ls")
    err_ls = np.linalg.norm(ls.ecef - truth, axis=1)
    for method in ("bisquare", "hampel", "snooping"):
        rob = single_point_positioning(ep, method=method, seed=0)
        err = np.linalg.norm(rob.ecef - truth, axis=1)
        assert np.median(err) < 0.05 * np.median(err_ls), method
        assert np.median(err) < 1.0, method


def test_too_few_satellites_is_reported_not_nan_silently():
    pr, _ = simulated(np.random.default_rng(3), n_epochs=2, n_sats=4)
    res = single_point_positioning(epochs_from_pseudoranges(pr))
    assert not res.ok.any()
    assert all("too few" in s for s in res.status)


def test_berlin_plain_and_robust_fixes(shared_data):
    d = shared_data / "smartloc-berlin-potsdamer-platz"
    inp = read_smartloc(d / "Berlin_Potsdamer_Platz_Input.txt")
    gt = read_smartloc(d / "Berlin_Potsdamer_Platz_GT.txt")
    ep = epochs_from_pseudoranges(inp.pseudoranges)
    np.testing.assert_allclose(ep.t, gt.truth_t, atol=1e-6)
    origin = tuple(float(v) for v in ecef_to_geodetic(gt.truth_ecef[0]))
    truth = ecef_to_enu(gt.truth_ecef, origin)

    def err2d(res):
        return np.hypot(*(ecef_to_enu(res.ecef, origin) - truth)[:, :2].T)

    ls = err2d(single_point_positioning(ep, method="ls"))
    # The data README: a plain LS fix has a median horizontal error ~28 m, 95th percentile ~62 m.
    assert np.median(ls) == pytest.approx(28, abs=1.5)
    assert np.percentile(ls, 95) == pytest.approx(62, abs=3)
    rob = err2d(single_point_positioning(ep, method="bisquare", seed=0))
    assert np.median(rob) < 0.75 * np.median(ls)
