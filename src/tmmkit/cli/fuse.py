"""``tmmkit fuse``: GNSS + odometer trajectories; ``tmmkit odometer calibrate``."""

from __future__ import annotations

from pathlib import Path

import click
from rich.console import Console
from rich.table import Table

from tmmkit.cli.params import Finite, Numbers
from tmmkit.errors import InputError
from tmmkit.fusion.config import (
    FILTERS,
    GNSS_METHODS,
    MODELS,
    SELF_CALIBRATION,
    TIGHT_ESTIMATORS,
    FusionConfig,
    load_config,
    make_config,
)
from tmmkit.fusion.evaluate import DELTA2D_STATS
from tmmkit.report import console as make_console

FLAG_KEYS = (
    "gnss",
    "odometer",
    "reference",
    "gnss_format",
    "odometer_format",
    "reference_format",
    "crs",
    "out",
    "model",
    "filter",
    "smooth",
    "gnss_method",
    "robust_update",
    "seed",
    "resample",
    "simulate_outages",
    "outage_length",
    "calibrate_scale",
    "self_calibration",
    "odometer_gain",
    "tight",
    "tight_estimator",
    "batch",
    "output_rate",
    "map_rate",
    "map_tolerance",
)


def build_config(config_file, **flags) -> FusionConfig:
    """The configuration from an optional TOML file and the flags (flags win)."""
    values = {k: flags.get(k) for k in FLAG_KEYS}
    for key in ("lever_gnss", "lever_odometer", "lever_reference", "origin"):
        values[key] = flags.get(key)
    if flags.get("outage"):
        values["outages"] = list(flags["outage"])
    if config_file:
        return load_config(config_file, **values)
    return make_config("options", **values)


def run_options(f):
    """Decorator: the click command ``f`` with the input and estimation options that ``tmmkit
    fuse`` and ``tmmkit fuse batch`` share (files and formats, CRS, model, filter, noise,
    outputs), each defined once here."""
    opts = [
        click.option(
            "--gnss", type=click.Path(dir_okay=False), help="GNSS file (smartLoc, CSV, NMEA, GPX)."
        ),
        click.option(
            "--odometer", type=click.Path(dir_okay=False), help="Odometer file (smartLoc or CSV)."
        ),
        click.option("--reference", type=click.Path(dir_okay=False), help="Reference trajectory."),
        click.option("--gnss-format", help="Override the detected GNSS format."),
        click.option("--odometer-format", help="Override the detected odometer format."),
        click.option("--reference-format", help="Override the detected reference format."),
        click.option(
            "--crs", help="'local' (default) or an EPSG code (also for e, n CSV columns)."
        ),
        click.option(
            "--origin",
            type=Numbers(3, "LAT,LON,H"),
            help="Origin of a 'local' e, n CSV [deg, deg, m].",
        ),
        click.option(
            "--odometer-gain",
            type=Finite(positive=True),
            help="Odometer gain [pulses/m] for a pulses column.",
        ),
        click.option(
            "--gnss-method",
            type=click.Choice(GNSS_METHODS),
            help="Estimator of the fixes from pseudoranges (default nlos).",
        ),
        click.option(
            "--robust-update",
            type=click.Choice(["none", "huber", "gate", "huber+gate"]),
            help="Robust GNSS update in the filter (default huber).",
        ),
        click.option(
            "--resample",
            type=click.Choice(["none", "cubic", "linear"]),
            help="Odometer: own epochs (none, default) or resampled to the GNSS epochs.",
        ),
        click.option(
            "--lever-gnss",
            type=Numbers(2, "F,L"),
            help="GNSS antenna lever arm, body forward,left [m].",
        ),
        click.option("--lever-odometer", type=Numbers(2, "F,L"), help="Odometer lever arm [m]."),
        click.option(
            "--lever-reference", type=Numbers(2, "F,L"), help="Reference point lever arm [m]."
        ),
        click.option(
            "--outage",
            multiple=True,
            type=Numbers(2, "T0,T1", increasing=True),
            help="Remove GNSS in [T0, T1] s (repeatable).",
        ),
        click.option("--simulate-outages", type=int, help="Number of random GNSS outages."),
        click.option(
            "--outage-length",
            type=Finite(positive=True),
            help="Length of each simulated outage [s] (30).",
        ),
        click.option(
            "--calibrate-scale",
            is_flag=True,
            default=None,
            help="Apply the odometer scale estimated from GNSS.",
        ),
        click.option(
            "--self-calibration",
            type=click.Choice(SELF_CALIBRATION),
            help="Odometer scale / yaw-rate bias as filter states (default auto: what the "
            "odometer measures).",
        ),
        click.option(
            "--batch/--no-batch",
            default=None,
            help="Also adjust the fixes and the odometer together (robust batch adjustment; "
            "default: when an odometer is given).",
        ),
        click.option(
            "--tight/--no-tight",
            default=None,
            help="Also adjust pseudoranges and odometer together (default: when both given).",
        ),
        click.option(
            "--tight-estimator",
            type=click.Choice(TIGHT_ESTIMATORS),
            help="Pseudorange estimator of the tight adjustment (default mixture).",
        ),
        click.option(
            "--output-rate",
            help="Rate of trajectory.gpkg / .csv: full (default), gnss, or a number [Hz].",
        ),
        click.option(
            "--map-rate",
            help="Rate of trajectory.kml / .geojson and the report's map: full, gnss, or a "
            "number [Hz] (default 1).",
        ),
        click.option(
            "--map-tolerance",
            type=Finite(),
            help="Douglas-Peucker tolerance of the map lines [m] (default 0.2; 0: none).",
        ),
        click.option(
            "--seed",
            type=click.IntRange(min=0),
            help="Seed (particle filters, simulated outages).",
        ),
    ]
    for o in reversed(opts):
        f = o(f)
    return f


