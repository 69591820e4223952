"""Parameters of the synthetic buildings, and the terrain they stand on.

:class:`SiteParams` (where a building stands, and the output CRS) is the base of
:class:`TowerParams` (the Yellow-Crane-Tower twin), :class:`TwoStoreyParams` and
:class:`HallTowerParams`; :class:`Terrain` is the ground around a building
(:data:`FLAT_GROUND`: level everywhere). All are frozen dataclasses, checked on creation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Union

import numpy as np

from ..cloud import as_crs
from .._checks import is_number, require
from ..errors import CRSError


# ----------------------------------------------------------------------------- terrain and site


@dataclass(frozen=True)
class Terrain:
    """Ground around a building: level at z = 0, rising on one side.

    The ground rises by ``grade`` metres per metre in the direction
    ``rise_azimuth_deg`` (clockwise from north), from a line ``flat_radius_m`` from the
    axis across that direction; it is level elsewhere. ``undulation_m`` adds a gentle
    ripple on the slope (0: none).

    Examples
    --------
    >>> t = Terrain(flat_radius_m=20.0, rise_azimuth_deg=90.0, grade=0.2)
    >>> [round(float(v), 6) for v in t.height_m([0.0, 30.0, -30.0, 30.0], [0.0, 0.0, 0.0, 50.0])]
    [0.0, 2.0, 0.0, 2.0]
    """

    flat_radius_m: float = 24.0
    rise_azimuth_deg: float = 90.0
    grade: float = 0.25
    undulation_m: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            ok = is_number(v) and (f.name == "rise_azimuth_deg" or float(v) >= 0)
            require(ok, f.name, v, "a finite number" + ("" if f.name == "rise_azimuth_deg" else " >= 0"), "Terrain")
            object.__setattr__(self, f.name, float(v))

    def height_m(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        """Ground height (local z, metres) at local east/north positions."""
        x = np.asarray(x_m, dtype=np.float64)
        y = np.asarray(y_m, dtype=np.float64)
        az = math.radians(self.rise_azimuth_deg)
        excess = np.maximum(x * math.sin(az) + y * math.cos(az) - self.flat_radius_m, 0.0)
        h = self.grade * excess
        if self.undulation_m > 0:
            h += self.undulation_m * np.minimum(excess / 10.0, 1.0) * np.sin(x / 9.0) * np.cos(y / 11.0)
        return h


#: Level ground everywhere (the simple buildings' default).
FLAT_GROUND = Terrain(flat_radius_m=0.0, grade=0.0, undulation_m=0.0)


@dataclass(frozen=True)
class SiteParams:
    """Where a synthetic building stands: the foot of its axis, WGS84, and the output CRS.

    ``crs`` must be a projected CRS in metres; clouds drawn with ``frame="crs"`` are in
    its easting/northing with ellipsoidal height as third coordinate.
    """

    lon: float = 114.3024
    lat: float = 30.5446
    ground_h_ellps_m: float = 60.0
    crs: str = "EPSG:4547"

    def _check_site(self, where: str) -> None:
        require(is_number(self.lon) and -180 <= self.lon <= 180, "lon", self.lon, "a longitude in [-180, 180]", where)
        require(is_number(self.lat) and -90 <= self.lat <= 90, "lat", self.lat, "a latitude in [-90, 90]", where)
        require(is_number(self.ground_h_ellps_m), "ground_h_ellps_m", self.ground_h_ellps_m, "a finite height", where=where)
        crs = as_crs(self.crs, parameter="crs")
        units = {a.unit_name for a in crs.axis_info[:2]}
        if not crs.is_projected or not units <= {"metre", "meter"}:
            raise CRSError(f"{where}: crs={self.crs!r} must be a projected CRS in metres, such as 'EPSG:4547'")


# ----------------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class TowerParams(SiteParams):
    """Geometry of the Yellow-Crane-Tower twin (metres, degrees; local frame).

    Widths are corner-to-corner (the diameter of the circle through the plan's
    corners); storey ``i`` has its walls at the linear taper between ``ground_width_m``
    and ``top_width_m``. ``storey_heights_m[i]`` runs from storey i's floor to the
    level where storey i + 1 begins (for the top storey: to the lowest edge of the
    roof, the cutting plane of the study). Each storey top carries an eave skirt that slopes down
    at ``eave_slope_deg`` from the storey above to an edge ``eave_projection_m[i]``
    (radially, at the corners) beyond the storey's wall, ``eave_thickness_m`` thick, its
    corners turned up by ``eave_upturn_m`` over ``eave_upturn_length_m``. The top eave is
    the pyramidal roof: it rises from its edge at ``roof_pitch_deg`` (along the longest
    hip) for ``roof_rise_m`` to a flat top carrying the finial; its underside runs
    parallel to it from the edge in to the top storey's wall.

    The plan is the union of a square and an octagon (12 outer corners): the octagon's
    faces on the plan axes stand out of the square as bays ``bay_depth_ratio`` of the
    octagon's half-width deep. The real plan is four-fold symmetric, for which the
    horizontal covariance is isotropic and a PCA frame undefined; ``plan_aspect``
    (x over y extent) stretches it slightly along its x axis, which points at
    ``plan_azimuth_deg`` (clockwise from north), so PCA has an axis to find (1.0 gives
    the symmetric plan).

    Notes
    -----
    The published facts pull against each other: 51.4 m in all with a ~5 m gourd
    finial, yet the study's roof cone stands 5.5 m high on a cutting plane at 46 m,
    so its apex (51.5 m) is above the building's top and a 5 m finial has no room.
    The defaults keep the height, the cutting plane and the roof's slope, and shorten
    the finial: a 1.0 m gourd sits on the flat top of a roof truncated 4.1 m above its
    edge, whose slope extrapolates to an apex ~5.5 m above the cutting plane (a
    least-squares cone through the whole roof part, underside, top and finial
    included, comes out 5.1 to 5.8 m high depending on how robust the fit is).

    Examples
    --------
    >>> p = TowerParams()
    >>> p.n_storeys, p.roof_base_z_m, round(p.total_height_m, 2)
    (5, 46.0, 51.4)
    """

    plan_azimuth_deg: float = 12.0
    plan_aspect: float = 1.05
    bay_depth_ratio: float = 0.23
    ground_width_m: float = 30.0
    top_width_m: float = 18.0
    storey_heights_m: tuple[float, ...] = (11.0, 8.5, 8.5, 8.5, 9.5)
    eave_projection_m: tuple[float, ...] = (1.0, 2.5, 4.0, 5.5, 7.0)
    eave_slope_deg: float = 22.0
    eave_thickness_m: float = 0.3
    eave_upturn_m: float = 0.8
    eave_upturn_length_m: float = 3.0
    roof_pitch_deg: float = 19.0
    roof_rise_m: float = 4.1
    finial_height_m: float = 1.0
    finial_radius_m: float = 0.8
    n_columns: int = 72
    column_width_m: float = 0.4
    gallery_depth_m: float = 0.6
    terrain: Terrain = Terrain()

    def __post_init__(self) -> None:
        w = "TowerParams"
        self._check_site(w)
        for name in ("storey_heights_m", "eave_projection_m"):
            v = getattr(self, name)
            try:
                t = tuple(float(x) for x in v)
            except (TypeError, ValueError):
                t = ()
            require(len(t) > 0 and all(math.isfinite(x) and x > 0 for x in t), name, v, "a non-empty sequence of numbers > 0", where=w)
            object.__setattr__(self, name, t)
        n = len(self.storey_heights_m)
        require(len(self.eave_projection_m) == n, "eave_projection_m", self.eave_projection_m, f"{n} values, one per storey", where=w)
        positive = ("plan_aspect", "ground_width_m", "top_width_m", "eave_thickness_m", "eave_upturn_length_m",
                    "roof_rise_m", "finial_height_m", "finial_radius_m", "column_width_m", "gallery_depth_m")
        for name in positive:
            require(is_number(getattr(self, name)) and getattr(self, name) > 0, name, getattr(self, name), "a number > 0", w)
        require(is_number(self.plan_azimuth_deg), "plan_azimuth_deg", self.plan_azimuth_deg, "a finite angle", where=w)
        require(is_number(self.eave_upturn_m) and self.eave_upturn_m >= 0, "eave_upturn_m", self.eave_upturn_m, "a number >= 0", where=w)
        require(is_number(self.bay_depth_ratio) and 0 < self.bay_depth_ratio < 1 - math.sqrt(0.5) - 1e-3,
               "bay_depth_ratio", self.bay_depth_ratio, "a number in (0, 0.29)", w)
        require(0.5 <= self.plan_aspect <= 2.0, "plan_aspect", self.plan_aspect, "a number in [0.5, 2]", w)
        require(self.top_width_m <= self.ground_width_m, "top_width_m", self.top_width_m, f"<= ground_width_m ({self.ground_width_m})", where=w)
        for name in ("eave_slope_deg", "roof_pitch_deg"):
            require(is_number(getattr(self, name)) and 0 < getattr(self, name) < 80, name, getattr(self, name), "an angle in (0, 80)", w)
        require(isinstance(self.n_columns, (int, np.integer)) and self.n_columns >= 0, "n_columns", self.n_columns, "an integer >= 0", w)
        require(self.gallery_depth_m + self.column_width_m / 2 < self.eave_projection_m[0] and self.gallery_depth_m > self.column_width_m / 2,
               "gallery_depth_m", self.gallery_depth_m,
               f"between column_width_m / 2 and eave_projection_m[0] - column_width_m / 2 ({self.eave_projection_m[0] - self.column_width_m / 2:g})", w)
        floors = self.storey_floor_z_m
        for i in range(n - 1):
            top = floors[i + 1] - self.eave_drop_m(i) - self.eave_thickness_m
            require(top - floors[i] >= 1.0, "storey_heights_m", self.storey_heights_m,
                   f"storey {i} tall enough for its eave (its wall ends {top - floors[i]:.2f} m above its floor; make it >= 1 m "
                   "with a taller storey, a flatter eave_slope_deg or a shorter eave_projection_m)", w)
        apex = self.roof_apex_rise_m
        require(self.roof_rise_m < 0.95 * apex, "roof_rise_m", self.roof_rise_m,
               f"< {0.95 * apex:.2f} (the roof's slope reaches its apex {apex:.2f} m above its edge)", w)
        cap = self.eave_radii_m[-1] * (1 - self.roof_rise_m / apex) * (1 - self.bay_depth_ratio)
        require(self.finial_radius_m < cap, "finial_radius_m", self.finial_radius_m, f"< {cap:.2f} (the roof's flat top)", where=w)

    @property
    def n_storeys(self) -> int:
        return len(self.storey_heights_m)

    @property
    def wall_radii_m(self) -> np.ndarray:
        """Corner radius of each storey's walls (half its width)."""
        return np.linspace(self.ground_width_m, self.top_width_m, self.n_storeys) / 2.0

    @property
    def eave_radii_m(self) -> np.ndarray:
        """Corner radius of each storey's eave edge (the top one: the roof's edge)."""
        return self.wall_radii_m + np.asarray(self.eave_projection_m)

    @property
    def storey_floor_z_m(self) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(self.storey_heights_m)[:-1]])

    @property
    def roof_base_z_m(self) -> float:
        """The lowest edge of the roof: where the roof starts (the study's cutting plane)."""
        return float(sum(self.storey_heights_m))

    def eave_drop_m(self, i: int) -> float:
        """How far storey i's eave edge lies below the foot of storey i + 1."""
        return float((self.eave_radii_m[i] - self.wall_radii_m[i + 1]) * math.tan(math.radians(self.eave_slope_deg)))

    @property
    def roof_apex_rise_m(self) -> float:
        """Height above the roof's edge at which the roof's slope meets the axis."""
        return float(self.eave_radii_m[-1] * math.tan(math.radians(self.roof_pitch_deg)))

    @property
    def total_height_m(self) -> float:
        return self.roof_base_z_m + self.eave_thickness_m + self.roof_rise_m + self.finial_height_m


