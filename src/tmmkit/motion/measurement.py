"""Measurement models: GNSS position, odometer speed, yaw rate, heading.

Each is built for a motion model and maps its state (..., n) to a measurement (..., m) with an
analytic Jacobian (..., m, n), through the common kinematic state c = (x, y, theta, v, a, omega):
h(x) = g(c(x)), H = dg/dc dc/dx. Lever arms are in the body frame (forward, left) [m] from the
vehicle reference point and are rotated by the heading (thesis 3.1, Tab 11-12):

- position: (x + lf cos theta - ll sin theta, y + lf sin theta + ll cos theta) [m];
- speed: speed of the sensor point along the body axis, v - omega ll [m/s] (odometer);
- yaw_rate: omega [rad/s];
- heading: theta [rad] (an angle: its residuals are wrapped);
- velocity: (v cos theta, v sin theta) [m/s] of the reference point (no lever arm): the
  zero-velocity update at stops, well defined for every model (|v| of CV/ACT is not
  differentiable at v = 0).
"""

from __future__ import annotations

import itertools

import numpy as np

from tmmkit.errors import InputError
from tmmkit.motion.base import MotionModel

KINDS = ("position", "speed", "yaw_rate", "heading", "velocity")


class MeasurementModel:
    """Measurement of one ``kind`` for ``motion`` (see the module docstring)."""

    def __init__(self, kind: str, motion: MotionModel, lever_arm=None, name: str | None = None):
        if kind not in KINDS:
            raise InputError(f"measurement kind: unknown {kind!r}; expected one of {KINDS}")
        if not isinstance(motion, MotionModel):
            raise InputError(f"measurement {kind}: motion must be a MotionModel, got {motion!r}")
        self.kind = kind
        self.name = name or kind
        self.motion = motion
        if lever_arm is None:
            self.lever_arm = np.zeros(2)
        else:
            la = np.asarray(lever_arm, dtype=float)
            if la.shape != (2,) or not np.all(np.isfinite(la)):
                raise InputError(
                    f"measurement {self.name}: lever_arm must be 2 finite numbers "
                    f"(forward, left) [m], got {lever_arm!r}"
                )
            self.lever_arm = la
        if kind == "yaw_rate" and not motion.common_known[5]:
            raise InputError(f"measurement {self.name}: model {motion.name} has no yaw-rate state")
        self.dim = 2 if kind in ("position", "velocity") else 1
        self.angle_mask = np.array([kind == "heading"] * self.dim)
        self.angle_index = np.flatnonzero(self.angle_mask)
        self._has_lever = bool(np.any(self.lever_arm != 0.0))
        self._direct = self._direct_index()
        self._direct_index_fast = _as_slice(self._direct)
        self._H_direct = None
        if self._direct is not None:
            H = np.zeros((self.dim, motion.dim))
            H[np.arange(self.dim), self._direct] = 1.0
            H.setflags(write=False)
            self._H_direct = H

    def _direct_index(self) -> list[int] | None:
        names = self.motion.state_names
        if self.kind == "position" and not self._has_lever:
            return [names.index("x"), names.index("y")]
        if (
            self.kind == "speed"
            and "v" in names
            and (not self._has_lever or self.lever_arm[1] == 0)
        ):
            return [names.index("v")]
        if self.kind == "yaw_rate" and "omega" in names:
            return [names.index("omega")]
        if self.kind == "heading" and "theta" in names:
            return [names.index("theta")]
        if self.kind == "velocity" and "vx" in names:
            return [names.index("vx"), names.index("vy")]
        return None

    def __repr__(self) -> str:
        return f"MeasurementModel({self.kind!r}, {self.motion.name}, lever_arm={self.lever_arm})"

    @property
    def linear_index(self) -> slice | list[int] | None:
        """State indices measured directly (h = x[idx]; a slice when they are evenly spaced, so
        that indexing is a view), or None if h is nonlinear."""
        return self._direct_index_fast

    def h(self, x: np.ndarray) -> np.ndarray:
        """Predicted measurement (..., m) from states (..., n)."""
        x = np.asarray(x, dtype=float)
        if self._direct is not None:
            return x[..., self._direct_index_fast].copy()
        c = self.motion.to_common(x)
        return self._g(c)

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """dh/dx, shape (..., m, n)."""
        x = np.asarray(x, dtype=float)
        if self._H_direct is not None:
            if x.ndim == 1:
                return self._H_direct  # read-only constant
            return np.broadcast_to(self._H_direct, (*x.shape[:-1], *self._H_direct.shape)).copy()
        c = self.motion.to_common(x)
        return self._G(c) @ self.motion.to_common_jacobian(x)

    def _g(self, c: np.ndarray) -> np.ndarray:
        lf, ll = self.lever_arm
        th = c[..., 2]
        if self.kind == "position":
            cs, sn = np.cos(th), np.sin(th)
            return np.stack([c[..., 0] + lf * cs - ll * sn, c[..., 1] + lf * sn + ll * cs], -1)
        if self.kind == "speed":
            return (c[..., 3] - ll * c[..., 5])[..., None]
        if self.kind == "yaw_rate":
            return c[..., 5:6]
        if self.kind == "velocity":
            return np.stack([c[..., 3] * np.cos(th), c[..., 3] * np.sin(th)], -1)
        return c[..., 2:3]

    def _G(self, c: np.ndarray) -> np.ndarray:
        lf, ll = self.lever_arm
        G = np.zeros((*c.shape[:-1], self.dim, 6))
        if self.kind == "position":
            th = c[..., 2]
            cs, sn = np.cos(th), np.sin(th)
            G[..., 0, 0] = 1.0
            G[..., 1, 1] = 1.0
            G[..., 0, 2] = -lf * sn - ll * cs
            G[..., 1, 2] = lf * cs - ll * sn
        elif self.kind == "speed":
            G[..., 0, 3] = 1.0
            G[..., 0, 5] = -ll
        elif self.kind == "yaw_rate":
            G[..., 0, 5] = 1.0
        elif self.kind == "velocity":
            th, v = c[..., 2], c[..., 3]
            cs, sn = np.cos(th), np.sin(th)
            G[..., 0, 2], G[..., 0, 3] = -v * sn, cs
            G[..., 1, 2], G[..., 1, 3] = v * cs, sn
        else:
            G[..., 0, 2] = 1.0
        return G


