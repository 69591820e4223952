"""Stations and routes as GeoJSON FeatureCollections for QGIS (RFC 7946).

Coordinates are ``[lon, lat, h_ellps_m]`` (longitude first, WGS84, ellipsoidal height
in metres); no ``crs`` member (RFC 7946 drops it: WGS84 is implied). Stations: one
Point per shot with its table columns as properties; route: one LineString per sortie
through its waypoints in flight order. These files are for viewing, not flying, so no
safety check gates them.
"""

from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..errors import FileFormatError, FileReadError, ParameterError, TableError
from ..georef import georeference, waypoints_of
from ..tables import STATIONS, validate
from ._atomic import write_files_atomically

__all__ = ["stations_geojson", "route_geojson", "write_geojson", "read_geojson"]

_NAME_OK = re.compile(r"^[\w\-. ]+$")
_PROPS = ("shot_id", "waypoint_id", "surface_id", "surface_kind", "line", "station", "shot", "pitch_deg",
          "heading_deg", "h_ellps_m", "distance_m", "gsd_m", "sortie", "order")
#: property names as written: ``order`` is an SQL reserved word that breaks OGR attribute
#: filters in QGIS (``"order" > 3`` needs quoting there), so it goes out as ``flight_order``
_AS_WRITTEN = {"order": "flight_order"}


def _jsonable(v: Any) -> Any:
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating, float)):
        return None if not math.isfinite(float(v)) else round(float(v), 6)
    if isinstance(v, (np.bool_,)):
        return bool(v)
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return None
    return v if isinstance(v, (int, str, bool)) else str(v)


def _geo(stations: pd.DataFrame, frame: Any) -> pd.DataFrame:
    validate(stations, STATIONS, where="stations")
    if len(stations) == 0:
        raise TableError("stations table (stations) is empty")
    return georeference(stations, frame)


def _sort(geo: pd.DataFrame) -> pd.DataFrame:
    keys = [k for k in ("sortie", "order") if k in geo.columns]
    return geo.sort_values(keys, kind="stable") if keys else geo


def stations_geojson(stations: pd.DataFrame, frame: Any) -> dict:
    """Stations as a FeatureCollection of Points (one per shot), sorted by sortie/order.

    Examples
    --------
    >>> from heritage_survey.frame import LocalFrame
    >>> from heritage_survey.georef import _example_stations
    >>> fc = stations_geojson(_example_stations(), LocalFrame.from_enu(114.3024, 30.5446, 60.0))
    >>> fc["type"], len(fc["features"]), [round(c, 3) for c in fc["features"][0]["geometry"]["coordinates"][2:]]
    ('FeatureCollection', 4, [90.0])
    """
    geo = _sort(_geo(stations, frame))
    feats = []
    for _, r in geo.iterrows():
        props = {_AS_WRITTEN.get(k, k): _jsonable(r[k]) for k in _PROPS if k in geo.columns}
        feats.append({
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": [round(float(r.lon), 10), round(float(r.lat), 10),
                                                          round(float(r.h_ellps_m), 4)]},
            "properties": props,
        })
    return {"type": "FeatureCollection", "features": feats}


def route_geojson(stations: pd.DataFrame, frame: Any) -> dict:
    """The route: one LineString per sortie through its waypoints in flight order."""
    geo = _sort(_geo(stations, frame))
    sortie = geo["sortie"].to_numpy() if "sortie" in geo.columns else np.zeros(len(geo), int)
    feats = []
    for k in sorted(set(sortie.tolist())):
        part = geo[sortie == k].reset_index(drop=True)
        w = waypoints_of(part)
        coords = [[round(float(a), 10), round(float(b), 10), round(float(c), 4)]
                  for a, b, c in zip(w.lon, w.lat, w.h_ellps_m)]
        if len(coords) == 1:
            coords = coords * 2
        xyz = w[["x_m", "y_m", "z_m"]].to_numpy(float)
        length = float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum()) if len(xyz) > 1 else 0.0
        feats.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": coords},
                      "properties": {"sortie": int(k), "n_waypoints": int(len(w)),
                                     "n_shots": int(w.n_shots.sum()), "length_m": round(length, 3)}})
    return {"type": "FeatureCollection", "features": feats}


def write_geojson(stations: pd.DataFrame, frame: Any, out_dir: str | os.PathLike, *, name: str) -> list[Path]:
    """Write ``{name}_stations.geojson`` and ``{name}_route.geojson`` atomically; return both paths."""
    if not isinstance(name, str) or not _NAME_OK.match(name) or name.strip(". ") == "":
        raise ParameterError("name", name, "a name of letters, digits, spaces, '-', '_', '.' (no folders)")
    out = Path(out_dir)
    docs = {out / f"{name}_stations.geojson": stations_geojson(stations, frame),
            out / f"{name}_route.geojson": route_geojson(stations, frame)}
    return write_files_atomically({p: json.dumps(d, indent=1, allow_nan=False).encode("utf-8") for p, d in docs.items()})


def read_geojson(path: str | os.PathLike) -> pd.DataFrame:
    """A GeoJSON FeatureCollection of Points back into a table: ``lon, lat, h_m`` (the
    third coordinate, NaN when absent) plus the properties (``flight_order`` read back as
    the stations table's ``order``)."""
    src = str(path)
    try:
        d = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FileReadError(src, "no such file") from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise FileFormatError(src, f"not JSON ({exc})") from None
    if not isinstance(d, dict) or d.get("type") != "FeatureCollection" or not isinstance(d.get("features"), list):
        raise FileFormatError(src, "not a GeoJSON FeatureCollection")
    rows = []
    for i, f in enumerate(d["features"]):
        g = (f or {}).get("geometry") or {}
        if g.get("type") != "Point":
            continue
        c = g.get("coordinates") or []
        if len(c) < 2:
            raise FileFormatError(src, f"feature {i}: Point coordinates {c!r} need [lon, lat(, h)]")
        props = {({v: k for k, v in _AS_WRITTEN.items()}).get(k, k): v for k, v in (f.get("properties") or {}).items()}
        rows.append(dict(lon=float(c[0]), lat=float(c[1]), h_m=float(c[2]) if len(c) > 2 else np.nan, **props))
    return pd.DataFrame(rows)
