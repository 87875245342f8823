"""Ball trees over a mesh's surface: what the cell's distance bounds walk for meshes (``bounds.py``).

A mesh's surface is sampled so that every point of it lies within ``cover_mm`` of a sample: each
triangle gets a barycentric lattice fine enough that its sub-triangles' edges are at most the
spacing, and a point of a triangle lies within its longest edge / sqrt(3) of a corner. The samples
are sorted along a Morton (Z-order) curve; each level of the curve's octree groups the samples of
one cell into a node with a centre and a radius (the farthest sample from the centre, plus
``cover_mm``), so a node's ball holds the part of the surface its samples stand for. A node whose
only child holds the same samples is skipped: every step down a branch makes the balls smaller.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Mesh surfaces are sampled at this spacing (mm) unless that would give more samples than
#: ``MAX_SAMPLES`` per mesh (a huge fixture), then more coarsely: its cover grows with the spacing.
SAMPLE_SPACING_MM = 1.0
MAX_SAMPLES = 400_000
#: Bits per axis of the Morton codes: 2^10 cells along the longest side of the tree's box.
_BITS = 10
_SQRT3 = np.sqrt(3.0)


@dataclass
class SurfaceSamples:
    """``points`` (n, 3) mm, ``normals`` (n, 3) unit (outward), and ``cover_mm``: every point of the
    surface lies within it of a sample."""

    points: np.ndarray
    normals: np.ndarray
    cover_mm: float


def sample_surface(vertices: np.ndarray, triangles: np.ndarray, spacing_mm: float) -> SurfaceSamples:
    """Samples of a triangle mesh (``vertices`` (V, 3) mm, ``triangles`` (T, 3) int) at most
    ``spacing_mm`` apart along every triangle's lattice: the mesh's corners, and inside triangles
    longer than the spacing a barycentric lattice (module doc)."""
    vertices = np.asarray(vertices, dtype=float)
    triangles = np.asarray(triangles, dtype=np.int64)
    corners = vertices[triangles]                                          # (T, 3, 3)
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    edges = np.linalg.norm(corners - np.roll(corners, -1, axis=1), axis=2).max(axis=1)  # (T,) longest edge
    steps = np.maximum(np.ceil(edges / spacing_mm - 1e-9), 1).astype(np.int64)
    vertex_normals = np.zeros_like(vertices)
    np.add.at(vertex_normals, triangles.ravel(), np.repeat(normals, 3, axis=0))
    vertex_normals /= np.maximum(np.linalg.norm(vertex_normals, axis=1, keepdims=True), 1e-300)
    used = np.unique(triangles)
    points, point_normals = [vertices[used]], [vertex_normals[used]]
    for n in np.unique(steps[steps > 1]):
        chosen = np.flatnonzero(steps == n)
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = (i + j <= n) & ~(((i == 0) | (i == n)) & (j == 0)) & ~((i == 0) & (j == n))
        u, v = i[keep] / n, j[keep] / n                                    # lattice without the corners
        a = corners[chosen, 0]
        lattice = (a[:, None, :] + u[None, :, None] * (corners[chosen, 1] - a)[:, None, :]
                   + v[None, :, None] * (corners[chosen, 2] - a)[:, None, :])
        points.append(lattice.reshape(-1, 3))
        point_normals.append(np.repeat(normals[chosen], len(u), axis=0))
    cover = float((edges / steps).max() / _SQRT3) if len(edges) else 0.0
    return SurfaceSamples(points=np.concatenate(points), normals=np.concatenate(point_normals), cover_mm=cover)


def _spread_bits(values: np.ndarray) -> np.ndarray:
    """Each 10-bit integer's bits moved to every third position (the Morton interleave)."""
    x = values.astype(np.uint64) & np.uint64(0x3FF)
    for shift, mask in ((16, 0x30000FF), (8, 0x300F00F), (4, 0x30C30C3), (2, 0x9249249)):
        x = (x | (x << np.uint64(shift))) & np.uint64(mask)
    return x


