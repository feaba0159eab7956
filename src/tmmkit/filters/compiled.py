"""Compiled run loop of the EKF and the UKF for the built-in models (numba, ``cache=True``).

``GaussianFilter.run`` uses it when everything of a run is built in: a motion model with
compiled kernels (``model.compiled_kernel``), a fixed Q or the model's own ``noise(...)``, and
measurements that are states (h = x[idx]: position without lever arm, speed, yaw rate, heading
of the turning models; velocity of CV/ACT) or one of the compiled measurement kernels
(:func:`tmmkit.motion.kernels.measure_into`: positions and speeds with lever arms on the turning
models, the odometer speed and yaw rate of a self-calibrating state). Anything else (user
models or noise callables, lever arms on CV/ACT, subclasses that override a step) runs the
generic Python loop; both evaluate the same
kernels (:mod:`tmmkit.motion.kernels`, :mod:`tmmkit.filters.kernels`) in the same order, so
their results agree to rounding (usually to the last bit), with the same statuses, repairs and
errors (tested). Set
``filter.compiled = False`` to force the generic loop.
"""

from __future__ import annotations

import math

import numpy as np

from tmmkit._jit import jit, specialised
from tmmkit.filters.kernels import (
    ERR_NONE,
    SQRT_IDS,
    SQRT_NONFINITE,
    SQRT_OK,
    copy1,
    copy2,
    ekf_covariance,
    gaussian_update_joseph,
    gaussian_update_plain,
    matmul_into,
    sigma_cross_into,
    sigma_points_into,
    sqrt_into,
    ukf_predict_moments,
    unscented_measurement,
    weighted_cross_into,
)
from tmmkit.filters.result import SKIPPED_NAN
from tmmkit.filters.sqrt import as_c, check_sqrt
from tmmkit.motion.kernels import (
    ACT_ID,
    CTRA_ID,
    CTRV_ID,
    CV_ID,
    MEAS_DIRECT,
    MEAS_POSITION,
    MEAS_SPEED,
    MEAS_VELOCITY,
    MEAS_YAW_RATE,
    act_discretise,
    act_f_rows,
    act_jacobian_rows,
    ctra_discretise,
    ctra_f_rows,
    ctra_jacobian_rows,
    ctrv_discretise,
    ctrv_f_rows,
    ctrv_jacobian_rows,
    cv_discretise,
    cv_f_rows,
    cv_jacobian_rows,
    measure_into,
    measure_jacobian_into,
)
from tmmkit.motion.noise import ProcessNoise

ERR_NONFINITE_COVARIANCE = 100  # a square root of a covariance with non-finite entries
_TWO_PI = 2.0 * math.pi


@jit(inline="always")
def _recorded_sqrt(P, method, S, rep, nrep, k):
    """S = sqrt(P) by ``method``; a repair is recorded as rep[nrep] = (epoch k, code, clipped);
    returns the new number of repairs, or -(nrep + 1) when P has non-finite entries."""
    code, neg = sqrt_into(P, method, S)
    if code == SQRT_NONFINITE:
        return -nrep - 1
    if code != SQRT_OK:
        rep[nrep, 0], rep[nrep, 1], rep[nrep, 2] = k, code, neg
        nrep += 1
    return nrep


# The names the run loop's body reads as compile-time constants: each loop of LOOPS binds its
# model's kernels and its filter in its own globals (:func:`_specialised`); never used as such.
_f_rows = _jac_rows = _discretise = _update = None
_UKF = _REDRAW = False


