"""Tests of heritage_survey.synthetic: the tower twin and the two simple buildings."""

from __future__ import annotations

import math

import numpy as np
import open3d as o3d
import pyproj
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from heritage_survey.errors import CRSError, GeometryError, ParameterError
from heritage_survey.synthetic import (
    GROUND,
    OUTLIER,
    HallTowerParams,
    Terrain,
    TowerParams,
    TwoStoreyParams,
    hall_with_tower,
    two_storey_building,
    yellow_crane_tower,
)

SITE_LON, SITE_LAT = 114.3024, 30.5446


@pytest.fixture(scope="module")
def twin():
    return yellow_crane_tower()


@pytest.fixture(scope="module")
def local_sample(twin):
    return twin.sample(200_000, seed=7, frame="local")


def _fact(twin, name):
    return float(twin.facts.set_index("fact").loc[name, "model"])


# ---------------------------------------------------------------- published facts, measured


def test_facts_measured_from_mesh(twin):
    assert _fact(twin, "max_width") == pytest.approx(32.0, abs=0.5)
    assert _fact(twin, "total_height") == pytest.approx(51.4, abs=0.1)
    assert _fact(twin, "storeys") == 5
    assert _fact(twin, "eave_corners") == 60
    assert _fact(twin, "columns") == 72
    assert _fact(twin, "ground_storey_width") == pytest.approx(30.0, abs=0.1)
    assert _fact(twin, "top_storey_width") == pytest.approx(18.0, abs=0.1)
    assert _fact(twin, "roof_base_z") == pytest.approx(twin.roof_base_z_m, abs=1e-9)
    facts = twin.facts.set_index("fact")
    assert facts.loc["total_height", "published"] == 51.4
    assert set(facts.columns) >= {"unit", "published", "model", "note"}


def test_facts_follow_the_geometry_not_constants():
    p = TowerParams(storey_heights_m=(10.0, 8.0, 8.0), eave_projection_m=(1.5, 3.0, 5.0), n_columns=40,
                    ground_width_m=24.0, top_width_m=16.0, roof_rise_m=3.0)
    t = yellow_crane_tower(p)
    assert _fact(t, "storeys") == 3
    assert _fact(t, "eave_corners") == 36
    assert _fact(t, "columns") == 40
    assert _fact(t, "ground_storey_width") == pytest.approx(24.0, abs=0.05)
    assert _fact(t, "top_storey_width") == pytest.approx(16.0, abs=0.05)
    assert _fact(t, "total_height") == pytest.approx(p.total_height_m, abs=1e-6)
    assert t.roof_base_z_m == 26.0
    no_upturn = yellow_crane_tower(TowerParams(eave_upturn_m=0.0))
    assert _fact(no_upturn, "eave_corners") == 0


@settings(deadline=None, max_examples=12)
@given(
    ground=st.floats(20.0, 40.0),
    taper=st.floats(0.5, 1.0),
    h=st.floats(8.0, 14.0),
    n=st.integers(1, 6),
    proj=st.floats(1.0, 3.0),
    az=st.floats(-180.0, 180.0),
)
# hypothesis found it (commit 3a4c5f9): the smallest roof drawn, top eave radius 10 / 2 + 1 = 6 m,
# apex rise 6 tan 19 deg = 2.07 m, refused a roof rise of 2.0 m (above 0.95 x 2.07 = 1.96)
@example(ground=20.0, taper=0.5, h=8.0, n=2, proj=1.0, az=0.0)
@example(ground=40.0, taper=1.0, h=14.0, n=6, proj=3.0, az=-180.0)  # the largest tower drawn
@example(ground=20.0, taper=1.0, h=8.0, n=1, proj=1.0, az=180.0)  # one storey: top width = ground width
def test_height_and_width_follow_params(ground, taper, h, n, proj, az):
    p = TowerParams(ground_width_m=ground, top_width_m=ground * taper, storey_heights_m=(h,) * n,
                    eave_projection_m=(proj,) * n, plan_azimuth_deg=az, roof_rise_m=1.0)  # below the smallest apex rise drawn here (~2.07 m)
    t = yellow_crane_tower(p)
    assert _fact(t, "total_height") == pytest.approx(p.total_height_m, abs=1e-6)
    assert _fact(t, "max_width") == pytest.approx(2 * float(p.eave_radii_m.max()), abs=1e-6)
    assert _fact(t, "storeys") == n and _fact(t, "eave_corners") == 12 * n