def _as_slice(idx: list[int] | None) -> slice | list[int] | None:
    """``idx`` as an equivalent slice when it is an arithmetic progression."""
    if idx is None:
        return None
    if len(idx) == 1:
        return slice(idx[0], idx[0] + 1)
    step = idx[1] - idx[0]
    if step > 0 and all(b - a == step for a, b in itertools.pairwise(idx)):
        return slice(idx[0], idx[-1] + 1, step)
    return idx


def position(motion: MotionModel, lever_arm=None, name: str = "position") -> MeasurementModel:
    """GNSS position (x, y) [m] of an antenna at ``lever_arm`` (forward, left) [m]."""
    return MeasurementModel("position", motion, lever_arm, name)


def speed(motion: MotionModel, lever_arm=None, name: str = "speed") -> MeasurementModel:
    """Odometer speed [m/s] of a wheel at ``lever_arm`` (v in CTRV/CTRA, |v| in CV/ACT)."""
    return MeasurementModel("speed", motion, lever_arm, name)


def velocity(motion: MotionModel, name: str = "velocity") -> MeasurementModel:
    """Velocity (east, north) [m/s] of the reference point: a zero-velocity update at stops."""
    return MeasurementModel("velocity", motion, None, name)


def yaw_rate(motion: MotionModel, name: str = "yaw_rate") -> MeasurementModel:
    """Yaw rate omega [rad/s] (gyro, odometry)."""
    return MeasurementModel("yaw_rate", motion, None, name)


def heading(motion: MotionModel, name: str = "heading") -> MeasurementModel:
    """Heading theta [rad] from the x axis (wrapped residuals)."""
    return MeasurementModel("heading", motion, None, name)
