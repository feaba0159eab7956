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


def test_bursty_nlos_errors_keep_the_white_model(tmp_path, monkeypatch):
    # urban NLOS-like fixes (the Berlin failure, docs/fusion.md): 2 m white + 3 m Gauss-Markov
    # (tau 5 s) + 30 m bursts of 8 s, 4 a minute (half the fixes), 5 Hz. The structure function
    # finds a correlated part; with it as states the white variance factor collapses (the states
    # absorb the bursts, whose robust weights stay at ~0.7) and the error is 5.74 m; the check
    # on that factor keeps the white model, whose robust weights reject the bursts: 2.03 m, with
    # the sigmas of the adjustment with the states (2D NEES 1.1; 71 with its own)
    import tmmkit.fusion.batch as batch

    spec = dict(duration=180, gnss_rate=5, gnss_white=2.0, gnss_correlated=3.0, gnss_tau=5.0,
                bursts_per_min=4, burst_size=30.0, burst_length=8.0, seed=31)
    d, r, rmse, nees = _run(tmp_path, **spec)
    te, tn = d.truth_at(d.gnss_t)
    burst = np.hypot(d.gnss_e - te, d.gnss_n - tn) > 15.0
    st = r.extras["fix_error_structure"]
    assert st["significant"] and not st["consistent"] and not r.correlated_states
    assert st["white_factor"] < 0.01  # 0.001 measured (the floor VCE_MIN_FACTOR)
    assert burst.mean() > 0.3  # 0.50
    assert np.mean(r.weights[burst]) < 0.05  # 0.00: rejected
    assert rmse < 0.1 * d.gnss_rmse()  # 2.03 m against 27.6 m
    assert r.extras["sigmas_from_states"] and r.variance_inflation() == 1.0
    assert 0.5 < nees < 3.5  # 1.12
    monkeypatch.setattr(batch, "WHITE_FACTOR_MIN", 0.0)  # the states kept, as before the check
    _, r_gm, rmse_gm, _ = _run(tmp_path / "gm", **spec)
    assert r_gm.correlated_states
    assert np.mean(r_gm.weights[burst]) > 0.5  # 0.73: the bursts not seen
    assert rmse_gm > 2.0 * rmse  # 5.74 m


def test_no_yaw_rate_ignores_a_bias_start_value(tmp_path):
    # without a yaw rate the bias is not observable: a start value from elsewhere (the pipeline's
    # dead-reckoning calibration gave 1.97 rad/s on a grid cell, 177 m batch error) is ignored
    d = simulate_drive(DriveSpec(duration=60, gnss_rate=5, gnss_white=1.0, gnss_correlated=0.0,
                                 yaw_rate=False, seed=14))
    p = d.write(tmp_path)
    fixes, odo = read_track(p["gnss"], frame=d.frame), read_odometer(p["odometer"])
    r0 = batch_adjustment(fixes, odo)
    r1 = batch_adjustment(fixes, odo, bias0=2.0)
    np.testing.assert_allclose(r1.trajectory.e, r0.trajectory.e, rtol=0, atol=1e-9)
    assert r1.yaw_rate_bias == r0.yaw_rate_bias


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


def test_selected_inverse_blocks_and_its_failures():
    # the compiled block-tridiagonal inverse (fusion.graph, loop kernels): its diagonal and first
    # off-diagonal blocks equal the dense inverse's, one epoch (K = 1) included; a singular or a
    # non-finite Schur complement, first or last, gives ok False (the NumericalError of
    # BorderedBanded.inverse_blocks), never blocks of NaN
    from tmmkit.fusion.graph import _block_tridiagonal_inverse

    rng = np.random.default_rng(1)
    K, q = 5, 3
    J = rng.normal(size=(40, K * q))
    N = J.T @ J + np.eye(K * q)
    for k in range(K):  # block tridiagonal: drop the blocks beyond the first off-diagonal
        N[k * q:(k + 1) * q, (k + 2) * q:] = N[(k + 2) * q:, k * q:(k + 1) * q] = 0.0
    D = np.array([N[k * q:(k + 1) * q, k * q:(k + 1) * q] for k in range(K)])
    U = np.array([N[k * q:(k + 1) * q, (k + 1) * q:(k + 2) * q] for k in range(K - 1)])
    Ni = np.linalg.inv(N)
    diag, off, ok = _block_tridiagonal_inverse(D, U)
    assert ok
    for k in range(K):
        np.testing.assert_allclose(diag[k], Ni[k * q:(k + 1) * q, k * q:(k + 1) * q],
                                   rtol=0, atol=1e-14)
    for k in range(K - 1):
        np.testing.assert_allclose(off[k], Ni[k * q:(k + 1) * q, (k + 1) * q:(k + 2) * q],
                                   rtol=0, atol=1e-14)
    one, none, ok = _block_tridiagonal_inverse(D[:1].copy(), U[:0].copy())
    assert ok and none.shape == (0, q, q)
    np.testing.assert_allclose(one[0], np.linalg.inv(D[0]), rtol=0, atol=1e-14)
    singular_first, singular_last, nan_mid, inf_last = D.copy(), D.copy(), D.copy(), D.copy()
    singular_first[0] = 0.0
    U_last = U.copy()
    U_last[-1] = 0.0
    singular_last[-1] = np.ones((q, q))
    nan_mid[2, 1, 1] = np.nan
    inf_last[-1, 0, 0] = np.inf
    for Dk, Uk in ((singular_first, U), (singular_last, U_last), (nan_mid, U), (inf_last, U)):
        assert not _block_tridiagonal_inverse(Dk, Uk)[2]
