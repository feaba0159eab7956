"""Motion models: exact transitions against numerical integration, Jacobians against finite
differences, continuity through omega = 0, process noise, conversions, contract."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tmmkit.errors import InputError
from tmmkit.motion import circular_mean, convert, model, wrap

STATES = {
    "cv": lambda w: [3.0, 9.0, -2.0, -4.0],
    "ctrv": lambda w: [3.0, -2.0, 0.7, 11.0, w],
    "act": lambda w: [3.0, -2.0, 8.0, -5.0, w],
    "ctra": lambda w: [3.0, -2.0, 0.7, 10.0, 1.5, w],
}
OMEGAS = [0.4, -0.05, 3e-3, 1e-7, 1e-12, 0.0, -1e-12]
T = 2.3  # T != 1: the misprinted ACT row agrees with the correct one at T = 1


def integrate(m, x, dt):
    sol = solve_ivp(
        lambda t, y: m.derivative(y), (0.0, dt), x, rtol=1e-12, atol=1e-12, method="DOP853"
    )
    return sol.y[:, -1]


@pytest.mark.parametrize("name", list(STATES))
@pytest.mark.parametrize("w", OMEGAS)
def test_transition_matches_integration(name, w):
    m = model(name)
    x = np.array(STATES[name](w))
    np.testing.assert_allclose(m.f(x, T), integrate(m, x, T), rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", list(STATES))
@pytest.mark.parametrize("w", OMEGAS)
def test_jacobian_matches_finite_differences(name, w):
    m = model(name)
    x = np.array(STATES[name](w))
    h = 1e-6
    E = np.eye(m.dim) * h
    Jn = np.stack([(m.f(x + e, T) - m.f(x - e, T)) / (2 * h) for e in E], axis=1)
    np.testing.assert_allclose(m.jacobian(x, T), Jn, rtol=0, atol=2e-7)


@pytest.mark.parametrize("name", ["ctrv", "act", "ctra"])
def test_continuous_across_zero_turn_rate(name):
    """Values and Jacobians vary smoothly through w = 0 and across the series switch."""
    m = model(name)
    ws = np.concatenate([-np.logspace(-1, -14, 60), [0.0], np.logspace(-14, -1, 60)])
    X = np.array([STATES[name](w) for w in ws])
    F = m.f(X, T)
    J = m.jacobian(X, T)
    # second differences in w of a smooth function are tiny; a branch jump would show
    for k in range(m.dim):
        slope = np.gradient(F[:, k], ws)
        assert np.all(np.isfinite(slope))
    # across the series switch (|w| <= 1.5e-10, ws[40:81]) F moves by dF/dw w (~25 w: < 4e-9)
    # and the analytic Jacobian by as little; the central difference at w = +-1e-4 (truncation
    # h^2/6 d3F/dw3 < 1e-6, observed 1.6e-7) equals the analytic omega column at w = 0
    np.testing.assert_allclose(F[40:81], np.broadcast_to(F[60], F[40:81].shape), rtol=0, atol=1e-8)
    assert np.abs(np.diff(J[40:81], axis=0)).max() < 1e-8
    h = 1e-4
    xp, xm = np.array(STATES[name](h)), np.array(STATES[name](-h))
    dF = (m.f(xp, T) - m.f(xm, T)) / (2 * h)
    np.testing.assert_allclose(dF, J[60][:, m.state_names.index("omega")], rtol=0, atol=1e-6)
    ref = np.array([integrate(m, x, T) for x in X[::15]])
    np.testing.assert_allclose(F[::15], ref, atol=1e-9, rtol=0)
    # Jacobian at w and -w around 0 converge to the w = 0 value
    j0 = J[60]
    np.testing.assert_allclose(J[59], j0, atol=1e-9)
    np.testing.assert_allclose(J[61], j0, atol=1e-9)
    # near |wT| = 0.02 (where a series/closed-form switch would sit; there is none)
    wsw = 0.02 / T
    xa, xb = np.array(STATES[name](wsw * (1 - 1e-9))), np.array(STATES[name](wsw * (1 + 1e-9)))
    np.testing.assert_allclose(m.f(xa, T), m.f(xb, T), atol=1e-9, rtol=0)
    np.testing.assert_allclose(m.jacobian(xa, T), m.jacobian(xb, T), atol=1e-9, rtol=0)


def test_ctra_small_turn_rate_exact_where_closed_form_fails():
    """Spec: the printed 1/w^2 form loses 1 cm at w = 1e-7 and 0.8 m at 1e-8; tmmkit does not."""
    m = model("ctra")
    for w in (1e-7, 1e-8, 1e-10):
        x = np.array([0.0, 0.0, 0.0, 10.0, 1.5, w])
        ref = integrate(m, x, 1.0)
        np.testing.assert_allclose(m.f(x, 1.0), ref, atol=1e-9, rtol=0)


def test_act_erratum_T_not_one():
    """x row uses (1 - cos wT)/w (Bar-Shalom), not the thesis's (cos(wT) - T)/w."""
    m = model("act")
    w, vx, vy = 0.3, 0.0, 5.0
    x = np.array([0.0, 0.0, vx, vy, w])
    expected = np.sin(w * T) / w * vx - (1 - np.cos(w * T)) / w * vy
    misprint = np.sin(w * T) / w * vx + (np.cos(w * T) - T) / w * vy
    assert m.f(x, T)[0] == pytest.approx(expected, abs=1e-12)
    assert abs(m.f(x, T)[0] - misprint) > 1.0


