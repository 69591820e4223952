"""GS RTK KML (Phantom 4 RTK): OGC schema, DJI mis: data, round trip, limits."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from lxml import etree

from heritage_survey.errors import MissionLimitError, ParameterError, TableError, UnsafePlanError
from heritage_survey.georef import Takeoff, egm96_heights, find_geoid_grid, georeference
from heritage_survey.io.kml import MIS_NAMESPACE, read_kml, write_kml

from conftest import LAT0, LON0, assert_georef_close, frame, kml_schema, ring_stations

TO = Takeoff(LON0 + 0.0004, LAT0, 57.0)


def write(tmp_path, s=None, **kw):
    kw.setdefault("name", "ring")
    kw.setdefault("accept_unchecked", True)
    kw.setdefault("takeoff", TO)
    return write_kml(ring_stations() if s is None else s, frame(), tmp_path, **kw)


def test_validates_and_carries_dji_data(tmp_path):
    (p,) = write(tmp_path)
    data = p.read_bytes()
    root = etree.fromstring(data)
    schema = kml_schema()
    assert schema.validate(root), schema.error_log
    ns = {"k": "http://www.opengis.net/kml/2.2", "mis": MIS_NAMESPACE}
    pms = root.findall(".//k:Folder/k:Placemark", ns)
    assert len(pms) == 12
    for pm in pms:
        for tag in ("useWaylineAltitude", "heading", "turnMode", "gimbalPitch"):
            assert pm.find(f"k:ExtendedData/mis:{tag}", ns) is not None
        acts = [a.text for a in pm.iterfind("k:ExtendedData/mis:actions", ns)]
        assert acts == ["GimbalPitch", "ShootPhoto"] * 3
        assert pm.findtext("k:Point/k:altitudeMode", namespaces=ns) == "relativeToGround"
    line = [pm for pm in root.iterfind(".//k:Placemark", ns) if pm.find("k:LineString", ns) is not None]
    assert len(line) == 1 and line[0].findtext("k:ExtendedData/mis:gimbalPitchMode", namespaces=ns) == "UsePointSetting"
    assert b'id="1"' not in data and all(not (el.get("id") or "x")[0].isdigit() for el in root.iter() if isinstance(el.tag, str))
    # Google Earth styling: one style per surface and kind, referenced by every waypoint
    styles = {s.get("id") for s in root.iter("{http://www.opengis.net/kml/2.2}Style")}
    assert {pm.findtext("k:styleUrl", namespaces=ns)[1:] for pm in pms} <= styles


def test_round_trip_relative(tmp_path):
    s = ring_stations()
    g = georeference(s, frame())
    (p,) = write(tmp_path, s)
    t = read_kml(p)
    assert sorted(t.shot_id) == sorted(s.shot_id)
    m = g.set_index("shot_id").loc[t.shot_id]
    assert_georef_close(t, m)
    np.testing.assert_allclose(t.altitude_m, m.h_ellps_m - TO.h_ellps_m, atol=0.01)
    np.testing.assert_allclose(t.h_ellps_m, m.h_ellps_m, atol=0.01)


@pytest.mark.skipif(find_geoid_grid() is None, reason="egm96_15.gtx not installed")
def test_round_trip_absolute_is_egm96(tmp_path):
    s = ring_stations()
    g = georeference(s, frame())
    (p,) = write(tmp_path, s, altitude_mode="absolute", takeoff=None)
    t = read_kml(p)
    m = g.set_index("shot_id").loc[t.shot_id]
    assert (t.altitude_mode == "absolute").all()
    np.testing.assert_allclose(t.altitude_m, egm96_heights(m.lon, m.lat, m.h_ellps_m), atol=0.01)
    np.testing.assert_allclose(t.h_ellps_m, m.h_ellps_m, atol=0.01)


def test_limits_and_bad_input(tmp_path):
    s = ring_stations()
    with pytest.raises(ParameterError, match="takeoff"):
        write(tmp_path, s, takeoff=None)
    s40 = s.copy()
    s40.loc[0, "pitch_deg"] = 40.0  # P4 RTK gimbal: -90..+30
    with pytest.raises(MissionLimitError, match="p4rtk.*\\+40"):
        write(tmp_path, s40)
    with pytest.raises(MissionLimitError, match="100 waypoints.*99"):
        write(tmp_path, ring_stations(100))
    with pytest.raises(MissionLimitError, match="above take-off"):
        write(tmp_path, s, takeoff=Takeoff(LON0, LAT0, -450.0))
    with pytest.raises(TableError, match="missing"):
        write(tmp_path, s.drop(columns=["waypoint_id"]))
    with pytest.raises(UnsafePlanError):
        write(tmp_path, s, accept_unchecked=False)
    with pytest.raises(ParameterError, match="kml"):
        write(tmp_path, s, aircraft="m3e")
    assert list(tmp_path.iterdir()) == []
