"""The :class:`Twin` of a synthetic building: its sampling, its georeference, its facts.

A :class:`Twin` holds a mesh in a local east-north-up frame (z up from the foot,
metres) and its georeference; :meth:`Twin.sample` draws a deterministic, labelled point
cloud from it (:class:`TwinSample`, ground points labelled :data:`GROUND`, outliers
:data:`OUTLIER`), :meth:`Twin.local_to_crs` maps local points into its CRS, and
:attr:`Twin.facts` measures the mesh beside the published facts.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import numpy as np
import open3d as o3d
import pandas as pd
import pyproj
from matplotlib.path import Path as _MplPath
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull

from ..cloud import Anchor, PointCloud
from ..errors import GeometryError, ParameterError
from .._checks import is_number, require
from .params import Params, Terrain, TowerParams

log = logging.getLogger(__name__)

#: Label of a sampled ground point in :attr:`TwinSample.labels`.
GROUND = -1
#: Label of a sampled outlier in :attr:`TwinSample.labels`.
OUTLIER = -2

_CHUNK = 1 << 20  # points generated per block: bounds temporaries, fixes the random stream


def _bounds(xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Column-wise min and max of an (N, 3) array (faster than reducing over axis 0)."""
    return np.array([xyz[:, k].min() for k in range(3)]), np.array([xyz[:, k].max() for k in range(3)])


# ----------------------------------------------------------------------------- the twin


@dataclass(frozen=True, eq=False)
class TwinSample:
    """A sampled cloud and the true part of each of its points.

    ``labels[i]`` is an index into ``part_names`` for a building point,
    :data:`GROUND` (-1) for a ground point and :data:`OUTLIER` (-2) for an outlier.
    Points come in that order: building, ground, outliers.
    """

    cloud: PointCloud
    labels: np.ndarray
    part_names: tuple[str, ...]

    def mask(self, part: str) -> np.ndarray:
        """Boolean mask of the points of one part ('ground', 'outlier' or a part name)."""
        special = {"ground": GROUND, "outlier": OUTLIER}
        if part in special:
            return self.labels == special[part]
        if part not in self.part_names:
            raise ParameterError("part", part, "one of " + ", ".join(map(repr, (*self.part_names, "ground", "outlier"))))
        return self.labels == self.part_names.index(part)


