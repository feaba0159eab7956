"""``tmmkit imagery``: from a video or an image folder to tie points, chained relative
orientations and the triplet check; the camera file of a KITTI sequence."""

from __future__ import annotations

import math
import warnings

import click

from tmmkit.cli.params import Finite, Numbers
from tmmkit.errors import InputError
from tmmkit.imagery.selection import OVERLAP, STOP_M, STOP_PX
from tmmkit.imagery.sequence import CLEAN, DETECTOR, MATCHER
from tmmkit.imagery.undistort import MARGIN_PX
from tmmkit.photo.cleaning import METHODS
from tmmkit.photo.matching import DETECTORS, MATCHERS, MAX_FEATURES, RATIO

SEQUENCE_EXAMPLE = ("tmmkit imagery sequence examples/imagery/facade.avi --camera "
                    "examples/imagery/camera.toml --overlap 0.8 --max-features 1000 --out seq")


@click.group(epilog=f"Example: {SEQUENCE_EXAMPLE} --match-images")
def imagery() -> None:
    """Image pipeline: from video or images to tie points, chained orientations, loop closures."""


class Overlap(click.ParamType):
    """A fraction in (0, 1]."""

    name = "fraction"

    def convert(self, value, param, ctx):
        try:
            v = float(value)
        except (TypeError, ValueError):
            v = math.nan
        if not 0 < v <= 1:
            self.fail(f"expected a fraction in (0, 1] (e.g. 0.8), got {value!r}", param, ctx)
        return v


@imagery.command(epilog=f"Example: {SEQUENCE_EXAMPLE} --match-images")
@click.argument("input_path", metavar="INPUT", type=click.Path(exists=True))
@click.option("--camera", "camera_file", required=True,
              type=click.Path(exists=True, dir_okay=False),
              help="Camera file (TOML, see `tmmkit photo camera --example`, or an OpenCV "
              "calibration); its size must be the frames'.")
@click.option("--gnss", "gnss_file", type=click.Path(exists=True, dir_okay=False),
              default=None, help="GNSS track (CSV, GPX or NMEA): a position per frame and the "
              "base lengths [m].")
@click.option("--gnss-offset", type=Finite(), default=0.0, show_default=True,
              help="Track time [s] at frame time 0 (frame time + offset = track time).")
@click.option("--crs", default=None, help="CRS of a CSV track with e, n columns (EPSG code).")
@click.option("--overlap", type=Overlap(), default=OVERLAP, show_default=True,
              help="Target overlap of consecutive kept frames (1: every moving frame).")
@click.option("--interval", type=Finite(positive=True), default=None,
              help="Sampling interval [s] (default: every frame).")
@click.option("--times", "times_file", type=click.Path(exists=True, dir_okay=False),
              default=None, help="Folder input: a times file, one time [s] per image "
              "(KITTI's times.txt).")
@click.option("--fps", type=Finite(positive=True), default=None,
              help="Folder input without a times file: frames per second (default 1).")
@click.option("--detector", type=click.Choice(DETECTORS), default=DETECTOR, show_default=True)
@click.option("--matcher", type=click.Choice(MATCHERS), default=MATCHER, show_default=True,
              help="Descriptor matching: FLANN (approximate, fast) or brute force.")
@click.option("--ratio", type=Finite(positive=True), default=RATIO, show_default=True,
              help="Lowe's ratio test.")
@click.option("--max-features", type=click.IntRange(min=20), default=MAX_FEATURES,
              show_default=True, help="Features per frame.")
@click.option("--max-dv", type=Finite(positive=True), default=None,
              help="Drop matches whose vertical difference exceeds this [px] (Fig 76; sideways "
              "surveys only).")
@click.option("--clean", type=click.Choice([m for m in METHODS if m != "none"]), default=CLEAN,
              show_default=True, help="Tie point cleaning of every pair.")
@click.option("--margin", type=click.IntRange(min=0), default=MARGIN_PX, show_default=True,
              help="Border margin excluded from keypoint detection [px].")
@click.option("--mask", "mask_file", type=click.Path(exists=True, dir_okay=False),
              default=None, help="Mask image (frame size, 0 = excluded) of the undistorted frames.")
@click.option("--stop-px", type=Finite(), default=STOP_PX, show_default=True,
              help="Median keypoint displacement [px] below which a frame is a stop's repetition.")
@click.option("--stop-m", type=Finite(), default=STOP_M, show_default=True,
              help="GNSS distance [m] below which a frame is a stop's repetition.")
@click.option("--no-triplets", is_flag=True, help="Skip the triplet loop-closure check.")
@click.option("--match-images", is_flag=True, help="Write DIR/matches/PAIR.jpg (inliers green, "
              "outliers red).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True)
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="imagery-out",
              show_default=True, help="Output folder.")
