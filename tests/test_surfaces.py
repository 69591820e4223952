"""Surfaces: geometry helpers, robust fitting, the exhaustive choice, envelopes, bad input."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from heritage_survey.cloud import PointCloud
from heritage_survey.errors import GeometryError, ParameterError
from heritage_survey.surfaces import Cone, Cylinder, Parsimony, Plane, SurfaceFit, fit_surface
from heritage_survey.tables import FITS, validate

OFFSET = np.array([10.0, -5.0, 2.0])
SEEDS = st.integers(0, 2**32 - 1)
TILTS = st.floats(0.0, 10.0)
AZIMUTHS = st.floats(0.0, 360.0)
ARCS = st.floats(180.0, 360.0)


# ------------------------------------------------------------------ synthetic parts


def tilted_axis(tilt_deg: float, az_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Rotation taking +z to the axis tilted by tilt_deg toward azimuth az_deg, and that axis."""
    t, a = np.radians(tilt_deg), np.radians(az_deg)
    axis = np.array([np.sin(t) * np.cos(a), np.sin(t) * np.sin(a), np.cos(t)])
    v = np.cross([0.0, 0.0, 1.0], axis)
    s, c = np.linalg.norm(v), axis[2]
    if s < 1e-12:
        return np.eye(3), axis
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx * ((1 - c) / s**2), axis


def noisy(rng: np.random.Generator, pts: np.ndarray, noise_m: float = 0.01, outliers: float = 0.05,
          inflate: float = 0.2) -> np.ndarray:
    """1 cm Gaussian noise, plus ``outliers`` of the total uniform in the inflated bounding box."""
    pts = pts + rng.normal(0.0, noise_m, pts.shape)
    n_out = int(round(outliers * len(pts) / (1.0 - outliers)))
    lo, hi = pts.min(0), pts.max(0)
    grow = inflate * (hi - lo).max()
    allp = np.vstack([pts, rng.uniform(lo - grow, hi + grow, (n_out, 3))])
    return allp[rng.permutation(len(allp))]


def make_cylinder(rng, n, r, h, tilt, az, arc_deg=360.0, **kw):
    th = rng.uniform(0, np.radians(arc_deg), n) + rng.uniform(0, 2 * np.pi)
    p = np.column_stack([r * np.cos(th), r * np.sin(th), rng.uniform(0, h, n)])
    rot, axis = tilted_axis(tilt, az)
    return noisy(rng, p @ rot.T + OFFSET, **kw), axis


def make_cone(rng, n, rb, half_deg, top_m, tilt, az, arc_deg=360.0, **kw):
    """Frustum from the base (radius rb, at OFFSET) up to top_m along the axis."""
    ta = np.tan(np.radians(half_deg))
    rt = rb - top_m * ta
    r = np.sqrt(rt**2 + rng.uniform(0, 1, n) * (rb**2 - rt**2))  # uniform over the lateral area
    th = rng.uniform(0, np.radians(arc_deg), n) + rng.uniform(0, 2 * np.pi)
    p = np.column_stack([r * np.cos(th), r * np.sin(th), (rb - r) / ta])
    rot, axis = tilted_axis(tilt, az)
    return noisy(rng, p @ rot.T + OFFSET, **kw), axis


def angle_deg(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(abs(np.dot(a, b)), -1.0, 1.0))))


# ------------------------------------------------------------------ geometry helpers


