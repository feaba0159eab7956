"""From two images to tie points (thesis 4.4, step 4): features, matching, the eta filter.

OpenCV's SIFT (Lowe 2004) or ORB (Rublee et al. 2011) features, brute-force matching with
Lowe's ratio test and a mutual (cross) check, then the thesis's filter that drops matches whose
vertical difference exceeds a threshold (Fig 76; for a sideways survey) when one is given.
Coordinates are pixels from the top-left corner (x right, y down).
"""

from __future__ import annotations

import numpy as np

from tmmkit.errors import InputError


def match_images(img1: np.ndarray, img2: np.ndarray, *, detector: str = "sift",
                 ratio: float = 0.8, max_features: int = 4000,
                 max_dv_px: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Matched pixel coordinates (n, 2), (n, 2) of two grayscale images."""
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
        return np.zeros((0, 2)), np.zeros((0, 2))
    bf = cv2.BFMatcher(norm)
    fwd = bf.knnMatch(d1, d2, k=2)
    bwd = {m.queryIdx: m.trainIdx for m in bf.match(d2, d1)}
    pairs = [(m.queryIdx, m.trainIdx) for m, *rest in fwd
             if rest and m.distance < ratio * rest[0].distance and bwd.get(m.trainIdx) == m.queryIdx]
    if not pairs:
        return np.zeros((0, 2)), np.zeros((0, 2))
    i1, i2 = np.array(pairs).T
    uv1 = np.array([k1[i].pt for i in i1])
    uv2 = np.array([k2[i].pt for i in i2])
    if max_dv_px is not None:
        keep = np.abs(uv1[:, 1] - uv2[:, 1]) <= max_dv_px
        uv1, uv2 = uv1[keep], uv2[keep]
    return uv1, uv2
