"""pycolmap's two-view geometry as a peer of tmmkit's relative orientation (issue 11).

pycolmap (PyPI ``pycolmap``, COLMAP's bindings) is in the ``dev`` extra only: this module imports
without it, :data:`AVAILABLE` says whether it is there, and the functions raise ``ImportError``
when it is not. API of pycolmap 4.2 (checked on 4.2.1).

Conventions: COLMAP's cameras are OpenCV's (x right, y down, z forward); ``cam2_from_cam1``
maps camera-1 coordinates into camera 2, X2 = R X1 + t, which
:func:`tmmkit.photo.approx.opencv_to_photo` turns into tmmkit's (R2, b). COLMAP puts the centre
of the top-left pixel at (0.5, 0.5), OpenCV (and KITTI's calibration) at (0, 0): points from
OpenCV's detectors go with the calibration as it is (``colmap_pixels=False``), points from
COLMAP's own SIFT with the principal point shifted by +0.5 px (``colmap_pixels=True``).

Routes:

- :func:`two_view_geometry`: ``estimate_calibrated_two_view_geometry`` with
  ``compute_relative_pose`` (COLMAP's geometric verification of a matched pair: LO-RANSAC on
  the essential matrix, Sampson refinement, cheirality), RANSAC threshold ``max_error_px``
  (COLMAP's default 4 px when None);
- :func:`relative_pose`: ``estimate_relative_pose`` (LO-RANSAC with the tangent Sampson error)
  followed by ``refine_relative_pose`` on its inliers, as pycolmap's documentation advises;
- :func:`own_matches`: COLMAP's SIFT (default options, 8192 features) and its brute-force
  matcher (ratio 0.8, distance 0.7, cross check), the tie points of pycolmap's own route.
"""

from __future__ import annotations

import numpy as np

from tmmkit.photo.approx import opencv_to_photo

try:
    import pycolmap
except ImportError:  # pragma: no cover - the dev extra installs it
    pycolmap = None

AVAILABLE = pycolmap is not None
MISSING = "pycolmap is not installed (pip install -e '.[dev]'): its routes are skipped"
COLMAP_PIXEL_SHIFT = 0.5
"""COLMAP's pixel coordinate of the centre of the top-left pixel [px] (OpenCV's: 0)."""


def _need() -> None:
    if pycolmap is None:
        raise ImportError(MISSING)


def camera(f: float, cx: float, cy: float, width: int, height: int,
           colmap_pixels: bool = False):
    """A pinhole ``pycolmap.Camera`` (focal length f, principal point (cx, cy) [px] in OpenCV's
    pixel convention, shifted by :data:`COLMAP_PIXEL_SHIFT` when ``colmap_pixels``)."""
    _need()
    s = COLMAP_PIXEL_SHIFT if colmap_pixels else 0.0
    return pycolmap.Camera(model="PINHOLE", width=int(width), height=int(height),
                           params=[f, f, cx + s, cy + s])


def _photo(rigid) -> tuple[np.ndarray, np.ndarray]:
    """(R2, unit b) in tmmkit's convention from a ``cam2_from_cam1`` Rigid3d."""
    R2, b = opencv_to_photo(rigid.rotation.matrix(), np.asarray(rigid.translation))
    return R2, b / np.linalg.norm(b)


def two_view_geometry(uv1: np.ndarray, uv2: np.ndarray, cam, max_error_px: float | None = None,
                      seed: int = 0, matches: np.ndarray | None = None):
    """COLMAP's calibrated two-view geometry of matched pixels uv1[i] <-> uv2[i] (n, 2) [px].

    With ``matches`` (m, 2) indices into uv1 and uv2 (pycolmap's own route) instead of row
    pairs. Returns (R2, unit b, number of inliers), or None when COLMAP finds no calibrated
    geometry (its configuration is then planar, panoramic, degenerate, ...).
    """
    _need()
    opts = pycolmap.TwoViewGeometryOptions()
    opts.compute_relative_pose = True
    opts.ransac.random_seed = seed
    if max_error_px is not None:
        opts.ransac.max_error = max_error_px
    if matches is None:
        matches = np.repeat(np.arange(len(uv1), dtype=np.uint32)[:, None], 2, axis=1)
    g = pycolmap.estimate_calibrated_two_view_geometry(
        cam, np.asarray(uv1, float), cam, np.asarray(uv2, float),
        np.asarray(matches, np.uint32), opts)
    if g.config != pycolmap.TwoViewGeometryConfiguration.CALIBRATED or g.cam2_from_cam1 is None:
        return None
    return (*_photo(g.cam2_from_cam1), len(g.inlier_matches))


def relative_pose(uv1: np.ndarray, uv2: np.ndarray, cam, max_error_px: float = 1.0,
                  seed: int = 0):
    """``estimate_relative_pose`` (LO-RANSAC, threshold ``max_error_px`` [px]) and
    ``refine_relative_pose`` on its inliers; (R2, unit b, number of inliers) or None."""
    _need()
    opts = pycolmap.RANSACOptions()
    opts.max_error = max_error_px
    opts.random_seed = seed
    p1, p2 = np.asarray(uv1, float), np.asarray(uv2, float)
    r = pycolmap.estimate_relative_pose(cam, p1, cam, p2, opts)
    if r is None:
        return None
    refined = pycolmap.refine_relative_pose(r["cam2_from_cam1"], cam, p1, cam, p2,
                                            r["inlier_mask"])
    pose = r["cam2_from_cam1"] if refined is None else refined["cam2_from_cam1"]
    return (*_photo(pose), int(r["num_inliers"]))


def features(image: np.ndarray, num_threads: int = 1):
    """COLMAP's SIFT of a grey image (uint8): (keypoints, descriptors) as pycolmap objects."""
    _need()
    opts = pycolmap.FeatureExtractionOptions()
    opts.num_threads = num_threads
    return pycolmap.FeatureExtractor.create(opts).extract_from_uint8_array(
        np.ascontiguousarray(image, dtype=np.uint8))


def keypoint_xy(keypoints) -> np.ndarray:
    """(n, 2) pixel coordinates [px, COLMAP's convention] of pycolmap keypoints."""
    return np.array([[k.x, k.y] for k in keypoints], dtype=float).reshape(-1, 2)


def own_matches(feat1, feat2, num_threads: int = 1) -> np.ndarray:
    """COLMAP's brute-force SIFT matching (its defaults) of two :func:`features` results:
    (m, 2) indices into the keypoints."""
    _need()
    opts = pycolmap.FeatureMatchingOptions()
    opts.num_threads = num_threads
    return np.asarray(pycolmap.FeatureMatcher.create(opts).match(*feat1, *feat2))
