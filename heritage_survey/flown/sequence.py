"""The ``sequence`` method of :func:`heritage_survey.flown.join.join_flown`: images aligned to shots in order.

Private: import the public names from :mod:`heritage_survey.flown.join` (its docstring
describes the method). :func:`_align` is the beam-searched dynamic programme that aligns
the images in time order to the planned shots in flight order, scoring image times
against the planned flight times of :func:`heritage_survey.plan.clock.planned_times` (:class:`_TimeModel`);
:func:`_match_sequence` runs it, refits the time model and the drift size, runs it
again, estimates the smoothly varying offset between flown and planned positions, and
marks the extra images (duplicates or unmatched).
"""

from __future__ import annotations

import logging
import math
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
from scipy.ndimage import median_filter

from .bias import constant_offset
from .aliases import SHIFTS, Lattice
from .hmm import Clock, Costs, Noise, PlanArrays, align_segment, path_log_likelihood


if TYPE_CHECKING:
    from .join import JoinParams, _Plan

log = logging.getLogger(__name__)


def _col(images: pd.DataFrame, name: str, default: Any) -> pd.Series:
    return images[name] if name in images.columns else pd.Series(default, index=images.index)


def _sequence_order(images: pd.DataFrame, checks: list[tuple[str, int, str]]) -> tuple[np.ndarray, np.ndarray]:
    """Image positions in time order (ties and missing times by path), and seconds."""
    n = len(images)
    t = pd.to_datetime(_col(images, "time", pd.NaT), errors="coerce")
    ts = ((t - t.min()).dt.total_seconds()).to_numpy(dtype=float, na_value=np.nan) if t.notna().any() \
        else np.full(n, np.nan)
    path = _col(images, "path", "").fillna("").astype(str).to_numpy()
    by_path = np.lexsort((images["image_name"].astype(str).to_numpy(), path))
    tp = ts[by_path]
    ok = np.isfinite(tp[1:]) & np.isfinite(tp[:-1])
    back = int((tp[1:][ok] < tp[:-1][ok]).sum())
    if back:
        checks.append(("times out of order", back, "images whose time is earlier than the previous file's "
                       "(by path); the sequence follows the times"))
        log.warning("join: %d images have times out of order with their file names", back)
    missing = int((~np.isfinite(ts)).sum())
    if missing:
        checks.append(("missing time", missing, "images without DateTimeOriginal"))
    if missing > n / 2:
        return by_path, ts
    # the camera's file counter is the order of the shots; a camera clock that jitters by
    # a second or two swaps neighbours in time order, so the file order is kept unless the
    # times contradict it by more than a few seconds (files renamed, cards merged)
    big_back = int((tp[1:][ok] < tp[:-1][ok] - 5.0).sum())
    if big_back <= 0.01 * n:
        return by_path, ts
    checks.append(("sequence by time", big_back, "the file names are not in time order: the sequence follows "
                   "the times"))
    key = np.where(np.isfinite(ts), ts, np.inf)
    return np.lexsort((images["image_name"].astype(str).to_numpy(), path, key)), ts


# --------------------------------------------------------------------------- segments
def _segments(ts: np.ndarray, gap_s: float) -> list[np.ndarray]:
    """Runs of images (sequence order) between time gaps over ``gap_s``: battery changes
    (and long pauses), each aligned on its own so an error cannot cascade."""
    n = len(ts)
    if not n:
        return []
    d = np.diff(ts)
    cut = np.flatnonzero(np.isfinite(d) & (d > gap_s)) + 1
    return [np.arange(a, b) for a, b in zip(np.r_[0, cut], np.r_[cut, n])]