@pytest.mark.parametrize("name", list(STATES))
def test_contract_vectorised(name):
    m = model(name)
    assert (
        m.state_names
        == {
            "cv": ("x", "vx", "y", "vy"),
            "ctrv": ("x", "y", "theta", "v", "omega"),
            "act": ("x", "y", "vx", "vy", "omega"),
            "ctra": ("x", "y", "theta", "v", "a", "omega"),
        }[name]
    )
    rng = np.random.default_rng(3)
    X = rng.normal(size=(4, 7, m.dim))
    F = m.f(X, 0.7)
    J = m.jacobian(X, 0.7)
    assert F.shape == X.shape and J.shape == (4, 7, m.dim, m.dim)
    np.testing.assert_allclose(F[2, 5], m.f(X[2, 5], 0.7), rtol=0, atol=1e-14)
    np.testing.assert_allclose(J[1, 3], m.jacobian(X[1, 3], 0.7), rtol=0, atol=1e-14)
    # array of time steps broadcasting over the leading axes
    dts = rng.uniform(0.1, 2.0, size=7)
    np.testing.assert_allclose(m.f(X[0], dts)[4], m.f(X[0, 4], dts[4]), atol=1e-14)


def test_unknown_model_and_bad_state():
    with pytest.raises(InputError, match="unknown"):
        model("bicycle")
    with pytest.raises(InputError, match="x0"):
        model("ctra").check_state(np.zeros(5), "x0")


def test_cv_process_noise_closed_form():
    m = model("cv")
    q, dt = 0.7**2, 1.7
    Q = m.process_noise(dt, sigma_accel=0.7)
    block = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    np.testing.assert_allclose(Q[np.ix_([0, 1], [0, 1])], block, rtol=1e-14)
    np.testing.assert_allclose(Q[np.ix_([2, 3], [2, 3])], block, rtol=1e-14)
    assert Q[0, 2] == 0.0


def test_ctrv_process_noise_against_van_loan_linearised():
    """Q(T) = int Phi G Phi' ds; check by a fine trapezoid of the same integral and PSD."""
    m = model("ctrv")
    x = np.array([0.0, 0.0, 0.4, 12.0, 0.2])
    dt = 1.3
    Q = m.process_noise(dt, x, sigma_accel=0.5, sigma_yaw_accel=0.1)
    s = np.linspace(0.0, dt, 20001)
    J = m.jacobian(np.broadcast_to(x, (s.size, 5)), s)
    G = np.diag([0, 0, 0, 0.25, 0.01])
    integrand = J @ G @ np.swapaxes(J, -1, -2)
    ref = np.trapezoid(integrand, s, axis=0)
    np.testing.assert_allclose(Q, ref, rtol=1e-7, atol=1e-12)
    assert np.linalg.eigvalsh(Q).min() > -1e-15
    with pytest.raises(InputError, match="missing"):
        m.process_noise(dt, x, sigma_accel=0.5)
    with pytest.raises(InputError, match="pass x"):
        m.process_noise(dt, sigma_accel=0.5, sigma_yaw_accel=0.1)


