"""Simulated flights: the images table a DJI aircraft would leave after flying a plan.

:func:`simulate_flight` flies a stations table (from the planners, routed or not) and
returns an images table as :func:`heritage_survey.io.exif.read_images` would read it from
the aircraft's SD card, plus truth columns (``true_*``) for tests:

- positions with a realistic receiver error (:class:`GnssError`): RTK fixed (about 1.5 cm
  horizontally, 2.5 cm vertically, independent per shot) or plain GNSS (about 1.5 m
  horizontally and 0.5 m vertically, drifting slowly: a first-order Gauss-Markov process
  with a time constant of minutes, so neighbouring shots share most of their error);
- gimbal pitch and yaw with a random error; a few missed shots; a few extra shots
  (a station shot twice, or a stray shot on a leg between waypoints);
- names ``DCIM/100MEDIA/DJI_0001.JPG`` ... in flight order, a new folder (``101MEDIA``)
  after 999 files, numbering from 0001 again (the later duplicates of a bare name are
  renamed by their relative path and flagged in ``error``, as ``read_images`` does);
- times from the flight-time estimate of :mod:`heritage_survey.plan.route` (legs at the
  survey or cruise speed, hover, photo and gimbal times, a battery change between
  sorties), whole seconds as DateTimeOriginal holds them;
- ``rel_alt_m`` above the take-off point (barometric: its own small drift),
  ``h_ellps_m`` / ``abs_alt_m`` / ``alt_ref``, ``rtk_flag`` (50 fixed, 16 single point),
  RTK standard deviations, make ``DJI``, model ``FC6310R`` (Phantom 4 RTK), focal 8.8 mm.

The same seed gives the same table.
"""

from __future__ import annotations

import logging
import math
import uuid
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import pandas as pd

from ..camera import CAMERAS, Camera
from ..errors import ParameterError
from ..frame import LocalFrame
from ..georef import Takeoff, egm96_heights
from ..io.exif import unique_image_names
from ..plan.clock import flight_order, flight_times
from ..plan.route import RouteParams
from ..tables import IMAGES, STATIONS, validate

__all__ = ["GnssError", "simulate_flight", "TRUTH_COLUMNS"]

log = logging.getLogger(__name__)

#: Columns :func:`simulate_flight` adds to the images table (never present in real data).
TRUTH_COLUMNS = ("true_shot_id", "true_kind", "true_x_m", "true_y_m", "true_z_m")
_STRAY_LEG_M = 5.0  # stray shots go on legs at least this long where the flight has any


