"""Image pairs to match: from the flight plan, and the baselines to compare them with.

:func:`pairs_from_plan` builds the study's adjacency (DESIGN.md §5) on the flown
positions of images joined to the plan, in the local frame:

* ``lateral`` (Eq. 3): (xi - xj)² + (yi - yj)² = Δs² and zi = zj, within a tolerance;
  beyond the study, up to ``lateral_steps`` stations apart on the line (ring closure comes
  out of the distances: the last station of a ring is one step from the first);
* ``vertical`` (Eq. 4): zi - zj = Δh with equal x, y (the same station of the adjacent
  line: the planned waypoint nearest in x, y);
* ``station``: the shots taken at one waypoint (center, up, down);
* ``convergent``: an up (down) shot with the straight shots of the adjacent line it
  aims at, at the same and the neighbouring stations;
* ``cross``: images of different surfaces (a body's top ring and the roof ring above it)
  whose footprints overlap: aim points closer than the footprint size, view directions
  within ``cross_max_angle_deg``;
* ``spatial``: images the plan cannot place (unmatched, ambiguous) and plan images left
  without a pair get their nearest neighbours by position, so no image is dropped;
* ``sequential``: images without a position get their neighbours in name order.

Each equation is tested on the flown positions: the flown offset between two images must
match the planned one within a tolerance that allows for position error (GPS noise and
drift): ``max(sd_factor * sqrt(2) * sd, tolerance_fraction * Δs)`` (defaults 4 and 0.25), ``sd`` the robust
standard deviation of flown - planned positions (or ``position_sd_m``). Candidates come
from one :class:`scipy.spatial.cKDTree` per surface over the flown positions with the
radius of the surface's largest planned link plus that tolerance; the kind tests run
vectorised on the candidate arrays. Pairs of one image with itself never occur; rows are
sorted by ``(image_a, image_b)`` with ``image_a < image_b``; when several kinds hold, one
row keeps the strongest (:data:`KINDS` order) and ``kinds`` lists them all.

How it stays fast (1 million images in seconds): images are integer ranks in name order
from the start (one Arrow sort of the names); candidates are sorted once as packed
integer keys, so every later step runs on already ordered arrays, in cache-sized chunks:
integer kind tests first, then the position test and the footprint overlap only on the
candidates that have a kind; name and kind columns are taken in Arrow at the very end.

Baselines on the same table follow COLMAP's pair generators (checked against pycolmap
4.2.1): :func:`pairs_exhaustive`, :func:`pairs_spatial`, :func:`pairs_sequential`
(in :mod:`heritage_survey.flown._pairs_base`, re-exported here), and :func:`pairs_summary`.
"""

from __future__ import annotations

import logging
import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from ._pairs_base import (
    _BIT,
    KINDS,
    _empty,
    _empty_bits,
    _Images,
    _join,
    _norm3,
    _note_unpaired,
    _sequence_for,
    _spatial_for,
    _table,
    pairs_exhaustive,
    pairs_sequential,
    pairs_spatial,
    pairs_summary,
)
from .._checks import integer, number
from ..camera import CAMERAS, Camera
from ..errors import ParameterError, TableError
from ..tables import STATIONS, validate

__all__ = [
    "KINDS",
    "PairParams",
    "pairs_from_plan",
    "pairs_exhaustive",
    "pairs_spatial",
    "pairs_sequential",
    "pairs_summary",
]

log = logging.getLogger(__name__)

_TILTED = ("up", "down")
_CHUNK = 1 << 16  # candidate rows per step of the vectorised tests: temporaries stay in cache
_WORKERS = min(os.cpu_count() or 1, 4)  # threads over the chunks (the result does not depend on it)


