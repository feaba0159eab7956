"""Scenario files: defaults, camera presets and calibrations, errors that name the parameter."""

from __future__ import annotations

import math

import pytest

from tmmkit.errors import InputError
from tmmkit.simulate.scenario import CAMERA_PRESETS, load_scenario, make_scenario


def test_defaults_are_the_thesis_survey():
    sc = make_scenario({})
    assert sc.camera.preset == "lowcost"
    assert sc.survey.tp_sigma_px == 0.15
    assert sc.trajectory.length_m == 100.0 and sc.trajectory.camera_height_m == 1.5
    assert sc.trajectory.look == "left"
    assert sc.facade.relief_m == 0.2
    # 3.5 mm / 4.65 um = 752.7 px; 1024 px wide: 68.4 deg horizontal field of view
    assert sc.camera.c_px == pytest.approx(752.688, abs=1e-3)
    assert sc.camera.fov_deg[0] == pytest.approx(68.45, abs=0.01)


def test_user_calibration_and_preset_override():
    sc = make_scenario({"camera": {"focal_mm": 8.0, "pixel_um": 5.0, "width_px": 2000,
                                   "height_px": 1500, "cx_px": 3.0}})
    assert sc.camera.preset is None and sc.camera.c_px == pytest.approx(1600.0)
    sc = make_scenario({"camera": {"preset": "action", "focal_mm": 3.0}})
    assert sc.camera.width_px == CAMERA_PRESETS["action"]["width_px"]
    assert sc.camera.c_px == pytest.approx(1500.0)


@pytest.mark.parametrize(("data", "named"), [
    ({"distribution": {"kind": "poisson"}}, "distribution.kind"),
    ({"survey": {"overlap_pct": 120}}, "survey.overlap_pct"),
    ({"survey": {"n_tp": 3}}, "survey.n_tp"),
    ({"trajectory": {"kind": "curved", "radius_m": 4.0}}, "trajectory.radius_m"),
    ({"trajectory": {"divergence_deg": 10.0}}, "trajectory.divergence_deg"),
    ({"camera": {"preset": "hasselblad"}}, "camera"),
    ({"facade": {"colour": "red"}}, "facade.colour"),
    ({"distribution": {"bands": {"mean_height_m": 20.0}}}, "distribution.bands"),
])
def test_bad_values_name_the_parameter(data, named):
    with pytest.raises(InputError, match=named.replace(".", r"\.")):
        make_scenario(data)


def test_load_from_toml(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[survey]\noverlap_pct = 70\n[trajectory]\nkind = "curved"\nradius_m = 60\n')
    sc = load_scenario(p)
    assert sc.survey.overlap_pct == 70 and sc.trajectory.radius_m == 60
    assert math.isclose(sc.with_(**{"survey.n_tp": 25}).survey.n_tp, 25)
    p.write_text("[survey\n")
    with pytest.raises(InputError, match="not valid TOML"):
        load_scenario(p)