def _white_noise(ps: np.ndarray, tol_m: float) -> tuple[float, float]:
    """Per-axis sd of the position noise between consecutive images, from the pairs closer
    than the tolerance (mostly shots of one waypoint): horizontal from the median of the
    2D distance (Rayleigh), vertical from the median of |dz| (half-normal)."""
    d = np.diff(ps, axis=0)
    d = d[np.isfinite(d).all(axis=1)]
    d = d[np.linalg.norm(d, axis=1) < tol_m]
    if len(d) < 10:
        return 0.2, 0.3
    h = float(np.median(np.hypot(d[:, 0], d[:, 1]))) / (math.sqrt(2.0) * 1.1774)
    v = float(np.median(np.abs(d[:, 2]))) / (math.sqrt(2.0) * 0.6745)
    return min(max(1.25 * h, 0.01), tol_m), min(max(1.25 * v, 0.01), tol_m)


def _barometric_heights(ps: np.ndarray, rels: np.ndarray, segs: list, checks: list,
                        z_takeoff: np.ndarray | None) -> np.ndarray | None:
    """Heights from the relative (barometric) altitude, where most images have one: within
    a flight it is far steadier than a receiver's height, and one take-off apart from it.

    With the take-off height given (``JoinParams.takeoff_h_ellps_m``) each image's height
    is that plus its relative altitude (a wrong take-off height is a constant offset, found
    later); a segment whose receiver heights disagree with those by more than 10 m took off
    elsewhere and keeps its receiver heights. Without it the constant is the median of
    (receiver height - relative altitude) over the whole job (one take-off point); where a
    segment's own median disagrees by more than 3 m (another take-off point, or its
    receiver heights are off) the barometer is not used at all, since a wrong constant
    would put a whole ring on the next one. Returns local z per image (sequence order),
    or None."""
    has = np.isfinite(rels) & np.isfinite(ps[:, 2])
    if has.sum() < max(10, 0.5 * len(ps)):
        return None
    if z_takeoff is not None and np.isfinite(z_takeoff[has]).all():
        z = np.where(has, z_takeoff, ps[:, 2])
        own = 0
        for seg in segs:
            h = seg[has[seg]]
            if h.size >= 10 and abs(float(np.median(ps[h, 2] - z_takeoff[h]))) > 10.0:
                z[seg] = ps[seg, 2]
                own += 1
        checks.append(("heights from relative altitude", int(has.sum()), "take-off height + relative altitude"
                       + (f"; {own} segments keep their receiver heights (another take-off point?)" if own else "")))
        return z
    c = ps[:, 2] - rels
    c_job = float(np.median(c[has]))
    for seg in segs:
        h = seg[has[seg]]
        if h.size >= 10 and abs(float(np.median(c[h])) - c_job) > 3.0:
            checks.append(("heights from relative altitude", 0, "not used: a segment's receiver heights are "
                           f"{float(np.median(c[h])) - c_job:+.1f} m from the job's over its relative altitudes "
                           "(another take-off point?)"))
            return None
    checks.append(("heights from relative altitude", int(has.sum()),
                   f"relative altitude + {c_job:.2f} m (the take-off's local height, from the receiver heights)"))
    return np.where(has, rels + c_job, ps[:, 2])


def _horizontal_spread(ps: np.ndarray, pa: PlanArrays) -> float:
    """Median horizontal distance of the images to their nearest planned shot."""
    ok = np.isfinite(ps).all(axis=1)
    if not ok.any():
        return 0.0
    _, j = pa.tree.query(ps[ok], k=1)
    d = ps[ok] - pa.q[j]
    return float(np.median(np.hypot(d[:, 0], d[:, 1])))


def _initial_clock(ts: np.ndarray, plan: _Plan, params: JoinParams, photo_s: float) -> Clock | None:
    """A loose time model before any alignment: the scale from the median image interval
    against the median planned interval (None: no times, or times not asked for)."""
    if not params.use_times or np.isfinite(ts).sum() < max(10, 0.5 * len(ts)):
        return None
    d = np.diff(ts)
    d = d[np.isfinite(d) & (d > 0) & (d < params.gap_s)]
    dT = np.diff(plan.t_plan)[plan.sortie[1:] == plan.sortie[:-1]]
    dT = dT[dT > 0]
    if d.size < 10 or dT.size < 1:
        return None
    scale = float(np.clip(np.median(d) / np.median(dT), 0.25, 4.0))
    return Clock(scale, 2.5, 0.08, photo_s)


