"""Image pairs from the plan (the study's Eq. 3 / Eq. 4 and beyond) and the COLMAP baselines."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pycolmap
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hst

from heritage_survey.camera import CAMERAS
from heritage_survey.errors import ParameterError, TableError
from heritage_survey.flown.join import join_flown
from heritage_survey.flown.pairs import (
    PairParams,
    pairs_exhaustive,
    pairs_from_plan,
    pairs_sequential,
    pairs_spatial,
    pairs_summary,
)
from heritage_survey.frame import LocalFrame
from heritage_survey.plan import plan_cone, plan_cylinder
from heritage_survey.surfaces import Cone, Cylinder
from heritage_survey.synthetic.simulate import simulate_flight

CAM = CAMERAS["p4rtk"]


@pytest.fixture(scope="module")
def plan() -> pd.DataFrame:
    """The case study: cylinder r 16, d 11, Δs 2, 4 rings (R 27, 85 stations) + the cone ring above."""
    body = plan_cylinder(Cylinder([0, 0, 0], [0, 0, 1], 16.0, 46.0), CAM, distance_m=11.0, baseline_m=2.0,
                         side_overlap=0.64, z_min_m=30.0, z_max_m=46.0)
    roof = plan_cone(Cone([0, 0, 46.0], [0, 0, 1], 16.0, 5.5), CAM, gsd_m=0.0032, baseline_m=1.5, tilt_shift_m=3.0)
    return pd.concat([body, roof], ignore_index=True)


def _gauss_markov(n: int, sd: float, tau_s: float, dt_s: float, rng: np.random.Generator) -> np.ndarray:
    phi = math.exp(-dt_s / tau_s)
    e = np.empty(n)
    e[0] = rng.normal(0, sd)
    w = rng.normal(0, sd * math.sqrt(1 - phi * phi), n)
    for k in range(1, n):
        e[k] = phi * e[k - 1] + w[k]
    return e


def flown(stations: pd.DataFrame, *, gnss: str = "rtk", seed: int = 0) -> pd.DataFrame:
    """Joined images: one per planned shot in plan order, planned position + position error."""
    rng = np.random.default_rng(seed)
    n = len(stations)
    if gnss == "rtk":  # independent per shot: 2 cm horizontal, 3 cm vertical
        err = np.c_[rng.normal(0, 0.02, (n, 2)), rng.normal(0, 0.03, n)]
    else:  # plain GNSS: 1.5 m horizontal, 0.5 m vertical, slow drift (tau 5 min, 4 s a shot)
        err = np.c_[_gauss_markov(n, 1.5, 300, 4, rng), _gauss_markov(n, 1.5, 300, 4, rng),
                    _gauss_markov(n, 0.5, 300, 4, rng)]
    xyz = stations[["x_m", "y_m", "z_m"]].to_numpy() + err
    return pd.DataFrame({
        "image_name": [f"100MEDIA/DJI_{i + 1:04d}.JPG" for i in range(n)],
        "x_m": xyz[:, 0], "y_m": xyz[:, 1], "z_m": xyz[:, 2],
        "shot_id": stations.shot_id.to_numpy(), "match_status": "matched",
        "gimbal_pitch_deg": stations.pitch_deg.to_numpy(),
    })


def _keyed(pairs: pd.DataFrame) -> dict[tuple[str, str], str]:
    return dict(zip(zip(pairs.image_a, pairs.image_b), pairs.kinds))


def _info(images: pd.DataFrame, stations: pd.DataFrame) -> pd.DataFrame:
    return images.merge(stations[["shot_id", "surface_id", "line", "station", "shot", "target_x_m", "target_y_m",
                                  "target_z_m"]], on="shot_id", how="left")


def _has(kinds: dict, a: str, b: str, kind: str) -> bool:
    k = kinds.get((min(a, b), max(a, b)))
    return k is not None and kind in k.split(",")


# ----------------------------------------------------------------------------- the study's equations
def test_every_pair_of_eq3_and_eq4_is_found_rtk(plan):
    """Brute force over all image pairs: Eq. 3 / Eq. 4 on the flown positions (tolerance 0.25 Δs)."""
    imgs = flown(plan, seed=1)
    pairs = pairs_from_plan(imgs, plan)
    kinds = _keyed(pairs)
    info = _info(imgs, plan)
    xyz = info[["x_m", "y_m", "z_m"]].to_numpy()
    i, j = np.triu_indices(len(info), 1)
    dxy = np.hypot(*(xyz[j, :2] - xyz[i, :2]).T)
    dz = xyz[j, 2] - xyz[i, 2]
    same_surf = info.surface_id.to_numpy()[i] == info.surface_id.to_numpy()[j]
    same_shot = info.shot.to_numpy()[i] == info.shot.to_numpy()[j]
    ds = {"A": 2 * 27 * math.sin(math.pi / 85), "B": None}
    roof = plan[(plan.surface_id == "B") & (plan.shot == "center")]
    ds["B"] = float(np.hypot(*(roof[["x_m", "y_m"]].to_numpy()[1] - roof[["x_m", "y_m"]].to_numpy()[0])))
    dsi = np.array([ds[s] for s in info.surface_id.to_numpy()[i]])
    eq3 = same_surf & (np.abs(dxy - dsi) <= 0.25 * dsi) & (np.abs(dz) <= 0.25 * dsi)
    dh = 11.0 * (1 - 0.64)
    eq4 = same_surf & same_shot & (np.abs(np.abs(dz) - dh) <= 0.5) & (dxy <= 0.5)
    assert eq3.sum() == 85 * 4 * 9 + 50 * 9  # every station with the next, all shot combinations
    assert eq4.sum() == 85 * 3 * 3
    names = info.image_name.to_numpy()
    for sel, kind in ((eq3, "lateral"), (eq4, "vertical")):
        missing = [(a, b) for a, b in zip(names[i[sel]], names[j[sel]]) if not _has(kinds, a, b, kind)]
        assert missing == []
    # k = 2 lateral neighbours too, with their step
    lat2 = pairs[pairs.kinds.str.contains("lateral") & (pairs.step == 2)]
    assert len(lat2) == (85 * 4 + 50) * 9


def test_lateral_and_vertical_neighbours_found_with_plain_gnss_drift(plan):
    """1.5 m horizontal error with a 5-minute drift: the plan's neighbours are still all found."""
    imgs = flown(plan, gnss="gnss", seed=2)
    pairs = pairs_from_plan(imgs, plan)
    kinds = _keyed(pairs)
    info = _info(imgs, plan).set_index("shot_id")
    name = info.image_name
    tol = pairs.attrs["tolerance_m"]
    assert 1.0 < tol["position_sd_horizontal_m"] < 2.5  # estimated from flown - planned
    miss = 0
    for (surf, line), g in plan.groupby(["surface_id", "line"]):
        n = g.station.max() + 1
        for shot in ("center", "up", "down"):
            for s in range(n):
                a = name[f"{surf}-L{line}-S{s:03d}-{shot}"]
                b = name[f"{surf}-L{line}-S{(s + 1) % n:03d}-{shot}"]
                miss += not _has(kinds, a, b, "lateral")
                if surf == "A" and line < 3:
                    c = name[f"{surf}-L{line + 1}-S{s:03d}-{shot}"]
                    miss += not _has(kinds, a, c, "vertical")
    assert miss == 0


