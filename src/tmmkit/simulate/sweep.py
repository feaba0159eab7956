"""Design sweeps: a grid of scenarios (distribution x trajectory x tie points x overlap), each
cell's propagated errors by Monte Carlo (and linear propagation), run in parallel.

A sweep TOML file has a ``[sweep]`` table (:class:`SweepSpec`) and a ``[scenario]`` table (the
sections of :mod:`tmmkit.simulate.scenario`: the base every cell changes). Each cell is one task
for :func:`tmmkit.parallel.run_tasks`; its Monte Carlo seed is derived from the sweep's seed and
the cell's own key (:func:`cell_seed`), never from the order of execution, so local processes
and a Dask cluster give the same numbers.

A cell whose pairs share fewer tie points than asked (the bands distribution at low overlap)
is a row with that status and no numbers, not an error.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from itertools import product
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from tmmkit.errors import InputError, NumericalError
from tmmkit.simulate.design import TooFewTiePoints, build_design
from tmmkit.simulate.propagate import COMPONENTS, linear, monte_carlo
from tmmkit.simulate.scenario import (
    DISTRIBUTIONS,
    TRAJECTORIES,
    Scenario,
    make_scenario,
    read_toml,
    validation_message,
)

RUNS = 200
"""Monte Carlo runs per cell (the issue's figure for the thesis grid)."""
TABLE_COMPONENTS = ("roll", "pitch", "yaw", "dir_y", "dir_z")
"""The components of the thesis's tables (Tab 21-32)."""
TABLE_COLUMNS = ("eps_roll_deg", "eps_pitch_deg", "eps_yaw_deg", "eps_dir_y_m", "eps_dir_z_m")
KEY_COLUMNS = ("simulation", "distribution", "trajectory", "n_tp", "overlap_pct")
EXTRA_COLUMNS = ("lin_eps_roll_deg", "lin_eps_pitch_deg", "lin_eps_yaw_deg", "lin_eps_dir_y_m",
                 "lin_eps_dir_z_m", "status", "runs", "n_pairs", "spacing_m", "converged",
                 "seconds")
COLUMNS = KEY_COLUMNS + TABLE_COLUMNS + EXTRA_COLUMNS
OK = "ok"
REQUIREMENT_M = 0.10
"""[m] Default requirement of the design question (eps_dir_y at the end of the trajectory)."""


class SweepSpec(BaseModel):
    """The ``[sweep]`` table."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    distributions: list[Literal[DISTRIBUTIONS]] = ["halton"]
    trajectories: list[Literal[TRAJECTORIES]] = ["straight"]
    n_tp: list[int] = [25, 50, 150]
    overlap_pct: list[float] = [60.0, 70.0, 80.0, 90.0]
    runs: int = Field(RUNS, ge=2, le=100_000)
    seed: int = Field(0, ge=0)
    linear: bool = Field(True, description="Also propagate the covariance linearly.")
    requirement_column: Literal[TABLE_COLUMNS] = "eps_dir_y_m"
    requirement_max: float = Field(REQUIREMENT_M, gt=0)

    @field_validator("distributions", "trajectories", "n_tp", "overlap_pct")
    @classmethod
    def _not_empty(cls, v: list) -> list:
        if not v:
            raise ValueError("must list at least one value")
        return v


@dataclass(frozen=True)
class CellTask:
    """Everything one cell needs (picklable: it travels to a worker process or Dask worker)."""

    simulation: int
    scenario: Scenario
    runs: int
    seed: int
    linear: bool


def cell_seed(sweep_seed: int, distribution: str, trajectory: str, n_tp: int,
              overlap_pct: float) -> int:
    """The Monte Carlo seed of a cell: from the sweep seed and the cell's key only."""
    key = (DISTRIBUTIONS.index(distribution), TRAJECTORIES.index(trajectory), int(n_tp),
           round(overlap_pct * 1000))
    return int(np.random.SeedSequence(sweep_seed, spawn_key=key).generate_state(1)[0])


def cells(spec: SweepSpec, base: Scenario) -> list[CellTask]:
    """The tasks of the sweep; ``simulation`` numbers the (distribution, trajectory) pairs."""
    out = []
    combos = list(product(spec.distributions, spec.trajectories))
    for sim, (dist, traj) in enumerate(combos, start=1):
        for n_tp, ov in product(spec.n_tp, spec.overlap_pct):
            sc = base.with_(**{"distribution.kind": dist, "trajectory.kind": traj,
                               "survey.n_tp": n_tp, "survey.overlap_pct": ov})
            out.append(CellTask(sim, sc, spec.runs, cell_seed(spec.seed, dist, traj, n_tp, ov),
                                spec.linear))
    return out


def run_cell(task: CellTask) -> dict:
    """One row of the results (COLUMNS, plus ``growth``: the Monte Carlo error at each frame)."""
    t0 = time.perf_counter()
    sc = task.scenario
    row: dict = {"simulation": task.simulation, "distribution": sc.distribution.kind,
                 "trajectory": sc.trajectory.kind, "n_tp": sc.survey.n_tp,
                 "overlap_pct": sc.survey.overlap_pct, "runs": task.runs}
    row.update({c: float("nan") for c in TABLE_COLUMNS + EXTRA_COLUMNS[:5]})
    try:
        design = build_design(sc)
        mc = monte_carlo(design, task.runs, task.seed)
    except TooFewTiePoints as e:
        row.update(status=f"too few tie points: {e.available} in pair {e.pair}", n_pairs=0,
                   spacing_m=float("nan"), converged=float("nan"), growth=None)
        row["seconds"] = time.perf_counter() - t0
        return row
    except NumericalError as e:
        row.update(status=f"failed: {e}", n_pairs=0, spacing_m=float("nan"),
                   converged=float("nan"), growth=None)
        row["seconds"] = time.perf_counter() - t0
        return row
    end = mc.end
    for comp, col in zip(TABLE_COMPONENTS, TABLE_COLUMNS, strict=True):
        row[col] = end[comp]
    if task.linear:
        li = linear(design, [design.n_pairs]).end
        for comp, col in zip(TABLE_COMPONENTS, TABLE_COLUMNS, strict=True):
            row["lin_" + col] = li[comp]
    row.update(status=OK, n_pairs=design.n_pairs, spacing_m=design.poses.spacing,
               converged=mc.converged,
               growth={"s_m": mc.s.tolist(),
                       **{c: mc.sigma[:, i].tolist() for i, c in enumerate(COMPONENTS)}})
    row["seconds"] = time.perf_counter() - t0
    return row


def load_sweep(path: str | Path, runs: int | None = None,
               seed: int | None = None) -> tuple[SweepSpec, Scenario]:
    """The sweep and its base scenario from a TOML file (``runs``, ``seed`` override it)."""
    data = read_toml(path)
    unknown = set(data) - {"sweep", "scenario"}
    if unknown:
        raise InputError(f"{path}: unknown table(s) {', '.join(sorted(unknown))} (expected "
                         "[sweep] and [scenario])")
    raw = dict(data.get("sweep", {}))
    if runs is not None:
        raw["runs"] = runs
    if seed is not None:
        raw["seed"] = seed
    try:
        spec = SweepSpec.model_validate(raw)
    except ValidationError as e:
        raise InputError(validation_message(e, f"{path}: sweep")) from None
    base = make_scenario(data.get("scenario", {}), f"{path}: scenario")
    return spec, base


def run_sweep(spec: SweepSpec, base: Scenario, *, scheduler: str | None = None,
              workers: int | None = None, progress: bool = True) -> list[dict]:
    """All the cells' rows, in the sweep's order."""
    from tmmkit.parallel import run_tasks

    return run_tasks(run_cell, cells(spec, base), scheduler=scheduler, workers=workers,
                     progress=progress, description="simulate")
