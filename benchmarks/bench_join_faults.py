"""Benchmark: the join on flights it did not model, fault by fault.

The twin's default plan (``plan_survey`` of a 200,000-point cloud of the built-in twin
with the default ``SurveyParams``: 3 mm GSD) is flown by ``tests/independent_flights.py``
(its own timing and a stepping random-walk receiver error, reset at each battery change;
shares nothing with ``heritage_survey.synthetic.simulate`` or the flight clock) with each
fault alone and all together, on several seeds. For each: the share of planned-shot images
joined to their true shot, the wrong joins (must be 0) and the images flagged ambiguous.
Then the time of one join at the twin's size and at ~100,000 images (a cylinder plan of 62
rings of 537 stations, routed into sorties).

Writes ``benchmarks/results/join_faults.json`` and ``join_faults.md`` (the table).
Run: ``.venv/bin/python benchmarks/bench_join_faults.py [SEEDS]`` (default 3 seeds).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))

import pandas as pd  # noqa: E402
from _harness import write_result  # noqa: E402
from independent_flights import Faults, fly  # noqa: E402
from test_join_faults import CASES, score, set_plan  # noqa: E402

from heritage_survey.camera import CAMERAS  # noqa: E402
from heritage_survey.flown.join import JoinParams, join_flown  # noqa: E402
from heritage_survey.frame import LocalFrame  # noqa: E402
from heritage_survey.plan import plan_cylinder  # noqa: E402
from heritage_survey.plan.route import RouteParams, route_plan  # noqa: E402
from heritage_survey.surfaces import Cylinder  # noqa: E402
from heritage_survey.survey import plan_survey  # noqa: E402
from heritage_survey.synthetic import yellow_crane_tower  # noqa: E402


def _join(plan: pd.DataFrame, frame: LocalFrame, faults: Faults, seed: int):
    flight = fly(plan, frame, faults, seed=seed)
    images = flight.images
    t0 = time.perf_counter()
    res = join_flown(plan, images.drop(columns=[c for c in images.columns if c.startswith("true_")]), frame,
                     params=JoinParams(takeoff_h_ellps_m=flight.takeoff_h_ellps_m))
    return images, res, time.perf_counter() - t0


def main() -> None:
    seeds = list(range(int(sys.argv[1]) if len(sys.argv) > 1 else 3))
    twin = yellow_crane_tower()
    sp = plan_survey(twin.sample_cloud(200_000, seed=0))
    plan, frame = sp.stations, sp.frame
    set_plan(plan)
    photos = int((plan["shot"] != "transit").sum())
    out: dict = {"plan": {"shots": photos, "sorties": int(plan["sortie"].nunique())}, "seeds": seeds, "faults": {}}
    rows = []
    for name, (faults, _) in CASES.items():
        per = []
        for seed in seeds:
            images, res, secs = _join(plan, frame, faults, seed)
            right, wrong, flagged = score(images, res)
            per.append({"seed": seed, "images": len(images), "right": round(float(right), 4), "wrong": wrong,
                        "flagged": flagged, "method": res.method, "seconds": round(secs, 2)})
        out["faults"][name] = per
        rows.append({"fault": name,
                     "right (per seed)": " / ".join(f"{p['right'] * 100:.1f} %" for p in per),
                     "wrong": " / ".join(str(p["wrong"]) for p in per),
                     "flagged": " / ".join(str(p["flagged"]) for p in per),
                     "method": per[0]["method"]})
        print(rows[-1], flush=True)
    # time per join: the twin, and ~100,000 images
    cyl = Cylinder([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 160.0, 300.0)
    big = plan_cylinder(cyl, CAMERAS["p4rtk"], distance_m=11.0, baseline_m=2.0, side_overlap=0.64,
                        z_min_m=30.0, z_max_m=276.0)
    t0 = time.perf_counter()
    big = route_plan(big, RouteParams(takeoff_xyz_m=(200.0, 0.0, 0.0))).stations
    out["big_plan"] = {"shots": int((big["shot"] != "transit").sum()), "sorties": int(big["sortie"].nunique()),
                       "route_seconds": round(time.perf_counter() - t0, 2)}
    big_frame = LocalFrame.from_enu(114.3024, 30.5446, 20.0)
    t0 = time.perf_counter()
    fly(big, big_frame, Faults(miss_fraction=0.01, extra_fraction=0.01, swap_first_waypoints=3,
                               last_waypoint_after_swap=3, sorties_out_of_order=True, reflown_rings=2), seed=0)
    out["generator_100k_all_faults_seconds"] = round(time.perf_counter() - t0, 2)
    timing = {}
    for label, pl, fr in (("twin", plan, frame), ("100k", big, big_frame)):
        set_plan(pl)
        for gnss in ("gnss", "rtk"):
            images, res, secs = _join(pl, fr, Faults(gnss=gnss), 0)
            right, wrong, flagged = score(images, res)
            timing[f"{label}_{gnss}"] = {"images": len(images), "seconds": round(secs, 2), "method": res.method,
                                         "right": round(float(right), 4), "wrong": wrong, "flagged": flagged}
            print(label, gnss, timing[f"{label}_{gnss}"], flush=True)
    out["timing"] = timing
    write_result("join_faults", out)
    table = pd.DataFrame(rows)
    md = ["# The join on independently simulated flights", "",
          f"Twin's default plan: {photos} shots, {out['plan']['sorties']} sorties; seeds {seeds}.", "",
          "| " + " | ".join(table.columns) + " |", "|" + "---|" * len(table.columns)]
    md += ["| " + " | ".join(str(v) for v in r) + " |" for r in table.itertuples(index=False)]
    md += ["", "| join | images | seconds | method | right | wrong | flagged |", "|---|---|---|---|---|---|---|"]
    md += [f"| {k} | {v['images']} | {v['seconds']} | {v['method']} | {v['right'] * 100:.1f} % | {v['wrong']} | "
           f"{v['flagged']} |" for k, v in timing.items()]
    (HERE / "results" / "join_faults.md").write_text("\n".join(md) + "\n")


if __name__ == "__main__":
    main()
