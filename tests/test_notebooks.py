"""The notebooks run from top to bottom with the installed package, match their source, and
show what they promise (plan_the_tower.ipynb: its tables, read back from the executed cells)."""

import io
import re
from pathlib import Path

import nbformat
import numpy as np
import pandas as pd
import pytest
from nbclient import NotebookClient

NB_DIR = Path(__file__).resolve().parents[1] / "notebooks"
TOWER_NB = NB_DIR / "plan_the_tower.ipynb"

# each notebook is executed once a process, for all the tests below (and with --dist
# loadgroup once in all, where pytest-xdist can group: not 3.8 under pytest 9.2)
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("notebooks")]

_EXECUTED: dict = {}


def _execute(path: Path, tmp_path_factory) -> nbformat.NotebookNode:
    if path not in _EXECUTED:
        nb = nbformat.read(path, as_version=4)
        tmp = tmp_path_factory.mktemp("nb")
        NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp)}}).execute()
        _EXECUTED[path] = nb
    return _EXECUTED[path]


@pytest.mark.parametrize("path", sorted(NB_DIR.glob("*.ipynb")), ids=lambda p: p.name)
def test_notebook_executes(path, tmp_path_factory):
    nb = _execute(path, tmp_path_factory)
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors
    # every code cell ran (an execution count each)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(c.execution_count for c in code)


@pytest.fixture(scope="module")
def tower(tmp_path_factory) -> nbformat.NotebookNode:
    return _execute(TOWER_NB, tmp_path_factory)


def _result(nb: nbformat.NotebookNode, marker: str) -> dict:
    """The displayed value (execute_result data) of the one code cell whose source holds marker."""
    cells = [c for c in nb.cells if c.cell_type == "code" and marker in c.source]
    assert len(cells) == 1, f"{marker!r} is in {len(cells)} code cells"
    results = [o for o in cells[0].outputs if o.output_type == "execute_result"]
    assert len(results) == 1, f"the cell with {marker!r} displays {len(results)} values"
    return results[0]["data"]


def _table(nb: nbformat.NotebookNode, marker: str) -> pd.DataFrame:
    """The DataFrame a cell displays, read back from its HTML (its index as the index)."""
    data = _result(nb, marker)
    assert "text/html" in data, f"the cell with {marker!r} does not display a table"
    (t,) = pd.read_html(io.StringIO(data["text/html"]), index_col=0)
    return t


def test_tower_cloud_and_facts(tower):
    from heritage_survey.synthetic import yellow_crane_tower

    text = _result(tower, "twin.sample_cloud(")["text/plain"]
    # 80 000 points in CGCS2000 / 3-degree Gauss-Kruger CM 114E, as the markdown says
    assert "PointCloud(80000 points, EPSG:4547)" in text
    facts = yellow_crane_tower().facts
    shown = {}
    for line in text.splitlines():
        m = re.match(r"\s*\d+\s+(\w+)\s+([-\d.]+)\s+([-\d.]+)\)?\s*$", line)
        if m:
            shown[m.group(1)] = (float(m.group(2)), float(m.group(3)))
    assert list(shown) == facts["fact"].tolist()
    for _, f in facts.iterrows():
        assert shown[f["fact"]] == (pytest.approx(f["published"]), pytest.approx(f["model"])), f["fact"]


def test_tower_parts(tower):
    parts = _table(tower, "survey.parts[")
    assert parts.columns.tolist() == ["name", "n_points", "z_min_m", "z_max_m"]
    assert parts["name"].tolist() == ["A", "B"]
    a, b = parts.iloc[0], parts.iloc[1]
    # body from the foot to the roof base (the twin's 46 m), roof from there to the top (51.4 m)
    assert a["z_min_m"] < 2.0 and a["z_max_m"] == pytest.approx(46.0, abs=1.0)
    assert b["z_min_m"] == pytest.approx(a["z_max_m"], abs=0.2) and b["z_max_m"] == pytest.approx(51.4, abs=1.0)
    assert (parts["n_points"] > 1000).all() and parts["n_points"].sum() < 80_000  # ground and outliers gone
    assert a["n_points"] > b["n_points"]


def test_tower_fits(tower):
    fits = _table(tower, "survey.fits[")
    assert fits.columns.tolist() == ["part", "kind", "rms_m", "envelope_m", "chosen"]
    assert fits["part"].tolist() == ["A"] * 3 + ["B"] * 3
    for part, rows in fits.groupby("part"):
        assert rows["kind"].tolist() == ["plane", "cylinder", "cone"]
        assert rows["chosen"].sum() == 1
        chosen = rows[rows["chosen"]].iloc[0]
        # the tapering body (a frustum) and the roof are both cones, each the best fit of its part
        assert chosen["kind"] == "cone" and chosen["rms_m"] == rows["rms_m"].min(), part
        assert (rows["rms_m"] > 0).all() and (rows["envelope_m"] >= 0).all()


def _stations_table(tower) -> pd.DataFrame:
    t = _table(tower, "survey.stations.groupby(")
    t.columns = [c[0] if isinstance(c, tuple) else c for c in t.columns]  # the "shot" header level
    return t


