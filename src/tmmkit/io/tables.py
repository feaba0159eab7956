"""Numeric CSV tables with a clear error for every bad cell (file, line, column, value)."""

from __future__ import annotations

import csv
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tmmkit.errors import InputError


@dataclass
class Table:
    """A numeric table read from a file: ``columns`` names and ``data`` (rows x columns)."""

    path: Path
    columns: list[str]
    data: np.ndarray
    header: bool
    lines: np.ndarray | None = None
    """1-based line number in the file of each data row."""

    def column(self, name: str) -> np.ndarray:
        try:
            return self.data[:, self.columns.index(name)]
        except ValueError:
            raise InputError(
                f"{self.path}: no column {name!r}; the columns are {', '.join(self.columns)}"
            ) from None


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_table(
    path: str | os.PathLike[str], *, header: bool | None = None, allow_empty: bool = False
) -> Table:
    """Read a comma-separated numeric table.

    ``header=None`` detects a header row (a first row with a non-numeric cell). Every row must
    have as many cells as the first; every cell must be a finite number. Errors name the file,
    the 1-based line and the column. ``allow_empty``: an empty cell is read as NaN (a missing
    value) instead of being an error.

    A plain file (one header line or none, then one row of finite numbers per line, no blank
    or quoted lines) is parsed by numpy's C reader without holding the text
    (:func:`_read_plain`); any other file, and every file with a bad cell, goes through the
    line-by-line reader (:func:`_read_lines`) that names the bad line.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such file")
    table = _read_plain(p, header)
    return table if table is not None else _read_lines(p, header, allow_empty)


def _line_count(p: Path) -> int:
    """The number of lines of file ``p`` (a last line without its newline counted), read in
    chunks."""
    n, last = 0, b"\n"
    with open(p, "rb") as f:
        while chunk := f.read(1 << 24):
            n += chunk.count(b"\n")
            last = chunk[-1:]
    return n + (last != b"\n")


def _read_plain(p: Path, header: bool | None) -> Table | None:
    """The table of a plain file (:func:`read_table`) by ``np.loadtxt``: the same correctly
    rounded values as ``float``, memory of the result only; None when the file is not plain
    (then :func:`_read_lines` reads it, or names its first bad line)."""
    try:
        with open(p, encoding="utf-8-sig", newline="") as f:
            first_line = f.readline()
            first = [c.strip() for c in next(csv.reader([first_line.rstrip("\r\n")]), [])]
            if not any(first) or (len(first) == 1 and len(first[0].split()) > 1):
                return None
            if header is None:
                header = not all(_is_number(c) for c in first)
            if not header:
                f.seek(0)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # an empty body: "input contained no data"
                data = np.loadtxt(f, delimiter=",", comments=None, dtype=float, ndmin=2)
    except (ValueError, OverflowError, UnicodeDecodeError):
        return None
    n_head = int(header)
    if (data.shape != (_line_count(p) - n_head, len(first)) or data.shape[0] == 0
            or not np.isfinite(data).all()):
        return None
    columns = ([c.strip('"') for c in first] if header else
               [f"x{j + 1}" for j in range(len(first))])
    lines = np.arange(n_head + 1, n_head + 1 + data.shape[0])
    return Table(path=p, columns=columns, data=data, header=header, lines=lines)


def _read_lines(p: Path, header: bool | None, allow_empty: bool) -> Table:
    """:func:`read_table` line by line (csv module, every cell checked, errors naming the
    first bad line and column)."""
    try:
        text = p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as e:
        raise InputError(f"{p}: not a text file ({e.reason} at byte {e.start})") from None
    # lines end at \n (read_text made \r\n and \r one), not at str.splitlines' form feed,
    # separators, NEL or U+2028/9: the line numbers of an editor and of :func:`_read_plain`
    lines = text.split("\n")
    rows = [(i + 1, r) for i, r in enumerate(csv.reader(lines)) if any(c.strip() for c in r)]
    if not rows:
        raise InputError(f"{p}: the file is empty")
    first = [c.strip() for c in rows[0][1]]
    if len(first) == 1 and len(first[0].split()) > 1:
        raise InputError(
            f"{p}, line {rows[0][0]}: expected comma-separated values, found "
            f"{len(first[0].split())} whitespace-separated fields (write the table as CSV with "
            "a header line, e.g. x1,x2,x3,y)"
        )
    if header is None:
        header = not all(_is_number(c) for c in first)
    if header:
        columns = [c.strip().strip('"') for c in first]
        body = rows[1:]
    else:
        columns = [f"x{j + 1}" for j in range(len(first))]
        body = rows
    if not body:
        raise InputError(f"{p}: no data rows after the header")
    ncol = len(columns)
    data = _fast_numbers(body, ncol)
    if data is None:
        data = _checked_numbers(p, body, columns, allow_empty)
    lines = np.array([line for line, _ in body], dtype=int)
    return Table(path=p, columns=columns, data=data, header=header, lines=lines)


def _fast_numbers(body: list, ncol: int) -> np.ndarray | None:
    """The cells of ``body`` as one (rows, ncol) array when every row has ncol cells and every
    cell is a finite number (numpy's vectorised conversion, the same correctly rounded values as
    ``float``); None otherwise (then :func:`_checked_numbers` finds the first bad cell)."""
    try:
        data = np.array([cells for _, cells in body], dtype=float)
    except ValueError:
        return None
    if data.shape != (len(body), ncol) or not np.isfinite(data).all():
        return None
    return data


def _checked_numbers(p: Path, body: list, columns: list[str], allow_empty: bool) -> np.ndarray:
    """The cells of ``body`` cell by cell, with an error naming the first bad one (the rules of
    :func:`read_table`)."""
    ncol = len(columns)
    data = np.empty((len(body), ncol))
    for k, (line, cells) in enumerate(body):
        if len(cells) != ncol:
            raise InputError(
                f"{p}, line {line}: {len(cells)} values, expected {ncol} ({', '.join(columns)})"
            )
        for j, cell in enumerate(cells):
            if allow_empty and not cell.strip():
                data[k, j] = np.nan
                continue
            try:
                v = float(cell)
            except ValueError:
                raise InputError(
                    f"{p}, line {line}, column {columns[j]!r}: {cell.strip()!r} is not a number"
                ) from None
            if not np.isfinite(v):
                raise InputError(
                    f"{p}, line {line}, column {columns[j]!r}: {cell.strip()!r} is not finite"
                )
            data[k, j] = v
    return data
