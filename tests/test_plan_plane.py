import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from heritage_survey.camera import CAMERAS, Camera
from heritage_survey.errors import ParameterError, PlanningError
from heritage_survey.plan import plan_plane
from heritage_survey.surfaces import Plane
from heritage_survey.tables import STATIONS, validate

P4 = CAMERAS["p4rtk"]
ANY_PITCH = Camera("any pitch", 8.8, 13.2, 8.8, 5472, 3648, -180, 180)


def wall(**kw):
    return Plane([0, 0, 0], [0, -1, 0], [1, 0, 0], 30.0, 12.0, **kw)


def test_facade_strips():
    s = plan_plane(wall(), P4, distance_m=10.0, forward_overlap=0.8, side_overlap=0.6)
    validate(s, STATIONS)
    fp = P4.footprint_m(10.0)
    step_x, step_z = fp.width_m * 0.2, fp.height_m * 0.4
    n_x, n_z = math.ceil(30 / step_x) + 1, math.ceil(12 / step_z) + 1
    assert s.line.nunique() == n_z and (s.groupby("line").size() == n_x).all()
    assert set(s.shot) == {"center"} and set(s.surface_kind) == {"plane"}
    # camera d in front of the wall, looking along -normal, horizontal
    assert np.allclose(s.y_m, -10.0) and np.allclose(s[["dir_x", "dir_y", "dir_z"]], [0, 1, 0])
    assert np.allclose(s.pitch_deg, 0.0) and np.allclose(s.distance_m, 10.0)
    # horizontal strips stacked upward from the bottom edge to the top edge
    z = s.groupby("line").z_m.first()
    assert z.iloc[0] == pytest.approx(0.0) and z.iloc[-1] == pytest.approx(12.0)
    assert np.all(np.diff(z) <= step_z + 1e-9) and np.all(np.diff(z) > 0)
    assert (s.groupby("line").z_m.nunique() == 1).all()
    # serpentine: even strips run +x, odd strips -x, station counts in flight order
    for ln, strip in s.groupby("line"):
        x = strip.sort_values("station").x_m.to_numpy()
        assert np.all((np.diff(x) > 0) if ln % 2 == 0 else (np.diff(x) < 0))
        assert np.all(np.abs(np.diff(x)) <= step_x + 1e-9)
        assert (x.min(), x.max()) == (pytest.approx(0.0), pytest.approx(30.0))
    assert s.shot_id.iloc[0] == "C-L0-S000-center"


def test_envelope_and_lsq_distance():
    s = plan_plane(wall(envelope_m=1.5), P4, distance_m=10.0, forward_overlap=0.7, side_overlap=0.6)
    assert np.allclose(s.y_m, -11.5)
    assert np.allclose(s.distance_m, 10.0) and np.allclose(s.distance_lsq_m, 11.5)
    assert np.allclose(s.gsd_lsq_m, P4.gsd_m(11.5))


def test_nadir_lawnmower():
    roof = Plane([0, 0, 20.0], [0, 0, 1], [1, 0, 0], 40.0, 25.0)
    s = plan_plane(roof, P4, gsd_m=0.01, forward_overlap=0.75, side_overlap=0.65)
    validate(s, STATIONS)
    d = P4.distance_for_gsd(0.01)
    fp = P4.footprint_m(d)
    assert set(s.shot) == {"nadir"} and np.allclose(s.pitch_deg, -90.0)
    assert np.allclose(s.z_m, 20.0 + d) and np.allclose(s.gsd_m, 0.01)
    assert s.line.nunique() == math.ceil(25 / (fp.width_m * 0.35)) + 1
    assert (s.groupby("line").size() == math.ceil(40 / (fp.height_m * 0.25)) + 1).all()
    # strips along u (x), serpentine
    first = s[s.line == 0].sort_values("station").x_m.to_numpy()
    second = s[s.line == 1].sort_values("station").x_m.to_numpy()
    assert first[0] == pytest.approx(0.0) and second[0] == pytest.approx(40.0)


def test_slightly_tilted_roof_is_nadir_steep_one_is_not():
    t = math.radians(15)
    gentle = Plane([0, 0, 10.0], [math.sin(t), 0, math.cos(t)], [math.cos(t), 0, -math.sin(t)], 20.0, 20.0)
    s = plan_plane(gentle, P4, distance_m=15.0, forward_overlap=0.7, side_overlap=0.6)
    assert set(s.shot) == {"nadir"}
    # vertically above its aim point on the plane, d above it
    tgt = s[["target_x_m", "target_y_m", "target_z_m"]].to_numpy()
    assert np.allclose((tgt - gentle.origin) @ gentle.normal, 0.0, atol=1e-9)
    assert np.allclose(s.z_m - tgt[:, 2], 15.0)
    t = math.radians(45)
    steep = Plane([0, 0, 10.0], [math.sin(t), 0, math.cos(t)], [0, 1, 0], 20.0, 20.0)
    s = plan_plane(steep, P4, distance_m=15.0, forward_overlap=0.7, side_overlap=0.6)
    assert set(s.shot) == {"center"} and np.allclose(s.pitch_deg, -45.0)
    assert np.allclose(s[["dir_x", "dir_y", "dir_z"]], -steep.normal)


