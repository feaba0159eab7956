"""Speed and accuracy of tmmkit's Forward Search (FSR rules) for n = 1e3, 1e4, 1e5, p = 5.

Regression with p = 5 unknowns (intercept + 4 N(0, 1) regressors, e ~ N(0, 1), seed 1); the first
5 % of responses are shifted by +8. The whole search is timed (LMS start with 1000 elemental
subsets, n - p incremental steps, envelopes of every step and the two-stage signal rule), as CPU
time of the process (one BLAS thread: the figure does not depend on what else the machine runs)
and as wall time, best of ``--reps``. Targets (issue 13): n = 1e4 under 2 s, n = 1e5 under 30 s.
Also reported: the signal and stop sizes, recall and false-alarm rate of the planted outliers.

``--baseline SRC`` also times the same cases with another tmmkit source tree (e.g. the main
branch's ``src``: the search before the compiled candidate lists) in a subprocess of the same
run, so that the ratio is measured on the same machine state; ``--baseline-max-n`` bounds the n
given to it (its cost grows as n^2).

Run: ``OPENBLAS_NUM_THREADS=1 python benchmarks/bench_forward_search.py [--reps 1]``; writes
``benchmarks/results/forward_search.json`` and ``docs/figures/forward_search_scaling.png``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

HERE = Path(__file__).resolve().parent
SIZES = (1_000, 10_000, 100_000)
OUTLIER_SHIFT = 8.0
OUTLIER_FRACTION = 0.05


def planted(n: int) -> tuple[np.ndarray, np.ndarray, int]:
    """The benchmark's regression (module docstring): design, response, number of outliers."""
    rng = np.random.default_rng(1)
    A = np.column_stack([np.ones(n), rng.normal(size=(n, 4))])
    y = A @ np.array([1.0, 2.0, -1.0, 0.5, 3.0]) + rng.normal(size=n)
    k = int(OUTLIER_FRACTION * n)
    y[:k] += OUTLIER_SHIFT
    return A, y, k


def run_case(n: int, reps: int) -> dict:
    """Time the search on the planted case of size n (in this process's tmmkit)."""
    from tmmkit.robust.forward_search import forward_search

    A, y, k = planted(n)
    forward_search(*planted(200)[:2])  # compiled kernels loaded (or compiled) before timing
    cpu, wall = [], []
    for _ in range(reps):
        t, c = time.perf_counter(), time.process_time()
        r = forward_search(A, y)
        cpu.append(time.process_time() - c)
        wall.append(time.perf_counter() - t)
    # a baseline tree from before RobustResult.details kept these in a dict, RobustResult.extras
    d = r.details if hasattr(r, "details") else SimpleNamespace(**r.extras)
    return {
        "n": n,
        "p": 5,
        "cpu_s_best": min(cpu),
        "wall_s_best": min(wall),
        "cpu_s": cpu,
        "wall_s": wall,
        "signal_m": d.signal_m,
        "stop_m": d.stop_m,
        "n_outliers": int(r.outliers.sum()),
        "recall": float(r.outliers[:k].mean()),
        "false_alarm_rate": float(r.outliers[k:].mean()),
        "reason": d.reason,
    }


def baseline(src: str, n: int, reps: int) -> dict:
    """:func:`run_case` with the tmmkit of the source tree ``src``, in a subprocess."""
    env = dict(os.environ, PYTHONPATH=str(src))
    code = (f"import sys, json; sys.path.insert(0, {str(HERE)!r}); import bench_forward_search "
            f"as b; print(json.dumps(b.run_case({n}, {reps})))")
    out = subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True,
                         text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def plot(cases: list[dict], base: list[dict], path: Path) -> None:
    """Log-log CPU time against n, with the targets and the baseline when measured."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.loglog([c["n"] for c in cases], [c["cpu_s_best"] for c in cases], "o-", label="tmmkit")
    if base:
        ax.loglog([c["n"] for c in base], [c["cpu_s_best"] for c in base], "s--",
                  label="before (main)")
    ax.loglog([1e4, 1e5], [2.0, 30.0], "rv", label="targets (issue 13)")
    ax.set_xlabel("n (p = 5, 5 % outliers)")
    ax.set_ylabel("CPU time of the whole search [s]")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=1)
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    ap.add_argument("--baseline", help="another tmmkit source tree to time in the same run")
    ap.add_argument("--baseline-max-n", type=int, default=10_000)
    args = ap.parse_args()
    cases, base = [], []
    for n in args.sizes:
        if args.baseline and n <= args.baseline_max_n:
            base.append(baseline(args.baseline, n, args.reps))
            print(json.dumps(base[-1]), flush=True)
        cases.append(run_case(n, args.reps))
        print(json.dumps(cases[-1]), flush=True)
    for c in cases:
        b = next((x for x in base if x["n"] == c["n"]), None)
        if b is not None:
            c["baseline_cpu_s"] = b["cpu_s_best"]
            c["speedup_cpu"] = b["cpu_s_best"] / c["cpu_s_best"]
            c["same_outliers_as_baseline"] = (b["n_outliers"], b["stop_m"]) == (
                c["n_outliers"], c["stop_m"])
    res = {
        "machine": platform.processor() or platform.machine(),
        "threads": os.environ.get("OPENBLAS_NUM_THREADS", "default"),
        "cases": cases,
        "baseline": base,
    }
    out = HERE / "results" / "forward_search.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(res, indent=2))
    fig = HERE.parent / "docs" / "figures" / "forward_search_scaling.png"
    plot(cases, base, fig)
    print(f"wrote {out} and {fig}")


if __name__ == "__main__":
    main()
