"""A simulated vehicle with known truth, written to the generic file formats (shared by the
reader tests and the fusion pipeline tests).

The reference point of the vehicle at 1 kHz: straight at 8 m/s, a left turn at 0.2 rad/s, a stop
(decelerate, wait, accelerate), a right turn. GNSS at 1 Hz at the antenna (lever arm
``LEVER_GNSS``) in lat/lon, UTM and local CSV; an ECEF reference at 10 Hz at ``LEVER_REF``; an
odometer at 50 Hz (speed, yaw rate) and as pulses per 0.1 s.
"""

from __future__ import annotations

import numpy as np

from tmmkit.io.trajectory import LocalFrame

ORIGIN = (45.0625, 7.6784, 240.0)  # Turin, the thesis's survey area
FRAME = LocalFrame.enu(*ORIGIN)
LEVER_GNSS = np.array([0.80, 0.30])  # body (forward, left) [m] of the antenna
LEVER_REF = np.array([-0.50, 0.00])  # body (forward, left) [m] of the reference (INS) point
GAIN = 135.90  # [pulses/m], Tab 15


def simulate():
    """Reference point of the vehicle at 1 kHz: straight at 8 m/s, a left turn at 0.2 rad/s,
    a stop (decelerate, wait, accelerate), a right turn. Speed is piecewise linear in time with
    its kinks on whole seconds; heading from east counter-clockwise."""
    t = np.arange(0.0, 60.0 + 1e-9, 0.001)
    v = np.interp(t, [0, 20, 30, 35, 40, 45, 60], [8, 8, 8, 0, 0, 6, 6])
    w = np.interp(t, [0, 20, 20.001, 30, 30.001, 48, 48.001, 55, 55.001, 60],
                  [0, 0, 0.2, 0.2, 0, 0, -0.15, -0.15, 0, 0])
    dt = np.diff(t)
    th = np.radians(30.0) + np.concatenate([[0], np.cumsum(0.5 * (w[1:] + w[:-1]) * dt)])
    ve, vn = v * np.cos(th), v * np.sin(th)
    e = 100.0 + np.concatenate([[0], np.cumsum(0.5 * (ve[1:] + ve[:-1]) * dt)])
    n = -50.0 + np.concatenate([[0], np.cumsum(0.5 * (vn[1:] + vn[:-1]) * dt)])
    u = 2.0 + 0.01 * e
    return t, e, n, u, th, v, w


def _at(sim, step):
    t, e, n, u, th, v, w = sim
    k = slice(None, None, step)
    return t[k], e[k], n[k], u[k], th[k], v[k], w[k]


def _lever(e, n, th, la):
    c, s = np.cos(th), np.sin(th)
    return e + c * la[0] - s * la[1], n + s * la[0] + c * la[1]


def write_drive(d):
    """Write the simulated drive's files into folder ``d``; returns (d, truth at the GNSS epochs)."""
    sim = simulate()
    tg, eg, ng, ug, thg, vg, _wg = _at(sim, 1000)  # GNSS at 1 Hz
    ea, na = _lever(eg, ng, thg, LEVER_GNSS)
    lat, lon, h = FRAME.to_geodetic(ea, na, ug)
    rows = [f"{a:.3f},{b:.10f},{c:.10f},{x:.4f},1.5,1.5" for a, b, c, x in
            zip(tg, lat, lon, h, strict=True)]
    (d / "gnss_ll.csv").write_text("time,lat,lon,h,sigma_e,sigma_n\n" + "\n".join(rows) + "\n")
    utm = LocalFrame.projected(32632)
    ue, un, _ = utm.from_geodetic(lat, lon, h)
    rows = [f"{a:.3f},{b:.4f},{c:.4f},{x:.4f}" for a, b, c, x in zip(tg, ue, un, h, strict=True)]
    (d / "gnss_utm.csv").write_text("time,e,n,u\n" + "\n".join(rows) + "\n")
    rows = [f"{a:.3f},{b:.4f},{c:.4f},{x:.4f}" for a, b, c, x in zip(tg, ea, na, ug, strict=True)]
    (d / "gnss_local.csv").write_text("time,e,n,u\n" + "\n".join(rows) + "\n")
    tr, er, nr, ur, thr, _, _ = _at(sim, 100)  # reference at 10 Hz, ECEF
    er, nr = _lever(er, nr, thr, LEVER_REF)
    xyz = FRAME.to_ecef(er, nr, ur)
    rows = [f"{a:.3f},{x:.4f},{y:.4f},{z:.4f}" for a, (x, y, z) in zip(tr, xyz, strict=True)]
    (d / "reference.csv").write_text("time,x,y,z\n" + "\n".join(rows) + "\n")
    to, _, _, _, _, vo, wo = _at(sim, 20)  # odometer at 50 Hz
    rows = [f"{a:.3f},{b:.9f},{c:.9f}" for a, b, c in zip(to, vo, wo, strict=True)]
    (d / "odometer.csv").write_text("time,speed,yaw_rate\n" + "\n".join(rows) + "\n")
    # Pulses per 0.1 s interval: distance travelled (trapezoid at 1 kHz) times the gain.
    t, _, _, _, _, v, _ = sim
    s = np.concatenate([[0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])[::100]
    pulses = np.concatenate([[0.0], np.diff(s) * GAIN])
    rows = [f"{a:.3f},{b:.9f}" for a, b in zip(t[::100], pulses, strict=True)]
    (d / "pulses.csv").write_text("time,pulses\n" + "\n".join(rows) + "\n")
    truth = dict(t=tg, e=ea, n=na, u=ug, heading=thg, speed=vg)
    return d, truth