def _loop_body(args):
    """The run loop of ``GaussianFilter.run`` (the body of every loop of :data:`LOOPS`, never
    called itself): an EKF (``_UKF`` False) or a UKF (redrawing the measurement points from the
    prediction when ``_REDRAW``) over the model whose row kernels are ``_f_rows``, ``_jac_rows``
    and ``_discretise``, all constants of the loop's globals, so that a loop compiles only its
    model's kernels and its filter's branches. ``args`` is the tuple (x0, P0, t, t0, kind, z, R,
    valid, meas, noise_mode, Qm, Wm, Wc, eta, sqrt_method, angle, outs) of :func:`run_loop`:
    the measurement models j of ``meas`` are of type mtype[j] (:data:`MEAS_DIRECT`: the states
    idx[j, :dims[j]]; else :func:`tmmkit.motion.kernels.measure_into` with mpar[j], mlev[j]),
    angles at angs[j, :n_angs[j]]; gate[j], huber[j] their robust limits. ``noise_mode`` 0:
    Q = Qm; 1: Q = discretised G = Qm at the prior. Writes the result arrays ``outs`` and the
    square-root repairs rep[i] = (epoch, code, clipped); returns (error code, epoch, value,
    measurement model, number of repairs)."""
    (x0, P0, t, t0, kind, z, R, valid, meas, noise_mode, Qm, Wm, Wc, eta, sqrt_method, angle,
     outs) = args
    dims, idx, mtype, mpar, mlev, angs, n_angs, gate, huber = meas
    xs, Ps, xps, Pps, Cs, inn, Sout, nis_out, st, rep = outs
    n = x0.shape[0]
    K = t.shape[0]
    x = x0.copy()  # the prior of the next event: then a row of the results (xs[k], Ps[k])
    P = P0.copy()
    Q = np.empty((n, n))
    F = np.empty((n, n))
    S = np.empty((n, n))
    X = np.empty((2 * n + 1, n))
    Y = np.empty((2 * n + 1, n))
    D = np.empty((2 * n + 1, n))
    step = np.empty(1)
    # the work arrays of a measurement of dimension m: flat buffers for the largest m, viewed
    # at each update as the current model's (m,), (n, m), (m, m) ... (C-contiguous views;
    # one buffer each instead of one array per model: ~27 % of the loop's code was the lists)
    N = 2 * n + 1
    mmax = 1
    for j in range(dims.shape[0]):
        mmax = max(mmax, dims[j])
    zpb, nub, zkb = np.empty(mmax), np.empty(mmax), np.empty(mmax)
    Pxzb, Hb = np.empty(n * mmax), np.empty(mmax * n)
    mmb = np.empty(3 * mmax * mmax)  # HPH, Rk, Sm
    zdb = np.empty(2 * N * mmax)  # Z, Dz
    have_sig = False
    nrep = 0
    t_prev = t0
    for k in range(K):
        dt = t[k] - t_prev
        t_prev = t[k]
        xp, Pp, C = xps[k], Pps[k], Cs[k]  # the prediction is written in place
        if dt > 0.0:
            if noise_mode == 1:
                _discretise(x, dt, Qm, Q)
                Qd = Q
            else:
                Qd = Qm
            if _UKF:
                nrep = _recorded_sqrt(P, sqrt_method, S, rep, nrep, k)
                if nrep < 0:
                    return ERR_NONFINITE_COVARIANCE, k, 0.0, -1, -nrep - 1
                sigma_points_into(x, S, eta, X)
                step[0] = dt
                _f_rows(X, step, Y)  # as model.f(X, dt) of the Python loop
                ukf_predict_moments(Y, S, Wm, Wc, eta, angle, Qd, xp, D, Pp, C)
                have_sig = True
            else:
                step[0] = dt
                _jac_rows(x.reshape((1, n)), step, F.reshape((1, n, n)))
                _f_rows(x.reshape((1, n)), step, xp.reshape((1, n)))
                ekf_covariance(F, P, Qd, Pp, C)
        else:  # no time passed: the prediction is the prior, C = P
            copy1(x, xp)
            for r in range(n):
                for c in range(n):
                    Pp[r, c] = P[r, c]
                    C[r, c] = P[r, c]
            have_sig = False
        if valid[k]:
            j = kind[k]
            m = dims[j]
            typ = mtype[j]
            sel = idx[j, :m]
            ang = angs[j, : n_angs[j]]
            zp, zk, nu = zpb[:m], zkb[:m], nub[:m]
            Pxz = Pxzb[: n * m].reshape((n, m))
            mm = mmb[: 3 * m * m].reshape((3, m, m))
            HPH, Rk, Sm = mm[0], mm[1], mm[2]
            if _UKF:
                H = F  # unused by the UKF's update
            else:
                H = Hb[: m * n].reshape((m, n))  # the EKF's (Joseph form)
            if _UKF and typ != MEAS_DIRECT:  # h nonlinear: the unscented transform
                zd = zdb[: 2 * N * m].reshape((2, N, m))
                Z, Dz = zd[0], zd[1]
                if _REDRAW or not have_sig:  # points redrawn from the prediction (Saerkkae)
                    nrep = _recorded_sqrt(Pp, sqrt_method, S, rep, nrep, k)
                    if nrep < 0:
                        return ERR_NONFINITE_COVARIANCE, k, 0.0, -1, -nrep - 1
                    sigma_points_into(xp, S, eta, X)
                    for i in range(N):
                        measure_into(typ, mpar[j], mlev[j], X[i], Z[i])
                    unscented_measurement(Z, Wm, Wc, ang, zp, Dz, HPH)
                    sigma_cross_into(S, Dz, eta * Wc[1], Pxz)
                else:  # the propagated points (Wan-van der Merwe)
                    for i in range(N):
                        measure_into(typ, mpar[j], mlev[j], Y[i], Z[i])
                    unscented_measurement(Z, Wm, Wc, ang, zp, Dz, HPH)
                    weighted_cross_into(D, Dz, Wc, Pxz)
            elif not _UKF and typ != MEAS_DIRECT:  # EKF: h and H at the prediction
                measure_into(typ, mpar[j], mlev[j], xp, zp)
                measure_jacobian_into(typ, mpar[j], mlev[j], xp, H)
                matmul_into(Pp, H.T, Pxz)
                matmul_into(H, Pxz, HPH)
            elif _UKF and not _REDRAW and have_sig:  # the propagated points (Wan-van der Merwe)
                zd = zdb[: 2 * N * m].reshape((2, N, m))
                Z, Dz = zd[0], zd[1]
                for i in range(N):
                    for c in range(m):
                        Z[i, c] = Y[i, sel[c]]
                unscented_measurement(Z, Wm, Wc, ang, zp, Dz, HPH)
                weighted_cross_into(D, Dz, Wc, Pxz)
            else:  # h = x[sel]: closed-form moments
                for c in range(m):
                    zp[c] = xp[sel[c]]
                    for i in range(n):
                        Pxz[i, c] = Pp[i, sel[c]]
                for r in range(m):
                    for c in range(m):
                        HPH[r, c] = Pxz[sel[r], c]
                if not _UKF:
                    for r in range(m):
                        for c in range(n):
                            H[r, c] = 0.0
                        H[r, sel[r]] = 1.0
            have_sig = False
            for r in range(m):
                zk[r] = z[k, r]
                for c in range(m):
                    Rk[r, c] = R[k, r, c]
            nis, status, err, value = _update(
                xp,
                Pp,
                zp,
                Pxz,
                HPH,
                zk,
                Rk,
                ang,
                True,
                H,
                gate[j],
                huber[j],
                xs[k],
                Ps[k],
                nu,
                Sm,
            )
            if err != ERR_NONE:
                return err, k, value, j, nrep
            for r in range(m):
                inn[k, r] = nu[r]
                for c in range(m):
                    Sout[k, r, c] = Sm[r, c]
            nis_out[k] = nis
            st[k] = status
        else:
            copy1(xp, xs[k])
            copy2(Pp, Ps[k])
            st[k] = SKIPPED_NAN
        x, P = xs[k], Ps[k]
        for i in angle:
            x[i] = (x[i] + math.pi) % _TWO_PI - math.pi
    return ERR_NONE, -1, 0.0, -1, nrep


