"""Camera model: pixel pitch, ground sampling distance, footprint, gimbal range, presets.

A :class:`Camera` is a pinhole camera with a rectangular sensor. Its sensor is given
in its native (landscape) orientation; ``orientation="portrait"`` means the images are
taken with the sensor turned by 90 degrees, so the image's vertical axis spans the
sensor's long side. With distance ``D`` to the imaged surface and focal length ``f``:

* pixel pitch ``p = sensor_width / image_width``;
* GSD ``= D * p / f``;
* footprint ``= D * sensor / f`` along each image axis.

:data:`CAMERAS` holds presets of DJI cameras. Each records where its values come from
in ``source``; values that could not be checked against a DJI specification page are
marked ``(unverified)`` there.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace
from types import MappingProxyType
from typing import Mapping, NamedTuple, Sequence

import numpy as np

from ._checks import integer, positive
from .errors import ParameterError, PlanningError

__all__ = ["Camera", "Footprint", "FieldOfView", "CAMERAS"]

log = logging.getLogger(__name__)

_ORIENTATIONS = ("landscape", "portrait")
#: relative disagreement allowed between the pixel pitch along x and along y
_ASPECT_TOLERANCE = 0.05
_PITCH_EPS_DEG = 1e-9


class Footprint(NamedTuple):
    """Size of an image's footprint on a surface square to the optical axis, in metres.

    ``height_m`` runs along the image's vertical axis (which depends on the camera's
    orientation), ``width_m`` along its horizontal axis.
    """

    width_m: float
    height_m: float


class FieldOfView(NamedTuple):
    """Full angular field of view along the image's horizontal and vertical axes, degrees."""

    horizontal_deg: float
    vertical_deg: float


