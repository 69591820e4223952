"""The alignment of one flown segment (images between two battery changes) to the planned
shots: a hidden Markov model solved by forward-backward, so every match comes with its
posterior probability -- the confidence the join flags doubt with.

States. After image ``i`` the aircraft has last taken planned shot ``j`` with image ``k``
(``k == i``: image ``i`` is that shot; ``k < i``: image ``i`` is an extra -- a second
shot at a waypoint or a stray on a leg). A match may skip planned shots (the camera did
not fire), start anywhere (the first match of the segment, or after extras), jump
forward (a re-synchronisation) or cross into another planned sortie (a waypoint flown
after a battery change).

Evidence of a step from (``jp``, image ``k``) to (``j``, image ``i``):

* the gimbal pitch of ``i`` against the planned pitch of ``j``;
* the flown-minus-planned offsets ``e_i = p_i - q_j`` and ``e_k`` as a drifting receiver
  error: ``e_i - phi e_k`` (``phi`` the drift's decay over ``t_i - t_k``) is white noise
  plus the drift's innovation, with a heavy tail for the steps a receiver error takes
  (a mixture with a step of ``step_sd_m``), horizontal and vertical apart;
* the time between the images against the planned flight time between the shots
  (:func:`heritage_survey.plan.clock.planned_times`, scaled), with both readings of
  skipped shots (they took their time, or none), and a broad tail for pauses;
* the change of relative (barometric) altitude against the planned change of height.

Forward-backward in log space with a pruned beam gives every image's posterior over
"shot ``j``" and "extra"; the log-likelihood of the segment compares hypotheses (a
constant offset of the whole flight, see :mod:`heritage_survey.flown.bias`).

Private to :mod:`heritage_survey.flown`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

_LOG2PI = math.log(2.0 * math.pi)


@dataclass(frozen=True)
class PlanArrays:
    """The planned photo shots in flight order, as arrays."""

    q: np.ndarray         # (M, 3) positions
    pitch: np.ndarray     # (M,) planned gimbal pitch, degrees
    pitch_tol: np.ndarray  # (M,) pitch gate, degrees
    sortie: np.ndarray    # (M,) planned sortie
    t_plan: np.ndarray    # (M,) planned time from the sortie's start, s
    tree: cKDTree         # over q


@dataclass(frozen=True)
class Noise:
    """The receiver error model (per axis, metres) and the step tail."""

    white_h: float
    white_v: float
    drift_h: float
    drift_v: float
    tau_s: float
    abs_h: float        # sd of the offset at a start or jump
    abs_v: float
    step_sd_m: float = 2.5
    step_every_s: float = 180.0
    tau_v_s: float | None = None  # the vertical drift's correlation time (None: tau_s)
    pitch_sd_deg: float = 1.0
    rel_sd_m: float = 0.3


@dataclass(frozen=True)
class Clock:
    """Image intervals against planned flight times: dt ~ scale * dT, sd sqrt(sd0^2 + (rel dT)^2)."""

    scale: float
    sd0_s: float
    rel: float
    photo_s: float       # one photo's planned time (a missed shot that took no time is this much shorter)
    p_out: float = 0.03  # pauses, wind: a broad component, late by an exponential of mean ``late_s``
    out_sd_s: float = 120.0
    late_s: float = 600.0


@dataclass(frozen=True)
class Costs:
    """Log-probabilities of the discrete events."""

    miss: float      # a skipped planned shot
    extra: float     # an image that is no planned shot
    start: float     # a start (first match, or after extras)
    jump: float      # a jump beyond the skip and back windows
    switch: float    # a step into another planned sortie
    max_skip: int
    beam: int
    prune: float = 150.0
    back: float = -8.0   # a step back by at most ``max_back`` shots (waypoints flown in swapped order)
    max_back: int = 6


@dataclass(frozen=True)
class Posterior:
    """The result of one segment."""

    shot: np.ndarray        # (n,) most probable shot, -1 for extra
    prob: np.ndarray        # (n,) its posterior probability (of being that shot, or extra)
    top: list               # per image: [(shot, prob), ...] the best three shot hypotheses
    log_likelihood: float


def _lognorm(r2_h: np.ndarray, r2_v: np.ndarray, sh: np.ndarray | float, sv: np.ndarray | float) -> np.ndarray:
    """log N of a 3D residual with per-axis sd ``sh`` (x, y) and ``sv`` (z), from its squares."""
    return -0.5 * (r2_h / sh ** 2 + r2_v / sv ** 2) - np.log(sh * sh * sv) - 1.5 * _LOG2PI


def _lognorm1(r: np.ndarray, s: np.ndarray | float) -> np.ndarray:
    return -0.5 * (r / s) ** 2 - np.log(s) - 0.5 * _LOG2PI


def _logmix(a: np.ndarray, b: np.ndarray, p: np.ndarray | float) -> np.ndarray:
    """log((1 - p) e^a + p e^b)."""
    return np.logaddexp(np.log1p(-p) + a, np.log(p) + b)


def _group_logsumexp(keys: np.ndarray, vals: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unique keys, the log-sum-exp of the values of each, and each value's group."""
    uk, inv = np.unique(keys, return_inverse=True)
    m = np.full(uk.size, -np.inf)
    np.maximum.at(m, inv, vals)
    s = np.zeros(uk.size)
    np.add.at(s, inv, np.exp(vals - m[inv]))
    return uk, m + np.log(s), inv


