"""Odometer data: readers, the calibration of thesis Tab 15 / eq 16, resampling to other epochs.

Odometer CSV (header row, names case-insensitive): ``time`` [s] strictly increasing and either
``speed`` [m/s] (forward speed of the odometer wheel) with optional ``yaw_rate`` [rad/s, counter-
clockwise positive], ``speed_var`` [m^2/s^2], ``yaw_rate_var`` [rad^2/s^2]; or ``pulses``, the
pulses counted in the interval ending at that row, with a ``gain`` [pulses/m]: the speed of an
interval, pulses / gain / dt, is the mean speed over it and is assigned to the interval's
midpoint (exact for a constant acceleration).

Calibration (eq 16): with the counter at gain 1, the wheel on a lathe at a known rotation rate;
reading / (rev/s) is the pulses per revolution of each session, averaged; the gain is
pulses_per_rev / wheel circumference [pulses/m]. Thesis (Tab 15): 256.85 pulses/rev, 135.90
pulses/m with a circumference of 1.89 m.

Resampling to other epochs (the GNSS epochs): cubic spline (the thesis's choice, not-a-knot) or
linear; :func:`resampling_difference` reports their difference (the thesis: at most 8 cm/s).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tmmkit.errors import InputError


@dataclass
class OdometerSeries:
    """Odometer measurements: time ``t`` [s], forward ``speed`` [m/s], optional ``yaw_rate``
    [rad/s, counter-clockwise] and their variances."""

    t: np.ndarray
    speed: np.ndarray
    yaw_rate: np.ndarray | None = None
    speed_var: np.ndarray | None = None
    yaw_rate_var: np.ndarray | None = None
    source: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float).ravel()
        N = self.t.size
        for k in ("speed", "yaw_rate", "speed_var", "yaw_rate_var"):
            v = getattr(self, k)
            if v is None:
                continue
            a = np.broadcast_to(np.asarray(v, dtype=float), (N,)).copy()
            setattr(self, k, a)
        if N > 1 and np.any(np.diff(self.t) <= 0):
            k = int(np.argmax(np.diff(self.t) <= 0)) + 1
            raise InputError(f"{self.source or 'odometer'}: time stamps must increase "
                             f"(record {k + 1}: t = {self.t[k]} after {self.t[k - 1]})")

    def __len__(self) -> int:
        return self.t.size

    def scaled(self, scale: float) -> OdometerSeries:
        """Speeds multiplied by ``scale`` (a scale-factor correction), variances by scale^2."""
        return OdometerSeries(self.t, self.speed * scale, self.yaw_rate,
                              None if self.speed_var is None else self.speed_var * scale**2,
                              self.yaw_rate_var, self.source, dict(self.meta))

    def slice_time(self, t0: float | None = None, t1: float | None = None) -> OdometerSeries:
        m = np.ones(self.t.size, dtype=bool)
        if t0 is not None:
            m &= self.t >= t0
        if t1 is not None:
            m &= self.t <= t1

        def s(v):
            return None if v is None else v[m]

        return OdometerSeries(self.t[m], self.speed[m], s(self.yaw_rate), s(self.speed_var),
                              s(self.yaw_rate_var), self.source, dict(self.meta))


def from_smartloc(odometry, source: str = "") -> OdometerSeries:
    """The forward speed (body x) and yaw rate (body z) of smartLoc ``odom3`` records."""
    return OdometerSeries(
        t=odometry.t, speed=odometry.velocity[:, 0], yaw_rate=odometry.turn_rate[:, 2],
        speed_var=odometry.var[:, 0], yaw_rate_var=odometry.var[:, 5], source=source,
        meta={"format": "smartloc"},
    )


def read_odometer_csv(path: str | os.PathLike[str], *, gain: float | None = None
                      ) -> OdometerSeries:
    """Read an odometer CSV (module docstring); ``gain`` [pulses/m] is needed for pulses."""
    from tmmkit.io.csv_track import _columns, check_time
    from tmmkit.io.tables import read_table

    table = read_table(path, header=True)
    p = Path(path)
    cols = _columns(table)
    if "time" not in cols:
        raise InputError(f"{p}, line 1: an odometer file needs a 'time' column; the header has "
                         f"{', '.join(table.columns)}")
    t = table.data[:, cols["time"]]
    check_time(table, t)

    def opt(name):
        return table.data[:, cols[name]] if name in cols else None

    if "speed" in cols:
        return OdometerSeries(t, opt("speed"), opt("yaw_rate"), opt("speed_var"),
                              opt("yaw_rate_var"), str(p), {"format": "odometer-csv"})
    if "pulses" in cols:
        if gain is None or not np.isfinite(gain) or gain <= 0:
            raise InputError(f"{p}: a pulses column needs a positive gain [pulses/m] "
                             f"(--odometer-gain), got {gain}")
        if t.size < 2:
            raise InputError(f"{p}: need at least 2 rows of pulses")
        pulses = opt("pulses")
        dt = np.diff(t)
        speed = pulses[1:] / gain / dt
        yr = opt("yaw_rate")
        return OdometerSeries(0.5 * (t[1:] + t[:-1]), speed,
                              None if yr is None else 0.5 * (yr[1:] + yr[:-1]),
                              source=str(p), meta={"format": "odometer-csv", "gain": gain})
    raise InputError(f"{p}, line 1: an odometer file needs a 'speed' or a 'pulses' column; the "
                     f"header has {', '.join(table.columns)}")


def read_odometer(path: str | os.PathLike[str], *, format: str | None = None,
                  gain: float | None = None) -> OdometerSeries:
    """Odometer from a smartLoc file (``odom3`` records) or an odometer CSV; the format is
    detected from the content unless given."""
    from tmmkit.io.formats import detect_format

    fmt = format or detect_format(path)
    if fmt == "smartloc":
        from tmmkit.io.smartloc import read_smartloc

        d = read_smartloc(path)
        if d.odometry is None:
            raise InputError(f"{path}: no odom3 (odometry) records in this smartLoc file")
        return from_smartloc(d.odometry, str(path))
    if fmt in ("odometer-csv", "csv"):
        return read_odometer_csv(path, gain=gain)
    raise InputError(f"{path}: format {fmt!r} holds no odometer data; expected smartloc or an "
                     "odometer CSV (time, speed[, yaw_rate] or time, pulses)")


@dataclass
class OdometerCalibration:
    """Result of eq 16: pulses per revolution of each session and their mean, gain [pulses/m]."""

    pulses_per_rev_sessions: np.ndarray
    pulses_per_rev: float
    pulses_per_rev_std: float
    """Sample standard deviation of the sessions [pulses/rev]."""
    circumference: float
    """[m]"""
    gain: float
    """[pulses/m]"""
    gain_std: float
    """Standard deviation of the mean gain [pulses/m]: std / sqrt(sessions) / circumference."""


def calibrate_odometer(readings, rev_per_s, circumference: float) -> OdometerCalibration:
    """Odometer calibration of Tab 15 / eq 16.

    ``readings``: mean odometer reading of each lathe session with the gain at 1; ``rev_per_s``:
    the lathe rotation rate of each session [rev/s] (revolutions / duration); ``circumference``:
    wheel circumference [m]. pulses/rev = reading / (rev/s), averaged; gain = pulses/rev / C.
    """
    r = np.asarray(readings, dtype=float).ravel()
    w = np.asarray(rev_per_s, dtype=float).ravel()
    if r.size == 0 or r.shape != w.shape:
        raise InputError(f"odometer calibration: {r.size} readings and {w.size} rev/s values; "
                         "need the same number, at least one")
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(w)) and np.all(w > 0)):
        raise InputError("odometer calibration: readings must be finite and rev/s positive")
    if not (np.isfinite(circumference) and circumference > 0):
        raise InputError(f"odometer calibration: circumference must be > 0 m, got {circumference}")
    ppr = r / w
    mean = float(ppr.mean())
    std = float(ppr.std(ddof=1)) if ppr.size > 1 else float("nan")
    return OdometerCalibration(ppr, mean, std, float(circumference), mean / circumference,
                               std / np.sqrt(ppr.size) / circumference)


def check_overlap(t_a, t_b, name_a: str, name_b: str, min_overlap: float = 0.0) -> tuple:
    """The common time span [s] of two series; :class:`InputError` naming both if none."""
    a0, a1 = float(np.min(t_a)), float(np.max(t_a))
    b0, b1 = float(np.min(t_b)), float(np.max(t_b))
    lo, hi = max(a0, b0), min(a1, b1)
    if hi - lo <= min_overlap:
        raise InputError(f"{name_a} ({a0:.3f} .. {a1:.3f} s) and {name_b} ({b0:.3f} .. {b1:.3f} s)"
                         " do not overlap in time")
    return lo, hi


def resample(odo: OdometerSeries, t, method: str = "cubic") -> dict[str, np.ndarray]:
    """Speed (and yaw rate, variances) at epochs ``t`` [s]; NaN outside the odometer's span.

    ``method``: ``"cubic"`` (not-a-knot cubic spline through every odometer sample, as in the
    thesis) or ``"linear"``. Variances are interpolated linearly in both cases.
    """
    t = np.asarray(t, dtype=float)
    if odo.t.size < 2:
        raise InputError(f"{odo.source or 'odometer'}: need >= 2 samples to resample")
    inside = (t >= odo.t[0]) & (t <= odo.t[-1])
    if method == "cubic":
        if odo.t.size < 4:
            raise InputError(f"{odo.source or 'odometer'}: cubic resampling needs >= 4 samples")
        from scipy.interpolate import CubicSpline

        def f(y):
            return CubicSpline(odo.t, y)(t)
    elif method == "linear":
        def f(y):
            return np.interp(t, odo.t, y)
    else:
        raise InputError(f"resampling method must be 'cubic' or 'linear', got {method!r}")
    out = {"t": t, "inside": inside}
    for k in ("speed", "yaw_rate"):
        v = getattr(odo, k)
        if v is not None:
            out[k] = np.where(inside, f(v), np.nan)
    for k in ("speed_var", "yaw_rate_var"):
        v = getattr(odo, k)
        if v is not None:
            out[k] = np.where(inside, np.interp(t, odo.t, v), np.nan)
    return out


def resampling_difference(odo: OdometerSeries, t) -> dict[str, float]:
    """Cubic minus linear resampling at epochs ``t``: max and RMS of |difference| of the speed
    [m/s] (and of the yaw rate [rad/s]), over the epochs inside the odometer's span."""
    c, lin = resample(odo, t, "cubic"), resample(odo, t, "linear")
    m = c["inside"]
    out: dict[str, float] = {"n_epochs": int(m.sum())}
    for k in ("speed", "yaw_rate"):
        if k in c and m.any():
            d = np.abs(c[k][m] - lin[k][m])
            out[f"{k}_max_abs_diff"] = float(d.max())
            out[f"{k}_rms_diff"] = float(np.sqrt(np.mean(d**2)))
    return out
