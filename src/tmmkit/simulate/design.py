"""The noise-free design of a simulated survey: frames, object points, their images, the tie
points of each consecutive pair and the true relative orientations (thesis 4.3).

Each object point is projected into each frame by collinearity
(:func:`tmmkit.photo.collinearity.project`, eq 73-74) and kept when it is in front of the camera
and inside the frame. The tie points of a pair are the points seen in both frames; the n_tp of
lowest priority are chosen (:mod:`tmmkit.simulate.objects`). An image observation (a point in a
frame) is one measurement: a frame's observation of a point serves both pairs the frame belongs
to, with the same noise, as a matched feature does (``survey.shared_observations = false``: each
pair measures its tie points anew, independent noise per pair).

True relative orientation of pair (k, k+1), in the convention of :mod:`tmmkit.photo.relor`:
R = R_k' R_{k+1}, b = R_k' (O_{k+1} - O_k) (camera-k frame, metres: bx is the known scale).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tmmkit.errors import InputError
from tmmkit.frames.rotations import opk_from_matrix
from tmmkit.photo.collinearity import project
from tmmkit.simulate.objects import ObjectPoints, object_points
from tmmkit.simulate.scenario import MIN_TIE_POINTS, Scenario
from tmmkit.simulate.trajectory import Poses, camera_poses

MIN_DEPTH_M = 0.1
"""[m] A point nearer than this in front of the camera is not seen."""


class TooFewTiePoints(InputError):
    """A pair of frames shares fewer tie points than the scenario asks for."""

    def __init__(self, message: str, pair: int, available: int):
        super().__init__(message)
        self.pair = pair
        self.available = available


@dataclass
class Design:
    scenario: Scenario
    poses: Poses
    c: float
    obs_true: np.ndarray
    """(n_obs, 2) true image coordinates [px] of the observations used."""
    pair_obs: np.ndarray
    """(P, n_tp, 2) observation indices (frame k, frame k+1) of each pair's tie points."""
    pair_points: np.ndarray
    """(P, n_tp) object point indices of each pair's tie points."""
    R_rel: np.ndarray
    """(P, 3, 3) true relative rotations."""
    b_rel: np.ndarray
    """(P, 3) true bases [m] in the frame of the pair's first camera."""
    n_points: int

    @property
    def n_pairs(self) -> int:
        return len(self.pair_obs)

    def pair_observations(self, obs: np.ndarray) -> np.ndarray:
        """(..., P, n_tp, 4) pair observations (xi1, eta1, xi2, eta2) from (..., n_obs, 2)."""
        o = self.pair_obs
        return np.concatenate([obs[..., o[..., 0], :], obs[..., o[..., 1], :]], axis=-1)

    def x_true(self) -> np.ndarray:
        """(P, 5) true (by, bz, omega, phi, kappa) of the pairs."""
        opk = np.array([opk_from_matrix(R) for R in self.R_rel])
        return np.column_stack([self.b_rel[:, 1], self.b_rel[:, 2], opk])


def visible(points: ObjectPoints, R: np.ndarray, O: np.ndarray, c: float, sc: Scenario,
            window: float, s0: float) -> tuple[np.ndarray, np.ndarray]:
    """Indices and image coordinates (xi, eta from the principal point [px]) of the points seen
    by the camera (R, O) at arc length s0: in front and inside the frame."""
    lo, hi = np.searchsorted(points.s, [s0 - window, s0 + window])
    idx = np.arange(lo, hi)
    d = (points.X[idx] - O) @ R
    front = d[:, 2] < -MIN_DEPTH_M
    idx = idx[front]
    xe = project(points.X[idx], O, R, c)
    cam = sc.camera
    x = xe[:, 0] + cam.cx_px  # from the frame centre
    y = xe[:, 1] + cam.cy_px
    inside = (np.abs(x) < cam.width_px / 2) & (np.abs(y) < cam.height_px / 2)
    return idx[inside], xe[inside]


def search_margin(sc: Scenario, footprint: float) -> float:
    """[m] How far along the trajectory a frame's points are searched (and the facade extends
    beyond its ends): 1.5 footprints at the farthest facade distance, plus 2 m."""
    t, f = sc.trajectory, sc.facade
    far = f.distance_m + t.length_m / 2 * abs(math.tan(math.radians(t.divergence_deg)))
    return 1.5 * footprint * (far + f.relief_m) / f.distance_m + 2.0


def build_design(sc: Scenario) -> Design:
    """The design of a scenario (module docstring).

    Raises :class:`InputError` naming the parameter when a camera sees no object point, and
    :class:`TooFewTiePoints` when a pair shares fewer than ``survey.n_tp`` points.
    """
    poses = camera_poses(sc)
    c = sc.camera.c_px
    margin = search_margin(sc, poses.footprint)
    pts = object_points(sc, margin)
    seen: list[tuple[np.ndarray, np.ndarray]] = []
    for k in range(len(poses.s)):
        idx, xe = visible(pts, poses.R[k], poses.O[k], c, sc, margin, poses.s[k])
        if len(idx) == 0:
            raise InputError(
                f"the camera at {poses.s[k]:.1f} m along the trajectory sees no facade point: "
                "check facade.distance_m, facade.height_m, trajectory.camera_height_m and the "
                "camera's field of view")
        seen.append((idx, xe))
    n_tp = sc.survey.n_tp
    shared = sc.survey.shared_observations
    keys1, keys2, chosen = [], [], []
    for k in range(len(seen) - 1):
        (i1, _), (i2, _) = seen[k], seen[k + 1]
        common = np.intersect1d(i1, i2, assume_unique=True)
        if len(common) < n_tp:
            need = ("raise survey.overlap_pct (or the distribution's density)"
                    if len(common) < MIN_TIE_POINTS
                    else "lower survey.n_tp or raise survey.overlap_pct")
            raise TooFewTiePoints(
                f"pair {k} ({poses.s[k]:.1f}-{poses.s[k + 1]:.1f} m) shares {len(common)} "
                f"object points, fewer than survey.n_tp = {n_tp}: {need}",
                k, len(common))
        pick = np.argsort(pts.priority[common], kind="stable")[:n_tp]
        chosen.append(common[pick])
        slot1, slot2 = (k, k + 1) if shared else (2 * k, 2 * k + 1)
        keys1.append(slot1 * len(pts.s) + common[pick])
        keys2.append(slot2 * len(pts.s) + common[pick])
    keys = np.concatenate([np.concatenate(keys1), np.concatenate(keys2)])
    uniq, inv = np.unique(keys, return_inverse=True)
    P = len(chosen)
    pair_obs = np.stack([inv[: P * n_tp].reshape(P, n_tp), inv[P * n_tp:].reshape(P, n_tp)], -1)
    obs_true = np.empty((len(uniq), 2))
    slot, point = np.divmod(uniq, len(pts.s))
    frame = slot if shared else slot // 2 + slot % 2
    for k, (idx, xe) in enumerate(seen):
        sel = frame == k
        if sel.any():
            obs_true[sel] = xe[np.searchsorted(idx, point[sel])]
    R, O = poses.R, poses.O
    R_rel = np.einsum("kji,kjl->kil", R[:-1], R[1:])
    b_rel = np.einsum("kji,kj->ki", R[:-1], O[1:] - O[:-1])
    return Design(sc, poses, c, obs_true, pair_obs, np.stack(chosen), R_rel, b_rel, len(pts.s))
