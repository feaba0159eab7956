"""The coplanarity condition of relative orientation (eq 78-81) and its parametrisations.

Image vectors v = (xi, eta, -c) [px] (x right, y up, z towards the viewer). The rays of a tie
point, p1 = R1 v1 and p2 = R2 v2, and the base b are coplanar (eq 79, with the errata that eq 80
prints R1 for both rays):

    g = p1 . (b x p2) = v1' R1' [b]x R2 v2 = 0.

Parametrisations (``Parametrisation``), each with 5 unknowns:

- ``asymmetric`` (4.2.2.1.2, the thesis's choice): R1 = I; one base component fixed (bx in the
  thesis; for a forward-looking camera the dominant one, bz), unknowns the two other base
  components and omega2, phi2, kappa2;
- ``symmetric`` (4.2.2.1.1): b = b_fixed e_k along one axis k (x in the thesis); R1 has no rotation
  about that axis (for k = x: R1 = Ry(phi1) Rz(kappa1)), unknowns its two angles and omega2, phi2,
  kappa2.

R = Rx(omega) Ry(phi) Rz(kappa) (active, photogrammetric; :mod:`tmmkit.frames.rotations`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tmmkit.errors import InputError

AXES = "xyz"
MODELS = ("asymmetric", "symmetric")
_FREE_AXES = {0: (1, 2), 1: (0, 2), 2: (0, 1)}


@dataclass(frozen=True)
class Parametrisation:
    """Which of the 5-parameter forms of relative orientation is solved."""

    model: str = "asymmetric"
    fixed_axis: int = 0
    """Base component held fixed (asymmetric) or the axis of the base (symmetric): 0, 1, 2."""
    b_fixed: float = 1.0
    """Value of the fixed base component (model units; the sign orients the base)."""

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise InputError(f"model must be one of {', '.join(MODELS)}, got {self.model!r}")
        if self.fixed_axis not in (0, 1, 2) or self.b_fixed == 0:
            raise InputError("fixed_axis must be 0, 1 or 2 and b_fixed non-zero")

    @property
    def free_axes(self) -> tuple[int, int]:
        return _FREE_AXES[self.fixed_axis]

    @property
    def names(self) -> list[str]:
        if self.model == "asymmetric":
            return [f"b{AXES[i]}" for i in self.free_axes] + ["omega2", "phi2", "kappa2"]
        n1 = {0: "omega1", 1: "phi1", 2: "kappa1"}
        return [n1[i] for i in self.free_axes] + ["omega2", "phi2", "kappa2"]

    @property
    def label(self) -> str:
        f = AXES[self.fixed_axis]
        if self.model == "asymmetric":
            return f"asymmetric, b{f} fixed = {self.b_fixed:g}"
        return f"symmetric, base along {f} = {self.b_fixed:g}, rotation of image 1 about {f} fixed"

    def geometry(self, x: np.ndarray):
        """(R1, b, db [2 x 3 or 0 x 3], R2) at the parameters x (5,), angles in rad; db are the
        derivatives of b by the free base components (asymmetric form only)."""
        xs = np.asarray(x, dtype=float).tolist()
        b = self._base(xs)
        R2 = np.array(opk_rows(*xs[2:]))
        j, k = self.free_axes
        if self.model == "asymmetric":
            db = np.zeros((2, 3))
            db[0, j] = db[1, k] = 1.0
            return np.eye(3), np.array(b), db, R2
        return np.array(opk_rows(*self._angles1(xs))), np.array(b), np.zeros((0, 3)), R2

    def _base(self, xs: list[float]) -> list[float]:
        """The base b at the parameters xs (plain floats)."""
        b = [0.0, 0.0, 0.0]
        b[self.fixed_axis] = float(self.b_fixed)
        if self.model == "asymmetric":
            j, k = self.free_axes
            b[j], b[k] = xs[0], xs[1]
        return b

    def _angles1(self, xs: list[float]) -> list[float]:
        """(omega1, phi1, kappa1) of the symmetric form (the angle about the base axis zero)."""
        angles = [0.0, 0.0, 0.0]
        j, k = self.free_axes
        angles[j], angles[k] = xs[0], xs[1]
        return angles

    def relative(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(R, b) in the common convention: R = R1' R2 rotates frame-2 image vectors into frame 1;
        b = R1' b in frame 1, scaled so that its component ``fixed_axis`` equals ``b_fixed`` for
        the asymmetric form (for the symmetric form: |b| = |b_fixed|)."""
        if self.model == "asymmetric":  # R1 = I
            xs = np.asarray(x, dtype=float).tolist()
            return np.array(opk_rows(*xs[2:])), np.array(self._base(xs))
        R1, b, _, R2 = self.geometry(x)
        return R1.T @ R2, R1.T @ b


def opk_rows(omega: float, phi: float, kappa: float) -> list[list[float]]:
    """R = Rx(omega) Ry(phi) Rz(kappa) [rad] as nested lists of floats (the arithmetic of
    :func:`tmmkit.frames.rotations.matrix_from_opk` without the small-array overhead)."""
    cw, sw = math.cos(omega), math.sin(omega)
    cp, sp = math.cos(phi), math.sin(phi)
    ck, sk = math.cos(kappa), math.sin(kappa)
    return [[cp * ck, -cp * sk, sp],
            [cw * sk + sw * sp * ck, cw * ck - sw * sp * sk, -sw * cp],
            [sw * sk - cw * sp * ck, sw * ck + cw * sp * sk, cw * cp]]


def _skew_flat(v) -> list[float]:
    """[v]x row by row (9 floats): [v]x w = v x w."""
    x, y, z = v
    return [0.0, -z, y, z, 0.0, -x, -y, x, 0.0]