class FuseGroup(click.Group):
    """``tmmkit fuse CONFIG.toml`` / ``tmmkit fuse --gnss ...`` run; ``tmmkit fuse compare``."""

    def parse_args(self, ctx, args):
        if not args or (args[0] not in self.commands and args[0] not in ("-h", "--help")):
            args = ["run", *args]
        return super().parse_args(ctx, args)


@click.group(
    cls=FuseGroup,
    epilog=(
        "Examples:\n\n\b\n"
        "  tmmkit fuse --gnss src/tmmkit/data/berlin/Berlin_Potsdamer_Platz_Input.txt \\\n"
        "      --reference src/tmmkit/data/berlin/Berlin_Potsdamer_Platz_GT.txt --out run1\n"
        "  tmmkit fuse examples/fuse/berlin.toml --filter ekf --out run2\n"
        "  tmmkit fuse compare --gnss src/tmmkit/data/berlin/Berlin_Potsdamer_Platz_Input.txt \\\n"
        "      --reference src/tmmkit/data/berlin/Berlin_Potsdamer_Platz_GT.txt\n"
    ),
)
def fuse() -> None:
    """Fuse GNSS and odometer into a trajectory, evaluate it, write GIS files and a report."""


@fuse.command(
    "run",
    epilog="Example:\n\n\b\n  tmmkit fuse run --gnss src/tmmkit/data/berlin/Berlin_Potsdamer_Platz_Input.txt \\\n      --reference src/tmmkit/data/berlin/Berlin_Potsdamer_Platz_GT.txt --out run1\n",
)
@click.argument("config_file", required=False, type=click.Path(dir_okay=False))
@run_options
@click.option("--model", type=click.Choice(MODELS), help="Motion model (default ctra).")
@click.option("--filter", "filter", type=click.Choice(FILTERS), help="Filter (default ukf).")
@click.option("--smooth/--no-smooth", default=None, help="Smooth (default yes).")
@click.option("--out", type=click.Path(file_okay=False), help="Output folder.")
def run_cmd(config_file, **flags):
    """Run one configuration (a TOML file and/or flags)."""
    from tmmkit.fusion.outputs import check_output_folder, write_outputs
    from tmmkit.fusion.pipeline import run_fusion

    if config_file is None and flags.get("gnss") is None:
        raise click.UsageError(
            "missing --gnss FILE (or a CONFIG.toml)", click.get_current_context()
        )
    cfg = build_config(config_file, **flags)
    if cfg.out is not None:
        check_output_folder(cfg.out)
    console = make_console()
    with console.status("starting") as status:
        # the outputs and the summary do not read the filter result: dropped early
        run = run_fusion(cfg, progress=lambda msg: status.update(msg), keep_result=False)
        if cfg.out is not None:
            status.update(f"writing {cfg.out}")
            files = write_outputs(run, cfg.out)
    print_run(console, run)
    if cfg.out is not None:
        console.print(
            f"wrote {len(files)} files to {cfg.out} (open report.html; trajectory.gpkg in QGIS)"
        )


