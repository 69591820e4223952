"""Structural surfaces (plane, cylinder, cone) as frozen dataclasses, and their fitting.

All in local coordinates (metres). Each surface may carry ``envelope_m``: the outward
offset, along the surface normal, that clears 99 % of the part's points (eave tips,
not the mean wall). Planning keeps its standoff from the envelope.

Every surface has the same three geometry helpers, vectorised over (N, 3) points:

- ``distance(xyz)``: signed orthogonal distance, positive outside (on the normal side);
- ``project(xyz)``: the nearest point on the (unbounded) surface;
- ``normal_at(xyz)``: the outward unit normal at that nearest point.

Fitting results (:class:`SurfaceFit`) and the choice rule between kinds (:class:`Parsimony`)
are defined here; the fitting itself (:func:`~heritage_survey.surfaces.fit.fit_surface`)
lives beside it in :mod:`heritage_survey.surfaces.fit`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Union

import numpy as np
import pandas as pd

from .._checks import as_points, non_negative, positive
from ..errors import GeometryError, ParameterError

__all__ = ["Plane", "Cylinder", "Cone", "KINDS", "MIN_POINTS", "Parsimony", "SurfaceFit"]


def _vec(name: str, v: object, *, unit: bool = False) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (3,) or not np.isfinite(a).all():
        raise ParameterError(name, v, "a finite 3-vector")
    if unit:
        n = float(np.linalg.norm(a))
        if n < 1e-12:
            raise GeometryError(f"{name} must not be the zero vector")
        a = a / n
    a.flags.writeable = False
    return a


def _radial(w: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split vectors ``w`` (N, 3) into axial coordinate s (N,), radial distance rho (N,)
    and outward radial unit vectors e_r (N, 3). On the axis, e_r is a fixed perpendicular."""
    s = w @ axis
    radial = w - s[:, None] * axis
    rho = np.sqrt(np.einsum("ij,ij->i", radial, radial))
    on_axis = rho < 1e-12
    if on_axis.any():
        radial[on_axis] = _perpendicular(axis)
        rho_safe = np.where(on_axis, 1.0, rho)
    else:
        rho_safe = rho
    return s, rho, radial / rho_safe[:, None]


