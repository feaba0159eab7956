"""GIS outputs of a fusion run: GeoPackage, GeoJSON, KML and CSV, every file written atomically.

Layers, for each named solution (``gnss``, ``gnss_robust``, ``filtered``, ``smoothed``,
``reference``, ...): ``<name>_points`` (one point per epoch) and ``<name>_line`` (one line string).
Geometries are WGS84 longitude, latitude (EPSG:4326; GeoJSON is RFC 7946); point attributes:

- ``time`` [s], ``e``, ``n``, ``u`` [m] in the run's frame, ``lat``, ``lon`` [deg], ``h`` [m];
- ``sigma_e``, ``sigma_n`` [m], ``speed`` [m/s], ``heading`` [rad, from east counter-clockwise]
  and ``course_deg`` [deg, clockwise from north, 0-360: QGIS symbol rotation], when present;
- ``delta2d`` [m], the 2D distance to the reference (from :mod:`tmmkit.fusion.evaluate`; empty
  where the epoch was not compared), when given;
- every numeric per-epoch attribute of the trajectory (e.g. model probabilities).

The GeoPackage goes through pyogrio (GDAL); GeoJSON, KML and CSV are written directly.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np

from tmmkit.errors import InputError
from tmmkit.io.atomic import atomic_open, atomic_path
from tmmkit.io.trajectory import Trajectory

PRIMARY_ORDER = ("smoothed", "filtered", "gnss_robust", "gnss")


def point_attributes(tr: Trajectory, delta2d: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The per-point attribute columns of the module docstring, in a stable order."""
    lat, lon, h = tr.latlon()
    cols: dict[str, np.ndarray] = {"time": tr.t, "e": tr.e, "n": tr.n}
    if tr.u is not None:
        cols["u"] = tr.u
    cols.update(lat=lat, lon=lon)
    if tr.u is not None:
        cols["h"] = h
    for k in ("sigma_e", "sigma_n", "speed", "heading"):
        v = getattr(tr, k)
        if v is not None:
            cols[k] = v
    if tr.heading is not None:
        cols["course_deg"] = np.mod(90.0 - np.degrees(tr.heading), 360.0)
    if delta2d is not None:
        d = np.asarray(delta2d, dtype=float)
        if d.shape != tr.t.shape:
            raise InputError(f"layer {tr.name}: delta2d has shape {d.shape}, expected "
                             f"{tr.t.shape}")
        cols["delta2d"] = d
    for k, v in tr.attrs.items():
        if np.issubdtype(v.dtype, np.number) and k not in cols:
            cols[k] = v.astype(float)
    return cols


def _check_layers(layers: dict[str, Trajectory]) -> None:
    if not layers:
        raise InputError("GIS output: no layer to write")
    for name, tr in layers.items():
        if not name.replace("_", "").isalnum():
            raise InputError(f"GIS output: layer name {name!r} must be letters, digits and _")
        if len(tr) == 0:
            raise InputError(f"GIS output: layer {name!r} has no epoch")


def write_geopackage(path: str | os.PathLike[str], layers: dict[str, Trajectory],
                     errors: dict[str, np.ndarray] | None = None) -> Path:
    """``path`` (e.g. ``trajectory.gpkg``) with ``<name>_points`` and ``<name>_line`` layers."""
    import shapely
    from pyogrio.raw import write

    _check_layers(layers)
    errors = errors or {}
    target = Path(path)
    with atomic_path(target) as tmp:
        tmp.unlink()
        for name, tr in layers.items():
            cols = point_attributes(tr, errors.get(name))
            pts = shapely.to_wkb(shapely.points(cols["lon"], cols["lat"]))
            write(tmp, pts, list(cols.values()), list(cols.keys()), layer=f"{name}_points",
                  driver="GPKG", geometry_type="Point", crs="EPSG:4326")
            line = _line_geometry(cols["lon"], cols["lat"])
            fields, data = _line_fields(name, tr, errors.get(name))
            write(tmp, shapely.to_wkb(np.array([line], dtype=object)), data, fields,
                  layer=f"{name}_line", driver="GPKG", geometry_type="LineString",
                  crs="EPSG:4326")
    return target


def _line_geometry(lon: np.ndarray, lat: np.ndarray):
    import shapely

    xy = np.column_stack([lon, lat])
    if xy.shape[0] == 1:
        xy = np.vstack([xy, xy])
    return shapely.linestrings(xy)


def _line_fields(name: str, tr: Trajectory, delta2d: np.ndarray | None):
    length = float(np.sum(np.hypot(np.diff(tr.e), np.diff(tr.n))))
    fields = ["name", "n_epochs", "t_start", "t_end", "length_m"]
    data = [np.array([name], dtype=object), np.array([len(tr)]), np.array([tr.t[0]]),
            np.array([tr.t[-1]]), np.array([length])]
    if delta2d is not None and np.any(np.isfinite(delta2d)):
        fields.append("delta2d_mean")
        data.append(np.array([float(np.nanmean(delta2d))]))
    return fields, data


_KML_COLOURS = ("ff0000ff", "ffff0000", "ff00aa00", "ff00a5ff", "ffff00ff", "ffffff00")
"""KML aabbggrr line colours, cycled over the layers."""