def test_mesh_faces_outward(twin):
    m = o3d.geometry.TriangleMesh(twin.mesh)
    m.compute_triangle_normals()
    nrm = np.asarray(m.triangle_normals)
    centre = np.asarray(m.vertices)[np.asarray(m.triangles)].mean(axis=1)
    comp = twin.triangle_components
    names = twin.component_names
    wall = comp == names.index("wall")
    radial = np.einsum("ij,ij->i", nrm[wall, :2], centre[wall, :2])
    assert (radial > 0).mean() > 0.99
    assert (nrm[comp == names.index("roof"), 2] > 0).all()
    assert (nrm[comp == names.index("eave"), 2] > 0).all()
    assert (nrm[comp == names.index("soffit"), 2] < 0).all()
    assert (nrm[comp == names.index("roof_soffit"), 2] < 0).all()


def test_parts_split_at_roof_base(twin):
    v = np.asarray(twin.mesh.vertices)
    t = np.asarray(twin.mesh.triangles)
    body = np.unique(t[twin.triangle_parts == 0])
    roof = np.unique(t[twin.triangle_parts == 1])
    assert twin.part_names == ("body", "roof")
    assert v[body, 2].max() <= twin.roof_base_z_m + 1e-9
    assert v[roof, 2].min() >= twin.roof_base_z_m - 1e-9


# ---------------------------------------------------------------- sampling


def test_sampling_is_deterministic(twin):
    a = twin.sample(20_000, seed=3)
    b = twin.sample(20_000, seed=3)
    c = twin.sample(20_000, seed=4)
    np.testing.assert_array_equal(a.cloud.xyz, b.cloud.xyz)
    np.testing.assert_array_equal(a.labels, b.labels)
    assert not np.array_equal(a.cloud.xyz, c.cloud.xyz)
    np.testing.assert_array_equal(twin.sample_cloud(5_000, seed=1).xyz, twin.sample_cloud(5_000, seed=1).xyz)


def test_counts_and_outlier_fraction(twin):
    s = twin.sample(50_000, outlier_fraction=0.03, seed=1, frame="local")
    assert len(s.cloud) == 50_000
    assert int(s.mask("outlier").sum()) == 1_500
    assert set(np.unique(s.labels)) == {0, 1, GROUND, OUTLIER}
    xyz = s.cloud.xyz
    clean = xyz[s.labels >= GROUND]
    out = xyz[s.mask("outlier")]
    assert (out >= clean.min(axis=0) - 1e-9).all() and (out <= clean.max(axis=0) + 1e-9).all()
    # outliers fill the box: each axis spread close to uniform
    span = clean.max(axis=0) - clean.min(axis=0)
    assert np.allclose(out.std(axis=0) / span, 1 / math.sqrt(12), rtol=0.1)
    # ground share follows the areas at the given density ratio
    g = s.mask("ground").sum()
    b = (s.labels >= 0).sum()
    area_g = math.pi * 60.0**2 - twin.footprint_area_m2
    assert g / b == pytest.approx(area_g / twin.surface_area_m2, rel=0.03)
    half = twin.sample(50_000, ground_density_ratio=0.5, seed=1, frame="local")
    assert half.mask("ground").sum() / (half.labels >= 0).sum() == pytest.approx(0.5 * area_g / twin.surface_area_m2, rel=0.03)


