"""The command line, invoked as a user would (through main(), and once as a process)."""

import json
import subprocess
import sys
import zipfile

import numpy as np
import pandas as pd
import pytest

from heritage_survey.cli import main, parse_length_m, parse_takeoff
from heritage_survey.errors import ParameterError
from heritage_survey.io.clouds import write_point_cloud
from heritage_survey.cloud import PointCloud
from heritage_survey.synthetic import yellow_crane_tower

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def cloud_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("clouds")
    cloud = yellow_crane_tower().sample_cloud(80_000, seed=5)
    with_crs = write_point_cloud(d / "twin.las", cloud)
    xyz = d / "twin.xyz"
    np.savetxt(xyz, cloud.xyz, fmt="%.3f")
    return with_crs, xyz


@pytest.fixture(scope="module")
def plan_dir(cloud_files, tmp_path_factory):
    out = tmp_path_factory.mktemp("plan") / "twin_plan"
    rc = main(["plan", str(cloud_files[0]), "--camera", "p4rtk", "--gsd", "3.2mm", "--min-height", "30",
               "-o", str(out)])
    assert rc == 0
    return out


def test_plan_writes_a_plan_folder(plan_dir):
    for f in ("stations.parquet", "stations.csv", "frame.json", "obstacles.npy", "plan.json", "sorties.csv",
              "violations.csv", "parts.csv", "fits.csv"):
        assert (plan_dir / f).is_file(), f
    st = pd.read_parquet(plan_dir / "stations.parquet")
    photo = st[st.shot != "transit"]
    assert photo["z_m"].min() >= 30.0 - 1e-9
    # straight shots at the asked GSD on the envelope (tilted shots look farther)
    centre = photo[photo.shot == "center"]
    np.testing.assert_allclose(centre["gsd_m"], 0.0032, rtol=0.01)
    assert json.loads((plan_dir / "plan.json").read_text())["camera"].startswith("DJI Phantom 4 RTK")


def test_plan_without_crs_is_a_clear_error(cloud_files, tmp_path, capsys):
    rc = main(["plan", str(cloud_files[1]), "-o", str(tmp_path / "p")])
    err = capsys.readouterr().err
    assert rc == 2 and "crs" in err.lower() and "twin.xyz" in err
    assert not (tmp_path / "p").exists()


@pytest.mark.parametrize("fmt,suffix,extra", [
    ("wpml", ".kmz", ["--aircraft", "m3e"]),
    ("kml", ".kml", []),
    ("litchi", ".csv", []),
    ("geojson", ".geojson", []),
])
def test_export_every_format(plan_dir, tmp_path, fmt, suffix, extra, capsys):
    out = tmp_path / fmt
    rc = main(["export", str(plan_dir), "--format", fmt, "--takeoff", "114.3030,30.5446,60.0", *extra, "-o", str(out)])
    assert rc == 0, capsys.readouterr().err
    files = sorted(out.rglob(f"*{suffix}"))
    assert files
    if fmt == "wpml":
        with zipfile.ZipFile(files[0]) as z:
            assert sorted(z.namelist()) == ["wpmz/template.kml", "wpmz/waylines.wpml"]
    if fmt == "litchi":
        assert pd.read_csv(files[0]).columns[0] == "latitude"


def test_export_errors(plan_dir, tmp_path, capsys):
    assert main(["export", str(plan_dir), "--format", "shapefile", "-o", str(tmp_path / "a")]) == 2
    assert "shapefile" in capsys.readouterr().err
    assert main(["export", str(plan_dir), "--format", "wpml", "--aircraft", "concorde", "-o", str(tmp_path / "b")]) == 2
    assert "concorde" in capsys.readouterr().err
    assert main(["export", str(plan_dir), "--format", "litchi", "-o", str(tmp_path / "c")]) == 2
    assert "--takeoff" in capsys.readouterr().err


def test_export_refuses_an_unsafe_plan(plan_dir, tmp_path, capsys):
    import shutil

    bad = tmp_path / "unsafe"
    shutil.copytree(plan_dir, bad)
    st = pd.read_parquet(bad / "stations.parquet")
    body = st["surface_id"] == "A"
    st.loc[body, ["x_m", "y_m"]] *= 0.6  # into the tower
    st.to_parquet(bad / "stations.parquet", index=False)
    rc = main(["export", str(bad), "--format", "wpml", "--takeoff", "114.3030,30.5446,60.0", "-o", str(tmp_path / "w")])
    err = capsys.readouterr().err
    assert rc == 2 and "safety violations" in err and "clearance" in err and "--accept-violations" in err
    assert not list((tmp_path / "w").glob("*.kmz")) if (tmp_path / "w").exists() else True
    rc = main(["export", str(bad), "--format", "wpml", "--takeoff", "114.3030,30.5446,60.0", "--accept-violations",
               "-o", str(tmp_path / "w")])
    assert rc == 0


def test_ingest_real_images(shared_data, tmp_path):
    out = tmp_path / "images.csv"
    assert main(["ingest", str(shared_data / "images" / "dji_brighton_beach"), "-o", str(out), "-q"]) == 0
    t = pd.read_csv(out)
    assert len(t) == 12 and t["lon"].between(-92.1, -91.9).all() and t["error"].isna().all()


def test_console_script_runs_as_a_process(tmp_path):
    r = subprocess.run([sys.executable, "-m", "heritage_survey.cli", "export", str(tmp_path / "none"),
                        "--format", "kml", "-o", str(tmp_path / "x")], capture_output=True, text=True)
    assert r.returncode == 2 and "error:" in r.stderr and "stations.parquet" in r.stderr


def test_parsers():
    assert parse_length_m("3.2mm") == 0.0032 and parse_length_m("11m") == 11.0 and parse_length_m("2") == 2.0
    with pytest.raises(ParameterError, match="--gsd"):
        parse_length_m("fine", name="--gsd")
    t = parse_takeoff("114.3,30.5,60")
    assert (t.lon, t.lat, t.h_ellps_m) == (114.3, 30.5, 60.0)
    with pytest.raises(ParameterError, match="longitude"):
        parse_takeoff("30.5,114.3,60")


def test_pairs_from_a_flown_images_table(plan_dir, tmp_path, capsys):
    from heritage_survey.synthetic.simulate import simulate_flight
    from heritage_survey.survey import Survey

    s = Survey.load(plan_dir)
    images = simulate_flight(s.stations, s.frame, gnss="rtk", seed=2)
    images.drop(columns=[c for c in images.columns if c.startswith("true_")]).to_csv(tmp_path / "images.csv",
                                                                                     index=False)
    out = tmp_path / "pairs.txt"
    assert main(["pairs", str(plan_dir), str(tmp_path / "images.csv"), "-o", str(out)]) == 0
    lines = out.read_text().splitlines()
    assert lines and all(len(line.split(" ")) == 2 for line in lines)
    a, b = zip(*(line.split(" ") for line in lines))
    assert all(x < y for x, y in zip(a, b)) and len(set(lines)) == len(lines)
    names = set(images["image_name"])
    assert set(a) | set(b) <= names
    printed = capsys.readouterr().out
    assert "lateral" in printed and "matched" in printed
