"""The source's tie point file (Tab 20) and the input filters of its relative orientation
(Fig 77).

One line per homologous pair, whitespace separated:

    name1 xi1 eta1 name2 xi2 eta2 sigma_xi1 sigma_eta1 sigma_xi2 sigma_eta2

coordinates and sigmas in pixels (here, as the camera file: origin at the top-left corner, x
right, y down, unless ``--centred``), e.g. ``7 859.688 546.063 5 1129.776 548.442 10.933 10.933
10.933 10.933``. Blank lines and lines starting with ``#`` are ignored. The filters: drop tie
points whose sigma exceeds a threshold (gross errors), take a random subsample of at most N
points spread over the file, shift the coordinates to the frame centre.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tmmkit.errors import InputError

N_COLUMNS = 10


@dataclass
class TiePoints:
    """Tie points of one pair of frames (pixels)."""

    name1: list[str]
    name2: list[str]
    uv1: np.ndarray
    """(n, 2) coordinates in frame 1 [px]."""
    uv2: np.ndarray
    sigmas: np.ndarray
    """(n, 4) sigma_xi1, sigma_eta1, sigma_xi2, sigma_eta2 [px]."""
    lines: np.ndarray
    """0-based index of each tie point's line among the data lines of the file."""
    file_lines: np.ndarray
    """1-based line number in the file (for messages)."""

    def __len__(self) -> int:
        return len(self.uv1)

    def subset(self, mask: np.ndarray) -> TiePoints:
        idx = np.flatnonzero(mask) if np.asarray(mask).dtype == bool else np.asarray(mask)
        return TiePoints([self.name1[i] for i in idx], [self.name2[i] for i in idx],
                         self.uv1[idx], self.uv2[idx], self.sigmas[idx], self.lines[idx],
                         self.file_lines[idx])


def read_tiepoints(path: str | Path) -> TiePoints:
    """Read a tie point file; a malformed line raises InputError naming the file and line."""
    path = Path(path)
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text file") from None
    n1, n2, rows, fl = [], [], [], []
    for no, raw in enumerate(text.splitlines(), start=1):
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        f = s.split()
        if len(f) != N_COLUMNS:
            raise InputError(f"{path}, line {no}: expected {N_COLUMNS} columns (name1 xi1 eta1 "
                             f"name2 xi2 eta2 sxi1 seta1 sxi2 seta2), found {len(f)}")
        try:
            vals = [float(f[i]) for i in (1, 2, 4, 5, 6, 7, 8, 9)]
        except ValueError:
            raise InputError(f"{path}, line {no}: a coordinate or sigma is not a number: {s!r}") from None
        if not all(np.isfinite(vals)):
            raise InputError(f"{path}, line {no}: non-finite value")
        if min(vals[4:]) <= 0:
            raise InputError(f"{path}, line {no}: sigmas must be positive")
        n1.append(f[0])
        n2.append(f[3])
        rows.append(vals)
        fl.append(no)
    if not rows:
        raise InputError(f"{path}: no tie points")
    a = np.array(rows)
    return TiePoints(n1, n2, a[:, 0:2], a[:, 2:4], a[:, 4:8], np.arange(len(a)), np.array(fl))


def write_tiepoints(path: str | Path, tp: TiePoints, header: str | None = None) -> None:
    """Write tie points in the Tab 20 format (3 decimals as the source)."""
    out = []
    if header:
        out += [f"# {h}" for h in header.splitlines()]
    for i in range(len(tp)):
        out.append(
            f"{tp.name1[i]} {tp.uv1[i, 0]:.3f} {tp.uv1[i, 1]:.3f} {tp.name2[i]} "
            f"{tp.uv2[i, 0]:.3f} {tp.uv2[i, 1]:.3f} " + " ".join(f"{s:.3f}" for s in tp.sigmas[i])
        )
    Path(path).write_text("\n".join(out) + "\n")


def filter_sigma(tp: TiePoints, max_sigma: float) -> TiePoints:
    """Drop tie points with any sigma above ``max_sigma`` [px] (Fig 77: gross errors)."""
    return tp.subset(np.all(tp.sigmas <= max_sigma, axis=1))


def subsample(tp: TiePoints, max_count: int, seed: int = 0) -> TiePoints:
    """At most ``max_count`` tie points chosen at random over the file (kept in file order)."""
    if max_count < 5:
        raise InputError("the maximum number of tie points must be at least 5")
    if len(tp) <= max_count:
        return tp
    idx = np.sort(np.random.default_rng(seed).choice(len(tp), max_count, replace=False))
    return tp.subset(idx)


def centred(uv: np.ndarray, width: int, height: int) -> np.ndarray:
    """Shift pixel coordinates to the frame centre (Fig 77), y up: (u - w/2, h/2 - v)."""
    return np.column_stack([uv[:, 0] - width / 2.0, height / 2.0 - uv[:, 1]])