def test_noise_level(twin):
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(twin.mesh))

    def dist(sample):
        pts = sample.cloud.xyz[sample.labels >= 0].astype(np.float32)
        return scene.compute_distance(o3d.core.Tensor(pts)).numpy()

    exact = twin.sample(20_000, noise_m=0.0, outlier_fraction=0.0, ground=False, seed=2, frame="local")
    assert np.abs(dist(exact)).max() < 1e-3
    sigma = 0.05
    noisy = twin.sample(20_000, noise_m=sigma, outlier_fraction=0.0, ground=False, seed=2, frame="local")
    # distance to a surface of isotropic noise is |N(0, sigma)|: median 0.674 sigma (less near edges)
    assert np.median(dist(noisy)) == pytest.approx(0.674 * sigma, rel=0.15)
    d = noisy.cloud.xyz - exact.cloud.xyz
    assert d.std() == pytest.approx(sigma, rel=0.03)


def test_body_envelope_is_half_max_width(local_sample):
    body = local_sample.cloud.xyz[local_sample.mask("body")]
    r99 = np.percentile(np.hypot(body[:, 0], body[:, 1]), 99)
    assert r99 == pytest.approx(16.0, rel=0.1)
    assert body[:, 2].max() == pytest.approx(46.0, abs=0.2)


def test_roof_is_a_cone_of_the_study_size(local_sample, twin):
    roof = local_sample.cloud.xyz[local_sample.mask("roof")]
    r = np.hypot(roof[:, 0], roof[:, 1])
    assert np.percentile(r, 99) == pytest.approx(16.0, rel=0.1)
    # least-squares cone about the true axis = total least squares line in (r, z)
    q = np.column_stack([r, roof[:, 2]])
    c = q.mean(axis=0)
    d = np.linalg.svd(q - c, full_matrices=False)[2][0]
    slope = d[1] / d[0]
    apex_z = c[1] - slope * c[0]
    base_r = c[0] + (twin.roof_base_z_m - c[1]) / slope
    assert apex_z - twin.roof_base_z_m == pytest.approx(5.5, rel=0.1)
    assert base_r == pytest.approx(16.0, rel=0.1)
    assert 50.8 < roof[:, 2].max() < 51.4 + 0.1  # the finial's tip is thin: few points near it


def test_plan_azimuth_found_by_pca(local_sample):
    body = local_sample.cloud.xyz[local_sample.mask("body")]
    xy = body[:, :2] - body[:, :2].mean(axis=0)
    w, v = np.linalg.eigh(np.cov(xy.T))
    major = v[:, np.argmax(w)]
    az = math.radians(12.0)
    assert abs(major @ np.array([math.sin(az), math.cos(az)])) > math.cos(math.radians(2.0))


def test_no_ground_no_point_below_foot(twin):
    s = twin.sample(30_000, ground=False, noise_m=0.02, seed=5, frame="local")
    assert s.mask("ground").sum() == 0
    assert s.cloud.xyz[:, 2].min() > -6 * 0.02


def test_ground_is_the_hill_outside_the_footprint(twin, local_sample):
    g = local_sample.cloud.xyz[local_sample.mask("ground")]
    assert np.abs(g[:, 2] - twin.ground_height_m(g[:, 0], g[:, 1])).max() < 0.2
    assert np.hypot(g[:, 0], g[:, 1]).max() <= 60.0 + 0.2
    assert np.hypot(g[:, 0], g[:, 1]).min() > 12.0  # nothing under the ground storey
    east, west = g[g[:, 0] > 40], g[g[:, 0] < -40]
    assert east[:, 2].mean() > west[:, 2].mean() + 3.0  # Snake Hill rises to the east
    m = twin.terrain_mesh(radius_m=30.0, spacing_m=3.0)
    v = np.asarray(m.vertices)
    np.testing.assert_allclose(v[:, 2], twin.ground_height_m(v[:, 0], v[:, 1]))


