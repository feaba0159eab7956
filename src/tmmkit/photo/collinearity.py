"""Collinearity (eq 73-76), forward intersection of rays and absolute orientation (eq 77).

Frames: image vectors (xi, eta, -c) in the camera frame (x right, y up, z towards the viewer);
R rotates camera-frame vectors into the object (or model) frame, X = X0 + lambda R (xi, eta, -c).
Units: xi, eta, c in the same unit (pixels or mm); object coordinates in any length unit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tmmkit.errors import InputError, NumericalError
from tmmkit.frames.rotations import opk_from_matrix


def project(X: np.ndarray, X0: np.ndarray, R: np.ndarray, c: float,
            xi0: float = 0.0, eta0: float = 0.0) -> np.ndarray:
    """Image coordinates (xi, eta) of object points X (n, 3) (collinearity, eq 73-74).

    xi = xi0 - c [r11 dX + r21 dY + r31 dZ] / [r13 dX + r23 dY + r33 dZ], eta likewise with
    r12, r22, r32; dX = X - X0.
    """
    d = (np.atleast_2d(np.asarray(X, dtype=float)) - np.asarray(X0, dtype=float)) @ R  # R' dX
    if np.any(np.abs(d[:, 2]) < 1e-300):
        raise NumericalError("a point lies in the plane of the projection centre (zero depth)")
    return np.column_stack([xi0 - c * d[:, 0] / d[:, 2], eta0 - c * d[:, 1] / d[:, 2]])


def inverse_collinearity(xe: np.ndarray, Z: np.ndarray, X0: np.ndarray, R: np.ndarray, c: float,
                         xi0: float = 0.0, eta0: float = 0.0) -> np.ndarray:
    """Object points (n, 3) on the rays of image points (xi, eta) at heights Z (eq 75-76).

    X = X0 + (Z - Z0) (r11 x + r12 y - r13 c) / (r31 x + r32 y - r33 c), Y likewise with the
    second row; x = xi - xi0, y = eta - eta0.
    """
    xe = np.atleast_2d(np.asarray(xe, dtype=float))
    v = np.column_stack([xe[:, 0] - xi0, xe[:, 1] - eta0, np.full(len(xe), -c)]) @ R.T
    if np.any(np.abs(v[:, 2]) < 1e-300):
        raise NumericalError("a ray is parallel to the plane Z = const")
    X0 = np.asarray(X0, dtype=float)
    s = (np.asarray(Z, dtype=float) - X0[2]) / v[:, 2]
    return X0 + s[:, None] * v


def intersect_rays(O: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares forward intersection of k rays per point.

    O: centres (k, 3) or (k, n, 3); d: directions (k, n, 3). Minimises the sum of squared
    perpendicular distances; returns points (n, 3) and the RMS distance of the rays (n,).
    """
    d = np.asarray(d, dtype=float)
    O = np.broadcast_to(np.asarray(O, dtype=float)[:, None, :] if np.ndim(O) == 2 else O, d.shape)
    u = d / np.linalg.norm(d, axis=-1, keepdims=True)
    P = np.eye(3)[None, None] - u[..., :, None] * u[..., None, :]  # (k, n, 3, 3)
    N = P.sum(axis=0)
    rhs = np.einsum("knij,knj->ni", P, O)
    det = np.linalg.det(N)
    if np.any(np.abs(det) < 1e-12):
        raise NumericalError("forward intersection: parallel rays (a point at infinity)")
    X = np.linalg.solve(N, rhs[..., None])[..., 0]
    r = np.einsum("knij,knj->kni", P, X[None] - O)
    return X, np.sqrt(np.mean(np.sum(r * r, axis=-1), axis=0))


