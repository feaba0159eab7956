"""Vehicle motion models (thesis ch. 3.2) and measurement models.

Models, with their state order (SI units: m, s, rad):

- ``cv``   (eq 17-18): (x, vx, y, vy)
- ``ctrv`` (eq 19-21): (x, y, theta, v, omega)
- ``act``  (eq 22-23, corrected): (x, y, vx, vy, omega)
- ``ctra`` (eq 24-25): (x, y, theta, v, a, omega)

``model(name)`` returns a model with ``state_names``, ``f(x, dt)`` (vectorised over leading
axes), ``jacobian(x, dt)``, ``process_noise(dt, x, **densities)``, ``noise(**densities)`` and
conversions through the common kinematic state (:mod:`tmmkit.motion.conversion`).
"""

from __future__ import annotations

from tmmkit.errors import InputError
from tmmkit.motion.act import ACT
from tmmkit.motion.angles import circular_mean, wrap
from tmmkit.motion.base import COMMON_NAMES, MotionModel
from tmmkit.motion.conversion import convert
from tmmkit.motion.ctra import CTRA
from tmmkit.motion.ctrv import CTRV
from tmmkit.motion.cv import CV
from tmmkit.motion.measurement import (
    MeasurementModel,
    heading,
    position,
    speed,
    velocity,
    yaw_rate,
)

MODELS: dict[str, type[MotionModel]] = {"cv": CV, "ctrv": CTRV, "act": ACT, "ctra": CTRA}


def model(name: str) -> MotionModel:
    """The motion model called ``name`` (``cv``, ``ctrv``, ``act``, ``ctra``)."""
    try:
        return MODELS[str(name).lower()]()
    except KeyError:
        raise InputError(
            f"motion model: unknown {name!r}; expected one of {sorted(MODELS)}"
        ) from None


__all__ = [
    "ACT",
    "COMMON_NAMES",
    "CTRA",
    "CTRV",
    "CV",
    "MODELS",
    "MeasurementModel",
    "MotionModel",
    "circular_mean",
    "convert",
    "heading",
    "model",
    "position",
    "speed",
    "velocity",
    "wrap",
    "yaw_rate",
]