def _fit_clock(ts: np.ndarray, shot: np.ndarray, sure: np.ndarray, plan: _Plan, params: JoinParams, ck: Clock,
               checks: list) -> Clock:
    """The time model refitted on consecutive sure matches: scale (median ratio) and spread
    (MAD of the residuals, at least 1 s: times are whole seconds and jitter)."""
    mi = np.flatnonzero(sure & (shot >= 0))
    if mi.size < 11:
        return ck
    j0, j1 = shot[mi[:-1]], shot[mi[1:]]
    dt = ts[mi[1:]] - ts[mi[:-1]]
    dT = plan.t_plan[j1] - plan.t_plan[j0]
    ok = np.isfinite(dt) & (plan.sortie[j1] == plan.sortie[j0]) & (dT > 0.5) & (dt < params.gap_s) & (j1 == j0 + 1)
    if ok.sum() < 10:
        return ck
    scale = float(np.median(dt[ok] / dT[ok]))
    r = dt[ok] - scale * dT[ok]
    sd0 = max(1.0, 1.4826 * float(np.median(np.abs(r - np.median(r)))))
    checks.append(("time model", int(ok.sum()), f"image intervals = {scale:.3f} x planned flight time, "
                   f"residual sd {sd0:.2f} s"))
    return Clock(scale, sd0, 0.03, ck.photo_s)


def _fit_noise(ps: np.ndarray, shot: np.ndarray, sure: np.ndarray, plan: _Plan, nz: Noise, tol_m: float,
               params: JoinParams) -> Noise:
    """The receiver model refitted on sure matches: the drift's size per axis from the
    offsets, the white part from what a running median of them leaves."""
    mi = np.flatnonzero(sure & (shot >= 0) & np.isfinite(ps).all(axis=1))
    if mi.size < 20:
        return nz
    e = ps[mi] - plan.q[shot[mi]]
    sm = median_filter(e, size=(min(params.smooth_window, len(e)), 1), mode="nearest")
    w = e - sm
    wh = 1.4826 * float(np.median(np.hypot(w[:, 0], w[:, 1]))) / 1.1774
    wv = 1.4826 * float(np.median(np.abs(w[:, 2])))
    dh = 1.4826 * float(np.median(np.hypot(e[:, 0] - np.median(e[:, 0]), e[:, 1] - np.median(e[:, 1])))) / 1.1774
    dv = 1.4826 * float(np.median(np.abs(e[:, 2] - np.median(e[:, 2]))))
    wh, wv = min(max(wh, 0.01), tol_m), min(max(wv, 0.01), tol_m)
    long_v = nz.tau_v_s is not None  # receiver heights: the level is loosely known
    return replace(nz, white_h=wh, white_v=wv, drift_h=max(dh, 2 * wh, 0.05), drift_v=max(dv, 2 * wv, 0.05),
                   abs_h=max(2 * dh, 0.3), abs_v=max(2 * dv, 3.0 if long_v else 0.3))


def _plan_arrays(plan: _Plan) -> PlanArrays:
    """The plan's shots as the alignment reads them (built once per plan)."""
    return plan.shot_arrays


def _run(ps, pits, ts, rels, segs, pa, nz, ck, costs, gate) -> tuple[np.ndarray, np.ndarray, list, float]:
    n = len(ps)
    shot, prob, top = np.full(n, -1, np.int64), np.zeros(n), [[] for _ in range(n)]
    ll = 0.0
    for seg in segs:
        post = align_segment(ps[seg], pits[seg], ts[seg], rels[seg], pa, nz, ck, costs, gate)
        shot[seg], prob[seg] = post.shot, post.prob
        for k, i in enumerate(seg):
            top[i] = post.top[k]
        ll += post.log_likelihood
    return shot, prob, top, ll


