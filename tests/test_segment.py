"""Tests of heritage_survey.segment: structural segmentation by profiles and change points.

The clouds are built in code: surfaces sampled uniformly by area (frusta, discs, boxes,
pyramids), with optional Gaussian noise and uniform outliers.
"""

from __future__ import annotations

import laspy
import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from heritage_survey import synthetic
from heritage_survey.cloud import PointCloud
from heritage_survey.errors import GeometryError, ParameterError
from heritage_survey.segment import SegmentParams, Segmentation, segment_points, segment_structure
from heritage_survey.tables import PARTS, validate

# ----------------------------------------------------------------------------- generators


def _frustum(rng, n, z0, z1, r0, r1, cx=0.0, cy=0.0):
    """n points on the surface of revolution from (r0, z0) to (r1, z1) (discs when z0 == z1)."""
    u = rng.uniform(0, 1, n)
    if abs(r1 - r0) < 1e-12:
        t = u
    else:  # density proportional to the radius
        t = (np.sqrt(r0 * r0 + u * (r1 * r1 - r0 * r0)) - r0) / (r1 - r0)
    r = r0 + (r1 - r0) * t
    z = z0 + (z1 - z0) * t
    th = rng.uniform(0, 2 * np.pi, n)
    return np.column_stack([cx + r * np.cos(th), cy + r * np.sin(th), z])


def _frustum_area(z0, z1, r0, r1):
    return np.pi * (r0 + r1) * np.hypot(r1 - r0, z1 - z0)


def _rect(rng, n, origin, e1, e2):
    """n points on the parallelogram origin + a e1 + b e2, a, b in [0, 1]."""
    a, b = rng.uniform(0, 1, (2, n))
    return np.asarray(origin) + a[:, None] * np.asarray(e1) + b[:, None] * np.asarray(e2)


def _pyramid(rng, n, z0, z1, half):
    """n points on the four faces of a square pyramid (base half-width ``half`` at z0, apex z1)."""
    face = rng.integers(0, 4, n)
    u = 1 - np.sqrt(1 - rng.uniform(0, 1, n))  # density proportional to the width
    w = half * (1 - u)
    s = rng.uniform(-1, 1, n) * w
    z = z0 + (z1 - z0) * u
    ang = face * (np.pi / 2)
    x = w * np.cos(ang) - s * np.sin(ang)
    y = w * np.sin(ang) + s * np.cos(ang)
    return np.column_stack([x, y, z])


def _pyramid_area(z0, z1, half):
    return 4 * half * np.hypot(half, z1 - z0)


def _compose(rng, n, pieces):
    """Split n points among pieces (area, sampler) by area."""
    areas = np.array([a for a, _ in pieces])
    k = rng.multinomial(n, areas / areas.sum())
    return np.vstack([f(rng, int(m)) for (_, f), m in zip(pieces, k)])


def _finish(rng, xyz, noise_m, outliers):
    if noise_m:
        xyz = xyz + rng.normal(0, noise_m, xyz.shape)
    if outliers:
        lo, hi = xyz.min(axis=0) - 3, xyz.max(axis=0) + 3
        lo[2] = 0.0
        m = int(round(outliers * len(xyz)))
        xyz = np.vstack([xyz, rng.uniform(lo, hi, (m, 3))])
    return xyz


def tower(n=60_000, seed=0, noise_m=0.0, outliers=0.0, roof_base_m=46.0):
    """Tapered round tower (r 15 -> 13 m) with eave skirts every 9 m, square pyramid roof."""
    rng = np.random.default_rng(seed)
    H = roof_base_m

    def r_wall(z):
        return 15.0 - 2.0 * z / H

    pieces = [(_frustum_area(0, H, 15, 13), lambda g, m: _frustum(g, m, 0, H, 15, 13))]
    for ze in np.arange(9.0, H - 1, 9.0):
        rw = r_wall(ze)
        pieces.append((_frustum_area(ze, ze - 1.5, rw, rw + 2.5),
                       lambda g, m, ze=ze, rw=rw: _frustum(g, m, ze, ze - 1.5, rw, rw + 2.5)))
    pieces.append((_pyramid_area(H, H + 9, 12.0), lambda g, m: _pyramid(g, m, H, H + 9, 12.0)))
    return _finish(rng, _compose(rng, n, pieces), noise_m, outliers)


