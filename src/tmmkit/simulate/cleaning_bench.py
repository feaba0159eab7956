"""The simulator as a test bench of the tie point cleaning (thesis 2.3; issue 12): wrong
matches planted at the scenario's ``survey.gross_error_rate``, cleaned by
:func:`tmmkit.photo.cleaning.clean_tiepoints`, scored against the truth.

Per method, over the pairs and runs benched: precision = flagged wrong matches / flagged
points, recall = flagged wrong matches / planted wrong matches, the RMS of the kept tie points
[px], the pairs left clean (inlier RMS within CLEAN_FACTOR x tp_sigma_px), the pairs the
cleaning could not orient, and the seconds per pair. (A wrong match displaced along its
epipolar line satisfies coplanarity: no method can flag it, so recall stays a little below 1.) Run r uses the
Monte Carlo seed of :func:`tmmkit.simulate.propagate.run_seeds`; the cleaning's own subsets are
seeded by (seed, run, pair).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from tmmkit.errors import InputError, NumericalError
from tmmkit.photo.cleaning import METHODS, clean_tiepoints
from tmmkit.simulate.design import Design
from tmmkit.simulate.propagate import noisy_pairs, run_seeds

BENCH_METHODS = ("lms+ransac", "lms+fs")
"""The thesis's two procedures (Tab 8-10)."""
CLEAN_FACTOR = 2.0
"""A pair is left clean when the RMS of its kept tie points is within this x tp_sigma_px."""


@dataclass
class BenchScore:
    method: str
    pairs: int
    planted: int
    flagged: int
    hits: int
    failed: int
    clean: int
    """Pairs whose kept tie points have an RMS within CLEAN_FACTOR x tp_sigma_px."""
    rms_inliers_px: float
    seconds_per_pair: float

    @property
    def precision(self) -> float:
        return self.hits / self.flagged if self.flagged else float("nan")

    @property
    def recall(self) -> float:
        return self.hits / self.planted if self.planted else float("nan")

    def to_dict(self) -> dict:
        return {**self.__dict__, "precision": self.precision, "recall": self.recall}


def bench_pairs(design: Design, n_pairs: int) -> np.ndarray:
    """``n_pairs`` pair indices spread evenly along the trajectory."""
    P = design.n_pairs
    return np.unique(np.linspace(0, P - 1, min(n_pairs, P)).round().astype(int))


def cleaning_bench(design: Design, methods: tuple[str, ...] = BENCH_METHODS, runs: int = 5,
                   seed: int = 0, n_pairs: int = 10) -> list[BenchScore]:
    """Score each cleaning method on the design's pairs (module docstring)."""
    bad = [m for m in methods if m not in METHODS or m == "none"]
    if bad:
        raise InputError(f"cleaning method {bad[0]!r}: expected one of "
                         f"{', '.join(m for m in METHODS if m != 'none')}")
    sigma = design.scenario.survey.tp_sigma_px
    l, wrong = noisy_pairs(design, run_seeds(seed, runs))
    pairs = bench_pairs(design, n_pairs)
    out = []
    for method in methods:
        planted = flagged = hits = failed = clean = 0
        sq, n_in = 0.0, 0
        t0 = time.perf_counter()
        for r in range(runs):
            for p in pairs:
                lp, wp = l[r, p], wrong[r, p]
                planted += int(wp.sum())
                try:
                    cl = clean_tiepoints(lp[:, :2], lp[:, 2:], design.c, sigmas=sigma,
                                         method=method, seed=int(seed * 1_000_003 + r * 1009 + p))
                except NumericalError:
                    failed += 1
                    continue
                out_mask = ~cl.inliers
                flagged += int(out_mask.sum())
                hits += int((out_mask & wp).sum())
                res = cl.residuals_px[cl.inliers]
                sq += float(np.sum(res**2))
                n_in += len(res)
                clean += int(np.sqrt(np.mean(res**2)) <= CLEAN_FACTOR * sigma)
        count = runs * len(pairs)
        out.append(BenchScore(method, count, planted, flagged, hits, failed, clean,
                              float(np.sqrt(sq / n_in)) if n_in else float("nan"),
                              (time.perf_counter() - t0) / count))
    return out