LOOP_FILTERS = {"ekf": (False, False), "ukf": (True, True), "ukf_propagated": (True, False)}
"""Loop filter name -> (``_UKF``, ``_REDRAW``) of :func:`_loop_body`."""


_MODEL_KERNELS = {
    CV_ID: ("cv", cv_f_rows, cv_jacobian_rows, cv_discretise),
    CTRV_ID: ("ctrv", ctrv_f_rows, ctrv_jacobian_rows, ctrv_discretise),
    ACT_ID: ("act", act_f_rows, act_jacobian_rows, act_discretise),
    CTRA_ID: ("ctra", ctra_f_rows, ctra_jacobian_rows, ctra_discretise),
}
"""Model number -> (name, f_rows, jacobian_rows, discretise) of its row kernels."""


def _specialised(mid: int, filt: str):
    """The compiled run loop of ``filt`` (:data:`LOOP_FILTERS`) over the model ``mid``:
    :func:`_loop_body`'s code with the model's kernels, the filter's switches and its
    measurement update (the Joseph form for the EKF, ``P = Pp - K Pxz'`` for the UKF) bound
    as constant globals (:func:`tmmkit._jit.specialised`)."""
    model, f_rows, jac_rows, discretise = _MODEL_KERNELS[mid]
    ukf, redraw = LOOP_FILTERS[filt]
    name = f"_{filt}_{model}"
    return specialised(
        _loop_body,
        name,
        f":func:`_loop_body` of the {filt.upper()} over {model.upper()}.",
        _f_rows=f_rows,
        _jac_rows=jac_rows,
        _discretise=discretise,
        _update=gaussian_update_plain if ukf else gaussian_update_joseph,
        _UKF=ukf,
        _REDRAW=redraw,
    )


