"""GeoJSON for QGIS: RFC 7946 order, no crs member, round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest

from heritage_survey.errors import TableError
from heritage_survey.georef import georeference
from heritage_survey.io.geojson import read_geojson, route_geojson, write_geojson

from conftest import LAT0, LON0, assert_georef_close, frame, ring_stations


def test_round_trip_and_rfc7946(tmp_path):
    s = ring_stations(sorties=2)
    g = georeference(s, frame())
    pst, proute = write_geojson(s, frame(), tmp_path, name="ring")
    d = json.loads(pst.read_text())
    assert d["type"] == "FeatureCollection" and "crs" not in d
    lon, lat, h = d["features"][0]["geometry"]["coordinates"]
    assert abs(lon - LON0) < 0.01 and abs(lat - LAT0) < 0.01  # longitude first
    t = read_geojson(pst)
    assert sorted(t.shot_id) == sorted(s.shot_id)
    m = g.set_index("shot_id").loc[t.shot_id]
    assert_georef_close(t, m)
    np.testing.assert_allclose(t.h_m, m.h_ellps_m, atol=0.01)
    r = json.loads(proute.read_text())
    assert [f["geometry"]["type"] for f in r["features"]] == ["LineString", "LineString"]
    assert [f["properties"]["n_waypoints"] for f in r["features"]] == [6, 6]


def test_nan_gsd_is_null_and_bad_table(tmp_path):
    s = ring_stations(3)
    s.loc[0, "gsd_m"] = np.nan
    (pst, _) = write_geojson(s, frame(), tmp_path, name="x")
    assert "NaN" not in pst.read_text()
    with pytest.raises(TableError):
        route_geojson(s.drop(columns="z_m"), frame())


def test_flight_order_property_is_no_sql_reserved_word(tmp_path):
    """``order`` breaks OGR attribute filters in QGIS: the property is ``flight_order``,
    and reads back as the stations table's ``order``."""
    from heritage_survey.io.geojson import stations_geojson
    from heritage_survey.plan.route import RouteParams, route_plan
    from heritage_survey.synthetic.stations import ring_stations as one_ring

    st = route_plan(one_ring(6), RouteParams(takeoff_xyz_m=(40.0, 0.0, 0.0))).stations
    f = frame()
    props = [x["properties"] for x in stations_geojson(st, f)["features"]]
    assert all("flight_order" in p and "order" not in p for p in props)
    path = write_geojson(st, f, tmp_path, name="ring")[0]
    back = read_geojson(path)
    assert "order" in back.columns and "flight_order" not in back.columns
    assert back["order"].tolist() == sorted(back["order"].tolist())