def test_plane_geometry_helpers():
    p = Plane((1, 2, 3), (0, 0, 2), (1, 1, 0), 4.0, 2.0)
    q = np.array([[1.0, 5.0, 7.5], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(p.distance(q), [4.5, -2.0])
    np.testing.assert_allclose(p.project(q)[:, 2], [3.0, 3.0])
    np.testing.assert_allclose(p.normal_at(q), [[0, 0, 1], [0, 0, 1]])
    np.testing.assert_allclose(p.plane_coords(p.origin + 3 * p.u_axis + p.v_axis), [[3.0, 1.0]], atol=1e-12)


def test_cylinder_geometry_helpers():
    c = Cylinder((0, 0, 0), (0, 0, 1), 5.0, 10.0)
    q = np.array([[3.0, 4.0, 2.0], [0.0, 8.0, -1.0], [0.0, 0.0, 4.0]])
    np.testing.assert_allclose(c.distance(q), [0.0, 3.0, -5.0])
    proj = c.project(q)
    np.testing.assert_allclose(c.distance(proj), 0.0, atol=1e-12)
    np.testing.assert_allclose(proj[1], [0.0, 5.0, -1.0])
    np.testing.assert_allclose(c.normal_at(q)[1], [0.0, 1.0, 0.0])
    assert np.isfinite(c.normal_at(q)).all()  # on the axis: a fixed radial direction


@settings(deadline=None, max_examples=25)
@given(seed=SEEDS, rb=st.floats(1.0, 30.0), half=st.floats(5.0, 70.0), tilt=TILTS, az=AZIMUTHS)
@example(seed=0, rb=1.0, half=5.0, tilt=0.0, az=0.0)  # the sharpest cone drawn
@example(seed=2**32 - 1, rb=30.0, half=70.0, tilt=10.0, az=360.0)  # the flattest, most tilted
def test_cone_distance_is_exact_orthogonal_distance(seed, rb, half, tilt, az):
    """Against brute force: by symmetry the nearest surface point lies in the half-plane of the
    point and the axis; there, the smallest distance to a dense sampling of the generatrix ray."""
    rng = np.random.default_rng(seed)
    _, axis = tilted_axis(tilt, az)
    h = rb / np.tan(np.radians(half))
    cone = Cone(OFFSET, axis, rb, h)
    apex = OFFSET + h * axis
    q = apex + rng.uniform(-2.0, 2.0, (40, 3)) * max(rb, h)
    d = cone.distance(q)
    w = q - apex
    depth = -(w @ axis)
    rho = np.linalg.norm(w - np.outer(w @ axis, axis), axis=1)
    length = np.hypot(rb, h)
    t = np.linspace(0.0, 6.0 * length, 400_001)  # along the ray from the apex through the base rim
    ray_depth, ray_rho = t * h / length, t * rb / length
    brute = np.array([np.min(np.hypot(dd - ray_depth, rr - ray_rho)) for dd, rr in zip(depth, rho)])
    far = np.hypot(depth, rho) < 5.0 * length  # feet within the sampled part of the ray
    np.testing.assert_allclose(np.abs(d[far]), brute[far], atol=1e-4 * length)
    inside = (depth > 0) & (rho < depth * np.tan(np.radians(half)))
    np.testing.assert_array_equal(d < 0, inside)
    # projecting lands on the surface; moving out along the normal adds distance
    proj = cone.project(q)
    np.testing.assert_allclose(cone.distance(proj), 0.0, atol=1e-9 * length)
    moved = cone.distance(proj + 0.01 * length * cone.normal_at(q))
    np.testing.assert_allclose(moved[d > 0], 0.01 * length, rtol=1e-6)


# --------------------------------------------------------- fitting synthetic parts


@settings(deadline=None, max_examples=25)
@given(seed=SEEDS, r=st.floats(3.0, 30.0), h=st.floats(3.0, 30.0), tilt=TILTS, az=AZIMUTHS, arc=ARCS)
@example(seed=0, r=3.0, h=30.0, tilt=10.0, az=0.0, arc=180.0)  # slender, tilted, half seen
@example(seed=1, r=30.0, h=3.0, tilt=0.0, az=360.0, arc=360.0)  # a wide low drum
def test_cylinder_recovered_and_chosen(seed, r, h, tilt, az, arc):
    rng = np.random.default_rng(seed)
    xyz, axis = make_cylinder(rng, 2000, r, h, tilt, az, arc)
    fit = fit_surface(xyz, axis_hint=(0, 0, 1), seed=seed % 1000)
    assert fit.kind == "cylinder", fit.candidates[["kind", "rms_m", "reason"]].to_string()
    cyl = fit.best
    assert abs(cyl.radius_m - r) < 0.02
    assert angle_deg(cyl.axis, axis) < 0.5
    assert cyl.axis[2] > 0  # oriented along the hint
    # extents along the fitted axis: a wall at radius r seen along an axis off by e is
    # spread by up to r sin(e) at each end; and the sample's own end lies within ~10 spacings
    slack = 0.05 + r * np.sin(np.radians(angle_deg(cyl.axis, axis))) + 10 * h / 2000
    assert abs(cyl.height_m - h) < 2 * slack
    assert abs((cyl.center - OFFSET) @ axis) < slack  # bottom disc at the part's foot
    assert np.linalg.norm(np.cross(cyl.center - OFFSET, axis)) < 0.05  # centre on the true axis
    row = fit.candidates.set_index("kind").loc["cylinder"]
    assert abs(row["axis_tilt_deg"] - tilt) < 0.5
    assert fit.candidates.set_index("kind").loc["plane", "rms_ratio"] > 2.0


@settings(deadline=None, max_examples=25)
@given(seed=SEEDS, rb=st.floats(3.0, 30.0), half=st.floats(5.0, 60.0), frac=st.floats(0.3, 0.9),
       tilt=TILTS, az=AZIMUTHS, arc=ARCS)
@example(seed=0, rb=3.0, half=5.0, frac=0.9, tilt=10.0, az=0.0, arc=180.0)
@example(seed=1, rb=30.0, half=60.0, frac=0.3, tilt=0.0, az=360.0, arc=360.0)
def test_cone_recovered_and_chosen(seed, rb, half, frac, tilt, az, arc):
    rng = np.random.default_rng(seed)
    top = frac * rb / np.tan(np.radians(half))
    xyz, axis = make_cone(rng, 2000, rb, half, top, tilt, az, arc)
    fit = fit_surface(xyz, axis_hint=(0, 0, 1), seed=seed % 1000)
    assert fit.kind == "cone", fit.candidates[["kind", "rms_m", "reason"]].to_string()
    cone = fit.best
    assert abs(cone.half_angle_deg - half) < 0.5
    assert np.degrees(np.arccos(np.clip(cone.axis @ axis, -1, 1))) < 0.5  # base -> apex, not flipped
    # radius of the fitted cone at the true base plane, and where the fitted base lies
    assert abs(float(cone.radius_at((OFFSET - cone.base_center) @ cone.axis)) - rb) < 0.02
    slack = 0.05 + rb * np.sin(np.radians(angle_deg(cone.axis, axis))) + 10 * top / 2000
    assert abs((cone.base_center - OFFSET) @ axis) < slack
    spacing_top = 3 * top / 2000 * rb / max(rb - top * np.tan(np.radians(half)), 0.1)  # sparse near the apex
    assert cone.top_m is not None and abs(cone.top_m - top) < 2 * slack + spacing_top
    np.testing.assert_allclose(cone.height_m, rb / np.tan(np.radians(half)), rtol=0.03, atol=0.05)


@settings(deadline=None, max_examples=20)
@given(seed=SEEDS, slope=st.sampled_from([90.0, 60.0, 30.0, 0.0]), az=AZIMUTHS,
       w=st.floats(5.0, 40.0), h=st.floats(3.0, 20.0))
@example(seed=0, slope=90.0, az=0.0, w=5.0, h=3.0)  # the smallest facade
@example(seed=1, slope=0.0, az=360.0, w=40.0, h=20.0)  # the largest terrace
def test_plane_is_a_plane(seed, slope, az, w, h):
    """Facades (slope 90), roofs (60, 30) and a terrace (0): a plane, normal within 0.5 deg."""
    rng = np.random.default_rng(seed)
    a, s = np.radians(az), np.radians(slope)
    u = np.array([np.cos(a), np.sin(a), 0.0])
    v = np.array([-np.sin(a) * np.cos(s), np.cos(a) * np.cos(s), np.sin(s)])
    normal = np.cross(u, v)
    corner = np.array([30 * np.sin(a), -30 * np.cos(a), 5.0]) - 0.5 * w * u  # 30 m from the axis
    n = 1500
    pts = corner + rng.uniform(0, w, (n, 1)) * u + rng.uniform(0, h, (n, 1)) * v
    fit = fit_surface(noisy(rng, pts), axis_hint=(0, 0, 1), seed=1)
    assert fit.kind == "plane", fit.candidates[["kind", "rms_m", "reason"]].to_string()
    pl = fit.best
    assert angle_deg(pl.normal, normal) < 0.5
    np.testing.assert_allclose(pl.distance(pts), 0.0, atol=0.01)
    uv = pl.plane_coords(pts)  # the rectangle holds the part's points
    assert (uv > -0.05).all() and (uv[:, 0] < pl.width_m + 0.05).all() and (uv[:, 1] < pl.height_m + 0.05).all()
    if slope > 5:  # the rectangle spans the points drawn, up to a stray closer than 20 spacings
        tol = 0.05 + 20 * max(w, h) / n
        assert abs(pl.width_m - np.ptp(pts @ u)) < tol and abs(pl.height_m - np.ptp(pts @ v)) < tol
        assert abs(pl.u_axis[2]) < 1e-9  # u horizontal
        assert pl.v_axis[2] > 0  # height runs up the plane
        assert pl.normal @ (pts.mean(0) * [1, 1, 0]) > 0  # away from the local z axis
    else:
        assert pl.normal[2] > 0.99


def test_tiny_taper_cone_is_chosen_as_cylinder():
    rng = np.random.default_rng(3)
    xyz, axis = make_cone(rng, 4000, 12.0, 0.3, 25.0, 2.0, 30.0)
    fit = fit_surface(xyz, axis_hint=(0, 0, 1))
    assert fit.kind == "cylinder"
    cand = fit.candidates.set_index("kind")
    assert cand.loc["cone", "half_angle_deg"] == pytest.approx(0.3, abs=0.1)
    assert "half-angle" in cand.loc["cone", "reason"] and "a cylinder" in cand.loc["cone", "reason"]
    assert cand.loc["cone", "rms_m"] < 0.9 * cand.loc["cylinder", "rms_m"]  # it did fit better: parsimony kept it
    assert fit.rms_ratio < 1.0
    assert cand.loc["cylinder", "reason"].startswith("chosen")


def test_tapering_body_comes_out_a_frustum():
    """The twin's body tapers 30 m -> 18 m across; nothing forces it to a cylinder."""
    rng = np.random.default_rng(5)
    height = 24.0
    half = np.degrees(np.arctan((15.0 - 9.0) / height))
    xyz, axis = make_cone(rng, 5000, 15.0, half, height, 0.0, 0.0, outliers=0.0)
    fit = fit_surface(xyz, axis_hint=(0, 0, 1))
    assert fit.kind == "cone"
    assert fit.best.top_m == pytest.approx(height, abs=0.05)
    assert float(fit.best.radius_at(fit.best.top_m)) == pytest.approx(9.0, abs=0.03)
    assert fit.rms_ratio > 5  # by how much it wins over the runner-up
    assert "chosen" in fit.candidates.set_index("kind").loc["cone", "reason"]


def test_envelope_clears_eaves():
    rng = np.random.default_rng(11)
    r, n = 16.0, 6000
    th = rng.uniform(0, 2 * np.pi, n)
    z = rng.uniform(0, 20.0, n)
    rr = np.full(n, r)
    eave = rng.random(n) < 0.05
    rr[eave] += 2.0  # eaves protrude 2 m
    z[eave] = rng.uniform(18.0, 20.0, eave.sum())
    xyz = np.column_stack([rr * np.cos(th), rr * np.sin(th), z]) + rng.normal(0, 0.01, (n, 3))
    fit = fit_surface(xyz, axis_hint=(0, 0, 1))
    assert fit.kind == "cylinder"
    assert fit.best.radius_m == pytest.approx(r, abs=0.02)
    assert fit.best.envelope_radius_m == pytest.approx(r + 2.0, abs=0.03)
    radial = np.hypot(xyz[:, 0] - fit.best.center[0], xyz[:, 1] - fit.best.center[1])
    assert fit.best.envelope_radius_m == pytest.approx(np.quantile(radial, 0.99), abs=0.01)
    row = fit.candidates.set_index("kind").loc["cylinder"]
    assert row["envelope_radius_m"] == pytest.approx(fit.best.envelope_radius_m)
    # a stricter quantile clears more
    assert fit_surface(xyz, "cylinder", envelope_quantile=0.5).envelope_m < 0.05


def test_cone_envelope_and_inverted_cone():
    rng = np.random.default_rng(2)
    xyz, axis = make_cone(rng, 3000, 10.0, 40.0, 6.0, 0.0, 0.0, outliers=0.0)
    fit = fit_surface(xyz, "cone")
    d = fit.best.distance(xyz)
    assert fit.envelope_m == pytest.approx(np.quantile(d, 0.99), abs=1e-9)
    row = fit.candidates.iloc[0]
    assert row["envelope_base_radius_m"] == pytest.approx(fit.best.envelope_base_radius_m)
    # a bowl (radius growing upward): the axis still points from base to apex, i.e. down
    flipped = xyz * [1, 1, -1]
    bowl = fit_surface(flipped, "cone").best
    assert bowl.axis[2] < -0.999 and bowl.half_angle_deg == pytest.approx(40.0, abs=0.5)


# ------------------------------------------------------- table, determinism, memory


def test_candidates_table_and_result():
    rng = np.random.default_rng(0)
    xyz, _ = make_cylinder(rng, 3000, 8.0, 12.0, 3.0, 10.0)
    fit = fit_surface(xyz, axis_hint=(0, 0, 1))
    assert isinstance(fit, SurfaceFit)
    cand = fit.candidates
    validate(cand, FITS)
    assert list(cand["kind"]) == ["plane", "cylinder", "cone"]
    assert cand["chosen"].sum() == 1
    for col in ("rms_m", "mad_m", "n_points", "inlier_fraction", "radius_m", "base_radius_m", "height_m",
                "half_angle_deg", "axis_x", "axis_y", "axis_z", "axis_tilt_deg", "center_x", "center_y",
                "center_z", "envelope_m", "envelope_radius_m", "bic", "reason", "rms_ratio"):
        assert col in cand.columns
    chosen = cand[cand["chosen"]].iloc[0]
    assert chosen["rms_ratio"] == 1.0 and chosen["kind"] == fit.kind
    assert fit.rms_m == chosen["rms_m"] and fit.n_points == len(xyz) and fit.envelope_m == fit.best.envelope_m
    assert set(fit.surfaces) == {"plane", "cylinder", "cone"}
    assert 0.9 < chosen["inlier_fraction"] <= 1.0


def test_deterministic_and_input_untouched():
    rng = np.random.default_rng(4)
    xyz, _ = make_cone(rng, 6000, 9.0, 25.0, 8.0, 4.0, 100.0, arc_deg=270)
    before = xyz.copy()
    xyz.flags.writeable = False
    a = fit_surface(xyz, max_points=2000, seed=7)
    b = fit_surface(xyz, max_points=2000, seed=7)
    np.testing.assert_array_equal(xyz, before)
    pd.testing.assert_frame_equal(a.candidates, b.candidates)
    c = fit_surface(xyz, max_points=2000, seed=8)
    assert c.kind == a.kind == "cone"
    assert abs(c.best.half_angle_deg - a.best.half_angle_deg) < 0.3


def test_subsample_fit_statistics_on_all_points():
    rng = np.random.default_rng(9)
    xyz, _ = make_cylinder(rng, 30_000, 6.0, 10.0, 1.0, 0.0)
    fit = fit_surface(xyz, "cylinder", max_points=3000)
    row = fit.candidates.iloc[0]
    assert row["n_points"] == len(xyz) and row["n_fit"] == 3000
    d = fit.best.distance(xyz)
    assert fit.envelope_m == pytest.approx(max(np.quantile(d, 0.99), 0.0), abs=1e-12)
    mad = 1.4826 * np.median(np.abs(d))
    assert row["mad_m"] == pytest.approx(mad, rel=1e-9)
    inl = np.abs(d) <= 3 * mad
    assert row["rms_m"] == pytest.approx(np.sqrt(np.mean(d[inl] ** 2)), rel=1e-9)
    assert row["inlier_fraction"] == pytest.approx(inl.mean())
    assert fit.best.radius_m == pytest.approx(6.0, abs=0.02)


def test_accepts_point_cloud():
    rng = np.random.default_rng(1)
    xyz, _ = make_cylinder(rng, 1500, 5.0, 8.0, 0.0, 0.0, outliers=0.0)
    assert fit_surface(PointCloud(xyz)).kind == "cylinder"


def test_outward_from_orients_plane_normal():
    rng = np.random.default_rng(2)
    pts = np.column_stack([rng.uniform(-5, 5, 500), np.full(500, 3.0), rng.uniform(0, 6, 500)])
    out = fit_surface(pts, "plane", outward_from=(0, 0, 0)).best
    inw = fit_surface(pts, "plane", outward_from=(0, 10, 0)).best
    assert out.normal[1] == pytest.approx(1.0) and inw.normal[1] == pytest.approx(-1.0)
    assert out.width_m == pytest.approx(10.0, abs=0.05) and out.height_m == pytest.approx(6.0, abs=0.05)


def test_parsimony_rule_is_a_parameter():
    rng = np.random.default_rng(6)
    xyz, _ = make_cone(rng, 3000, 10.0, 30.0, 8.0, 0.0, 0.0)
    fit = fit_surface(xyz, parsimony=Parsimony(min_half_angle_deg=40.0))
    assert fit.kind != "cone"
    assert "half-angle" in fit.candidates.set_index("kind").loc["cone", "reason"]
    with pytest.raises(ParameterError, match="margin"):
        Parsimony(margin=1.5)
    with pytest.raises(ParameterError, match="min_half_angle_deg"):
        Parsimony(min_half_angle_deg=-1)


# ------------------------------------------------------------------ bad input


@pytest.mark.parametrize("kind, need", [("plane", 3), ("cylinder", 5), ("cone", 6)])
def test_too_few_points(kind, need):
    rng = np.random.default_rng(0)
    with pytest.raises(GeometryError, match=rf"{kind}: at least {need} points"):
        fit_surface(rng.normal(size=(need - 1, 3)), kind)


def test_too_few_points_for_some_kinds_skips_them():
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.1], [1, 1, 0.0]], float)
    fit = fit_surface(pts)
    assert fit.kind == "plane"
    reasons = fit.candidates.set_index("kind")["reason"]
    assert "at least 5 points" in reasons["cylinder"] and "at least 6 points" in reasons["cone"]
    with pytest.raises(GeometryError, match="no surface kind could be fitted"):
        fit_surface(pts[:2])


