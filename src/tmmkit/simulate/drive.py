"""Simulated GNSS + odometer drives with known truth, for the fusion's guarantee benchmark.

A car-like reference point moves along a seeded random route: straights and turns (curvature up
to ``max_curvature``), speed drifting between ``speed_range`` with bounded acceleration, an
optional stop. The truth is integrated at ``TRUTH_RATE`` and sampled by each sensor:

- GNSS fixes at ``gnss_rate`` [Hz], per axis (east, north) a white error of sigma
  ``gnss_white`` [m] plus a first-order Gauss-Markov error of stationary sigma
  ``gnss_correlated`` [m] and correlation time ``gnss_tau`` [s] (what the Kalman filter inside a
  consumer receiver leaves), plus multipath bursts (``bursts_per_min`` a minute, each a constant
  offset of ``burst_size`` [m] in a random direction for ``burst_length`` [s]); the declared
  sigma_e / sigma_n are the total stationary sigma, or left out (``declare_sigma=False``);
- an odometer at ``odometer_rate`` [Hz]: speed x (1 + ``speed_scale_error``) + white noise
  ``speed_noise`` [m/s], and, with ``yaw_rate=True``, the yaw rate + ``yaw_rate_bias`` + white
  noise ``yaw_rate_noise`` [rad/s];
- the reference (truth) at ``reference_rate`` [Hz].

Frames: positions in a local ENU frame at ``origin`` (lat, lon [deg], h [m]), heading from east
counter-clockwise; files in tmmkit's generic CSV formats (lat, lon, h for GNSS and reference;
time, speed[, yaw_rate] for the odometer), so they go through the same readers as a user's.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tmmkit.io.trajectory import LocalFrame

TRUTH_RATE = 200.0
"""Rate [Hz] at which the truth is integrated (trapezoid rule) and from which sensors sample."""


@dataclass(frozen=True)
class DriveSpec:
    """Parameters of one simulated drive (units in the field names' docstrings above)."""

    duration: float = 600.0
    speed_range: tuple[float, float] = (8.0, 20.0)
    max_accel: float = 1.0
    max_curvature: float = 0.02
    stop: bool = True
    gnss_rate: float = 10.0
    gnss_white: float = 1.0
    gnss_correlated: float = 1.0
    gnss_tau: float = 10.0
    bursts_per_min: float = 0.0
    burst_size: float = 20.0
    burst_length: float = 5.0
    declare_sigma: bool = True
    odometer_rate: float = 100.0
    speed_scale_error: float = 0.0
    speed_noise: float = 0.05
    yaw_rate: bool = True
    yaw_rate_bias: float = 0.0
    yaw_rate_noise: float = 0.005
    reference_rate: float = 10.0
    origin: tuple[float, float, float] = (45.0625, 7.6784, 240.0)
    seed: int = 0


@dataclass
class Drive:
    """The truth at TRUTH_RATE and every sensor's samples of one simulated drive."""

    spec: DriveSpec
    frame: LocalFrame
    t: np.ndarray
    e: np.ndarray
    n: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    yaw_rate: np.ndarray
    gnss_t: np.ndarray
    gnss_e: np.ndarray
    gnss_n: np.ndarray
    gnss_sigma: float
    """Declared (total stationary) sigma per axis [m]."""
    odo_t: np.ndarray
    odo_speed: np.ndarray
    odo_yaw_rate: np.ndarray | None

    def truth_at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """True east, north [m] at times t [s] (linear interpolation of the 200 Hz truth)."""
        return np.interp(t, self.t, self.e), np.interp(t, self.t, self.n)

    def gnss_rmse(self) -> float:
        """2D RMSE [m] of the simulated fixes against the truth."""
        te, tn = self.truth_at(self.gnss_t)
        return float(np.sqrt(np.mean((self.gnss_e - te) ** 2 + (self.gnss_n - tn) ** 2)))

    def write(self, folder: str | Path) -> dict[str, Path]:
        """Write gnss.csv, odometer.csv and reference.csv into ``folder``; returns their paths."""
        d = Path(folder)
        d.mkdir(parents=True, exist_ok=True)
        h = np.full(self.gnss_t.size, self.spec.origin[2])
        lat, lon, hh = self.frame.to_geodetic(self.gnss_e, self.gnss_n, h - self.spec.origin[2])
        cols = "time,lat,lon,h" + (",sigma_e,sigma_n" if self.spec.declare_sigma else "")
        rows = [cols]
        for k in range(self.gnss_t.size):
            row = f"{self.gnss_t[k]:.3f},{lat[k]:.10f},{lon[k]:.10f},{hh[k]:.4f}"
            if self.spec.declare_sigma:
                row += f",{self.gnss_sigma:.4f},{self.gnss_sigma:.4f}"
            rows.append(row)
        paths = {"gnss": d / "gnss.csv", "odometer": d / "odometer.csv",
                 "reference": d / "reference.csv"}
        paths["gnss"].write_text("\n".join(rows) + "\n")
        if self.odo_yaw_rate is None:
            body = np.column_stack([self.odo_t, self.odo_speed])
            header = "time,speed"
        else:
            body = np.column_stack([self.odo_t, self.odo_speed, self.odo_yaw_rate])
            header = "time,speed,yaw_rate"
        np.savetxt(paths["odometer"], body, delimiter=",", header=header, comments="",
                   fmt="%.9f")
        step = max(1, round(TRUTH_RATE / self.spec.reference_rate))
        tr, er, nr = self.t[::step], self.e[::step], self.n[::step]
        lat, lon, hh = self.frame.to_geodetic(er, nr, np.zeros(er.size))
        np.savetxt(paths["reference"], np.column_stack([tr, lat, lon, hh]), delimiter=",",
                   header="time,lat,lon,h", comments="", fmt=["%.3f", "%.10f", "%.10f", "%.4f"])
        return paths


def _route(spec: DriveSpec, rng: np.random.Generator, t: np.ndarray):
    """Speed [m/s] and yaw rate [rad/s] profiles at times t: piecewise-linear segments."""
    lo, hi = spec.speed_range
    knots_t = [0.0]
    while knots_t[-1] < spec.duration:
        knots_t.append(knots_t[-1] + rng.uniform(8.0, 25.0))
    knots_t = np.array(knots_t)
    v_knots = [rng.uniform(lo, hi)]
    for dt in np.diff(knots_t):
        v_knots.append(float(np.clip(v_knots[-1] + rng.uniform(-1, 1) * spec.max_accel * dt,
                                     lo, hi)))
    v = np.interp(t, knots_t, v_knots)
    if spec.stop and spec.duration >= 60.0:
        # a stop in the middle: decelerate over 8 s, wait 10 s, accelerate over 8 s
        t_stop = 0.5 * spec.duration
        prof = np.interp(t, [t_stop - 8, t_stop, t_stop + 10, t_stop + 18], [1, 0, 0, 1])
        v = v * prof
    # turns: each segment straight (60 %) or a turn of constant curvature, ramped over 2 s
    kappa = np.where(rng.uniform(size=knots_t.size) < 0.6, 0.0,
                     rng.uniform(-1, 1, knots_t.size) * spec.max_curvature)
    seg = np.clip(np.searchsorted(knots_t, t, side="right") - 1, 0, knots_t.size - 1)
    k = kappa[seg]
    ramp = np.clip((t - knots_t[seg]) / 2.0, 0.0, 1.0)
    k_prev = kappa[np.maximum(seg - 1, 0)]
    return v, v * (k_prev + (k - k_prev) * ramp)


def _gauss_markov(rng, n: int, dt: float, sigma: float, tau: float) -> np.ndarray:
    """n samples of a first-order Gauss-Markov process (stationary sigma, correlation time tau)."""
    if sigma <= 0:
        return np.zeros(n)
    phi = np.exp(-dt / tau)
    w = rng.normal(0.0, sigma * np.sqrt(1 - phi**2), n)
    x = np.empty(n)
    x[0] = rng.normal(0.0, sigma)
    for k in range(1, n):
        x[k] = phi * x[k - 1] + w[k]
    return x


def simulate_drive(spec: DriveSpec) -> Drive:
    """Simulate the drive described by ``spec`` (seeded by ``spec.seed``)."""
    rng = np.random.default_rng(spec.seed)
    t = np.arange(0.0, spec.duration + 1e-9, 1.0 / TRUTH_RATE)
    v, w = _route(spec, rng, t)
    dt = np.diff(t)
    th = rng.uniform(-np.pi, np.pi) + np.concatenate([[0], np.cumsum(0.5 * (w[1:] + w[:-1]) * dt)])
    ve, vn = v * np.cos(th), v * np.sin(th)
    e = np.concatenate([[0], np.cumsum(0.5 * (ve[1:] + ve[:-1]) * dt)])
    n = np.concatenate([[0], np.cumsum(0.5 * (vn[1:] + vn[:-1]) * dt)])
    frame = LocalFrame.enu(*spec.origin)
    # GNSS
    g_step = max(1, round(TRUTH_RATE / spec.gnss_rate))
    gi = np.arange(0, t.size, g_step)
    tg = t[gi]
    ng = tg.size
    dtg = 1.0 / spec.gnss_rate
    err = np.column_stack([
        rng.normal(0.0, spec.gnss_white, ng)
        + _gauss_markov(rng, ng, dtg, spec.gnss_correlated, spec.gnss_tau)
        for _ in range(2)
    ])
    n_bursts = rng.poisson(spec.bursts_per_min * spec.duration / 60.0)
    for _ in range(n_bursts):
        t0 = rng.uniform(0, spec.duration)
        az = rng.uniform(0, 2 * np.pi)
        sel = (tg >= t0) & (tg < t0 + spec.burst_length)
        err[sel] += spec.burst_size * np.array([np.cos(az), np.sin(az)])
    sigma = float(np.hypot(spec.gnss_white, spec.gnss_correlated))
    # odometer
    o_step = max(1, round(TRUTH_RATE / spec.odometer_rate))
    oi = np.arange(0, t.size, o_step)
    speed = v[oi] * (1.0 + spec.speed_scale_error) + rng.normal(0, spec.speed_noise, oi.size)
    speed = np.maximum(speed, 0.0)
    yr = None
    if spec.yaw_rate:
        yr = w[oi] + spec.yaw_rate_bias + rng.normal(0, spec.yaw_rate_noise, oi.size)
    return Drive(spec, frame, t, e, n, th, v, w, tg, e[gi] + err[:, 0], n[gi] + err[:, 1], sigma,
                 t[oi], speed, yr)
