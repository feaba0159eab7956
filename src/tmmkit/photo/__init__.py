"""Photogrammetry (thesis ch. 4, 2.2-2.3): camera model, collinearity, relative orientation by
the coplanarity condition and the Gauss-Helmert model, tie points and their cleaning."""

from tmmkit.photo.camera import Camera, read_camera_toml, read_opencv_calibration
from tmmkit.photo.collinearity import absolute_orientation, intersect_rays, project
from tmmkit.photo.coplanarity import Parametrisation
from tmmkit.photo.relor import RelativeOrientation, relative_orientation

__all__ = [
    "Camera",
    "Parametrisation",
    "RelativeOrientation",
    "absolute_orientation",
    "intersect_rays",
    "project",
    "read_camera_toml",
    "read_opencv_calibration",
    "relative_orientation",
]