def two_drums(n=60_000, seed=0, noise_m=0.0):
    """A 20 m drum 12 m high under a 9 m drum 15 m high (each with its roof)."""
    rng = np.random.default_rng(seed)
    pieces = [
        (_frustum_area(0, 12, 20, 20), lambda g, m: _frustum(g, m, 0, 12, 20, 20)),
        (_frustum_area(12, 12, 9, 20), lambda g, m: _frustum(g, m, 12, 12, 9, 20)),
        (_frustum_area(12, 27, 9, 9), lambda g, m: _frustum(g, m, 12, 27, 9, 9)),
        (_frustum_area(27, 27, 0, 9), lambda g, m: _frustum(g, m, 27, 27, 0, 9)),
    ]
    return _finish(rng, _compose(rng, n, pieces), noise_m, 0.0)


def hall_tower(n=60_000, seed=0, gap_m=0.0, noise_m=0.0, outliers=0.0):
    """Hall 40 x 20 x 10 m (x in [-20, 20]) and a round tower r 6 m, 35 m high, beside it along +x."""
    rng = np.random.default_rng(seed)
    tx = 20.0 + gap_m + 6.0
    pieces = [
        (40 * 20, lambda g, m: _rect(g, m, (-20, -10, 10), (40, 0, 0), (0, 20, 0))),   # roof
        (40 * 10, lambda g, m: _rect(g, m, (-20, -10, 0), (40, 0, 0), (0, 0, 10))),    # long walls
        (40 * 10, lambda g, m: _rect(g, m, (-20, 10, 0), (40, 0, 0), (0, 0, 10))),
        (20 * 10, lambda g, m: _rect(g, m, (-20, -10, 0), (0, 20, 0), (0, 0, 10))),    # end walls
        (20 * 10, lambda g, m: _rect(g, m, (20, -10, 0), (0, 20, 0), (0, 0, 10))),
        (_frustum_area(0, 35, 6, 6), lambda g, m: _frustum(g, m, 0, 35, 6, 6, tx, 0.0)),
        (_frustum_area(35, 35, 0, 6), lambda g, m: _frustum(g, m, 35, 35, 0, 6, tx, 0.0)),
    ]
    return _finish(rng, _compose(rng, n, pieces), noise_m, outliers)


def _z_cuts(seg: Segmentation) -> np.ndarray:
    return seg.cuts.loc[seg.cuts["axis"] == "z", "position_m"].to_numpy()


# ---------------------------------------------------------------------------- the method


def test_tower_body_and_roof_two_parts_cut_at_roof_base():
    xyz = tower()
    seg = segment_points(xyz)
    assert seg.n_parts == 2, seg.cuts
    assert seg.parts["name"].tolist() == ["A", "B"]
    (cut,) = seg.cuts["position_m"]
    assert seg.cuts["axis"].tolist() == ["z"]
    assert abs(cut - 46.0) <= 1.0
    body, roof = seg.parts.iloc[0], seg.parts.iloc[1]
    assert body.z_min_m < 1 and abs(body.z_max_m - 46) < 1.5
    assert abs(roof.z_min_m - 46) < 1.5 and roof.z_max_m > 54
    validate(seg.parts, PARTS)
    # labels follow the cut plane
    lab = seg.labels
    assert lab.dtype == np.int32 and lab.shape == (len(xyz),)
    z = xyz[:, 2]
    assert (lab[(z < cut - 0.01) & (z > 0.4)] == 0).mean() > 0.995 and np.all(lab[z > cut + 0.01] == 1)
    assert np.all(lab[z < 0.25] == -1)  # the foot's lowest band lies on the terrain
    assert seg.parts["n_points"].sum() == (lab >= 0).sum()


