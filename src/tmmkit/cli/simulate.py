"""``tmmkit simulate``: survey design by simulation (thesis 4.3, 4.6.1)."""

from __future__ import annotations

import math
import time

import click

from tmmkit.io.atomic import atomic_open, make_folder, write_json

_SCHEDULER = click.option(
    "--scheduler", default=None, metavar="ADDRESS",
    help="Run the cells on a Dask distributed cluster (e.g. tcp://127.0.0.1:8786, started with "
    "`dask scheduler` and `dask worker ADDRESS`); default: local processes.")
_WORKERS = click.option("--workers", type=click.IntRange(min=1), default=None,
                        help="Local worker processes (default: the cores available).")
_SEED = click.option("--seed", type=click.IntRange(min=0), default=None,
                     help="Seed of the Monte Carlo runs (each cell derives its own from it).")
_PROGRESS = click.option("--progress/--no-progress", default=True, show_default=True,
                         help="Progress bar on stderr.")


@click.group(epilog="Example: tmmkit simulate design examples/simulate/sweep.toml --out design")
def simulate() -> None:
    """Survey design by simulation: the trajectory precision from photogrammetry alone."""


@simulate.command(epilog="Example: tmmkit simulate run examples/simulate/scenario.toml --runs 40")
@click.argument("scenario", type=click.Path(exists=True, dir_okay=False))
@click.option("--runs", type=click.IntRange(min=2), default=200, show_default=True,
              help="Monte Carlo runs.")
@_SEED
@click.option("--json", "json_out", type=click.Path(dir_okay=False), default=None,
              help="Also write the end errors and their growth to this JSON file.")
def run(scenario: str, runs: int, seed: int | None, json_out: str | None) -> None:
    """Propagated errors of one scenario (SCENARIO.toml) at the end of its trajectory: Monte
    Carlo and linear covariance propagation."""
    from tmmkit.simulate.design import build_design
    from tmmkit.simulate.propagate import COMPONENTS, UNITS, linear, monte_carlo
    from tmmkit.simulate.scenario import load_scenario

    sc = load_scenario(scenario)
    design = build_design(sc)
    mc = monte_carlo(design, runs, seed or 0)
    li = linear(design, [design.n_pairs])
    p = design.poses
    click.echo(f"{design.n_pairs} pairs, spacing {p.spacing:.3f} m, footprint {p.footprint:.2f} m,"
               f" overlap {p.overlap_pct:.1f} %, {sc.survey.n_tp} tie points per pair")
    click.echo(f"{'component':<10} {'Monte Carlo':>12} {'linear':>10}")
    for i, (c, u) in enumerate(zip(COMPONENTS, UNITS, strict=True)):
        click.echo(f"{c + ' [' + u + ']':<10} {mc.sigma[-1, i]:12.4f} {li.sigma[-1, i]:10.4f}")
    if json_out:
        write_json(json_out, {"monte_carlo": mc.end, "linear": li.end, "runs": runs,
                              "n_pairs": design.n_pairs, "s_m": mc.s.tolist(),
                              "growth": {c: mc.sigma[:, i].tolist()
                                         for i, c in enumerate(COMPONENTS)}})


@simulate.command(epilog="Example: tmmkit simulate clean examples/simulate/scenario.toml --rate 0.2 "
                  "--runs 2 --pairs 4")
@click.argument("scenario", type=click.Path(exists=True, dir_okay=False))
@click.option("--rate", type=click.FloatRange(0, 0.5, min_open=True, max_open=True),
              default=None, help="Fraction of wrong matches (overrides survey.gross_error_rate).")
@click.option("--methods", default="lms+ransac,lms+fs", show_default=True,
              help="Cleaning methods to compare, comma-separated (as photo relor --clean).")
@click.option("--runs", type=click.IntRange(min=1), default=5, show_default=True,
              help="Noise and wrong-match draws.")
@click.option("--pairs", type=click.IntRange(min=1), default=10, show_default=True,
              help="Pairs benched per run, spread along the trajectory.")
@_SEED
@click.option("--json", "json_out", type=click.Path(dir_okay=False), default=None,
              help="Also write the scores to this JSON file.")
