"""Compiled (numba, ``cache=True``) transitions and analytic Jacobians of the built-in motion
models: the one implementation of their equations.

Each model has two scalar kernels on one state, ``<name>_f(x, dt, out)`` and
``<name>_jacobian(x, dt, J)`` (the model modules' docstrings give the equations);
``transition_rows`` and ``jacobian_rows`` evaluate them on rows of states, dispatching on the
model's ``kernel_id``, so that compiled loops (filters, particles) can take any built-in model.
The public vectorised ``model.f(x, dt)`` / ``model.jacobian(x, dt)`` (x of shape (..., n), dt
a scalar or an array broadcasting against ``x[..., 0]``) are :func:`apply_f` /
:func:`apply_jacobian`, these loops over the flattened leading axes. The process noise quadrature of :mod:`tmmkit.motion.noise` is here too
(:func:`quadrature_sum`, :func:`discretise_into`). Calls from Python go through one row loop
per model (:data:`F_ROWS`, :data:`JACOBIAN_ROWS`, :func:`discretise_model`), so that a command
compiles only the models it uses; the compiled filter loops use the dispatching ones.

Every kernel leaves states beyond the model's own unchanged (f copies them, the Jacobian has
identity rows there), so that a model augmented with constant or random-walk states
(:class:`tmmkit.motion.calibrated.Calibrated`) runs on the same kernels.

The measurement kernels at the end (:func:`measure_into`, :func:`measure_jacobian_into`) are
the compiled form of the measurement models the compiled filter loops take besides direct
state measurements: a position with a lever arm, a speed with a lever arm and / or an odometer
scale state, a yaw rate with a bias state (the equations of :mod:`tmmkit.motion.measurement`
and :mod:`tmmkit.motion.calibrated`).

Turning models: x+ + i y+ = x + i y + exp(i theta) (v T E_0(wT) + a T^2 E_1(wT)) with the phase
integrals of :mod:`tmmkit.motion.special`, branch free through w = 0.
"""

from __future__ import annotations

import cmath
import math

import numpy as np

from tmmkit._jit import jit
from tmmkit.motion.special import phase_integrals, sinc_j0, sinc_j1

CV_ID, CTRV_ID, ACT_ID, CTRA_ID = 0, 1, 2, 3

GL_NODES, GL_WEIGHTS = np.polynomial.legendre.leggauss(8)
"""8-point Gauss-Legendre rule on [-1, 1] of the process noise quadrature."""


@jit(inline="always")
def _copy(x, out):
    """out = x elementwise (no slice assignment: its shape-error path is slow to compile)."""
    for i in range(x.shape[0]):
        out[i] = x[i]


# -- CV (x, vx, y, vy) ---------------------------------------------------------------------------
@jit(inline="always")
def cv_f(x, dt, out):
    """CV transition of state ``x`` (x, vx, y, vy) [m, m/s, m, m/s] over ``dt`` = T [s] into ``out``:
    x+ = x + T vx, y+ = y + T vy, velocities kept (appended states copied).
    """
    _copy(x, out)
    out[0] += dt * x[1]
    out[2] += dt * x[3]


@jit(inline="always")
def cv_jacobian(x, dt, J):
    """Analytic Jacobian df/dx of the CV transition (:func:`cv_f`) at ``x`` over ``dt`` [s],
    written into ``J`` (n, n); identity rows for appended states."""
    J[:, :] = 0.0
    for i in range(J.shape[0]):  # identity also on states appended to the model's (calibration)
        J[i, i] = 1.0
    J[0, 1] = dt
    J[2, 3] = dt


# -- CTRV (x, y, theta, v, omega) ----------------------------------------------------------------
@jit(inline="always")
def ctrv_f(x, dt, out):
    """CTRV transition of state ``x`` (x, y, theta, v, omega) [m, m, rad, m/s, rad/s] over ``dt`` = T [s] into ``out``:
    x+ + i y+ = x + i y + v T j0(wT/2) exp(i (theta + wT/2)), theta+ = theta + wT (appended states copied).
    """
    # x+ + i y+ = x + i y + v T j0(wT/2) exp(i (theta + wT/2)): exact, branch free
    th, v, w = x[2], x[3], x[4]
    u = w * (0.5 * dt)
    phi = th + u
    d = (v * dt) * sinc_j0(u)
    _copy(x, out)
    out[0] += d * math.cos(phi)
    out[1] += d * math.sin(phi)
    out[2] = phi + u


