"""Propagation along the trajectory: Monte Carlo and linear agree; seeds do not depend on how
the runs are batched; the error grows along the trajectory."""

from __future__ import annotations

import numpy as np
import pytest

from tmmkit.simulate import propagate
from tmmkit.simulate.design import build_design
from tmmkit.simulate.propagate import linear, monte_carlo
from tmmkit.simulate.scenario import make_scenario


@pytest.fixture(scope="module")
def straight():
    return build_design(make_scenario({"survey": {"overlap_pct": 70, "n_tp": 50},
                                       "trajectory": {"length_m": 40.0}}))


def test_monte_carlo_agrees_with_linear_within_10_percent(straight):
    mc = monte_carlo(straight, 600, seed=3)
    li = linear(straight)
    for comp in ("roll", "pitch", "yaw", "dir_y", "dir_z"):
        assert mc.end[comp] == pytest.approx(li.end[comp], rel=0.10), comp
    # the growth: zero at the start, rising to the end (linear, every frame)
    g = li.sigma[:, propagate.COMPONENTS.index("dir_z")]
    assert g[0] == 0 and g[-1] == g.max() and g[len(g) // 2] < 0.6 * g[-1]
    assert mc.converged == 1.0


def test_runs_do_not_depend_on_batching(straight, monkeypatch):
    a = monte_carlo(straight, 12, seed=5).sigma
    monkeypatch.setattr(propagate, "CHUNK_OBSERVATIONS", 1)  # one run per batch
    b = monte_carlo(straight, 12, seed=5).sigma
    assert np.array_equal(a, b)
    assert not np.array_equal(a, monte_carlo(straight, 12, seed=6).sigma)


def test_wrong_matches_spoil_the_plain_adjustment():
    base = {"survey": {"overlap_pct": 70, "n_tp": 25}, "trajectory": {"length_m": 15.0}}
    clean = monte_carlo(build_design(make_scenario(base)), 20, seed=1)
    base["survey"]["gross_error_rate"] = 0.1
    dirty = monte_carlo(build_design(make_scenario(base)), 20, seed=1)
    assert dirty.end["dir_z"] > 5 * clean.end["dir_z"]
