"""Undistortion of the frames and the exclusion mask of their borders (thesis 4.4, step 3,
Fig 73-74).

The frames are resampled (bilinear, ``cv2.remap``) into the ideal pinhole camera with the same
camera matrix K (focal lengths and principal point) and no distortion: a pixel q of the
undistorted frame takes the value at p = distort(q) of the original (Brown through
``cv2.initUndistortRectifyMap``, fish-eye through ``cv2.fisheye.initUndistortRectifyMap``, both
the models of :mod:`tmmkit.photo.camera`). Tie points measured on the undistorted frames are
therefore distortion-free pixels of :attr:`Undistorter.ideal`.

The mask (uint8, 255 where keypoints may be detected) excludes

- the pixels of the undistorted frame that come from outside the original (the black borders
  of a barrel-distorted or fish-eye camera), eroded by ``EDGE_PX`` for the interpolation;
- a margin of ``margin_px`` along every border (the most deformed areas, Fig 74);
- the zero pixels of a mask image (same size as the frames, drawn on the undistorted frames:
  e.g. the vehicle's bonnet, a mount in the field of view).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tmmkit.errors import InputError
from tmmkit.photo.camera import Camera

EDGE_PX = 2
"""Erosion [px] of the valid area of an undistorted frame (the bilinear interpolation's reach
and the outermost ring of the original)."""
MARGIN_PX = 0
"""Default border margin excluded from keypoint detection [px]."""


@dataclass
class Undistorter:
    """Resampling maps of a camera and the detection mask (module docstring)."""

    camera: Camera
    ideal: Camera
    """The distortion-free camera of the undistorted frames (same K)."""
    mask: np.ndarray
    """uint8 (h, w): 255 where keypoints may be detected, 0 excluded."""
    maps: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    """``cv2.remap`` maps (float32 x and y of the original), None without distortion."""

    def __call__(self, img: np.ndarray) -> np.ndarray:
        """The undistorted frame (the frame itself when the camera has no distortion)."""
        import cv2

        if self.maps is None:
            return img
        return cv2.remap(img, self.maps[0], self.maps[1], cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0)

    @property
    def excluded_fraction(self) -> float:
        """Share of the frame excluded from detection."""
        return float(np.mean(self.mask == 0))


def make_undistorter(camera: Camera, *, margin_px: int = MARGIN_PX,
                     mask_image: str | Path | None = None) -> Undistorter:
    """The undistorter of ``camera`` with its detection mask (module docstring)."""
    import cv2

    w, h = camera.width, camera.height
    if not (isinstance(margin_px, int | np.integer) and 0 <= margin_px < min(w, h) // 2):
        raise InputError(f"margin must be a whole number of pixels in [0, {min(w, h) // 2}), "
                         f"got {margin_px}")
    ideal = Camera(w, h, camera.focal_px, camera.cx, camera.cy, "brown", {},
                   focal_y_px=camera.focal_y_px, pixel_size_mm=camera.pixel_size_mm)
    mask = np.full((h, w), 255, np.uint8)
    maps = None
    if camera.has_distortion:
        K, D = camera.K, camera.opencv_dist
        if camera.model == "fisheye":
            mx, my = cv2.fisheye.initUndistortRectifyMap(K, D, np.eye(3), K, (w, h),
                                                         cv2.CV_32FC1)
        else:
            mx, my = cv2.initUndistortRectifyMap(K, D, None, K, (w, h), cv2.CV_32FC1)
        maps = (mx, my)
        inside = (mx >= 0) & (mx <= w - 1) & (my >= 0) & (my <= h - 1) & np.isfinite(mx)
        mask = np.where(inside, 255, 0).astype(np.uint8)
        if EDGE_PX:
            mask = cv2.erode(mask, np.ones((2 * EDGE_PX + 1, 2 * EDGE_PX + 1), np.uint8))
    if margin_px:
        mask[:margin_px], mask[h - margin_px:] = 0, 0
        mask[:, :margin_px], mask[:, w - margin_px:] = 0, 0
    if mask_image is not None:
        m = cv2.imread(str(mask_image), cv2.IMREAD_GRAYSCALE)
        if m is None:
            raise InputError(f"{mask_image}: cannot read the mask image")
        if m.shape != (h, w):
            raise InputError(f"{mask_image}: the mask is {m.shape[1]} x {m.shape[0]} px, the "
                             f"frames {w} x {h} px")
        mask[m == 0] = 0
    if not mask.any():
        raise InputError("the exclusion mask leaves no pixel of the frame for keypoints")
    return Undistorter(camera, ideal, mask, maps)
