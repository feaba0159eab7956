"""Generated scenarios (valid and not): a scenario is refused with an InputError naming the
parameter, or simulated; never another exception (the command line's promise of exit 2/3, no
traceback)."""

from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tmmkit.errors import InputError, NumericalError
from tmmkit.simulate.design import build_design
from tmmkit.simulate.propagate import monte_carlo
from tmmkit.simulate.scenario import make_scenario

NUM = st.one_of(st.floats(-50, 200), st.sampled_from([0.0, -1.0, 1e9, math.nan, math.inf]))

SCENARIOS = st.fixed_dictionaries({}, optional={
    "camera": st.fixed_dictionaries({}, optional={
        "preset": st.sampled_from(["lowcost", "action", "fullframe", "nope"]),
        "focal_mm": NUM, "pixel_um": NUM,
        "width_px": st.integers(-10, 3000), "height_px": st.integers(-10, 3000),
        "cx_px": NUM}),
    "survey": st.fixed_dictionaries({}, optional={
        "overlap_pct": NUM, "n_tp": st.integers(-5, 300), "tp_sigma_px": NUM,
        "gross_error_rate": st.floats(-0.5, 0.8),
        "shared_observations": st.booleans()}),
    "trajectory": st.fixed_dictionaries({"length_m": st.floats(-5, 25)}, optional={
        "kind": st.sampled_from(["straight", "curved", "zigzag"]), "radius_m": NUM,
        "slope_deg": NUM, "camera_height_m": NUM, "look": st.sampled_from(["left", "right"]),
        "divergence_deg": NUM}),
    "facade": st.fixed_dictionaries({}, optional={
        "distance_m": NUM, "height_m": NUM, "relief_m": NUM}),
    "distribution": st.fixed_dictionaries({}, optional={
        "kind": st.sampled_from(["grid", "halton", "bands", "poisson"]),
        "grid_step_m": st.floats(-1, 5), "density_per_m2": st.floats(-1, 60)}),
})

PLAUSIBLE = st.fixed_dictionaries({
    "camera": st.fixed_dictionaries({}, optional={
        "preset": st.sampled_from(["lowcost", "action", "fullframe"]),
        "focal_mm": st.floats(0.5, 50), "pixel_um": st.floats(0.3, 20)}),
    "survey": st.fixed_dictionaries({}, optional={
        "overlap_pct": st.floats(1, 99), "n_tp": st.integers(5, 200),
        "tp_sigma_px": st.floats(0.01, 5), "gross_error_rate": st.floats(0, 0.4),
        "shared_observations": st.booleans()}),
    "trajectory": st.fixed_dictionaries({"length_m": st.floats(1, 25)}, optional={
        "kind": st.sampled_from(["straight", "curved"]),
        "radius_m": st.one_of(st.floats(-200, -8), st.floats(8, 200)),
        "slope_deg": st.floats(-30, 30), "camera_height_m": st.floats(0.1, 15),
        "look": st.sampled_from(["left", "right"]), "divergence_deg": st.floats(-20, 20)}),
    "facade": st.fixed_dictionaries({}, optional={
        "distance_m": st.floats(0.6, 30), "height_m": st.floats(0.5, 30),
        "relief_m": st.floats(0, 2)}),
    "distribution": st.fixed_dictionaries({}, optional={
        "kind": st.sampled_from(["grid", "halton", "bands"]),
        "grid_step_m": st.floats(0.05, 2), "density_per_m2": st.floats(1, 60)}),
})


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(SCENARIOS, PLAUSIBLE))
def test_a_scenario_is_refused_by_name_or_simulated(data):
    try:
        sc = make_scenario(data)
    except InputError as e:
        assert ": " in str(e)
        return
    try:
        design = build_design(sc)
    except InputError as e:
        assert any(k in str(e) for k in ("survey.", "facade.", "trajectory.")), str(e)
        return
    try:
        mc = monte_carlo(design, 2, seed=0)
    except NumericalError:
        return
    assert mc.sigma.shape == (design.n_pairs + 1, 6)
