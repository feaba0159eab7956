"""Rotation matrices, Euler angles, quaternions and rotation vectors, each convention named.

Angles are in radians in this module (the photogrammetric interfaces convert to degrees).

Conventions
-----------
- **Active elementary rotations** :func:`rot_x`, :func:`rot_y`, :func:`rot_z`: rotate a vector
  counter-clockwise by t about the axis (right-hand rule), e.g. rot_z(t) = [[c, -s, 0], [s, c, 0],
  [0, 0, 1]].
- **Source's (passive) elementary rotations** (eq 91): the frame is rotated, the coordinates of a
  fixed vector change by R_Z(t) = [[c, s, 0], [-s, c, 0], [0, 0, 1]] = rot_z(t)'; likewise R_X and
  R_Y.  The source's Euler matrix (eq 92, eq 98-99) U_n^b = R_X(omega) R_Y(-phi) R_Z(kappa) is
  implemented as *printed* in eq 99 (omega = roll, phi = pitch, kappa = yaw), which equals
  rot_x(omega)' rot_y(phi)' rot_z(kappa)' = (rot_z(kappa) rot_y(phi) rot_x(omega))':
  :func:`source_euler_matrix`. It maps n-frame coordinates into the b-frame.
- **Photogrammetric omega-phi-kappa** (Kraus 2004): R = rot_x(omega) rot_y(phi) rot_z(kappa),
  rotating image-space vectors into the object (model) frame: :func:`matrix_from_opk`.
- **Quaternions**: Hamilton, scalar first q = (w, x, y, z), active (R v = q v q*).
- **Rotation vectors**: OpenCV's ``cv2.Rodrigues`` convention (axis * angle, active), as
  used by ``solvePnP``/``recoverPose`` (x_cam = R X + t).
"""

from __future__ import annotations

import numpy as np

from tmmkit.errors import InputError


def rot_x(t: float) -> np.ndarray:
    """Active rotation by t [rad] about x."""
    c, s = np.cos(t), np.sin(t)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(t: float) -> np.ndarray:
    """Active rotation by t [rad] about y."""
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(t: float) -> np.ndarray:
    """Active rotation by t [rad] about z."""
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def lever_offset(heading, lever_arm) -> tuple[np.ndarray, np.ndarray]:
    """East and north [m] of a body-frame lever arm (forward, left) [m] at ``heading`` [rad,
    from east counter-clockwise]: R(theta) (lf, ll) (thesis Tab 11-12). Its derivative with
    respect to the heading is the offset turned by 90 degrees, (-dn, de)."""
    return lever_offset_cs(np.cos(heading), np.sin(heading), lever_arm)


def lever_offset_cs(c, s, lever_arm) -> tuple[np.ndarray, np.ndarray]:
    """:func:`lever_offset` from the heading's cosine ``c`` and sine ``s`` (for callers that
    have them already): (c lf - s ll, s lf + c ll) [m]."""
    lf, ll = (float(v) for v in lever_arm)
    return c * lf - s * ll, s * lf + c * ll


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix [v]x with [v]x w = v x w."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


EX, EY, EZ = skew(np.array([1.0, 0, 0])), skew(np.array([0, 1.0, 0])), skew(np.array([0, 0, 1.0]))


def matrix_from_opk(omega: float, phi: float, kappa: float) -> np.ndarray:
    """Photogrammetric R = rot_x(omega) rot_y(phi) rot_z(kappa) [rad] (Kraus 2004)."""
    return rot_x(omega) @ rot_y(phi) @ rot_z(kappa)


def opk_derivatives(omega: float, phi: float, kappa: float) -> tuple[np.ndarray, ...]:
    """R and its partial derivatives dR/domega, dR/dphi, dR/dkappa (analytic)."""
    Rx, Ry, Rz = rot_x(omega), rot_y(phi), rot_z(kappa)
    R = Rx @ Ry @ Rz
    return R, EX @ R, Rx @ EY @ Ry @ Rz, R @ EZ


