"""Format detection and the readers: smartLoc ground truth, generic CSV, ECEF CSV, NMEA, GPX;
bad input names the file and line."""

from __future__ import annotations

import datetime as dt

import numpy as np
import pytest

from tmmkit.errors import InputError
from tmmkit.frames.geodetic import geodetic_to_ecef
from tmmkit.io.formats import detect_format, read_track
from tmmkit.io.nmea import checksum_ok
from tmmkit.io.smartloc import read_smartloc
from tmmkit.io.trajectory import LocalFrame

# The classic NMEA examples (NMEA 0183 reference texts), with their published checksums.
GGA = "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47"
RMC = "$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A"

GPX = """<?xml version="1.0" encoding="UTF-8"?>
<gpx version="1.1" creator="test" xmlns="http://www.topografix.com/GPX/1/1">
 <trk><name>t</name><trkseg>
  <trkpt lat="52.5000000" lon="13.3700000"><ele>40.0</ele><time>2024-05-01T10:00:00Z</time></trkpt>
  <trkpt lat="52.5001000" lon="13.3701000"><ele>40.5</ele><time>2024-05-01T10:00:01Z</time></trkpt>
  <trkpt lat="52.5002000" lon="13.3702000"><ele>41.0</ele><time>2024-05-01T10:00:02.5Z</time></trkpt>
 </trkseg></trk>
</gpx>
"""


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_detect_every_format(tmp_path, shared_data):
    d = shared_data / "smartloc-berlin-potsdamer-platz"
    assert detect_format(d / "Berlin_Potsdamer_Platz_GT.txt") == "smartloc"
    assert detect_format(d / "Berlin_Potsdamer_Platz_Input.txt") == "smartloc"
    assert detect_format(_write(tmp_path, "a.txt", "time,lat,lon\n0,52,13\n")) == "csv"
    assert detect_format(_write(tmp_path, "b.dat", "time, e, n\n0,1,2\n")) == "csv"
    assert detect_format(_write(tmp_path, "c", "time,x,y,z\n0,1,2,3\n")) == "ecef-csv"
    assert detect_format(_write(tmp_path, "d.csv", "time,speed\n0,1\n")) == "odometer-csv"
    assert detect_format(_write(tmp_path, "e.csv", "time,pulses\n0,1\n")) == "odometer-csv"
    assert detect_format(_write(tmp_path, "f.log", GGA + "\n")) == "nmea"
    assert detect_format(_write(tmp_path, "g.xml", GPX)) == "gpx"


def test_unknown_format_names_file_and_line(tmp_path):
    p = _write(tmp_path, "mystery.txt", "hello world\n1 2 3\n")
    with pytest.raises(InputError, match=r"mystery\.txt, line 1: unknown format.*--format"):
        detect_format(p)
    b = tmp_path / "bin.dat"
    b.write_bytes(b"\x00\x01\x02")
    with pytest.raises(InputError, match="binary"):
        detect_format(b)
    with pytest.raises(InputError, match="unknown 'kml'"):
        read_track(p, format="kml")


def test_smartloc_ground_truth(shared_data):
    p = shared_data / "smartloc-berlin-potsdamer-platz" / "Berlin_Potsdamer_Platz_GT.txt"
    tr = read_track(p)
    raw = read_smartloc(p)
    assert len(tr) == raw.truth_t.size == 1372
    np.testing.assert_allclose(tr.ecef(), raw.truth_ecef, atol=1e-6)
    assert tr.frame.kind == "enu" and tr.e[0] == pytest.approx(0, abs=1e-9)
    inp = shared_data / "smartloc-berlin-potsdamer-platz" / "Berlin_Potsdamer_Platz_Input.txt"
    with pytest.raises(InputError, match="pseudoranges"):
        read_track(inp)


def test_csv_latlon_en_and_ecef(tmp_path):
    lat = np.array([52.5, 52.5001, 52.5003])
    lon = np.array([13.37, 13.3702, 13.3705])
    h = np.array([40.0, 41.0, 42.0])
    rows = "\n".join(
        f"{i},{a:.10f},{b:.10f},{c},{0.5 + i},{0.7}"
        for i, (a, b, c) in enumerate(zip(lat, lon, h, strict=True))
    )
    p = _write(tmp_path, "ll.csv", "time,lat,lon,h,sigma_e,sigma_n\n" + rows + "\n")
    tr = read_track(p)
    np.testing.assert_allclose(tr.latlon()[0], lat, atol=1e-11)
    np.testing.assert_allclose(tr.sigma_e, [0.5, 1.5, 2.5])
    frame = LocalFrame.utm_for(52.5, 13.37)
    e, n, _ = frame.from_geodetic(lat, lon)
    rows = "\n".join(f"{i},{a:.4f},{b:.4f}" for i, (a, b) in enumerate(zip(e, n, strict=True)))
    q = _write(tmp_path, "en.csv", "time,e,n\n" + rows + "\n")
    with pytest.raises(InputError, match=r"en\.csv, line 1: columns e, n need a coordinate"):
        read_track(q)
    tq = read_track(q, crs="32633")
    assert tq.frame == frame
    # Converted into the frame of the lat/lon track: the same points to the 0.1 mm rounding
    # plus the tilt of the plumb line over 34 m (5e-6 rad) times the 40 m height the e, n file
    # lacks (0.2 mm).
    tq2 = read_track(q, crs=32633, frame=tr.frame)
    np.testing.assert_allclose(tq2.e, tr.e, atol=4e-4)
    np.testing.assert_allclose(tq2.n, tr.n, atol=4e-4)
    xyz = geodetic_to_ecef(lat, lon, h)
    rows = "\n".join(f"{i},{x:.4f},{y:.4f},{z:.4f}" for i, (x, y, z) in enumerate(xyz))
    r = _write(tmp_path, "ecef.csv", "time,x,y,z\n" + rows + "\n")
    tr3 = read_track(r, frame=tr.frame)
    np.testing.assert_allclose(tr3.e, tr.e, atol=2e-4)
    np.testing.assert_allclose(tr3.u, tr.u, atol=2e-4)


