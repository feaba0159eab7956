"""Benchmark: the image pipeline (``tmmkit.imagery.run_sequence``) end to end on the 51 frames of
kitti-odometry-seq1, against the ground-truth poses, with OpenCV's routes on the same tie points
(issue 11).

Data: the shared KITTI sample ($TMMKIT_SHARED_DATA, else ../shared/data beside the repository;
KITTI, Geiger et al., CC BY-NC-SA 3.0: the data stay there). The camera comes from calib.txt
(``tmmkit.imagery.kitti``; image size from the first frame). Every frame is kept
(``overlap=1``: KITTI seq 1 never stops). The "GNSS track" is the ground truth's camera centres
at 10 Hz (KITTI's frame rate; the sample has no times.txt), which gives the base lengths; the
rotations and base directions come from the images alone.

Figures:
- per consecutive pair: rotation error angle(R_est' R_true) and translation-direction error
  [deg] (conventions of benchmarks/bench_kitti_pairs.py, whose helpers are reused);
- drift of the chained trajectory: position error of the last camera [m] and in % of the path
  length, attitude error of the last camera [deg], with the base lengths from the track and,
  separately, with the relative scale carried through the common tie points (compared after
  the one scale factor that fits best);
- triplet loop closures angle(R12 R23 R13') [deg] of tmmkit and of OpenCV's findEssentialMat
  (LMEDS, RANSAC, USAC_MAGSAC; pixels and K, threshold 1 px, prob 0.999, RNG seeded; before
  issue 11's peers on normalised coordinates, which cost USAC_MAGSAC) + recoverPose on the same
  tie points of the same three pairs, and those routes' rotation errors on the consecutive pairs;
- the ORB + findEssentialMat + recoverPose baseline on its own ORB matches (bench_kitti_pairs);
- pycolmap's calibrated two-view geometry (benchmarks/colmap_peer.py; dev extra, skipped with a
  message without it) on the same tie points, RANSAC threshold 4 px (COLMAP's default) and
  1 px, seeded: rotation and translation-direction errors and loop closures;
- time: the pipeline's wall time end to end and its split (reading, matching, estimation).

Writes benchmarks/results/imagery_kitti.json. Run:
    .venv/bin/python benchmarks/bench_imagery_kitti.py
"""

from __future__ import annotations

import copy
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import colmap_peer
from bench_kitti_pairs import KITTI, errors_deg, load_kitti, orb_pose, summary, true_relative
from bench_relor import opencv_pose

from tmmkit.frames.rotations import rotation_angle
from tmmkit.imagery.kitti import kitti_camera
from tmmkit.imagery.sequence import chain, loop_closure_deg, run_sequence
from tmmkit.io.trajectory import LocalFrame, Trajectory

OUT = Path(__file__).parent / "results"
FPS = 10.0
S = np.diag([1.0, -1.0, -1.0])
CV_ROUTES = {"opencv LMEDS": cv2.LMEDS, "opencv RANSAC": cv2.RANSAC,
             "opencv USAC_MAGSAC": cv2.USAC_MAGSAC}
COLMAP_ROUTES = {"pycolmap two-view geometry (4 px, default)": None,
                 "pycolmap two-view geometry 1 px": 1.0}


def truth_track(poses: np.ndarray) -> Trajectory:
    """The camera centres as a track: KITTI world x right -> east, z forward -> north, -y up."""
    C = poses[:, :, 3]
    return Trajectory(t=np.arange(len(C)) / FPS, e=C[:, 0], n=C[:, 2], u=-C[:, 1],
                      frame=LocalFrame.enu(49.0, 8.4, 0.0), name="kitti-poses")


def cv_rotation(pair, c: float, method: int, seed: int) -> np.ndarray | None:
    """R2 (tmmkit's convention) of OpenCV's route on a pair's tie points (pixels and K,
    threshold 1 px: benchmarks/bench_relor.py's ``opencv_pose``)."""
    cv2.setRNGSeed(seed)
    return opencv_pose(pair.xe1, pair.xe2, c, method)[0]


