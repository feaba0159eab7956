"""IMM: mixing, model probabilities, combination and smoothing over models with different
state vectors, on a drive that switches between straight motion and turns."""

from __future__ import annotations

import numpy as np
import pytest

from tmmkit.filters import IMM, UKF, MeasurementSequence, smooth
from tmmkit.motion import model, position

CTRV, CV = model("ctrv"), model("cv")
TURNS = [(30, 45, 0.2), (80, 90, -0.3), (140, 160, 0.15), (200, 212, -0.25), (250, 270, 0.2)]


def switching_drive(seed=1, T=300.0):
    rng = np.random.default_rng(seed)
    dt = 0.2
    t = np.arange(0.0, T, dt)
    w = np.zeros(t.size)
    for a, b, ww in TURNS:
        w[(t >= a) & (t < b)] = ww
    X = np.zeros((t.size, 5))
    x = np.array([0.0, 0.0, 0.0, 10.0, 0.0])
    for k in range(t.size):
        x[4] = w[k]
        X[k] = x
        x = CTRV.f(x, dt)
    pm = position(CTRV)
    ig = np.arange(0, t.size, 5)
    zg = X[ig, :2] + 3.0 * rng.standard_normal((ig.size, 2))
    seq = MeasurementSequence.from_streams([(pm, t[ig], zg, np.eye(2) * 9)])
    return seq, X[ig], t[ig]


def rmse(x, m, truth):
    c = m.to_common(x)
    return float(np.sqrt(np.mean(np.sum((c[:, :2] - truth[:, :2]) ** 2, axis=1))))


QCV = CV.noise(sigma_accel=0.05)
QCT = CTRV.noise(sigma_accel=0.2, sigma_yaw_accel=0.1)
PI = np.array([[0.95, 0.05], [0.05, 0.95]])


@pytest.fixture(scope="module")
def runs():
    seq, truth, t = switching_drive()
    x0 = truth[0]
    P0 = np.diag([9.0, 9.0, 0.1, 1.0, 0.01])
    x0cv = CV.from_common(CTRV.to_common(x0))
    single_cv = smooth(UKF(CV, QCV).run(seq, x0cv, np.diag([9.0, 1.0, 9.0, 1.0])))
    single_ct = smooth(UKF(CTRV, QCT).run(seq, x0, P0))
    imm = smooth(IMM([UKF(CV, QCV), UKF(CTRV, QCT)], PI).run(seq, x0, P0))
    return seq, truth, t, single_cv, single_ct, imm


def test_imm_beats_each_single_model(runs):
    _seq, truth, _t, scv, sct, imm = runs
    e_cv, e_ct, e_imm = rmse(scv.x, CV, truth), rmse(sct.x, CTRV, truth), rmse(imm.x, CTRV, truth)
    assert e_imm < 0.9 * min(e_cv, e_ct), (e_cv, e_ct, e_imm)
    s_cv, s_ct = rmse(scv.x_smooth, CV, truth), rmse(sct.x_smooth, CTRV, truth)
    s_imm = rmse(imm.x_smooth, CTRV, truth)
    assert s_imm < min(s_cv, s_ct), (s_cv, s_ct, s_imm)
    assert s_imm < 0.7 * e_imm


def test_mode_probabilities_follow_the_turns(runs):
    seq, _truth, t, _scv, _sct, imm = runs
    mu = imm.mode_probabilities_smooth
    assert mu.shape == (len(seq), 2)
    np.testing.assert_allclose(mu.sum(axis=1), 1.0)
    turning = np.zeros(t.size, bool)
    for a, b, _ in TURNS:
        turning |= (t >= a + 3) & (t < b)
    straight = np.ones(t.size, bool)
    for a, b, _ in TURNS:
        straight &= (t < a - 5) | (t > b + 10)
    assert mu[turning, 1].mean() > 0.8
    assert mu[straight, 0].mean() > 0.6


def test_identical_models_reduce_to_single_filter():
    seq, truth, _t = switching_drive(seed=2, T=60.0)
    x0, P0 = truth[0], np.diag([9.0, 9.0, 0.1, 1.0, 0.01])
    single = smooth(UKF(CTRV, QCT).run(seq, x0, P0))
    both = smooth(IMM([UKF(CTRV, QCT), UKF(CTRV, QCT)], PI).run(seq, x0, P0))
    np.testing.assert_allclose(both.x, single.x, atol=1e-9)
    np.testing.assert_allclose(both.x_smooth, single.x_smooth, atol=1e-9)
    kim = smooth(IMM([UKF(CTRV, QCT), UKF(CTRV, QCT)], PI, smoother="kim").run(seq, x0, P0))
    np.testing.assert_allclose(kim.x_smooth, single.x_smooth, atol=1e-9)


def test_probabilities_survive_likelihood_underflow():
    """An innovation so large that every likelihood underflows exp() still separates models."""
    seq, truth, _t = switching_drive(seed=3, T=20.0)
    z = seq.z.copy()
    z[-1, :2] += 3000.0
    bad = MeasurementSequence.from_streams([(seq.models[0], seq.t, z[:, :2], np.eye(2) * 9)])
    x0, P0 = truth[0], np.diag([9.0, 9.0, 0.1, 1.0, 0.01])
    r = IMM([UKF(CV, QCV), UKF(CTRV, QCT)], PI).run(bad, x0, P0)
    mu = r.mode_probabilities[-1]
    assert np.all(np.isfinite(mu)) and abs(mu[0] - mu[1]) > 0.01
    assert np.all(-0.5 * r.extras["per_model"][0]["nis"][-1:] < -700)  # exp() underflows
    # the closed form in logs: mu_j = c_j L_j / sum, log L_j = -(nis_j + log det S_j + 2 log 2 pi) / 2
    per, c = r.extras["per_model"], r.extras["predicted_mode_probabilities"][-1]
    lw = np.array(
        [
            np.log(c[j]) - 0.5 * (d["nis"][-1] + np.linalg.slogdet(d["S"][-1, :2, :2])[1])
            for j, d in enumerate(per)
        ]
    )
    np.testing.assert_allclose(mu, np.exp(lw - lw.max()) / np.exp(lw - lw.max()).sum(), rtol=1e-9)


def test_models_with_different_dimensions_ctra_output():
    seq, truth, _t = switching_drive(seed=4, T=40.0)
    ctra = model("ctra")
    x0 = ctra.from_common(CTRV.to_common(truth[0]))
    P0 = np.diag([9.0, 9.0, 0.1, 1.0, 0.1, 0.01])
    r = smooth(
        IMM([UKF(CV, QCV), UKF(ctra, ctra.noise(sigma_jerk=0.1, sigma_yaw_accel=0.1))], PI).run(
            seq, x0, P0
        )
    )
    assert r.x.shape == (len(seq), 6) and r.state_names == ctra.state_names
    assert rmse(r.x_smooth, ctra, truth) < rmse(r.x, ctra, truth)
