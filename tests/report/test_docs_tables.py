"""The tables of docs/ that are generated from the code are up to date (``make docs-tables``)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

from tmmkit.report.robust_tables import levelling_flags, levelling_markdown

ROOT = Path(__file__).resolve().parents[2]


def _script():
    path = ROOT / "scripts" / "levelling_table.py"
    spec = importlib.util.spec_from_file_location("levelling_table", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_levelling_table_in_docs_is_generated_from_the_code():
    mod = _script()
    text = mod.DOC.read_text()
    assert mod.replace_block(text, levelling_markdown(levelling_flags())) == text, (
        "docs/robust.md's levelling table is stale: run `make docs-tables`"
    )
