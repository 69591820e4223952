"""The planned-to-flown join (heritage_survey.flown.join) on simulated flights of the case study's
two-surface plan (cylinder: R 27 m, 85 stations a ring, 4 rings; cone: one 50-station ring)."""

from __future__ import annotations

import logging

import numpy as np
import pandas as pd
import pytest

from heritage_survey.errors import ParameterError
from heritage_survey.frame import LocalFrame
from heritage_survey.flown.join import MATCH_STATUSES, JoinParams, join_flown, plan_tolerances
from heritage_survey.plan.route import RouteParams, route_plan
from heritage_survey.camera import CAMERAS
from heritage_survey.plan import plan_cylinder
from heritage_survey.synthetic import simulate_flight
from heritage_survey.surfaces import Cylinder
from heritage_survey.study import STUDY_INPUTS

FRAME = LocalFrame.from_enu(114.3024, 30.5446, 20.0)


@pytest.fixture(scope="module")
def plan() -> pd.DataFrame:
    st = pd.concat([STUDY_INPUTS.plan_cylinder(), STUDY_INPUTS.plan_cone()], ignore_index=True)
    return route_plan(st, RouteParams(takeoff_xyz_m=(40.0, 0.0, 0.0))).stations


@pytest.fixture(scope="module")
def rtk(plan) -> pd.DataFrame:
    return simulate_flight(plan, FRAME, gnss="rtk", seed=11)


def _scores(images: pd.DataFrame, res) -> tuple[float, int]:
    """Share of the planned-shot images joined to their true shot, and wrong joins."""
    true = images["true_shot_id"]
    got = res.images["shot_id"]
    real = (true != "").to_numpy()
    ok = (got == true).to_numpy() & real
    wrong = ((got != true) & (got != "")).to_numpy() & real
    return ok.sum() / real.sum(), int(wrong.sum())


def _extras_ok(images: pd.DataFrame, res) -> bool:
    """Extra shots are duplicate, unmatched or flagged ambiguous -- or matched where the
    true image of that shot became its duplicate (two images on one shot: either may be the
    one kept)."""
    r = res.images
    extra = (images["true_shot_id"] == "").to_numpy()
    for i in np.flatnonzero(extra):
        st = r["match_status"].iloc[i]
        if st in ("duplicate", "unmatched", "ambiguous"):
            continue
        if st != "matched":
            return False
        sid = r["shot_id"].iloc[i]
        orig = np.flatnonzero((images["true_shot_id"] == sid).to_numpy())
        if len(orig) != 1 or r["match_status"].iloc[orig[0]] != "duplicate" or r["shot_id"].iloc[orig[0]] != sid:
            return False
    return True


def _truly_missed(plan: pd.DataFrame, images: pd.DataFrame) -> set:
    return set(plan.loc[plan["shot"] != "transit", "shot_id"]) - set(images["true_shot_id"])


def test_plan_tolerances_follow_the_plan(plan):
    t = plan_tolerances(plan).set_index("waypoint_id")
    assert t.loc["A-L0-S000", "tolerance_m"] == pytest.approx(0.9977, abs=1e-4)  # half the 1.995 m chord
    assert t.loc["A-L0-S000", "pitch_tolerance_deg"] == pytest.approx(19.7989 / 2, abs=1e-3)
    assert t.loc["B-L0-S000", "tolerance_m"] < 0.76  # 1.5 m chord
    assert t.loc["B-L0-S000", "pitch_tolerance_deg"] == pytest.approx(14.41 / 2, abs=0.05)


def test_rtk_joins_by_position(plan, rtk):
    res = join_flown(plan, rtk, FRAME)
    acc, wrong = _scores(rtk, res)
    assert res.method == "position" and acc >= 0.99 and wrong == 0
    assert set(res.images["match_status"]) <= set(MATCH_STATUSES)
    assert set(res.images.loc[res.images["match_status"] == "matched", "match_method"]) == {"position"}
    # missed shots reported as missing, extra shots as duplicate / unmatched
    assert set(res.missing["shot_id"]) == _truly_missed(plan, rtk)
    assert (rtk["true_shot_id"] == "").sum() == 6 and _extras_ok(rtk, res)
    s = res.summary.set_index("surface_id")
    assert s.loc["A", "planned"] == 1020 and s.loc["B", "planned"] == 150
    assert s.loc["all", "missing"] == len(res.missing)
    assert s.loc["all", "matched"] + s.loc["all", "duplicate"] + s.loc["all", "unmatched"] == len(rtk)
    assert 0.005 < s.loc["all", "dev_h_median_m"] < 0.03 and s.loc["all", "dev_3d_max_m"] < 0.2
    assert (res.images.loc[res.images["match_status"] == "matched", "height_source"] == "h_ellps_m").all()
    # the local position is the frame's
    xyz = res.images[["x_m", "y_m", "z_m"]].to_numpy()
    assert np.nanmax(np.linalg.norm(xyz - rtk[["true_x_m", "true_y_m", "true_z_m"]].to_numpy(), axis=1)) < 0.2


