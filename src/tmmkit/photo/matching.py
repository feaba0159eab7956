"""From two images to tie points (thesis 4.4, step 4): features, matching, the eta filter.

OpenCV's SIFT (Lowe 2004) or ORB (Rublee et al. 2011) features, matching with Lowe's ratio test
and a mutual (cross) check, then the thesis's filter that drops matches whose vertical
difference exceeds a threshold (Fig 76; for a sideways survey) when one is given. Coordinates
are pixels from the top-left corner (x right, y down).

The two steps are separate (:func:`detect_features`, :func:`match_features`) so that a sequence
detects each frame once and matches it with several others (:mod:`tmmkit.imagery`). The
matcher is brute force (exact nearest neighbours) or FLANN (approximate: randomised k-d trees
for SIFT, LSH for ORB; Muja & Lowe 2009), about 4 times faster on 3000-4000 SIFT features of a
KITTI frame. The mutual check keeps a match i -> j only when j's nearest neighbour in the first
image is i.

Each match keeps the sizes of its two keypoints (OpenCV's ``KeyPoint.size``, the diameter of the
feature's neighbourhood [px], proportional to its detection scale): a feature found at a coarse
scale is located less precisely, and :func:`keypoint_sigmas` turns the sizes into the image
sigmas of the tie point for the weighting of the relative orientation.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tmmkit.errors import InputError

DETECTORS = ("sift", "orb")
MATCHERS = ("bf", "flann")
RATIO = 0.8
"""Lowe's ratio test: nearest over second-nearest descriptor distance below this."""
MAX_FEATURES = 4000
"""Features kept per image (the strongest)."""
FLANN_TREES = 4
"""Randomised k-d trees of the FLANN index (SIFT)."""
FLANN_CHECKS = 32
"""Leaves visited per FLANN query (SIFT): on KITTI frames the same matches as brute force to
within 1 % at a quarter of the time."""


@dataclass
class Features:
    """Keypoints of one image with their descriptors."""

    uv: np.ndarray
    """Pixel coordinates (n, 2) (x right, y down, from the top-left corner)."""
    size: np.ndarray
    """Keypoint sizes (n,) [px] (OpenCV's ``KeyPoint.size``)."""
    descriptors: np.ndarray
    """(n, 128) float32 (SIFT) or (n, 32) uint8 (ORB)."""
    detector: str
    _index: dict = field(default_factory=dict, repr=False, compare=False)

    def __len__(self) -> int:
        return len(self.uv)

    def matcher(self, kind: str):
        """A matcher trained on these descriptors (FLANN's index is built once per image and
        reused for every image matched with it)."""
        if kind not in self._index:
            m = _matcher(self.detector, kind)
            m.add([self.descriptors])
            m.train()
            self._index[kind] = m
        return self._index[kind]


@dataclass
class Matches:
    """Matched keypoints of two images."""

    uv1: np.ndarray
    """Pixel coordinates (n, 2) in image 1 (x right, y down, from the top-left corner)."""
    uv2: np.ndarray
    size1: np.ndarray
    """Keypoint sizes (n,) [px] in image 1 (OpenCV's ``KeyPoint.size``)."""
    size2: np.ndarray
    index1: np.ndarray | None = None
    """Index (n,) of each match's keypoint among the :class:`Features` of image 1."""
    index2: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.uv1)

    def subset(self, keep: np.ndarray) -> Matches:
        """The matches selected by a boolean mask or an index array."""
        pick = (lambda a: None if a is None else a[keep])  # noqa: E731
        return Matches(self.uv1[keep], self.uv2[keep], self.size1[keep], self.size2[keep],
                       pick(self.index1), pick(self.index2))