@dataclass
class BallTree:
    """A hierarchy of balls and boxes over surface samples (module doc). Node arrays, one row per
    node: ``centre`` (M, 3) mm (the middle of the samples' box), ``half`` (M, 3) mm (the box's half
    sizes plus the cover), ``radius`` (M,) mm (the farthest sample from the centre plus the
    cover), ``first_child`` (M,) and ``n_children`` (M,) into the same arrays (0 children: a leaf),
    ``extreme`` (M, 6) the node's samples lowest and highest along x, y and z (-x, +x, -y, +y, -z,
    +z). Node 0 is the root. ``points``/``normals`` are the samples in tree order; ``cover_mm``
    as in SurfaceSamples."""

    centre: np.ndarray
    half: np.ndarray
    radius: np.ndarray
    first_child: np.ndarray
    n_children: np.ndarray
    extreme: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    cover_mm: float

    def __len__(self) -> int:
        return len(self.radius)

    def inflate(self, mm: float) -> None:
        """Grow every node's box and ball by ``mm`` (the surface may lie that much farther out)."""
        self.half += mm
        self.radius += mm
        self.cover_mm += mm

    def children(self, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(children, parent position): every child of each of ``nodes`` and the index into
        ``nodes`` of its parent, parents in order."""
        return children_of(self.first_child, self.n_children, nodes)


def children_of(first_child: np.ndarray, n_children: np.ndarray, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(children, parent position) of ``nodes`` in a tree given by its child links."""
    counts = n_children[nodes]
    parent = np.repeat(np.arange(len(nodes)), counts)
    start = np.repeat(first_child[nodes] - np.cumsum(counts) + counts, counts)
    return start + np.arange(len(parent)), parent


def _segment_extremes(values: np.ndarray, starts: np.ndarray, member: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index of the lowest and of the highest value in each segment (sorted array, segments at
    ``starts``; ``member`` gives each element's segment)."""
    index = np.arange(len(values))
    big = len(values)
    low = np.minimum.reduceat(np.where(values == np.minimum.reduceat(values, starts)[member], index, big), starts)
    high = np.minimum.reduceat(np.where(values == np.maximum.reduceat(values, starts)[member], index, big), starts)
    return low, high


def build_tree(samples: SurfaceSamples) -> BallTree:
    """The ball tree of ``samples`` (module doc)."""
    points = np.asarray(samples.points, dtype=float)
    low = points.min(axis=0)
    side = max(float((points.max(axis=0) - low).max()), 1e-9)
    cells = np.minimum((points - low) / side * (1 << _BITS), (1 << _BITS) - 1).astype(np.int64)
    codes = _spread_bits(cells[:, 0]) | (_spread_bits(cells[:, 1]) << np.uint64(1)) | (
        _spread_bits(cells[:, 2]) << np.uint64(2))
    order = np.argsort(codes, kind="stable")
    points, normals, codes = points[order], samples.normals[order], codes[order]
    levels = []
    for level in range(_BITS + 1):
        key = codes >> np.uint64(3 * (_BITS - level))
        starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        levels.append(starts)
    return _link_levels(levels, points, normals, samples.cover_mm)


def _link_levels(levels: list, points: np.ndarray, normals: np.ndarray, cover: float) -> BallTree:
    """Nodes of every level with boxes, balls, extreme samples and child links, chains of one
    child (which holds the same samples) skipped."""
    n = len(points)
    offsets = np.cumsum([0] + [len(s) for s in levels])
    columns = {name: [] for name in ("centre", "half", "radius", "first", "count", "extreme")}
    for depth, starts in enumerate(levels):
        ends = np.r_[starts[1:], n]
        low, high = np.minimum.reduceat(points, starts), np.maximum.reduceat(points, starts)
        centre = 0.5 * (low + high)
        member = np.repeat(np.arange(len(starts)), ends - starts)
        columns["radius"].append(np.maximum.reduceat(np.linalg.norm(points - centre[member], axis=1), starts) + cover)
        columns["centre"].append(centre)
        columns["half"].append(0.5 * (high - low) + cover)
        columns["extreme"].append(np.column_stack([i for axis in range(3)
                                                   for i in _segment_extremes(points[:, axis], starts, member)]))
        if depth + 1 < len(levels):
            below = levels[depth + 1]
            columns["first"].append(np.searchsorted(below, starts) + offsets[depth + 1])
            columns["count"].append(np.searchsorted(below, ends) - np.searchsorted(below, starts))
        else:
            columns["first"].append(np.zeros(len(starts), dtype=np.int64))
            columns["count"].append(np.zeros(len(starts), dtype=np.int64))
    first, count = np.concatenate(columns["first"]), np.concatenate(columns["count"])
    # A node whose one child holds the same samples points past it (bottom up: chains collapse).
    for depth in range(len(levels) - 2, -1, -1):
        nodes = np.arange(offsets[depth], offsets[depth + 1])
        single = nodes[count[nodes] == 1]
        child = first[single]
        first[single], count[single] = first[child], count[child]
    return BallTree(centre=np.concatenate(columns["centre"]), half=np.concatenate(columns["half"]),
                    radius=np.concatenate(columns["radius"]), first_child=first, n_children=count,
                    extreme=np.concatenate(columns["extreme"]), points=points, normals=normals, cover_mm=cover)


def sample_spacing_mm(vertices: np.ndarray, triangles: np.ndarray) -> float:
    """``SAMPLE_SPACING_MM``, or coarser so that a mesh of this area gets at most ``MAX_SAMPLES``
    (a lattice at spacing s has about 2.3 samples per s^2 of area)."""
    corners = np.asarray(vertices, dtype=float)[np.asarray(triangles)]
    area = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1).sum()
    return max(SAMPLE_SPACING_MM, float(np.sqrt(2.3 * area / MAX_SAMPLES)))


def mesh_tree(vertices: np.ndarray, triangles: np.ndarray, spacing_mm: float) -> BallTree:
    """``build_tree(sample_surface(...))``."""
    return build_tree(sample_surface(vertices, triangles, spacing_mm))
