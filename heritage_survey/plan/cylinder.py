"""Rings of camera stations around a cylinder (the study's design), and around a
tapering body whose rings follow the taper.

Study design (DESIGN.md §5): flight radius R = r_env + d; stations a chord Δs apart,
angular step 2 asin(Δs / 2R), n = ceil(360° / step) spread evenly; ring spacing
Δh = footprint height x (1 - side overlap); μ = round((H - Hmin) / Δh) rings (at least 1)
at Hmin, Hmin + Δh, ...; convergent tilt γ = atan(Δh / d), the tilted shots centred
where the adjacent ring's straight shot is.

Heights ``z_min_m`` / ``z_max_m`` are axial coordinates measured like local z: a point p
has height ``center_z + (p - center) . axis``, which is its local z on a vertical axis.
"""

from __future__ import annotations

import logging
import math

import numpy as np  # noqa: F401  (the examples below use it)
import pandas as pd

from ..camera import Camera
from ..errors import ParameterError, PlanningError
from ..surfaces import Cone, Cylinder
from . import _common as C
from .._checks import is_number, overlap, positive, require

__all__ = ["plan_cylinder", "plan_frustum", "taper_comparison", "ring_count"]

log = logging.getLogger(__name__)


def ring_count(span_m: float, spacing_m: float) -> int:
    """Rings over a span: round(span / spacing) to the nearest, at least 1.

    Examples
    --------
    >>> ring_count(46 - 30, 11.0 * (1 - 0.64))
    4
    """
    return max(1, int(math.floor(span_m / spacing_m + 0.5)))


def _line_spacing(camera: Camera, d: float, line_spacing_m: object, side_overlap: object, where: str) -> float:
    if (line_spacing_m is None) == (side_overlap is None):
        raise ParameterError(
            "line_spacing_m/side_overlap",
            {"line_spacing_m": line_spacing_m, "side_overlap": side_overlap},
            "exactly one of line_spacing_m (m between rings) or side_overlap (fraction in [0, 1))",
            where=where,
        )
    if line_spacing_m is not None:
        return positive("line_spacing_m", line_spacing_m, where=where)
    so = overlap("side_overlap", side_overlap, where=where)
    return camera.footprint_m(d).height_m * (1.0 - so)


def _z_range(z0: float, length: float, z_min_m: object, z_max_m: object, where: str) -> tuple[float, float]:
    lo = z0 if z_min_m is None else z_min_m
    hi = z0 + length if z_max_m is None else z_max_m
    for name, v in (("z_min_m", lo), ("z_max_m", hi)):
        require(is_number(v), name, v, "a finite height in metres", where=where)
    if not float(hi) > float(lo):
        raise ParameterError("z_max_m", hi, f"a height above z_min_m={lo}", where=where)
    return float(lo), float(hi)