def detect_features(img: np.ndarray, *, detector: str = "sift", max_features: int = MAX_FEATURES,
                    mask: np.ndarray | None = None) -> Features:
    """Keypoints and descriptors of a grayscale image (uint8); ``mask``: uint8, 0 where no
    keypoint may lie (the excluded borders of :mod:`tmmkit.imagery.undistort`)."""
    import cv2

    if detector == "sift":
        det = cv2.SIFT_create(nfeatures=max_features)
    elif detector == "orb":
        det = cv2.ORB_create(nfeatures=max_features)
    else:
        raise InputError(f"detector must be one of {', '.join(DETECTORS)}, got {detector!r}")
    kps, desc = det.detectAndCompute(img, mask)
    if desc is None or not kps:
        width = 128 if detector == "sift" else 32
        return Features(np.zeros((0, 2)), np.zeros(0),
                        np.zeros((0, width), np.float32 if detector == "sift" else np.uint8),
                        detector)
    return Features(np.array([k.pt for k in kps], dtype=float),
                    np.array([k.size for k in kps], dtype=float), desc, detector)


def _matcher(detector: str, matcher: str):
    import cv2

    if matcher == "bf":
        return cv2.BFMatcher(cv2.NORM_L2 if detector == "sift" else cv2.NORM_HAMMING)
    if matcher != "flann":
        raise InputError(f"matcher must be one of {', '.join(MATCHERS)}, got {matcher!r}")
    if detector == "sift":
        index = {"algorithm": 1, "trees": FLANN_TREES}  # FLANN_INDEX_KDTREE
    else:
        index = {"algorithm": 6, "table_number": 6, "key_size": 12, "multi_probe_level": 1}
    return cv2.FlannBasedMatcher(index, {"checks": FLANN_CHECKS})


def match_features(f1: Features, f2: Features, *, ratio: float = RATIO, matcher: str = "bf",
                   max_dv_px: float | None = None) -> Matches:
    """Ratio test and mutual check between the features of two images (module docstring)."""
    if not 0 < ratio <= 1:
        raise InputError(f"ratio must be in (0, 1], got {ratio}")
    if f1.detector != f2.detector:
        raise InputError(f"cannot match {f1.detector} features with {f2.detector} features")
    if len(f1) < 5 or len(f2) < 5:
        return _no_matches()
    fwd = f2.matcher(matcher).knnMatch(f1.descriptors, k=2)
    back = f1.matcher(matcher).knnMatch(f2.descriptors, k=1)
    bwd = {b[0].queryIdx: b[0].trainIdx for b in back if b}
    pairs = [(a.queryIdx, a.trainIdx) for a, *rest in (p for p in fwd if p)
             if rest and a.distance < ratio * rest[0].distance and bwd.get(a.trainIdx) == a.queryIdx]
    if not pairs:
        return _no_matches()
    i1, i2 = np.array(pairs).T
    out = Matches(f1.uv[i1], f2.uv[i2], f1.size[i1], f2.size[i2], i1, i2)
    if max_dv_px is not None:
        out = out.subset(np.abs(out.uv1[:, 1] - out.uv2[:, 1]) <= max_dv_px)
    return out


def match_images(img1: np.ndarray, img2: np.ndarray, *, detector: str = "sift",
                 ratio: float = RATIO, max_features: int = MAX_FEATURES,
                 max_dv_px: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Matched pixel coordinates (n, 2), (n, 2) of two grayscale images (:func:`match_keypoints`)."""
    m = match_keypoints(img1, img2, detector=detector, ratio=ratio, max_features=max_features,
                        max_dv_px=max_dv_px)
    return m.uv1, m.uv2


def match_keypoints(img1: np.ndarray, img2: np.ndarray, *, detector: str = "sift",
                    ratio: float = RATIO, max_features: int = MAX_FEATURES,
                    max_dv_px: float | None = None, matcher: str = "bf") -> Matches:
    """Matched keypoints of two grayscale images with their sizes (module docstring)."""
    if detector not in DETECTORS:
        raise InputError(f"detector must be one of {', '.join(DETECTORS)}, got {detector!r}")
    f1 = detect_features(img1, detector=detector, max_features=max_features)
    f2 = detect_features(img2, detector=detector, max_features=max_features)
    return match_features(f1, f2, ratio=ratio, matcher=matcher, max_dv_px=max_dv_px)


def _no_matches() -> Matches:
    return Matches(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0),
                   np.zeros(0, dtype=int), np.zeros(0, dtype=int))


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
