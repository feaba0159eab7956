"""The image pipeline of a sequence (thesis 4.4): frames -> undistortion -> selection for an
overlap -> tie points of consecutive kept frames -> relative orientation of every pair through
the cleaning -> chained camera poses (photogrammetric odometry) -> the triplet check.

Frames and poses follow tmmkit's photogrammetric convention (:mod:`tmmkit.photo.relor`): image
frames x right, y up, z towards the viewer; the relative orientation (R, b) of a pair (i, j)
rotates image vectors of frame j into the frame of image i and b is the base (the centre of
camera j) in that frame.

Chaining. Camera k's attitude M_k (image-k vectors into the model frame, the image frame of the
first kept camera) and centre C_k:

    M_j = M_i R_ij,    C_j = C_i + s_ij M_i b_ij / |b_ij|,

with the base length s_ij from the GNSS track (the distance of the two frames' interpolated
positions [m]) when both have one; else transferred from the previous pair through their common
tie points (the keypoints of the shared frame that are inliers of both pairs): a point's
distance from the shared camera is the same in both models, so
s_B = |b_B| f_A median(|R_A' (X_A - b_A)| / |X_B|), f_A = s_A / |b_A|, X the model points of
the forward intersection (with fewer than ``MIN_COMMON`` common points the previous pair's
factor f_A is kept); the first pair without GNSS has s = 1 (model units). A pair that
cannot be oriented ends a segment of the chain: the next frame starts a new one at the origin.

Triplet check (reference-free): for kept frames i, i+1, i+2 the pair (i, i+2) is matched and
oriented too, and the rotation loop closure angle(R_{i,i+1} R_{i+1,i+2} R_{i,i+2}') [deg] should
be 0 up to the noise of the three orientations.

Timing (wall seconds): reading (decoding and undistortion), matching (detection, matching, the
overlap's homography), estimation (cleaning and adjustment).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tmmkit.errors import InputError, NumericalError
from tmmkit.frames.rotations import rotation_angle
from tmmkit.imagery.frames import Frame, FrameSource, positions_at, uncovered_warning
from tmmkit.imagery.selection import (
    OVERLAP,
    STOP_M,
    STOP_PX,
    Link,
    displacement_px,
    pair_overlap,
    select_frames,
)
from tmmkit.imagery.undistort import MARGIN_PX, Undistorter, make_undistorter
from tmmkit.io.trajectory import Trajectory
from tmmkit.photo.camera import Camera
from tmmkit.photo.cleaning import Cleaning, clean_tiepoints
from tmmkit.photo.matching import (
    MAX_FEATURES,
    RATIO,
    Features,
    Matches,
    detect_features,
    keypoint_sigmas,
    match_features,
)

DETECTOR = "sift"
MATCHER = "flann"
CLEAN = "lms+ransac"
"""Default cleaning: as accurate as lms+fs on the KITTI pairs (median rotation error 0.0256 vs
0.0255 deg, benchmarks/results/kitti_pairs.json) at about half the time."""
MIN_TIEPOINTS = 15
"""Tie points a pair needs to be oriented."""
MIN_COMMON = 8
"""Common tie points of two pairs needed to transfer the scale."""


@dataclass(eq=False)
class Candidate:
    """A frame of the sequence, undistorted, with its features computed on first use."""

    frame: Frame
    image: np.ndarray | None
    """The undistorted image (dropped once the features are known unless images are kept)."""
    position: np.ndarray
    """GNSS position (3,) [m] in the track's frame, NaN without one."""
    _detect: Callable[[np.ndarray], Features] = field(repr=False)
    _features: Features | None = field(default=None, repr=False)
    keep_image: bool = False

    @property
    def name(self) -> str:
        return self.frame.name

    @property
    def features(self) -> Features:
        if self._features is None:
            self._features = self._detect(self.image)
            if not self.keep_image:
                self.image = None
        return self._features


@dataclass
class PairResult:
    """One oriented pair (consecutive kept frames, or i -> i+2 of a triplet)."""

    frame1: str
    frame2: str
    matches: Matches
    xe1: np.ndarray
    """Image coordinates (n, 2) [px, y up, from the principal point] in frame 1."""
    xe2: np.ndarray
    sigmas: np.ndarray
    """(n, 4) image sigmas [px] (keypoint sizes)."""
    cleaning: Cleaning | None
    note: str = ""
    link: Link | None = None

    @property
    def ok(self) -> bool:
        return self.cleaning is not None


