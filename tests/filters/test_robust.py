"""Gating and the Huber-weighted update: one multipath fix cannot drag the trajectory."""

from __future__ import annotations

import numpy as np
import pytest

from tmmkit.filters import EKF, UKF, MeasurementSequence
from tmmkit.filters.result import DOWNWEIGHTED, GATED
from tmmkit.filters.robust import RobustUpdate
from tmmkit.motion import model, position, speed


def drive_with_multipath(seed=2):
    m = model("ctrv")
    pm, sm = position(m), speed(m)
    rng = np.random.default_rng(seed)
    t = np.arange(120) * 1.0
    X = np.array([m.f(np.array([0.0, 0.0, 0.2, 10.0, 0.02]), tt) for tt in t])
    zg = X[:, :2] + 1.0 * rng.standard_normal((120, 2))
    zg[60] += [40.0, -25.0]  # one multipath fix
    zo = X[:, 3:4] + 0.1 * rng.standard_normal((120, 1))
    seq = MeasurementSequence.from_streams([(pm, t, zg, np.eye(2)), (sm, t, zo, [[0.01]])])
    return m, seq, X, t


def pos_err_at(r, X, t, k):
    i = np.flatnonzero((r.t == t[k]) & (r.kind == 0))[0]
    return float(np.hypot(*(r.x[i, :2] - X[k, :2])))


def test_gate_rejects_the_multipath_fix():
    m, seq, X, t = drive_with_multipath()
    Q = m.noise(sigma_accel=0.3, sigma_yaw_accel=0.05)
    x0, P0 = X[0], np.diag([1.0, 1.0, 0.01, 0.1, 1e-3])
    plain = UKF(m, Q).run(seq, x0, P0)
    gated = UKF(m, Q, gate=0.999).run(seq, x0, P0)
    k_event = np.flatnonzero((gated.t == 60.0) & (gated.kind == 0))[0]
    assert gated.status[k_event] == GATED
    assert list(gated.rejected) == [k_event]
    assert pos_err_at(plain, X, t, 60) > 5.0
    assert pos_err_at(gated, X, t, 60) < 1.5
    # the gate removed only the outlier: elsewhere the two runs agree exactly
    np.testing.assert_allclose(gated.x[:k_event], plain.x[:k_event])


def test_huber_downweights_the_multipath_fix():
    m, seq, X, t = drive_with_multipath()
    Q = m.noise(sigma_accel=0.3, sigma_yaw_accel=0.05)
    x0, P0 = X[0], np.diag([1.0, 1.0, 0.01, 0.1, 1e-3])
    plain = EKF(m, Q).run(seq, x0, P0)
    hub = EKF(m, Q, huber_k=1.5).run(seq, x0, P0)
    k_event = np.flatnonzero((hub.t == 60.0) & (hub.kind == 0))[0]
    assert hub.status[k_event] == DOWNWEIGHTED
    e_plain, e_hub = pos_err_at(plain, X, t, 60), pos_err_at(hub, X, t, 60)
    assert e_hub < 0.25 * e_plain
    # the M-estimate (closed form of the IRLS fixed point): the Huber psi of each standardised
    # posterior residual is k, w_i |e_i| = k, with the posterior residual reproduced from the
    # inflated R_eff = D R D (R = I here; R != I below)
    w = assert_huber_fixed_point(hub, k_event, np.eye(2), 1.5)
    assert np.all(w < 0.1)  # a 40 m / 25 m error: both components are downweighted


def assert_huber_fixed_point(r, k, R, huber_k):
    """The update at event k is the Huber M-estimate: its posterior residual r_post = z - h(x)
    equals R_eff (HPH + R_eff)^-1 nu with R_eff = D R D, D = diag(w^-1/2), and the weights are
    w_i = min(1, huber_k / |e_i|) of the standardised residuals e_i = r_post_i / sqrt(R_ii).
    Returns w."""
    nu = r.innovation[k, :2]
    HPH = r.S[k, :2, :2] - R
    r_post = nu - (r.x[k, :2] - r.x_pred[k, :2])  # position measured directly
    e = r_post / np.sqrt(np.diag(R))
    w = np.minimum(1.0, huber_k / np.abs(e))
    d = 1.0 / np.sqrt(w)
    R_eff = R * np.outer(d, d)
    np.testing.assert_allclose(r_post, R_eff @ np.linalg.solve(HPH + R_eff, nu), rtol=1e-7)
    np.testing.assert_allclose((w * np.abs(e))[w < 1], huber_k, rtol=1e-9)  # psi(e) = k
    return w


@pytest.mark.parametrize(
    "R",
    [np.eye(2) * 4.0, np.array([[4.0, 1.2], [1.2, 2.25]])],
    ids=["4I", "correlated"],
)
def test_huber_standardises_by_the_measurement_sigma(R):
    """R != I: the residuals are standardised by sqrt(R_ii) (dividing by R_ii instead is the
    same for R = I only); the fixed point then holds with the weights of sqrt(R_ii)."""
    m, seq, X, t = drive_with_multipath()
    ig = seq.kind == 0
    rng = np.random.default_rng(7)
    zg = X[:, :2] + rng.standard_normal((120, 2)) @ np.linalg.cholesky(R).T
    zg[60] += [40.0, -25.0]
    seq = MeasurementSequence.from_streams(
        [(seq.models[0], t, zg, R), (seq.models[1], seq.t[~ig], seq.z[~ig, :1], [[0.01]])]
    )
    Q = m.noise(sigma_accel=0.3, sigma_yaw_accel=0.05)
    x0, P0 = X[0], np.diag([4.0, 4.0, 0.01, 0.1, 1e-3])
    for f in (EKF(m, Q, huber_k=1.5), UKF(m, Q, huber_k=1.5)):
        hub = f.run(seq, x0, P0)
        k_event = np.flatnonzero((hub.t == 60.0) & (hub.kind == 0))[0]
        assert hub.status[k_event] == DOWNWEIGHTED
        w = assert_huber_fixed_point(hub, k_event, R, 1.5)
        assert np.all(w < 0.2)
        # every GNSS event: the fixed point holds, and the status says whether a weight is < 1
        for k in np.flatnonzero(hub.kind == 0):
            w = assert_huber_fixed_point(hub, k, R, 1.5)
            assert (hub.status[k] == DOWNWEIGHTED) == (w.min() < 1.0), k
        assert 1 <= np.sum(hub.status == DOWNWEIGHTED) < 60  # 32 of 120 with the correlated R


@pytest.mark.parametrize("R", [1.0, 4.0, 0.25])
def test_huber_weight_closed_form_scalar(R):
    """One component, prior variance P, innovation nu: the fixed point w = k / |e| with
    e = sqrt(R) nu / (w P + R) gives w = k R / (sqrt(R) |nu| - k P) (here P = 1, k = 1.5)."""
    P, k = 1.0, 1.5
    nu = 10.0 * np.sqrt(R + P)  # a 10-sigma innovation
    w = RobustUpdate(huber_k=k).huber_weights(np.array([nu]), np.array([[P + R]]), np.array([[R]]))
    assert w[0] == pytest.approx(k * R / (np.sqrt(R) * abs(nu) - k * P), rel=1e-9)
    # a small innovation keeps its full weight
    w1 = RobustUpdate(huber_k=k).huber_weights(
        np.array([0.5]), np.array([[P + R]]), np.array([[R]])
    )
    assert w1[0] == 1.0
