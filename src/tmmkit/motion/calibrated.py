"""Self-calibrating state: a motion model augmented with the odometer's scale and the yaw-rate
sensor's bias, estimated by the filter together with the motion.

State: the base model's (x_b, n_b states) followed by

- ``k_odo`` [-]: the odometer scale, true speed = k_odo x the odometer's reading (1.0 for a
  perfect odometer; a tyre 3 % smaller than assumed reads 3 % high: k_odo = 0.97);
- ``b_yaw`` [rad/s]: the yaw-rate sensor's bias, reading = omega + b_yaw (only for models with a
  yaw-rate state).

Both are random walks, d k_odo / dt = w_k, d b_yaw / dt = w_b, with white w of spectral density
sigma^2 (``sigma_odometer_scale`` [1/sqrt(s)], ``sigma_yaw_rate_bias`` [rad/s/sqrt(s)]), which
is exact in discrete time: Phi = blockdiag(Phi_b, I), Q = blockdiag(Q_b(x_b, T), diag(q_k T,
q_b T)) (Groves 2013, 14.2.7, the same random-walk calibration states of an integrated
odometer / gyro; sigma = 0 gives constants).

The measurement models that read these states are :func:`odometer_speed` (z = v_s / k_odo,
v_s the speed of the wheel point, as :func:`tmmkit.motion.speed`) and :func:`gyro_yaw_rate`
(z = omega + b_yaw); positions, headings and zero-velocity updates go through the base state as
for the base model (:mod:`tmmkit.motion.measurement`).
"""

from __future__ import annotations

import numpy as np

from tmmkit.errors import InputError
from tmmkit.motion import kernels
from tmmkit.motion.base import MotionModel
from tmmkit.motion.measurement import MeasurementModel

SCALE = "k_odo"
BIAS = "b_yaw"
DENSITY = {SCALE: "sigma_odometer_scale", BIAS: "sigma_yaw_rate_bias"}
"""Calibration state -> the name of its random-walk density."""
NOMINAL = {SCALE: 1.0, BIAS: 0.0}
"""Calibration state -> its value for a perfect sensor (the state of :meth:`from_common`)."""


class Calibrated(MotionModel):
    """``base`` with the calibration states ``extra`` (a subset of (k_odo, b_yaw), in that
    order) appended; see the module docstring."""

    def __init__(self, base: MotionModel, scale: bool = True, yaw_rate_bias: bool = False):
        if not isinstance(base, MotionModel) or isinstance(base, Calibrated):
            raise InputError(f"self-calibration: a base motion model is needed, got {base!r}")
        if yaw_rate_bias and not base.common_known[5]:
            raise InputError(f"self-calibration: model {base.name} has no yaw-rate state")
        extra = tuple(s for s, on in ((SCALE, scale), (BIAS, yaw_rate_bias)) if on)
        if not extra:
            raise InputError("self-calibration: ask for the odometer scale, the yaw-rate bias or both")
        self.base = base
        self.extra = extra
        nb = base.dim
        self.name = f"{base.name}+" + "+".join(extra)
        self.state_names = base.state_names + extra
        self.angle_indices = base.angle_indices
        self.noise_channels = base.noise_channels + tuple(
            (DENSITY[s], nb + i) for i, s in enumerate(extra)
        )
        self.common_known = base.common_known
        self.linear = base.linear

    @property
    def base_dim(self) -> int:
        """Number of states of the base model."""
        return self.base.dim

    def index(self, name: str) -> int:
        """State index of calibration state ``name`` (k_odo, b_yaw)."""
        return self.state_names.index(name)

    # -- dynamics -------------------------------------------------------------------------------
    @property
    def compiled_kernel(self) -> int | None:
        """The base model's compiled kernels: they leave the appended states unchanged
        (:mod:`tmmkit.motion.kernels`), so the compiled filter loops run this model too."""
        return self.base.compiled_kernel

    def f(self, x, dt):
        kid = self.compiled_kernel
        if kid is not None:
            return kernels.apply_f(kid, self.dim, x, dt)
        x = np.asarray(x, dtype=float)
        out = x.copy()
        out[..., : self.base_dim] = self.base.f(x[..., : self.base_dim], dt)
        return out

    def jacobian(self, x, dt):
        kid = self.compiled_kernel
        if kid is not None:
            return kernels.apply_jacobian(kid, self.dim, x, dt)
        x = np.asarray(x, dtype=float)
        nb, n = self.base_dim, self.dim
        J = np.zeros((*x.shape[:-1], n, n))
        J[..., :nb, :nb] = self.base.jacobian(x[..., :nb], dt)
        for i in range(nb, n):
            J[..., i, i] = 1.0
        return J

    def derivative(self, x):
        x = np.asarray(x, dtype=float)
        d = np.zeros_like(x)
        d[..., : self.base_dim] = self.base.derivative(x[..., : self.base_dim])
        return d

    # process noise: MotionModel's, Q = int Phi G Phi' with the random walks as channels of
    # their own states (Phi is identity there): blockdiag(base Q, q dt) to rounding

    # -- conversions ----------------------------------------------------------------------------
    def to_common(self, x):
        return self.base.to_common(np.asarray(x, dtype=float)[..., : self.base_dim])

    def to_common_jacobian(self, x):
        x = np.asarray(x, dtype=float)
        Jb = self.base.to_common_jacobian(x[..., : self.base_dim])
        J = np.zeros((*Jb.shape[:-1], self.dim))
        J[..., : self.base_dim] = Jb
        return J

    def from_common(self, c):
        xb = self.base.from_common(c)
        tail = np.broadcast_to([NOMINAL[s] for s in self.extra], (*xb.shape[:-1], len(self.extra)))
        return np.concatenate([xb, tail], axis=-1)

    def from_common_jacobian(self, c):
        Jb = self.base.from_common_jacobian(c)
        J = np.zeros((*Jb.shape[:-2], self.dim, Jb.shape[-1]))
        J[..., : self.base_dim, :] = Jb
        return J


