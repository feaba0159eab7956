"""Benchmark: relative orientation of all consecutive pairs of kitti-odometry-seq1 against the
ground-truth poses, tmmkit beside OpenCV's ORB + findEssentialMat + recoverPose (issue 11).

Data: the 51 frames, calibration and poses of kitti-odometry-seq1 in the shared data folder
($TMMKIT_SHARED_DATA, else ../shared/data beside the repository; KITTI, Geiger et al., CC BY-NC-SA
3.0: the data stay there). KITTI camera axes: x right, y down, z forward; a pose T_i maps camera-i
coordinates into the world. tmmkit's convention: R2 maps image-2 vectors into the image-1 frame,
x right, y up, z towards the viewer; with S = diag(1, -1, -1):

    R_true = S R_i' R_j S,    b_true = S R_i' (C_j - C_i)   (C: the camera centres).

Errors per pair: the rotation error angle(R_est' R_true) [deg] and the translation-direction
error, the angle between b_est and b_true [deg].

Routes (all on the same frames):
- ``tmmkit lms+ransac`` / ``tmmkit lms+fs``: :func:`tmmkit.photo.matching.match_keypoints`
  (SIFT, ratio test, mutual check), :func:`tmmkit.photo.cleaning.clean_tiepoints` with the image
  sigma 0.5 px for every point;
- ``... keypoint sigmas``: the same with the per-point sigmas of
  :func:`tmmkit.photo.matching.keypoint_sigmas` (from the keypoint sizes);
- ``opencv ORB``: ORB (3000 features), brute-force Hamming matching with cross check,
  findEssentialMat (RANSAC, prob 0.999, threshold 1 px) and recoverPose with the camera matrix;
  OpenCV's RNG seeded with the pair index;
- ``pycolmap ...`` (when pycolmap is installed: dev extra; else skipped with a message), see
  benchmarks/colmap_peer.py: on tmmkit's tie points COLMAP's calibrated two-view geometry
  (``estimate_calibrated_two_view_geometry``) with its default RANSAC threshold 4 px and with
  1 px, and ``estimate_relative_pose`` + ``refine_relative_pose`` (1 px); on its own tie points
  (COLMAP's SIFT and matcher, defaults) the two-view geometry with its defaults: pycolmap's own
  route. RANSAC seeded with the pair index.

Time per pair split into reading, matching and estimation (CPU seconds). Writes
benchmarks/results/kitti_pairs.json. Run:
    .venv/bin/python benchmarks/bench_kitti_pairs.py [--step 1] [--no-colmap-own]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import colmap_peer

from tmmkit.frames.rotations import rotation_angle
from tmmkit.photo.approx import opencv_to_photo
from tmmkit.photo.cleaning import clean_tiepoints
from tmmkit.photo.matching import keypoint_sigmas, match_keypoints

OUT = Path(__file__).parent / "results"
ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("TMMKIT_SHARED_DATA") or ROOT.parent / "shared" / "data")
KITTI = SHARED / "kitti-odometry-seq1"
S = np.diag([1.0, -1.0, -1.0])
SIGMA_PX = 0.5
ORB_FEATURES = 3000
TM_ROUTES = {
    "tmmkit lms+ransac": ("lms+ransac", False),
    "tmmkit lms+fs": ("lms+fs", False),
    "tmmkit lms+ransac keypoint sigmas": ("lms+ransac", True),
    "tmmkit lms+fs keypoint sigmas": ("lms+fs", True),
}
COLMAP_ROUTES = {  # on tmmkit's tie points: (function of colmap_peer, RANSAC threshold [px])
    "pycolmap two-view geometry (4 px, default)": ("two_view_geometry", None),
    "pycolmap two-view geometry 1 px": ("two_view_geometry", 1.0),
    "pycolmap relative pose + refine 1 px": ("relative_pose", 1.0),
}
COLMAP_OWN = "pycolmap own route (COLMAP SIFT + matcher + two-view geometry)"


def load_kitti(folder: Path = KITTI):
    """(principal distance f [px], principal point (cx, cy) [px], poses (k, 3, 4), frames)."""
    P = np.loadtxt(folder / "calib.txt")[0].reshape(3, 4)
    poses = np.loadtxt(folder / "poses.txt").reshape(-1, 3, 4)
    frames = sorted((folder / "image_l").glob("*.png"))
    return P[0, 0], (P[0, 2], P[1, 2]), poses, frames


def true_relative(poses: np.ndarray, i: int, j: int) -> tuple[np.ndarray, np.ndarray]:
    """(R2, unit b) of frames i -> j in tmmkit's convention (module docstring)."""
    Ri, Rj = poses[i][:, :3], poses[j][:, :3]
    b = S @ Ri.T @ (poses[j][:, 3] - poses[i][:, 3])
    return S @ Ri.T @ Rj @ S, b / np.linalg.norm(b)


