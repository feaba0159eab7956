"""LocalFrame and Trajectory: frame conversions against pyproj, interpolation, lever arms."""

from __future__ import annotations

import numpy as np
import pytest
from pyproj import Transformer

from tmmkit.errors import InputError
from tmmkit.io.trajectory import LocalFrame, Trajectory

ORIGIN = (52.5045701, 13.3736628, 76.0)


def test_enu_frame_matches_pyproj_topocentric():
    rng = np.random.default_rng(3)
    lat = ORIGIN[0] + rng.uniform(-0.02, 0.02, 50)
    lon = ORIGIN[1] + rng.uniform(-0.03, 0.03, 50)
    h = rng.uniform(30, 200, 50)
    f = LocalFrame.enu(*ORIGIN)
    e, n, u = f.from_geodetic(lat, lon, h)
    # Independent: PROJ's geodetic -> geocentric -> topocentric pipeline.
    pipe = Transformer.from_pipeline(
        "+proj=pipeline +step +proj=axisswap +order=2,1 +step +proj=unitconvert +xy_in=deg "
        "+xy_out=rad +step +proj=cart +ellps=WGS84 +step +proj=topocentric +ellps=WGS84 "
        f"+lat_0={ORIGIN[0]} +lon_0={ORIGIN[1]} +h_0={ORIGIN[2]}"
    )
    pe, pn, pu = pipe.transform(lat, lon, h)
    np.testing.assert_allclose(e, pe, atol=1e-6)
    np.testing.assert_allclose(n, pn, atol=1e-6)
    np.testing.assert_allclose(u, pu, atol=1e-6)
    la, lo, hh = f.to_geodetic(e, n, u)
    np.testing.assert_allclose(la, lat, atol=1e-11)
    np.testing.assert_allclose(lo, lon, atol=1e-11)
    np.testing.assert_allclose(hh, h, atol=1e-6)
    xyz = f.to_ecef(e, n, u)
    e2, n2, u2 = f.from_ecef(xyz)
    np.testing.assert_allclose(np.c_[e2, n2, u2], np.c_[e, n, u], atol=1e-7)


def test_projected_frame_utm_zone_and_values():
    f = LocalFrame.utm_for(52.5, 13.37)
    assert f.epsg == 32633 and f.name == "EPSG:32633"
    assert LocalFrame.utm_for(-33.9, 18.4).epsg == 32734
    e, n, u = f.from_geodetic(52.5, 13.37, 40.0)
    ref = Transformer.from_crs("EPSG:4326", "EPSG:32633", always_xy=True).transform(13.37, 52.5)
    assert e == pytest.approx(ref[0], abs=1e-6) and n == pytest.approx(ref[1], abs=1e-6)
    assert u == 40.0
    lat, lon, _h = f.to_geodetic(e, n, u)
    assert lat == pytest.approx(52.5, abs=1e-10) and lon == pytest.approx(13.37, abs=1e-10)
    assert LocalFrame.from_crs_name("EPSG:32633") == f
    assert LocalFrame.from_crs_name("local", ORIGIN).kind == "enu"


def test_frame_errors():
    with pytest.raises(InputError, match="origin"):
        LocalFrame.from_crs_name("local")
    with pytest.raises(InputError, match="EPSG"):
        LocalFrame.from_crs_name("utm33")
    with pytest.raises(InputError, match="coordinate reference system"):
        LocalFrame.projected(999999)


def _track(n=11, heading=None):
    t = np.arange(n, dtype=float)
    return Trajectory(
        t=t,
        e=2.0 * t,
        n=-1.0 * t + 3.0,
        u=0.5 * t,
        frame=LocalFrame.enu(*ORIGIN),
        speed=np.full(n, np.hypot(2, 1)),
        heading=heading,
        attrs={"prob_cv": np.linspace(0, 1, n)},
        name="test",
    )


