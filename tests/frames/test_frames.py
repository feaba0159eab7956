"""Frames and rotations against pyproj, scipy and the matrices printed in the thesis."""

import numpy as np
import pytest
from pyproj import Transformer
from scipy.spatial.transform import Rotation

from tmmkit.errors import InputError
from tmmkit.frames import (
    GRS80,
    R_ecef_from_enu,
    R_ecef_from_ned,
    ecef_to_enu,
    ecef_to_geodetic,
    ecef_to_ned,
    enu_to_ecef,
    from_projected,
    geodetic_to_ecef,
    matrix_from_opk,
    matrix_from_quaternion,
    matrix_from_rotvec,
    opk_from_matrix,
    quaternion_from_matrix,
    rotvec_from_matrix,
    source_euler_angles,
    source_euler_matrix,
    to_projected,
)
from tmmkit.frames.rotations import rot_x, rot_y, rot_z

RNG = np.random.default_rng(7)
LAT = RNG.uniform(-89.9, 89.9, 200)
LON = RNG.uniform(-180, 180, 200)
H = RNG.uniform(-500, 9000, 200)


def test_geodetic_to_ecef_matches_pyproj():
    t = Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)
    X, Y, Z = t.transform(LON, LAT, H)
    ours = geodetic_to_ecef(LAT, LON, H)
    assert np.max(np.abs(ours - np.column_stack([X, Y, Z]))) < 1e-6  # m


def test_ecef_to_geodetic_round_trip_and_pyproj():
    xyz = geodetic_to_ecef(LAT, LON, H)
    lat, lon, h = ecef_to_geodetic(xyz)
    assert np.max(np.abs(lat - LAT)) < 1e-10
    assert np.max(np.abs(lon - LON)) < 1e-10
    assert np.max(np.abs(h - H)) < 1e-6
    t = Transformer.from_crs("EPSG:4978", "EPSG:4979", always_xy=True)
    _lon2, lat2, h2 = t.transform(xyz[:, 0], xyz[:, 1], xyz[:, 2])
    assert np.max(np.abs(lat - lat2)) < 1e-9 and np.max(np.abs(h - h2)) < 1e-5


def test_errata_N_uses_sin_squared():
    # At phi = 45 deg, N = a / sqrt(1 - e2 sin^2 phi); the printed sqrt(1 - e2 sin phi) is 14 m off.
    X = geodetic_to_ecef(45.0, 0.0, 0.0, GRS80)
    N = GRS80.a / np.sqrt(1 - GRS80.e2 * 0.5)
    assert X[0] == pytest.approx(N * np.cos(np.pi / 4), abs=1e-9)


def test_eq94_matrix_columns_are_north_east_down():
    lat, lon = 45.07, 7.69  # Turin
    U = R_ecef_from_ned(lat, lon)
    phi, lam = np.radians(lat), np.radians(lon)
    printed = np.array([
        [-np.sin(phi) * np.cos(lam), -np.sin(lam), -np.cos(phi) * np.cos(lam)],
        [-np.sin(phi) * np.sin(lam), np.cos(lam), -np.cos(phi) * np.sin(lam)],
        [np.cos(phi), 0.0, -np.sin(phi)],
    ])
    assert np.allclose(U, printed, atol=1e-15)
    # A point 100 m higher is 100 m "down" negative and 100 m "up" in ENU.
    o = (lat, lon, 250.0)
    p = geodetic_to_ecef(lat, lon, 350.0)
    assert np.allclose(ecef_to_ned(p, o), [0, 0, -100.0], atol=1e-6)
    assert np.allclose(ecef_to_enu(p, o), [0, 0, 100.0], atol=1e-6)
    assert np.allclose(R_ecef_from_enu(lat, lon)[:, 2], -U[:, 2])


