"""`tmmkit fuse batch`: a survey of three drives (two simulated with known truth, one broken) on
local processes and on a 2-worker Dask cluster started from the command line; the same numbers,
the broken drive listed with its error, the others fused and summarised."""

from __future__ import annotations

import csv

import pytest

from dask_cluster import dask_cluster
from tmmkit.cli.main import main
from tmmkit.fusion.drives import DriveTask, find_drives, fuse_drive
from tmmkit.simulate.drive import DriveSpec, simulate_drive


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    root = tmp_path_factory.mktemp("survey")
    for name, seed in (("drive_a", 1), ("drive_b", 2)):
        d = simulate_drive(DriveSpec(duration=60.0, gnss_rate=5.0, gnss_white=1.0,
                                     gnss_correlated=0.5, speed_scale_error=0.02, seed=seed))
        d.write(root / name)  # gnss.csv, odometer.csv, reference.csv: inputs named by role
    # drive_b also carries a configuration: its file wins over the role names
    (root / "drive_b" / "fuse.toml").write_text(
        'gnss = "gnss.csv"\nodometer = "odometer.csv"\nreference = "reference.csv"\n'
        'model = "ctrv"\nfilter = "ekf"\n')
    bad = root / "drive_c"
    bad.mkdir()
    (bad / "gnss.csv").write_text("time,lat,lon\n1.0,abc,7.0\n")
    return root


def rows(folder):
    with open(folder / "summary.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_finding_the_drives(survey, tmp_path):
    tasks = find_drives([survey], tmp_path, filter="ekf", model=None)
    assert [t.name for t in tasks] == ["drive_a", "drive_b", "drive_c"]
    assert tasks[0].overrides == {"filter": "ekf"}  # None values are not overrides
    lst = tmp_path / "drives.txt"
    lst.write_text(f"# two drives\n{survey / 'drive_a'}\n{survey / 'drive_a'}  # again\n")
    assert [t.name for t in find_drives([lst])] == ["drive_a", "drive_a-2"]


def test_a_broken_drive_is_a_row_not_a_crash(survey):
    row = fuse_drive(DriveTask("drive_c", survey / "drive_c"))
    assert row["status"] == "failed" and row["exit_code"] == 2
    assert "drive_c/gnss.csv" in row["error"] and "\n" not in row["error"]


def test_local_and_dask_give_the_same_survey(survey, tmp_path, capsys):
    local = tmp_path / "local"
    assert main(["fuse", "batch", str(survey), "--out", str(local), "--workers", "2"]) == 2
    out = capsys.readouterr().out
    assert "failed: drive_c:" in out
    r = rows(local)
    assert [x["drive"] for x in r] == ["drive_a", "drive_b", "drive_c"]
    assert [x["status"] for x in r] == ["ok", "ok", "failed"]
    for x in r[:2]:
        # 1.1 m fixes and a 2 % odometer error: every drive's recommended solution beats them
        rec = float(x[f"rmse_2d_{x['recommended']}"])
        assert rec < float(x["rmse_2d_gnss"]), x
        assert (local / x["drive"] / "report.html").is_file()
        assert abs(float(x["odometer_scale"]) - 1 / 1.02) < 0.01
    index = (local / "index.html").read_text()
    assert 'href="drive_a/report.html"' in index and "drive_c" in index
    assert "| drive_c | failed |" in (local / "summary.md").read_text()
    assert not (local / "drive_c").exists()  # nothing half-written for the broken drive

    with dask_cluster(tmp_path) as address:
        dask = tmp_path / "dask"
        assert main(["fuse", "batch", str(survey), "--out", str(dask), "--scheduler",
                     address]) == 2
    capsys.readouterr()

    def numbers(rs):
        return [{k: v for k, v in x.items() if k not in ("seconds",)} for x in rs]

    assert numbers(rows(dask)) == numbers(r)