@pytest.mark.parametrize("roof_base_m", [38.0, 52.0])
def test_tower_cut_follows_the_roof_base(roof_base_m):
    seg = segment_points(tower(roof_base_m=roof_base_m, seed=3))
    assert seg.n_parts == 2
    assert abs(_z_cuts(seg)[0] - roof_base_m) <= 1.0


def test_two_drums_split_at_12m():
    seg = segment_points(two_drums())
    assert seg.n_parts == 2, seg.cuts
    assert seg.cuts["axis"].tolist() == ["z"]
    assert abs(seg.cuts["position_m"].iloc[0] - 12.0) <= 1.0
    assert seg.cuts["kind"].iloc[0] == "jump"
    lower, upper = seg.parts.iloc[0], seg.parts.iloc[1]
    assert lower.x_max_m > 19 and upper.x_max_m < 10


@pytest.mark.parametrize("gap_m", [0.0, 3.0])
def test_hall_with_tower_splits_along_x(gap_m):
    seg = segment_points(hall_tower(gap_m=gap_m))
    assert seg.n_parts == 2, seg.cuts
    assert seg.cuts["axis"].tolist() == ["x"]
    cut = seg.cuts["position_m"].iloc[0]
    assert 20.0 - 1.0 <= cut <= 20.0 + gap_m + 1.0
    hall, tw = seg.parts.iloc[0], seg.parts.iloc[1]
    assert hall["name"] == "A" and hall.z_max_m < 11 and tw.z_max_m > 34
    assert abs(tw.center_x_m - (26 + gap_m)) < 1.0
    # the hall's end wall stays with the hall: the tower part is no wider than the tower
    assert tw.y_min_m > -6.5 and tw.y_max_m < 6.5
    assert hall.n_points > 34_000  # 2000 of the 3432 m2 of surface


def test_hall_with_tower_rotated_splits_along_y():
    xyz = hall_tower()
    rot = np.column_stack([-xyz[:, 1], xyz[:, 0], xyz[:, 2]])  # 90 deg about z: x -> y
    seg = segment_points(rot)
    assert seg.n_parts == 2
    assert seg.cuts["axis"].tolist() == ["y"]
    assert abs(seg.cuts["position_m"].iloc[0] - 20.0) <= 1.0


def test_single_drum_is_one_part():
    rng = np.random.default_rng(5)
    xyz = np.vstack([_frustum(rng, 30_000, 0, 30, 10, 10), _frustum(rng, 3000, 30, 30, 0, 10)])
    seg = segment_points(xyz)
    assert seg.n_parts == 1 and len(seg.cuts) == 0
    assert seg.parts["cut_axis"].iloc[0] == "" and np.isnan(seg.parts["cut_position_m"].iloc[0])


def test_noise_and_outliers_create_no_parts():
    xyz = tower(noise_m=0.02, outliers=0.01, seed=7)
    seg = segment_points(xyz)
    assert seg.n_parts == 2, seg.cuts
    assert abs(_z_cuts(seg)[0] - 46.0) <= 1.0
    hall = segment_points(hall_tower(noise_m=0.02, outliers=0.01, seed=2))
    assert hall.n_parts == 2 and hall.cuts["axis"].tolist() == ["x"]


def test_outliers_far_from_the_building_are_clutter():
    rng = np.random.default_rng(11)
    wall = _frustum(rng, 40_000, 0, 30, 10, 10)
    far = rng.uniform([-40, -40, 0], [40, 40, 40], (400, 3))
    far = far[np.abs(np.hypot(far[:, 0], far[:, 1]) - 10) > 3]
    seg = segment_points(np.vstack([wall, far]))
    lab_far = seg.labels[len(wall):]
    assert (lab_far == -1).mean() > 0.9
    above_foot = wall[:, 2] > 0.3  # the lowest 0.3 m lies on the terrain: ground
    assert (seg.labels[: len(wall)][above_foot] == 0).mean() > 0.995
    assert seg.n_parts == 1