def test_non_finite_points():
    pts = np.random.default_rng(0).normal(size=(50, 3))
    pts[7, 1] = np.nan
    pts[9, 2] = np.inf
    with pytest.raises(GeometryError, match=r"2 points with NaN or inf .*rows 7, 9"):
        fit_surface(pts)


def test_collinear_and_coplanar():
    t = np.linspace(0, 10, 50)
    line = np.column_stack([t, 2 * t, -t])
    with pytest.raises(GeometryError, match="plane cannot be fitted: the points are collinear"):
        fit_surface(line, "plane")
    rng = np.random.default_rng(1)
    flat = np.column_stack([rng.uniform(0, 10, 200), rng.uniform(0, 5, 200), np.full(200, 2.0)])
    with pytest.raises(GeometryError, match="cylinder cannot be fitted: the points are coplanar"):
        fit_surface(flat, "cylinder")
    with pytest.raises(GeometryError, match="cone cannot be fitted: the points are coplanar"):
        fit_surface(flat, "cone")
    fit = fit_surface(flat)  # all kinds: the curved ones are skipped, with the reason
    assert fit.kind == "plane" and fit.best.normal[2] == pytest.approx(1.0)
    cand = fit.candidates.set_index("kind")
    assert "coplanar" in cand.loc["cylinder", "reason"] and np.isnan(cand.loc["cone", "rms_m"])
    validate(fit.candidates, FITS)
    with pytest.raises(GeometryError, match="no surface kind could be fitted.*collinear"):
        fit_surface(line)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"kinds": ("plane", "sphere")}, "kinds"),
        ({"kinds": ()}, "kinds"),
        ({"envelope_quantile": 0.0}, "envelope_quantile"),
        ({"envelope_quantile": 1.5}, "envelope_quantile"),
        ({"max_points": 2}, "max_points"),
        ({"axis_hint": (0, 0, 0)}, "axis_hint"),
        ({"outward_from": (1, 2)}, "outward_from"),
        ({"seed": 1.5}, "seed"),
        ({"parsimony": 0.1}, "parsimony"),
    ],
)
def test_bad_parameters(kwargs, name):
    pts = np.random.default_rng(0).normal(size=(30, 3))
    with pytest.raises(ParameterError, match=name) as info:
        fit_surface(pts, **kwargs)
    if name == "kinds":
        assert "'plane', 'cylinder', 'cone'" in str(info.value)


