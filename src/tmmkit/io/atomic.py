"""Atomic output: a file is written to a temporary name beside it, then renamed into place, so a
reader never sees a half-written file and a failure leaves the old file (or none)."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

from tmmkit.errors import InputError


def make_folder(folder: str | os.PathLike[str], what: str) -> Path:
    """Create ``folder`` (and its parents); :class:`InputError` starting with ``what`` when a
    file stands in the way or the folder cannot be made."""
    p = Path(folder)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        blocker = next((q for q in (p, *p.parents) if q.exists() and not q.is_dir()), p)
        raise InputError(f"{what}: {blocker} is a file, not a folder") from None
    except OSError as e:
        raise InputError(f"{what}: cannot create the folder {p} ({e.strerror})") from None
    return p


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; on success rename it to ``path``."""
    target = Path(path)
    make_folder(target.parent, f"{target}: cannot write the file")
    if target.is_dir():
        raise InputError(f"{target}: is a folder; expected a file name to write")
    fd, tmp = tempfile.mkstemp(
        prefix=f".{target.name}.", suffix=f".tmp{target.suffix}", dir=target.parent
    )
    os.close(fd)
    tmp_path = Path(tmp)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual mode
    try:
        yield tmp_path
        os.replace(tmp_path, target)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


@contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w", **kwargs: Any) -> Iterator[IO[Any]]:
    """Open a temporary file for writing; it replaces ``path`` only if the block succeeds."""
    with atomic_path(path) as tmp, open(tmp, mode, **kwargs) as fh:
        yield fh


def write_json(path: str | os.PathLike[str], obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically (NaN and inf become null)."""

    def clean(v: Any) -> Any:
        if isinstance(v, float) and (v != v or v in (float("inf"), float("-inf"))):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [clean(x) for x in v]
        return v

    with atomic_open(path, "w", encoding="utf-8") as fh:
        json.dump(clean(obj), fh, indent=2)
        fh.write("\n")
