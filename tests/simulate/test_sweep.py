"""Sweeps: the thesis's trends on sweep results, failures reported as statuses, and the same
numbers whatever the engine (in-process, local processes, a Dask cluster)."""

from __future__ import annotations

import pytest

from tmmkit.parallel import run_tasks
from tmmkit.simulate.scenario import make_scenario
from tmmkit.simulate.sweep import (
    OK,
    TABLE_COLUMNS,
    SweepSpec,
    cell_seed,
    cells,
    run_cell,
    run_sweep,
)
from tmmkit.simulate.thesis import thesis_scenario

LIN = tuple("lin_" + c for c in TABLE_COLUMNS)


@pytest.fixture(scope="module")
def trend_rows():
    """Linear propagation (with 2 Monte Carlo runs) over the thesis's 100 m survey."""
    spec = SweepSpec(trajectories=["straight", "curved"], n_tp=[25, 150],
                     overlap_pct=[60, 90], runs=2)
    rows = run_sweep(spec, thesis_scenario(), workers=1, progress=False)
    assert all(r["status"] == OK for r in rows)
    return {(r["trajectory"], r["n_tp"], r["overlap_pct"]): r for r in rows}


def test_errors_fall_with_tie_points(trend_rows):
    for traj in ("straight", "curved"):
        for ov in (60, 90):
            few, many = trend_rows[traj, 25, ov], trend_rows[traj, 150, ov]
            for c in LIN:  # about sqrt(150 / 25) = 2.4 times smaller
                assert many[c] < 0.6 * few[c], (traj, ov, c)


def test_errors_fall_with_overlap(trend_rows):
    for traj in ("straight", "curved"):
        for n in (25, 150):
            low, high = trend_rows[traj, n, 60], trend_rows[traj, n, 90]
            for c in ("lin_eps_pitch_deg", "lin_eps_yaw_deg", "lin_eps_dir_y_m",
                      "lin_eps_dir_z_m"):
                assert high[c] < low[c], (traj, n, c)


def test_curved_worse_than_straight(trend_rows):
    # the bend (100 m radius, the facade on its outer side) degrades the heading-related
    # components; roll, pitch and dir_z stay within 20 % of the straight survey's
    for n in (25, 150):
        for ov in (60, 90):
            s, c = trend_rows["straight", n, ov], trend_rows["curved", n, ov]
            assert c["lin_eps_yaw_deg"] > 1.3 * s["lin_eps_yaw_deg"]
            assert c["lin_eps_dir_y_m"] > 1.3 * s["lin_eps_dir_y_m"]


def test_pitch_is_the_worst_angle_at_low_overlap(trend_rows):
    for traj in ("straight", "curved"):
        for n in (25, 150):
            r = trend_rows[traj, n, 60]
            assert r["lin_eps_pitch_deg"] > r["lin_eps_roll_deg"] > r["lin_eps_yaw_deg"]


def test_bands_below_80_percent_is_a_status_not_a_crash():
    spec = SweepSpec(distributions=["bands"], n_tp=[150], overlap_pct=[60, 80], runs=2,
                     linear=False)
    rows = [run_cell(t) for t in cells(spec, thesis_scenario())]
    low, high = rows
    assert low["status"].startswith("too few tie points") and low["n_pairs"] == 0
    assert all(low[c] != low[c] for c in TABLE_COLUMNS)  # NaN: no numbers
    assert high["status"] == OK and high["eps_dir_z_m"] > 0


def test_cell_seeds_come_from_the_cell_not_the_order():
    a = cell_seed(0, "halton", "straight", 50, 80.0)
    assert a == cell_seed(0, "halton", "straight", 50, 80.0)
    assert len({a, cell_seed(1, "halton", "straight", 50, 80.0),
                cell_seed(0, "halton", "curved", 50, 80.0),
                cell_seed(0, "halton", "straight", 25, 80.0),
                cell_seed(0, "halton", "straight", 50, 70.0)}) == 5
    base = make_scenario({"trajectory": {"length_m": 20.0}})
    one = cells(SweepSpec(n_tp=[50], overlap_pct=[80]), base)[0]
    many = cells(SweepSpec(n_tp=[25, 50], overlap_pct=[60, 80]), base)
    assert one.seed == next(t.seed for t in many if t.scenario.survey.n_tp == 50
                            and t.scenario.survey.overlap_pct == 80)


def _numbers(rows):
    return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]


def test_same_numbers_on_every_engine():
    distributed = pytest.importorskip("distributed")
    base = make_scenario({"trajectory": {"length_m": 20.0}})
    tasks = cells(SweepSpec(trajectories=["straight", "curved"], n_tp=[25], overlap_pct=[70],
                            runs=6), base)
    here = _numbers(run_tasks(run_cell, tasks, workers=1, progress=False))
    local = _numbers(run_tasks(run_cell, tasks, workers=2, progress=False))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        dask = _numbers(run_tasks(run_cell, tasks, scheduler=cluster.scheduler_address,
                                  progress=False))
    assert here == local == dask
    assert here[0]["eps_dir_z_m"] > 0 and here[0] != here[1]
