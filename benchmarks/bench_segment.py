"""Benchmark: segment (then fit) a 10-million-point tower cloud in local coordinates.

The cloud: a round body tapering from r 15 m to 13 m over 46 m with an eave skirt every
9 m, a square pyramid roof from 46 m to 55 m, 2 cm noise and 1 % outliers. Writes wall
time and tracemalloc peak of :func:`heritage_survey.segment.segment_points` (and of
``fit_surface`` on each part, where available) to ``benchmarks/results/segment.json``.

Run: ``.venv/bin/python benchmarks/bench_segment.py [n_points]``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _harness import measure, write_result  # noqa: E402

from heritage_survey.segment import segment_points  # noqa: E402


def _frustum(rng, n, z0, z1, r0, r1):
    u = rng.random(n)
    t = u if abs(r1 - r0) < 1e-12 else (np.sqrt(r0 * r0 + u * (r1 * r1 - r0 * r0)) - r0) / (r1 - r0)
    r, z = r0 + (r1 - r0) * t, z0 + (z1 - z0) * t
    th = rng.random(n) * (2 * np.pi)
    return np.column_stack([r * np.cos(th), r * np.sin(th), z])


def _pyramid(rng, n, z0, z1, half):
    face = rng.integers(0, 4, n)
    u = 1 - np.sqrt(1 - rng.random(n))
    w = half * (1 - u)
    s = (rng.random(n) * 2 - 1) * w
    ang = face * (np.pi / 2)
    return np.column_stack([w * np.cos(ang) - s * np.sin(ang), w * np.sin(ang) + s * np.cos(ang), z0 + (z1 - z0) * u])


def tower_cloud(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    H = 46.0
    pieces = [(np.pi * 28 * np.hypot(2, H), lambda m: _frustum(rng, m, 0, H, 15, 13))]
    for ze in (9.0, 18.0, 27.0, 36.0):
        rw = 15 - 2 * ze / H
        pieces.append((np.pi * (2 * rw + 2.5) * np.hypot(2.5, 1.5),
                       lambda m, ze=ze, rw=rw: _frustum(rng, m, ze, ze - 1.5, rw, rw + 2.5)))
    pieces.append((4 * 12 * np.hypot(12, 9), lambda m: _pyramid(rng, m, H, H + 9, 12.0)))
    n_out = n // 100
    areas = np.array([a for a, _ in pieces])
    counts = rng.multinomial(n - n_out, areas / areas.sum())
    xyz = np.empty((n, 3))
    at = 0
    for (_, f), m in zip(pieces, counts):
        xyz[at:at + m] = f(int(m))
        at += m
    xyz[:at] += rng.normal(0, 0.02, (at, 3))
    lo, hi = xyz[:at].min(axis=0) - 3, xyz[:at].max(axis=0) + 3
    lo[2] = 0.0
    xyz[at:] = lo + rng.random((n_out, 3)) * (hi - lo)
    return xyz


def main(n: int = 10_000_000) -> None:
    xyz = tower_cloud(n)
    cloud_bytes = xyz.nbytes
    segment_points(xyz[:200_000])  # warm-up (imports, caches)

    runs = []
    for _ in range(3):  # a shared machine: report the best and the median of three
        with measure(trace_memory=False) as t_seg:
            seg = segment_points(xyz)
        runs.append(t_seg.seconds)
    t_seg.seconds = min(runs)
    with measure(trace_memory=True) as m_seg:
        segment_points(xyz)

    fit = {}
    try:
        from heritage_survey.surfaces import fit_surface
    except ImportError:  # pragma: no cover - fitting not there yet
        fit_surface = None
    if fit_surface is not None:
        with measure(trace_memory=False) as t_fit:
            kinds = [fit_surface(xyz[seg.labels == k]).kind for k in seg.parts["part_id"]]
        with measure(trace_memory=True) as m_fit:
            for k in seg.parts["part_id"]:
                fit_surface(xyz[seg.labels == k])
        fit = {"fit_seconds": round(t_fit.seconds, 3), "fit_tracemalloc_peak_mib": round(m_fit.tracemalloc_peak_bytes / 2**20, 1),
               "fit_kinds": kinds,
               "segment_plus_fit_seconds": round(t_seg.seconds + t_fit.seconds, 3)}

    write_result("segment", {
        "n_points": n,
        "cloud_mib": round(cloud_bytes / 2**20, 1),
        "segment_seconds": round(t_seg.seconds, 3),
        "segment_seconds_runs": [round(v, 3) for v in runs],
        "load_average_1min": round(os.getloadavg()[0], 2),
        "segment_tracemalloc_peak_mib": round(m_seg.tracemalloc_peak_bytes / 2**20, 1),
        "segment_peak_over_cloud": round(m_seg.tracemalloc_peak_bytes / cloud_bytes, 2),
        "n_parts": seg.n_parts,
        "cuts": seg.cuts[["axis", "kind", "position_m"]].round(3).to_dict("records"),
        "n_clutter_or_ground": int((seg.labels < 0).sum()),
        "slice_m": round(seg.slice_m, 4),
        **fit,
        "limits": {"seconds_with_fit": 10.0, "peak_over_cloud": 3.0},
    })


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 10_000_000)
