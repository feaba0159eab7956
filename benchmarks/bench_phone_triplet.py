"""Benchmark: issue 11's phone-photo triplet reproduced by simulation with known truth.

The real case (issue 11, "a third finding"): three phone photos of a street, 3264 x 2448 px,
Brown k1 = 0.089, k2 = -0.232, 635 / 628 / 252 SIFT matches for the pairs 1-2, 2-3, 1-3, the
points undistorted with OpenCV; loop closure angle(R12 R23 R13') 1.35 deg with tmmkit lms+fs,
1.04 deg with lms+ransac, 0.20 / 0.72 / 0.82 deg with OpenCV LMEDS / RANSAC / USAC_MAGSAC.

Reproduction (benchmarks/street_scene.py): a textured street (building fronts at 12-17 m with
side walls between different setbacks, parked cars, the ground) rendered by ray casting into
three 3264 x 2448 photos, c = 2900 px, with that distortion, blur, sensor noise and JPEG
(quality 88), from a person walking 2.5-4.5 m per shot along the street and turning 10-20 deg
per shot (pair 1-3: 5-9 m and 20-40 deg: wide, with few matches). Per seed a new street and
walk. Then as in the real case: SIFT (tmmkit.photo.matching: 4000 features, brute force, ratio
0.8, mutual check) on the distorted photos, the points undistorted with OpenCV's
``undistortPoints`` (its default: 5 fixed-point iterations), and on the same points per pair:

- ``tmmkit lms+fs`` / ``tmmkit lms+ransac``: :func:`tmmkit.photo.cleaning.clean_tiepoints` with
  the keypoint sigmas of :func:`tmmkit.photo.matching.keypoint_sigmas` (the library path of
  ``tmmkit imagery sequence``, :func:`tmmkit.imagery.sequence._orient`);
- ``opencv LMEDS / RANSAC / USAC_MAGSAC``: findEssentialMat (pixels and K, threshold 1 px,
  prob 0.999, OpenCV's RNG seeded) + recoverPose (benchmarks/bench_relor.py's ``opencv_pose``).

Figures per route: the rotation error angle(R_est' R_true) [deg] of each pair and the loop
closure angle(R12 R23 R13') [deg] (tmmkit's convention: R2 maps image-2 vectors into the
image-1 frame; the truth closes to 1e-15). The variants (``--variants``) change one thing at a
time on the same points: the image sigmas (equal 1 px instead of the keypoint sigmas), the
cleaning's cutoff (2.0 / 3.5 instead of 2.5), the base parametrisation (bx fixed; symmetric),
every pair thinned at random to the real counts 635 / 628 / 252, the points undistorted exactly instead
of with OpenCV's 5 iterations; and, beyond the issue's list, a wrong camera model (principal
distance 3 % too long, k1 k2 20 % too weak, the distortion ignored).

The rendered photos' matches are cached in $TMPDIR/phone_triplet (npz per seed). Writes
benchmarks/results/phone_triplet.json. Run (CPU: ~40 s per seed to render and match, cached
after the first run; ~2 s per seed to orient):
    nice -n 10 .venv/bin/python benchmarks/bench_phone_triplet.py [--seeds 0-7] [--variants]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import street_scene as ss
from bench_relor import opencv_pose

from tmmkit.frames.rotations import rotation_angle
from tmmkit.imagery.sequence import loop_closure_deg
from tmmkit.photo.cleaning import clean_tiepoints
from tmmkit.photo.matching import detect_features, keypoint_sigmas, match_features

OUT = Path(__file__).parent / "results"
CACHE = Path(tempfile.gettempdir()) / "phone_triplet"
PAIRS = ((0, 1), (1, 2), (0, 2))
PAIR_NAMES = ("1-2", "2-3", "1-3")
CV_ROUTES = {"opencv LMEDS": cv2.LMEDS, "opencv RANSAC": cv2.RANSAC,
             "opencv USAC_MAGSAC": cv2.USAC_MAGSAC}
REAL_MATCHES = {"1-2": 635, "2-3": 628, "1-3": 252}
"""The real triplet's match counts (issue 11)."""


def deg(R: np.ndarray) -> float:
    return float(np.degrees(rotation_angle(R)))


