"""Safety checks: clearance of waypoints and legs, heights, gimbal range, waypoint counts."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import example, given, settings, strategies as st

from heritage_survey.errors import GeometryError, ParameterError, TableError, UnsafePlanError
from heritage_survey.safety import (
    VIOLATION_COLUMNS,
    Obstacles,
    SafetySettings,
    check_plan,
    ensure_safe,
    flight_waypoints,
)
from heritage_survey.tables import STATIONS, validate

PITCHES = (("center", 0.0), ("up", 19.8), ("down", -19.8))


def ring_plan(radius_m, heights_m, n_stations, *, surface_id="A", kind="cylinder", shots=PITCHES, sortie=None):
    """A stations table: rings around the z axis, three shots per waypoint."""
    rows = []
    for line, z in enumerate(heights_m):
        for j in range(n_stations):
            th = 2 * math.pi * j / n_stations
            x, y = radius_m * math.cos(th), radius_m * math.sin(th)
            wid = f"{surface_id}-L{line}-S{j:03d}"
            for shot, p in shots:
                pr = math.radians(p)
                rows.append(dict(
                    shot_id=f"{wid}-{shot}", waypoint_id=wid, surface_id=surface_id, surface_kind=kind,
                    line=line, station=j, shot=shot, x_m=x, y_m=y, z_m=float(z),
                    dir_x=-math.cos(th) * math.cos(pr), dir_y=-math.sin(th) * math.cos(pr), dir_z=math.sin(pr),
                    pitch_deg=p, target_x_m=np.nan, target_y_m=np.nan, target_z_m=np.nan,
                    distance_m=np.nan, gsd_m=np.nan))
    t = pd.DataFrame(rows)
    if sortie is not None:
        t["sortie"] = sortie
    return validate(t, STATIONS)


def tower_cloud(radius_m=16.0, height_m=50.0, n=40_000, seed=0, eave=None):
    """Points on a vertical cylinder wall and its roof disc; ``eave=(z, width)`` adds a skirt
    protruding ``width`` metres out from the wall at height ``z``."""
    rng = np.random.default_rng(seed)
    th = rng.uniform(0, 2 * np.pi, n)
    z = rng.uniform(0, height_m, n)
    wall = np.c_[radius_m * np.cos(th), radius_m * np.sin(th), z]
    r = radius_m * np.sqrt(rng.uniform(0, 1, n // 4))
    t2 = rng.uniform(0, 2 * np.pi, n // 4)
    roof = np.c_[r * np.cos(t2), r * np.sin(t2), np.full(n // 4, height_m)]
    parts = [wall, roof]
    if eave is not None:
        ze, w = eave
        m = n // 2
        r = rng.uniform(radius_m, radius_m + w, m)
        t3 = rng.uniform(0, 2 * np.pi, m)
        parts.append(np.c_[r * np.cos(t3), r * np.sin(t3), np.full(m, ze)])
        # the very tips, densely, so the envelope is sharp
        t4 = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
        parts.append(np.c_[(radius_m + w) * np.cos(t4), (radius_m + w) * np.sin(t4), np.full(2000, ze)])
    return np.vstack(parts)


@pytest.fixture(scope="module")
def tower():
    return Obstacles.from_points(tower_cloud())


# --------------------------------------------------------------------------- settings


def test_settings_defaults_and_validation():
    s = SafetySettings()
    assert (s.clearance_m, s.leg_step_m, s.min_height_m, s.max_waypoints) == (5.0, 0.5, None, None)
    for kw in [dict(clearance_m=-1), dict(clearance_m=float("nan")), dict(leg_step_m=0), dict(max_waypoints=0),
               dict(max_waypoints=2.5), dict(min_height_m=50, max_height_m=40), dict(pitch_min_deg=10, pitch_max_deg=0),
               dict(pitch_min_deg=-200), dict(clearance_m="5")]:
        with pytest.raises(ParameterError):
            SafetySettings(**kw)
    with pytest.raises(ValueError):  # ParameterError is a ValueError too
        SafetySettings(leg_step_m=-0.1)


def test_settings_for_camera_and_aircraft():
    from heritage_survey.camera import CAMERAS

    cam = CAMERAS["p4rtk"]
    s = SafetySettings.for_camera(cam, min_height_m=30.0)
    assert (s.pitch_min_deg, s.pitch_max_deg, s.min_height_m) == (cam.pitch_min_deg, cam.pitch_max_deg, 30.0)
    with pytest.raises(ParameterError):
        SafetySettings.for_camera(cam, clearence_m=3)  # misspelt
    with pytest.raises(ParameterError):
        SafetySettings.for_camera(object())
    from heritage_survey.aircraft import AIRCRAFT

    a = next(a for a in AIRCRAFT.values() if a.max_waypoints is not None)
    sa = SafetySettings.for_camera(a)
    assert sa.max_waypoints == a.max_waypoints and sa.pitch_min_deg == a.pitch_min_deg


# --------------------------------------------------------------------------- obstacles


def test_obstacles_validation():
    with pytest.raises(GeometryError):
        Obstacles.from_points(np.empty((0, 3)))
    with pytest.raises(GeometryError, match="NaN"):
        Obstacles.from_points([[0, 0, 0], [np.nan, 0, 0]])
    with pytest.raises(ParameterError):
        Obstacles.from_points(np.zeros((4, 2)))
    with pytest.raises(ParameterError):
        Obstacles.from_points(np.zeros((4, 3)), voxel_m=0)


def test_obstacles_do_not_modify_input_and_exact_distance():
    pts = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
    before = pts.copy()
    obs = Obstacles.from_points(pts)
    obs.tree.data  # noqa: B018 - the tree holds its own copy
    pts[0, 0] = 99.0
    np.testing.assert_allclose(obs.clearance_m([[3.0, 4.0, 0.0]]), [5.0])
    pts[:] = before
    assert obs.margin_m == 0.0 and obs.n_points == 2 and obs.z_max_m == 0.0
    assert np.isinf(obs.clearance_m([[50.0, 0, 0]], upper_bound_m=5.0)[0])


@settings(deadline=None, max_examples=40)
@given(seed=st.integers(0, 10_000), voxel=st.floats(0.05, 3.0))
@example(seed=0, voxel=0.05)  # the ends of the voxel range
@example(seed=10_000, voxel=3.0)
def test_voxel_thinning_is_conservative_within_its_margin(seed, voxel):
    rng = np.random.default_rng(seed)
    pts = rng.normal(0, 5, (300, 3))
    q = rng.uniform(-15, 15, (50, 3))
    exact = Obstacles.from_points(pts).clearance_m(q)
    thin = Obstacles.from_points(pts, voxel_m=voxel)
    assert thin.margin_m <= voxel * math.sqrt(3) / 2 + 1e-9
    d = thin.clearance_m(q)
    assert np.all(d <= exact + 1e-9)  # never overestimates
    assert np.all(d >= exact - voxel * math.sqrt(3) - 1e-9)  # loses at most its margin twice


def _segment_distance(pts, a, b):
    u = b - a
    uu = float(u @ u)
    t = np.clip(((pts - a) @ u) / uu, 0, 1) if uu > 0 else np.zeros(len(pts))
    return np.linalg.norm(pts - (a + t[:, None] * u), axis=1).min()


@settings(deadline=None, max_examples=40)
@given(seed=st.integers(0, 10_000), step=st.floats(0.2, 2.0))
@example(seed=0, step=0.2)  # the ends of the step range
@example(seed=10_000, step=2.0)
def test_legs_clearance_matches_brute_force(seed, step):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-10, 10, (200, 3))
    a = rng.uniform(-20, 20, (30, 3))
    b = rng.uniform(-20, 20, (30, 3))
    obs = Obstacles.from_points(pts)
    limit = 3.0
    r = obs.legs_clearance(a, b, limit_m=limit, step_m=step)
    true = np.array([_segment_distance(pts, a[i], b[i]) for i in range(len(a))])
    for i in range(len(a)):
        if r.clearance_m[i] >= limit:  # declared clear: really clear, to 1 mm
            assert true[i] >= limit - 1e-3
        else:  # violation: value is a real distance along the leg, near the minimum
            assert true[i] - 1e-9 <= r.clearance_m[i] <= true[i] + step / 2 + 1e-9
            w = r.worst_xyz[i]
            assert abs(np.linalg.norm(w - a[i]) + np.linalg.norm(b[i] - w) - np.linalg.norm(b[i] - a[i])) < 1e-6
            assert np.linalg.norm(pts - w, axis=1).min() == pytest.approx(r.clearance_m[i], abs=1e-9)
    assert np.all(r.clearance_m[true < limit - 1e-3] < limit)  # every true violation caught


def test_leg_grazing_the_limit_is_refined_not_flagged():
    # a wall of points at y=0; leg parallel at 5.05 m; with 0.5 m samples the bound alone
    # (5.05 - 0.25) would be ambiguous, refinement shows it clear
    x = np.linspace(-20, 20, 4001)
    wall = np.c_[x, np.zeros_like(x), np.zeros_like(x)]
    obs = Obstacles.from_points(wall)
    r = obs.legs_clearance([[-10, 5.05, 0]], [[10, 5.05, 0]], limit_m=5.0, step_m=0.5)
    assert r.clearance_m[0] == pytest.approx(5.05, abs=1e-9)
    r = obs.legs_clearance([[-10, 4.95, 0]], [[10, 4.95, 0]], limit_m=5.0, step_m=0.5)
    assert r.clearance_m[0] == pytest.approx(4.95, abs=1e-9)


# --------------------------------------------------------------------------- check_plan


def test_clean_ring_plan_passes(tower):
    plan = ring_plan(27.0, [30.0, 35.7, 41.4, 47.1], 85)
    v = check_plan(plan, tower, SafetySettings(clearance_m=5.0, min_height_m=30.0, max_height_m=120.0,
                                                pitch_min_deg=-90, pitch_max_deg=30))
    assert v.empty
    assert tuple(v.columns) == VIOLATION_COLUMNS
    ensure_safe(plan, tower, SafetySettings())


def test_ring_moved_into_the_clearance_zone_is_caught(tower):
    plan = ring_plan(19.0, [30.0, 35.0], 60)  # 3 m from the wall
    v = check_plan(plan, tower, SafetySettings(clearance_m=5.0))
    wp = v[v.rule == "clearance"]
    assert set(wp["item"]) == set(plan["waypoint_id"])
    assert wp["value"].between(3.0 - 1e-9, 3.1).all()
    assert (wp["limit"] == 5.0).all()
    # the worst point of each row is the waypoint itself
    pos = plan.drop_duplicates("waypoint_id").set_index("waypoint_id")
    np.testing.assert_allclose(wp[["x_m", "y_m", "z_m"]].to_numpy(), pos.loc[wp["item"], ["x_m", "y_m", "z_m"]].to_numpy())
    assert (v.rule == "leg_clearance").sum() == len(set(plan["waypoint_id"])) - 1
    with pytest.raises(UnsafePlanError) as e:
        ensure_safe(plan, tower, SafetySettings())
    assert len(e.value.violations) == len(v)


def test_leg_cutting_through_the_building_is_caught_though_both_ends_are_clear(tower):
    far = ring_plan(27.0, [30.0], 2)  # stations at (27, 0) and (-27, 0): the leg crosses the tower
    v = check_plan(far, tower, SafetySettings(clearance_m=5.0))
    assert list(v["rule"]) == ["leg_clearance"]
    row = v.iloc[0]
    assert row["item"] == "leg A-L0-S000->A-L0-S001"
    assert row["value"] < 0.5
    assert abs(row["x_m"]) < 16.5 and row["z_m"] == pytest.approx(30.0)


def test_eave_trap_wall_radius_plus_d_hits_the_eave_tips():
    # tower wall r=16 with an eave skirt protruding 4 m at z=40
    obs = Obstacles.from_points(tower_cloud(eave=(40.0, 4.0)))
    naive = ring_plan(16.0 + 7.0, [30.0, 40.0], 72)  # planned from the wall radius
    v = check_plan(naive, obs, SafetySettings(clearance_m=5.0))
    hit = v[v.rule == "clearance"]
    assert len(hit) == 72 and hit["item"].str.startswith("A-L1-").all()  # only the eave ring
    assert hit["value"].between(3.0 - 1e-9, 3.1).all()
    assert v.loc[v.rule == "leg_clearance", "item"].str.contains("A-L1-").all()
    # planned from the envelope (the eave tips), the same ring passes
    envelope = ring_plan(20.0 + 7.0, [30.0, 40.0], 72)
    assert check_plan(envelope, obs, SafetySettings(clearance_m=5.0)).empty


def test_heights_below_and_above_limits():
    plan = ring_plan(27.0, [25.0, 30.0, 130.0], 8)
    v = check_plan(plan, None, SafetySettings(min_height_m=30.0, max_height_m=120.0))
    lo = v[v.rule == "min_height"]
    hi = v[v.rule == "max_height"]
    assert set(lo["item"]) == {f"A-L0-S{j:03d}" for j in range(8)}
    assert set(hi["item"]) == {f"A-L2-S{j:03d}" for j in range(8)}
    assert (lo["value"] == 25.0).all() and (lo["limit"] == 30.0).all()
    assert (hi["value"] == 130.0).all() and (hi["limit"] == 120.0).all()
    assert len(v) == 16  # z = 30 exactly is allowed


def test_pitch_out_of_range_names_the_shot():
    plan = ring_plan(27.0, [30.0], 4, shots=(("center", 0.0), ("up", 35.0), ("down", -95.0)))
    v = check_plan(plan, None, SafetySettings(pitch_min_deg=-90.0, pitch_max_deg=30.0))
    assert set(v["rule"]) == {"pitch_range"}
    ups = v[v["item"].str.endswith("-up")]
    downs = v[v["item"].str.endswith("-down")]
    assert len(ups) == 4 and (ups["value"] == 35.0).all() and (ups["limit"] == 30.0).all()
    assert len(downs) == 4 and (downs["value"] == -95.0).all() and (downs["limit"] == -90.0).all()


def test_waypoint_count_per_sortie():
    plan = pd.concat([ring_plan(27.0, [30.0], 12, sortie=0), ring_plan(27.0, [35.0], 5, surface_id="B", sortie=1)],
                     ignore_index=True)
    v = check_plan(plan, None, SafetySettings(max_waypoints=10))
    assert v[["item", "rule", "value", "limit"]].to_dict("records") == [
        {"item": "sortie 0", "rule": "waypoint_count", "value": 12.0, "limit": 10.0}]
    assert check_plan(ring_plan(27.0, [30.0], 10), None, SafetySettings(max_waypoints=10)).empty


def test_legs_only_within_a_sortie_and_in_order_column(tower):
    # two waypoints on opposite sides: in different sorties the crossing leg is never flown
    plan = ring_plan(27.0, [30.0], 2)
    split = plan.assign(sortie=np.where(plan["station"] == 0, 0, 1))
    assert check_plan(split, tower).empty
    # order column wins over table order: reversed order gives the reversed leg name
    rev = plan.assign(order=np.arange(len(plan))[::-1])
    v = check_plan(rev, tower)
    assert list(v["item"]) == ["leg A-L0-S001->A-L0-S000"]


def test_takeoff_legs_checked_above_the_near_ground_zone():
    # ground points around the tower, take-off on the ground 40 m east
    rng = np.random.default_rng(1)
    ground = np.c_[rng.uniform(-60, 60, (20000, 2)), np.zeros(20000)]
    obs = Obstacles.from_points(np.vstack([tower_cloud(), ground]))
    takeoff = (40.0, 0.0, 0.0)
    above = ring_plan(40.0, [30.0], 1)  # a waypoint straight above the take-off
    assert check_plan(above, obs, takeoff_xyz_m=takeoff).empty  # column above z = 5 is clear
    # a sortie that starts on the far side: the straight take-off leg crosses the tower
    far = ring_plan(-27.0, [30.0], 1)
    v = check_plan(far, obs, SafetySettings(min_height_m=10.0), takeoff_xyz_m=takeoff)
    assert set(v["item"]) == {"leg takeoff->A-L0-S000", "leg A-L0-S000->takeoff"}
    assert (v["z_m"] >= 10.0).all()
    # the legs are clipped above take-off z + clearance: a waypoint at 3 m is itself too
    # close to the ground, but its take-off legs lie wholly in the exempt zone
    low = ring_plan(40.0, [3.0], 1)
    assert list(check_plan(low, obs, takeoff_xyz_m=takeoff)["rule"]) == ["clearance"]
    with pytest.raises(ParameterError):
        check_plan(above, obs, takeoff_xyz_m=(1.0, 2.0))


def test_output_sorted_deterministic_and_input_untouched(tower):
    plan = ring_plan(19.0, [25.0, 30.0], 30, shots=(("center", 0.0), ("up", 40.0)))
    before = plan.copy(deep=True)
    s = SafetySettings(min_height_m=28.0, pitch_max_deg=30.0, max_waypoints=20)
    v1 = check_plan(plan, tower, s)
    v2 = check_plan(plan.sample(frac=1.0, random_state=3).assign(order=0).pipe(
        lambda t: t.assign(order=t.index.to_numpy())), tower, s)
    pd.testing.assert_frame_equal(plan, before)
    assert list(v1.columns) == list(VIOLATION_COLUMNS)
    keys = list(zip(v1["rule"], v1["item"]))
    assert keys == sorted(keys)
    assert set(v1["rule"]) == {"clearance", "leg_clearance", "min_height", "pitch_range", "waypoint_count"}
    pd.testing.assert_frame_equal(v1, v2)  # same flight order (via `order`) -> same table
    assert v1["item"].dtype == object and v1["value"].dtype == float


def test_empty_table_has_the_columns(tower):
    v = check_plan(ring_plan(27.0, [30.0], 30), tower)
    assert v.empty and list(v.columns) == list(VIOLATION_COLUMNS)
    assert v["value"].dtype == float


def test_bad_tables_and_arguments_raise():
    plan = ring_plan(27.0, [30.0], 4)
    with pytest.raises(TableError, match="x_m"):
        check_plan(plan.drop(columns="x_m"), None)
    moved = plan.copy()
    moved.loc[1, "x_m"] += 1.0
    with pytest.raises(TableError, match="one position"):
        check_plan(moved, None)
    with pytest.raises(ParameterError):
        check_plan(plan, np.zeros((3, 3)))
    with pytest.raises(ParameterError):
        check_plan(plan, None, settings={"clearance_m": 5})


def test_flight_waypoints_order_and_sorties():
    plan = pd.concat([ring_plan(27.0, [30.0], 3, sortie=1), ring_plan(27.0, [35.0], 2, surface_id="B", sortie=0)],
                     ignore_index=True)
    wp = flight_waypoints(plan)
    assert list(wp["waypoint_id"]) == ["B-L0-S000", "B-L0-S001", "A-L0-S000", "A-L0-S001", "A-L0-S002"]
    assert list(wp["sortie"]) == [0, 0, 1, 1, 1] and (wp["n_shots"] == 3).all()


def test_voxel_thinned_obstacles_are_stricter(tower):
    pts = tower_cloud()
    thin = Obstacles.from_points(pts, voxel_m=0.5)
    assert thin.tree.n < len(pts)
    plan = ring_plan(21.2, [30.0], 40)  # 5.2 m from the wall: clear exactly, not with a 0.43 m margin
    assert check_plan(plan, tower).empty
    exact = tower.clearance_m(plan[["x_m", "y_m", "z_m"]].to_numpy())
    d = thin.clearance_m(plan[["x_m", "y_m", "z_m"]].to_numpy())
    assert np.all(d <= exact + 1e-9) and np.all(d >= exact - 2 * thin.margin_m - 1e-9)
    v = check_plan(plan, thin)
    assert (v.rule == "clearance").sum() > 0  # stricter: some waypoints now fail
