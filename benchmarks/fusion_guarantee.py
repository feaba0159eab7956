"""The fusion's guarantee on simulated drives: is the default solution ever worse than the fixes?

Each cell of a grid (receiver quality x odometer scale error x yaw rate x rates) is a simulated
drive (:mod:`tmmkit.simulate.drive`, seeded by the cell) written to the generic CSV formats and
run through ``tmmkit.fusion.pipeline.run_fusion`` with the defaults of ``tmmkit fuse``. Reported
per cell: the fixes' 2D RMSE against the truth, the filtered and smoothed 2D RMSE, their ratios
to the fixes', and the mean 2D NEES of the smoothed solution with its own sigma_e, sigma_n
(2 for a consistent filter; the 95 % band of a mean over N epochs is about 2 +- 2.8/sqrt(N_eff)).

Usage: python benchmarks/fusion_guarantee.py [--quick] [--duration S] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import itertools
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from tmmkit.fusion.config import make_config
from tmmkit.fusion.pipeline import run_fusion
from tmmkit.simulate.drive import DriveSpec, simulate_drive

QUALITY = {  # name: (white, correlated, tau, bursts per min)
    "0.3m": (0.2, 0.2, 5.0, 0.0),
    "1.5m": (0.5, 1.4, 10.0, 0.0),
    "5m": (2.0, 4.5, 20.0, 0.5),
    "30m": (10.0, 25.0, 30.0, 1.0),
}


def run_cell(quality: str, scale_error: float, yaw: bool, gnss_hz: float, odo_hz: float,
             duration: float, seed: int) -> dict:
    white, corr, tau, bursts = QUALITY[quality]
    spec = DriveSpec(duration=duration, gnss_rate=gnss_hz, odometer_rate=odo_hz,
                     gnss_white=white, gnss_correlated=corr, gnss_tau=tau,
                     bursts_per_min=bursts, speed_scale_error=scale_error, yaw_rate=yaw,
                     seed=seed)
    drive = simulate_drive(spec)
    with tempfile.TemporaryDirectory() as d:
        paths = drive.write(d)
        t0 = time.perf_counter()
        run = run_fusion(make_config(gnss=paths["gnss"], odometer=paths["odometer"],
                                     reference=paths["reference"]))
        seconds = time.perf_counter() - t0
    m = run.evaluation.metrics
    sm = run.solutions.get("smoothed")
    nees = None
    if sm is not None and sm.sigma_e is not None:
        te, tn = drive.truth_at(sm.t)
        nees = float(np.mean(((sm.e - te) / sm.sigma_e) ** 2 + ((sm.n - tn) / sm.sigma_n) ** 2))
    fixes = drive.gnss_rmse()
    out = {
        "quality": quality, "scale_error": scale_error, "yaw_rate": yaw, "gnss_hz": gnss_hz,
        "odometer_hz": odo_hz, "duration_s": duration, "seed": seed,
        "fixes_rmse": fixes,
        "filtered_rmse": m["filtered"]["delta2d_rmse"],
        "smoothed_rmse": m.get("smoothed", {}).get("delta2d_rmse"),
        "smoothed_nees2d": nees, "seconds": seconds,
        "model": run.info["model"], "filter": run.info["filter"],
    }
    out["filtered_ratio"] = out["filtered_rmse"] / fixes
    out["smoothed_ratio"] = out["smoothed_rmse"] / fixes if out["smoothed_rmse"] else None
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="GNSS 10 Hz / odometer 100 Hz only, scale errors 0 and 3 %%")
    ap.add_argument("--duration", type=float, default=300.0, help="drive length [s]")
    ap.add_argument("--out", default="benchmarks/results/fusion_guarantee.json")
    a = ap.parse_args()
    scales = (0.0, 0.03) if a.quick else (0.0, 0.01, 0.03, 0.05)
    rates = ((10.0, 100.0),) if a.quick else ((1.0, 10.0), (1.0, 100.0), (10.0, 10.0),
                                              (10.0, 100.0))
    cells = []
    grid = itertools.product(QUALITY, scales, (True, False), rates)
    for k, (q, s, y, (g, o)) in enumerate(grid):
        c = run_cell(q, s, y, g, o, a.duration, seed=1000 + k)
        cells.append(c)
        print(f"{q:>5} scale {s:+.2f} yaw {'y' if y else 'n'} {g:4.0f}/{o:4.0f} Hz: fixes "
              f"{c['fixes_rmse']:6.2f}  filtered {c['filtered_rmse']:6.2f} "
              f"({c['filtered_ratio']:.2f})  smoothed {c['smoothed_rmse']:6.2f} "
              f"({c['smoothed_ratio']:.2f})  NEES {c['smoothed_nees2d']:.1f}", flush=True)
    Path(a.out).write_text(json.dumps({"cells": cells}, indent=1) + "\n")
    bad = [c for c in cells if c["smoothed_ratio"] > 1 or c["filtered_ratio"] > 1]
    print(f"{len(bad)} of {len(cells)} cells worse than the fixes; written to {a.out}")


if __name__ == "__main__":
    main()