def test_ground_below_the_foot_is_labelled_minus_one():
    rng = np.random.default_rng(4)
    body = two_drums(n=40_000, seed=4)
    ground = np.column_stack([rng.uniform(-40, 40, (5000, 2)), rng.uniform(-2.0, -0.5, 5000)])
    xyz = np.vstack([body, ground])
    seg = segment_points(xyz)
    assert np.all(seg.labels[len(body):] == -1)
    assert seg.n_parts == 2 and abs(_z_cuts(seg)[0] - 12) <= 1
    kept = segment_points(xyz, ground_tolerance_m=None, isolation_m=None)
    assert (kept.labels >= 0).all()


def test_max_parts_and_axes_limit_the_search():
    xyz = hall_tower()
    assert segment_points(xyz, max_parts=1).n_parts == 1
    seg = segment_points(xyz, axes=("z",))
    assert set(seg.cuts["axis"]) <= {"z"}


def test_deterministic_and_input_not_modified():
    xyz = tower(n=30_000, seed=9, noise_m=0.02, outliers=0.01)
    before = xyz.copy()
    a = segment_points(xyz, max_profile_points=10_000, seed=3)
    b = segment_points(xyz, max_profile_points=10_000, seed=3)
    np.testing.assert_array_equal(xyz, before)
    np.testing.assert_array_equal(a.labels, b.labels)
    pd.testing.assert_frame_equal(a.parts, b.parts)
    pd.testing.assert_frame_equal(a.cuts, b.cuts)
    pd.testing.assert_frame_equal(a.profiles, b.profiles)
    assert not a.labels.flags.writeable


def test_subsampled_profiles_give_the_same_cut():
    xyz = tower(n=80_000, seed=1)
    full = segment_points(xyz)
    sub = segment_points(xyz, max_profile_points=20_000)
    assert sub.n_parts == full.n_parts == 2
    assert abs(_z_cuts(sub)[0] - _z_cuts(full)[0]) <= 0.5


def test_profiles_and_cuts_tables():
    seg = segment_points(two_drums(n=30_000))
    prof = seg.profiles
    for col in ("node", "axis", "position_m", "count", "radius_q95_m", "radius_median_m", "extent_m", "signal_m"):
        assert col in prof.columns
    root_z = prof[(prof["node"] == 0) & (prof["axis"] == "z")]
    assert len(root_z) > 50 and 0.98 * 30_000 < root_z["count"].sum() <= 30_000
    low = root_z[root_z["position_m"] < 10]
    high = root_z[(root_z["position_m"] > 14) & (root_z["position_m"] < 26)]
    np.testing.assert_allclose(low["radius_q95_m"], 20.0, atol=0.15)
    np.testing.assert_allclose(high["radius_q95_m"], 9.0, atol=0.15)
    assert set(seg.cuts.columns) >= {"axis", "position_m", "kind", "strength", "score"}
    assert (seg.cuts["strength"] >= 1).all()


def test_part_points_and_mask():
    xyz = two_drums(n=20_000)
    seg = segment_points(xyz)
    pts = seg.part_points(xyz, "B")
    assert len(pts) == seg.parts.loc[1, "n_points"] and pts[:, 2].min() >= seg.cuts["position_m"].iloc[0]
    np.testing.assert_array_equal(seg.part_mask(0), seg.labels == 0)
    with pytest.raises(ParameterError, match="part"):
        seg.part_points(xyz, "Z")
    with pytest.raises(GeometryError, match="segmented"):
        seg.part_points(xyz[:10], 0)


def _tower_cloud(n=40_000, seed=2):
    from heritage_survey.frame import LocalFrame

    local = tower(n=n, seed=seed)
    frame = LocalFrame.from_enu(114.3024, 30.5446, 60.0, yaw_deg=30.0)
    return local, frame, PointCloud(frame.from_local(local), anchor=(114.3024, 30.5446, 60.0))


def test_segment_structure_in_a_given_frame():
    local, frame, cloud = _tower_cloud()
    seg = segment_structure(cloud, frame)
    assert seg.frame is frame and seg.n_parts == 2
    assert abs(_z_cuts(seg)[0] - 46) <= 1
    np.testing.assert_array_equal(seg.labels, segment_points(local).labels)
    with pytest.raises(ParameterError, match="frame"):
        segment_structure(cloud, "local")