def write_kml(path: str | os.PathLike[str], layers: dict[str, Trajectory],
              errors: dict[str, np.ndarray] | None = None, points: bool = True) -> Path:
    """``path`` (e.g. ``trajectory.kml``, KML 2.2): one folder per layer with its line and, if
    ``points``, a placemark per epoch with the point attributes as ExtendedData."""
    from xml.sax.saxutils import escape

    _check_layers(layers)
    errors = errors or {}
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           '<kml xmlns="http://www.opengis.net/kml/2.2"><Document><name>tmmkit trajectory</name>']
    for j in range(len(layers)):
        out.append(f'<Style id="s{j}"><LineStyle><color>{_KML_COLOURS[j % len(_KML_COLOURS)]}'
                   '</color><width>3</width></LineStyle><IconStyle><scale>0.4</scale>'
                   "</IconStyle></Style>")
    for j, (name, tr) in enumerate(layers.items()):
        cols = point_attributes(tr, errors.get(name))
        xyz = " ".join(f"{x:.9f},{y:.9f}" for x, y in zip(cols["lon"], cols["lat"], strict=True))
        out.append(f"<Folder><name>{escape(name)}</name><Placemark><name>{escape(name)}_line"
                   f"</name><styleUrl>#s{j}</styleUrl><LineString><tessellate>1</tessellate>"
                   f"<coordinates>{xyz}</coordinates></LineString></Placemark>")
        if points:
            keys = list(cols)
            table = np.column_stack([cols[k] for k in keys])
            out.append(f"<Folder><name>{escape(name)}_points</name>")
            for i, row in enumerate(table):
                data = "".join(f'<Data name="{k}"><value>{"" if not np.isfinite(v) else f"{v:.10g}"}'
                               "</value></Data>" for k, v in zip(keys, row, strict=True))
                out.append(f"<Placemark><name>{i}</name><styleUrl>#s{j}</styleUrl>"
                           f"<ExtendedData>{data}</ExtendedData><Point><coordinates>"
                           f'{cols["lon"][i]:.9f},{cols["lat"][i]:.9f}</coordinates></Point>'
                           "</Placemark>")
            out.append("</Folder>")
        out.append("</Folder>")
    out.append("</Document></kml>\n")
    with atomic_open(path, "w", encoding="utf-8") as fh:
        fh.write("\n".join(out))
    return Path(path)


def _num(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None


def geojson_dict(layers: dict[str, Trajectory], errors: dict[str, np.ndarray] | None = None,
                 points: bool = True) -> dict:
    """A GeoJSON FeatureCollection (RFC 7946, lon/lat): a LineString per layer and, if
    ``points``, a Point per epoch; every feature has a ``layer`` property."""
    _check_layers(layers)
    errors = errors or {}
    feats = []
    for name, tr in layers.items():
        cols = point_attributes(tr, errors.get(name))
        coords = np.round(np.column_stack([cols["lon"], cols["lat"]]), 9).tolist()
        fields, data = _line_fields(name, tr, errors.get(name))
        props = {"layer": name, "kind": "line"}
        props.update({f: (d[0] if isinstance(d[0], str) else _num(d[0]))
                      for f, d in zip(fields, data, strict=True)})
        feats.append({"type": "Feature", "properties": props,
                      "geometry": {"type": "LineString", "coordinates": coords}})
        if not points:
            continue
        keys = list(cols)
        table = np.column_stack([cols[k] for k in keys])
        for row, xy in zip(table, coords, strict=True):
            p = {"layer": name, "kind": "point"}
            p.update({k: _num(v) for k, v in zip(keys, row, strict=True)})
            feats.append({"type": "Feature", "properties": p,
                          "geometry": {"type": "Point", "coordinates": xy}})
    return {"type": "FeatureCollection", "features": feats}


def write_geojson(path: str | os.PathLike[str], layers: dict[str, Trajectory],
                  errors: dict[str, np.ndarray] | None = None) -> Path:
    """``path`` (e.g. ``trajectory.geojson``): :func:`geojson_dict`, written atomically."""
    doc = geojson_dict(layers, errors)
    with atomic_open(path, "w", encoding="utf-8") as fh:
        json.dump(doc, fh, separators=(",", ":"), allow_nan=False)
    return Path(path)


def write_csv(path: str | os.PathLike[str], tr: Trajectory,
              delta2d: np.ndarray | None = None) -> Path:
    """``path`` (e.g. ``trajectory.csv``): one row per epoch, the point attributes as columns
    (``time, e, n, [u,] lat, lon, [h,] ...``): readable back as a generic CSV track."""
    cols = point_attributes(tr, delta2d)
    keys = list(cols)
    table = np.column_stack([cols[k] for k in keys])
    digits = {"lat": ".10f", "lon": ".10f", "time": ".6f"}
    with atomic_open(path, "w", encoding="utf-8", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(keys)
        for row in table:
            w.writerow(["" if not np.isfinite(v) else format(v, digits.get(k, ".4f"))
                        for k, v in zip(keys, row, strict=True)])
    return Path(path)


def primary_layer(layers: dict[str, Trajectory]) -> str:
    """The layer written to ``trajectory.csv``: smoothed, else filtered, else robust GNSS, else
    GNSS, else the first one."""
    for k in PRIMARY_ORDER:
        if k in layers:
            return k
    return next(iter(layers))


def write_all(out_dir: str | os.PathLike[str], layers: dict[str, Trajectory],
              errors: dict[str, np.ndarray] | None = None, stem: str = "trajectory"
              ) -> dict[str, Path]:
    """``<stem>.gpkg``, ``<stem>.geojson``, ``<stem>.kml`` and ``<stem>.csv`` (the primary
    layer) in ``out_dir``; returns their paths by kind."""
    d = Path(out_dir)
    errors = errors or {}
    prim = primary_layer(layers)
    return {
        "gpkg": write_geopackage(d / f"{stem}.gpkg", layers, errors),
        "geojson": write_geojson(d / f"{stem}.geojson", layers, errors),
        "kml": write_kml(d / f"{stem}.kml", layers, errors),
        "csv": write_csv(d / f"{stem}.csv", layers[prim], errors.get(prim)),
    }
