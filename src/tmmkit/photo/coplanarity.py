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

from dataclasses import dataclass

import numpy as np

from tmmkit.errors import InputError
from tmmkit.frames.rotations import matrix_from_opk, skew

AXES = "xyz"
MODELS = ("asymmetric", "symmetric")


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
        return tuple(i for i in range(3) if i != self.fixed_axis)  # type: ignore[return-value]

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
        x = np.asarray(x, dtype=float)
        R2 = matrix_from_opk(x[2], x[3], x[4])
        b = np.zeros(3)
        b[self.fixed_axis] = self.b_fixed
        j, k = self.free_axes
        if self.model == "asymmetric":
            b[j], b[k] = x[0], x[1]
            db = np.zeros((2, 3))
            db[0, j] = db[1, k] = 1.0
            return np.eye(3), b, db, R2
        angles = np.zeros(3)
        angles[j], angles[k] = x[0], x[1]
        return matrix_from_opk(*angles), b, np.zeros((0, 3)), R2

    def relative(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(R, b) in the common convention: R = R1' R2 rotates frame-2 image vectors into frame 1;
        b = R1' b in frame 1, scaled so that its component ``fixed_axis`` equals ``b_fixed`` for
        the asymmetric form (for the symmetric form: |b| = |b_fixed|)."""
        R1, b, _, R2 = self.geometry(x)
        return R1.T @ R2, R1.T @ b


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (n, 3) arrays (either may be a single (3,) vector); faster than
    np.cross for the small arrays of one adjustment."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def image_vectors(xe: np.ndarray, c: float) -> np.ndarray:
    """(n, 3) image vectors (xi, eta, -c) of image coordinates (n, 2) [px]."""
    return np.column_stack([xe[:, 0], xe[:, 1], np.full(len(xe), -float(c))])


def _axes(angles: np.ndarray, which: tuple[int, ...], R: np.ndarray) -> np.ndarray:
    """Rotated axes u (rows) of the angles ``which`` of R = Rx Ry Rz: dR/dtheta v = u x R v.

    omega: e_x; phi: Rx(omega) e_y; kappa: R e_z. For the symmetric R1 (two of the three angles,
    the third zero) the same holds with the missing rotation the identity.
    """
    om = angles[0] if which[0] == 0 else 0.0
    rows = []
    for a in which:
        if a == 0:
            rows.append((1.0, 0.0, 0.0))
        elif a == 1:
            rows.append((0.0, np.cos(om), np.sin(om)))
        else:
            rows.append(tuple(R[:, 2]))
    return np.array(rows)


class CoplanarityModel:
    """Conditions and Jacobians of the coplanarity model for the blocked Gauss-Helmert adjustment.

    Observations l (r, 4) = (xi1, eta1, xi2, eta2) [px]; ``c`` the principal distance [px].
    """

    def __init__(self, param: Parametrisation, c: float):
        self.param = param
        self.c = float(c)
        self._key: tuple | None = None
        self._AB: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def _rays(self, l: np.ndarray):
        v1 = np.empty((len(l), 3))
        v2 = np.empty((len(l), 3))
        v1[:, :2], v2[:, :2] = l[:, :2], l[:, 2:]
        v1[:, 2] = v2[:, 2] = -self.c
        return v1, v2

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

    def _evaluate(self, x: np.ndarray, l: np.ndarray):
        """g, A, B. The angle columns use dR/dtheta v = u x (R v), u the rotated axis of theta
        (e_x, Rx e_y, R e_z for Rx Ry Rz), so dg/dtheta2 = u . (p2 x (p1 x b)) and
        dg/dtheta1 = u . (p1 x (b x p2))."""
        R1, b, db, R2 = self.param.geometry(x)
        v1, v2 = self._rays(l)
        Kb = skew(b)
        sym = not len(db)
        p1 = v1 @ R1.T if sym else v1
        p2 = v2 @ R2.T
        bxp2 = p2 @ Kb.T  # b x p2
        p1xb = p1 @ Kb  # p1 x b
        g = np.einsum("ij,ij->i", p1, bxp2)
        n = len(l)
        B = np.empty((n, 4))
        B[:, :2] = bxp2 @ R1[:, :2]
        B[:, 2:] = p1xb @ R2[:, :2]
        A = np.empty((n, 5))
        if sym:
            j, k = self.param.free_axes
            A[:, :2] = cross(p1, bxp2) @ _axes(x[:2], (j, k), R1).T
        else:
            A[:, :2] = cross(p2, p1) @ db.T
        A[:, 2:] = cross(p2, p1xb) @ _axes(x[2:], (0, 1, 2), R2).T
        return g, A, B

    def point_residuals(self, x: np.ndarray, l: np.ndarray) -> np.ndarray:
        """|g| / |dg/dl| [px]: the length of the least-squares correction of each tie point."""
        g = self.conditions(x, l)
        _, B = self.jacobians(x, l)
        return np.abs(g) / np.linalg.norm(B, axis=1)