@dataclass(frozen=True)
class PairParams:
    """Parameters of :func:`pairs_from_plan` (``None`` = derived from the data, or no limit).

    Attributes
    ----------
    lateral_steps
        k: lateral neighbours up to k stations apart on a line (the study: 1).
    convergent_steps
        A tilted shot is paired with the straight shots of the line it aims at, at the
        station it aims at and this many on either side.
    position_sd_m
        Standard deviation of one flown position; ``None``: robust estimate from the
        flown - planned offsets of the matched images.
    tolerance_m
        Fixed tolerance on the flown offsets; ``None``:
        ``max(sd_factor * sqrt(2) * sd, tolerance_fraction * Δs)`` per line.
    tolerance_fraction, sd_factor
        See ``tolerance_m``. ``sd_factor`` 4 (not 3): with a few hundred vertical pairs per
        flight, 3 sigma of the offset between two independent plain-GNSS fixes rejects a
        true neighbour now and then.
    min_overlap
        Plan links are kept when the estimated footprint overlap (0..1) reaches this.
    cross
        Look for ``cross`` links between surfaces.
    cross_max_angle_deg, cross_reach
        A cross link needs view directions within the angle and aim points closer than
        ``cross_reach`` x the mean footprint width of the two images.
    cross_max_per_image
        Keep a cross link only when it is among the best this many of both its images
        (by score; None: all).
    camera
        For footprint sizes; ``None``: the study's camera, ``CAMERAS["p4rtk"]``.
    spatial_neighbors, spatial_max_distance_m
        Nearest neighbours (and their farthest distance) for images the plan cannot place.
    matched_statuses
        ``match_status`` values whose ``shot_id`` is trusted (when the column is present).
    missing_position
        Images without a position: ``"sequence"`` pairs them with ``sequence_neighbors``
        images either side in name order, ``"drop"`` leaves them out (listed in
        ``pairs.attrs["unpaired"]``).
    """

    lateral_steps: int = 2
    convergent_steps: int = 1
    position_sd_m: float | None = None
    tolerance_m: float | None = None
    tolerance_fraction: float = 0.25
    sd_factor: float = 4.0
    min_overlap: float = 0.1
    cross: bool = True
    cross_max_angle_deg: float = 60.0
    cross_reach: float = 1.0
    cross_max_per_image: int | None = 10
    camera: Camera | None = None
    spatial_neighbors: int = 6
    spatial_max_distance_m: float | None = None
    matched_statuses: tuple[str, ...] = ("matched",)
    missing_position: Literal["sequence", "drop"] = "sequence"
    sequence_neighbors: int = 2

    def __post_init__(self) -> None:
        w = "PairParams"
        for name in ("lateral_steps", "convergent_steps", "spatial_neighbors", "sequence_neighbors"):
            integer(name, getattr(self, name), low=0, where=w)
        if self.cross_max_per_image is not None:
            integer("cross_max_per_image", self.cross_max_per_image, low=1, where=w)
        for name in ("position_sd_m", "tolerance_m", "spatial_max_distance_m"):
            v = getattr(self, name)
            if v is not None:
                number(name, v, low=0.0, where=w)
        for name in ("tolerance_fraction", "sd_factor", "cross_reach"):
            number(name, getattr(self, name), low=0.0, where=w)
        number("min_overlap", self.min_overlap, low=0.0, high=1.0, where=w)
        number("cross_max_angle_deg", self.cross_max_angle_deg, low=0.0, high=180.0, where=w)
        if not isinstance(self.cross, bool):
            raise ParameterError("cross", self.cross, "True or False", where=w)
        if self.camera is not None and not isinstance(self.camera, Camera):
            raise ParameterError("camera", self.camera, "a Camera or None", where=w)
        if not isinstance(self.matched_statuses, tuple) or not all(isinstance(s, str) for s in self.matched_statuses):
            raise ParameterError("matched_statuses", self.matched_statuses, "a tuple of strings", where=w)
        if self.missing_position not in ("sequence", "drop"):
            raise ParameterError("missing_position", self.missing_position, "'sequence' or 'drop'", where=w)


# ----------------------------------------------------------------------------- the plan
@dataclass(frozen=True)
class _Lines:
    """The planned waypoints, lines and steps of a stations table.

    Per stations row: ``wp_codes`` (its waypoint, coded in order of first appearance;
    ``n_waypoints`` of them), ``surface`` (its surface, coded likewise) and ``xyz``. Per
    waypoint (its first row): ``w_xyz``, ``w_line`` (line code, lines sorted by surface
    then line number), ``w_station``, and ``nn_up`` / ``nn_dn``: the waypoint nearest in
    x, y on the line above / below in the same surface (-1: none). Per line: ``closed`` (a ring: three or
    more stations, the last within 1.5 steps of the first), ``period`` (highest station + 1),
    ``d1_line`` (median step between neighbouring stations; the median over lines where a
    line has none) and ``step_max``. Per surface: ``step_max_s`` (largest lateral step) and
    ``vert_max_s`` (largest distance to the adjacent line), the KD-tree radius's parts.
    """

    wp_codes: np.ndarray
    n_waypoints: int
    surface: np.ndarray
    xyz: np.ndarray
    w_xyz: np.ndarray
    w_line: np.ndarray
    w_station: np.ndarray
    nn_up: np.ndarray
    nn_dn: np.ndarray
    closed: np.ndarray
    period: np.ndarray
    d1_line: np.ndarray
    step_max: np.ndarray
    step_max_s: np.ndarray
    vert_max_s: np.ndarray

    @classmethod
    def from_stations(cls, stations: pd.DataFrame) -> _Lines:
        """Waypoints and lines, the steps along each line, the nearest waypoints on the
        adjacent lines, and the per-surface reach."""
        wp_codes, _ = pd.factorize(stations["waypoint_id"])
        wp_codes = wp_codes.astype(np.int64)
        nw = int(wp_codes.max()) + 1 if len(wp_codes) else 0
        # first row of each waypoint: codes come in order of first appearance
        run = np.maximum.accumulate(wp_codes) if len(wp_codes) else wp_codes
        first = np.flatnonzero(np.r_[True, run[1:] > run[:-1]]) if len(wp_codes) else wp_codes
        sf = pd.factorize(stations["surface_id"])[0].astype(np.int64)
        lines = stations["line"].to_numpy(np.int64)
        per_surface = int(lines.max()) + 2  # line key = surface * per_surface + line
        lk_raw = sf * per_surface + lines
        sxyz = stations[["x_m", "y_m", "z_m"]].to_numpy(np.float64)
        wq = sxyz[first]
        w_lk_raw = lk_raw[first]
        w_line_codes, lk_vals = pd.factorize(w_lk_raw, sort=True)
        w_station = stations["station"].to_numpy(np.int64)[first]
        closed, period, d1_line, step_max = _line_steps(w_line_codes, w_station, wq, len(lk_vals))
        # nearest waypoint (in x, y) on the line above / below, within the same surface
        nn_up, nn_dn = _nearest_on(w_line_codes, wq, pd.Index(lk_vals).get_indexer(lk_vals + 1),
                                   pd.Index(lk_vals).get_indexer(lk_vals - 1))
        # per surface: the largest lateral step and distance to the adjacent line (KD radius)
        line_surface = w_lk_raw[np.unique(w_line_codes, return_index=True)[1]] // per_surface
        ns = int(sf.max()) + 1 if len(sf) else 0
        step_max_s = np.zeros(ns)
        np.maximum.at(step_max_s, line_surface, step_max)
        vert_max_s = np.zeros(ns)
        for nn in (nn_up, nn_dn):
            has = nn >= 0
            np.maximum.at(vert_max_s, line_surface[w_line_codes[has]], np.linalg.norm(wq[nn[has]] - wq[has], axis=1))
        return cls(wp_codes, nw, sf, sxyz, wq, w_line_codes, w_station, nn_up, nn_dn, closed, period, d1_line, step_max,
                   step_max_s, vert_max_s)


