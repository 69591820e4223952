"""Survey: the notebook-facing object that holds the tables of one site.

:func:`plan_survey` is the pure pipeline (coarse cloud -> cleaned cloud -> principal frame
-> structural parts -> fitted surfaces -> stations per surface -> route and sorties ->
safety check); :class:`Survey` keeps its results together, builds them step by step or
all at once with :meth:`Survey.plan`, and saves / loads a plan folder that the command
line's ``export`` reads.
"""

from __future__ import annotations

import logging
import os
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from . import cloud as _cloud
from .camera import CAMERAS, Camera
from .cloud import GroundParams, PointCloud
from .errors import ParameterError, PlanningError
from .frame import LocalFrame, principal_frame
from .io.plan_folder import TABLE_FILES, read_plan_folder, write_plan_folder
from .plan.parts import plan_part, plannable_surface
from .plan.route import Route, RouteParams, route_plan
from .safety import Obstacles, SafetySettings, check_plan
from .segment import SegmentParams, Segmentation, segment_points
from .surfaces import Cone, Cylinder, Plane, fit_surface

__all__ = ["EXPORT_FORMATS", "CleanParams", "SurveyParams", "SurveyPlan", "Survey", "plan_survey", "fits_table"]

log = logging.getLogger(__name__)

#: formats :meth:`Survey.export` writes
EXPORT_FORMATS = ("wpml", "kml", "litchi", "geojson")

@dataclass(frozen=True)
class CleanParams:
    """Cleaning of the coarse cloud before the frame and the segmentation.

    Outliers are removed from every use of the cloud (also the obstacle model of the
    safety checks); the ground is removed only for the frame and the segmentation (it
    stays an obstacle).

    Parameters
    ----------
    outliers, nb_neighbors, std_ratio
        Statistical outlier removal (:func:`heritage_survey.cloud.remove_statistical_outliers`).
    ground
        The ground filter's parameters (:class:`~heritage_survey.cloud.GroundParams`), or
        None to keep the ground in the frame and the segmentation.
    voxel_m
        Voxel size of a downsampling done first, or None.
    """

    outliers: bool = True
    nb_neighbors: int = 20
    std_ratio: float = 2.0
    ground: GroundParams | None = field(default_factory=GroundParams)
    voxel_m: float | None = None


@dataclass(frozen=True)
class SurveyParams:
    """Everything :func:`plan_survey` needs besides the cloud.

    Give either ``distance_m`` or ``gsd_m`` for the body rings and planes, and either
    ``roof_distance_m`` or ``roof_gsd_m`` for cone roofs (None for both of a pair takes
    the other pair's value).

    Parameters
    ----------
    camera
        A :class:`~heritage_survey.camera.Camera` or a key of ``CAMERAS``.
    distance_m, gsd_m
        Standoff from the envelope of rings and strips, or the GSD that sets it.
    baseline_m
        Chord between stations on body rings (the study's Δs).
    side_overlap
        Overlap between rings (and between plane strips) that sets the ring spacing.
    z_min_m
        Lowest ring height (local z); default: the part's bottom plus the clearance, never
        below ``safety.min_height_m``, raised in steps of 0.5 m until the ring clears the
        ground around the building.
    follow_taper
        A tapering body (a frustum fit) gets rings that follow the taper (True) or the
        study's single-radius rings at its widest envelope (False).
    roof_distance_m, roof_gsd_m, roof_baseline_m, tilt_shift_m, tilt_overlap
        The cone planner's D (or its GSD), Δs, and ΔS or the overlap that sets it (default:
        ``side_overlap``).
    forward_overlap, plane_side_overlap
        Overlaps of plane strips.
    convergent, clockwise
        Three convergent shots a station; direction of flight round the rings.
    frame_mode
        ``"gravity"`` (rings stay level) or ``"pca"`` (the study's frame).
    clean, segment, safety, route
        Cleaning, segmentation, safety and routing parameters; ``route=None`` puts the
        take-off on the ground 20 m outside the widest envelope along local +x.
    """

    camera: Camera | str = "p4rtk"
    distance_m: float | None = None
    gsd_m: float | None = 0.003
    baseline_m: float = 2.0
    side_overlap: float = 0.64
    z_min_m: float | None = None
    follow_taper: bool = True
    roof_distance_m: float | None = None
    roof_gsd_m: float | None = None
    roof_baseline_m: float | None = None
    tilt_shift_m: float | None = None
    tilt_overlap: float | None = None
    forward_overlap: float = 0.8
    plane_side_overlap: float = 0.7
    convergent: bool = True
    clockwise: bool = True
    frame_mode: str = "gravity"
    clean: CleanParams | None = field(default_factory=CleanParams)
    segment: SegmentParams | None = None
    safety: SafetySettings = field(default_factory=SafetySettings)
    route: RouteParams | None = None

    def __post_init__(self) -> None:
        cam = self.camera
        if isinstance(cam, str):
            if cam not in CAMERAS:
                raise ParameterError("camera", cam, "a Camera or one of " + ", ".join(sorted(CAMERAS)))
            object.__setattr__(self, "camera", CAMERAS[cam])
        elif not isinstance(cam, Camera):
            raise ParameterError("camera", cam, "a Camera or a key of CAMERAS")
        if (self.distance_m is None) == (self.gsd_m is None):
            raise ParameterError("distance_m/gsd_m", (self.distance_m, self.gsd_m), "exactly one of the two")
        if self.roof_distance_m is not None and self.roof_gsd_m is not None:
            raise ParameterError("roof_distance_m/roof_gsd_m", (self.roof_distance_m, self.roof_gsd_m),
                                 "at most one of the two")
        if self.frame_mode not in ("gravity", "pca"):
            raise ParameterError("frame_mode", self.frame_mode, "'gravity' or 'pca'")

    def roof_standoff(self) -> dict[str, float | None]:
        if self.roof_distance_m is None and self.roof_gsd_m is None:
            return {"distance_m": self.distance_m, "gsd_m": self.gsd_m}
        return {"distance_m": self.roof_distance_m, "gsd_m": self.roof_gsd_m}


