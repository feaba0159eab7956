"""UKF square roots and repairs: the source's failure case (alpha = 1e-3, 4 states, a
covariance a plain Cholesky cannot factor) survived and recorded; square-root choices agree."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from tmmkit.filters import EKF, UKF, MeasurementSequence, SquareRootUKF, smooth
from tmmkit.filters.sqrt import sqrt_factor
from tmmkit.motion import model, position, speed

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def parked_start_drive(K=1500, seed=0):
    """CV drive in projected coordinates starting parked (speed known exactly: variance 0),
    with stops; GNSS 2 m and odometer 0.05 m/s every second."""
    m = model("cv")
    pm, sm = position(m), speed(m)
    rng = np.random.default_rng(seed)
    t = np.arange(K) * 1.0
    sp = np.clip(8 * np.sin(2 * np.pi * (t - 30) / 160), 0, None)
    sp[:30] = 0.0
    hd = 0.3 + 0.002 * t
    X = np.zeros((K, 4))
    X[:, 1], X[:, 3] = sp * np.cos(hd), sp * np.sin(hd)
    X[:, 0] = 396000 + np.cumsum(X[:, 1])
    X[:, 2] = 4990000 + np.cumsum(X[:, 3])
    zg = X[:, [0, 2]] + 2.0 * rng.standard_normal((K, 2))
    zo = np.abs(sp + 0.05 * rng.standard_normal(K))
    seq = MeasurementSequence.from_streams([(pm, t, zg, np.eye(2) * 4), (sm, t, zo, [[0.0025]])])
    return m, pm, seq, X, t


def test_source_failure_case_survived():
    m, pm, seq, X, t = parked_start_drive()
    Q = m.process_noise(1.0, sigma_accel=0.5)
    x0 = X[0].copy()
    P0 = np.diag([4.0, 0.0, 4.0, 0.0])  # parked: velocity known exactly
    # the plain algorithm (FilterPy, like the thesis's MATLAB) stops with a LinAlgError
    pts = MerweScaledSigmaPoints(4, 1e-3, 2.0, 0.0)
    f = UnscentedKalmanFilter(4, 2, 1.0, pm.h, lambda s, dt: m.f(s, dt), pts)
    f.x, f.P, f.Q, f.R = x0.copy(), P0.copy(), Q, np.eye(2) * 4
    with pytest.raises(np.linalg.LinAlgError):
        f.predict()
    r = UKF(m, Q, alpha=1e-3).run(seq, x0, P0, t0=-1.0)
    assert r.repairs, "the repair must be recorded"
    assert r.repairs[0][0] == 0 and "cholesky failed" in r.repairs[0][1]
    assert np.all(np.isfinite(r.x)) and len(r.x) == len(seq)
    assert np.all(np.linalg.eigvalsh(r.P).min(axis=1) > -1e-9)
    # and the result is as good as the EKF on the same data
    ref = EKF(m, Q).run(seq, x0, P0, t0=-1.0)
    truth = X[np.searchsorted(t, seq.t)]
    err = np.sqrt(np.mean(np.sum((r.x - truth)[:, [0, 2]] ** 2, axis=1)))
    err_ekf = np.sqrt(np.mean(np.sum((ref.x - truth)[:, [0, 2]] ** 2, axis=1)))
    assert err < 1.1 * err_ekf
    smooth(r)
    assert np.all(np.isfinite(r.x_smooth))
    # the smoother after the repaired start: as good as the EKF's (peer; 0.892 vs 0.878 m) and
    # better than the filter (1.43 m; 2 m GNSS noise)
    es = np.sqrt(np.mean(np.sum((r.x_smooth - truth)[:, [0, 2]] ** 2, axis=1)))
    ref_s = smooth(ref).x_smooth
    es_ekf = np.sqrt(np.mean(np.sum((ref_s - truth)[:, [0, 2]] ** 2, axis=1)))
    assert es < 1.05 * es_ekf and es < 0.7 * err


def test_sqrt_factor_repairs_are_recorded():
    rep = []
    P = np.array([[1.0, 1.0], [1.0, 1.0 - 1e-13]])  # indefinite by rounding
    S = sqrt_factor(P, "cholesky", 7, rep)
    np.testing.assert_allclose(S @ S.T, P, atol=1e-12)
    assert rep and rep[0][0] == 7
    rep2 = []
    S = sqrt_factor(np.diag([4.0, 1.0]), "cholesky", 0, rep2)
    assert rep2 == [] and np.allclose(S, np.diag([2.0, 1.0]))


@pytest.mark.parametrize("method", ["eigen", "svd"])
def test_sqrt_methods_same_filter(method):
    """The unscented transform is exact for the linear CV model whatever the square root."""
    m, pm, seq, X, _t = parked_start_drive(K=200, seed=3)
    Q = m.process_noise(1.0, sigma_accel=0.5)
    x0, P0 = X[0].copy(), np.diag([4.0, 0.01, 4.0, 0.01])
    seq_pos = MeasurementSequence.from_streams(
        [(pm, seq.t[seq.kind == 0], seq.z[seq.kind == 0], np.eye(2) * 4)]
    )
    a = UKF(m, Q, sqrt="cholesky").run(seq_pos, x0, P0)
    b = UKF(m, Q, sqrt=method).run(seq_pos, x0, P0)
    c = EKF(m, Q).run(seq_pos, x0, P0)
    np.testing.assert_allclose(b.x, a.x, atol=1e-7)
    np.testing.assert_allclose(a.x, c.x, atol=1e-7)
    np.testing.assert_allclose(b.P, c.P, atol=1e-9)


def test_square_root_ukf_matches_ukf_and_survives():
    m = model("ctra")
    pm, sm = position(m), speed(m)
    rng = np.random.default_rng(4)
    t = np.arange(80) * 1.0
    X = np.array([m.f(np.array([0.0, 0.0, 0.3, 8.0, 0.2, 0.05]), tt) for tt in t])
    seq = MeasurementSequence.from_streams(
        [
            (pm, t, X[:, :2] + 2 * rng.standard_normal((80, 2)), np.eye(2) * 4),
            (sm, t + 0.5, X[:, 3:4] + 0.1 * rng.standard_normal((80, 1)), [[0.01]]),
        ]
    )
    Q = np.diag([1e-3, 1e-3, 1e-4, 0.02, 0.05, 1e-3])
    x0 = np.array([0.5, -0.5, 0.25, 7.5, 0.0, 0.0])
    P0 = np.diag([4.0, 4.0, 0.1, 1.0, 0.5, 0.01])
    for alpha in (1.0, 0.1):
        a = UKF(m, Q, alpha=alpha).run(seq, x0, P0)
        b = SquareRootUKF(m, Q, alpha=alpha).run(seq, x0, P0)
        np.testing.assert_allclose(b.x, a.x, atol=1e-8)
        np.testing.assert_allclose(b.P, a.P, atol=1e-8)
    # alpha = 1e-3: W0c ~ -1e6, the factor needs downdates; it completes and stays close
    a = UKF(m, Q, alpha=1e-3).run(seq, x0, P0)
    b = SquareRootUKF(m, Q, alpha=1e-3).run(seq, x0, P0)
    np.testing.assert_allclose(b.x[:, :2], a.x[:, :2], atol=1e-4)


def test_square_root_repairs_closed_forms():
    """Each outcome of the square root on 2 x 2 matrices with closed-form answers."""
    from tmmkit.filters.sqrt import sqrt_factor

    # lower triangle [[2, -2.5], [-2.5, 2]] indefinite, the symmetrised [[2, .25], [.25, 2]] is
    # positive definite: its Cholesky factor
    rep = []
    S = sqrt_factor(np.array([[2.0, 3.0], [-2.5, 2.0]]), "cholesky", 7, rep)
    assert rep == [(7, "cholesky failed: symmetrised the covariance")]
    np.testing.assert_allclose(S, np.linalg.cholesky([[2.0, 0.25], [0.25, 2.0]]), rtol=1e-14)
    # [[1, 2], [2, 1]]: eigenvalues 3 and -1 along (1, 1) and (1, -1): the clipped square root
    # reproduces 3 u u' = 1.5 [[1, 1], [1, 1]]
    indefinite = np.array([[1.0, 2.0], [2.0, 1.0]])
    rep = []
    S = sqrt_factor(indefinite, "cholesky", 3, rep)
    assert rep == [(3, "cholesky failed: eigen square root, 1 negative eigenvalue(s) clipped to 0")]
    np.testing.assert_allclose(S @ S.T, np.full((2, 2), 1.5), atol=1e-14)
    rep = []
    S = sqrt_factor(indefinite, "eigen", 4, rep)
    assert rep == [(4, "eigen square root: 1 negative eigenvalue(s) clipped")]
    np.testing.assert_allclose(S @ S.T, np.full((2, 2), 1.5), atol=1e-14)
    # positive definite: eigen = V diag(sqrt(lambda)) (peer: numpy's eigh), not the Cholesky
    # factor; svd the same product; nothing recorded
    P = np.array([[4.0, 2.0], [2.0, 3.0]])
    lam, V = np.linalg.eigh(P)
    rep = []
    S = sqrt_factor(P, "eigen", 0, rep)
    np.testing.assert_allclose(S, V * np.sqrt(lam), rtol=1e-12)
    assert abs(S[0, 1]) > 0.5  # not lower triangular
    np.testing.assert_allclose(sqrt_factor(P, "cholesky", 0, rep), np.linalg.cholesky(P))
    Ssvd = sqrt_factor(P, "svd", 0, rep)
    np.testing.assert_allclose(Ssvd @ Ssvd.T, P, rtol=1e-12)
    assert rep == []


def test_innovation_inverse_failures_are_named():
    """The closed-form 1x1 / 2x2 inverses and Gauss-Jordan beyond, their failure codes and the
    messages they become."""
    from tmmkit.filters.gaussian import update_error
    from tmmkit.filters.kernels import small_inverse_into

    def msg(S):
        S = np.asarray(S, dtype=float)
        out = np.empty_like(S)
        code, value = small_inverse_into(S, out)
        return str(update_error(code, value, 5, "fix")), out

    assert msg([[-1.0]])[0] == "epoch 5: innovation variance of fix is -1.0"
    assert msg([[1.0, 2.0], [2.0, 1.0]])[0].endswith(
        "innovation covariance of fix is not positive definite"
    )
    assert msg(np.ones((3, 3)))[0].endswith("innovation covariance of fix is singular")
    for S in (
        [[4.0]],
        [[4.0, 1.0], [1.0, 3.0]],
        [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]],
    ):
        np.testing.assert_allclose(msg(S)[1], np.linalg.inv(S), rtol=1e-12)  # peer: numpy