class _Segment:
    """Evidence terms of one segment's images against the plan."""

    def __init__(self, p: np.ndarray, pitch: np.ndarray, t: np.ndarray, rel: np.ndarray, plan: PlanArrays,
                 noise: Noise, clock: Clock | None, gate_m: float, candidates: bool = True) -> None:
        self.p, self.pitch, self.t, self.rel = p, pitch, t, rel
        self.plan, self.noise, self.clock, self.gate_m = plan, noise, clock, gate_m
        n = len(p)
        self.placed = np.isfinite(p).all(axis=1)
        self.cand: list[np.ndarray] = [np.zeros(0, np.int64)] * n
        if candidates and self.placed.any():
            idx = np.flatnonzero(self.placed)
            lists = plan.tree.query_ball_point(p[idx], r=gate_m)
            for i, c in zip(idx, lists):
                c = np.asarray(sorted(c), dtype=np.int64)
                if c.size and math.isfinite(pitch[i]):
                    c = c[np.abs(plan.pitch[c] - pitch[i]) <= plan.pitch_tol[c]]
                self.cand[i] = c

    def extra(self, i: int, J: np.ndarray, K: np.ndarray) -> np.ndarray:
        """log-density of image ``i``'s readings as an extra after the parents (shot J by
        image K): a second shot of J (beside image K, at its pitch) or a stray shot
        anywhere near the path, with the broad time and height densities that stand for
        the match's time and altitude terms."""
        nz = self.noise
        out = np.zeros(J.shape)
        if not self.placed[i]:
            return out
        wide = self.gate_m / 2.0
        pitch_u = -math.log(120.0) if math.isfinite(self.pitch[i]) else 0.0
        stray = np.full(J.shape, -3.0 * math.log(wide) - 1.5 * _LOG2PI + pitch_u)
        on = (K >= 0) & (J >= 0)
        if on.any():
            kk = K[on]
            okk = self.placed[kk]
            d = self.p[i] - np.where(okk[:, None], self.p[np.maximum(kk, 0)], np.nan)
            sh = math.sqrt(2.0 * nz.white_h ** 2 + 0.3 ** 2)
            sv = math.sqrt(2.0 * nz.white_v ** 2 + 0.3 ** 2)
            dup = _lognorm(d[:, 0] ** 2 + d[:, 1] ** 2, d[:, 2] ** 2, sh, sv)
            if math.isfinite(self.pitch[i]):
                dup = dup + _lognorm1(self.pitch[i] - self.plan.pitch[J[on]], nz.pitch_sd_deg)
            dup = np.where(np.isfinite(dup), dup, -np.inf)
            out[on] = np.logaddexp(math.log(0.5) + dup, math.log(0.5) + stray[on])
            out[~on] = stray[~on]
        else:
            out[:] = stray
        if self.clock is not None and math.isfinite(self.t[i]):
            out += -math.log(self.clock.out_sd_s)
        if math.isfinite(self.rel[i]):
            out += _lognorm1(0.0, 3.0)
        return out

    def emission(self, i: int, jj: np.ndarray) -> np.ndarray:
        """log-likelihood of the pitch of image ``i`` on shots ``jj``."""
        if not math.isfinite(self.pitch[i]):
            return np.zeros(jj.shape)
        return _lognorm1(self.pitch[i] - self.plan.pitch[jj], self.noise.pitch_sd_deg)

    def absolute(self, i: int, jj: np.ndarray) -> np.ndarray:
        """log-likelihood of the offset p_i - q_j at a start or a jump (broad)."""
        nz = self.noise
        r = self.p[i] - self.plan.q[jj]
        a = _lognorm(r[:, 0] ** 2 + r[:, 1] ** 2, r[:, 2] ** 2, nz.abs_h, nz.abs_v)
        b = _lognorm(r[:, 0] ** 2 + r[:, 1] ** 2, r[:, 2] ** 2, 3 * nz.abs_h, 3 * nz.abs_v)
        return _logmix(a, b, 0.05)

    def step(self, i: int | np.ndarray, jj: np.ndarray, jp: np.ndarray, kp: np.ndarray, switch: float) -> np.ndarray:
        """log-likelihood of the steps (shot jp, image kp) -> (shot jj, image i); kp >= 0;
        ``i`` one image or one per step."""
        nz, plan = self.noise, self.plan
        ii = np.broadcast_to(np.asarray(i), jj.shape)
        out = np.zeros(jj.shape)
        # drift of the offsets
        dt = self.t[ii] - self.t[kp]
        dt = np.where(np.isfinite(dt), np.abs(dt), 3.0)
        phi = np.exp(-dt / nz.tau_s)
        phv = np.exp(-dt / (nz.tau_v_s or nz.tau_s))
        ok = self.placed[kp] & self.placed[ii]
        if ok.any():
            e_i = self.p[ii[ok]] - plan.q[jj[ok]]
            e_k = self.p[kp[ok]] - plan.q[jp[ok]]
            ph, pv = phi[ok], phv[ok]
            r = e_i - np.column_stack([ph, ph, pv]) * e_k
            sh = np.sqrt(nz.white_h ** 2 * (1 + ph * ph) + nz.drift_h ** 2 * (1 - ph * ph))
            sv = np.sqrt(nz.white_v ** 2 * (1 + pv * pv) + nz.drift_v ** 2 * (1 - pv * pv))
            r2h, r2v = r[:, 0] ** 2 + r[:, 1] ** 2, r[:, 2] ** 2
            p_step = np.clip(1.0 - np.exp(-dt[ok] / nz.step_every_s), 1e-4, 0.5)
            big = _lognorm(r2h, r2v, np.hypot(sh, nz.step_sd_m), np.hypot(sv, nz.step_sd_m))
            out[ok] += _logmix(_lognorm(r2h, r2v, sh, sv), big, p_step)
        # time against the plan
        ck = self.clock
        same = plan.sortie[jj] == plan.sortie[jp]
        out[~same] += switch
        if ck is not None:
            on = same & np.isfinite(self.t[kp]) & np.isfinite(self.t[ii])
            if on.any():
                dti = self.t[ii[on]] - self.t[kp[on]]
                dT = plan.t_plan[jj[on]] - plan.t_plan[jp[on]]
                skipped = (jj[on] - jp[on] - 1).astype(float)
                sd = np.sqrt(ck.sd0_s ** 2 + (ck.rel * ck.scale * np.abs(dT)) ** 2)
                a = _lognorm1(dti - ck.scale * dT, sd)
                b = _lognorm1(dti - ck.scale * (dT - skipped * ck.photo_s), sd)
                lt = np.where(skipped > 0, np.logaddexp(a, b) - math.log(2.0), a)
                r = dti - ck.scale * dT
                wide = np.where(r > 0, -math.log(2.0 * ck.late_s) - r / ck.late_s,
                                _lognorm1(r, ck.out_sd_s) - math.log(2.0) + math.log(ck.out_sd_s * math.sqrt(2 * math.pi)
                                                                                     / (2.0 * ck.late_s)))
                out[on] += _logmix(lt, wide, ck.p_out)
        # relative altitude
        on = np.isfinite(self.rel[kp]) & np.isfinite(self.rel[ii])
        if on.any():
            r = (self.rel[ii[on]] - self.rel[kp[on]]) - (plan.q[jj[on], 2] - plan.q[jp[on], 2])
            out[on] += _logmix(_lognorm1(r, nz.rel_sd_m), _lognorm1(r, 3.0), 0.02)
        return out


