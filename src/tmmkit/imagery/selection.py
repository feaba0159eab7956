"""Frame selection for a target overlap (thesis 4.4, step 2, Fig 72).

Overlap of a pair (frames 1 and 2, measured in frame 1): the share of frame 1 that frame 2 also
sees, estimated by the homography footprint. A homography H (OpenCV RANSAC, 3 px) maps the
matched points of frame 2 onto frame 1; the corners of frame 2 mapped by H form a quadrilateral
in frame 1, and

    overlap = area(H(frame 2) intersected with frame 1) / area(frame 1).

For a planar scene (a facade) it is exact; for a 3D scene it is the overlap on the dominant
plane of the matches. When the homography is not usable (fewer than ``MIN_MATCHES`` inliers, a
footprint that folds over or crosses the horizon of frame 2), the overlap is the area of the
convex hull of the matched points in frame 1 over the frame's area (``method`` = "points"), a
lower bound where parts of the frames have no texture.

Selection (one pass over the frames, at most one pending candidate):

- a frame is a repeated frame of a stop and dropped when the GNSS track moved less than
  ``stop_m`` [m] since the last kept frame or the pending candidate, or, from the images, when the median displacement
  of its matched keypoints against the last kept frame is below ``stop_px`` [px], or differs by
  less than ``stop_px`` from the pending candidate's (the frame has not moved since the
  pending one: the same reference, no further matching);
- otherwise the farthest frame whose overlap with the last kept frame is still at least the
  target is kept: a candidate reaching the target becomes pending, and when the next frame
  falls below it the pending one is kept and the next frame compared with it. When even the
  first moving frame after the last kept one is below the target, it is kept (step 1). The step
  therefore adapts by itself: longer on a straight at low speed, shorter in a curve where the
  view turns away.

The overlap achieved is reported for every kept pair.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from tmmkit.errors import InputError
from tmmkit.photo.matching import Matches

OVERLAP = 0.8
"""Default target overlap of consecutive kept frames."""
STOP_PX = 1.0
"""Median keypoint displacement [px] below which a frame repeats the last kept one (a stop)."""
STOP_M = 0.2
"""GNSS distance [m] from the last kept frame below which a frame is a stop's repetition."""
MIN_MATCHES = 20
"""Matches needed to estimate a pair's overlap by its homography."""
HOMOGRAPHY_PX = 3.0
"""RANSAC threshold [px] of the overlap's homography."""


@dataclass
class Link:
    """Two frames compared: their matches, overlap and motion."""

    matches: Matches
    overlap: float
    method: str
    """"homography" or "points" (module docstring)."""
    displacement_px: float
    """Median |uv2 - uv1| of the matches [px] (inf without matches)."""
    distance_m: float = float("nan")
    """GNSS distance between the two frames [m] (NaN without positions)."""


def pair_overlap(m: Matches, size: tuple[int, int]) -> tuple[float, str]:
    """(overlap, method) of a pair from its matches (module docstring); size = (w, h) [px]."""
    import cv2

    w, h = size
    area = float(w * h)
    if len(m) < 4:
        return 0.0, "points"
    if len(m) >= MIN_MATCHES:
        H, inl = cv2.findHomography(m.uv2, m.uv1, cv2.RANSAC, HOMOGRAPHY_PX, maxIters=500,
                                    confidence=0.99)
        if H is not None and int(inl.sum()) >= MIN_MATCHES:
            corners = np.array([[0, 0, 1], [w, 0, 1], [w, h, 1], [0, h, 1]], dtype=float)
            q = corners @ H.T
            if np.all(q[:, 2] > 1e-9 * np.abs(q[:, :2]).max(axis=1)):
                poly = (q[:, :2] / q[:, 2:]).astype(np.float32)
                if cv2.isContourConvex(poly.reshape(-1, 1, 2)):
                    frame = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float32)
                    inter, _ = cv2.intersectConvexConvex(poly, frame)
                    return float(min(max(inter / area, 0.0), 1.0)), "homography"
    hull = cv2.convexHull(m.uv1.astype(np.float32))
    return float(min(cv2.contourArea(hull) / area, 1.0)), "points"


def displacement_px(m: Matches) -> float:
    """Median displacement [px] of the matched keypoints (inf without matches)."""
    if len(m) == 0:
        return float("inf")
    return float(np.median(np.hypot(*(m.uv2 - m.uv1).T)))


@dataclass
class Selection:
    """Outcome of :func:`select_frames`."""

    kept: list
    """The kept candidates, in order."""
    links: list[Link]
    """links[k]: kept[k] -> kept[k + 1]."""
    status: dict[str, str]
    """Every frame's fate by name: "kept", "stop (track)", "stop (images)" or "skipped"
    (a later frame still reached the target overlap)."""


def select_frames(candidates: Iterable, compare: Callable[[object, object], Link], *,
                  overlap: float = OVERLAP, stop_px: float = STOP_PX, stop_m: float = STOP_M,
                  position: Callable[[object], np.ndarray] | None = None,
                  name: Callable[[object], str] = lambda c: c.name) -> Selection:
    """Select frames of ``candidates`` for the target ``overlap`` (module docstring).

    ``compare(a, b)`` gives the :class:`Link` of two candidates (matching their features);
    ``position(c)`` a candidate's GNSS position (3,) [m] or NaNs (None: no track).
    """
    if not 0 < overlap <= 1:
        raise InputError(f"overlap must be in (0, 1], got {overlap}")
    if not (stop_px >= 0 and stop_m >= 0):
        raise InputError("the stop thresholds must be >= 0")
    kept: list = []
    links: list[Link] = []
    status: dict[str, str] = {}
    pending = None

    def stop_by_track(a, b) -> tuple[bool, float]:
        if position is None:
            return False, float("nan")
        d = float(np.linalg.norm(position(b) - position(a)))
        return bool(np.isfinite(d) and d < stop_m), d

    def keep(c, link: Link | None) -> None:
        kept.append(c)
        status[name(c)] = "kept"
        if link is not None:
            links.append(link)

    for c in candidates:
        if not kept:
            keep(c, None)
            continue
        for _ in range(2):  # against the last kept frame, again after keeping a pending one
            stop, dist = stop_by_track(kept[-1], c)
            if stop or (pending is not None and stop_by_track(pending[0], c)[0]):
                status[name(c)] = "stop (track)"
                break
            link = compare(kept[-1], c)
            link.distance_m = dist
            if link.displacement_px < stop_px or (
                    pending is not None
                    and abs(link.displacement_px - pending[1].displacement_px) < stop_px):
                status[name(c)] = "stop (images)"
                break
            if link.overlap >= overlap:
                if pending is not None:
                    status[name(pending[0])] = "skipped"
                pending = (c, link)
                status[name(c)] = "pending"
                break
            if pending is None:
                keep(c, link)
                break
            keep(*pending)
            pending = None
    if pending is not None:
        keep(*pending)
    return Selection(kept, links, status)
