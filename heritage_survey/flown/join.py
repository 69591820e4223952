"""Flown images <-> planned shots: which image is which planned exposure.

:func:`join_flown` places every image in the plan's local frame and matches it to a
planned shot of the stations table. Two methods, chosen per flight (``JoinParams.method``):

``position``
    For positions good to a few centimetres (RTK fixed). Each image goes to the nearest
    planned waypoint (scipy ``cKDTree``) within the position tolerance, and within that
    waypoint to the shot whose planned gimbal pitch is nearest, within the pitch tolerance.
    Tolerances come from the plan: half the station spacing (half the smallest distance
    between distinct neighbouring waypoints of one line) and half the tilt between a
    station's shots. Two waypoints within tolerance at distances too close to call make
    the image ``ambiguous``; two images on one shot leave the closer one ``matched`` and
    the other ``duplicate``. An image with no waypoint within tolerance is ``unmatched``.
``sequence``
    For plain GNSS (a metre or two of drifting error against a 2 m station spacing),
    where a position alone cannot say which station an image shows. The images in time
    order are cut into segments at the battery changes (image gaps over ``gap_s``) and
    each segment is aligned on its own to the planned shots in flight order, so an error
    cannot cascade through the job: a hidden Markov model (:mod:`~heritage_survey.flown.hmm`)
    whose states are "image i is planned shot j" and "image i is an extra", solved by
    forward-backward. A step scores the pitch, the change of the flown-minus-planned
    offset as a drifting receiver error with a heavy tail for its steps (horizontal and
    vertical apart), the time between the images against the planned flight time
    between the shots (:func:`heritage_survey.plan.clock.planned_times`, scaled, with
    missed shots read both as taking their time and as taking none, and a broad tail for
    pauses), and the change of relative altitude against the planned change of height.
    A segment may start anywhere in the plan (sorties flown out of order, a ring flown
    again), skip shots, jump forward, or step into another sortie (the last waypoint
    flown after a battery change). A constant offset of the whole flight (a wrong
    take-off height, a base station on the wrong point) is estimated first
    (:mod:`~heritage_survey.flown.bias`) and removed from every pass; then the receiver
    and time models are refitted on the sure matches and the segments aligned again.
    Every image gets the posterior probability of its match (``match_confidence``); below
    ``min_confidence`` it is ``ambiguous`` and ``match_note`` lists its candidates with
    their probabilities. Two images in a row on one waypoint share the posterior of its
    shot: the likelier is matched, the other is its ``duplicate``. Images the alignment
    leaves out are duplicates of a neighbour, or -- where exactly one missing shot fits
    them once the offset is removed -- that shot flown out of order (``matched``, noted);
    a shot matched again in a later segment makes that image a ``reflight``.

``auto`` (the default) uses ``position`` when the images' median distance to their
nearest waypoint is under ``position_grade`` times the tolerance, else ``sequence``.

Heights. An image's local position comes from ``frame.from_wgs84(lon, lat, h)`` with ``h``
its stated ellipsoidal height (``h_ellps_m``, or ``abs_alt_m`` when ``alt_ref`` says
"ellipsoid"), or -- where the file states none and ``JoinParams.takeoff_h_ellps_m`` is
given -- ``takeoff_h_ellps_m + rel_alt_m``. Sea-level altitudes are used only with
``use_egm96=True`` (through the geoid grid). Column ``height_source`` says which height
each image used; a flight mixing them is reported (and logged as a warning).

Doubt is flagged, never hidden: a match below ``min_confidence`` is ``ambiguous`` with
its candidates listed; images from another site come back ``unmatched``; duplicate
names, times out of order, missing pitch and mixed cameras are noted per image
(``match_note``), counted in ``JoinResult.checks`` and never raise.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Literal

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from .bias import constant_offset
from .hmm import PlanArrays
from .sequence import (_col, _match_sequence, _plan_arrays, _resolve_duplicates, _sequence_order, _stats,
                       _white_noise)
from .._checks import integer, number, positive, require
from ..errors import ParameterError, TableError
from ..frame import LocalFrame
from ..plan.route import RouteParams
from ..plan.clock import flight_order, planned_times
from ..tables import IMAGES, STATIONS, TableSchema, validate

__all__ = ["JoinParams", "JoinResult", "join_flown", "MATCH_STATUSES", "plan_tolerances"]

log = logging.getLogger(__name__)

#: Values of ``match_status``.
MATCH_STATUSES = ("matched", "ambiguous", "unmatched", "duplicate", "reflight")
_IMAGES_ANY = TableSchema(IMAGES.name, IMAGES.columns, unique=())  # duplicate names are reported, not refused
_SINGLE_SHOT_PITCH_TOL_DEG = 15.0


@dataclass(frozen=True)
class JoinParams:
    """How :func:`join_flown` matches.

    Parameters
    ----------
    method
        ``"auto"``, ``"position"`` or ``"sequence"`` (see the module).
    position_tolerance_m, pitch_tolerance_deg
        Override the tolerances derived from the plan (None: from the plan).
    ambiguity_fraction
        Two waypoints within tolerance whose distances differ by less than this fraction
        of the tolerance are too close to call.
    takeoff_h_ellps_m
        Ellipsoidal height of the take-off point: lets ``rel_alt_m`` place images whose
        file states no ellipsoidal height.
    height
        ``"auto"`` (stated ellipsoidal height, else take-off + relative), ``"ellipsoidal"``
        or ``"takeoff"`` (only that one; images without it are not placed).
    use_egm96
        Take sea-level altitudes as EGM96 heights (needs the geoid grid); off by default,
        since a camera's "sea level" is whatever its receiver took it to be.
    position_grade
        ``auto`` picks ``position`` when the median nearest-waypoint distance is below this
        fraction of the position tolerance.
    gnss_sd_m, gnss_white_sd_m, drift_time_s
        Sequence method: prior per-axis sd of the position error, its shot-to-shot part
        (None: estimated from the images, from the displacements between consecutive
        images, then from the first alignment), and the drift's correlation time.
    max_offset_m
        Sequence method: an image farther than this from every planned shot is not matched.
    miss_rate, extra_rate
        Sequence method: prior rates of missed and extra shots (gap costs).
    max_skip
        Sequence method: most planned shots skipped between two consecutive matches
        (longer gaps re-synchronise through a position jump).
    beam
        Sequence method: alignment hypotheses kept per image.
    smooth_window
        Sequence method: matched images in the running median of the offset.
    use_times
        Sequence method: score the time between images against the planned flight time
        between their shots (scale and spread estimated from the images).
    route
        Speeds and times of the flight-time estimate (default ``RouteParams`` defaults).
    gap_s
        Sequence method: an image gap longer than this can be a battery change (a planned
        sortie change costs nothing there).
    min_confidence
        A match whose posterior probability (sequence) or likelihood share among the
        waypoints within tolerance (position) is below this is ``ambiguous``, with its
        candidates in ``match_note``.
    alias_margin
        Sequence method: a segment whose alignment beats the same path shifted along its
        line (one to three stations) or onto the next line by fewer log-likelihood units
        than this is in doubt: its matches are ``ambiguous``.
    offset_margin
        A constant offset of the whole flight (a wrong take-off height, a base station on
        the wrong point) is removed when it explains the flight better than none by this
        many log-likelihood units.
    """

    method: Literal["auto", "position", "sequence"] = "auto"
    position_tolerance_m: float | None = None
    pitch_tolerance_deg: float | None = None
    ambiguity_fraction: float = 0.2
    takeoff_h_ellps_m: float | None = None
    height: Literal["auto", "ellipsoidal", "takeoff"] = "auto"
    use_egm96: bool = False
    position_grade: float = 0.25
    gnss_sd_m: float = 2.0
    gnss_white_sd_m: float | None = None
    drift_time_s: float = 300.0
    max_offset_m: float = 10.0
    miss_rate: float = 0.01
    extra_rate: float = 0.01
    max_skip: int = 8
    beam: int = 48
    smooth_window: int = 15
    use_times: bool = True
    route: RouteParams | None = None
    gap_s: float = 60.0
    min_confidence: float = 0.999
    offset_margin: float = 10.0
    alias_margin: float = 10.0

    def __post_init__(self) -> None:
        w = "JoinParams"
        for name, ok, valid in (
            ("method", self.method in ("auto", "position", "sequence"), "'auto', 'position' or 'sequence'"),
            ("height", self.height in ("auto", "ellipsoidal", "takeoff"), "'auto', 'ellipsoidal' or 'takeoff'"),
            ("use_egm96", isinstance(self.use_egm96, bool), "True or False"),
            ("use_times", isinstance(self.use_times, bool), "True or False"),
            ("route", self.route is None or isinstance(self.route, RouteParams), "a RouteParams or None"),
        ):
            require(ok, name, getattr(self, name), valid, where=w)
        for name in ("position_tolerance_m", "pitch_tolerance_deg", "gnss_white_sd_m"):
            positive(name, getattr(self, name), allow_none=True, where=w)
        number("takeoff_h_ellps_m", self.takeoff_h_ellps_m, allow_none=True, where=w)
        for name in ("position_grade", "gnss_sd_m", "drift_time_s", "max_offset_m", "gap_s"):
            positive(name, getattr(self, name), where=w)
        positive("offset_margin", self.offset_margin, where=w)
        positive("alias_margin", self.alias_margin, where=w)
        for name in ("miss_rate", "extra_rate", "ambiguity_fraction", "min_confidence"):
            number(name, getattr(self, name), low=0.0, high=1.0, low_open=True, high_open=True, where=w)
        for name, lo in (("max_skip", 0), ("beam", 1), ("smooth_window", 1)):
            integer(name, getattr(self, name), low=lo, where=w)


@dataclass(frozen=True, eq=False)
class JoinResult:
    """The outcome of :func:`join_flown`.

    Attributes
    ----------
    images
        The images table (input rows, input order) plus ``x_m, y_m, z_m`` (local, NaN where
        the image could not be placed), ``height_source``, ``shot_id``, ``waypoint_id``,
        ``surface_id`` (``""`` where none), ``match_dist_m`` (3D flown-to-planned),
        ``match_dh_m``, ``match_dz_m`` (horizontal, vertical signed), ``match_dpitch_deg``,
        ``match_resid_m`` (distance after removing the estimated offset),
        ``match_confidence`` (the match's posterior probability, sequence; the nearest
        waypoint's likelihood share, position),
        ``match_status`` (one of :data:`MATCH_STATUSES`: ``reflight`` is a shot flown again
        in a later sortie, kept beside the first), ``match_method`` (``position`` /
        ``sequence`` / ``""`` for images that could not be placed) and ``match_note``.
    summary
        One row per surface, then ``(none)`` (images assigned to no surface) and ``all``:
        ``planned``, ``flown`` (images joined to a shot of it, duplicates and re-flights
        included), ``matched``, ``missing``, ``ambiguous``, ``duplicate``, ``reflight``,
        ``unmatched``, ``no_pitch``,
        and deviation statistics of the matched images: ``dev_{3d,h,v}_{mean,median,p95,max}_m``.
    missing
        The planned photo shots no image was matched to (stations rows).
    checks
        Flight-level findings: ``check``, ``count``, ``detail`` (method, height sources,
        duplicate names, times out of order, missing times, missing pitch, cameras, ...).
    method
        The method used.
    """

    images: pd.DataFrame
    summary: pd.DataFrame
    missing: pd.DataFrame
    checks: pd.DataFrame
    method: str


# --------------------------------------------------------------------------- the plan
@dataclass(frozen=True, eq=False)
class _Plan:
    shots: pd.DataFrame  # photo shots in flight order
    q: np.ndarray  # (M, 3) shot positions
    pitch: np.ndarray  # (M,)
    shot_wp: np.ndarray  # (M,) waypoint index of each shot
    wp_xyz: np.ndarray  # (W, 3)
    wp_shots: np.ndarray  # (W, K) shot indices, -1 padded
    wp_tol_m: np.ndarray  # (W,)
    wp_pitch_tol_deg: np.ndarray  # (W,)
    wp_ids: np.ndarray
    tree: cKDTree
    t_plan: np.ndarray  # (M,) planned flight time of each shot, s from its sortie's start
    sortie: np.ndarray  # (M,)

    @cached_property
    def shot_arrays(self) -> PlanArrays:
        """The shots as the sequence alignment and the offset vote read them (one KD-tree)."""
        return PlanArrays(self.q, self.pitch, self.wp_pitch_tol_deg[self.shot_wp], self.sortie, self.t_plan,
                          cKDTree(self.q))


def plan_tolerances(stations: pd.DataFrame) -> pd.DataFrame:
    """Per waypoint: position and pitch tolerances the join uses.

    Position: half the smallest distance between distinct neighbouring waypoints (by
    ``station``) of the waypoint's line; pitch: half the smallest difference between the
    distinct pitches of its shots (15 deg for a single-shot waypoint).

    Examples
    --------
    >>> from heritage_survey.study import STUDY_INPUTS
    >>> t = plan_tolerances(STUDY_INPUTS.plan_cylinder())
    >>> round(float(t.tolerance_m.iloc[0]), 3), round(float(t.pitch_tolerance_deg.iloc[0]), 2)
    (0.998, 9.9)
    """
    p = _prepare(stations, JoinParams())
    return pd.DataFrame({"waypoint_id": p.wp_ids, "tolerance_m": p.wp_tol_m,
                         "pitch_tolerance_deg": p.wp_pitch_tol_deg})


def _prepare(stations: pd.DataFrame, params: JoinParams) -> _Plan:
    ordered = stations.iloc[flight_order(stations)]
    photo = (ordered["shot"] != "transit").to_numpy()
    t_rows, s_rows = planned_times(ordered, params.route or RouteParams(takeoff_xyz_m=(0.0, 0.0, 0.0)))
    shots = ordered[photo].reset_index(drop=True)
    if shots.empty:
        raise TableError("stations table (join_flown): no photo shots (only transit rows or none)")
    q = shots[["x_m", "y_m", "z_m"]].to_numpy(dtype=float)
    codes, wp_ids = pd.factorize(shots["waypoint_id"], sort=False)
    W = len(wp_ids)
    wp_xyz = np.zeros((W, 3))
    np.add.at(wp_xyz, codes, q)
    counts = np.bincount(codes, minlength=W)
    wp_xyz /= counts[:, None]
    K = int(counts.max())
    wp_shots = np.full((W, K), -1, dtype=np.int64)
    rank = shots.groupby(codes).cumcount().to_numpy()
    wp_shots[codes, rank] = np.arange(len(shots))
    pitch = shots["pitch_deg"].to_numpy(dtype=float)
    first = np.full(W, -1)
    first[codes[::-1]] = np.arange(len(shots))[::-1]
    wshots = shots.iloc[first]
    # position tolerance: per line, half the smallest distinct neighbour distance
    tol = np.full(W, np.nan)
    line_key = wshots["surface_id"].astype(str).to_numpy() + "/" + wshots["line"].astype(str).to_numpy()
    for key in pd.unique(line_key):
        idx = np.flatnonzero(line_key == key)
        idx = idx[np.argsort(wshots["station"].to_numpy()[idx], kind="stable")]
        if len(idx) > 1:
            d = np.linalg.norm(np.diff(wp_xyz[idx], axis=0), axis=1)
            d = d[d > 1e-6]
            if d.size:
                tol[idx] = 0.5 * d.min()
    tree = cKDTree(wp_xyz)
    rest = ~np.isfinite(tol)
    if rest.any():  # single-waypoint lines: half the distance to the nearest other waypoint
        if W > 1:
            dd, _ = tree.query(wp_xyz[rest], k=2)
            tol[rest] = 0.5 * np.maximum(dd[:, 1], 1e-3)
        else:
            tol[rest] = 1.0
    if params.position_tolerance_m is not None:
        tol[:] = params.position_tolerance_m
    ptol = np.full(W, _SINGLE_SHOT_PITCH_TOL_DEG)
    wp_p = np.where(wp_shots >= 0, pitch[np.maximum(wp_shots, 0)], np.nan)
    if K > 1:  # smallest gap between distinct pitches of a waypoint, vectorised
        srt = np.sort(np.round(wp_p, 6), axis=1)  # NaN last
        gaps = np.diff(srt, axis=1)
        gaps = np.where(np.isfinite(gaps) & (gaps > 1e-6), gaps, np.inf).min(axis=1)
        ptol = np.where(np.isfinite(gaps), 0.5 * gaps, ptol)
    if params.pitch_tolerance_deg is not None:
        ptol[:] = params.pitch_tolerance_deg
    return _Plan(shots, q, pitch, codes.astype(np.int64), wp_xyz, wp_shots, tol, ptol, np.asarray(wp_ids), tree,
                 t_rows[photo], s_rows[photo])


# --------------------------------------------------------------------------- the images
def _place(images: pd.DataFrame, frame: LocalFrame, params: JoinParams) -> tuple[np.ndarray, np.ndarray]:
    """Local positions (n, 3; NaN where unplaceable) and the height used per image."""
    n = len(images)
    lon = _col(images, "lon", np.nan).to_numpy(dtype=float, na_value=np.nan)
    lat = _col(images, "lat", np.nan).to_numpy(dtype=float, na_value=np.nan)
    h_st = _col(images, "h_ellps_m", np.nan).to_numpy(dtype=float, na_value=np.nan)
    abs_alt = _col(images, "abs_alt_m", np.nan).to_numpy(dtype=float, na_value=np.nan)
    ref = _col(images, "alt_ref", "").fillna("").astype(str).str.lower().to_numpy()
    ell = np.char.find(ref.astype(str), "ellipsoid") >= 0
    h_st = np.where(np.isfinite(h_st), h_st, np.where(ell, abs_alt, np.nan))
    rel = _col(images, "rel_alt_m", np.nan).to_numpy(dtype=float, na_value=np.nan)
    h = np.full(n, np.nan)
    src = np.full(n, "", dtype=object)
    ok_ll = np.isfinite(lon) & np.isfinite(lat) & (np.abs(lat) <= 90) & (np.abs(lon) <= 180)
    if params.height in ("auto", "ellipsoidal"):
        m = ok_ll & np.isfinite(h_st)
        h[m], src[m] = h_st[m], "h_ellps_m"
    if params.height in ("auto", "takeoff") and params.takeoff_h_ellps_m is not None:
        m = ok_ll & ~np.isfinite(h) & np.isfinite(rel)
        h[m], src[m] = params.takeoff_h_ellps_m + rel[m], "takeoff+rel_alt_m"
    if params.use_egm96 and params.height == "auto":
        sea = (np.char.find(ref.astype(str), "sea level") >= 0) & ok_ll & ~np.isfinite(h) & np.isfinite(abs_alt)
        if sea.any():
            from ..georef import ellipsoidal_from_egm96

            h[sea] = ellipsoidal_from_egm96(lon[sea], lat[sea], abs_alt[sea])
            src[sea] = "abs_alt_m (EGM96)"
    xyz = np.full((n, 3), np.nan)
    m = ok_ll & np.isfinite(h)
    if m.any():
        xyz[m] = frame.from_wgs84(lon[m], lat[m], h[m])
    return xyz, src


def _takeoff_heights(images: pd.DataFrame, frame: LocalFrame, params: JoinParams, rel: np.ndarray) -> np.ndarray | None:
    """Local z of every image from the take-off height and its relative altitude (NaN where
    either is missing), or None without a take-off height."""
    if params.takeoff_h_ellps_m is None:
        return None
    lon = _col(images, "lon", np.nan).to_numpy(dtype=float, na_value=np.nan)
    lat = _col(images, "lat", np.nan).to_numpy(dtype=float, na_value=np.nan)
    ok = np.isfinite(lon) & np.isfinite(lat) & np.isfinite(rel) & (np.abs(lat) <= 90) & (np.abs(lon) <= 180)
    z = np.full(len(images), np.nan)
    if ok.any():
        z[ok] = frame.from_wgs84(lon[ok], lat[ok], params.takeoff_h_ellps_m + rel[ok])[:, 2]
    return z


# --------------------------------------------------------------------------- constant offsets
def _without_constant_offset(p: np.ndarray, pitch: np.ndarray, order: np.ndarray, plan: _Plan, params: JoinParams,
                             checks: list) -> np.ndarray:
    """Positions without a constant offset of the whole flight, where the positions are
    precise (RTK horizontally, barometric heights) and an offset explains the flight
    better than none: a wrong take-off height under relative altitudes, a base station
    set up on the wrong point. Drifting positions are left to the sequence method."""
    tol = float(np.median(plan.wp_tol_m))
    wh, wv = _white_noise(p[order], tol)
    if max(wh, wv) > 0.25 * tol:
        return p
    b = constant_offset(p, pitch, _plan_arrays(plan), sd_h=max(3 * wh, 0.1), sd_v=max(3 * wv, 0.1),
                        margin=params.offset_margin, checks=checks)
    if b is None:
        return p
    log.info("join: a constant offset of %.2f m removed from the flight", float(np.linalg.norm(b)))
    return p - b


# --------------------------------------------------------------------------- position method
def _match_position(p: np.ndarray, pitch: np.ndarray, plan: _Plan, params: JoinParams, out: dict) -> None:
    n = len(p)
    valid = np.isfinite(p).all(axis=1)
    W = len(plan.wp_xyz)
    k = min(4, W)
    idx = np.full((n, k), W)
    d = np.full((n, k), np.inf)
    if valid.any():
        dv, iv = plan.tree.query(p[valid], k=k, distance_upper_bound=float(plan.wp_tol_m.max()) * 1.0000001)
        idx[valid], d[valid] = np.asarray(iv).reshape(-1, k), np.asarray(dv).reshape(-1, k)
    has = idx < W
    ic = np.minimum(idx, W - 1)
    within = has & (d <= plan.wp_tol_m[ic])
    shots = plan.wp_shots[ic]  # (n, k, K)
    sp = np.where(shots >= 0, plan.pitch[np.maximum(shots, 0)], np.nan)
    dp = np.abs(sp - pitch[:, None, None])
    fits = (dp <= plan.wp_pitch_tol_deg[ic][:, :, None]).any(axis=2) | ~np.isfinite(pitch)[:, None]
    cand = within & fits
    ncand = cand.sum(axis=1)
    first = np.argmax(cand, axis=1)
    rows = np.arange(n)
    w1 = ic[rows, first]
    d1 = d[rows, first]
    d_masked = np.where(cand, d, np.inf)
    d_masked[rows, first] = np.inf
    second = np.argmin(d_masked, axis=1)
    d2 = d_masked[rows, second]
    gap = np.where(ncand >= 2, d2, np.inf) - np.where(ncand >= 1, d1, 0.0)
    amb = (ncand >= 2) & (gap < params.ambiguity_fraction * plan.wp_tol_m[w1])
    # confidence: the nearest waypoint's share of the likelihood among those within tolerance
    sig = plan.wp_tol_m[ic] / 3.0
    lik = np.where(cand, np.exp(-0.5 * (np.where(cand, d, 0.0) / sig) ** 2), 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        conf = np.where(ncand >= 1, lik[rows, first] / lik.sum(axis=1), 0.0)
    amb |= (ncand >= 2) & (conf < params.min_confidence)
    out["confidence"] = np.where(valid, conf, 0.0)
    ok = (ncand >= 1) & ~amb
    # within the waypoint: the nearest planned pitch
    dps = dp[rows, first]  # (n, K)
    best = np.argmin(np.where(np.isfinite(dps), dps, np.inf), axis=1)
    shot = plan.wp_shots[w1, best]
    nanp = ~np.isfinite(pitch)
    single = plan.wp_shots[w1, 1] < 0 if plan.wp_shots.shape[1] > 1 else np.ones(n, bool)
    shot = np.where(nanp & ~single, -1, np.where(nanp, plan.wp_shots[w1, 0], shot))
    status, note, method = out["status"], out["note"], out["method"]
    method[valid] = "position"
    out["wp"][ok | amb] = w1[ok | amb]
    sel = ok & (shot >= 0)
    out["shot"][sel] = shot[sel]
    status[sel] = "matched"
    status[amb] = "ambiguous"
    for i in np.flatnonzero(amb):
        j = second[i]
        note[i].append(f"two waypoints within tolerance: {plan.wp_ids[w1[i]]} at {d1[i]:.2f} m and "
                       f"{plan.wp_ids[ic[i, j]]} at {d2[i]:.2f} m")
    for i in np.flatnonzero(valid & (ncand == 0)):
        if within[i].any():
            wj = ic[i, np.argmax(within[i])]
            note[i].append(f"pitch {pitch[i]:.1f} deg fits no shot of waypoint {plan.wp_ids[wj]} "
                           f"(tolerance {plan.wp_pitch_tol_deg[wj]:.1f} deg)")
        else:
            note[i].append("no planned waypoint within tolerance")
    # missing pitch at a multi-shot waypoint: the waypoint's free shots, in time order
    for w in np.unique(w1[ok & nanp & ~single]):
        imgs = np.flatnonzero(ok & nanp & ~single & (w1 == w))
        imgs = imgs[np.argsort(out["rank"][imgs], kind="stable")]
        taken = set(out["shot"][(out["wp"] == w) & (out["shot"] >= 0)].tolist())
        free = [s for s in plan.wp_shots[w] if s >= 0 and s not in taken]
        for i, s in zip(imgs, free):
            out["shot"][i], status[i] = s, "matched"
            note[i].append("no gimbal pitch: shot taken by order at the waypoint")
        for i in imgs[len(free):]:
            status[i] = "ambiguous"
            note[i].append("no gimbal pitch and no free shot left at the waypoint")


# --------------------------------------------------------------------------- the entry point
def join_flown(
    stations: pd.DataFrame,
    images: pd.DataFrame,
    frame: LocalFrame,
    *,
    params: JoinParams | None = None,
) -> JoinResult:
    """Join flown images to the planned shots.

    Parameters
    ----------
    stations
        The stations table (local frame of ``frame``), routed or not; photo shots are in
        flight order by ``sortie``/``order`` when present, else as the rows stand.
    images
        An images table (:func:`heritage_survey.io.exif.read_images`); duplicate names are
        reported, not refused.
    frame
        The plan's :class:`~heritage_survey.frame.LocalFrame`.
    params
        :class:`JoinParams` (default ``JoinParams()``).

    Returns
    -------
    JoinResult
        See :class:`JoinResult`.

    Examples
    --------
    >>> from heritage_survey.study import STUDY_INPUTS
    >>> from heritage_survey.frame import LocalFrame
    >>> from heritage_survey.synthetic.simulate import simulate_flight
    >>> plan = STUDY_INPUTS.plan_cone()
    >>> frame = LocalFrame.from_enu(114.3024, 30.5446, 20.0)
    >>> images = simulate_flight(plan, frame, seed=2)
    >>> r = join_flown(plan, images, frame)
    >>> r.method, bool((r.images.shot_id == images.true_shot_id)[images.true_shot_id != ""].all())
    ('position', True)
    >>> r.summary.set_index("surface_id").loc["B", ["planned", "matched", "missing"]].tolist()
    [150, 148, 2]
    """
    params = JoinParams() if params is None else params
    if not isinstance(params, JoinParams):
        raise ParameterError("params", type(params).__name__, "a JoinParams or None", where="join_flown")
    if not isinstance(frame, LocalFrame):
        raise ParameterError("frame", type(frame).__name__, "a LocalFrame", where="join_flown")
    validate(stations, STATIONS, where="join_flown(stations)")
    validate(images, _IMAGES_ANY, where="join_flown(images)")
    plan = _prepare(stations, params)
    n = len(images)
    checks: list[tuple[str, int, str]] = []
    p, hsrc = _place(images, frame, params)
    pitch = _col(images, "gimbal_pitch_deg", np.nan).to_numpy(dtype=float, na_value=np.nan)
    order, ts = _sequence_order(images, checks)
    rank = np.empty(n, np.int64)
    rank[order] = np.arange(n)
    out: dict[str, Any] = {
        "shot": np.full(n, -1, np.int64), "wp": np.full(n, -1, np.int64), "rank": rank,
        "status": np.full(n, "unmatched", dtype=object), "method": np.full(n, "", dtype=object),
        "note": [[] for _ in range(n)], "p_corr": None, "confidence": np.zeros(n),
    }
    placed = np.isfinite(p).all(axis=1)
    for i in np.flatnonzero(~placed):
        out["note"][i].append("no usable position (longitude, latitude and a height reference)")
    p_pos = _without_constant_offset(p, pitch, order, plan, params, checks) if n else p
    method = params.method
    if method == "auto":
        grade = np.inf
        if placed.any():
            d, w = plan.tree.query(p_pos[placed], k=1)
            grade = float(np.median(d / plan.wp_tol_m[w]))
        method = "position" if grade <= params.position_grade else "sequence"
        checks.append(("method", n, f"{method} (median nearest-waypoint distance = {grade:.3g} x tolerance)"))
    else:
        checks.append(("method", n, f"{method} (as asked)"))
    if n and method == "position":
        _match_position(p_pos, pitch, plan, params, out)
        out["p_corr"] = p_pos if p_pos is not p else None
    elif n:
        rel = _col(images, "rel_alt_m", np.nan).to_numpy(dtype=float, na_value=np.nan)
        route = params.route or RouteParams(takeoff_xyz_m=(0.0, 0.0, 0.0))
        _match_sequence(p, pitch, ts, order, plan, params, out, checks, rel=rel, photo_s=route.photo_s,
                        z_takeoff=_takeoff_heights(images, frame, params, rel))
    # distances to the assigned shot
    sh = out["shot"]
    has = sh >= 0
    dvec = np.full((n, 3), np.nan)
    dvec[has] = p[has] - plan.q[sh[has]]
    enu = np.full((n, 3), np.nan)
    fin = np.isfinite(dvec).all(axis=1)
    if fin.any():
        enu[fin] = frame.local_to_enu_vectors(dvec[fin])
    dist = np.linalg.norm(dvec, axis=1)
    resid = dist.copy()
    if out["p_corr"] is not None:
        resid = np.full(n, np.nan)
        resid[has] = np.linalg.norm(out["p_corr"][has] - plan.q[sh[has]], axis=1)
    if method == "position":
        _resolve_duplicates(out, dist)
    _report_inputs(images, pitch, hsrc, placed, out["note"], checks)

    res = images.copy()
    res["x_m"], res["y_m"], res["z_m"] = p[:, 0], p[:, 1], p[:, 2]
    res["height_source"] = hsrc
    ids = plan.shots["shot_id"].to_numpy(dtype=object)
    res["shot_id"] = np.where(has, ids[np.maximum(sh, 0)], "").astype(object)
    wp = out["wp"]
    res["waypoint_id"] = np.where(wp >= 0, plan.wp_ids[np.maximum(wp, 0)], "").astype(object)
    surf = plan.shots["surface_id"].astype(str).to_numpy()[plan.wp_shots[:, 0]]
    res["surface_id"] = np.where(wp >= 0, surf[np.maximum(wp, 0)], "").astype(object)
    res["match_dist_m"] = dist
    res["match_dh_m"] = np.hypot(enu[:, 0], enu[:, 1])
    res["match_dz_m"] = enu[:, 2]
    res["match_dpitch_deg"] = np.where(has, pitch - plan.pitch[np.maximum(sh, 0)], np.nan)
    res["match_resid_m"] = resid
    res["match_confidence"] = np.where(np.isin(out["status"], ("matched", "duplicate", "reflight")), out["confidence"],
                                       np.where(out["status"] == "ambiguous", out["confidence"], np.nan))
    res["match_status"] = out["status"]
    res["match_method"] = out["method"]
    res["match_note"] = ["; ".join(x) for x in out["note"]]
    matched_ids = set(res.loc[res["match_status"] == "matched", "shot_id"])
    missing = plan.shots[~plan.shots["shot_id"].isin(matched_ids)].reset_index(drop=True)
    summary = _summary(res, plan, missing)
    n_un = int((res["match_status"] == "unmatched").sum())
    if n and n_un == n:
        log.warning("join: none of the %d images matched a planned shot (another site, or a wrong frame?)", n)
    elif n_un:
        log.info("join: %d of %d images unmatched", n_un, n)
    checks_df = pd.DataFrame(checks, columns=["check", "count", "detail"])
    return JoinResult(res, summary, missing, checks_df, method)


def _report_inputs(images: pd.DataFrame, pitch: np.ndarray, hsrc: np.ndarray, placed: np.ndarray,
                   note: list, checks: list) -> None:
    names = images["image_name"].astype(str)
    dup = names.duplicated(keep=False).to_numpy()
    if dup.any():
        checks.append(("duplicate names", int(dup.sum()), ", ".join(sorted(set(names[dup])))[:200]))
        log.warning("join: %d images share a name with another", int(dup.sum()))
        for i in np.flatnonzero(dup):
            note[i].append("duplicate image name")
    nanp = ~np.isfinite(pitch)
    if nanp.any():
        checks.append(("missing pitch", int(nanp.sum()), "images without a gimbal pitch"))
    if (~placed).any():
        checks.append(("not placed", int((~placed).sum()), "images without a usable position"))
    used = pd.Series(hsrc[placed]).value_counts()
    checks.append(("height sources", int(placed.sum()), ", ".join(f"{k}: {v}" for k, v in used.items())))
    if len(used) > 1:
        log.warning("join: the flight mixes height references (%s)", ", ".join(used.index))
        checks.append(("mixed height references", int(placed.sum()), "see column height_source"))
    cam = (_col(images, "make", "").fillna("").astype(str) + " " + _col(images, "model", "").fillna("").astype(str))
    cam = cam.str.strip()
    counts = cam.value_counts()
    checks.append(("cameras", len(images), ", ".join(f"{k or '?'}: {v}" for k, v in counts.items())))
    if len(counts) > 1:
        main = counts.index[0]
        log.warning("join: images from %d cameras (%s)", len(counts), ", ".join(counts.index))
        for i in np.flatnonzero((cam != main).to_numpy()):
            note[i].append(f"camera {cam.iloc[i] or '?'} is not the flight's main camera ({main})")


def _summary(res: pd.DataFrame, plan: _Plan, missing: pd.DataFrame) -> pd.DataFrame:
    rows = []
    surfaces = list(pd.unique(plan.shots["surface_id"].astype(str)))
    st = res["match_status"]
    for sid in surfaces + ["(none)", "all"]:
        if sid == "all":
            on = np.ones(len(res), bool)
            planned, miss = len(plan.shots), len(missing)
        else:
            on = (res["surface_id"] == ("" if sid == "(none)" else sid)).to_numpy()
            planned = int((plan.shots["surface_id"].astype(str) == sid).sum())
            miss = int((missing["surface_id"].astype(str) == sid).sum())
        m = on & (st == "matched").to_numpy()
        row = dict(surface_id=sid, planned=planned,
                   flown=int((on & st.isin(("matched", "duplicate", "reflight")).to_numpy()).sum()),
                   matched=int(m.sum()), missing=miss, ambiguous=int((on & (st == "ambiguous").to_numpy()).sum()),
                   duplicate=int((on & (st == "duplicate").to_numpy()).sum()),
                   reflight=int((on & (st == "reflight").to_numpy()).sum()),
                   unmatched=int((on & (st == "unmatched").to_numpy()).sum()),
                   no_pitch=int((on & res["gimbal_pitch_deg"].isna().to_numpy()).sum()))
        row.update(_stats("dev_3d", res["match_dist_m"].to_numpy()[m]))
        row.update(_stats("dev_h", res["match_dh_m"].to_numpy()[m]))
        row.update(_stats("dev_v", np.abs(res["match_dz_m"].to_numpy()[m])))
        rows.append(row)
    return pd.DataFrame(rows)
