"""A Dask cluster started from the command line for the tests: `dask scheduler` and `dask
worker` as a user would start them (2 worker processes, one thread each)."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

START_TIMEOUT = 60.0
"""[s] for the scheduler file to appear and the workers to register."""


@contextlib.contextmanager
def dask_cluster(tmp_path: Path, n_workers: int = 2):
    """Yield the address of a scheduler with ``n_workers`` registered worker processes;
    stops them on exit. Skips when the ``dask`` command is not installed."""
    dask = Path(sys.executable).parent / "dask"
    if not dask.exists():
        pytest.skip("the dask command is not installed")
    info = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([str(dask), "scheduler", "--scheduler-file", str(info), "--port",
                               "0", "--dashboard-address", ":0"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        t0 = time.monotonic()
        while not info.exists() and time.monotonic() - t0 < START_TIMEOUT:
            time.sleep(0.2)
        assert info.exists(), "the Dask scheduler did not start"
        procs.append(subprocess.Popen([str(dask), "worker", "--scheduler-file", str(info),
                                       "--nworkers", str(n_workers), "--nthreads", "1",
                                       "--no-dashboard"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        address = json.loads(info.read_text())["address"]
        from distributed import Client

        with Client(address, timeout=f"{START_TIMEOUT:.0f}s") as client:
            client.wait_for_workers(n_workers, timeout=START_TIMEOUT)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            p.wait(timeout=30)
