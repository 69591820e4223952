"""The flight clock (heritage_survey.plan.clock) against times computed by hand.

Default RouteParams: cruise 5 m/s, survey 2 m/s, climb 3 m/s, descent 2 m/s, photo 2 s,
gimbal 1 s, hover 1 s. Every expected number below is worked out in the comments.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from heritage_survey.plan.clock import flight_order, flight_times, leg_time_s, planned_times, sortie_times_s
from heritage_survey.plan.route import RouteParams, route_plan
from heritage_survey.synthetic import ring_stations

ROUTE = RouteParams(takeoff_xyz_m=(40.0, 0.0, 0.0))


@pytest.fixture()
def rows() -> pd.DataFrame:
    """Two sorties in flight order: a transit, one station's three shots, a step along the
    ring, a step up to the next ring; then a roof ring of two stations."""
    return pd.DataFrame({
        "surface_id": ["T>A", "A", "A", "A", "A", "A", "B", "B"],
        "line": [0, 0, 0, 0, 0, 1, 0, 0],
        "shot": ["transit", "down", "center", "up", "up", "center", "center", "center"],
        "x_m": [40.0, 27, 27, 27, 27, 27, 10, 10],
        "y_m": [0.0, 0, 0, 0, 4, 4, 0, 2],
        "z_m": [30.0, 30, 30, 30, 30, 34, 50, 50],
        "pitch_deg": [0.0, -20, 0, 20, 20, 0, -70, -70],
        "sortie": [0, 0, 0, 0, 0, 0, 1, 1],
    })


def test_planned_times_by_hand(rows):
    t, sortie = planned_times(rows, ROUTE)
    expected = [
        0.0,                      # the sortie's first row
        13 / 5 + 1,               # 13 m from a transit: cruise speed, + hover = 3.6
        3.6 + 2 + 1,              # same waypoint: the photo before, + a pitch change
        6.6 + 2 + 1,
        9.6 + 4 / 2 + 1 + 2,      # 4 m along the ring at survey speed, hover, the photo before; same pitch
        14.6 + 4 / 3 + 1 + 2 + 1,  # up 4 m to the next ring (climb rate), hover, photo, pitch change
        0.0,                      # sortie 1 starts its own clock
        2 / 2 + 1 + 2,            # 2 m along the roof ring, hover, photo; same pitch
    ]
    np.testing.assert_allclose(t, expected)
    assert sortie.tolist() == [0, 0, 0, 0, 0, 0, 1, 1]


def test_sortie_times_by_hand(rows):
    got = sortie_times_s(rows, ROUTE)
    # sortie 0: climb 30 m (10 s), hover 1, its rows (19.933 s), the last photo 2, back from
    # (27, 4, 34): 13.6 m at cruise (2.7 s) or 34 m down at 2 m/s (17 s) -> 17
    s0 = 10 + 1 + (14.6 + 4 / 3 + 4) + 2 + 17
    # sortie 1: to (10, 0, 50): 30 m at cruise (6 s) or 50 m up (16.67 s); hover; 4 s of
    # rows; last photo; back: 30.07 m at cruise (6.0 s) or 50 m down (25 s)
    s1 = 50 / 3 + 1 + 4 + 2 + 25
    np.testing.assert_allclose(got.to_numpy(), [s0, s1])
    assert got.index.tolist() == [0, 1]


def test_flight_times_by_hand(rows):
    t = flight_times(rows, ROUTE, battery_change_s=300.0)
    start0 = 10.0                                 # the climb to the first row
    end0 = start0 + (14.6 + 4 / 3 + 4) + 2        # its last row and last photo
    start1 = end0 + 17 + 300 + 50 / 3             # back, battery change, climb to the roof
    np.testing.assert_allclose(t[:6], start0 + planned_times(rows, ROUTE).time_s[:6])
    np.testing.assert_allclose(t[6:], [start1, start1 + 4])
    # a slower camera: 3 s a photo changes the photo terms only
    slow = flight_times(rows, ROUTE, battery_change_s=300.0, photo_s=3.0)
    np.testing.assert_allclose(slow[2] - slow[1], 3 + 1)


def test_leg_time_is_the_slower_of_horizontal_and_vertical():
    assert leg_time_s(ROUTE, [0, 0, 0], [10, 0, 0], True) == 5.0     # 10 m at 2 m/s
    assert leg_time_s(ROUTE, [0, 0, 0], [10, 0, 0], False) == 2.0    # at cruise
    assert leg_time_s(ROUTE, [0, 0, 0], [0, 0, 9], False) == 3.0     # 9 m up at 3 m/s
    assert leg_time_s(ROUTE, [0, 0, 9], [0, 0, 0], False) == 4.5     # 9 m down at 2 m/s
    np.testing.assert_allclose(leg_time_s(ROUTE, np.zeros((2, 3)), [[10, 0, 0], [0, 0, 9]], [True, True]), [5, 3])


def test_flight_order_sorts_by_sortie_then_order_stably():
    t = pd.DataFrame({"sortie": [1, 0, 0, 1], "order": [0, 1, 0, 0]})
    assert flight_order(t).tolist() == [2, 1, 0, 3]
    assert flight_order(t.drop(columns=["sortie", "order"])).tolist() == [0, 1, 2, 3]


def test_route_sortie_time_is_its_legs_and_stops():
    """The route's sortie time, from the clock, against a sum made from its own legs
    table: every leg's time, a hover per waypoint, a photo per shot, a gimbal move per
    change of pitch."""
    ring = ring_stations(12, radius_m=27.0, z_m=30.0)
    up = ring.assign(shot="up", pitch_deg=20.0, shot_id=ring["shot_id"].str.replace("center", "up"))
    route = route_plan(pd.concat([ring, up], ignore_index=True), ROUTE)
    st = route.stations
    photos = st[st["shot"] != "transit"]
    changes = int((np.abs(np.diff(photos["pitch_deg"].to_numpy())) > 1e-6).sum())
    by_hand = (route.legs["time_s"].sum() + ROUTE.hover_s * int(route.sorties["waypoints"].sum())
               + ROUTE.photo_s * len(photos) + ROUTE.gimbal_s * changes)
    assert route.n_sorties == 1
    assert route.time_s == pytest.approx(by_hand)