def _perpendicular(axis: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to ``axis``, chosen deterministically."""
    e = np.zeros(3)
    e[int(np.argmin(np.abs(axis)))] = 1.0
    p = np.cross(axis, e)
    return p / np.linalg.norm(p)


@dataclass(frozen=True, eq=False)
class Plane:
    """A planar rectangle: ``origin`` its lower-left corner, ``u_axis`` along its width,
    ``normal`` outward (toward the camera side); height runs along ``normal x u_axis``."""

    origin: np.ndarray
    normal: np.ndarray
    u_axis: np.ndarray
    width_m: float
    height_m: float
    envelope_m: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "origin", _vec("origin", self.origin))
        n = _vec("normal", self.normal, unit=True)
        u = _vec("u_axis", self.u_axis, unit=True)
        # make u exactly orthogonal to n
        u = u - n * float(u @ n)
        if np.linalg.norm(u) < 1e-9:
            raise GeometryError("u_axis must not be parallel to the normal")
        u = u / np.linalg.norm(u)
        u.flags.writeable = False
        object.__setattr__(self, "normal", n)
        object.__setattr__(self, "u_axis", u)
        object.__setattr__(self, "width_m", positive("width_m", self.width_m))
        object.__setattr__(self, "height_m", positive("height_m", self.height_m))
        object.__setattr__(self, "envelope_m", non_negative("envelope_m", self.envelope_m))

    @property
    def kind(self) -> str:
        return "plane"

    @property
    def v_axis(self) -> np.ndarray:
        """Unit vector along the plane's height: normal x u_axis."""
        return np.cross(self.normal, self.u_axis)

    @property
    def center(self) -> np.ndarray:
        """Centre of the rectangle."""
        return self.origin + 0.5 * self.width_m * self.u_axis + 0.5 * self.height_m * self.v_axis

    def distance(self, xyz: object) -> np.ndarray:
        """Signed distance of each point from the (unbounded) plane, positive on the normal side.

        Examples
        --------
        >>> p = Plane((0, 0, 0), (0, -1, 0), (1, 0, 0), 10.0, 5.0)
        >>> p.distance([[2.0, -3.0, 1.0], [0.0, 0.5, 0.0]]).tolist()
        [3.0, -0.5]
        """
        return (as_points(xyz) - self.origin) @ self.normal

    def project(self, xyz: object) -> np.ndarray:
        """Foot of the perpendicular from each point onto the plane, (N, 3)."""
        p = as_points(xyz)
        return p - ((p - self.origin) @ self.normal)[:, None] * self.normal

    def normal_at(self, xyz: object) -> np.ndarray:
        """The plane's outward unit normal, once per point, (N, 3)."""
        return np.tile(self.normal, (len(as_points(xyz)), 1))

    def plane_coords(self, xyz: object) -> np.ndarray:
        """In-plane coordinates (u along ``u_axis``, v along ``v_axis``) from ``origin``, (N, 2)."""
        w = as_points(xyz) - self.origin
        return np.column_stack([w @ self.u_axis, w @ self.v_axis])


@dataclass(frozen=True, eq=False)
class Cylinder:
    """A right circular cylinder: ``center`` is the centre of its bottom disc, ``axis``
    points up the cylinder, ``height_m`` is its length along the axis."""

    center: np.ndarray
    axis: np.ndarray
    radius_m: float
    height_m: float
    envelope_m: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec("center", self.center))
        object.__setattr__(self, "axis", _vec("axis", self.axis, unit=True))
        object.__setattr__(self, "radius_m", positive("radius_m", self.radius_m))
        object.__setattr__(self, "height_m", positive("height_m", self.height_m))
        object.__setattr__(self, "envelope_m", non_negative("envelope_m", self.envelope_m))

    @property
    def kind(self) -> str:
        return "cylinder"

    @property
    def envelope_radius_m(self) -> float:
        """Radius, from the axis, that clears 99 % of the part's points."""
        return self.radius_m + self.envelope_m

    def axial_m(self, xyz: object) -> np.ndarray:
        """Height of each point along the axis above the bottom disc, (N,)."""
        return (as_points(xyz) - self.center) @ self.axis

    def distance(self, xyz: object) -> np.ndarray:
        """Signed distance from the (infinite) cylinder: radial distance from the axis minus r.

        Examples
        --------
        >>> c = Cylinder((0, 0, 0), (0, 0, 1), 5.0, 10.0)
        >>> c.distance([[7.0, 0.0, 3.0], [0.0, 4.0, -2.0]]).tolist()
        [2.0, -1.0]
        """
        _, rho, _ = _radial(as_points(xyz) - self.center, self.axis)
        return rho - self.radius_m

    def project(self, xyz: object) -> np.ndarray:
        """Nearest point on the (infinite) cylinder, (N, 3); points on the axis go to a fixed side."""
        s, _, e_r = _radial(as_points(xyz) - self.center, self.axis)
        return self.center + s[:, None] * self.axis + self.radius_m * e_r

    def normal_at(self, xyz: object) -> np.ndarray:
        """Outward unit normal (radial, perpendicular to the axis) at the nearest surface point."""
        return _radial(as_points(xyz) - self.center, self.axis)[2]