@dataclass
class Pose:
    """A chained camera pose in the model frame (module docstring)."""

    frame: str
    time: float
    segment: int
    M: np.ndarray
    C: np.ndarray
    scale: float = float("nan")
    """Length [m or model units] of the base leading to this camera (NaN for a segment's
    first)."""
    scale_source: str = ""
    """"gnss", "images" (transferred), "unit" or "" (a segment's first camera)."""


@dataclass
class Triplet:
    frames: tuple[str, str, str]
    pair13: PairResult
    loop_closure_deg: float


@dataclass
class SequenceResult:
    """Everything :func:`run_sequence` found (written by :mod:`tmmkit.imagery.output`)."""

    ideal: Camera
    """The distortion-free camera of the undistorted frames (and of the tie point files)."""
    kept: list[Candidate]
    pairs: list[PairResult]
    poses: list[Pose]
    triplets: list[Triplet]
    status: dict[str, str]
    """Every frame's fate by name (:class:`tmmkit.imagery.selection.Selection`)."""
    frames: list[tuple[str, float, np.ndarray]]
    """(name, time [s], position (3,)) of every frame read."""
    timing: dict[str, float]
    settings: dict
    warnings: list[str] = field(default_factory=list)


def _orient(a: Candidate, b: Candidate, m: Matches, ideal: Camera, clean: str, seed: int,
            link: Link | None = None) -> PairResult:
    xe1 = ideal.pixel_to_image(m.uv1, undistort=False) if len(m) else np.zeros((0, 2))
    xe2 = ideal.pixel_to_image(m.uv2, undistort=False) if len(m) else np.zeros((0, 2))
    sig = keypoint_sigmas(m.size1, m.size2)
    res = PairResult(a.name, b.name, m, xe1, xe2, sig, None, link=link)
    if len(m) < MIN_TIEPOINTS:
        res.note = f"only {len(m)} tie points (at least {MIN_TIEPOINTS} needed)"
        return res
    try:
        res.cleaning = clean_tiepoints(xe1, xe2, ideal.focal_px, sigmas=sig, method=clean,
                                       seed=seed)
    except (NumericalError, InputError) as e:
        res.note = f"not oriented: {e}"
    return res


def loop_closure_deg(R12: np.ndarray, R23: np.ndarray, R13: np.ndarray) -> float:
    """Angle [deg] of R12 R23 R13' (0 for consistent relative orientations)."""
    return math.degrees(rotation_angle(R12 @ R23 @ R13.T))


def transfer_scale(A: PairResult, B: PairResult, f_A: float) -> float | None:
    """Metric factor f_B of pair B = (j, k) from pair A = (i, j) through their common inlier
    tie points (module docstring); None with fewer than ``MIN_COMMON``."""
    ca, cb = A.cleaning, B.cleaning
    if ca is None or cb is None or A.matches.index2 is None or B.matches.index1 is None:
        return None
    ia = np.flatnonzero(ca.inliers & _in_front_all(ca))
    ib = np.flatnonzero(cb.inliers & _in_front_all(cb))
    _, pa, pb = np.intersect1d(A.matches.index2[ia], B.matches.index1[ib], return_indices=True)
    if len(pa) < MIN_COMMON:
        return None
    roa = ca.orientation
    XA = _model_points(ca)[ia[pa]]
    XB = _model_points(cb)[ib[pb]]
    dA = np.linalg.norm((XA - roa.b) @ roa.R, axis=1)  # R' (X - b), row-wise
    dB = np.linalg.norm(XB, axis=1)
    ok = (dB > 0) & np.isfinite(dA) & np.isfinite(dB)
    if ok.sum() < MIN_COMMON:
        return None
    return float(f_A * np.median(dA[ok] / dB[ok]))


def _in_front_all(c: Cleaning) -> np.ndarray:
    """In-front flags of all tie points of a cleaning (the final adjustment has the inliers)."""
    out = np.zeros(len(c.inliers), dtype=bool)
    out[np.flatnonzero(c.inliers)] = c.orientation.in_front
    return out