LOOPS = {(mid, filt): _specialised(mid, filt) for mid in _MODEL_KERNELS for filt in LOOP_FILTERS}
"""(model number, loop filter name) -> its compiled run loop; each compiles on its first call."""


def measurement_descriptor(mm) -> tuple[int, tuple[int, ...]] | None:
    """(type, state indices) of a measurement model for the run loops (:data:`LOOPS`)
    (:data:`tmmkit.motion.kernels.MEAS_DIRECT` ...), or None when only the generic loop can
    evaluate it (user models, a lever arm on a model without heading / speed states)."""
    from tmmkit.motion.calibrated import BIAS, SCALE, GyroYawRate, OdometerSpeed
    from tmmkit.motion.measurement import MeasurementModel

    names = mm.motion.state_names
    ll = float(mm.lever_arm[1])
    if type(mm) is OdometerSpeed:
        if "v" not in names or (ll != 0.0 and "omega" not in names):
            return None
        w = names.index("omega") if ll != 0.0 else -1
        return MEAS_SPEED, (names.index("v"), w, names.index(SCALE))
    if type(mm) is GyroYawRate:
        return MEAS_YAW_RATE, (names.index("omega"), names.index(BIAS))
    if type(mm) is not MeasurementModel:
        return None
    if mm.linear_index is not None:
        return MEAS_DIRECT, ()
    if mm.kind == "position" and {"x", "y", "theta"} <= set(names):
        return MEAS_POSITION, (names.index("x"), names.index("y"), names.index("theta"))
    if mm.kind == "speed" and "v" in names and "omega" in names:
        return MEAS_SPEED, (names.index("v"), names.index("omega"), -1)
    if mm.kind == "velocity" and {"v", "theta"} <= set(names):
        return MEAS_VELOCITY, (names.index("v"), names.index("theta"))
    return None


