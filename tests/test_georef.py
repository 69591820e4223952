"""Georeferencing, heights and the geoid (heritage_survey.georef), aircraft presets."""

from __future__ import annotations

import numpy as np
import pyproj
import pytest
from hypothesis import example, given, settings, strategies as st

from heritage_survey.aircraft import AIRCRAFT, Aircraft, get_aircraft
from heritage_survey.camera import CAMERAS
from heritage_survey.errors import GeoidUnavailableError, ParameterError, TableError
from heritage_survey.frame import LocalFrame
from heritage_survey import georef
from heritage_survey.georef import Takeoff, georeference, heights_for, waypoints_of

from conftest import H0, LAT0, LON0, R_M, frame, ring_stations


# ---------------------------------------------------------------------------- georeference
def test_georeference_positions_and_headings_match_pyproj():
    s = ring_stations()
    g = georeference(s, frame())
    assert list(g.columns[: len(s.columns)]) == list(s.columns)
    assert "lon" not in s.columns  # input untouched
    # independent check: geodesic distance and azimuth from the axis (pyproj.Geod)
    geod = pyproj.Geod(ellps="WGS84")
    az, _, dist = geod.inv(np.full(len(g), LON0), np.full(len(g), LAT0), g.lon.to_numpy(), g.lat.to_numpy())
    # horizontal distance from the axis ~ R (the ring is level in ENU; curvature < 1 mm)
    np.testing.assert_allclose(dist, R_M, atol=1e-3)
    # heading toward the axis = back-azimuth of the station seen from the axis
    expected = (np.asarray(az) + 180.0 + 180.0) % 360.0 - 180.0
    diff = (g.heading_deg.to_numpy() - expected + 180) % 360 - 180
    assert np.abs(diff).max() < 0.01
    assert g.heading_deg.between(-180, 180).all()
    np.testing.assert_allclose(g.h_ellps_m - H0, s.z_m, atol=1e-3)
    np.testing.assert_array_equal(g.pitch_deg, s.pitch_deg)


def test_georeference_nadir_uses_target_then_travel():
    s = ring_stations(4)
    s.loc[0, ["dir_x", "dir_y", "dir_z"]] = [0.0, 0.0, -1.0]
    s.loc[0, ["target_x_m", "target_y_m"]] = [s.loc[0, "x_m"], s.loc[0, "y_m"] + 5.0]  # aim north
    s.loc[3, ["dir_x", "dir_y", "dir_z"]] = [0.0, 0.0, -1.0]
    s.loc[3, ["target_x_m", "target_y_m", "target_z_m"]] = np.nan
    g = georeference(s, frame())
    assert abs(g.heading_deg.iloc[0]) < 1e-6
    # row 3 is the first shot of station 1 (x=0,y=27); next waypoint is station 2 (x=-27, y=0): south-west
    assert abs(g.heading_deg.iloc[3] - (-135.0)) < 0.01


def test_georeference_rejects_bad_tables():
    s = ring_stations(3)
    with pytest.raises(TableError, match="x_m"):
        georeference(s.drop(columns="x_m"), frame())
    bad = s.copy()
    bad.loc[2, "y_m"] = np.nan
    with pytest.raises(TableError, match="non-finite"):
        georeference(bad, frame())


@settings(deadline=None, max_examples=25)
@given(st.floats(-170, 170), st.floats(-80, 80), st.floats(-50, 3000), st.floats(0, 359))
@example(-170.0, 80.0, -50.0, 359.0)  # the ends of every range
@example(170.0, -80.0, 3000.0, 0.0)
def test_heading_property_points_at_target(lon, lat, h, yaw):
    f = LocalFrame.from_enu(lon, lat, h, yaw_deg=yaw)
    s = ring_stations(6)
    g = georeference(s, f)
    tgt = f.to_wgs84(s[["target_x_m", "target_y_m", "target_z_m"]].to_numpy())
    az = np.asarray(pyproj.Geod(ellps="WGS84").inv(g.lon.to_numpy(), g.lat.to_numpy(),
                                                     tgt.lon.to_numpy(), tgt.lat.to_numpy())[0])
    diff = (g.heading_deg.to_numpy() - az + 180) % 360 - 180
    assert np.abs(diff).max() < 0.05


