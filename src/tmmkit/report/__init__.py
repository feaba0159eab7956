"""Human-readable output: terminal tables, plots, reports."""

from __future__ import annotations

from rich.console import Console


def console() -> Console:
    """A rich console for tables: the terminal's width, or 120 columns when piped to a file."""
    c = Console(highlight=False, soft_wrap=False)
    if not c.is_terminal:
        c = Console(highlight=False, soft_wrap=False, width=120)
    return c