def _model_points(c: Cleaning) -> np.ndarray:
    """Model points (n, 3) of all tie points (NaN for outliers) from the final adjustment."""
    X = np.full((len(c.inliers), 3), np.nan)
    X[np.flatnonzero(c.inliers)] = c.orientation.model_points
    return X


def chain(kept: list[Candidate], pairs: list[PairResult]) -> list[Pose]:
    """Chained poses of the kept frames (module docstring)."""
    poses = [Pose(kept[0].name, kept[0].frame.time, 0, np.eye(3), np.zeros(3))]
    seg, f_prev, prev = 0, None, None
    for k, p in enumerate(pairs):
        a, b = kept[k], kept[k + 1]
        if not p.ok:
            seg += 1
            poses.append(Pose(b.name, b.frame.time, seg, np.eye(3), np.zeros(3)))
            f_prev, prev = None, None
            continue
        ro = p.cleaning.orientation
        nb = float(np.linalg.norm(ro.b))
        d = float(np.linalg.norm(b.position - a.position))
        if np.isfinite(d):
            s, src = d, "gnss"
        elif prev is None:  # a segment's first pair without GNSS: the model unit
            s, src = 1.0, "unit"
        else:
            f = transfer_scale(prev, p, f_prev)
            s, src = (f * nb, "images") if f is not None else (f_prev * nb, "previous pair")
        pa = poses[-1]
        poses.append(Pose(b.name, b.frame.time, seg, pa.M @ ro.R, pa.C + s * (pa.M @ ro.b) / nb,
                          s, src))
        f_prev, prev = s / nb, p
    return poses


