"""Discretisation of the continuous white process noise of the motion models.

Q(T) = int_0^T Phi(s) G Phi(s)' ds with Phi(s) = df(x, s)/dx the transition Jacobian over s and
G = L Qc L' (Qc: diagonal spectral densities of the noise channels, L: their input matrix). For the
linear CV model this is the exact discretisation (Bar-Shalom, Li & Kirubarajan 2001, 6.2.2); for
the turning models it is the discretisation of the model linearised at the current state. The
integral is evaluated by 8-point Gauss-Legendre quadrature (exact for CV's polynomial integrand).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from tmmkit.motion.base import MotionModel

GL_NODES, GL_WEIGHTS = np.polynomial.legendre.leggauss(8)


def discretise(model: MotionModel, x: np.ndarray, dt: float, G: np.ndarray) -> np.ndarray:
    """Q = int_0^dt Phi(s) G Phi(s)' ds by Gauss-Legendre quadrature (G = L Qc L')."""
    if dt == 0.0:
        return np.zeros((model.dim, model.dim))
    s = 0.5 * dt * (GL_NODES + 1.0)
    J = model.jacobian(np.broadcast_to(x, (*s.shape, model.dim)), s)
    Q = 0.5 * dt * np.einsum("g,gij,jk,glk->il", GL_WEIGHTS, J, G, J)
    return 0.5 * (Q + Q.T)
