"""The odometer scale's course on the Berlin drive, filter by filter (issue 10 item 10): the
filtered k_odo mean and sigma, the ESS and the speed at a few times, and the time of each GNSS
fix after the previous event (the span the UPF's proposal predicts over; docs/filters.md).

Not a test: ``python benchmarks/particle_scale_trace.py [--runs ukf,pf:1000,upf:1000,upf:2000]
[--seed 0]`` (``filter:particles``); writes ``benchmarks/results/particle_scale_trace.json``.
The defaults of ``tmmkit fuse`` otherwise, with the scale state in every filter."""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

import numpy as np

import tmmkit.fusion.pipeline as pipeline
from tmmkit import data
from tmmkit.fusion.config import make_config

TIMES_S = (0, 5, 10, 15, 20, 25, 30, 40, 60, 90, 120, 200, 400)
"""Seconds after the first event at which the trace is reported."""

PARTICLES = {"pf": "n_particles", "upf": "n_particles_upf"}


def trace(filt: str, particles: int | None, seed: int) -> dict:
    """One Berlin run of ``filt``: its filtered scale, ESS and speed at :data:`TIMES_S`."""
    kept = {}
    make = pipeline.make_filter

    def keep(cfg, m):
        f = make(cfg, m)
        run = f.run

        def recorded(*args, **kwargs):
            kept["sequence"] = args[0]
            kept["result"] = run(*args, **kwargs)
            return kept["result"]

        f.run = recorded
        return f

    extra = {PARTICLES[filt]: particles} if particles else {}
    cfg = make_config(gnss=data.path("berlin", "Berlin_Potsdamer_Platz_Input.txt"),
                      reference=data.path("berlin", "Berlin_Potsdamer_Platz_GT.txt"),
                      filter=filt, seed=seed, batch=False, tight=False,
                      self_calibration="scale", **extra)
    pipeline.make_filter = keep
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            run = pipeline.run_fusion(cfg)
    finally:
        pipeline.make_filter = make
    res = kept["result"]
    names = list(res.state_names)
    c, v = names.index("k_odo"), names.index("v")
    t = res.t - res.t[0]
    ess = res.extras.get("ess")
    seq = kept["sequence"]
    fix_kinds = [i for i, mm in enumerate(seq.models) if mm.kind == "position"]
    fixes = np.flatnonzero(np.isin(seq.kind, fix_kinds))
    rows = []
    for T in TIMES_S:
        i = min(int(np.searchsorted(t, T)), t.size - 1)
        w = slice(max(i - 50, 0), i + 1)
        rows.append({"t_s": T, "k_odo": float(res.x[i, c]),
                     "k_odo_std": float(np.sqrt(res.P[i, c, c])), "v": float(res.x[i, v]),
                     "ess_min_last_50": None if ess is None else float(ess[w].min())})
    out = {"filter": filt, "particles": particles, "seed": seed,
           "filtered_rmse": run.evaluation.metrics["filtered"]["delta2d_rmse"],
           "self_calibration": run.info.get("self_calibration"), "trace": rows}
    if fixes.size:
        dt = res.t[fixes[fixes > 0]] - res.t[fixes[fixes > 0] - 1]
        out["fix_after_previous_event_s"] = [float(q) for q in np.percentile(dt, [0, 50, 100])]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="ukf,pf:1000,upf:1000,upf:2000")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path,
                    default=Path(__file__).parent / "results" / "particle_scale_trace.json")
    a = ap.parse_args()
    runs = []
    for item in a.runs.split(","):
        filt, _, n = item.partition(":")
        runs.append(trace(filt, int(n) if n else None, a.seed))
        print(json.dumps({k: runs[-1][k] for k in ("filter", "particles", "filtered_rmse")}),
              flush=True)
    a.out.write_text(json.dumps({"runs": runs}, indent=1) + "\n")


if __name__ == "__main__":
    main()