def colmap_pose(pair, cam, colmap_cam, max_error_px, seed: int):
    """(R2, unit b) of pycolmap's two-view geometry on a pair's tie points, or (None, None)."""
    uv1 = np.column_stack([pair.xe1[:, 0] + cam.cx, cam.cy - pair.xe1[:, 1]])
    uv2 = np.column_stack([pair.xe2[:, 0] + cam.cx, cam.cy - pair.xe2[:, 1]])
    kw = {} if max_error_px is None else {"max_error_px": max_error_px}
    out = colmap_peer.two_view_geometry(uv1, uv2, colmap_cam, seed=seed, **kw)
    return (None, None) if out is None else out[:2]


def drift(poses_est, poses_true, fit_scale: bool) -> dict:
    C = np.array([p.C for p in poses_est])
    T = np.array([c for _, c in poses_true])
    s = float(np.sum(C * T) / np.sum(C * C)) if fit_scale else 1.0
    err = np.linalg.norm(s * C - T, axis=1)
    length = float(np.sum(np.linalg.norm(np.diff(T, axis=0), axis=1)))
    att = [np.degrees(rotation_angle(p.M.T @ M)) for p, (M, _) in zip(poses_est, poses_true,
                                                                        strict=True)]
    return {"path_length_m": length, "final_position_error_m": float(err[-1]),
            "final_position_error_percent": float(100 * err[-1] / length),
            "max_position_error_m": float(err.max()), "final_attitude_error_deg": float(att[-1]),
            "max_attitude_error_deg": float(max(att)), "fitted_scale": s}