def run_sequence(
    source: str | Path,
    camera: Camera,
    *,
    camera_file: str = "camera",
    track: Trajectory | None = None,
    track_file: str = "track",
    time_offset_s: float = 0.0,
    overlap: float = OVERLAP,
    interval: float | None = None,
    times: str | Path | None = None,
    fps: float | None = None,
    detector: str = DETECTOR,
    matcher: str = MATCHER,
    ratio: float = RATIO,
    max_features: int = MAX_FEATURES,
    max_dv_px: float | None = None,
    clean: str = CLEAN,
    margin_px: int = MARGIN_PX,
    mask_image: str | Path | None = None,
    stop_px: float = STOP_PX,
    stop_m: float = STOP_M,
    triplets: bool = True,
    keep_images: bool = False,
    seed: int = 0,
    progress: Callable[[str, int, int | None], None] | None = None,
) -> SequenceResult:
    """Run the pipeline on a video file or an image folder (module docstring).

    Parameters
    ----------
    source : video file or folder of images (:class:`tmmkit.imagery.frames.FrameSource`).
    camera : the camera of the frames (size must match); ``camera_file`` names it in errors.
    track : GNSS positions; ``time_offset_s`` [s] is the track's time at frame time 0.
    overlap : target overlap of consecutive kept frames in (0, 1] (1: every moving frame).
    interval, times, fps : sampling interval [s] and time stamps (``FrameSource``).
    detector, matcher, ratio, max_features, max_dv_px : features and matching
        (:mod:`tmmkit.photo.matching`; ``max_dv_px`` the eta-difference filter of Fig 76).
    clean : cleaning method of :func:`tmmkit.photo.cleaning.clean_tiepoints`.
    margin_px, mask_image : exclusion mask (:mod:`tmmkit.imagery.undistort`).
    stop_px, stop_m : stop thresholds (:mod:`tmmkit.imagery.selection`).
    keep_images : keep the undistorted kept frames (for the match images).
    progress : called with (stage, done, total or None) as the work advances.
    """
    src = FrameSource(source, interval=interval, times=times, fps=fps)
    und: Undistorter = make_undistorter(camera, margin_px=margin_px, mask_image=mask_image)
    timing = {"reading": 0.0, "matching": 0.0, "estimation": 0.0}
    report = progress or (lambda stage, done, total: None)
    total = src.expected_count()
    seen: list[tuple[str, float, np.ndarray]] = []
    positions_known = track is not None

    def detect(img: np.ndarray) -> Features:
        t0 = time.perf_counter()
        f = detect_features(img, detector=detector, max_features=max_features, mask=und.mask)
        timing["matching"] += time.perf_counter() - t0
        return f

    def candidates():
        it = iter(src)
        while True:
            t0 = time.perf_counter()
            try:
                fr = next(it)
            except StopIteration:
                return
            if fr.image.shape != (camera.height, camera.width):
                raise InputError(
                    f"{camera_file}: the camera is {camera.width} x {camera.height} px, but the "
                    f"frames of {source} are {fr.image.shape[1]} x {fr.image.shape[0]} px")
            img = und(fr.image)
            fr.image = None
            timing["reading"] += time.perf_counter() - t0
            pos = (positions_at(track, np.array([fr.time]), time_offset_s)[0]
                   if track is not None else np.full(3, np.nan))
            seen.append((fr.name, fr.time, pos))
            report("frames", len(seen), total)
            yield Candidate(fr, img, pos, detect, keep_image=keep_images)

    def compare(a: Candidate, b: Candidate) -> Link:
        fa, fb = a.features, b.features
        t0 = time.perf_counter()
        m = match_features(fa, fb, ratio=ratio, matcher=matcher, max_dv_px=max_dv_px)
        ov, how = pair_overlap(m, (camera.width, camera.height))
        timing["matching"] += time.perf_counter() - t0
        return Link(m, ov, how, displacement_px(m))

    sel = select_frames(candidates(), compare, overlap=overlap, stop_px=stop_px, stop_m=stop_m,
                        position=(lambda c: c.position) if positions_known else None)
    warnings_: list[str] = []
    if track is not None:
        covered = np.array([np.isfinite(p[0]) for _, _, p in seen])
        w = uncovered_warning(track_file, [n for n, _, _ in seen], covered, track,
                              time_offset_s)
        if w:
            warnings_.append(w)
    kept = sel.kept
    if len(kept) < 2:
        raise InputError(f"{source}: {len(kept)} frame(s) left after dropping the stops; a "
                         "sequence needs at least 2 moving frames")
    pairs = []
    for k, link in enumerate(sel.links):
        t0 = time.perf_counter()
        pairs.append(_orient(kept[k], kept[k + 1], link.matches, und.ideal, clean, seed + k,
                             link))
        timing["estimation"] += time.perf_counter() - t0
        report("pairs", k + 1, len(sel.links))
    if not any(p.ok for p in pairs):
        raise NumericalError(f"{source}: none of the {len(pairs)} pairs could be oriented "
                             f"({pairs[0].frame1} -> {pairs[0].frame2}: {pairs[0].note})")
    trips = []
    if triplets:
        for k in range(len(kept) - 2):
            a, b, c = kept[k], kept[k + 1], kept[k + 2]
            t0 = time.perf_counter()
            m = match_features(a.features, c.features, ratio=ratio, matcher=matcher,
                               max_dv_px=max_dv_px)
            t1 = time.perf_counter()
            p13 = _orient(a, c, m, und.ideal, clean, seed + 100_000 + k)
            timing["matching"] += t1 - t0
            timing["estimation"] += time.perf_counter() - t1
            p12, p23 = pairs[k], pairs[k + 1]
            lc = (loop_closure_deg(p12.cleaning.orientation.R, p23.cleaning.orientation.R,
                                   p13.cleaning.orientation.R)
                  if p12.ok and p23.ok and p13.ok else float("nan"))
            trips.append(Triplet((a.name, b.name, c.name), p13, lc))
            report("triplets", k + 1, len(kept) - 2)
    poses = chain(kept, pairs)
    settings = {
        "input": str(source), "overlap": overlap, "interval_s": interval, "detector": detector,
        "matcher": matcher, "ratio": ratio, "max_features": max_features,
        "max_dv_px": max_dv_px, "clean": clean, "margin_px": margin_px,
        "mask_image": None if mask_image is None else str(mask_image), "stop_px": stop_px,
        "stop_m": stop_m, "gnss": track_file if track is not None else None,
        "time_offset_s": time_offset_s, "seed": seed,
        "excluded_fraction": und.excluded_fraction,
    }
    return SequenceResult(und.ideal, kept, pairs, poses, trips, sel.status, seen, timing,
                          settings, warnings_)