def _match_sequence(p: np.ndarray, pitch: np.ndarray, t: np.ndarray, order: np.ndarray, plan: _Plan,
                    params: JoinParams, out: dict, checks: list, rel: np.ndarray | None = None,
                    photo_s: float = 2.0, z_takeoff: np.ndarray | None = None) -> None:
    """Align the images in time order to the planned shots, segment by segment, with a
    posterior probability for every match (see :mod:`heritage_survey.flown.hmm`)."""
    n = len(p)
    ps, pits, ts = p[order], pitch[order], t[order]
    rels = (rel[order] if rel is not None else np.full(n, np.nan))
    tol_m = float(np.median(plan.wp_tol_m))
    timed = np.isfinite(ts).sum() >= 0.5 * len(ts)
    if not timed:  # no times: the drift model on the image count instead
        dT = np.diff(plan.t_plan)[plan.sortie[1:] == plan.sortie[:-1]]
        step = float(dT.mean()) if dT.size and dT.mean() > 0 else 1.0
        ts = np.arange(len(ts)) * step
        checks.append(("pseudo times", len(ts), f"most images have no time: {step:.2f} s per image assumed "
                       "for the drift model (in file order)"))
    segs = _segments(ts, params.gap_s) if timed else [np.arange(n)]
    checks.append(("segments", len(segs), "runs of images between battery changes (time gaps over "
                   f"{params.gap_s:g} s), each aligned on its own"))
    pa = _plan_arrays(plan)
    baro = _barometric_heights(ps, rels, segs, checks, None if z_takeoff is None else z_takeoff[order])
    if baro is not None:  # heights from the barometer: precise within a flight, one constant apart
        ps = ps.copy()
        ps[:, 2] = baro
        rels = np.full(n, np.nan)  # (counted once: as the heights)
    wh, wv = (params.gnss_white_sd_m,) * 2 if params.gnss_white_sd_m is not None else _white_noise(ps, tol_m)
    g = params.gnss_sd_m
    # a receiver's height error wanders for the length of a sortie (random walk, steps): its
    # level says little about which ring an image is on, so it is given a long memory
    nz = Noise(white_h=wh, white_v=wv, drift_h=g, drift_v=1.5 * g if baro is None else max(3 * wv, 0.3),
               tau_s=params.drift_time_s, abs_h=g, abs_v=1.5 * g if baro is None else 1.0,
               tau_v_s=None if baro is not None else 4.0 * params.drift_time_s)
    # a constant offset of the whole flight (wrong take-off height, base station, datum)
    near_h = _horizontal_spread(ps, pa)
    b = constant_offset(ps, pits, pa, sd_h=max(3 * wh, near_h, 0.15), sd_v=max(3 * wv, 0.15),
                        margin=params.offset_margin, checks=checks)
    if b is not None:
        ps = ps - b
    ck = _initial_clock(ts, plan, params, photo_s) if timed else None
    costs = Costs(miss=math.log(params.miss_rate), extra=math.log(params.extra_rate), start=-5.0, jump=-25.0,
                  switch=-12.0, max_skip=params.max_skip, beam=params.beam)
    gate = params.max_offset_m
    shot, prob, top, _ = _run(ps, pits, ts, rels, segs, pa, nz, ck, costs, gate)
    sure = prob >= params.min_confidence
    nz = _fit_noise(ps, shot, sure, plan, nz, tol_m, params)
    if ck is not None:
        ck = _fit_clock(ts, shot, sure, plan, params, ck, checks)
    checks.append(("receiver model", int((sure & (shot >= 0)).sum()),
                   f"white sd {nz.white_h:.3f} m horizontal, {nz.white_v:.3f} m vertical; drift sd "
                   f"{nz.drift_h:.2f} m horizontal, {nz.drift_v:.2f} m vertical"))
    gate = min(params.max_offset_m, max(4.0 * max(nz.abs_h, nz.abs_v), 3.0 * tol_m))
    shot, prob, top, _ = _run(ps, pits, ts, rels, segs, pa, nz, ck, costs, gate)
    joined = _join_pauses(segs, shot, prob, plan, params)
    if len(joined) < len(segs):  # a pause, not a battery change: the flight goes on where it stopped
        checks.append(("pauses", len(segs) - len(joined), "time gaps where the flight went on with the next "
                       "planned shot of the same sortie: aligned as one segment"))
        segs = joined
        shot, prob, top, _ = _run(ps, pits, ts, rels, segs, pa, nz, ck, costs, gate)
    doubt, alias = _alias_doubt(ps, pits, ts, rels, segs, shot, plan, pa, nz, ck, costs, params, checks, gate)

    spot = max(0.5, 4.0 * math.sqrt(2.0) * max(nz.white_h, nz.white_v))
    dup_of = _merge_twins(shot, prob, top, segs, params.min_confidence, ps, pits, spot)
    res_all = np.full(n, -1, np.int64)
    res_all[order] = shot
    alias_all = np.full(n, -1, np.int64)
    alias_all[order] = alias
    conf = np.zeros(n)
    conf[order] = prob
    tops: list = [[] for _ in range(n)]
    for k, i in enumerate(order):
        tops[i] = top[k]
    placed = np.isfinite(p).all(axis=1)
    out["method"][placed] = "sequence"
    out["confidence"] = conf
    out["top"] = tops
    ids = plan.shots["shot_id"].to_numpy(dtype=object)
    doubt_all = [""] * n
    for k, i in enumerate(order):
        doubt_all[i] = doubt[k]
    for i in range(n):
        j = res_all[i]
        if j < 0:
            continue
        if doubt_all[i]:
            out["status"][i] = "ambiguous"
            out["note"][i].append(f"{doubt_all[i]}; aligned as {ids[j]}")
        elif conf[i] >= params.min_confidence:
            out["shot"][i], out["wp"][i], out["status"][i] = j, plan.shot_wp[j], "matched"
        else:
            out["status"][i] = "ambiguous"
            alts = ", ".join(f"{ids[a]} ({pr:.2f})" for a, pr in tops[i])
            out["note"][i].append(f"confidence {conf[i]:.2f} below {params.min_confidence:g}; candidates {alts}")
    for k, j in dup_of.items():  # the twin of a shot taken twice in a row
        i = order[k]
        out["shot"][i], out["wp"][i], out["status"][i] = j, plan.shot_wp[j], "duplicate"
        conf[i] = prob[k]
    nanp = ~np.isfinite(pitch)
    for i in np.flatnonzero((res_all >= 0) & nanp):
        out["note"][i].append("no gimbal pitch: shot by sequence")
    # the offset each image sits at (running median of its segment's sure matches), for the extras
    p_corr = np.full_like(p, np.nan)
    pc = ps.copy()
    for seg in segs:
        m = seg[(shot[seg] >= 0) & (prob[seg] >= params.min_confidence) & np.isfinite(ps[seg]).all(axis=1)]
        if m.size >= 3:
            r = ps[m] - plan.q[shot[m]]
            sm = median_filter(r, size=(min(params.smooth_window, len(r)), 1), mode="nearest")
            pc[seg] = ps[seg] - np.column_stack([np.interp(seg, m, sm[:, c]) for c in range(3)])
    p_corr[order] = pc
    out["p_corr"] = p_corr
    _place_extras(p_corr, pitch, res_all, order, plan, params, out, same_spot_m=spot)
    _mark_reflights(res_all, order, segs, out, alias_all)