plane_params = st.fixed_dictionaries(
    dict(
        w=st.floats(2.0, 60.0),
        h=st.floats(2.0, 40.0),
        az=st.floats(-180.0, 180.0),
        tilt=st.floats(0.0, 89.0),
        d=st.floats(2.0, 30.0),
        fo=st.floats(0.0, 0.9),
        so=st.floats(0.0, 0.9),
        conv=st.booleans(),
    )
)


@settings(deadline=None, max_examples=40)
@given(p=plane_params)
@example(p=dict(w=2.0, h=2.0, az=-180.0, tilt=0.0, d=2.0, fo=0.0, so=0.0, conv=False))  # a small nadir patch
@example(p=dict(w=60.0, h=40.0, az=180.0, tilt=89.0, d=30.0, fo=0.9, so=0.9, conv=True))  # a facade
def test_plane_properties(p):
    a, t = math.radians(p["az"]), math.radians(p["tilt"])
    normal = np.array([math.sin(t) * math.cos(a), math.sin(t) * math.sin(a), math.cos(t)])
    u = np.cross([0.0, 0.0, 1.0], normal) if p["tilt"] > 1 else np.array([1.0, 0, 0])
    plane = Plane([3.0, -2.0, 5.0], normal, u, p["w"], p["h"])
    s = plan_plane(plane, ANY_PITCH, distance_m=p["d"], forward_overlap=p["fo"], side_overlap=p["so"], convergent=p["conv"])
    validate(s, STATIONS)
    center = s[s.shot.isin(["center", "nadir"])]
    tgt = center[["target_x_m", "target_y_m", "target_z_m"]].to_numpy()
    assert np.allclose((tgt - plane.origin) @ plane.normal, 0.0, atol=1e-8)  # aim points on the plane
    assert np.allclose(center.distance_m, p["d"])
    # neighbours along a strip at most the forward step apart, strips at most the side step
    fp = ANY_PITCH.footprint_m(p["d"])
    nadir = (center.shot == "nadir").all()
    step_f = (fp.height_m if nadir else fp.width_m) * (1 - p["fo"])
    step_s = (fp.width_m if nadir else fp.height_m) * (1 - p["so"])
    for _, strip in center.groupby("line"):
        q = strip.sort_values("station")[["target_x_m", "target_y_m", "target_z_m"]].to_numpy()
        gaps = np.linalg.norm(np.diff(q, axis=0), axis=1)
        assert gaps.max() <= step_f + 1e-9 and np.allclose(gaps, gaps[0])
    if center.line.nunique() > 1:
        # strips (their mean aim points) at most the side step apart
        lines = center.groupby("line")[["target_x_m", "target_y_m", "target_z_m"]].mean().to_numpy()
        assert np.linalg.norm(np.diff(lines, axis=0), axis=1).max() <= step_s + 1e-9
    if p["conv"]:
        # tilted shots aim at the neighbouring strip's aim points
        for shot, k in (("up", 1), ("down", -1)):
            tt = s[s.shot == shot]
            o = tt[["x_m", "y_m", "z_m"]].to_numpy()
            v = tt[["dir_x", "dir_y", "dir_z"]].to_numpy()
            hit = o + ((plane.origin - o) @ plane.normal / (v @ plane.normal))[:, None] * v
            assert np.allclose(hit, tt[["target_x_m", "target_y_m", "target_z_m"]].to_numpy(), atol=1e-6)
            assert np.allclose(np.linalg.norm(hit - tgt, axis=1), step_s, atol=1e-6)
    pd.testing.assert_frame_equal(
        s, plan_plane(plane, ANY_PITCH, distance_m=p["d"], forward_overlap=p["fo"], side_overlap=p["so"], convergent=p["conv"])
    )


@pytest.mark.parametrize(
    "kw, name",
    [
        (dict(distance_m=10.0, gsd_m=0.003), "distance_m/gsd_m"),
        (dict(distance_m=None), "distance_m/gsd_m"),
        (dict(forward_overlap=1.0), "forward_overlap"),
        (dict(side_overlap=-0.2), "side_overlap"),
        (dict(nadir_max_tilt_deg=95), "nadir_max_tilt_deg"),
        (dict(surface_id="c d"), "surface_id"),
    ],
)
def test_parameter_errors(kw, name):
    args = dict(distance_m=10.0, forward_overlap=0.8, side_overlap=0.6)
    args.update(kw)
    with pytest.raises(ParameterError) as e:
        plan_plane(wall(), P4, **args)
    assert e.value.name == name


def test_pitch_outside_range():
    t = math.radians(30)
    down_facing = Plane([0, 0, 10.0], [math.sin(t), 0, -math.cos(t)], [0, 1, 0], 10.0, 10.0)  # an overhang's soffit: pitch +60
    with pytest.raises(PlanningError, match="C-L0-S000-center"):
        plan_plane(down_facing, P4, distance_m=5.0, forward_overlap=0.7, side_overlap=0.6)