@dataclass(frozen=True)
class Camera:
    """A frame camera on a gimbal.

    Parameters
    ----------
    name
        A label (``"DJI Phantom 4 RTK"``).
    focal_mm
        Real (not 35 mm equivalent) focal length, millimetres.
    sensor_width_mm, sensor_height_mm
        Sensor size in its native orientation, millimetres.
    image_width_px, image_height_px
        Image size in pixels, native orientation (the same aspect as the sensor, within 5 %).
    pitch_min_deg, pitch_max_deg
        Gimbal pitch range the aircraft accepts in a mission: 0 horizontal, negative down.
    orientation
        ``"landscape"`` (default) or ``"portrait"`` (sensor turned by 90 degrees).
    source
        Where the values come from.

    Raises
    ------
    ParameterError
        For a non-positive size, a pitch range that is empty or outside [-180, 180], an
        unknown orientation, or a sensor whose aspect disagrees with the image's.

    Examples
    --------
    A user-defined camera is one call:

    >>> cam = Camera("my camera", focal_mm=8.8, sensor_width_mm=13.2, sensor_height_mm=8.8,
    ...              image_width_px=5472, image_height_px=3648, pitch_min_deg=-90, pitch_max_deg=30)
    >>> round(cam.pixel_pitch_m * 1e6, 3)
    2.412
    >>> round(cam.gsd_m(11.0) * 1000, 2)
    3.02
    >>> [round(v, 9) for v in cam.footprint_m(11.0)]
    [16.5, 11.0]
    >>> [round(v, 9) for v in cam.portrait().footprint_m(11.0)]
    [11.0, 16.5]
    """

    name: str
    focal_mm: float
    sensor_width_mm: float
    sensor_height_mm: float
    image_width_px: int
    image_height_px: int
    pitch_min_deg: float
    pitch_max_deg: float
    orientation: str = "landscape"
    source: str = ""

    def __post_init__(self) -> None:
        where = f"Camera {self.name!r}"
        if not isinstance(self.name, str) or not self.name:
            raise ParameterError("name", self.name, "a non-empty string")
        for f in ("focal_mm", "sensor_width_mm", "sensor_height_mm"):
            object.__setattr__(self, f, positive(f, getattr(self, f), where=where))
        for f in ("image_width_px", "image_height_px"):
            object.__setattr__(self, f, integer(f, getattr(self, f), where=where, low=1))
        for f in ("pitch_min_deg", "pitch_max_deg"):
            v = getattr(self, f)
            try:
                fv = float(v)
            except (TypeError, ValueError):
                raise ParameterError(f, v, "a number of degrees in [-180, 180]", where=where) from None
            if not (math.isfinite(fv) and -180.0 <= fv <= 180.0):
                raise ParameterError(f, v, "a number of degrees in [-180, 180]", where=where)
            object.__setattr__(self, f, fv)
        if not self.pitch_min_deg < self.pitch_max_deg:
            raise ParameterError(
                "pitch_max_deg", self.pitch_max_deg, f"a pitch greater than pitch_min_deg={self.pitch_min_deg}",
                where=where,
            )
        if self.orientation not in _ORIENTATIONS:
            raise ParameterError("orientation", self.orientation, "'landscape' or 'portrait'", where=where)
        px = self.sensor_width_mm / self.image_width_px
        py = self.sensor_height_mm / self.image_height_px
        if abs(px - py) > _ASPECT_TOLERANCE * max(px, py):
            raise ParameterError(
                "sensor_height_mm",
                self.sensor_height_mm,
                f"a sensor of the image's aspect ({self.image_width_px}x{self.image_height_px} px gives "
                f"{self.sensor_width_mm * self.image_height_px / self.image_width_px:.3f} mm for a "
                f"{self.sensor_width_mm} mm wide sensor; give the cropped sensor size for cropped modes)",
                where=where,
            )
        if not isinstance(self.source, str):
            raise ParameterError("source", self.source, "a string", where=where)

    # ------------------------------------------------------------------ geometry
    @property
    def pixel_pitch_m(self) -> float:
        """Size of one pixel on the sensor, metres (sensor width / image width)."""
        return self.sensor_width_mm / self.image_width_px * 1e-3

    @property
    def focal_m(self) -> float:
        """Focal length in metres."""
        return self.focal_mm * 1e-3

    def _image_sensor_mm(self) -> tuple[float, float]:
        """Sensor extent along the image's (horizontal, vertical) axes."""
        if self.orientation == "portrait":
            return self.sensor_height_mm, self.sensor_width_mm
        return self.sensor_width_mm, self.sensor_height_mm

    @property
    def image_size_px(self) -> tuple[int, int]:
        """Image (width, height) in pixels as taken (portrait swaps)."""
        if self.orientation == "portrait":
            return self.image_height_px, self.image_width_px
        return self.image_width_px, self.image_height_px

    @property
    def fov_deg(self) -> FieldOfView:
        """Full field of view along the image's horizontal and vertical axes.

        Examples
        --------
        >>> [round(a, 1) for a in CAMERAS["p4rtk"].fov_deg]
        [73.7, 53.1]
        """
        w, h = self._image_sensor_mm()
        return FieldOfView(
            math.degrees(2.0 * math.atan(w / (2.0 * self.focal_mm))),
            math.degrees(2.0 * math.atan(h / (2.0 * self.focal_mm))),
        )

    def gsd_m(self, distance_m: float | np.ndarray) -> float | np.ndarray:
        """Ground sampling distance at ``distance_m`` along the optical axis: D * pitch / f.

        Examples
        --------
        >>> round(CAMERAS["p4rtk"].gsd_m(11.674) * 1000, 2)
        3.2
        """
        d = self._distances("distance_m", distance_m)
        g = d * (self.pixel_pitch_m / self.focal_m)
        return float(g) if np.ndim(g) == 0 else g

    def distance_for_gsd(self, gsd_m: float | np.ndarray) -> float | np.ndarray:
        """Distance along the optical axis that gives ``gsd_m``: GSD * f / pitch.

        Examples
        --------
        >>> round(CAMERAS["p4rtk"].distance_for_gsd(0.0032), 3)
        11.674
        """
        g = self._distances("gsd_m", gsd_m)
        d = g * (self.focal_m / self.pixel_pitch_m)
        return float(d) if np.ndim(d) == 0 else d

    def footprint_m(self, distance_m: float) -> Footprint:
        """Footprint of one image on a surface square to the optical axis at ``distance_m``.

        Examples
        --------
        >>> fp = CAMERAS["p4rtk"].footprint_m(10.0)
        >>> round(fp.width_m, 9), round(fp.height_m, 9)
        (15.0, 10.0)
        """
        d = float(self._distances("distance_m", distance_m))
        w, h = self._image_sensor_mm()
        return Footprint(d * w / self.focal_mm, d * h / self.focal_mm)

    @staticmethod
    def _distances(name: str, value: float | np.ndarray) -> np.ndarray:
        try:
            a = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ParameterError(name, value, "a finite number > 0 (or an array of them)") from None
        if a.size == 0 or not np.all(np.isfinite(a)) or not np.all(a > 0):
            raise ParameterError(name, value, "a finite number > 0 (or an array of them)")
        return a

    # ------------------------------------------------------------------ orientation
    def portrait(self) -> "Camera":
        """The same camera with its sensor turned by 90 degrees (image vertical = long side)."""
        return replace(self, orientation="portrait")

    def landscape(self) -> "Camera":
        """The same camera in its native orientation."""
        return replace(self, orientation="landscape")

    # ------------------------------------------------------------------ gimbal
    def pitch_ok(self, pitch_deg: float | np.ndarray) -> np.ndarray:
        """Boolean array: which pitches lie inside the gimbal range (1e-9 deg tolerance)."""
        p = np.asarray(pitch_deg, dtype=np.float64)
        return (p >= self.pitch_min_deg - _PITCH_EPS_DEG) & (p <= self.pitch_max_deg + _PITCH_EPS_DEG)

    def check_pitch(self, pitch_deg: float | Sequence[float] | np.ndarray, *, what: str | Sequence[str] = "pitch") -> None:
        """Raise :class:`PlanningError` if any pitch lies outside the gimbal range.

        Parameters
        ----------
        pitch_deg
            One pitch or an array of pitches, degrees.
        what
            A label for the message, or one label per pitch (e.g. the shot ids), in
            which case the message names the shots at fault.

        Examples
        --------
        >>> CAMERAS["p4rtk"].check_pitch([-90.0, 0.0, 30.0], what=["a", "b", "c"])
        >>> CAMERAS["p4rtk"].check_pitch([-95.0, 0.0, 35.0], what=["a", "b", "c"])
        Traceback (most recent call last):
        ...
        heritage_survey.errors.PlanningError: 2 shots have a gimbal pitch outside ...
        """
        p = np.atleast_1d(np.asarray(pitch_deg, dtype=np.float64))
        bad = ~self.pitch_ok(p) | ~np.isfinite(p)
        if not bad.any():
            return
        rng = f"[{self.pitch_min_deg:g}, {self.pitch_max_deg:g}] deg of camera {self.name!r}"
        if isinstance(what, str):
            vals = ", ".join(f"{v:.2f}" for v in p[bad][:5])
            raise PlanningError(f"{what}: gimbal pitch {vals} deg outside the range {rng}")
        labels = list(what)
        if len(labels) != p.size:
            raise ParameterError("what", f"{len(labels)} labels", f"one label per pitch ({p.size})")
        idx = np.flatnonzero(bad)
        shown = ", ".join(f"{labels[i]} ({p[i]:.2f})" for i in idx[:8])
        more = f" and {idx.size - 8} more" if idx.size > 8 else ""
        raise PlanningError(
            f"{idx.size} shots have a gimbal pitch outside the range {rng}: {shown}{more}; "
            "change the distance, the tilt or the camera"
        )