@jit(inline="always")
def _planar_identity(J):
    """Identity: the start of a Jacobian whose rows 0, 1 (x, y) are set by ``_planar_column``."""
    J[:, :] = 0.0
    for i in range(J.shape[0]):
        J[i, i] = 1.0


@jit(inline="always")
def _planar_column(J, j, dD):
    """Column j of the position rows from the complex derivative dD/dx_j of the displacement
    x+ + i y+ - (x + i y) (real part -> row x, imaginary part -> row y)."""
    J[0, j] = dD.real
    J[1, j] = dD.imag


@jit(inline="always")
def ctrv_jacobian(x, dt, J):
    """Analytic Jacobian df/dx of the CTRV transition (:func:`ctrv_f`) at ``x`` over ``dt`` [s],
    written into ``J`` (n, n); identity rows for appended states."""
    th, v, w = x[2], x[3], x[4]
    _, e0, e1, _ = phase_integrals(w * dt)
    rot = cmath.exp(1j * th)
    d = rot * (v * dt) * e0
    _planar_identity(J)
    _planar_column(J, 2, 1j * d)
    _planar_column(J, 3, rot * dt * e0)
    _planar_column(J, 4, rot * (1j * v * dt * dt) * e1)
    J[2, 4] = dt


# -- ACT (x, y, vx, vy, omega) -------------------------------------------------------------------
@jit(inline="always")
def act_f(x, dt, out):
    """ACT transition of state ``x`` (x, y, vx, vy, omega) [m, m, m/s, m/s, rad/s] over ``dt`` = T [s] into ``out``:
    position += (vx + i vy) T j0(u) exp(i u), velocity times exp(2 i u), u = wT/2 (appended states copied).
    """
    # position: (vx + i vy) T j0(u) exp(i u); velocity: (vx + i vy) exp(2 i u), u = wT/2
    vx, vy, w = x[2], x[3], x[4]
    u = w * (0.5 * dt)
    c, s = math.cos(u), math.sin(u)
    g = dt * sinc_j0(u)
    gc, gs = g * c, g * s
    c2, s2 = c * c - s * s, 2.0 * s * c
    _copy(x, out)
    out[0] += gc * vx - gs * vy
    out[1] += gs * vx + gc * vy
    out[2] = c2 * vx - s2 * vy
    out[3] = s2 * vx + c2 * vy


@jit(inline="always")
def act_jacobian(x, dt, J):
    """Analytic Jacobian df/dx of the ACT transition (:func:`act_f`) at ``x`` over ``dt`` [s],
    written into ``J`` (n, n); identity rows for appended states."""
    vel = complex(x[2], x[3])
    e, e0, e1, _ = phase_integrals(x[4] * dt)
    p = dt * e0  # d position / d vel (complex multiplier)
    d_w = vel * (1j * dt * dt) * e1
    v_w = vel * (1j * dt) * e
    _planar_identity(J)
    # multiplication by a complex c = cr + i ci acts on (vx, vy) as [[cr, -ci], [ci, cr]]
    J[0, 2] = p.real
    J[0, 3] = -p.imag
    J[1, 2] = p.imag
    J[1, 3] = p.real
    J[2, 2] = e.real
    J[2, 3] = -e.imag
    J[3, 2] = e.imag
    J[3, 3] = e.real
    _planar_column(J, 4, d_w)
    J[2, 4] = v_w.real
    J[3, 4] = v_w.imag


