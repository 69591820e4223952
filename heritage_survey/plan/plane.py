"""Strips of camera stations over a planar part: facade strips or a nadir lawnmower.

* A plane whose normal lies within ``nadir_max_tilt_deg`` (default 20°) of local +z is
  flown as a nadir lawnmower: strips along the plane's ``u_axis``, stacked along its
  ``v_axis``, the camera ``distance`` above the envelope plane looking straight down
  (shot ``nadir``, pitch -90°). The image's vertical axis runs along the strip, so the
  forward step is footprint height x (1 - forward overlap), the strip step footprint
  width x (1 - side overlap).
* Any other plane (a facade) gets horizontal strips, stacked upward, the camera at
  ``distance`` from the envelope along the normal, looking along -normal with its image
  upright: forward step footprint width x (1 - forward overlap), strip step footprint
  height x (1 - side overlap).

Stations are spread evenly along each strip with their centres from edge to edge (so
each edge is seen with the full overlap); strips the same across the stack. Strip 0 is
the first (lowest, or at the plane's v = 0 side); even strips run forward, odd strips
back (serpentine), and ``station`` counts in flight order. Convergent shots, when asked
for, tilt across the strips toward the neighbouring strip's aim point
(γ = atan(strip step / d)).
"""

from __future__ import annotations

import logging
import math

import numpy as np
import pandas as pd

from ..camera import Camera
from ..errors import ParameterError
from ..surfaces import Plane
from . import _common as C
from .._checks import overlap

__all__ = ["plan_plane", "strip_count"]

log = logging.getLogger(__name__)


def strip_count(extent_m: float, step_m: float) -> int:
    """Stations (or strips) with centres from edge to edge of ``extent_m`` at most ``step_m`` apart.

    Examples
    --------
    >>> strip_count(10.0, 4.0), strip_count(8.0, 4.0)
    (4, 3)
    """
    return int(math.ceil(extent_m / step_m - 1e-9)) + 1


def _spread(lo: float, hi: float, n: int) -> np.ndarray:
    return np.linspace(lo, hi, n)


def plan_plane(
    plane: Plane,
    camera: Camera,
    *,
    distance_m: float | None = None,
    gsd_m: float | None = None,
    forward_overlap: float,
    side_overlap: float,
    convergent: bool = False,
    nadir_max_tilt_deg: float = 20.0,
    surface_id: str = "C",
) -> pd.DataFrame:
    """Serpentine strips parallel to a planar part.

    Parameters
    ----------
    plane
        The part (local frame), ``normal`` toward the camera side.
    camera
        The camera; its gimbal range is checked.
    distance_m, gsd_m
        Exactly one: the standoff from the envelope plane (vertical for a nadir
        lawnmower, along the normal for a facade), or the GSD that fixes it.
    forward_overlap, side_overlap
        Overlap between neighbouring images along a strip and between strips, fractions
        in [0, 1).
    convergent
        Add up/down shots tilted toward the neighbouring strips.
    nadir_max_tilt_deg
        Largest angle between the normal and the vertical for a nadir lawnmower.
    surface_id
        Goes into the shot ids (``C-L3-S004-center``).

    Returns
    -------
    DataFrame
        A stations table plus ``distance_lsq_m`` and ``gsd_lsq_m``.

    Examples
    --------
    A 30 m x 12 m facade facing -y, at 10 m: footprint 15 m x 10 m.

    >>> from heritage_survey.camera import CAMERAS
    >>> wall = Plane([0, 0, 0], [0, -1, 0], [1, 0, 0], 30.0, 12.0)
    >>> st = plan_plane(wall, CAMERAS["p4rtk"], distance_m=10.0, forward_overlap=0.8, side_overlap=0.6)
    >>> st.line.nunique(), int((st.line == 0).sum()), sorted(set(st.pitch_deg.round(9)))
    (4, 11, [0.0])
    >>> st.waypoint_id.iloc[11], round(float(st.x_m.iloc[11]), 9)
    ('C-L1-S000', 30.0)
    """
    where = "plan_plane"
    C.check_camera(camera)
    surface_id = C.check_surface_id(surface_id)
    if not isinstance(plane, Plane):
        raise ParameterError("plane", plane, "a Plane", where=where)
    convergent = C.check_bool("convergent", convergent, where=where)
    d = C.resolve_distance(camera, distance_m, gsd_m, where=where)
    fo = overlap("forward_overlap", forward_overlap, where=where)
    so = overlap("side_overlap", side_overlap, where=where)
    tilt_max = float(nadir_max_tilt_deg)
    if not (math.isfinite(tilt_max) and 0.0 <= tilt_max < 90.0):
        raise ParameterError("nadir_max_tilt_deg", nadir_max_tilt_deg, "an angle in [0, 90) degrees", where=where)
    n = plane.normal
    z = np.array([0.0, 0.0, 1.0])
    q0 = plane.origin + plane.envelope_m * n
    fp = camera.footprint_m(d)
    nadir = float(n @ z) >= math.cos(math.radians(tilt_max))
    corners = np.array(
        [[0.0, 0.0], [plane.width_m, 0.0], [0.0, plane.height_m], [plane.width_m, plane.height_m]]
    )
    if nadir:
        a1, a2 = plane.u_axis, plane.v_axis
        step1, step2 = fp.height_m * (1.0 - fo), fp.width_m * (1.0 - so)
    else:
        a1 = np.cross(z, n)
        a1 = a1 / np.linalg.norm(a1)
        a2 = np.cross(n, a1)
        step1, step2 = fp.width_m * (1.0 - fo), fp.height_m * (1.0 - so)
    pts = corners[:, :1] * plane.u_axis + corners[:, 1:] * plane.v_axis  # corner offsets from origin
    c1, c2 = pts @ a1, pts @ a2
    n1 = strip_count(float(c1.max() - c1.min()), step1)
    n2 = strip_count(float(c2.max() - c2.min()), step2)
    s1 = _spread(float(c1.min()), float(c1.max()), n1)
    s2 = _spread(float(c2.min()), float(c2.max()), n2)
    toward = None
    if not nadir:  # the aircraft faces the facade
        h = -n.copy()
        h[2] = 0.0
        if np.linalg.norm(h) > 1e-9:
            toward = h / np.linalg.norm(h)
    shots = C.ShotSet()
    for j, v in enumerate(s2):
        along = s1 if j % 2 == 0 else s1[::-1]
        targets = q0 + np.outer(along, a1) + v * a2
        if nadir:
            pos = targets + d * z
            dir_c = np.broadcast_to(-z, pos.shape)
        else:
            pos = targets + d * n
            dir_c = np.broadcast_to(-n, pos.shape)
        C.expand_shots(
            shots, line=np.full(n1, j), station=np.arange(n1), pos=pos, dir_center=dir_c,
            up=np.broadcast_to(a2, pos.shape), distance_m=d, shift_m=step2 if convergent else None,
            center_name="nadir" if nadir else "center",
            toward=None if toward is None else np.broadcast_to(toward, pos.shape),
        )
    log.info(
        "plane %s: %s, %d strips of %d stations (steps %.3f m along, %.3f m across)",
        surface_id, "nadir lawnmower" if nadir else "facade strips", n2, n1, step1, step2,
    )
    return C.assemble(shots, surface=plane, surface_id=surface_id, surface_kind="plane", camera=camera)
