"""GPX 1.0 / 1.1 tracks (``trk/trkseg/trkpt``, else routes ``rte/rtept``) via xml.etree.

Each point needs ``lat``, ``lon`` [WGS84 deg] and a ``time`` (ISO 8601); ``ele`` [m] is taken as
given (GPX does not say whether it is ellipsoidal or above the geoid: most receivers write the
latter; ``meta["height"]`` records it). Time [s] is POSIX UTC. Segments are concatenated in file
order; time stamps must increase strictly.
"""

from __future__ import annotations

import datetime as dt
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from tmmkit.errors import InputError
from tmmkit.io.trajectory import LocalFrame, Trajectory


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _iso(text: str) -> float:
    s = text.strip().replace("Z", "+00:00")
    t = dt.datetime.fromisoformat(s)
    if t.tzinfo is None:
        t = t.replace(tzinfo=dt.UTC)
    return t.timestamp()


def _lines(p: Path) -> list[int]:
    """1-based line of each point element, in document order (for error messages)."""
    out = []
    for i, line in enumerate(p.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
        out += [i] * (line.count("<trkpt") + line.count("<rtept"))
    return out


def read_gpx(path: str | os.PathLike[str], *, frame: LocalFrame | None = None,
             name: str | None = None) -> Trajectory:
    """Read the track points of a GPX file (module docstring)."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such file")
    try:
        root = ET.parse(p).getroot()
    except ET.ParseError as e:
        raise InputError(f"{p}, line {e.position[0]}: not valid XML ({e})") from None
    if _local(root.tag) != "gpx":
        raise InputError(f"{p}: the root element is <{_local(root.tag)}>, not <gpx>")
    pts = [el for el in root.iter() if _local(el.tag) == "trkpt"]
    if not pts:
        pts = [el for el in root.iter() if _local(el.tag) == "rtept"]
    if not pts:
        raise InputError(f"{p}: no trkpt or rtept element")
    lines = _lines(p)
    t, lat, lon, h = [], [], [], []
    for k, el in enumerate(pts):
        where = f"{p}, line {lines[k] if k < len(lines) else '?'}"
        child = {_local(c.tag): (c.text or "") for c in el}
        try:
            lat.append(float(el.attrib["lat"]))
            lon.append(float(el.attrib["lon"]))
        except (KeyError, ValueError):
            raise InputError(f"{where}: point without a valid lat/lon") from None
        if not (np.isfinite([lat[-1], lon[-1]]).all() and abs(lat[-1]) <= 90
                and -180 <= lon[-1] <= 360):
            raise InputError(f"{where}: lat {lat[-1]}, lon {lon[-1]} are not WGS84 degrees")
        if "time" not in child:
            raise InputError(f"{where}: point without <time>")
        try:
            t.append(_iso(child["time"]))
        except ValueError:
            raise InputError(f"{where}: bad time {child['time']!r}") from None
        try:
            h.append(float(child["ele"]) if "ele" in child else np.nan)
        except ValueError:
            raise InputError(f"{where}: bad ele {child['ele']!r}") from None
        if np.isinf(h[-1]):
            raise InputError(f"{where}: ele {child['ele']!r} is not finite")
        if k and t[-1] <= t[-2]:
            raise InputError(f"{where}: time {child['time']} does not increase; time stamps "
                             "must go forward")
    hh = np.array(h)
    has_h = bool(np.all(np.isfinite(hh)))
    return Trajectory.from_geodetic(
        np.array(t), np.array(lat), np.array(lon), hh if has_h else None, frame=frame,
        name=name or p.stem,
        meta={"source": str(p), "format": "gpx", "time_base": "POSIX UTC seconds",
              "height": "GPX ele as given (often above the geoid)" if has_h else "none"},
    )
