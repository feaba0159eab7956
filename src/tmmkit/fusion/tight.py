"""Tightly coupled robust batch adjustment of a drive: pseudoranges + odometer in one factor graph.

Unknowns per GNSS epoch k (time t_k): position p_k = (e, n, u) [m] of the vehicle's reference
point in a local ENU frame, heading theta_k [rad, from east, counter-clockwise], one receiver
clock bias b_k,s [m] per constellation s and the clock drift d_k [m/s]; for the whole drive the
odometer scale s [-] and the yaw-rate bias beta [rad/s]. Observation equations (factors,
:class:`tmmkit.fusion.graph.DriveGraph`):

- pseudorange of every satellite at every epoch, the SPP model of :mod:`tmmkit.gnss.spp`
  (Sagnac term included) at the antenna p_k + R(theta_k) l (lever arm l = forward, left):
  rho = |X_sat - X(p_k + R(theta_k) l)| + (omega_e/c)(X_sat Y - Y_sat X) + b_k,s + e;
- odometry between k and k+1 (a unicycle integrated by the chord rule): with the raw odometer
  integrals D_k = int v dt [m] and W_k = int omega dt [rad] over T_k = t_k+1 - t_k,
  dtheta_k = W_k - beta T_k,
      (e, n)_k+1 - (e, n)_k = s D_k (cos, sin)(theta_k + dtheta_k / 2) + e,
      theta_k+1 - theta_k = dtheta_k + e,   u_k+1 - u_k = e
  with sigmas sigma_speed T_k, sigma_yaw_rate T_k and sigma_up sqrt(T_k); an interval the
  odometer does not cover (a gap, no yaw rate) gets the loose sigmas gap_speed T, gap_yaw_rate T;
- receiver clock as random walks of bias and drift: b_k+1,s - b_k,s - d_k T_k = e,
  d_k+1 - d_k = e (sigmas sigma_clock sqrt(T), sigma_clock_drift sqrt(T));
- priors on s and beta (their start values, with the given sigmas; a tiny sigma fixes them).

Gauss-Newton on the normal equations, which are block tridiagonal in the epochs with a border
of two (banded Cholesky + Schur complement), with iteratively reweighted pseudoranges in stages:
Huber's weights (k = 1.345, MAD scale of the standardised residuals floored at 1: the robust
suite's M-estimate, thesis eq 2-3) with the odometer calibration held at its start values; then
the chosen estimator -- Tukey's bisquare at that scale (MM-like, thesis 2.1.3) or the
self-tuning LOS / NLOS mixture of :mod:`tmmkit.gnss.mixture` -- still held; then the same with
the calibration free. The thesis's outlier problem is posed once for the whole drive: a
multipath or NLOS pseudorange is judged against a trajectory held by the odometer and by every
other epoch, not only against the other satellites of its own epoch. This is the structure of
the robust factor graphs with self-tuning Gaussian mixtures of Pfeifer & Protzel (libRSF, on this
very smartLoc data).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.integrate import cumulative_trapezoid

from tmmkit.errors import InputError, NumericalError
from tmmkit.frames.geodetic import R_ecef_from_enu, ecef_to_geodetic
from tmmkit.fusion.calibration import OdometerCorrection
from tmmkit.fusion.config import (
    DEFAULT_SIGMA_SPEED,
    DEFAULT_SIGMA_YAW_RATE,
    TIGHT_ESTIMATORS,
    FusionConfig,
)
from tmmkit.fusion.consistency import lag1_correlation, variance_inflation
from tmmkit.fusion.graph import BorderedBanded, DriveGraph, Layout
from tmmkit.fusion.inputs import FusionInputs
from tmmkit.gnss.mixture import NlosMixture
from tmmkit.gnss.spp import ROBUST_NORMS, Epochs, observation_weights
from tmmkit.io.odometer import OdometerSeries
from tmmkit.io.trajectory import LocalFrame, Trajectory
from tmmkit.motion.angles import wrap
from tmmkit.robust.scale import mad

HELD = 1e-9
"""Prior sigma that holds the odometer calibration at its start values in the first stages."""


_FIELDS = FusionConfig.model_fields
"""The defaults the fusion configuration and :class:`TightSettings` share, named once there."""


@dataclass
class TightSettings:
    """Noise model and options of :func:`tight_adjustment` (SI units)."""

    sigma_speed: float = 0.05
    """Odometer speed noise [m/s] (the position step sigma is sigma_speed * T)."""
    sigma_yaw_rate: float = 0.002
    """Odometer yaw-rate noise [rad/s]."""
    sigma_up: float = _FIELDS["sigma_up"].default
    """Random walk of the height [m / sqrt(s)]."""
    sigma_clock: float = _FIELDS["sigma_clock"].default
    """Random walk of each receiver clock bias [m / sqrt(s)]."""
    sigma_clock_drift: float = _FIELDS["sigma_clock_drift"].default
    """Random walk of the clock drift [m/s / sqrt(s)]."""
    sigma_scale: float = 0.05
    """Prior sigma of the odometer scale about its start value (tiny: fixed)."""
    sigma_bias: float = 0.01
    """Prior sigma of the yaw-rate bias [rad/s] about its start value (tiny: fixed)."""
    estimator: str = _FIELDS["tight_estimator"].default
    """One of :data:`tmmkit.fusion.config.TIGHT_ESTIMATORS`: 'ls' (Gaussian pseudorange
    errors), 'huber', 'bisquare' (Huber start, then redescending) or 'mixture' (Huber start,
    then the self-tuning LOS / NLOS mixture)."""
    mixture: str = "max"
    """'max' (each range in its most likely component) or 'sum' (soft responsibilities)."""
    weighting: str = _FIELDS["tight_weighting"].default
    """A priori pseudorange sigmas: 'given' (the data's), 'elevation' or 'cn0'
    (:func:`tmmkit.gnss.spp.observation_weights`)."""
    use_speed: bool = True
    use_yaw_rate: bool = True
    max_gap: float = 1.0
    """[s] longest odometer sampling gap an interval may contain and still count as covered."""
    gap_speed: float = 30.0
    """[m/s] sigma per second of the position step over an interval the odometer does not cover."""
    gap_yaw_rate: float = 0.5
    """[rad/s] the same for the heading."""
    max_iter: int = 100
    """Gauss-Newton iterations per stage."""
    tol: float = 1e-2
    """[m] convergence: largest position / clock step of an iteration."""


@dataclass
class TightResult:
    """The adjusted drive. Arrays are per GNSS epoch (E,) or per pseudorange (E, S)."""

    trajectory: Trajectory
    up: np.ndarray
    """Height of the reference point in the local ENU frame ``frame`` [m]."""
    clocks: np.ndarray
    """(E, k) receiver clock biases [m]."""
    drift: np.ndarray
    """(E,) clock drift [m/s]."""
    weights: np.ndarray
    """(E, S) final robust weight factors in [0, 1] (0 for absent, masked or blunders)."""
    residuals: np.ndarray
    """(E, S) pseudorange residuals observed - modelled [m] (0 where not used)."""
    scale: float
    scale_std: float
    yaw_rate_bias: float
    bias_std: float
    sigma0: float
    iterations: int
    converged: bool
    frame: LocalFrame
    extras: dict = field(default_factory=dict)

    @property
    def n_used(self) -> np.ndarray:
        """Pseudoranges per epoch with a weight of at least 0.5."""
        return (self.weights >= 0.5).sum(axis=1)

    def to_dict(self) -> dict:
        """Facts for metrics.json and the console (JSON-ready)."""
        n = self.extras["n_pseudoranges"]
        return {
            "estimator": self.extras["estimator"],
            "iterations": self.iterations,
            "converged": self.converged,
            "sigma0": self.sigma0,
            "odometer_scale": self.scale,
            "odometer_scale_std": self.scale_std,
            "yaw_rate_bias_rad_s": self.yaw_rate_bias,
            "yaw_rate_bias_std_rad_s": self.bias_std,
            "n_pseudoranges": n,
            "share_downweighted": float(1.0 - self.n_used.sum() / max(n, 1)),
            **{k: v for k, v in self.extras.items() if k.startswith("mixture_")},
        }

    def variance_inflation(self) -> float:
        """The AR(1) variance factor of the pseudorange residuals (per satellite, unused ones
        left out): how much the solution's own variances understate its error if its residuals
        are correlated (:func:`tmmkit.fusion.consistency.variance_inflation`)."""
        r = np.where(self.residuals != 0.0, self.residuals, np.nan)
        return variance_inflation(lag1_correlation(r))


def odometer_increments(
    odo: OdometerSeries, t: np.ndarray, lever_odometer=(0.0, 0.0), max_gap: float = 1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Raw integrals D_k = int v dt [m] and W_k = int omega dt [rad] between consecutive epochs
    ``t`` (trapezoid rule on the odometer samples), and masks of the intervals whose speed and
    yaw rate the odometer covers (inside its span, no sampling gap over ``max_gap`` [s]).

    The odometer at ``lever_odometer`` (forward, left) [m] measures v - omega * left of the
    reference point, so D is corrected by W * left.
    """
    to = odo.t
    has_w = odo.yaw_rate is not None
    w = odo.yaw_rate if has_w else np.zeros(to.size)
    D = np.diff(np.interp(t, to, cumulative_trapezoid(odo.speed, to, initial=0.0)))
    W = np.diff(np.interp(t, to, cumulative_trapezoid(w, to, initial=0.0)))
    covered = (t[:-1] >= to[0]) & (t[1:] <= to[-1])
    for j in np.flatnonzero(np.diff(to) > max_gap):  # intervals overlapping a gap
        covered &= ~((t[:-1] < to[j + 1]) & (t[1:] > to[j]))
    return D + W * float(lever_odometer[1]), W, covered, covered & has_w


def _stages(estimator: str) -> list[tuple[str, bool]]:
    """(estimator, calibration held) of each stage (module docstring)."""
    if estimator == "ls":
        return [("ls", False)]
    stages = [("huber", True)]
    if estimator != "huber":
        stages.append((estimator, True))
    return [*stages, (estimator, False)]


def _heading_in(tr: Trajectory, frame: LocalFrame, t: np.ndarray) -> np.ndarray:
    """Heading of ``tr`` at ``t`` expressed in ``frame`` (grid convergence between a projected
    frame and ENU is accounted for by mapping a 1 m step along the heading)."""
    hi = np.interp(t, tr.t, np.unwrap(tr.heading))
    if tr.frame == frame:
        return wrap(hi)
    e0 = np.interp(t, tr.t, tr.e)
    n0 = np.interp(t, tr.t, tr.n)
    a = Trajectory(t=t, e=e0, n=n0, frame=tr.frame, name="a").to_frame(frame)
    b = Trajectory(t=t, e=e0 + np.cos(hi), n=n0 + np.sin(hi), frame=tr.frame, name="b")
    b = b.to_frame(frame)
    return np.arctan2(b.n - a.n, b.e - a.e)


def _graph(ep, odo, start, cfg, frame, scale0, bias0, lever_gnss, lever_odometer) -> DriveGraph:
    t = ep.t
    T = np.diff(t)
    if odo is not None:
        D, W, cov_v, cov_w = odometer_increments(odo, t, lever_odometer, cfg.max_gap)
        cov_v &= cfg.use_speed
        cov_w &= cfg.use_yaw_rate
    else:
        D, W = np.zeros(T.size), np.zeros(T.size)
        cov_v = cov_w = np.zeros(T.size, dtype=bool)
    lat0, lon0, _ = frame.origin
    return DriveGraph(
        ep=ep,
        p=observation_weights(ep, cfg.weighting),
        layout=Layout(t.size, ep.n_clocks),
        R=R_ecef_from_enu(lat0, lon0),
        origin=frame.to_ecef(np.array([0.0]), np.array([0.0]), np.array([0.0]))[0],
        lever=tuple(float(v) for v in lever_gnss),
        covered=cov_v,
        D=np.where(cov_v, D, 0.0),
        W=np.where(cov_w, W, 0.0),
        T=T,
        sig_pos=np.where(cov_v, cfg.sigma_speed, cfg.gap_speed) * T,
        sig_th=np.where(cov_w, cfg.sigma_yaw_rate, cfg.gap_yaw_rate) * T,
        sig_up=cfg.sigma_up * np.sqrt(T),
        sig_clock=cfg.sigma_clock * np.sqrt(T),
        sig_drift=cfg.sigma_clock_drift * np.sqrt(T),
        heading0=_heading_in(start, frame, t),
        scale0=float(scale0),
        bias0=float(bias0),
    )


def tight_adjustment(
    ep: Epochs,
    odo: OdometerSeries | None,
    start: Trajectory,
    *,
    settings: TightSettings | None = None,
    scale0: float = 1.0,
    bias0: float = 0.0,
    lever_gnss: tuple[float, float] = (0.0, 0.0),
    lever_odometer: tuple[float, float] = (0.0, 0.0),
    gnss_mask: np.ndarray | None = None,
    height0: float | None = None,
    frame: LocalFrame | None = None,
) -> TightResult:
    """Adjust the whole drive (module docstring) from the start trajectory ``start``.

    ``ep``: pseudorange epochs (already masked by C/N0 / elevation); ``odo``: raw odometer (or
    None: positions tied only by ``gap_speed``); ``start``: a trajectory with heading (e.g. the
    loosely coupled smoothed one) giving the start values, in any frame (held at its ends
    beyond its span); the result is given in ``start.frame``. ``scale0``, ``bias0``: start (and
    prior) values of the odometer scale and the yaw-rate bias [rad/s]; ``gnss_mask`` (E,):
    epochs whose pseudoranges are used (False in outage windows); ``height0``: ellipsoidal
    height [m] to start from (default: the start trajectory's); ``frame``: the local ENU frame
    of the adjustment (default: ENU at the start's first epoch, at ``height0``).
    """
    cfg = settings or TightSettings()
    if cfg.estimator not in TIGHT_ESTIMATORS:
        raise InputError(
            f"tight adjustment: unknown estimator {cfg.estimator!r}; expected one of "
            f"{', '.join(TIGHT_ESTIMATORS)}"
        )
    if cfg.mixture not in ("max", "sum"):
        raise InputError(f"tight adjustment: mixture must be 'max' or 'sum', got {cfg.mixture!r}")
    if start.heading is None:
        raise InputError("tight adjustment: the start trajectory needs a heading")
    t = ep.t
    if t.size < 2:
        raise InputError("tight adjustment: needs at least 2 GNSS epochs")
    if gnss_mask is not None:
        ep = replace(ep, valid=ep.valid & np.asarray(gnss_mask, dtype=bool)[:, None])
    if ep.valid.sum() < 4:
        raise InputError("tight adjustment: fewer than 4 pseudoranges to adjust")
    if frame is None:
        lat0, lon0, h0 = (float(v[0]) for v in start.latlon())
        frame = LocalFrame.enu(lat0, lon0, h0 if height0 is None else float(height0))
    elif frame.kind != "enu":
        raise InputError("tight adjustment: frame must be a local ENU frame")

    g = _graph(ep, odo, start, cfg, frame, scale0, bias0, lever_gnss, lever_odometer)
    L = g.layout
    s0 = start.to_frame(frame)
    x = np.zeros(L.n)
    x[L.col(0)], x[L.col(1)] = np.interp(t, s0.t, s0.e), np.interp(t, s0.t, s0.n)
    x[L.col(3)] = g.heading0
    x[L.scale], x[L.bias] = scale0, bias0
    g.start_clocks(x)

    sw = np.sqrt(g.p[g.vk, g.vs])
    wf = np.ones(g.vk.size)
    shift = np.zeros(g.vk.size)
    mix = NlosMixture(hard=cfg.mixture == "max")
    scale, it, converged = 1.0, 0, False
    trace: list[tuple[str, bool, float, float, float]] = []
    for phase, held in _stages(cfg.estimator):
        sig_cal = (HELD, HELD) if held else (cfg.sigma_scale, cfg.sigma_bias)
        converged = False
        for _ in range(cfg.max_iter):
            it += 1
            J, fw, _ = g.linearise(x, wf, *sig_cal, shift)
            dx = BorderedBanded((J.T @ J).tocsr(), L.q, 2, "tight adjustment").solve(-(J.T @ fw))
            if not np.isfinite(dx).all():
                raise NumericalError(
                    "tight adjustment: the normal equations gave a non-finite step"
                )
            x += dx
            x[L.col(3)] = wrap(x[L.col(3)])
            z = -g.pseudorange_residuals(x) * sw  # standardised errors, observed - modelled
            if phase == "huber" and held:
                scale = max(mad(z), 1.0)  # floored at the a priori sigmas
            if phase == "ls":
                wf_new = wf
            elif phase == "mixture":
                mix.fit(z)
                wf_new, mu = mix.factors(z)
                shift = mu / sw
            else:
                wf_new = ROBUST_NORMS[phase].weights(z / scale)
            step = float(np.max(np.abs(dx[: L.E * L.q])))
            dw = float(np.max(np.abs(wf_new - wf)))
            trace.append((phase, held, step, dw, scale))
            wf = wf_new
            if step < cfg.tol and dw < 1e-3:
                converged = True
                break
    return _result(g, x, wf, shift, mix, cfg, start, frame, scale, it, converged, trace)


def _result(g, x, wf, shift, mix, cfg, start, frame, scale, it, converged, trace) -> TightResult:
    """Covariances and the result of the adjusted unknowns ``x``."""
    L, ep, t = g.layout, g.ep, g.ep.t
    J, fw, f = g.linearise(x, wf, cfg.sigma_scale, cfg.sigma_bias, shift)
    solver = BorderedBanded((J.T @ J).tocsr(), L.q, 2, "tight adjustment")
    sigma0 = float(np.sqrt(max(fw @ fw, 0.0) / max(J.shape[0] - L.n, 1)))
    s0f = max(sigma0, 1.0) ** 2
    cov_en = solver.block_covariances([0, 1]) * s0f
    cov_cal = solver.Sinv * s0f
    weights = np.zeros(ep.rho.shape)
    # weight factors in [0, 1]: the mixture's 1 / s_c^2 relative to the LOS component's
    weights[g.vk, g.vs] = wf * mix.s1**2 if cfg.estimator == "mixture" else wf
    resid = np.zeros(ep.rho.shape)
    resid[g.vk, g.vs] = -f
    e, n, u = x[L.col(0)], x[L.col(1)], x[L.col(2)]
    th = wrap(x[L.col(3)])
    ecef = g.origin + np.column_stack([e, n, u]) @ g.R.T
    heading = _heading_in(
        Trajectory(t=t, e=e, n=n, frame=frame, heading=th, name="x"), start.frame, t
    )
    gam = heading - th  # grid convergence: rotate the covariances into the output frame
    c, s = np.cos(gam), np.sin(gam)
    Rg = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
    cov_out = Rg @ cov_en @ np.swapaxes(Rg, 1, 2)
    moving = np.r_[g.D, g.D[-1:]] / np.r_[g.T, g.T[-1:]] * x[L.scale]
    covered = np.r_[g.covered, g.covered[-1:]]
    track = np.hypot(np.gradient(e, t), np.gradient(n, t))
    tr = Trajectory.from_ecef(
        t,
        ecef,
        frame=start.frame,
        name="tight",
        sigma_e=np.sqrt(cov_out[:, 0, 0]),
        sigma_n=np.sqrt(cov_out[:, 1, 1]),
        speed=np.where(covered, moving, track),
        heading=heading,
    )
    used = weights >= 0.5
    tr.attrs["n_used"] = used.sum(axis=1).astype(float)
    tr.attrs["n_rejected"] = (ep.valid & ~used).sum(axis=1).astype(float)
    mixture = (
        {
            "mixture_nlos_share": mix.pi,
            "mixture_blunder_share": mix.pb,
            "mixture_nlos_mean": mix.mu2,
            "mixture_los_sigma": mix.s1,
            "mixture_nlos_sigma": mix.s2,
        }
        if cfg.estimator == "mixture"
        else {}
    )
    return TightResult(
        trajectory=tr,
        up=u,
        clocks=x[L.clock_cols()],
        drift=x[L.col(L.drift)],
        weights=weights,
        residuals=resid,
        scale=float(x[L.scale]),
        scale_std=float(np.sqrt(cov_cal[0, 0])),
        yaw_rate_bias=float(x[L.bias]),
        bias_std=float(np.sqrt(cov_cal[1, 1])),
        sigma0=sigma0,
        iterations=it,
        converged=converged,
        frame=frame,
        extras={
            "robust_scale": scale,
            "estimator": cfg.estimator,
            "n_pseudoranges": int(g.vk.size),
            "trace": trace,
            **mixture,
        },
    )


def odometer_sigma(given: float | None, var: np.ndarray | None, default: float) -> float:
    """The sigma of an odometer channel for a batch adjustment: the configured one, else the
    root of the median variance the data give, else ``default`` (units of the channel)."""
    if given:
        return float(given)
    if var is not None and np.isfinite(var).any():
        return float(np.sqrt(np.nanmedian(var)))
    return default


def calibration_and_levers(cfg: FusionConfig, cal: OdometerCorrection) -> dict:
    """The keyword arguments a batch adjustment of a fusion run takes from it: the start
    values of the odometer scale and yaw-rate bias (``cal``) and the lever arms [m]."""
    return {"scale0": cal.scale, "bias0": cal.yaw_rate_bias, "lever_gnss": cfg.lever_gnss,
            "lever_odometer": cfg.lever_odometer}


def tight_from_config(
    cfg: FusionConfig,
    inputs: FusionInputs,
    start: Trajectory,
    cal: OdometerCorrection,
    gnss_mask: np.ndarray | None = None,
    **overrides,
) -> TightResult:
    """:func:`tight_adjustment` with the settings of a fusion run: the odometer sigmas as the
    filters use them, the calibration ``cal`` as start (estimated further when
    ``cfg.calibrate``, else held), the height from the robust (or plain) fixes; ``overrides``:
    further :class:`TightSettings` fields."""
    odo = inputs.odometer
    if inputs.epochs is None or odo is None:
        raise InputError("the tight adjustment needs pseudoranges and an odometer")

    settings = TightSettings(
        sigma_speed=odometer_sigma(cfg.sigma_speed, odo.speed_var, DEFAULT_SIGMA_SPEED),
        sigma_yaw_rate=odometer_sigma(cfg.sigma_yaw_rate, odo.yaw_rate_var, DEFAULT_SIGMA_YAW_RATE),
        sigma_up=cfg.sigma_up,
        sigma_clock=cfg.sigma_clock,
        sigma_clock_drift=cfg.sigma_clock_drift,
        sigma_scale=TightSettings.sigma_scale if cfg.calibrate else HELD,
        sigma_bias=TightSettings.sigma_bias if cfg.calibrate else HELD,
        estimator=cfg.tight_estimator,
        weighting=cfg.tight_weighting,
        use_speed=cfg.use_speed,
        use_yaw_rate=cfg.use_yaw_rate,
    )
    settings = replace(settings, **overrides)
    spp = inputs.spp.get("robust") or inputs.spp["ls"]
    h = ecef_to_geodetic(spp.ecef[spp.ok])[2]
    return tight_adjustment(
        inputs.epochs,
        odo,
        start,
        settings=settings,
        **calibration_and_levers(cfg, cal),
        gnss_mask=gnss_mask,
        height0=float(np.median(h)) if h.size else None,
    )
