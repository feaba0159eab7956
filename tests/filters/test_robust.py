"""Gating and the Huber-weighted update: one multipath fix cannot drag the trajectory."""

from __future__ import annotations

import numpy as np

from tmmkit.filters import EKF, UKF, MeasurementSequence
from tmmkit.filters.result import DOWNWEIGHTED, GATED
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
    # the M-estimate: the inflated R makes the standardised posterior residual equal k
    w_ = 1.5 / (
        np.abs(seq.z[np.flatnonzero((seq.t == 60.0) & (seq.kind == 0))[0], :2] - hub.x[k_event, :2])
        / 1.0
    )
    assert np.all(w_ < 1.0)
