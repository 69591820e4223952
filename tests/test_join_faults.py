"""The join on flights it did not model: tests/independent_flights.py flies the plan with
its own timing (accelerating legs, wind, drawn settle and shutter times) and its own
receiver error (a random walk with 2-3 m steps, reset at each battery change), with the
faults of real jobs. Whatever the fault, an image is never joined to a wrong shot without
a flag: it is right, or ``ambiguous`` (with its candidates), or ``unmatched``.

The full table over more seeds, and the times at 2,757 and ~100,000 images, are in
``benchmarks/bench_join_faults.py``.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from heritage_survey.flown.join import JoinParams, join_flown
from heritage_survey.frame import LocalFrame
from heritage_survey.plan.route import RouteParams, route_plan
from heritage_survey.study import STUDY_INPUTS
from independent_flights import Faults, fly

FRAME = LocalFrame.from_enu(114.3024, 30.5446, 20.0)

#: fault -> (the Faults, the least share of planned-shot images it must join right)
CASES = {
    "clean gnss": (Faults(), 0.995),
    "clean rtk": (Faults(gnss="rtk"), 1.0),
    "clock offset +37 s, jitter 2 s": (Faults(clock_offset_s=37.0, clock_jitter_s=2.0), 0.9),
    "time zone +8 h, offset 3 min": (Faults(timezone_error_h=8, clock_offset_s=180.0), 0.99),
    "40 % slower, 10 min pause": (Faults(speed_factor=0.6, pause_s=600.0), 0.7),
    "3 % missed, no time spent": (Faults(miss_fraction=0.03), 0.9),
    "5 % missed, time spent": (Faults(miss_fraction=0.05, miss_takes_time=True), 0.9),
    "5 % extra": (Faults(extra_fraction=0.05), 0.7),
    "first two waypoints swapped": (Faults(swap_first_waypoints=2), 0.6),
    "last waypoint after the battery change": (Faults(last_waypoint_after_swap=2), 0.7),
    "sorties out of order": (Faults(sorties_out_of_order=True), 0.95),
    "a ring re-flown": (Faults(reflown_rings=1), 0.95),
    "horizontal offset 2.2 m": (Faults(horizontal_offset_m=(2.0, 1.0)), 0.95),
    "RTK, relative heights, take-off 3 m off": (
        Faults(gnss="rtk", height="relative", takeoff_height_error_m=3.0), 0.99),
    "all together": (Faults(miss_fraction=0.03, extra_fraction=0.01, swap_first_waypoints=2, reflown_rings=1,
                            clock_offset_s=37.0, clock_jitter_s=2.0, last_waypoint_after_swap=1,
                            sorties_out_of_order=True), 0.3),
}


@pytest.fixture(scope="module")
def plan() -> pd.DataFrame:
    st = pd.concat([STUDY_INPUTS.plan_cylinder(), STUDY_INPUTS.plan_cone()], ignore_index=True)
    routed = route_plan(st, RouteParams(takeoff_xyz_m=(40.0, 0.0, 0.0))).stations
    set_plan(routed)
    return routed


SHOTS = pd.DataFrame(columns=["shot_id", "x_m", "y_m", "z_m"])


def set_plan(plan: pd.DataFrame) -> None:
    """The planned shot positions :func:`score` compares twins with."""
    global SHOTS
    SHOTS = plan.loc[plan["shot"] != "transit", ["shot_id", "x_m", "y_m", "z_m"]]


def score(images: pd.DataFrame, res) -> tuple[float, int, int]:
    """(share of planned-shot images joined to their true shot, wrong joins, flagged).

    A wrong join: an image of a planned shot matched (or called a duplicate or a re-flight)
    on another shot, or an extra image matched as a shot."""
    true = images["true_shot_id"]
    got, st = res.images["shot_id"], res.images["match_status"]
    real = (true != "").to_numpy()
    right = ((got == true) & st.isin(["matched", "reflight"])).to_numpy() & real
    # a second exposure taken on the spot of a shot (true_kind "duplicate") may stand for it
    planned = res.images[["shot_id"]].merge(SHOTS, how="left", on="shot_id")
    d = np.linalg.norm(images[["true_x_m", "true_y_m", "true_z_m"]].to_numpy()
                       - planned[["x_m", "y_m", "z_m"]].to_numpy(), axis=1)
    twin = (images["true_kind"] == "duplicate").to_numpy() & (d < 0.05)
    wrong = ((((got != true) & (got != "")) & st.isin(["matched", "reflight", "duplicate"])).to_numpy() & real) \
        | (~real & ~twin & st.isin(["matched", "reflight"]).to_numpy())
    return right.sum() / real.sum(), int(wrong.sum()), int((st == "ambiguous").sum())


def _join(plan: pd.DataFrame, faults: Faults, seed: int):
    flight = fly(plan, FRAME, faults, seed=seed)
    images = flight.images
    res = join_flown(plan, images.drop(columns=[c for c in images.columns if c.startswith("true_")]), FRAME,
                     params=JoinParams(takeoff_h_ellps_m=flight.takeoff_h_ellps_m))
    return images, res


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CASES))
def test_no_wrong_join_without_a_flag(plan, name):
    faults, floor = CASES[name]
    for seed in (0, 1):
        images, res = _join(plan, faults, seed)
        right, wrong, flagged = score(images, res)
        assert wrong == 0, (name, seed, right, wrong, flagged)
        assert right >= floor, (name, seed, right, wrong, flagged)
        r = res.images
        sure = r["match_status"].isin(["matched", "reflight", "duplicate"])
        assert (r.loc[sure, "match_confidence"] >= 0.99).all()  # every match carries its confidence
        amb = r[r["match_status"] == "ambiguous"]
        assert amb["match_note"].str.len().gt(0).all()  # a flag says why, with the candidates


@pytest.mark.slow
def test_a_reflown_ring_keeps_both_sets(plan):
    images, res = _join(plan, Faults(reflown_rings=1), 0)
    r = res.images
    again = images["true_kind"] == "reflight"
    assert again.sum() >= 150
    got = r["match_status"]
    assert got[again].isin(["reflight", "ambiguous"]).all() and (got[again] == "reflight").mean() > 0.9
    ok = r[again & (got == "reflight")]
    assert (ok["shot_id"] == images.loc[ok.index, "true_shot_id"]).all()
    # the first flight of those shots stays matched beside them
    first = r[r["shot_id"].isin(ok["shot_id"]) & (got == "matched")]
    assert len(first) == len(ok) and (images.loc[first.index, "true_kind"] == "shot").all()
    assert res.summary.set_index("surface_id").loc["all", "reflight"] == (got == "reflight").sum()