def plan_cylinder(
    cylinder: Cylinder | Cone,
    camera: Camera,
    *,
    distance_m: float | None = None,
    gsd_m: float | None = None,
    baseline_m: float,
    line_spacing_m: float | None = None,
    side_overlap: float | None = None,
    z_min_m: float | None = None,
    z_max_m: float | None = None,
    convergent: bool = True,
    clockwise: bool = True,
    follow_taper: bool | None = None,
    surface_id: str = "A",
) -> pd.DataFrame:
    """Rings of stations around a cylinder, three convergent shots a station.

    Parameters
    ----------
    cylinder
        The part (local frame). A :class:`~heritage_survey.surfaces.Cone` (a tapering
        body, e.g. with ``top_m``) is planned by :func:`plan_frustum` unless
        ``follow_taper=False``, which plans the study's single-radius cylinder around its
        widest envelope radius in ``[z_min_m, z_max_m]``, with distances and GSD measured
        to the cone.
    camera
        The camera; its footprint height sets the ring spacing, its gimbal range is checked.
    distance_m, gsd_m
        Exactly one: the standoff d from the envelope, or the GSD that fixes it.
    baseline_m
        Δs, the largest chord between neighbouring stations on a ring.
    line_spacing_m, side_overlap
        Exactly one: Δh directly, or the side overlap between rings (fraction in [0, 1)).
    z_min_m, z_max_m
        Hmin and H, the span to cover (axial heights, see the module); default the
        cylinder's own extent.
    convergent
        Three shots a station (center, up, down) when True, the straight one only otherwise.
    clockwise
        Direction of travel along a ring, seen from above.
    follow_taper
        For a Cone only: True (default) follow the taper, False single radius.
    surface_id
        Goes into the shot ids, e.g. ``A-L2-S017-up``; lines and stations count from 0.

    Returns
    -------
    DataFrame
        A stations table (:data:`heritage_survey.tables.STATIONS`) plus
        ``distance_lsq_m`` and ``gsd_lsq_m`` (to the least-squares surface).

    Raises
    ------
    ParameterError
        For a bad or missing parameter.
    PlanningError
        When a shot's pitch is outside the camera's gimbal range (the shots are named).

    Examples
    --------
    The case study's cylinder: R = 27 m, 85 stations a ring, 4 rings, 1020 images.

    >>> from heritage_survey.camera import CAMERAS
    >>> cyl = Cylinder([0, 0, 0], [0, 0, 1], 16.0, 46.0)
    >>> st = plan_cylinder(cyl, CAMERAS["p4rtk"], distance_m=11.0, baseline_m=2.0,
    ...                    side_overlap=0.64, z_min_m=30.0, z_max_m=46.0)
    >>> len(st), st.line.nunique(), st.waypoint_id.nunique()
    (1020, 4, 340)
    >>> st.shot_id.iloc[0], round(float(np.hypot(st.x_m, st.y_m).max()), 9)
    ('A-L0-S000-center', 27.0)
    >>> round(float(st.pitch_deg.max()), 1)
    19.8
    """
    where = "plan_cylinder"
    C.check_camera(camera)
    surface_id = C.check_surface_id(surface_id)
    if isinstance(cylinder, Cone):
        if follow_taper is None or C.check_bool("follow_taper", follow_taper, where=where):
            return plan_frustum(
                cylinder, camera, distance_m=distance_m, gsd_m=gsd_m, baseline_m=baseline_m,
                line_spacing_m=line_spacing_m, side_overlap=side_overlap, z_min_m=z_min_m, z_max_m=z_max_m,
                convergent=convergent, clockwise=clockwise, surface_id=surface_id,
            )
        return _single_radius_around_cone(
            cylinder, camera, distance_m=distance_m, gsd_m=gsd_m, baseline_m=baseline_m,
            line_spacing_m=line_spacing_m, side_overlap=side_overlap, z_min_m=z_min_m, z_max_m=z_max_m,
            convergent=convergent, clockwise=clockwise, surface_id=surface_id,
        )
    if not isinstance(cylinder, Cylinder):
        raise ParameterError("cylinder", cylinder, "a Cylinder (or a Cone for a tapering body)", where=where)
    if follow_taper:
        raise ParameterError("follow_taper", follow_taper, "None or False for a Cylinder (it has no taper)", where=where)
    convergent = C.check_bool("convergent", convergent, where=where)
    clockwise = C.check_bool("clockwise", clockwise, where=where)
    d = C.resolve_distance(camera, distance_m, gsd_m, where=where)
    ds = positive("baseline_m", baseline_m, where=where)
    dh = _line_spacing(camera, d, line_spacing_m, side_overlap, where)
    cz = float(cylinder.center[2])
    lo, hi = _z_range(cz, cylinder.height_m, z_min_m, z_max_m, where)
    R = cylinder.envelope_radius_m + d
    mu = ring_count(hi - lo, dh)
    a = cylinder.axis
    shots = C.ShotSet()
    counts = []
    for k in range(mu):
        centre = cylinder.center + a * (lo + k * dh - cz)
        counts.append(
            C.add_ring(
                shots, line=k, ring_center=centre, axis=a, rho_m=R, normal_ra=(1.0, 0.0), up_ra=(0.0, 1.0),
                distance_m=d, baseline_m=ds, clockwise=clockwise, shift_m=dh if convergent else None, where=where,
            )
        )
    log.info(
        "cylinder %s: R=%.3f m, %d rings of %d stations, ring spacing %.3f m, tilt %.2f deg",
        surface_id, R, mu, counts[0], dh, math.degrees(math.atan2(dh, d)),
    )
    return C.assemble(shots, surface=cylinder, surface_id=surface_id, surface_kind="cylinder", camera=camera)


