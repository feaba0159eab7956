"""Per-pair cost of the relative orientation and of the cleaning procedure (the issue's targets:
< 2 ms for 150 tie points without outliers, < 50 ms for the whole cleaning of 150 tie points
with 30 % wrong matches). Wall time, best and median of repeated runs after a warm-up, on
synthetic facade pairs. ``python benchmarks/bench_photo_speed.py``."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from tmmkit.photo.cleaning import clean_tiepoints
from tmmkit.photo.relor import relative_orientation
from tmmkit.photo.synthetic import add_wrong_matches, synthetic_pair


def timed(fn, reps: int) -> tuple[float, float]:
    fn()
    t = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    return 1e3 * min(t), 1e3 * float(np.median(t))


def main() -> None:
    rows = {}
    for scene, base in (("relief", "sideways"), ("random", "sideways"), ("relief", "forward")):
        pair = synthetic_pair(150, scene=scene, base=base, seed=1)
        rows[f"relor 150 pts {scene}/{base}"] = timed(
            lambda p=pair: relative_orientation(p.xe1, p.xe2, p.c, sigmas=0.15), 50
        )
        _, xe2, _ = add_wrong_matches(pair, 0.3, seed=2)
        for method in ("lms+fs", "lms+ransac"):
            rows[f"clean {method} 150 pts 30% wrong {scene}/{base}"] = timed(
                lambda p=pair, x=xe2, mt=method: clean_tiepoints(
                    p.xe1, x, p.c, sigmas=0.15, method=mt
                ),
                15,
            )
    for k, (best, med) in rows.items():
        print(f"{k:50s} best {best:7.2f} ms  median {med:7.2f} ms")
    out = Path(__file__).parent / "results" / "photo_speed.json"
    out.write_text(
        json.dumps({k: {"best_ms": b, "median_ms": m} for k, (b, m) in rows.items()}, indent=1)
    )


if __name__ == "__main__":
    main()
