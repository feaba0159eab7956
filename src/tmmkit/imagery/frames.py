"""Frames of a sequence (thesis 4.4, step 1): a video cut at a sampling interval, or a folder of
images, each frame with a time stamp and, given a GNSS track, an interpolated position.

- Video (any container OpenCV's ``VideoCapture`` reads): frame k has the time k / fps [s] from
  the start of the video (the container's frame rate); with ``interval`` [s] a frame is taken
  whenever its time reaches the next multiple of the interval (so 1 s at 25 fps keeps every
  25th frame). Names are ``<video stem>_<k:06d>``.
- Folder: the images (.png, .jpg, .jpeg, .tif, .tiff, .bmp) in name order; times from a times
  file when given (one number [s] per line, as KITTI's ``times.txt``; as many lines as images),
  else k / fps (fps default 1, i.e. the image index). Names are the file names.

Frames are read one at a time (grayscale, uint8) as they are iterated, so a long video is never
held in memory. Every frame must have the size of the first; a frame that cannot be read or
has another size is an :class:`~tmmkit.errors.InputError` naming the file.

Positions: the track is interpolated linearly at ``time + time_offset_s`` (the track's time of
the video's start; 0 when the track's clock is the frames' own). Frames outside the track's span
get no position; :func:`uncovered_warning` names them and the track file.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tmmkit.errors import InputError
from tmmkit.io.trajectory import Trajectory

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp")
FOLDER_FPS = 1.0
"""Frame rate [1/s] of a folder without a times file: the time is the image index."""


@dataclass
class Frame:
    """One frame of the sequence."""

    index: int
    """Number of the frame in the input (video frame number, or image index in name order)."""
    name: str
    time: float
    """Time stamp [s] (module docstring)."""
    image: np.ndarray
    """Grayscale image (h, w) uint8 as read (not undistorted)."""
    source: str
    """The file the frame was read from."""


class FrameSource:
    """The frames of a video file or an image folder (module docstring); iterate for frames."""

    def __init__(self, path: str | Path, *, interval: float | None = None,
                 times: str | Path | None = None, fps: float | None = None) -> None:
        self.path = Path(path)
        if interval is not None and not (np.isfinite(interval) and interval > 0):
            raise InputError(f"interval must be a positive number of seconds, got {interval}")
        if fps is not None and not (np.isfinite(fps) and fps > 0):
            raise InputError(f"fps must be a positive number, got {fps}")
        self.interval = interval
        if not self.path.exists():
            raise InputError(f"{self.path}: no such file or folder")
        self.is_video = self.path.is_file()
        if self.is_video:
            if times is not None:
                raise InputError(f"{times}: a times file is for a folder of images; a video's "
                                 "frames have the video's own times")
            self._open_video()
        else:
            self.files = sorted(p for p in self.path.iterdir()
                                if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
            if not self.files:
                raise InputError(f"{self.path}: no images ({', '.join(IMAGE_SUFFIXES)}) in the "
                                 "folder")
            self.times = (read_times(times, len(self.files)) if times is not None
                          else np.arange(len(self.files)) / (fps or FOLDER_FPS))
        self.size: tuple[int, int] | None = None
        """(width, height) [px] of the frames, known after the first frame is read."""

    def _open_video(self) -> None:
        import cv2

        cap = cv2.VideoCapture(str(self.path))
        ok = cap.isOpened()
        fps = cap.get(cv2.CAP_PROP_FPS) if ok else 0.0
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if ok else 0
        cap.release()
        if not ok:
            raise InputError(f"{self.path}: not a readable video (OpenCV cannot open it) and "
                             "not a folder of images")
        if not (np.isfinite(fps) and fps > 0):
            raise InputError(f"{self.path}: the video has no frame rate; cannot time its frames")
        self.fps = float(fps)
        self.n_frames = max(n, 0)

    def expected_count(self) -> int | None:
        """Number of frames the iteration yields (a video's count is the container's)."""
        if self.is_video:
            if not self.n_frames:
                return None
            k = self.n_frames if self.interval is None else int(
                np.floor((self.n_frames - 1) / self.fps / self.interval)) + 1
            return max(k, 1)
        return int(np.sum(self._sampled(self.times)))

    def _sampled(self, t: np.ndarray) -> np.ndarray:
        if self.interval is None:
            return np.ones(len(t), dtype=bool)
        keep = np.zeros(len(t), dtype=bool)
        nxt = -np.inf
        for k, tk in enumerate(t.tolist()):
            if tk >= nxt - 1e-9:
                keep[k] = True
                nxt = (np.floor(tk / self.interval + 1e-9) + 1) * self.interval
        return keep

    def __iter__(self) -> Iterator[Frame]:
        return self._video() if self.is_video else self._folder()

    def _check_size(self, img: np.ndarray, where: str) -> None:
        h, w = img.shape[:2]
        if self.size is None:
            self.size = (w, h)
        elif (w, h) != self.size:
            raise InputError(f"{where}: {w} x {h} px, but the first frame is {self.size[0]} x "
                             f"{self.size[1]} px; all frames must have the same size")

    def _folder(self) -> Iterator[Frame]:
        import cv2

        keep = self._sampled(self.times)
        for k, (p, t) in enumerate(zip(self.files, self.times.tolist(), strict=True)):
            if not keep[k]:
                continue
            img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
            if img is None:
                raise InputError(f"{p}: cannot read the image")
            self._check_size(img, str(p))
            yield Frame(k, p.name, float(t), img, str(p))

    def _video(self) -> Iterator[Frame]:
        import cv2

        cap = cv2.VideoCapture(str(self.path))
        try:
            nxt, k, n = -np.inf, 0, 0
            while True:
                ok, img = cap.read()
                if not ok:
                    break
                t = k / self.fps
                if self.interval is None or t >= nxt - 1e-9:
                    if self.interval is not None:
                        nxt = (np.floor(t / self.interval + 1e-9) + 1) * self.interval
                    if img.ndim == 3:
                        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
                    self._check_size(img, f"{self.path}, frame {k}")
                    n += 1
                    yield Frame(k, f"{self.path.stem}_{k:06d}", t, img, str(self.path))
                k += 1
        finally:
            cap.release()
        if n == 0:
            raise InputError(f"{self.path}: no frame could be decoded from the video")


def read_times(path: str | Path, n_images: int) -> np.ndarray:
    """Times [s] of a times file (one number per line, increasing; module docstring)."""
    p = Path(path)
    try:
        lines = p.read_text(encoding="utf-8").split()
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{p}: cannot read the times file ({e})") from None
    try:
        t = np.array([float(v) for v in lines])
    except ValueError:
        raise InputError(f"{p}: the times file must hold one number [s] per line") from None
    if len(t) != n_images:
        raise InputError(f"{p}: {len(t)} times for {n_images} images; expected one per image")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise InputError(f"{p}: times must be finite and increase strictly")
    return t


def positions_at(track: Trajectory, times: np.ndarray, time_offset_s: float = 0.0) -> np.ndarray:
    """Positions (n, 3) [m] (e, n, u in the track's frame; u = 0 if the track has none) at the
    frame times [s] + ``time_offset_s``; NaN rows for frames outside the track's span."""
    t = np.asarray(times, dtype=float) + time_offset_s
    out = np.full((len(t), 3), np.nan)
    cov = track.covers(t)
    if cov.any():
        tr = track.interpolate(t[cov])
        out[cov, 0], out[cov, 1] = tr.e, tr.n
        out[cov, 2] = tr.u if tr.u is not None else 0.0
    return out


def uncovered_warning(track_file: str, names: list[str], covered: np.ndarray,
                      track: Trajectory, time_offset_s: float) -> str | None:
    """The warning for frames outside the track (None when all are covered): names the file,
    the track's span and the uncovered frames (the first and last of each run)."""
    miss = np.flatnonzero(~np.asarray(covered, dtype=bool))
    if miss.size == 0:
        return None
    runs = np.split(miss, np.flatnonzero(np.diff(miss) > 1) + 1)
    parts = [names[r[0]] if len(r) == 1 else f"{names[r[0]]}..{names[r[-1]]}" for r in runs]
    shown = ", ".join(parts[:4]) + (f" and {len(parts) - 4} more runs" if len(parts) > 4 else "")
    span = (f"[{track.t[0] - time_offset_s:.3f}, {track.t[-1] - time_offset_s:.3f}] s of frame "
            "time" if len(track) else "no epochs")
    return (f"{track_file}: the GNSS track ({span}) does not cover {miss.size} of "
            f"{len(names)} frames: {shown}; these frames have no position (their bases are "
            "scaled from the images)")
