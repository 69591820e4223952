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
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
from scipy.ndimage import median_filter
from scipy.spatial import cKDTree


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
    key = np.where(np.isfinite(ts), ts, np.inf)
    return np.lexsort((images["image_name"].astype(str).to_numpy(), path, key)), ts


@dataclass(frozen=True)
class _TimeModel:
    """Image time differences against planned flight times: dt ~ scale * dT, with sd
    sqrt(sd0_s^2 + (rel * dT)^2); the cost of one step is capped at ``cap``."""

    scale: float
    sd0_s: float
    rel: float
    cap: float
    gap_s: float


def _time_cost(tm: _TimeModel, t: np.ndarray, i: int, jj: np.ndarray, jp: np.ndarray, kp: np.ndarray,
               plan: _Plan) -> np.ndarray:
    """Time cost of the steps (image kp, shot jp) -> (image i, shot jj); 0 where undefined."""
    c = np.zeros(jj.shape)
    on = (jp >= 0) & (kp >= 0)
    if not on.any() or not math.isfinite(t[i]):
        return c
    jo, po, ko = jj[on], jp[on], kp[on]
    dt = t[i] - t[ko]
    same = plan.sortie[jo] == plan.sortie[po]
    dT = plan.t_plan[jo] - plan.t_plan[po]
    var = tm.sd0_s ** 2 + (tm.rel * dT) ** 2
    r = dt - tm.scale * dT
    ct = np.where(same, 0.5 * r * r / var + 0.5 * np.log(var / tm.sd0_s ** 2), np.where(dt > tm.gap_s, 0.0, tm.cap))
    # late (a pause, wind) is capped; early (faster than the plan can be flown) barely
    ct = np.where(np.isfinite(dt), np.minimum(ct, np.where(r > 0, tm.cap, 10.0 * tm.cap)), 0.0)
    c[on] = ct
    return c