def test_plain_gnss_joins_by_sequence(plan):
    """Plain GNSS (1.5 m horizontal RMS, 0.5 m vertical, 5 min drift) against a 2 m station
    spacing: the sequence alignment (drift model + image times against the planned flight
    times) joins 100 % of the images to their true shot over seeds 0-9 (no wrong joins);
    asserted here: >= 99.5 % and no wrong join on three seeds."""
    for seed in (0, 1, 2):
        images = simulate_flight(plan, FRAME, gnss="gnss", seed=seed)
        res = join_flown(plan, images, FRAME)
        acc, wrong = _scores(images, res)
        assert res.method == "sequence"
        assert acc >= 0.995, (seed, acc)
        assert wrong == 0, (seed, wrong)
        checks = res.checks.set_index("check")
        assert checks.loc["time model", "detail"].startswith("image intervals = 1.000 x planned flight time")
        assert set(res.images.loc[res.images["match_status"] == "matched", "match_method"]) == {"sequence"}
        assert _extras_ok(images, res)
        assert len(_truly_missed(plan, images) - set(res.missing["shot_id"])) == 0
        # deviations report the GNSS error, not the residual after offset removal
        assert res.summary.set_index("surface_id").loc["all", "dev_h_median_m"] > 0.5


def test_position_method_is_not_enough_for_plain_gnss(plan):
    images = simulate_flight(plan, FRAME, gnss="gnss", seed=0)
    pos = join_flown(plan, images, FRAME, params=JoinParams(method="position"))
    seq = join_flown(plan, images, FRAME, params=JoinParams(method="sequence"))
    assert _scores(images, pos)[0] < 0.8 < _scores(images, seq)[0]


def test_images_from_another_site_are_all_unmatched(plan, rtk, caplog):
    far = rtk.copy()
    far["lon"] = far["lon"] + 5000.0 / (111_320.0 * np.cos(np.radians(30.5446)))  # 5 km east
    for m in ("auto", "position", "sequence"):
        with caplog.at_level(logging.WARNING, logger="heritage_survey.flown.join"):
            res = join_flown(plan, far, FRAME, params=JoinParams(method=m))
        assert (res.images["match_status"] == "unmatched").all() and (res.images["shot_id"] == "").all()
        s = res.summary.set_index("surface_id")
        assert s.loc["all", "unmatched"] == len(far) and s.loc["all", "missing"] == 1170
        assert "none of the" in caplog.text
        caplog.clear()


def test_messy_input_is_reported_not_fatal(plan, rtk):
    im = rtk.copy()
    rng = np.random.default_rng(0)
    im.loc[5, "image_name"] = im.loc[4, "image_name"]  # duplicate names
    nan_rows = rng.choice(len(im), 20, replace=False)
    im.loc[nan_rows, "gimbal_pitch_deg"] = np.nan  # missing gimbal angles
    im.loc[:30, "model"] = "FC6310"  # a second camera
    im["time"] = im["time"].to_numpy()[rng.permutation(len(im))]  # shuffled times
    res = join_flown(plan, im, FRAME)
    checks = res.checks.set_index("check")
    assert checks.loc["duplicate names", "count"] == 2
    assert checks.loc["missing pitch", "count"] == 20
    assert checks.loc["times out of order", "count"] > 100
    assert "FC6310: 31" in checks.loc["cameras", "detail"]
    notes = res.images["match_note"]
    # the rule (join._report_inputs, duplicated(keep=False)): every image sharing a name is
    # noted, the first of the two as well as the second, and no other image is
    dup_noted = notes.str.contains("duplicate image name").to_numpy()
    assert np.flatnonzero(dup_noted).tolist() == [4, 5]
    assert notes.iloc[nan_rows].str.contains("no gimbal pitch").mean() > 0.8
    assert notes.iloc[:31].str.contains("not the flight's main camera").all()
    acc, wrong = _scores(rtk, res)  # positions decide with RTK, whatever the times say
    assert acc >= 0.98 and wrong <= 3
    assert res.summary.set_index("surface_id").loc["all", "no_pitch"] == 20


