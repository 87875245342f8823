"""Batched ray casting (Embree through trimesh) and the height maps built from it."""
from __future__ import annotations

import functools

import numpy as np

_CHUNK = 2_000_000
#: Rays that must see the whole part start this far (mm) outside its bounding sphere.
_OUTSIDE_MM = 1.0


def _floats(values) -> np.ndarray:
    """``values`` as float32 when they are float32, else as float64."""
    values = np.asarray(values)
    return values if values.dtype == np.float32 else values.astype(np.float64, copy=False)


class RayCaster:
    """First-hit and all-hit ray queries on one mesh. Distances in mm, ``inf`` where a ray misses."""

    def __init__(self, mesh: "trimesh.Trimesh"):
        self.mesh = mesh
        self._built = None  # the Embree scene, made on the first query (``_scene``)
        self._corner = self._normal = None  # (T, 3) float64 each, made on the first exact query
        try:
            from trimesh.ray.ray_pyembree import RayMeshIntersector

            self._intersector = RayMeshIntersector(mesh, scale_to_box=False)
            self.engine = "embree"
        except ImportError:  # pragma: no cover - embreex missing: correct but slow
            from trimesh.ray.ray_triangle import RayMeshIntersector

            self._intersector = RayMeshIntersector(mesh)
            self.engine = "python"

    @functools.cached_property
    def bounding_centre(self) -> np.ndarray:
        """(3,) mm: the centre of the mesh's smallest enclosing sphere (made on first need, as the
        scene is: a plan that casts no ray needs neither)."""
        centre = self.mesh.bounding_sphere.primitive.center if len(self.mesh.vertices) else np.zeros(3)
        return np.asarray(centre, dtype=float)

    @functools.cached_property
    def bounding_radius(self) -> float:
        """mm: the farthest vertex from ``bounding_centre``."""
        return float(np.linalg.norm(self.mesh.vertices - self.bounding_centre, axis=1).max())

    @property
    def _scene(self):
        """The Embree scene of the mesh's triangles (None without Embree), built on first need: a
        plan whose tools are all decided before any ray (``Family.rejects_outright``) casts none, and
        a big part's scene takes a fifth of a second to build. First hits go to Embree directly:
        its hit distance is all they need, and skipping trimesh's hit-point reconstruction halves
        the cost."""
        if self._built is None and self.engine == "embree":
            from embreex import mesh_construction, rtcore_scene

            self._built = rtcore_scene.EmbreeScene()
            mesh_construction.TriangleMesh(scene=self._built, vertices=self.mesh.triangles.astype(np.float32))
        return self._built

    def first_hit(self, origins: np.ndarray, directions: np.ndarray,
                  max_distance: float | np.ndarray | None = None,
                  exact: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Distance along each unit direction to the first triangle hit, and that triangle (-1 on miss).

        ``directions``: (n, 3), or one (3,) for every ray. ``max_distance`` (mm; a number or (n,)):
        a ray ends there, so farther hits count as misses; Embree stops searching beyond it, which
        makes rays that would run on far past the part cheap. The bound is rounded to float32 like
        the rays themselves: callers leave some slack beyond the distances they need.

        Embree casts in float32: its distances carry ~1e-7 of the coordinates' size (1e-5 mm at
        100 mm). ``exact``: each hit's distance is recomputed in float64 from the ray as given to
        the plane of the triangle it hit, for distances that become output (a jaw width, a contact
        point); height maps compare with tolerances above that noise and skip the extra work."""
        # Embree takes float32; rays given in float32 already are not converted twice.
        origins = _floats(origins).reshape(-1, 3)
        directions = _floats(directions)
        shared = directions.size == 3  # one direction for every ray: Embree reads it once
        if not shared:
            directions = np.broadcast_to(directions, origins.shape)
        limit = None if max_distance is None else np.broadcast_to(np.asarray(max_distance, dtype=np.float64),
                                                                  (len(origins),))
        distance = np.full(len(origins), np.inf)
        triangle = np.full(len(origins), -1, dtype=np.int64)
        for start in range(0, len(origins), _CHUNK):
            o = origins[start:start + _CHUNK]
            d = directions.reshape(1, 3) if shared else directions[start:start + _CHUNK]
            if self._scene is not None:
                far = None if limit is None else limit[start:start + len(o)].astype(np.float32)
                hit = self._scene.run(o.astype(np.float32, copy=False), d.astype(np.float32, copy=False),
                                      dists=far, output=1)
                tri = np.asarray(hit["primID"], dtype=np.int64)
                ok = tri >= 0
                distance[start:start + len(o)][ok] = np.asarray(hit["tfar"], dtype=np.float64)[ok]
                triangle[start:start + len(o)][ok] = tri[ok]
                if exact:
                    rows = start + np.flatnonzero(ok)
                    distance[rows] = self._plane_distance(origins[rows], directions.reshape(1, 3) if shared else
                                                          directions[rows], tri[ok], distance[rows])
                continue
            o, d = o.astype(np.float64), np.broadcast_to(d, o.shape).astype(np.float64)
            locations, index_ray, index_tri = self._intersector.intersects_location(o, d, multiple_hits=False)
            if len(index_ray):
                distance[start + index_ray] = np.einsum("ij,ij->i", locations - o[index_ray], d[index_ray])
                triangle[start + index_ray] = index_tri
        if limit is not None and self._scene is None:
            beyond = distance > limit
            distance[beyond], triangle[beyond] = np.inf, -1
        return distance, triangle

    def _plane_distance(self, origins: np.ndarray, directions: np.ndarray, triangles: np.ndarray,
                        approximate: np.ndarray) -> np.ndarray:
        """(m,) float64 distances, mm, from ``origins`` (m, 3) along ``directions`` ((m, 3) or (1, 3))
        to the planes of the hit ``triangles`` (m,). A ray nearly in its triangle's plane (or a
        degenerate triangle) keeps the ``approximate`` distance, as does one whose exact distance
        is not within float32 noise of it (a hit at an edge shared with a steeper triangle)."""
        if self._corner is None:
            self._corner = np.asarray(self.mesh.triangles[:, 0], dtype=np.float64)
            self._normal = np.asarray(self.mesh.face_normals, dtype=np.float64)
        origins = np.asarray(origins, dtype=np.float64)
        directions = np.asarray(directions, dtype=np.float64)
        normal = self._normal[triangles]
        across = np.einsum("ij,ij->i", np.broadcast_to(directions, normal.shape), normal)
        with np.errstate(divide="ignore", invalid="ignore"):
            exact = np.einsum("ij,ij->i", self._corner[triangles] - origins, normal) / across
        noise = 1e-3 + 1e-6 * (np.abs(origins).max(axis=1) + np.abs(approximate))
        good = (np.abs(across) > 1e-3) & (np.abs(exact - approximate) <= noise)
        return np.where(good, exact, approximate)

    def all_hits(self, origins: np.ndarray, directions: np.ndarray):
        """Every hit of every ray: (ray index, distance, triangle), sorted by ray then distance."""
        origins = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
        directions = np.broadcast_to(np.asarray(directions, dtype=np.float64), origins.shape)
        locations, index_ray, index_tri = self._intersector.intersects_location(
            origins, np.ascontiguousarray(directions), multiple_hits=True)
        distance = np.einsum("ij,ij->i", locations - origins[index_ray], directions[index_ray])
        order = np.lexsort((distance, index_ray))
        return index_ray[order], distance[order], index_tri[order]

    def hits_within(self, origins: np.ndarray, directions: np.ndarray, max_distance: float,
                    max_hits: int = 16):
        """Hits of each ray closer than ``max_distance`` mm, at most ``max_hits`` per ray: (ray index,
        distance, triangle), sorted by ray then distance. Unlike ``all_hits`` the cost grows with the
        hits found, not with the ray's whole length: Embree first hits, re-cast from just past each."""
        origins = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
        directions = np.broadcast_to(np.asarray(directions, dtype=np.float64), origins.shape)
        if self._scene is None:  # pragma: no cover - embreex missing
            ray, distance, tri = self.all_hits(origins, directions)
            keep = distance < max_distance
            ray, distance, tri = ray[keep], distance[keep], tri[keep]
            rank = np.arange(len(ray)) - np.searchsorted(ray, ray)
            keep = rank < max_hits
            return ray[keep], distance[keep], tri[keep]
        # The step past a hit must beat float32 rounding of the re-cast origin.
        step = 1e-3 + 4e-7 * (float(np.abs(self.bounding_centre).max()) + self.bounding_radius)
        alive = np.arange(len(origins))
        travelled = np.zeros(len(origins))
        rays, dists, tris = [], [], []
        for _ in range(max_hits):
            if len(alive) == 0:
                break
            d, tri = self.first_hit(origins[alive] + directions[alive] * travelled[alive, None], directions[alive],
                                    exact=True)
            total = travelled[alive] + d
            ok = (tri >= 0) & (total < max_distance)
            alive, total, tri = alive[ok], total[ok], tri[ok]
            rays.append(alive)
            dists.append(total)
            tris.append(tri)
            travelled[alive] = total + step
        if not rays:
            return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0, dtype=np.int64)
        ray, distance, tri = np.concatenate(rays), np.concatenate(dists), np.concatenate(tris)
        order = np.lexsort((distance, ray))
        return ray[order], distance[order], tri[order]

    def clearance_above(self, points: np.ndarray) -> np.ndarray:
        """Distance (mm) from each point (n, 3), along any direction, to a start point outside the
        part's bounding sphere."""
        return np.linalg.norm(points - self.bounding_centre, axis=1) + self.bounding_radius + _OUTSIDE_MM

    def clearance_along(self, points: np.ndarray, axes: np.ndarray) -> np.ndarray:
        """Distance (mm) along each unit axis (n, 3) from each point (n, 3) to the plane normal to it
        that lies outside the part's bounding sphere: rays started there toward -axis see the part's
        whole extent in every column beside the point."""
        return np.einsum("kj,kj->k", self.bounding_centre - points, axes) + self.bounding_radius + _OUTSIDE_MM


def height_samples(caster: RayCaster, origins_on_plane: np.ndarray, axes: np.ndarray, reference: np.ndarray,
                   start_height: np.ndarray) -> np.ndarray:
    """Height (mm, along ``axes``) of the topmost surface above points of a plane, relative to ``reference``.

    Rays start ``start_height`` above each plane point and travel down the axis; a miss gives -inf.
    """
    starts = origins_on_plane + axes * start_height[:, None]
    distance, _ = caster.first_hit(starts, -axes)
    top = start_height - distance
    return top - reference