@dataclass(frozen=True, eq=False)
class SurveyPlan:
    """The result of :func:`plan_survey`: every table of the plan of one site."""

    frame: LocalFrame
    segmentation: Segmentation
    fits: dict
    fits_table: pd.DataFrame
    surfaces: pd.DataFrame
    stations: pd.DataFrame
    route: Route
    violations: pd.DataFrame
    obstacles: Obstacles
    obstacle_points: np.ndarray
    segmented_points: np.ndarray
    params: SurveyParams

    @property
    def parts(self) -> pd.DataFrame:
        return self.segmentation.parts

    @property
    def sorties(self) -> pd.DataFrame:
        return self.route.sorties


def fits_table(fits: dict) -> pd.DataFrame:
    """All candidate fits of all parts, one row per part and kind (``part`` first)."""
    rows = [f.candidates.assign(part=name) for name, f in fits.items()]
    if not rows:
        return pd.DataFrame(columns=["part", "kind", "rms_m", "chosen"])
    t = pd.concat(rows, ignore_index=True)
    return t[["part"] + [c for c in t.columns if c != "part"]]


def _clean(cloud: PointCloud, p: CleanParams | None) -> tuple[PointCloud, PointCloud, np.ndarray | None]:
    """(cloud without outliers, that cloud without ground, the ground points or None)."""
    if p is None:
        return cloud, cloud, None
    c = cloud
    if p.voxel_m is not None:
        c = _cloud.voxel_downsample(c, p.voxel_m)
    if p.outliers:
        c = _cloud.remove_statistical_outliers(c, nb_neighbors=p.nb_neighbors, std_ratio=p.std_ratio)
    if p.ground is None:
        return c, c, None
    g = _cloud.ground_mask(c, p.ground)
    return c, c.select(~g), c.xyz[g]


def _foot_on_ground(frame: LocalFrame, building_local: np.ndarray, ground_crs: np.ndarray | None,
                    ring_m: float = 5.0) -> LocalFrame:
    """Put the frame's origin (z = 0) on the ground next to the building: the median height
    of the ground points in a ring ``ring_m`` wide just outside the building's plan.
    Ground removal also strips the building's lowest few decimetres, so the lowest building
    point is not the foot."""
    if ground_crs is None or len(ground_crs) < 20:
        return frame
    g = frame.to_local(ground_crs)
    r_b = float(np.quantile(np.hypot(building_local[:, 0], building_local[:, 1]), 0.99))
    r_g = np.hypot(g[:, 0], g[:, 1])
    near = g[(r_g >= r_b) & (r_g <= r_b + ring_m), 2]
    if near.size < 20:
        return frame
    dz = float(np.median(near))
    log.info("foot moved %.2f m onto the ground around the building (%d ground points)", dz, near.size)
    return frame.with_origin([0.0, 0.0, dz])