def test_interpolate_linear_and_cubic():
    tr = _track()
    ti = np.array([0.25, 3.5, 9.9, 10.0])
    for kind in ("linear", "cubic"):
        r = tr.interpolate(ti, kind=kind)
        np.testing.assert_allclose(r.e, 2.0 * ti, atol=1e-12)
        np.testing.assert_allclose(r.n, -ti + 3.0, atol=1e-12)
        np.testing.assert_allclose(r.u, 0.5 * ti, atol=1e-12)
        np.testing.assert_allclose(r.attrs["prob_cv"], ti / 10.0, atol=1e-12)
    # The cubic spline reproduces a cubic polynomial exactly (not-a-knot).
    t = np.linspace(0, 10, 21)
    cub = Trajectory(t=t, e=t**3 - 2 * t, n=t**2, frame=LocalFrame.enu(*ORIGIN))
    r = cub.interpolate(ti, kind="cubic")
    np.testing.assert_allclose(r.e, ti**3 - 2 * ti, atol=1e-9)
    with pytest.raises(InputError, match="outside"):
        tr.interpolate([10.5])


def test_interpolate_heading_across_pi():
    tr = _track(n=2, heading=np.array([np.pi - 0.1, -np.pi + 0.1]))
    r = tr.interpolate([0.5])
    assert abs(abs(r.heading[0]) - np.pi) < 1e-9


def test_lever_arm_rotation():
    th = np.array([0.0, np.pi / 2, np.pi, -np.pi / 4])
    tr = Trajectory(
        t=np.arange(4.0), e=np.zeros(4), n=np.zeros(4), frame=LocalFrame.enu(*ORIGIN), heading=th
    )
    la = tr.apply_lever_arm([1.0, 0.5])
    # forward 1 m, left 0.5 m: east/north for heading east, north, west, south-east.
    np.testing.assert_allclose(
        la.e, [1.0, -0.5, -1.0, np.sqrt(0.5) + 0.5 * np.sqrt(0.5)], atol=1e-12
    )
    np.testing.assert_allclose(
        la.n, [0.5, 1.0, -0.5, -np.sqrt(0.5) + 0.5 * np.sqrt(0.5)], atol=1e-12
    )
    with pytest.raises(InputError, match="heading"):
        _track().apply_lever_arm([1.0, 0.0])


def test_slice_take_and_track_derivatives():
    tr = _track()
    s = tr.slice_time(2.0, 5.0)
    np.testing.assert_array_equal(s.t, [2, 3, 4, 5])
    assert s.attrs["prob_cv"].shape == (4,)
    k = tr.take(np.array([5, 1]))
    np.testing.assert_array_equal(k.t, [1, 5])
    np.testing.assert_allclose(tr.heading_from_track(), np.arctan2(-1, 2))
    np.testing.assert_allclose(tr.speed_from_track(), np.hypot(2, 1))


def test_time_must_increase_and_shapes():
    with pytest.raises(InputError, match="epoch 2"):
        Trajectory(t=[0, 1, 1], e=[0, 0, 0], n=[0, 0, 0], frame=LocalFrame.enu(*ORIGIN))
    with pytest.raises(InputError, match="sigma_e has shape"):
        Trajectory(t=[0, 1], e=[0, 0], n=[0, 0], sigma_e=[1, 2, 3], frame=LocalFrame.enu(*ORIGIN))


def test_to_frame_roundtrip():
    tr = _track()
    utm = tr.to_frame(LocalFrame.utm_for(*ORIGIN[:2]))
    back = utm.to_frame(tr.frame)
    np.testing.assert_allclose(back.e, tr.e, atol=1e-6)
    np.testing.assert_allclose(back.n, tr.n, atol=1e-6)
    np.testing.assert_allclose(back.u, tr.u, atol=1e-6)
    # Distances are preserved to the UTM scale factor (0.9996 +- 1e-3 near the zone centre).
    d_enu = np.hypot(*np.diff(tr.xy[[0, -1]], axis=0)[0])
    d_utm = np.hypot(*np.diff(utm.xy[[0, -1]], axis=0)[0])
    assert d_utm / d_enu == pytest.approx(1.0, abs=2e-3)