def test_no_pair_between_images_that_cannot_overlap(plan):
    imgs = flown(plan, seed=3)
    pairs = pairs_from_plan(imgs, plan)
    info = _info(imgs, plan).set_index("image_name")
    xa, ya = info.loc[pairs.image_a, "x_m"].to_numpy(), info.loc[pairs.image_a, "y_m"].to_numpy()
    xb, yb = info.loc[pairs.image_b, "x_m"].to_numpy(), info.loc[pairs.image_b, "y_m"].to_numpy()
    ang = np.degrees(np.abs(np.angle(np.exp(1j * (np.arctan2(ya, xa) - np.arctan2(yb, xb))))))
    assert ang.max() < 90.0  # nothing across the tower
    # a down shot of ring L and the up shot of ring L+1 (3 Δh between their aim points) never
    sa, sb = info.loc[pairs.image_a, "shot"].to_numpy(), info.loc[pairs.image_b, "shot"].to_numpy()
    la, lb = info.loc[pairs.image_a, "line"].to_numpy(), info.loc[pairs.image_b, "line"].to_numpy()
    surf = info.loc[pairs.image_a, "surface_id"].to_numpy() == info.loc[pairs.image_b, "surface_id"].to_numpy()
    bad = surf & (((sa == "down") & (sb == "up") & (lb == la + 1)) | ((sb == "down") & (sa == "up") & (la == lb + 1)))
    assert not bad.any()


def test_ring_closure_and_station_shots(plan):
    imgs = flown(plan, seed=4)
    kinds = _keyed(pairs_from_plan(imgs, plan))
    name = imgs.set_index("shot_id").image_name
    for surf, line, n in [("A", k, 85) for k in range(4)] + [("B", 0, 50)]:
        for shot in ("center", "up", "down"):
            assert _has(kinds, name[f"{surf}-L{line}-S000-{shot}"], name[f"{surf}-L{line}-S{n - 1:03d}-{shot}"],
                        "lateral")
    for wp in plan.waypoint_id.unique():
        c, u, d = (name[f"{wp}-{s}"] for s in ("center", "up", "down"))
        assert _has(kinds, c, u, "station") and _has(kinds, c, d, "station") and _has(kinds, u, d, "station")