@dataclass(frozen=True, eq=False)
class Twin:
    """A synthetic building: mesh (local ENU, metres, z up from the foot), georeference, facts.

    Attributes
    ----------
    params
        The parameters it was built from.
    mesh
        open3d TriangleMesh in the local frame: x east, y north, z up, origin at the foot
        of the building's axis (for :func:`hall_with_tower`, the hall's centre).
    crs, origin_crs, site
        The output CRS; the local origin's (E, N, h_ellps) in it, and (lon, lat, h_ellps).
    roof_base_z_m
        The modelled cutting plane (where the roof, or the upper part, starts), or None.
    part_names, triangle_parts
        The parts, and the part of each triangle (index into ``part_names``).
    component_names, triangle_components
        Finer labels of each triangle (wall, eave, column, roof, finial, ...).
    footprint
        Polygons (local x, y) covered by the building: no ground is sampled inside.
    """

    params: Params
    mesh: o3d.geometry.TriangleMesh
    crs: pyproj.CRS
    origin_crs: np.ndarray
    site: Anchor
    roof_base_z_m: float | None
    part_names: tuple[str, ...]
    triangle_parts: np.ndarray
    component_names: tuple[str, ...]
    triangle_components: np.ndarray
    footprint: tuple[np.ndarray, ...]
    terrain: Terrain
    edge_rings: tuple[np.ndarray, ...] = ()

    def __repr__(self) -> str:
        return (f"Twin({type(self.params).__name__}, {len(self.mesh.triangles)} triangles, parts {self.part_names}, "
                f"{self.crs.to_string()} at lon={self.site.lon}, lat={self.site.lat})")

    @property
    def vertices(self) -> np.ndarray:
        """(V, 3) mesh vertices, local frame (a new array)."""
        return np.asarray(self.mesh.vertices).copy()

    @cached_property
    def _triangles(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        v = np.asarray(self.mesh.vertices)
        t = np.asarray(self.mesh.triangles)
        a = v[t[:, 0]]
        e1, e2 = v[t[:, 1]] - a, v[t[:, 2]] - a
        return a, e1, e2, 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)

    @property
    def surface_area_m2(self) -> float:
        return float(self._triangles[3].sum())

    @cached_property
    def footprint_area_m2(self) -> float:
        return float(sum(0.5 * abs(np.dot(q[:, 0], np.roll(q[:, 1], -1)) - np.dot(q[:, 1], np.roll(q[:, 0], -1))) for q in self.footprint))

    @cached_property
    def facts(self) -> pd.DataFrame:
        """Published facts beside the model's own values, measured from the mesh."""
        return _facts(self)

    # -- georeference -------------------------------------------------------------------------

    @cached_property
    def _to_geodetic(self) -> pyproj.Transformer:
        s = self.site
        return pyproj.Transformer.from_pipeline(
            f"+proj=pipeline +step +inv +proj=topocentric +ellps=WGS84 +lon_0={s.lon!r} +lat_0={s.lat!r} +h_0={s.h_ellps_m!r} "
            "+step +inv +proj=cart +ellps=WGS84 +step +proj=unitconvert +xy_in=rad +xy_out=deg"
        )

    @cached_property
    def _to_crs(self) -> pyproj.Transformer:
        return pyproj.Transformer.from_crs("EPSG:4326", self.crs, always_xy=True)

    def _local_to_crs_exact(self, xyz: np.ndarray) -> np.ndarray:
        lon, lat, h = self._to_geodetic.transform(xyz[:, 0], xyz[:, 1], xyz[:, 2])
        e, n = self._to_crs.transform(lon, lat)
        return np.column_stack([e, n, h])

    def local_to_crs(self, xyz_local: np.ndarray) -> np.ndarray:
        """Local ENU (N, 3) -> (E, N, h_ellps) in :attr:`crs`, through pyproj.

        The map is pyproj's (topocentric -> geodetic -> projection). Over a site it is
        affine to well under a millimetre, so the affine map fitted to pyproj on a
        grid spanning the points is applied, after checking its residual on that grid
        (< 1 mm); otherwise every point goes through pyproj.
        """
        xyz = np.array(xyz_local, dtype=np.float64, order="C")  # a copy: transformed in place
        if xyz.ndim != 2 or xyz.shape[1] != 3 or len(xyz) == 0:
            raise GeometryError(f"local_to_crs: expected a non-empty (N, 3) array, got shape {xyz.shape}")
        return self._local_to_crs_inplace(xyz)

    def _local_to_crs_inplace(self, xyz: np.ndarray) -> np.ndarray:
        lo, hi = _bounds(xyz)
        lo, hi = lo - 1.0, hi + 1.0
        g = np.stack(np.meshgrid(*[np.linspace(lo[k], hi[k], 4) for k in range(3)], indexing="ij"), -1).reshape(-1, 3)
        target = self._local_to_crs_exact(g)
        design = np.column_stack([g, np.ones(len(g))])
        coef, *_ = np.linalg.lstsq(design, target, rcond=None)
        resid = float(np.abs(design @ coef - target).max())
        if resid > 1e-3:
            log.debug("local->CRS not affine to 1 mm over %s..%s (%.2g m): exact transform", lo, hi, resid)
            xyz[:] = self._local_to_crs_exact(xyz)
            return xyz
        for start in range(0, len(xyz), _CHUNK):
            block = xyz[start : start + _CHUNK]
            block[:] = np.dot(block, coef[:3])  # BLAS: much faster than matmul for (n, 3)
            block += coef[3]
        return xyz

    # -- sampling -----------------------------------------------------------------------------

    def ground_height_m(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        """Terrain height (local z) at local x, y."""
        return self.terrain.height_m(x_m, y_m)

    def sample(
        self,
        n_points: int = 200_000,
        *,
        noise_m: float = 0.02,
        outlier_fraction: float = 0.01,
        ground: bool = True,
        ground_radius_m: float = 60.0,
        ground_density_ratio: float = 1.0,
        seed: int = 0,
        frame: Literal["crs", "local"] = "crs",
        visible_from: np.ndarray | None = None,
    ) -> TwinSample:
        """Draw a labelled point cloud; the same arguments give the same points.

        Points are area-uniform on every surface of the mesh (occlusion-free: soffits
        and faces behind columns too), plus ground points uniform in plan within
        ``ground_radius_m`` outside the footprint, at ``ground_density_ratio`` times
        the building's density per square metre; all get isotropic Gaussian noise of
        ``noise_m``; then ``round(n_points * outlier_fraction)`` outliers uniform in the
        bounding box of the rest. ``frame="crs"`` gives coordinates in :attr:`crs`
        (E, N, ellipsoidal h); ``frame="local"`` the local ENU frame, with the site as
        anchor. With ``visible_from`` ((K, 3) local viewpoints, e.g. a first flight's
        camera positions), only the surface points seen from at least one of them are
        kept (:meth:`visible_mask`), so fewer than ``n_points`` come back.

        Examples
        --------
        >>> from heritage_survey.synthetic import two_storey_building
        >>> s = two_storey_building().sample(1_000, outlier_fraction=0.05, seed=3, frame="local")
        >>> len(s.cloud), int(s.mask("outlier").sum()), s.cloud.anchor.lat
        (1000, 50, 30.5446)
        """
        require(isinstance(n_points, (int, np.integer)) and n_points >= 1, "n_points", n_points, "an integer >= 1", "sample")
        require(is_number(noise_m) and noise_m >= 0, "noise_m", noise_m, "a number >= 0", "sample")
        require(is_number(outlier_fraction) and 0 <= outlier_fraction < 1, "outlier_fraction", outlier_fraction, "a number in [0, 1)", "sample")
        require(frame in ("crs", "local"), "frame", frame, "'crs' or 'local'", "sample")
        if ground:
            reach = max(float(np.abs(q).max()) for q in self.footprint)
            require(is_number(ground_radius_m) and ground_radius_m > reach, "ground_radius_m", ground_radius_m,
                   f"a radius > {reach:.1f} m (beyond the footprint)", "sample")
            require(is_number(ground_density_ratio) and ground_density_ratio > 0, "ground_density_ratio", ground_density_ratio, "a number > 0", "sample")
        rng = np.random.default_rng(seed)
        n_out = int(round(n_points * outlier_fraction))
        n_surf = n_points - n_out
        n_ground = 0
        if ground:
            w = ground_density_ratio * (math.pi * ground_radius_m**2 - self.footprint_area_m2)
            n_ground = int(round(n_surf * w / (w + self.surface_area_m2)))
        n_b = n_surf - n_ground
        xyz = np.empty((n_points, 3))
        labels = np.empty(n_points, dtype=np.int8)
        a, e1, e2, area = self._triangles
        counts = rng.multinomial(n_b, area / area.sum())
        tri = np.repeat(np.arange(len(area), dtype=np.int32), counts)
        labels[:n_b] = self.triangle_parts[tri]
        for start in range(0, n_b, _CHUNK):
            t = tri[start : start + _CHUNK]
            u, v = rng.random(len(t)), rng.random(len(t))
            flip = u + v > 1.0
            u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
            o = xyz[start : start + len(t)]
            np.multiply(e1[t], u[:, None], out=o)
            o += e2[t] * v[:, None]
            o += a[t]
        del tri
        if n_ground:
            self._sample_ground(xyz[n_b:n_surf], ground_radius_m, rng)
        labels[n_b:n_surf] = GROUND
        if visible_from is not None:
            seen = self.visible_mask(xyz[:n_surf], visible_from, terrain_radius_m=ground_radius_m if ground else None)
            xyz = np.concatenate([xyz[:n_surf][seen], xyz[n_surf:]])
            labels = np.concatenate([labels[:n_surf][seen], labels[n_surf:]])
            n_surf = int(seen.sum())
        if noise_m > 0:
            for start in range(0, n_surf, _CHUNK):
                o = xyz[start : min(start + _CHUNK, n_surf)]
                o += noise_m * rng.standard_normal(o.shape)
        if n_out:
            lo, hi = _bounds(xyz[:n_surf] if n_surf else self._triangles[0])
            xyz[n_surf:] = lo + rng.random((n_out, 3)) * (hi - lo)
        labels[n_surf:] = OUTLIER
        labels.flags.writeable = False
        if frame == "crs":
            cloud = PointCloud(self._local_to_crs_inplace(xyz), crs=self.crs, source="synthetic twin")
        else:
            cloud = PointCloud(xyz, anchor=self.site, source="synthetic twin")
        log.debug("sampled %d building, %d ground, %d outlier points", n_b, n_ground, n_out)
        return TwinSample(cloud, labels, self.part_names)

    def visible_mask(self, xyz_local: np.ndarray, viewpoints_m: np.ndarray, *,
                     terrain_radius_m: float | None = None, tolerance_m: float = 0.05) -> np.ndarray:
        """True for each point seen from at least one viewpoint: no surface of the
        building (nor of the terrain within ``terrain_radius_m``) lies in between."""
        pts = np.asarray(xyz_local, dtype=np.float64).reshape(-1, 3)
        vp = np.asarray(viewpoints_m, dtype=np.float64)
        require(vp.ndim == 2 and vp.shape[1] == 3 and len(vp) > 0 and bool(np.isfinite(vp).all()),
               "viewpoints_m", f"array of shape {vp.shape}", "a finite (K, 3) array, K >= 1", "visible_mask")
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(self.mesh))
        if terrain_radius_m is not None:
            scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(self.terrain_mesh(terrain_radius_m + 5.0, 1.0)))
        seen = np.zeros(len(pts), dtype=bool)
        for v in vp:
            todo = np.flatnonzero(~seen)
            d = pts[todo] - v
            dist = np.linalg.norm(d, axis=1)
            rays = np.hstack([np.broadcast_to(v, d.shape), d / np.maximum(dist, 1e-9)[:, None]]).astype(np.float32)
            hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
            seen[todo[hit >= dist - tolerance_m]] = True
        return seen

    def sample_cloud(self, n_points: int = 200_000, **kwargs: object) -> PointCloud:
        """The cloud of :meth:`sample` (same keywords), without the labels.

        Examples
        --------
        >>> from heritage_survey.synthetic import yellow_crane_tower
        >>> pc = yellow_crane_tower().sample_cloud(2_000, seed=1)
        >>> len(pc), pc.crs.to_epsg()
        (2000, 4547)
        """
        return self.sample(n_points, **kwargs).cloud  # type: ignore[arg-type]

    def _sample_ground(self, out: np.ndarray, radius_m: float, rng: np.random.Generator) -> None:
        paths = [_MplPath(q) for q in self.footprint]
        reach = max(float(np.hypot(q[:, 0], q[:, 1]).max()) for q in self.footprint)
        keep_frac = max(1.0 - self.footprint_area_m2 / (math.pi * radius_m**2), 0.05)
        filled, n = 0, len(out)
        while filled < n:
            m = min(int((n - filled) / keep_frac * 1.05) + 64, _CHUNK)
            r = radius_m * np.sqrt(rng.random(m))
            th = 2 * np.pi * rng.random(m)
            xy = np.column_stack([r * np.cos(th), r * np.sin(th)])
            keep = np.ones(m, dtype=bool)
            near = np.flatnonzero(r <= reach)
            for path in paths:
                keep[near[path.contains_points(xy[near])]] = False
            xy = xy[keep][: n - filled]
            o = out[filled : filled + len(xy)]
            o[:, :2] = xy
            o[:, 2] = self.terrain.height_m(xy[:, 0], xy[:, 1])
            filled += len(xy)

    def terrain_mesh(self, radius_m: float = 60.0, spacing_m: float = 2.0) -> o3d.geometry.TriangleMesh:
        """The terrain as a grid mesh (local frame) within ``radius_m``, e.g. for ray casting."""
        require(is_number(spacing_m) and 0 < spacing_m < radius_m, "spacing_m", spacing_m, f"a number in (0, {radius_m})", "terrain_mesh")
        g = np.arange(-radius_m, radius_m + spacing_m / 2, spacing_m)
        xx, yy = np.meshgrid(g, g, indexing="ij")
        v = np.column_stack([xx.ravel(), yy.ravel(), self.terrain.height_m(xx.ravel(), yy.ravel())])
        k = len(g)
        i, j = np.meshgrid(np.arange(k - 1), np.arange(k - 1), indexing="ij")
        p = (i * k + j).ravel()
        t = np.vstack([np.column_stack([p, p + k, p + k + 1]), np.column_stack([p, p + k + 1, p + 1])])
        m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(t.astype(np.int32)))
        m.compute_vertex_normals()
        return m


