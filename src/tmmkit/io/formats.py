"""Input format detection from the content, and one entry point to read a track.

Formats (the ``--format`` override names): ``smartloc`` (a line starting with ``pseudorange3``,
``odom3`` or ``point3``), ``nmea`` (``$..GGA`` / ``$..RMC`` sentences), ``gpx`` (XML with a
``<gpx`` root), ``ecef-csv`` (a CSV header with ``time, x, y, z``), ``odometer-csv`` (``time`` and
``speed`` or ``pulses``, no positions) and ``csv`` (``time`` with ``lat, lon`` or ``e, n``).
The file name's extension is never used.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

from tmmkit.errors import InputError
from tmmkit.io.trajectory import LocalFrame, Trajectory

FORMATS = ("smartloc", "csv", "nmea", "gpx", "ecef-csv", "odometer-csv")


def _head(p: Path, n: int = 4096) -> str:
    try:
        with open(p, "rb") as fh:
            raw = fh.read(n)
    except OSError as e:
        raise InputError(f"{p}: cannot read ({e.strerror})") from None
    if b"\0" in raw:
        raise InputError(f"{p}: a binary file, not a trajectory in a known text format")
    return raw.decode("utf-8-sig", errors="replace")


def detect_format(path: str | os.PathLike[str]) -> str:
    """The format name of ``path`` from its first lines (module docstring)."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such file")
    head = _head(p)
    lines = [ln.strip() for ln in head.splitlines() if ln.strip()]
    if not lines:
        raise InputError(f"{p}: the file is empty")
    first = lines[0]
    tag = first.split()[0]
    if tag in ("pseudorange3", "odom3", "point3"):
        return "smartloc"
    if first.startswith("$") and any(ln[3:6] in ("GGA", "RMC") for ln in lines[:50]
                                     if ln.startswith("$")):
        return "nmea"
    if first.startswith("<") and "<gpx" in head:
        return "gpx"
    cols = {c.strip().strip('"').lower() for c in next(csv.reader([first]))}
    if "time" in cols:
        if {"x", "y", "z"} <= cols:
            return "ecef-csv"
        if {"lat", "lon"} <= cols or {"e", "n"} <= cols:
            return "csv"
        if "speed" in cols or "pulses" in cols:
            return "odometer-csv"
    raise InputError(
        f"{p}, line 1: unknown format (starts with {first[:50]!r}); expected smartLoc records, "
        "NMEA GGA/RMC, GPX, or a CSV header with time and lat, lon / e, n / x, y, z / speed / "
        "pulses; name it with --format (one of " + ", ".join(FORMATS) + ")"
    )


def read_track(
    path: str | os.PathLike[str],
    *,
    format: str | None = None,
    crs: str | int | None = None,
    origin: tuple[float, float, float] | None = None,
    frame: LocalFrame | None = None,
    name: str | None = None,
) -> Trajectory:
    """A position track (GNSS fixes or a reference) from any supported format.

    smartLoc files give their ground truth (``point3``, ECEF); a smartLoc Input file holds
    pseudoranges, not positions, and is rejected here (positions come from :mod:`tmmkit.gnss`).
    ``frame`` fixes the result's frame (default: see each reader).
    """
    fmt = format or detect_format(path)
    if fmt not in FORMATS:
        raise InputError(f"--format: unknown {fmt!r}; expected one of {', '.join(FORMATS)}")
    p = Path(path)
    if fmt == "smartloc":
        from tmmkit.io.smartloc import read_smartloc

        d = read_smartloc(p)
        if d.truth_t is None:
            raise InputError(f"{p}: no point3 (position) records: a smartLoc Input file holds "
                             "pseudoranges, which need GNSS positioning, not a track")
        tr = Trajectory.from_ecef(d.truth_t, d.truth_ecef, frame=frame, name=name or p.stem)
        tr.meta.update(source=str(p), format="smartloc")
        return tr
    if fmt in ("csv", "ecef-csv"):
        from tmmkit.io.csv_track import read_csv_track

        tr = read_csv_track(p, crs=crs, origin=origin, frame=frame, name=name)
        if fmt == "ecef-csv" and tr.meta.get("format") != "ecef-csv":
            raise InputError(f"{p}, line 1: --format ecef-csv needs the columns time, x, y, z")
        return tr
    if fmt == "nmea":
        from tmmkit.io.nmea import read_nmea

        return read_nmea(p, frame=frame, name=name)
    if fmt == "gpx":
        from tmmkit.io.gpx import read_gpx

        return read_gpx(p, frame=frame, name=name)
    raise InputError(f"{p}: an odometer file, not a position track")