def errors_deg(R, b, R_true, b_true) -> tuple[float, float]:
    """(rotation error, translation-direction error) [deg]."""
    cosb = float(np.dot(b, b_true) / np.linalg.norm(b))
    return (float(np.degrees(rotation_angle(R.T @ R_true))),
            float(np.degrees(np.arccos(np.clip(cosb, -1.0, 1.0)))))


def orb_pose(a, b, K, seed):
    """OpenCV's classic route: ORB, cross-checked Hamming matches, 5-point RANSAC, recoverPose."""
    orb = cv2.ORB_create(nfeatures=ORB_FEATURES)
    k1, d1 = orb.detectAndCompute(a, None)
    k2, d2 = orb.detectAndCompute(b, None)
    ms = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True).match(d1, d2)
    p1 = np.float64([k1[m.queryIdx].pt for m in ms])
    p2 = np.float64([k2[m.trainIdx].pt for m in ms])
    cv2.setRNGSeed(seed)
    E, mask = cv2.findEssentialMat(p1, p2, K, method=cv2.RANSAC, prob=0.999, threshold=1.0)
    _, R, t, _ = cv2.recoverPose(E[:3], p1, p2, K, mask=mask)
    return (*opencv_to_photo(R, t), len(ms))


def summary(v: list[float]) -> dict:
    a = np.asarray(v, dtype=float)
    return {"median": float(np.median(a)), "mean": float(np.mean(a)),
            "p90": float(np.percentile(a, 90)), "max": float(np.max(a))}


def _score(rot, trans, name, R, b, R_true, b_true) -> None:
    """Append a route's errors of one pair; a route that found no pose counts as 180 deg."""
    er, et = (180.0, 180.0) if R is None else errors_deg(R, b, R_true, b_true)
    rot[name].append(er)
    trans[name].append(et)


