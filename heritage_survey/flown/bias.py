"""A constant offset of a whole flight from its plan: a wrong take-off height under
relative altitudes, a base station set up on the wrong point, a receiver's datum.

Candidates come from a vote (a Hough transform): every image votes for the offsets
``p_i - q_j`` to the planned shots ``j`` near it whose pitch it fits, on a grid of
``cell_m``; a constant offset piles its votes into one cell, while the offsets to the
neighbouring stations of a ring point every way and spread. Each peak is then scored by
how well the whole flight sits on the plan once it is removed (a kernel density of the
corrected positions about the planned shots, with a floor for images that fit nowhere):
the true offset puts every ring on a ring, an alias one ring off leaves the top or the
bottom ring with nothing to sit on.

Private to :mod:`heritage_survey.flown`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from .hmm import PlanArrays


@dataclass(frozen=True)
class OffsetCandidate:
    offset_m: np.ndarray   # (3,) flown minus planned, local frame
    votes: float
    score: float           # log-likelihood of the flight about the plan once removed


def _score(p: np.ndarray, pitch: np.ndarray, plan: PlanArrays, b: np.ndarray, sd_h: float, sd_v: float) -> float:
    """Sum over images of log(floor + mean kernel of the corrected position at the shots it fits)."""
    c = p - b
    r = 3.0 * max(sd_h, sd_v)
    lists = plan.tree.query_ball_point(c, r=r)
    floor = math.exp(-0.5 * 9.0)
    total = 0.0
    for i, js in enumerate(lists):
        if not js:
            total += math.log(floor)
            continue
        js = np.asarray(js)
        if math.isfinite(pitch[i]):
            js = js[np.abs(plan.pitch[js] - pitch[i]) <= plan.pitch_tol[js]]
        if not js.size:
            total += math.log(floor)
            continue
        d = c[i] - plan.q[js]
        k = np.exp(-0.5 * ((d[:, 0] ** 2 + d[:, 1] ** 2) / sd_h ** 2 + d[:, 2] ** 2 / sd_v ** 2)).max()
        total += math.log(floor + k)
    return total


def offset_candidates(p: np.ndarray, pitch: np.ndarray, plan: PlanArrays, *, sd_h: float, sd_v: float,
                      gate_m: float = 8.0, cell_m: float = 0.5, n_peaks: int = 4, max_images: int = 4000,
                      seed: int = 0) -> list[OffsetCandidate]:
    """Offsets to try, best score first; the zero offset is always among them."""
    ok = np.flatnonzero(np.isfinite(p).all(axis=1))
    if ok.size > max_images:
        ok = np.sort(np.random.default_rng(seed).choice(ok, max_images, replace=False))
    zero = np.zeros(3)
    if not ok.size:
        return [OffsetCandidate(zero, 0.0, 0.0)]
    pp, pit = p[ok], pitch[ok]
    lists = plan.tree.query_ball_point(pp, r=gate_m)
    offs = []
    for i, js in enumerate(lists):
        if not js:
            continue
        js = np.asarray(js)
        if math.isfinite(pit[i]):
            js = js[np.abs(plan.pitch[js] - pit[i]) <= plan.pitch_tol[js]]
        if js.size:
            offs.append(pp[i] - plan.q[js])
    cands: list[np.ndarray] = [zero]
    votes: list[float] = [0.0]
    if offs:
        d = np.vstack(offs)
        n_c = int(math.ceil(2 * gate_m / cell_m)) + 1
        ijk = np.clip(np.round((d + gate_m) / cell_m).astype(int), 0, n_c - 1)
        grid = np.zeros((n_c,) * 3)
        np.add.at(grid, tuple(ijk.T), 1.0)
        sm = ndimage.uniform_filter(grid, size=3, mode="constant")
        peaks = (sm == ndimage.maximum_filter(sm, size=5, mode="constant")) & (sm > 0)
        idx = np.argwhere(peaks)
        order = np.argsort(-sm[tuple(idx.T)])[:n_peaks]
        for g in idx[order]:
            sel = (np.abs(ijk - g) <= 1).all(axis=1)
            cands.append(d[sel].mean(axis=0))  # the peak's centre, from its own votes
            votes.append(float(sm[tuple(g)]))
    out = [OffsetCandidate(c, v, _score(pp, pit, plan, c, sd_h, sd_v)) for c, v in zip(cands, votes)]
    return sorted(out, key=lambda c: -c.score)


def constant_offset(p: np.ndarray, pitch: np.ndarray, plan: PlanArrays, *, sd_h: float, sd_v: float,
                    margin: float, checks: list) -> np.ndarray | None:
    """The constant offset to remove from a flight, or None: the best candidate, where it
    is not zero and explains the flight better than none by more than ``margin``; the
    finding is added to ``checks``."""
    cands = offset_candidates(p, pitch, plan, sd_h=sd_h, sd_v=sd_v)
    zero = next(c for c in cands if not np.any(c.offset_m))
    best = cands[0]
    gain = best.score - zero.score
    if not np.any(best.offset_m) or gain <= margin:
        return None
    b = best.offset_m
    checks.append(("constant offset", len(p), f"flown minus planned (local x, y, z) {b[0]:+.2f}, {b[1]:+.2f}, "
                   f"{b[2]:+.2f} m removed (log-likelihood +{gain:.0f} over none)"))
    return b