def opk_from_matrix(R: np.ndarray) -> tuple[float, float, float]:
    """(omega, phi, kappa) [rad] of R = rot_x(omega) rot_y(phi) rot_z(kappa); phi in [-pi/2, pi/2].

    R[0, 2] = sin(phi), R[1, 2] = -sin(omega) cos(phi), R[2, 2] = cos(omega) cos(phi),
    R[0, 1] = -cos(phi) sin(kappa), R[0, 0] = cos(phi) cos(kappa).
    """
    R = _check_rotation(R)
    phi = float(np.arcsin(np.clip(R[0, 2], -1.0, 1.0)))
    omega = float(np.arctan2(-R[1, 2], R[2, 2]))
    kappa = float(np.arctan2(-R[0, 1], R[0, 0]))
    return omega, phi, kappa


def source_euler_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """U_n^b of eq 98-99 as printed: R_X(roll) R_Y(-pitch) R_Z(yaw) with the source's matrices.

    Equals rot_x(roll)' rot_y(pitch)' rot_z(yaw)'; maps n-frame coordinates to the b-frame.
    """
    return rot_x(roll).T @ rot_y(pitch).T @ rot_z(yaw).T


def source_euler_angles(U: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad] of U_n^b (eq 99): U[0, 2] = -sin(pitch), U[1, 2] = sin(roll) cos(pitch)."""
    U = _check_rotation(U)
    pitch = float(np.arcsin(np.clip(-U[0, 2], -1.0, 1.0)))
    roll = float(np.arctan2(U[1, 2], U[2, 2]))
    yaw = float(np.arctan2(U[0, 1], U[0, 0]))
    return roll, pitch, yaw


def matrix_from_quaternion(q: np.ndarray) -> np.ndarray:
    """Active rotation matrix of a Hamilton quaternion (w, x, y, z) (normalised first)."""
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q)
    if q.shape != (4,) or not n > 0:
        raise InputError("a quaternion needs 4 components (w, x, y, z), not all zero")
    w, x, y, z = q / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion_from_matrix(R: np.ndarray) -> np.ndarray:
    """Hamilton quaternion (w, x, y, z), w >= 0, of an active rotation matrix (Shepperd 1978)."""
    R = _check_rotation(R)
    tr = np.trace(R)
    cands = np.array([tr, R[0, 0], R[1, 1], R[2, 2]])
    k = int(np.argmax(cands))
    if k == 0:
        w = 0.5 * np.sqrt(1.0 + tr)
        q = np.array([w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w),
                      (R[1, 0] - R[0, 1]) / (4 * w)])
    else:
        i = k - 1
        j, m = (i + 1) % 3, (i + 2) % 3
        v = np.empty(3)
        v[i] = 0.5 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[m, m])
        v[j] = (R[j, i] + R[i, j]) / (4 * v[i])
        v[m] = (R[m, i] + R[i, m]) / (4 * v[i])
        w = (R[m, j] - R[j, m]) / (4 * v[i])
        q = np.array([w, *v])
    return q if q[0] >= 0 else -q


def matrix_from_rotvec(rvec: np.ndarray) -> np.ndarray:
    """Active rotation matrix of a rotation vector (axis * angle [rad]), as cv2.Rodrigues."""
    r = np.asarray(rvec, dtype=float).reshape(3)
    t = float(np.linalg.norm(r))
    if t < 1e-300:
        return np.eye(3)
    K = skew(r / t)
    return np.eye(3) + np.sin(t) * K + (1.0 - np.cos(t)) * (K @ K)


def rotvec_from_matrix(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle [rad], angle in [0, pi]) of an active rotation matrix."""
    q = quaternion_from_matrix(R)
    s = np.linalg.norm(q[1:])
    if s < 1e-300:
        return np.zeros(3)
    angle = 2.0 * np.arctan2(s, q[0])
    return q[1:] / s * angle


def rotation_angle(R: np.ndarray) -> float:
    """Angle [rad] of the rotation R (e.g. of R_est' R_true, an error)."""
    c = (np.trace(R) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def _check_rotation(R: np.ndarray) -> np.ndarray:
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3):
        raise InputError(f"a rotation matrix must be 3 x 3, got {R.shape}")
    if np.max(np.abs(R @ R.T - np.eye(3))) > 1e-6 or np.linalg.det(R) < 0:
        raise InputError("the matrix is not a proper rotation (R R' != I or det R < 0)")
    return R
