"""The thesis's four simulations: the bundled Tab 21-32 and the side-by-side comparison."""

from __future__ import annotations

import math

import pytest

from tmmkit.simulate.sweep import TABLE_COLUMNS
from tmmkit.simulate.thesis import (
    THESIS_SIMULATIONS,
    comparison_markdown,
    comparison_rows,
    ratio_summary,
    source_table,
    thesis_cells,
)


def test_bundled_table_is_tab_21_32():
    t = source_table()
    assert len(t) == 36
    assert t[1, 150, 60.0]["eps_pitch_deg"] == 4.08  # Tab 23, first row
    assert t[4, 25, 90.0]["eps_dir_y_m"] == 0.39  # Tab 30
    assert (3, 25, 60.0) not in t  # bands: 80-90 % only


def test_cells_cover_the_grid_with_the_thesis_settings():
    tasks = thesis_cells(runs=5, seed=1)
    assert len(tasks) == 4 * 3 * 4
    kinds = {(t.simulation, t.scenario.distribution.kind, t.scenario.trajectory.kind)
             for t in tasks}
    assert kinds == {(k, *v) for k, v in THESIS_SIMULATIONS.items()}
    assert all(t.scenario.trajectory.length_m == 100 and t.runs == 5 for t in tasks)
    assert len({t.seed for t in tasks}) == len(tasks)


def test_comparison_puts_the_thesis_beside_ours():
    row = {"simulation": 1, "distribution": "halton", "trajectory": "straight", "n_tp": 150,
           "overlap_pct": 60.0, "status": "ok", **dict.fromkeys(TABLE_COLUMNS, 0.5)}
    missing = {**row, "simulation": 3, "n_tp": 25}
    c = comparison_rows([row, missing])
    assert c[0]["src_eps_pitch_deg"] == 4.08
    assert c[0]["ratio_eps_pitch_deg"] == pytest.approx(0.5 / 4.08)
    assert math.isnan(c[1]["src_eps_roll_deg"])
    md = comparison_markdown([row, missing])
    assert "| 1 | 150 | 60 | 0.50 / 0.95 | 0.50 / 4.08 |" in md
    assert "0.50 / -" in md
    assert ratio_summary([row])["eps_dir_z_m"] == pytest.approx((0.5 / 0.27,) * 2)
