"""Geodetic, Earth-centred Earth-fixed (ECEF) and local level frames (thesis appendix 1).

Angles are in degrees at the interface, heights and coordinates in metres.

- Geodetic -> ECEF (eq 93): X = (N + h) cos(phi) cos(lambda), Y = (N + h) cos(phi) sin(lambda),
  Z = ((1 - e^2) N + h) sin(phi), N = a / sqrt(1 - e^2 sin^2 phi). Errata: the thesis prints
  sqrt(1 - e^2 sin phi), without the square.
- ECEF -> geodetic: Bowring's (1976) formula refined by Newton iterations (sub-micrometre).
- Local frames at (phi, lambda): eq 94 gives U_n^E = [e_phi, e_lambda, v] whose columns are
  north, east and DOWN: :func:`R_ecef_from_ned` is that matrix. :func:`R_ecef_from_enu` is the
  east-north-up frame. Both rotate local vectors into ECEF: x_ecef = R x_local.
- Projected coordinates (UTM or any EPSG code) through pyproj (:func:`to_projected`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from tmmkit.errors import InputError


@dataclass(frozen=True)
class Ellipsoid:
    """Reference ellipsoid: semi-major axis a [m] and flattening f."""

    name: str
    a: float
    f: float

    @property
    def e2(self) -> float:
        """First eccentricity squared e^2 = f (2 - f)."""
        return self.f * (2.0 - self.f)

    @property
    def b(self) -> float:
        return self.a * (1.0 - self.f)


WGS84 = Ellipsoid("WGS84", 6378137.0, 1.0 / 298.257223563)
GRS80 = Ellipsoid("GRS80", 6378137.0, 1.0 / 298.257222101)


def geodetic_to_ecef(
    lat_deg: np.ndarray, lon_deg: np.ndarray, h: np.ndarray, ell: Ellipsoid = WGS84
) -> np.ndarray:
    """ECEF coordinates [m] (..., 3) of geodetic latitude, longitude [deg] and height [m] (eq 93)."""
    phi = np.radians(np.asarray(lat_deg, dtype=float))
    lam = np.radians(np.asarray(lon_deg, dtype=float))
    h = np.asarray(h, dtype=float)
    sp = np.sin(phi)
    N = ell.a / np.sqrt(1.0 - ell.e2 * sp * sp)
    X = (N + h) * np.cos(phi) * np.cos(lam)
    Y = (N + h) * np.cos(phi) * np.sin(lam)
    Z = ((1.0 - ell.e2) * N + h) * sp
    return np.stack(np.broadcast_arrays(X, Y, Z), axis=-1)


def ecef_to_geodetic(xyz: np.ndarray, ell: Ellipsoid = WGS84) -> tuple[np.ndarray, ...]:
    """Latitude, longitude [deg] and ellipsoidal height [m] of ECEF points (..., 3) [m].

    Bowring's parametric-latitude start, then Newton iterations on the latitude; accurate to
    better than 1e-9 m for points within +-1000 km of the ellipsoid surface.
    """
    xyz = np.asarray(xyz, dtype=float)
    if xyz.shape[-1] != 3:
        raise InputError(f"ECEF coordinates must have 3 components, got shape {xyz.shape}")
    X, Y, Z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    a, b, e2 = ell.a, ell.b, ell.e2
    ep2 = (a * a - b * b) / (b * b)
    p = np.hypot(X, Y)
    lam = np.arctan2(Y, X)
    theta = np.arctan2(Z * a, p * b)
    phi = np.arctan2(Z + ep2 * b * np.sin(theta) ** 3, p - e2 * a * np.cos(theta) ** 3)
    for _ in range(3):
        sp = np.sin(phi)
        N = a / np.sqrt(1.0 - e2 * sp * sp)
        phi = np.arctan2(Z + e2 * N * sp, p)
    sp, cp = np.sin(phi), np.cos(phi)
    N = a / np.sqrt(1.0 - e2 * sp * sp)
    # Height from the projection on the normal: stable at every latitude.
    h = p * cp + Z * sp - a * np.sqrt(1.0 - e2 * sp * sp)
    return np.degrees(phi), np.degrees(lam), h


def R_ecef_from_ned(lat_deg: float, lon_deg: float) -> np.ndarray:
    """U_n^E of eq 94: columns north, east, down, in ECEF (x_ecef = U x_ned)."""
    phi, lam = np.radians(lat_deg), np.radians(lon_deg)
    sp, cp, sl, cl = np.sin(phi), np.cos(phi), np.sin(lam), np.cos(lam)
    return np.array(
        [
            [-sp * cl, -sl, -cp * cl],
            [-sp * sl, cl, -cp * sl],
            [cp, 0.0, -sp],
        ]
    )


def R_ecef_from_enu(lat_deg: float, lon_deg: float) -> np.ndarray:
    """Columns east, north, up, in ECEF (x_ecef = R x_enu)."""
    U = R_ecef_from_ned(lat_deg, lon_deg)
    return np.column_stack([U[:, 1], U[:, 0], -U[:, 2]])


def _local(xyz: np.ndarray, origin: tuple[float, float, float], R: np.ndarray, ell: Ellipsoid):
    o = geodetic_to_ecef(origin[0], origin[1], origin[2], ell)
    return (np.asarray(xyz, dtype=float) - o) @ R


def ecef_to_enu(
    xyz: np.ndarray, origin: tuple[float, float, float], ell: Ellipsoid = WGS84
) -> np.ndarray:
    """East, north, up [m] of ECEF points (..., 3) at origin (lat [deg], lon [deg], h [m])."""
    return _local(xyz, origin, R_ecef_from_enu(origin[0], origin[1]), ell)


def ecef_to_ned(
    xyz: np.ndarray, origin: tuple[float, float, float], ell: Ellipsoid = WGS84
) -> np.ndarray:
    """North, east, down [m] of ECEF points (..., 3) at origin (lat [deg], lon [deg], h [m])."""
    return _local(xyz, origin, R_ecef_from_ned(origin[0], origin[1]), ell)


def enu_to_ecef(
    enu: np.ndarray, origin: tuple[float, float, float], ell: Ellipsoid = WGS84
) -> np.ndarray:
    """ECEF [m] of local east, north, up coordinates (..., 3) at origin."""
    o = geodetic_to_ecef(origin[0], origin[1], origin[2], ell)
    return np.asarray(enu, dtype=float) @ R_ecef_from_enu(origin[0], origin[1]).T + o


def ned_to_ecef(
    ned: np.ndarray, origin: tuple[float, float, float], ell: Ellipsoid = WGS84
) -> np.ndarray:
    """ECEF [m] of local north, east, down coordinates (..., 3) at origin."""
    o = geodetic_to_ecef(origin[0], origin[1], origin[2], ell)
    return np.asarray(ned, dtype=float) @ R_ecef_from_ned(origin[0], origin[1]).T + o


@lru_cache(maxsize=32)
def _transformer(src: str, dst: str):
    from pyproj import Transformer
    from pyproj.exceptions import CRSError

    try:
        return Transformer.from_crs(src, dst, always_xy=True)
    except CRSError as e:
        raise InputError(f"unknown coordinate reference system: {e}") from None


def _crs(code: int | str) -> str:
    return f"EPSG:{code}" if isinstance(code, int) or str(code).isdigit() else str(code)


def to_projected(
    lat_deg: np.ndarray, lon_deg: np.ndarray, epsg: int | str
) -> tuple[np.ndarray, np.ndarray]:
    """Easting, northing [m] of WGS84 latitude, longitude [deg] in the CRS ``epsg`` (pyproj).

    ``epsg`` is an EPSG code (e.g. 32632 for UTM zone 32 N) or any string pyproj accepts.
    """
    t = _transformer("EPSG:4326", _crs(epsg))
    e, n = t.transform(np.asarray(lon_deg, dtype=float), np.asarray(lat_deg, dtype=float))
    return np.asarray(e), np.asarray(n)


def from_projected(
    easting: np.ndarray, northing: np.ndarray, epsg: int | str
) -> tuple[np.ndarray, np.ndarray]:
    """WGS84 latitude, longitude [deg] of projected coordinates [m] in the CRS ``epsg``."""
    t = _transformer(_crs(epsg), "EPSG:4326")
    lon, lat = t.transform(np.asarray(easting, dtype=float), np.asarray(northing, dtype=float))
    return np.asarray(lat), np.asarray(lon)