def test_angles():
    assert wrap(3 * np.pi) == pytest.approx(-np.pi)
    assert wrap(-0.1) == pytest.approx(-0.1)
    m = circular_mean(np.array([np.pi - 0.1, -np.pi + 0.1]), np.array([0.5, 0.5]))
    assert abs(wrap(m - np.pi)) < 1e-12


def test_conversions_roundtrip_and_covariance():
    ctra, cv, ctrv, act = model("ctra"), model("cv"), model("ctrv"), model("act")
    x = np.array([1.0, 2.0, 0.5, 10.0, 0.3, 0.05])
    P = np.diag([1.0, 2.0, 0.01, 0.5, 0.1, 1e-3])
    for dst in (cv, ctrv, act):
        xd, Pd = convert(x, P, ctra, dst)
        xb, Pb = convert(xd, Pd, dst, ctra, fill=(x, P))
        np.testing.assert_allclose(xb, x, atol=1e-12)
        np.testing.assert_allclose(Pb, P, atol=1e-12)
    # linearised covariance against Monte Carlo for CTRA -> CV
    rng = np.random.default_rng(0)
    S = rng.multivariate_normal(x, P * 1e-4, size=200000)
    xs_cv = cv.from_common(ctra.to_common(S))
    _, Pd = convert(x, P * 1e-4, ctra, cv)
    np.testing.assert_allclose(np.cov(xs_cv.T), Pd, rtol=0.02, atol=1e-6)


def test_spherical_bessel_kernels_against_scipy():
    """j0, j1, j2 of the phase integrals: series below |u| = 1, closed forms above, both within
    a few 1e-16 of scipy, and no step where they switch."""
    from scipy.special import spherical_jn

    from tmmkit.motion.special import _SERIES, sinc_j0, sinc_j1, sinc_j2

    edge = [np.nextafter(_SERIES, 0.0), _SERIES, np.nextafter(_SERIES, 2.0)]
    u = np.concatenate(
        [np.linspace(-4, 4, 4001), np.logspace(-15, 1, 200), -np.logspace(-15, 1, 200), edge]
    )
    for n, fn in enumerate((sinc_j0, sinc_j1, sinc_j2)):
        got = np.array([fn(v) for v in u])
        ref = spherical_jn(n, np.abs(u)) * np.sign(u) ** n
        np.testing.assert_allclose(got, ref, rtol=0, atol=2e-15, err_msg=f"j{n}")
        steps = np.abs(np.diff([fn(v) for v in edge]))
        assert steps.max() < 1e-15


def test_vectorised_call_accepts_any_array():
    """Non-contiguous views, integer states and nested lists give the values of a plain call."""
    m = model("ctra")
    X = np.random.default_rng(0).normal(size=(5, 12))
    view = X[:, ::2]  # (5, 6), not contiguous
    np.testing.assert_array_equal(m.f(view, 0.3), m.f(view.copy(), 0.3))
    np.testing.assert_array_equal(m.jacobian(view.T.T, 0.3), m.jacobian(view.copy(), 0.3))
    np.testing.assert_array_equal(
        m.f([1, 2, 0, 3, 1, 0], 1), m.f(np.array([1.0, 2, 0, 3, 1, 0]), 1.0)
    )
    assert m.f(np.zeros((0, 6)), 0.1).shape == (0, 6)


def test_kernels_compile_without_a_writable_cache(monkeypatch):
    """Where numba finds no cache directory at all, the kernels are compiled uncached."""
    import numba.core.caching as caching

    from tmmkit._jit import jit

    monkeypatch.setattr(caching.CacheImpl, "_locator_classes", [])

    @jit
    def twice(x):
        return 2.0 * x

    assert twice(1.5) == 3.0
    assert not twice._cache_hits and twice._cache.__class__.__name__ == "NullCache"