def run() -> dict:
    _, _, poses, frames = load_kitti()
    cam = kitti_camera(KITTI / "calib.txt")
    track = truth_track(poses)
    t0 = time.perf_counter()
    res = run_sequence(KITTI / "image_l", cam, track=track, track_file="poses.txt", overlap=1.0,
                       fps=FPS)
    wall = time.perf_counter() - t0
    idx = [c.frame.index for c in res.kept]
    rot, direc = [], []
    colmap = COLMAP_ROUTES if colmap_peer.AVAILABLE else {}
    if not colmap_peer.AVAILABLE:
        print(colmap_peer.MISSING)
    else:
        colmap_cam = colmap_peer.camera(cam.focal_px, cam.cx, cam.cy, cam.width, cam.height)
    cv_rot = {r: [] for r in (*CV_ROUTES, *colmap)}
    cv_dir = {r: [] for r in colmap}
    cvR = {r: [] for r in (*CV_ROUTES, *colmap)}
    for k, p in enumerate(res.pairs):
        R_true, b_true = true_relative(poses, idx[k], idx[k + 1])
        er, et = errors_deg(p.cleaning.orientation.R, p.cleaning.orientation.b, R_true, b_true)
        rot.append(er)
        direc.append(et)
        for name, method in CV_ROUTES.items():
            R = cv_rotation(p, cam.focal_px, method, seed=k)
            cvR[name].append(R)
            cv_rot[name].append(np.nan if R is None else
                                float(np.degrees(rotation_angle(R.T @ R_true))))
        for name, thr in colmap.items():
            R, b = colmap_pose(p, cam, colmap_cam, thr, seed=k)
            cvR[name].append(R)
            er, et = (np.nan, np.nan) if R is None else errors_deg(R, b, R_true, b_true)
            cv_rot[name].append(er)
            cv_dir[name].append(et)
    loops = {"tmmkit": [t.loop_closure_deg for t in res.triplets]}
    for name in (*CV_ROUTES, *colmap):
        out = []
        for k, t in enumerate(res.triplets):
            if name in colmap:
                R13 = colmap_pose(t.pair13, cam, colmap_cam, colmap[name], seed=100_000 + k)[0]
            else:
                R13 = cv_rotation(t.pair13, cam.focal_px, CV_ROUTES[name], seed=100_000 + k)
            R12, R23 = cvR[name][k], cvR[name][k + 1]
            out.append(np.nan if R13 is None or R12 is None or R23 is None
                       else loop_closure_deg(R12, R23, R13))
        loops[name] = out
    R0, C0 = poses[idx[0]][:, :3], poses[idx[0]][:, 3]
    truth = [(S @ R0.T @ poses[j][:, :3] @ S, S @ R0.T @ (poses[j][:, 3] - C0)) for j in idx]
    relative = [copy.copy(c) for c in res.kept]
    for c in relative:
        c.position = np.full(3, np.nan)
    poses_rel = chain(relative, res.pairs)
    orb_rot, orb_dir = [], []
    K = cam.K
    for k in range(len(frames) - 1):
        a = cv2.imread(str(frames[k]), cv2.IMREAD_GRAYSCALE)
        b = cv2.imread(str(frames[k + 1]), cv2.IMREAD_GRAYSCALE)
        R, bb, _ = orb_pose(a, b, K, seed=k)
        er, et = errors_deg(R, bb, *true_relative(poses, k, k + 1))
        orb_rot.append(er)
        orb_dir.append(et)
    return {
        "frames": len(res.frames), "kept": len(res.kept), "pairs": len(res.pairs),
        "pairs_oriented": sum(p.ok for p in res.pairs), "opencv": cv2.__version__,
        "pycolmap": colmap_peer.pycolmap.__version__ if colmap_peer.AVAILABLE else None,
        "settings": {k: v for k, v in res.settings.items() if k != "gnss"},
        "median_tiepoints": float(np.median([len(p.matches) for p in res.pairs])),
        "median_inliers": float(np.median([p.cleaning.inliers.sum() for p in res.pairs])),
        "time_s": {"end_to_end_wall": wall, **res.timing},
        "rotation_error_deg": {"tmmkit": summary(rot),
                               **{r: summary(v) for r, v in cv_rot.items()},
                               "opencv ORB (own matches)": summary(orb_rot)},
        "translation_direction_error_deg": {"tmmkit": summary(direc),
                                            **{r: summary(v) for r, v in cv_dir.items()},
                                            "opencv ORB (own matches)": summary(orb_dir)},
        "loop_closure_deg": {r: summary([x for x in v if np.isfinite(x)])
                             for r, v in loops.items()},
        "drift_track_scale": drift(res.poses, truth, fit_scale=False),
        "drift_relative_scale": drift(poses_rel, truth, fit_scale=True),
        "overlap": summary([p.link.overlap for p in res.pairs]),
        "per_pair": {"rotation_deg": rot, "translation_direction_deg": direc,
                     **{f"rotation_deg {r}": v for r, v in cv_rot.items()},
                     **{f"translation_direction_deg {r}": v for r, v in cv_dir.items()}},
        "per_triplet_loop_closure_deg": loops,
    }


def main() -> None:
    if not KITTI.is_dir():
        raise SystemExit(f"KITTI sample not found at {KITTI} (set TMMKIT_SHARED_DATA)")
    res = run()
    OUT.mkdir(exist_ok=True)
    (OUT / "imagery_kitti.json").write_text(json.dumps(res, indent=1))
    print(f"{res['frames']} frames, {res['pairs_oriented']}/{res['pairs']} pairs, median "
          f"{res['median_tiepoints']:.0f} tie points; time {res['time_s']}")
    for key in ("rotation_error_deg", "translation_direction_error_deg", "loop_closure_deg"):
        print(key)
        for r, v in res[key].items():
            print(f"  {r:44s} median {v['median']:.4f} max {v['max']:.4f}")
    print("drift (track scale):", res["drift_track_scale"])
    print("drift (relative scale):", res["drift_relative_scale"])


if __name__ == "__main__":
    main()