def test_relative_altitude_with_a_takeoff_height(plan):
    im = simulate_flight(plan, FRAME, gnss="rtk", seed=5, takeoff=(40.0, 0.0, 0.0))
    im["h_ellps_m"] = np.nan
    im["alt_ref"] = "above sea level"
    none = join_flown(plan, im, FRAME)
    assert (none.images["match_status"] == "unmatched").all()
    assert none.images["match_note"].str.contains("no usable position").all()
    take_h = float(FRAME.to_wgs84([[40.0, 0.0, 0.0]])["h_ellps_m"].iloc[0])
    res = join_flown(plan, im, FRAME, params=JoinParams(takeoff_h_ellps_m=take_h))
    assert (res.images["height_source"] == "takeoff+rel_alt_m").all()
    assert _scores(im, res)[0] >= 0.99


def test_mixed_height_references_are_said(plan, rtk, caplog):
    im = rtk.copy()
    im.loc[:99, "h_ellps_m"] = np.nan
    im.loc[:99, "alt_ref"] = "above sea level"
    take_h = float(FRAME.to_wgs84([[0.0, 0.0, 0.0]])["h_ellps_m"].iloc[0])
    with caplog.at_level(logging.WARNING, logger="heritage_survey.flown.join"):
        res = join_flown(plan, im, FRAME, params=JoinParams(takeoff_h_ellps_m=take_h))
    assert "mixes height references" in caplog.text
    assert (res.images["height_source"].iloc[:100] == "takeoff+rel_alt_m").all()
    assert (res.images["height_source"].iloc[100:] == "h_ellps_m").all()
    assert "mixed height references" in set(res.checks["check"])


def _two_images_near(plan: pd.DataFrame, xyz_list, pitch: float = 0.0) -> pd.DataFrame:
    geo = FRAME.to_wgs84(np.asarray(xyz_list, dtype=float))
    n = len(geo)
    return pd.DataFrame({
        "image_name": [f"DJI_{k + 1:04d}.JPG" for k in range(n)], "path": [f"DJI_{k + 1:04d}.JPG" for k in range(n)],
        "time": pd.date_range("2024-05-18 10:00", periods=n, freq="3s"), "lon": geo["lon"], "lat": geo["lat"],
        "h_ellps_m": geo["h_ellps_m"], "rel_alt_m": np.nan, "gimbal_pitch_deg": pitch, "gimbal_yaw_deg": np.nan,
        "flight_yaw_deg": np.nan, "rtk_flag": 50.0, "error": ""})


def test_ambiguous_and_duplicate(plan):
    st = plan.set_index("shot_id")
    a = st.loc["A-L0-S000-center", ["x_m", "y_m", "z_m"]].to_numpy(float)
    b = st.loc["A-L0-S001-center", ["x_m", "y_m", "z_m"]].to_numpy(float)
    mid = 0.5 * (a + b)
    im = _two_images_near(plan, [mid, a + [0.0, 0.0, 0.05], a + [0.0, 0.0, 0.01]])
    res = join_flown(plan, im, FRAME, params=JoinParams(method="position", position_tolerance_m=1.2))
    s = res.images["match_status"].tolist()
    assert s == ["ambiguous", "duplicate", "matched"]  # the closer of two on one shot is matched
    assert "two waypoints within tolerance" in res.images["match_note"].iloc[0]
    assert res.images["shot_id"].tolist()[1:] == ["A-L0-S000-center"] * 2
    # a pitch that fits no shot of the waypoint is not forced onto one
    off = join_flown(plan, _two_images_near(plan, [a], pitch=-60.0), FRAME, params=JoinParams(method="position"))
    assert off.images["match_status"].iloc[0] == "unmatched"
    assert "fits no shot" in off.images["match_note"].iloc[0]


