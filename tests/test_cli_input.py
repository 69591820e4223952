"""What the command line refuses before it plans, and the values it must take as given."""

from __future__ import annotations

import numpy as np
import pytest

from heritage_survey.cli import _join_negative_values, build_parser, main, parse_takeoff


@pytest.fixture()
def small_cloud(tmp_path):
    rng = np.random.default_rng(0)
    th, z = rng.uniform(0, 2 * np.pi, 400), rng.uniform(0, 20, 400)
    f = tmp_path / "c.xyz"
    np.savetxt(f, np.column_stack([8 * np.cos(th), 8 * np.sin(th), z]), fmt="%.3f")
    return f


def _run(capsys, argv):
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    return rc, err


def test_a_gsd_without_its_unit_is_refused(capsys, small_cloud, tmp_path):
    rc, err = _run(capsys, ["plan", str(small_cloud), "--anchor", "114.3,30.5,20", "--gsd", "3",
                            "-o", str(tmp_path / "p")])
    assert rc == 2 and err.count("\n") == 0
    assert "'--gsd' is '3'" in err and "with its unit" in err and "3mm" in err
    assert not (tmp_path / "p").exists()


@pytest.mark.parametrize("option, value, standoff", [("--gsd", "10cm", "364.8 m"), ("--distance", "1m", "1.0 m")])
def test_an_implausible_standoff_asks_for_confirmation(capsys, small_cloud, tmp_path, option, value, standoff):
    rc, err = _run(capsys, ["plan", str(small_cloud), "--anchor", "114.3,30.5,20", option, value,
                            "-o", str(tmp_path / "p")])
    assert rc == 2 and err.count("\n") == 0
    assert standoff in err and "--accept-unusual-standoff" in err
    assert not (tmp_path / "p").exists()


def test_western_and_southern_coordinates_need_no_equals_sign():
    argv = ["export", "PLAN", "--format", "litchi", "--takeoff", "-123.07,-44.05,120", "-o", "OUT"]
    a = build_parser().parse_args(_join_negative_values(argv))
    assert a.takeoff == "-123.07,-44.05,120" and a.output == "OUT"
    t = parse_takeoff(a.takeoff)
    assert (t.lon, t.lat, t.h_ellps_m) == (-123.07, -44.05, 120.0)
    # other values starting with '-' are left to argparse
    assert _join_negative_values(["-v", "plan", "x", "-o", "y"]) == ["-v", "plan", "x", "-o", "y"]
