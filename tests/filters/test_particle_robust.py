"""The car-ready particle filters: the Student-t likelihood against its density, the
regularisation's moments, the ensemble Kalman move and the Gaussian smoother of the particle
moments against the exact Kalman filter and RTS smoother on a linear Gaussian problem."""

from __future__ import annotations

import numpy as np
import pytest
from drives import linear_cv_problem
from scipy.stats import multivariate_t

from tmmkit.filters import EKF, ParticleFilter, UnscentedParticleFilter
from tmmkit.filters import smooth as smooth_result
from tmmkit.filters.particle import kernel_bandwidth, weighted_moments
from tmmkit.motion import model, position
from tmmkit.robust.norms import StudentT


def test_student_norm_is_the_multivariate_t_density():
    rng = np.random.default_rng(2)
    R = np.array([[4.0, 1.0], [1.0, 9.0]])
    nu = 4.0
    d = rng.standard_normal((50, 2)) * 30.0
    u = np.sqrt(np.einsum("ni,ij,nj->n", d, np.linalg.inv(R), d))
    logpdf = multivariate_t(loc=np.zeros(2), shape=R, df=nu).logpdf(d)
    rho = StudentT(nu, dim=2).rho(u)
    # -log p = rho + const: the same differences between residuals (to rounding)
    np.testing.assert_allclose(-(logpdf - logpdf[0]), rho - rho[0], atol=1e-10)
    t = StudentT(nu, dim=2)
    h = 1e-6
    np.testing.assert_allclose(t.psi(u), (t.rho(u + h) - t.rho(u - h)) / (2 * h), rtol=1e-6)
    np.testing.assert_allclose(t.psi_deriv(u), (t.psi(u + h) - t.psi(u - h)) / (2 * h),
                               rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(t.weights(u), t.psi(u) / u, rtol=1e-12)


def test_pf_robust_log_weights_follow_the_t_density():
    m = model("cv")
    pm = position(m)
    pf = ParticleFilter(m, np.eye(4), 10, likelihood=StudentT(3.0, dim=2))
    rng = np.random.default_rng(5)
    X = rng.standard_normal((10, 4)) * 20.0
    z, R = np.array([3.0, -2.0]), np.diag([9.0, 4.0])
    nll = pf.neg_log_likelihood(pm, pm.h(X), z, np.linalg.inv(R))
    ref = -multivariate_t(loc=z, shape=R, df=3.0).logpdf(pm.h(X))
    np.testing.assert_allclose(nll - nll[0], ref - ref[0], atol=1e-10)
    pf.robust_kinds = ("speed",)  # the position is then Gaussian
    nll = pf.neg_log_likelihood(pm, pm.h(X), z, np.linalg.inv(R))
    d = pm.h(X) - z
    np.testing.assert_allclose(nll, 0.5 * np.einsum("ni,ij,nj->n", d, np.linalg.inv(R), d))


def test_regularisation_keeps_mean_and_covariance():
    m = model("ctrv")
    N = 20000
    pf = ParticleFilter(m, np.eye(5), N, seed=0)
    assert pf.h == pytest.approx((4.0 / (N * 7.0)) ** (1.0 / 9.0)) == kernel_bandwidth(N, 5)
    rng = np.random.default_rng(1)
    mean = np.array([1.0, 2.0, 3.0, 8.0, 0.1])
    A = rng.standard_normal((5, 5)) * 0.3
    P = A @ A.T + 0.01 * np.eye(5)
    X = mean + rng.standard_normal((N, 5)) @ np.linalg.cholesky(P).T
    X[:, 2] = np.arctan2(np.sin(X[:, 2]), np.cos(X[:, 2]))
    copies = X[rng.integers(0, N, N)]
    Y = pf.regularised(copies, mean, P, rng, 0, [])
    assert np.unique(Y[:, 0]).size == N  # no two copies left equal
    w = np.full(N, 1.0 / N)
    mY, PY = weighted_moments(Y, w, pf.angle)
    sd = np.sqrt(np.diag(P))
    # Monte Carlo: mean within 4 sigma / sqrt(N), covariance within 5 %
    assert np.all(np.abs(mY - mean) < 4 * sd / np.sqrt(N) + 1e-12)
    np.testing.assert_allclose(PY, P, atol=0.05 * np.outer(sd, sd).max())


X0, PRIOR = np.array([0.0, 5.0, 0.0, 1.0]), np.diag([4.0, 1.0, 4.0, 1.0])


def z_scores(a, b, P):
    return np.abs(a - b) / np.sqrt(np.einsum("kii->ki", P))


def test_pf_smoother_matches_rts_on_linear_gaussian():
    m, Q, seq, _X = linear_cv_problem()
    kf = smooth_result(EKF(m, Q).run(seq, X0, PRIOR))
    pf = smooth_result(ParticleFilter(m, Q, 20000, seed=3).run(seq, X0, PRIOR))
    # Monte Carlo error of the moments ~ 0.01 sigma at 2e4 particles, carried through the
    # backward pass: bound at 0.15 sigma (max) of the smoothed sigma, covariances within 15 %
    z = z_scores(pf.x_smooth, kf.x_smooth, kf.P_smooth)
    assert np.median(z) < 0.05 and z.max() < 0.2, z.max()
    np.testing.assert_allclose(np.einsum("kii->ki", pf.P_smooth)[5:-1],
                               np.einsum("kii->ki", kf.P_smooth)[5:-1], rtol=0.15)
    # the smoother helps: the smoothed sigma is below the filtered one
    assert np.all(np.einsum("kii->ki", pf.P_smooth)[:-1, 0] < np.einsum("kii->ki", pf.P)[:-1, 0])


def test_kalman_move_matches_kalman_on_linear_gaussian():
    m, Q, seq, _X = linear_cv_problem(K=30, seed=4, with_velocity=True)
    kf = smooth_result(EKF(m, Q).run(seq, X0, PRIOR))
    pf = ParticleFilter(m, Q, 20000, seed=7)
    pf.kalman_kinds = ("velocity",)
    res = smooth_result(pf.run(seq, X0, PRIOR))
    z = z_scores(res.x, kf.x, kf.P)
    assert np.median(z) < 0.05 and z.max() < 0.2, z.max()
    np.testing.assert_allclose(np.einsum("kii->ki", res.P)[5:], np.einsum("kii->ki", kf.P)[5:],
                               rtol=0.15)
    zs = z_scores(res.x_smooth, kf.x_smooth, kf.P_smooth)
    assert np.median(zs) < 0.08 and zs.max() < 0.3, zs.max()
    # the velocity events move the particles, they do not weight them
    ess, resampled = res.extras["ess"], res.extras["resampled"]
    i = np.flatnonzero(seq.kind == 1)
    np.testing.assert_allclose(ess[i], np.where(resampled[i - 1], 20000, ess[i - 1]), rtol=1e-9)


def test_upf_smoother_matches_rts_on_linear_gaussian():
    m, Q, seq, _X = linear_cv_problem(K=30, seed=5, with_velocity=True)
    kf = smooth_result(EKF(m, Q).run(seq, X0, PRIOR))
    upf = UnscentedParticleFilter(m, Q, 2000, seed=4)
    upf.kalman_kinds = ("velocity",)
    res = smooth_result(upf.run(seq, X0, PRIOR))
    z = z_scores(res.x, kf.x, kf.P)
    assert np.median(z) < 0.08 and z.max() < 0.35, z.max()
    zs = z_scores(res.x_smooth, kf.x_smooth, kf.P_smooth)
    assert np.median(zs) < 0.1 and zs.max() < 0.4, zs.max()


def test_kalman_move_localises_the_calibration_states():
    from tmmkit.motion import yaw_rate
    from tmmkit.motion.calibrated import Calibrated, odometer_speed

    m = Calibrated(model("ctra"), scale=True)
    pf = ParticleFilter(m, np.eye(m.dim), 500, seed=0, rao_blackwell=False)  # sampled states
    rng = np.random.default_rng(3)
    X = np.array([0.0, 0.0, 0.3, 10.0, 0.0, 0.05, 1.0]) + rng.standard_normal((500, 7)) * [
        1.0, 1.0, 0.05, 0.5, 0.2, 0.02, 0.03]
    w = np.full(500, 1 / 500)
    xp, _ = weighted_moments(X, w, pf.angle)
    for mm, z, R in ((yaw_rate(m), np.array([0.06]), np.array([[1e-4]])),
                     (odometer_speed(m), np.array([10.2]), np.array([[2.5e-3]]))):
        Z = mm.h(X)
        zbar, Sz = weighted_moments(Z, w, mm.angle_index)
        Y = pf.kalman_move(X, Z, w, xp, zbar, Sz, z, R, mm, rng)
        moved = np.abs(Y[:, 6] - X[:, 6]).max()
        if mm.kind == "yaw_rate":  # the yaw rate does not read the odometer scale
            assert moved == 0.0
        else:  # the speed reads it
            assert moved > 1e-4
        assert np.abs(Y[:, 5] - X[:, 5]).max() > 0.0