@fuse.command(
    "batch",
    epilog="Examples:\n\n\b\n"
    "  tmmkit fuse batch examples/fuse/drives/drive_1 examples/fuse/drives/drive_2 --out survey1\n"
    "\nThe whole folder examples/fuse/drives also holds a broken drive: it is listed with its "
    "error (exit code 2) and the others are fused. On a Dask cluster started with `dask "
    "scheduler` and `dask worker tcp://HOST:8786`, add --scheduler tcp://HOST:8786.\n",
)
@click.argument("drives", nargs=-1, required=True, type=click.Path())
@click.option("--out", required=True, type=click.Path(file_okay=False),
              help="Survey folder: one sub-folder per drive, summary.csv/.md, index.html.")
@click.option("--scheduler", help="Address of a Dask scheduler (tcp://HOST:8786); default: "
              "local processes.")
@click.option("--workers", type=click.IntRange(min=1),
              help="Local processes (default: the cores available).")
@click.option("--model", type=click.Choice(MODELS), help="Motion model for every drive.")
@click.option("--filter", "filter", type=click.Choice(FILTERS), help="Filter for every drive.")
@click.option("--crs", help="'local' or an EPSG code, for every drive.")
@click.option("--gnss-method", type=click.Choice(GNSS_METHODS),
              help="Estimator of the fixes from pseudoranges.")
@click.option("--tight/--no-tight", default=None, help="Tight adjustment where possible.")
def batch_cmd(drives, out, scheduler, workers, **overrides):
    """Fuse many drives: DRIVES are drive folders (fuse.toml, or gnss.* / odometer.* /
    reference.* files), fusion TOML files, folders of drives or list files (.txt: one path per
    line). A drive that fails is listed with its error; the others go on. Exit code: 0 when
    every drive was fused, else the worst drive's (2 bad input, 3 numerical trouble)."""
    from tmmkit.fusion.drives import find_drives, fuse_drive
    from tmmkit.io.atomic import make_folder
    from tmmkit.parallel import run_tasks
    from tmmkit.report.survey import write_summary

    out = Path(out)
    tasks = find_drives([Path(d) for d in drives], out, **overrides)
    make_folder(out, f"--out {out}")
    rows = run_tasks(fuse_drive, tasks, scheduler=scheduler, workers=workers,
                     description=f"{len(tasks)} drives")
    paths = write_summary(rows, out)
    console = make_console()
    table = Table(title=f"{len(rows)} drives", title_justify="left")
    rmse_cols = sorted({k for r in rows for k in r if k.startswith("rmse_2d_")})
    for col in ("drive", "status", "recommended", *(c[8:] for c in rmse_cols), "seconds"):
        table.add_column(col, justify="left" if col in ("drive", "status", "recommended")
                         else "right")
    for r in rows:
        table.add_row(r["drive"], r["status"], r.get("recommended") or "",
                      *(f"{r[c]:.2f}" if c in r else "" for c in rmse_cols),
                      f"{r['seconds']:.1f}")
    console.print(table)
    for r in rows:
        if r["status"] != "ok":
            console.print(f"failed: {r['drive']}: {r['error']}", markup=False)
    console.print(f"wrote {paths['csv']}, {paths['md'].name}, {paths['index'].name} "
                  "(open index.html)", markup=False)
    return max(r["exit_code"] for r in rows)


