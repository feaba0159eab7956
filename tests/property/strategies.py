"""Hypothesis strategies of malformed and well-formed input files, and the property they must
satisfy: a reader returns, or raises a :class:`TmmkitError` (exit 2 / 3 on the command line);
never another exception."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from functools import reduce
from pathlib import Path
from typing import Any, ClassVar

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from tmmkit.errors import NumericalError, TmmkitError

# derandomize: the same examples every run (reproducible, seeded); deadline=None: no timing
FAST = settings(
    max_examples=int(os.environ.get("TMMKIT_PROPERTY_EXAMPLES", "60")),
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
    database=None,
)
"""The default suite's budget per reader or option (TMMKIT_PROPERTY_EXAMPLES to hunt longer)."""

SLOW = settings(FAST, max_examples=2000)
"""The ``slow`` runs' budget per reader."""

NUMBER_TEXT = st.one_of(
    st.integers(-(10**6), 10**6).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(-1e4, 1e4, allow_nan=False).map(lambda v: f"{v:.3f}"),
    st.sampled_from(
        [
            "0",
            "-0",
            "1e308",
            "1e309",
            "-1e-320",
            "nan",
            "inf",
            "-inf",
            "NaN",
            "1_0",
            "0x10",
            "1,5",
            " 3 ",
            "+2",
            ".",
            "-",
            "e5",
            "١٢",
        ]
    ),
)
"""Cells that are numbers, almost numbers or overflow."""

JUNK_TEXT = st.one_of(
    st.sampled_from(
        ["", " ", "x", "time", '"', '""', "a b", "\t", "#", "*", "$", "<", "é", "\x00"]
    ),
    st.text(max_size=8),
)
CELL = st.one_of(NUMBER_TEXT, NUMBER_TEXT, JUNK_TEXT)

RAW_BYTES = st.binary(max_size=300)
"""Anything at all: binary, invalid UTF-8."""


def lines_text(line: st.SearchStrategy[str], max_lines: int = 12) -> st.SearchStrategy[str]:
    """A file of up to ``max_lines`` lines, each from ``line`` (blank lines sometimes)."""
    return st.lists(st.one_of(line, line, line, st.just("")), max_size=max_lines).map(
        lambda ls: "\n".join(ls) + "\n"
    )


def csv_rows(header: st.SearchStrategy[list[str]], ncol_hint: int = 4) -> st.SearchStrategy[str]:
    """A CSV text: a header row from ``header`` and rows of cells (ragged sometimes)."""

    @st.composite
    def build(draw):
        head = draw(header)
        n = len(head)
        rows = draw(
            st.lists(
                st.one_of(
                    st.lists(CELL, min_size=n, max_size=n),
                    st.lists(NUMBER_TEXT, min_size=n, max_size=n),
                    st.lists(
                        st.floats(-1e3, 1e3).map(lambda v: f"{v:.4f}"), min_size=n, max_size=n
                    ),
                    st.lists(CELL, max_size=ncol_hint + 2),
                ),
                max_size=10,
            )
        )
        sep = draw(st.sampled_from([",", ",", ", "]))
        return "\n".join(sep.join(r) for r in [head, *rows]) + "\n"

    return build()


def checksum(body: str) -> str:
    """``$body*hh`` with the NMEA checksum of ``body``."""
    return f"${body}*{reduce(lambda a, c: a ^ ord(c), body, 0):02X}"


class Counter:
    """How many generated cases each property ran (for docs/testing.md)."""

    counts: ClassVar[dict[str, int]] = {}

    @classmethod
    def hit(cls, name: str) -> None:
        cls.counts[name] = cls.counts.get(name, 0) + 1


def file_from(content: str | bytes, suffix: str = ".txt") -> Path:
    """Write ``content`` to a new temporary file (removed with the session's temp folder)."""
    d = Path(tempfile.mkdtemp(prefix="tmmkit-prop-"))
    p = d / f"input{suffix}"
    if isinstance(content, bytes):
        p.write_bytes(content)
    else:
        p.write_bytes(content.encode("utf-8", errors="surrogatepass"))
    return p


def only_tmmkit_errors(
    name: str, read: Callable[[Path], Any], content: str | bytes, suffix: str = ".txt"
) -> Any:
    """The property: ``read(file)`` returns, or raises a TmmkitError whose message names the
    file; any other exception fails the test."""
    Counter.hit(name)
    p = file_from(content, suffix)
    try:
        return read(p)
    except NumericalError as e:  # exit 3: detected numerical trouble, one line
        assert str(e) and "\n" not in str(e).strip(), str(e)
        return None
    except TmmkitError as e:
        msg = str(e)
        assert msg and "\n" not in msg.strip(), msg
        assert str(p) in msg or p.name in msg, f"the message does not name the file: {msg}"
        return None
    finally:
        p.unlink(missing_ok=True)
        p.parent.rmdir()