def _surface_row(name: str, s: Any) -> dict:
    row: dict[str, Any] = {"part": name, "kind": s.kind, "envelope_m": s.envelope_m}
    if isinstance(s, Cylinder):
        row.update(radius_m=s.radius_m, envelope_radius_m=s.envelope_radius_m, height_m=s.height_m,
                   base_z_m=float(s.center[2]))
    elif isinstance(s, Cone):
        row.update(base_radius_m=s.base_radius_m, envelope_base_radius_m=s.envelope_base_radius_m,
                   height_m=s.height_m, top_m=s.top_m, half_angle_deg=s.half_angle_deg, slope_deg=s.slope_deg,
                   base_z_m=float(s.base_center[2]))
    elif isinstance(s, Plane):
        row.update(width_m=s.width_m, height_m=s.height_m, base_z_m=float(s.origin[2]))
    return row


def default_route(surfaces: pd.DataFrame, p: SurveyParams, parts: pd.DataFrame | None = None) -> RouteParams:
    """Take-off on the ground along local +x, 20 m beyond the widest envelope (a building of
    planes only: beyond its parts' footprint) plus the standoff."""
    radii = surfaces.filter(like="radius")
    if radii.shape[1]:
        r = float(radii.max(axis=None, skipna=True))
    elif parts is not None and len(parts):  # planes only: the farthest corner of the parts' boxes
        r = float(np.hypot(parts[["x_min_m", "x_max_m"]].abs().max(axis=None),
                           parts[["y_min_m", "y_max_m"]].abs().max(axis=None)))
    else:
        r = float("nan")
    r = r if np.isfinite(r) else 20.0
    d = p.distance_m if p.distance_m is not None else float(p.camera.distance_for_gsd(p.gsd_m))
    return RouteParams(takeoff_xyz_m=(r + d + 20.0, 0.0, 0.0))


def plan_survey(cloud: PointCloud, params: SurveyParams | None = None, *, frame: LocalFrame | None = None) -> SurveyPlan:
    """Plan a survey end to end from a coarse cloud.

    Steps: cleaning (outliers, ground) -> :func:`~heritage_survey.frame.principal_frame`
    -> :func:`~heritage_survey.segment.segment_points` -> :func:`~heritage_survey.surfaces.fit_surface`
    per part -> one planner per part by its kind (cylinder or tapering body: rings; cone
    roof: normal-aimed ring; plane: strips) -> :func:`~heritage_survey.plan.route.route_plan`
    (order, transit waypoints between surfaces that keep the clearance, sorties) ->
    :func:`~heritage_survey.safety.check_plan` against the cloud.

    Parameters
    ----------
    cloud
        The coarse cloud with its CRS or anchor.
    params
        :class:`SurveyParams` (defaults: P4 RTK camera, 3 mm GSD).
    frame
        A frame to use instead of the principal frame of the cloud.

    Returns
    -------
    SurveyPlan
    """
    p = params or SurveyParams()
    no_outliers, building, ground = _clean(cloud, p.clean)
    if frame is None:
        fr = principal_frame(building, mode=p.frame_mode)
        fr = _foot_on_ground(fr, fr.to_local(building.xyz), ground)
    else:
        fr = frame
    xyz = fr.to_local(building.xyz)
    seg = replace(segment_points(xyz, p.segment), frame=fr)
    if seg.n_parts == 0:
        raise PlanningError("segmentation found no structural part in the cloud")
    fits: dict = {}
    planned: dict = {}
    surfaces = []
    for _, part in seg.parts.iterrows():
        name = str(part["name"])
        pts = xyz[seg.labels == int(part["part_id"])]
        f = fit_surface(pts, axis_hint=(0.0, 0.0, 1.0))
        fits[name] = f
        planned[name] = plannable_surface(name, f)
        surfaces.append({**_surface_row(name, planned[name]), "fitted_kind": f.kind})
    surfaces_t = pd.DataFrame(surfaces)
    obstacle_points = fr.to_local(no_outliers.xyz) if no_outliers is not building else xyz
    obstacles = Obstacles.from_points(obstacle_points)
    frame_tilt = float(np.degrees(np.arccos(np.clip(fr.rotation[2, 2], -1.0, 1.0))))
    tables = [plan_part(str(part["name"]), planned[str(part["name"])], part, p, obstacles, frame_tilt)
              for _, part in seg.parts.iterrows()]
    stations = pd.concat(tables, ignore_index=True)
    if frame_tilt > 1e-7:
        # a tilted (pca) frame: the gimbal pitch is the elevation above the true horizontal
        stations = stations.assign(pitch_deg=fr.pitch_deg(stations[["dir_x", "dir_y", "dir_z"]].to_numpy()))
        p.camera.check_pitch(stations["pitch_deg"].to_numpy(), what=stations["shot_id"].tolist())
    rp = p.route or default_route(surfaces_t, p, seg.parts)
    route = route_plan(stations, rp, obstacles=obstacles, clearance_m=p.safety.clearance_m,
                       min_height_m=p.safety.min_height_m)
    safety = p.safety
    if safety.pitch_min_deg is None and safety.pitch_max_deg is None:
        safety = replace(safety, pitch_min_deg=p.camera.pitch_min_deg, pitch_max_deg=p.camera.pitch_max_deg)
    violations = check_plan(route.stations, obstacles, safety, takeoff_xyz_m=rp.takeoff_xyz_m)
    return SurveyPlan(fr, seg, fits, fits_table(fits), surfaces_t, route.stations, route, violations,
                      obstacles, obstacle_points, xyz, p)