@dataclass(frozen=True, eq=False)
class Cone:
    """A right circular cone (or frustum): ``base_center`` on the cutting plane,
    ``axis`` from the base toward the apex, ``height_m`` the apex's height above the base.

    ``top_m`` (optional) is where the part ends along the axis, for a frustum such as a
    tapering body; None means the part runs up to the apex.
    """

    base_center: np.ndarray
    axis: np.ndarray
    base_radius_m: float
    height_m: float
    envelope_m: float = 0.0
    top_m: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "base_center", _vec("base_center", self.base_center))
        object.__setattr__(self, "axis", _vec("axis", self.axis, unit=True))
        object.__setattr__(self, "base_radius_m", positive("base_radius_m", self.base_radius_m))
        object.__setattr__(self, "height_m", positive("height_m", self.height_m))
        object.__setattr__(self, "envelope_m", non_negative("envelope_m", self.envelope_m))
        if self.top_m is not None:
            t = positive("top_m", self.top_m)
            if t > self.height_m + 1e-9:
                raise ParameterError("top_m", t, f"a height in (0, height_m={self.height_m}]")
            object.__setattr__(self, "top_m", t)

    @property
    def kind(self) -> str:
        return "cone"

    @property
    def slope_deg(self) -> float:
        """Slope of the generatrix above the base plane, beta = atan(hc / rb)."""
        return float(np.degrees(np.arctan2(self.height_m, self.base_radius_m)))

    @property
    def half_angle_deg(self) -> float:
        """Half-angle at the apex, 90 deg - beta."""
        return 90.0 - self.slope_deg

    @property
    def envelope_base_radius_m(self) -> float:
        """Base radius of the envelope cone (the surface moved out by ``envelope_m`` along its normal),
        measured in the base plane."""
        return self.base_radius_m + self.envelope_m / np.cos(np.radians(self.half_angle_deg))

    def radius_at(self, h_m: float | np.ndarray) -> float | np.ndarray:
        """Radius of the (least-squares) cone at height ``h_m`` above the base."""
        return self.base_radius_m * (1.0 - np.asarray(h_m) / self.height_m)

    @property
    def apex(self) -> np.ndarray:
        """The apex: ``base_center + height_m * axis``."""
        return self.base_center + self.height_m * self.axis

    def axial_m(self, xyz: object) -> np.ndarray:
        """Height of each point along the axis above the base plane, (N,)."""
        return (as_points(xyz) - self.base_center) @ self.axis

    def _half_plane(self, xyz: object) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        w = as_points(xyz) - self.apex
        s, rho, e_r = _radial(w, self.axis)
        length = float(np.hypot(self.height_m, self.base_radius_m))
        return -s, rho, e_r, w, length  # -s: depth below the apex, toward the base

    def distance(self, xyz: object) -> np.ndarray:
        """Exact signed orthogonal distance from the infinite cone (the nappe below the apex,
        through the base circle), positive outside.

        In the half-plane (depth below the apex, radial distance) through the point and the
        axis, the surface is the generatrix ray from the apex through the base rim; the
        distance is to that ray: the perpendicular distance to its line where the foot falls
        on the ray, else the distance to the apex (always outside).

        Examples
        --------
        >>> c = Cone((0, 0, 0), (0, 0, 1), 4.0, 3.0)   # apex at z = 3
        >>> c.distance([[4.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 5.0]]).round(6).tolist()
        [0.0, -2.4, 2.0]
        """
        depth, rho, _, w, length = self._half_plane(xyz)
        line = (self.height_m * rho - self.base_radius_m * depth) / length
        along = (self.height_m * depth + self.base_radius_m * rho) / length
        return np.where(along >= 0.0, line, np.sqrt(np.einsum("ij,ij->i", w, w)))

    def _outward(self, e_r: np.ndarray, length: float) -> np.ndarray:
        return (self.base_radius_m * self.axis + self.height_m * e_r) / length

    def project(self, xyz: object) -> np.ndarray:
        """Nearest point on the infinite cone (the apex for points beyond it), (N, 3)."""
        p = as_points(xyz)
        depth, rho, e_r, _, length = self._half_plane(p)
        line = (self.height_m * rho - self.base_radius_m * depth) / length
        along = (self.height_m * depth + self.base_radius_m * rho) / length
        foot = p - line[:, None] * self._outward(e_r, length)
        return np.where((along >= 0.0)[:, None], foot, self.apex)

    def normal_at(self, xyz: object) -> np.ndarray:
        """Outward unit normal of the cone at the nearest surface point (the axis at the apex)."""
        depth, rho, e_r, _, length = self._half_plane(xyz)
        along = (self.height_m * depth + self.base_radius_m * rho) / length
        return np.where((along >= 0.0)[:, None], self._outward(e_r, length), self.axis)


#: Any of the three surface types.
Surface = Union[Plane, Cylinder, Cone]

#: The kinds :func:`fit_surface` knows, simplest first (the order of nesting).
KINDS = ("plane", "cylinder", "cone")
#: Fewest points each kind needs.
MIN_POINTS = {"plane": 3, "cylinder": 5, "cone": 6}
#: Free parameters of each kind.
N_PARAMS = {"plane": 3, "cylinder": 5, "cone": 6}


@dataclass(frozen=True)
class Parsimony:
    """The rule that keeps a simpler kind unless a more complex one is really better.

    Kinds nest: plane (3 parameters) < cylinder (5, a plane is a cylinder of infinite
    radius) < cone (6, a cylinder is a cone of half-angle 0; a plane one of 90 deg).
    Starting from the simplest kind fitted, each more complex kind replaces the current
    choice only if its robust rms is below ``(1 - margin)`` times the current one's, and,
    for a cone, its half-angle is at least ``min_half_angle_deg`` (against a cylinder) or
    at most ``90 - min_half_angle_deg`` (against a plane).

    Parameters
    ----------
    margin
        Relative rms improvement a more complex kind needs, in [0, 1).
    min_half_angle_deg
        Smallest taper for a cone to count as a cone rather than a cylinder, in [0, 45).

    Examples
    --------
    >>> Parsimony(margin=0.2).min_half_angle_deg
    1.0
    """

    margin: float = 0.10
    min_half_angle_deg: float = 1.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.margin) and 0.0 <= self.margin < 1.0):
            raise ParameterError("margin", self.margin, "a number in [0, 1)", where="Parsimony")
        if not (np.isfinite(self.min_half_angle_deg) and 0.0 <= self.min_half_angle_deg < 45.0):
            raise ParameterError("min_half_angle_deg", self.min_half_angle_deg, "degrees in [0, 45)",
                                 where="Parsimony")


