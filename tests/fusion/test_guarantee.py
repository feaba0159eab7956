"""The issue-10 case as a test: a good receiver (fixes correlated over seconds), a wheel speed
3 % high, no yaw rate. With the defaults (odometer scale as a filter state, noise levels by
maximum likelihood of the innovations) neither the filtered nor the smoothed trajectory is
worse than the fixes; the scale state recovers the error; metrics.json carries the blocks."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tmmkit.fusion.config import make_config
from tmmkit.fusion.outputs import write_outputs
from tmmkit.fusion.pipeline import run_fusion
from tmmkit.simulate.drive import DriveSpec, simulate_drive


@pytest.fixture(scope="module")
def run_and_drive(tmp_path_factory):
    spec = DriveSpec(duration=90.0, gnss_rate=10.0, gnss_white=0.5, gnss_correlated=1.0,
                     gnss_tau=10.0, speed_scale_error=0.03, yaw_rate=False, stop=False, seed=42)
    drive = simulate_drive(spec)
    paths = drive.write(tmp_path_factory.mktemp("drive"))
    cfg = make_config(gnss=paths["gnss"], odometer=paths["odometer"], reference=paths["reference"])
    return run_fusion(cfg), drive, tmp_path_factory.mktemp("out")


def test_never_worse_than_the_fixes(run_and_drive):
    run, drive, _ = run_and_drive
    m = run.evaluation.metrics
    fixes = m["gnss"]["delta2d_rmse"]
    assert fixes == pytest.approx(drive.gnss_rmse(), rel=0.05)
    assert m["filtered"]["delta2d_rmse"] < fixes, m["filtered"]
    assert m["smoothed"]["delta2d_rmse"] < fixes, m["smoothed"]


def test_the_scale_state_recovers_the_odometer_error(run_and_drive):
    run, _, _ = run_and_drive
    sc = run.info["self_calibration"]
    # the odometer reads 3 % high: true speed = reading / 1.03
    assert abs(sc["odometer_scale"] - 1 / 1.03) < max(3 * sc["odometer_scale_std"], 0.003)
    assert sc["odometer_scale_std"] < 0.01
    assert "yaw_rate_bias" not in sc  # no yaw rate in this drive


def test_noise_and_consistency_blocks(run_and_drive):
    run, _, out = run_and_drive
    tun = run.info["noise_estimation"]
    # fixes of ~1.1 m per axis declared at the 3 m floor: the sigmas come down
    assert tun["gnss_sigma_factor"] < 0.8 and tun["evaluations"] <= 30
    write_outputs(run, out / "r")
    doc = json.loads((out / "r" / "metrics.json").read_text())
    g = doc["consistency"]["gnss"]
    assert g["dim"] == 2 and g["n"] > 800
    # maximum likelihood puts the GNSS NIS mean near its expectation (2)
    assert 1.0 < g["nis_mean"] < 3.0
    assert 0.0 <= g["outside_95"] <= 0.25
    assert doc["self_calibration"]["odometer_scale"] == pytest.approx(
        run.info["self_calibration"]["odometer_scale"]
    )
    assert np.isfinite(doc["noise_estimation"]["process_factor"])


def test_recommended_solution_is_chosen_from_the_runs_own_sigmas():
    from tmmkit.fusion.pipeline import recommend_solution
    from tmmkit.io.trajectory import LocalFrame, Trajectory

    frame = LocalFrame.enu(45.0, 7.0, 0.0)
    t = np.arange(5.0)

    def tr(sig):
        return Trajectory(t=t, e=t, n=t, frame=frame, sigma_e=np.full(5, sig),
                          sigma_n=np.full(5, sig))

    rec = recommend_solution({"filtered": tr(2.0), "smoothed": tr(1.0), "gnss": tr(0.1)})
    assert rec["solution"] == "smoothed"  # the raw fixes are never recommended
    assert rec["rms_sigma_2d"]["smoothed"] == pytest.approx(np.sqrt(2.0))
    # equal sigmas: the order of preference (tight, smoothed, filtered)
    rec = recommend_solution({"filtered": tr(1.0), "smoothed": tr(1.0), "tight": tr(1.0)})
    assert rec["solution"] == "tight"
    assert recommend_solution({"gnss": tr(1.0)})["solution"] is None
    # a smoothed solution whose residuals are correlated (variance inflation 19: rho 0.9) loses
    # to a batch solution with twice its sigma and white residuals: 1.41 x sqrt(19) > 2.83
    rec = recommend_solution({"smoothed": tr(1.0), "batch": tr(2.0)},
                             {"smoothed": 19.0, "batch": 1.0})
    assert rec["solution"] == "batch"
    assert rec["rms_sigma_2d_inflated"]["smoothed"] == pytest.approx(np.sqrt(2.0 * 19.0))


def test_the_batch_adjustment_is_a_solution(run_and_drive):
    # the robust batch adjustment of the fixes (tmmkit.fusion.batch) runs by default with an
    # odometer: it finds the receiver's correlated error and carries it as states, recovers the
    # scale and beats the fixes (1.24 m against 1.65 m; filtered 1.40, smoothed 1.27)
    run, drive, out = run_and_drive
    m = run.evaluation.metrics
    b = run.info["batch"]
    assert m["batch"]["delta2d_rmse"] < 0.8 * m["gnss"]["delta2d_rmse"]  # 0.75 measured
    assert b["correlated_states"] and b["fix_error_structure"]["significant"]
    assert abs(b["odometer_scale"] - 1 / 1.03) < max(3 * b["odometer_scale_std"], 0.003)
    tr = run.solutions["batch"].to_frame(drive.frame)
    te, tn = drive.truth_at(tr.t)
    nees = np.mean(((tr.e - te) / tr.sigma_e) ** 2 + ((tr.n - tn) / tr.sigma_n) ** 2)
    # 10.7 measured: on 90 s without a yaw rate the structure function finds tau 1.9 s for the
    # true 10 s (the odometer's drift terms compete with it), so the sigmas are optimistic;
    # the smoothed solution's NEES on this drive is ~20
    assert 0.3 < nees < 15.0
    write_outputs(run, out / "b")
    doc = json.loads((out / "b" / "metrics.json").read_text())
    assert doc["batch"]["delta2d_rmse"] == pytest.approx(m["batch"]["delta2d_rmse"])
    assert doc["run"]["batch"]["iterations"] == b["iterations"]
    assert "batch adjustment of the fixes" in (out / "b" / "report.html").read_text()