def test_convergent_pairs_point_where_the_design_says(plan):
    imgs = flown(plan, seed=5)
    pairs = pairs_from_plan(imgs, plan)
    info = _info(imgs, plan).set_index("image_name")
    conv = pairs[pairs.kinds.str.contains("convergent")]
    a, b = info.loc[conv.image_a], info.loc[conv.image_b]
    tilted = np.where(a.shot.to_numpy() == "center", b.shot.to_numpy(), a.shot.to_numpy())
    centre = np.where(a.shot.to_numpy() == "center", a.shot.to_numpy(), b.shot.to_numpy())
    assert set(tilted) == {"up", "down"} and set(centre) == {"center"}
    # the tilted shot's planned aim point is the centre shot's (same station) or one chord away
    ta, tb = a[["target_x_m", "target_y_m", "target_z_m"]].to_numpy(), b[["target_x_m", "target_y_m", "target_z_m"]].to_numpy()
    gap = np.linalg.norm(ta - tb, axis=1)
    chord_wall = 2 * 16 * math.sin(math.pi / 85)
    assert np.all(gap < chord_wall + 1e-6)
    assert (gap < 1e-6).sum() == 85 * 3 * 2  # up of L -> centre of L+1 and down of L+1 -> centre of L
    up_line = np.where(a.shot.to_numpy() == "up", a.line.to_numpy(), np.where(b.shot.to_numpy() == "up", b.line, -1))
    ctr_line = np.where(a.shot.to_numpy() == "center", a.line.to_numpy(), b.line.to_numpy())
    assert np.all(ctr_line[up_line >= 0] == up_line[up_line >= 0] + 1)  # up shots pair with the ring above
    assert len(conv) == 85 * 3 * 2 * 3  # same and neighbouring stations; none for the top ring's up shot


def test_cross_links_between_the_body_top_ring_and_the_roof(plan):
    imgs = flown(plan, seed=6)
    pairs = pairs_from_plan(imgs, plan)
    info = _info(imgs, plan).set_index("image_name")
    cross = pairs[pairs.kind == "cross"]
    assert len(cross) > 0
    sa, sb = info.loc[cross.image_a, "surface_id"].to_numpy(), info.loc[cross.image_b, "surface_id"].to_numpy()
    assert np.all(sa != sb)
    body_line = np.where(sa == "A", info.loc[cross.image_a, "line"], info.loc[cross.image_b, "line"])
    assert set(body_line) <= {2, 3} and 3 in set(body_line)
    counts = pd.concat([cross.image_a, cross.image_b]).value_counts()
    assert counts.max() <= 10
    none = pairs_from_plan(imgs, plan, params=PairParams(cross=False))
    assert (none.kind != "cross").all()


def test_identical_input_gives_identical_pairs_and_row_order_does_not_matter(plan):
    imgs = flown(plan, gnss="gnss", seed=7)
    p1 = pairs_from_plan(imgs, plan)
    p2 = pairs_from_plan(imgs.copy(), plan)
    shuffled = imgs.sample(frac=1.0, random_state=3).reset_index(drop=True)
    p3 = pairs_from_plan(shuffled, plan)
    pd.testing.assert_frame_equal(p1, p2)
    pd.testing.assert_frame_equal(p1, p3)
    assert (p1.image_a < p1.image_b).all()
    assert list(zip(p1.image_a, p1.image_b)) == sorted(zip(p1.image_a, p1.image_b))
    assert not p1.duplicated(["image_a", "image_b"]).any()


def test_input_is_not_modified(plan):
    imgs = flown(plan, seed=8)
    before, st_before = imgs.copy(), plan.copy()
    pairs_from_plan(imgs, plan)
    pd.testing.assert_frame_equal(imgs, before)
    pd.testing.assert_frame_equal(plan, st_before)


# ----------------------------------------------------------------------------- bad and partial input
def test_unmatched_images_get_spatial_pairs_and_none_is_dropped(plan):
    imgs = flown(plan, seed=9)
    imgs.loc[[5, 400, 700], "match_status"] = "unmatched"
    imgs.loc[[5, 400, 700], "shot_id"] = None
    imgs.loc[[900], "match_status"] = "ambiguous"
    extra = pd.DataFrame({"image_name": ["STRAY.JPG"], "x_m": [60.0], "y_m": [0.0], "z_m": [35.0],
                          "shot_id": [np.nan], "match_status": ["unmatched"], "gimbal_pitch_deg": [0.0]})
    imgs = pd.concat([imgs, extra], ignore_index=True)
    pairs = pairs_from_plan(imgs, plan, params=PairParams(spatial_neighbors=4))
    seen = set(pairs.image_a) | set(pairs.image_b)
    assert seen == set(imgs.image_name)
    assert pairs.attrs["unpaired"] == {}
    for n in imgs.image_name[[5, 400, 700, 900, len(imgs) - 1]]:
        mine = pairs[(pairs.image_a == n) | (pairs.image_b == n)]
        assert set(mine.kind) == {"spatial"} and len(mine) >= 4


