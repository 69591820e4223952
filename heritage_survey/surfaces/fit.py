"""Robust fitting of a plane, a cylinder and a cone to the points of a structural part,
and the exhaustive choice between them (:func:`fit_surface`).

Each kind is fitted by robust least squares on orthogonal residuals, with the axis free:
iteratively reweighted Levenberg-Marquardt on the ``soft_l1`` loss (as
:func:`scipy.optimize.least_squares` defines it), with ``f_scale`` set from a robust noise
estimate (1.4826 x median absolute residual) and re-estimated until it settles, then a last
round on the points within 3 sigma. Axes are parametrised by two tilts about the current axis
(re-based every round), and the axis point lies in the plane through the centroid
perpendicular to the axis, so the problem stays well conditioned. The result types and the
choice rule are in :mod:`heritage_survey.surfaces.shapes`.

Large parts are fitted on a seeded random subsample (``max_points``); residual statistics
and the envelope are then computed on all points, in chunks, so memory stays O(N) float64
for one array.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from types import MappingProxyType
from typing import Callable, Iterable, Iterator

import numpy as np
import pandas as pd
from scipy.spatial import ConvexHull, QhullError

from .._checks import as_points, integer, number
from ..errors import FitError, GeometryError, ParameterError
from .shapes import (CANDIDATE_COLUMNS, KINDS, MIN_POINTS, N_PARAMS, Cone, Cylinder, FitStats, Parsimony, Plane,
                       Surface, SurfaceFit, _choose, _perpendicular, candidate_row)

__all__ = ["fit_surface"]

logger = logging.getLogger(__name__)

_CHUNK = 1 << 18  # rows per chunk in passes over all points
_N_START = 4000  # points on which the starting guesses are compared
_DEGENERATE_REL = 1e-6  # singular value ratio below which points are collinear / coplanar
_HORIZONTAL_DEG = 5.0  # a plane within this of horizontal gets u_axis from its points
_MAD = 1.4826  # scales a median absolute deviation to a Gaussian sigma
_INLIER_SIGMAS = 3.0
# --------------------------------------------------------------------------- helpers


def _mad_sigma(r: np.ndarray) -> float:
    return _MAD * float(np.median(np.abs(r)))


def _basis(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    e1 = _perpendicular(a)
    return e1, np.cross(a, e1)


def _tilted(a0: np.ndarray, e1: np.ndarray, e2: np.ndarray, t1: float, t2: float) -> np.ndarray:
    a = a0 + t1 * e1 + t2 * e2
    return a / np.linalg.norm(a)


def _chunks(xyz: np.ndarray) -> Iterator[tuple[int, np.ndarray]]:
    for i in range(0, len(xyz), _CHUNK):
        yield i, xyz[i:i + _CHUNK]


def _circle_2d(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float] | None:
    """Algebraic (Kasa) circle fit: centre and radius, or None where degenerate."""
    a = np.column_stack([x, y, np.ones_like(x)])
    sol, *_ = np.linalg.lstsq(a, x * x + y * y, rcond=None)
    xc, yc = 0.5 * sol[0], 0.5 * sol[1]
    r2 = sol[2] + xc * xc + yc * yc
    if not (np.isfinite(r2) and r2 > 0):
        return None
    return float(xc), float(yc), float(np.sqrt(r2))


def _line_fit(s: np.ndarray, rho: np.ndarray) -> tuple[float, float]:
    """rho = r0 + k s by least squares, refitted once without the worst residuals."""
    a = np.column_stack([np.ones_like(s), s])
    (r0, k), *_ = np.linalg.lstsq(a, rho, rcond=None)
    res = rho - r0 - k * s
    keep = np.abs(res) <= 2.5 * max(_mad_sigma(res), 1e-12)
    if keep.sum() >= 3:
        (r0, k), *_ = np.linalg.lstsq(a[keep], rho[keep], rcond=None)
    return float(r0), float(k)


def _robust_lm(fun: Callable[..., np.ndarray], x0: np.ndarray, args: tuple, f_scale: float,
               max_iter: int, jac: Callable[..., np.ndarray] | None = None) -> np.ndarray:
    """Minimise sum f^2 * soft_l1((r / f)^2) over x by iteratively reweighted, damped
    Gauss-Newton (Levenberg-Marquardt); Jacobian from ``jac`` or by forward differences."""
    x = np.array(x0, dtype=np.float64)
    r = fun(x, *args)

    def cost(res: np.ndarray) -> float:
        return float(np.sum(np.sqrt(1.0 + (res / f_scale) ** 2) - 1.0))

    c, lam = cost(r), 1e-3
    jm = np.empty((len(r), len(x)))
    for _ in range(max_iter):
        if jac is not None:
            jm = jac(x, *args)
        else:
            for j in range(len(x)):
                h = 1e-7 * max(1.0, abs(x[j]))
                xh = x.copy()
                xh[j] += h
                jm[:, j] = (fun(xh, *args) - r) / h
        w = 1.0 / np.sqrt(1.0 + (r / f_scale) ** 2)  # soft_l1 weights
        jw = jm * w[:, None]
        a, g = jw.T @ jm, jw.T @ r
        diag = np.maximum(np.diag(a), 1e-30)
        for _ in range(30):
            try:
                step = np.linalg.solve(a + lam * np.diag(diag), -g)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            xn = x + step
            rn = fun(xn, *args)
            cn = cost(rn) if np.isfinite(rn).all() else np.inf
            if cn <= c:
                break
            lam *= 10.0
        else:
            return x
        small = np.abs(step).max() <= 1e-10 * max(1.0, np.abs(x).max()) or c - cn <= 1e-10 * c
        x, r, c, lam = xn, rn, cn, max(lam / 10.0, 1e-12)
        if small:
            break
    return x


# ---------------------------------------------------------------- per-kind models
# States are in coordinates centred on the subsample's centroid c0.


@dataclass(frozen=True)
class _AxialState:
    axis: np.ndarray  # unit
    point: np.ndarray  # on the axis, perpendicular to it from the centroid
    r0: float  # radius at `point`
    k: float = 0.0  # d(radius)/d(axial) (cone); 0 for a cylinder


def _axial_residual(x: np.ndarray, p: np.ndarray, a0: np.ndarray, e1: np.ndarray, e2: np.ndarray,
                    cone: bool) -> np.ndarray:
    a = _tilted(a0, e1, e2, x[0], x[1])
    w = p - (x[2] * e1 + x[3] * e2)
    s = w @ a
    rho = np.sqrt(np.maximum(np.einsum("ij,ij->i", w, w) - s * s, 0.0))
    if cone:
        return (rho - x[4] - x[5] * s) / np.sqrt(1.0 + x[5] * x[5])
    return rho - x[4]


def _axial_jacobian(x: np.ndarray, p: np.ndarray, a0: np.ndarray, e1: np.ndarray, e2: np.ndarray,
                    cone: bool) -> np.ndarray:
    """Analytic Jacobian of :func:`_axial_residual`, (N, 5) or (N, 6) (matrix-vector products
    only: small matrix-matrix products are slow in threaded BLAS)."""
    raw = a0 + x[0] * e1 + x[1] * e2
    nrm = float(np.linalg.norm(raw))
    a = raw / nrm
    w = p - (x[2] * e1 + x[3] * e2)
    s = w @ a
    rho = np.sqrt(np.maximum(np.einsum("ij,ij->i", w, w) - s * s, 0.0))
    s_rho = s / np.maximum(rho, 1e-12)
    jm = np.empty((len(p), 6 if cone else 5))
    k = float(x[5]) if cone else 0.0
    for j, e in enumerate((e1, e2)):
        ds_t = w @ ((e - a * (a @ e)) / nrm)  # d(axial)/d(tilt)
        ds_c = -float(a @ e)  # d(axial)/d(centre offset)
        jm[:, j] = -s_rho * ds_t - k * ds_t
        jm[:, 2 + j] = -(w @ e) / np.maximum(rho, 1e-12) - s_rho * ds_c - k * ds_c
    jm[:, 4] = -1.0
    if cone:
        q = np.sqrt(1.0 + k * k)
        jm[:, :5] /= q
        jm[:, 5] = -s / q - (rho - x[4] - k * s) * k / q**3
    return jm


def _refine(fun: Callable[..., np.ndarray], encode: Callable, decode: Callable, state: object, p: np.ndarray,
            floor: float, rounds: int, max_iter: int, trim: bool,
            jac: Callable[..., np.ndarray] | None = None) -> tuple[object, float]:
    """Robust fit in rounds: each round re-bases the parameters on the current state
    (``encode`` -> x0 and the frame arguments of ``fun``; ``decode`` back) and re-estimates
    ``f_scale`` from the residuals, until it settles; then, with ``trim``, one last round on
    the points within 3 sigma only (soft_l1 does not redescend: far outliers would still pull)."""
    sigma, pts, trimmed = np.inf, p, False
    for i in range(rounds + 1):
        x0, frame = encode(state)
        if not np.isfinite(sigma):
            sigma = _mad_sigma(fun(x0, p, *frame))
        x = _robust_lm(fun, x0, (pts,) + frame, max(sigma, floor), max_iter, jac)
        state = decode(x, frame)
        res = fun(x, p, *frame)
        new = _mad_sigma(res)
        settled = abs(new - sigma) <= 0.1 * max(sigma, floor)
        sigma = new
        if trimmed or not trim and (settled or i >= rounds - 1):
            break
        if settled or i >= rounds - 1:
            keep = np.abs(res) <= _INLIER_SIGMAS * max(sigma, floor)
            if keep.sum() < 2 * len(x0):
                break
            pts, trimmed = p[keep], True
    return state, sigma


def _axial_refine(st: _AxialState, p: np.ndarray, cone: bool, floor: float, rounds: int,
                  max_iter: int, trim: bool = False) -> tuple[_AxialState, float]:
    def encode(st: _AxialState) -> tuple[np.ndarray, tuple]:
        e1, e2 = _basis(st.axis)
        x0 = np.array([0.0, 0.0, st.point @ e1, st.point @ e2, st.r0] + ([st.k] if cone else []))
        return x0, (st.axis, e1, e2, cone)

    def decode(x: np.ndarray, frame: tuple) -> _AxialState:
        a0, e1, e2, _ = frame
        a = _tilted(a0, e1, e2, x[0], x[1])
        c = x[2] * e1 + x[3] * e2
        along = float(c @ a)
        k = float(x[5]) if cone else 0.0
        return _AxialState(a, c - along * a, float(x[4]) - k * along, k)

    return _refine(_axial_residual, encode, decode, st, p, floor, rounds, max_iter, trim,  # type: ignore[return-value]
                   _axial_jacobian)


def _axial_starts(p: np.ndarray, axes: Iterable[np.ndarray], cone: bool) -> list[_AxialState]:
    starts = []
    for a in axes:
        e1, e2 = _basis(a)
        circ = _circle_2d(p @ e1, p @ e2)
        if circ is None:
            continue
        xc, yc, r = circ
        c = xc * e1 + yc * e2
        if cone:
            w = p - c
            s = w @ a
            rho = np.sqrt(np.maximum(np.einsum("ij,ij->i", w, w) - s * s, 0.0))
            r0, k = _line_fit(s, rho)
            starts.append(_AxialState(a, c, r0, k))
        else:
            starts.append(_AxialState(a, c, r))
    return starts


def _fit_axial(p: np.ndarray, small: np.ndarray, axes: list[np.ndarray], cone: bool, floor: float,
               extra: list[_AxialState]) -> tuple[_AxialState, float]:
    """Multi-start robust fit: starts compared on ``small``, the best refined on ``p``."""
    kind = "cone" if cone else "cylinder"
    best: tuple[float, _AxialState] | None = None
    for st in _axial_starts(small, axes, cone) + extra:
        try:
            st, sig = _axial_refine(st, small, cone, floor, rounds=3, max_iter=30)
        except (ValueError, np.linalg.LinAlgError):
            continue
        if np.isfinite(sig) and (best is None or sig < best[0]):
            best = (sig, st)
    if best is None:
        raise FitError(f"{kind}: no starting guess converged (circle fits of the projected points failed)")
    st, sig = _axial_refine(best[1], p, cone, floor, rounds=4, max_iter=50, trim=True)
    return st, sig


def _plane_residual(x: np.ndarray, p: np.ndarray, n0: np.ndarray, e1: np.ndarray, e2: np.ndarray) -> np.ndarray:
    return p @ _tilted(n0, e1, e2, x[0], x[1]) - x[2]


def _fit_plane(p: np.ndarray, n0: np.ndarray, floor: float) -> tuple[np.ndarray, float, float]:
    def encode(st: tuple[np.ndarray, float]) -> tuple[np.ndarray, tuple]:
        e1, e2 = _basis(st[0])
        return np.array([0.0, 0.0, st[1]]), (st[0], e1, e2)

    def decode(x: np.ndarray, frame: tuple) -> tuple[np.ndarray, float]:
        return _tilted(*frame, x[0], x[1]), float(x[2])

    (n, d), sigma = _refine(_plane_residual, encode, decode, (n0, 0.0), p, floor, 4, 50, True)  # type: ignore[misc]
    return n, d, sigma


# ------------------------------------------------------- passes over all points


def _distances(xyz: np.ndarray, surface: Surface, out: np.ndarray) -> np.ndarray:
    """Signed distances of all points from ``surface``, in chunks, into ``out``."""
    for i, chunk in _chunks(xyz):
        out[i:i + len(chunk)] = surface.distance(chunk)
    return out


def _stray_end(v: np.ndarray, min_gap: float) -> int:
    """Number of stray values at the low end of sorted ``v``: those below the last gap, among
    the lowest 1 %, that is wider than ``min_gap`` and 20 times the mean of the next gaps
    (for evenly spread values such a gap has odds of e^-20)."""
    m = len(v)
    k, limit = max(50, m // 100), max(1, m // 100)
    gaps = np.diff(v[:limit + k + 1])
    if len(gaps) < k + 1:
        return 0
    nxt = np.lib.stride_tricks.sliding_window_view(gaps[1:], k)[:limit]
    brk = np.flatnonzero(gaps[:len(nxt)] > np.maximum(20.0 * nxt.mean(axis=1), min_gap))
    return int(brk[-1]) + 1 if len(brk) else 0


def _extent(v: np.ndarray, min_gap: float) -> tuple[float, float]:
    """Extent of the bulk of values ``v``: min and max once stray values at either end (see
    :func:`_stray_end`) are dropped."""
    v = np.sort(v)
    if len(v) < 100:
        return float(v[0]), float(v[-1])
    lo, hi = _stray_end(v, min_gap), _stray_end(-v[::-1], min_gap)
    return float(v[lo]), float(v[len(v) - 1 - hi])


def _inlier_extents(surface: Surface, q: np.ndarray, coords: Callable[[np.ndarray], np.ndarray],
                    thr: float) -> list[tuple[float, float]]:
    """Extents of ``coords`` of the inliers (|distance| <= thr) among the fit points ``q``,
    projected onto the surface first (so noise along the normal does not widen them)."""
    inl = np.abs(surface.distance(q)) <= thr
    c = coords(surface.project(q[inl] if inl.sum() >= 3 else q)).reshape(-1, 1 if isinstance(surface, (Cylinder, Cone)) else 2)
    return [_extent(c[:, j], thr) for j in range(c.shape[1])]


def _stats(r: np.ndarray, quantile: float, floor: float) -> FitStats:
    """Statistics of signed distances ``r`` (overwritten: partially sorted, then made absolute)."""
    env = max(float(np.quantile(r, quantile, overwrite_input=True)), 0.0)
    np.abs(r, out=r)
    sigma = _MAD * float(np.median(r, overwrite_input=True))
    thr = _INLIER_SIGMAS * max(sigma, floor)
    ss, cnt = 0.0, 0
    for i in range(0, len(r), _CHUNK):
        c = r[i:i + _CHUNK]
        c = c[c <= thr]
        cnt += len(c)
        ss += float(np.dot(c, c))
    return FitStats(float(np.sqrt(ss / max(cnt, 1))), sigma, cnt / len(r), env)


def _finish_cylinder(st: _AxialState, c0: np.ndarray, up: np.ndarray, q: np.ndarray, xyz: np.ndarray,
                     out: np.ndarray, thr: float, quantile: float, floor: float) -> tuple[Cylinder, FitStats]:
    if not (np.isfinite(st.r0) and st.r0 > 0):
        raise FitError(f"cylinder: the fit gave a non-positive radius ({st.r0:.4g} m)")
    a = st.axis if st.axis @ up >= 0 else -st.axis
    ref = c0 + st.point
    prov = Cylinder(ref, a, st.r0, 1.0)
    ((lo, hi),) = _inlier_extents(prov, q, prov.axial_m, thr)
    stats = _stats(_distances(xyz, prov, out), quantile, floor)
    if not hi - lo > 0:
        raise FitError("cylinder: the points have no extent along the fitted axis")
    return Cylinder(ref + lo * a, a, st.r0, hi - lo, envelope_m=stats.envelope_m), stats


def _finish_cone(st: _AxialState, c0: np.ndarray, q: np.ndarray, xyz: np.ndarray, out: np.ndarray,
                 thr: float, quantile: float, floor: float) -> tuple[Cone, FitStats]:
    a, k = (st.axis, st.k) if st.k <= 0 else (-st.axis, -st.k)  # axis toward the apex
    if k > -1e-9:
        logger.debug("cone: taper %.3g is nil; kept at 1e-9 (apex far away)", k)
        k = -1e-9
    if not (np.isfinite(st.r0) and st.r0 > 0):
        raise FitError(f"cone: the fitted apex lies inside the points (radius {st.r0:.4g} m at their centroid)")
    ref = c0 + st.point
    prov = Cone(ref, a, st.r0, st.r0 / -k)
    ((lo, hi),) = _inlier_extents(prov, q, prov.axial_m, thr)
    stats = _stats(_distances(xyz, prov, out), quantile, floor)
    rb = st.r0 + k * lo
    if not rb > 0:
        raise FitError(f"cone: the base radius at the part's lowest extent is {rb:.4g} m (apex below the points)")
    h = rb / -k
    top = min(hi - lo, h)
    cone = Cone(ref + lo * a, a, rb, h, envelope_m=stats.envelope_m, top_m=top if top > 0 else None)
    return cone, stats


def _long_side(uv: np.ndarray) -> np.ndarray:
    """Direction of the long side of the minimum-area rectangle enclosing 2-D points
    (rotating calipers over the convex hull's edges); PCA where the hull is degenerate."""
    try:
        hull = uv[ConvexHull(uv).vertices]
    except (QhullError, ValueError):
        return np.linalg.eigh(np.cov(uv.T))[1][:, 1]
    edges = np.roll(hull, -1, axis=0) - hull
    dirs = edges / np.maximum(np.linalg.norm(edges, axis=1), 1e-300)[:, None]
    along, across = hull @ dirs.T, hull @ np.column_stack([-dirs[:, 1], dirs[:, 0]]).T
    ext_a, ext_c = np.ptp(along, axis=0), np.ptp(across, axis=0)
    i = int(np.argmin(ext_a * ext_c))
    return dirs[i] if ext_a[i] >= ext_c[i] else np.array([-dirs[i, 1], dirs[i, 0]])


def _orient_normal(n: np.ndarray, c0: np.ndarray, up: np.ndarray, outward_from: np.ndarray | None) -> np.ndarray:
    if outward_from is not None:
        t = float(n @ (c0 - outward_from))
        if abs(t) > 1e-9:
            return n if t > 0 else -n
    if abs(float(n @ up)) >= np.cos(np.radians(45.0)):
        return n if n @ up > 0 else -n
    t = float(n @ (c0 - (c0 @ up) * up))  # away from the vertical through the local origin
    if abs(t) > 1e-9:
        return n if t > 0 else -n
    return n if n @ up >= 0 else -n


def _finish_plane(n: np.ndarray, d: float, p: np.ndarray, c0: np.ndarray, up: np.ndarray,
                  outward_from: np.ndarray | None, xyz: np.ndarray, out: np.ndarray, thr: float,
                  quantile: float, floor: float) -> tuple[Plane, FitStats]:
    n0 = n
    n = _orient_normal(n, c0, up, outward_from)
    q0 = c0 + d * n0
    if abs(float(n @ up)) >= np.cos(np.radians(_HORIZONTAL_DEG)):
        # (near) horizontal: u along the long side of the points' smallest enclosing rectangle
        b1, b2 = _basis(n)
        inl = p[np.abs(p @ n0 - d) <= thr]
        uv = np.column_stack([inl @ b1, inl @ b2]) if len(inl) >= 3 else np.column_stack([p @ b1, p @ b2])
        u2 = _long_side(uv)
        u = u2[0] * b1 + u2[1] * b2
    else:
        u = np.cross(up, n)  # horizontal; then v = n x u points up the plane
    u = u / np.linalg.norm(u)
    if abs(float(n @ up)) >= np.cos(np.radians(_HORIZONTAL_DEG)) and u[int(np.argmax(np.abs(u)))] < 0:
        u = -u
    prov = Plane(q0, n, u, 1.0, 1.0)
    (u0, u1), (v0, v1) = _inlier_extents(prov, p + c0, prov.plane_coords, thr)
    stats = _stats(_distances(xyz, prov, out), quantile, floor)
    if not (u1 - u0 > 0 and v1 - v0 > 0):
        raise FitError("plane: the points have no extent in the fitted plane")
    origin = q0 + u0 * prov.u_axis + v0 * prov.v_axis
    return Plane(origin, n, prov.u_axis, u1 - u0, v1 - v0, envelope_m=stats.envelope_m), stats


# ------------------------------------------------------------------ validation


def _as_kinds(kinds: object) -> tuple[str, ...]:
    valid = "one or more of " + ", ".join(map(repr, KINDS))
    if isinstance(kinds, str):
        kinds = (kinds,)
    try:
        ks = tuple(kinds)  # type: ignore[arg-type]
    except TypeError:
        raise ParameterError("kinds", kinds, valid) from None
    bad = [k for k in ks if k not in KINDS]
    if bad or not ks:
        raise ParameterError("kinds", kinds, valid + (f" (unknown: {', '.join(map(repr, bad))})" if bad else ""))
    return tuple(k for k in KINDS if k in ks)


def _vector_or_none(name: str, v: object, *, nonzero: bool) -> np.ndarray | None:
    if v is None:
        return None
    try:
        a = np.asarray(v, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        a = np.full(1, np.nan)
    if a.shape != (3,) or not np.isfinite(a).all() or (nonzero and np.linalg.norm(a) < 1e-12):
        raise ParameterError(name, v, f"a finite{', non-zero' if nonzero else ''} 3-vector, or None")
    return a


def _check_geometry(kind: str, n: int, sv: np.ndarray) -> None:
    need = MIN_POINTS[kind]
    if n < need:
        raise GeometryError(f"{kind}: at least {need} points are needed, got {n}")
    if not sv[0] > 1e-12:
        raise GeometryError(f"{kind} cannot be fitted: all {n} points coincide")
    ratios = f"singular values {sv[0]:.3g}, {sv[1]:.3g}, {sv[2]:.3g} m"
    if sv[1] <= _DEGENERATE_REL * sv[0]:
        raise GeometryError(f"{kind} cannot be fitted: the points are collinear ({ratios}); "
                            f"a {kind} needs points spread in {'two' if kind == 'plane' else 'three'} directions")
    if kind != "plane" and sv[2] <= _DEGENERATE_REL * sv[0]:
        raise GeometryError(f"{kind} cannot be fitted: the points are coplanar ({ratios}); "
                            f"a {kind} needs points off a single plane (fit a plane instead)")


# ------------------------------------------------------------------ the entry point


def fit_surface(
    xyz: object,
    kinds: str | Iterable[str] = KINDS,
    *,
    axis_hint: object = None,
    outward_from: object = None,
    max_points: int = 200_000,
    seed: int = 0,
    envelope_quantile: float = 0.99,
    parsimony: Parsimony | None = None,
) -> SurfaceFit:
    """Fit a plane, a cylinder and a cone to a part's points and keep the best by a stated rule.

    Parameters
    ----------
    xyz
        (N, 3) points of one structural part, local frame, metres (or a ``PointCloud``).
        Not modified.
    kinds
        Kinds to try: any of ``"plane"``, ``"cylinder"``, ``"cone"``.
    axis_hint
        The expected axis, e.g. the local frame's z ``(0, 0, 1)`` for a body: a starting axis,
        the "up" that orients axes and planes, and the reference of ``axis_tilt_deg``.
        None: ``(0, 0, 1)`` is used for all three (the axes stay free either way).
    outward_from
        A point inside the building (e.g. its centre); a plane's normal then points away
        from it. None: a (near-)horizontal plane's normal points up (along ``axis_hint``),
        any other one away from the vertical line through the local origin (the building's
        axis in a :class:`~heritage_survey.frame.LocalFrame`).
    max_points
        Fit on a seeded random subsample of at most this many points; statistics and the
        envelope always use all points.
    seed
        Seed of the subsample.
    envelope_quantile
        Fraction of the points the envelope clears, in (0, 1].
    parsimony
        The choice rule, :class:`Parsimony` (default: 10 % margin, cones need >= 1 deg).

    Returns
    -------
    SurfaceFit
        ``.best`` (with ``envelope_m``), ``.kind``, ``.rms_m``, ``.envelope_m``, ``.n_points``,
        ``.rms_ratio``, ``.surfaces`` and ``.candidates`` (columns: see :class:`SurfaceFit`).

    Notes
    -----
    Choice (:class:`Parsimony`): start from the simplest kind fitted; a cylinder replaces a
    plane, and a cone replaces the current kind, only if its rms is below ``1 - margin``
    times the current kind's; a cone must also have a half-angle >= ``min_half_angle_deg``
    (else it is a cylinder) and <= ``90 - min_half_angle_deg`` (else a plane). Nothing is
    forced: a tapering body honestly comes out a cone (frustum).

    Geometry: a cylinder's ``center`` is on the part's lowest inlier extent along the axis
    (oriented along ``axis_hint``), ``height_m`` its axial extent. A cone's base is on the
    part's lowest extent along its axis (which points to the apex), ``top_m`` the part's
    extent above it. A plane's rectangle spans the inliers; ``u_axis`` is horizontal unless
    the plane is within 5 deg of horizontal (then along the points' longest direction).
    ``envelope_m`` is the ``envelope_quantile`` quantile of the signed distances of all
    points, clipped at 0 (for a cylinder, r + envelope is that quantile of the radial
    distance from the axis).

    Raises
    ------
    ParameterError
        Unknown kind, bad quantile, bad ``max_points``, bad vectors.
    GeometryError
        NaN or inf coordinates; too few points, or collinear / coplanar points, for every
        kind asked (a single kind asked raises its own reason).
    FitError
        No kind could be fitted and at least one failed in the solver.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> t, z = rng.uniform(0, 2 * np.pi, 400), rng.uniform(0, 10, 400)
    >>> xyz = np.column_stack([5 * np.cos(t) + 1, 5 * np.sin(t), z])
    >>> fit = fit_surface(xyz, axis_hint=(0, 0, 1))
    >>> fit.kind, round(fit.best.radius_m, 6), np.round(fit.best.axis, 6).tolist()
    ('cylinder', 5.0, [0.0, 0.0, 1.0])
    >>> fit.candidates[["kind", "chosen"]].to_dict("list")
    {'kind': ['plane', 'cylinder', 'cone'], 'chosen': [False, True, False]}
    """
    pts = as_points(xyz, cloud_ok=True)
    ks = _as_kinds(kinds)
    integer("max_points", max_points, low=6)
    integer("seed", seed)
    q = number("envelope_quantile", envelope_quantile, low=0.0, low_open=True, high=1.0)
    pars = Parsimony() if parsimony is None else parsimony
    if not isinstance(pars, Parsimony):
        raise ParameterError("parsimony", parsimony, "a Parsimony or None")
    hint = _vector_or_none("axis_hint", axis_hint, nonzero=True)
    up = np.array([0.0, 0.0, 1.0]) if hint is None else hint / np.linalg.norm(hint)
    outward = _vector_or_none("outward_from", outward_from, nonzero=False)

    n = len(pts)
    rng = np.random.default_rng(int(seed))
    failures: dict[str, GeometryError] = {}
    fitted: dict[str, tuple[Surface, FitStats]] = {}
    n_fit = min(n, int(max_points))
    if n == 0:
        failures = {k: GeometryError(f"{k}: at least {MIN_POINTS[k]} points are needed, got 0") for k in ks}
    else:
        p = pts[np.sort(rng.choice(n, n_fit, replace=False))] if n > n_fit else pts.copy()
        c0 = p.mean(axis=0)
        p -= c0
        small = p if len(p) <= _N_START else p[rng.choice(len(p), _N_START, replace=False)]
        w, v = np.linalg.eigh(p.T @ p / len(p))
        sv = np.sqrt(np.maximum(w[::-1], 0.0))
        pcs = list(v[:, ::-1].T)
        floor = max(1e-6 * float(sv[0]), 1e-12)
        axes: list[np.ndarray] = []
        for a in [up] + pcs:
            if all(abs(float(a @ b)) < np.cos(np.radians(5.0)) for b in axes):
                axes.append(a / np.linalg.norm(a))
        out = np.empty(n)
        cyl_state: list[_AxialState] = []
        for kind in ks:
            try:
                _check_geometry(kind, n, sv)
                if kind == "plane":
                    # starts: each principal axis and the vertical (outliers can swap PC2 and PC3)
                    trial = [_fit_plane(small, a, floor) for a in [pcs[2], pcs[1], pcs[0], up]]
                    nrm, d, sig = _fit_plane(p, min(trial, key=lambda t: t[2])[0], floor)
                    thr = _INLIER_SIGMAS * max(sig, floor)
                    fitted[kind] = _finish_plane(nrm, d, p, c0, up, outward, pts, out, thr, q, floor)
                else:
                    cone = kind == "cone"
                    st, sig = _fit_axial(p, small, axes, cone, floor, cyl_state if cone else [])
                    thr = _INLIER_SIGMAS * max(sig, floor)
                    if cone:
                        fitted[kind] = _finish_cone(st, c0, p + c0, pts, out, thr, q, floor)
                    else:
                        cyl_state = [_AxialState(st.axis, st.point, st.r0, 0.0)]
                        fitted[kind] = _finish_cylinder(st, c0, up, p + c0, pts, out, thr, q, floor)
                logger.debug("%s: rms %.4g m on %d points", kind, fitted[kind][1].rms_m, n)
            except GeometryError as exc:
                failures[kind] = exc
            except (ValueError, np.linalg.LinAlgError, FloatingPointError) as exc:
                failures[kind] = FitError(f"{kind}: the solver failed ({exc})")
    if not fitted:
        if len(ks) == 1:
            raise failures[ks[0]]
        cls = FitError if any(isinstance(e, FitError) for e in failures.values()) else GeometryError
        raise cls("no surface kind could be fitted: " + "; ".join(str(failures[k]) for k in ks))

    chosen, notes = _choose(fitted, pars)
    ref = up
    rows = []
    for kind in ks:
        if kind in fitted:
            row = candidate_row(kind, fitted[kind][0], fitted[kind][1], n, n_fit, ref, sample=p + c0, quantile=q)
            row["reason"] = notes[kind]
        else:
            row = dict.fromkeys(CANDIDATE_COLUMNS, float("nan"))
            row.update(kind=kind, reason=f"not fitted: {failures[kind]}", n_points=n, n_fit=0,
                       n_params=N_PARAMS[kind])
        row["chosen"] = kind == chosen
        rows.append(row)
    cand = pd.DataFrame(rows, columns=list(CANDIDATE_COLUMNS))
    best_rms = fitted[chosen][1].rms_m
    cand["rms_ratio"] = cand["rms_m"] / best_rms if best_rms > 0 else np.where(cand["chosen"], 1.0, np.inf)
    cand = cand.astype({"n_points": "int64", "n_fit": "int64", "n_params": "int64", "chosen": "bool",
                        "kind": "object", "reason": "object"})
    others = cand.loc[~cand["chosen"], "rms_ratio"].dropna()
    ratio = float(others.min()) if len(others) else float("nan")
    surfaces = MappingProxyType({k: fitted[k][0] for k in ks if k in fitted})
    return SurfaceFit(best=fitted[chosen][0], candidates=cand, surfaces=surfaces, rms_ratio=ratio)