@dataclass(frozen=True, eq=False)
class SurfaceFit:
    """What :func:`fit_surface` found.

    Attributes
    ----------
    best
        The chosen surface, with ``envelope_m`` set.
    candidates
        One row per kind tried, in the order plane, cylinder, cone: ``kind``, ``chosen``,
        ``reason`` (why chosen, not chosen, or not fitted), ``rms_m`` (rms of the residuals
        within 3 ``mad_m``, on all points), ``mad_m`` (1.4826 x median absolute residual),
        ``rms_ratio`` (rms over the chosen kind's), ``n_points``, ``n_fit`` (points in the
        fit), ``inlier_fraction``, ``n_params``, ``bic``, ``radius_m`` (cylinder),
        ``base_radius_m``, ``top_radius_m``, ``top_m``, ``half_angle_deg`` (cone),
        ``height_m`` (cylinder and plane: extent; cone: apex above the base), ``width_m``
        (plane), ``axis_x/y/z`` (cylinder axis, cone axis base to apex, plane normal),
        ``axis_tilt_deg`` (angle from ``axis_hint``), ``center_x/y/z`` (cylinder bottom
        centre, cone base centre, plane rectangle centre), ``envelope_m``,
        ``envelope_radius_m`` (cylinder: r + envelope; cone: the envelope's base radius) and
        ``envelope_base_radius_m`` (cone), ``envelope_axis_radius_m`` (cylinder and cone: the
        radius from the fitted axis that clears ``envelope_quantile`` of the points, on the
        fit's subsample). Kinds not fitted have NaN values.
    surfaces
        Every surface fitted, by kind (read-only mapping).
    rms_ratio
        The smallest rms of the other fitted kinds divided by the chosen one's: above 1 the
        winner also has the smallest error, by that factor; below 1 a more complex kind fitted
        slightly better but not by the parsimony margin. NaN when only one kind was fitted.
    """

    best: Surface
    candidates: pd.DataFrame
    surfaces: Mapping[str, Surface]
    rms_ratio: float

    @property
    def kind(self) -> str:
        """Kind of the chosen surface."""
        return self.best.kind

    @property
    def envelope_m(self) -> float:
        """Envelope offset of the chosen surface (clears ``envelope_quantile`` of the points)."""
        return self.best.envelope_m

    def _row(self) -> pd.Series:
        return self.candidates.loc[self.candidates["kind"] == self.kind].iloc[0]

    @property
    def rms_m(self) -> float:
        """Robust rms of the chosen surface's orthogonal residuals, on all points."""
        return float(self._row()["rms_m"])

    @property
    def n_points(self) -> int:
        """Number of points the statistics were computed on (all points given)."""
        return int(self._row()["n_points"])


@dataclass(frozen=True)
class FitStats:
    """Residual statistics of one fitted kind on all points (see :func:`fit_surface`)."""

    rms_m: float
    mad_m: float
    inlier_fraction: float
    envelope_m: float


# ---------------------------------------------------------------------- choice


