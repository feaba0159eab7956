"""``tmmkit photo``: relative orientation of two frames from a tie point file, camera files."""

from __future__ import annotations

import math

import click
import numpy as np

from tmmkit.cli.params import Finite, output_option
from tmmkit.errors import InputError, NumericalError
from tmmkit.io.atomic import write_json
from tmmkit.photo.camera import EXAMPLE_TOML, read_camera_toml, read_opencv_calibration
from tmmkit.photo.cleaning import METHODS, clean_tiepoints
from tmmkit.photo.tiepoints import filter_sigma, read_tiepoints, subsample


@click.group(epilog="Example: tmmkit photo relor examples/photo/tiepoints.txt --camera examples/photo/camera.toml --clean lms+fs")
def photo() -> None:
    """Photogrammetry: relative orientation by coplanarity and Gauss-Helmert, tie point cleaning."""


def load_camera(path: str):
    """A camera file: an OpenCV calibration (.yaml, .yml, .xml, .json) or tmmkit TOML."""
    if path.lower().endswith((".yaml", ".yml", ".xml", ".json")):
        return read_opencv_calibration(path)
    return read_camera_toml(path)


def _nan_to_none(v):
    return None if isinstance(v, float) and not math.isfinite(v) else v


@photo.command(
    epilog="Example: tmmkit photo relor examples/photo/tiepoints.txt --camera examples/photo/camera.toml "
    "--clean lms+fs --json out.json --plot pair.png"
)
@click.argument("tiepoints", type=click.Path(exists=True, dir_okay=False))
@click.option(
    "--camera",
    "camera_file",
    required=True,
    type=click.Path(exists=True, dir_okay=False),
    help="Camera file: TOML (see `tmmkit photo camera --example`) or an OpenCV "
    "calibration (.yaml/.xml/.json with camera_matrix, distortion_coefficients).",
)
@click.option(
    "--model",
    type=click.Choice(["asymmetric", "symmetric"]),
    default="asymmetric",
    show_default=True,
    help="Parametrisation of the relative orientation (thesis 4.2.2.1).",
)
@click.option(
    "--clean",
    type=click.Choice(METHODS),
    default="none",
    show_default=True,
    help="Tie point cleaning (thesis 2.3): LMS/LTS on 5-point subsets of the 3 x 3 zones, "
    "then RANSAC or the Forward Search over all points.",
)
@click.option(
    "--fixed",
    "fixed_axis",
    type=click.Choice(["auto", "bx", "by", "bz"]),
    default="auto",
    show_default=True,
    help="Base component held fixed (auto: the dominant one).",
)
@click.option(
    "--base",
    "base_length",
    type=Finite(nonzero=True),
    default=1.0,
    show_default=True,
    help="Value of the fixed base component (model scale).",
)
@click.option(
    "--max-sigma",
    type=Finite(positive=True),
    default=None,
    help="Drop tie points with a sigma above this [px] (Fig 77).",
)
@click.option(
    "--max-points",
    type=int,
    default=None,
    help="Use at most this many tie points, chosen at random over the file (Fig 77).",
)
@click.option(
    "--centred",
    is_flag=True,
    help="The file's coordinates are from the frame centre, y up (not pixels from the "
    "top-left corner, y down).",
)
@click.option(
    "--seed",
    type=click.IntRange(min=0),
    default=0,
    show_default=True,
    help="Seed of the random choices.",
)
@output_option("--json", "json_out", "Write the results as JSON.")
@output_option("--plot", "plot_out", "Write a PNG of both frames' points coloured by class.")
def relor(
    tiepoints,
    camera_file,
    model,
    clean,
    fixed_axis,
    base_length,
    max_sigma,
    max_points,
    centred,
    seed,
    json_out,
    plot_out,
) -> None:
    """Relative orientation of two frames from TIEPOINTS (the thesis's Tab 20 format:
    name1 xi1 eta1 name2 xi2 eta2 sxi1 seta1 sxi2 seta2, pixels).

    Results follow one convention: R = Rx(omega) Ry(phi) Rz(kappa) rotates image vectors
    (xi, eta, -c) of frame 2 into the frame of image 1 (x right, y up, z towards the viewer);
    b = (bx, by, bz) is the base in that frame; angles in degrees.
    """
    cam = load_camera(camera_file)
    tp = read_tiepoints(tiepoints)
    n_file = len(tp)
    if max_sigma is not None:
        tp = filter_sigma(tp, max_sigma)
    if max_points is not None:
        tp = subsample(tp, max_points, seed)
    if len(tp) < 5:
        raise InputError(
            f"{tiepoints}: {len(tp)} tie points left after the filters; relative "
            "orientation needs at least 5"
        )
    uv1, uv2 = tp.uv1, tp.uv2
    if centred:
        uv1 = np.column_stack([uv1[:, 0] + cam.width / 2, cam.height / 2 - uv1[:, 1]])
        uv2 = np.column_stack([uv2[:, 0] + cam.width / 2, cam.height / 2 - uv2[:, 1]])
    try:
        xe1, xe2 = cam.pixel_to_image(uv1), cam.pixel_to_image(uv2)
    except NumericalError as e:
        raise NumericalError(f"{camera_file}: {e}") from None
    if clean == "none":
        from tmmkit.photo.relor import relative_orientation

        ro = relative_orientation(
            xe1,
            xe2,
            cam.focal_px,
            sigmas=tp.sigmas,
            model=model,
            fixed_axis=fixed_axis,
            base_length=base_length,
        )
        out = ro.to_dict()
        out.update(
            {
                "clean": "none",
                "inliers": tp.lines.tolist(),
                "outliers": [],
                "rms_inliers_px": ro.rms_px,
                "rms_outliers_px": None,
            }
        )
        cl = None
    else:
        cl = clean_tiepoints(
            xe1, xe2, cam.focal_px, sigmas=tp.sigmas, method=clean, model=model, seed=seed
        )
        out = cl.to_dict()
        out["inliers"] = tp.lines[cl.inliers].tolist()
        out["outliers"] = tp.lines[~cl.inliers].tolist()
        out["lms_outliers"] = tp.lines[cl.lms_outliers].tolist()
        for c in out["clusters"]:
            c["indices"] = tp.lines[np.asarray(c["indices"], dtype=int)].tolist()
        ro = cl.orientation
    out["n_tiepoints"] = len(tp)
    out["n_in_file"] = n_file
    out["tiepoints_file"] = str(tiepoints)
    out["camera"] = {
        "focal_px": cam.focal_px,
        "cx": cam.cx,
        "cy": cam.cy,
        "model": cam.model,
        "width": cam.width,
        "height": cam.height,
    }
    out["units"] = {
        "angles": "deg",
        "base": "model units (fixed component = --base)",
        "residuals": "px",
        "indices": "0-based, data lines of the tie point file",
    }
    out = {k: _nan_to_none(v) for k, v in out.items()}
    _print_summary(out, ro)
    if json_out:
        write_json(json_out, out)
    if plot_out:
        from tmmkit.photo.plots import plot_cleaning

        if cl is None:
            from types import SimpleNamespace

            inl = np.ones(len(tp), dtype=bool)
            cl = SimpleNamespace(
                inliers=inl,
                lms_outliers=~inl,
                method="none",
                fs_monitor=None,
                rms_inliers_px=ro.rms_px,
                rms_outliers_px=float("nan"),
            )
        plot_cleaning(plot_out, uv1, uv2, cl, (cam.width, cam.height))


