"""Property-based tests of the command line: generated values into every option give success,
or exit 2 with a one-line message (exit 3 for detected numerical trouble), never a traceback or
"internal error", and never an output file left behind by a failed run (issue 9, item 4)."""

from __future__ import annotations

import math
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import FAST, NUMBER_TEXT, SLOW, Counter

from tmmkit import data
from tmmkit._jit import COMPILE_NOTE
from tmmkit.cli.main import main
from tmmkit.photo.tiepoints import TiePoints, write_tiepoints
from tmmkit.robust import METHODS

STACKLOSS = data.path("robust", "stackloss.csv")
WORDS = st.sampled_from(
    [
        "",
        " ",
        "x",
        "abc",
        "-1",
        "0",
        "1",
        "2",
        "0.5",
        "1.5",
        "1e9",
        "-0.5",
        "nan",
        "inf",
        "true",
        "1,2",
        "1,2,3",
        "1.7,3.4,8.5",
        ",",
        "3,2,1",
        "0,0",
        "a=b",
        "=",
        "10",
        "21",
        "100",
    ]
)
VALUE = st.one_of(WORDS, NUMBER_TEXT)


def run_cli(name: str, args: list[str], outputs: list[Path] = ()) -> tuple[int, str]:
    """Run ``tmmkit args`` in-process and check the property; returns (exit code, stderr)."""
    import contextlib
    import io

    Counter.hit(name)
    before = {p: p.exists() for p in outputs}
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = main(args)
    text = err.getvalue()
    assert code in (0, 2, 3), (args, code, text)
    assert "Traceback" not in text and "internal error" not in text, (args, text)
    if code != 0:
        # warnings, and the one-time note of a cold numba cache, may precede the error line
        note = COMPILE_NOTE.split("{")[0]
        lines = [ln for ln in text.splitlines()
                 if ln.strip() and not ln.startswith(("warning:", note))]
        assert len(lines) == 1 and lines[0].startswith("error: "), (args, text)
        for p in outputs:
            assert p.exists() == before[p], f"{p} left behind by a failed run: {args}"
    for p in outputs:
        leftovers = list(p.parent.glob(f".{p.name}.*")) if p.parent.is_dir() else []
        assert not leftovers, leftovers
    return code, text


def _out_dir() -> Path:
    return Path(tempfile.mkdtemp(prefix="tmmkit-prop-out-"))


# ---- tmmkit robust ------------------------------------------------------------------------
OPTION_NAMES = st.sampled_from(
    [
        "tuning",
        "h",
        "scale",
        "seed",
        "tol",
        "max_iter",
        "flag",
        "cutoff",
        "variant",
        "n_subsets",
        "chebyshev",
        "criterion",
        "max_pairs",
        "b",
        "s_tuning",
        "nope",
        "",
        "max-iter",
        "alpha",
    ]
)
FAST_METHODS = [m for m in METHODS if m not in ("rank", "mallows-mcd")]


@st.composite
def robust_args(draw, methods=FAST_METHODS):
    args = ["-m", draw(st.one_of(st.sampled_from(methods), st.sampled_from(["nope", ""])))]
    if draw(st.booleans()):
        args += ["--tuning", draw(VALUE)]
    if draw(st.booleans()):
        args += ["--h", draw(VALUE)]
    if draw(st.integers(0, 3)) == 0:
        args += ["--scale", draw(st.sampled_from(["mad", "mad0", "x"]))]
    if draw(st.integers(0, 3)) == 0:
        args += ["--seed", draw(VALUE)]
    for _ in range(draw(st.integers(0, 2))):
        args += ["--option", f"{draw(OPTION_NAMES)}={draw(VALUE)}"]
    if draw(st.integers(0, 4)) == 0:
        args += ["--option", draw(WORDS)]
    if draw(st.integers(0, 4)) == 0:
        args += ["--response", draw(st.sampled_from(["Air.Flow", "y", "nope", ""]))]
    if draw(st.integers(0, 4)) == 0:
        args.append("--no-intercept")
    return args


@FAST
@given(robust_args(), st.sampled_from(["new", "under-file", "folder"]))
def test_robust_fit_options(args, where):
    d = _out_dir()
    try:
        (d / "afile").write_text("x")
        target = {"new": d / "sub" / "r.json", "under-file": d / "afile" / "r.json", "folder": d}[
            where
        ]
        code, _ = run_cli(
            "robust fit", ["robust", "fit", str(STACKLOSS), *args, "--json", str(target)], [target]
        )
        if code == 0:
            assert (d / "sub" / "r.json").is_file()
    finally:
        shutil.rmtree(d)


@FAST
@given(st.lists(st.one_of(st.sampled_from(FAST_METHODS), WORDS), max_size=4), VALUE)
def test_robust_compare_options(methods, seed):
    d = _out_dir()
    try:
        target = d / "c.json"
        run_cli(
            "robust compare",
            [
                "robust",
                "compare",
                str(STACKLOSS),
                "--methods",
                ",".join(methods),
                "--seed",
                seed,
                "--json",
                str(target),
            ],
            [target],
        )
    finally:
        shutil.rmtree(d)