def photo_matches(seed: int, walk: str = "converging") -> dict:
    """Render the seed's street and walk, detect and match (cached): per pair the distorted
    pixels, the keypoint sizes, OpenCV's undistorted pixels (default criteria) and the exact
    ones, and the true relative orientations."""
    CACHE.mkdir(exist_ok=True)
    path = CACHE / f"{walk}_seed{seed}_v2.npz"
    shots = ss.walk(seed, walk)
    if not path.exists():
        scene = ss.make_scene(seed)
        rng = np.random.default_rng(seed + 1)
        feats = [detect_features(ss.render(scene, s, rng)) for s in shots]
        arrays = {}
        for name, (i, j) in zip(PAIR_NAMES, PAIRS, strict=True):
            m = match_features(feats[i], feats[j])
            arrays[f"{name}_uv1"], arrays[f"{name}_uv2"] = m.uv1, m.uv2
            arrays[f"{name}_s1"], arrays[f"{name}_s2"] = m.size1, m.size2
        tmp = path.with_suffix(".tmp.npz")
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
    data = dict(np.load(path))
    K, dist = shots[0].K, shots[0].dist
    f = K[0, 0]
    exact = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
    out = {"f": f, "K": K, "dist": dist, "pairs": {}}
    for name, (i, j) in zip(PAIR_NAMES, PAIRS, strict=True):
        p = {"s1": data[f"{name}_s1"], "s2": data[f"{name}_s2"],
             "truth": ss.true_relative(shots[i], shots[j])}
        p["uv1"], p["uv2"] = data[f"{name}_uv1"], data[f"{name}_uv2"]
        for key, crit in (("cv", None), ("exact", exact)):
            for k in (1, 2):
                uv = data[f"{name}_uv{k}"].reshape(-1, 1, 2)
                n = cv2.undistortPoints(uv, K, dist, None, None, None, crit).reshape(-1, 2) \
                    if crit is not None else cv2.undistortPoints(uv, K, dist).reshape(-1, 2)
                p[f"{key}{k}"] = np.column_stack([f * n[:, 0], -f * n[:, 1]])  # xi, eta (y up)
        # correctness of a match: its exact undistorted points against the true epipolar line
        R, b = p["truth"]
        v1 = np.column_stack([p["exact1"], np.full(len(p["exact1"]), -f)])
        v2 = np.column_stack([p["exact2"], np.full(len(p["exact2"]), -f)])
        E = np.cross(np.eye(3), b) @ R  # g = v1' [b]x R v2
        g = np.einsum("ij,jk,ik->i", v1, E, v2)
        l1 = v2 @ E.T  # the epipolar line of v2 in image 1 (g = v1 . l1)
        p["true_epi_px"] = np.abs(g) / np.hypot(l1[:, 0], l1[:, 1])
        out["pairs"][name] = p
    return out


def orient(route: str, xe1, xe2, f, s1, s2, seed: int, variant: str = "") -> np.ndarray | None:
    """R2 of a route on the given points (None when it fails)."""
    if route in CV_ROUTES:
        cv2.setRNGSeed(seed)
        return opencv_pose(xe1, xe2, f, CV_ROUTES[route])[0]
    kw = {}
    sig = keypoint_sigmas(s1, s2)
    if variant == "sigma 1 px":
        sig = np.ones((len(xe1), 4))
    elif variant.startswith("cutoff"):
        kw["cutoff"] = float(variant.split()[1])
    method = route.split()[1]
    try:
        c = clean_tiepoints(xe1, xe2, f, sigmas=sig, method=method, seed=seed, **kw)
    except Exception as e:  # a route that fails is reported, not fatal
        print(f"  {route} {variant}: {e}")
        return None
    if variant in ("bx fixed", "symmetric"):
        from tmmkit.photo.relor import relative_orientation

        inl = c.inliers
        model = "symmetric" if variant == "symmetric" else "asymmetric"
        fixed = "bx" if variant == "bx fixed" else "auto"
        ro = relative_orientation(xe1[inl], xe2[inl], f, sigmas=sig[inl], model=model,
                                  fixed_axis=fixed, start=(c.orientation.R, c.orientation.b))
        return ro.R
    return c.orientation.R


TM_ROUTES = ("tmmkit lms+fs", "tmmkit lms+ransac")
CALIBRATION_ERRORS = {
    "focal +3 %": lambda f, dist: (1.03 * f, dist),
    "k1 k2 -20 %": lambda f, dist: (f, 0.8 * dist),
    "distortion ignored": lambda f, dist: (f, 0.0 * dist),
}
"""Wrong camera models (not in the real case's description; what a phone's calibration may
get wrong): the principal distance 3 % too long, the distortion 20 % too weak, none."""


