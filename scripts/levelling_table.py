"""Write the levelling network's table of flagged observations into docs/robust.md.

The table between the markers ``<!-- levelling-table:begin -->`` and ``<!-- levelling-table:end -->``
is generated from the code (``tmmkit.report.robust_tables.levelling_flags``), never typed;
``tests/report/test_docs_tables.py`` fails when it is out of date. Run: ``make docs-tables``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from tmmkit.report.robust_tables import levelling_flags, levelling_markdown

DOC = Path(__file__).resolve().parents[1] / "docs" / "robust.md"
BEGIN, END = "<!-- levelling-table:begin -->", "<!-- levelling-table:end -->"


def replace_block(text: str, table: str) -> str:
    """``text`` with the block between BEGIN and END replaced by ``table``."""
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{BEGIN}\n{table}{END}{tail}"


def main() -> int:
    text = DOC.read_text()
    if BEGIN not in text or END not in text:
        print(f"error: {DOC}: markers {BEGIN} / {END} not found", file=sys.stderr)
        return 2
    DOC.write_text(replace_block(text, levelling_markdown(levelling_flags())))
    print(f"wrote the levelling table into {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
