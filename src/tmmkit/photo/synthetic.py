"""Synthetic image pairs with known relative orientation (for tests, Monte Carlo and benchmarks).

Frame 1 is the model frame (x right, y up, z towards the viewer); camera 2 sits at b with the
rotation R (common convention of :mod:`tmmkit.photo.relor`). Scenes:

- ``random``: points at random depths (0.5 - 2 x the reference distance) over the whole image;
- ``relief``: a facade (plane) with relief of +-15 % of its distance (balconies, recesses:
  :data:`RELIEF_FRACTION`), or of ``relief_m`` in all (each point off the plane along its ray
  by up to +-relief_m / 2, e.g. 0.4 m: windows and sills);
- ``planar``: a single plane (a flat facade), the critical case of the essential matrix.

With the sideways base the facade faces the camera; with the forward base it is a side wall of
a street (to the left, at a third of the reference distance), as in KITTI.

Bases: ``sideways`` (the thesis's facade survey: base along x, camera looking at the facade) or
``forward`` (KITTI: base along the optical axis, -z).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tmmkit.errors import InputError
from tmmkit.frames.rotations import matrix_from_opk

RELIEF_FRACTION = 0.15
"""Relief of the ``relief`` scene without ``relief_m``: depths off the plane by up to +-15 %."""


@dataclass
class SyntheticPair:
    xe1: np.ndarray
    """Noisy image coordinates (n, 2) [px, y up, from the principal point] in frame 1."""
    xe2: np.ndarray
    xe1_true: np.ndarray
    xe2_true: np.ndarray
    X: np.ndarray
    """Object points (n, 3) in frame 1 [m]."""
    R: np.ndarray
    b: np.ndarray
    """True base [m] in frame 1."""
    opk_deg: tuple[float, float, float]
    c: float
    width: int
    height: int
    noise_px: float


def synthetic_pair(
    n: int,
    *,
    scene: str = "random",
    base: str = "sideways",
    noise_px: float = 0.15,
    c: float = 1400.0,
    width: int = 1920,
    height: int = 1080,
    distance: float = 15.0,
    base_length: float = 1.5,
    rot_deg: tuple[float, float, float] | None = None,
    relief_m: float | None = None,
    seed: int = 0,
) -> SyntheticPair:
    """A pair of frames with n tie points visible in both (see the module docstring).

    ``relief_m`` [m]: the ``relief`` scene's depth range off the plane (default +-15 % of the
    depth, :data:`RELIEF_FRACTION`).
    """
    if scene not in ("random", "relief", "planar") or base not in ("sideways", "forward"):
        raise InputError("scene must be random, relief or planar; base sideways or forward")
    rng = np.random.default_rng(seed)
    if rot_deg is None:
        rot_deg = tuple(rng.uniform(-3.0, 3.0, 3))
    R = matrix_from_opk(*np.radians(rot_deg))
    if base == "sideways":
        b = np.array([1.0, rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05)]) * base_length
    else:
        b = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), -1.0]) * base_length
    tilt = np.radians(rng.uniform(-10, 10, 2))
    if base == "sideways":  # the facade faces the camera
        normal, offset = np.array([np.sin(tilt[0]), np.sin(tilt[1]), 1.0]), distance
    else:  # a street: the facade is a side wall to the left, along the optical axis
        normal, offset = np.array([1.0, np.sin(tilt[1]), np.sin(tilt[0])]), distance / 3.0
    out_X = []
    total = 0
    for _ in range(200):
        m = 4 * n
        u = rng.uniform(0.03 * width, 0.97 * width, m) - width / 2
        w = height / 2 - rng.uniform(0.03 * height, 0.97 * height, m)
        d = np.column_stack([u, w, np.full(m, -c)]) / c
        if scene == "random":
            depth = distance * rng.uniform(0.5, 2.0, m)
        else:
            # plane normal . X = -distance (X = depth * d): depth = -distance / (normal . d)
            with np.errstate(divide="ignore"):
                depth = -offset / (d @ normal)
            if scene == "relief" and relief_m is None:
                depth = depth * (1.0 + rng.uniform(-RELIEF_FRACTION, RELIEF_FRACTION, m))
            elif scene == "relief":
                depth = depth + rng.uniform(-0.5, 0.5, m) * relief_m
            depth = np.where(depth < 4 * distance, depth, -1.0)
        X = d * depth[:, None]
        v2 = (X - b) @ R  # R' (X - b)
        ok = (depth > 0) & (v2[:, 2] < -0.1)
        xe2 = -c * v2[:, :2] / v2[:, 2:3]
        ok &= (np.abs(xe2[:, 0]) < 0.48 * width) & (np.abs(xe2[:, 1]) < 0.48 * height)
        out_X.append(X[ok])
        total += int(ok.sum())
        if total >= n:
            break
    X = np.vstack(out_X)[:n]
    if len(X) < n:
        raise InputError("synthetic_pair: the frames do not overlap enough")
    x1 = -c * X[:, :2] / X[:, 2:3]
    v2 = (X - b) @ R
    x2 = -c * v2[:, :2] / v2[:, 2:3]
    e = rng.normal(0.0, noise_px, (n, 4))
    return SyntheticPair(x1 + e[:, :2], x2 + e[:, 2:], x1, x2, X, R, b, tuple(rot_deg), c,
                         width, height, noise_px)


def add_wrong_matches(pair: SyntheticPair, fraction: float, seed: int = 0,
                      min_error_px: float = 8.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Replace a fraction of the tie points of frame 2 by wrong matches.

    Half are random points of the frame, half are near misses (another feature 8-60 px away, as
    repeated windows give); returns (xe1, xe2, is_outlier).
    """
    rng = np.random.default_rng(seed)
    n = len(pair.xe1)
    k = round(fraction * n)
    idx = rng.choice(n, k, replace=False)
    xe2 = pair.xe2.copy()
    far = idx[: k // 2]
    near = idx[k // 2:]
    xe2[far] = np.column_stack([rng.uniform(-0.48, 0.48, len(far)) * pair.width,
                                rng.uniform(-0.48, 0.48, len(far)) * pair.height])
    ang = rng.uniform(0, 2 * np.pi, len(near))
    rad = rng.uniform(min_error_px, 60.0, len(near))
    xe2[near] += np.column_stack([np.cos(ang), np.sin(ang)]) * rad[:, None]
    out = np.zeros(n, dtype=bool)
    out[idx] = True
    return pair.xe1.copy(), xe2, out


KEYPOINT_SIZES_PX = (2.0, 40.0)
"""Range of the simulated keypoint sizes [px] (log-uniform; SIFT's sizes on real frames)."""


def with_keypoint_noise(pair: SyntheticPair, seed: int = 0,
                        sizes_px: tuple[float, float] = KEYPOINT_SIZES_PX
                        ) -> tuple[SyntheticPair, np.ndarray]:
    """The pair with new image noise that follows simulated keypoint sizes.

    Each tie point gets a keypoint size, log-uniform in ``sizes_px`` [px], in frame 2 within
    +-10 % of frame 1's (a feature keeps its scale between close frames), and Gaussian noise of
    the image sigmas :func:`tmmkit.photo.matching.keypoint_sigmas` of those sizes. Returns
    (pair with xe1, xe2 replaced and ``noise_px`` the median sigma, sigmas (n, 4) [px]).
    """
    from dataclasses import replace

    from tmmkit.photo.matching import keypoint_sigmas

    rng = np.random.default_rng(seed)
    n = len(pair.xe1)
    size1 = np.exp(rng.uniform(*np.log(sizes_px), n))
    size2 = size1 * rng.uniform(0.9, 1.1, n)
    sig = keypoint_sigmas(size1, size2)
    e = sig * rng.normal(size=(n, 4))
    return replace(pair, xe1=pair.xe1_true + e[:, :2], xe2=pair.xe2_true + e[:, 2:],
                   noise_px=float(np.median(sig))), sig
