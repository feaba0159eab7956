"""report.html: self-contained, and rendered by headless Chromium (map paths, plots, screenshot).

The screenshot is kept as ``test-artifacts/report_screenshot.png``. Chromium is Debian's
``chromium`` package (``apt-get install -y chromium``); without it the rendering test is skipped.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tmmkit.fusion.evaluate import compare, speed_vs_odometer
from tmmkit.io.odometer import OdometerSeries
from tmmkit.io.trajectory import LocalFrame, Trajectory
from tmmkit.report.html import ERROR_CLASSES, build_report, map_layers
from tmmkit.report.plots import make_plots

ROOT = Path(__file__).resolve().parents[2]
FRAME = LocalFrame.enu(52.5096, 13.3760, 40.0)
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _run(tmp_path):
    rng = np.random.default_rng(11)
    t = np.arange(0.0, 120.0, 0.5)
    w = 2 * np.pi / 120.0
    ref = Trajectory(t=t, e=150 * np.cos(w * t), n=90 * np.sin(w * t), frame=FRAME,
                     name="reference")
    v = ref.speed_from_track()
    gnss = replace(ref, e=ref.e + rng.normal(0, 6, t.size), n=ref.n + rng.normal(0, 6, t.size),
                   name="gnss")
    gnss.e[100:110] += 60.0  # a multipath burst: the > 50 m colour class
    sm = replace(ref, e=ref.e + rng.normal(0, 1, t.size), n=ref.n + rng.normal(0, 1, t.size),
                 speed=v + rng.normal(0, 0.1, t.size), heading=ref.heading_from_track(),
                 attrs={"prob_ctra": np.clip(0.5 + 0.4 * np.sin(w * t), 0, 1),
                        "prob_cv": np.clip(0.5 - 0.4 * np.sin(w * t), 0, 1)}, name="smoothed")
    odo = OdometerSeries(t, v * 1.0065)
    layers = {"gnss": gnss, "smoothed": sm, "reference": ref}
    comps = {k: compare(layers[k], ref) for k in ("gnss", "smoothed")}
    errors = {}
    for k, c in comps.items():
        d = np.full(len(layers[k]), np.nan)
        d[c.index] = c.delta2d
        errors[k] = d
    plots = make_plots(tmp_path, layers, comps, odo)
    out = build_report(tmp_path / "report.html", layers=layers, errors=errors,
                       metrics={k: c.metrics() for k, c in comps.items()}, plots=plots,
                       tables={"speed vs odometer (smoothed)": speed_vs_odometer(sm, odo)},
                       notes={"configuration": "model = ctra\nfilter = ukf"})
    return out, plots, layers, errors


def test_plots_and_self_contained_report(tmp_path):
    out, plots, layers, errors = _run(tmp_path)
    assert set(plots) == {"tracks", "error", "speed", "model_probabilities"}
    for p in plots.values():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
    text = out.read_text(encoding="utf-8")
    # No external resource outside the scripts (which hold the OSM tile template and Leaflet's
    # attribution link).
    body = re.sub(r"<script>.*?</script>", "", text, flags=re.S)
    assert not re.search(r'(src|href)="(https?:)?//', body)
    assert text.count("<script>") == 2 and 'src="http' not in text
    assert text.count("data:image/png;base64,") == 4
    assert "Leaflet" in text and "<th>RMSE</th>" in text and "speed_diff_mean" in text
    # Map data: error runs whose class matches the larger error at each segment's ends.
    runs = map_layers(layers, errors)[0]["runs"]
    assert sum(len(r["pts"]) - 1 for r in runs) == len(layers["gnss"]) - 1
    bounds = [b for b, _ in ERROR_CLASSES]
    worst = max(r["cls"] for r in runs)
    assert bounds[worst] == float("inf")


def _chromium(*args: str, user_dir: Path) -> subprocess.CompletedProcess:
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
           "--no-first-run", "--disable-background-networking", "--disable-component-update",
           "--disable-sync", f"--user-data-dir={user_dir}", "--virtual-time-budget=8000", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (apt-get install -y "
                    "chromium): the report is not rendered")
def test_report_renders_in_headless_chromium(tmp_path):
    out, _, _layers, _ = _run(tmp_path)
    url = out.resolve().as_uri()
    dom = _chromium("--dump-dom", url, user_dir=tmp_path / "profile1").stdout
    m = re.search(r'<div id="map"[^>]*>', dom)
    assert m, "no map element in the rendered DOM"
    tag = m.group(0)
    assert 'data-ready="1"' in tag, f"the map script did not finish: {tag}"
    n_paths = int(re.search(r'data-paths="(\d+)"', tag).group(1))
    svg_paths = len(re.findall(r'<path class="leaflet-interactive', dom))
    assert n_paths >= 3 and svg_paths == n_paths
    assert "leaflet-control-layers" in dom and "smoothed (240 epochs)" in dom
    assert len(re.findall(r'<img alt="(tracks|error|speed|model_probabilities)"', dom)) == 4

    art = ROOT / "test-artifacts"
    art.mkdir(exist_ok=True)
    shot = art / "report_screenshot.png"
    shot.unlink(missing_ok=True)
    _chromium("--window-size=1200,1400", f"--screenshot={shot}", url,
              user_dir=tmp_path / "profile2")
    assert shot.is_file(), "chromium wrote no screenshot"
    import matplotlib.image as mpimg

    img = mpimg.imread(shot)[..., :3]
    assert img.shape[0] >= 1000 and img.shape[1] >= 1000
    assert img.std() > 0.05, "the screenshot is blank"
    # The error colours of the tracks are on the map (rows 150-700 of the page): the green of
    # the smoothed track (< 2 m) and the purple of the multipath burst (> 50 m).
    region = (img[150:700] * 255).round().astype(int)
    for hexcol in ("#1a9850", "#7b3294"):
        rgb = np.array([int(hexcol[i:i + 2], 16) for i in (1, 3, 5)])
        hits = np.sum(np.all(np.abs(region - rgb) <= 12, axis=-1))
        assert hits > 50, f"colour {hexcol} not on the map ({hits} pixels)"