def align_segment(p: np.ndarray, pitch: np.ndarray, t: np.ndarray, rel: np.ndarray, plan: PlanArrays,
                  noise: Noise, clock: Clock | None, costs: Costs, gate_m: float) -> Posterior:
    """Forward-backward over one segment's images (in time order); see the module."""
    seg = _Segment(p, pitch, t, rel, plan, noise, clock, gate_m)
    n, M, S = len(p), len(plan.q), costs.max_skip
    # parent states: shot J, last matched image K, forward log-probability A
    J = np.array([-1], np.int64)
    K = np.array([-1], np.int64)
    A = np.zeros(1)
    states: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    edges: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    steps = np.arange(1, S + 2)
    for i in range(n):
        cand = seg.cand[i]
        e_par, e_j, e_lp = [], [], []
        if cand.size:
            # steps from matched parents, within the skip window
            mp = np.flatnonzero(J >= 0)
            if mp.size:
                jj = (J[mp, None] + steps[None, :]).ravel()
                par = np.repeat(mp, steps.size)
                keep = (jj < M)
                jj, par = jj[keep], par[keep]
                pos = np.searchsorted(cand, jj)
                inside = (pos < cand.size) & (cand[np.minimum(pos, cand.size - 1)] == jj)
                jj, par = jj[inside], par[inside]
                if jj.size:
                    lp = ((jj - J[par] - 1) * costs.miss + seg.emission(i, jj)
                          + seg.step(i, jj, J[par], K[par], costs.switch))
                    e_par.append(par), e_j.append(jj), e_lp.append(lp)
                # a step back (two waypoints flown in swapped order), within the sortie
                bj = (J[mp, None] - np.arange(1, costs.max_back + 1)[None, :]).ravel()
                bpar = np.repeat(mp, costs.max_back)
                keep = bj >= 0
                bj, bpar = bj[keep], bpar[keep]
                pos = np.searchsorted(cand, bj)
                inside = (pos < cand.size) & (cand[np.minimum(pos, cand.size - 1)] == bj)
                bj, bpar = bj[inside], bpar[inside]
                inside = plan.sortie[bj] == plan.sortie[J[bpar]]
                bj, bpar = bj[inside], bpar[inside]
                if bj.size:
                    e_par.append(bpar), e_j.append(bj)
                    e_lp.append(costs.back + seg.emission(i, bj) + seg.step(i, bj, J[bpar], K[bpar], costs.switch))
                # a jump beyond the windows, from the best matched parent: forward (a
                # re-synchronisation), or back into another sortie (the last waypoint of one
                # flown after a battery change, sorties flown out of order), never back into
                # the part of its own sortie already flown
                b = mp[int(np.argmax(A[mp]))]
                far = cand[(cand > J[b] + S + 1)
                           | ((cand < J[b] - costs.max_back) & (plan.sortie[cand] != plan.sortie[J[b]]))]
                if far.size:
                    e_par.append(np.full(far.size, b)), e_j.append(far)
                    e_lp.append(costs.jump + seg.emission(i, far) + seg.absolute(i, far))
            # starts from the unmatched parent(s)
            up = np.flatnonzero(J < 0)
            for u in up:
                e_par.append(np.full(cand.size, u)), e_j.append(cand)
                e_lp.append(costs.start + seg.emission(i, cand) + seg.absolute(i, cand))
        par_m = np.concatenate(e_par) if e_par else np.zeros(0, np.int64)
        j_m = np.concatenate(e_j) if e_j else np.zeros(0, np.int64)
        lp_m = np.concatenate(e_lp) if e_lp else np.zeros(0)
        # extras keep their parent's state
        par_x = np.arange(len(J))
        lp_x = costs.extra + seg.extra(i, J, K)
        # child keys: matched (j, i) or extra (J, K) of the parent
        ck_j = np.concatenate([j_m, J[par_x]])
        ck_k = np.concatenate([np.full(j_m.size, i), K[par_x]])
        par = np.concatenate([par_m, par_x])
        lp = np.concatenate([lp_m, lp_x])
        val = A[par] + lp
        fin = np.isfinite(val)
        ck_j, ck_k, par, lp, val = ck_j[fin], ck_k[fin], par[fin], lp[fin], val[fin]
        key = (ck_j + 1) * (n + 1) + (ck_k + 1)
        uk, alpha, inv = _group_logsumexp(key, val)
        cj, ckk = uk // (n + 1) - 1, uk % (n + 1) - 1
        # prune: within `prune` of the best, at most `beam` (half kept for matches of i)
        keep = alpha >= alpha.max() - costs.prune
        if keep.sum() > costs.beam:
            idx = np.flatnonzero(keep)
            mt = ckk[idx] == i
            half = costs.beam // 2
            a_m, a_x = idx[mt], idx[~mt]
            n_m = min(a_m.size, max(half, costs.beam - a_x.size))
            n_x = min(a_x.size, costs.beam - n_m)
            pick = []
            for grp, kk in ((a_m, n_m), (a_x, n_x)):
                if kk:
                    pick.append(grp[np.argpartition(-alpha[grp], kk - 1)[:kk]] if kk < grp.size else grp)
            keep = np.zeros(uk.size, bool)
            keep[np.concatenate(pick)] = True
        new_index = np.full(uk.size, -1, np.int64)
        new_index[keep] = np.arange(int(keep.sum()))
        child = new_index[inv]
        on = child >= 0
        edges.append((par[on], child[on], lp[on]))
        J, K, A = cj[keep], ckk[keep], alpha[keep]
        states.append((J, K, A))
    log_z = float(np.logaddexp.reduce(A)) if A.size else -np.inf
    # backward, tracing the path of the strongest edges back from the likeliest end state
    beta = np.zeros(len(states[-1][0])) if n else np.zeros(0)
    shot = np.full(n, -1, np.int64)
    prob = np.zeros(n)
    top: list = [[] for _ in range(n)]
    cur = int(np.argmax(states[-1][2])) if n else -1
    for i in range(n - 1, -1, -1):
        Ji, Ki, Ai = states[i]
        pm = np.exp(Ai + beta - log_z)
        m = Ki == i
        if m.any():
            order = np.argsort(-pm[m])
            js, ps = Ji[m][order], pm[m][order]
            top[i] = [(int(a), float(b)) for a, b in zip(js[:3], ps[:3])]
        if Ki[cur] == i:  # the path matches image i to shot Ji[cur]: its marginal is the confidence
            shot[i] = int(Ji[cur])
            prob[i] = float(pm[m & (Ji == Ji[cur])].sum())
        else:
            prob[i] = float(pm[~m].sum())
        if i:
            par, child, lp = edges[i]
            Ap = states[i - 1][2]
            into = np.flatnonzero(child == cur)
            cur = int(par[into[np.argmax(Ap[par[into]] + lp[into])]]) if into.size else int(np.argmax(Ap))
            vals = lp + beta[child]
            nb = np.full(len(Ap), -np.inf)
            if par.size:
                mx = np.full(nb.size, -np.inf)
                np.maximum.at(mx, par, vals)
                s = np.zeros(nb.size)
                fin = np.isfinite(mx[par])
                np.add.at(s, par[fin], np.exp(vals[fin] - mx[par][fin]))
                with np.errstate(divide="ignore"):
                    nb = np.where(s > 0, mx + np.log(s), -np.inf)
            beta = nb
    return Posterior(shot, prob, top, log_z)


