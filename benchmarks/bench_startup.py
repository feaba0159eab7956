"""Benchmark: first use and start-up of the ``tmmkit`` command, each run as a whole process.

1. Warm start (compiled kernels in the cache): ``tmmkit --version``, ``tmmkit --help`` and
   ``tmmkit photo relor`` of one synthetic 150-point pair (1920 x 1080, c = 1400 px, 0.15 px
   noise, no wrong matches; the camera TOML of tests/photo), wall and CPU time, medians of
   ``--repeat``.
2. First use: ``tmmkit fuse`` on the Berlin drive (GNSS pseudoranges + odometer + reference,
   the default configuration: CTRA UKF, smoothed, the tight adjustment) with an empty
   ``NUMBA_CACHE_DIR`` (cold), then again with the cache it filled (warm): wall and CPU time
   (user + system); the compilation is the cold CPU minus the warm CPU.
   Skipped with ``--no-fuse``.

Writes benchmarks/results/startup.json. Run (from the repository, after ``make .venv/.installed``):
    .venv/bin/python benchmarks/bench_startup.py [--repeat 7] [--no-fuse] [--label after]
        [--tmmkit path/to/another/tmmkit]   # e.g. an older checkout, for before/after
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from tmmkit.photo.synthetic import synthetic_pair
from tmmkit.photo.tiepoints import TiePoints, write_tiepoints

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "benchmarks" / "results"
TMMKIT = str(Path(sys.executable).with_name("tmmkit"))
BERLIN = ROOT / "src" / "tmmkit" / "data" / "berlin"
CAMERA = """[camera]
width = 1920
height = 1080
focal_px = 1400.0
cx = 960.0
cy = 540.0
model = "brown"
"""


def write_pair(folder: Path, n: int = 150) -> tuple[Path, Path]:
    """A synthetic n-point tie point file and its camera TOML (as tests/photo/conftest.py)."""
    pair = synthetic_pair(n, scene="relief", base="sideways", noise_px=0.15, seed=31)

    def px(xe):
        return np.column_stack([xe[:, 0] + 960.0, 540.0 - xe[:, 1]])

    names = [str(i) for i in range(n)]
    tp = TiePoints(names, names, px(pair.xe1), px(pair.xe2), np.full((n, 4), 0.15),
                   np.arange(n), np.arange(n) + 1)
    write_tiepoints(folder / "pair.txt", tp, header="synthetic pair")
    (folder / "cam.toml").write_text(CAMERA)
    return folder / "pair.txt", folder / "cam.toml"


def run(args: list[str], env: dict | None = None) -> dict:
    """Wall and CPU seconds of one process (CPU from the children's rusage)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    proc = subprocess.run(args, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed ({proc.returncode}): {proc.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu, "stderr": proc.stderr}


def median_wall(args: list[str], repeat: int) -> dict:
    run(args)  # fills the OS file cache and the kernel cache
    runs = [run(args) for _ in range(repeat)]
    walls = [r["wall_s"] for r in runs]
    return {"median_s": round(statistics.median(walls), 3), "min_s": round(min(walls), 3),
            "max_s": round(max(walls), 3),
            "median_cpu_s": round(statistics.median(r["cpu_s"] for r in runs), 3),
            "repeat": repeat}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=7)
    p.add_argument("--no-fuse", action="store_true")
    p.add_argument("--label", default="current")
    p.add_argument("--tmmkit", default=TMMKIT, help="the command to time (default: this venv's)")
    a = p.parse_args()
    tmmkit = a.tmmkit
    res: dict = {"label": a.label, "load_at_start": os.getloadavg()[0]}
    with tempfile.TemporaryDirectory(prefix="tmmkit-startup-") as tmp:
        tmp = Path(tmp)
        pair, cam = write_pair(tmp)
        res["version"] = median_wall([tmmkit, "--version"], a.repeat)
        res["help"] = median_wall([tmmkit, "--help"], a.repeat)
        res["photo_relor_150"] = median_wall(
            [tmmkit, "photo", "relor", str(pair), "--camera", str(cam)], a.repeat
        )
        if not a.no_fuse:
            cache = tmp / "numba-cache"
            env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
            cmd = [tmmkit, "fuse", "--gnss", str(BERLIN / "Berlin_Potsdamer_Platz_Input.txt"),
                   "--odometer", str(BERLIN / "Berlin_Potsdamer_Platz_Input.txt"),
                   "--reference", str(BERLIN / "Berlin_Potsdamer_Platz_GT.txt"),
                   "--out", str(tmp / "run")]
            cold = run(cmd, env)
            shutil.rmtree(tmp / "run")
            warm = run(cmd, env)
            res["fuse_berlin"] = {
                "cold_wall_s": round(cold["wall_s"], 2), "cold_cpu_s": round(cold["cpu_s"], 2),
                "warm_wall_s": round(warm["wall_s"], 2), "warm_cpu_s": round(warm["cpu_s"], 2),
                "compile_cpu_s": round(cold["cpu_s"] - warm["cpu_s"], 2),
                "cold_note": [ln for ln in cold["stderr"].splitlines() if "compiling" in ln],
                "warm_stderr": warm["stderr"].strip(),
            }
    res["load_at_end"] = os.getloadavg()[0]
    OUT.mkdir(exist_ok=True)
    path = OUT / "startup.json"
    old = json.loads(path.read_text()) if path.exists() else {}
    old[a.label] = res
    path.write_text(json.dumps(old, indent=2) + "\n")
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