def _undistort(uv: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """(xi, eta) [px, y up] of distorted pixels through OpenCV's default undistortPoints."""
    n = cv2.undistortPoints(uv.reshape(-1, 1, 2), K, dist).reshape(-1, 2)
    return np.column_stack([K[0, 0] * n[:, 0], -K[0, 0] * n[:, 1]])
VARIANTS = ("", "sigma 1 px", "cutoff 2.0", "cutoff 3.5", "bx fixed", "symmetric",
            "real match counts", "exact undistortion", *CALIBRATION_ERRORS)


def run_seed(seed: int, variants: tuple[str, ...], walk: str = "converging") -> dict:
    d = photo_matches(seed, walk)
    f = d["f"]
    res = {"n_matches": {k: len(p["cv1"]) for k, p in d["pairs"].items()},
           "wrong_matches_over_3px": {k: int(np.sum(p["true_epi_px"] > 3.0))
                                      for k, p in d["pairs"].items()},
           "true_rotation_deg": {k: deg(p["truth"][0]) for k, p in d["pairs"].items()},
           "base_m": {k: float(np.linalg.norm(p["truth"][1])) for k, p in d["pairs"].items()},
           "opencv_undistortion_max_error_px": float(max(
               np.max(np.abs(p[f"cv{q}"] - p[f"exact{q}"])) for p in d["pairs"].values()
               for q in (1, 2))),
           "truth_loop_closure_deg": loop_closure_deg(*(d["pairs"][k]["truth"][0]
                                                        for k in PAIR_NAMES)),
           "routes": {}}
    routes = [(r, "") for r in (*TM_ROUTES, *CV_ROUTES)]
    routes += [(r, v) for v in variants if v for r in TM_ROUTES]
    routes += [(r, v) for v in variants
               if v in ("real match counts", "exact undistortion", *CALIBRATION_ERRORS)
               for r in CV_ROUTES]
    for route, variant in routes:
        Rs, errs, cpu = {}, {}, 0.0
        for k, (name, p) in enumerate(d["pairs"].items()):
            pts = "exact" if variant == "exact undistortion" else "cv"
            xe1, xe2, s1, s2 = p[f"{pts}1"], p[f"{pts}2"], p["s1"], p["s2"]
            fr = f
            if variant in CALIBRATION_ERRORS:  # the points through a wrong camera model
                fr, dist = CALIBRATION_ERRORS[variant](f, d["dist"])
                Kr = d["K"].copy()
                Kr[0, 0] = Kr[1, 1] = fr
                xe1, xe2 = (_undistort(p[f"uv{q}"], Kr, dist) for q in (1, 2))
            if variant == "real match counts" and len(xe1) > REAL_MATCHES[name]:
                keep = np.sort(np.random.default_rng(seed).choice(len(xe1), REAL_MATCHES[name],
                                                                  replace=False))
                xe1, xe2, s1, s2 = xe1[keep], xe2[keep], s1[keep], s2[keep]
            t0 = time.process_time()
            R = orient(route, xe1, xe2, fr, s1, s2, 1000 * seed + k, variant)
            cpu += time.process_time() - t0
            Rs[name] = R
            errs[name] = float("nan") if R is None else deg(R.T @ p["truth"][0])
        lc = (loop_closure_deg(Rs["1-2"], Rs["2-3"], Rs["1-3"])
              if all(R is not None for R in Rs.values()) else float("nan"))
        key = route + (f" [{variant}]" if variant else "")
        res["routes"][key] = {"rotation_error_deg": errs, "loop_closure_deg": lc, "cpu_s": cpu}
    return res


def run_thinned(seeds: list[int], draws: int, walk: str = "converging") -> dict:
    """The main routes on ``draws`` random thinnings per seed of every pair to the real match
    counts (:data:`REAL_MATCHES`): loop closures and rotation errors over seeds x draws."""
    routes = (*TM_ROUTES, *CV_ROUTES)
    lc = {r: [] for r in routes}
    err = {r: [] for r in routes}
    cpu = {r: 0.0 for r in routes}
    for seed in seeds:
        d = photo_matches(seed, walk)
        f = d["f"]
        for k in range(draws):
            rng = np.random.default_rng([seed, k])
            picks = {name: np.sort(rng.choice(len(p["cv1"]), min(len(p["cv1"]), REAL_MATCHES[name]),
                                              replace=False))
                     for name, p in d["pairs"].items()}
            for route in routes:
                Rs = {}
                for j, (name, p) in enumerate(d["pairs"].items()):
                    q = picks[name]
                    t0 = time.process_time()
                    R = orient(route, p["cv1"][q], p["cv2"][q], f, p["s1"][q], p["s2"][q],
                               1000 * seed + 10 * k + j)
                    cpu[route] += time.process_time() - t0
                    Rs[name] = R
                    err[route].append(float("nan") if R is None else deg(R.T @ p["truth"][0]))
                lc[route].append(loop_closure_deg(Rs["1-2"], Rs["2-3"], Rs["1-3"])
                                 if all(R is not None for R in Rs.values()) else float("nan"))
    out = {}
    for r in routes:
        a, e = np.array(lc[r]), np.array(err[r])
        out[r] = {"triplets": len(a), "loop_closure_median_deg": float(np.nanmedian(a)),
                  "loop_closure_p90_deg": float(np.nanpercentile(a, 90)),
                  "loop_closure_max_deg": float(np.nanmax(a)),
                  "loop_closures_over_0.2_deg": int(np.sum(a > 0.2)),
                  "rotation_error_median_deg": float(np.nanmedian(e)),
                  "rotation_error_max_deg": float(np.nanmax(e)),
                  "failures": int(np.sum(np.isnan(a))), "cpu_s": cpu[r]}
    return out


def summarise(per_seed: dict) -> dict:
    keys = next(iter(per_seed.values()))["routes"].keys()
    out = {}
    for k in keys:
        lc = np.array([s["routes"][k]["loop_closure_deg"] for s in per_seed.values()])
        e = np.array([[s["routes"][k]["rotation_error_deg"][p] for p in PAIR_NAMES]
                      for s in per_seed.values()])
        out[k] = {"loop_closure_median_deg": float(np.nanmedian(lc)),
                  "loop_closure_max_deg": float(np.nanmax(lc)),
                  "rotation_error_median_deg": {p: float(np.nanmedian(e[:, i]))
                                                for i, p in enumerate(PAIR_NAMES)},
                  "rotation_error_max_deg": float(np.nanmax(e)),
                  "failures": int(np.sum(np.isnan(lc)))}
    return out


def table(summary: dict) -> str:
    lines = ["| route | loop closure median / max [deg] | rotation error median 1-2 / 2-3 / 1-3 "
             "[deg] | max [deg] |", "|---|---|---|---|"]
    for k, s in summary.items():
        e = s["rotation_error_median_deg"]
        lines.append(f"| {k} | {s['loop_closure_median_deg']:.3f} / "
                     f"{s['loop_closure_max_deg']:.3f} | {e['1-2']:.3f} / {e['2-3']:.3f} / "
                     f"{e['1-3']:.3f} | {s['rotation_error_max_deg']:.3f} |")
    return "\n".join(lines)


def _seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-7")
    ap.add_argument("--variants", action="store_true")
    ap.add_argument("--walk", default="converging", choices=list(ss.WALKS))
    ap.add_argument("--thin-draws", type=int, default=0,
                    help="also run the main routes on this many random thinnings per seed to "
                         "the real match counts")
    ap.add_argument("--out", default=str(OUT / "phone_triplet.json"))
    a = ap.parse_args()
    variants = VARIANTS if a.variants else ("",)
    per_seed = {}
    for seed in _seeds(a.seeds):
        t0 = time.process_time()
        per_seed[seed] = run_seed(seed, variants, a.walk)
        r = per_seed[seed]
        print(f"seed {seed}: matches {r['n_matches']}, wrong > 3 px "
              f"{r['wrong_matches_over_3px']}, truth closes to "
              f"{r['truth_loop_closure_deg']:.1e} deg, OpenCV's undistortion off by up to "
              f"{r['opencv_undistortion_max_error_px']:.1e} px, CPU {time.process_time() - t0:.0f} s")
        for k, v in r["routes"].items():
            e = v["rotation_error_deg"]
            print(f"  {k:45s} LC {v['loop_closure_deg']:.3f}  err {e['1-2']:.3f} "
                  f"{e['2-3']:.3f} {e['1-3']:.3f}")
    summary = summarise(per_seed)
    print(table(summary))
    thinned = None
    if a.thin_draws:
        thinned = run_thinned(list(per_seed), a.thin_draws, a.walk)
        print(f"thinned to {REAL_MATCHES} matches, {a.thin_draws} draws per seed:")
        for r, v in thinned.items():
            print(f"  {r:22s} LC median {v['loop_closure_median_deg']:.3f} p90 "
                  f"{v['loop_closure_p90_deg']:.3f} max {v['loop_closure_max_deg']:.3f} "
                  f"(> 0.2 deg: {v['loop_closures_over_0.2_deg']} of {v['triplets']}), "
                  f"rotation error median {v['rotation_error_median_deg']:.3f} max "
                  f"{v['rotation_error_max_deg']:.3f}, CPU {v['cpu_s']:.1f} s")
    out = {"utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()), "walk": a.walk,
           "seeds": list(per_seed),
           "summary": summary, "thinned": thinned, "per_seed": {str(k): v for k, v in per_seed.items()}}
    Path(a.out).write_text(json.dumps(out, indent=1))
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
