"""Writing a fusion run into an output folder: GeoPackage / GeoJSON / KML / CSV, metrics.json,
PNG plots and report.html.

Everything is first written into a staging folder beside DIR and moved into DIR only when all
of it succeeded, so a failure leaves nothing half-written in DIR (files already there from an
earlier run are replaced one by one, each atomically).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from tmmkit.fusion.evaluate import speed_vs_odometer
from tmmkit.fusion.pipeline import FusionRun
from tmmkit.io.atomic import write_json
from tmmkit.io.gis import write_all
from tmmkit.report.html import build_report
from tmmkit.report.plots import make_plots


def _settings(run: FusionRun) -> dict:
    cfg = run.config
    d = {k: (str(v) if isinstance(v, Path) else v) for k, v in cfg.model_dump().items()}
    d["feeding"] = run.info["feeding"]
    return {k: (", ".join(map(str, v)) if isinstance(v, list | tuple) else v) for k, v in d.items()}


def metrics_document(run: FusionRun) -> dict:
    """The content of metrics.json: one object per solution, plus calibration and run facts."""
    doc: dict = {}
    if run.evaluation is not None:
        doc.update(run.evaluation.metrics)
    doc["calibration"] = run.calibration.as_dict()
    doc["calibration_estimate"] = run.info.get("calibration_estimate")
    doc["run"] = {k: v for k, v in run.info.items() if k != "calibration_estimate"}
    if run.outage_drift:
        doc["outages"] = {
            name: {
                "windows": np.column_stack([d["t0"], d["t1"]]).tolist(),
                "end_drift": d["end_drift"].tolist(),
                "max_drift": d["max_drift"].tolist(),
                "summary": d["summary"],
            }
            for name, d in run.outage_drift.items()
        }
    return doc


def write_outputs(run: FusionRun, out_dir: str | os.PathLike[str]) -> dict[str, Path]:
    """Write every output of ``run`` into ``out_dir`` (see the module docstring)."""
    out = Path(out_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        layers = dict(run.solutions)
        if run.inputs.reference is not None:
            layers["reference"] = run.inputs.reference
        errors = run.evaluation.errors if run.evaluation is not None else {}
        files = dict(write_all(stage, layers, errors))
        doc = metrics_document(run)
        speed_table = {}
        if run.inputs.odometer is not None:
            key = "smoothed" if "smoothed" in run.solutions else "filtered"
            speed_table = speed_vs_odometer(
                run.solutions[key], run.inputs.odometer.scaled(run.calibration.scale)
            )
            doc["speed_vs_odometer"] = speed_table
        write_json(stage / "metrics.json", doc)
        files["metrics"] = stage / "metrics.json"
        comps = run.evaluation.comparisons if run.evaluation is not None else {}
        plots = make_plots(stage, layers, comps, run.inputs.odometer)
        files.update(plots)
        tables = {"settings": _settings(run), "odometer calibration": run.calibration.as_dict()}
        if speed_table:
            tables["speed against the odometer [m/s]"] = speed_table
        metrics = run.evaluation.metrics if run.evaluation is not None else None
        files["report"] = build_report(
            stage / "report.html",
            layers=layers,
            errors=errors,
            metrics=metrics,
            plots=plots,
            tables=tables,
        )
        out.mkdir(parents=True, exist_ok=True)
        moved = {}
        for kind, p in files.items():
            dest = out / Path(p).name
            os.replace(p, dest)
            moved[kind] = dest
        return moved
    finally:
        shutil.rmtree(stage, ignore_errors=True)
