"""The accuracy table of a fusion run: one row per solution, the 2D distance to the reference
(mean, std, RMSE, median, p95, max [m], epochs), as text, Markdown or HTML (thesis Tab 17-19)."""

from __future__ import annotations

import html as _html

import numpy as np

from tmmkit.errors import InputError

_TABLE_COLS = (
    ("delta2d_mean", "mean"),
    ("delta2d_std", "std"),
    ("delta2d_rmse", "RMSE"),
    ("delta2d_median", "median"),
    ("delta2d_p95", "p95"),
    ("delta2d_max", "max"),
    ("n_epochs", "epochs"),
)


def metrics_table(rows: dict[str, dict], fmt: str = "text") -> str:
    """A table in the style of Tab 17-19: one row per solution (e.g. ``ctra-ukf smoothed``),
    columns the 2D-distance mean, std, RMSE, median, p95, max [m] and the epoch count.

    ``fmt``: ``"text"`` (aligned, for the terminal), ``"markdown"`` or ``"html"``.
    """
    head = ["solution"] + [h for _, h in _TABLE_COLS]

    def cell(m: dict, key: str) -> str:
        v = m.get(key)
        if v is None or (isinstance(v, float) and not np.isfinite(v)):
            return "-"
        return str(int(v)) if key == "n_epochs" else f"{v:.2f}"

    body = [[name] + [cell(m, k) for k, _ in _TABLE_COLS] for name, m in rows.items()]
    if fmt == "html":
        th = "".join(f"<th>{_html.escape(h)}</th>" for h in head)
        tr = "".join(
            "<tr>" + "".join(f"<td>{_html.escape(c)}</td>" for c in r) + "</tr>" for r in body
        )
        return (
            f'<table class="metrics"><caption>2D distance to the reference [m]</caption>'
            f"<thead><tr>{th}</tr></thead><tbody>{tr}</tbody></table>"
        )
    if fmt == "markdown":
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(r) + " |" for r in body]
        return "\n".join(lines)
    if fmt != "text":
        raise InputError(f"table format must be text, markdown or html, got {fmt!r}")
    widths = [max(len(r[j]) for r in [head, *body]) for j in range(len(head))]
    out = [
        "  ".join(
            c.ljust(w) if j == 0 else c.rjust(w)
            for j, (c, w) in enumerate(zip(r, widths, strict=True))
        )
        for r in [head, *body]
    ]
    out.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(out)