def _join_pauses(segs: list, shot: np.ndarray, prob: np.ndarray, plan: _Plan, params: JoinParams) -> list:
    """Segments that are one sortie cut by a pause: the last sure match before the gap and
    the first after it are in one planned sortie, at most ``max_skip`` shots apart."""
    out = [segs[0]] if segs else []
    for seg in segs[1:]:
        prev = out[-1]
        a = prev[(shot[prev] >= 0) & (prob[prev] >= params.min_confidence)]
        b = seg[(shot[seg] >= 0) & (prob[seg] >= params.min_confidence)]
        if a.size and b.size:
            ja, jb = shot[a[-1]], shot[b[0]]
            if plan.sortie[ja] == plan.sortie[jb] and 0 < jb - ja <= params.max_skip + 1:
                out[-1] = np.concatenate([prev, seg])
                continue
        out.append(seg)
    return out


def _alias_doubt(ps, pits, ts, rels, segs, shot, plan: _Plan, pa: PlanArrays, nz: Noise, ck: Clock | None,
                 costs: Costs, params: JoinParams, checks: list, gate: float) -> tuple[list[str], np.ndarray]:
    """Per image (sequence order): why its run is in doubt ("" where it is not), and the
    shot its best alias gives it (-1 where none): the
    segment's alignment beats the same path shifted along its line, or onto the next
    line, by less than ``params.alias_margin`` (see :mod:`heritage_survey.flown.aliases`)."""
    lat = Lattice.of(plan.shots, plan.q)
    doubt = [""] * len(ps)
    alias = np.full(len(ps), -1, np.int64)
    n_doubt = 0
    line_of = lat.surface.astype(object) + "/" + lat.line.astype(str)
    for seg in segs:
        a = shot[seg]
        on = np.flatnonzero(a >= 0)
        if on.size < 1:
            continue
        # each run of the segment on one line may be the alias on its own (a few images at
        # a sortie's start that belong to the previous one), and so may the whole segment
        keys = line_of[a[on]]
        cuts = np.flatnonzero(keys[1:] != keys[:-1]) + 1
        runs = [on[r] for r in np.split(np.arange(on.size), cuts)]
        if len(runs) > 1:
            runs.append(on)
        for run in runs:
            # only the steps into, within and out of the run change: score that window
            k0, k1 = int(np.searchsorted(on, run[0])), int(np.searchsorted(on, run[-1]))
            lo, hi = on[max(k0 - 1, 0)], on[min(k1 + 1, on.size - 1)] + 1
            w = seg[lo:hi]
            args = (ps[w], pits[w], ts[w], rels[w], pa, nz, ck, costs)
            aw = a[lo:hi]
            ll0 = path_log_likelihood(*args, aw, gate)
            rw = run - lo
            best, label = -np.inf, ""
            for ds, dl in SHIFTS:
                alt = aw.copy()
                moved = lat.shifted(aw[rw], ds, dl)
                gone = int((moved == -2).sum())
                if gone > 0.5 * run.size:
                    continue
                alt[rw] = np.where(moved == -2, -1, moved)
                ll = path_log_likelihood(*args, alt, gate) + gone * (costs.extra - 10.0)
                if ll > best:
                    best, best_alt = ll, alt
                    label = (f"{abs(ds)} station{'s' if abs(ds) > 1 else ''} {'on' if ds > 0 else 'back'} along "
                             "its line" if ds else f"one line {'up' if dl > 0 else 'down'}")
            margin = ll0 - best
            if margin < params.alias_margin:
                n_doubt += 1
                for i, j in zip(seg[run], best_alt[rw]):
                    doubt[i] = (f"{run.size} images here fit {label} nearly as well (log-likelihood margin "
                                f"{margin:.1f})")
                    alias[i] = j
    if n_doubt:
        checks.append(("runs in doubt", n_doubt, "runs of images whose alignment beats a shifted copy of itself "
                       f"by less than {params.alias_margin:g}: their matches are ambiguous"))
    return doubt, alias