def test_segment_structure_builds_the_principal_frame():
    from heritage_survey.frame import principal_frame

    _, _, cloud = _tower_cloud(n=20_000)
    seg = segment_structure(cloud, min_part_m=3.0)
    f = principal_frame(cloud)
    np.testing.assert_allclose(seg.frame.origin, f.origin)
    np.testing.assert_array_equal(seg.labels, segment_points(f.to_local(cloud.xyz)).labels)


def test_principal_frame_of_the_tower_gives_body_and_roof():
    _, _, cloud = _tower_cloud(n=20_000)
    seg = segment_structure(cloud)
    assert seg.n_parts == 2 and abs(_z_cuts(seg)[0] - 46) <= 1


# ---------------------------------------------------------------------------- the twins


def _agreement(seg: Segmentation, sample, names: dict[str, str]) -> dict[str, float]:
    """Fraction of each true part's points labelled with the expected part name."""
    pid = dict(zip(seg.parts["name"], seg.parts["part_id"]))
    return {true: float((seg.labels[sample.mask(true)] == pid[ours]).mean()) for true, ours in names.items()}


def test_twin_tower_body_and_roof():
    twin = synthetic.yellow_crane_tower()
    s = twin.sample(100_000, seed=1, frame="local")  # with ground, 2 cm noise and 1 % outliers
    seg = segment_points(s.cloud.xyz)
    assert seg.n_parts == 2 and seg.cuts["axis"].tolist() == ["z"], seg.cuts
    assert abs(_z_cuts(seg)[0] - twin.roof_base_z_m) <= 1.0
    agree = _agreement(seg, s, {"body": "A", "roof": "B"})
    assert agree["body"] > 0.98 and agree["roof"] > 0.98, agree
    assert (seg.labels[s.mask("ground")] == -1).mean() > 0.99
    assert (seg.labels[s.mask("outlier")] == -1).mean() > 0.9


def test_twin_tower_through_the_principal_frame():
    twin = synthetic.yellow_crane_tower()
    cloud = twin.sample(60_000, seed=2).cloud  # in the twin's projected CRS
    seg = segment_structure(cloud)
    assert seg.frame is not None and seg.n_parts == 2
    assert abs(_z_cuts(seg)[0] - twin.roof_base_z_m) <= 1.0


def test_twin_two_storey_building():
    twin = synthetic.two_storey_building()
    s = twin.sample(80_000, seed=3, frame="local")
    seg = segment_points(s.cloud.xyz)
    assert seg.n_parts == 2 and seg.cuts["kind"].tolist() == ["jump"]
    assert abs(_z_cuts(seg)[0] - twin.roof_base_z_m) <= 1.0
    agree = _agreement(seg, s, {"lower": "A", "upper": "B"})
    assert min(agree.values()) > 0.98, agree


@pytest.mark.parametrize("gap_m", [0.0, 4.0])
def test_twin_hall_with_tower(gap_m):
    twin = synthetic.hall_with_tower(synthetic.HallTowerParams(tower_gap_m=gap_m))
    s = twin.sample(80_000, seed=4, frame="local")
    seg = segment_points(s.cloud.xyz)
    assert seg.n_parts == 2 and seg.cuts["axis"].tolist() == ["x"], seg.cuts
    assert 19.0 <= seg.cuts["position_m"].iloc[0] <= 21.0 + gap_m
    agree = _agreement(seg, s, {"hall": "A", "tower": "B"})
    assert min(agree.values()) > 0.97, agree


# ---------------------------------------------------------------------------- properties


@settings(deadline=None, max_examples=5)
@given(angle_deg=st.floats(0, 360), seed=st.integers(0, 1000))
def test_rotating_about_the_axis_keeps_the_cut(angle_deg, seed):
    xyz = tower(n=25_000, seed=seed)
    c, s = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))
    rot = np.column_stack([c * xyz[:, 0] - s * xyz[:, 1], s * xyz[:, 0] + c * xyz[:, 1], xyz[:, 2]])
    seg = segment_points(rot)
    assert seg.n_parts == 2 and abs(_z_cuts(seg)[0] - 46) <= 1.0