def print_run(console: Console, run) -> None:
    """Print one fusion run: filter summary, self-calibration and the metrics table.

    Parameters
    ----------
    console : rich.console.Console
        Where the lines and the table are printed.
    run : tmmkit.fusion.pipeline.FusionRun
        The result of :func:`tmmkit.fusion.pipeline.run_fusion`; its metrics (2D/3D errors [m]
        against the reference, when there is one) go through
        :func:`tmmkit.report.metrics_table.metrics_table`.
    """
    from tmmkit.report.metrics_table import metrics_table

    cal = run.calibration
    console.print(
        f"{run.info['model']} {run.info['filter']}: {run.info['n_events']} events, "
        f"{run.info['feeding']}; {run.info['n_downweighted']} GNSS updates down-weighted, "
        f"{run.info['n_gated']} gated; {run.info['repairs']} numerical repairs; "
        f"{run.info['seconds']:.1f} s"
    )
    sc = run.info.get("self_calibration") or {}
    if run.inputs.odometer is not None:
        scale = (
            f"scale {sc['odometer_scale']:.5f} +- {sc['odometer_scale_std']:.5f} (a state)"
            if "odometer_scale" in sc
            else f"scale {cal.scale:.5f}"
        )
        bias = (
            f"yaw-rate bias {sc['yaw_rate_bias']:.3e} +- {sc['yaw_rate_bias_std']:.1e} rad/s "
            "(a state)"
            if "yaw_rate_bias" in sc
            else f"yaw-rate bias {cal.yaw_rate_bias:.3e} rad/s"
        )
        console.print(f"odometer: {scale}, {bias}")
    else:
        console.print("odometer: none (GNSS only)")
    tun = run.info.get("noise_estimation")
    if tun:
        console.print(
            f"noise from the data: GNSS sigmas x {tun['gnss_sigma_factor']:.2f}, process noise "
            f"x {tun['process_factor']:.3g} ({tun['evaluations']} filter passes over "
            f"{tun['events']} events, {tun['seconds']:.1f} s)"
        )
    cons = run.info.get("consistency") or {}
    if "gnss" in cons:
        g = cons["gnss"]
        console.print(
            f"consistency: GNSS NIS mean {g['nis_mean']:.2f} (expected {g['dim']}), "
            f"{100 * g['outside_95']:.0f} % outside its 95 % band"
        )
    batch = run.info.get("batch")
    if batch:
        st = batch["fix_error_structure"]
        console.print(
            f"batch: {batch['iterations']} iterations"
            f"{'' if batch['converged'] else ' (not converged)'}, "
            f"{100 * batch['share_downweighted']:.0f} % of the fixes down-weighted; fix error "
            + (f"white {st['sigma_white']:.2f} m + correlated {st['sigma_correlated']:.2f} m "
               f"(tau {st['tau']:.0f} s) as states" if batch["correlated_states"] else "white"
               + (f" (its Gauss-Markov states left: white factor {st['white_factor']:.2f})"
                  if st.get("significant") else ""))
            + f"; odometer scale {batch['odometer_scale']:.5f} +- "
            f"{batch['odometer_scale_std']:.5f}"
        )
    tight = run.info.get("tight")
    if tight:
        console.print(
            f"tight ({tight['estimator']}): {tight['iterations']} iterations"
            f"{'' if tight['converged'] else ' (not converged)'}, "
            f"{100 * tight['share_downweighted']:.0f} % of {tight['n_pseudoranges']} pseudoranges "
            f"down-weighted; odometer scale {tight['odometer_scale']:.5f} "
            f"+- {tight['odometer_scale_std']:.5f}, yaw-rate bias "
            f"{tight['yaw_rate_bias_rad_s']:.3e} rad/s"
        )
    for note in run.info.get("notes", []):
        console.print(f"note: {note}")
    rec = run.info.get("recommended") or {}
    if rec.get("solution"):
        console.print(
            f"recommended: {rec['solution']} (smallest RMS of its own 2D sigma, inflated for "
            f"correlated residuals: {rec['rms_sigma_2d_inflated'][rec['solution']]:.2f} m; "
            "chosen without the reference)"
        )
    if run.evaluation is not None:
        console.print(metrics_table(run.evaluation.metrics), markup=False)
    if run.outage_drift:
        for name, d in run.outage_drift.items():
            s = d["summary"]
            console.print(
                f"outage drift ({name}, {len(d['t0'])} windows): end drift mean "
                f"{s.get('drift_end_mean', float('nan')):.2f} m, median "
                f"{s.get('drift_end_median', float('nan')):.2f} m, max "
                f"{s.get('drift_end_max', float('nan')):.2f} m"
            )


