"""Phase integrals E_n(z) = int_0^1 s^n exp(i z s) ds used by the turning models.

With z = omega T, the position increment of a vehicle turning at a constant rate is

    int_0^T (v + a t) exp(i (theta + omega t)) dt = exp(i theta) (v T E_0(z) + a T^2 E_1(z)),

which is the exact closed form of CTRV (eq 19-21), ACT (eq 22-23) and CTRA (eq 24-25, Schubert
et al. 2008) written without the 1/omega and 1/omega^2 factors that make the printed formulas
cancel catastrophically near omega = 0 (the CTRA form loses 1 cm at omega = 1e-7 rad/s). The
derivative dE_n/dz = i E_{n+1} gives the Jacobians. The closed forms E_n = (e^{iz} - n E_{n-1}) /
(i z) cancel catastrophically near z = 0, so tmmkit writes them with u = z / 2 and the spherical
Bessel functions j0(u) = sin(u)/u, j1(u) = (sin u - u cos u)/u^2, j2(u), which are computed
without cancellation at every u: E_0 = e^{iu} j0(u), E_1 = e^{iu} (j0 + i j1) / 2, ... There is
no branch on small w at all, so values and Jacobians are smooth through w = 0.
"""

from __future__ import annotations

import numpy as np

try:  # the ufunc behind scipy.special.spherical_jn: ~20x less call overhead on small arrays
    from scipy.special._ufuncs import _spherical_jn as _jn
except ImportError:  # pragma: no cover - private name; the public function is equivalent
    from scipy.special import spherical_jn as _jn


def sinc_j0(u: np.ndarray) -> np.ndarray:
    """sin(u) / u (spherical Bessel j0), exact at and near u = 0."""
    return _jn(0, u)


def sinc_j1(u: np.ndarray) -> np.ndarray:
    """j1(u) = (sin u - u cos u) / u^2 = -d/du (sin u / u), accurate near u = 0 (no
    cancellation: computed by the spherical Bessel routine; it is odd in u)."""
    return np.copysign(_jn(1, np.abs(u)), u)


_ORDERS = np.array([[0], [1]])


_J1_SERIES = 0.1  # |u| below which j1 is summed as a series (closed form error < 1e-14 above)


def sinc_j01(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(j0(u), j1(u)) of a 1-D array.

    Small arrays (sigma points) go through the Bessel ufunc in one call; large ones (particles)
    through numpy: j0 = sin(u)/u, j1 = (sin u - u cos u)/u^2 for |u| >= 0.1 and its Taylor
    series u/3 - u^3/30 + u^5/840 - u^7/45360 + u^9/3991680 below (truncation < 1e-17).
    """
    if u.size <= 64:
        J = _jn(_ORDERS, np.abs(u))
        return J[0], np.copysign(J[1], u)
    au = np.abs(u)
    lo, hi = au.min(), au.max()
    if lo > 0.0:
        us, sn = u, np.sin(u)
        j0 = sn / us
    else:
        zero = u == 0.0
        us = np.where(zero, 1.0, u)
        sn = np.sin(us)
        j0 = np.where(zero, 1.0, sn / us)
    u2 = u * u
    series = u * (1 / 3 - u2 * (1 / 30 - u2 * (1 / 840 - u2 * (1 / 45360 - u2 / 3991680))))
    if hi < _J1_SERIES:
        return j0, series
    closed = (sn - us * np.cos(us)) / (us * us)
    return j0, np.where(au < _J1_SERIES, series, closed)


def phase_integrals(z: np.ndarray, nmax: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """Return exp(i z) and [E_0(z), ..., E_nmax(z)] (nmax <= 2, complex, shape of ``z``).

    With u = z/2 and the Legendre expansion of s^n on [-1, 1] (int P_l(r) e^{iur} dr =
    2 i^l j_l(u)): E_0 = e^{iu} j0, E_1 = e^{iu} (j0 + i j1) / 2,
    E_2 = e^{iu} (j0 / 3 + i j1 / 2 - j2 / 6), free of cancellation for every u.
    """
    if nmax > 2:
        raise ValueError("phase_integrals: nmax <= 2")
    z = np.asarray(z, dtype=float)
    u = 0.5 * z
    au = np.abs(u)
    orders = np.arange(nmax + 1).reshape((-1,) + (1,) * u.ndim)
    J = _jn(orders, au)
    eu = np.exp(1j * u)
    out = [eu * J[0]]
    if nmax >= 1:
        j1 = np.copysign(J[1], u)
        out.append(eu * (0.5 * J[0] + 0.5j * j1))
    if nmax >= 2:
        out.append(eu * (J[0] / 3.0 + 0.5j * j1 - J[2] / 6.0))
    return eu * eu, out