@dataclass(frozen=True)
class GnssError:
    """Position error model of the aircraft's receiver.

    Parameters
    ----------
    horizontal_sd_m
        RMS of the horizontal error (both axes together; each axis gets it / sqrt 2).
    vertical_sd_m
        Standard deviation of the vertical error.
    time_constant_s
        Correlation time of the error (first-order Gauss-Markov); None: independent per shot.
    white_sd_m
        Extra independent error per shot and axis, on top of the correlated part.
    baro_sd_m
        Standard deviation of the barometric ``rel_alt_m`` error (Gauss-Markov with the
        same time constant, or independent).
    rtk_flag
        The DJI RtkFlag written (50 RTK fixed, 16 single point, 0 none).
    stated_sd_factor
        The stated RtkStd* is the true per-axis sd times this factor (receivers are optimistic
        or pessimistic).

    Examples
    --------
    >>> GnssError.rtk().rtk_flag, GnssError.gnss().time_constant_s
    (50, 300.0)
    """

    horizontal_sd_m: float
    vertical_sd_m: float
    time_constant_s: float | None = None
    white_sd_m: float = 0.0
    baro_sd_m: float = 0.1
    rtk_flag: int = 50
    stated_sd_factor: float = 1.0

    def __post_init__(self) -> None:
        for name in ("horizontal_sd_m", "vertical_sd_m", "white_sd_m", "baro_sd_m", "stated_sd_factor"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ParameterError(name, v, "a finite number >= 0", where="GnssError")
        tc = self.time_constant_s
        if tc is not None and (isinstance(tc, bool) or not isinstance(tc, (int, float)) or not tc > 0
                               or not math.isfinite(tc)):
            raise ParameterError("time_constant_s", tc, "None or a finite number of seconds > 0", where="GnssError")
        if self.rtk_flag not in (0, 16, 34, 50):
            raise ParameterError("rtk_flag", self.rtk_flag, "a DJI RtkFlag: 0, 16, 34 or 50", where="GnssError")

    @classmethod
    def rtk(cls) -> "GnssError":
        """RTK fixed: 1.5 cm horizontal RMS, 2.5 cm vertical, independent per shot."""
        return cls(0.015, 0.025, None, 0.0, 0.1, 50)

    @classmethod
    def gnss(cls) -> "GnssError":
        """Plain GNSS: 1.5 m horizontal RMS, 0.5 m vertical, drifting with a 5 min time
        constant, 5 cm white noise, single-point flag 16."""
        return cls(1.5, 0.5, 300.0, 0.05, 0.3, 16)


def _gnss(value: Any) -> GnssError:
    if isinstance(value, GnssError):
        return value
    if value == "rtk":
        return GnssError.rtk()
    if value == "gnss":
        return GnssError.gnss()
    raise ParameterError("gnss", value, "'rtk', 'gnss' or a GnssError(...)", where="simulate_flight")


def _gauss_markov(t_s: np.ndarray, sd: np.ndarray, tau_s: float | None, rng: np.random.Generator) -> np.ndarray:
    """(n, k) stationary first-order Gauss-Markov samples at sorted times ``t_s``."""
    n, k = len(t_s), len(sd)
    w = rng.standard_normal((n, k)) * sd
    if tau_s is None or n == 0:
        return w
    phi = np.exp(-np.diff(t_s) / tau_s)
    q = np.sqrt(np.maximum(1.0 - phi * phi, 0.0))
    out = np.empty((n, k))
    out[0] = w[0]
    x = w[0].copy()
    for i in range(1, n):  # k axes per step, vectorised
        x = phi[i - 1] * x + q[i - 1] * w[i]
        out[i] = x
    return out


def _check_fraction(name: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0.0 <= v < 1.0):
        raise ParameterError(name, v, "a fraction in [0, 1)", where="simulate_flight")
    return float(v)


def simulate_flight(
    stations: pd.DataFrame,
    frame: LocalFrame,
    *,
    gnss: Literal["rtk", "gnss"] | GnssError = "rtk",
    gimbal_sd_deg: float = 0.5,
    miss_fraction: float = 0.01,
    extra_fraction: float = 0.005,
    start_time: Any = "2024-05-18 09:30:00",
    photo_interval_s: float | None = None,
    seed: int = 0,
    takeoff: Takeoff | tuple[float, float, float] | None = None,
    route: RouteParams | None = None,
    camera: Camera | None = None,
    model: str = "FC6310R",
    altitude_ref: Literal["ellipsoid", "sea level"] = "ellipsoid",
    battery_change_s: float = 300.0,
) -> pd.DataFrame:
    """The images table of a simulated flight of ``stations``.

    Parameters
    ----------
    stations
        A stations table (local frame of ``frame``); flown in :func:`flight_order`.
        ``transit`` rows are flown without a photo.
    frame
        The :class:`~heritage_survey.frame.LocalFrame` of the stations.
    gnss
        ``"rtk"`` (:meth:`GnssError.rtk`), ``"gnss"`` (:meth:`GnssError.gnss`) or a model.
    gimbal_sd_deg
        Standard deviation of the gimbal pitch and yaw error.
    miss_fraction, extra_fraction
        Share of the planned photos not taken, and of extra photos (half of them a station
        shot twice, half a stray shot part-way along a leg between two waypoints, on legs of
        5 m or more where the flight has any); rounded to a count.
    start_time
        Time of the take-off (anything :class:`pandas.Timestamp` reads).
    photo_interval_s
        Time per photo (default ``route.photo_s``).
    seed
        Seed of every random draw.
    takeoff
        The take-off point: a :class:`~heritage_survey.georef.Takeoff` (WGS84) or local
        ``(x, y, z)``; default ``route.takeoff_xyz_m`` or the frame origin (0, 0, 0).
        ``rel_alt_m`` is measured from it.
    route
        Speeds and times of the flight-time estimate (:class:`RouteParams`); default
        ``RouteParams(takeoff)`` with its default speeds.
    camera
        Image size, focal length and gimbal range (default ``CAMERAS["p4rtk"]``).
    model
        EXIF Model written (``FC6310R``: the Phantom 4 RTK camera).
    altitude_ref
        ``"ellipsoid"``: the file states the WGS84 ellipsoidal height (GPSAltitudeRef 2,
        so ``h_ellps_m`` is filled); ``"sea level"``: EGM96 heights (needs the geoid grid)
        with ``h_ellps_m`` NaN, as most DJI files are read.
    battery_change_s
        Time on the ground between sorties.

    Returns
    -------
    DataFrame
        The columns of :data:`heritage_survey.tables.IMAGES`, one row per image,
        sorted by path, plus :data:`TRUTH_COLUMNS`: ``true_shot_id`` (``""`` for an extra
        shot), ``true_kind`` (``shot``, ``duplicate``, ``stray``) and the true position.

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> from heritage_survey.frame import LocalFrame
    >>> th = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    >>> ring = pd.DataFrame({"shot_id": [f"A-L0-S{j:03d}-center" for j in range(8)],
    ...     "waypoint_id": [f"A-L0-S{j:03d}" for j in range(8)], "surface_id": "A",
    ...     "surface_kind": "cylinder", "line": 0, "station": np.arange(8), "shot": "center",
    ...     "x_m": 27 * np.cos(th), "y_m": 27 * np.sin(th), "z_m": 30.0, "dir_x": -np.cos(th),
    ...     "dir_y": -np.sin(th), "dir_z": 0.0, "pitch_deg": 0.0, "target_x_m": np.nan,
    ...     "target_y_m": np.nan, "target_z_m": np.nan, "distance_m": np.nan, "gsd_m": np.nan})
    >>> f = LocalFrame.from_enu(114.3024, 30.5446, 20.0)
    >>> im = simulate_flight(ring, f, miss_fraction=0.0, extra_fraction=0.0, seed=1)
    >>> im["image_name"].tolist()[:2], float(im["rtk_flag"].iloc[0]), round(float(im["rel_alt_m"].iloc[0]))
    (['DJI_0001.JPG', 'DJI_0002.JPG'], 50.0, 30)
    >>> im["time"].iloc[1] > im["time"].iloc[0]
    True
    """
    where = "simulate_flight"
    validate(stations, STATIONS, where=f"{where}(stations)")
    if not isinstance(frame, LocalFrame):
        raise ParameterError("frame", type(frame).__name__, "a LocalFrame", where=where)
    err = _gnss(gnss)
    if isinstance(gimbal_sd_deg, bool) or not isinstance(gimbal_sd_deg, (int, float)) or not gimbal_sd_deg >= 0:
        raise ParameterError("gimbal_sd_deg", gimbal_sd_deg, "a number >= 0", where=where)
    miss_fraction = _check_fraction("miss_fraction", miss_fraction)
    extra_fraction = _check_fraction("extra_fraction", extra_fraction)
    if altitude_ref not in ("ellipsoid", "sea level"):
        raise ParameterError("altitude_ref", altitude_ref, "'ellipsoid' or 'sea level'", where=where)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ParameterError("seed", seed, "an integer", where=where)
    camera = CAMERAS["p4rtk"] if camera is None else camera
    try:
        t0 = pd.Timestamp(start_time)
    except (TypeError, ValueError):
        raise ParameterError("start_time", start_time, "a time pandas.Timestamp reads", where=where) from None
    if pd.isna(t0):
        raise ParameterError("start_time", start_time, "a time, not NaT", where=where)

    # take-off point, local
    if isinstance(takeoff, Takeoff):
        takeoff_local = frame.from_wgs84(takeoff.lon, takeoff.lat, takeoff.h_ellps_m)[0]
    elif takeoff is not None:
        takeoff_local = np.asarray(takeoff, dtype=float).reshape(-1)
        if takeoff_local.shape != (3,) or not np.isfinite(takeoff_local).all():
            raise ParameterError("takeoff", takeoff, "a Takeoff or a finite local (x, y, z)", where=where)
    elif route is not None:
        takeoff_local = np.asarray(route.takeoff_xyz_m, dtype=float)
    else:
        takeoff_local = np.zeros(3)
    if route is None:
        route = RouteParams(takeoff_xyz_m=tuple(float(v) for v in takeoff_local))
    elif not isinstance(route, RouteParams):
        raise ParameterError("route", type(route).__name__, "a RouteParams or None", where=where)
    photo_s = route.photo_s if photo_interval_s is None else photo_interval_s
    if isinstance(photo_s, bool) or not isinstance(photo_s, (int, float)) or not photo_s > 0:
        raise ParameterError("photo_interval_s", photo_interval_s, "a number of seconds > 0 or None", where=where)

    rng = np.random.default_rng(seed)
    st = stations.iloc[flight_order(stations)].reset_index(drop=True)
    xyz = st[["x_m", "y_m", "z_m"]].to_numpy(dtype=float)
    is_photo = (st["shot"] != "transit").to_numpy()
    pitch = st["pitch_deg"].to_numpy(dtype=float)
    sortie = st["sortie"].to_numpy() if "sortie" in st.columns else np.zeros(len(st), dtype=int)
    if "heading_deg" in st.columns and np.isfinite(st["heading_deg"].to_numpy(dtype=float)).all():
        heading = st["heading_deg"].to_numpy(dtype=float)
    else:
        heading = frame.heading_deg(st[["dir_x", "dir_y", "dir_z"]].to_numpy(dtype=float))

    # ---- times of every row, by the flight clock
    n = len(st)
    t_row = flight_times(st, route, battery_change_s=battery_change_s, takeoff_xyz_m=takeoff_local,
                         photo_s=photo_s)

    # ---- events: planned photos minus misses, plus extras
    photo_rows = np.flatnonzero(is_photo)
    n_miss = int(round(miss_fraction * len(photo_rows)))
    missed = np.sort(rng.choice(photo_rows, size=n_miss, replace=False)) if n_miss else np.zeros(0, int)
    flown = np.setdiff1d(photo_rows, missed)
    n_extra = int(round(extra_fraction * len(photo_rows)))
    kinds_extra = rng.random(n_extra) < 0.5
    ev_row: list[int] = list(flown)
    ev_t: list[float] = list(t_row[flown])
    ev_kind: list[str] = ["shot"] * len(flown)
    ev_xyz: list[np.ndarray] = [xyz[r] for r in flown]
    ev_pitch: list[float] = list(pitch[flown])
    moves = np.flatnonzero(np.linalg.norm(np.diff(xyz, axis=0), axis=1) > 1e-3) if n > 1 else np.zeros(0, int)
    moves = moves[sortie[moves] == sortie[moves + 1]] if len(moves) else moves
    if len(moves):  # stray shots on long legs (transits, climbs), clear of the stations
        long_legs = moves[np.linalg.norm(xyz[moves + 1] - xyz[moves], axis=1) >= _STRAY_LEG_M]
        moves = long_legs if len(long_legs) else moves
    for dup in kinds_extra:
        if (dup or not len(moves)) and len(flown):
            r = int(rng.choice(flown))
            ev_row.append(r)
            ev_t.append(t_row[r] + 0.5 * photo_s)
            ev_kind.append("duplicate")
            ev_xyz.append(xyz[r])
            ev_pitch.append(pitch[r])
        elif len(moves):
            a = int(rng.choice(moves))
            f = float(rng.uniform(0.3, 0.7))
            ev_row.append(a)
            ev_t.append(t_row[a] + photo_s + f * max(t_row[a + 1] - t_row[a] - photo_s, 0.1))
            ev_kind.append("stray")
            ev_xyz.append(xyz[a] + f * (xyz[a + 1] - xyz[a]))
            ev_pitch.append(pitch[a])
    order = np.argsort(np.asarray(ev_t), kind="stable")
    ev_row_a = np.asarray(ev_row, dtype=int)[order]
    ev_t_a = np.asarray(ev_t)[order]
    kind = np.asarray(ev_kind, dtype=object)[order]
    true_xyz = np.asarray(ev_xyz, dtype=float).reshape(-1, 3)[order]
    planned_pitch = np.asarray(ev_pitch, dtype=float)[order]
    m = len(order)

    # ---- receiver error (ENU), barometer, gimbal
    sd_h = err.horizontal_sd_m / math.sqrt(2.0)
    e_enu = _gauss_markov(ev_t_a, np.array([sd_h, sd_h, err.vertical_sd_m]), err.time_constant_s, rng)
    if err.white_sd_m > 0:
        e_enu = e_enu + rng.standard_normal((m, 3)) * err.white_sd_m
    baro = _gauss_markov(ev_t_a, np.array([err.baro_sd_m]), err.time_constant_s, rng)[:, 0]
    meas_local = true_xyz + e_enu @ frame.rotation.T
    geo = frame.to_wgs84(meas_local) if m else pd.DataFrame({"lon": [], "lat": [], "h_ellps_m": []})
    true_geo = frame.to_wgs84(true_xyz) if m else geo
    take_h = float(frame.to_wgs84(takeoff_local.reshape(1, 3))["h_ellps_m"].iloc[0])
    gp = planned_pitch + rng.standard_normal(m) * gimbal_sd_deg
    gp = np.clip(gp, camera.pitch_min_deg, camera.pitch_max_deg)
    hdg = heading[ev_row_a] if m else np.zeros(0)
    gy = hdg + rng.standard_normal(m) * gimbal_sd_deg
    fy = hdg + rng.standard_normal(m) * 0.3
    wrap = lambda a: (a + 180.0) % 360.0 - 180.0  # noqa: E731
    stated = rng.lognormal(0.0, 0.15, (m, 3)) * err.stated_sd_factor
    h = geo["h_ellps_m"].to_numpy()
    if altitude_ref == "sea level":
        abs_alt = egm96_heights(geo["lon"].to_numpy(), geo["lat"].to_numpy(), h) if m else np.zeros(0)
        h_ellps, ref = np.full(m, np.nan), "above sea level"
    else:
        abs_alt, h_ellps, ref = h, h, "above ellipsoid"

    # ---- names and paths, as the aircraft writes them and read_images reads them
    folder = 100 + np.arange(m) // 999
    number = np.arange(m) % 999 + 1
    names = [f"DJI_{k:04d}.JPG" for k in number]
    paths = [f"DCIM/{f}MEDIA/{nm}" for f, nm in zip(folder, names)]
    names, errors = unique_image_names(names, paths)
    times = (t0 + pd.to_timedelta(np.floor(ev_t_a), unit="s")).astype("datetime64[ns]")
    uuids = [str(uuid.UUID(bytes=rng.bytes(16), version=4)) for _ in range(m)]

    cols: dict[str, Any] = {
        "image_name": names, "path": paths, "time": times,
        "lon": geo["lon"].to_numpy(), "lat": geo["lat"].to_numpy(), "h_ellps_m": h_ellps,
        "abs_alt_m": abs_alt, "alt_ref": [ref] * m, "dji_abs_alt_m": abs_alt,
        "rel_alt_m": true_geo["h_ellps_m"].to_numpy() - take_h + baro,
        "gimbal_pitch_deg": gp, "gimbal_yaw_deg": wrap(gy), "gimbal_roll_deg": np.zeros(m),
        "flight_yaw_deg": wrap(fy), "flight_pitch_deg": rng.standard_normal(m) * 0.5,
        "flight_roll_deg": rng.standard_normal(m) * 0.5,
        "rtk_flag": np.full(m, float(err.rtk_flag)),
        "rtk_std_lon_m": stated[:, 0] * max(sd_h, 1e-3), "rtk_std_lat_m": stated[:, 1] * max(sd_h, 1e-3),
        "rtk_std_hgt_m": stated[:, 2] * max(err.vertical_sd_m, 1e-3),
        "make": ["DJI"] * m, "model": [model] * m, "focal_mm": np.full(m, float(camera.focal_mm)),
        "focal_35mm": [24] * m, "width_px": [camera.image_width_px] * m, "height_px": [camera.image_height_px] * m,
        "body_serial": [""] * m, "camera_serial": ["SIM0C6310R"] * m, "drone_serial": ["SIM0P4RTK"] * m,
        "capture_uuid": uuids, "band_name": [""] * m, "gps_source": ["exif"] * m, "error": errors,
    }
    df = pd.DataFrame({k: pd.Series(v, dtype=IMAGES.dtypes[k]) if k != "time" else v for k, v in cols.items()})
    shot_ids = st["shot_id"].to_numpy(dtype=object)
    df["true_shot_id"] = np.where(kind == "shot", shot_ids[ev_row_a] if m else [], "").astype(object)
    df["true_kind"] = kind
    df["true_x_m"], df["true_y_m"], df["true_z_m"] = true_xyz[:, 0], true_xyz[:, 1], true_xyz[:, 2]
    log.info("simulated flight: %d images (%d planned photos, %d missed, %d extra)", m, len(photo_rows),
             n_miss, n_extra)
    return df.sort_values("path", kind="stable").reset_index(drop=True)
