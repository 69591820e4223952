"""Tests of the cleaning steps of heritage_survey.cloud: voxels, outliers, ground."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from heritage_survey.cloud import (
    PointCloud,
    ground_mask,
    remove_ground,
    remove_statistical_outliers,
    statistical_outlier_index,
    voxel_downsample,
)
from heritage_survey.errors import CRSError, GeometryError, ParameterError

UTM = np.array([540_000.0, 3_370_000.0, 0.0])


# -- voxel downsampling -------------------------------------------------------------------------


def test_voxel_count_bounds_and_positions() -> None:
    rng = np.random.default_rng(0)
    xyz = rng.uniform(0, 10, (20_000, 3)) + UTM
    pc = PointCloud(xyz, crs="EPSG:4547")
    down = voxel_downsample(pc, 1.0)
    # a 10 m cube, densely filled: at least the 10^3 inner voxels, at most 11^3 (grid offset)
    assert 1000 <= len(down) <= 11**3
    assert down.crs.equals(pc.crs)
    # each output point is the mean of a voxel's points: inside the cloud's box
    assert (down.xyz >= xyz.min(axis=0) - 1e-9).all() and (down.xyz <= xyz.max(axis=0) + 1e-9).all()
    # and within one voxel diagonal of an input point
    from scipy.spatial import cKDTree

    d, _ = cKDTree(xyz).query(down.xyz)
    assert d.max() < np.sqrt(3)
    coarse = voxel_downsample(pc, 5.0)
    assert 8 <= len(coarse) <= 27 < len(down)


def test_voxel_keeps_precision_at_utm_magnitudes() -> None:
    rng = np.random.default_rng(1)
    local = rng.uniform(0, 2, (3000, 3))
    near = voxel_downsample(PointCloud(local, crs="EPSG:4547"), 0.05)
    far = voxel_downsample(PointCloud(local + UTM, crs="EPSG:4547"), 0.05)
    assert len(near) == len(far)
    np.testing.assert_allclose(far.xyz - UTM, near.xyz, rtol=0, atol=1e-6)


def test_voxel_colours_averaged_and_input_untouched() -> None:
    xyz = np.array([[0.1, 0.1, 0.1], [0.2, 0.2, 0.2], [5.1, 5.1, 5.1]]) + UTM
    colors = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    pc = PointCloud(xyz, crs="EPSG:4547", colors=colors)
    before = pc.xyz.copy()
    down = pc.voxel_downsample(1.0)
    assert down is not pc and len(down) == 2
    np.testing.assert_allclose(down.xyz[0], xyz[:2].mean(axis=0), atol=1e-9)
    np.testing.assert_allclose(down.colors, [[0.5, 0.0, 0.5], [0.0, 1.0, 0.0]], atol=1e-12)
    np.testing.assert_array_equal(pc.xyz, before)


def test_voxel_deterministic_sorted() -> None:
    rng = np.random.default_rng(2)
    pc = PointCloud(rng.uniform(0, 5, (5000, 3)), anchor=(114.3, 30.5, 20.0))
    a, b = voxel_downsample(pc, 0.7), voxel_downsample(pc, 0.7)
    np.testing.assert_array_equal(a.xyz, b.xyz)
    order = np.lexsort((a.xyz[:, 2], a.xyz[:, 1], a.xyz[:, 0]))
    np.testing.assert_array_equal(order, np.arange(len(a)))
    assert a.anchor == pc.anchor


@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), float("inf"), "big", None])
def test_voxel_bad_parameter(bad) -> None:
    with pytest.raises(ParameterError, match="voxel_m"):
        voxel_downsample(PointCloud(np.zeros((3, 3))), bad)


def test_voxel_too_small_for_extent() -> None:
    pc = PointCloud(np.array([[0.0, 0, 0], [1e6, 0, 0]]))
    with pytest.raises(ParameterError, match="voxel_m"):
        voxel_downsample(pc, 1e-6)


# -- statistical outliers ---------------------------------------------------------------------------


def test_outliers_removed() -> None:
    rng = np.random.default_rng(3)
    core = rng.normal(0, 1, (2000, 3))
    far = np.array([[30.0, 0, 0], [0, -25, 0], [0, 0, 40], [20, 20, 20], [-30, 10, 5]])
    pc = PointCloud(np.vstack([core, far]) + UTM, crs="EPSG:4547")
    kept = statistical_outlier_index(pc, nb_neighbors=20, std_ratio=2.0)
    assert kept.dtype == np.int64 and (np.diff(kept) > 0).all()
    assert not set(range(2000, 2005)) & set(kept.tolist())
    assert kept.size >= 0.9 * 2000
    clean = remove_statistical_outliers(pc)
    np.testing.assert_array_equal(clean.xyz, pc.xyz[kept])
    np.testing.assert_array_equal(pc.remove_statistical_outliers().xyz, clean.xyz)
    np.testing.assert_array_equal(pc.statistical_outlier_index(), kept)


@pytest.mark.parametrize(
    ("kw", "name"),
    [({"nb_neighbors": 0}, "nb_neighbors"), ({"nb_neighbors": 2.5}, "nb_neighbors"), ({"nb_neighbors": 50}, "nb_neighbors"),
     ({"nb_neighbors": True}, "nb_neighbors"), ({"std_ratio": 0}, "std_ratio"), ({"std_ratio": float("nan")}, "std_ratio")],
)
def test_outlier_parameters(kw, name) -> None:
    pc = PointCloud(np.random.default_rng(0).normal(size=(30, 3)))
    with pytest.raises(ParameterError, match=name):
        statistical_outlier_index(pc, **kw)


# -- ground removal -----------------------------------------------------------------------------------


def _site(slope_x: float = 0.15, slope_y: float = 0.1, hill: bool = False, seed: int = 0):
    """A sloped (or hill) terrain 100 m x 100 m, 0.5 m spacing, and a box building on it."""
    rng = np.random.default_rng(seed)
    g = np.mgrid[0:100:0.5, 0:100:0.5].reshape(2, -1).T + rng.uniform(-0.1, 0.1, (40_000, 2))

    def terrain(xy: np.ndarray) -> np.ndarray:
        if hill:
            r = np.hypot(xy[:, 0] - 50, xy[:, 1] - 50)
            return 30.0 - 0.18 * r  # a round hill, the building on its top
        return slope_x * xy[:, 0] + slope_y * xy[:, 1]

    inside = (np.abs(g - 50) < 10).all(axis=1)
    ground = g[~inside]
    ground = np.column_stack([ground, terrain(ground) + rng.normal(0, 0.03, len(ground))])
    # box 20 x 20 m, 15 m high: four walls and a roof, from its lowest foot upward
    foot = terrain(np.array([[40.0, 40.0], [60.0, 60.0], [40.0, 60.0], [60.0, 40.0], [50.0, 50.0]])).min()
    s = np.arange(40, 60.01, 0.5)
    h = np.arange(0, 15.01, 0.5)
    walls = []
    for fixed, axis in [(40.0, 0), (60.0, 0), (40.0, 1), (60.0, 1)]:
        a, b = np.meshgrid(s, h)
        xy = np.column_stack([np.full(a.size, fixed), a.ravel()]) if axis == 0 else np.column_stack([a.ravel(), np.full(a.size, fixed)])
        z = foot + b.ravel()
        keep = z >= terrain(xy)  # the walls start at the terrain
        walls.append(np.column_stack([xy, z])[keep])
    rx, ry = np.meshgrid(s, s)
    roof = np.column_stack([rx.ravel(), ry.ravel(), np.full(rx.size, foot + 15.0)])
    building = np.vstack(walls + [roof])
    above = building[:, 2] - terrain(building[:, :2])
    return ground, building, above


@pytest.mark.parametrize("kind", ["slope", "steep", "hill"])
def test_ground_removal_keeps_box_removes_slope(kind: str) -> None:
    ground, building, above = _site(*{"slope": (0.15, 0.1, False), "steep": (0.2, -0.15, False), "hill": (0, 0, True)}[kind])
    pc = PointCloud(np.vstack([ground, building]) + UTM, crs="EPSG:4547")
    mask = ground_mask(pc, cell_m=1.0, height_m=0.5, max_window_m=40.0)
    g_mask, b_mask = mask[: len(ground)], mask[len(ground):]
    assert g_mask.mean() > 0.99, f"only {g_mask.mean():.3f} of the terrain found"
    # every building point more than 1 m above the terrain stays
    assert not b_mask[above > 1.0].any()
    assert (~b_mask).mean() > 0.95
    cleaned = remove_ground(pc, cell_m=1.0, height_m=0.5, max_window_m=40.0)
    assert len(cleaned) == int((~mask).sum())
    np.testing.assert_array_equal(cleaned.xyz, pc.xyz[~mask])
    np.testing.assert_array_equal(pc.remove_ground(max_window_m=40.0).xyz, cleaned.xyz)
    np.testing.assert_array_equal(pc.ground_mask(max_window_m=40.0), mask)


def test_ground_height_threshold() -> None:
    ground, building, _ = _site(seed=4)
    low = ground[::50].copy()
    low[:, 2] += 0.3  # 0.3 m above the terrain: ground at 0.5 m, not at 0.1 m
    pc = PointCloud(np.vstack([ground, building, low]), anchor=(114.3, 30.55, 20.0))
    m05 = ground_mask(pc, height_m=0.5)
    m01 = ground_mask(pc, height_m=0.1)
    tail = slice(len(ground) + len(building), None)
    assert m05[tail].mean() > 0.95 and m01[tail].mean() < 0.05


@settings(deadline=None, max_examples=10)
@given(sx=st.floats(-0.2, 0.2), sy=st.floats(-0.2, 0.2), z0=st.floats(-50, 3000))
@example(sx=0.2, sy=0.2, z0=3000.0)  # steepest diagonal slope drawn (0.28), highest ground
@example(sx=-0.2, sy=-0.2, z0=-50.0)
@example(sx=0.0, sy=0.0, z0=0.0)  # level
def test_plane_terrain_is_all_ground(sx: float, sy: float, z0: float) -> None:
    g = np.mgrid[0:40:0.7, 0:40:0.7].reshape(2, -1).T
    pc = PointCloud(np.column_stack([g, z0 + sx * g[:, 0] + sy * g[:, 1]]) + UTM * [1, 1, 0], crs="EPSG:4547")
    assert ground_mask(pc, max_window_m=20.0).all()
    with pytest.raises(GeometryError, match="terrain"):
        remove_ground(pc, max_window_m=20.0)


@pytest.mark.parametrize(
    ("kw", "name"),
    [({"cell_m": 0}, "cell_m"), ({"height_m": -1}, "height_m"), ({"max_window_m": 2.0}, "max_window_m"),
     ({"slope": -0.1}, "slope"), ({"max_dh_m": 0}, "max_dh_m"), ({"cell_m": 1e-4}, "cell_m")],
)
def test_ground_parameters(kw, name) -> None:
    pc = PointCloud(np.array([[0.0, 0, 0], [100, 100, 1], [50, 50, 0]]))
    with pytest.raises(ParameterError, match=name) as err:
        ground_mask(pc, **kw)
    assert "expected" in str(err.value)


def test_ground_needs_vertical_axis() -> None:
    pc = PointCloud(np.array([[-2.27e6, 5.0e6, 3.2e6], [-2.27e6, 5.0e6, 3.21e6]]), crs="EPSG:4978")
    with pytest.raises(CRSError, match="geocentric"):
        ground_mask(pc)


def test_anchored_cloud_with_projected_looking_coordinates_is_refused():
    from heritage_survey.cloud import Anchor, PointCloud
    from heritage_survey.errors import CRSError

    with pytest.raises(CRSError, match="look like projected coordinates"):
        PointCloud(np.array([[674521.9, 1206740.1, 627.5], [674530.0, 1206750.0, 630.0]]),
                   anchor=Anchor(13.4, 52.5, 40.0), source="sample_c.las")
    PointCloud(np.array([[150.0, -80.0, 12.0]]), anchor=Anchor(13.4, 52.5, 40.0))  # local metres: fine
