"""Regression tests of issue 9 item 7: small things a user meets (reruns into an output folder,
the report's settings, the odometer line, bare `tmmkit fuse`, the help, table titles)."""

from __future__ import annotations

import json
import re
from pathlib import Path
from types import SimpleNamespace

import pytest

from simdrive import LEVER_GNSS, LEVER_REF, write_drive
from tmmkit import data
from tmmkit.cli.main import main
from tmmkit.fusion.config import make_config
from tmmkit.fusion.outputs import MANIFEST, _settings

LEVERS = [
    "--lever-gnss",
    "{},{}".format(*LEVER_GNSS),
    "--lever-reference",
    "{},{}".format(*LEVER_REF),
]


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    d, _ = write_drive(tmp_path_factory.mktemp("drive"))
    return d


def run(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def fuse(capsys, d: Path, out: Path, *extra):
    return run(
        capsys,
        "fuse",
        "--gnss",
        d / "gnss_ll.csv",
        "--model",
        "ctrv",
        "--filter",
        "ekf",
        *LEVERS,
        "--out",
        out,
        *extra,
    )


def test_rerun_removes_the_earlier_runs_stale_files(capsys, drive, tmp_path):
    out = tmp_path / "out"
    code, stdout, err = fuse(capsys, drive, out, "--reference", drive / "reference.csv")
    assert code == 0, err
    first = {p.name for p in out.iterdir()}
    assert {"error.png", "tracks.png", "report.html", "metrics.json", MANIFEST} <= first
    listed = json.loads((out / MANIFEST).read_text())
    assert listed["tool"] == "tmmkit" and set(listed["files"]) == first - {MANIFEST}
    # without an odometer: no made-up scale line
    assert "odometer: none (GNSS only)" in stdout
    assert "scale 1.00000" not in stdout
    code, stdout, err = fuse(capsys, drive, out, "--odometer", drive / "odometer.csv")
    assert code == 0, err
    second = {p.name for p in out.iterdir()}
    assert "error.png" not in second  # no reference this time: the earlier plot is gone
    assert second == first - {"error.png"}
    assert set(json.loads((out / MANIFEST).read_text())["files"]) == second - {MANIFEST}
    # the scale is a filter state (self_calibration auto): printed with its sigma
    assert re.search(r"^odometer: scale \d\.\d{5} \+- \d\.\d{5} \(a state\), yaw-rate bias ",
                     stdout, re.M)


def test_a_folder_not_made_by_tmmkit_is_refused(capsys, drive, tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me\n")
    code, _, err = fuse(capsys, drive, out)
    assert code == 2
    assert err.strip() == (
        f"error: --out {out}: the folder is not empty and was not written by tmmkit "
        f"(no {MANIFEST}); give a new or empty folder"
    )
    assert [p.name for p in out.iterdir()] == ["notes.txt"]
    assert (out / "notes.txt").read_text() == "keep me\n"
    assert not list(tmp_path.glob(".mine.*"))  # no staging folder left beside it


def test_an_empty_folder_is_fine_and_a_file_is_refused(capsys, drive, tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    code, _, err = fuse(capsys, drive, out)
    assert code == 0, err
    assert (out / MANIFEST).is_file() and (out / "report.html").is_file()
    f = tmp_path / "afile"
    f.write_text("x")
    code, _, err = fuse(capsys, drive, f)
    assert code == 2
    assert "Invalid value for '--out'" in err and len(err.strip().splitlines()) == 1


def _fake_run(odometer_source, tight):
    cfg = make_config(gnss=Path("Berlin_Input.txt"))
    odo = None if odometer_source is None else SimpleNamespace(source=odometer_source)
    info = {"feeding": "every measurement at its own time", "tight": tight, "batch": None}
    return SimpleNamespace(config=cfg, inputs=SimpleNamespace(odometer=odo), info=info)


def test_settings_show_the_odometer_and_tight_that_were_used():
    # Berlin: the odometer comes from the smartLoc GNSS file, tight runs automatically
    s = _settings(_fake_run("Berlin_Input.txt", {"estimator": "mixture"}))
    assert s["odometer"] == "Berlin_Input.txt"
    assert s["tight"] == "yes (mixture)"
    s = _settings(_fake_run(None, None))
    assert s["odometer"] == "none"
    assert s["tight"] == "no"


def test_settings_of_a_real_run(drive):
    from tmmkit.fusion.pipeline import run_fusion

    cfg = make_config(
        gnss=drive / "gnss_ll.csv", odometer=drive / "odometer.csv", model="ctrv", filter="ekf"
    )
    s = _settings(run_fusion(cfg))
    assert s["odometer"] == str(drive / "odometer.csv")
    assert s["tight"] == "no"  # positions, not pseudoranges: no tight adjustment
    assert s["batch"].startswith("yes")  # fixes and an odometer: the batch adjustment runs


def test_batch_needs_an_odometer(capsys, drive, tmp_path):
    code, out, err = run(capsys, "fuse", "run", "--gnss", str(drive / "gnss_ll.csv"), "--batch",
                         "--out", str(tmp_path / "o"))
    assert code == 2 and out == ""
    assert err == "error: batch = true needs an odometer\n"
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("args", [["fuse"], ["fuse", "run"], ["fuse", "--model", "cv"]])
def test_bare_fuse_is_a_short_usage_error(capsys, args):
    code, out, err = run(capsys, *args)
    assert code == 2
    assert out == ""
    cmd = "tmmkit fuse run"
    assert err == f"error: missing --gnss FILE (or a CONFIG.toml) (see '{cmd} --help')\n"


def test_bare_groups_print_their_help(capsys):
    code, out, err = run(capsys, "robust")
    assert code == 0 and err == ""
    assert out.startswith("Usage: tmmkit robust [OPTIONS] COMMAND [ARGS]...")


def test_top_level_help_promises_only_what_exists(capsys):
    code, out, _ = run(capsys, "--help")
    assert code == 0
    assert (
        "Integrated Terrestrial Mobile Mapping: robust estimation, motion models and\n"
        "  filters, GNSS and odometer fusion, photogrammetry, survey design by\n"
        "  simulation." in out
    )
    assert "simulate  Survey design by simulation" in out  # the promise is a command


def test_table_titles_name_the_file_and_do_not_break(capsys, tmp_path):
    deep = tmp_path / ("a_rather_long_folder_name_" * 3) / "inputs"
    deep.mkdir(parents=True)
    src = deep / "stackloss.csv"
    src.write_text(Path(data.path("robust", "stackloss.csv")).read_text())
    code, out, err = run(capsys, "robust", "fit", src, "-m", "huber")
    assert code == 0, err
    assert out.splitlines()[0].rstrip() == (
        "huber on stackloss.csv: m = 21, n = 4; covariance huber-H1, 95% intervals normal")
    code, out, err = run(capsys, "robust", "compare", src, "--methods", "ls,huber")
    assert code == 0, err
    assert out.splitlines()[0].rstrip() == "robust comparison on stackloss.csv"
    assert max(len(line) for line in out.splitlines()) <= 120
