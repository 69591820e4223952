"""Issue 3's target: planning plus safety checks on a 2-million-point cloud within 5 s on
2 cores, for the twin and for a building 5x larger (every length x sqrt(5), so about 5x
the surface and the stations).

Timed: building the obstacle model (KD-tree over the 2M points), planning every part from
its fitted surface, routing (transit legs checked against the cloud) and the full safety
check of the routed plan. The cloud's cleaning, frame, segmentation and fitting are
measured too, separately, as the full ``plan_survey``. Writes results/plan.json.
"""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _harness import measure, write_result  # noqa: E402

from heritage_survey.demo import study_survey_params  # noqa: E402
from heritage_survey.plan.route import route_plan  # noqa: E402
from heritage_survey.safety import Obstacles, check_plan  # noqa: E402
from heritage_survey.segment import SegmentParams  # noqa: E402
from heritage_survey.plan.parts import plan_part  # noqa: E402
from heritage_survey.cloud import GroundParams  # noqa: E402
from heritage_survey.survey import CleanParams, default_route, plan_survey  # noqa: E402
from heritage_survey.synthetic import TowerParams, yellow_crane_tower  # noqa: E402

N = 2_000_000


def scaled(p: TowerParams, k: float) -> TowerParams:
    return replace(
        p, ground_width_m=p.ground_width_m * k, top_width_m=p.top_width_m * k,
        storey_heights_m=tuple(h * k for h in p.storey_heights_m),
        eave_projection_m=tuple(e * k for e in p.eave_projection_m),
        eave_thickness_m=p.eave_thickness_m * k, eave_upturn_m=p.eave_upturn_m * k,
        eave_upturn_length_m=p.eave_upturn_length_m * k, roof_rise_m=p.roof_rise_m * k,
        finial_height_m=p.finial_height_m * k, finial_radius_m=p.finial_radius_m * k,
        column_width_m=p.column_width_m * k, gallery_depth_m=p.gallery_depth_m * k,
        terrain=replace(p.terrain, flat_radius_m=p.terrain.flat_radius_m * k),
    )


def run(name: str, params: TowerParams, k: float) -> dict:
    """Plan a tower ``k`` times the twin's size; lengths of the method scale with it (the
    segmentation's filter, envelope and minimum part, and the minimum safe height)."""
    twin = yellow_crane_tower(params)
    cloud = twin.sample_cloud(N, seed=0)
    base = study_survey_params()
    sp = study_survey_params(safety=replace(base.safety, min_height_m=base.safety.min_height_m * k),
                             segment=SegmentParams(filter_m=1.0 * k, envelope_m=12.0 * k, min_part_m=3.0 * k),
                             clean=CleanParams(ground=GroundParams(cell_m=1.0 * k)))
    with measure(trace_memory=False) as full:
        plan = plan_survey(cloud, sp)
    pts = plan.obstacle_points
    with measure(trace_memory=False) as m:
        obstacles = Obstacles.from_points(pts)
        with measure(trace_memory=False) as mp:
            tables = [plan_part(str(r["name"]), plan.fits[str(r["name"])].best, r, sp, obstacles)
                      for _, r in plan.parts.iterrows()]
            stations = pd.concat(tables, ignore_index=True)
        rp = default_route(plan.surfaces, sp)
        with measure(trace_memory=False) as mr:
            route = route_plan(stations, rp, obstacles=obstacles, clearance_m=sp.safety.clearance_m,
                               min_height_m=sp.safety.min_height_m)
        with measure(trace_memory=False) as mc:
            safety = replace(sp.safety, pitch_min_deg=sp.camera.pitch_min_deg, pitch_max_deg=sp.camera.pitch_max_deg)
            violations = check_plan(route.stations, obstacles, safety, takeoff_xyz_m=rp.takeoff_xyz_m)
    photo = route.stations[route.stations["shot"] != "transit"]
    return {
        "building": name,
        "cloud_points": len(cloud),
        "obstacle_points": len(pts),
        "parts": plan.parts["name"].tolist(),
        "kinds": {k: f.kind for k, f in plan.fits.items()},
        "shots": int(len(photo)),
        "waypoints": int(route.stations["waypoint_id"].nunique()),
        "sorties": int(route.n_sorties),
        "violations": int(len(violations)),
        "planning_plus_safety_seconds": round(m.seconds, 3),
        "of_which": {
            "kdtree_build_s": round(m.seconds - mp.seconds - mr.seconds - mc.seconds, 3),
            "stations_s": round(mp.seconds, 3),
            "route_s": round(mr.seconds, 3),
            "safety_check_s": round(mc.seconds, 3),
        },
        "full_plan_survey_seconds": round(full.seconds, 3),
    }


def main() -> None:
    k = math.sqrt(5.0)
    rows = [run("twin", TowerParams(), 1.0), run("twin x sqrt(5) in every length", scaled(TowerParams(), k), k)]
    write_result("plan", {"target": {"planning_plus_safety_seconds": 5.0, "cloud_points": N}, "runs": rows})


if __name__ == "__main__":
    main()
