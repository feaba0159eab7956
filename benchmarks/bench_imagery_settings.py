"""Benchmark: the image pipeline's orientation settings on its own KITTI tie points, beside
pycolmap in the same run (issue 11, the pipeline's margin over pycolmap).

The pipeline (``tmmkit.imagery.run_sequence``, defaults, every frame kept, no triplets) runs
once on the 51 frames of kitti-odometry-seq1; on each of its 50 consecutive pairs the same tie
points are then oriented by:

- the pipeline's own route (lms+ransac with the keypoint sigmas: the default);
- lms+fs with the keypoint sigmas;
- lms+ransac and lms+fs with one sigma for all points (the pair's median keypoint sigma), i.e.
  the final Gauss-Helmert adjustment and the cleaning without per-point weights;
- lms+ransac without the homography's decompositions in the robust start (the cleaning before
  the planar twin was handled there);
- pycolmap's calibrated two-view geometry at 1 px and at 4 px (COLMAP's default), seeded
  (``benchmarks/colmap_peer.py``; dev extra, skipped with a message without it).

Figures: rotation and translation-direction errors against the ground-truth poses [deg]
(median, mean, p90, max) per route. Nothing here is tuned: every route is a setting that exists
for a reason of its own (docs/imagery.md says which data chose the defaults). The mutual check
of the matching is not a setting of the pipeline (always on) and is not varied.

Writes benchmarks/results/imagery_settings.json. Run:
    .venv/bin/python benchmarks/bench_imagery_settings.py
"""

from __future__ import annotations

import json
import sys
from contextlib import nullcontext
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import colmap_peer
from bench_imagery_kitti import FPS, colmap_pose, truth_track
from bench_kitti_pairs import KITTI, errors_deg, load_kitti, summary, true_relative
from bench_relor import without_planar_twins

from tmmkit.imagery.kitti import kitti_camera
from tmmkit.imagery.sequence import run_sequence
from tmmkit.photo.cleaning import clean_tiepoints

OUT = Path(__file__).parent / "results"
TM_ROUTES = {  # route: (method, one sigma for all points, without the planar twins)
    "tmmkit lms+fs, keypoint sigmas": ("lms+fs", False, False),
    "tmmkit lms+ransac, one sigma (median)": ("lms+ransac", True, False),
    "tmmkit lms+fs, one sigma (median)": ("lms+fs", True, False),
    "tmmkit lms+ransac, keypoint sigmas, without the planar twins (before)":
        ("lms+ransac", False, True),
}
COLMAP_ROUTES = {"pycolmap two-view geometry 1 px": 1.0,
                 "pycolmap two-view geometry (4 px, default)": None}
PIPELINE = "tmmkit pipeline (lms+ransac, keypoint sigmas: the default)"


def _clean(p, c: float, method: str, one_sigma: bool, before: bool, seed: int):
    sig = float(np.median(p.sigmas)) if one_sigma else p.sigmas
    with without_planar_twins() if before else nullcontext():
        return clean_tiepoints(p.xe1, p.xe2, c, sigmas=sig, method=method, seed=seed)


def run() -> dict:
    _, _, poses, _ = load_kitti()
    cam = kitti_camera(KITTI / "calib.txt")
    res = run_sequence(KITTI / "image_l", cam, track=truth_track(poses), track_file="poses.txt",
                       overlap=1.0, fps=FPS, triplets=False)
    idx = [c.frame.index for c in res.kept]
    colmap = COLMAP_ROUTES if colmap_peer.AVAILABLE else {}
    if not colmap_peer.AVAILABLE:
        print(colmap_peer.MISSING)
    else:
        colmap_cam = colmap_peer.camera(cam.focal_px, cam.cx, cam.cy, cam.width, cam.height)
    rot = {r: [] for r in (PIPELINE, *TM_ROUTES, *colmap)}
    direc = {r: [] for r in rot}
    for k, p in enumerate(res.pairs):
        R_true, b_true = true_relative(poses, idx[k], idx[k + 1])
        ests = {PIPELINE: (p.cleaning.orientation.R, p.cleaning.orientation.b)}
        for name, (method, one, before) in TM_ROUTES.items():
            o = _clean(p, cam.focal_px, method, one, before, seed=k).orientation
            ests[name] = (o.R, o.b)
        for name, thr in colmap.items():
            ests[name] = colmap_pose(p, cam, colmap_cam, thr, seed=k)
        for name, (R, b) in ests.items():
            er, et = (np.nan, np.nan) if R is None else errors_deg(R, b, R_true, b_true)
            rot[name].append(er)
            direc[name].append(et)
    return {
        "pairs": len(res.pairs), "pairs_oriented": sum(p.ok for p in res.pairs),
        "pycolmap": colmap_peer.pycolmap.__version__ if colmap_peer.AVAILABLE else None,
        "median_tiepoints": float(np.median([len(p.matches) for p in res.pairs])),
        "rotation_error_deg": {r: summary(v) for r, v in rot.items()},
        "translation_direction_error_deg": {r: summary(v) for r, v in direc.items()},
        "per_pair": {"rotation_deg": rot, "translation_direction_deg": direc},
    }


def main() -> None:
    if not KITTI.is_dir():
        raise SystemExit(f"KITTI sample not found at {KITTI} (set TMMKIT_SHARED_DATA)")
    res = run()
    OUT.mkdir(exist_ok=True)
    (OUT / "imagery_settings.json").write_text(json.dumps(res, indent=1))
    for r, v in res["rotation_error_deg"].items():
        d = res["translation_direction_error_deg"][r]
        print(f"{r}: rotation median {v['median']:.4f} max {v['max']:.4f}, "
              f"direction median {d['median']:.3f} max {d['max']:.3f} [deg]")


if __name__ == "__main__":
    main()
