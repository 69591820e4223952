"""Ground and clutter for :func:`heritage_survey.segment.segment_points`.

Private: import the public names from :mod:`heritage_survey.segment`. Here: the clutter
grid (points with too few neighbours, :func:`_clutter_grid`), the terrain under and
around the building (:class:`_Terrain`, :func:`_terrain`) and which points are kept
(:func:`_kept`: above the foot and the terrain, not clutter).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy import ndimage

if TYPE_CHECKING:
    from .structure import SegmentParams

# the messages belong to the segmentation: they go out under the public module's name
_log = logging.getLogger("heritage_survey.segment")

_CHUNK = 1 << 20          # points per chunk of the full-resolution passes
_MAX_VOXELS = 1 << 22     # cells of the clutter grid


def _clutter_grid(xyz: np.ndarray, p: SegmentParams):
    """Per-point cell index (int32) and the per-cell 'enough neighbours' flag."""
    glo = np.array([xyz[:, j].min() for j in range(3)])  # per column: faster than axis=0 on (N, 3)
    ext = np.array([xyz[:, j].max() for j in range(3)]) - glo
    v = float(p.isolation_m)
    while True:
        dims = (np.floor(ext / v) + 1).astype(np.int64)
        if int(np.prod(dims)) <= _MAX_VOXELS:
            break
        v *= 1.25
    if v > p.isolation_m:
        _log.info("clutter grid coarsened to %.3g m cells (cloud extent %s m)", v, np.round(ext, 1).tolist())
    lin = np.empty(len(xyz), dtype=np.int32)
    lim = (dims - 1).astype(np.int32)
    for a in range(0, len(xyz), _CHUNK):
        ijk = ((xyz[a:a + _CHUNK] - glo) * (1.0 / v)).astype(np.int32)
        np.minimum(ijk, lim, out=ijk)
        lin[a:a + _CHUNK] = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
    G = int(np.prod(dims))
    cnt = np.bincount(lin, minlength=G)
    nb = ndimage.uniform_filter(cnt.reshape(tuple(dims)).astype(np.float32), size=3, mode="constant") * 27.0
    nb = nb.reshape(-1)
    occ = np.flatnonzero(cnt)
    vals, wts = nb[occ], cnt[occ]
    order = np.argsort(vals, kind="stable")
    cw = np.cumsum(wts[order])
    median = float(vals[order][np.searchsorted(cw, cw[-1] / 2.0)])
    thr = max(float(p.clutter_min_neighbors), p.clutter_fraction * median) - 0.5
    return lin, nb >= thr


@dataclass(frozen=True)
class _Terrain:
    lo: np.ndarray        # (2,) plan origin of the grid
    cell_m: float
    height: np.ndarray    # (nx, ny) terrain height, +inf where unknown
    allow: np.ndarray     # (nx, ny) rise of the terrain across a cell (0 where a wall stands)

    def above(self, c: np.ndarray) -> np.ndarray:
        """Height of each point above the terrain, less the cell's rise (inf where unknown)."""
        nx, ny = self.height.shape
        i = np.floor((c[:, 0] - self.lo[0]) * (1.0 / self.cell_m)).astype(np.int64)
        j = np.floor((c[:, 1] - self.lo[1]) * (1.0 / self.cell_m)).astype(np.int64)
        inside = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
        flat = np.where(inside, i * ny + j, 0)
        base = (self.height + self.allow).reshape(-1)[flat]
        return np.where(inside, c[:, 2] - base, np.inf)


_MAX_GRADE = 0.5   # steepest terrain followed (rise per metre between neighbouring cells)
_SEED_STEP_M = 1.0  # cells this close above the opening seed the terrain