def _choose(fitted: dict[str, tuple[Surface, FitStats]], pars: Parsimony) -> tuple[str, dict[str, str]]:
    """Apply the parsimony rule; return the chosen kind and a reason per fitted kind."""
    order = [k for k in KINDS if k in fitted]
    rms = {k: fitted[k][1].rms_m for k in order}
    need = 1.0 - pars.margin
    current, how = order[0], "the simplest kind fitted"
    notes: dict[str, str] = {}
    for k in order[1:]:
        ratio = rms[k] / rms[current] if rms[current] > 0 else (1.0 if rms[k] == 0 else np.inf)
        cmp = f"rms {rms[k]:.4g} m is {ratio:.3f}x the {current}'s {rms[current]:.4g} m"
        if not ratio < need:
            notes[k] = f"not chosen: {cmp}; a {k} needs < {need:.2f}x (parsimony margin {pars.margin:g})"
            continue
        if k == "cone":
            ha = fitted[k][0].half_angle_deg  # type: ignore[union-attr]
            lim = pars.min_half_angle_deg
            if current == "cylinder" and ha < lim:
                notes[k] = f"not chosen: {cmp}, but its half-angle {ha:.3f} deg < {lim:g} deg: a cylinder"
                continue
            if current == "plane" and ha > 90.0 - lim:
                notes[k] = f"not chosen: {cmp}, but its half-angle {ha:.3f} deg > {90 - lim:g} deg: a plane"
                continue
            cmp += f" (< {need:.2f}x) and its half-angle {ha:.3f} deg is within [{lim:g}, {90 - lim:g}] deg"
        else:
            cmp += f" (< {need:.2f}x)"
        notes[current] = f"not chosen: the {k}'s {cmp}"
        current, how = k, cmp
    others = [(rms[k] / rms[current] if rms[current] > 0 else np.inf, k) for k in order if k != current]
    tail = "; runner-up the {1} at {0:.3f}x its rms".format(*min(others)) if others else ""
    notes[current] = f"chosen: {how}{tail}"
    return current, notes


CANDIDATE_COLUMNS = ("kind", "chosen", "reason", "rms_m", "mad_m", "rms_ratio", "n_points", "n_fit", "inlier_fraction",
            "n_params", "bic", "radius_m", "base_radius_m", "top_radius_m", "height_m", "top_m", "width_m",
            "half_angle_deg", "axis_x", "axis_y", "axis_z", "axis_tilt_deg", "center_x", "center_y", "center_z",
            "envelope_m", "envelope_radius_m", "envelope_base_radius_m", "envelope_axis_radius_m")


def axis_radius_quantile(surf: Cylinder | Cone, xyz: np.ndarray, quantile: float) -> float:
    """The radius, measured from the surface's axis, that clears ``quantile`` of the points:
    the study's envelope (its 16 m for the tower is the half maximum width)."""
    a = surf.axis
    c = surf.center if isinstance(surf, Cylinder) else surf.base_center
    d = np.asarray(xyz, dtype=np.float64) - c
    radial = np.sqrt(np.maximum(np.einsum("ij,ij->i", d, d) - (d @ a) ** 2, 0.0))
    return float(np.quantile(radial, quantile))


def candidate_row(kind: str, surf: Surface, st: FitStats, n: int, n_fit: int, ref: np.ndarray,
                  sample: np.ndarray | None = None, quantile: float = 0.99) -> dict[str, object]:
    """One row of :attr:`SurfaceFit.candidates`. ``envelope_axis_radius_m`` (axial kinds) is
    computed on ``sample``, the fit's subsample of the points."""
    nan = float("nan")
    row: dict[str, object] = dict.fromkeys(CANDIDATE_COLUMNS, nan)
    p = N_PARAMS[kind]
    row.update(kind=kind, rms_m=st.rms_m, mad_m=st.mad_m, n_points=n, n_fit=n_fit, n_params=p,
               inlier_fraction=st.inlier_fraction, envelope_m=surf.envelope_m,
               bic=n * np.log(max(st.rms_m, 1e-12) ** 2) + p * np.log(n))
    if isinstance(surf, Plane):
        axis, center = surf.normal, surf.center
        row.update(width_m=surf.width_m, height_m=surf.height_m)
    elif isinstance(surf, Cylinder):
        axis, center = surf.axis, surf.center
        row.update(radius_m=surf.radius_m, height_m=surf.height_m, envelope_radius_m=surf.envelope_radius_m)
    else:
        axis, center = surf.axis, surf.base_center
        top = surf.top_m if surf.top_m is not None else surf.height_m
        row.update(base_radius_m=surf.base_radius_m, top_radius_m=float(surf.radius_at(top)),
                   height_m=surf.height_m, top_m=top, half_angle_deg=surf.half_angle_deg,
                   envelope_radius_m=surf.envelope_base_radius_m, envelope_base_radius_m=surf.envelope_base_radius_m)
    if sample is not None and not isinstance(surf, Plane):
        row["envelope_axis_radius_m"] = axis_radius_quantile(surf, sample, quantile)
    row.update(axis_x=axis[0], axis_y=axis[1], axis_z=axis[2], center_x=center[0], center_y=center[1],
               center_z=center[2], axis_tilt_deg=float(np.degrees(np.arccos(np.clip(axis @ ref, -1.0, 1.0)))))
    return row
