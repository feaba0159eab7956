"""Speed and scale (issue 10 item 8) in a whole run: the rates of every output format and the
report's map, the adjustments skipped above adjust_max_epochs with a note, bad rates on the
command line."""

from __future__ import annotations

import json

import pytest

from simdrive import LEVER_GNSS, LEVER_REF, write_drive
from tmmkit.cli.main import main
from tmmkit.fusion.config import make_config
from tmmkit.fusion.outputs import write_outputs
from tmmkit.fusion.pipeline import run_fusion

pyogrio = pytest.importorskip("pyogrio", reason="pyogrio (GDAL) is the GeoPackage writer")
from pyogrio.raw import read  # noqa: E402


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d, _ = write_drive(tmp_path_factory.mktemp("drive"))
    cfg = make_config(gnss=d / "gnss_ll.csv", odometer=d / "odometer.csv",
                      reference=d / "reference.csv", lever_gnss=tuple(LEVER_GNSS),
                      lever_reference=tuple(LEVER_REF), batch=False, noise_estimation="none")
    return run_fusion(cfg)


def _points(path, layer):
    return len(read(path, layer=layer)[2])


def test_default_rates_in_every_format(run, tmp_path):
    """Defaults: every epoch in the GeoPackage and the CSV; 1 Hz in the KML, the GeoJSON and
    the report's map (the 60 s drive: 61 epochs a layer; the 50 Hz filter 3001 epochs)."""
    files = write_outputs(run, tmp_path / "out")
    n_full = len(run.solutions["smoothed"])
    assert n_full == 3001  # the odometer's 50 Hz epochs
    assert _points(files["gpkg"], "smoothed_points") == n_full
    assert sum(1 for _ in files["csv"].open()) == n_full + 1
    assert _points(files["kml"], "smoothed_points") == 61
    doc = json.loads(files["geojson"].read_text())
    by_layer = {}
    for f in doc["features"]:
        key = (f["properties"]["layer"], f["geometry"]["type"])
        by_layer[key] = by_layer.get(key, 0) + 1
    assert by_layer[("smoothed", "Point")] == 61 and by_layer[("gnss", "Point")] == 61
    assert by_layer[("reference", "Point")] == 61  # the 10 Hz reference at 1 Hz
    html = files["report"].read_text()
    data = json.loads(html.split("var data = ")[1].split(", classes = ")[0])
    sm = next(x for x in data if x["name"] == "smoothed")
    n_map = sum(len(r["pts"]) for r in sm["runs"]) - (len(sm["runs"]) - 1)  # shared ends
    assert 2 <= n_map <= 61 and sm["n"] == 61


def test_chosen_rates(run, tmp_path):
    cfg = run.config.model_copy(update={"output_rate": 10.0, "map_rate": "gnss",
                                        "map_tolerance": 0.0})
    r = type(run)(**{**run.__dict__, "config": cfg})
    files = write_outputs(r, tmp_path / "out")
    assert _points(files["gpkg"], "smoothed_points") == 601
    assert _points(files["kml"], "smoothed_points") == 61  # the 1 Hz fixes
    line = read(files["kml"], layer="smoothed")[2]
    import shapely

    assert shapely.get_num_points(shapely.from_wkb(line)[0]) == 61  # no simplification


def test_metrics_unchanged_by_rates(run, tmp_path):
    """The rates change what is written, never the metrics (computed at full rate)."""
    cfg = run.config.model_copy(update={"map_rate": "full", "output_rate": 2.0})
    r = type(run)(**{**run.__dict__, "config": cfg})
    a = json.loads(write_outputs(run, tmp_path / "a")["metrics"].read_text())
    b = json.loads(write_outputs(r, tmp_path / "b")["metrics"].read_text())
    for key in ("gnss", "filtered", "smoothed"):
        assert a[key] == b[key]


def test_adjustment_skipped_above_the_limit(tmp_path):
    d, _ = write_drive(tmp_path)
    cfg = make_config(gnss=d / "gnss_ll.csv", odometer=d / "odometer.csv",
                      noise_estimation="none", adjust_max_epochs=50)
    run = run_fusion(cfg)
    assert "batch" not in run.solutions and run.info["batch"] is None
    assert any("batch adjustment skipped: 61 epochs, more than adjust_max_epochs = 50" in n
               for n in run.info["notes"])


@pytest.mark.parametrize("opt,value", [("--map-rate", "fast"), ("--output-rate", "-2"),
                                       ("--map-tolerance", "-1")])
def test_bad_rates_exit_2(capsys, tmp_path, opt, value):
    d, _ = write_drive(tmp_path)
    code = main(["fuse", "--gnss", str(d / "gnss_ll.csv"), opt, value, "--out",
                 str(tmp_path / "o")])
    out, err = capsys.readouterr()
    assert code == 2
    msg = [ln for ln in (out + err).splitlines() if ln.strip()]
    assert len(msg) == 1 and ("rate" in msg[0] or "tolerance" in msg[0]), msg


def test_outputs_do_not_read_the_filter_result(run, tmp_path):
    """``keep_result=False`` (what ``tmmkit fuse`` asks for) leaves every output the same: the
    CSV, KML and GeoJSON byte for byte, metrics.json without its timings, the GeoPackage's
    layers."""
    kept = write_outputs(run, tmp_path / "kept")
    released = run_fusion(run.config, keep_result=False)
    assert released.result is None and run.result is not None
    files = write_outputs(released, tmp_path / "released")
    for kind in ("csv", "kml", "geojson"):
        assert files[kind].read_bytes() == kept[kind].read_bytes()

    def numbers(f):
        doc = json.loads(f["metrics"].read_text())
        for k in ("seconds", "stage_seconds", "stage_peak_rss_mb"):
            doc["run"].pop(k)
        return doc

    assert numbers(files) == numbers(kept)
    for layer in ("smoothed_points", "filtered_line", "gnss_points"):
        assert _points(files["gpkg"], layer) == _points(kept["gpkg"], layer)
