"""Benchmark: tmmkit's relative orientation and tie point cleaning against OpenCV's
findEssentialMat + recoverPose (RANSAC, LMEDS, USAC_MAGSAC) on the same points.

1. Synthetic pairs (1920 x 1080, c = 1400 px, 150 tie points, 0.15 px noise) with 0-50 % wrong
   matches (half random, half 8-60 px near misses), three scenes: a facade with relief seen
   sideways, a random scene with a forward base, a planar facade seen sideways. Per method:
   rotation error [deg] against the truth (median, 95th percentile), precision and recall of the
   flagged wrong matches, CPU time per pair [ms].
2. The facade scene (issue 11): the relief facade seen sideways with 30 % wrong matches, 24
   pairs per cell, with the relief of the ``relief`` scene (+-15 % of the 15 m distance) and with
   0.4 m of relief, and two noise models: 0.15 px on every coordinate, or noise that follows a
   simulated keypoint size (:func:`tmmkit.photo.synthetic.with_keypoint_noise`: sizes 2-40 px,
   sigmas from :func:`tmmkit.photo.matching.keypoint_sigmas`), which tmmkit weights by and
   OpenCV cannot. Routes: tmmkit lms+fs / lms+ransac with those sigmas, the same with one
   sigma for all points (the median), lms+ransac with the residuals of its robust stages not
   divided by the relative sigmas (the cleaning before that change), lms+fs / lms+ransac
   without the homography's decompositions in the robust start (the cleaning before the planar
   twin was handled there), OpenCV RANSAC / LMEDS / USAC_MAGSAC (pixels and K, threshold 1 px) and USAC_MAGSAC on normalised coordinates (the
   earlier setup of this benchmark).
3. Real data: 50 consecutive pairs of KITTI odometry (frames 0-50 of kitti-odometry-seq1 in the
   shared data folder: $TMMKIT_SHARED_DATA, else ../shared/data beside the repository), SIFT tie
   points, rotation error against the ground-truth poses.

OpenCV gets pixel coordinates and the camera matrix K with a 1 px threshold, its documented
use; on normalised coordinates with the threshold 1 px / c (this benchmark before issue 11's
peers) USAC_MAGSAC lost most of its accuracy (facade scene: 0.12 vs 0.02 deg), the other
methods are unaffected.

Writes benchmarks/results/relor.json and benchmarks/results/relor.md. Run:
    .venv/bin/python benchmarks/bench_relor.py [--trials 20] [--facade-trials 24] [--no-kitti]
        [--synthetic-without-twins]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from contextlib import contextmanager
from pathlib import Path

import cv2
import numpy as np

from tmmkit.frames.rotations import rotation_angle
from tmmkit.photo import cleaning
from tmmkit.photo.approx import opencv_to_photo
from tmmkit.photo.cleaning import clean_tiepoints
from tmmkit.photo.relor import relative_orientation
from tmmkit.photo.synthetic import add_wrong_matches, synthetic_pair, with_keypoint_noise

OUT = Path(__file__).parent / "results"
ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("TMMKIT_SHARED_DATA") or ROOT.parent / "shared" / "data")
KITTI = SHARED / "kitti-odometry-seq1"
CV_METHODS = {"opencv RANSAC": cv2.RANSAC, "opencv LMEDS": cv2.LMEDS,
              "opencv USAC_MAGSAC": cv2.USAC_MAGSAC}
TM_METHODS = ("lms+fs", "lms+ransac")


def opencv_pose(xe1, xe2, c, method, threshold_px=1.0, normalised=False):
    """findEssentialMat + recoverPose (OpenCV camera, y down) on pixel coordinates with the
    camera matrix K (principal point at 0: xe are from it), or with ``normalised`` on
    normalised coordinates with the threshold threshold_px / c."""
    s = c if normalised else 1.0
    n1 = np.column_stack([xe1[:, 0], -xe1[:, 1]]) / s
    n2 = np.column_stack([xe2[:, 0], -xe2[:, 1]]) / s
    K = np.diag([c / s, c / s, 1.0])
    E, mask = cv2.findEssentialMat(n1, n2, K, method=method, prob=0.999,
                                   threshold=threshold_px / s)
    if E is None or E.shape != (3, 3):
        if E is None:
            return None, None
        E = E[:3]
    _, R, t, _ = cv2.recoverPose(E, n1, n2, K, mask=mask.copy())
    R2, _ = opencv_to_photo(R, t)
    return R2, mask.ravel().astype(bool)


def _timed(f, *args, **kwargs):
    """(f(*args, **kwargs), CPU time [ms])."""
    t = time.process_time()
    out = f(*args, **kwargs)
    return out, (time.process_time() - t) * 1e3


def synthetic(trials: int, n: int = 150):
    rows = []
    scenes = [("relief", "sideways"), ("random", "forward"), ("planar", "sideways")]
    for scene, base in scenes:
        for frac in (0.0, 0.1, 0.2, 0.3, 0.4, 0.5):
            stats = {m: {"err": [], "prec": [], "rec": [], "fa": [], "ms": []}
                     for m in (*TM_METHODS, *CV_METHODS)}
            for k in range(trials):
                pair = synthetic_pair(n, scene=scene, base=base, seed=1000 * k + 7)
                x1, x2, out = add_wrong_matches(pair, frac, seed=1000 * k + 8)
                for m in TM_METHODS:
                    try:
                        r, ms = _timed(clean_tiepoints, x1, x2, pair.c, sigmas=0.15, method=m,
                                       seed=k)
                        R, flag = r.orientation.R, ~r.inliers
                    except Exception:  # a failure counts as a 180 degree error
                        R, flag, ms = None, np.zeros(n, bool), float("nan")
                    _score(stats[m], R, pair.R, flag, out, ms)
                for m, code in CV_METHODS.items():
                    cv2.setRNGSeed(k)
                    (R, inl), ms = _timed(opencv_pose, x1, x2, pair.c, code)
                    _score(stats[m], R, pair.R, ~inl if inl is not None else np.zeros(n, bool),
                           out, ms)
            for m, s in stats.items():
                e = np.array(s["err"])
                rows.append({"scene": f"{scene}/{base}", "wrong_fraction": frac, "method": m,
                             "median_rot_err_deg": float(np.median(e)),
                             "p95_rot_err_deg": float(np.percentile(e, 95)),
                             "precision": float(np.nanmean(s["prec"])) if frac else None,
                             "recall": float(np.nanmean(s["rec"])) if frac else None,
                             "false_alarm_rate": float(np.mean(s["fa"])),
                             "cpu_ms": float(np.nanmedian(s["ms"])), "trials": trials})
                print(rows[-1])
    return rows


def _score(s, R, R_true, flag, out, ms):
    s["err"].append(180.0 if R is None else float(np.degrees(rotation_angle(R.T @ R_true))))
    tp = np.sum(flag & out)
    s["prec"].append(tp / flag.sum() if flag.sum() and out.any() else np.nan)
    s["rec"].append(tp / out.sum() if out.sum() else np.nan)
    s["fa"].append(np.sum(flag & ~out) / max(np.sum(~out), 1))
    s["ms"].append(ms)


FACADE_WRONG = 0.3
FACADE_CELLS = {  # (relief_m: None = the relief scene's +-15 %, keypoint-size noise)
    "relief +-15 %, 0.15 px": (None, False),
    "relief +-15 %, keypoint sigmas": (None, True),
    "relief 0.4 m, 0.15 px": (0.4, False),
    "relief 0.4 m, keypoint sigmas": (0.4, True),
}


@contextmanager
def unnormalised_cleaning():
    """The cleaning with its robust stages on plain pixel residuals (before relative_sigmas)."""
    keep = cleaning.relative_sigmas
    cleaning.relative_sigmas = lambda sig: np.ones(len(sig))
    try:
        yield
    finally:
        cleaning.relative_sigmas = keep


@contextmanager
def without_planar_twins():
    """The cleaning without the homography's decompositions in its robust start (before the
    planar twin was handled there)."""
    keep = cleaning.homography_candidates
    cleaning.homography_candidates = lambda H, c: []
    try:
        yield
    finally:
        cleaning.homography_candidates = keep


def facade(trials: int, n: int = 150, sigma_px: float = 0.15) -> list[dict]:
    """The facade scene of issue 11 (module docstring, 2.): per cell and route the rotation
    errors [deg] of every pair, their median, RMS and max."""
    rows = []
    for cell, (relief_m, keypoint) in FACADE_CELLS.items():
        err: dict[str, list[float]] = {}

        def add(route, R, R_true, err=err):
            err.setdefault(route, []).append(
                180.0 if R is None else float(np.degrees(rotation_angle(R.T @ R_true))))

        for k in range(trials):
            pair = synthetic_pair(n, scene="relief", base="sideways", relief_m=relief_m,
                                  seed=1000 * k + 7)
            sig = sigma_px
            if keypoint:
                pair, sig = with_keypoint_noise(pair, seed=1000 * k + 9)
            x1, x2, _ = add_wrong_matches(pair, FACADE_WRONG, seed=1000 * k + 8)
            routes = {f"tmmkit {m}": (m, sig) for m in TM_METHODS}
            if keypoint:
                routes |= {f"tmmkit {m}, one sigma (median)": (m, float(np.median(sig)))
                           for m in TM_METHODS}
            for route, (m, s) in routes.items():
                add(route, clean_tiepoints(x1, x2, pair.c, sigmas=s, method=m,
                                           seed=k).orientation.R, pair.R)
            with without_planar_twins():
                for m in TM_METHODS:
                    r = clean_tiepoints(x1, x2, pair.c, sigmas=sig, method=m, seed=k)
                    add(f"tmmkit {m}, without the planar twins (before)", r.orientation.R,
                        pair.R)
            if keypoint:
                with unnormalised_cleaning():
                    r = clean_tiepoints(x1, x2, pair.c, sigmas=sig, method="lms+ransac", seed=k)
                add("tmmkit lms+ransac, residuals not normalised (before)", r.orientation.R,
                    pair.R)
            for m, code in CV_METHODS.items():
                cv2.setRNGSeed(k)
                add(m, opencv_pose(x1, x2, pair.c, code)[0], pair.R)
            cv2.setRNGSeed(k)
            add("opencv USAC_MAGSAC, normalised coordinates (before)",
                opencv_pose(x1, x2, pair.c, cv2.USAC_MAGSAC, normalised=True)[0], pair.R)
        for route, e in err.items():
            a = np.array(e)
            rows.append({"cell": cell, "wrong_fraction": FACADE_WRONG, "route": route,
                         "pairs": trials, "median_rot_err_deg": float(np.median(a)),
                         "rms_rot_err_deg": float(np.sqrt(np.mean(a**2))),
                         "max_rot_err_deg": float(a.max()), "rot_err_deg": e})
            print({k: v for k, v in rows[-1].items() if k != "rot_err_deg"})
    return rows


def no_outlier_timing(reps: int = 200):
    pair = synthetic_pair(150, scene="relief", base="sideways", seed=3)
    relative_orientation(pair.xe1, pair.xe2, pair.c, sigmas=0.15)
    res = {}
    for name, kw in (("auto start", {}), ("warm start", {"start": (pair.R, pair.b)})):
        ts = []
        for _ in range(reps):
            t = time.process_time()
            relative_orientation(pair.xe1, pair.xe2, pair.c, sigmas=0.15, **kw)
            ts.append((time.process_time() - t) * 1e3)
        res[name] = {"median_ms": float(np.median(ts)), "min_ms": float(np.min(ts))}
    x1, x2, _ = add_wrong_matches(pair, 0.3, seed=4)
    for m in ("lms+fs", "lms+ransac"):
        ts = []
        for _ in range(30):
            t = time.process_time()
            clean_tiepoints(x1, x2, pair.c, sigmas=0.15, method=m)
            ts.append((time.process_time() - t) * 1e3)
        res[f"cleaning {m}, 30 % wrong"] = {"median_ms": float(np.median(ts)),
                                            "min_ms": float(np.min(ts))}
    return res


def kitti():
    from tmmkit.photo.matching import match_images

    P = np.loadtxt(KITTI / "calib.txt")[0].reshape(3, 4)
    f, cx, cy = P[0, 0], P[0, 2], P[1, 2]
    poses = np.loadtxt(KITTI / "poses.txt").reshape(-1, 3, 4)
    S = np.diag([1.0, -1.0, -1.0])
    imgs = sorted((KITTI / "image_l").glob("*.png"))
    errs = {m: [] for m in (*TM_METHODS, *CV_METHODS, "tmmkit no cleaning")}
    times = {m: [] for m in errs}
    n_tp = []
    for i in range(len(imgs) - 1):
        a = cv2.imread(str(imgs[i]), cv2.IMREAD_GRAYSCALE)
        b = cv2.imread(str(imgs[i + 1]), cv2.IMREAD_GRAYSCALE)
        uv1, uv2 = match_images(a, b, detector="sift")
        n_tp.append(len(uv1))
        xe1 = np.column_stack([uv1[:, 0] - cx, cy - uv1[:, 1]])
        xe2 = np.column_stack([uv2[:, 0] - cx, cy - uv2[:, 1]])
        Ri, Rj = poses[i][:, :3], poses[i + 1][:, :3]
        R_true = S @ (Rj.T @ Ri).T @ S  # common convention (frame 2 into frame 1)
        for m in TM_METHODS:
            r, ms = _timed(clean_tiepoints, xe1, xe2, f, sigmas=0.5, method=m)
            errs[m].append(float(np.degrees(rotation_angle(r.orientation.R.T @ R_true))))
            times[m].append(ms)
        try:
            r, ms = _timed(relative_orientation, xe1, xe2, f, sigmas=0.5)
            errs["tmmkit no cleaning"].append(float(np.degrees(rotation_angle(r.R.T @ R_true))))
        except Exception:
            errs["tmmkit no cleaning"].append(180.0)
            ms = float("nan")
        times["tmmkit no cleaning"].append(ms)
        for m, code in CV_METHODS.items():
            cv2.setRNGSeed(i)
            (R, _), ms = _timed(opencv_pose, xe1, xe2, f, code)
            errs[m].append(180.0 if R is None else
                           float(np.degrees(rotation_angle(R.T @ R_true))))
            times[m].append(ms)
    return {m: {"median_rot_err_deg": float(np.median(e)), "mean_rot_err_deg": float(np.mean(e)),
                "p90_rot_err_deg": float(np.percentile(e, 90)),
                "cpu_ms": float(np.nanmedian(times[m]))} for m, e in errs.items()} | {
        "pairs": len(imgs) - 1, "median_tiepoints": float(np.median(n_tp))}


def markdown(res) -> str:
    out = ["# Relative orientation benchmark (generated by benchmarks/bench_relor.py)", ""]
    if res.get("facade"):
        out += [f"## Facade scene, {100 * FACADE_WRONG:.0f} % wrong matches "
                f"({res['facade'][0]['pairs']} pairs per cell), rotation error [deg]", "",
                "| cell | route | median | RMS | max |", "|---|---|---|---|---|"]
        out += [f"| {r['cell']} | {r['route']} | {r['median_rot_err_deg']:.4f} | "
                f"{r['rms_rot_err_deg']:.4f} | {r['max_rot_err_deg']:.4f} |"
                for r in res["facade"]]
        out.append("")
    out += ["## Per-pair cost, 150 tie points (CPU ms, median / min)", "",
            "| case | median | min |", "|---|---|---|"]
    out += [f"| {k} | {v['median_ms']:.2f} | {v['min_ms']:.2f} |" for k, v in res["timing"].items()]
    out += ["", "## Synthetic pairs, 150 tie points, 0.15 px noise "
            f"({res['synthetic'][0]['trials']} trials per cell)", "",
            "| scene | wrong | method | median rot err [deg] | p95 [deg] | precision | recall |"
            " false alarms | CPU ms |", "|---|---|---|---|---|---|---|---|---|"]
    for r in res["synthetic"]:
        pr = "-" if r["precision"] is None else f"{r['precision']:.3f}"
        rc = "-" if r["recall"] is None else f"{r['recall']:.3f}"
        out.append(f"| {r['scene']} | {100 * r['wrong_fraction']:.0f} % | {r['method']} | "
                   f"{r['median_rot_err_deg']:.4f} | {r['p95_rot_err_deg']:.4f} | "
                   f"{pr} | {rc} | {100 * r['false_alarm_rate']:.1f} % | {r['cpu_ms']:.1f} |")
    if res.get("kitti"):
        k = res["kitti"]
        out += ["", f"## KITTI odometry, {k['pairs']} consecutive pairs, SIFT tie points "
                f"(median {k['median_tiepoints']:.0f} per pair)", "",
                "| method | median rot err [deg] | mean [deg] | p90 [deg] | CPU ms |",
                "|---|---|---|---|---|"]
        for m, v in k.items():
            if isinstance(v, dict):
                out.append(f"| {m} | {v['median_rot_err_deg']:.4f} | {v['mean_rot_err_deg']:.4f} | "
                           f"{v['p90_rot_err_deg']:.4f} | {v['cpu_ms']:.1f} |")
    return "\n".join(out) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--facade-trials", type=int, default=24)
    ap.add_argument("--no-kitti", action="store_true")
    ap.add_argument("--synthetic-without-twins", action="store_true",
                    help="also the synthetic table without the planar twins (the cleaning "
                         "before they were handled), same run")
    args = ap.parse_args()
    if not args.no_kitti and not KITTI.exists():
        print(f"KITTI sample not found at {KITTI} (set TMMKIT_SHARED_DATA): its part is skipped")
    res = {"timing": no_outlier_timing(), "facade": facade(args.facade_trials),
           "synthetic": synthetic(args.trials),
           "kitti": None if args.no_kitti or not KITTI.exists() else kitti(),
           "opencv": cv2.__version__}
    if args.synthetic_without_twins:
        with without_planar_twins():
            res["synthetic_without_planar_twins"] = synthetic(args.trials)
    OUT.mkdir(exist_ok=True)
    (OUT / "relor.json").write_text(json.dumps(res, indent=1))
    (OUT / "relor.md").write_text(markdown(res))
    print(markdown(res))


if __name__ == "__main__":
    main()