def _line_steps(w_line: np.ndarray, w_station: np.ndarray, w_xyz: np.ndarray,
                nl: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per line (of ``nl``): closed ring?, period (highest station + 1), the median step
    between neighbouring stations (the median over lines where a line has none) and the
    largest step."""
    o = np.lexsort((w_station, w_line))
    lc, sq = w_line[o], w_xyz[o]
    step_d = np.linalg.norm(np.diff(sq, axis=0), axis=1)
    same = lc[1:] == lc[:-1]
    d1 = pd.Series(step_d[same]).groupby(lc[1:][same]).median().reindex(range(nl)).to_numpy()
    step_max = np.zeros(nl)  # largest step between neighbouring stations, per line
    np.maximum.at(step_max, lc[1:][same], step_d[same])
    n_st = np.bincount(w_line, minlength=nl)
    smax = np.full(nl, np.iinfo(np.int64).min)
    np.maximum.at(smax, w_line, w_station)
    starts = np.flatnonzero(np.r_[True, lc[1:] != lc[:-1]])
    ends = np.r_[starts[1:] - 1, len(lc) - 1]
    close_d = np.linalg.norm(sq[ends] - sq[starts], axis=1)
    closed = (n_st >= 3) & (close_d <= 1.5 * np.nan_to_num(d1, nan=0.0) + 1e-9)
    fallback = float(np.nanmedian(d1)) if np.isfinite(d1).any() else 0.0
    return closed, smax + 1, np.where(np.isfinite(d1), d1, fallback), step_max


def _nearest_on(line_codes: np.ndarray, xyz: np.ndarray, *targets: np.ndarray) -> list[np.ndarray]:
    """For each waypoint and each ``target`` (line -> line), the nearest waypoint in x, y on
    ``target[its line]`` (-1: none); one KD-tree (lines kept apart by an offset) for all."""
    outs = []
    ext = np.ptp(xyz[:, :2], axis=0).max() + 1.0 if len(xyz) else 1.0
    sep = 10.0 * ext
    tree = None
    for target_line in targets:
        out = np.full(len(line_codes), -1, np.int64)
        want = target_line[line_codes]
        has = want >= 0
        if has.any():
            if tree is None:
                tree = cKDTree(np.c_[xyz[:, :2], line_codes * sep])
            _, j = tree.query(np.c_[xyz[has, :2], want[has] * sep], k=1, workers=_WORKERS)
            out[has] = np.where(line_codes[j] == want[has], j, -1)
        outs.append(out)
    return outs


@dataclass(frozen=True)
class _Views:
    """The planned view of each image, moved with its flown position: ``aim`` point,
    unit view direction ``dir``, image axes ``right`` (horizontal, perpendicular to the
    view) and ``up`` (right x view), ``steep`` (within ~10 deg of vertical: orientation
    unknown, the width both ways) and the footprint ``w`` x ``h`` at the planned distance."""

    aim: np.ndarray
    dir: np.ndarray
    right: np.ndarray
    up: np.ndarray
    steep: np.ndarray
    w: np.ndarray
    h: np.ndarray

    @classmethod
    def of(cls, flown: np.ndarray, planned: np.ndarray, target: np.ndarray, camera: Camera) -> _Views:
        """Views from the flown and planned positions and the planned aim points (all (n, 3))."""
        dist = _norm3(target - planned)
        with np.errstate(invalid="ignore", divide="ignore"):
            d = (target - planned) / dist[:, None]
        right = np.c_[d[:, 1], -d[:, 0], np.zeros(len(d))]
        rn = np.hypot(right[:, 0], right[:, 1])
        steep = ~(rn > 0.17)
        right = np.where(steep[:, None], [1.0, 0.0, 0.0], right / np.where(rn > 0, rn, 1.0)[:, None])
        up = np.cross(right, d) if len(d) else np.zeros((0, 3))
        fp = camera.footprint_m(1.0)
        return cls(flown + (target - planned), d, right, up, steep, dist * fp.width_m, dist * fp.height_m)


def _shot_kinds(stations: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Per stations row: a straight (``center``) shot? a tilted (up, down) one?"""
    shot_codes, shot_vals = pd.factorize(stations["shot"])  # a few values: test them, not 1M strings
    shot_vals = np.asarray(shot_vals, dtype=object)
    is_c = np.r_[shot_vals == "center", False][shot_codes]  # code -1 (missing) -> the False
    tilted = np.r_[np.isin(shot_vals, list(_TILTED)), False][shot_codes]
    return is_c, tilted


def _convergent_targets(lines: _Lines, is_centre_row: np.ndarray, row_targets: np.ndarray, wp: np.ndarray,
                        targets: np.ndarray, tilted: np.ndarray) -> np.ndarray:
    """Per image (its waypoint ``wp``, planned aim point ``targets``, ``tilted`` shot?) the
    waypoint a tilted shot aims at, -1 for none: of the two adjacent lines, the one whose
    straight shot's aim point (``row_targets``: per stations row) is nearer the tilted
    shot's (the design's choice), kept where that is at most half as far as the straight
    shot of its own waypoint."""
    centre_row = np.full(lines.n_waypoints, -1, np.int64)
    centre_row[lines.wp_codes[is_centre_row]] = np.flatnonzero(is_centre_row)
    aims_at = np.full(len(wp), -1, np.int64)
    tl = np.flatnonzero(tilted)
    if len(tl):
        wt, ttl = wp[tl], targets[tl]
        cand = np.stack([lines.nn_up[wt], lines.nn_dn[wt]], axis=1)
        crow = np.where(cand >= 0, centre_row[np.maximum(cand, 0)], -1)
        gap = np.where(crow >= 0, _norm3(row_targets[np.maximum(crow, 0)] - ttl[:, None, :]), np.inf)
        gap = np.where(np.isnan(gap), np.inf, gap)
        chosen = cand[np.arange(len(cand)), np.argmin(gap, axis=1)]
        own = centre_row[wt]
        shift = np.where(own >= 0, _norm3(row_targets[np.maximum(own, 0)] - ttl), np.inf)
        aims_at[tl] = np.where(gap.min(axis=1) <= 0.5 * shift, chosen, -1)
    return aims_at


class _Plan:
    """Per matched image (``idx``: their ranks, ascending): waypoint, line, station, shot and
    the planned geometry, as flat per-image columns for the chunked pair tests."""

    def __init__(self, stations: pd.DataFrame, imgs: _Images, row: np.ndarray, ok: np.ndarray,
                 p: PairParams) -> None:
        lines = _Lines.from_stations(stations)
        ok = ok & (row >= 0) & imgs.has_pos
        self.idx = np.flatnonzero(ok)
        r = row[self.idx]
        # per matched image: its place on the plan
        self.wp = lines.wp_codes[r]
        self.line = lines.w_line[self.wp]
        self.station = lines.w_station[self.wp]
        self.surface = lines.surface[r]
        is_c, tilted = _shot_kinds(stations)
        self.is_centre = is_c[r]
        # planned and flown positions, the planned views
        self.q = lines.xyz[r]
        self.f = imgs.xyz[self.idx]
        tq = stations[["target_x_m", "target_y_m", "target_z_m"]].to_numpy(np.float64, na_value=np.nan)
        views = _Views.of(self.f, self.q, tq[r], p.camera or CAMERAS["p4rtk"])
        self.aim, self.dir, self.steep, self.w, self.h = views.aim, views.dir, views.steep, views.w, views.h
        # convergent: the waypoint a tilted shot aims at
        self.aims_at = _convergent_targets(lines, is_c, tq, self.wp, tq[r], tilted[r])
        # per line and per surface
        self.closed, self.period, self.d1_line = lines.closed, lines.period, lines.d1_line
        self.step_max_s, self.vert_max_s = lines.step_max_s, lines.vert_max_s
        self._lookup_columns(lines, views)

    def _lookup_columns(self, lines: _Lines, views: _Views) -> None:
        """The flat per-image columns of the chunked tests (-1 / never-equal where absent):
        the adjacent lines' nearest waypoints, the line and station aimed at, one contiguous
        array per coordinate; integer codes as int32 where they fit."""
        has_aim = self.aims_at >= 0
        at = np.maximum(self.aims_at, 0)
        nw = lines.n_waypoints
        self.nn_up_i, self.nn_dn_i = lines.nn_up[self.wp], lines.nn_dn[self.wp]
        self.aims_line = np.where(has_aim, lines.w_line[at] if nw else -1, -1)
        self.aims_station = np.where(has_aim, lines.w_station[at] if nw else 0, 0)
        self.fx, self.fy, self.fz = (np.ascontiguousarray(self.f[:, c]) for c in range(3))
        self.qx, self.qy, self.qz = (np.ascontiguousarray(self.q[:, c]) for c in range(3))
        self.ax, self.ay, self.az = (np.ascontiguousarray(self.aim[:, c]) for c in range(3))
        self.rx, self.ry, self.rz = (np.ascontiguousarray(views.right[:, c]) for c in range(3))
        self.ux, self.uy, self.uz = (np.ascontiguousarray(views.up[:, c]) for c in range(3))
        for name in ("wp", "line", "station", "period", "nn_up_i", "nn_dn_i", "aims_line", "aims_station"):
            v = getattr(self, name)  # int32 where it fits: half the memory traffic in the tests
            if not len(v) or np.abs(v).max() < 2**30:
                setattr(self, name, v.astype(np.int32))


class _Tolerance(NamedTuple):
    """The position error (horizontal, vertical standard deviation of one flown position)
    and, per matched image, the tolerances on the flown offsets it gives."""

    sd_h: float
    sd_v: float
    tol_h: np.ndarray
    tol_v: np.ndarray


def _tolerances(plan: _Plan, p: PairParams) -> _Tolerance:
    """``position_sd_m`` or the robust sd of flown - planned positions; per image
    ``tolerance_m`` or ``max(sd_factor * sqrt(2) * sd, tolerance_fraction * Δs)``, Δs the
    median step of its line."""
    off = plan.f - plan.q
    if p.position_sd_m is not None:
        sd_h = sd_v = p.position_sd_m
    else:
        sd_h, sd_v = _robust_sd(off[:, :2].ravel() - 0.0), _robust_sd(off[:, 2])
    ds = plan.d1_line[plan.line] if len(plan.idx) else np.zeros(0)
    if p.tolerance_m is not None:
        tol_h = tol_v = np.full(len(plan.idx), p.tolerance_m)
    else:
        tol_h = np.maximum(p.sd_factor * math.sqrt(2) * sd_h, p.tolerance_fraction * ds)
        tol_v = np.maximum(p.sd_factor * math.sqrt(2) * sd_v, p.tolerance_fraction * ds)
    return _Tolerance(sd_h, sd_v, tol_h, tol_v)


def _robust_sd(v: np.ndarray) -> float:
    v = v[np.isfinite(v)]
    if len(v) < 3:
        return 0.0
    return float(1.4826 * np.median(np.abs(v - np.median(v))))


def _overlap(plan: _Plan, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Footprint overlap estimate (0..1): aim-point offset in each image's axes over the mean footprint."""
    dx, dy, dz = plan.ax[j] - plan.ax[i], plan.ay[j] - plan.ay[i], plan.az[j] - plan.az[i]
    wbar = 0.5 * (plan.w[i] + plan.w[j])
    hbar = 0.5 * (plan.h[i] + plan.h[j])
    out = np.ones(len(i))
    for k in (i, j):
        u = np.abs(dx * plan.rx[k] + dy * plan.ry[k] + dz * plan.rz[k])
        v = np.abs(dx * plan.ux[k] + dy * plan.uy[k] + dz * plan.uz[k])
        fu = np.clip(1.0 - u / wbar, 0.0, 1.0)
        fv = np.clip(1.0 - v / np.where(plan.steep[k], wbar, hbar), 0.0, 1.0)
        out = np.minimum(out, fu * fv)
    return np.where(np.isfinite(out), out, 1.0)


def pairs_from_plan(images: pd.DataFrame, stations: pd.DataFrame, *, params: PairParams | None = None) -> pd.DataFrame:
    """Image pairs from the flight plan and the flown positions (the study's adjacency and more).

    Parameters
    ----------
    images
        The joined images table: ``image_name`` (unique), local ``x_m, y_m, z_m`` (NaN where
        unknown), ``shot_id`` (the planned shot, empty/NaN when unmatched) and, when
        present, ``match_status`` (only ``params.matched_statuses`` are trusted).
    stations
        The stations table the images were joined to (:data:`~heritage_survey.tables.STATIONS`).
    params
        :class:`PairParams`; default ``PairParams()``.

    Returns
    -------
    DataFrame
        A pairs table (:data:`~heritage_survey.tables.PAIRS`): ``image_a < image_b``,
        ``kind`` (the strongest, :data:`KINDS` order), ``kinds`` (all that hold, comma
        separated), ``step`` (stations apart for lateral pairs, else 0), ``distance_m``
        (between the flown positions), ``score`` (estimated footprint overlap 0..1; for
        cross pairs ``(1 - aim distance / reach) cos(angle)``; NaN for spatial and
        sequential pairs). Sorted by ``(image_a, image_b)``. ``attrs["unpaired"]`` maps
        each image in no pair to the reason; ``attrs["tolerance_m"]`` the tolerances used.

    Raises
    ------
    TableError
        For a missing column or duplicate image names.

    Examples
    --------
    >>> from heritage_survey.camera import CAMERAS
    >>> from heritage_survey.plan import plan_cylinder
    >>> from heritage_survey.surfaces import Cylinder
    >>> st = plan_cylinder(Cylinder([0, 0, 0], [0, 0, 1], 16.0, 46.0), CAMERAS["p4rtk"], distance_m=11.0,
    ...                    baseline_m=2.0, side_overlap=0.64, z_min_m=30.0, z_max_m=46.0)
    >>> imgs = pd.DataFrame({"image_name": [f"DJI_{i:04d}.JPG" for i in range(len(st))],
    ...                      "x_m": st.x_m, "y_m": st.y_m, "z_m": st.z_m, "shot_id": st.shot_id,
    ...                      "match_status": "matched"})
    >>> pairs = pairs_from_plan(imgs, st)
    >>> pairs.kind.value_counts().sort_index().to_dict()
    {'convergent': 1530, 'lateral': 6120, 'station': 1020, 'vertical': 1530}
    >>> bool((pairs.image_a < pairs.image_b).all())
    True
    """
    p = params if params is not None else PairParams()
    if not isinstance(p, PairParams):
        raise ParameterError("params", params, "a PairParams or None", where="pairs_from_plan")
    imgs = _Images(images, "pairs_from_plan images", positions=True)
    if "shot_id" not in images.columns:
        raise TableError("images table (pairs_from_plan images): missing column 'shot_id' (join the images to the plan first)")
    validate(stations, STATIONS, where="pairs_from_plan stations")
    row, ok = _shot_rows(images, stations, imgs, p)
    plan = _Plan(stations, imgs, row, ok, p)
    sd_h, sd_v, tol_h, tol_v = _tolerances(plan, p)

    # the plan links: sorted by (image_a, image_b), one row per pair, no repeats
    big = _links(plan, _candidates(plan, p, tol_h, tol_v), p, tol_h, tol_v) if len(plan.idx) >= 2 else []
    small = [_cross(plan, p)] if p.cross and len(plan.idx) >= 2 else []
    paired = np.zeros(imgs.n, bool)
    for part in big + small:
        paired[part[0]] = True
        paired[part[1]] = True
    small.append(_spatial_for(imgs, np.flatnonzero(imgs.has_pos & ~paired), p.spatial_neighbors,
                              p.spatial_max_distance_m))
    reasons = {}
    nopos = np.flatnonzero(~imgs.has_pos)
    if len(nopos) and p.missing_position == "sequence":
        small.append(_sequence_for(imgs.n, nopos, p.sequence_neighbors))
    else:
        reasons.update({int(r): "no position (x_m, y_m or z_m is NaN) and missing_position='drop'" for r in nopos})
    cols = _join(imgs, big, small)
    out = _table(imgs, *cols)
    _note_unpaired(out, imgs, cols[0], cols[1], reasons)
    out.attrs["tolerance_m"] = {"horizontal_max": float(tol_h.max(initial=0.0)), "vertical_max": float(tol_v.max(initial=0.0)),
                                "position_sd_horizontal_m": float(sd_h), "position_sd_vertical_m": float(sd_v)}
    log.info("pairs_from_plan: %d images (%d on the plan) -> %d pairs", imgs.n, len(plan.idx), len(out))
    return out


def _shot_rows(images: pd.DataFrame, stations: pd.DataFrame, imgs: _Images, p: PairParams) -> tuple[np.ndarray, ...]:
    """Per image (rank order): its stations row (-1: none) and whether its match is trusted."""
    shot = images["shot_id"]
    keys = stations["shot_id"]
    row = pd.Index(keys.array).get_indexer(shot.array).astype(np.int64)[imgs.order]
    if not pd.api.types.is_string_dtype(shot.dtype) or pd.api.types.is_object_dtype(shot.dtype):
        is_str = np.fromiter((isinstance(s, str) for s in shot.to_numpy(dtype=object)), bool, len(shot))
        row[~is_str[imgs.order]] = -1
    empty = np.flatnonzero(keys.to_numpy(dtype=object) == "") if (keys.str.len() == 0).any() else []
    if len(empty):
        row[np.isin(row, empty)] = -1
    ok = row >= 0
    if "match_status" in images.columns:
        codes, uniq = pd.factorize(images["match_status"], use_na_sentinel=False)
        trusted = np.isin(np.asarray(uniq, dtype=object).astype(str), list(p.matched_statuses))
        ok &= trusted[codes][imgs.order] if len(uniq) else np.zeros(imgs.n, bool)
    return row, ok


def _candidates(plan: _Plan, p: PairParams, tol_h: np.ndarray, tol_v: np.ndarray) -> tuple[np.ndarray, int]:
    """Candidate pairs within one surface, as sorted packed keys ``(i << shift) | j`` (i < j,
    plan indices): a KD-tree of flown positions per surface, its radius the surface's largest
    planned link plus the tolerance (|flown| <= |planned| + tolerance)."""
    shift = max(int(len(plan.idx)).bit_length(), 1)
    order = np.argsort(plan.surface, kind="stable")
    cuts = np.flatnonzero(np.r_[True, plan.surface[order][1:] != plan.surface[order][:-1], True])
    keys = []
    for lo, hi in zip(cuts[:-1], cuts[1:]):
        m = order[lo:hi]
        s = plan.surface[m[0]]
        if len(m) < 2:
            continue
        reach = max(p.lateral_steps * plan.step_max_s[s], math.hypot(plan.vert_max_s[s], p.convergent_steps * plan.step_max_s[s]))
        radius = reach + math.hypot(tol_h[m].max(), tol_v[m].max()) + 1e-9
        # the set of pairs within the radius does not depend on the tree's shape: build the quick one
        tree = cKDTree(plan.f[m], balanced_tree=False, compact_nodes=False)
        cand = tree.query_pairs(radius, output_type="ndarray")
        keys.append((m[cand[:, 0]] << shift) | m[cand[:, 1]])  # m ascending: cand i < j keeps i < j
    key = _empty(sum(len(k) for k in keys), np.int64)
    at = 0
    for k in keys:
        key[at:at + len(k)] = k
        at += len(k)
    key.sort()
    return key, shift


def _links(plan: _Plan, cand: tuple[np.ndarray, int], p: PairParams, tol_h: np.ndarray,
           tol_v: np.ndarray) -> list[tuple[np.ndarray, ...]]:
    """The kind tests on the sorted candidates, chunk by chunk: integer codes first, then the
    flown-vs-planned offsets and the overlap on what has a kind. Returns, per chunk, sorted
    rank pairs ``a, b, bits, step, score, distance``."""
    keys, shift = cand
    mask = (1 << shift) - 1
    steps, csteps = p.lateral_steps, p.convergent_steps
    wp, line, station, period, closed = plan.wp, plan.line, plan.station, plan.period, plan.closed
    nnu, nnd, centre, al, ast = plan.nn_up_i, plan.nn_dn_i, plan.is_centre, plan.aims_line, plan.aims_station
    sh = {k: np.uint8(math.log2(_BIT[k])) for k in ("station", "convergent", "lateral", "vertical")}
    idx = plan.idx.astype(np.int32) if len(plan.idx) and plan.idx[-1] < 2**31 else plan.idx

    def chunk(s: int) -> tuple[np.ndarray, ...]:
        key = keys[s:s + _CHUNK]
        i, j = key >> shift, key & mask
        wi, wj, li, lj, si, sj = wp.take(i), wp.take(j), line.take(i), line.take(j), station.take(i), station.take(j)
        other = li != lj
        same_wp = wi == wj
        same_line = ~(other | same_wp)
        k = np.abs(si - sj)
        per = period.take(li)
        k = np.where(same_line, np.where(closed.take(li), np.minimum(k, per - k), k), 0)
        bits = same_wp.view(np.uint8) << sh["station"]
        bits |= (same_line & (k >= 1) & (k <= steps)).view(np.uint8) << sh["lateral"]
        vert = (nnu.take(i) == wj) | (nnd.take(i) == wj) | (nnu.take(j) == wi) | (nnd.take(j) == wi)
        bits |= (other & vert).view(np.uint8) << sh["vertical"]
        for t, c, lc, sc in ((i, j, lj, sj), (j, i, li, si)):
            hit = other & centre.take(c) & (lc == al.take(t))
            d = np.abs(sc - ast.take(t))
            pc_ = period.take(lc)
            hit &= np.where(closed.take(lc), np.minimum(d, pc_ - d), d) <= csteps
            bits |= hit.view(np.uint8) << sh["convergent"]
        keep = np.flatnonzero(bits)
        i, j, bits, k = i.take(keep), j.take(keep), bits.take(keep), k.take(keep)
        dfx, dfy, dfz = plan.fx.take(j) - plan.fx.take(i), plan.fy.take(j) - plan.fy.take(i), plan.fz.take(j) - plan.fz.take(i)
        dqx, dqy, dqz = plan.qx.take(j) - plan.qx.take(i), plan.qy.take(j) - plan.qy.take(i), plan.qz.take(j) - plan.qz.take(i)
        th = np.maximum(tol_h.take(i), tol_h.take(j))
        geo = _within(dfx, dfy, dqx, dqy, th) & (np.abs(dfz - dqz) <= np.maximum(tol_v.take(i), tol_v.take(j)))
        geo = np.flatnonzero(geo)
        i, j, bits, k = i.take(geo), j.take(geo), bits.take(geo), k.take(geo)
        score = _overlap(plan, i, j)
        good = np.flatnonzero(score >= p.min_overlap)
        dfx, dfy, dfz = dfx.take(geo).take(good), dfy.take(geo).take(good), dfz.take(geo).take(good)
        dist = np.sqrt((dfx * dfx + dfy * dfy) + dfz * dfz)  # as numpy's norm sums: (x² + y²) + z²
        bits, k = bits.take(good), k.take(good)
        return (idx.take(i.take(good)), idx.take(j.take(good)), bits,
                np.where(bits & _BIT["lateral"], k, 0), score.take(good), dist)

    starts = range(0, len(keys), _CHUNK)
    if _WORKERS > 1 and len(starts) > 1:  # numpy lets go of the GIL inside each step
        with ThreadPoolExecutor(_WORKERS) as pool:
            return list(pool.map(chunk, starts))
    return [chunk(s) for s in starts]


def _within(dfx: np.ndarray, dfy: np.ndarray, dqx: np.ndarray, dqy: np.ndarray, tol: np.ndarray) -> np.ndarray:
    """``|hypot(dfx, dfy) - hypot(dqx, dqy)| <= tol``, exactly as written, with the slow
    ``hypot`` only where sqrt(x² + y²) (within a few ulp of it) leaves the answer in doubt."""
    rf, rq = np.sqrt(dfx * dfx + dfy * dfy), np.sqrt(dqx * dqx + dqy * dqy)
    e = np.abs(rf - rq)
    slack = 1e-12 * (rf + rq) + 1e-300
    out = e <= tol
    doubt = np.flatnonzero(~(np.abs(e - tol) > slack))  # NaN lands here too
    if len(doubt):
        out[doubt] = np.abs(np.hypot(dfx[doubt], dfy[doubt]) - np.hypot(dqx[doubt], dqy[doubt])) <= tol[doubt]
    return out


def _cross(plan: _Plan, p: PairParams) -> tuple[np.ndarray, ...]:
    """Cross-surface links by view overlap, one KD-tree of aim points per surface."""
    ok = np.isfinite(plan.aim).all(axis=1) & np.isfinite(plan.w)
    reach = p.cross_reach * float(np.nanmax(plan.w[ok])) if ok.any() else 0.0
    out_i, out_j = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)]
    okr = np.flatnonzero(ok)
    order = okr[np.argsort(plan.surface[okr], kind="stable")]
    cuts = np.flatnonzero(np.r_[True, plan.surface[order][1:] != plan.surface[order][:-1], True]) if len(order) else []
    members = {int(plan.surface[order[lo]]): order[lo:hi] for lo, hi in zip(cuts[:-1], cuts[1:])}
    surfaces = sorted(members)
    trees = {s: cKDTree(plan.aim[m]) for s, m in members.items()}
    boxes = {s: (plan.aim[m].min(axis=0) - reach, plan.aim[m].max(axis=0) + reach) for s, m in members.items()}
    for n1, s1 in enumerate(surfaces):
        for s2 in surfaces[n1 + 1:]:
            lo1, hi1 = boxes[s1]
            lo2, hi2 = boxes[s2]
            if np.any(hi1 < lo2) or np.any(hi2 < lo1):
                continue
            sm = trees[s1].sparse_distance_matrix(trees[s2], reach, output_type="ndarray")
            out_i.append(members[s1][sm["i"].astype(np.int64)])
            out_j.append(members[s2][sm["j"].astype(np.int64)])
    i, j = np.concatenate(out_i), np.concatenate(out_j)
    cosang = np.clip(np.einsum("ij,ij->i", plan.dir[i], plan.dir[j]), -1.0, 1.0)
    d = np.linalg.norm(plan.aim[j] - plan.aim[i], axis=1)
    lim = p.cross_reach * 0.5 * (plan.w[i] + plan.w[j])
    good = (cosang >= math.cos(math.radians(p.cross_max_angle_deg))) & (d < lim)
    i, j = i[good], j[good]
    score = (1.0 - d[good] / lim[good]) * cosang[good]
    if p.cross_max_per_image is not None and len(i):
        keep = np.ones(len(i), bool)  # mutual: among the best of both images
        for end in (i, j):
            o = np.lexsort((-score, end))
            first = np.r_[0, np.flatnonzero(end[o][1:] != end[o][:-1]) + 1]
            rank = np.arange(len(o)) - np.repeat(first, np.diff(np.r_[first, len(o)]))
            keep[o[rank >= p.cross_max_per_image]] = False
        i, j, score = i[keep], j[keep], score[keep]
    return plan.idx[i], plan.idx[j], _empty_bits(len(i), "cross"), np.zeros(len(i), np.int64), score