def _preset(**kw: object) -> Camera:
    return Camera(**kw)  # type: ignore[arg-type]


#: Presets of DJI cameras (read-only). ``CAMERAS["p4rtk"]`` is the case study's camera.
CAMERAS: Mapping[str, Camera] = MappingProxyType(
    {
        "p4rtk": _preset(
            name="DJI Phantom 4 RTK (FC6310R)",
            focal_mm=8.8,
            sensor_width_mm=13.2,
            sensor_height_mm=8.8,
            image_width_px=5472,
            image_height_px=3648,
            pitch_min_deg=-90.0,
            pitch_max_deg=30.0,
            source="DJI Phantom 4 RTK specs (1\" CMOS 20 MP, 8.8 mm / 24 mm equiv., 5472x3648, "
            "gimbal tilt -90..+30 deg); the study's camera",
        ),
        "m3e": _preset(
            name="DJI Mavic 3 Enterprise wide camera",
            focal_mm=12.29,
            sensor_width_mm=17.3,
            sensor_height_mm=13.0,
            image_width_px=5280,
            image_height_px=3956,
            pitch_min_deg=-90.0,
            pitch_max_deg=35.0,
            source="DJI Mavic 3 Enterprise specs (4/3 CMOS 20 MP, 24 mm equiv., 5280x3956, controllable "
            "tilt -90..+35 deg); focal 12.29 mm as written in its EXIF (unverified); sensor 17.3x13 mm "
            "nominal 4/3 size",
        ),
        "m4e": _preset(
            name="DJI Matrice 4E wide camera",
            focal_mm=12.29,
            sensor_width_mm=17.3,
            sensor_height_mm=13.0,
            image_width_px=5280,
            image_height_px=3956,
            pitch_min_deg=-90.0,
            pitch_max_deg=35.0,
            source="DJI Matrice 4E specs (4/3 CMOS 20 MP, 24 mm equiv., 5280x3956); focal 12.29 mm, "
            "sensor 17.3x13 mm and tilt -90..+35 deg (unverified)",
        ),
        "p1_35mm": _preset(
            name="DJI Zenmuse P1 with DL 35 mm lens",
            focal_mm=35.0,
            sensor_width_mm=35.9,
            sensor_height_mm=24.0,
            image_width_px=8192,
            image_height_px=5460,
            pitch_min_deg=-90.0,
            pitch_max_deg=30.0,
            source="DJI Zenmuse P1 specs (full frame 35.9x24 mm, 45 MP, 8192x5460, DL 35 mm F2.8 LS ASPH); "
            "mission pitch range -90..+30 deg on the M300/M350 RTK (unverified; the gimbal's "
            "mechanical range is wider)",
        ),
        "m30_wide": _preset(
            name="DJI M30 wide camera",
            focal_mm=4.5,
            sensor_width_mm=6.4,
            sensor_height_mm=4.8,
            image_width_px=4000,
            image_height_px=3000,
            pitch_min_deg=-120.0,
            pitch_max_deg=45.0,
            source="DJI M30 series specs (wide: 1/2\" CMOS 12 MP, 4000x3000, 24 mm equiv., DFOV 84 deg; "
            "gimbal tilt -120..+45 deg); focal 4.5 mm and sensor 6.4x4.8 mm (unverified)",
        ),
        "h20_wide": _preset(
            name="DJI Zenmuse H20 wide camera",
            focal_mm=4.5,
            sensor_width_mm=6.17,
            sensor_height_mm=4.55,
            image_width_px=4056,
            image_height_px=3040,
            pitch_min_deg=-120.0,
            pitch_max_deg=30.0,
            source="DJI Zenmuse H20 specs (wide: 1/2.3\" CMOS 12 MP, 4056x3040, 4.5 mm / 24 mm equiv., "
            "DFOV 82.9 deg); sensor 6.17x4.55 mm and tilt -120..+30 deg (unverified)",
        ),
    }
)