class _CalibratedSensor(MeasurementModel):
    """A measurement of the base state through a calibration state (never linear in x)."""

    def __init__(self, kind: str, motion: Calibrated, state: str, lever_arm=None, name=None):
        if not isinstance(motion, Calibrated) or state not in motion.extra:
            raise InputError(
                f"measurement {name or kind}: a Calibrated motion model with {state} is needed"
            )
        super().__init__(kind, motion, lever_arm, name)
        self._direct = self._direct_index_fast = self._H_direct = None
        self.state_index = motion.index(state)


class OdometerSpeed(_CalibratedSensor):
    """Odometer reading z = v_s / k_odo [m/s], v_s = v - omega l_left the speed of the wheel
    point (as :func:`tmmkit.motion.speed`), k_odo the scale state."""

    def __init__(self, motion: Calibrated, lever_arm=None, name: str = "odometer speed"):
        super().__init__("speed", motion, SCALE, lever_arm, name)

    def h(self, x):
        x = np.asarray(x, dtype=float)
        vs = self._g(self.motion.to_common(x))
        return vs / x[..., self.state_index, None]

    def jacobian(self, x):
        x = np.asarray(x, dtype=float)
        c = self.motion.to_common(x)
        k = x[..., self.state_index, None, None]
        H = (self._G(c) @ self.motion.to_common_jacobian(x)) / k
        H[..., 0, self.state_index] = -self._g(c)[..., 0] / x[..., self.state_index] ** 2
        return H


class GyroYawRate(_CalibratedSensor):
    """Yaw-rate reading z = omega + b_yaw [rad/s], b_yaw the bias state."""

    def __init__(self, motion: Calibrated, name: str = "odometer yaw rate"):
        super().__init__("yaw_rate", motion, BIAS, None, name)

    def h(self, x):
        x = np.asarray(x, dtype=float)
        return self._g(self.motion.to_common(x)) + x[..., self.state_index, None]

    def jacobian(self, x):
        x = np.asarray(x, dtype=float)
        H = self._G(self.motion.to_common(x)) @ self.motion.to_common_jacobian(x)
        H[..., 0, self.state_index] = 1.0
        return H


def carries(motion: MotionModel, state: str) -> bool:
    """Whether ``motion`` is a :class:`Calibrated` model with the calibration state ``state``."""
    return isinstance(motion, Calibrated) and state in motion.extra


def odometer_speed(motion: Calibrated, lever_arm=None, name: str = "odometer speed"):
    """The odometer's raw speed reading of a self-calibrating state (see :class:`OdometerSpeed`)."""
    return OdometerSpeed(motion, lever_arm, name)


def gyro_yaw_rate(motion: Calibrated, name: str = "odometer yaw rate"):
    """The yaw-rate sensor's raw reading of a self-calibrating state (see :class:`GyroYawRate`)."""
    return GyroYawRate(motion, name)
