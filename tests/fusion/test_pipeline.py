"""The fusion pipeline end to end: a simulated drive in the generic formats (truth known), the real
Berlin drive, outages, outputs, and bad input through the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from simdrive import FRAME, LEVER_GNSS, LEVER_REF, ORIGIN, write_drive
from tmmkit.cli.main import main
from tmmkit.errors import InputError
from tmmkit.fusion.config import load_config, make_config
from tmmkit.fusion.pipeline import run_fusion

LEVERS = {"lever_gnss": tuple(LEVER_GNSS), "lever_reference": tuple(LEVER_REF)}


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    return write_drive(tmp_path_factory.mktemp("drive"))


def _run(d, **kw):
    base = {
        "gnss": d / "gnss_ll.csv",
        "odometer": d / "odometer.csv",
        "reference": d / "reference.csv",
        "model": "ctrv",
        "filter": "ekf",
        # the noise levels as declared: these tests are about formats, lever arms and outages
        # (tests/fusion/test_guarantee.py and test_noise_tuning.py test the estimation)
        "noise_estimation": "none",
        **LEVERS,
    }
    base.update(kw)
    return run_fusion(make_config(**base))


@pytest.mark.parametrize(("model", "filt"), [("ctrv", "ekf"), ("ctra", "ukf"), ("ctra", "ekf")])
def test_simulated_drive_is_recovered(drive, model, filt):
    d, _ = drive
    r = _run(d, model=model, filter=filt)
    m = r.evaluation.metrics
    # Noise-free fixes (declared 1.5 m) and a perfect odometer: centimetres, after the lever arms;
    # the fixes themselves agree with the reference to the reference heading's 1 cm.
    assert m["gnss"]["delta2d_rmse"] < 0.02
    assert m["smoothed"]["delta2d_rmse"] < 0.10, m["smoothed"]
    assert m["filtered"]["delta2d_rmse"] < 0.15, m["filtered"]
    # the odometer scale is a state (self_calibration auto): centimetres either way, the
    # smoother within 2 cm of the filter on these noise-free fixes
    assert m["smoothed"]["delta2d_rmse"] <= m["filtered"]["delta2d_rmse"] + 0.02
    assert abs(r.calibration.yaw_rate_bias) < 1e-4  # the simulated yaw rate has no bias
    sc = r.info["self_calibration"]
    assert abs(sc["odometer_scale"] - 1.0) < 3 * sc["odometer_scale_std"] < 0.02


@pytest.mark.parametrize("model", ["cv", "act"])
def test_cartesian_velocity_models_run_through_the_stop(drive, model):
    # CV and ACT carry no heading of their own: at a stop it is lost (the zero-velocity update
    # and the 1 cm/s heading guard keep the filter regular) and relearned from GNSS afterwards.
    d, _ = drive
    r = _run(d, model=model)
    m = r.evaluation.metrics
    assert np.isfinite(m["smoothed"]["delta2d_rmse"]) and m["smoothed"]["n_epochs"] > 3000


def test_lever_arms_matter_by_their_size(drive):
    d, _ = drive
    r = _run(d, lever_gnss=(0.0, 0.0))
    # the antenna is |(0.8, 0.3)| = 0.854 m from the reference point: ignoring that costs it
    assert r.evaluation.metrics["gnss"]["delta2d_mean"] == pytest.approx(
        np.hypot(0.8, 0.3), abs=0.01
    )
    assert r.evaluation.metrics["smoothed"]["delta2d_mean"] > 0.5


@pytest.mark.parametrize("variant", ["utm", "local", "pulses"])
def test_every_input_format_gives_the_same_trajectory(drive, variant):
    d, _ = drive
    kw = {
        "utm": {"gnss": d / "gnss_utm.csv", "crs": "32632"},
        "local": {"gnss": d / "gnss_local.csv", "crs": "local", "origin": ORIGIN},
        "pulses": {"odometer": d / "pulses.csv", "odometer_gain": 135.90},
    }[variant]
    r = _run(d, **kw)
    # pulses carry no yaw rate; 0.05 m with a known scale, 0.11 m with the scale as a state
    limit = 0.3 if variant == "pulses" else 0.15
    assert r.evaluation.metrics["smoothed"]["delta2d_rmse"] < limit


def test_outage_bridging_on_the_simulated_drive(drive):
    d, _ = drive
    r = _run(d, outages=[(21.0, 31.0)])
    drift = r.outage_drift["smoothed"]
    assert drift["t0"].tolist() == [21.0] and drift["n_empty"] == 0
    # a perfect odometer bridges a 10 s outage (80 m, into a turn): what is left is the heading
    # at the outage start, known to ~ sigma_GNSS / baseline from fixes declared at 1.5 m
    assert drift["end_drift"][0] < 1.0
    assert r.outage_drift["filtered"]["end_drift"][0] < 3.0
    assert drift["end_drift"][0] < r.outage_drift["filtered"]["end_drift"][0]


def test_config_file_and_cli_outputs(drive, tmp_path, capsys):
    d, _ = drive
    cfg = tmp_path / "run.toml"
    cfg.write_text(
        f'[fusion]\ngnss = "{d / "gnss_ll.csv"}"\nodometer = "{d / "odometer.csv"}"\n'
        f'reference = "{d / "reference.csv"}"\nmodel = "ctrv"\nfilter = "ekf"\n'
        f"lever_gnss = [0.8, 0.3]\nlever_reference = [-0.5, 0.0]\n"
    )
    assert load_config(cfg).lever_gnss == (0.8, 0.3)
    out = tmp_path / "out"
    code = main(["fuse", str(cfg), "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    names = {p.name for p in out.iterdir()}
    assert {
        "trajectory.gpkg",
        "trajectory.geojson",
        "trajectory.kml",
        "trajectory.csv",
        "metrics.json",
        "report.html",
        "tracks.png",
        "error.png",
        "speed.png",
    } <= names
    m = json.loads((out / "metrics.json").read_text())
    for sol in ("gnss", "filtered", "smoothed"):
        for key in (
            "delta2d_mean",
            "delta2d_std",
            "delta2d_rmse",
            "delta2d_median",
            "delta2d_p95",
            "delta2d_max",
            "n_epochs",
        ):
            assert key in m[sol], (sol, key)
    assert m["smoothed"]["delta2d_rmse"] < 0.10
    assert "smoothed" in captured.out and "RMSE" in captured.out


@pytest.mark.parametrize(
    ("files", "flags", "message"),
    [
        ({"g.csv": "a,b\n1,2\n"}, ["--gnss", "g.csv"], "g.csv"),
        ({"g.txt": "hello world\n"}, ["--gnss", "g.txt"], "g.txt"),
        (
            {"g.csv": "time,lat,lon\n0,45,7\n2,45.0001,7\n1,45.0002,7\n"},
            ["--gnss", "g.csv"],
            "line 4",
        ),
        (
            {"g.csv": "time,e,n\n0,1,2\n1,2,3\n2,3,4\n"},
            ["--gnss", "g.csv"],
            "coordinate reference system",
        ),
    ],
)
def test_bad_input_names_the_file_and_writes_nothing(tmp_path, capsys, files, flags, message):
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    out = tmp_path / "out"
    args = [
        "fuse",
        *[str(tmp_path / f) if f.endswith((".csv", ".txt")) else f for f in flags],
        "--out",
        str(out),
    ]
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2, err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not out.exists() or not any(out.iterdir())


def test_gnss_and_odometer_that_do_not_overlap(drive, tmp_path, capsys):
    d, _ = drive
    late = tmp_path / "late.csv"
    late.write_text("time,speed\n1000,1\n1001,1\n1002,1\n")
    code = main(
        [
            "fuse",
            "--gnss",
            str(d / "gnss_ll.csv"),
            "--odometer",
            str(late),
            "--out",
            str(tmp_path / "o"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "do not overlap" in err
    assert not (tmp_path / "o").exists()


def test_config_errors_name_the_key(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text('gnss = "x.csv"\nfilter = "kalmanx"\n')
    with pytest.raises(InputError, match="filter"):
        load_config(cfg)
    cfg.write_text('gnss = "x.csv"\nunknown_key = 1\n')
    with pytest.raises(InputError, match="unknown_key"):
        load_config(cfg)


def test_frame_of_the_simulated_drive():
    assert FRAME.origin == ORIGIN


def test_berlin_drive(shared_data):
    d = shared_data / "smartloc-berlin-potsdamer-platz"
    r = run_fusion(
        make_config(
            gnss=d / "Berlin_Potsdamer_Platz_Input.txt",
            reference=d / "Berlin_Potsdamer_Platz_GT.txt",
            model="ctra",
            filter="ekf",
        )
    )
    m = r.evaluation.metrics
    # plain LS fixes as documented (median ~28 m); the robust (one-sided nlos) fixes halve the
    # median; fusion and smoothing better again (this version: medians 27.8 / 13.5 / 8.4 / 8.5 m,
    # RMSE 34.6 / 28.0 / 13.2 / 9.9 m).
    assert m["gnss"]["delta2d_median"] == pytest.approx(27.8, abs=1.0)
    assert m["gnss_robust"]["delta2d_median"] < 0.5 * m["gnss"]["delta2d_median"]
    assert (
        m["smoothed"]["delta2d_rmse"]
        < m["filtered"]["delta2d_rmse"]
        < m["gnss_robust"]["delta2d_rmse"]
    )
    assert m["smoothed"]["delta2d_rmse"] < 12.0
    assert m["smoothed"]["n_epochs"] == 1372
    # the yaw-rate bias of this drive's odometry (truth-fitted dead reckoning: 9.9e-4 rad/s)
    assert r.calibration.yaw_rate_bias == pytest.approx(9.9e-4, abs=1.5e-4)
    # the tight adjustment (pseudoranges + odometer, self-tuning mixture): below the 8.0 m RMSE
    # (mean 7.6 m) of the robust factor graph of Pfeifer & Protzel on this drive; this
    # version: RMSE 5.53 m, mean 5.23 m, p95 8.22 m
    tight = m["tight"]
    assert tight["delta2d_rmse"] < 6.0
    assert tight["delta2d_mean"] < 5.6
    assert tight["delta2d_p95"] < 9.0
    assert tight["n_epochs"] == 1372
    info = r.info["tight"]
    assert info["converged"]
    assert info["yaw_rate_bias_rad_s"] == pytest.approx(9.9e-4, abs=1.5e-4)


def test_odometer_gain_flag_reaches_the_reader(drive, tmp_path, capsys):
    d, _ = drive
    code = main(
        [
            "fuse",
            "--gnss",
            str(d / "gnss_ll.csv"),
            "--odometer",
            str(d / "pulses.csv"),
            "--odometer-gain",
            "135.90",
            "--reference",
            str(d / "reference.csv"),
            "--model",
            "ctrv",
            "--filter",
            "ekf",
            "--lever-gnss",
            "0.8,0.3",
            "--lever-reference",
            "-0.5,0",
        ]
    )
    out = capsys.readouterr()
    assert code == 0, out.err
    assert "smoothed" in out.out


def test_tight_needs_pseudoranges_and_an_odometer(drive, tmp_path, capsys):
    d, _truth = drive
    with pytest.raises(InputError, match="pseudoranges"):
        _run(d, tight=True)
    assert "tight" not in _run(d).solutions  # auto: positions only, no tight adjustment
    out = tmp_path / "out"
    code = main(["fuse", "--gnss", str(d / "gnss_ll.csv"), "--tight", "--out", str(out)])
    assert code == 2
    assert "pseudoranges" in capsys.readouterr().err
    assert not out.exists()