def test_images_without_position_paired_by_sequence_or_left_out_with_reason(plan):
    imgs = flown(plan, seed=10)
    imgs.loc[[10, 11], "x_m"] = np.nan
    imgs.loc[[500], "z_m"] = np.nan
    names = imgs.image_name[[10, 11, 500]].tolist()
    pairs = pairs_from_plan(imgs, plan, params=PairParams(sequence_neighbors=2))
    for n in names:
        mine = pairs[(pairs.image_a == n) | (pairs.image_b == n)]
        assert set(mine.kind) == {"sequential"} and len(mine) == 4
        assert mine.distance_m.isna().all()
    dropped = pairs_from_plan(imgs, plan, params=PairParams(missing_position="drop"))
    seen = set(dropped.image_a) | set(dropped.image_b)
    assert not (set(names) & seen)
    un = dropped.attrs["unpaired"]
    assert sorted(un) == sorted(names) and all("no position" in r for r in un.values())


def test_duplicate_names_and_missing_columns_raise(plan):
    imgs = flown(plan, seed=11)
    dup = imgs.copy()
    dup.loc[3, "image_name"] = dup.loc[4, "image_name"]
    with pytest.raises(TableError, match="image_name"):
        pairs_from_plan(dup, plan)
    with pytest.raises(TableError, match="shot_id"):
        pairs_from_plan(imgs.drop(columns="shot_id"), plan)
    with pytest.raises(TableError, match="x_m"):
        pairs_from_plan(imgs.drop(columns="x_m"), plan)
    with pytest.raises(TableError):
        pairs_spatial(dup)
    with pytest.raises(TableError):
        pairs_sequential(dup)
    with pytest.raises(ParameterError, match="lateral_steps"):
        PairParams(lateral_steps=-1)
    with pytest.raises(ParameterError, match="missing_position"):
        PairParams(missing_position="guess")


def test_study_k1_gives_fewer_lateral_pairs(plan):
    imgs = flown(plan, seed=12)
    k1 = pairs_from_plan(imgs, plan, params=PairParams(lateral_steps=1))
    assert set(k1.step) == {0, 1}
    assert (k1.kinds.str.contains("lateral")).sum() == (85 * 4 + 50) * 9


# ----------------------------------------------------------------------------- baselines
def _table(xyz: np.ndarray) -> pd.DataFrame:
    return pd.DataFrame({"image_name": [f"img_{i:04d}.jpg" for i in range(len(xyz))],
                         "x_m": xyz[:, 0], "y_m": xyz[:, 1], "z_m": xyz[:, 2]})


def test_exhaustive_count_and_guard():
    imgs = _table(np.random.default_rng(0).uniform(0, 50, (37, 3)))
    ex = pairs_exhaustive(imgs)
    assert len(ex) == 37 * 36 // 2 and set(ex.kind) == {"exhaustive"}
    assert (ex.image_a < ex.image_b).all() and not ex.duplicated(["image_a", "image_b"]).any()
    with pytest.raises(ParameterError, match="max_pairs"):
        pairs_exhaustive(imgs, max_pairs=100)
    assert len(pairs_exhaustive(imgs[["image_name"]], max_pairs=None)) == 666


def test_spatial_definition_on_a_small_case():
    rng = np.random.default_rng(1)
    xyz = np.c_[rng.uniform(0, 400, (300, 2)), rng.uniform(0, 80, 300)]
    imgs = _table(xyz)
    sp = pairs_spatial(imgs)
    idx = pd.Index(imgs.image_name)
    a, b = idx.get_indexer(sp.image_a), idx.get_indexer(sp.image_b)
    dxy = np.hypot(*(xyz[a, :2] - xyz[b, :2]).T)
    assert dxy.max() <= 100.0  # ignore_z: horizontal distance
    d = np.hypot(*(xyz[:, None, :2] - xyz[None, :, :2]).transpose(2, 0, 1))
    rank = np.argsort(np.argsort(d, axis=1), axis=1)  # 0 = itself
    chosen = ((rank <= 50) & (d <= 100.0))
    np.fill_diagonal(chosen, False)
    assert np.all(chosen[a, b] | chosen[b, a])  # each pair among the 50 nearest of one of its images
    assert len(sp) == int((chosen | chosen.T)[np.triu_indices(300, 1)].sum())
    per_image_choice = chosen.sum(axis=1)
    assert per_image_choice.max() <= 50


