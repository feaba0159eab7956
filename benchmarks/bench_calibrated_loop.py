"""Benchmark: the compiled run loop against the generic Python loop on what the fusion runs by
default since issue 10 step 3 -- a self-calibrating CTRA state (odometer scale, yaw-rate bias),
a GNSS antenna with a lever arm at 10 Hz, the raw odometer speed of a wheel with a left offset
and the raw yaw rate at 100 Hz (42 000 events over 200 s; seeded). CPU time per event of one
warm run each (the compiled loop's first compilation excluded); both give the same numbers (tests/
filters/test_compiled.py).

Usage: python benchmarks/bench_calibrated_loop.py [--out benchmarks/results/calibrated_loop.json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from tmmkit.filters import EKF, UKF, MeasurementSequence
from tmmkit.motion import model, position
from tmmkit.motion.calibrated import Calibrated, gyro_yaw_rate, odometer_speed

EVENTS = 20000
"""Odometer epochs (100 Hz); GNSS at a tenth of them."""


def sequence(m) -> MeasurementSequence:
    rng = np.random.default_rng(0)
    t = np.arange(EVENTS) * 0.01
    return MeasurementSequence.from_streams([
        (position(m, (1.2, 0.3)), t[::10], rng.standard_normal((EVENTS // 10, 2)), np.eye(2)),
        (odometer_speed(m, (0.0, -0.8)), t, 1 + 0.01 * rng.standard_normal((EVENTS, 1)), [[1e-4]]),
        (gyro_yaw_rate(m), t + 0.005, 0.001 * rng.standard_normal((EVENTS, 1)), [[1e-6]]),
    ])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/results/calibrated_loop.json")
    a = ap.parse_args()
    m = Calibrated(model("ctra"), scale=True, yaw_rate_bias=True)
    q = m.noise(sigma_jerk=1.0, sigma_yaw_accel=0.3, sigma_odometer_scale=1e-5,
                sigma_yaw_rate_bias=1e-5)
    seq = sequence(m)
    x0, P0 = np.r_[0, 0, 0, 1, 0, 0, 1, 0.0], np.eye(8) * 0.1
    rows = []
    for cls in (UKF, EKF):
        runs = {}
        for compiled in (True, False):
            f = cls(m, q)
            f.compiled = compiled
            if compiled:
                f.run(seq, x0, P0)  # compile (or load) first
            t0 = time.process_time()
            runs[compiled] = f.run(seq, x0, P0)
            us = 1e6 * (time.process_time() - t0) / len(seq)
            rows.append({"filter": cls.__name__, "loop": "compiled" if compiled else "generic",
                         "us_per_event": us, "events": len(seq)})
            print(f"{cls.__name__} {rows[-1]['loop']}: {us:.1f} us/event", flush=True)
        rows[-1]["max_abs_difference_x"] = float(np.max(np.abs(runs[True].x - runs[False].x)))
    Path(a.out).write_text(json.dumps({"rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
