"""Benchmark: join 100,000 simulated images to their planned shots.

A cylinder plan large enough for ~100,000 photos (r = 160 m, d = 11 m, chord 2 m, study
camera and overlap: 62 rings of 537 stations, three shots each) is flown in simulation
with RTK errors (joined by position) and with plain GNSS errors (joined by the sequence
alignment, timed without tracemalloc; once more without its time term). Writes
``benchmarks/results/join.json``: seconds, the RTK join's tracemalloc peak (a second,
traced run), the share of images joined to their true shot and the wrong joins.

Run: ``.venv/bin/python benchmarks/bench_join.py``
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))


from _harness import measure, write_result  # noqa: E402
from heritage_survey.camera import CAMERAS  # noqa: E402
from heritage_survey.frame import LocalFrame  # noqa: E402
from heritage_survey.flown.join import JoinParams, join_flown  # noqa: E402
from heritage_survey.plan import plan_cylinder  # noqa: E402
from heritage_survey.synthetic.simulate import simulate_flight  # noqa: E402
from heritage_survey.surfaces import Cylinder  # noqa: E402


def _accuracy(images, res) -> float:
    real = (images["true_shot_id"] != "").to_numpy()
    return float(((res.images["shot_id"] == images["true_shot_id"]).to_numpy() & real).sum() / real.sum())


def _wrong(images, res) -> int:
    """Images of a planned shot joined to another shot (silent wrong matches)."""
    real = (images["true_shot_id"] != "").to_numpy()
    got = res.images["shot_id"]
    return int((((got != images["true_shot_id"]) & (got != "")).to_numpy() & real).sum())


def main() -> None:
    cyl = Cylinder([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 160.0, 300.0)
    with measure(trace_memory=False) as plan_t:
        plan = plan_cylinder(cyl, CAMERAS["p4rtk"], distance_m=11.0, baseline_m=2.0, side_overlap=0.64,
                             z_min_m=30.0, z_max_m=276.0)
    frame = LocalFrame.from_enu(114.3024, 30.5446, 20.0)
    out: dict = {"planned_shots": len(plan), "rings": int(plan["line"].nunique()), "plan_seconds": plan_t.seconds}
    for gnss in ("rtk", "gnss"):
        with measure(trace_memory=False) as sim_t:
            images = simulate_flight(plan, frame, gnss=gnss, seed=0)
        with measure(trace_memory=False) as join_t:  # timed without tracemalloc (it slows numpy loops)
            res = join_flown(plan, images, frame)
        peak = None
        if gnss == "rtk":  # memory in a second, traced run
            with measure() as mem_t:
                join_flown(plan, images, frame)
            peak = mem_t.tracemalloc_peak_bytes
        out.update({
            f"{gnss}_images": len(images),
            f"{gnss}_simulate_seconds": sim_t.seconds,
            f"{gnss}_join_seconds": join_t.seconds,
            f"{gnss}_join_tracemalloc_peak_bytes": peak,
            f"{gnss}_method": res.method,
            f"{gnss}_joined_to_true_shot": _accuracy(images, res),
            f"{gnss}_wrong_joins": _wrong(images, res),
            f"{gnss}_statuses": {k: int(v) for k, v in res.images["match_status"].value_counts().items()},
            f"{gnss}_images_per_second": len(images) / join_t.seconds,
        })
        if gnss == "gnss":  # the same without the time term (drift model alone)
            with measure(trace_memory=False) as nt_t:
                nt = join_flown(plan, images, frame, params=JoinParams(use_times=False))
            out.update({"gnss_no_time_term_join_seconds": nt_t.seconds,
                        "gnss_no_time_term_joined_to_true_shot": _accuracy(images, nt),
                        "gnss_no_time_term_wrong_joins": _wrong(images, nt)})
    write_result("join", out)


if __name__ == "__main__":
    main()
