"""Discretisation of the continuous white process noise of the motion models.

Q(T) = int_0^T Phi(s) G Phi(s)' ds with Phi(s) = df(x, s)/dx the transition Jacobian over s and
G = L Qc L' (Qc: diagonal spectral densities of the noise channels, L: their input matrix). For the
linear CV model this is the exact discretisation (Bar-Shalom, Li & Kirubarajan 2001, 6.2.2); for
the turning models it is the discretisation of the model linearised at the current state. The
integral is evaluated by 8-point Gauss-Legendre quadrature (exact for CV's polynomial integrand),
compiled (:func:`tmmkit.motion.kernels.discretise_model`) for the built-in models.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from tmmkit.motion.kernels import GL_WEIGHTS, discretise_model, quadrature_nodes, quadrature_sum

if TYPE_CHECKING:
    from tmmkit.motion.base import MotionModel


def discretise(model: MotionModel, x: np.ndarray, dt: float, G: np.ndarray) -> np.ndarray:
    """Q = int_0^dt Phi(s) G Phi(s)' ds by Gauss-Legendre quadrature (G = L Qc L')."""
    n = model.dim
    Q = np.empty((n, n))
    dt = float(dt)
    G = np.ascontiguousarray(G, dtype=float)
    kid = model.compiled_kernel
    if kid is not None:
        discretise_model(kid, np.ascontiguousarray(x, dtype=float), dt, G, Q)
        return Q
    if dt == 0.0:
        return np.zeros((n, n))
    s = quadrature_nodes(dt)
    J = np.ascontiguousarray(model.jacobian(np.broadcast_to(x, (*s.shape, n)), s), dtype=float)
    quadrature_sum(J, G, GL_WEIGHTS, dt, Q)
    return Q


class ProcessNoise:
    """The callable ``Q(x, dt)`` of a model's white-noise channels (``G`` = L Qc L'), as
    returned by :meth:`MotionModel.noise`; compiled filter loops read ``model`` and ``G``."""

    def __init__(self, model: MotionModel, G: np.ndarray):
        self.model = model
        self.G = np.array(G, dtype=float, order="C")

    def __call__(self, x: np.ndarray, dt: float) -> np.ndarray:
        return discretise(self.model, x, dt, self.G)

    def __repr__(self) -> str:
        return f"ProcessNoise({self.model.name}, G diagonal {np.diag(self.G).tolist()})"
