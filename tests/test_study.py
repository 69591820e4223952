import dataclasses

import numpy as np
import pandas as pd
import pytest

from heritage_survey.study import PUBLISHED, STUDY_INPUTS, StudyInputs, reproduce_case_study

FIGURES = [
    ("cylinder", "flight radius R", 27), ("cylinder", "stations a ring", 85), ("cylinder", "rings", 4),
    ("cylinder", "stations", 340), ("cylinder", "images", 1020), ("cylinder", "convergent tilt gamma", 19.8),
    ("cone", "camera distance D", 11.7), ("cone", "depression", 71), ("cone", "ring radius", 11.8),
    ("cone", "height above the cutting plane", 13.78), ("cone", "stations", 50), ("cone", "images", 150),
    ("cone", "convergent tilt gamma", 14.4),
]


@pytest.fixture(scope="module")
def table():
    return reproduce_case_study()


def test_columns(table):
    assert list(table.columns) == ["surface", "figure", "published", "computed", "unit", "matches", "note"]
    assert table.matches.dtype == bool


@pytest.mark.parametrize("surface, figure, value", FIGURES)
def test_every_published_figure_is_reproduced(table, surface, figure, value):
    row = table[(table.surface == surface) & (table.figure == figure)]
    assert len(row) == 1
    row = row.iloc[0]
    assert row.published == value
    assert row.matches, row.note
    decimals = len(str(value).split(".")[1]) if "." in str(value) else 0
    if figure == "height above the cutting plane":
        # computed 13.79 from unrounded values; the note shows the study's rounding gives 13.78
        assert round(row.computed, 2) == 13.79
        assert "13.78" in row.note and "11.67" in row.note and "71" in row.note
    else:
        assert round(row.computed, decimals) == value
        assert row.note == ""


def test_counts_are_exact(table):
    counts = table[(table.unit == "count") & ~table.figure.str.contains("Eq. 1")]
    assert (counts.computed == counts.published).all()


def test_printed_eq1_without_factor_two(table):
    eq1 = table[table.figure.str.contains("Eq. 1")].set_index("surface")
    assert eq1.loc["cylinder", "computed"] == 170 and eq1.loc["cone", "computed"] == 99
    assert not eq1.matches.any()
    assert eq1.note.str.contains("factor 2").all()


def test_published_is_reference_only():
    with pytest.raises(TypeError):
        PUBLISHED["cyl_R"] = None  # type: ignore[index]
    assert PUBLISHED["cyl_images"].value == 1020


def test_table_follows_the_inputs():
    # the table is measured from the plans: other inputs, other numbers, and no match
    t = reproduce_case_study(dataclasses.replace(STUDY_INPUTS, cylinder_distance_m=12.0, cone_gsd_m=0.004))
    r = t.set_index("figure")
    R = t[(t.surface == "cylinder") & (t.figure == "flight radius R")].iloc[0]
    assert R.computed == pytest.approx(28.0) and not R.matches
    D = t[(t.surface == "cone") & (t.figure == "camera distance D")].iloc[0]
    assert D.computed == pytest.approx(STUDY_INPUTS.get_camera().distance_for_gsd(0.004)) and not D.matches
    assert r.shape[0] == 15


def test_inputs_plans_are_the_study_ones():
    cyl = STUDY_INPUTS.plan_cylinder()
    cone = STUDY_INPUTS.plan_cone()
    assert len(cyl) == 1020 and len(cone) == 150
    assert set(cyl.surface_id) == {"A"} and set(cone.surface_id) == {"B"}
    # the study's inputs (Yellow Crane Tower): P4 RTK; body r = 16 m (half the 32 m maximum
    # width), D = 11 m, chord 2 m, 64 % side overlap, rings from Hmin = 30 m to the cutting
    # plane H = 46 m; roof cone r = 16 m, 5.5 m high on the cutting plane, GSD 3.2 mm,
    # chord 1.5 m, tilt shift 3 m
    assert dataclasses.asdict(STUDY_INPUTS) == {
        "camera": "p4rtk",
        "cylinder_radius_m": 16.0, "cylinder_distance_m": 11.0, "cylinder_baseline_m": 2.0,
        "cylinder_z_min_m": 30.0, "cylinder_z_max_m": 46.0, "cylinder_side_overlap": 0.64,
        "cone_base_radius_m": 16.0, "cone_height_m": 5.5, "cone_base_z_m": 46.0,
        "cone_gsd_m": 0.0032, "cone_baseline_m": 1.5, "cone_tilt_shift_m": 3.0,
    }
    assert STUDY_INPUTS == StudyInputs()  # the defaults are the study's
    assert STUDY_INPUTS.cone_base_z_m == STUDY_INPUTS.cylinder_z_max_m  # the roof sits on the cutting plane
    with pytest.raises(dataclasses.FrozenInstanceError):
        STUDY_INPUTS.cylinder_radius_m = 20.0  # type: ignore[misc]
    pd.testing.assert_frame_equal(reproduce_case_study(), reproduce_case_study())
    assert np.isfinite(cyl[["x_m", "y_m", "z_m"]].to_numpy()).all()