def _same_spot(pa: np.ndarray, pb: np.ndarray, pitch_a: float, pitch_b: float, spot_m: float) -> bool:
    """Two exposures from one spot at one pitch (within ``spot_m`` and 3 degrees; a missing
    pitch does not tell them apart)."""
    if not np.linalg.norm(pa - pb) <= spot_m:
        return False
    return not (math.isfinite(pitch_a) and math.isfinite(pitch_b)) or abs(pitch_a - pitch_b) < 3.0


def _merge_twins(shot: np.ndarray, prob: np.ndarray, top: list, segs: list, min_conf: float, ps: np.ndarray,
                 pits: np.ndarray, same_spot_m: float) -> dict[int, int]:
    """Two images in a row on one spot, at one pitch, share the posterior of its shot between them
    (which one is the shot and which the second exposure is a toss-up, the shot is not):
    where their probabilities of that shot add up to ``min_conf``, the likelier one is the
    match (with the sum as its confidence) and the other its duplicate. Changes ``shot``
    and ``prob`` in place (sequence order); returns {twin's sequence index: shot}."""
    twins: dict[int, int] = {}
    for seg in segs:
        for a, b in zip(seg[:-1], seg[1:]):
            if a in twins or b in twins or (prob[a] >= min_conf and prob[b] >= min_conf):
                continue
            if not _same_spot(ps[a], ps[b], pits[a], pits[b], same_spot_m):  # twins stand on one spot
                continue
            pa, pb = dict(top[a]), dict(top[b])
            common = set(pa) & set(pb)
            if not common:
                continue
            j = max(common, key=lambda s: pa[s] + pb[s])
            total = min(1.0, pa[j] + pb[j])
            if total < min_conf:
                continue
            keep, other = (a, b) if pa[j] >= pb[j] else (b, a)
            shot[keep], prob[keep] = j, total
            shot[other], prob[other] = -1, total
            twins[int(other)] = int(j)
    return twins