def test_visible_from_keeps_only_what_a_viewpoint_sees(twin):
    above = np.array([[0.0, 0.0, 400.0]])
    full = twin.sample(30_000, seed=2, noise_m=0.0, outlier_fraction=0.0, ground=False, frame="local")
    seen = twin.sample(30_000, seed=2, noise_m=0.0, outlier_fraction=0.0, ground=False, frame="local", visible_from=above)
    assert 0 < len(seen.cloud) < len(full.cloud)
    xyz = full.cloud.xyz
    # the ground storey's walls stand under the eaves: hidden from straight above
    r = np.hypot(xyz[:, 0], xyz[:, 1])
    wall0 = (xyz[:, 2] < 9.0) & (r < 15.05) & full.mask("body")
    assert wall0.sum() > 100
    kept = seen.cloud.xyz
    assert not ((kept[:, 2] < 9.0) & (np.hypot(kept[:, 0], kept[:, 1]) < 15.05)).any()
    # independent check: rays cast outward from the kept points reach the viewpoint unhindered
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(twin.mesh))
    d = above[0] - kept
    dist = np.linalg.norm(d, axis=1)
    u = d / dist[:, None]
    rays = np.hstack([kept + 0.06 * u, u]).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
    assert np.isinf(hit).mean() > 0.995
    with pytest.raises(ParameterError):
        twin.sample(100, visible_from=np.zeros((2, 2)))


# ---------------------------------------------------------------- georeference


def test_crs_cloud_near_the_site(twin):
    pc = twin.sample_cloud(20_000, seed=0)
    assert pc.crs.to_epsg() == 4547 and twin.crs.to_epsg() == 4547
    to_wgs = pyproj.Transformer.from_crs(pc.crs, "EPSG:4326", always_xy=True)
    lon, lat = to_wgs.transform(pc.xyz[:, 0], pc.xyz[:, 1])
    geod = pyproj.Geod(ellps="WGS84")
    _, _, dist = geod.inv(np.full(lon.shape, SITE_LON), np.full(lat.shape, SITE_LAT), lon, lat)
    assert np.percentile(dist, 99) < 100.0
    h = pc.xyz[:, 2]
    assert 55.0 < np.median(h) < 80.0


def test_origin_and_enu_against_pyproj(twin):
    lon, lat = pyproj.Transformer.from_crs(twin.crs, "EPSG:4326", always_xy=True).transform(*twin.origin_crs[:2])
    assert lon == pytest.approx(SITE_LON, abs=1e-8) and lat == pytest.approx(SITE_LAT, abs=1e-8)
    assert twin.origin_crs[2] == 60.0 and tuple(twin.site) == (SITE_LON, SITE_LAT, 60.0)
    pts = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0], [0.0, 100.0, 0.0], [0.0, 0.0, 50.0]])
    before = pts.copy()
    crs_xyz = twin.local_to_crs(pts)
    np.testing.assert_array_equal(pts, before)
    np.testing.assert_allclose(crs_xyz[0], twin.origin_crs, atol=1e-3)
    # 100 m east / north in the local frame: 100 m away, at azimuth 90 / 0, by an independent geodesic
    to_wgs = pyproj.Transformer.from_crs(twin.crs, "EPSG:4326", always_xy=True)
    lon, lat = to_wgs.transform(crs_xyz[:, 0], crs_xyz[:, 1])
    geod = pyproj.Geod(ellps="WGS84")
    az_e, _, d_e = geod.inv(SITE_LON, SITE_LAT, lon[1], lat[1])
    az_n, _, d_n = geod.inv(SITE_LON, SITE_LAT, lon[2], lat[2])
    assert d_e == pytest.approx(100.0, abs=0.01) and az_e == pytest.approx(90.0, abs=0.01)
    assert d_n == pytest.approx(100.0, abs=0.01) and az_n == pytest.approx(0.0, abs=0.01)
    assert crs_xyz[3, 2] == pytest.approx(110.0, abs=1e-3)


