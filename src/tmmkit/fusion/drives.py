"""Many drives at once: find the drives of a survey, fuse each one, summarise them.

A drive is one of:

- a fusion TOML file (:func:`tmmkit.fusion.config.load_config`; paths relative to the file);
- a folder holding ``fuse.toml`` (:data:`DRIVE_CONFIG`), or its input files named by their role
  (:data:`ROLE_NAMES`: ``gnss.csv``, ``odometer.csv``, ``reference.csv``, any extension the
  readers know);

and the command line takes, besides drives, a folder of drives (each sub-folder that is a drive,
in name order) or a list file (``.txt``/``.lst``: one path per line, relative to the list,
``#`` comments). A drive whose inputs cannot be read or fused does not stop the others: its row
of the summary carries the error (:func:`fuse_drive` never raises a :class:`TmmkitError`).
Each drive gets its own output folder DIR/NAME (:func:`tmmkit.fusion.outputs.write_outputs`);
DIR gets ``summary.csv``, ``summary.md`` and ``index.html`` (:mod:`tmmkit.report.survey`).
The drives are independent tasks for :func:`tmmkit.parallel.run_tasks` (local processes or a
Dask cluster): a task carries its paths and settings, never state of the calling process.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from tmmkit.errors import InputError, TmmkitError

DRIVE_CONFIG = "fuse.toml"
"""The configuration file that makes a folder a drive."""
ROLE_NAMES = {"gnss": ("gnss",), "odometer": ("odometer", "odom"),
              "reference": ("reference", "gt", "truth")}
"""File stems (case-insensitive) that name a drive folder's inputs, by configuration key."""
LIST_SUFFIXES = (".txt", ".lst")
"""Suffixes of a list file of drives."""
SOLUTIONS = ("gnss", "gnss_robust", "filtered", "smoothed", "batch", "tight")
"""Solutions whose 2D RMSE the summary reports (where the drive has a reference)."""


@dataclass(frozen=True)
class DriveTask:
    """One drive to fuse: its ``name`` (unique in the survey: the output sub-folder), its
    ``source`` (a TOML file or a drive folder), the configuration ``overrides`` of the command
    line (not None values) and the survey's output folder ``out`` (None: no files)."""

    name: str
    source: Path
    overrides: dict = field(default_factory=dict)
    out: Path | None = None


def _role_files(folder: Path) -> dict[str, Path]:
    found: dict[str, Path] = {}
    for p in sorted(folder.iterdir()):
        if not p.is_file():
            continue
        for role, stems in ROLE_NAMES.items():
            if p.stem.lower() in stems and role not in found:
                found[role] = p
    return found


def is_drive(folder: Path) -> bool:
    """Whether ``folder`` is a drive (it has ``fuse.toml`` or a GNSS file named by its role)."""
    return (folder / DRIVE_CONFIG).is_file() or "gnss" in _role_files(folder)


def _expand(p: Path, where: str, from_list: bool) -> list[Path]:
    if p.is_file() and p.suffix.lower() in LIST_SUFFIXES and not from_list:
        out: list[Path] = []
        for k, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1):
            entry = line.split("#", 1)[0].strip()
            if entry:
                q = Path(entry) if Path(entry).is_absolute() else p.parent / entry
                out += _expand(q, f"{p}, line {k}", True)
        if not out:
            raise InputError(f"{p}: a list of drives with no entry")
        return out
    if p.is_file():
        if p.suffix.lower() != ".toml":
            raise InputError(f"{where}: {p} is neither a drive folder, a fusion TOML file nor a "
                             f"list of drives ({', '.join(LIST_SUFFIXES)})")
        return [p]
    if p.is_dir():
        if is_drive(p):
            return [p]
        subs = [q for q in sorted(p.iterdir()) if q.is_dir()]
        if not subs:
            raise InputError(f"{where}: {p} holds no drive (no {DRIVE_CONFIG}, no file named "
                             "gnss.*, no sub-folders)")
        # every sub-folder is a drive: one without inputs is listed as failed, not skipped
        return subs
    raise InputError(f"{where}: {p}: no such file or folder")