def test_sequential_offsets():
    imgs = pd.DataFrame({"image_name": [f"DJI_{i:04d}.JPG" for i in range(1100)]}).sample(frac=1, random_state=0)
    q = pairs_sequential(imgs)
    first = q[q.image_a == "DJI_0000.JPG"]
    assert sorted(first.step) == [1, 2, 4, 8, 16, 32, 64, 128, 256, 512]
    lin = pairs_sequential(imgs, overlap=3, quadratic_overlap=False)
    assert len(lin) == 3 * 1100 - 6 and sorted(set(lin.step)) == [1, 2, 3]
    ia = lin.image_a.str[4:8].astype(int)
    ib = lin.image_b.str[4:8].astype(int)
    assert np.all(ib - ia == lin.step)


@settings(deadline=None, max_examples=25)
@given(n=hst.integers(0, 60), overlap=hst.integers(1, 8), quad=hst.booleans(), seed=hst.integers(0, 10**6))
def test_baselines_are_well_formed(n, overlap, quad, seed):
    rng = np.random.default_rng(seed)
    names = rng.permutation([f"n{i:03d}" for i in range(n)])
    xyz = rng.uniform(0, 300, (n, 3))
    imgs = pd.DataFrame({"image_name": names, "x_m": xyz[:, 0], "y_m": xyz[:, 1], "z_m": xyz[:, 2]})
    for pairs in (pairs_sequential(imgs, overlap=overlap, quadratic_overlap=quad),
                  pairs_spatial(imgs, max_num_neighbors=overlap, max_distance_m=150.0), pairs_exhaustive(imgs)):
        assert (pairs.image_a < pairs.image_b).all()
        assert list(zip(pairs.image_a, pairs.image_b)) == sorted(zip(pairs.image_a, pairs.image_b))
        assert not pairs.duplicated(["image_a", "image_b"]).any()
    offs = {1 << k for k in range(overlap)} if quad else set(range(1, overlap + 1))
    assert len(pairs_sequential(imgs, overlap=overlap, quadratic_overlap=quad)) == sum(max(0, n - o) for o in offs)


def _colmap_db(tmp_path, xyz):
    db = pycolmap.Database.open(str(tmp_path / "db.db"))
    cid = db.write_camera(pycolmap.Camera.create_from_model_name(1, "SIMPLE_PINHOLE", 1000.0, 100, 100))
    names = {}
    for i, p in enumerate(xyz):
        iid = db.write_image(pycolmap.Image(name=f"img_{i:04d}.jpg", camera_id=cid))
        names[iid] = f"img_{i:04d}.jpg"
        sensor = pycolmap.sensor_t(type=pycolmap.SensorType.CAMERA, id=cid)
        db.write_pose_prior(pycolmap.PosePrior(position=p, corr_data_id=pycolmap.data_t(sensor_id=sensor, id=iid),
                                               coordinate_system=pycolmap.PosePriorCoordinateSystem.CARTESIAN))
    return db, names


def test_baselines_match_pycolmap_generators(tmp_path):
    """pycolmap's own spatial and sequential pair generators on the same images give the same pairs."""
    rng = np.random.default_rng(2)
    xyz = np.c_[rng.uniform(0, 500, (240, 2)), rng.uniform(0, 60, 240)]
    db, names = _colmap_db(tmp_path, xyz)
    imgs = _table(xyz)

    def norm(pairs):
        return sorted({tuple(sorted((names[a], names[b]))) for a, b in pairs})

    for kw, opts in (({}, pycolmap.SpatialPairingOptions()),
                     ({"max_num_neighbors": 7, "max_distance_m": 60.0},
                      pycolmap.SpatialPairingOptions(max_num_neighbors=7, max_distance=60.0)),
                     ({"max_num_neighbors": 5, "max_distance_m": 20.0, "min_num_neighbors": 3},
                      pycolmap.SpatialPairingOptions(max_num_neighbors=5, max_distance=20.0, min_num_neighbors=3))):
        ref = norm(pycolmap.SpatialPairGenerator(opts, db).all_pairs())
        mine = pairs_spatial(imgs, **kw)
        assert list(zip(mine.image_a, mine.image_b)) == ref
    for kw in ({}, {"overlap": 4, "quadratic_overlap": False}):
        opts = pycolmap.SequentialPairingOptions(**kw)
        ref = norm(pycolmap.SequentialPairGenerator(opts, db).all_pairs())
        mine = pairs_sequential(imgs, **kw)
        assert list(zip(mine.image_a, mine.image_b)) == ref
    ref = norm(pycolmap.ExhaustivePairGenerator(pycolmap.ExhaustivePairingOptions(), db).all_pairs())
    mine = pairs_exhaustive(imgs)
    assert list(zip(mine.image_a, mine.image_b)) == ref


