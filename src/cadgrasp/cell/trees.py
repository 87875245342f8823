"""Ball trees over a mesh's surface: what the cell's distance bounds walk for meshes (``bounds.py``).

A mesh's surface is sampled so that every point of it lies within ``cover_mm`` of a sample: its
triangles are split in halves across their longest edges until no edge is longer than the
spacing, the corners are the samples (a point of a triangle lies within its longest edge /
sqrt(3) of a corner), and of the samples in one cube a third of the spacing wide the first is
kept (the others lie within the cube's diagonal of it). The samples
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
MAX_SAMPLES = 150_000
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
    """Samples of a triangle mesh (``vertices`` (V, 3) mm, ``triangles`` (T, 3) int) at most about
    ``spacing_mm`` apart (module doc): the mesh's corners; along the longest edge of a triangle
    thinner than half the spacing (every point of it lies within its height of that edge); and the
    new corners of the other triangles split in halves across their longest edges, until each is
    short or thin."""
    vertices = np.asarray(vertices, dtype=float)
    triangles = np.asarray(triangles, dtype=np.int64)
    corners = vertices[triangles]                                          # (T, 3, 3)
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    vertex_normals = np.zeros_like(vertices)
    np.add.at(vertex_normals, triangles.ravel(), np.repeat(normals, 3, axis=0))
    vertex_normals /= np.maximum(np.linalg.norm(vertex_normals, axis=1, keepdims=True), 1e-300)
    used = np.unique(triangles)
    points, point_normals, covers = [vertices[used]], [vertex_normals[used]], [0.0]
    while len(corners):
        edges = np.linalg.norm(corners - np.roll(corners, -1, axis=1), axis=2)      # edge k: corner k to k + 1
        k = np.argmax(edges, axis=1)
        rows = np.arange(len(k))
        a, b, c = corners[rows, k], corners[rows, (k + 1) % 3], corners[rows, (k + 2) % 3]
        length = edges[rows, k]
        area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
        height = area2 / np.maximum(length, 1e-300)
        short = length <= spacing_mm
        thin = ~short & (height <= 0.5 * spacing_mm)
        if short.any():
            covers.append(float(length[short].max() / _SQRT3))
        if thin.any():
            line, cover = _along_edges(a[thin], b[thin], height[thin], spacing_mm)
            points.append(line)
            point_normals.append(np.repeat(normals[thin], np.ceil(length[thin] / spacing_mm).astype(np.int64) - 1,
                                           axis=0))
            covers.append(cover)
        split = ~short & ~thin
        a, b, c, normal = a[split], b[split], c[split], normals[split]
        middle = 0.5 * (a + b)
        points.append(middle)
        point_normals.append(normal)
        corners = np.concatenate([np.stack([a, middle, c], axis=1), np.stack([middle, b, c], axis=1)])
        normals = np.concatenate([normal, normal])
    points, point_normals = _one_per_cell(np.concatenate(points), np.concatenate(point_normals), spacing_mm / 3.0)
    # A dropped sample lies in the cell of the one kept: within the cell's diagonal of it.
    return SurfaceSamples(points=points, normals=point_normals, cover_mm=max(covers) + _SQRT3 * spacing_mm / 3.0)


def _along_edges(a: np.ndarray, b: np.ndarray, height: np.ndarray, spacing_mm: float) -> tuple[np.ndarray, float]:
    """(points, cover): samples dividing each edge a-b (n, 3) into pieces at most ``spacing_mm``
    long (its ends are samples already), and how far a point of the thin triangles on them, at
    most ``height`` (n,) from the edge, can be from the nearest."""
    pieces = np.ceil(np.linalg.norm(b - a, axis=1) / spacing_mm).astype(np.int64)
    inner = pieces - 1
    edge = np.repeat(np.arange(len(a)), inner)
    step = np.arange(len(edge)) - np.repeat(np.cumsum(inner) - inner, inner) + 1
    fraction = step / pieces[edge]
    points = a[edge] + fraction[:, None] * (b - a)[edge]
    half_piece = 0.5 * np.linalg.norm(b - a, axis=1) / pieces
    return points, float(np.sqrt(height ** 2 + half_piece ** 2).max())


def _one_per_cell(points: np.ndarray, normals: np.ndarray, cell_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """The first sample in each cube of ``cell_mm``: neighbouring long thin triangles sample the
    same strips of surface many times over."""
    cells = np.floor((points - points.min(axis=0)) / cell_mm).astype(np.int64)
    key = (cells[:, 0] << 42) | (cells[:, 1] << 21) | cells[:, 2]
    _, first = np.unique(key, return_index=True)
    first.sort()
    return points[first], normals[first]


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


def _first_of_segments(values: np.ndarray, starts: np.ndarray, member: np.ndarray, best: np.ndarray) -> np.ndarray:
    """Per segment, the position of the first element equal to the segment's ``best`` value."""
    index = np.where(values == best[member], np.arange(len(values)), len(values))
    return np.minimum.reduceat(index, starts)


