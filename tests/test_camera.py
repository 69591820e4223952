import dataclasses
import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from heritage_survey.camera import CAMERAS, Camera, Footprint
from heritage_survey.errors import ParameterError, PlanningError

P4 = CAMERAS["p4rtk"]


def _cam(**kw):
    base = dict(name="c", focal_mm=8.8, sensor_width_mm=13.2, sensor_height_mm=8.8, image_width_px=5472,
                image_height_px=3648, pitch_min_deg=-90, pitch_max_deg=30)
    base.update(kw)
    return Camera(**base)


def test_study_camera_values():
    # DESIGN.md §5: f 8.8 mm, 13.2 x 8.8 mm, 5472 x 3648 px, pixel pitch 2.412 um, pitch -90..+30
    assert (P4.focal_mm, P4.sensor_width_mm, P4.sensor_height_mm) == (8.8, 13.2, 8.8)
    assert (P4.image_width_px, P4.image_height_px) == (5472, 3648)
    assert (P4.pitch_min_deg, P4.pitch_max_deg) == (-90.0, 30.0)
    assert P4.pixel_pitch_m == pytest.approx(2.412e-6, abs=5e-10)
    # GSD = D * pitch / f; footprint = D * sensor / f
    assert P4.gsd_m(11.0) == pytest.approx(11.0 * 13.2e-3 / 5472 / 8.8e-3)
    fp = P4.footprint_m(11.0)
    assert isinstance(fp, Footprint)
    assert fp.width_m == pytest.approx(16.5) and fp.height_m == pytest.approx(11.0)
    # the study's cone: GSD 3.2 mm -> D = 11.7 m
    assert round(P4.distance_for_gsd(0.0032), 1) == 11.7


def test_portrait_swaps_footprint_and_fov():
    p = P4.portrait()
    assert p.orientation == "portrait" and P4.orientation == "landscape"
    assert p.footprint_m(10.0) == pytest.approx(tuple(reversed(P4.footprint_m(10.0))))
    assert p.fov_deg == pytest.approx(tuple(reversed(P4.fov_deg)))
    assert p.image_size_px == (3648, 5472)
    assert p.gsd_m(10.0) == P4.gsd_m(10.0)
    assert p.landscape() == P4


def test_fov():
    h, v = P4.fov_deg
    assert h == pytest.approx(2 * math.degrees(math.atan(6.6 / 8.8)))
    assert v == pytest.approx(2 * math.degrees(math.atan(4.4 / 8.8)))


@settings(deadline=None, max_examples=60)
@given(d=st.floats(0.5, 500.0), key=st.sampled_from(sorted(CAMERAS)))
@example(d=0.5, key="p4rtk")  # the ends of the range
@example(d=500.0, key="p1_35mm")
def test_gsd_distance_round_trip(d, key):
    cam = CAMERAS[key]
    assert cam.distance_for_gsd(cam.gsd_m(d)) == pytest.approx(d, rel=1e-12)
    assert cam.gsd_m(2 * d) == pytest.approx(2 * cam.gsd_m(d), rel=1e-12)
    fp = cam.footprint_m(d)
    # a footprint is image size x GSD along each axis
    assert fp.width_m == pytest.approx(cam.image_width_px * cam.gsd_m(d), rel=1e-12)
    assert fp.height_m == pytest.approx(cam.image_height_px * cam.gsd_m(d), rel=0.05)


def test_gsd_vectorised():
    g = P4.gsd_m(np.array([1.0, 2.0]))
    assert g.shape == (2,) and g[1] == pytest.approx(2 * g[0])


def test_presets_read_only_and_sourced():
    with pytest.raises(TypeError):
        CAMERAS["x"] = P4  # type: ignore[index]
    assert {"p4rtk", "m3e", "m4e", "p1_35mm", "m30_wide", "h20_wide"} <= set(CAMERAS)
    for key, cam in CAMERAS.items():
        assert cam.source, key
    assert CAMERAS["m30_wide"].pitch_min_deg == -120 and CAMERAS["m30_wide"].pitch_max_deg == 45
    assert CAMERAS["m3e"].pitch_max_deg == 35
    assert "(unverified)" in CAMERAS["m4e"].source
    with pytest.raises(dataclasses.FrozenInstanceError):
        P4.focal_mm = 10.0  # type: ignore[misc]


@pytest.mark.parametrize(
    "kw, name",
    [
        (dict(focal_mm=0), "focal_mm"),
        (dict(focal_mm=float("nan")), "focal_mm"),
        (dict(sensor_width_mm=-1), "sensor_width_mm"),
        (dict(image_width_px=0), "image_width_px"),
        (dict(image_width_px=5472.0), "image_width_px"),
        (dict(pitch_min_deg=30, pitch_max_deg=30), "pitch_max_deg"),
        (dict(pitch_min_deg=-200), "pitch_min_deg"),
        (dict(orientation="sideways"), "orientation"),
        (dict(image_height_px=3078), "sensor_height_mm"),  # 16:9 image on a 3:2 sensor
        (dict(name=""), "name"),
    ],
)
def test_invalid_camera(kw, name):
    with pytest.raises(ParameterError) as e:
        _cam(**kw)
    assert e.value.name == name


def test_invalid_distances():
    for bad in (0.0, -1.0, float("inf"), "x"):
        with pytest.raises(ParameterError):
            P4.gsd_m(bad)
        with pytest.raises(ParameterError):
            P4.distance_for_gsd(bad)
    with pytest.raises(ParameterError):
        P4.footprint_m(-2)


def test_check_pitch_names_shots():
    P4.check_pitch([-90.0, 30.0, 0.0])
    with pytest.raises(PlanningError) as e:
        P4.check_pitch([-91.0, 0.0, 31.0, float("nan")], what=["a-down", "a-center", "a-up", "b"])
    msg = str(e.value)
    assert "a-down" in msg and "a-up" in msg and "b" in msg and "a-center" not in msg
    assert "[-90, 30]" in msg
    with pytest.raises(PlanningError, match="cone shot"):
        _cam(pitch_min_deg=-60).check_pitch(-71.0, what="cone shot")
    assert P4.pitch_ok([-90, -90.5]).tolist() == [True, False]


def test_user_camera_one_call():
    cam = Camera("phone", 4.0, 6.4, 4.8, 4000, 3000, -90, 0)
    assert cam.pixel_pitch_m == pytest.approx(1.6e-6)
    assert cam.distance_for_gsd(0.004) == pytest.approx(10.0)
