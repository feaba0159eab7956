"""The package's layers: a lower capability never imports an upper one (the guide's rule), and
the report renders results without importing the capabilities that made them (issue 10, item
9: the fusion's accuracy table lives in tmmkit.report.metrics_table)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parent.parent / "src" / "tmmkit"

# what each package may not import (upper layers); report and cli sit on top of everything
FORBIDDEN = {
    "adjustment": ("robust", "filters", "motion", "gnss", "fusion", "photo", "imagery",
                   "simulate", "report", "cli"),
    "robust": ("filters", "motion", "gnss", "fusion", "photo", "imagery", "simulate", "report",
               "cli"),
    "frames": ("filters", "gnss", "fusion", "photo", "imagery", "simulate", "report", "cli"),
    "motion": ("filters", "gnss", "fusion", "photo", "imagery", "simulate", "report", "cli"),
    "filters": ("gnss", "fusion", "photo", "imagery", "simulate", "report", "cli"),
    "imagery": ("fusion", "report", "cli", "simulate", "filters", "motion", "gnss"),
    "report": ("fusion", "cli"),
    "simulate": ("fusion", "report", "cli"),
}


def imported_packages(path: Path) -> set[str]:
    """The tmmkit sub-packages a module imports (at any level of the file)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = set()
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        for n in names:
            parts = n.split(".")
            if parts[0] == "tmmkit" and len(parts) > 1:
                out.add(parts[1])
    return out


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_no_upward_imports(package):
    bad = []
    for path in sorted((SRC / package).rglob("*.py")):
        hit = imported_packages(path) & set(FORBIDDEN[package])
        if hit:
            bad.append(f"{path.relative_to(SRC)} imports {sorted(hit)}")
    assert not bad, "; ".join(bad)