@fuse.command(
    "compare",
    epilog="Example:\n\n\b\n  tmmkit fuse compare --gnss src/tmmkit/data/berlin/Berlin_Potsdamer_Platz_Input.txt \\\n      --reference src/tmmkit/data/berlin/Berlin_Potsdamer_Platz_GT.txt --models ctrv,ctra --filters ekf,ukf\n",
)
@click.argument("config_file", required=False, type=click.Path(dir_okay=False))
@run_options
@click.option("--models", default="cv,ctrv,act,ctra", show_default=True, help="Motion models.")
@click.option("--filters", default="ekf,ukf", show_default=True, help="Filters.")
def compare_cmd(config_file, models, filters, **flags):
    """Run a grid of models x filters and print a Tab 17-19 style table."""
    from tmmkit.fusion.pipeline import run_fusion

    if config_file is None and flags.get("gnss") is None:
        raise click.UsageError(
            "missing --gnss FILE (or a CONFIG.toml)", click.get_current_context()
        )
    base = build_config(config_file, **flags)
    if base.reference is None:
        raise InputError("fuse compare needs --reference to evaluate against")
    console = make_console()
    rows = []
    grid = [(m.strip(), f.strip()) for m in models.split(",") for f in filters.split(",")]
    for m, f in grid:
        if m not in MODELS or f not in FILTERS:
            raise InputError(f"unknown model {m!r} or filter {f!r}")
    from rich.progress import Progress

    with Progress(console=console, transient=True) as progress:
        task = progress.add_task("configurations", total=len(grid))
        for m, f in grid:
            cfg = base.model_copy(update={"model": m, "filter": f, "out": None})
            run = run_fusion(cfg)
            rows.append((m, f, run))
            progress.advance(task)
    table = Table(
        title="2D difference to the reference [m] (thesis Tab 17-19 style)", title_justify="left"
    )
    for col in ("model", "filter", "solution", "mean", "std", "RMSE", "median", "p95", "max"):
        table.add_column(
            col, justify="right" if col not in ("model", "filter", "solution") else "left"
        )
    first = rows[0][2].evaluation.metrics
    for key in ("gnss", "gnss_robust", "batch", "tight"):
        # the adjustments start from each run's smoothed track and end where the first did
        if key in first:
            mt = first[key]
            table.add_row("-", "-", key, *(f"{mt[k]:.2f}" for k in DELTA2D_STATS))
    for m, f, run in rows:
        for key in ("filtered", "smoothed"):
            if key in run.evaluation.metrics:
                mt = run.evaluation.metrics[key]
                table.add_row(m, f, key, *(f"{mt[k]:.2f}" for k in DELTA2D_STATS))
    console.print(table)


@click.group(
    epilog="Example:\n\n\b\n  tmmkit odometer calibrate --readings 772.29,1286.15,1794.1,2308.0 --rev-per-s 3,5,7,9 --circumference 1.89\n"
)
def odometer() -> None:
    """Odometer tools."""


@odometer.command(
    "calibrate",
    epilog="Example (thesis Tab 15: 257.43, 257.23, 256.30, 256.44 pulses/rev):\n\n\b\n  tmmkit odometer calibrate --readings 772.29,1286.15,1794.1,2308.0 --rev-per-s 3,5,7,9 --circumference 1.89\n",
)
@click.option(
    "--readings",
    required=True,
    help="Mean reading of each lathe session (gain 1), comma-separated.",
)
@click.option(
    "--rev-per-s", required=True, help="Lathe rate of each session [rev/s], comma-separated."
)
@click.option(
    "--circumference", required=True, type=Finite(positive=True), help="Wheel circumference [m]."
)
def calibrate_cmd(readings, rev_per_s, circumference):
    """Odometer gain from lathe sessions (thesis Tab 15, eq 16)."""
    from tmmkit.io.odometer import calibrate_odometer

    def nums(text, what):
        try:
            return [float(v) for v in text.split(",")]
        except ValueError:
            raise InputError(f"{what}: comma-separated numbers expected, got {text!r}") from None

    cal = calibrate_odometer(
        nums(readings, "--readings"), nums(rev_per_s, "--rev-per-s"), circumference
    )
    console = make_console()
    t = Table(title="odometer calibration (eq 16)", title_justify="left")
    for col in ("session", "reading", "rev/s", "pulses/rev"):
        t.add_column(col, justify="right")
    for i, (r, w, p) in enumerate(
        zip(nums(readings, ""), nums(rev_per_s, ""), cal.pulses_per_rev_sessions, strict=True)
    ):
        t.add_row(str(i + 1), f"{r:g}", f"{w:g}", f"{p:.2f}")
    console.print(t)
    console.print(
        f"mean {cal.pulses_per_rev:.2f} pulses/rev (std {cal.pulses_per_rev_std:.2f}); "
        f"gain = {cal.pulses_per_rev:.2f} / {cal.circumference:g} m = {cal.gain:.2f} pulses/m "
        f"(std {cal.gain_std:.2f})"
    )