def path_log_likelihood(p: np.ndarray, pitch: np.ndarray, t: np.ndarray, rel: np.ndarray, plan: PlanArrays,
                        noise: Noise, clock: Clock | None, costs: Costs, shots: np.ndarray, gate_m: float) -> float:
    """The log-likelihood of one given assignment of a segment's images (``shots``, -1
    for an extra): the same terms as the alignment's steps, for comparing an alignment with
    its aliases (the same path shifted along its line, or onto the next line). A shot
    taken twice, or a pitch the shot does not have, costs an extra and more; a step back
    in flight order costs a jump."""
    seg = _Segment(p, pitch, t, rel, plan, noise, clock, gate_m, candidates=False)
    m = np.flatnonzero(shots >= 0)
    if not m.size:
        return 0.0
    js = shots[m]
    bad = costs.extra - 10.0
    ok_pitch = ~np.isfinite(pitch[m]) | (np.abs(pitch[m] - plan.pitch[js]) <= plan.pitch_tol[js])
    total = float((~ok_pitch).sum()) * bad
    total += costs.start + float(seg.emission(m[0], js[:1])[0] + seg.absolute(m[0], js[:1])[0])
    if m.size > 1:
        i, k, j, jp = m[1:], m[:-1], js[1:], js[:-1]
        pe = np.where(np.isfinite(pitch[i]), _lognorm1(pitch[i] - plan.pitch[j], noise.pitch_sd_deg), 0.0)
        total += float(pe.sum() + seg.step(i, j, jp, k, costs.switch).sum())
        d = j - jp - 1
        total += float(np.where((d >= 0) & (d <= costs.max_skip), d * costs.miss,
                                np.where((d < 0) & (d >= -costs.max_back - 1), costs.back, costs.jump)).sum())
    _, counts = np.unique(js, return_counts=True)
    total += float((counts - 1).sum()) * bad
    # the images left out, each an extra after the last match before it (as the alignment scores them)
    x = np.flatnonzero(shots < 0)
    if x.size:
        prev = np.searchsorted(m, x) - 1
        K = np.where(prev >= 0, m[np.maximum(prev, 0)], -1)
        J = np.where(prev >= 0, js[np.maximum(prev, 0)], -1)
        for i, jj_, kk_ in zip(x, J, K):
            total += costs.extra + float(seg.extra(int(i), np.array([jj_]), np.array([kk_]))[0])
    return total
