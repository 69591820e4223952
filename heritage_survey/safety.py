"""Safety checks of a flight plan against the coarse model: clearance, heights, legs, gimbal.

A plan is safe when every waypoint keeps ``clearance_m`` from every point of the coarse
cloud, every leg between consecutive waypoints does too (along its whole length, not only
at its ends), heights stay within the minimum safe height and the legal ceiling, gimbal
pitch stays within the camera's range and the waypoint count within the app's limit.
:func:`check_plan` returns the violations as a table (empty = safe); exporters refuse
while any remain (:func:`ensure_safe`).

Everything is in the local frame (metres, z up, z = 0 at the building's foot).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from ._checks import as_points, integer, non_negative, number, positive
from .errors import GeometryError, ParameterError, TableError, UnsafePlanError
from .tables import STATIONS, validate

__all__ = [
    "SafetySettings",
    "Obstacles",
    "LegClearance",
    "VIOLATION_COLUMNS",
    "RULES",
    "check_plan",
    "ensure_safe",
    "flight_waypoints",
]

log = logging.getLogger(__name__)

#: Columns of the violations table returned by :func:`check_plan`.
VIOLATION_COLUMNS = ("item", "rule", "value", "limit", "x_m", "y_m", "z_m")
#: The rules :func:`check_plan` applies, as named in its ``rule`` column.
RULES = ("clearance", "leg_clearance", "min_height", "max_height", "pitch_range", "waypoint_count")

#: Legs that come within half a sample spacing of the limit are resampled finer, down to this.
_LEG_TOLERANCE_M = 1e-3
_REFINE = 8
#: Rounding slack of the gimbal check (as in heritage_survey.camera).
_PITCH_EPS_DEG = 1e-9


@dataclass(frozen=True)
class SafetySettings:
    """Limits a plan must keep; None means no limit.

    Parameters
    ----------
    clearance_m
        Smallest distance from any waypoint, and any point of any leg, to the coarse cloud.
    min_height_m
        Lowest local z allowed (the study's minimum safe height 30 m is ``min_height_m=30``).
    max_height_m
        Highest local z allowed (e.g. 120 m above take-off, the legal ceiling, expressed in
        the local frame).
    leg_step_m
        Spacing of the samples along each leg (refined automatically near the limit).
    max_waypoints
        Most waypoints in one sortie (one mission file) -- the app's limit.
    pitch_min_deg, pitch_max_deg
        Gimbal pitch range (0 horizontal, negative down); see :meth:`for_camera`.

    Examples
    --------
    >>> SafetySettings(clearance_m=6.0, min_height_m=30.0).clearance_m
    6.0
    >>> SafetySettings(leg_step_m=0)
    Traceback (most recent call last):
    ...
    heritage_survey.errors.ParameterError: parameter 'leg_step_m' in SafetySettings is 0; expected a number > 0
    """

    clearance_m: float = 5.0
    min_height_m: float | None = None
    max_height_m: float | None = None
    leg_step_m: float = 0.5
    max_waypoints: int | None = None
    pitch_min_deg: float | None = None
    pitch_max_deg: float | None = None

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        w = "SafetySettings"
        set_("clearance_m", non_negative("clearance_m", self.clearance_m, where=w))
        set_("min_height_m", number("min_height_m", self.min_height_m, allow_none=True, where=w))
        set_("max_height_m", number("max_height_m", self.max_height_m, allow_none=True, where=w))
        set_("leg_step_m", positive("leg_step_m", self.leg_step_m, where=w))
        set_("pitch_min_deg", number("pitch_min_deg", self.pitch_min_deg, low=-180.0, high=180.0, allow_none=True,
                                     where=w))
        set_("pitch_max_deg", number("pitch_max_deg", self.pitch_max_deg, low=-180.0, high=180.0, allow_none=True,
                                     where=w))
        if self.min_height_m is not None and self.max_height_m is not None and self.max_height_m <= self.min_height_m:
            raise ParameterError("max_height_m", self.max_height_m, f"a height > min_height_m={self.min_height_m}")
        if (self.pitch_min_deg is not None and self.pitch_max_deg is not None
                and self.pitch_max_deg < self.pitch_min_deg):
            raise ParameterError("pitch_max_deg", self.pitch_max_deg, f"an angle >= pitch_min_deg={self.pitch_min_deg}")
        mw = self.max_waypoints
        if mw is not None:
            set_("max_waypoints", integer("max_waypoints", mw, low=1, where=w))

    @classmethod
    def for_camera(cls, camera: Any, **kw: Any) -> "SafetySettings":
        """Settings with the gimbal range of ``camera`` (anything with ``pitch_min_deg`` and
        ``pitch_max_deg``: a :class:`heritage_survey.camera.Camera`, or an
        :class:`heritage_survey.aircraft.Aircraft`, whose ``max_waypoints`` is taken too);
        ``kw`` sets the rest and wins.

        Examples
        --------
        >>> from types import SimpleNamespace
        >>> cam = SimpleNamespace(pitch_min_deg=-90.0, pitch_max_deg=30.0)
        >>> s = SafetySettings.for_camera(cam, min_height_m=30.0)
        >>> (s.pitch_min_deg, s.pitch_max_deg, s.min_height_m)
        (-90.0, 30.0, 30.0)
        """
        names = {f.name for f in fields(cls)}
        bad = sorted(set(kw) - names)
        if bad:
            raise ParameterError(bad[0], kw[bad[0]], "one of " + ", ".join(sorted(names)))
        for attr in ("pitch_min_deg", "pitch_max_deg"):
            if not hasattr(camera, attr):
                raise ParameterError("camera", camera, f"an object with {attr} (a heritage_survey Camera)")
        kw.setdefault("pitch_min_deg", float(camera.pitch_min_deg))
        kw.setdefault("pitch_max_deg", float(camera.pitch_max_deg))
        if getattr(camera, "max_waypoints", None) is not None:  # an Aircraft knows its app's limit
            kw.setdefault("max_waypoints", int(camera.max_waypoints))
        return cls(**kw)


class LegClearance(NamedTuple):
    """Smallest clearance found along each leg (inf where nothing lies within the search
    radius), and the point of the leg where it was found."""

    clearance_m: np.ndarray
    worst_xyz: np.ndarray


@dataclass(frozen=True, eq=False)
class Obstacles:
    """The coarse cloud as a KD-tree, for clearance queries; build with :meth:`from_points`.

    Attributes
    ----------
    tree
        :class:`scipy.spatial.cKDTree` on the kept points (built once).
    n_points
        Points given; ``tree.n`` of them are kept (fewer after voxel thinning).
    voxel_m
        Voxel size of the thinning, or None.
    margin_m
        How much farther the nearest kept point can be than the nearest given point
        (0 without thinning, at most ``voxel_m * sqrt(3) / 2`` with it). Every distance
        this class reports has it subtracted already: distances are never overestimated.
    z_max_m
        Top of the cloud (local z), e.g. for a transit ceiling.
    """

    tree: cKDTree
    n_points: int
    voxel_m: float | None
    margin_m: float
    lo_m: np.ndarray
    hi_m: np.ndarray

    @property
    def z_max_m(self) -> float:
        return float(self.hi_m[2])

    @classmethod
    def from_points(cls, xyz_local: Any, *, voxel_m: float | None = None) -> "Obstacles":
        """Build the KD-tree of a cloud given in the local frame.

        Parameters
        ----------
        xyz_local
            (N, 3) points, local frame, metres. Not modified.
        voxel_m
            If given, keep one point per cube of this size -- the cube's centre -- before
            building the tree (faster on dense clouds). Every point of a cube lies within
            ``voxel_m * sqrt(3) / 2`` of its centre, so the nearest kept point is at most
            that much farther than the nearest real one; the exact largest such offset over
            the cloud is stored as :attr:`margin_m` and subtracted from every distance, so
            thinning only ever makes checks stricter: a reported distance lies between the
            true one minus ``2 * margin_m`` (at most ``voxel_m * sqrt(3)``) and the true one.

        Raises
        ------
        GeometryError
            Empty cloud, or non-finite coordinates.
        ParameterError
            ``voxel_m`` not a positive number.

        Examples
        --------
        >>> import numpy as np
        >>> obs = Obstacles.from_points(np.zeros((1, 3)))
        >>> float(obs.clearance_m([[3.0, 4.0, 0.0]])[0])
        5.0
        """
        a = as_points(xyz_local, "xyz_local")
        if len(a) == 0:
            raise GeometryError("obstacle cloud is empty; give the coarse cloud's points in the local frame")
        bad = ~np.isfinite(a).all(axis=1)
        if bad.any():
            raise GeometryError(f"obstacle cloud has {int(bad.sum())} points with NaN or inf coordinates "
                                f"(first at row {int(np.flatnonzero(bad)[0])}); drop them first")
        v = positive("voxel_m", voxel_m, allow_none=True)
        lo, hi = a.min(axis=0), a.max(axis=0)
        margin = 0.0
        pts = a
        if v is not None:
            ijk = np.floor((a - lo) / v).astype(np.int64)
            dims = ijk.max(axis=0) + 1
            if float(dims[0]) * float(dims[1]) * float(dims[2]) < 2.0**62:
                key = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
                uniq, inverse = np.unique(key, return_inverse=True)
                cells = np.stack([uniq // (dims[1] * dims[2]), (uniq // dims[2]) % dims[1], uniq % dims[2]], axis=1)
            else:  # pragma: no cover - needs a cloud ~1e6 voxels wide on every axis
                cells, inverse = np.unique(ijk, axis=0, return_inverse=True)
            pts = lo + (cells + 0.5) * v
            margin = float(np.sqrt(((a - pts[inverse.ravel()]) ** 2).sum(axis=1)).max())
            log.debug("voxel thinning %.3f m: %d -> %d points, margin %.4f m", v, len(a), len(pts), margin)
        tree = cKDTree(pts, leafsize=16, balanced_tree=False, compact_nodes=False, copy_data=pts is a)
        return cls(tree=tree, n_points=len(a), voxel_m=v, margin_m=margin, lo_m=lo, hi_m=hi)

    def clearance_m(self, xyz: Any, *, upper_bound_m: float = np.inf) -> np.ndarray:
        """Distance from each point to the nearest obstacle point (minus :attr:`margin_m`);
        ``inf`` where it exceeds ``upper_bound_m`` (a bound speeds the search up)."""
        q = as_points(xyz, "xyz")
        if len(q) == 0:
            return np.empty(0)
        ub = upper_bound_m + self.margin_m if np.isfinite(upper_bound_m) else np.inf
        d, _ = self.tree.query(q, k=1, distance_upper_bound=ub, workers=-1)
        return d - self.margin_m

    def legs_clearance(self, starts: Any, ends: Any, *, limit_m: float, step_m: float = 0.5) -> LegClearance:
        """Smallest clearance along each straight leg ``starts[i] -> ends[i]``.

        All legs are sampled at once every ``step_m`` (one KD-tree query for all samples).
        A leg whose samples all clear ``limit_m`` by at least half their spacing is clear
        along its whole length (distance to a point set changes no faster than position);
        legs closer than that are resampled finer, down to 1 mm, so a leg is reported clear
        only if every point of it keeps ``limit_m`` to within 1 mm. Where a leg breaks the
        limit, the value is the exact smallest clearance around its closest sample (at most
        half a sample spacing above the leg's true minimum); legs with nothing within ``limit_m + step_m / 2``
        report ``inf``.

        Examples
        --------
        >>> import numpy as np
        >>> obs = Obstacles.from_points([[0.0, 0.0, 0.0]])
        >>> r = obs.legs_clearance([[-10.0, 2.0, 0.0]], [[10.0, 2.0, 0.0]], limit_m=5.0)
        >>> round(float(r.clearance_m[0]), 3), r.worst_xyz[0].round(3).tolist()
        (2.0, [0.0, 2.0, 0.0])
        """
        a = as_points(starts, "starts")
        b = as_points(ends, "ends")
        if a.shape != b.shape:
            raise ParameterError("ends", f"shape {b.shape}", f"the shape of starts, {a.shape}")
        limit = non_negative("limit_m", limit_m)
        step = positive("step_m", step_m)
        nleg = len(a)
        best = np.full(nleg, np.inf)
        worst = np.full((nleg, 3), np.nan)
        if nleg == 0:
            return LegClearance(best, worst)
        length = np.linalg.norm(b - a, axis=1)
        nseg = np.maximum(1, np.ceil(length / step)).astype(np.int64)
        # intervals [t0, t0 + dt] of each leg, sampled at their midpoints
        leg = np.repeat(np.arange(nleg), nseg)
        first = np.cumsum(nseg) - nseg
        k = np.arange(len(leg)) - np.repeat(first, nseg)
        dt = 1.0 / nseg[leg]
        t0 = k * dt
        ub = limit + step / 2.0 + self.margin_m
        broken = np.zeros(nleg, dtype=bool)
        w_t0 = np.zeros(nleg)
        w_dt = np.ones(nleg)
        while len(leg):
            tm = t0 + dt / 2.0
            p = a[leg] + tm[:, None] * (b[leg] - a[leg])
            d, _ = self.tree.query(p, k=1, distance_upper_bound=ub, workers=-1)
            d = d - self.margin_m
            half = dt * length[leg] / 2.0
            # smallest sample per leg (first in flight order on ties)
            order = np.lexsort((tm, d, leg))
            lg, first_of = np.unique(leg[order], return_index=True)
            sel = order[first_of]
            better = d[sel] < best[lg]
            best[lg[better]] = d[sel][better]
            worst[lg[better]] = p[sel][better]
            w_t0[lg[better]] = t0[sel][better]
            w_dt[lg[better]] = dt[sel][better]
            broken[leg[d < limit]] = True
            refine = (d - half < limit) & (d >= limit) & (half > _LEG_TOLERANCE_M) & ~broken[leg]
            if not refine.any():
                break
            leg = np.repeat(leg[refine], _REFINE)
            sub = np.tile(np.arange(_REFINE), int(refine.sum()))
            ndt = np.repeat(dt[refine] / _REFINE, _REFINE)
            t0 = np.repeat(t0[refine], _REFINE) + sub * ndt
            dt = ndt
        bad = np.flatnonzero(best < limit)
        if len(bad):
            self._exact_minimum(a, b, bad, best, worst, w_t0, w_dt, length)
        return LegClearance(best, worst)

    def _exact_minimum(self, a: np.ndarray, b: np.ndarray, bad: np.ndarray, best: np.ndarray,
                       worst: np.ndarray, t0: np.ndarray, dt: np.ndarray, length: np.ndarray) -> None:
        """Replace the sampled minimum of each leg in ``bad`` by the exact minimum over the
        interval around its closest sample (in place)."""
        s0 = a[bad] + t0[bad, None] * (b[bad] - a[bad])
        s1 = a[bad] + (t0[bad] + dt[bad])[:, None] * (b[bad] - a[bad])
        mid = (s0 + s1) / 2.0
        radius = best[bad] + self.margin_m + dt[bad] * length[bad] / 2.0 + 1e-9
        cand = self.tree.query_ball_point(mid, r=radius, workers=-1)
        data = self.tree.data
        for j, i in enumerate(bad):
            if not len(cand[j]):
                continue
            q = data[np.sort(np.asarray(cand[j], dtype=np.int64))]
            u = s1[j] - s0[j]
            uu = float(u @ u)
            t = np.clip(((q - s0[j]) @ u) / uu, 0.0, 1.0) if uu > 0 else np.zeros(len(q))
            closest = s0[j] + t[:, None] * u
            dist = np.linalg.norm(q - closest, axis=1) - self.margin_m
            k = int(np.argmin(dist))
            if dist[k] < best[i]:
                best[i] = dist[k]
                worst[i] = closest[k]


def _empty_violations() -> pd.DataFrame:
    return pd.DataFrame({
        "item": pd.Series([], dtype=object), "rule": pd.Series([], dtype=object),
        **{c: pd.Series([], dtype=float) for c in VIOLATION_COLUMNS[2:]},
    })


def flight_waypoints(stations: pd.DataFrame) -> pd.DataFrame:
    """The unique positions of a stations table in flight order.

    Flight order is the ``order`` column where present, else table order; grouped by
    ``sortie`` where present. Returns one row per waypoint: ``waypoint_id``, ``sortie``
    (0 when the table has none), ``x_m, y_m, z_m``, ``n_shots``.

    Raises
    ------
    TableError
        A waypoint whose shots are not at one position, or that appears in two sorties.

    Examples
    --------
    >>> import pandas as pd
    >>> t = pd.DataFrame({"waypoint_id": ["b", "a", "b"], "x_m": [1.0, 0.0, 1.0],
    ...                   "y_m": [0.0, 0.0, 0.0], "z_m": [5.0, 5.0, 5.0], "order": [0, 2, 1]})
    >>> flight_waypoints(t)["waypoint_id"].tolist()
    ['b', 'a']
    """
    for c in ("waypoint_id", "x_m", "y_m", "z_m"):
        if c not in stations.columns:
            raise TableError(f"stations table: missing column {c!r}; a stations table needs waypoint_id, x_m, y_m, z_m")
    n = len(stations)
    sortie = stations["sortie"].to_numpy() if "sortie" in stations.columns else np.zeros(n, dtype=np.int64)
    order = stations["order"].to_numpy() if "order" in stations.columns else np.arange(n)
    idx = np.lexsort((np.arange(n), order, sortie))
    t = pd.DataFrame({
        "waypoint_id": stations["waypoint_id"].to_numpy()[idx],
        "sortie": np.asarray(sortie)[idx].astype(np.int64),
        "x_m": stations["x_m"].to_numpy(dtype=float)[idx],
        "y_m": stations["y_m"].to_numpy(dtype=float)[idx],
        "z_m": stations["z_m"].to_numpy(dtype=float)[idx],
    })
    g = t.groupby("waypoint_id", sort=False)
    spread = (g[["x_m", "y_m", "z_m"]].max() - g[["x_m", "y_m", "z_m"]].min()).max(axis=1)
    moved = spread[spread > 1e-6]
    if len(moved):
        raise TableError(f"stations table: the shots of waypoint {moved.index[0]!r} are not at one position "
                         f"(they differ by {moved.iloc[0]:.3g} m); shots of a waypoint must share x_m, y_m, z_m")
    ns = g["sortie"].nunique()
    split = ns[ns > 1]
    if len(split):
        raise TableError(f"stations table: waypoint {split.index[0]!r} appears in more than one sortie")
    wp = g.first().reset_index()
    wp["n_shots"] = g.size().to_numpy()
    return wp[["waypoint_id", "sortie", "x_m", "y_m", "z_m", "n_shots"]]


#: ground relief and cloud noise allowed under the take-off climb, on top of the clearance
TAKEOFF_RELIEF_M = 1.0


def takeoff_floor_m(takeoff_z_m: float, clearance_m: float, min_height_m: float | None = None) -> float:
    """Height (local z) above which the climb from / descent to the take-off point is checked:
    ``min_height_m`` where set, else the take-off's z + clearance + :data:`TAKEOFF_RELIEF_M`
    (the spot itself stands on the ground, whose points, with their noise, are in the cloud).

    >>> takeoff_floor_m(2.0, 5.0)
    8.0
    """
    return float(min_height_m) if min_height_m is not None else float(takeoff_z_m) + clearance_m + TAKEOFF_RELIEF_M


def _clip_above(a: np.ndarray, b: np.ndarray, floor: float) -> tuple[np.ndarray, np.ndarray] | None:
    """The part of segment a-b above ``floor`` (z), or None."""
    za, zb = a[2], b[2]
    if za <= floor and zb <= floor:
        return None
    if za >= floor and zb >= floor:
        return a, b
    t = (floor - za) / (zb - za)
    c = a + t * (b - a)
    return (c, b) if za < floor else (a, c)


def check_plan(
    stations: pd.DataFrame,
    obstacles: Obstacles | None,
    settings: SafetySettings = SafetySettings(),
    *,
    takeoff_xyz_m: Any = None,
) -> pd.DataFrame:
    """All the safety violations of a plan, one row each (an empty table means safe).

    Waypoints are the unique positions (``waypoint_id``) in flight order (``order`` where
    present, else table order, grouped by ``sortie``). Checked:

    - ``clearance``: each waypoint's distance to the nearest obstacle point >= ``clearance_m``;
    - ``leg_clearance``: each leg between consecutive waypoints of a sortie, sampled every
      ``leg_step_m`` (see :meth:`Obstacles.legs_clearance`), likewise;
    - ``min_height`` / ``max_height``: each waypoint's z within the limits;
    - ``pitch_range``: each shot's ``pitch_deg`` within the gimbal range;
    - ``waypoint_count``: waypoints per sortie (item ``sortie N``) within ``max_waypoints``.

    With ``takeoff_xyz_m``, the legs from the take-off point to each sortie's first waypoint
    and from its last waypoint back are checked too -- but only their part above
    :func:`takeoff_floor_m` (``min_height_m``, or the take-off's z + ``clearance_m`` +
    :data:`TAKEOFF_RELIEF_M`): the take-off spot itself stands near the ground, whose points may be
    in the cloud, and its surroundings are the pilot's to check. A route from
    :func:`heritage_survey.plan.route.route_plan` climbs vertically over the take-off,
    so this exempts only the column right above it.

    Parameters
    ----------
    stations
        A stations table (see :data:`heritage_survey.tables.STATIONS`), local frame.
    obstacles
        The coarse cloud (:meth:`Obstacles.from_points`); None skips the clearance rules.
    settings
        The limits.
    takeoff_xyz_m
        Take-off point (local frame), or None.

    Returns
    -------
    pandas.DataFrame
        Columns ``item`` (shot_id or waypoint_id, ``leg A->B``, ``sortie N``), ``rule``,
        ``value`` (what was found), ``limit`` (what was allowed), ``x_m, y_m, z_m`` (the
        worst point: the waypoint, the leg's closest point, the shot's position), sorted by
        rule then item.

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> obs = Obstacles.from_points(np.zeros((1, 3)))
    >>> t = pd.DataFrame({"shot_id": ["a", "b"], "waypoint_id": ["a", "b"], "surface_id": "A",
    ...     "surface_kind": "plane", "line": 0, "station": [0, 1], "shot": "center",
    ...     "x_m": [-10.0, 10.0], "y_m": [1.0, 1.0], "z_m": [0.0, 0.0], "dir_x": 0.0,
    ...     "dir_y": -1.0, "dir_z": 0.0, "pitch_deg": 0.0, "target_x_m": np.nan,
    ...     "target_y_m": np.nan, "target_z_m": np.nan, "distance_m": np.nan, "gsd_m": np.nan})
    >>> v = check_plan(t, obs, SafetySettings(clearance_m=5.0))
    >>> v[["item", "rule", "value"]].round(2).to_dict("records")
    [{'item': 'leg a->b', 'rule': 'leg_clearance', 'value': 1.0}]
    """
    validate(stations, STATIONS, where="check_plan(stations)",
             require=[c for c in ("sortie", "order") if c in stations.columns])
    if obstacles is not None and not isinstance(obstacles, Obstacles):
        raise ParameterError("obstacles", type(obstacles).__name__, "an Obstacles (Obstacles.from_points(xyz_local)) or None")
    if not isinstance(settings, SafetySettings):
        raise ParameterError("settings", type(settings).__name__, "a SafetySettings")
    takeoff = None
    if takeoff_xyz_m is not None:
        takeoff = as_points(takeoff_xyz_m, "takeoff_xyz_m")
        if takeoff.shape != (1, 3) or not np.isfinite(takeoff).all():
            raise ParameterError("takeoff_xyz_m", takeoff_xyz_m, "one finite (x, y, z) point in the local frame")
        takeoff = takeoff[0]
    s = settings
    rows: list[tuple] = []
    wp = flight_waypoints(stations)
    xyz = wp[["x_m", "y_m", "z_m"]].to_numpy()
    ids = wp["waypoint_id"].to_numpy()

    if s.min_height_m is not None:
        for i in np.flatnonzero(xyz[:, 2] < s.min_height_m):
            rows.append((ids[i], "min_height", xyz[i, 2], s.min_height_m, *xyz[i]))
    if s.max_height_m is not None:
        for i in np.flatnonzero(xyz[:, 2] > s.max_height_m):
            rows.append((ids[i], "max_height", xyz[i, 2], s.max_height_m, *xyz[i]))

    pitch = stations["pitch_deg"].to_numpy(dtype=float)
    sxyz = stations[["x_m", "y_m", "z_m"]].to_numpy(dtype=float)
    shot_ids = stations["shot_id"].to_numpy()
    if s.pitch_min_deg is not None:
        for i in np.flatnonzero(pitch < s.pitch_min_deg - _PITCH_EPS_DEG):
            rows.append((shot_ids[i], "pitch_range", pitch[i], s.pitch_min_deg, *sxyz[i]))
    if s.pitch_max_deg is not None:
        for i in np.flatnonzero(pitch > s.pitch_max_deg + _PITCH_EPS_DEG):
            rows.append((shot_ids[i], "pitch_range", pitch[i], s.pitch_max_deg, *sxyz[i]))

    if s.max_waypoints is not None:
        counts = wp.groupby("sortie", sort=True).size()
        for sortie, n in counts.items():
            if n > s.max_waypoints:
                rows.append((f"sortie {sortie}", "waypoint_count", float(n), float(s.max_waypoints),
                             np.nan, np.nan, np.nan))

    if obstacles is not None and len(xyz):
        c = s.clearance_m
        d = obstacles.clearance_m(xyz, upper_bound_m=c)
        for i in np.flatnonzero(d < c):
            rows.append((ids[i], "clearance", d[i], c, *xyz[i]))
        sortie = wp["sortie"].to_numpy()
        same = sortie[1:] == sortie[:-1]
        starts, ends = list(xyz[:-1][same]), list(xyz[1:][same])
        names = [f"leg {x}->{y}" for x, y in zip(ids[:-1][same], ids[1:][same])]
        if takeoff is not None:
            floor = takeoff_floor_m(takeoff[2], c, s.min_height_m)
            first = np.r_[True, ~same]
            last = np.r_[~same, True]
            for i in np.flatnonzero(first):
                seg = _clip_above(takeoff, xyz[i], floor)
                if seg is not None:
                    starts.append(seg[0]); ends.append(seg[1]); names.append(f"leg takeoff->{ids[i]}")
            for i in np.flatnonzero(last):
                seg = _clip_above(xyz[i], takeoff, floor)
                if seg is not None:
                    starts.append(seg[0]); ends.append(seg[1]); names.append(f"leg {ids[i]}->takeoff")
        if starts:
            r = obstacles.legs_clearance(np.array(starts), np.array(ends), limit_m=c, step_m=s.leg_step_m)
            for i in np.flatnonzero(r.clearance_m < c):
                rows.append((names[i], "leg_clearance", r.clearance_m[i], c, *r.worst_xyz[i]))

    if not rows:
        return _empty_violations()
    out = pd.DataFrame(rows, columns=list(VIOLATION_COLUMNS))
    out["item"] = out["item"].astype(str).astype(object)
    for col in VIOLATION_COLUMNS[2:]:
        out[col] = out[col].astype(float)
    out = out.sort_values(["rule", "item"], kind="mergesort").reset_index(drop=True)
    log.info("check_plan: %d violations (%s)", len(out), ", ".join(sorted(set(out["rule"]))))
    return out


def ensure_safe(stations: pd.DataFrame, obstacles: Obstacles | None,
                settings: SafetySettings = SafetySettings(), *, takeoff_xyz_m: Any = None) -> None:
    """Raise :class:`UnsafePlanError` (with the violations table) if :func:`check_plan`
    finds anything; return None when the plan is safe.

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> t = pd.DataFrame({"shot_id": ["a"], "waypoint_id": ["a"], "surface_id": "A",
    ...     "surface_kind": "plane", "line": 0, "station": 0, "shot": "center", "x_m": 0.0,
    ...     "y_m": 0.0, "z_m": 10.0, "dir_x": 1.0, "dir_y": 0.0, "dir_z": 0.0, "pitch_deg": 0.0,
    ...     "target_x_m": np.nan, "target_y_m": np.nan, "target_z_m": np.nan,
    ...     "distance_m": np.nan, "gsd_m": np.nan})
    >>> ensure_safe(t, None, SafetySettings(min_height_m=30.0))
    Traceback (most recent call last):
    ...
    heritage_survey.errors.UnsafePlanError: plan is unsafe: 1 violation(s): min_height at a (10 < 30)
    """
    v = check_plan(stations, obstacles, settings, takeoff_xyz_m=takeoff_xyz_m)
    if len(v):
        head = "; ".join(f"{r.rule} at {r.item} ({r.value:.3g} {'>' if r.value > r.limit else '<'} {r.limit:.3g})"
                         for r in v.head(3).itertuples())
        more = f" and {len(v) - 3} more" if len(v) > 3 else ""
        raise UnsafePlanError(f"plan is unsafe: {len(v)} violation(s): {head}{more}", violations=v)


def violations_summary(violations: pd.DataFrame, worst: int = 5) -> tuple[pd.DataFrame, pd.DataFrame]:
    """What a surveyor reads of a violations table (:func:`check_plan`): the count per
    rule, and the ``worst`` violations (farthest from their limit).

    Examples
    --------
    >>> v = pd.DataFrame({"item": ["a", "b", "c"], "rule": ["clearance", "clearance", "min height"],
    ...                   "value": [1.0, 4.0, 20.0], "limit": [5.0, 5.0, 30.0]})
    >>> counts, top = violations_summary(v, worst=2)
    >>> counts.to_dict("records"), top["item"].tolist()
    ([{'rule': 'clearance', 'violations': 2}, {'rule': 'min height', 'violations': 1}], ['c', 'a'])
    """
    counts = (violations.groupby("rule", sort=True).size().rename("violations").reset_index()
              if len(violations) else pd.DataFrame({"rule": [], "violations": []}))
    if not len(violations):
        return counts, violations
    miss = (pd.to_numeric(violations["value"], errors="coerce") - pd.to_numeric(violations["limit"], errors="coerce")).abs()
    top = violations.assign(_miss=miss).sort_values(["_miss", "item"], ascending=[False, True], kind="stable")
    return counts, top.drop(columns="_miss").head(worst).reset_index(drop=True)