# ----------------------------------------------------------------------------- the object

class Survey:
    """The tables of one site, built step by step or by :meth:`plan`.

    Attributes
    ----------
    cloud, frame, segmentation, fits, stations, route, violations, images, pairs
        What has been computed so far (None until then).

    Examples
    --------
    >>> from heritage_survey.synthetic import yellow_crane_tower
    >>> twin = yellow_crane_tower()
    >>> s = Survey.plan(twin.sample_cloud(60_000, seed=1).cloud)   # doctest: +SKIP
    >>> s.parts[["name", "z_min_m", "z_max_m"]]                     # doctest: +SKIP
    """

    def __init__(self, cloud: PointCloud | None = None, *, name: str = "site") -> None:
        self.name = name
        self.cloud = cloud
        self.result: SurveyPlan | None = None
        self.frame: LocalFrame | None = None
        self.stations: pd.DataFrame | None = None
        self.sorties: pd.DataFrame | None = None
        self.violations: pd.DataFrame | None = None
        self.obstacle_points: np.ndarray | None = None
        self.images: pd.DataFrame | None = None
        self.pairs: pd.DataFrame | None = None
        self.settings: dict = {}

    @classmethod
    def plan(cls, cloud: PointCloud, params: SurveyParams | None = None, *, name: str = "site",
             frame: LocalFrame | None = None) -> "Survey":
        """Plan the site end to end (see :func:`plan_survey`)."""
        s = cls(cloud, name=name)
        res = plan_survey(cloud, params, frame=frame)
        s.result = res
        s.frame, s.stations, s.sorties, s.violations = res.frame, res.stations, res.route.sorties, res.violations
        s.obstacle_points = res.obstacle_points
        sp = res.params
        s.settings = {
            "name": name,
            "camera": sp.camera.name,
            "safety": asdict(replace(sp.safety, pitch_min_deg=sp.camera.pitch_min_deg,
                                     pitch_max_deg=sp.camera.pitch_max_deg)
                             if sp.safety.pitch_min_deg is None else sp.safety),
            "takeoff_xyz_m": list(res.route.params.takeoff_xyz_m),
        }
        return s

    def __repr__(self) -> str:
        """One line: the site, its cloud, parts, shots and sorties, and whether it is safe.

        >>> Survey(name="tower")
        Survey('tower', not planned)
        """
        bits = [repr(self.name)]
        if self.cloud is not None:
            bits.append(repr(self.cloud))
        if self.stations is None:
            bits.append("not planned")
        else:
            if self.result is not None:
                kinds = ", ".join(f"{n} {k}" for n, k in zip(self.surfaces["part"], self.surfaces["kind"]))
                bits.append(f"parts {kinds}")
            shots = int((self.stations["shot"] != "transit").sum())
            n_sorties = len(self.sorties) if self.sorties is not None else 0
            bits.append(f"{shots} shots in {n_sorties} sorties")
            if self.violations is not None:
                bits.append("safe" if self.is_safe else f"{len(self.violations)} safety violations")
        if self.images is not None:
            bits.append(f"{len(self.images)} images")
        return f"Survey({', '.join(bits)})"

    # convenient views
    @property
    def parts(self) -> pd.DataFrame | None:
        return None if self.result is None else self.result.parts

    @property
    def fits(self) -> pd.DataFrame | None:
        return None if self.result is None else self.result.fits_table

    @property
    def surfaces(self) -> pd.DataFrame | None:
        return None if self.result is None else self.result.surfaces

    @property
    def is_safe(self) -> bool:
        return self.violations is not None and len(self.violations) == 0

    def safety_settings(self) -> SafetySettings:
        return SafetySettings(**self.settings.get("safety", {}))

    def save(self, plan_dir: str | os.PathLike) -> Path:
        """Write the plan folder (:mod:`heritage_survey.io.plan_folder`): stations (Parquet
        and CSV), parts, fits, surfaces, sorties and violations (CSV), the frame (JSON), the
        obstacle points (NumPy) and the settings (``plan.json``), all files or none."""
        if self.stations is None or self.frame is None:
            raise PlanningError("nothing to save: plan the survey first (Survey.plan)")
        return write_plan_folder(plan_dir, stations=self.stations, frame=self.frame, settings=self.settings,
                                 obstacle_points=self.obstacle_points,
                                 tables={nm: getattr(self, nm) for nm in TABLE_FILES})

    @classmethod
    def load(cls, plan_dir: str | os.PathLike) -> "Survey":
        """Read a plan folder written by :meth:`save` (or ``heritage-survey plan``)."""
        f = read_plan_folder(plan_dir)
        s = cls(name=f.settings.get("name", Path(plan_dir).name))
        s.settings, s.frame, s.stations, s.obstacle_points = f.settings, f.frame, f.stations, f.obstacle_points
        s.sorties, s.violations = f.tables.get("sorties"), f.tables.get("violations")
        return s

    def export(self, fmt: str, out_dir: str | os.PathLike, *, aircraft: str | None = None, takeoff: Any = None,
               height_mode: str | None = None, accept_violations: bool = False) -> list[Path]:
        """Write the plan's missions in one format (``wpml``, ``kml``, ``litchi`` or
        ``geojson``; see :data:`EXPORT_FORMATS`) to ``out_dir``; return the files.

        The mission writers check the plan against its obstacle points and safety settings
        first and refuse a plan with violations unless ``accept_violations``. ``takeoff`` is
        a :class:`~heritage_survey.georef.Takeoff` (needed for Litchi and for heights
        relative to the take-off point); ``height_mode`` is the writer's height reference.
        """
        from .io.geojson import write_geojson
        from .io.kml import write_kml
        from .io.litchi import write_litchi
        from .io.wpml import write_wpml

        if fmt not in EXPORT_FORMATS:
            raise ParameterError("fmt", fmt, "one of " + ", ".join(EXPORT_FORMATS) + " (on the command line --format)")
        if self.stations is None or self.frame is None:
            raise PlanningError("nothing to export: plan the survey first (Survey.plan or Survey.load)")
        st, fr, name = self.stations, self.frame, self.name
        common = dict(obstacles=self.obstacles(), settings=self.safety_settings(), accept_violations=accept_violations)
        if fmt == "wpml":
            kw = {"height_mode": height_mode} if height_mode else {}
            return write_wpml(st, fr, out_dir, aircraft=aircraft or "m3e", name=name, takeoff=takeoff, **kw, **common)
        if fmt == "kml":
            kw = {"altitude_mode": height_mode} if height_mode else {}
            return write_kml(st, fr, out_dir, name=name, aircraft=aircraft or "p4rtk", takeoff=takeoff, **kw, **common)
        if fmt == "litchi":
            if takeoff is None:
                raise ParameterError("takeoff", None, "a Takeoff(lon, lat, h_ellps_m) (on the command line --takeoff "
                                     "LON,LAT,H): Litchi heights are relative to the take-off point")
            return write_litchi(st, fr, out_dir, name=name, takeoff=takeoff, **common)
        return write_geojson(st, fr, out_dir, name=name)

    def obstacles(self) -> Obstacles | None:
        return None if self.obstacle_points is None else Obstacles.from_points(self.obstacle_points)
