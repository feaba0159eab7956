"""The files of ``tmmkit imagery sequence`` (all written into a staging folder inside DIR and
moved into place only when every one is complete: a failure leaves nothing half-written):

- ``tiepoints/<frame1>_<frame2>.txt``: the tie points of each kept pair in the Tab 20 format
  (frame names without their image suffix, blanks as underscores)
  (:mod:`tmmkit.photo.tiepoints`), pixels of the undistorted frames, sigmas from the keypoint
  sizes; ``camera_undistorted.toml`` is their camera, so that
  ``tmmkit photo relor DIR/tiepoints/P.txt --camera DIR/camera_undistorted.toml`` re-orients a
  pair;
- ``relative_orientations.csv``: one row per pair (frame1, frame2, omega, phi, kappa [deg],
  bx, by, bz (the fixed component +-1), their sigmas, base_parametrisation, n_tiepoints,
  n_inliers, sigma0_px, rms_inliers_px, overlap, overlap_method, displacement_px,
  gnss_distance_m, base_length, scale_source, note); angles in the convention of
  :mod:`tmmkit.photo.relor` (R2 maps image-2 vectors into the image-1 frame, x right, y up, z
  towards the viewer);
- ``trajectory.csv``: the chained poses (frame, time, segment, x, y, z in the model frame = the
  image frame of the first kept camera, [m] with a GNSS track, else model units; omega, phi,
  kappa [deg] of M, which maps the camera's image vectors into the model frame; base_length,
  scale_source, gnss_e, gnss_n, gnss_u);
- ``triplets.csv``: frame1, frame2, frame3, loop_closure_deg, n_tiepoints_13, n_inliers_13;
- ``frames.csv``: every frame read (frame, time, status, gnss_e, gnss_n, gnss_u);
- ``summary.json``: settings, counts, achieved overlaps, loop closures, timing;
- ``matches/<frame1>_<frame2>.jpg`` (optional): both frames with the inlier (green) and outlier
  (red) matches.
"""

from __future__ import annotations

import csv
import math
import os
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np

from tmmkit.frames.rotations import opk_from_matrix
from tmmkit.imagery.frames import IMAGE_SUFFIXES
from tmmkit.imagery.sequence import PairResult, SequenceResult
from tmmkit.io.atomic import make_folder, write_json
from tmmkit.photo.camera import camera_toml
from tmmkit.photo.tiepoints import TiePoints, write_tiepoints

RO_COLUMNS = ("frame1", "frame2", "time1", "time2", "omega", "phi", "kappa", "bx", "by", "bz",
              "sigma_omega", "sigma_phi", "sigma_kappa", "base_parametrisation", "n_tiepoints",
              "n_inliers", "sigma0_px", "rms_inliers_px", "overlap", "overlap_method",
              "displacement_px", "gnss_distance_m", "base_length", "scale_source", "note")


def frame_token(name: str) -> str:
    """A frame name as one token of a file name or a Tab 20 line: an image suffix dropped
    (000000.png -> 000000; a video's frame my.video_000012 stays), blanks as underscores."""
    p = Path(name)
    stem = p.stem if p.suffix.lower() in IMAGE_SUFFIXES else name
    return _blank_free(stem)


def _blank_free(name: str) -> str:
    return re.sub(r"\s", "_", name)


def pair_stem(p: PairResult) -> str:
    """File stem of a pair: the two frame tokens (:func:`frame_token`)."""
    return f"{frame_token(p.frame1)}_{frame_token(p.frame2)}"


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float | np.floating):
        return "" if not math.isfinite(v) else f"{float(v):.9g}"
    return str(v)


def _write_csv(path: Path, columns, rows) -> None:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for r in rows:
            w.writerow([_fmt(r.get(c)) for c in columns])


def orientation_row(p: PairResult) -> dict:
    """The relative_orientations.csv row of a pair (module docstring)."""
    row = {"frame1": p.frame1, "frame2": p.frame2, "n_tiepoints": len(p.matches), "note": p.note}
    if p.link is not None:
        row.update(overlap=p.link.overlap, overlap_method=p.link.method,
                   displacement_px=p.link.displacement_px, gnss_distance_m=p.link.distance_m)
    if p.cleaning is not None:
        ro = p.cleaning.orientation
        row.update({k: ro.values[k] for k in ("omega", "phi", "kappa", "bx", "by", "bz")})
        row.update({f"sigma_{k}": ro.sigma[k] for k in ("omega", "phi", "kappa")})
        row.update(base_parametrisation=ro.base_parametrisation,
                   n_inliers=int(p.cleaning.inliers.sum()), sigma0_px=ro.sigma0_px,
                   rms_inliers_px=p.cleaning.rms_inliers_px)
    return row


def summary(res: SequenceResult) -> dict:
    """The summary.json content."""
    ov = [p.link.overlap for p in res.pairs if p.link is not None]
    lc = [t.loop_closure_deg for t in res.triplets if math.isfinite(t.loop_closure_deg)]
    counts: dict[str, int] = {}
    for s in res.status.values():
        counts[s] = counts.get(s, 0) + 1

    def stats(v):
        return ({"median": float(np.median(v)), "min": float(np.min(v)),
                 "max": float(np.max(v))} if v else None)

    return {
        "settings": res.settings,
        "frames_read": len(res.frames),
        "frames_kept": len(res.kept),
        "frame_status": counts,
        "pairs": len(res.pairs),
        "pairs_oriented": sum(p.ok for p in res.pairs),
        "overlap": stats(ov),
        "loop_closure_deg": stats(lc),
        "timing_s": res.timing,
        "warnings": res.warnings,
        "units": {"angles": "deg", "overlap": "fraction of frame 1",
                  "positions": "m with a GNSS track, else model units (first base = 1)"},
    }


