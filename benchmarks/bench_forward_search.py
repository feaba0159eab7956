"""Speed and accuracy of tmmkit's Forward Search (FSR rules) at n = 1e4, p = 5.

Regression with p = 5 unknowns (intercept + 4 N(0, 1) regressors, e ~ N(0, 1)); the first 5 % of
responses are shifted by +8. Target: the whole search (LMS start, n - p incremental steps,
envelopes and the two-stage signal rule) under 3 s on the project machine. Reports the time
(best of ``--reps``), the signal and stop sizes, and recall / false-alarm rate of the outliers.

Run: ``python benchmarks/bench_forward_search.py [--reps 3]``; writes
``benchmarks/results/forward_search.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from tmmkit.robust.forward_search import forward_search

HERE = Path(__file__).resolve().parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--n", type=int, default=10_000)
    args = ap.parse_args()
    rng = np.random.default_rng(1)
    n = args.n
    A = np.column_stack([np.ones(n), rng.normal(size=(n, 4))])
    y = A @ np.array([1.0, 2.0, -1.0, 0.5, 3.0]) + rng.normal(size=n)
    k = n // 20
    y[:k] += 8.0
    times = []
    for _ in range(args.reps):
        t = time.perf_counter()
        r = forward_search(A, y)
        times.append(time.perf_counter() - t)
    res = {
        "n": n,
        "p": 5,
        "time_s_best": min(times),
        "times_s": times,
        "signal_m": r.extras["signal_m"],
        "stop_m": r.extras["stop_m"],
        "n_outliers": int(r.outliers.sum()),
        "recall": float(r.outliers[:k].mean()),
        "false_alarm_rate": float(r.outliers[k:].mean()),
        "reason": r.extras["reason"],
    }
    print(json.dumps(res, indent=2))
    out = HERE / "results" / "forward_search.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(res, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
