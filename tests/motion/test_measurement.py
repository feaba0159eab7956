"""Measurement models: values from first principles, Jacobians against finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from tmmkit.errors import InputError
from tmmkit.motion import heading, model, position, speed, velocity, yaw_rate

STATES = {
    "cv": [3.0, 9.0, -2.0, -4.0],
    "ctrv": [3.0, -2.0, 0.7, 11.0, 0.2],
    "act": [3.0, -2.0, 8.0, -5.0, 0.2],
    "ctra": [3.0, -2.0, 0.7, 10.0, 1.5, 0.2],
}
LEVER = (0.8, -0.45)


def builders(m):
    out = [position(m), position(m, LEVER), speed(m), speed(m, LEVER), heading(m), velocity(m)]
    if m.name != "cv":
        out.append(yaw_rate(m))
    return out


@pytest.mark.parametrize("name", list(STATES))
def test_jacobians(name):
    m = model(name)
    x = np.array(STATES[name])
    for mm in builders(m):
        h = 1e-6
        Jn = np.stack([(mm.h(x + e) - mm.h(x - e)) / (2 * h) for e in np.eye(m.dim) * h], axis=1)
        np.testing.assert_allclose(mm.jacobian(x), Jn, atol=1e-8, err_msg=f"{name} {mm}")
        assert mm.h(np.stack([x, x])).shape == (2, mm.dim)


def test_lever_arm_values():
    m = model("ctra")
    th, w = 0.7, 0.2
    x = np.array([3.0, -2.0, th, 10.0, 1.5, w])
    lf, ll = LEVER
    p = position(m, LEVER).h(x)
    np.testing.assert_allclose(
        p,
        [3 + lf * np.cos(th) - ll * np.sin(th), -2 + lf * np.sin(th) + ll * np.cos(th)],
        atol=1e-14,
    )
    # wheel at a lateral offset: v - w * left
    assert speed(m, LEVER).h(x)[0] == pytest.approx(10.0 - w * ll)
    # CV: |v| and atan2 heading
    cv = model("cv")
    assert speed(cv).h(np.array(STATES["cv"]))[0] == pytest.approx(np.hypot(9, -4))
    assert heading(cv).h(np.array(STATES["cv"]))[0] == pytest.approx(np.arctan2(-4, 9))


def test_errors():
    with pytest.raises(InputError, match="yaw-rate"):
        yaw_rate(model("cv"))
    with pytest.raises(InputError, match="lever_arm"):
        position(model("ctra"), (1.0, 2.0, 3.0))


@pytest.mark.parametrize("name", list(STATES))
def test_velocity_is_the_cartesian_velocity_and_defined_at_rest(name):
    m = model(name)
    x = np.array(STATES[name])
    c = m.to_common(x)
    np.testing.assert_allclose(velocity(m).h(x), [c[3] * np.cos(c[2]), c[3] * np.sin(c[2])])
    rest = m.from_common(np.array([1.0, 2.0, 0.3, 0.0, 0.0, 0.0]))
    J = velocity(m).jacobian(rest)
    assert np.all(np.isfinite(J))
    # h is smooth at rest for every model (CV/ACT: linear in vx, vy; CTRV/CTRA: v (cos, sin)
    # theta): the central differences (step 1e-6, error ~1e-12) are the Jacobian; for
    # CTRV/CTRA d/dv = (cos 0.3, sin 0.3) and d/dtheta = 0 (closed form)
    e = 1e-6 * np.eye(m.dim)
    Jn = np.stack([(velocity(m).h(rest + d) - velocity(m).h(rest - d)) / 2e-6 for d in e], -1)
    np.testing.assert_allclose(J, Jn, rtol=0, atol=1e-8)
    if "theta" in m.state_names:
        it, iv = m.state_names.index("theta"), m.state_names.index("v")
        np.testing.assert_allclose(J[:, iv], [np.cos(0.3), np.sin(0.3)], atol=1e-15)
        np.testing.assert_allclose(J[:, it], 0.0, atol=1e-15)
    assert np.linalg.matrix_rank(J) == (2 if name in ("cv", "act") else 1)