def ray_depths(O: np.ndarray, d: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Signed parameters lambda with X ~ O + lambda d (k, n): positive = in front of the camera."""
    d = np.asarray(d, dtype=float)
    O = np.broadcast_to(np.asarray(O, dtype=float)[:, None, :] if np.ndim(O) == 2 else O, d.shape)
    return np.sum((X[None] - O) * d, axis=-1) / np.sum(d * d, axis=-1)


@dataclass
class Similarity:
    """X = m R x + X0 (eq 77): 7 parameters, with the residuals at the control points."""

    scale: float
    R: np.ndarray
    X0: np.ndarray
    residuals: np.ndarray
    rms: float

    @property
    def opk_deg(self) -> tuple[float, float, float]:
        return tuple(float(np.degrees(a)) for a in opk_from_matrix(self.R))

    def apply(self, x: np.ndarray) -> np.ndarray:
        return self.scale * np.asarray(x, dtype=float) @ self.R.T + self.X0


def absolute_orientation(x: np.ndarray, X: np.ndarray, weights: np.ndarray | None = None) -> Similarity:
    """7-parameter similarity from model points x to control points X (eq 77), least squares.

    Closed form of Umeyama (1991) / Horn (1987), weighted; needs >= 3 non-collinear points.
    """
    x = np.asarray(x, dtype=float)
    X = np.asarray(X, dtype=float)
    if x.shape != X.shape or x.ndim != 2 or x.shape[1] != 3:
        raise InputError("absolute orientation needs model and control points of the same shape (n, 3)")
    if len(x) < 3:
        raise InputError(f"absolute orientation needs at least 3 control points, got {len(x)}")
    w = np.ones(len(x)) if weights is None else np.asarray(weights, dtype=float)
    w = w / w.sum()
    mx, mX = w @ x, w @ X
    dx, dX = x - mx, X - mX
    S = (dX * w[:, None]).T @ dx
    U, sv, Vt = np.linalg.svd(S)
    if sv[1] < 1e-12 * max(sv[0], 1e-300):
        raise InputError("absolute orientation: the control points are collinear")
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    var_x = float(w @ np.sum(dx * dx, axis=1))
    m = float(np.trace(np.diag(sv) @ D) / var_x)
    X0 = mX - m * R @ mx
    res = X - (m * x @ R.T + X0)
    return Similarity(m, R, X0, res, float(np.sqrt(np.mean(np.sum(res * res, axis=1)))))


def ray_parameters(O2: np.ndarray, d1: np.ndarray, d2: np.ndarray, *, points: bool = False):
    """Parameters (lambda1, lambda2) of the closest points of the rays X = lambda1 d1 (centre 0)
    and X = O2 + lambda2 d2, with ``points`` also their midpoint X.

    The arrays broadcast against each other along all but the last axis (3,); lambda > 0 means
    in front of the camera, NaN marks (near) parallel rays.
    """
    a = np.einsum("...j,...j->...", d1, d1)
    bb = np.einsum("...j,...j->...", d1, d2)
    cc = np.einsum("...j,...j->...", d2, d2)
    e1 = np.einsum("...j,...j->...", d1, O2)
    e2 = np.einsum("...j,...j->...", d2, O2)
    det = a * cc - bb * bb
    det = np.where(np.abs(det) <= 1e-15 * a * cc, np.nan, det)
    l1 = (cc * e1 - bb * e2) / det
    l2 = (bb * e1 - a * e2) / det
    if not points:
        return l1, l2
    return l1, l2, 0.5 * (d1 * l1[..., None] + (O2 + d2 * l2[..., None]))


def intersect_two_rays(
    O2: np.ndarray, d1: np.ndarray, d2: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Forward intersection of rays X = lambda1 d1 (centre 0) and X = O2 + lambda2 d2 (n, 3).

    Closed-form midpoint of the common perpendicular; returns (X, lambda1, lambda2, gap), where
    gap is the distance between the rays and lambda > 0 means in front of the camera.
    """
    l1, l2 = ray_parameters(O2, d1, d2)
    P1 = d1 * l1[:, None]
    P2 = O2 + d2 * l2[:, None]
    return 0.5 * (P1 + P2), l1, l2, np.linalg.norm(P1 - P2, axis=1)
