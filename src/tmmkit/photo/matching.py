"""From two images to tie points (thesis 4.4, step 4): features, matching, the eta filter.

OpenCV's SIFT (Lowe 2004) or ORB (Rublee et al. 2011) features, brute-force matching with
Lowe's ratio test and a mutual (cross) check, then the thesis's filter that drops matches whose
vertical difference exceeds a threshold (Fig 76; for a sideways survey) when one is given.
Coordinates are pixels from the top-left corner (x right, y down).

Each match keeps the sizes of its two keypoints (OpenCV's ``KeyPoint.size``, the diameter of the
feature's neighbourhood [px], proportional to its detection scale): a feature found at a coarse
scale is located less precisely, and :func:`keypoint_sigmas` turns the sizes into the image
sigmas of the tie point for the weighting of the relative orientation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tmmkit.errors import InputError


@dataclass
class Matches:
    """Matched keypoints of two images."""

    uv1: np.ndarray
    """Pixel coordinates (n, 2) in image 1 (x right, y down, from the top-left corner)."""
    uv2: np.ndarray
    size1: np.ndarray
    """Keypoint sizes (n,) [px] in image 1 (OpenCV's ``KeyPoint.size``)."""
    size2: np.ndarray

    def __len__(self) -> int:
        return len(self.uv1)


def match_images(img1: np.ndarray, img2: np.ndarray, *, detector: str = "sift",
                 ratio: float = 0.8, max_features: int = 4000,
                 max_dv_px: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Matched pixel coordinates (n, 2), (n, 2) of two grayscale images (:func:`match_keypoints`)."""
    m = match_keypoints(img1, img2, detector=detector, ratio=ratio, max_features=max_features,
                        max_dv_px=max_dv_px)
    return m.uv1, m.uv2


def match_keypoints(img1: np.ndarray, img2: np.ndarray, *, detector: str = "sift",
                    ratio: float = 0.8, max_features: int = 4000,
                    max_dv_px: float | None = None) -> Matches:
    """Matched keypoints of two grayscale images with their sizes (module docstring)."""
    import cv2

    if detector == "sift":
        det = cv2.SIFT_create(nfeatures=max_features)
        norm = cv2.NORM_L2
    elif detector == "orb":
        det = cv2.ORB_create(nfeatures=max_features)
        norm = cv2.NORM_HAMMING
    else:
        raise InputError(f"detector must be sift or orb, got {detector!r}")
    k1, d1 = det.detectAndCompute(img1, None)
    k2, d2 = det.detectAndCompute(img2, None)
    if d1 is None or d2 is None or len(k1) < 5 or len(k2) < 5:
        return _no_matches()
    bf = cv2.BFMatcher(norm)
    fwd = bf.knnMatch(d1, d2, k=2)
    bwd = {m.queryIdx: m.trainIdx for m in bf.match(d2, d1)}
    pairs = [(m.queryIdx, m.trainIdx) for m, *rest in fwd
             if rest and m.distance < ratio * rest[0].distance and bwd.get(m.trainIdx) == m.queryIdx]
    if not pairs:
        return _no_matches()
    i1, i2 = np.array(pairs).T
    m = Matches(np.array([k1[i].pt for i in i1]), np.array([k2[i].pt for i in i2]),
                np.array([k1[i].size for i in i1]), np.array([k2[i].size for i in i2]))
    if max_dv_px is not None:
        keep = np.abs(m.uv1[:, 1] - m.uv2[:, 1]) <= max_dv_px
        m = Matches(m.uv1[keep], m.uv2[keep], m.size1[keep], m.size2[keep])
    return m


def _no_matches() -> Matches:
    return Matches(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0))


SIGMA_FLOOR_PX = 0.10
"""Image sigma [px] of a keypoint of vanishing size (the quadrature floor of
:func:`keypoint_sigmas`)."""

SIGMA_PER_SIZE = 0.022
"""Growth of the image sigma with the keypoint size [px / px]. Both constants from the
coplanarity residuals of the inliers of 10 KITTI pairs (kitti-odometry-seq1, SIFT, 9608 tie
points): RMS 0.110 px at size 2 px, 0.147 px at 4-6 px, 0.178 px above 6 px."""


def keypoint_sigmas(size1: np.ndarray, size2: np.ndarray, *, floor_px: float = SIGMA_FLOOR_PX,
                    per_size: float = SIGMA_PER_SIZE) -> np.ndarray:
    """Image sigmas (n, 4) [px] of (xi1, eta1, xi2, eta2) from the keypoint sizes [px]:
    sigma = sqrt(floor_px^2 + (per_size size)^2), the same for both coordinates of a point; the
    ``sigmas`` of :func:`tmmkit.photo.relor.relative_orientation` and of the cleaning."""
    if floor_px < 0 or per_size < 0 or floor_px == per_size == 0:
        raise InputError("keypoint_sigmas: floor_px and per_size must be >= 0, not both 0")
    s1 = np.hypot(floor_px, per_size * np.asarray(size1, dtype=float))
    s2 = np.hypot(floor_px, per_size * np.asarray(size2, dtype=float))
    return np.column_stack([s1, s1, s2, s2])
