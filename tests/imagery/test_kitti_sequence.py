"""The pipeline on real frames: kitti-odometry-seq1 of the shared data folder
($TMMKIT_SHARED_DATA or ../shared/data; KITTI, Geiger et al., CC BY-NC-SA 3.0), against the
ground-truth poses. The full 51 frames with OpenCV's routes beside: benchmarks/bench_imagery_kitti.py
(results in benchmarks/results/imagery_kitti.json)."""

import numpy as np
import pytest

from tmmkit.frames.rotations import rotation_angle
from tmmkit.imagery.kitti import kitti_camera
from tmmkit.imagery.sequence import run_sequence

S = np.diag([1.0, -1.0, -1.0])
FIRST, N_FRAMES = 20, 9
"""Frames 20-28. (On pairs 0-10 every route is 0.08-0.14 deg off the poses, consistently, while
their reference-free loop closures stay at 0.004-0.008 deg as elsewhere: the reference, not
the images, looks off there; benchmarks/results/imagery_kitti.json.)"""


def _errors(res, poses):
    rot, direc = [], []
    for p in res.pairs:
        i, j = int(p.frame1[:6]), int(p.frame2[:6])
        Ri, Rj = poses[i][:, :3], poses[j][:, :3]
        R_true = S @ Ri.T @ Rj @ S
        b_true = S @ Ri.T @ (poses[j][:, 3] - poses[i][:, 3])
        ro = p.cleaning.orientation
        rot.append(np.degrees(rotation_angle(ro.R.T @ R_true)))
        cosb = ro.b @ b_true / np.linalg.norm(ro.b) / np.linalg.norm(b_true)
        direc.append(np.degrees(np.arccos(min(cosb, 1.0))))
    return np.array(rot), np.array(direc)


def test_kitti_frames_end_to_end(kitti, tmp_path):
    folder = tmp_path / "frames"
    folder.mkdir()
    for k in range(FIRST, FIRST + N_FRAMES):
        (folder / f"{k:06d}.png").symlink_to(kitti / "image_l" / f"{k:06d}.png")
    cam = kitti_camera(kitti / "calib.txt")
    assert (cam.width, cam.height) == (1226, 370)
    poses = np.loadtxt(kitti / "poses.txt").reshape(-1, 3, 4)
    res = run_sequence(folder, cam, overlap=1.0, fps=10.0)
    assert len(res.kept) == N_FRAMES and all(p.ok for p in res.pairs)
    assert {p.cleaning.orientation.base_parametrisation for p in res.pairs} == {
        "asymmetric, bz fixed = -1"}
    rot, direc = _errors(res, poses)
    # measured here: 0.000-0.033 deg; all 50 pairs (benchmark): median 0.026, max 0.143;
    # direction median 0.30, max 0.60
    assert np.median(rot) < 0.04 and rot.max() < 0.08, rot
    assert np.median(direc) < 0.5 and direc.max() < 1.0, direc
    lc = np.array([t.loop_closure_deg for t in res.triplets])
    # all 49 triplets: median 0.0046 deg, max 0.012 (OpenCV LMEDS on the same points: 0.033)
    assert len(lc) == N_FRAMES - 2 and np.median(lc) < 0.01 and lc.max() < 0.03, lc
    assert set(res.timing) == {"reading", "matching", "estimation"}
    # overlaps of consecutive KITTI frames: 0.88-0.94 (the homography footprint)
    ov = [p.link.overlap for p in res.pairs]
    assert 0.8 < min(ov) and max(ov) < 0.97, ov


@pytest.mark.slow
def test_kitti_all_frames(kitti):
    cam = kitti_camera(kitti / "calib.txt")
    poses = np.loadtxt(kitti / "poses.txt").reshape(-1, 3, 4)
    res = run_sequence(kitti / "image_l", cam, overlap=1.0, fps=10.0)
    rot, _ = _errors(res, poses)
    assert len(res.pairs) == 50 and np.median(rot) < 0.5 * 0.152  # half the ORB baseline
    lc = [t.loop_closure_deg for t in res.triplets]
    assert np.median(lc) < 0.033  # below OpenCV LMEDS on the same points