# -- CTRA (x, y, theta, v, a, omega) -------------------------------------------------------------
@jit(inline="always")
def ctra_f(x, dt, out):
    """CTRA transition of state ``x`` (x, y, theta, v, a, omega) [m, m, rad, m/s, m/s^2, rad/s] over ``dt`` = T [s] into ``out``:
    x+ + i y+ = x + i y + exp(i phi) (A + i B), phi = theta + wT/2, A = (vT + aT^2/2)
    j0(wT/2), B = (aT^2/2) j1(wT/2), theta+ = theta + wT, v+ = v + aT (appended states copied).
    """
    # x+ + i y+ = x + i y + exp(i phi) (A + i B), phi = theta + wT/2, A = (vT + aT^2/2) j0,
    # B = (aT^2/2) j1 (j0, j1 at u = wT/2): the exact transition, branch free.
    th, v, a, w = x[2], x[3], x[4], x[5]
    u = w * (0.5 * dt)
    phi = th + u
    ha = a * (0.5 * dt * dt)
    A = (v * dt + ha) * sinc_j0(u)
    B = ha * sinc_j1(u)
    c, s = math.cos(phi), math.sin(phi)
    _copy(x, out)
    out[0] += A * c - B * s
    out[1] += A * s + B * c
    out[2] = phi + u
    out[3] += a * dt


@jit(inline="always")
def ctra_jacobian(x, dt, J):
    """Analytic Jacobian df/dx of the CTRA transition (:func:`ctra_f`) at ``x`` over ``dt`` [s],
    written into ``J`` (n, n); identity rows for appended states."""
    th, v, a, w = x[2], x[3], x[4], x[5]
    _, e0, e1, e2 = phase_integrals(w * dt)
    rot = cmath.exp(1j * th)
    dt2 = dt * dt
    d = rot * (v * dt * e0 + a * dt2 * e1)
    _planar_identity(J)
    _planar_column(J, 2, 1j * d)
    _planar_column(J, 3, rot * dt * e0)
    _planar_column(J, 4, rot * dt2 * e1)
    _planar_column(J, 5, rot * 1j * dt * (v * dt * e1 + a * dt2 * e2))
    J[2, 5] = dt
    J[3, 4] = dt


# -- dispatch ------------------------------------------------------------------------------------
@jit(inline="always")
def _f_of(mid, x, dt, out):
    if mid == CTRA_ID:
        ctra_f(x, dt, out)
    elif mid == CTRV_ID:
        ctrv_f(x, dt, out)
    elif mid == ACT_ID:
        act_f(x, dt, out)
    else:
        cv_f(x, dt, out)


@jit(inline="always")
def _jacobian_of(mid, x, dt, J):
    if mid == CTRA_ID:
        ctra_jacobian(x, dt, J)
    elif mid == CTRV_ID:
        ctrv_jacobian(x, dt, J)
    elif mid == ACT_ID:
        act_jacobian(x, dt, J)
    else:
        cv_jacobian(x, dt, J)


# the row loops inline the dispatch: the branch on the model leaves the loop (twice as fast
# for 1e4 particles as a call per row); one state is one row (compiled loops pass a (1, n) view)
@jit
def transition_rows(mid, X, dt, out):
    """out[i] = f(X[i], dt[i]) (dt of length 1: the same step for every row)."""
    one = dt.shape[0] == 1
    for i in range(X.shape[0]):
        _f_of(mid, X[i], dt[0] if one else dt[i], out[i])


@jit
def jacobian_rows(mid, X, dt, out):
    """out[i] = df/dx (X[i], dt[i]) (dt of length 1: the same step for every row)."""
    one = dt.shape[0] == 1
    for i in range(X.shape[0]):
        _jacobian_of(mid, X[i], dt[0] if one else dt[i], out[i])


def _rows(x, dt, n: int):
    """(leading shape, states (N, n) C-contiguous, steps (1,) or (N,)) of a vectorised call."""
    x = np.asarray(x, dtype=float)
    if np.ndim(dt) == 0:
        lead = x.shape[:-1]
        steps = np.array([dt], dtype=float)
    else:
        steps = np.asarray(dt, dtype=float)
        lead = np.broadcast_shapes(x.shape[:-1], steps.shape)
        x = np.broadcast_to(x, (*lead, n))
        steps = np.ascontiguousarray(np.broadcast_to(steps, lead)).reshape(-1)
    return lead, np.ascontiguousarray(x).reshape(-1, n), steps