def test_csv_bad_input(tmp_path):
    p = _write(tmp_path, "back.csv", "time,lat,lon\n0,52,13\n1,52,13\n0.5,52,13\n")
    with pytest.raises(InputError, match=r"back\.csv, line 4: time 0\.5 s does not increase"):
        read_track(p)
    p = _write(tmp_path, "miss.csv", "time,lat,height\n0,52,13\n")
    with pytest.raises(InputError, match=r"miss\.csv, line 1: .*needs the column\(s\) lon"):
        read_track(p, format="csv")
    p = _write(tmp_path, "ll.csv", "time,lat,lon\n0,52,13\n")
    with pytest.raises(InputError, match=r"ll\.csv, line 1: --format ecef-csv needs"):
        read_track(p, format="ecef-csv")
    p = _write(tmp_path, "nopos.csv", "time,foo\n0,1\n")
    with pytest.raises(InputError, match="no position columns"):
        read_track(p, format="csv")
    p = _write(tmp_path, "cell.csv", "time,lat,lon\n0,52,13\n1,abc,13\n")
    with pytest.raises(InputError, match=r"cell\.csv, line 3, column 'lat'"):
        read_track(p)
    p = _write(tmp_path, "ecef.csv", "time,x,y,z\n0,100,200,300\n")
    with pytest.raises(InputError, match=r"line 2: .*not WGS84 ECEF"):
        read_track(p)


def test_nmea_classic_sentences(tmp_path):
    assert checksum_ok(GGA) and checksum_ok(RMC)
    assert not checksum_ok(GGA[:-2] + "48")
    p = _write(tmp_path, "fix.nmea", GGA + "\n" + RMC + "\n")
    tr = read_track(p)
    lat, lon, h = tr.latlon()
    assert lat[0] == pytest.approx(48 + 7.038 / 60, abs=1e-9)
    assert lon[0] == pytest.approx(11 + 31.0 / 60, abs=1e-9)
    assert h[0] == pytest.approx(545.4 + 46.9, abs=1e-6)
    assert tr.speed[0] == pytest.approx(22.4 * 1852 / 3600, abs=1e-9)
    assert tr.heading[0] == pytest.approx(np.radians(90 - 84.4), abs=1e-12)
    t0 = dt.datetime(1994, 3, 23, 12, 35, 19, tzinfo=dt.UTC).timestamp()
    assert tr.t[0] == pytest.approx(t0)
    assert tr.meta["time_base"] == "POSIX UTC seconds"
    assert tr.attrs["nsat"][0] == 8 and tr.attrs["hdop"][0] == pytest.approx(0.9)


def test_nmea_bad_checksum_and_time(tmp_path):
    p = _write(tmp_path, "bad.nmea", GGA + "\n" + GGA[:-2] + "00\n")
    with pytest.raises(InputError, match=r"bad\.nmea, line 2: missing or wrong NMEA checksum"):
        read_track(p)
    later = "$GPGGA,123520,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"
    cs = 0
    for c in later[1:]:
        cs ^= ord(c)
    later += f"*{cs:02X}"
    p = _write(tmp_path, "back.nmea", later + "\n" + GGA + "\n")
    with pytest.raises(InputError, match=r"back\.nmea, line 2: time 123519 goes backwards"):
        read_track(p)


def test_gpx(tmp_path):
    p = _write(tmp_path, "t.gpx", GPX)
    tr = read_track(p)
    t0 = dt.datetime(2024, 5, 1, 10, tzinfo=dt.UTC).timestamp()
    np.testing.assert_allclose(tr.t - t0, [0, 1, 2.5])
    np.testing.assert_allclose(tr.latlon()[0], [52.5, 52.5001, 52.5002], atol=1e-11)
    np.testing.assert_allclose(tr.u, [0.0, 0.5, 1.0], atol=1e-3)
    bad = GPX.replace("2024-05-01T10:00:02.5Z", "2024-05-01T09:59:00Z")
    p = _write(tmp_path, "back.gpx", bad)
    with pytest.raises(InputError, match=r"back\.gpx, line 6: time .* does not increase"):
        read_track(p)
