"""The summary of a survey of many drives (``tmmkit fuse batch``): ``summary.csv``,
``summary.md`` and ``index.html`` linking each drive's report, from the rows of
:func:`tmmkit.fusion.drives.fuse_drive` (one dict per drive)."""

from __future__ import annotations

import csv
import html
import io
import os
from pathlib import Path

from tmmkit.io.atomic import atomic_open

FIRST_COLUMNS = ("drive", "status", "recommended", "n_fixes", "duration_s", "seconds",
                 "odometer_scale")
"""The summary's leading columns; the RMSE columns follow, then ``error`` and ``source``."""


def columns(rows: list[dict]) -> list[str]:
    """The summary's columns: FIRST_COLUMNS, every ``rmse_2d_*`` column present, error, source."""
    rmse = sorted({k for r in rows for k in r if k.startswith("rmse_2d_")},
                  key=lambda k: next((i for i, r in enumerate(rows) if k in r), 0))
    return [*FIRST_COLUMNS, *rmse, "error", "source"]


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.5f}" if abs(v) < 10 else f"{v:.2f}"
    return str(v)


def write_summary(rows: list[dict], out: str | os.PathLike[str]) -> dict[str, Path]:
    """Write summary.csv, summary.md and index.html into ``out`` (atomically each)."""
    out = Path(out)
    cols = columns(rows)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([_fmt(r.get(c)) for c in cols])
    paths = {"csv": out / "summary.csv", "md": out / "summary.md", "index": out / "index.html"}
    with atomic_open(paths["csv"], "w", encoding="utf-8") as fh:
        fh.write(buf.getvalue())
    md_cols = [c for c in cols if c != "source"]
    lines = ["| " + " | ".join(md_cols) + " |", "|" + "---|" * len(md_cols)]
    for r in rows:
        cells = [_fmt(r.get(c)).replace("|", "\\|") for c in md_cols]
        lines.append("| " + " | ".join(cells) + " |")
    n_bad = sum(r.get("status") != "ok" for r in rows)
    head = f"# Survey: {len(rows)} drives, {n_bad} failed\n\nRMSE: 2D [m] against each drive's reference.\n\n"
    with atomic_open(paths["md"], "w", encoding="utf-8") as fh:
        fh.write(head + "\n".join(lines) + "\n")
    trs = []
    for r in rows:
        name = html.escape(str(r["drive"]))
        link = (f'<a href="{html.escape(r["report"])}">{name}</a>' if r.get("report")
                and r.get("status") == "ok" else name)
        cells = "".join(f"<td>{html.escape(_fmt(r.get(c)))}</td>" for c in md_cols[1:])
        cls = "" if r.get("status") == "ok" else ' class="failed"'
        trs.append(f"<tr{cls}><td>{link}</td>{cells}</tr>")
    page = (
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
        "<title>tmmkit survey</title><style>body{font-family:sans-serif;margin:1.5em}"
        "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:3px 8px;"
        "text-align:right}td:first-child,td:last-child{text-align:left}"
        "tr.failed{background:#fdd}</style></head><body>"
        f"<h1>Survey: {len(rows)} drives, {n_bad} failed</h1>"
        "<p>Each drive's name links to its report; RMSE: 2D [m] against its reference.</p>"
        "<table><tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in md_cols) + "</tr>"
        + "".join(trs) + "</table></body></html>\n"
    )
    with atomic_open(paths["index"], "w", encoding="utf-8") as fh:
        fh.write(page)
    return paths
