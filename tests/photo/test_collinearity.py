"""Collinearity (eq 73-76) against OpenCV's projectPoints, forward intersection, and absolute
orientation (eq 77) against a generic least-squares solver."""

import cv2
import numpy as np
import pytest
from scipy.optimize import least_squares

from tmmkit.errors import InputError
from tmmkit.frames.rotations import matrix_from_opk, matrix_from_rotvec, rotvec_from_matrix
from tmmkit.photo.approx import S, opencv_to_photo, photo_to_opencv
from tmmkit.photo.collinearity import (
    absolute_orientation,
    intersect_rays,
    intersect_two_rays,
    inverse_collinearity,
    project,
)

RNG = np.random.default_rng(17)
C = 1400.0


def test_collinearity_matches_opencv_projection():
    R = matrix_from_opk(*np.radians([2.0, -3.0, 10.0]))
    X0 = np.array([1.0, 2.0, 30.0])
    X = RNG.uniform([-10, -10, -20], [10, 10, 0], (50, 3))
    xe = project(X, X0, R, C, 3.0, -2.0)
    # OpenCV camera: x_cam = S R' (X - X0) (x right, y down, z forward); u = f x/z + cx.
    Rcv = S @ R.T
    tcv = -Rcv @ X0
    K = np.array([[C, 0, 500.0], [0, C, 400.0], [0, 0, 1]])
    uv, _ = cv2.projectPoints(X, rotvec_from_matrix(Rcv), tcv, K, None)
    uv = uv[:, 0]
    assert np.allclose(xe[:, 0], uv[:, 0] - 500.0 + 3.0, atol=1e-8)
    assert np.allclose(xe[:, 1], 400.0 - uv[:, 1] - 2.0, atol=1e-8)


def test_inverse_collinearity_recovers_points():
    R = matrix_from_opk(*np.radians([1.0, 4.0, -7.0]))
    X0 = np.array([0.0, 0.0, 50.0])
    X = RNG.uniform([-10, -10, -5], [10, 10, 5], (20, 3))
    xe = project(X, X0, R, C)
    assert np.allclose(inverse_collinearity(xe, X[:, 2], X0, R, C), X, atol=1e-9)


def test_forward_intersection():
    X = RNG.uniform([-5, -5, -30], [5, 5, -10], (30, 3))
    O2 = np.array([1.5, 0.1, 0.05])
    d1, d2 = X, X - O2
    Xi, rms = intersect_rays(np.vstack([np.zeros(3), O2]), np.stack([d1, d2]))
    assert np.allclose(Xi, X, atol=1e-9) and np.all(rms < 1e-9)
    X2, l1, l2, gap = intersect_two_rays(O2, d1, d2)
    assert np.allclose(X2, X, atol=1e-9) and np.all(l1 > 0) and np.all(l2 > 0)
    # Skew rays: the midpoint of the common perpendicular.
    X3, _, _, gap = intersect_two_rays(np.array([0.0, 1.0, 0.0]), np.array([[1.0, 0, 0]]),
                                       np.array([[0.0, 0, 1.0]]))
    assert np.allclose(X3, [[0, 0.5, 0]]) and gap[0] == pytest.approx(1.0)


def test_opencv_conversion_round_trip():
    R2 = matrix_from_opk(*np.radians([1.0, -2.0, 3.0]))
    b = np.array([0.1, 0.05, -1.0])
    R, t = photo_to_opencv(R2, b)
    R2b, bb = opencv_to_photo(R, t)
    assert np.allclose(R2b, R2) and np.allclose(bb, b)
    # A point in frame 1 seen by OpenCV's second camera.
    P1 = np.array([0.3, -0.2, -10.0])
    x2_cv = R @ (S @ P1) + t
    assert np.allclose(S @ x2_cv, R2.T @ (P1 - b))
    assert np.allclose(matrix_from_rotvec(rotvec_from_matrix(R)), R)


def test_absolute_orientation_against_least_squares():
    R = matrix_from_opk(*np.radians([3.0, -5.0, 40.0]))
    m, T = 12.5, np.array([1000.0, 2000.0, 300.0])
    x = RNG.uniform(-1, 1, (8, 3))
    X = m * x @ R.T + T + RNG.normal(0, 0.01, (8, 3))
    sim = absolute_orientation(x, X)

    def res(p):
        return (X - (p[0] * x @ matrix_from_opk(*p[1:4]).T + p[4:])).ravel()

    ref = least_squares(res, np.r_[10.0, 0, 0, 0.5, T + 1], xtol=1e-14, ftol=1e-14).x
    assert sim.scale == pytest.approx(ref[0], rel=1e-9)
    assert np.allclose(np.radians(sim.opk_deg), ref[1:4], atol=1e-9)
    assert np.allclose(sim.X0, ref[4:], atol=1e-6)
    assert sim.rms < 0.03
    with pytest.raises(InputError, match="collinear"):
        absolute_orientation(np.outer(np.arange(4.0), [1, 1, 0]), X[:4])