def _skew_product_flat(a, b) -> list[float]:
    """[a]x [b]x = b a' - (a . b) I row by row (9 floats)."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    d = a0 * b0 + a1 * b1 + a2 * b2
    return [b0 * a0 - d, b0 * a1, b0 * a2,
            b1 * a0, b1 * a1 - d, b1 * a2,
            b2 * a0, b2 * a1, b2 * a2 - d]


_UNIT = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def _axes(angles: list[float], which: tuple[int, ...], R: list[list[float]]) -> list[tuple]:
    """Rotated axes u of the angles ``which`` of R = Rx Ry Rz: dR/dtheta = [u]x R.

    omega: e_x; phi: Rx(omega) e_y; kappa: R e_z. For the symmetric R1 (two of the three angles,
    the third zero) the same holds with the missing rotation the identity.
    """
    om = angles[0] if which[0] == 0 else 0.0
    rows = []
    for a in which:
        if a == 0:
            rows.append((1.0, 0.0, 0.0))
        elif a == 1:
            rows.append((0.0, math.cos(om), math.sin(om)))
        else:
            rows.append((R[0][2], R[1][2], R[2][2]))
    return rows


def image_vectors(xe: np.ndarray, c: float) -> np.ndarray:
    """(n, 3) image vectors (xi, eta, -c) of image coordinates (n, 2) [px]."""
    v = np.empty((len(xe), 3))
    v[:, :2] = xe[:, :2]
    v[:, 2] = -float(c)
    return v


class CoplanarityModel:
    """Conditions and Jacobians of the coplanarity model for the blocked Gauss-Helmert adjustment.

    Observations l (r, 4) = (xi1, eta1, xi2, eta2) [px]; ``c`` the principal distance [px].

    The condition and its 5 derivatives by the unknowns are bilinear forms of the image vectors,
    g = v1' E0 v2 and dg/dx_k = v1' E_k v2 (E0 = R1' [b]x R2; dR/dtheta = [u]x R with u the
    rotated axis of theta: e_x, Rx e_y, R e_z for Rx Ry Rz), and dg/dl = ((E0 v2)_xy, (E0' v1)_xy).
    All of them follow from one matrix product of the rows (v1 (x) v2, v1, v2) of every tie point
    with the stacked E_k.
    """

    def __init__(self, param: Parametrisation, c: float):
        self.param = param
        self.c = float(c)
        self._key: tuple | None = None
        self._AB: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._rows: np.ndarray | None = None

    def conditions(self, x: np.ndarray, l: np.ndarray) -> np.ndarray:
        """g (r,) at x; the Jacobians at the same (x, l) are computed on the way and cached."""
        return self._cached(x, l)[0]

    def jacobians(self, x: np.ndarray, l: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) = (dg/dx (r, 5), dg/dl (r, 4)) at x."""
        _, A, B = self._cached(x, l)
        return A, B

    def _cached(self, x: np.ndarray, l: np.ndarray):
        key = (x.tobytes(), id(l), l.ctypes.data)
        if self._key != key:
            self._key, self._AB = key, self._evaluate(x, l)
        return self._AB

    def forms(self, x: np.ndarray) -> np.ndarray:
        """(6, 3, 3): E0 of the condition and E1..E5 of its derivatives by the unknowns x.

        Asymmetric: dg/db_j = v1' [e_j]x R2 v2, dg/dtheta2 = v1' [b]x [u]x R2 v2; symmetric:
        dg/dtheta1 = -v1' R1' [u1]x [b]x R2 v2 and dg/dtheta2 = v1' R1' [b]x [u]x R2 v2.
        """
        p = self.param
        xs = np.asarray(x, dtype=float).tolist()
        R2 = opk_rows(*xs[2:])
        b = p._base(xs)
        F = [_skew_flat(b)]  # E_k = R1' F_k R2
        if p.model == "asymmetric":
            F += [_skew_flat(_UNIT[a]) for a in p.free_axes]
        else:
            a1 = p._angles1(xs)
            R1 = opk_rows(*a1)
            F += [[-t for t in _skew_product_flat(u, b)] for u in _axes(a1, p.free_axes, R1)]
        F += [_skew_product_flat(b, u) for u in _axes(xs[2:], (0, 1, 2), R2)]
        E = np.array(F).reshape(6, 3, 3) @ np.array(R2)
        return E if p.model == "asymmetric" else np.array(R1).T @ E

    def _point_rows(self, l: np.ndarray) -> np.ndarray:
        """(r, 15) rows (v1 (x) v2 (9), v1 (3), v2 (3)) of the tie points (a reused buffer)."""
        n = len(l)
        W = self._rows
        if W is None or len(W) != n:
            W = self._rows = np.empty((n, 15))
            W[:, 11] = W[:, 14] = -self.c
        W[:, 9:11] = l[:, :2]
        W[:, 12:14] = l[:, 2:]
        np.multiply(W[:, 9:12, None], W[:, None, 12:15], out=W.reshape(n, 5, 3)[:, :3])
        return W

    def _evaluate(self, x: np.ndarray, l: np.ndarray):
        """g, A, B from one product of the point rows with the stacked forms (class docstring)."""
        E = self.forms(x)
        C = np.zeros((15, 10))
        C[:9, :6] = E.reshape(6, 9).T
        C[12:, 6:8] = E[0, :2].T
        C[9:12, 8:] = E[0, :, :2]
        out = self._point_rows(l) @ C
        return out[:, 0], out[:, 1:6], out[:, 6:]

    def point_residuals(self, x: np.ndarray, l: np.ndarray) -> np.ndarray:
        """|g| / |dg/dl| [px]: the length of the least-squares correction of each tie point."""
        g = self.conditions(x, l)
        _, B = self.jacobians(x, l)
        return np.abs(g) / np.linalg.norm(B, axis=1)