def _align(p: np.ndarray, pitch: np.ndarray, t: np.ndarray, plan: _Plan, params: JoinParams,
           sd_a: float, sd_d: float, gate_m: float, rel_sd: float, tm: _TimeModel | None,
           markov: bool = False) -> np.ndarray:
    """Monotone alignment of images (sequence order) to planned shots (flight order):
    beam-searched Viterbi; returns the shot index per image (-1 = extra).

    A step from the image last matched (k, shot jp) to image i on shot j costs the skipped
    shots, the pitch and position misfit of i on j, the misfit of the displacement p_i - p_k
    against q_j - q_jp (drift is slow) and, with a time model ``tm``, the misfit of the time
    t_i - t_k against the planned flight time from jp to j (capped at ``tm.cap``, free across
    a battery change: a planned sortie change matched by an image gap over ``gap_s``).

    ``markov``: the flown-minus-planned offsets e are scored as the first-order
    Gauss-Markov process the drift is -- e_i against phi * e_k (phi = exp(-dt / drift
    time), variance rel_sd^2 + sd_d^2 (1 - phi^2)), the absolute offset only at the first
    match (sd ``sd_a``) -- instead of each image's absolute offset independently, which
    over-counts the evidence of correlated errors: a drift of about one station spacing
    over minutes would otherwise make a one-station shift look better. Else (offsets
    already removed): each image's offset at sd ``sd_a`` plus e_i - e_k."""
    n, M, S = len(p), len(plan.q), params.max_skip
    q, qp = plan.q, plan.pitch
    sp = plan.wp_pitch_tol_deg[plan.shot_wp] / 3.0
    ptol = plan.wp_pitch_tol_deg[plan.shot_wp]
    miss_c, extra_c, jump_c = -math.log(params.miss_rate), -math.log(params.extra_rate) + 3.0, 25.0
    w2 = rel_sd ** 2  # per-axis variance of the displacement error between close-in-time images
    tree = cKDTree(q)
    pv = np.isfinite(p).all(axis=1)
    cand: list[np.ndarray] = [np.zeros(0, np.int64)] * n
    if pv.any():
        kk = min(16, M)
        dd, ii = tree.query(p[pv], k=kk, distance_upper_bound=gate_m)
        ii = np.asarray(ii).reshape(-1, kk)
        for r, i in enumerate(np.flatnonzero(pv)):
            c = ii[r]
            cand[i] = c[c < M]

    def emis(i: int, jj: np.ndarray, absolute: bool = True) -> np.ndarray:
        if math.isfinite(pitch[i]):
            dpt = pitch[i] - qp[jj]
            c = 0.5 * (dpt / sp[jj]) ** 2
            c[np.abs(dpt) > ptol[jj]] = np.inf
        else:
            c = np.ones(jj.shape)
        if not pv[i]:  # an image that cannot be placed is never matched by sequence alone
            return np.full(jj.shape, np.inf)
        dv = np.linalg.norm(p[i] - q[jj], axis=-1)
        if absolute:
            c = c + 0.5 * (dv / sd_a) ** 2
        c[dv > gate_m] = np.inf
        return c

    J = np.array([-1], np.int64)
    Kl = np.array([-1], np.int64)
    C = np.zeros(1)
    steps = np.arange(S + 1)
    hist_j, hist_par = [], []
    for i in range(n):
        jj = J[:, None] + 1 + steps[None, :]
        par = np.repeat(np.arange(len(J)), S + 1).reshape(jj.shape)
        keep = jj < M
        jj, par = jj[keep], par[keep]
        cost = C[par] + (jj - J[par] - 1) * miss_c + emis(i, jj, not markov)
        jp, kp = J[par], Kl[par]
        if markov:  # the absolute offset where the step has no placed previous match
            first = ~((jp >= 0) & (kp >= 0) & pv[np.maximum(kp, 0)])
            if first.any() and pv[i]:
                cost[first] += 0.5 * (np.linalg.norm(p[i] - q[jj[first]], axis=-1) / sd_a) ** 2
        if tm is not None:
            cost += _time_cost(tm, t, i, jj, jp, kp, plan)
        has = (jp >= 0) & (kp >= 0) & pv[i]
        if has.any():
            kh = kp[has]
            ok = pv[kh]
            if ok.any():
                hi = np.flatnonzero(has)[ok]
                dt = t[i] - t[kh[ok]]
                dt = np.where(np.isfinite(dt), np.abs(dt), np.inf)
                phi = np.exp(-dt / params.drift_time_s)
                if markov:
                    var = w2 + sd_d ** 2 * (1.0 - phi * phi)
                    rel = (p[i] - q[jj[hi]]) - phi[:, None] * (p[kh[ok]] - q[jp[hi]])
                else:
                    var = w2 + 2.0 * sd_d ** 2 * (1.0 - phi)
                    rel = (p[i] - p[kh[ok]]) - (q[jj[hi]] - q[jp[hi]])
                cost[hi] += 0.5 * (rel * rel).sum(axis=1) / var + 1.5 * np.log(var / w2)
        b = int(np.argmin(C))
        cj = cand[i][cand[i] > J[b]]
        if cj.size:
            jj = np.concatenate([jj, cj])
            par = np.concatenate([par, np.full(cj.size, b)])
            cj_cost = C[b] + jump_c + emis(i, cj)
            if tm is not None:
                cj_cost = cj_cost + _time_cost(tm, t, i, cj, np.full(cj.size, J[b]), np.full(cj.size, Kl[b]), plan)
            cost = np.concatenate([cost, cj_cost])
        # extras keep their state
        jj = np.concatenate([jj, J])
        kk_new = np.concatenate([np.full(len(cost), i), Kl])
        par = np.concatenate([par, np.arange(len(J))])
        cost = np.concatenate([cost, C + extra_c])
        fin = np.isfinite(cost)
        jj, kk_new, par, cost = jj[fin], kk_new[fin], par[fin], cost[fin]
        key = (jj + 1) * (n + 1) + (kk_new + 1)
        o = np.lexsort((cost, key))
        _, first = np.unique(key[o], return_index=True)
        sel = o[first]
        if sel.size > params.beam:  # half the beam for hypotheses matching image i: a step every
            # hypothesis must pay (a pause) must not let "i is extra" crowd them all out
            mt = kk_new[sel] == i
            half = params.beam // 2
            a_m, a_x = sel[mt], sel[~mt]
            n_m = min(a_m.size, max(half, params.beam - a_x.size))
            n_x = min(a_x.size, params.beam - n_m)
            pick = []
            for grp, k in ((a_m, n_m), (a_x, n_x)):
                if k:
                    pick.append(grp[np.argpartition(cost[grp], k - 1)[:k]] if k < grp.size else grp)
            sel = np.concatenate(pick)
        J, Kl, C = jj[sel], kk_new[sel], cost[sel]
        hist_j.append(np.where(Kl == i, J, -1))
        hist_par.append(par[sel])
    res = np.full(n, -1, np.int64)
    s = int(np.argmin(C))
    for i in range(n - 1, -1, -1):
        res[i] = hist_j[i][s]
        s = int(hist_par[i][s])
    return res


