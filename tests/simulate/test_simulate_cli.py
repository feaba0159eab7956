"""``tmmkit simulate``: the design outputs, bad input (exit 2, the parameter named, no
traceback), and the same sweep on a Dask cluster started from the command line."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from dask_cluster import dask_cluster
from tmmkit.cli.main import main

ROOT = Path(__file__).resolve().parents[2]
SWEEP = """[sweep]
distributions = ["halton"]
trajectories = ["straight"]
n_tp = [25]
overlap_pct = [60, 80]
runs = 6
requirement_max = 0.5

[scenario.trajectory]
length_m = 20.0
"""
THESIS_COLUMNS = ("simulation,distribution,trajectory,n_tp,overlap_pct,eps_roll_deg,"
                  "eps_pitch_deg,eps_yaw_deg,eps_dir_y_m,eps_dir_z_m").split(",")


def _read(path: Path) -> list[dict]:
    with open(path, encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_design_writes_the_outputs(tmp_path, capsys):
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(SWEEP)
    out = tmp_path / "out"
    assert main(["simulate", "design", str(sweep), "--out", str(out), "--workers", "1",
                 "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "2 cells (2 with results)" in text
    assert "halton, straight: >= 60 % overlap with >= 25 tie points" in text
    rows = _read(out / "propagated_error.csv")
    assert list(rows[0])[:10] == THESIS_COLUMNS
    assert [r["overlap_pct"] for r in rows] == ["60", "80"]
    assert all(float(r["eps_dir_z_m"]) > 0 and r["status"] == "ok" for r in rows)
    for name in ("propagated_error.md", "growth.csv", "error_vs_overlap.png",
                 "error_vs_distance.png", "recommendation.md"):
        assert (out / name).stat().st_size > 100, name


@pytest.mark.parametrize(("files", "args", "named"), [
    ({"s.toml": '[distribution]\nkind = "poisson"\n'}, ["run", "s.toml"], "distribution.kind"),
    ({"s.toml": '[survey]\noverlap_pct = 5\nn_tp = 5\n[distribution]\nkind = "grid"\n'
                'grid_step_m = 3.0\n[trajectory]\nlength_m = 20.0\n'},
     ["run", "s.toml"], "survey.overlap_pct"),
    ({"s.toml": "[facade]\nheight_m = 1.0\ndistance_m = 2.0\n[trajectory]\n"
                "camera_height_m = 20.0\nlength_m = 10.0\n"}, ["run", "s.toml"],
     "facade.height_m"),
    ({"w.toml": '[sweep]\ndistributions = ["poisson"]\n'}, ["design", "w.toml", "--out", "o"],
     "sweep: distributions.0"),
    ({"w.toml": "[sweep]\nruns = 1\n"}, ["design", "w.toml", "--out", "o"], "runs"),
    ({"w.toml": "[sweeps]\n"}, ["design", "w.toml", "--out", "o"], "unknown table"),
    ({}, ["thesis", "--simulations", "5", "--out", "o"], "--simulations"),
    ({"w.toml": "[sweep]\nn_tp = [25]\noverlap_pct = [60]\nruns = 2\n"},
     ["design", "w.toml", "--out", "o", "--scheduler", "not-an-address"], "--scheduler"),
])
def test_bad_input_exit_2_naming_the_parameter(tmp_path, monkeypatch, capsys, files, args, named):
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", *args]) == 2
    err = capsys.readouterr().err
    assert named in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_run_prints_both_propagations(tmp_path, capsys):
    js = tmp_path / "r.json"
    assert main(["simulate", "run", str(ROOT / "examples/simulate/scenario.toml"), "--runs", "8",
                 "--json", str(js)]) == 0
    out = capsys.readouterr().out
    assert "Monte Carlo" in out and "dir_z [m]" in out
    data = json.loads(js.read_text())
    assert data["linear"]["dir_z"] > 0 and len(data["growth"]["dir_z"]) == data["n_pairs"] + 1


def test_same_sweep_on_a_dask_cluster_from_the_command_line(tmp_path, capsys):
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(SWEEP)
    with dask_cluster(tmp_path) as address:
        assert main(["simulate", "design", str(sweep), "--out", str(tmp_path / "dask"),
                     "--scheduler", address, "--no-progress"]) == 0
    assert main(["simulate", "design", str(sweep), "--out", str(tmp_path / "local"),
                 "--workers", "1", "--no-progress"]) == 0
    capsys.readouterr()

    def numbers(folder):
        return [{k: v for k, v in r.items() if k != "seconds"}
                for r in _read(tmp_path / folder / "propagated_error.csv")]

    assert numbers("dask") == numbers("local")