def _place_extras(p_corr: np.ndarray, pitch: np.ndarray, res_all: np.ndarray, order: np.ndarray,
                  plan: _Plan, params: JoinParams, out: dict, same_spot_m: float = 0.5) -> None:
    """Images the alignment left out: a second shot of the shot matched next to it in time,
    taken from the same spot (within ``same_spot_m`` of that image, at its pitch:
    ``duplicate``); the one missing shot that fits it after the offset is removed, where
    no other does (a waypoint flown out of its planned order: ``matched`` with a note);
    else ``unmatched`` with the reason."""
    n = len(p_corr)
    rank = out["rank"]
    matched = np.isin(out["status"], ("matched", "duplicate"))
    taken = set(out["shot"][matched & (out["shot"] >= 0)].tolist())
    for i in np.flatnonzero(out["status"] == "ambiguous"):  # a shot an ambiguous image may be is not free
        taken.update(s for s, _ in out["top"][i])
    ex = np.flatnonzero((res_all < 0) & (out["status"] == "unmatched") & np.isfinite(p_corr).all(axis=1))
    if not ex.size:
        return
    near_shots = [set() for _ in range(n)]
    for i in ex:
        for rr in (rank[i] - 1, rank[i] + 1):
            if 0 <= rr < n and out["status"][order[rr]] == "matched":
                k = order[rr]
                if _same_spot(p_corr[i], p_corr[k], pitch[i], pitch[k], same_spot_m):
                    near_shots[i].add(int(out["shot"][k]))
    for i in ex:
        near = plan.tree.query_ball_point(p_corr[i], r=float(plan.wp_tol_m.max()))
        fits = []
        for w in near:
            if np.linalg.norm(p_corr[i] - plan.wp_xyz[w]) > plan.wp_tol_m[w]:
                continue
            for s in plan.wp_shots[w][plan.wp_shots[w] >= 0]:
                if not math.isfinite(pitch[i]) or abs(plan.pitch[s] - pitch[i]) <= plan.wp_pitch_tol_deg[w]:
                    fits.append((int(s), int(w)))
        dup = [f for f in fits if f[0] in near_shots[i]]
        free = [f for f in fits if f[0] not in taken]
        if dup:
            out["shot"][i], out["wp"][i], out["status"][i] = dup[0][0], dup[0][1], "duplicate"
        elif len(free) == 1:
            s, w = free[0]
            out["shot"][i], out["wp"][i], out["status"][i] = s, w, "matched"
            taken.add(s)
            out["note"][i].append("out of the planned order: the only missing shot that fits")
        elif len(free) > 1:
            out["status"][i] = "ambiguous"
            ids = plan.shots["shot_id"].to_numpy(dtype=object)
            out["note"][i].append("out of sequence; missing shots that fit: "
                                  + ", ".join(str(ids[s]) for s, _ in free[:4]))
        elif fits:
            out["note"][i].append(f"near planned shot {plan.shots['shot_id'].iloc[fits[0][0]]} but out of sequence")
        else:
            out["note"][i].append("no planned waypoint within tolerance after offset removal")