def _print_summary(out: dict, ro) -> None:
    click.echo(
        f"relative orientation ({out['base_parametrisation']}), "
        f"{out['n_tiepoints']} tie points, clean: {out['clean']}"
    )
    for k in ("bx", "by", "bz", "omega", "phi", "kappa"):
        unit = "deg" if k in ("omega", "phi", "kappa") else ""
        s = out["sigma"][k]
        fixed = "  (fixed)" if s == 0.0 and k.startswith("b") else f"  +- {s:.6f}"
        click.echo(f"  {k:6s} {out[k]: .6f} {unit}{fixed}")
    click.echo(
        f"  sigma0 {out['sigma0_px']:.3f} px (variance factor {out['sigma0']:.3f}), "
        f"redundancy {out['redundancy']}, {out['iterations']} iterations"
    )
    n_out = len(out["outliers"])
    rin = out["rms_inliers_px"]
    rout = out["rms_outliers_px"]
    click.echo(
        f"  inliers {len(out['inliers'])}, outliers {n_out}; RMS inliers "
        f"{rin:.3f} px" + (f", RMS outliers {rout:.3f} px" if rout is not None else "")
    )
    if out.get("clusters"):
        for c in out["clusters"]:
            click.echo(
                f"  cluster of {c['size']} outliers near {c['centre_xi_eta_px']} "
                f"(xi, eta px): RMS {c['rms_px']:.2f} px"
            )


@photo.command(epilog="Example: tmmkit photo camera --example > cam.toml")
@click.option("--example", is_flag=True, help="Print an example camera file (TOML) with comments.")
@click.argument("camera_file", required=False, type=click.Path(exists=True, dir_okay=False))
def camera(example: bool, camera_file: str | None) -> None:
    """Print an example camera file, or check CAMERA_FILE (TOML or OpenCV calibration) and show
    what tmmkit reads from it."""
    if example or camera_file is None:
        click.echo(EXAMPLE_TOML, nl=False)
        return
    cam = load_camera(camera_file)
    click.echo(
        f"{camera_file}: {cam.width} x {cam.height} px, c = {cam.focal_px} px "
        f"(fy {cam.focal_y_px}), principal point ({cam.cx}, {cam.cy}) px, model {cam.model}"
    )
    click.echo("  distortion: " + ", ".join(f"{k} = {v:g}" for k, v in cam.dist.items()))