# one row loop per model for the Python-side calls (model.f, model.jacobian, Q(x, dt)): a
# command compiles only the models it uses (the dispatching loops above compile all four, for
# the compiled filter loops); the same inlined kernels, so the same numbers
@jit
def cv_f_rows(X, dt, out):
    """:func:`cv_f` on the rows of ``X`` (N, n) into ``out``; ``dt`` [s] of shape (1,) or (N,)."""
    one = dt.shape[0] == 1
    for i in range(X.shape[0]):
        cv_f(X[i], dt[0] if one else dt[i], out[i])


@jit
def ctrv_f_rows(X, dt, out):
    """:func:`ctrv_f` on the rows of ``X`` (N, n) into ``out``; ``dt`` [s] of shape (1,) or (N,)."""
    one = dt.shape[0] == 1
    for i in range(X.shape[0]):
        ctrv_f(X[i], dt[0] if one else dt[i], out[i])


@jit
def act_f_rows(X, dt, out):
    """:func:`act_f` on the rows of ``X`` (N, n) into ``out``; ``dt`` [s] of shape (1,) or (N,)."""
    one = dt.shape[0] == 1
    for i in range(X.shape[0]):
        act_f(X[i], dt[0] if one else dt[i], out[i])


@jit
def ctra_f_rows(X, dt, out):
    """:func:`ctra_f` on the rows of ``X`` (N, n) into ``out``; ``dt`` [s] of shape (1,) or (N,)."""
    one = dt.shape[0] == 1
    for i in range(X.shape[0]):
        ctra_f(X[i], dt[0] if one else dt[i], out[i])


@jit
def cv_jacobian_rows(X, dt, out):
    """:func:`cv_jacobian` on the rows of ``X`` (N, n) into ``out`` (N, n, n); ``dt`` [s] (1,) or
    (N,)."""
    one = dt.shape[0] == 1
    for i in range(X.shape[0]):
        cv_jacobian(X[i], dt[0] if one else dt[i], out[i])


@jit
def ctrv_jacobian_rows(X, dt, out):
    """:func:`ctrv_jacobian` on the rows of ``X`` (N, n) into ``out`` (N, n, n); ``dt`` [s] (1,) or
    (N,)."""
    one = dt.shape[0] == 1
    for i in range(X.shape[0]):
        ctrv_jacobian(X[i], dt[0] if one else dt[i], out[i])


@jit
def act_jacobian_rows(X, dt, out):
    """:func:`act_jacobian` on the rows of ``X`` (N, n) into ``out`` (N, n, n); ``dt`` [s] (1,) or
    (N,)."""
    one = dt.shape[0] == 1
    for i in range(X.shape[0]):
        act_jacobian(X[i], dt[0] if one else dt[i], out[i])


@jit
def ctra_jacobian_rows(X, dt, out):
    """:func:`ctra_jacobian` on the rows of ``X`` (N, n) into ``out`` (N, n, n); ``dt`` [s] (1,) or
    (N,)."""
    one = dt.shape[0] == 1
    for i in range(X.shape[0]):
        ctra_jacobian(X[i], dt[0] if one else dt[i], out[i])


F_ROWS = {CV_ID: cv_f_rows, CTRV_ID: ctrv_f_rows, ACT_ID: act_f_rows, CTRA_ID: ctra_f_rows}
"""Model number -> its compiled ``f`` row loop (as :func:`transition_rows` of that model)."""
JACOBIAN_ROWS = {
    CV_ID: cv_jacobian_rows,
    CTRV_ID: ctrv_jacobian_rows,
    ACT_ID: act_jacobian_rows,
    CTRA_ID: ctra_jacobian_rows,
}
"""Model number -> its compiled Jacobian row loop (as :func:`jacobian_rows` of that model)."""


def apply_f(mid: int, n: int, x, dt) -> np.ndarray:
    """f(x, dt) of model ``mid`` with n states, vectorised over the leading axes of x and dt."""
    lead, X, steps = _rows(x, dt, n)
    out = np.empty_like(X)
    F_ROWS[mid](X, steps, out)
    return out.reshape((*lead, n))


