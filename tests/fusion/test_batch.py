"""The robust batch adjustment of fixes + odometer (tmmkit.fusion.batch) on simulated drives with
known truth (tmmkit.simulate.drive): self-calibration, noise from the data, robustness, and the
exact redundancy numbers of its block-tridiagonal solver."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from tmmkit.fusion.batch import batch_adjustment
from tmmkit.fusion.graph import BorderedBanded
from tmmkit.io.formats import read_track
from tmmkit.io.odometer import read_odometer
from tmmkit.simulate.drive import DriveSpec, simulate_drive


def _run(tmp_path, **spec):
    d = simulate_drive(DriveSpec(**spec))
    p = d.write(tmp_path)
    r = batch_adjustment(read_track(p["gnss"], frame=d.frame), read_odometer(p["odometer"]))
    tr = r.trajectory
    te, tn = d.truth_at(tr.t)
    rmse = float(np.sqrt(np.mean((tr.e - te) ** 2 + (tr.n - tn) ** 2)))
    nees = float(np.mean(((tr.e - te) / tr.sigma_e) ** 2 + ((tr.n - tn) / tr.sigma_n) ** 2))
    return d, r, rmse, nees


def test_white_fixes_and_a_scale_error(tmp_path):
    # 2 m white fixes at 5 Hz, odometer 2 % high: the scale is found (1/1.02 = 0.98039) to its
    # sigma, the fixes' variance factor is 1, and the trajectory is consistent (2D NEES ~ 2;
    # its mean over 600 strongly correlated epochs is looser than the chi2 band of 600 draws)
    d, r, rmse, nees = _run(tmp_path, duration=120, gnss_rate=5, gnss_white=2.0,
                            gnss_correlated=0.0, speed_scale_error=0.02, seed=11)
    assert rmse < 0.1 * d.gnss_rmse()
    assert r.scale == pytest.approx(1 / 1.02, abs=4 * r.scale_std)
    assert r.variance_factors["fixes"] == pytest.approx(1.0, abs=0.1)
    assert 0.5 < nees < 3.5
    assert r.converged and not r.extras["fix_error_structure"]["significant"]


def test_time_correlated_fixes_are_modelled(tmp_path):
    # a consumer receiver: 0.5 m white + 1.4 m Gauss-Markov (tau 10 s): the structure function
    # finds both parts and the correlation time, and the adjustment carries them as states
    d, r, rmse, nees = _run(tmp_path, duration=600, gnss_rate=2, gnss_white=0.5,
                            gnss_correlated=1.4, gnss_tau=10.0, speed_scale_error=0.02, seed=12)
    st = r.extras["fix_error_structure"]
    assert st["significant"]
    # 600 s hold ~60 correlation times: each part within a factor of 2 of the truth
    assert 0.25 < st["sigma_white"] < 1.0
    assert 0.7 < st["sigma_correlated"] < 2.8
    assert 5.0 < st["tau"] < 20.0
    assert rmse < 0.7 * d.gnss_rmse()
    assert 0.5 < nees < 3.5
    assert r.scale == pytest.approx(1 / 1.02, abs=4 * r.scale_std)


def test_multipath_bursts_are_rejected(tmp_path):
    # bursts of 25 m offsets lasting 5 s: their fixes get weight 0, the rest is centimetres
    d, r, rmse, _ = _run(tmp_path, duration=120, gnss_rate=5, gnss_white=1.0,
                         gnss_correlated=0.0, bursts_per_min=2, burst_size=25.0, seed=13)
    te, tn = d.truth_at(d.gnss_t)
    burst = np.hypot(d.gnss_e - te, d.gnss_n - tn) > 10.0
    assert burst.sum() >= 20  # at least one whole burst (5 s at 5 Hz)
    assert np.all(r.weights[burst] == 0.0)
    assert np.mean(r.weights[~burst] > 0.5) > 0.99
    assert rmse < 0.05 * d.gnss_rmse()


def test_leverages_equal_the_dense_hat_matrix():
    # rows touching two consecutive epochs and the border: diag(J N^-1 J') by the selected
    # inverse equals the dense computation, and the leverages sum to the number of unknowns
    rng = np.random.default_rng(0)
    K, q, g = 6, 3, 2
    m = K * q + g
    rows = []
    for k in range(K - 1):
        for _ in range(4):
            r = np.zeros(m)
            r[k * q : (k + 2) * q] = rng.normal(size=2 * q)
            r[-g:] = rng.normal(size=g) * (rng.uniform() < 0.5)
            rows.append(r)
    for k in range(K):
        r = np.zeros(m)
        r[k * q : (k + 1) * q] = rng.normal(size=q)
        rows.append(r)
    rows += [np.eye(m)[-1], np.eye(m)[-2]]
    J = np.array(rows)
    N = J.T @ J
    h = BorderedBanded(sp.csr_matrix(N), q, g).leverages(sp.csr_matrix(J))
    np.testing.assert_allclose(h, np.einsum("ij,jk,ik->i", J, np.linalg.inv(N), J), atol=1e-12)
    assert h.sum() == pytest.approx(m, abs=1e-10)