# ----------------------------------------------------------------------------- facts


def _hull_diameter(xy: np.ndarray) -> float:
    h = xy[ConvexHull(xy).vertices]
    return float(np.sqrt(((h[:, None, :] - h[None, :, :]) ** 2).sum(-1)).max())


def _components(tris: np.ndarray, n_vertices: int) -> list[np.ndarray]:
    """Vertex sets of the connected pieces formed by some triangles."""
    if len(tris) == 0:
        return []
    e = np.vstack([tris[:, [0, 1]], tris[:, [1, 2]]])
    g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n_vertices, n_vertices))
    _, lab = connected_components(g, directed=False)
    used = np.unique(tris)
    return [used[lab[used] == k] for k in np.unique(lab[used])]


#: Published facts of the real tower, shown beside the model's measures in :attr:`Twin.facts`
#: (display only: nothing is built from them).
_PUBLISHED = {"total_height": 51.4, "max_width": 32.0, "storeys": 5, "eave_corners": 60, "columns": 72,
              "ground_storey_width": 30.0, "top_storey_width": 18.0, "roof_base_z": 46.0, "finial_height": 5.0}


def _facts(twin: Twin) -> pd.DataFrame:
    v = np.asarray(twin.mesh.vertices)
    t = np.asarray(twin.mesh.triangles)
    rows: list[tuple[str, str, float, str]] = [
        ("total_height", "m", float(v[:, 2].max() - v[:, 2].min()), "highest minus lowest vertex"),
        ("max_width", "m", _hull_diameter(v[:, :2]), "diameter of the plan's convex hull"),
    ]
    tower = isinstance(twin.params, TowerParams)
    if tower:
        comp = twin.component_names.index

        def pieces(name: str) -> list[np.ndarray]:
            return _components(t[twin.triangle_components == comp(name)], len(v))

        walls = sorted(pieces("wall"), key=lambda ix: v[ix, 2].min())
        corners = sum(int(((z > np.roll(z, 1)) & (z > np.roll(z, -1))).sum()) for z in (v[r, 2] for r in twin.edge_rings))
        roof_z = v[np.unique(t[twin.triangle_parts == twin.part_names.index("roof")]), 2]
        fin = v[np.unique(t[twin.triangle_components == comp("finial")]), 2]
        rows += [
            ("storeys", "count", len(walls), "separate wall bands"),
            ("eave_corners", "count", corners, "upturned tips: local maxima of height along the eave edges"),
            ("columns", "count", len(pieces("column")), "separate column prisms"),
            ("ground_storey_width", "m", _hull_diameter(v[walls[0], :2]), "lowest wall band, corner to corner"),
            ("top_storey_width", "m", _hull_diameter(v[walls[-1], :2]), "highest wall band, corner to corner"),
            ("roof_base_z", "m", float(roof_z.min()), "lowest point of the roof; published: the study's cutting plane"),
            ("finial_height", "m", float(fin.max() - fin.min()), "published ~5 m; shortened, see TowerParams"),
        ]
    published = [float(_PUBLISHED[r[0]]) if tower else math.nan for r in rows]
    return pd.DataFrame([(f, u, pub, float(m), note) for (f, u, m, note), pub in zip(rows, published)],
                        columns=["fact", "unit", "published", "model", "note"])