def clean(scenario: str, rate: float | None, methods: str, runs: int, pairs: int,
          seed: int | None, json_out: str | None) -> None:
    """Bench the tie point cleaning on a scenario with planted wrong matches: precision and
    recall of each method against the truth."""
    from tmmkit.errors import InputError
    from tmmkit.simulate.cleaning_bench import cleaning_bench
    from tmmkit.simulate.design import build_design
    from tmmkit.simulate.scenario import load_scenario

    sc = load_scenario(scenario)
    if rate is not None:
        sc = sc.with_(**{"survey.gross_error_rate": rate})
    if sc.survey.gross_error_rate == 0:
        raise InputError(f"{scenario}: survey.gross_error_rate is 0, nothing to clean: set it "
                         "or give --rate")
    scores = cleaning_bench(build_design(sc), tuple(m.strip() for m in methods.split(",")),
                            runs, seed or 0, pairs)
    click.echo(f"{sc.survey.n_tp} tie points per pair, {100 * sc.survey.gross_error_rate:g} % "
               f"wrong matches, {scores[0].pairs} pairs")
    click.echo(f"{'method':<12} {'precision':>9} {'recall':>7} {'RMS in [px]':>11} "
               f"{'clean':>5} {'failed':>6} {'s/pair':>7}")
    for b in scores:
        click.echo(f"{b.method:<12} {b.precision:9.3f} {b.recall:7.3f} {b.rms_inliers_px:11.3f} "
                   f"{b.clean:5d} {b.failed:6d} {b.seconds_per_pair:7.3f}")
    if json_out:
        write_json(json_out, [b.to_dict() for b in scores])


@simulate.command(epilog="Example: tmmkit simulate design examples/simulate/sweep.toml --out design")
@click.argument("sweep", type=click.Path(exists=True, dir_okay=False))
@click.option("--out", required=True, type=click.Path(file_okay=False),
              help="Output folder (propagated_error.csv/.md, growth.csv, plots, recommendation).")
@click.option("--runs", type=click.IntRange(min=2), default=None,
              help="Monte Carlo runs per cell (overrides the file's).")
@_SEED
@_SCHEDULER
@_WORKERS
@_PROGRESS
def design(sweep: str, out: str, runs: int | None, seed: int | None, scheduler: str | None,
           workers: int | None, progress: bool) -> None:
    """Run a design sweep (SWEEP.toml: [sweep] grid and [scenario] base) and answer the design
    question: the minimum overlap and tie points per distribution and trajectory."""
    from tmmkit.simulate.outputs import write_outputs
    from tmmkit.simulate.sweep import load_sweep, run_sweep

    spec, base = load_sweep(sweep, runs, seed)
    make_folder(out, "--out")
    t0 = time.perf_counter()
    rows = run_sweep(spec, base, scheduler=scheduler, workers=workers, progress=progress)
    text = write_outputs(out, rows, spec)
    ok = sum(r["status"] == "ok" for r in rows)
    click.echo(f"{len(rows)} cells ({ok} with results) in {time.perf_counter() - t0:.1f} s; "
               f"written to {out}")
    click.echo(text.rstrip())


@simulate.command(epilog="Example: tmmkit simulate thesis --runs 10 --simulations 1 --out thesis")
@click.option("--runs", type=click.IntRange(min=2), default=200, show_default=True,
              help="Monte Carlo runs per cell.")
@_SEED
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Output folder.")
@click.option("--simulations", default="1,2,3,4", show_default=True,
              help="Which of the thesis's simulations (1-4), comma-separated.")
@_SCHEDULER
@_WORKERS
@_PROGRESS
def thesis(runs: int, seed: int | None, out: str, simulations: str, scheduler: str | None,
           workers: int | None, progress: bool) -> None:
    """Run the thesis's four simulations (Tab 21-32) and print them beside its numbers."""
    from tmmkit.parallel import run_tasks
    from tmmkit.simulate.outputs import write_csv
    from tmmkit.simulate.sweep import COLUMNS, TABLE_COLUMNS, run_cell
    from tmmkit.simulate.thesis import (
        THESIS_SIMULATIONS,
        comparison_markdown,
        comparison_rows,
        ratio_summary,
        thesis_cells,
    )

    try:
        sims = tuple(int(s) for s in simulations.split(","))
    except ValueError:
        sims = ()
    if not sims or any(s not in THESIS_SIMULATIONS for s in sims):
        raise click.BadParameter(f"expected numbers among 1, 2, 3, 4, got {simulations!r}",
                                 param_hint="--simulations")
    folder = make_folder(out, "--out")
    t0 = time.perf_counter()
    rows = run_tasks(run_cell, thesis_cells(runs, seed or 0, sims), scheduler=scheduler,
                     workers=workers, progress=progress, description="thesis")
    elapsed = time.perf_counter() - t0
    cols = COLUMNS + tuple(f"src_{c}" for c in TABLE_COLUMNS)
    write_csv(folder / "propagated_error.csv", comparison_rows(rows), cols)
    table = comparison_markdown(rows)
    with atomic_open(folder / "comparison.md", "w", encoding="utf-8") as fh:
        fh.write(table)
    click.echo(f"{len(rows)} cells, {runs} Monte Carlo runs each, in {elapsed:.1f} s "
               "(each cell: ours / the thesis's)")
    click.echo(table.rstrip())
    summ = ratio_summary(rows)
    parts = [f"{c} {lo:.2f}-{hi:.2f}" for c, (lo, hi) in summ.items() if not math.isnan(lo)]
    if parts:
        click.echo("ratio ours / thesis, 150 tie points: " + ", ".join(parts))