def loop_plan(filt, models) -> dict | None:
    """The arguments of the run loop (:data:`LOOPS`) that describe ``filt`` and the measurement
    models of a run, or None when the run needs the generic Python loop."""
    from tmmkit.filters.ekf import EKF
    from tmmkit.filters.gaussian import GaussianFilter
    from tmmkit.filters.ukf import UKF

    if not getattr(filt, "compiled", False):
        return None
    cls = type(filt)
    if cls.update is not GaussianFilter.update or filt.needs_upcoming or filt.noise_in_moments:
        return None
    if issubclass(cls, UKF):
        base = UKF
        if cls.sigma is not UKF.sigma:
            return None
    elif issubclass(cls, EKF):
        base = EKF
    else:
        return None
    if cls.predict is not base.predict or cls._moments is not base._moments:
        return None
    mid = filt.model.compiled_kernel
    if mid is None:
        return None
    n = filt.n
    if filt._Qfixed is not None:
        noise_mode, Qm = 0, filt._Qfixed
    elif type(filt._Q) is ProcessNoise and filt._Q.model.compiled_kernel == mid:
        noise_mode, Qm = 1, filt._Q.G
    else:
        return None
    J = len(models)
    mmax = max(mm.dim for mm in models)
    dims = np.zeros(J, dtype=np.int64)
    idx = np.zeros((J, mmax), dtype=np.int64)
    angs = np.zeros((J, mmax), dtype=np.int64)
    n_angs = np.zeros(J, dtype=np.int64)
    gate, huber = np.empty(J), np.empty(J)
    mtype = np.zeros(J, dtype=np.int64)
    mpar = np.full((J, 3), -1, dtype=np.int64)
    mlev = np.zeros((J, 2))
    for j, mm in enumerate(models):
        desc = measurement_descriptor(mm)
        if desc is None:
            return None
        mtype[j], par = desc
        mpar[j, : len(par)] = par
        mlev[j] = mm.lever_arm
        dims[j] = mm.dim
        if mtype[j] == MEAS_DIRECT:
            idx[j, : mm.dim] = np.arange(n)[mm.linear_index]
        n_angs[j] = mm.angle_index.size
        angs[j, : n_angs[j]] = mm.angle_index
        gate[j], huber[j] = filt.robust_limits(mm)
    ukf = base is UKF
    w = filt.w if ukf else None
    return dict(
        ukf=ukf,
        loop="ekf" if not ukf else "ukf" if filt.redraw else "ukf_propagated",
        mid=mid,
        dims=dims,
        idx=idx,
        mtype=mtype,
        mpar=mpar,
        mlev=mlev,
        angs=angs,
        n_angs=n_angs,
        gate=gate,
        huber=huber,
        noise_mode=noise_mode,
        Qm=as_c(Qm),
        Wm=w.Wm if ukf else np.zeros(1),
        Wc=w.Wc if ukf else np.zeros(1),
        eta=float(w.eta) if ukf else 0.0,
        sqrt_method=SQRT_IDS[filt.sqrt] if ukf else 0,
        angle=np.ascontiguousarray(filt.angle, dtype=np.int64),
    )


def run_loop(plan: dict, seq, models, x0, P0, t0: float, out: dict) -> list[tuple[int, str]]:
    """Run the model's loop of :data:`LOOPS` with ``plan`` (from :func:`loop_plan`) over ``seq`` into the
    result arrays ``out``; returns the repairs; raises the generic loop's errors."""
    from tmmkit.filters.gaussian import update_error

    K = len(seq)
    rep = np.zeros((K, 3), dtype=np.int64)
    err, k, value, j, nrep = LOOPS[plan["mid"], plan["loop"]]((
        as_c(x0),
        as_c(P0),
        as_c(seq.t),
        float(t0),
        np.ascontiguousarray(seq.kind, dtype=np.int64),
        as_c(seq.z),
        as_c(seq.R),
        np.ascontiguousarray(seq.valid, dtype=np.bool_),
        tuple(plan[k] for k in ("dims", "idx", "mtype", "mpar", "mlev", "angs", "n_angs", "gate",
                                "huber")),
        plan["noise_mode"],
        plan["Qm"],
        plan["Wm"],
        plan["Wc"],
        plan["eta"],
        plan["sqrt_method"],
        plan["angle"],
        (out["x"], out["P"], out["x_pred"], out["P_pred"], out["cross"], out["innovation"],
         out["S"], out["nis"], out["status"], rep),
    ))
    repairs = []
    for epoch, code, neg in rep[:nrep].tolist():
        check_sqrt(code, neg, epoch, repairs)
    if err == ERR_NONFINITE_COVARIANCE:
        check_sqrt(SQRT_NONFINITE, 0, int(k), repairs)  # raises
    if err != ERR_NONE:
        raise update_error(int(err), float(value), int(k), models[j].name)
    return repairs
