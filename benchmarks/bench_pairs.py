"""Pairs from the plan for ~1 million simulated images; baselines for comparison.

A synthetic joined images table: several towers (cylinder body of many rings + cone roof,
from the planners), three shots a station, flown positions = planned + 2 cm noise.
Writes ``benchmarks/results/pairs.json``: wall and CPU seconds of :func:`pairs_from_plan`
on it, timed WITHOUT memory tracing (the first call in the process, then a repeat), the
tracemalloc peak measured in a separate, untimed pass, the process's peak RSS, the load
average around the timing (other jobs on the machine slow the wall time, not the CPU
time), pairs per kind and per image, and, on one tower, the pair counts and seconds of
the COLMAP-style baselines (spatial 50 / 100 m, sequential 10 quadratic, exhaustive count).

Usage: ``python benchmarks/bench_pairs.py [n_towers] [rings_per_tower]``.
"""

from __future__ import annotations

import os
import resource
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _harness import measure, write_result  # noqa: E402

from heritage_survey.camera import CAMERAS  # noqa: E402
from heritage_survey.flown.pairs import pairs_from_plan, pairs_sequential, pairs_spatial, pairs_summary  # noqa: E402
from heritage_survey.plan import plan_cone, plan_cylinder  # noqa: E402
from heritage_survey.surfaces import Cone, Cylinder  # noqa: E402


def tower(t: int, rings: int, spacing_m: float = 500.0) -> pd.DataFrame:
    """One tower: body r 60 m (d 11, Δs 2: 224 stations a ring), ``rings`` rings, cone roof."""
    cam = CAMERAS["p4rtk"]
    dh = 11.0 * (1 - 0.64)
    top = 30.0 + rings * dh
    body = plan_cylinder(Cylinder([0, 0, 0], [0, 0, 1], 60.0, top), cam, distance_m=11.0, baseline_m=2.0,
                         line_spacing_m=dh, z_min_m=30.0, z_max_m=top - 1e-6, surface_id=f"T{t}A")
    roof = plan_cone(Cone([0, 0, top], [0, 0, 1], 60.0, 20.0), cam, gsd_m=0.0032, baseline_m=1.5, tilt_shift_m=3.0,
                     surface_id=f"T{t}B")
    st = pd.concat([body, roof], ignore_index=True)
    off = np.array([(t % 4) * spacing_m, (t // 4) * spacing_m, 0.0])
    for c, k in (("x_m", 0), ("y_m", 1), ("target_x_m", 0), ("target_y_m", 1)):
        st[c] = st[c] + off[k]
    return st


def joined(stations: pd.DataFrame, seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    xyz = stations[["x_m", "y_m", "z_m"]].to_numpy() + rng.normal(0, 0.02, (len(stations), 3))
    return pd.DataFrame({"image_name": [f"{s[:s.index('-')]}/DJI_{i:07d}.JPG" for i, s in enumerate(stations.shot_id)],
                         "x_m": xyz[:, 0], "y_m": xyz[:, 1], "z_m": xyz[:, 2], "shot_id": stations.shot_id.to_numpy(),
                         "match_status": "matched"})


def _rss_mib(field: str) -> float:
    """VmRSS (now) or VmHWM (peak so far) of this process, MiB (Linux; NaN elsewhere)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return round(int(line.split()[1]) / 1024, 1)
    except OSError:
        pass
    return float("nan")


def timed(images: pd.DataFrame, stations: pd.DataFrame) -> tuple[pd.DataFrame, dict]:
    """One call of pairs_from_plan, no memory tracing: wall, CPU (user + sys) seconds, RSS."""
    r0, load0, rss0 = resource.getrusage(resource.RUSAGE_SELF), os.getloadavg()[0], _rss_mib("VmRSS")
    with measure(trace_memory=False) as m:
        pairs = pairs_from_plan(images, stations)
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    return pairs, {"wall_seconds": round(m.seconds, 3),
                   "cpu_user_seconds": round(r1.ru_utime - r0.ru_utime, 3),
                   "cpu_sys_seconds": round(r1.ru_stime - r0.ru_stime, 3),
                   "rss_mib_before": rss0, "rss_mib_after_with_result": _rss_mib("VmRSS"),
                   "peak_rss_mib_so_far": _rss_mib("VmHWM"),
                   "load_average_1min_before_after": [round(load0, 2), round(os.getloadavg()[0], 2)]}


def main() -> None:
    n_towers = int(sys.argv[1]) if len(sys.argv) > 1 else 8
    rings = int(sys.argv[2]) if len(sys.argv) > 2 else 186
    stations = pd.concat([tower(t, rings) for t in range(n_towers)], ignore_index=True)
    images = joined(stations)
    n = len(images)
    pairs, first = timed(images, stations)  # the first call in this process
    del pairs
    pairs, repeat = timed(images, stations)
    summary = pairs_summary(pairs, images)
    n_pairs = len(pairs)
    del pairs
    with measure() as mm:  # memory: a separate pass, not timed
        pairs_from_plan(images, stations)
    one = images[images.image_name.str.startswith("T0")]
    with measure(trace_memory=False) as ms:
        sp = pairs_spatial(one)
    with measure(trace_memory=False) as mq:
        sq = pairs_sequential(one)
    with measure(trace_memory=False) as m1:
        p1 = pairs_from_plan(one, stations)
    n1 = len(one)
    write_result("pairs", {
        "images": n,
        "towers": n_towers,
        "rings_per_tower": rings,
        "pairs_from_plan_seconds": first["wall_seconds"],
        "pairs_from_plan_first_call": first,
        "pairs_from_plan_repeat_call": repeat,
        # numpy's own allocations only: Arrow buffers (names, kinds, the big index arrays) are not traced
        "pairs_from_plan_tracemalloc_peak_mib": round(mm.tracemalloc_peak_bytes / 2**20, 1),
        "pairs_from_plan_tracemalloc_seconds": round(mm.seconds, 3),
        "cpus_online": os.cpu_count(),
        "measured_at_unix_s": round(time.time()),
        "pairs": n_pairs,
        "pairs_per_image_mean": float(summary.per_image_mean.iloc[-1]),
        "pairs_per_image_min": int(summary.per_image_min.iloc[-1]),
        "pairs_per_image_max": int(summary.per_image_max.iloc[-1]),
        "pairs_per_kind": dict(zip(summary.kind, summary.pairs.astype(int))),
        "ratio_to_exhaustive": float(summary.ratio_to_exhaustive.iloc[-1]),
        "one_tower": {
            "images": n1,
            "exhaustive_pairs": n1 * (n1 - 1) // 2,
            "pairs_from_plan": len(p1), "pairs_from_plan_seconds": round(m1.seconds, 3),
            "spatial_50_100m": len(sp), "spatial_seconds": round(ms.seconds, 3),
            "sequential_10_quadratic": len(sq), "sequential_seconds": round(mq.seconds, 3),
        },
    })


if __name__ == "__main__":
    main()