def test_enu_matches_pyproj_topocentric():
    o = (45.07, 7.69, 250.0)
    pts = geodetic_to_ecef(45.07 + RNG.uniform(-0.01, 0.01, 20), 7.69 + RNG.uniform(-0.01, 0.01, 20),
                           250 + RNG.uniform(-20, 20, 20))
    enu = ecef_to_enu(pts, o)
    lat, lon, h = ecef_to_geodetic(pts)
    e, n, u = Transformer.from_pipeline(
        "+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad "
        "+step +proj=cart +ellps=WGS84 +step +proj=topocentric +ellps=WGS84 "
        "+lat_0=45.07 +lon_0=7.69 +h_0=250"
    ).transform(lon, lat, h)
    assert np.max(np.abs(enu - np.column_stack([e, n, u]))) < 1e-6
    assert np.allclose(enu_to_ecef(enu, o), pts, atol=1e-6)


def test_projected_utm_and_errors():
    e, n = to_projected(45.07, 7.69, 32632)
    t = Transformer.from_crs("EPSG:4326", "EPSG:32632", always_xy=True)
    e2, n2 = t.transform(7.69, 45.07)
    assert abs(e - e2) < 1e-6 and abs(n - n2) < 1e-6
    lat, lon = from_projected(e, n, 32632)
    assert abs(lat - 45.07) < 1e-9 and abs(lon - 7.69) < 1e-9
    with pytest.raises(InputError):
        to_projected(45.0, 7.0, 999999)


def test_source_euler_matrix_is_eq99_as_printed():
    w, p, k = np.radians([12.0, -7.0, 33.0])
    cw, sw, cp, sp, ck, sk = np.cos(w), np.sin(w), np.cos(p), np.sin(p), np.cos(k), np.sin(k)
    printed = np.array([
        [cp * ck, cp * sk, -sp],
        [-cw * sk + sw * sp * ck, cw * ck + sw * sp * sk, sw * cp],
        [sw * sk + cw * sp * ck, -sw * ck + cw * sp * sk, cw * cp],
    ])
    U = source_euler_matrix(w, p, k)
    assert np.allclose(U, printed, atol=1e-15)
    # eq 91: the passive elementary rotation about Z.
    assert np.allclose(source_euler_matrix(0, 0, k), [[ck, sk, 0], [-sk, ck, 0], [0, 0, 1]])
    assert np.allclose(source_euler_angles(U), (w, p, k), atol=1e-13)


def test_opk_against_scipy_and_inverse():
    for _ in range(50):
        a = RNG.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi])
        R = matrix_from_opk(*a)
        # Active intrinsic x-y'-z'' rotations (scipy "XYZ", upper case = intrinsic).
        assert np.allclose(R, Rotation.from_euler("XYZ", a).as_matrix(), atol=1e-14)
        assert np.allclose(opk_from_matrix(R), a, atol=1e-12)


def test_quaternion_and_rotvec_against_scipy_and_opencv():
    import cv2

    for _ in range(50):
        q = RNG.normal(size=4)
        q /= np.linalg.norm(q)
        q *= np.sign(q[0])
        R = matrix_from_quaternion(q)
        assert np.allclose(R, Rotation.from_quat(np.r_[q[1:], q[0]]).as_matrix(), atol=1e-14)
        assert np.allclose(quaternion_from_matrix(R), q, atol=1e-12)
        rv = rotvec_from_matrix(R)
        Rcv, _ = cv2.Rodrigues(rv)
        assert np.allclose(Rcv, R, atol=1e-12)
        assert np.allclose(matrix_from_rotvec(rv), R, atol=1e-12)
    assert np.allclose(rot_z(0.3) @ rot_y(0.2) @ rot_x(0.1),
                       Rotation.from_euler("xyz", [0.1, 0.2, 0.3]).as_matrix())


def test_bad_rotation_rejected():
    with pytest.raises(InputError):
        opk_from_matrix(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(InputError):
        matrix_from_quaternion(np.zeros(4))
