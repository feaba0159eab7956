"""Generic CSV trajectories and ECEF reference tracks.

Columns (header row required, names case-insensitive, any order, extra columns ignored):

- ``time`` [s], strictly increasing;
- positions, one of: ``lat, lon[, h]`` (WGS84 degrees, ellipsoidal height [m]);
  ``e, n[, u]`` [m] in the CRS given by ``crs`` (an EPSG code, or ``local`` for an ENU frame at a
  given ``origin``); ``x, y, z`` (WGS84 ECEF [m], the ``ecef-csv`` format);
- optional ``sigma_e, sigma_n`` [m] (1-sigma), ``speed`` [m/s].

Errors name the file, the line and the column.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from tmmkit.errors import InputError
from tmmkit.io.tables import Table, read_table
from tmmkit.io.trajectory import LocalFrame, Trajectory


def _columns(table: Table) -> dict[str, int]:
    return {c.strip().lower(): j for j, c in enumerate(table.columns)}


def _line(table: Table, k: int) -> int:
    return int(table.lines[k]) if table.lines is not None else k + 2


def check_time(table: Table, t: np.ndarray) -> None:
    """Raise :class:`InputError` naming the line where ``t`` [s] stops increasing strictly."""
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise InputError(
            f"{table.path}, line {_line(table, k)}: time {t[k]} s does not increase "
            f"(previous line {_line(table, k - 1)}: {t[k - 1]} s); time stamps must go forward"
        )


def _require(table: Table, cols: dict[str, int], names: tuple[str, ...], what: str) -> None:
    missing = [c for c in names if c not in cols]
    if missing:
        raise InputError(
            f"{table.path}, line 1: {what} needs the column(s) {', '.join(missing)}; the header "
            f"has {', '.join(table.columns)}"
        )


def _finite(table: Table, cols: dict[str, int], names: tuple[str, ...]) -> None:
    """Empty cells are allowed in optional columns only (missing values, read as NaN)."""
    for c in names:
        if c in cols:
            bad = np.flatnonzero(~np.isfinite(table.data[:, cols[c]]))
            if bad.size:
                raise InputError(f"{table.path}, line {_line(table, int(bad[0]))}, column "
                                 f"{table.columns[cols[c]]!r}: empty; {c} is required")


def _optional(table: Table, cols: dict[str, int], name: str) -> np.ndarray | None:
    return table.data[:, cols[name]] if name in cols else None


def read_csv_track(
    path: str | os.PathLike[str],
    *,
    crs: str | int | None = None,
    origin: tuple[float, float, float] | None = None,
    frame: LocalFrame | None = None,
    name: str | None = None,
) -> Trajectory:
    """Read a generic CSV track (module docstring) into a :class:`Trajectory`.

    ``frame``: the frame of the result (positions converted); default: an ENU frame at the first
    point for ``lat, lon`` and ``x, y, z`` files, the file's own CRS for ``e, n`` files.
    ``crs`` is required for ``e, n`` columns: a reference "in another datum without a CRS" is an
    error, never guessed.
    """
    table = read_table(path, header=True, allow_empty=True)
    p = Path(path)
    cols = _columns(table)
    _require(table, cols, ("time",), "a track")
    _finite(table, cols, ("time", "lat", "lon", "e", "n", "x", "y", "z"))
    t = table.data[:, cols["time"]]
    check_time(table, t)
    kw = dict(
        sigma_e=_optional(table, cols, "sigma_e"),
        sigma_n=_optional(table, cols, "sigma_n"),
        speed=_optional(table, cols, "speed"),
        name=name or p.stem,
        meta={"source": str(p), "format": "csv"},
    )
    if ("sigma_e" in cols) != ("sigma_n" in cols):
        raise InputError(f"{p}, line 1: give both sigma_e and sigma_n, or neither")
    if "lat" in cols or "lon" in cols:
        _require(table, cols, ("lat", "lon"), "a geographic track")
        lat, lon = table.data[:, cols["lat"]], table.data[:, cols["lon"]]
        bad = np.flatnonzero((np.abs(lat) > 90) | (np.abs(lon) > 360))
        if bad.size:
            k = int(bad[0])
            raise InputError(f"{p}, line {_line(table, k)}: lat {lat[k]}, lon {lon[k]} are not "
                             "WGS84 degrees")
        return Trajectory.from_geodetic(t, lat, lon, _optional(table, cols, "h"), frame=frame,
                                        **kw)
    if "x" in cols or "y" in cols or "z" in cols:
        _require(table, cols, ("x", "y", "z"), "an ECEF track")
        xyz = table.data[:, [cols["x"], cols["y"], cols["z"]]]
        r = np.linalg.norm(xyz, axis=1)
        bad = np.flatnonzero((r < 6.2e6) | (r > 6.6e6))
        if bad.size:
            k = int(bad[0])
            raise InputError(f"{p}, line {_line(table, k)}: x, y, z are {r[k]:.0f} m from the "
                             "Earth's centre: not WGS84 ECEF near the surface")
        kw["meta"]["format"] = "ecef-csv"
        return Trajectory.from_ecef(t, xyz, frame=frame, **kw)
    if "e" in cols or "n" in cols:
        _require(table, cols, ("e", "n"), "a projected track")
        if crs is None:
            raise InputError(
                f"{p}, line 1: columns e, n need a coordinate reference system: pass --crs with "
                "an EPSG code (e.g. 32633) or 'local' with an origin; it is never guessed"
            )
        own = LocalFrame.from_crs_name(crs, origin)
        tr = Trajectory(t=t, e=table.data[:, cols["e"]], n=table.data[:, cols["n"]],
                        u=_optional(table, cols, "u"), frame=own, **kw)
        return tr if frame is None else tr.to_frame(frame)
    raise InputError(
        f"{p}, line 1: no position columns; expected lat, lon[, h] or e, n[, u] or x, y, z; the "
        f"header has {', '.join(table.columns)}"
    )
