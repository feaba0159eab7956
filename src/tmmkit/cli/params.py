"""Click parameter types of the command line: comma-separated numbers, windows, counts.

Each one turns a bad value into a usage error naming the option and what was expected (exit 2),
so no malformed value reaches the library.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import click


def _numbers(text: str) -> list[float]:
    """Finite numbers separated by commas; ValueError if any is not one."""
    parts = [p.strip() for p in text.split(",")]
    out = [float(p) for p in parts]
    if not all(math.isfinite(v) for v in out):
        raise ValueError("not finite")
    return out


class Numbers(click.ParamType):
    """``count`` finite comma-separated numbers (``count=None``: one or more); a tuple of floats.

    ``increasing``: each number must be greater than the one before (a time window).
    """

    def __init__(
        self, count: int | None = None, metavar: str = "X[,X...]", increasing: bool = False
    ) -> None:
        self.count = count
        self.metavar_text = metavar
        self.increasing = increasing
        self.name = "numbers" if count is None else f"{count} numbers"

    def get_metavar(self, param: click.Parameter, ctx: click.Context | None = None) -> str:
        return self.metavar_text

    def convert(self, value, param, ctx):
        if isinstance(value, tuple):
            return value
        what = (
            "one or more numbers"
            if self.count is None
            else ("one number" if self.count == 1 else f"{self.count} numbers")
        )
        try:
            nums = _numbers(str(value))
        except ValueError:
            self.fail(
                f"expected {what} ({self.metavar_text}), comma-separated and finite, got {value!r}",
                param,
                ctx,
            )
        if self.count is not None and len(nums) != self.count:
            self.fail(
                f"expected {what} ({self.metavar_text}), got {len(nums)} in {value!r}", param, ctx
            )
        if self.increasing and any(b <= a for a, b in itertools.pairwise(nums)):
            self.fail(
                f"expected {self.metavar_text} with the end after the start, got {value!r}",
                param,
                ctx,
            )
        return tuple(nums)


class CountOrFraction(click.ParamType):
    """A positive whole count (``50``) or a fraction in (0, 1) (``0.75``)."""

    name = "count or fraction"

    def convert(self, value, param, ctx):
        if isinstance(value, int | float) and not isinstance(value, bool):
            return value
        text = str(value).strip()
        try:
            v = int(text) if text.lstrip("+").isdigit() else float(text)
            if not math.isfinite(v) or v <= 0:
                raise ValueError(text)
            return v
        except ValueError:
            self.fail(
                f"expected a count (e.g. 15) or a fraction in (0, 1) (e.g. 0.75), got {value!r}",
                param,
                ctx,
            )


def tuning_value(values: tuple[float, ...] | None) -> float | tuple[float, ...] | None:
    """One tuning constant as a float, several as a tuple (hampel's a, b, c)."""
    if values is None:
        return None
    return values[0] if len(values) == 1 else values


def output_file(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    """Callback of the output file options (--json, --plot): refuse, before any work, a target
    that is a folder or lies under a file, so a run never writes one output and fails on the next.
    """
    if value is None:
        return None
    p = Path(value)
    if p.is_dir():
        raise click.BadParameter(f"{value} is a folder; expected a file name", ctx, param)
    blocker = next((q for q in p.parents if q.exists() and not q.is_dir()), None)
    if blocker is not None:
        raise click.BadParameter(
            f"cannot write {value}: {blocker} is a file, not a folder", ctx, param
        )
    return value


def output_option(flag: str, dest: str, help_text: str):
    """The one definition of an output file option (``--json``, ``--plot``): a file path,
    checked by :func:`output_file` before any work."""
    return click.option(flag, dest, type=click.Path(dir_okay=False), callback=output_file,
                        default=None, help=help_text)


class Finite(click.ParamType):
    """A finite number; ``positive``: > 0; ``nonzero``: not 0."""

    name = "number"

    def __init__(self, positive: bool = False, nonzero: bool = False) -> None:
        self.positive = positive
        self.nonzero = nonzero

    def convert(self, value, param, ctx):
        try:
            v = float(value)
        except (TypeError, ValueError):
            v = math.nan
        ok = math.isfinite(v) and (v > 0 or not self.positive) and (v != 0 or not self.nonzero)
        if not ok:
            want = "a positive" if self.positive else ("a non-zero" if self.nonzero else "a")
            self.fail(f"expected {want} finite number, got {value!r}", param, ctx)
        return v
