"""Normal-aimed rings of stations around a cone (the study's roof design).

Study design (DESIGN.md §5): slope β = atan(hc / rb); the optical axis is the cone's
outward normal through the midpoint of the generatrix, so the depression is 90° - β and
the camera stands at D from that midpoint along the normal (D from the GSD); stations a
chord Δs apart on the camera ring (step 2 asin(Δs / 2R)); convergent tilt
γ = atan(ΔS / D), ΔS the shift of the aim point along the generatrix.

The envelope cone is the least-squares cone moved out by ``envelope_m`` along its normal:
the same slope, base radius ``cone.envelope_base_radius_m``. The generatrix runs on the
envelope from the base (cutting plane) to the part's top (``top_m`` or the apex height).
Beyond the study: where one ring's three shots cannot cover the whole generatrix, several
rings are spread along it, each aimed along the normal at its own aim point.
"""

from __future__ import annotations

import logging
import math

import numpy as np  # noqa: F401  (used by the doctests)
import pandas as pd

from ..camera import Camera
from ..errors import ParameterError, PlanningError
from ..surfaces import Cone
from . import _common as C
from .._checks import overlap, positive

__all__ = ["plan_cone", "cone_ring_coverage_m"]

log = logging.getLogger(__name__)


def cone_ring_coverage_m(camera: Camera, distance_m: float, tilt_deg: float | None) -> float:
    """Length of generatrix one ring covers: its shots' union, measured along the generatrix.

    The straight shot covers ``2 D tan(v/2)`` (v the vertical field of view, i.e. the
    footprint height), the tilted ones reach ``D tan(γ + v/2)`` on either side.

    Examples
    --------
    >>> from heritage_survey.camera import CAMERAS
    >>> round(cone_ring_coverage_m(CAMERAS["p4rtk"], 10.0, None), 6)
    10.0
    """
    half_v = math.radians(camera.fov_deg.vertical_deg) / 2.0
    g = 0.0 if tilt_deg is None else math.radians(tilt_deg)
    if g >= 2.0 * half_v:
        raise PlanningError(
            f"convergent tilt {math.degrees(g):.2f} deg is at least the vertical field of view "
            f"{math.degrees(2 * half_v):.2f} deg of camera {camera.name!r}: the tilted shots would not overlap the "
            "straight one; use a smaller tilt_shift_m or a larger tilt_overlap"
        )
    reach = g + half_v
    if reach >= math.radians(89.9):
        return math.inf
    return 2.0 * distance_m * math.tan(reach)