# ----------------------------------------------------------------------------- summary
def test_summary_figures(plan):
    imgs = flown(plan, seed=13)
    pairs = pairs_from_plan(imgs, plan)
    s = pairs_summary(pairs, imgs).set_index("kind")
    n = len(imgs)
    counts = pairs.kind.value_counts()
    for k, c in counts.items():
        assert s.loc[k, "pairs"] == c
    assert s.loc["all", "pairs"] == len(pairs)
    assert s.loc["all", "per_image_mean"] == pytest.approx(2 * len(pairs) / n)
    assert s.loc["all", "ratio_to_exhaustive"] == pytest.approx(len(pairs) / (n * (n - 1) / 2))
    assert s.loc["all", "images_unpaired"] == 0
    deg = pd.concat([pairs.image_a, pairs.image_b]).value_counts()
    assert s.loc["all", "per_image_min"] == deg.min() and s.loc["all", "per_image_max"] == deg.max()
    s2 = pairs_summary(pairs, imgs, exhaustive_count=len(pairs_exhaustive(imgs)))
    assert s2.ratio_to_exhaustive.iloc[-1] == pytest.approx(s.loc["all", "ratio_to_exhaustive"])
    assert s.loc["all", "ratio_to_exhaustive"] < 0.03  # a small fraction of exhaustive matching


# ----------------------------------------------------------------------------- with the simulator and the join
@pytest.mark.slow
def test_simulated_flight_joined_and_paired(plan):
    frame = LocalFrame.from_enu(114.3019, 30.5447, 60.0)
    images = simulate_flight(plan, frame, gnss="rtk", seed=3)
    res = join_flown(plan, images, frame)
    joined = res.images
    pairs = pairs_from_plan(joined, plan)
    assert set(pairs.image_a) | set(pairs.image_b) == set(joined.image_name)
    kinds = _keyed(pairs)
    m = joined[joined.match_status == "matched"].set_index("shot_id").image_name
    found = total = 0
    for (surf, line), g in plan.groupby(["surface_id", "line"]):
        n = g.station.max() + 1
        for s in range(n):
            a, b = f"{surf}-L{line}-S{s:03d}-center", f"{surf}-L{line}-S{(s + 1) % n:03d}-center"
            if a in m.index and b in m.index:
                total += 1
                found += _has(kinds, m[a], m[b], "lateral")
    assert total > 0.95 * (85 * 4 + 50) and found == total


