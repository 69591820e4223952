"""The flight clock: the order in which a routed plan is flown and the planned time of
every row. The one flight-time rule of the package: routing (sortie times, the packing's
costs), the join (its time model) and the flight simulator all call it.

The rule, with the speeds and times of a :class:`~heritage_survey.plan.route.RouteParams`:

* a straight leg takes ``max(horizontal / speed, vertical / rate)``: the survey speed
  between two photo rows of one line (same ``surface_id`` and ``line``), the cruise speed
  otherwise (between lines, on transits, to and from the take-off point); the climb or
  descent rate vertically (:func:`leg_time_s`);
* every waypoint moved to costs ``hover_s`` (braking, settling);
* every photo costs ``photo_s``, counted after the photo;
* every change of gimbal pitch between two consecutive photos of a sortie costs
  ``gimbal_s``, counted before the photo.

Examples
--------
Two stations 4 m apart on a ring, three shots each, then a climb of 6 m to a transit
waypoint (survey speed 2 m/s, climb 3 m/s, hover 1 s, photo 2 s, gimbal 1 s):

>>> import pandas as pd
>>> from heritage_survey.plan.route import RouteParams
>>> rows = pd.DataFrame({"surface_id": ["A"] * 6 + ["A>B"], "line": 0,
...     "shot": ["down", "center", "up", "up", "center", "down", "transit"],
...     "x_m": [0, 0, 0, 4, 4, 4, 4.0], "y_m": 0.0, "z_m": [30.0] * 6 + [36.0],
...     "pitch_deg": [-20, 0, 20, 20, 0, -20, 20.0], "sortie": 0})
>>> planned_times(rows, RouteParams(takeoff_xyz_m=(0, 0, 0))).time_s.tolist()
[0.0, 3.0, 6.0, 11.0, 14.0, 17.0, 22.0]
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import pandas as pd

if TYPE_CHECKING:  # RouteParams (route.py) calls this module; the types only are needed here
    from .route import RouteParams

__all__ = ["PlannedTimes", "flight_order", "flight_times", "leg_time_s", "planned_times", "sortie_times_s",
           "stop_time_s"]

#: Two consecutive rows closer than this (metres, per axis) are one waypoint.
SAME_WAYPOINT_M = 1e-6


class PlannedTimes(NamedTuple):
    """Planned times of the rows of a stations table in flight order."""

    #: seconds from the sortie's first row
    time_s: np.ndarray
    #: the sortie of each row (0 where the table has no ``sortie`` column)
    sortie: np.ndarray


def leg_time_s(route: RouteParams, a: Any, b: Any, survey: Any) -> Any:
    """Time of straight legs from ``a`` to ``b`` ((3,) or (N, 3), local metres): the
    larger of the horizontal time (survey speed where ``survey``, else cruise speed) and
    the vertical time (climb or descent rate).

    >>> from heritage_survey.plan.route import RouteParams
    >>> leg_time_s(RouteParams(takeoff_xyz_m=(0, 0, 0)), [0, 0, 0], [10.0, 0, 9.0], True)
    5.0
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    d = b - a
    h = np.hypot(d[..., 0], d[..., 1])
    tv = np.where(d[..., 2] > 0, d[..., 2] / route.climb_speed_mps, -d[..., 2] / route.descent_speed_mps)
    t = np.maximum(h / np.where(survey, route.survey_speed_mps, route.cruise_speed_mps), tv)
    return float(t) if t.ndim == 0 else t


def stop_time_s(route: RouteParams, n_photos: int, n_pitch_changes: int) -> float:
    """Time spent at one waypoint: ``hover_s``, ``photo_s`` per photo and ``gimbal_s`` per
    change of pitch between its photos.

    >>> from heritage_survey.plan.route import RouteParams
    >>> stop_time_s(RouteParams(takeoff_xyz_m=(0, 0, 0)), 3, 2)
    9.0
    """
    return route.hover_s + route.photo_s * n_photos + route.gimbal_s * n_pitch_changes


def flight_order(stations: pd.DataFrame) -> np.ndarray:
    """Row positions of a stations table in flight order: by ``sortie``, ``order`` where
    the table has them, else as the rows stand (transit rows included).

    >>> flight_order(pd.DataFrame({"sortie": [1, 0, 0], "order": [0, 1, 0]})).tolist()
    [2, 1, 0]
    """
    keys = [k for k in ("sortie", "order") if k in stations.columns]
    if not keys:
        return np.arange(len(stations))
    cols = [stations[k].to_numpy() for k in reversed(keys)]
    return np.lexsort([np.arange(len(stations))] + cols)


