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


def test_a_majority_of_late_ranges_is_told_from_the_clock():
    """6 of 16 satellites delayed by 20-30 m (NLOS) in every epoch, 1 m noise: the symmetric
    M-estimators let the clock absorb much of the common delay (hampel 16.5 m median error); the
    one-sided ``nlos`` estimator settles on the early, line-of-sight ranges (2.3 m). With 4 of 16
    late all robust starts find the truth; with 9 of 16 (a majority) no per-epoch estimator
    does (17-33 m): docs/fusion.md."""
    rng = np.random.default_rng(5)

    def bias(n):
        b = np.zeros(n)
        late = (np.arange(n) % 16) < 6
        b[late] = rng.uniform(20.0, 30.0, late.sum())
        return b + rng.normal(0.0, 1.0, n)

    pr, truth = simulated(np.random.default_rng(6), n_sats=16, bias=bias)
    ep = epochs_from_pseudoranges(pr)
    err = {
        m: np.median(np.linalg.norm(single_point_positioning(ep, method=m).ecef - truth, axis=1))
        for m in ("hampel", "nlos")
    }
    assert err["nlos"] < 3.0
    assert err["nlos"] < 0.25 * err["hampel"]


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
    # the one-sided estimator with the pipeline's C/N0 weighting and mask halves the median
    # (this version: 13.48 m against 27.78 m; hampel 15.67 m)
    nlos = err2d(single_point_positioning(ep, method="nlos", weighting="cn0", min_cn0=30.0))
    assert np.nanmedian(nlos) < 0.5 * np.median(ls)


def _epochs(spec, rng, outliers=()):
    """Epochs from (n_gps, n_glonass) per epoch, with +bias outliers at (epoch, satellite)."""
    rx = np.asarray(geodetic_to_ecef(52.5096, 13.3760, 60.0))
    rows = []
    for t, (ng, nr) in enumerate(spec):
        for s in range(ng + nr):
            while True:
                d = rng.normal(size=3)
                X = 26_560e3 * d / np.linalg.norm(d)
                if np.dot(X - rx, rx / np.linalg.norm(rx)) > 0.2 * np.linalg.norm(X - rx):
                    break
            system = 1 if s < ng else 4
            rho = (
                np.linalg.norm(X - rx)
                + OMEGA_E / C_LIGHT * (X[0] * rx[1] - X[1] * rx[0])
                + (100.0 if system == 1 else -50.0)
                + 0.5 * rng.normal()
            )
            rho += 300.0 if (t, s) in outliers else 0.0
            rows.append([t, rho, 1.0, *X, s, system, 45.0, 45.0])
    a = np.array(rows)
    pr = Pseudoranges(
        a[:, 0],
        a[:, 1],
        a[:, 2],
        a[:, 3:6],
        a[:, 6].astype(int),
        a[:, 7].astype(int),
        a[:, 8],
        a[:, 9],
    )
    return epochs_from_pseudoranges(pr), rx


def test_an_epoch_without_one_constellation_keeps_the_robust_start_and_redundancy():
    # epoch 1 has no GLONASS satellite: its clock column is empty (found in review)
    errors = []
    for trial in range(10):
        ep, rx = _epochs([(6, 3), (8, 0)], np.random.default_rng(100 + trial), {(1, 0), (1, 1)})
        r = single_point_positioning(ep, method="hampel", start="lts", seed=trial)
        errors.append(np.linalg.norm(r.ecef[1] - rx))
    assert np.median(errors) < 5.0  # two 300 m outliers among 8: the LTS start isolates them
    ep, rx = _epochs([(6, 3), (5, 0)], np.random.default_rng(3))
    r = single_point_positioning(ep, method="ls")
    assert np.isfinite(r.sigma0[1])  # f = 5 - 4 = 1, not 5 - 5
    # its definition with f = 1: sigma0^2 = v'Pv / 1, P = 1 / var ("given" weighting)
    v = ep.valid[1]
    vpv = np.sum(r.residuals[1, v] ** 2 / ep.var[1, v])
    assert r.n_used[1] == 5 and r.sigma0[1] == pytest.approx(np.sqrt(vpv), rel=1e-10)
    ep, rx = _epochs([(6, 0), (6, 3)], np.random.default_rng(5), {(0, 2)})
    r = single_point_positioning(ep, method="snooping")
    assert r.rejected(0) == [2]
    assert np.linalg.norm(r.ecef[0] - rx) < 5.0


def test_priors_act_in_every_method():
    ep, rx = _epochs([(8, 0)], np.random.default_rng(7))
    h = float(ecef_to_geodetic(rx)[2])
    # a 3-satellite epoch is solvable with height aiding
    ep3, _ = _epochs([(3, 0)], np.random.default_rng(8))
    for method in ("ls", "hampel", "snooping"):
        assert single_point_positioning(ep3, method=method, height=h, sigma_height=0.5).ok.all()
    shifted = rx + np.array([[30.0, -20.0, 0.0]])
    plain = single_point_positioning(ep, method="snooping")
    aided = single_point_positioning(ep, method="snooping", prior=(shifted, np.array([0.5])))
    assert np.linalg.norm(aided.ecef[0] - plain.ecef[0]) > 10.0