def _cone_meridian(cone: Cone) -> tuple[float, float, float]:
    """(envelope base radius, sin beta, cos beta) of a cone's envelope."""
    beta = math.atan2(cone.height_m, cone.base_radius_m)
    return cone.envelope_base_radius_m, math.sin(beta), math.cos(beta)


def plan_frustum(
    cone: Cone,
    camera: Camera,
    *,
    distance_m: float | None = None,
    gsd_m: float | None = None,
    baseline_m: float,
    line_spacing_m: float | None = None,
    side_overlap: float | None = None,
    z_min_m: float | None = None,
    z_max_m: float | None = None,
    convergent: bool = True,
    clockwise: bool = True,
    surface_id: str = "A",
) -> pd.DataFrame:
    """Rings that follow a tapering body, each at the same distance and GSD from its envelope.

    The aim points run up the envelope's generatrix from ``z_min_m`` to ``z_max_m``
    (axial heights of the aim points; default the cone's base to its ``top_m`` or apex), a
    line spacing Δ apart along the generatrix (footprint height x (1 - side overlap), or
    given), round(L / Δ) rings (at least 1) for a generatrix of length L. Each camera
    stands at d from its aim point along the outward normal and looks along the inward
    normal (pitch -(90° - β), β the slope); convergent shots tilt by atan(Δ / d) along the
    generatrix. A cone of slope 90° gives :func:`plan_cylinder`'s rings exactly.

    Parameters are those of :func:`plan_cylinder`.

    Examples
    --------
    A body tapering from 15 m to 9 m radius over 20 m: every shot is 8 m from the envelope.

    >>> from heritage_survey.camera import CAMERAS
    >>> body = Cone([0, 0, 0], [0, 0, 1], 15.0, 50.0, top_m=20.0)
    >>> st = plan_frustum(body, CAMERAS["p4rtk"], distance_m=8.0, baseline_m=3.0, side_overlap=0.6)
    >>> c = st[st.shot == "center"]
    >>> st.line.nunique(), bool(np.allclose(c.distance_m, 8.0)), bool(np.allclose(c.distance_lsq_m, 8.0))
    (7, True, True)
    """
    where = "plan_frustum"
    C.check_camera(camera)
    surface_id = C.check_surface_id(surface_id)
    if not isinstance(cone, Cone):
        raise ParameterError("cone", cone, "a Cone (use plan_cylinder for a Cylinder)", where=where)
    convergent = C.check_bool("convergent", convergent, where=where)
    clockwise = C.check_bool("clockwise", clockwise, where=where)
    d = C.resolve_distance(camera, distance_m, gsd_m, where=where)
    ds = positive("baseline_m", baseline_m, where=where)
    dg = _line_spacing(camera, d, line_spacing_m, side_overlap, where)
    cz = float(cone.base_center[2])
    top = cone.top_m if cone.top_m is not None else cone.height_m
    lo, hi = _z_range(cz, top, z_min_m, z_max_m, where)
    rb_env, sin_b, cos_b = _cone_meridian(cone)
    hc_env = rb_env * cone.height_m / cone.base_radius_m
    h0 = lo - cz
    length = (hi - lo) / sin_b
    mu = ring_count(length, dg)
    a = cone.axis
    shots = C.ShotSet()
    for k in range(mu):
        s = k * dg
        h_aim = h0 + s * sin_b
        rho_aim = rb_env * (1.0 - h_aim / hc_env)
        if rho_aim <= 0.0:
            raise PlanningError(
                f"{where}: ring {k} of surface {surface_id!r} would aim at {h_aim:.3f} m along the axis, above the "
                f"envelope's apex ({hc_env:.3f} m); lower z_max_m or plan the top with plan_cone"
            )
        rho_cam = rho_aim + d * sin_b
        centre = cone.base_center + a * (h_aim + d * cos_b)
        C.add_ring(
            shots, line=k, ring_center=centre, axis=a, rho_m=rho_cam, normal_ra=(sin_b, cos_b),
            up_ra=(-cos_b, sin_b), distance_m=d, baseline_m=ds, clockwise=clockwise,
            shift_m=dg if convergent else None, where=where,
        )
    log.info("frustum %s: %d rings following the taper, spacing %.3f m along the generatrix", surface_id, mu, dg)
    return C.assemble(shots, surface=cone, surface_id=surface_id, surface_kind="cone", camera=camera)


