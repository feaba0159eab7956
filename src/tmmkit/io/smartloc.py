"""Reader of the smartLoc dataset format (Reisdorf et al., TU Chemnitz; as used by libRSF).

One measurement per line, whitespace separated, the first token naming its type:

- ``pseudorange3 t rho var X Y Z satID system elev cn0``: time [s], pseudorange [m] (atmospheric
  and satellite clock errors removed), its variance [m^2], satellite ECEF position [m], satellite
  id, system (1 GPS, 2 SBAS, 4 GLONASS, 8 Galileo, 16 QZSS, 32 BeiDou), elevation [deg],
  C/N0 [dB-Hz];
- ``odom3 t vx vy vz wx wy wz var(6)``: body-frame velocity [m/s] and turn rate [rad/s] with their
  variances;
- ``point3 t X Y Z cov(9)``: ground-truth ECEF position [m].
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tmmkit.errors import InputError

COLUMNS = {"pseudorange3": 11, "odom3": 14, "point3": 14}
SYSTEMS = {1: "GPS", 2: "SBAS", 4: "GLONASS", 8: "Galileo", 16: "QZSS", 32: "BeiDou"}


@dataclass
class Pseudoranges:
    """All pseudoranges of a file, one row per measurement, sorted by time (stable)."""

    t: np.ndarray
    rho: np.ndarray
    var: np.ndarray
    sat_pos: np.ndarray
    """Satellite ECEF position (k, 3) [m]."""
    sat_id: np.ndarray
    system: np.ndarray
    elevation: np.ndarray
    """[deg]"""
    cn0: np.ndarray
    """[dB-Hz]"""

    def __len__(self) -> int:
        return self.t.size


@dataclass
class Odometry:
    t: np.ndarray
    velocity: np.ndarray
    """Body-frame velocity (k, 3) [m/s]; x forward."""
    turn_rate: np.ndarray
    """Body-frame turn rate (k, 3) [rad/s]; z is the yaw rate."""
    var: np.ndarray
    """Variances (k, 6): velocity x, y, z [m^2/s^2], turn rate x, y, z [rad^2/s^2]."""


@dataclass
class SmartLocData:
    path: Path
    pseudoranges: Pseudoranges | None
    odometry: Odometry | None
    truth_t: np.ndarray | None
    truth_ecef: np.ndarray | None


def is_smartloc(path: str | os.PathLike[str]) -> bool:
    """True if the first non-empty line of the file starts with a smartLoc type tag."""
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if line.strip():
                    return line.split()[0] in COLUMNS
    except OSError:
        return False
    return False


def read_smartloc(path: str | os.PathLike[str]) -> SmartLocData:
    """Read a smartLoc Input or GT file; errors name the file and the 1-based line."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such file")
    rows: dict[str, list[list[float]]] = {k: [] for k in COLUMNS}
    with open(p, encoding="utf-8", errors="replace") as fh:
        for lineno, line in enumerate(fh, 1):
            parts = line.split()
            if not parts:
                continue
            tag = parts[0]
            if tag not in COLUMNS:
                raise InputError(
                    f"{p}, line {lineno}: unknown record {tag!r}; expected one of {', '.join(COLUMNS)}"
                )
            if len(parts) < COLUMNS[tag]:
                raise InputError(
                    f"{p}, line {lineno}: {tag} needs {COLUMNS[tag] - 1} values, found {len(parts) - 1}"
                )
            try:
                vals = [float(v) for v in parts[1 : COLUMNS[tag]]]
            except ValueError as e:
                raise InputError(f"{p}, line {lineno}: {e}") from None
            if not all(np.isfinite(vals)):
                raise InputError(f"{p}, line {lineno}: non-finite value")
            if tag == "pseudorange3" and not vals[2] > 0:
                raise InputError(
                    f"{p}, line {lineno}: the pseudorange variance must be positive, got {vals[2]}"
                )
            if tag == "pseudorange3":
                for k, what in ((6, "satellite id"), (7, "system")):
                    if not (vals[k].is_integer() and 0 <= vals[k] < 2**31):
                        raise InputError(
                            f"{p}, line {lineno}: the {what} must be a whole "
                            f"number >= 0, got {parts[k + 1]!r}"
                        )
            rows[tag].append(vals)
    if not any(rows.values()):
        raise InputError(f"{p}: no smartLoc records")
    pr = od = None
    tt = te = None
    if rows["pseudorange3"]:
        a = np.array(rows["pseudorange3"])
        a = a[np.argsort(a[:, 0], kind="stable")]
        pr = Pseudoranges(
            t=a[:, 0],
            rho=a[:, 1],
            var=a[:, 2],
            sat_pos=a[:, 3:6],
            sat_id=a[:, 6].astype(int),
            system=a[:, 7].astype(int),
            elevation=a[:, 8],
            cn0=a[:, 9],
        )
    if rows["odom3"]:
        a = np.array(rows["odom3"])
        _check_increasing(p, "odom3", a[:, 0])
        od = Odometry(t=a[:, 0], velocity=a[:, 1:4], turn_rate=a[:, 4:7], var=a[:, 7:13])
    if rows["point3"]:
        a = np.array(rows["point3"])
        _check_increasing(p, "point3", a[:, 0])
        tt, te = a[:, 0], a[:, 1:4]
    return SmartLocData(p, pr, od, tt, te)


def _check_increasing(path: Path, tag: str, t: np.ndarray) -> None:
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise InputError(
            f"{path}: {tag} time stamps must increase; record {k + 1} of that type has t = {t[k]} "
            f"after t = {t[k - 1]}"
        )