def apply_jacobian(mid: int, n: int, x, dt) -> np.ndarray:
    """df/dx (..., n, n) of model ``mid``, vectorised like :func:`apply_f`."""
    lead, X, steps = _rows(x, dt, n)
    out = np.empty((X.shape[0], n, n))
    JACOBIAN_ROWS[mid](X, steps, out)
    return out.reshape((*lead, n, n))


# -- process noise -------------------------------------------------------------------------------
@jit(inline="always")
def quadrature_sum(J, G, weights, dt, Q):
    """Q = 0.5 dt sum_g w_g J_g G J_g' symmetrised: the Gauss-Legendre value of
    int_0^dt Phi(s) G Phi(s)' ds from the Jacobians J (nodes, n, n) at the nodes."""
    n = G.shape[0]
    Q[:, :] = 0.0
    JG = np.empty((n, n))
    for g in range(J.shape[0]):
        Jg = J[g]
        for i in range(n):
            for k in range(n):
                s = 0.0
                for j in range(n):
                    s += Jg[i, j] * G[j, k]
                JG[i, k] = s
        for i in range(n):
            for k in range(i + 1):
                s = 0.0
                for j in range(n):
                    s += JG[i, j] * Jg[k, j]
                Q[i, k] += weights[g] * s
    h = 0.5 * dt
    for i in range(n):
        for k in range(i + 1):
            Q[i, k] *= h
            Q[k, i] = Q[i, k]


@jit(inline="always")
def quadrature_nodes(dt):
    """The times 0.5 dt (node + 1) of the quadrature over [0, dt]."""
    return 0.5 * dt * (GL_NODES + 1.0)


@jit
def discretise_into(mid, x, dt, G, Q):
    """Q = int_0^dt Phi(s) G Phi(s)' ds of model ``mid`` at state x (see
    :mod:`tmmkit.motion.noise`); zero for dt = 0."""
    if dt == 0.0:
        Q[:, :] = 0.0
        return
    n = x.shape[0]
    s = quadrature_nodes(dt)
    X = np.empty((s.shape[0], n))
    for g in range(s.shape[0]):
        for i in range(n):
            X[g, i] = x[i]
    J = np.empty((s.shape[0], n, n))
    jacobian_rows(mid, X, s, J)
    quadrature_sum(J, G, GL_WEIGHTS, dt, Q)


@jit(inline="always")
def node_states(x, dt):
    """The quadrature times s (nodes,) over [0, dt] and x repeated on one row per node."""
    n = x.shape[0]
    s = quadrature_nodes(dt)
    X = np.empty((s.shape[0], n))
    for g in range(s.shape[0]):
        for i in range(n):
            X[g, i] = x[i]
    return s, X


@jit
def cv_discretise(x, dt, G, Q):
    """:func:`discretise_into` of CV."""
    if dt == 0.0:
        Q[:, :] = 0.0
        return
    s, X = node_states(x, dt)
    J = np.empty((s.shape[0], x.shape[0], x.shape[0]))
    for g in range(s.shape[0]):  # cv_jacobian inlined: no row-loop kernel to compile
        cv_jacobian(X[g], s[g], J[g])
    quadrature_sum(J, G, GL_WEIGHTS, dt, Q)


@jit
def ctrv_discretise(x, dt, G, Q):
    """:func:`discretise_into` of CTRV."""
    if dt == 0.0:
        Q[:, :] = 0.0
        return
    s, X = node_states(x, dt)
    J = np.empty((s.shape[0], x.shape[0], x.shape[0]))
    for g in range(s.shape[0]):  # ctrv_jacobian inlined: no row-loop kernel to compile
        ctrv_jacobian(X[g], s[g], J[g])
    quadrature_sum(J, G, GL_WEIGHTS, dt, Q)


@jit
def act_discretise(x, dt, G, Q):
    """:func:`discretise_into` of ACT."""
    if dt == 0.0:
        Q[:, :] = 0.0
        return
    s, X = node_states(x, dt)
    J = np.empty((s.shape[0], x.shape[0], x.shape[0]))
    for g in range(s.shape[0]):  # act_jacobian inlined: no row-loop kernel to compile
        act_jacobian(X[g], s[g], J[g])
    quadrature_sum(J, G, GL_WEIGHTS, dt, Q)