@dataclass(frozen=True)
class TwoStoreyParams(SiteParams):
    """A lower drum with a narrower upper drum on it, on the z axis (metres)."""

    lower_radius_m: float = 20.0
    lower_height_m: float = 12.0
    upper_radius_m: float = 9.0
    upper_height_m: float = 15.0
    segments: int = 128
    terrain: Terrain = FLAT_GROUND

    def __post_init__(self) -> None:
        self._check_site("TwoStoreyParams")
        for name in ("lower_radius_m", "lower_height_m", "upper_radius_m", "upper_height_m"):
            require(is_number(getattr(self, name)) and getattr(self, name) > 0, name, getattr(self, name), "a number > 0", "TwoStoreyParams")
        require(self.upper_radius_m < self.lower_radius_m, "upper_radius_m", self.upper_radius_m,
               f"< lower_radius_m ({self.lower_radius_m})", "TwoStoreyParams")
        require(isinstance(self.segments, (int, np.integer)) and self.segments >= 8, "segments", self.segments, "an integer >= 8", "TwoStoreyParams")


@dataclass(frozen=True)
class HallTowerParams(SiteParams):
    """A box hall centred on the origin, long along x, with a round tower beyond its +x end."""

    hall_length_m: float = 40.0
    hall_width_m: float = 20.0
    hall_height_m: float = 10.0
    tower_radius_m: float = 6.0
    tower_height_m: float = 35.0
    tower_gap_m: float = 0.0
    segments: int = 96
    terrain: Terrain = FLAT_GROUND

    def __post_init__(self) -> None:
        w = "HallTowerParams"
        self._check_site(w)
        for name in ("hall_length_m", "hall_width_m", "hall_height_m", "tower_radius_m", "tower_height_m"):
            require(is_number(getattr(self, name)) and getattr(self, name) > 0, name, getattr(self, name), "a number > 0", w)
        require(is_number(self.tower_gap_m) and self.tower_gap_m >= 0, "tower_gap_m", self.tower_gap_m, "a number >= 0", where=w)
        require(isinstance(self.segments, (int, np.integer)) and self.segments >= 8, "segments", self.segments, "an integer >= 8", w)


Params = Union[TowerParams, TwoStoreyParams, HallTowerParams]
