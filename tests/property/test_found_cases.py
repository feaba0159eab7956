"""The cases the property tests found, pinned with their exact messages (issue 9, item 4)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tmmkit.cli.main import main
from tmmkit.errors import InputError
from tmmkit.fusion.config import load_config
from tmmkit.io.gpx import read_gpx
from tmmkit.io.nmea import read_nmea
from tmmkit.io.smartloc import read_smartloc
from tmmkit.photo.camera import read_camera_toml

CAMERA = "[camera]\nwidth = 1920\nheight = 1080\nfocal_px = 1400.0\ncx = 960.0\ncy = 540.0\n"
GPX = (
    '<?xml version="1.0"?>\n<gpx xmlns="http://www.topografix.com/GPX/1/1"><trk><trkseg>\n'
    '<trkpt lat="{lat}" lon="0"><time>2000-01-01T00:00:00Z</time></trkpt>\n'
    "</trkseg></trk></gpx>\n"
)


def _file(tmp_path: Path, name: str, content: str | bytes) -> Path:
    p = tmp_path / name
    if isinstance(content, bytes):
        p.write_bytes(content)
    else:
        p.write_text(content)
    return p


@pytest.mark.parametrize("lat", ["91", "nan", "inf"])
def test_gpx_latitude_beyond_90_degrees(tmp_path, lat):
    p = _file(tmp_path, "t.gpx", GPX.format(lat=lat))
    with pytest.raises(InputError) as e:
        read_gpx(p)
    assert str(e.value) == f"{p}, line 3: lat {float(lat)}, lon 0.0 are not WGS84 degrees"


def test_nmea_latitude_beyond_90_degrees(tmp_path):
    from strategies import checksum

    p = _file(
        tmp_path,
        "t.nmea",
        checksum("GPGGA,120000.00,9130.0000,N,01324.0000,E,1,8,0.9,40.0,M,0.0,M,,") + "\n",
    )
    with pytest.raises(InputError) as e:
        read_nmea(p)
    assert str(e.value) == f"{p}, line 1: bad GGA sentence (9130.0000 is beyond 90 degrees)"


@pytest.mark.parametrize("read", [read_camera_toml, load_config])
def test_toml_that_is_not_utf8(tmp_path, read):
    p = _file(tmp_path, "c.toml", b"\x80")
    with pytest.raises(InputError) as e:
        read(p)
    assert str(e.value) == f"{p}: not a text file (invalid start byte at byte 0)"


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (
            "distortion = 0\n",
            "[camera] distortion must be a table of coefficients "
            "(e.g. [camera.distortion] k1 = 0.1), got 0",
        ),
        (
            "k4 = 0.1\n",
            "distortion coefficients ['k4'] are not part of the brown model (k1, k2, k3, p1, p2)",
        ),
        ("model = 3\n", "[camera] model must be one of brown, fisheye, got 3"),
        ("focal_y_px = -1\n", "[camera] focal_y_px must be positive, got -1"),
        ("pixel_size_mm = true\n", "[camera] pixel_size_mm must be a finite number, got True"),
    ],
)
def test_camera_fields_name_the_file(tmp_path, extra, message):
    p = _file(tmp_path, "c.toml", CAMERA + extra)
    with pytest.raises(InputError) as e:
        read_camera_toml(p)
    assert str(e.value) == f"{p}: {message}"


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("width", "0", "[camera] width must be a whole number of pixels > 0, got 0"),
        ("width", "1920.5", "[camera] width must be a whole number of pixels > 0, got 1920.5"),
        ("height", "inf", "[camera] height must be a finite number, got inf"),
        ("focal_px", "0", "camera: focal_px, width and height must be positive"),
    ],
)
def test_camera_sizes(tmp_path, field, value, message):
    text = (
        "\n".join(
            f"{field} = {value}" if line.startswith(f"{field} =") else line
            for line in CAMERA.splitlines()
        )
        + "\n"
    )
    p = _file(tmp_path, "c.toml", text)
    with pytest.raises(InputError) as e:
        read_camera_toml(p)
    assert str(e.value) == f"{p}: {message}"


def test_distortion_that_folds_over_is_numerical_trouble_naming_the_camera(tmp_path, capsys):
    cam = _file(tmp_path, "c.toml", CAMERA + "p1 = 1\n")
    rows = [
        f"{i} {100 + 37 * i} {80 + 23 * i} {i} {110 + 37 * i} {80 + 23 * i} 1 1 1 1"
        for i in range(8)
    ]
    pair = _file(tmp_path, "pair.txt", "\n".join(rows) + "\n")
    code = main(["photo", "relor", str(pair), "--camera", str(cam)])
    err = capsys.readouterr().err
    assert code == 3
    assert (
        err
        == f"error: {cam}: undistortion did not converge (points outside the calibrated field?)\n"
    )


@pytest.mark.parametrize("column", [7, 8])
def test_smartloc_satellite_id_and_system_are_whole_numbers(tmp_path, column):
    cells = ["0", "2e7", "1.0", "1e7", "1e7", "1e7", "5", "1", "30", "40"]
    cells[column - 1] = "9.223372036854776e+18"
    p = _file(tmp_path, "s.txt", "pseudorange3 " + " ".join(cells) + "\n")
    what = "satellite id" if column == 7 else "system"
    with pytest.raises(InputError) as e:
        read_smartloc(p)
    assert str(e.value) == (
        f"{p}, line 1: the {what} must be a whole number >= 0, got '9.223372036854776e+18'"
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["robust", "compare", "STACKLOSS", "--methods", "s", "--seed", "-1"],
            "error: Invalid value for '--seed': -1 is not in the range x>=0. "
            "(see 'tmmkit robust compare --help')",
        ),
        (
            ["robust", "fit", "STACKLOSS", "-m", "lts", "--option", "seed=-1"],
            "error: method 'lts': option seed expects a whole number >= 0, got -1",
        ),
    ],
)
def test_negative_seeds(capsys, args, message):
    from tmmkit import data

    code = main(
        [str(data.path("robust", "stackloss.csv")) if a == "STACKLOSS" else a for a in args]
    )
    assert code == 2
    assert capsys.readouterr().err == message + "\n"


@pytest.fixture
def pair_and_camera(tmp_path):
    cam = _file(tmp_path, "c.toml", CAMERA)
    rows = [
        f"{i} {300 + 97 * (i % 5)} {200 + 131 * (i // 5)} {i} {280 + 97 * (i % 5)} "
        f"{200 + 131 * (i // 5)} 1 1 1 1"
        for i in range(20)
    ]
    return _file(tmp_path, "pair.txt", "\n".join(rows) + "\n"), cam


@pytest.mark.parametrize(
    ("option", "value", "want"),
    [
        ("--base", "inf", "a non-zero"),
        ("--base", "0", "a non-zero"),
        ("--max-sigma", "nan", "a positive"),
    ],
)
def test_relor_numbers_must_be_finite(capsys, pair_and_camera, option, value, want):
    pair, cam = pair_and_camera
    code = main(["photo", "relor", str(pair), "--camera", str(cam), option, value])
    assert code == 2
    assert capsys.readouterr().err == (
        f"error: Invalid value for '{option}': expected {want} finite number, got '{value}' "
        "(see 'tmmkit photo relor --help')\n"
    )


def test_relor_refuses_a_plot_under_a_file_before_writing_the_json(
    capsys, pair_and_camera, tmp_path
):
    pair, cam = pair_and_camera
    js, png = tmp_path / "r.json", tmp_path / "c.toml" / "r.png"
    code = main(
        ["photo", "relor", str(pair), "--camera", str(cam), "--json", str(js), "--plot", str(png)]
    )
    assert code == 2
    assert capsys.readouterr().err == (
        f"error: Invalid value for '--plot': cannot write {png}: {cam} is a file, not a folder "
        "(see 'tmmkit photo relor --help')\n"
    )
    assert not js.exists()


def test_values_whose_squares_overflow_are_refused(capsys, tmp_path):
    src = _file(tmp_path, "d.csv", "c0\n0.000\n1e300\n")
    code = main(["robust", "fit", str(src), "-m", "ls"])
    assert code == 2
    assert capsys.readouterr().err == (
        f"error: {src}, line 3, column 'c0': 1e+300 is too large (|value| > 1e+150 overflows in "
        "the normal equations); rescale the data\n"
    )


def test_lts_keeping_every_observation_has_the_least_squares_scale():
    import numpy as np

    from tmmkit.robust.lxs import lts, lts_raw_scale

    assert lts_raw_scale(8.0, 2, 2) == 2.0  # sqrt(8 / 2): c = 1 when h = m
    r = lts(np.ones((2, 1)), np.zeros(2))
    assert r.params.tolist() == [0.0] and r.scale == 0.0


def test_mdb_of_an_uncontrolled_observation_with_zero_sigma_is_inf():
    import numpy as np

    from tmmkit.adjustment.reliability import mdb

    out = mdb(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.5, 0.0]))
    assert out[0] == np.inf and out[1] == 0.0 and out[2] == np.inf
    assert mdb(np.zeros(1), np.zeros(1), variant="thesis", scale=0.0).tolist() == [np.inf]