@settings(deadline=None, max_examples=5)
@given(seed=st.integers(0, 2**31 - 1))
def test_point_order_does_not_matter(seed):
    xyz = two_drums(n=15_000, seed=1)
    perm = np.random.default_rng(seed).permutation(len(xyz))
    a, b = segment_points(xyz), segment_points(xyz[perm])
    np.testing.assert_array_equal(a.labels[perm], b.labels)
    pd.testing.assert_frame_equal(a.parts, b.parts)


# ---------------------------------------------------------------------------- bad input


def test_bad_points_raise_with_names():
    with pytest.raises(GeometryError, match="at least 30"):
        segment_points(np.zeros((0, 3)))
    with pytest.raises(GeometryError, match="at least 30"):
        segment_points(np.random.default_rng(0).uniform(size=(10, 3)))
    with pytest.raises(ParameterError, match=r"'xyz_local'.*\(N, 3\)"):
        segment_points(np.zeros((100, 2)))
    bad = two_drums(n=1000)
    bad[17, 1] = np.nan
    with pytest.raises(GeometryError, match=r"xyz_local holds 1 points? with NaN or inf .*first at rows 17\)"):
        segment_points(bad)
    with pytest.raises(GeometryError, match="zero extent"):
        segment_points(np.ones((100, 3)), isolation_m=None, ground_tolerance_m=None)
    with pytest.raises(GeometryError, match="left after removing ground"):
        segment_points(np.column_stack([np.zeros((100, 2)), np.full(100, -5.0)]))
    with pytest.raises(ParameterError, match="cloud"):
        segment_structure(np.zeros((100, 3)))


@pytest.mark.parametrize(
    "name, value",
    [("slice_m", 0.0), ("slice_m", float("nan")), ("min_part_m", -1.0), ("filter_m", -0.1),
     ("min_slope_change_deg", 0.0), ("min_jump_m", 0.0), ("penalty", float("inf")), ("max_parts", 0),
     ("max_parts", 2.5), ("axes", ("x", "w")), ("axes", ()), ("axes", ("z", "z")), ("ground_tolerance_m", -1.0),
     ("isolation_m", 0.0), ("clutter_fraction", 1.5), ("max_profile_points", 10), ("seed", -1),
     ("min_extent_change", True)],
)
def test_params_out_of_range_raise_with_names(name, value):
    with pytest.raises(ParameterError, match=repr(name)):
        SegmentParams(**{name: value})


def test_unknown_override_and_too_fine_slices():
    xyz = two_drums(n=2000)
    with pytest.raises(ParameterError, match="min_part"):
        segment_points(xyz, min_part=3.0)
    with pytest.raises(ParameterError, match="slice_m"):
        segment_points(xyz, slice_m=1e-4)
    with pytest.raises(ParameterError, match="params"):
        segment_points(xyz, params={"slice_m": 1.0})


# ---------------------------------------------------------------------------- real data


def test_real_airborne_buildings_keep_roofs_and_drop_ground(shared_data):
    """PDAL's sample_c.las (airborne LiDAR, mostly class 6 'building', some class 2 ground):
    a cloud of roofs without walls must not be taken for terrain."""
    las = laspy.read(shared_data / "clouds" / "pdal_sample_c.las")
    xyz = np.column_stack([las.x, las.y, las.z]).astype(float)
    xyz -= [np.median(xyz[:, 0]), np.median(xyz[:, 1]), xyz[:, 2].min()]
    cls = np.asarray(las.classification)
    seg = segment_points(xyz)
    validate(seg.parts, PARTS)
    assert (seg.labels[cls == 2] == -1).mean() > 0.9
    assert (seg.labels[cls == 6] >= 0).mean() > 0.7
    np.testing.assert_array_equal(seg.labels, segment_points(xyz).labels)