def build_tree(samples: SurfaceSamples) -> BallTree:
    """The ball tree of ``samples`` (module doc): the samples sorted along a Morton curve fine
    enough that a cell holds a sample or two, each level of nodes made from the one below."""
    points = np.asarray(samples.points, dtype=float)
    low = points.min(axis=0)
    side = max(float((points.max(axis=0) - low).max()), 1e-9)
    finest = max(samples.cover_mm, 1e-3)          # cells about the samples' spacing / sqrt(3)
    bits = int(np.clip(np.ceil(np.log2(side / finest)), 1, _BITS))
    cells = np.minimum((points - low) / side * (1 << bits), (1 << bits) - 1).astype(np.int64)
    codes = _spread_bits(cells[:, 0]) | (_spread_bits(cells[:, 1]) << np.uint64(1)) | (
        _spread_bits(cells[:, 2]) << np.uint64(2))
    order = np.argsort(codes, kind="stable")
    points, normals, codes = points[order], samples.normals[order], codes[order]
    return _link_levels(_levels(points, codes, bits, samples.cover_mm), points, normals, samples.cover_mm)


def _levels(points: np.ndarray, codes: np.ndarray, bits: int, cover: float) -> list:
    """Nodes per level, finest first: dicts of ``start`` (first sample), ``centre``, ``half``,
    ``radius``, ``extreme`` (M, 6) and, but for the finest, ``first``/``count`` of its children
    in the level below (local indices)."""
    starts = np.flatnonzero(np.r_[True, codes[1:] != codes[:-1]])
    member = np.repeat(np.arange(len(starts)), np.diff(np.r_[starts, len(points)]))
    low, high = np.minimum.reduceat(points, starts), np.maximum.reduceat(points, starts)
    centre = 0.5 * (low + high)
    radius = np.maximum.reduceat(np.linalg.norm(points - centre[member], axis=1), starts) + cover
    # A leaf holds a sample or two: its first stands for every side.
    level = {"start": starts, "low": low, "high": high, "centre": centre, "radius": radius,
             "extreme": np.repeat(starts[:, None], 6, axis=1), "key": codes[starts]}
    levels = [level]
    for _ in range(bits):
        below = levels[-1]
        key = below["key"] >> np.uint64(3)
        first = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        count = np.diff(np.r_[first, len(key)])
        member = np.repeat(np.arange(len(first)), count)
        low, high = np.minimum.reduceat(below["low"], first), np.maximum.reduceat(below["high"], first)
        centre = 0.5 * (low + high)
        reach = np.linalg.norm(below["centre"] - centre[member], axis=1) + below["radius"]
        extreme = np.empty((len(first), 6), dtype=np.int64)
        for axis in range(3):
            for side, pick in ((0, np.minimum), (1, np.maximum)):
                candidates = below["extreme"][:, 2 * axis + side]
                value = points[candidates, axis]
                at = _first_of_segments(value, first, member, pick.reduceat(value, first))
                extreme[:, 2 * axis + side] = candidates[at]
        levels.append({"start": below["start"][first], "low": low, "high": high, "centre": centre,
                       "radius": np.maximum.reduceat(reach, first), "extreme": extreme, "key": key[first],
                       "first": first, "count": count})
        if len(first) == 1:
            break
    return levels[::-1]


def _link_levels(levels: list, points: np.ndarray, normals: np.ndarray, cover: float) -> BallTree:
    """The levels (root first) as one node array with child links, chains of one child (which
    holds the same samples) skipped."""
    offsets = np.cumsum([0] + [len(level["start"]) for level in levels])
    firsts, counts = [], []
    for depth, level in enumerate(levels):
        if depth + 1 < len(levels):
            firsts.append(level["first"] + offsets[depth + 1])
            counts.append(level["count"])
        else:
            firsts.append(np.zeros(len(level["start"]), dtype=np.int64))
            counts.append(np.zeros(len(level["start"]), dtype=np.int64))
    first, count = np.concatenate(firsts), np.concatenate(counts)
    for depth in range(len(levels) - 2, -1, -1):
        nodes = np.arange(offsets[depth], offsets[depth + 1])
        single = nodes[count[nodes] == 1]
        child = first[single]
        first[single], count[single] = first[child], count[child]
    half = np.concatenate([0.5 * (level["high"] - level["low"]) for level in levels]) + cover
    return BallTree(centre=np.concatenate([level["centre"] for level in levels]), half=half,
                    radius=np.concatenate([level["radius"] for level in levels]), first_child=first,
                    n_children=count, extreme=np.concatenate([level["extreme"] for level in levels]),
                    points=points, normals=normals, cover_mm=cover)


def sample_spacing_mm(vertices: np.ndarray, triangles: np.ndarray) -> float:
    """``SAMPLE_SPACING_MM``, or coarser so that a mesh of this area gets at most about
    ``MAX_SAMPLES`` (split triangles at spacing s leave about 2.3 samples per s^2 of area)."""
    corners = np.asarray(vertices, dtype=float)[np.asarray(triangles)]
    area = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1).sum()
    return max(SAMPLE_SPACING_MM, float(np.sqrt(2.3 * area / MAX_SAMPLES)))


def mesh_tree(vertices: np.ndarray, triangles: np.ndarray, spacing_mm: float) -> BallTree:
    """``build_tree(sample_surface(...))``."""
    return build_tree(sample_surface(vertices, triangles, spacing_mm))