def write_outputs(res: SequenceResult, out_dir: str | Path, *, match_images: bool = False) -> Path:
    """Write every file of the module docstring into ``out_dir`` (created if needed)."""
    out = make_folder(out_dir, f"{out_dir}: cannot write the outputs")
    stage = Path(tempfile.mkdtemp(prefix=".staging-", dir=out))
    try:
        (stage / "tiepoints").mkdir()
        for p in res.pairs:
            n = len(p.matches)
            if n == 0:
                continue
            tp = TiePoints([_blank_free(p.frame1)] * n, [_blank_free(p.frame2)] * n,
                           p.matches.uv1, p.matches.uv2, p.sigmas, np.arange(n), np.arange(n) + 1)
            write_tiepoints(stage / "tiepoints" / f"{pair_stem(p)}.txt", tp, header=(
                f"tie points {p.frame1} -> {p.frame2}: pixels of the undistorted frames "
                "(camera_undistorted.toml), sigmas from the keypoint sizes [px]"))
        (stage / "camera_undistorted.toml").write_text(camera_toml(
            res.ideal, "the undistorted frames of tmmkit imagery sequence (no distortion)"))
        times = {n: t for n, t, _ in res.frames}
        gnss = {n: p for n, _, p in res.frames}
        rows = []
        for p, pose in zip(res.pairs, res.poses[1:], strict=True):
            r = orientation_row(p)
            r.update(time1=times[p.frame1], time2=times[p.frame2], base_length=pose.scale,
                     scale_source=pose.scale_source)
            rows.append(r)
        _write_csv(stage / "relative_orientations.csv", RO_COLUMNS, rows)
        tcols = ("frame", "time", "segment", "x", "y", "z", "omega", "phi", "kappa",
                 "base_length", "scale_source", "gnss_e", "gnss_n", "gnss_u")
        trows = []
        for q in res.poses:
            om, ph, ka = np.degrees(opk_from_matrix(q.M))
            g = gnss[q.frame]
            trows.append({"frame": q.frame, "time": q.time, "segment": q.segment, "x": q.C[0],
                          "y": q.C[1], "z": q.C[2], "omega": om, "phi": ph, "kappa": ka,
                          "base_length": q.scale, "scale_source": q.scale_source,
                          "gnss_e": g[0], "gnss_n": g[1], "gnss_u": g[2]})
        _write_csv(stage / "trajectory.csv", tcols, trows)
        _write_csv(stage / "triplets.csv", ("frame1", "frame2", "frame3", "loop_closure_deg",
                                            "n_tiepoints_13", "n_inliers_13"),
                   [{"frame1": t.frames[0], "frame2": t.frames[1], "frame3": t.frames[2],
                     "loop_closure_deg": t.loop_closure_deg,
                     "n_tiepoints_13": len(t.pair13.matches),
                     "n_inliers_13": (int(t.pair13.cleaning.inliers.sum())
                                      if t.pair13.ok else None)} for t in res.triplets])
        _write_csv(stage / "frames.csv", ("frame", "time", "status", "gnss_e", "gnss_n",
                                          "gnss_u"),
                   [{"frame": n, "time": t, "status": res.status.get(n, ""), "gnss_e": g[0],
                     "gnss_n": g[1], "gnss_u": g[2]} for n, t, g in res.frames])
        write_json(stage / "summary.json", summary(res))
        if match_images:
            (stage / "matches").mkdir()
            for k, p in enumerate(res.pairs):
                draw_matches(stage / "matches" / f"{pair_stem(p)}.jpg", res.kept[k].image,
                             res.kept[k + 1].image, p)
        _move_into(stage, out)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return out


def _move_into(stage: Path, out: Path) -> None:
    """Move the staged files into ``out`` (each file by one rename)."""
    for src in sorted(stage.rglob("*")):
        if src.is_file():
            dst = out / src.relative_to(stage)
            dst.parent.mkdir(parents=True, exist_ok=True)
            os.replace(src, dst)


def draw_matches(path: Path, img1: np.ndarray | None, img2: np.ndarray | None,
                 p: PairResult) -> None:
    """Both frames side by side with the inlier (green) and outlier (red) matches."""
    import cv2

    if img1 is None or img2 is None:
        return
    w = img1.shape[1]
    canvas = cv2.cvtColor(np.hstack([img1, img2]), cv2.COLOR_GRAY2BGR)
    inl = p.cleaning.inliers if p.cleaning is not None else np.zeros(len(p.matches), bool)
    for a, b, ok in zip(p.matches.uv1, p.matches.uv2, inl, strict=True):
        colour = (0, 200, 0) if ok else (0, 0, 255)
        pa = (round(float(a[0])), round(float(a[1])))
        pb = (round(float(b[0]) + w), round(float(b[1])))
        cv2.line(canvas, pa, pb, colour, 1, cv2.LINE_AA)
    if not cv2.imwrite(str(path), canvas):
        raise OSError(f"cannot write {path}")