def test_local_and_crs_clouds_agree(twin):
    loc = twin.sample(10_000, seed=9, frame="local")
    crs = twin.sample(10_000, seed=9, frame="crs")
    assert loc.cloud.crs is None and loc.cloud.anchor.lon == SITE_LON
    np.testing.assert_array_equal(loc.labels, crs.labels)
    exact = twin._local_to_crs_exact(np.asarray(loc.cloud.xyz))
    np.testing.assert_allclose(crs.cloud.xyz, exact, atol=1e-3, rtol=0)


# ---------------------------------------------------------------- simple buildings


def test_two_storey_building():
    t = two_storey_building()
    v = t.vertices
    assert np.hypot(v[:, 0], v[:, 1]).max() == pytest.approx(20.0)
    assert v[:, 2].max() == pytest.approx(27.0)
    s = t.sample(40_000, seed=1, frame="local", noise_m=0.0, outlier_fraction=0.0)
    xyz = s.cloud.xyz
    upper, lower = xyz[s.mask("upper")], xyz[s.mask("lower")]
    assert upper[:, 2].min() >= 12.0 - 1e-9 and lower[:, 2].max() <= 12.0 + 1e-9
    assert np.hypot(upper[:, 0], upper[:, 1]).max() <= 9.0 + 1e-9
    assert np.abs(xyz[s.mask("ground"), 2]).max() == 0.0
    assert len(t.sample_cloud(1_000, seed=0)) == 1_000


def test_hall_with_tower():
    t = hall_with_tower()
    s = t.sample(40_000, seed=1, frame="local", noise_m=0.0, outlier_fraction=0.0, ground=False)
    hall, tower = s.cloud.xyz[s.mask("hall")], s.cloud.xyz[s.mask("tower")]
    np.testing.assert_allclose(hall.min(axis=0), [-20, -10, 0], atol=0.05)
    np.testing.assert_allclose(hall.max(axis=0), [20, 10, 10], atol=0.05)
    assert np.hypot(tower[:, 0] - 26.0, tower[:, 1]).max() <= 6.0 + 1e-9
    assert tower[:, 2].max() == pytest.approx(35.0)
    assert t.roof_base_z_m is None
    shifted = hall_with_tower(HallTowerParams(tower_gap_m=4.0))
    assert shifted.vertices[:, 0].max() == pytest.approx(36.0)


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "kwargs",
    [
        {"eave_projection_m": (1.0, 2.0)},
        {"storey_heights_m": ()},
        {"roof_rise_m": 6.0},
        {"top_width_m": 40.0},
        {"bay_depth_ratio": 0.4},
        {"n_columns": -1},
        {"eave_slope_deg": 85.0},
        {"storey_heights_m": (11.0, 2.0, 8.5, 8.5, 9.5)},
        {"lat": 95.0},
        {"gallery_depth_m": 5.0},
    ],
)
def test_bad_tower_params(kwargs):
    with pytest.raises(ParameterError):
        TowerParams(**kwargs)


def test_bad_crs_and_sample_arguments(twin):
    with pytest.raises(CRSError):
        TowerParams(crs="EPSG:4326")
    with pytest.raises(ParameterError):
        TwoStoreyParams(upper_radius_m=25.0)
    with pytest.raises(ParameterError):
        Terrain(grade=-1.0)
    for kwargs in ({"frame": "wgs84"}, {"outlier_fraction": 1.0}, {"noise_m": -1.0}, {"ground_radius_m": 10.0}):
        with pytest.raises(ParameterError):
            twin.sample(100, **kwargs)
    with pytest.raises(ParameterError):
        twin.sample(0)
    with pytest.raises(ParameterError) as e:
        twin.sample(100).mask("spire")
    assert "body" in str(e.value)
    with pytest.raises(GeometryError):
        twin.local_to_crs(np.zeros((0, 3)))