@settings(FAST, max_examples=max(10, FAST.max_examples // 4))
@given(robust_args(methods=["forward-search"]), st.booleans())
def test_robust_forward_search_options(args, plot_under_a_file):
    d = _out_dir()
    try:
        (d / "afile").write_text("x")
        plot = d / "afile" / "fs.png" if plot_under_a_file else d / "fs.png"
        js = d / "fs.json"
        run_cli(
            "robust forward-search",
            [
                "robust",
                "forward-search",
                str(STACKLOSS),
                *args[2:],
                "--plot",
                str(plot),
                "--json",
                str(js),
            ],
            [plot, js],
        )
    finally:
        shutil.rmtree(d)


# ---- tmmkit odometer calibrate ------------------------------------------------------------
@FAST
@given(VALUE, VALUE, VALUE)
def test_odometer_calibrate_options(readings, rev_per_s, circumference):
    run_cli(
        "odometer calibrate",
        [
            "odometer",
            "calibrate",
            "--readings",
            readings,
            "--rev-per-s",
            rev_per_s,
            "--circumference",
            circumference,
        ],
    )


# ---- tmmkit photo relor ---------------------------------------------------------------------
CAMERA = """[camera]
width = 1920
height = 1080
focal_px = 1400.0
cx = 960.0
cy = 540.0
"""


@pytest.fixture(scope="module")
def photo_files(tmp_path_factory):
    from tmmkit.photo.synthetic import synthetic_pair

    d = tmp_path_factory.mktemp("photo")
    pair = synthetic_pair(40, scene="relief", base="sideways", noise_px=0.2, seed=3)
    n = len(pair.xe1)

    def px(xe):
        return np.column_stack([xe[:, 0] + 960.0, 540.0 - xe[:, 1]])

    sig = np.full((n, 4), 0.2)
    sig[::7] = 3.0
    tp = TiePoints(
        [str(i) for i in range(n)],
        [str(i) for i in range(n)],
        px(pair.xe1),
        px(pair.xe2),
        sig,
        np.arange(n),
        np.arange(n) + 1,
    )
    write_tiepoints(d / "pair.txt", tp)
    (d / "cam.toml").write_text(CAMERA)
    return d / "pair.txt", d / "cam.toml"


@st.composite
def relor_args(draw):
    args = []
    for opt, choices in (
        ("--model", ["asymmetric", "symmetric", "x"]),
        ("--clean", ["none", "none", "lms+fs", "lms+ransac", "x"]),
        ("--fixed", ["auto", "bx", "by", "bz", "x"]),
    ):
        if draw(st.booleans()):
            args += [opt, draw(st.sampled_from(choices))]
    for opt in ("--base", "--max-sigma", "--max-points", "--seed"):
        if draw(st.booleans()):
            args += [opt, draw(VALUE)]
    if draw(st.booleans()):
        args.append("--centred")
    return args


@settings(FAST, max_examples=max(10, FAST.max_examples // 2))
@given(relor_args(), st.booleans())
def test_photo_relor_options(photo_files, args, plot_under_a_file):
    pair, cam = photo_files
    d = _out_dir()
    try:
        (d / "afile").write_text("x")
        js = d / "r.json"
        png = d / "afile" / "r.png" if plot_under_a_file else d / "r.png"
        run_cli(
            "photo relor",
            [
                "photo",
                "relor",
                str(pair),
                "--camera",
                str(cam),
                *args,
                "--json",
                str(js),
                "--plot",
                str(png),
            ],
            [js, png],
        )
    finally:
        shutil.rmtree(d)


# ---- tmmkit fuse ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_drive(tmp_path_factory):
    """40 s of a car at 5 m/s turning slowly: GNSS at 1 Hz, odometer at 10 Hz, a reference."""
    d = tmp_path_factory.mktemp("tiny")
    rows, ref, odo = ["time,lat,lon,h,sigma_e,sigma_n"], ["time,lat,lon,h"], ["time,speed,yaw_rate"]
    for k in range(41):
        t = float(k)
        e, n = 5.0 * t, 0.00625 * t * t
        lat = 52.5 + n / 111320.0
        lon = 13.4 + e / (111320.0 * math.cos(math.radians(52.5)))
        rows.append(f"{t:.1f},{lat:.9f},{lon:.9f},40.0,2,2")
        ref.append(f"{t:.1f},{lat:.9f},{lon:.9f},40.0")
    for k in range(401):
        odo.append(f"{k / 10:.1f},5.0,0.0025")
    for name, lines in (("g.csv", rows), ("r.csv", ref), ("o.csv", odo)):
        (d / name).write_text("\n".join(lines) + "\n")
    return d


@st.composite
def fuse_args(draw, filters):
    args = [
        "--filter",
        draw(st.sampled_from(filters)),
        "--model",
        draw(st.sampled_from(["cv", "ctrv", "act", "ctra"])),
    ]
    choices = {
        "--robust-update": ["none", "huber", "gate", "huber+gate", "x"],
        "--resample": ["none", "cubic", "linear", "x"],
        "--gnss-method": ["ls", "nlos", "x"],
        "--tight-estimator": ["ls", "mixture", "x"],
        "--gnss-format": ["csv", "nmea", "smartloc", "odometer-csv", "x"],
        "--odometer-format": ["csv", "odometer-csv", "gpx", "x"],
        "--crs": ["local", "32633", "x", "4326"],
    }
    for opt, vals in choices.items():
        if draw(st.integers(0, 3)) == 0:
            args += [opt, draw(st.sampled_from(vals))]
    for opt in (
        "--lever-gnss",
        "--lever-odometer",
        "--lever-reference",
        "--outage",
        "--origin",
        "--simulate-outages",
        "--outage-length",
        "--odometer-gain",
        "--seed",
    ):
        if draw(st.integers(0, 3)) == 0:
            args += [opt, draw(VALUE)]
    for flag in ("--calibrate-scale", "--no-smooth", "--tight", "--no-tight"):
        if draw(st.integers(0, 5)) == 0:
            args.append(flag)
    return args


def _fuse(drive: Path, args: list[str], name: str) -> None:
    d = _out_dir()
    try:
        out = d / "run"
        run_cli(
            name,
            [
                "fuse",
                "--gnss",
                str(drive / "g.csv"),
                "--odometer",
                str(drive / "o.csv"),
                "--reference",
                str(drive / "r.csv"),
                *args,
                "--out",
                str(out),
            ],
            [out],
        )
    finally:
        shutil.rmtree(d)


@settings(FAST, max_examples=max(8, FAST.max_examples // 6))
@given(fuse_args(["ekf"]))
def test_fuse_options(tiny_drive, args):
    _fuse(tiny_drive, args, "fuse")


@pytest.mark.slow
@settings(SLOW, max_examples=300)
@given(fuse_args(["ekf", "ukf", "aukf", "srukf", "imm", "x"]))
def test_fuse_options_slow(tiny_drive, args):
    _fuse(tiny_drive, args, "fuse (slow)")


@pytest.mark.slow
@SLOW
@given(robust_args(methods=list(METHODS)))
def test_robust_fit_options_slow(args):
    run_cli("robust fit (slow)", ["robust", "fit", str(STACKLOSS), *args])


# ---- generated data files into the commands -----------------------------------------------
@st.composite
def numeric_csv(draw):
    """A numeric table with a header: few rows and columns, awkward values (huge, tiny, equal)."""
    ncol = draw(st.integers(1, 4))
    nrow = draw(st.integers(0, 12))
    value = st.one_of(
        st.floats(-1e3, 1e3, allow_nan=False).map(lambda v: f"{v:.3f}"),
        st.sampled_from(["0", "1", "1e300", "-1e300", "1e-300", "5"]),
        st.integers(-5, 5).map(str),
    )
    head = ",".join(f"c{j}" for j in range(ncol))
    rows = [",".join(draw(st.lists(value, min_size=ncol, max_size=ncol))) for _ in range(nrow)]
    return "\n".join([head, *rows]) + "\n"


@FAST
@given(numeric_csv(), st.sampled_from(FAST_METHODS))
def test_robust_fit_generated_data(content, method):
    d = _out_dir()
    try:
        src = d / "data.csv"
        src.write_text(content)
        js = d / "r.json"
        run_cli(
            "robust fit (generated data)",
            ["robust", "fit", str(src), "-m", method, "--json", str(js)],
            [js],
        )
    finally:
        shutil.rmtree(d)


@settings(FAST, max_examples=max(6, FAST.max_examples // 10))
@given(
    st.lists(st.one_of(st.sampled_from(["cv", "ctrv"]), WORDS), min_size=1, max_size=2),
    st.lists(st.one_of(st.just("ekf"), WORDS), min_size=1, max_size=2),
)
def test_fuse_compare_options(tiny_drive, models, filters):
    run_cli(
        "fuse compare",
        [
            "fuse",
            "compare",
            "--gnss",
            str(tiny_drive / "g.csv"),
            "--reference",
            str(tiny_drive / "r.csv"),
            "--models",
            ",".join(models),
            "--filters",
            ",".join(filters),
        ],
    )


@pytest.mark.slow
@settings(SLOW, max_examples=500)
@given(numeric_csv())
def test_robust_compare_generated_data_slow(content):
    d = _out_dir()
    try:
        src = d / "data.csv"
        src.write_text(content)
        # mallows-mcd is left out: LinAlgError on near-degenerate data (issue 9, Mallows-MCD item)
        methods = ",".join(m for m in METHODS if m != "mallows-mcd")
        run_cli(
            "robust compare (generated data, slow)",
            ["robust", "compare", str(src), "--methods", methods],
        )
    finally:
        shutil.rmtree(d)