def _single_radius_around_cone(cone: Cone, camera: Camera, *, z_min_m: float | None, z_max_m: float | None,
                               surface_id: str, **kw: object) -> pd.DataFrame:
    where = "plan_cylinder(follow_taper=False)"
    cz = float(cone.base_center[2])
    top = cone.top_m if cone.top_m is not None else cone.height_m
    lo, hi = _z_range(cz, top, z_min_m, z_max_m, where)
    rb_env, sin_b, _ = _cone_meridian(cone)
    # widest envelope radius over the span (the cone widens downward)
    h_lo = max(lo - cz, 0.0)
    r_env = rb_env * (1.0 - h_lo * cone.base_radius_m / (cone.height_m * rb_env))
    r_lsq = float(cone.radius_at(h_lo))
    if r_lsq <= 0:
        raise PlanningError(f"{where}: z_min_m={lo} lies above the apex of surface {surface_id!r}")
    cyl = Cylinder(cone.base_center, cone.axis, r_lsq, top, envelope_m=max(r_env - r_lsq, 0.0))
    st = plan_cylinder(cyl, camera, z_min_m=lo, z_max_m=hi, surface_id=surface_id, **kw)  # type: ignore[arg-type]
    # measure on the real tapering body
    pos = st[["x_m", "y_m", "z_m"]].to_numpy()
    dirs = st[["dir_x", "dir_y", "dir_z"]].to_numpy()
    t_env = C.ray_distance(cone, pos, dirs, envelope=True)
    t_lsq = C.ray_distance(cone, pos, dirs, envelope=False)
    k = camera.pixel_pitch_m / camera.focal_m
    out = st.copy()
    tgt = pos + t_env[:, None] * dirs
    out["target_x_m"], out["target_y_m"], out["target_z_m"] = tgt[:, 0], tgt[:, 1], tgt[:, 2]
    out["distance_m"] = t_env
    out["gsd_m"] = t_env * k
    out["distance_lsq_m"] = t_lsq
    out["gsd_lsq_m"] = t_lsq * k
    out["surface_kind"] = "cone"
    return out


def taper_comparison(
    cone: Cone,
    camera: Camera,
    **params: object,
) -> pd.DataFrame:
    """GSD spread, per ring, of the single-radius plan and of the taper-following plan of
    the same tapering body, both measured on the body's envelope.

    Parameters
    ----------
    cone
        The tapering body.
    camera
        The camera.
    **params
        Keyword parameters of :func:`plan_cylinder` (``distance_m`` or ``gsd_m``,
        ``baseline_m``, ``side_overlap`` or ``line_spacing_m``, ...), used for both plans.

    Returns
    -------
    DataFrame
        :func:`~heritage_survey.plan.gsd_spread`'s columns with ``plan`` first
        (``single_radius`` or ``follow_taper``), sorted by plan then line.

    Examples
    --------
    >>> from heritage_survey.camera import CAMERAS
    >>> body = Cone([0, 0, 0], [0, 0, 1], 15.0, 50.0, top_m=20.0)
    >>> t = taper_comparison(body, CAMERAS["p4rtk"], distance_m=8.0, baseline_m=3.0,
    ...                      side_overlap=0.6, convergent=False)
    >>> g = t.groupby("plan").gsd_mean_m.agg(lambda s: s.max() / s.min())
    >>> round(float(g["follow_taper"]), 6), bool(g["single_radius"] > 1.4)
    (1.0, True)
    """
    if "follow_taper" in params:
        raise ParameterError("follow_taper", params["follow_taper"], "not given: both plans are made")
    single = plan_cylinder(cone, camera, follow_taper=False, **params)  # type: ignore[arg-type]
    taper = plan_cylinder(cone, camera, follow_taper=True, **params)  # type: ignore[arg-type]
    parts = []
    for name, st in (("follow_taper", taper), ("single_radius", single)):
        s = C.gsd_spread(st, cone, camera=camera)
        s.insert(0, "plan", name)
        parts.append(s)
    return pd.concat(parts, ignore_index=True).sort_values(["plan", "surface_id", "line"], ignore_index=True)
