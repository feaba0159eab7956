"""``tmmkit demo``: the main job on bundled real data.

For now (robust suite): every method on the five cases of the thesis's levelling network
(appendix 2) and on Brownlee's stack loss data, printed as tables.
"""

from __future__ import annotations

import click
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from tmmkit import data
from tmmkit.io.tables import read_table
from tmmkit.report.robust_tables import print_comparison
from tmmkit.robust import METHODS, fit

DEMO_SEED = 1


def levelling_table(console: Console) -> None:
    A, cases = data.levelling_network()
    methods = [m for m in METHODS]
    table = Table(
        title="Levelling network (thesis appendix 2): observations flagged by each method (1-based)",
        title_justify="left",
    )
    table.add_column("method")
    for name in cases:
        table.add_column(name.replace("_", " "), justify="center")
    with Progress(console=console, transient=True) as progress:
        task = progress.add_task("levelling network", total=len(methods) * len(cases))
        rows = []
        for m in methods:
            cells = []
            for y in cases.values():
                r = fit(A, y, m, seed=DEMO_SEED) if _takes_seed(m) else fit(A, y, m)
                cells.append(" ".join(str(i + 1) for i in r.outlier_indices) or "-")
                progress.advance(task)
            rows.append((m, cells))
    for m, cells in rows:
        table.add_row(m, *cells)
    console.print(table)
    console.print(
        "expected: 1 | 1 6 | 1 6 8 | 3 6 (swapped); redundancy f = 5, so the network is a hard case.\n"
    )


def _takes_seed(method: str) -> bool:
    import inspect

    from tmmkit.robust import method_function

    return "seed" in inspect.signature(method_function(method)).parameters


def stackloss_table(console: Console) -> None:
    t = read_table(data.path("robust", "stackloss.csv"))
    import numpy as np

    X = np.column_stack([np.ones(t.data.shape[0]), t.data[:, :-1]])
    y = t.data[:, -1]
    results = {}
    for m in METHODS:
        results[m] = fit(X, y, m, seed=DEMO_SEED) if _takes_seed(m) else fit(X, y, m)
    print_comparison(
        results,
        ["(Intercept)", *t.columns[:-1]],
        "stack loss (Brownlee 1965), outliers 0-based",
        console,
    )


@click.command(epilog="Example:\n\n\b\n  tmmkit demo\n")
def demo() -> None:
    """Run the main job on bundled real data and print the tables."""
    console = Console(highlight=False)
    levelling_table(console)
    stackloss_table(console)
