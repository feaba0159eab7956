"""Approximate values for relative orientation.

All candidates are (R, b) in the common convention (R rotates frame-2 image vectors into frame 1,
b the base in frame 1; image frames x right, y up, z towards the viewer).

- :func:`zero_rotation_start`: R = I and the base that best satisfies the coplanarity condition
  then, b . (v2 x v1) = 0, i.e. the smallest right singular vector of the stacked v2 x v1;
- :func:`essential_candidates`: OpenCV's 5-point essential matrix (Nister 2004) with RANSAC and
  all four decompositions (R_a, R_b, +-t). With OpenCV's x2 = R x1 + t (camera x right, y down,
  z forward) and S = diag(1, -1, -1): R2 = S R' S and b = -S R' t (spec 30, relative orientation).
"""

from __future__ import annotations

import numpy as np

S = np.diag([1.0, -1.0, -1.0])


def zero_rotation_start(v1: np.ndarray, v2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(I, unit b) from image vectors (n, 3) of both frames."""
    M = np.cross(v2, v1)
    M /= np.linalg.norm(M, axis=1, keepdims=True) + 1e-300
    _, _, Vt = np.linalg.svd(M, full_matrices=False)
    return np.eye(3), Vt[-1]


def opencv_to_photo(R_cv: np.ndarray, t_cv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Convert OpenCV's x2 = R x1 + t into (R2, b) of the common convention."""
    t = np.asarray(t_cv, dtype=float).reshape(3)
    return S @ R_cv.T @ S, -S @ R_cv.T @ t


def photo_to_opencv(R2: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`opencv_to_photo`: R = S R2' S, t = -R S b."""
    R = S @ R2.T @ S
    return R, -R @ S @ np.asarray(b, dtype=float)


def essential_candidates(
    xe1: np.ndarray, xe2: np.ndarray, c: float, threshold_px: float = 1.0, seed: int = 0,
    return_mask: bool = False, prob: float = 0.999,
):
    """The four (R, b) of the essential matrix found by OpenCV's 5-point RANSAC (unit b).

    xe1, xe2: image coordinates (xi, eta) [px, y up, from the principal point]; c [px].
    Returns [] when OpenCV finds no essential matrix; with ``return_mask`` also OpenCV's inlier
    mask (n,).
    """
    import cv2

    cv2.setRNGSeed(seed)
    n1 = np.column_stack([xe1[:, 0], -xe1[:, 1]]) / c  # OpenCV normalised (y down)
    n2 = np.column_stack([xe2[:, 0], -xe2[:, 1]]) / c
    try:
        E, mask = cv2.findEssentialMat(n1, n2, np.eye(3), method=cv2.RANSAC, prob=prob,
                                       threshold=threshold_px / c)
    except cv2.error:  # degenerate input (e.g. no motion): OpenCV's solver asserts
        E = None
    if E is None or E.shape[0] < 3:
        return ([], np.zeros(len(xe1), dtype=bool)) if return_mask else []
    out = []
    for k in range(E.shape[0] // 3):
        Ra, Rb, t = cv2.decomposeEssentialMat(E[3 * k: 3 * k + 3])
        for R in (Ra, Rb):
            R2, b = opencv_to_photo(R, t)
            out.append((R2, b / np.linalg.norm(b)))
    return (out, mask.ravel().astype(bool)) if return_mask else out


def plane_homography(
    xe1: np.ndarray, xe2: np.ndarray, threshold_px: float = 2.0, max_iters: int = 200,
    confidence: float = 0.99,
) -> tuple[np.ndarray | None, np.ndarray]:
    """The homography x2 ~ H x1 of the dominant plane (OpenCV's RANSAC) and its inlier mask.

    xe1, xe2: image coordinates (xi, eta) [px, y up, from the principal point]; H is in
    OpenCV's pixels (y down, from the principal point), ``threshold_px`` [px]. (None, all False)
    when OpenCV finds none. OpenCV's random generator is used as it stands (the caller seeds it).
    """
    import cv2

    p1 = np.column_stack([xe1[:, 0], -xe1[:, 1]])
    p2 = np.column_stack([xe2[:, 0], -xe2[:, 1]])
    try:
        H, m = cv2.findHomography(p1, p2, cv2.RANSAC, threshold_px, maxIters=max_iters,
                                  confidence=confidence)
    except cv2.error:  # degenerate input: OpenCV's solver asserts
        H = None
    if H is None:
        return None, np.zeros(len(xe1), dtype=bool)
    return H, m.ravel().astype(bool)


def homography_candidates(H: np.ndarray, c: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The (R, unit b) of the decompositions of a plane's homography H (:func:`plane_homography`).

    Malis & Vargas 2007 (OpenCV's ``decomposeHomographyMat`` with K = diag(c, c, 1), c [px]): up
    to four (R, t, n), two of them with the points in front of the cameras; each rotation once
    (its +-t differ only in the sign of the base, which the caller chooses by cheirality).
    """
    import cv2

    _, Rs, ts, _ = cv2.decomposeHomographyMat(H, np.diag([c, c, 1.0]))
    out: list[tuple[np.ndarray, np.ndarray]] = []
    for R, t in zip(Rs, ts, strict=True):
        R2, b = opencv_to_photo(R, t)
        nb = np.linalg.norm(b)
        if nb > 0 and not any(np.allclose(R2, Q, atol=1e-9) for Q, _ in out):
            out.append((R2, b / nb))
    return out


def eight_point(v1: np.ndarray, v2: np.ndarray) -> tuple[list[tuple[np.ndarray, np.ndarray]], float]:
    """Linear essential matrix (Longuet-Higgins 1981) of v1' [b]x R v2 = 0 and its decompositions.

    v1, v2: image vectors (n, 3). Returns the four (R, unit b) candidates and the ratio of the
    two smallest singular values of the linear system (large = well determined; close to 1 on a
    critical surface such as a plane, where the linear solution is ambiguous).
    """
    u1 = v1 / np.linalg.norm(v1, axis=1, keepdims=True)
    u2 = v2 / np.linalg.norm(v2, axis=1, keepdims=True)
    D = (u1[:, :, None] * u2[:, None, :]).reshape(-1, 9)
    _, s, Vt = np.linalg.svd(D, full_matrices=False)
    ratio = float(s[-2] / max(s[-1], 1e-300))
    U, _, Wt = np.linalg.svd(Vt[-1].reshape(3, 3))
    if _det3(U) < 0:
        U = -U
    if _det3(Wt) < 0:
        Wt = -Wt
    W = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    b = U[:, 2]
    cands = [(U @ W @ Wt, b), (U @ W.T @ Wt, b)]
    return cands, ratio


def _det3(M: np.ndarray) -> float:
    """Determinant of a 3 x 3 matrix (plain floats: the sign of an orthogonal factor)."""
    (a, b, c), (d, e, f), (g, h, i) = M.tolist()
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
