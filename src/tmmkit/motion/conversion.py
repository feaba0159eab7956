"""Conversions of states and covariances between motion models (for IMM mixing).

A state goes through the common kinematic state (x, y, theta, v, a, omega): x_dst =
from_common_dst(to_common_src(x_src)), covariance by the chain-rule Jacobian. Components the
source does not carry (e.g. a and omega for CV) are taken from ``fill`` (a state of the
destination model with its covariance: in the IMM, the destination filter's own estimate),
uncorrelated with the rest; without ``fill`` they are zero with zero variance.
"""

from __future__ import annotations

import numpy as np

from tmmkit.motion.angles import wrap
from tmmkit.motion.base import MotionModel


def convert(
    x: np.ndarray,
    P: np.ndarray,
    src: MotionModel,
    dst: MotionModel,
    fill: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Convert mean ``x`` (n_src,) and covariance ``P`` from model ``src`` to ``dst``."""
    if src is dst or type(src) is type(dst):
        return np.array(x, dtype=float), np.array(P, dtype=float)
    x = np.asarray(x, dtype=float)
    c = src.to_common(x)
    Jc = src.to_common_jacobian(x)
    Pc = Jc @ P @ Jc.T
    missing = ~np.asarray(src.common_known)
    if fill is not None and missing.any():
        xf, Pf = fill
        cf = dst.to_common(xf)
        Jf = dst.to_common_jacobian(xf)
        Pcf = Jf @ Pf @ Jf.T
        c[missing] = cf[missing]
        Pc[missing, :] = 0.0
        Pc[:, missing] = 0.0
        Pc[np.ix_(missing, missing)] = Pcf[np.ix_(missing, missing)]
    c[2] = wrap(c[2])
    xd = dst.from_common(c)
    Jd = dst.from_common_jacobian(c)
    Pd = Jd @ Pc @ Jd.T
    return xd, 0.5 * (Pd + Pd.T)


def conversion_jacobian(x: np.ndarray, src: MotionModel, dst: MotionModel) -> np.ndarray:
    """d x_dst / d x_src (n_dst, n_src) of :func:`convert`; components the source lacks
    (filled from elsewhere) have zero derivative."""
    if type(src) is type(dst):
        return np.eye(src.dim)
    x = np.asarray(x, dtype=float)
    c = src.to_common(x)
    Jc = src.to_common_jacobian(x)
    Jc[~np.asarray(src.common_known)] = 0.0
    return dst.from_common_jacobian(c) @ Jc