def _initial_time_model(ts: np.ndarray, plan: _Plan, params: JoinParams) -> _TimeModel | None:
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
    return _TimeModel(scale, 0.7, 0.03, params.time_cap, params.gap_s)


def _fit_time_model(ts: np.ndarray, a: np.ndarray, plan: _Plan, params: JoinParams, tm: _TimeModel,
                    checks: list) -> _TimeModel | None:
    """The time model refitted on consecutive matches of an alignment: scale (median
    ratio) and spread (MAD of the residuals, at least 0.5 s: times are whole seconds)."""
    mi = np.flatnonzero(a >= 0)
    if mi.size < 11:
        return tm
    j0, j1 = a[mi[:-1]], a[mi[1:]]
    dt = ts[mi[1:]] - ts[mi[:-1]]
    dT = plan.t_plan[j1] - plan.t_plan[j0]
    ok = np.isfinite(dt) & (plan.sortie[j1] == plan.sortie[j0]) & (dT > 0.5) & (dt < params.gap_s)
    if ok.sum() < 10:
        return tm
    scale = float(np.median(dt[ok] / dT[ok]))
    r = dt[ok] - scale * dT[ok]
    sd0 = max(0.5, 1.4826 * float(np.median(np.abs(r - np.median(r)))))
    checks.append(("time model", int(ok.sum()), f"image intervals = {scale:.3f} x planned flight time, "
                   f"residual sd {sd0:.2f} s"))
    return _TimeModel(scale, sd0, 0.02, params.time_cap, params.gap_s)