def sequence(input_path, camera_file, gnss_file, gnss_offset, crs, overlap, interval,
             times_file, fps, detector, matcher, ratio, max_features, max_dv, clean, margin,
             mask_file, stop_px, stop_m, no_triplets, match_images, seed, out_dir) -> None:
    """Tie points and chained relative orientations of the frames of INPUT (a video file or a
    folder of images).

    Writes DIR/tiepoints/PAIR.txt (Tab 20 format), DIR/relative_orientations.csv (frame1,
    frame2, omega, phi, kappa [deg], bx, by, bz, base_parametrisation, n_tiepoints, n_inliers,
    sigma0_px, overlap, ...; R2 maps image-2 vectors into the image-1 frame, x right, y up, z
    towards the viewer), DIR/trajectory.csv (chained camera positions and attitudes),
    DIR/triplets.csv (loop closure of R12 R23 R13' [deg]), DIR/frames.csv, DIR/summary.json.
    """
    from rich.progress import Progress

    from tmmkit.cli.photo import load_camera
    from tmmkit.imagery.output import write_outputs
    from tmmkit.imagery.sequence import run_sequence
    from tmmkit.report import console as make_console

    cam = load_camera(camera_file)
    if not ratio <= 1:
        raise InputError(f"--ratio must be in (0, 1], got {ratio}")
    track = None
    if gnss_file:
        from tmmkit.io.formats import read_track

        track = read_track(gnss_file, crs=crs)
    console = make_console()
    with Progress(console=console, transient=True) as progress:
        tasks: dict[str, int] = {}

        def report(stage: str, done: int, total: int | None) -> None:
            if stage not in tasks:
                tasks[stage] = progress.add_task(stage, total=total)
            progress.update(tasks[stage], completed=done, total=total)

        res = run_sequence(
            input_path, cam, camera_file=camera_file, track=track, track_file=str(gnss_file),
            time_offset_s=gnss_offset, overlap=overlap, interval=interval, times=times_file,
            fps=fps, detector=detector, matcher=matcher, ratio=ratio, max_features=max_features,
            max_dv_px=max_dv, clean=clean, margin_px=margin, mask_image=mask_file,
            stop_px=stop_px, stop_m=stop_m, triplets=not no_triplets, keep_images=match_images,
            seed=seed, progress=report)
    for w in res.warnings:
        warnings.warn(w, stacklevel=1)
    out = write_outputs(res, out_dir, match_images=match_images)
    n_ok = sum(p.ok for p in res.pairs)
    ov = [p.link.overlap for p in res.pairs]
    click.echo(f"{len(res.frames)} frames read, {len(res.kept)} kept, {n_ok} of "
               f"{len(res.pairs)} pairs oriented; overlap {min(ov):.2f}-{max(ov):.2f} "
               f"(target {overlap:.2f})")
    lc = [t.loop_closure_deg for t in res.triplets if math.isfinite(t.loop_closure_deg)]
    if lc:
        lc.sort()
        click.echo(f"triplet loop closures: median {lc[len(lc) // 2]:.4f} deg, max "
                   f"{lc[-1]:.4f} deg over {len(lc)} triplets")
    t = res.timing
    click.echo(f"time: reading {t['reading']:.1f} s, matching {t['matching']:.1f} s, "
               f"estimation {t['estimation']:.1f} s; results in {out}")
    for p in res.pairs:
        if not p.ok:
            click.echo(f"  {p.frame1} -> {p.frame2}: {p.note}", err=True)


@imagery.command("camera-from-kitti", epilog="Example: tmmkit imagery camera-from-kitti "
                 "examples/imagery/calib.txt --size 480,320 --out camera.toml")
@click.argument("calib", type=click.Path(exists=True, dir_okay=False))
@click.option("--camera-index", type=click.IntRange(0, 3), default=0, show_default=True,
              help="Which camera of calib.txt (P0 .. P3).")
@click.option("--size", type=Numbers(2, "W,H"), default=None,
              help="Image size [px] (default: the first image of image_0/, image_l/ or image_2/ "
              "beside calib.txt).")
@click.option("--out", "out_file", type=click.Path(dir_okay=False), default="camera.toml",
              show_default=True, help="Camera file to write (TOML).")
def camera_from_kitti(calib, camera_index, size, out_file) -> None:
    """Write the camera file of a KITTI odometry sequence from its CALIB (calib.txt)."""
    from tmmkit.imagery.kitti import kitti_camera
    from tmmkit.io.atomic import atomic_open
    from tmmkit.photo.camera import camera_toml

    if size is not None and not all(v > 0 and float(v).is_integer() for v in size):
        raise InputError(f"--size: expected two whole numbers of pixels W,H, got {size}")
    cam = kitti_camera(calib, None if size is None else (int(size[0]), int(size[1])),
                       camera_index)
    with atomic_open(out_file, "w", encoding="utf-8") as fh:
        fh.write(camera_toml(cam, f"camera P{camera_index} of {calib} (rectified: no "
                                  "distortion)"))
    click.echo(f"{out_file}: {cam.width} x {cam.height} px, c = {cam.focal_px} px, principal "
               f"point ({cam.cx}, {cam.cy}) px")