def _terrain(pts: np.ndarray, window_m: float) -> _Terrain:
    """Terrain under and around the building.

    A grey opening (wider than the building) of the lowest point per plan cell seeds the
    terrain; it then grows from cell to neighbouring cell while the lowest points rise by
    at most ``_MAX_GRADE`` per metre, so sloping ground beyond the opening's reach is
    followed while roofs and eaves (metres above their neighbours) are not."""
    lo = pts[:, :2].min(axis=0)
    ext = float((pts[:, :2].max(axis=0) - lo).max())
    area = float(np.prod(pts[:, :2].max(axis=0) - lo)) + 1e-9
    # cells of ~2 m, or wider in a sparse cloud so that they hold some 20 points
    cell = max(window_m / 25.0, ext / 1000.0, float(np.sqrt(20.0 * area / len(pts))), 1e-3)
    ij = np.floor((pts[:, :2] - lo) / cell).astype(np.int64)
    shape = tuple(int(v) for v in ij.max(axis=0) + 1)
    # third lowest and third highest point per cell: a stray point does not move them
    flat = ij[:, 0] * shape[1] + ij[:, 1]
    z = pts[:, 2]
    zlo, zspan = float(z.min()), float(np.ptp(z)) * 1.000001 + 1e-9
    zs = z[np.argsort(flat + (z - zlo) / zspan)]
    cnt = np.bincount(flat, minlength=shape[0] * shape[1])
    start = np.concatenate([[0], np.cumsum(cnt)[:-1]])
    k = np.minimum(2, np.maximum(cnt - 1, 0))
    has = cnt > 0
    zmin = np.full(cnt.size, np.inf)
    zmax = np.full(cnt.size, -np.inf)
    zmin[has] = zs[start[has] + k[has]]
    zmax[has] = zs[start[has] + cnt[has] - 1 - k[has]]
    zmin, zmax = zmin.reshape(shape), zmax.reshape(shape)
    k = max(1, int(round(window_m / cell))) | 1
    eroded = ndimage.minimum_filter(zmin, size=k, mode="constant", cval=np.inf)
    opened = ndimage.maximum_filter(np.where(np.isfinite(eroded), eroded, -np.inf), size=k,
                                    mode="constant", cval=-np.inf)
    occupied = np.isfinite(zmin)
    # seeds: cells at the opening and near the lowest ground, so that a cloud of roofs
    # without ground (airborne) keeps its roofs
    low = float(np.quantile(zmin[occupied], 0.01))
    flat_span = max(_SEED_STEP_M, 1.5 * _MAX_GRADE * cell)  # what a slope spans across a cell
    ground = occupied & (zmin - opened < flat_span) & (zmin < low + 2 * flat_span)
    step = _MAX_GRADE * cell
    shifts = ((1, 0), (-1, 0), (0, 1), (0, -1))
    for _ in range(sum(shape)):  # noqa: B007 - grows one ring of cells per pass
        grow = np.zeros(shape, dtype=bool)
        for dx, dy in shifts:
            nb_ground = np.roll(ground, (dx, dy), axis=(0, 1))
            nb_z = np.roll(zmin, (dx, dy), axis=(0, 1))
            with np.errstate(invalid="ignore"):  # inf - inf between empty cells
                grow |= nb_ground & (np.abs(zmin - nb_z) <= step)
        new = occupied & ~ground & grow
        if not new.any():
            break
        ground |= new
    # a terrain cell holding nothing taller than a seed step ("pure") is ground throughout;
    # others (a wall's foot, a stray point) allow the terrain's rise to pure neighbours
    span = np.where(occupied, zmax - zmin, np.inf)
    pure = ground & (span < flat_span) & (cnt.reshape(shape) >= 8)  # enough points to tell
    # (the lowest points of a sparse or walled cell sit above its terrain: take the lowest
    # pure neighbour's, or the opening's)
    rise = np.where(pure, span, 0.0)
    nb_low = np.full(shape, np.inf)
    for dx, dy in shifts:
        nb_pure, nb_z = np.roll(pure, (dx, dy), axis=(0, 1)), np.roll(zmin, (dx, dy), axis=(0, 1))
        with np.errstate(invalid="ignore"):
            d = np.abs(zmin - nb_z)
        ok = ground & nb_pure & (d <= step)
        rise = np.where(ok, np.fmax(rise, d), rise)
        nb_low = np.where(ground & nb_pure, np.fmin(nb_low, nb_z), nb_low)
    base = np.where(np.isfinite(nb_low), nb_low, opened)
    height = np.where(ground, np.where(pure, zmin, np.fmin(zmin, base)), opened)
    height = np.where(np.isfinite(height), height, np.inf)
    return _Terrain(lo, cell, height, rise)


def _kept(c: np.ndarray, lin: np.ndarray | None, dense: np.ndarray | None, terrain: _Terrain | None,
          p: SegmentParams) -> np.ndarray:
    keep = np.ones(len(c), dtype=bool)
    if p.ground_tolerance_m is not None:
        keep &= c[:, 2] >= -p.ground_tolerance_m
        if terrain is not None:
            keep &= terrain.above(c) >= p.ground_tolerance_m
    if lin is not None:
        keep &= dense[lin]
    return keep
