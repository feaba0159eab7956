"""Terminal tables of robust fits (rich)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from rich.console import Console
from rich.table import Table

from tmmkit.report import console
from tmmkit.robust import METHODS, fit
from tmmkit.robust.details import LSDetails
from tmmkit.robust.result import RobustResult

LEVELLING_ROWS: tuple[tuple[str, str, dict], ...] = (
    *((m, m, {}) for m in METHODS),
    ('mallows, variant="thesis"', "mallows", {"variant": "thesis"}),
)
"""Rows of the levelling table: (label, method, options); every method at its defaults."""

SUMMARY_DETAILS = ("h", "objective", "n_trials", "signal_m", "stop_m", "dispersion")
"""Fields of ``RobustResult.details`` printed on the summary line when the family has them."""

MAX_ROWS = 40
"""Per-observation tables longer than this show only the outliers and the largest residuals."""


def _console() -> Console:
    return console()


def titled(title: str) -> Table:
    """A table with its title on top, left-aligned; the table is at least as wide as the title
    so that a short table does not fold its title (a narrow terminal wraps it at spaces)."""
    return Table(title=title, title_justify="left", min_width=len(title))


CI_LEVEL = 0.95
"""Level of the confidence intervals printed with the coefficients."""


def _fmt(v: float, digits: int = 6) -> str:
    if v is None or not np.isfinite(v):
        return "-"
    return f"{v:.{digits}g}"


def print_result(
    result: RobustResult, names: list[str], source: str, console: Console | None = None
) -> None:
    """Coefficient table (estimate, standard error and 95 % interval from the method's covariance),
    scale, outliers with their weights; for ``ls`` the reliability per observation."""
    con = console or _console()
    title = f"{result.method} on {source}: m = {result.residuals.size}, n = {result.params.size}"
    se, ci = result.bse, result.conf_int(CI_LEVEL)
    if se is not None:
        q = f"t({result.ci_df})" if result.ci_df else "normal"
        title += f"; covariance {result.cov_kind}, {CI_LEVEL:.0%} intervals {q}"
    t = titled(title)
    t.add_column("parameter")
    t.add_column("estimate", justify="right")
    if se is not None:
        for col in ("se", "ci low", "ci high"):
            t.add_column(col, justify="right")
    for j, name in enumerate(names):
        row = [name, _fmt(result.params[j], 8)]
        if se is not None:
            row += [_fmt(float(se[j]), 4), _fmt(float(ci[j, 0]), 6), _fmt(float(ci[j, 1]), 6)]
        t.add_row(*row)
    con.print(t)
    facts = [f"scale = {_fmt(result.scale)}", f"iterations = {result.iterations}"]
    if not result.converged:
        facts.append("[bold red]NOT CONVERGED[/]")
    for key in SUMMARY_DETAILS:
        val = getattr(result.details, key, None)
        if val is not None:
            facts.append(f"{key} = {_fmt(float(val)) if isinstance(val, float) else val}")
    if result.excluded.any():
        facts.append(f"excluded (weight 0) = {int(result.excluded.sum())}")
    con.print(", ".join(facts))
    m = result.residuals.size
    if result.method == "ls":
        _print_reliability(result, con)
    out = result.outlier_indices
    if out.size == 0:
        con.print("outliers: none")
        return
    o = titled(f"outliers: {out.size} of {m} (0-based index)")
    for col in ("index", "residual", "weight"):
        o.add_column(col, justify="right")
    for i in out[:MAX_ROWS]:
        o.add_row(str(i), _fmt(result.residuals[i]), _fmt(result.weights[i], 3))
    con.print(o)
    if out.size > MAX_ROWS:
        con.print(f"... and {out.size - MAX_ROWS} more (use --json for all)")


def _print_reliability(result: RobustResult[LSDetails], con: Console) -> None:
    ex = result.details
    r, w, mdb = ex.redundancy_numbers, ex.w, ex.mdb
    m = r.size
    rows = np.arange(m)
    if m > MAX_ROWS:
        rows = np.sort(np.argsort(-np.nan_to_num(np.abs(w)))[:MAX_ROWS])
    t = titled(
        f"reliability: f = {ex.redundancy}, {ex.test} critical |w| = {ex.w_critical:.3f}, "
        f"delta0 = {ex.delta0:.3f}"
    )
    for col in ("obs", "residual", "r_i", "w", "MDB", "rejected"):
        t.add_column(col, justify="right")
    order = {int(i): k + 1 for k, i in enumerate(ex.rejection_order)}
    for i in rows:
        t.add_row(
            str(i),
            _fmt(result.residuals[i]),
            f"{r[i]:.3f}",
            f"{w[i]:.2f}",
            _fmt(mdb[i], 4),
            f"#{order[i]}" if i in order else "",
        )
    con.print(t)


def print_comparison(
    results: dict[str, RobustResult],
    names: list[str],
    source: str,
    console: Console | None = None,
) -> None:
    """One table, a row per method: parameters, scale, number and indices of the outliers."""
    con = console or _console()
    t = titled(f"robust comparison on {source}")
    t.add_column("method")
    for name in names:
        t.add_column(name, justify="right")
    for col in ("scale", "#out", "outliers"):
        t.add_column(col, justify="right" if col != "outliers" else "left")
    for m, r in results.items():
        t.add_row(
            m,
            *[_fmt(v, 5) for v in r.params],
            _fmt(r.scale, 4),
            str(int(r.outliers.sum())),
            _short(r.outlier_indices),
        )
    con.print(t)


def _short(idx: np.ndarray, limit: int = 12) -> str:
    s = " ".join(str(i) for i in idx[:limit])
    return s + (" ..." if idx.size > limit else "") if idx.size else "-"


def levelling_flags(progress: Callable[[], None] | None = None) -> dict[str, dict[str, list[int]]]:
    """Observations (0-based) that each method flags in each case of the thesis's levelling
    network (appendix 2), every method at its default settings: {row label: {case: flags}}.

    The one source of the demo's table and of the table in docs/robust.md."""
    from tmmkit.data import levelling_network

    A, cases = levelling_network()
    table: dict[str, dict[str, list[int]]] = {}
    for label, method, options in LEVELLING_ROWS:
        table[label] = {}
        for case, y in cases.items():
            table[label][case] = fit(A, y, method, **options).outlier_indices.tolist()
            if progress is not None:
                progress()
    return table


def levelling_markdown(flags: dict[str, dict[str, list[int]]]) -> str:
    """The levelling table as Markdown, observations 1-based ("-" for none)."""
    cases = list(next(iter(flags.values())))
    lines = [
        "| method | " + " | ".join(c.replace("_", " ") for c in cases) + " |",
        "|---|" + "---|" * len(cases),
    ]
    for label, row in flags.items():
        cells = [" ".join(str(i + 1) for i in row[c]) or "-" for c in cases]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
