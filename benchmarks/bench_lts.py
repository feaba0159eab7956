"""tmmkit LTS (FAST-LTS) against R robustbase::ltsReg on the same data, in the same run.

Data: NOxEmissions (n = 8088, p = 3 with the intercept; /shared/data/robust) and synthetic
regressions with n = 1e3, 1e4, 1e5, 1e6 and p = 5 unknowns (intercept + 4 N(0, 1) regressors,
e ~ N(0, 1)) whose first 20 % of responses are shifted by U(10, 30). ltsReg runs in an
``Rscript`` subprocess (``ltsReg(y ~ ., data = d)``, alpha = 0.5, set.seed(1)); only the fit is
timed there (``system.time``), and tmmkit's fit is timed in-process (time.perf_counter; best of
``--reps``, one run at n = 1e6), each case's two fits one after the other, so the ratio compares
them under the same machine load. Both run on one thread (``--threads 1``, threadpoolctl's
limit on numpy's BLAS; ltsReg's Fortran is single-threaded). Both objectives are the sum of the h smallest squared raw
residuals, computed the same way.

Run: ``python benchmarks/bench_lts.py [--reps 3] [--max-n 1000000]``; prints a table, writes
``benchmarks/results/lts.json`` and the log-log figure ``docs/figures/lts_scaling.png``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from tmmkit.io.tables import read_table
from tmmkit.robust.lxs import lts, resolve_h

HERE = Path(__file__).resolve().parent
SHARED = Path(os.environ.get("TMMKIT_SHARED_DATA", HERE.parents[1] / "shared" / "data"))

R_SCRIPT = r"""
suppressMessages(library(robustbase))
args <- commandArgs(trailingOnly = TRUE)
d <- read.csv(args[1])
set.seed(1)
t <- system.time(f <- ltsReg(y ~ ., data = d))[["elapsed"]]
X <- cbind(1, as.matrix(d[, setdiff(names(d), "y")]))
r <- d$y - X %*% f$raw.coefficients
obj <- sum(sort(r^2)[1:f$quan])
cat(sprintf("%.10f %d %.17g\n", t, f$quan, obj))
"""


def synthetic(n: int = 100_000, p: int = 5, eps: float = 0.2, seed: int = 7):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, p - 1))
    beta = np.arange(1.0, p + 1.0)
    y = beta[0] + X @ beta[1:] + rng.normal(size=n)
    k = int(eps * n)
    y[:k] += rng.uniform(10, 30, k)
    return X, y


def run_r(X: np.ndarray, y: np.ndarray, workdir: Path, timeout: float) -> dict | None:
    """ltsReg's time, h and raw objective; None if it did not finish within ``timeout`` s."""
    csv = workdir / "data.csv"
    cols = [f"x{j + 1}" for j in range(X.shape[1])]
    np.savetxt(csv, np.column_stack([X, y]), delimiter=",", header=",".join([*cols, "y"]),
               comments="", fmt="%.17g")
    script = workdir / "lts.R"
    script.write_text(R_SCRIPT)
    try:
        out = subprocess.run(["Rscript", str(script), str(csv)], capture_output=True, text=True,
                             check=True, timeout=timeout).stdout.split()
    except subprocess.TimeoutExpired:
        return None
    return {"time_s": float(out[0]), "h": int(out[1]), "objective": float(out[2])}


def run_tmmkit(X: np.ndarray, y: np.ndarray, h: int, reps: int) -> dict:
    reps = 1 if len(y) >= 1_000_000 else reps
    A = np.column_stack([np.ones(len(y)), X])
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        r = lts(A, y, h=h, seed=0)
        times.append(time.perf_counter() - t)
    return {"time_s": min(times), "h": r.details.h, "objective": r.details.objective}


def figure(rows: list[dict], path: Path) -> None:
    """Log-log time against n of the synthetic cases, both libraries."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    syn = [r for r in rows if r["case"].startswith("synthetic")]
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.loglog([r["n"] for r in syn], [r["tmmkit"]["time_s"] for r in syn], "o-",
              label="tmmkit lts (FAST-LTS)")
    done = [r for r in syn if r["ltsReg"]["time_s"] is not None]
    ax.loglog([r["n"] for r in done], [r["ltsReg"]["time_s"] for r in done], "s--",
              label="robustbase ltsReg")
    ax.set_xlabel("observations n (p = 5, 20 % outliers)")
    ax.set_ylabel("fit time [s]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--max-n", type=int, default=1_000_000)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--r-timeout", type=float, default=1800.0,
                    help="seconds (wall) after which ltsReg is given up (recorded as such)")
    args = ap.parse_args()
    if shutil.which("Rscript") is None:
        raise SystemExit("Rscript not found: install r-base-core and r-cran-robustbase")
    nox = read_table(SHARED / "robust" / "NOxEmissions.csv").data
    cases = {"NOxEmissions (n=8088, p=3)": (nox[:, :-1], nox[:, -1])}
    for n in (1_000, 10_000, 100_000, 1_000_000):
        if n <= args.max_n:
            cases[f"synthetic (n=1e{len(str(n)) - 1}, p=5, 20% outliers)"] = synthetic(n=n)
    rows = []
    load_start = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        for name, (X, y) in cases.items():
            rr = run_r(X, y, Path(tmp), args.r_timeout)
            h = rr["h"] if rr else resolve_h(0.5, len(y), X.shape[1] + 1)  # ltsReg's alpha
            with threadpool_limits(limits=args.threads):
                tm = run_tmmkit(X, y, h, args.reps)
            rows.append({
                "case": name,
                "n": len(y),
                "h": h,
                "ltsReg": rr or {"time_s": None, "gave_up_after_s": args.r_timeout},
                "tmmkit": tm,
                "time_ratio_tmmkit_over_R": tm["time_s"] / rr["time_s"] if rr else None,
                "objective_ratio_tmmkit_over_R": tm["objective"] / rr["objective"] if rr else None,
            })
            if rr:
                print(f"{name:40s} {h:7d} {rr['time_s']:8.3f}s {tm['time_s']:8.3f}s "
                      f"{tm['time_s'] / rr['time_s']:6.2f} {rr['objective']:16.10g} "
                      f"{tm['objective']:16.10g} {tm['objective'] / rr['objective']:10.7f}",
                      flush=True)
            else:
                print(f"{name:40s} {h:7d} ltsReg gave up after {args.r_timeout:.0f} s; "
                      f"tmmkit {tm['time_s']:.3f}s objective {tm['objective']:.10g}", flush=True)
    out = HERE / "results" / "lts.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps({
        "reps": args.reps, "threads": args.threads,
        "load_avg_1min": {"start": load_start, "end": os.getloadavg()[0]},
        "results": rows,
    }, indent=2))
    print(f"wrote {out}")
    fig = HERE.parent / "docs" / "figures" / "lts_scaling.png"
    figure(rows, fig)
    print(f"wrote {fig}")


if __name__ == "__main__":
    main()