# ----------------------------------------------------------------------------- the fast path against the plain one
def _reference_plan_links(images: pd.DataFrame, stations: pd.DataFrame, p: PairParams) -> pd.DataFrame:
    """The plan kinds the plain way (no KD-trees, no chunks, no packed keys): every pair of
    matched images, the rules of the module docstring written out row by row in numpy.
    Assumes every image is matched to a shot."""
    im = images.sort_values("image_name", kind="stable").reset_index(drop=True)
    st = stations.reset_index(drop=True)
    info = st.set_index("shot_id").loc[im.shot_id.to_numpy()]
    f = im[["x_m", "y_m", "z_m"]].to_numpy(float)
    q = info[["x_m", "y_m", "z_m"]].to_numpy(float)
    t = info[["target_x_m", "target_y_m", "target_z_m"]].to_numpy(float)
    wp, shot = info.waypoint_id.to_numpy(object), info.shot.to_numpy(object)
    lkey = list(zip(info.surface_id, info.line))
    # waypoints: first row of each, per line sorted by station
    wps = st.drop_duplicates("waypoint_id")
    wxyz = {w: np.array(v) for w, v in zip(wps.waypoint_id, wps[["x_m", "y_m", "z_m"]].to_numpy())}
    by_line = {k: g.sort_values("station") for k, g in wps.groupby(["surface_id", "line"])}
    d1, smax, closed, period = {}, {}, {}, {}
    for k, g in by_line.items():
        xyz = g[["x_m", "y_m", "z_m"]].to_numpy()
        steps = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
        d1[k] = float(np.median(steps)) if len(steps) else np.nan
        smax[k] = float(steps.max()) if len(steps) else 0.0
        closed[k] = len(g) >= 3 and np.linalg.norm(xyz[-1] - xyz[0]) <= 1.5 * np.nan_to_num(d1[k]) + 1e-9
        period[k] = int(g.station.max()) + 1

    def nearest(w: str, k: tuple) -> str | None:
        g = by_line.get(k)
        if g is None:
            return None
        xy = g[["x_m", "y_m"]].to_numpy()
        return g.waypoint_id.to_numpy()[np.argmin(np.hypot(*(xy - wxyz[w][:2]).T))]

    wline = dict(zip(wps.waypoint_id, zip(wps.surface_id, wps.line)))
    wsta = dict(zip(wps.waypoint_id, wps.station))
    up = {w: nearest(w, (s, ln + 1)) for w, (s, ln) in wline.items()}
    dn = {w: nearest(w, (s, ln - 1)) for w, (s, ln) in wline.items()}
    centre_t = {w: np.array(v) for w, v in zip(st.waypoint_id[st.shot == "center"],
                                               st[st.shot == "center"][["target_x_m", "target_y_m", "target_z_m"]].to_numpy())}
    aims = []
    for n in range(len(im)):
        if shot[n] not in ("up", "down"):
            aims.append(None)
            continue
        cands = [c for c in (up[wp[n]], dn[wp[n]]) if c is not None and c in centre_t]
        gaps = [np.linalg.norm(centre_t[c] - t[n]) for c in cands]
        own = np.linalg.norm(centre_t[wp[n]] - t[n]) if wp[n] in centre_t else np.inf
        aims.append(cands[int(np.argmin(gaps))] if gaps and min(gaps) <= 0.5 * own else None)

    def cyc(k: tuple, a: int, b: int) -> int:
        d = abs(a - b)
        return min(d, period[k] - d) if closed[k] else d

    off = f - q
    mad = (lambda v: 1.4826 * np.median(np.abs(v - np.median(v))))
    sd_h, sd_v = mad(off[:, :2].ravel()), mad(off[:, 2])
    fallback = float(np.nanmedian(list(d1.values())))
    ds = np.array([d1[k] if np.isfinite(d1[k]) else fallback for k in lkey])
    tol_h = np.maximum(p.sd_factor * math.sqrt(2) * sd_h, p.tolerance_fraction * ds)
    tol_v = np.maximum(p.sd_factor * math.sqrt(2) * sd_v, p.tolerance_fraction * ds)
    surf = info.surface_id.to_numpy(object)
    radius = {}
    for s in set(surf):
        lines = [k for k in by_line if k[0] == s]
        step = max(smax[k] for k in lines)
        vert = max([np.linalg.norm(wxyz[nb] - wxyz[w]) for w, k in wline.items() if k[0] == s
                    for nb in (up[w], dn[w]) if nb is not None] or [0.0])
        m = surf == s
        radius[s] = (max(p.lateral_steps * step, math.hypot(vert, p.convergent_steps * step))
                     + math.hypot(tol_h[m].max(), tol_v[m].max()) + 1e-9)
    rows = []
    i_all, j_all = np.triu_indices(len(im), 1)
    near = (surf[i_all] == surf[j_all]) & (np.linalg.norm(f[j_all] - f[i_all], axis=1)
                                            <= np.array([radius[s] for s in surf[i_all]]))
    for i, j in zip(i_all[near], j_all[near]):
        kinds, step = [], 0
        if wp[i] == wp[j]:
            kinds.append("station")
        if lkey[i] != lkey[j]:
            for a, b in ((i, j), (j, i)):
                if aims[a] is not None and shot[b] == "center" and wline[aims[a]] == lkey[b] \
                        and cyc(lkey[b], wsta[wp[b]], wsta[aims[a]]) <= p.convergent_steps:
                    kinds.append("convergent")
                    break
        elif wp[i] != wp[j]:
            k = cyc(lkey[i], wsta[wp[i]], wsta[wp[j]])
            if 1 <= k <= p.lateral_steps:
                kinds.append("lateral")
                step = k
        if lkey[i] != lkey[j] and (wp[j] in (up[wp[i]], dn[wp[i]]) or wp[i] in (up[wp[j]], dn[wp[j]])):
            kinds.append("vertical")
        if kinds:
            rows.append((i, j, [k for k in ("station", "convergent", "lateral", "vertical") if k in kinds], step))
    i = np.array([r[0] for r in rows])
    j = np.array([r[1] for r in rows])
    df, dq = f[j] - f[i], q[j] - q[i]
    geo = ((np.abs(np.hypot(df[:, 0], df[:, 1]) - np.hypot(dq[:, 0], dq[:, 1])) <= np.maximum(tol_h[i], tol_h[j]))
           & (np.abs(df[:, 2] - dq[:, 2]) <= np.maximum(tol_v[i], tol_v[j])))
    # footprint overlap: aim-point offset in each image's axes over the mean footprint
    fp = CAM.footprint_m(1.0)
    dist = np.linalg.norm(t - q, axis=1)
    view = (t - q) / dist[:, None]
    right = np.c_[view[:, 1], -view[:, 0], np.zeros(len(view))]
    rn = np.hypot(right[:, 0], right[:, 1])
    steep = ~(rn > 0.17)
    right = np.where(steep[:, None], [1.0, 0.0, 0.0], right / np.where(rn > 0, rn, 1.0)[:, None])
    upv = np.cross(right, view)
    aim = f + (t - q)
    w, h = dist * fp.width_m, dist * fp.height_m
    delta = aim[j] - aim[i]
    wbar, hbar = 0.5 * (w[i] + w[j]), 0.5 * (h[i] + h[j])
    score = np.ones(len(i))
    for k in (i, j):
        u = np.abs(delta[:, 0] * right[k, 0] + delta[:, 1] * right[k, 1] + delta[:, 2] * right[k, 2])
        v = np.abs(delta[:, 0] * upv[k, 0] + delta[:, 1] * upv[k, 1] + delta[:, 2] * upv[k, 2])
        fu = np.clip(1.0 - u / wbar, 0.0, 1.0)
        fv = np.clip(1.0 - v / np.where(steep[k], wbar, hbar), 0.0, 1.0)
        score = np.minimum(score, fu * fv)
    good = geo & (score >= p.min_overlap)
    names = im.image_name.to_numpy(object)
    sel = np.flatnonzero(good)
    return pd.DataFrame({
        "image_a": pd.Series(names[i[sel]], dtype="str"), "image_b": pd.Series(names[j[sel]], dtype="str"),
        "kind": pd.Series([rows[n][2][0] for n in sel], dtype="str"),
        "kinds": pd.Series([",".join(rows[n][2]) for n in sel], dtype="str"),
        "step": np.array([rows[n][3] for n in sel], np.int64),
        "distance_m": np.linalg.norm(df[sel], axis=1), "score": score[sel],
    })