def test_bad_shape():
    with pytest.raises(ParameterError, match="xyz"):
        fit_surface(np.zeros((10, 2)))


def test_horizontal_plane_rectangle_follows_the_points():
    """A terrace 12 m x 4 m turned 30 deg: u along its long side, the rectangle fits it."""
    rng = np.random.default_rng(3)
    a = np.radians(30.0)
    u, v = np.array([np.cos(a), np.sin(a), 0.0]), np.array([-np.sin(a), np.cos(a), 0.0])
    pts = rng.uniform(0, 12, (2000, 1)) * u + rng.uniform(0, 4, (2000, 1)) * v + [0.0, 0.0, 20.0]
    pl = fit_surface(pts + rng.normal(0, 0.01, pts.shape), "plane").best
    assert pl.normal[2] > 0.9999 and angle_deg(pl.u_axis, u) < 1.0
    assert pl.width_m == pytest.approx(12.0, abs=0.1) and pl.height_m == pytest.approx(4.0, abs=0.1)


def test_envelope_axis_radius_is_the_radius_that_clears_99_percent():
    """The study's envelope: measured from the fitted axis, for cylinders and cones alike."""
    rng = np.random.default_rng(7)
    n = 40_000
    t = rng.uniform(0, 2 * np.pi, n)
    z = rng.uniform(0, 20, n)
    r = 10.0 - 0.15 * z  # a frustum: 10 m at the foot, 7 m at the top
    eave = rng.random(n) < 0.03  # 3 % of the points on eaves 2.5 m out
    r = np.where(eave, r + 2.5, r) + rng.normal(0, 0.01, n)
    xyz = np.column_stack((r * np.cos(t), r * np.sin(t), z))
    fit = fit_surface(xyz, axis_hint=(0, 0, 1))
    c = fit.candidates.set_index("kind")
    truth = np.quantile(np.hypot(xyz[:, 0], xyz[:, 1]), 0.99)
    for kind in ("cylinder", "cone"):
        assert c.loc[kind, "envelope_axis_radius_m"] == pytest.approx(truth, abs=0.05)
    assert np.isnan(c.loc["plane", "envelope_axis_radius_m"])