@jit
def ctra_discretise(x, dt, G, Q):
    """:func:`discretise_into` of CTRA."""
    if dt == 0.0:
        Q[:, :] = 0.0
        return
    s, X = node_states(x, dt)
    J = np.empty((s.shape[0], x.shape[0], x.shape[0]))
    for g in range(s.shape[0]):  # ctra_jacobian inlined: no row-loop kernel to compile
        ctra_jacobian(X[g], s[g], J[g])
    quadrature_sum(J, G, GL_WEIGHTS, dt, Q)


DISCRETISE = {
    CV_ID: cv_discretise,
    CTRV_ID: ctrv_discretise,
    ACT_ID: act_discretise,
    CTRA_ID: ctra_discretise,
}
"""Model number -> its compiled :func:`discretise_into` (through its own Jacobian loop)."""


def discretise_model(mid: int, x, dt: float, G, Q) -> None:
    """:func:`discretise_into` of model ``mid`` for calls from Python: compiles only that model
    (x, G, Q C-contiguous float arrays, dt a float)."""
    DISCRETISE[mid](x, dt, G, Q)


# -- measurements of the compiled filter loops ---------------------------------------------------
MEAS_DIRECT, MEAS_POSITION, MEAS_SPEED, MEAS_YAW_RATE, MEAS_VELOCITY = 0, 1, 2, 3, 4
"""Measurement types: z = x[idx]; the position of an antenna at lever arm (lf, ll) with
p = (i_x, i_y, i_theta); the speed (x[i_v] - ll x[i_omega]) / x[i_k] of a wheel at left offset
ll (i_omega < 0: no lever term; i_k < 0: no scale state) with p = (i_v, i_omega, i_k); the
yaw rate x[i_omega] + x[i_b] with p = (i_omega, i_b); the velocity (v cos theta, v sin theta)
with p = (i_v, i_theta)."""


@jit(inline="always")
def measure_into(typ, p, lev, x, out):
    """h(x) of a measurement of type ``typ`` (MEAS_*, not MEAS_DIRECT) into out (m,)."""
    if typ == MEAS_POSITION:
        lf, ll = lev[0], lev[1]
        c, s = math.cos(x[p[2]]), math.sin(x[p[2]])
        out[0] = x[p[0]] + lf * c - ll * s
        out[1] = x[p[1]] + lf * s + ll * c
    elif typ == MEAS_SPEED:
        v = x[p[0]]
        if p[1] >= 0:
            v = v - lev[1] * x[p[1]]
        out[0] = v / x[p[2]] if p[2] >= 0 else v
    elif typ == MEAS_VELOCITY:
        v, th = x[p[0]], x[p[1]]
        out[0] = v * math.cos(th)
        out[1] = v * math.sin(th)
    else:
        out[0] = x[p[0]] + x[p[1]]


@jit(inline="always")
def measure_jacobian_into(typ, p, lev, x, H):
    """dh/dx (m, n) of a measurement of type ``typ`` at x into H."""
    H[:, :] = 0.0
    if typ == MEAS_POSITION:
        lf, ll = lev[0], lev[1]
        c, s = math.cos(x[p[2]]), math.sin(x[p[2]])
        H[0, p[0]] = 1.0
        H[1, p[1]] = 1.0
        H[0, p[2]] = -lf * s - ll * c
        H[1, p[2]] = lf * c - ll * s
    elif typ == MEAS_SPEED:
        v = x[p[0]]
        if p[1] >= 0:
            v = v - lev[1] * x[p[1]]
        k = x[p[2]] if p[2] >= 0 else 1.0
        H[0, p[0]] = 1.0 / k
        if p[1] >= 0:
            H[0, p[1]] = -lev[1] / k
        if p[2] >= 0:
            H[0, p[2]] = -v / (k * k)
    elif typ == MEAS_VELOCITY:
        v, th = x[p[0]], x[p[1]]
        c, s = math.cos(th), math.sin(th)
        H[0, p[1]], H[0, p[0]] = -v * s, c
        H[1, p[1]], H[1, p[0]] = v * c, s
    else:
        H[0, p[0]] = 1.0
        H[0, p[1]] = 1.0