@pytest.mark.parametrize("gnss, seed, k", [("rtk", 21, 2), ("gnss", 22, 2), ("gnss", 23, 3)])
def test_fast_path_gives_exactly_the_plain_computation(plan, gnss, seed, k):
    """Same rows, same kinds, bit-identical distances and scores as the plain O(n²) computation."""
    imgs = flown(plan, gnss=gnss, seed=seed).sample(frac=1.0, random_state=seed).reset_index(drop=True)
    p = PairParams(cross=False, lateral_steps=k)
    fast = pairs_from_plan(imgs, plan, params=p)
    ref = _reference_plan_links(imgs, plan, p)
    assert len(ref) > 10_000
    pd.testing.assert_frame_equal(fast, ref, check_exact=True, check_dtype=False)


def test_result_does_not_depend_on_chunks_or_threads(plan, monkeypatch):
    """Chunk boundaries (spatial, sequential and cross rows merged in across them) and the
    thread count change nothing."""
    import heritage_survey.flown.pairs as mod

    imgs = flown(plan, gnss="gnss", seed=24)
    imgs.loc[[3, 77, 400, 401, 1100], "match_status"] = "unmatched"
    imgs.loc[[12, 13, 900], "x_m"] = np.nan
    base = pairs_from_plan(imgs, plan)
    assert {"spatial", "sequential", "cross"} <= set(base.kind)
    for chunk, workers in ((97, 1), (1000, 3), (1 << 20, 1)):
        monkeypatch.setattr(mod, "_CHUNK", chunk)
        monkeypatch.setattr(mod, "_WORKERS", workers)
        pd.testing.assert_frame_equal(pairs_from_plan(imgs, plan), base, check_exact=True)
    assert base.attrs["unpaired"] == {}


@settings(deadline=None, max_examples=60)
@given(hst.integers(0, 2**32 - 1), hst.floats(1e-3, 1e4))
def test_within_and_norm3_are_the_plain_formulas(seed, scale):
    """The shortcuts of the hot loop: the same booleans as hypot, the same bits as numpy's norm."""
    from heritage_survey.flown._pairs_base import _norm3
    from heritage_survey.flown.pairs import _within

    rng = np.random.default_rng(seed)
    v = rng.normal(0, scale, (2000, 4))
    v[:5] = [[3.0, 4.0, 0.0, 4.0], [1.0, 0.0, 1.0, 0.0], [np.nan, 1.0, 1.0, 1.0], [np.inf, 0.0, 1.0, 1.0], [0, 0, 0, 0]]
    exact = np.abs(np.hypot(v[:, 0], v[:, 1]) - np.hypot(v[:, 2], v[:, 3]))
    tol = np.where(rng.random(2000) < 0.5, exact, rng.uniform(0, 2 * scale, 2000))  # many right at the limit
    tol = np.nan_to_num(tol, nan=1.0, posinf=1.0)
    np.testing.assert_array_equal(_within(v[:, 0], v[:, 1], v[:, 2], v[:, 3], tol), exact <= tol)
    w = rng.normal(0, scale, (500, 2, 3))
    np.testing.assert_array_equal(_norm3(w), np.linalg.norm(w, axis=-1))