def _mark_reflights(res_all: np.ndarray, order: np.ndarray, segs: list, out: dict,
                    alias_all: np.ndarray, min_run: int = 6) -> None:
    """A shot matched in two segments: where the later segment matches a run of at least
    ``min_run`` images in a row to shots already taken (a ring or waypoints flown again),
    those images are re-flights of them; a shorter run (one image, a stray near a shot that
    was flown after the battery change) cannot say which of the two is the shot: both are
    ``ambiguous``."""
    seg_of = np.empty(len(order), np.int64)
    for k, seg in enumerate(segs):
        seg_of[order[seg]] = k
    st, sh = out["status"], out["shot"]
    on = np.flatnonzero((st == "matched") & (sh >= 0))
    on = on[np.argsort(out["rank"][on], kind="stable")]
    first: dict[int, int] = {}
    again = np.zeros(len(st), bool)
    for i in on:
        s = int(sh[i])
        if s not in first:
            first[s] = int(i)
        elif seg_of[i] != seg_of[first[s]]:
            again[i] = True
        else:  # twice in one segment: the later match is no re-flight, and in doubt
            st[i] = "ambiguous"
            out["note"][i].append("its shot is matched by an earlier image of the same sortie")
    # a shot that an image in doubt in another segment was aligned to is in doubt here too
    for i in np.flatnonzero(st == "ambiguous"):
        for cand in {int(res_all[i]), int(alias_all[i])} - {-1}:
            j = first.get(cand)
            if j is not None and seg_of[j] != seg_of[i] and st[j] == "matched" and not again[j]:
                st[j] = "ambiguous"
                out["note"][j].append("another sortie's image in doubt may be this shot")
    seq = order  # images in sequence order
    flags = again[seq]
    k = 0
    while k < len(seq):
        if not flags[k]:
            k += 1
            continue
        e = k
        while e + 1 < len(seq) and (flags[e + 1] or st[seq[e + 1]] != "matched"):
            e += 1
        run = [int(i) for i in seq[k:e + 1] if again[i]]
        if len(run) >= min_run:
            for i in run:
                st[i] = "reflight"
                out["note"][i].append("the shot was flown again in a later sortie")
        else:
            for i in run:
                j = first[int(sh[i])]
                for x in (i, j):
                    st[x] = "ambiguous"
                    out["note"][x].append("matched to a shot that another sortie's image also matches")
        k = e + 1


def _resolve_duplicates(out: dict, dist: np.ndarray) -> None:
    """Several images on one shot: the closest stays matched, the others are duplicates."""
    st = out["status"]
    on = np.flatnonzero(np.isin(st, ("matched", "duplicate")) & (out["shot"] >= 0))
    if on.size < 2:
        return
    o = on[np.lexsort((out["rank"][on], np.nan_to_num(dist[on], nan=np.inf), out["shot"][on]))]
    firsts = np.r_[True, out["shot"][o][1:] != out["shot"][o][:-1]]
    st[o[firsts]] = "matched"
    st[o[~firsts]] = "duplicate"


def _stats(prefix: str, v: np.ndarray) -> dict[str, float]:
    v = v[np.isfinite(v)]
    if not v.size:
        return {f"{prefix}_{s}_m": np.nan for s in ("mean", "median", "p95", "max")}
    return {f"{prefix}_mean_m": float(v.mean()), f"{prefix}_median_m": float(np.median(v)),
            f"{prefix}_p95_m": float(np.percentile(v, 95)), f"{prefix}_max_m": float(v.max())}