def test_tower_stations_sorties_and_safety(tower):
    from heritage_survey.plan.route import RouteParams

    shots = _stations_table(tower)
    assert sorted(shots.columns) == ["center", "down", "transit", "up"]
    photo = shots.loc[["A", "B"]]
    # every photo station has its three convergent shots, and no transit
    assert (photo["center"] > 0).all() and (photo["center"] == photo["up"]).all()
    assert (photo["center"] == photo["down"]).all() and (photo["transit"] == 0).all()
    legs = shots.drop(index=["A", "B"])
    assert len(legs) > 0 and all(">" in name for name in legs.index)  # transit legs, e.g. takeoff>A
    assert (legs[["center", "down", "up"]] == 0).all(axis=None) and (legs["transit"] > 0).all()

    sorties = _table(tower, "survey.sorties")
    assert sorties["sortie"].tolist() == list(range(len(sorties)))
    assert sorties["shots"].sum() == photo[["center", "down", "up"]].sum(axis=None)
    assert (sorties["time_s"] <= RouteParams(takeoff_xyz_m=(0.0, 0.0, 0.0)).budget_s + 1e-6).all()
    assert (sorties["path_m"] > 0).all()

    violations = _table(tower, "survey.violations")
    assert len(violations) == 0
    assert violations.columns.tolist() == ["item", "rule", "value", "limit", "x_m", "y_m", "z_m"]


def test_tower_case_study_is_the_computed_one(tower):
    from heritage_survey.study import reproduce_case_study

    shown = _table(tower, "reproduce_case_study()")
    cols = ["surface", "figure", "published", "computed", "matches"]
    assert shown.columns.tolist() == cols
    expected = reproduce_case_study()[cols]
    assert shown["surface"].tolist() == expected["surface"].tolist()
    for got, want in zip(shown["figure"], expected["figure"], strict=True):  # long names are shown cut, with "..."
        assert got == want or (got.endswith("...") and len(got) > 40 and want.startswith(got[:-3])), (got, want)
    np.testing.assert_allclose(shown["published"], expected["published"], rtol=1e-9)
    np.testing.assert_allclose(shown["computed"], expected["computed"], atol=5e-7)  # shown to 6 decimals
    assert shown["matches"].tolist() == [True] * 13 + [False] * 2  # the paper's figures; Eq. 1 as printed


def test_tower_mission_and_flight(tower):
    wpml = _table(tower, "read_wpml(files[0])")
    assert len(wpml) == 5
    for c in ("shot_id", "waypoint_index", "lon", "lat", "h_ellps_m", "pitch_deg", "has_photo"):
        assert c in wpml.columns, c
    assert np.isfinite(wpml[["lon", "lat", "h_ellps_m"]].to_numpy()).all()
    # within ~100 m of the tower (114.3024 E, 30.5446 N), flown from its take-off waypoint on
    assert (np.abs(wpml["lon"] - 114.3024) < 0.001).all() and (np.abs(wpml["lat"] - 30.5446) < 0.001).all()
    assert not wpml["has_photo"].iloc[0] and wpml["has_photo"].iloc[1:].all()
    assert wpml["waypoint_index"].is_monotonic_increasing and wpml["waypoint_index"].iloc[0] == 0

    photo = _stations_table(tower).loc[["A", "B"], ["center", "down", "up"]].sum(axis=1)
    joined = _table(tower, "joined.summary[")
    assert joined.columns.tolist() == ["surface_id", "planned", "flown", "matched", "missing"]
    j = joined.set_index("surface_id")
    assert j.index.tolist() == ["A", "B", "(none)", "all"]
    assert j.loc["A", "planned"] == photo["A"] and j.loc["B", "planned"] == photo["B"]
    assert j.loc["all", "planned"] == photo.sum() and j.loc["(none)", "planned"] == 0
    assert ((j["matched"] + j["missing"]) == j["planned"]).all() and (j["flown"] >= j["matched"]).all()
    assert j.loc["all", "matched"] >= 0.98 * j.loc["all", "planned"]  # an RTK flight joins by position

    pairs = _table(tower, "pairs_summary(")
    assert pairs.columns.tolist() == ["kind", "pairs", "per_image_mean", "ratio_to_exhaustive"]
    assert pairs["kind"].iloc[-1] == "all" and {"station", "convergent", "lateral"} <= set(pairs["kind"])
    kinds, total = pairs.iloc[:-1], pairs.iloc[-1]
    assert kinds["pairs"].sum() == total["pairs"] and (kinds["pairs"] > 0).all()
    # per image 2 x pairs / n and of n (n - 1) / 2 exhaustive pairs, one n for every row
    n = 2 * total["pairs"] / total["per_image_mean"]
    assert n == pytest.approx(round(n), abs=1e-3) and round(n) >= j.loc["all", "flown"]
    np.testing.assert_allclose(pairs["per_image_mean"], 2 * pairs["pairs"] / round(n), atol=5e-7)
    np.testing.assert_allclose(pairs["ratio_to_exhaustive"], pairs["pairs"] / (round(n) * (round(n) - 1) / 2),
                               atol=5e-7)
    assert total["ratio_to_exhaustive"] < 0.05  # far fewer pairs than exhaustive matching


def test_notebook_is_built_from_its_source():
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_notebooks", NB_DIR / "make_notebooks.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    on_disk = nbformat.read(NB_DIR / "plan_the_tower.ipynb", as_version=4)
    assert [c.source for c in on_disk.cells] == [c.source for c in mod.build().cells]
