"""Real data: consecutive KITTI odometry frames (kitti-odometry-seq1 of the shared data folder,
$TMMKIT_SHARED_DATA or ../shared/data; KITTI, Geiger et al., CC BY-NC-SA 3.0), SIFT tie points,
cleaning + relative orientation against the ground-truth poses and OpenCV's essential-matrix
route on the same points."""

import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from tmmkit.frames.rotations import rotation_angle
from tmmkit.photo.approx import opencv_to_photo
from tmmkit.photo.cleaning import clean_tiepoints
from tmmkit.photo.matching import match_images

S = np.diag([1.0, -1.0, -1.0])


def test_kitti_pairs_rotation_against_poses(kitti):
    P = np.loadtxt(kitti / "calib.txt")[0].reshape(3, 4)
    f, cx, cy = P[0, 0], P[0, 2], P[1, 2]
    poses = np.loadtxt(kitti / "poses.txt").reshape(-1, 3, 4)
    ours, theirs, direction = [], [], []
    for i in range(0, 40, 8):
        a = cv2.imread(str(kitti / "image_l" / f"{i:06d}.png"), cv2.IMREAD_GRAYSCALE)
        b = cv2.imread(str(kitti / "image_l" / f"{i + 1:06d}.png"), cv2.IMREAD_GRAYSCALE)
        uv1, uv2 = match_images(a, b, detector="sift", max_features=1500)
        assert len(uv1) > 200
        xe1 = np.column_stack([uv1[:, 0] - cx, cy - uv1[:, 1]])
        xe2 = np.column_stack([uv2[:, 0] - cx, cy - uv2[:, 1]])
        R_true = S @ (poses[i + 1][:, :3].T @ poses[i][:, :3]).T @ S
        r = clean_tiepoints(xe1, xe2, f, sigmas=0.5, method="lms+ransac")
        assert r.orientation.base_parametrisation.startswith("asymmetric, bz fixed")
        ours.append(np.degrees(rotation_angle(r.orientation.R.T @ R_true)))
        # translation direction: the centre of camera i + 1 in the frame of image i (y up)
        b_true = S @ poses[i][:, :3].T @ (poses[i + 1][:, 3] - poses[i][:, 3])
        cosb = r.orientation.b @ b_true / np.linalg.norm(r.orientation.b) / np.linalg.norm(b_true)
        direction.append(np.degrees(np.arccos(min(cosb, 1.0))))
        n1 = np.column_stack([xe1[:, 0], -xe1[:, 1]]) / f
        n2 = np.column_stack([xe2[:, 0], -xe2[:, 1]]) / f
        cv2.setRNGSeed(i)
        E, mask = cv2.findEssentialMat(n1, n2, np.eye(3), method=cv2.RANSAC, threshold=1.0 / f)
        _, R, t, _ = cv2.recoverPose(E[:3], n1, n2, np.eye(3), mask=mask)
        theirs.append(np.degrees(rotation_angle(opencv_to_photo(R, t)[0].T @ R_true)))
    assert np.median(ours) < 0.06, ours
    assert np.median(ours) < np.median(theirs), (ours, theirs)
    # all 50 pairs (benchmarks/bench_kitti_pairs.py, 4000 features): median 0.29 deg, max 0.62
    assert np.median(direction) < 0.5 and max(direction) < 1.0, direction


def test_kitti_pairs_beside_pycolmap(kitti):
    # issue 11's second peer (dev extra): COLMAP's calibrated two-view geometry on the same tie
    # points (benchmarks/colmap_peer.py; all 50 pairs: benchmarks/bench_kitti_pairs.py)
    pytest.importorskip("pycolmap", reason="pycolmap (dev extra) is not installed")
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import colmap_peer

    P = np.loadtxt(kitti / "calib.txt")[0].reshape(3, 4)
    f, cx, cy = P[0, 0], P[0, 2], P[1, 2]
    poses = np.loadtxt(kitti / "poses.txt").reshape(-1, 3, 4)
    ours, theirs = [], []
    for i in (4, 20, 36):
        a = cv2.imread(str(kitti / "image_l" / f"{i:06d}.png"), cv2.IMREAD_GRAYSCALE)
        b = cv2.imread(str(kitti / "image_l" / f"{i + 1:06d}.png"), cv2.IMREAD_GRAYSCALE)
        uv1, uv2 = match_images(a, b, detector="sift", max_features=1500)
        xe1 = np.column_stack([uv1[:, 0] - cx, cy - uv1[:, 1]])
        xe2 = np.column_stack([uv2[:, 0] - cx, cy - uv2[:, 1]])
        R_true = S @ (poses[i + 1][:, :3].T @ poses[i][:, :3]).T @ S
        b_true = S @ poses[i][:, :3].T @ (poses[i + 1][:, 3] - poses[i][:, 3])
        ro = clean_tiepoints(xe1, xe2, f, sigmas=0.5, method="lms+ransac").orientation
        cam = colmap_peer.camera(f, cx, cy, a.shape[1], a.shape[0])
        R, bb, n_inl = colmap_peer.two_view_geometry(uv1, uv2, cam, seed=i)
        assert n_inl > 0.5 * len(uv1)
        for out, (Ri, bi) in ((ours, (ro.R, ro.b)), (theirs, (R, bb))):
            cosb = bi @ b_true / np.linalg.norm(bi) / np.linalg.norm(b_true)
            out.append((np.degrees(rotation_angle(Ri.T @ R_true)),
                        np.degrees(np.arccos(min(cosb, 1.0)))))
    (rot_o, dir_o), (rot_t, dir_t) = np.median(ours, axis=0), np.median(theirs, axis=0)
    # measured (pycolmap 4.2.1): rotation 0.109 / 0.000 / 0.025 deg against pycolmap's 0.103 /
    # 0.000 / 0.030; direction 0.46 / 0.30 / 0.23 against 1.10 / 0.35 / 0.12 deg
    assert rot_o == pytest.approx(0.0247, abs=0.003) and rot_t == pytest.approx(0.0303, abs=0.005)
    assert dir_o == pytest.approx(0.30, abs=0.03) and dir_t == pytest.approx(0.35, abs=0.05)
    assert max(d for _, d in ours) < 0.6 < max(d for _, d in theirs)
