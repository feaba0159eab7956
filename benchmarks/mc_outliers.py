"""Monte Carlo outlier-detection study: every tmmkit method against scikit-learn's
RANSACRegressor and statsmodels' RLM (Huber) on the same simulated regressions.

Regressions y = X b + e, e ~ N(0, 1), n = 100 observations, p = 3 unknowns (intercept + 2
regressors, X ~ N(0, I)), contamination 10-40 % of three kinds:

- ``vertical``: y shifted by +/- U(8, 15) sigma (a gross error in the observation);
- ``leverage``: bad leverage points, x moved to ~10 sigma_x from the centre and y on a different
  line (the case that breaks M-estimators);
- ``mixed``: half each.

Outliers are flagged by each method's own rule (tmmkit: ``result.outliers``; RANSACRegressor:
``~inlier_mask_`` with its default MAD threshold; RLM: |e / scale| > 2.5 at convergence).
Reports pooled precision, recall and F1 and the mean time per fit. Not a test: run it with
``python benchmarks/mc_outliers.py [--reps N]``; writes ``benchmarks/results/mc_outliers.json``
and ``.md``.
"""

from __future__ import annotations

import argparse
import inspect
import json
import time
import warnings
from pathlib import Path

import numpy as np

from tmmkit.robust import METHODS, fit, method_function

N, P = 100, 3
EPSILONS = (0.1, 0.2, 0.3, 0.4)
KINDS = ("vertical", "leverage", "mixed")


def simulate(
    rng: np.random.Generator, eps: float, kind: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One contaminated regression: design (with intercept), y, and the true outlier mask."""
    X = rng.normal(size=(N, P - 1))
    beta = np.array([1.0, 2.0, -1.0])
    A = np.column_stack([np.ones(N), X])
    y = A @ beta + rng.normal(size=N)
    k = round(eps * N)
    idx = rng.choice(N, k, replace=False)
    bad = np.zeros(N, dtype=bool)
    bad[idx] = True
    n_lev = {"vertical": 0, "leverage": k, "mixed": k // 2}[kind]
    lev, vert = idx[:n_lev], idx[n_lev:]
    y[vert] += rng.choice([-1, 1], vert.size) * rng.uniform(8, 15, vert.size)
    if lev.size:
        A[lev, 1:] = 10.0 + rng.normal(scale=0.5, size=(lev.size, P - 1))
        y[lev] = A[lev] @ np.array([1.0, -2.0, 1.0]) + rng.normal(size=lev.size)
    return A, y, bad


def tmmkit_flagger(method: str):
    takes_seed = "seed" in inspect.signature(method_function(method)).parameters

    def run(A, y, seed):
        return fit(A, y, method, seed=seed).outliers if takes_seed else fit(A, y, method).outliers

    return run


def sklearn_ransac(A, y, seed):
    from sklearn.linear_model import LinearRegression, RANSACRegressor

    m = RANSACRegressor(LinearRegression(fit_intercept=False), random_state=seed).fit(A, y)
    return ~m.inlier_mask_


def statsmodels_rlm(A, y, seed):
    import statsmodels.api as sm

    r = sm.RLM(y, A, M=sm.robust.norms.HuberT()).fit()
    return np.abs(r.resid / r.scale) > 2.5


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=40, help="repetitions per scenario")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    args = ap.parse_args()
    flaggers = {f"tmmkit {m}": tmmkit_flagger(m) for m in METHODS}
    flaggers["sklearn RANSACRegressor"] = sklearn_ransac
    flaggers["statsmodels RLM Huber"] = statsmodels_rlm
    rows = []
    for kind in KINDS:
        for eps in EPSILONS:
            counts = {name: [0, 0, 0, 0.0] for name in flaggers}  # tp, fp, fn, seconds
            for rep in range(args.reps):
                rng = np.random.default_rng([int(eps * 100), KINDS.index(kind), rep])
                A, y, bad = simulate(rng, eps, kind)
                for name, flag in flaggers.items():
                    t0 = time.perf_counter()
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        try:
                            got = np.asarray(flag(A, y, rep), dtype=bool)
                        except Exception as e:  # a failed fit counts as no detection
                            print(f"  {name} failed on {kind} {eps} rep {rep}: {e}")
                            got = np.zeros(N, dtype=bool)
                    c = counts[name]
                    c[3] += time.perf_counter() - t0
                    c[0] += int((got & bad).sum())
                    c[1] += int((got & ~bad).sum())
                    c[2] += int((~got & bad).sum())
            for name, (tp, fp, fn, secs) in counts.items():
                prec = tp / (tp + fp) if tp + fp else 1.0
                rec = tp / (tp + fn) if tp + fn else 1.0
                f1 = 2 * prec * rec / (prec + rec) if prec + rec else 0.0
                rows.append(
                    {
                        "kind": kind,
                        "eps": eps,
                        "method": name,
                        "precision": prec,
                        "recall": rec,
                        "f1": f1,
                        "ms_per_fit": 1e3 * secs / args.reps,
                    }
                )
            print(f"{kind:9s} eps={eps:.1f} done")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "mc_outliers.json").write_text(
        json.dumps({"n": N, "p": P, "reps": args.reps, "rows": rows}, indent=1)
    )
    md = markdown(rows, args.reps)
    (args.out / "mc_outliers.md").write_text(md)
    print(md)


def markdown(rows: list[dict], reps: int) -> str:
    """F1 per method (rows) and scenario (columns), then precision/recall at 20 and 40 %."""
    methods = list(dict.fromkeys(r["method"] for r in rows))
    scen = [(k, e) for k in KINDS for e in EPSILONS]
    get = {(r["method"], r["kind"], r["eps"]): r for r in rows}
    head = "| method | " + " | ".join(f"{k} {int(e * 100)}%" for k, e in scen) + " | ms/fit |"
    lines = [
        f"F1 of outlier detection (n = {N}, p = {P}, {reps} repetitions per scenario)",
        "",
        head,
        "|" + "---|" * (len(scen) + 2),
    ]
    for m in methods:
        ms = np.mean([get[(m, k, e)]["ms_per_fit"] for k, e in scen])
        lines.append(
            f"| {m} | "
            + " | ".join(f"{get[(m, k, e)]['f1']:.2f}" for k, e in scen)
            + f" | {ms:.1f} |"
        )
    lines += [
        "",
        "Precision / recall",
        "",
        "| method | " + " | ".join(f"{k} {int(e * 100)}%" for k, e in scen) + " |",
        "|" + "---|" * (len(scen) + 1),
    ]
    for m in methods:
        lines.append(
            f"| {m} | "
            + " | ".join(
                f"{get[(m, k, e)]['precision']:.2f}/{get[(m, k, e)]['recall']:.2f}" for k, e in scen
            )
            + " |"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