def run(step: int = 1, colmap_own: bool = True) -> dict:
    f, (cx, cy), poses, frames = load_kitti()
    K = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
    colmap = dict(COLMAP_ROUTES) if colmap_peer.AVAILABLE else {}
    if not colmap_peer.AVAILABLE:
        print(colmap_peer.MISSING)
    own = colmap_own and colmap_peer.AVAILABLE
    routes = [*TM_ROUTES, "opencv ORB", *colmap, *([COLMAP_OWN] if own else [])]
    rot = {r: [] for r in routes}
    trans = {r: [] for r in routes}
    cpu = {r: [] for r in routes}
    t_read, t_match, n_tp, n_orb, n_own, pairs = [], [], [], [], [], []
    feats = {}
    for i in range(0, len(frames) - 1, step):
        t0 = time.process_time()
        a = cv2.imread(str(frames[i]), cv2.IMREAD_GRAYSCALE)
        b = cv2.imread(str(frames[i + 1]), cv2.IMREAD_GRAYSCALE)
        t1 = time.process_time()
        m = match_keypoints(a, b, detector="sift")
        t2 = time.process_time()
        t_read.append(t1 - t0)
        t_match.append(t2 - t1)
        n_tp.append(len(m))
        pairs.append([frames[i].name, frames[i + 1].name])
        R_true, b_true = true_relative(poses, i, i + 1)
        xe1 = np.column_stack([m.uv1[:, 0] - cx, cy - m.uv1[:, 1]])
        xe2 = np.column_stack([m.uv2[:, 0] - cx, cy - m.uv2[:, 1]])
        for name, (method, per_point) in TM_ROUTES.items():
            sig = keypoint_sigmas(m.size1, m.size2) if per_point else SIGMA_PX
            t = time.process_time()
            ro = clean_tiepoints(xe1, xe2, f, sigmas=sig, method=method).orientation
            cpu[name].append(time.process_time() - t)
            _score(rot, trans, name, ro.R, ro.b, R_true, b_true)
        t = time.process_time()
        R, bb, k = orb_pose(a, b, K, seed=i)
        cpu["opencv ORB"].append(time.process_time() - t)
        n_orb.append(k)
        _score(rot, trans, "opencv ORB", R, bb, R_true, b_true)
        if colmap:
            cam = colmap_peer.camera(f, cx, cy, a.shape[1], a.shape[0])
        for name, (fn, thr) in colmap.items():
            t = time.process_time()
            kw = {} if thr is None else {"max_error_px": thr}
            out = getattr(colmap_peer, fn)(m.uv1, m.uv2, cam, seed=i, **kw)
            cpu[name].append(time.process_time() - t)
            _score(rot, trans, name, *(out[:2] if out else (None, None)), R_true, b_true)
        if own:
            t = time.process_time()
            for j, img in ((i, a), (i + 1, b)):
                if j not in feats:
                    feats[j] = colmap_peer.features(img)
            ij = colmap_peer.own_matches(feats[i], feats[i + 1])
            cam_c = colmap_peer.camera(f, cx, cy, a.shape[1], a.shape[0], colmap_pixels=True)
            out = colmap_peer.two_view_geometry(colmap_peer.keypoint_xy(feats[i][0]),
                                                colmap_peer.keypoint_xy(feats[i + 1][0]),
                                                cam_c, seed=i, matches=ij)
            feats.pop(i)
            cpu[COLMAP_OWN].append(time.process_time() - t)
            n_own.append(len(ij))
            _score(rot, trans, COLMAP_OWN, *(out[:2] if out else (None, None)), R_true, b_true)
    return {
        "pairs": len(pairs),
        "frames": pairs,
        "opencv": cv2.__version__,
        "pycolmap": colmap_peer.pycolmap.__version__ if colmap_peer.AVAILABLE else None,
        "median_tiepoints_sift": float(np.median(n_tp)),
        "median_matches_orb": float(np.median(n_orb)),
        "median_matches_colmap_own": float(np.median(n_own)) if n_own else None,
        "cpu_s_per_pair": {"reading": float(np.median(t_read)),
                           "matching (SIFT)": float(np.median(t_match)),
                           **{f"estimation {r}": float(np.median(cpu[r])) for r in routes}},
        "rotation_error_deg": {r: summary(rot[r]) for r in routes},
        "translation_direction_error_deg": {r: summary(trans[r]) for r in routes},
        "per_pair": {r: {"rotation_deg": rot[r], "translation_direction_deg": trans[r]}
                     for r in routes},
    }


def table(res: dict) -> str:
    out = [f"{'route':64s} {'rot median':>10s} {'rot max':>8s} {'dir median':>10s} "
           f"{'dir max':>8s}  [deg]"]
    for r, v in res["rotation_error_deg"].items():
        t = res["translation_direction_error_deg"][r]
        out.append(f"{r:64s} {v['median']:10.4f} {v['max']:8.4f} {t['median']:10.3f} "
                   f"{t['max']:8.3f}")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--step", type=int, default=1, help="use every step-th pair (default all)")
    ap.add_argument("--no-colmap-own", action="store_true",
                    help="skip pycolmap's own route (COLMAP SIFT + matching: ~13 s per pair)")
    args = ap.parse_args()
    if not KITTI.is_dir():
        raise SystemExit(f"KITTI sample not found at {KITTI} (set TMMKIT_SHARED_DATA)")
    res = run(args.step, colmap_own=not args.no_colmap_own)
    OUT.mkdir(exist_ok=True)
    (OUT / "kitti_pairs.json").write_text(json.dumps(res, indent=1))
    print(f"{res['pairs']} pairs, median {res['median_tiepoints_sift']:.0f} SIFT tie points, "
          f"{res['median_matches_orb']:.0f} ORB matches")
    print(table(res))
    print("CPU s per pair:", {k: round(v, 3) for k, v in res["cpu_s_per_pair"].items()})


if __name__ == "__main__":
    main()
