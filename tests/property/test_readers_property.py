"""Property-based tests of every reader: generated files (well-formed, malformed, binary) give a
result or a one-line TmmkitError naming the file, never another exception (issue 9, item 4)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from strategies import (
    CELL,
    FAST,
    NUMBER_TEXT,
    RAW_BYTES,
    SLOW,
    checksum,
    csv_rows,
    file_from,
    lines_text,
    only_tmmkit_errors,
)

from tmmkit.fusion.config import load_config
from tmmkit.io.csv_track import read_csv_track
from tmmkit.io.formats import detect_format, read_track
from tmmkit.io.gpx import read_gpx
from tmmkit.io.nmea import read_nmea
from tmmkit.io.odometer import read_odometer, read_odometer_csv
from tmmkit.io.smartloc import COLUMNS, read_smartloc
from tmmkit.io.tables import _read_lines, _read_plain, read_table
from tmmkit.photo.camera import read_camera_toml
from tmmkit.photo.tiepoints import read_tiepoints

# ---- CSV tables and tracks ---------------------------------------------------------------
TRACK_COLUMNS = [
    "time",
    "lat",
    "lon",
    "h",
    "e",
    "n",
    "u",
    "x",
    "y",
    "z",
    "sigma_e",
    "sigma_n",
    "speed",
    "yaw_rate",
    "pulses",
    "speed_var",
    "yaw_rate_var",
    "Time",
    "other",
]
HEADER = st.one_of(
    st.lists(st.sampled_from(TRACK_COLUMNS), min_size=1, max_size=6, unique=True),
    st.lists(CELL, min_size=1, max_size=5),
)
CSV_TEXT = st.one_of(csv_rows(HEADER), RAW_BYTES, lines_text(CELL))


def _track(crs):
    def read(p):
        tr = read_csv_track(p, crs=crs, origin=(52.5, 13.4, 40.0))
        if len(tr):
            tr.to_frame(tr.frame)
        return tr

    return read


@FAST
@given(CSV_TEXT, st.booleans())
def test_csv_table(content, allow_empty):
    only_tmmkit_errors(
        "CSV table", lambda p: read_table(p, allow_empty=allow_empty), content, ".csv"
    )


@FAST
@given(CSV_TEXT, st.sampled_from([None, True, False]))
def test_csv_table_plain_reader_equals_line_reader(content, header):
    """numpy's reader of plain files (io.tables._read_plain) gives the line-by-line reader's
    table exactly (columns, values bit for bit, line numbers) wherever it takes the file."""
    p = file_from(content, ".csv")
    try:
        plain = _read_plain(p, header)
        if plain is None:
            return
        lines = _read_lines(p, header, False)
        assert (plain.columns, plain.header) == (lines.columns, lines.header)
        assert np.array_equal(plain.lines, lines.lines)
        assert plain.data.tobytes() == lines.data.tobytes()
    finally:
        p.unlink(missing_ok=True)
        p.parent.rmdir()


@FAST
@given(CSV_TEXT, st.sampled_from([None, "local", "32633", "4326", "abc", "EPSG:99999"]))
def test_csv_track(content, crs):
    only_tmmkit_errors("CSV track", _track(crs), content, ".csv")


@FAST
@given(CSV_TEXT, st.one_of(st.none(), st.floats(allow_nan=True), st.just(135.9)))
def test_odometer_csv(content, gain):
    only_tmmkit_errors("odometer CSV", lambda p: read_odometer_csv(p, gain=gain), content, ".csv")


# ---- smartLoc ------------------------------------------------------------------------------
@st.composite
def smartloc_line(draw):
    tag = draw(st.one_of(st.sampled_from(list(COLUMNS)), st.sampled_from(["odom", "#", "x"])))
    n = draw(st.one_of(st.just(COLUMNS.get(tag, 5) - 1), st.integers(0, 15)))
    cells = draw(
        st.lists(
            st.one_of(NUMBER_TEXT, NUMBER_TEXT, st.floats(0.1, 1e7).map(repr)),
            min_size=n,
            max_size=n,
        )
    )
    return " ".join([tag, *cells])


SMARTLOC_TEXT = st.one_of(lines_text(smartloc_line()), RAW_BYTES)


@FAST
@given(SMARTLOC_TEXT)
def test_smartloc(content):
    only_tmmkit_errors("smartLoc", read_smartloc, content)


@FAST
@given(SMARTLOC_TEXT)
def test_smartloc_track_and_odometer(content):
    def read(p):
        try:
            read_track(p, format="smartloc")
        finally:
            read_odometer(p, format="smartloc")

    only_tmmkit_errors("smartLoc track/odometer", read, content)


# ---- NMEA ----------------------------------------------------------------------------------
HHMMSS = st.one_of(
    st.builds(
        lambda h, m, s: f"{h:02d}{m:02d}{s:05.2f}",
        st.integers(0, 25),
        st.integers(0, 61),
        st.floats(0, 62),
    ),
    st.sampled_from(["", "1", "ab", "999999", "12", "1234"]),
)
LAT = st.one_of(
    st.builds(lambda d, m: f"{d:02d}{m:07.4f}", st.integers(0, 99), st.floats(0, 70)),
    st.sampled_from(["", "x", "5", "1.2.3"]),
)
LON = st.one_of(
    st.builds(lambda d, m: f"{d:03d}{m:07.4f}", st.integers(0, 400), st.floats(0, 70)),
    st.sampled_from(["", "x", "5"]),
)
FIELD = st.one_of(NUMBER_TEXT, st.sampled_from(["", "A", "V", "N", "S", "E", "W", "M"]))
DATE = st.one_of(
    st.builds(
        lambda d, m, y: f"{d:02d}{m:02d}{y:02d}",
        st.integers(0, 35),
        st.integers(0, 14),
        st.integers(0, 99),
    ),
    st.sampled_from(["", "x", "0101"]),
)


@st.composite
def nmea_line(draw):
    talker = draw(st.sampled_from(["GP", "GN", "GL", "X"]))
    kind = draw(st.sampled_from(["GGA", "RMC", "GSV", "VTG"]))
    if kind == "GGA":
        f = [
            draw(HHMMSS),
            draw(LAT),
            draw(st.sampled_from("NSX")),
            draw(LON),
            draw(st.sampled_from("EWX")),
            draw(st.sampled_from(["0", "1", "2", "", "x", "9"])),
            draw(FIELD),
            draw(FIELD),
            draw(FIELD),
            "M",
            draw(FIELD),
            "M",
            "",
            "",
        ]
    elif kind == "RMC":
        f = [
            draw(HHMMSS),
            draw(st.sampled_from(["A", "V", ""])),
            draw(LAT),
            draw(st.sampled_from("NS")),
            draw(LON),
            draw(st.sampled_from("EW")),
            draw(FIELD),
            draw(FIELD),
            draw(DATE),
            "",
            "",
        ]
    else:
        f = draw(st.lists(FIELD, max_size=8))
    f = f[: draw(st.integers(0, len(f)))] if draw(st.integers(0, 9)) == 0 else f
    body = ",".join([talker + kind, *f])
    line = checksum(body)
    if draw(st.integers(0, 19)) == 0:
        line = draw(st.sampled_from([line[:-1], "$" + body, body, line + "x"]))
    return line


NMEA_TEXT = st.one_of(lines_text(nmea_line(), 10), RAW_BYTES)


@FAST
@given(NMEA_TEXT)
def test_nmea(content):
    only_tmmkit_errors("NMEA", read_nmea, content, ".nmea")


# ---- GPX -----------------------------------------------------------------------------------
TIME = st.one_of(
    st.datetimes().map(lambda t: t.isoformat() + "Z"),
    st.builds(lambda s: f"2024-05-01T10:00:{s:02d}Z", st.integers(0, 70)),
    st.sampled_from(["", "x", "2024-13-01T00:00:00Z", "10:00", "2024-05-01T10:00:00+25:00"]),
)


@st.composite
def gpx_text(draw):
    pts = []
    for _ in range(draw(st.integers(0, 6))):
        attrs = ""
        if draw(st.booleans()):
            attrs += f' lat="{draw(st.one_of(NUMBER_TEXT, st.floats(-90, 90).map(str)))}"'
        if draw(st.booleans()):
            attrs += f' lon="{draw(st.one_of(NUMBER_TEXT, st.floats(-180, 180).map(str)))}"'
        kids = ""
        if draw(st.booleans()):
            kids += f"<time>{draw(TIME)}</time>"
        if draw(st.booleans()):
            kids += f"<ele>{draw(NUMBER_TEXT)}</ele>"
        tag = draw(st.sampled_from(["trkpt", "rtept", "wpt"]))
        pts.append(f"<{tag}{attrs}>{kids}</{tag}>")
    root = draw(st.sampled_from(["gpx", "gpx", "kml"]))
    body = "\n".join(pts)
    text = (
        f'<?xml version="1.0"?>\n<{root} xmlns="http://www.topografix.com/GPX/1/1">'
        f"<trk><trkseg>\n{body}\n</trkseg></trk></{root}>\n"
    )
    if draw(st.integers(0, 9)) == 0:
        text = text[: draw(st.integers(0, len(text)))]
    return text


@FAST
@given(st.one_of(gpx_text(), RAW_BYTES))
def test_gpx(content):
    only_tmmkit_errors("GPX", read_gpx, content, ".gpx")


@FAST
@given(st.one_of(gpx_text(), lines_text(nmea_line(), 5), csv_rows(HEADER), SMARTLOC_TEXT))
def test_detected_track(content):
    def read(p):
        detect_format(p)
        return read_track(p, crs="local", origin=(52.5, 13.4, 40.0))

    only_tmmkit_errors("any track (detected format)", read, content)


# ---- tie points, camera TOML, fusion TOML -------------------------------------------------
@st.composite
def tiepoint_line(draw):
    n = draw(st.one_of(st.just(10), st.just(10), st.integers(0, 12)))
    cells = draw(
        st.lists(
            st.one_of(NUMBER_TEXT, st.floats(0.01, 2000).map(lambda v: f"{v:.3f}")),
            min_size=n,
            max_size=n,
        )
    )
    return " ".join(cells)


@FAST
@given(st.one_of(lines_text(st.one_of(tiepoint_line(), st.just("# comment"))), RAW_BYTES))
def test_tiepoints(content):
    only_tmmkit_errors("tie points", read_tiepoints, content)


def toml_value():
    return st.one_of(
        st.integers(-(10**20), 10**20).map(str),
        st.floats(allow_nan=True, allow_infinity=True).map(
            lambda v: (
                "nan"
                if v != v
                else ("inf" if v == float("inf") else "-inf" if v == float("-inf") else repr(v))
            )
        ),
        st.sampled_from(
            [
                '"brown"',
                '"fisheye"',
                '"x"',
                "true",
                "false",
                "[1, 2]",
                "[]",
                '"12"',
                "{}",
                "{ k1 = 0.1 }",
                "1979-05-27",
                '"./g.csv"',
                '["ctrv"]',
                "[[1, 2]]",
                "[[0, 10], [20, 30]]",
                "[[5, 1]]",
                "[0.5, 0.1]",
            ]
        ),
    )


CAMERA_KEYS = [
    "width",
    "height",
    "focal_px",
    "cx",
    "cy",
    "model",
    "focal_y_px",
    "pixel_size_mm",
    "k1",
    "k2",
    "k3",
    "k4",
    "p1",
    "p2",
    "distortion",
    "other",
]


@st.composite
def camera_toml(draw):
    keys = draw(st.lists(st.sampled_from(CAMERA_KEYS), max_size=9, unique=True))
    head = draw(st.sampled_from(["[camera]", "[camera]", "[camera]", "[cam]", "", "camera = 1"]))
    base = {"width": "1920", "height": "1080", "focal_px": "1400.0", "cx": "960.0", "cy": "540.0"}
    kv = dict(base) if draw(st.booleans()) else {}
    for k in keys:
        kv[k] = draw(toml_value())
    text = head + "\n" + "\n".join(f"{k} = {v}" for k, v in kv.items()) + "\n"
    if draw(st.booleans()):
        text += "[camera.distortion]\n" + "\n".join(
            f"{k} = {draw(toml_value())}"
            for k in draw(
                st.lists(
                    st.sampled_from(["k1", "k2", "k3", "k4", "p1", "p2", "q"]),
                    max_size=3,
                    unique=True,
                )
            )
        )
    return text


@FAST
@given(st.one_of(camera_toml(), RAW_BYTES))
def test_camera_toml(content):
    import numpy as np

    def read(p):
        cam = read_camera_toml(p)
        cam.pixel_to_image(np.array([[0.0, 0.0], [cam.width, cam.height], [cam.cx, cam.cy]]))
        return cam

    only_tmmkit_errors("camera TOML", read, content, ".toml")


FUSION_KEYS = [
    "gnss",
    "odometer",
    "reference",
    "crs",
    "origin",
    "model",
    "filter",
    "smooth",
    "imm_models",
    "imm_switch",
    "n_particles",
    "seed",
    "gnss_method",
    "gnss_sigma",
    "robust_update",
    "huber_k",
    "tight",
    "outages",
    "simulate_outages",
    "outage_length",
    "lever_gnss",
    "odometer_gain",
    "resample",
    "out",
    "unknown",
    "fusion",
]


@st.composite
def fusion_toml(draw):
    keys = draw(st.lists(st.sampled_from(FUSION_KEYS), max_size=6, unique=True))
    head = draw(st.sampled_from(["", "[fusion]", "[other]"]))
    return head + "\n" + "\n".join(f"{k} = {draw(toml_value())}" for k in keys) + "\n"


@FAST
@given(st.one_of(fusion_toml(), RAW_BYTES))
def test_fusion_toml(content):
    only_tmmkit_errors("fusion TOML", load_config, content, ".toml")


# ---- larger runs (make test-slow) -----------------------------------------------------------
@pytest.mark.slow
@SLOW
@given(st.one_of(CSV_TEXT, SMARTLOC_TEXT, NMEA_TEXT, gpx_text()))
def test_every_track_reader_slow(content):
    def read(p):
        return read_track(p, crs="local", origin=(52.5, 13.4, 40.0))

    only_tmmkit_errors("any track (slow)", read, content)