def test_deterministic(plan):
    images = simulate_flight(plan, FRAME, gnss="gnss", seed=4)
    a = join_flown(plan, images, FRAME)
    b = join_flown(plan, images, FRAME)
    pd.testing.assert_frame_equal(a.images, b.images)
    pd.testing.assert_frame_equal(a.summary, b.summary)


def test_inputs_are_not_modified(plan, rtk):
    p0, i0 = plan.copy(), rtk.copy()
    join_flown(plan, rtk, FRAME)
    pd.testing.assert_frame_equal(plan, p0)
    pd.testing.assert_frame_equal(rtk, i0)


def test_empty_images_and_bad_parameters(plan, rtk):
    res = join_flown(plan, rtk.iloc[:0], FRAME)
    assert len(res.images) == 0 and len(res.missing) == 1170
    with pytest.raises(ParameterError, match="method"):
        JoinParams(method="magic")
    with pytest.raises(ParameterError, match="position_tolerance_m"):
        JoinParams(position_tolerance_m=-1.0)
    with pytest.raises(ParameterError, match="params"):
        join_flown(plan, rtk, FRAME, params={"method": "position"})


@pytest.fixture(scope="module")
def big_ring() -> pd.DataFrame:
    """Two rings of 537 stations (r = 171 m, locally nearly straight: where drift mimics a
    one-station shift), as the 100,000-image benchmark flies 62 of them."""
    cyl = Cylinder([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 160.0, 40.0)
    return plan_cylinder(cyl, CAMERAS["p4rtk"], distance_m=11.0, baseline_m=2.0, side_overlap=0.64,
                         z_min_m=30.0, z_max_m=38.0)


@pytest.mark.slow
def test_plain_gnss_on_large_rings_does_not_slip(big_ring):
    """Seed 1 started one station off and stayed there for ~350 images (88 % correct, 371
    wrong) before the drift was scored as the Gauss-Markov process it is; now 100 %. A
    30-minute pause mid-flight (no battery change planned there) joins nothing wrongly;
    where it falls at the ring boundary, the second ring may beat its one-station shift by
    too little (seed 4: 6 log-likelihood units) and is flagged ambiguous instead."""
    for seed in (1, 4):
        images = simulate_flight(big_ring, FRAME, gnss="gnss", seed=seed)
        res = join_flown(big_ring, images, FRAME)
        acc, wrong = _scores(images, res)
        assert acc >= 0.998 and wrong == 0, (seed, acc, wrong)
        assert _extras_ok(images, res)
        paused = images.copy()
        late = np.argsort(paused["time"].to_numpy(), kind="stable")[len(paused) // 2:]
        paused.loc[paused.index[late], "time"] = paused["time"].iloc[late] + pd.Timedelta(minutes=30)
        res_p = join_flown(big_ring, paused, FRAME)
        acc_p, wrong_p = _scores(paused, res_p)
        assert wrong_p == 0 and acc_p >= 0.49, (seed, acc_p, wrong_p)
        st = res_p.images["match_status"]
        assert acc_p + (st == "ambiguous").mean() >= 0.99  # what is not joined right is flagged


def test_plain_gnss_with_another_flight_time_model(plan):
    """Flown slower than the join's flight-time estimate (photo 3 s, hover 2 s, survey
    1.2 m/s against 2 s, 1 s, 2 m/s): the time scale is estimated from the images."""
    slow = RouteParams(takeoff_xyz_m=(40.0, 0.0, 0.0), photo_s=3.0, survey_speed_mps=1.2, hover_s=2.0)
    images = simulate_flight(plan, FRAME, gnss="gnss", seed=0, route=slow)
    res = join_flown(plan, images, FRAME)
    acc, wrong = _scores(images, res)
    assert acc >= 0.995 and wrong == 0
    assert res.checks.set_index("check").loc["time model", "detail"].startswith("image intervals = 1.333 x")


def test_plain_gnss_without_times(plan):
    """No DateTimeOriginal at all: file order, and the drift model on the image count
    (99.6-100 % over seeds 0-9, no wrong join; it was 67-100 % with up to 156 wrong)."""
    images = simulate_flight(plan, FRAME, gnss="gnss", seed=8)
    images["time"] = pd.NaT
    res = join_flown(plan, images, FRAME)
    acc, wrong = _scores(images, res)
    assert res.method == "sequence" and acc >= 0.995 and wrong == 0
    checks = res.checks.set_index("check")
    assert "pseudo times" in checks.index and "time model" not in checks.index
