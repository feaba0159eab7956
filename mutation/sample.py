"""Bound a cosmic-ray session: keep a seeded random sample of its pending mutants (optionally
only those within line ranges), mark the others skipped ("not sampled").

    python mutation/sample.py SESSION N [--seed 0] [--lines FILE:A-B ...]
"""

from __future__ import annotations

import argparse
import random

from cosmic_ray.work_db import WorkDB, use_db
from cosmic_ray.work_item import WorkerOutcome, WorkResult


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("session")
    ap.add_argument("n", type=int)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--lines", nargs="*", default=[], help="FILE:A-B, keep only these lines")
    args = ap.parse_args()
    ranges = {}
    for spec in args.lines:
        f, ab = spec.rsplit(":", 1)
        a, b = (int(v) for v in ab.split("-"))
        ranges.setdefault(f, []).append((a, b))
    with use_db(args.session, WorkDB.Mode.open) as db:
        items = sorted(db.pending_work_items, key=lambda w: w.job_id)

        def inside(w):
            m = w.mutations[0]
            rs = ranges.get(str(m.module_path))
            return rs is None or any(a <= m.start_pos[0] <= b for a, b in rs)

        keep = [w for w in items if inside(w)]
        keep = set(w.job_id for w in random.Random(args.seed).sample(keep, min(args.n, len(keep))))
        skip = [w.job_id for w in items if w.job_id not in keep]
        db.set_multiple_results(
            skip, WorkResult(output="not sampled", worker_outcome=WorkerOutcome.SKIPPED)
        )
        print(f"{args.session}: {len(keep)} sampled of {len(items)} pending mutants")


if __name__ == "__main__":
    main()
