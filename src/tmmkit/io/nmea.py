"""NMEA 0183 GGA and RMC sentences (any talker: GP, GN, GL, GA, GB, BD) into a trajectory.

Every sentence's checksum (XOR of the characters between ``$`` and ``*``) is verified; a sentence
without one or with a wrong one is an error naming the file and line. GGA gives the position,
the fix quality, the number of satellites and HDOP; the ellipsoidal height is the altitude above
the geoid plus the geoid separation (fields 9 and 11). RMC gives speed over ground [knots] and the
course over ground [deg, clockwise from true north]; it is converted to the heading convention of
:mod:`tmmkit.io.trajectory` (heading = pi/2 - course, radians). GGA and RMC with the same time
stamp are merged; an RMC alone supplies the position when there is no GGA.

Time [s]: POSIX UTC seconds when an RMC date is available, else seconds since 00:00 UTC of the
first sentence (midnight roll-overs counted). ``meta["time_base"]`` says which. Epochs without a
fix (GGA quality 0, RMC status V) are dropped.
"""

from __future__ import annotations

import datetime as dt
import os
from functools import reduce
from pathlib import Path

import numpy as np

from tmmkit.errors import InputError
from tmmkit.io.trajectory import LocalFrame, Trajectory

KNOT = 1852.0 / 3600.0
"""[m/s] per knot."""


def checksum_ok(sentence: str) -> bool:
    """True if ``$...*hh`` carries the right XOR checksum."""
    s = sentence.strip()
    if not s.startswith(("$", "!")) or "*" not in s:
        return False
    body, _, cs = s[1:].rpartition("*")
    try:
        return reduce(lambda a, c: a ^ ord(c), body, 0) == int(cs[:2], 16)
    except ValueError:
        return False


def _deg(value: str, hemi: str, width: int) -> float:
    d = float(value[:width])
    m = float(value[width:])
    if not (np.isfinite(d) and np.isfinite(m) and 0 <= m < 60):
        raise ValueError(f"minutes {value[width:]!r} not in [0, 60)")
    out = d + m / 60.0
    if not 0 <= out <= (90 if width == 2 else 180):
        raise ValueError(f"{value} is beyond {90 if width == 2 else 180} degrees")
    return -out if hemi in ("S", "W") else out


def _tod(hhmmss: str) -> float:
    h, m, s = int(hhmmss[0:2]), int(hhmmss[2:4]), float(hhmmss[4:])
    if h > 23 or m > 59 or s >= 61:
        raise ValueError(f"time {hhmmss}")
    return 3600.0 * h + 60.0 * m + s


def read_nmea(path: str | os.PathLike[str], *, frame: LocalFrame | None = None,
              name: str | None = None) -> Trajectory:
    """Read GGA/RMC fixes (module docstring); other sentences are skipped."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such file")
    recs: dict[tuple[int, float], dict] = {}
    day = 0
    last_tod = None
    date0: dt.date | None = None
    with open(p, encoding="ascii", errors="replace") as fh:
        for lineno, raw in enumerate(fh, 1):
            line = raw.strip()
            if not line:
                continue
            if not line.startswith("$"):
                raise InputError(f"{p}, line {lineno}: not an NMEA sentence: {line[:40]!r}")
            if not checksum_ok(line):
                raise InputError(f"{p}, line {lineno}: missing or wrong NMEA checksum: "
                                 f"{line[:60]!r}")
            f = line[1:line.rindex("*")].split(",")
            kind = f[0][2:]
            if kind not in ("GGA", "RMC"):
                continue
            try:
                if kind == "GGA":
                    if len(f) < 12:
                        raise ValueError(f"{len(f)} fields, GGA needs 15")
                    if not f[1] or not f[2] or int(f[6] or 0) == 0:
                        continue
                    tod = _tod(f[1])
                    rec = {"lat": _deg(f[2], f[3], 2), "lon": _deg(f[4], f[5], 3),
                           "quality": int(f[6]), "nsat": int(f[7] or 0),
                           "hdop": float(f[8]) if f[8] else np.nan,
                           "h": float(f[9]) + float(f[11] or 0.0) if f[9] else np.nan}
                else:
                    if len(f) < 10:
                        raise ValueError(f"{len(f)} fields, RMC needs 12")
                    if f[2] != "A" or not f[3]:
                        continue
                    tod = _tod(f[1])
                    rec = {"rmc_lat": _deg(f[3], f[4], 2), "rmc_lon": _deg(f[5], f[6], 3),
                           "speed": float(f[7]) * KNOT if f[7] else np.nan,
                           "course": float(f[8]) if f[8] else np.nan}
                    if f[9]:
                        yy = int(f[9][4:6])  # two digits: 80-99 -> 19yy (GPS epoch 1980)
                        d = dt.date((1900 if yy >= 80 else 2000) + yy, int(f[9][2:4]),
                                    int(f[9][0:2]))
                        date0 = date0 or d
            except (ValueError, IndexError) as e:
                raise InputError(f"{p}, line {lineno}: bad {kind} sentence ({e})") from None
            if last_tod is not None and tod < last_tod - 43200.0:
                day += 1
            elif last_tod is not None and tod < last_tod:
                raise InputError(f"{p}, line {lineno}: time {f[1]} goes backwards")
            last_tod = tod
            recs.setdefault((day, tod), {"line": lineno}).update(rec)
    keys = [k for k in sorted(recs) if "lat" in recs[k] or "rmc_lat" in recs[k]]
    if not keys:
        raise InputError(f"{p}: no GGA or RMC fix in the file")
    t = np.array([86400.0 * d + s for d, s in keys])
    base = "seconds since 00:00 UTC of the first sentence"
    if date0 is not None:
        t = t + dt.datetime(date0.year, date0.month, date0.day, tzinfo=dt.UTC).timestamp()
        base = "POSIX UTC seconds"

    def col(name: str, alt: str | None = None) -> np.ndarray:
        return np.array([recs[k].get(name, recs[k].get(alt, np.nan) if alt else np.nan)
                         for k in keys], dtype=float)

    lat, lon, h = col("lat", "rmc_lat"), col("lon", "rmc_lon"), col("h")
    course = col("course")
    attrs = {"hdop": col("hdop"), "nsat": col("nsat"), "fix_quality": col("quality")}
    has_h = bool(np.all(np.isfinite(h)))
    tr = Trajectory.from_geodetic(
        t, lat, lon, h if has_h else None, frame=frame,
        speed=col("speed") if np.any(np.isfinite(col("speed"))) else None,
        heading=np.pi / 2 - np.radians(course) if np.any(np.isfinite(course)) else None,
        attrs=attrs, name=name or p.stem,
        meta={"source": str(p), "format": "nmea", "time_base": base},
    )
    return tr