# ---------------------------------------------------------------------------- heights
def test_heights_references():
    g = georeference(ring_stations(3), frame())
    np.testing.assert_allclose(heights_for(g), g.h_ellps_m)
    rel = heights_for(g, "takeoff", Takeoff(LON0 - 0.001, LAT0, 55.0))
    assert rel.name == "h_takeoff_m"
    np.testing.assert_allclose(rel, g.h_ellps_m - 55.0)
    with pytest.raises(ParameterError, match="takeoff"):
        heights_for(g, "takeoff")
    with pytest.raises(ParameterError, match="wgs84"):
        heights_for(g, "msl")


def test_egm96_at_the_tower():
    if georef.find_geoid_grid() is None:
        pytest.skip("egm96_15.gtx not installed (apt-get install proj-data)")
    n = float(georef.geoid_undulation_m(LON0, LAT0)[0])
    assert n == pytest.approx(-14.6, abs=0.05)
    g = georeference(ring_stations(3), frame())
    H = heights_for(g, "egm96")
    np.testing.assert_allclose(H - g.h_ellps_m, -n, atol=0.01)
    back = georef.ellipsoidal_from_egm96(g.lon, g.lat, H)
    np.testing.assert_allclose(back, g.h_ellps_m, atol=1e-6)
    assert not pyproj.network.is_network_enabled()


def test_egm96_without_grid_says_how(monkeypatch):
    monkeypatch.setattr(georef, "_geoid_transformer", None)
    monkeypatch.setattr(georef, "find_geoid_grid", lambda: None)
    g = georeference(ring_stations(2), frame())
    with pytest.raises(GeoidUnavailableError) as e:
        heights_for(g, "egm96")
    msg = str(e.value)
    assert "apt-get install proj-data" in msg and "egm96_15.gtx" in msg and "'wgs84'" in msg and "'takeoff'" in msg


def test_takeoff_validation():
    with pytest.raises(ParameterError, match="lat"):
        Takeoff(114.0, 95.0, 10.0)
    with pytest.raises(ParameterError):
        Takeoff(float("nan"), 30.0, 10.0)


def test_waypoints_group_shots_and_refuse_split_positions():
    g = georeference(ring_stations(5), frame())
    w = waypoints_of(g)
    assert len(w) == 5 and (w.n_shots == 3).all()
    assert w.waypoint_id.tolist() == [f"A-L0-S{k:03d}" for k in range(5)]
    bad = g.copy()
    bad.loc[1, "x_m"] += 0.5
    with pytest.raises(TableError, match="A-L0-S000"):
        waypoints_of(bad)


# ---------------------------------------------------------------------------- aircraft
def test_aircraft_presets():
    assert set(AIRCRAFT) == {"p4rtk", "m3e", "m3t", "m30", "m30t", "m300+h20", "m350+p1", "m350+h20",
                             "m4e", "m4t", "m3d"}
    # FORMATS.md values
    expect = {"m300+h20": (60, 0, 42), "m350+p1": (89, 0, 50), "m350+h20": (89, 0, 42), "m30": (67, 0, 52),
              "m30t": (67, 1, 53), "m3e": (77, 0, 66), "m3t": (77, 1, 67), "m3d": (91, 0, 80),
              "m4e": (99, 0, 88), "m4t": (99, 1, 89)}
    for k, v in expect.items():
        a = AIRCRAFT[k]
        assert (a.drone_enum, a.drone_sub_enum, a.payload_enum) == v
        assert a.formats == ("wpml",)
    assert AIRCRAFT["p4rtk"].formats == ("kml",)
    assert (AIRCRAFT["p4rtk"].pitch_min_deg, AIRCRAFT["p4rtk"].pitch_max_deg) == (-90.0, 30.0)
    assert (AIRCRAFT["m30"].pitch_min_deg, AIRCRAFT["m30"].pitch_max_deg) == (-120.0, 45.0)
    assert "unverified" in AIRCRAFT["m4e"].note
    with pytest.raises(TypeError):
        AIRCRAFT["x"] = AIRCRAFT["m3e"]  # read-only
    with pytest.raises(ParameterError, match="m350\\+p1"):
        get_aircraft("mavic-mini")
    with pytest.raises(ParameterError, match="kml"):
        get_aircraft("m3e", fmt="kml")


def test_aircraft_camera_keys_exist():
    for a in AIRCRAFT.values():
        if a.camera is not None:
            assert a.camera in CAMERAS, a.name