def plan_cone(
    cone: Cone,
    camera: Camera,
    *,
    distance_m: float | None = None,
    gsd_m: float | None = None,
    baseline_m: float,
    tilt_shift_m: float | None = None,
    tilt_overlap: float | None = None,
    convergent: bool = True,
    clockwise: bool = True,
    surface_id: str = "B",
) -> pd.DataFrame:
    """A ring (or rings) of normal-aimed stations around a cone, three shots a station.

    Parameters
    ----------
    cone
        The part (local frame): ``base_center`` on the cutting plane, ``axis`` toward the apex.
    camera
        The camera; its gimbal range is checked (the shots are named when a pitch is outside).
    distance_m, gsd_m
        Exactly one: D from the aim point along the normal, or the GSD that fixes it.
    baseline_m
        Δs, the largest chord between neighbouring stations on the camera ring.
    tilt_shift_m, tilt_overlap
        For convergent shots, exactly one: ΔS, the shift of the tilted shots' aim point
        along the generatrix, or the overlap of a tilted shot's footprint with the
        straight one's along the generatrix (ΔS = footprint height x (1 - overlap)).
    convergent
        Three shots a station (center, up toward the apex, down toward the base) when True.
    clockwise
        Direction of travel along a ring, seen from above.
    surface_id
        Goes into the shot ids (``B-L0-S012-up``); lines and stations count from 0, line 0
        the lowest ring.

    Returns
    -------
    DataFrame
        A stations table plus ``distance_lsq_m`` and ``gsd_lsq_m``; ``target_*`` are the
        aim points on the envelope.

    Raises
    ------
    ParameterError
        For a bad or missing parameter.
    PlanningError
        When a pitch is outside the camera's gimbal range (the shots are named): e.g. a
        flat cone whose down shots would look past the nadir (pitch < -90 for an aircraft
        facing the axis), or a camera that cannot look down 90° - β; or when the tilt is
        so large that the tilted shots no longer overlap the straight one.

    Examples
    --------
    The case study's cone roof: rb = 16 m, hc = 5.5 m, GSD 3.2 mm, Δs = 1.5 m, ΔS = 3 m.

    >>> from heritage_survey.camera import CAMERAS
    >>> roof = Cone([0, 0, 46.0], [0, 0, 1], 16.0, 5.5)
    >>> st = plan_cone(roof, CAMERAS["p4rtk"], gsd_m=0.0032, baseline_m=1.5, tilt_shift_m=3.0)
    >>> c = st[st.shot == "center"]
    >>> len(st), len(c), round(float(c.distance_m.iloc[0]), 1), round(float(-c.pitch_deg.iloc[0]))
    (150, 50, 11.7, 71)
    >>> round(float(np.hypot(c.x_m, c.y_m).iloc[0]), 1), round(float(c.z_m.iloc[0] - 46.0), 2)
    (11.8, 13.79)
    """
    where = "plan_cone"
    C.check_camera(camera)
    surface_id = C.check_surface_id(surface_id)
    if not isinstance(cone, Cone):
        raise ParameterError("cone", cone, "a Cone", where=where)
    convergent = C.check_bool("convergent", convergent, where=where)
    clockwise = C.check_bool("clockwise", clockwise, where=where)
    d = C.resolve_distance(camera, distance_m, gsd_m, where=where)
    ds = positive("baseline_m", baseline_m, where=where)
    if tilt_shift_m is not None and tilt_overlap is not None:
        raise ParameterError(
            "tilt_shift_m/tilt_overlap", {"tilt_shift_m": tilt_shift_m, "tilt_overlap": tilt_overlap},
            "at most one of them", where=where,
        )
    shift: float | None = None
    if tilt_shift_m is not None:
        shift = positive("tilt_shift_m", tilt_shift_m, where=where)
    elif tilt_overlap is not None:
        shift = camera.footprint_m(d).height_m * (1.0 - overlap("tilt_overlap", tilt_overlap, where=where))
        if shift <= 0:
            raise ParameterError("tilt_overlap", tilt_overlap, "a fraction < 1", where=where)
    if convergent and shift is None:
        raise ParameterError(
            "tilt_shift_m/tilt_overlap", None,
            "one of tilt_shift_m (ΔS, m along the generatrix) or tilt_overlap (fraction in [0, 1)) "
            "for convergent shots, or convergent=False", where=where,
        )
    if not convergent:
        shift = None
    beta = math.atan2(cone.height_m, cone.base_radius_m)
    sin_b, cos_b = math.sin(beta), math.cos(beta)
    rb_env = cone.envelope_base_radius_m
    top = cone.top_m if cone.top_m is not None else cone.height_m
    length = top / sin_b
    gamma_deg = None if shift is None else math.degrees(math.atan2(shift, d))
    cover = cone_ring_coverage_m(camera, d, gamma_deg)
    n_rings = 1 if not math.isfinite(cover) else max(1, math.ceil(length / cover - 1e-9))
    a = cone.axis
    shots = C.ShotSet()
    for k in range(n_rings):
        s = length * (k + 0.5) / n_rings
        h_aim = s * sin_b
        rho_aim = rb_env - s * cos_b
        rho_cam = rho_aim + d * sin_b
        centre = cone.base_center + a * (h_aim + d * cos_b)
        C.add_ring(
            shots, line=k, ring_center=centre, axis=a, rho_m=rho_cam, normal_ra=(sin_b, cos_b),
            up_ra=(-cos_b, sin_b), distance_m=d, baseline_m=ds, clockwise=clockwise, shift_m=shift, where=where,
        )
    log.info(
        "cone %s: slope %.2f deg, D=%.3f m, %d ring(s) over a %.3f m generatrix (one covers %.3f m)",
        surface_id, math.degrees(beta), d, n_rings, length, cover,
    )
    return C.assemble(shots, surface=cone, surface_id=surface_id, surface_kind="cone", camera=camera)