def _match_sequence(p: np.ndarray, pitch: np.ndarray, t: np.ndarray, order: np.ndarray, plan: _Plan,
                    params: JoinParams, out: dict, checks: list) -> None:
    ps, pits, ts = p[order], pitch[order], t[order]
    tol_m = float(np.median(plan.wp_tol_m))
    if params.gnss_white_sd_m is not None:
        rel_sd = math.sqrt(2.0) * params.gnss_white_sd_m
    else:  # consecutive images closer than the tolerance: mostly shots of one waypoint
        d = np.linalg.norm(np.diff(ps, axis=0), axis=1)
        d = d[np.isfinite(d) & (d < tol_m)]
        rel_sd = float(np.median(d)) / 1.538 if d.size >= 10 else 0.2  # median of a 3D normal's norm
        rel_sd = min(max(rel_sd * 1.25, 0.03), tol_m)  # the cut biases it low
    timed = np.isfinite(ts).sum() >= 0.5 * len(ts)
    if not timed:  # no times: the drift model on the image count instead
        dT = np.diff(plan.t_plan)[plan.sortie[1:] == plan.sortie[:-1]]
        step = float(dT.mean()) if dT.size and dT.mean() > 0 else 1.0
        ts = np.arange(len(ts)) * step
        checks.append(("pseudo times", len(ts), f"most images have no time: {step:.2f} s per image assumed "
                       "for the drift model (in file order)"))
    tm = _initial_time_model(ts, plan, params) if timed else None
    a1 = _align(ps, pits, ts, plan, params, params.gnss_sd_m, params.gnss_sd_m / 2.0, params.max_offset_m, rel_sd,
                tm, markov=True)
    m1 = a1 >= 0
    if tm is not None:
        tm = _fit_time_model(ts, a1, plan, params, tm, checks)
    pc = ps.copy()
    if m1.sum() >= 3:
        r = ps[m1] - plan.q[a1[m1]]
        rv = np.isfinite(r).all(axis=1)
        if rv.sum() >= 3:
            x = np.flatnonzero(m1)[rv]
            sm = median_filter(r[rv], size=(min(params.smooth_window, int(rv.sum())), 1), mode="nearest")
            off = np.column_stack([np.interp(np.arange(len(ps)), x, sm[:, c]) for c in range(3)])
            pc = ps - off
            res = r[rv] - sm
            sd = max(1.4826 * float(np.median(np.abs(res))), 0.03)
            gate = max(8.0 * sd, 2.0 * float(np.median(plan.wp_tol_m)))
            checks.append(("offset removed", int(rv.sum()), f"median flown-planned offset "
                           f"{np.linalg.norm(np.median(sm, axis=0)):.2f} m; residual sd {sd:.3f} m"))
            sd_a = max(2.0 * sd, 0.3 * tol_m)
            if params.gnss_white_sd_m is None:  # displacements between consecutive matches
                mi = np.flatnonzero(m1)
                dr = (ps[mi[1:]] - ps[mi[:-1]]) - (plan.q[a1[mi[1:]]] - plan.q[a1[mi[:-1]]])
                dr = dr[np.isfinite(dr).all(axis=1)]
                if len(dr) >= 10:
                    rel_sd = min(max(1.4826 * float(np.median(np.abs(dr - np.median(dr, axis=0)))), 0.03), tol_m)
            checks.append(("displacement noise", int(m1.sum()), f"sd {rel_sd:.3f} m per axis between "
                           "consecutive images"))
            if tm is not None:  # times anchor the alignment: the drift model again, its size from pass 1
                dsd = float(np.max(1.4826 * np.median(np.abs(r[rv] - np.median(r[rv], axis=0)), axis=0)))
                dsd = min(max(dsd, 2.0 * rel_sd), params.gnss_sd_m)
                checks.append(("drift", int(rv.sum()), f"sd {dsd:.2f} m per axis (largest axis)"))
                a1 = _align(ps, pits, ts, plan, params, dsd, dsd, params.max_offset_m, rel_sd, tm, markov=True)
            else:
                a1 = _align(pc, pits, ts, plan, params, sd_a, sd_a, gate, rel_sd, tm)
    res_all = np.full(len(p), -1, np.int64)
    res_all[order] = a1
    p_corr = np.full_like(p, np.nan)
    p_corr[order] = pc
    out["p_corr"] = p_corr
    out["method"][np.isfinite(p).all(axis=1)] = "sequence"
    m = res_all >= 0
    out["shot"][m] = res_all[m]
    out["wp"][m] = plan.shot_wp[res_all[m]]
    out["status"][m] = "matched"
    nanp = ~np.isfinite(pitch)
    for i in np.flatnonzero(m & nanp):
        out["note"][i].append("no gimbal pitch: shot by sequence")
    # extras: a duplicate of the shot matched just before or after it in time, where the
    # corrected position and the pitch say so; the image the alignment chose stays matched
    ex = np.flatnonzero(~m & np.isfinite(p_corr).all(axis=1))
    rank = out["rank"]
    n = len(p)
    near_shots = [set() for _ in range(n)]
    for i in ex:
        for rr in (rank[i] - 1, rank[i] + 1):
            if 0 <= rr < n and res_all[order[rr]] >= 0:
                near_shots[i].add(int(res_all[order[rr]]))
    if ex.size:
        d, w = plan.tree.query(p_corr[ex], k=1)
        for i, di, wi in zip(ex, d, w):
            if di > plan.wp_tol_m[wi]:
                out["note"][i].append("no planned waypoint within tolerance after offset removal"
                                      if m.any() else f"nothing planned within {params.max_offset_m} m")
                continue
            sh = plan.wp_shots[wi][plan.wp_shots[wi] >= 0]
            dp = np.abs(plan.pitch[sh] - pitch[i]) if np.isfinite(pitch[i]) else np.zeros(sh.size)
            s = int(sh[np.argmin(dp)])
            if dp.min() > plan.wp_pitch_tol_deg[wi]:
                out["note"][i].append(f"pitch {pitch[i]:.1f} deg fits no shot of {plan.wp_ids[wi]}")
            elif s in near_shots[i]:
                out["shot"][i], out["wp"][i], out["status"][i] = s, wi, "duplicate"
            else:
                out["note"][i].append(f"near planned shot {plan.shots['shot_id'].iloc[s]} but out of sequence")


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