def _steps(st: pd.DataFrame, route: RouteParams) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per row: the time from the previous row to this one (0 on a sortie's first row),
    the sortie, the positions and whether the row is a photo."""
    n = len(st)
    xyz = st[["x_m", "y_m", "z_m"]].to_numpy(dtype=float)
    photo = (st["shot"] != "transit").to_numpy()
    pitch = st["pitch_deg"].to_numpy(dtype=float)
    sortie = st["sortie"].to_numpy(dtype=np.int64) if "sortie" in st.columns else np.zeros(n, np.int64)
    key = (st["surface_id"].astype(str) + "/" + st["line"].astype(str)).to_numpy()
    step = np.zeros(n)
    if n > 1:
        moved = ~np.all(np.abs(np.diff(xyz, axis=0)) <= SAME_WAYPOINT_M, axis=1)
        survey = (key[1:] == key[:-1]) & photo[1:] & photo[:-1]
        step[1:] = np.where(moved, leg_time_s(route, xyz[:-1], xyz[1:], survey) + route.hover_s, 0.0)
        step[1:] += np.where(photo[:-1], route.photo_s, 0.0)
    pi = np.flatnonzero(photo)
    if pi.size > 1:
        chg = (np.abs(np.diff(pitch[pi])) > 1e-6) & (sortie[pi[1:]] == sortie[pi[:-1]])
        np.add.at(step, pi[1:][chg], route.gimbal_s)
    first = np.r_[True, sortie[1:] != sortie[:-1]] if n else np.zeros(0, bool)
    step[first] = 0.0
    return step, sortie, xyz, photo


def planned_times(stations: pd.DataFrame, route: RouteParams) -> PlannedTimes:
    """Planned time of every row of a stations table in flight order (transit rows
    included), in seconds from its sortie's first row.

    Parameters
    ----------
    stations
        Rows in flight order (``stations.iloc[flight_order(stations)]``) with ``x_m, y_m,
        z_m``, ``shot``, ``pitch_deg``, ``surface_id``, ``line`` and optionally ``sortie``.
    route
        The speeds and times (:class:`~heritage_survey.plan.route.RouteParams`).
    """
    step, sortie, _, _ = _steps(stations, route)
    return PlannedTimes(_from_sortie_start(step, sortie), sortie)


def _from_sortie_start(step: np.ndarray, sortie: np.ndarray) -> np.ndarray:
    """Cumulative steps, restarted at each sortie's first row."""
    if not len(step):
        return step
    t = np.cumsum(step)
    first = np.r_[True, sortie[1:] != sortie[:-1]]
    return t - np.maximum.accumulate(np.where(first, t, -np.inf))


def _sortie_bounds(sortie: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    first = np.flatnonzero(np.r_[True, sortie[1:] != sortie[:-1]])
    last = np.r_[first[1:] - 1, len(sortie) - 1]
    return first, last


def sortie_times_s(stations: pd.DataFrame, route: RouteParams) -> pd.Series:
    """Flight time of each sortie of a routed stations table in flight order, take-off
    and return legs included: the climb from the take-off point to the first row and its
    hover, the rows' planned times, the last photo, and the leg back.

    >>> import pandas as pd
    >>> from heritage_survey.plan.route import RouteParams
    >>> rows = pd.DataFrame({"surface_id": "A", "line": 0, "shot": "center", "x_m": [10.0, 14.0],
    ...     "y_m": 0.0, "z_m": 30.0, "pitch_deg": 0.0, "sortie": 0})
    >>> sortie_times_s(rows, RouteParams(takeoff_xyz_m=(10.0, 0, 0))).tolist()
    [33.0]
    """
    step, sortie, xyz, photo = _steps(stations, route)
    if not len(step):
        return pd.Series([], dtype=float, name="time_s")
    first, last = _sortie_bounds(sortie)
    rel = _from_sortie_start(step, sortie)
    takeoff = np.asarray(route.takeoff_xyz_m, dtype=float)
    t = (leg_time_s(route, takeoff, xyz[first], False) + route.hover_s + rel[last]
         + np.where(photo[last], route.photo_s, 0.0) + leg_time_s(route, xyz[last], takeoff, False))
    return pd.Series(np.atleast_1d(t), index=pd.Index(sortie[first], name="sortie"), name="time_s")


def flight_times(stations: pd.DataFrame, route: RouteParams, *, battery_change_s: float,
                 takeoff_xyz_m: Any = None, photo_s: float | None = None) -> np.ndarray:
    """Time of every row of a stations table in flight order, in seconds from the first
    take-off: each sortie starts with the climb from the take-off point (no hover), and
    between sorties the aircraft flies back, spends ``battery_change_s`` on the ground and
    climbs to the next sortie's first row.

    Parameters
    ----------
    stations, route
        As :func:`planned_times`.
    battery_change_s
        Time on the ground between sorties.
    takeoff_xyz_m
        Take-off point, local (default ``route.takeoff_xyz_m``).
    photo_s
        Time per photo, where it differs from ``route.photo_s``.
    """
    if photo_s is not None:
        route = replace(route, photo_s=photo_s)
    T = np.asarray(route.takeoff_xyz_m if takeoff_xyz_m is None else takeoff_xyz_m, dtype=float)
    step, sortie, xyz, photo = _steps(stations, route)
    rel = _from_sortie_start(step, sortie)
    if not len(rel):
        return rel
    first, last = _sortie_bounds(sortie)
    start = np.empty(len(first))
    start[0] = leg_time_s(route, T, xyz[first[0]], False)
    for k in range(1, len(first)):
        end = start[k - 1] + rel[last[k - 1]] + (route.photo_s if photo[last[k - 1]] else 0.0)
        start[k] = (end + leg_time_s(route, xyz[last[k - 1]], T, False) + battery_change_s
                    + leg_time_s(route, T, xyz[first[k]], False))
    return rel + np.repeat(start, last - first + 1)