def find_drives(paths: list[Path], out: Path | None = None, **overrides) -> list[DriveTask]:
    """The drives named by ``paths`` (module docstring), as tasks with ``overrides`` (the
    command line's configuration values, None ones dropped) and outputs in ``out``; names are
    the folder or file stems, made unique with a counter."""
    sources: list[Path] = []
    for p in paths:
        sources += _expand(Path(p), "drives", False)
    if not sources:
        raise InputError("drives: none given")
    names: dict[str, int] = {}
    tasks = []
    kept = {k: v for k, v in overrides.items() if v is not None}
    for s in sources:
        base = s.stem if s.is_file() else s.name
        names[base] = names.get(base, 0) + 1
        name = base if names[base] == 1 else f"{base}-{names[base]}"
        tasks.append(DriveTask(name, s.resolve(), kept, None if out is None else Path(out)))
    return tasks


def drive_config(task: DriveTask):
    """The :class:`tmmkit.fusion.config.FusionConfig` of a drive (its TOML, or its files by
    role), with the task's overrides."""
    from tmmkit.fusion.config import load_config, make_config

    s = task.source
    if s.is_file():
        return load_config(s, **task.overrides)
    if (s / DRIVE_CONFIG).is_file():
        return load_config(s / DRIVE_CONFIG, **task.overrides)
    files = _role_files(s)
    if "gnss" not in files:
        raise InputError(f"{s}: not a drive: no {DRIVE_CONFIG} and no file named gnss.*")
    return make_config(str(s), **{**{k: str(v) for k, v in files.items()}, **task.overrides})


def fuse_drive(task: DriveTask) -> dict:
    """Fuse one drive and write its outputs (when the task has ``out``); returns its summary
    row: ``drive``, ``status`` ('ok' or 'failed'), ``error`` (one line), ``exit_code`` (0, 2
    bad input, 3 numerical trouble), ``seconds``, ``n_fixes``, ``duration_s``,
    ``recommended``, the odometer scale of the recommended solution's estimator where known,
    and ``rmse_2d_SOLUTION`` [m] per solution when the drive has a reference."""
    from tmmkit.errors import NumericalError
    from tmmkit.fusion.outputs import write_outputs
    from tmmkit.fusion.pipeline import run_fusion

    t0 = time.perf_counter()
    row: dict = {"drive": task.name, "source": str(task.source), "status": "ok", "error": "",
                 "exit_code": 0}
    try:
        cfg = drive_config(task)
        run = run_fusion(cfg, keep_result=False)  # the outputs and the row do not read it
        if task.out is not None:
            write_outputs(run, task.out / task.name)
    except TmmkitError as e:
        row.update(status="failed", error=str(e).splitlines()[0] if str(e) else type(e).__name__,
                   exit_code=3 if isinstance(e, NumericalError) else 2)
        row["seconds"] = time.perf_counter() - t0
        return row
    except Exception as e:  # a bug must not stop the survey's other drives: listed, exit 1
        row.update(status="failed", exit_code=1,
                   error=f"unexpected {type(e).__name__}: {e} (please report it)")
        row["seconds"] = time.perf_counter() - t0
        return row
    fixes = run.inputs.fixes
    rec = run.info.get("recommended") or {}
    row.update(
        seconds=time.perf_counter() - t0,
        n_fixes=int(fixes.t.size),
        duration_s=float(fixes.t[-1] - fixes.t[0]),
        recommended=rec.get("solution") or "",
        odometer_scale=_scale(run.info, rec.get("solution")),
    )
    if run.evaluation is not None:
        for k in SOLUTIONS:
            if k in run.evaluation.metrics:
                row[f"rmse_2d_{k}"] = float(run.evaluation.metrics[k]["delta2d_rmse"])
    if task.out is not None:
        row["report"] = f"{task.name}/report.html"
    return row


def _scale(info: dict, solution: str | None) -> float | None:
    """The odometer scale estimated by the recommended solution's estimator (the batch or
    tight adjustment, else the filter's scale state)."""
    for key in ((solution,) if solution in ("batch", "tight") else ()) + ("self_calibration",):
        d = info.get(key) or {}
        if d.get("odometer_scale") is not None:
            return float(d["odometer_scale"])
    return None
