"""Reference frames and rotations (thesis appendix 1).

- :mod:`tmmkit.frames.geodetic`: geodetic <-> ECEF (eq 93), local ENU / NED (eq 94), projected
  coordinates through pyproj;
- :mod:`tmmkit.frames.rotations`: elementary rotations, the source's Euler convention (eq 91-92,
  98-99), photogrammetric omega-phi-kappa, quaternions and OpenCV rotation vectors.
"""

from tmmkit.frames.geodetic import (
    GRS80,
    WGS84,
    Ellipsoid,
    R_ecef_from_enu,
    R_ecef_from_ned,
    ecef_to_enu,
    ecef_to_geodetic,
    ecef_to_ned,
    enu_to_ecef,
    from_projected,
    geodetic_to_ecef,
    ned_to_ecef,
    to_projected,
)
from tmmkit.frames.rotations import (
    matrix_from_opk,
    matrix_from_quaternion,
    matrix_from_rotvec,
    opk_from_matrix,
    quaternion_from_matrix,
    rot_x,
    rot_y,
    rot_z,
    rotvec_from_matrix,
    source_euler_angles,
    source_euler_matrix,
)

__all__ = [
    "GRS80",
    "WGS84",
    "Ellipsoid",
    "R_ecef_from_enu",
    "R_ecef_from_ned",
    "ecef_to_enu",
    "ecef_to_geodetic",
    "ecef_to_ned",
    "enu_to_ecef",
    "from_projected",
    "geodetic_to_ecef",
    "matrix_from_opk",
    "matrix_from_quaternion",
    "matrix_from_rotvec",
    "ned_to_ecef",
    "opk_from_matrix",
    "quaternion_from_matrix",
    "rot_x",
    "rot_y",
    "rot_z",
    "rotvec_from_matrix",
    "source_euler_angles",
    "source_euler_matrix",
    "to_projected",
]
