"""The property tests import their strategies from this folder; the case counts are printed at
the end of a run (`pytest tests/property -s` or the terminal summary)."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from strategies import Counter


def pytest_terminal_summary(terminalreporter) -> None:
    if not Counter.counts:
        return
    terminalreporter.section("generated cases per reader / option")
    for name, n in sorted(Counter.counts.items()):
        terminalreporter.write_line(f"{n:6d}  {name}")
    terminalreporter.write_line(f"{sum(Counter.counts.values()):6d}  total")
