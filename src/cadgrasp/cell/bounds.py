"""Lower bounds on the gap (mm) between moving shapes and the cell's obstacles, by branch and bound.

Every shape is covered by boxes that shrink as they are split: a tool's swept prism by boxes of its
own frame (split in halves along their long sides), a mesh by its tree of sample boxes and balls
(``trees.py``). A straight motion (the tool or the held part moving by ``sweep`` over t in [0, 1])
adds a time interval to each box, split in halves too. For each box over its interval:

* ``lb`` bounds the gap of everything it stands for from below: the better of the ball bound (the
  signed distance at the centre, mid-interval, less the ball's radius and half the motion) and the
  separating-axis gaps along the other shape's axes, with the box's exact reach along each;
* ``ub`` bounds the smallest gap from above by the gap of one real point of the shape at one real
  time: the box's corner (or the node's extreme sample) toward the obstacle, at the end of the
  interval that moves toward it; else the centre's distance plus the radius.

Each owner (a grasp's tool piece, or a held part's motion) keeps its smallest ``ub``, U. A box is
settled, its ``lb`` kept, when it cannot lower the answer by more than the tolerance
(``lb >= U - max(TOL_MM, slack, TOL_SHARE (U - fail_below))``, where a query's ``slack_mm`` is
the sample cover of its trees: their leaves cannot bound closer than that), when it is farther than ``cap`` (gaps above the cap are
reported as the cap), when its owner already has a real point closer than ``fail_below`` (the owner
is refused whatever the rest) or when it is too small to split. The owner's answer is the smallest
settled ``lb``: never above the true gap and at most the tolerance plus the last boxes' size below
it. All owners advance together, one level of splitting per round, in arrays.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cadgrasp.cell.fields import Solids, box_gaps, polygon_prism_distance, round_prism_distance, support
from cadgrasp.cell.trees import BallTree, children_of

#: Settling tolerance: absolute (mm), and as a share of how far the owner's best upper bound lies
#: above the gap that decides (``fail_below``): exact where the verdict turns, coarser far from it.
TOL_MM = 0.25
TOL_SHARE = 0.25
#: A tool box or a time step whose ball is this small (mm) is not split further.
LEAF_MM = 0.25
#: (8, 3) the signs of a box's eight children.
_SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)


def _take(items: dict, index) -> dict:
    return {key: value[index] for key, value in items.items()}


def _concat(parts: list) -> dict | None:
    parts = [p for p in parts if p is not None and len(p["owner"])]
    if not parts:
        return None
    if len(parts) == 1:
        return parts[0]
    items = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
    return _take(items, np.argsort(items["owner"], kind="stable"))


def _halve_time(items: dict) -> dict | None:
    """Each item twice, over the first and the second half of its time interval."""
    if len(items["owner"]) == 0:
        return None
    middle = 0.5 * (items["t0"] + items["t1"])
    first, second = dict(items), dict(items)
    first["t1"], second["t0"] = middle, middle
    return _concat([first, second])


def _toward(t0: np.ndarray, t1: np.ndarray, approaching: np.ndarray) -> np.ndarray:
    """The end of each time interval where the motion has brought the shapes closest."""
    return np.where(approaching, t1, t0)


def candidate_lists(low: np.ndarray, high: np.ndarray, other_low: np.ndarray, other_high: np.ndarray,
                    margin: float, allowed: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(indptr (n + 1,), indices): for each of n boxes (``low``, ``high`` (n, 3) mm) the others whose
    boxes come within ``margin`` of it (and are ``allowed`` (m,) bool), as compressed rows."""
    near = ((low[:, None, :] - margin <= other_high[None]) & (high[:, None, :] + margin >= other_low[None])).all(axis=2)
    if allowed is not None:
        near &= allowed[None]
    rows, columns = np.nonzero(near)
    return np.r_[0, np.cumsum(np.bincount(rows, minlength=len(low)))], columns


def expand_pairs(owner: np.ndarray, indptr: np.ndarray, indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(item, other) for every item and every candidate of its owner, items in order."""
    counts = indptr[owner + 1] - indptr[owner]
    item = np.repeat(np.arange(len(owner)), counts)
    start = np.repeat(indptr[owner] - np.cumsum(counts) + counts, counts)
    return item, indices[start + np.arange(len(item))]


def segment_min(values: np.ndarray, item: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(smallest value per item (inf for none), index into ``values`` of it (-1 for none)) for values
    grouped by ``item`` (ascending)."""
    low = np.full(n, np.inf)
    where = np.full(n, -1, dtype=np.int64)
    if len(values) == 0:
        return low, where
    starts = np.flatnonzero(np.r_[True, item[1:] != item[:-1]])
    low[item[starts]] = np.minimum.reduceat(values, starts)
    index = np.arange(len(values))
    first = np.where(values == low[item], index, len(values))
    where[item[starts]] = np.minimum.reduceat(first, starts)
    return low, where


@dataclass
class Outcome:
    """Per owner: ``gap_mm`` (n,) the lower bound (at most the cap), ``upper_mm`` (n,) the gap of
    the closest real point found (an upper bound; inf when none was); ``witness`` the settled item
    with the smallest bound (a dict of its fields, one row per owner; rows of owners without any
    item are -1), when asked for."""

    gap_mm: np.ndarray
    upper_mm: np.ndarray
    witness: dict | None = None


def minimise(query, n_owners: int, cap: float, fail_below: float = -np.inf, witness: bool = False) -> Outcome:
    """Run ``query`` (module doc) to its answer for each of ``n_owners`` owners."""
    best = np.full(n_owners, float(cap))
    upper = np.full(n_owners, np.inf)
    floor = max(fail_below, 0.0) if np.isfinite(fail_below) else 0.0
    items = query.roots()
    settled = []
    while items is not None and len(items["owner"]):
        lb, ub, keep = query.bounds(items)
        if keep is not None:
            items, lb, ub = _take(items, keep), lb[keep], ub[keep]
        owner = items["owner"]
        np.minimum.at(upper, owner, ub)
        u = np.minimum(upper[owner], cap)
        tolerance = np.maximum(max(TOL_MM, getattr(query, "slack_mm", 0.0)), TOL_SHARE * (u - floor))
        done = ((lb >= cap) | (lb >= u - tolerance) | (upper[owner] < fail_below)
                | ~query.splittable(items))
        np.minimum.at(best, owner[done], lb[done])
        if witness and done.any():
            settled.append({**_take(items, done), "lb": lb[done]})
        items = query.split(_take(items, ~done)) if not done.all() else None
    gap = np.minimum(best, np.minimum(upper, cap))
    return Outcome(gap_mm=gap, upper_mm=upper, witness=_best_rows(settled, n_owners) if witness else None)


def _best_rows(settled: list, n_owners: int) -> dict:
    if not settled:
        return {"owner": np.full(n_owners, -1)}
    rows = {key: np.concatenate([s[key] for s in settled]) for key in settled[0]}
    order = np.lexsort((rows["lb"], rows["owner"]))
    owner = rows["owner"][order]
    first = order[np.r_[True, owner[1:] != owner[:-1]]]
    out = {}
    for key, value in rows.items():
        column = np.full((n_owners,) + value.shape[1:], -1, dtype=value.dtype)
        column[rows["owner"][first]] = value[first]
        out[key] = column
    return out


def extreme_samples(tree: BallTree, nodes: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """(N,) sample index: of each node's extreme samples, the one farthest along ``direction``
    (N, 3) in the tree's frame (judged along the direction's largest component)."""
    axis = np.argmax(np.abs(direction), axis=1)
    column = 2 * axis + (direction[np.arange(len(axis)), axis] > 0)
    return tree.extreme[nodes, column]


@dataclass
class Prisms:
    """Swept prisms, one per owner, in their tool frames: ``rotation`` (n, 3, 3) (columns: tool
    axes in the scene), ``origin`` (n, 3) mm (the tool frame's origin in the scene), ``sweep``
    (n, 3) mm (a straight motion of the whole prism over t in [0, 1], scene frame), ``radius`` (n,)
    mm (NaN: the prism is a polygon), ``outline`` (n, E, 2) mm (corners counter-clockwise; unused
    for round prisms), ``z_low``, ``z_high`` (n,) mm."""

    rotation: np.ndarray
    origin: np.ndarray
    sweep: np.ndarray
    radius: np.ndarray
    outline: np.ndarray
    z_low: np.ndarray
    z_high: np.ndarray

    def __len__(self) -> int:
        return len(self.origin)

    def local_distance(self, local: np.ndarray, owner: np.ndarray) -> np.ndarray:
        """(N,) mm: signed distance of tool-frame points ``local`` (N, 3) to prism ``owner`` (N,)."""
        out = np.empty(len(local))
        radius = self.radius[owner]
        round_ = np.isfinite(radius)
        if round_.any():
            o = owner[round_]
            out[round_] = round_prism_distance(local[round_], radius[round_], self.z_low[o], self.z_high[o])
        if (~round_).any():
            o = owner[~round_]
            out[~round_] = polygon_prism_distance(local[~round_], self.outline[o], self.z_low[o], self.z_high[o])
        return out

    def to_scene(self, local: np.ndarray, owner: np.ndarray, t: np.ndarray) -> np.ndarray:
        r = self.rotation[owner]
        return np.einsum("nij,nj->ni", r, local) + self.origin[owner] + t[:, None] * self.sweep[owner]

    def to_local(self, points: np.ndarray, owner: np.ndarray, t: np.ndarray) -> np.ndarray:
        rel = points - self.origin[owner] - t[:, None] * self.sweep[owner]
        return np.einsum("nji,nj->ni", self.rotation[owner], rel)

    def boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """(n, 3), (n, 3) mm: each prism's bounding box in its tool frame (centre, half sizes)."""
        round_ = np.isfinite(self.radius)
        r = np.nan_to_num(self.radius)[:, None]
        low = np.column_stack([np.where(round_[:, None], -r, self.outline.min(axis=1)), self.z_low])
        high = np.column_stack([np.where(round_[:, None], r, self.outline.max(axis=1)), self.z_high])
        return 0.5 * (low + high), 0.5 * (high - low)

    def edge_normals(self, owner: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, E, 2) outward unit normals of the owners' outline edges and (N, E) their offsets
        (the outline is where ``normal . xy <= offset`` for every edge)."""
        a = self.outline[owner]
        edge = np.roll(a, -1, axis=1) - a
        normal = np.stack([edge[..., 1], -edge[..., 0]], axis=-1)
        normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-300)
        return normal, np.einsum("nei,nei->ne", normal, a)


def _split_boxes(items: dict) -> dict:
    """Each box into halves along every side at least half its longest (2, 4 or 8 children)."""
    half = items["half"]
    axes = half >= 0.5 * half.max(axis=1, keepdims=True)                       # (N, 3)
    keep = ((_SIGNS[None] > 0) | axes[:, None, :]).all(axis=2)                 # (N, 8)
    offsets = _SIGNS[None] * (0.5 * half * axes)[:, None, :]                   # (N, 8, 3)
    parent, child = np.nonzero(keep)
    out = _take(items, parent)
    out["centre"] = items["centre"][parent] + offsets[parent, child]
    out["half"] = np.where(axes[parent], 0.5 * half[parent], half[parent])
    return out


class ToolVsSolids:
    """The gap between each owner's swept prism and the analytic solids (``enabled``: which), each
    box tested against the solids whose bounds come within ``cap`` of its owner's."""

    def __init__(self, prisms: Prisms, solids: Solids, cap: float, enabled: np.ndarray | None = None):
        self.prisms, self.solids = prisms, solids
        centre, half = prisms.boxes()
        owners = np.arange(len(prisms))
        middle = prisms.to_scene(centre, owners, np.full(len(prisms), 0.5))
        reach = np.einsum("nij,nj->ni", np.abs(prisms.rotation), half) + 0.5 * np.abs(prisms.sweep)
        solid_low, solid_high = solids.bounds()
        self.indptr, self.indices = candidate_lists(middle - reach, middle + reach, solid_low, solid_high, cap, enabled)

    def roots(self) -> dict:
        centre, half = self.prisms.boxes()
        n = len(self.prisms)
        owner = np.arange(n)
        near = self.indptr[owner + 1] > self.indptr[owner]           # owners with no solid near settle at the cap
        return _take({"owner": owner, "centre": centre, "half": half, "t0": np.zeros(n), "t1": np.ones(n)}, near)

    def _radii(self, items):
        spatial = np.linalg.norm(items["half"], axis=1)
        temporal = 0.5 * (items["t1"] - items["t0"]) * np.linalg.norm(self.prisms.sweep[items["owner"]], axis=1)
        return spatial, temporal

    def bounds(self, items):
        owner, centre, half = items["owner"], items["centre"], items["half"]
        n = len(owner)
        spatial, _ = self._radii(items)
        keep = self.prisms.local_distance(centre, owner) <= spatial           # the box meets the prism
        rotation, sweep = self.prisms.rotation[owner], self.prisms.sweep[owner]
        x = self.prisms.to_scene(centre, owner, 0.5 * (items["t0"] + items["t1"]))
        item, solid = expand_pairs(owner, self.indptr, self.indices)
        motion = sweep * (items["t1"] - items["t0"])[:, None]
        lower, at_centre = self.solids.pair_bounds(x[item], rotation[item], half[item], motion[item], spatial[item],
                                                   solid)
        lb, best = segment_min(lower, item, n)
        nearest = solid[best]
        away = self.solids.gradient(x, nearest)                                # grows away from the solid
        when = _toward(items["t0"], items["t1"], np.einsum("ni,ni->n", away, sweep) < 0)
        # Two real points that lie near the solid: the corner facing it, and the box's point nearest
        # to the solid's point nearest the centre (an edge passing over an edge).
        unit = away / np.maximum(np.linalg.norm(away, axis=1, keepdims=True), 1e-300)
        foot = x - at_centre[best][:, None] * unit
        reach = np.einsum("nji,nj->ni", rotation, foot - x)
        ub = at_centre[best] + spatial
        for local in (centre - half * np.sign(np.einsum("nji,nj->ni", rotation, away)),
                      centre + np.clip(reach, -half, half)):
            real = self.prisms.local_distance(local, owner) <= 1e-9
            gap = self.solids.distance_to(self.prisms.to_scene(local, owner, when), nearest)
            ub = np.where(real, np.minimum(ub, gap), ub)
        return lb, ub, keep

    def splittable(self, items):
        spatial, temporal = self._radii(items)
        return (spatial > LEAF_MM) | (temporal > LEAF_MM)

    def split(self, items):
        spatial, temporal = self._radii(items)
        in_time = temporal > spatial
        return _concat([_halve_time(_take(items, in_time)), _split_boxes(_take(items, ~in_time))])


@dataclass
class Forest:
    """Ball trees side by side in one ``tree`` (node and sample ids of tree k offset by those
    before it), each in its own frame and placed in the scene by ``rotation`` (k, 3, 3) and
    ``shift`` (k, 3) mm: what the cell's meshes are. ``of_node`` (M,) which tree each node is of;
    ``roots`` (k,) node ids; ``centre`` (M, 3) the nodes' centres, ``points`` and ``normals`` the
    samples, in the scene."""

    tree: BallTree
    of_node: np.ndarray
    roots: np.ndarray
    rotation: np.ndarray
    shift: np.ndarray
    centre: np.ndarray
    points: np.ndarray
    normals: np.ndarray

    @classmethod
    def of(cls, trees: list, poses: list) -> "Forest":
        """The trees, each placed by its (4, 4) pose (tree frame -> scene)."""
        if not trees:
            z3, z = np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
            empty = BallTree(z3, z3, np.zeros(0), z, z, np.zeros((0, 6), dtype=np.int64), z3, z3, 0.0)
            return cls(tree=empty, of_node=z, roots=z, rotation=np.zeros((0, 3, 3)), shift=z3, centre=z3, points=z3,
                       normals=z3)
        nodes = np.cumsum([0] + [len(t) for t in trees])
        samples = np.cumsum([0] + [len(t.points) for t in trees])
        joined = BallTree(
            centre=np.concatenate([t.centre for t in trees]), half=np.concatenate([t.half for t in trees]),
            radius=np.concatenate([t.radius for t in trees]),
            first_child=np.concatenate([t.first_child + nodes[k] for k, t in enumerate(trees)]),
            n_children=np.concatenate([t.n_children for t in trees]),
            extreme=np.concatenate([t.extreme + samples[k] for k, t in enumerate(trees)]),
            points=np.concatenate([t.points for t in trees]), normals=np.concatenate([t.normals for t in trees]),
            cover_mm=max(t.cover_mm for t in trees))
        rotation = np.array([np.asarray(p, dtype=float)[:3, :3] for p in poses])
        shift = np.array([np.asarray(p, dtype=float)[:3, 3] for p in poses])
        of_node = np.repeat(np.arange(len(trees)), np.diff(nodes))
        of_sample = np.repeat(np.arange(len(trees)), np.diff(samples))

        def place(local, owner):
            return np.einsum("nij,nj->ni", rotation[owner], local) + shift[owner]

        return cls(tree=joined, of_node=of_node, roots=nodes[:-1].copy(), rotation=rotation, shift=shift,
                   centre=place(joined.centre, of_node), points=place(joined.points, of_sample),
                   normals=np.einsum("nij,nj->ni", rotation[of_sample], joined.normals))

    def axes(self, nodes: np.ndarray) -> np.ndarray:
        """(N, 3, 3) the nodes' box axes (columns) in the scene."""
        return self.rotation[self.of_node[nodes]]

    def extreme(self, nodes: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """(N,) sample ids: ``extreme_samples`` of each node along a scene ``direction`` (N, 3)."""
        local = np.einsum("nji,nj->ni", self.axes(nodes), direction)
        return extreme_samples(self.tree, nodes, local)


def _split_nodes(items: dict, tree: BallTree, key: str) -> dict | None:
    """Each item once per child of its ``key`` node."""
    if len(items["owner"]) == 0:
        return None
    child, parent = children_of(tree.first_child, tree.n_children, items[key])
    out = _take(items, parent)
    out[key] = child
    return out


def _time_leaf(query) -> float:
    """A time step is not split once the motion over it is within half the query's slack: its
    trees' leaves cannot bound closer than that anyway."""
    return max(LEAF_MM, 0.5 * query.slack_mm)


def _near_trees(forest: Forest, low: np.ndarray, high: np.ndarray, cap: float, trees) -> tuple[np.ndarray, np.ndarray]:
    """Compressed rows of the trees (of ``trees``; None: all) whose root boxes come within ``cap``
    of each owner's box (``low``, ``high`` (n, 3) mm)."""
    roots = forest.roots
    allowed = None
    if trees is not None:
        allowed = np.zeros(len(roots), dtype=bool)
        allowed[np.asarray(trees, dtype=np.int64)] = True
    centre = forest.centre[roots]
    reach = np.einsum("nij,nj->ni", np.abs(forest.axes(roots)), forest.tree.half[roots])
    return candidate_lists(low, high, centre - reach, centre + reach, cap, allowed)


class MeshesVsTool:
    """The gap between each owner's swept prism and the meshes' surfaces (``trees``: which), each
    owner paired with the meshes whose boxes come within ``cap`` of its own."""

    def __init__(self, prisms: Prisms, forest: Forest, cap: float, trees: np.ndarray | None = None):
        self.prisms, self.forest = prisms, forest
        self.slack_mm = forest.tree.cover_mm
        self.box_centre, self.box_half = prisms.boxes()
        owners = np.arange(len(prisms))
        middle = prisms.to_scene(self.box_centre, owners, np.full(len(prisms), 0.5))
        reach = np.einsum("nij,nj->ni", np.abs(prisms.rotation), self.box_half) + 0.5 * np.abs(prisms.sweep)
        self.indptr, self.indices = _near_trees(forest, middle - reach, middle + reach, cap, trees)

    def roots(self) -> dict:
        owner, tree = expand_pairs(np.arange(len(self.prisms)), self.indptr, self.indices)
        return {"owner": owner, "node": self.forest.roots[tree], "t0": np.zeros(len(owner)), "t1": np.ones(len(owner))}

    def _temporal(self, items):
        return 0.5 * (items["t1"] - items["t0"]) * np.linalg.norm(self.prisms.sweep[items["owner"]], axis=1)

    def _axis_gaps(self, q, owner, half, node_axes, rotation, half_motion):
        """Separating-axis gaps along the prism's axis and across it (its radius, or its edges),
        the node's box (``half``, ``node_axes``) reaching its exact way along each."""
        p = self.prisms
        axis = rotation[:, :, 2]
        reach = support(axis[:, None, :], node_axes, half)[:, 0] + np.abs(np.einsum("ni,ni->n", axis, half_motion))
        gap = np.maximum(p.z_low[owner] - q[:, 2], q[:, 2] - p.z_high[owner]) - reach
        round_ = np.isfinite(p.radius[owner])
        if round_.any():
            r = np.flatnonzero(round_)
            across = np.linalg.norm(q[r, :2], axis=1)
            unit = q[r, :2] / np.maximum(across, 1e-300)[:, None]
            direction = rotation[r, :, 0] * unit[:, :1] + rotation[r, :, 1] * unit[:, 1:]
            reach = support(direction[:, None, :], node_axes[r], half[r])[:, 0] + np.abs(
                np.einsum("ni,ni->n", direction, half_motion[r]))
            gap[r] = np.maximum(gap[r], across - p.radius[owner[r]] - reach)
        if (~round_).any():
            r = np.flatnonzero(~round_)
            normal, offset = p.edge_normals(owner[r])                                 # (n, E, 2), (n, E)
            direction = (rotation[r, None, :, 0] * normal[..., :1] + rotation[r, None, :, 1] * normal[..., 1:])
            reach = support(direction, node_axes[r], half[r]) + np.abs(np.einsum("nei,ni->ne", direction, half_motion[r]))
            gap[r] = np.maximum(gap[r], (np.einsum("nei,ni->ne", normal, q[r, :2]) - offset - reach).max(axis=1))
        return gap

    def bounds(self, items):
        owner, node = items["owner"], items["node"]
        tree, p = self.forest.tree, self.prisms
        t0, t1 = items["t0"], items["t1"]
        rotation = p.rotation[owner]
        q = p.to_local(self.forest.centre[node], owner, 0.5 * (t0 + t1))
        half_motion = 0.5 * p.sweep[owner] * (t1 - t0)[:, None]
        ball = p.local_distance(q, owner) - tree.radius[node] - np.linalg.norm(half_motion, axis=1)
        node_axes = self.forest.axes(node)
        lb = np.maximum(ball, self._axis_gaps(q, owner, tree.half[node], node_axes, rotation, half_motion))
        centre, box_half = self.box_centre[owner], self.box_half[owner]
        away = np.einsum("nij,nj->ni", rotation, q - np.clip(q, centre - box_half, centre + box_half))
        sample = self.forest.extreme(node, -away)
        when = _toward(t0, t1, np.einsum("ni,ni->n", away, p.sweep[owner]) > 0)
        ub = p.local_distance(p.to_local(self.forest.points[sample], owner, when), owner)
        return lb, ub, None

    def splittable(self, items):
        return (self.forest.tree.n_children[items["node"]] > 0) | (self._temporal(items) > _time_leaf(self))

    def split(self, items):
        tree = self.forest.tree
        leaf = tree.n_children[items["node"]] == 0
        in_time = leaf | (self._temporal(items) > tree.radius[items["node"]])
        return _concat([_halve_time(_take(items, in_time)), _split_nodes(_take(items, ~in_time), tree, "node")])


@dataclass
class Motion:
    """The held part's motions, one per owner: the part's pose (``rotation`` (3, 3), ``shift``
    (3,) mm: part frame -> scene) and ``sweep`` (n, 3) mm, the straight motion over t in [0, 1]."""

    rotation: np.ndarray
    shift: np.ndarray
    sweep: np.ndarray

    def __len__(self) -> int:
        return len(self.sweep)

    def place(self, local: np.ndarray, owner: np.ndarray, t: np.ndarray) -> np.ndarray:
        return local @ self.rotation.T + self.shift + t[:, None] * self.sweep[owner]

    def swept_box(self, part: BallTree) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) (n, 3) mm: the scene box around the part's root box over each motion."""
        n = len(self.sweep)
        middle = self.place(part.centre[:1], np.arange(n), np.full(n, 0.5))
        reach = part.half[0] @ np.abs(self.rotation).T + 0.5 * np.abs(self.sweep)
        return middle - reach, middle + reach


class PartVsSolids:
    """The gap between the moving part's surface and the analytic solids: every ``enabled`` one
    whose bounds come within ``cap`` of the part's motion, or with ``solid_of_owner`` (n,) one
    solid per owner."""

    def __init__(self, part: BallTree, motion: Motion, solids: Solids, cap: float, enabled: np.ndarray | None = None,
                 solid_of_owner: np.ndarray | None = None):
        self.part, self.motion, self.solids = part, motion, solids
        self.slack_mm = part.cover_mm
        n = len(motion)
        if solid_of_owner is not None:
            self.indptr, self.indices = np.arange(n + 1), np.asarray(solid_of_owner, dtype=np.int64)
        else:
            solid_low, solid_high = solids.bounds()
            self.indptr, self.indices = candidate_lists(*motion.swept_box(part), solid_low, solid_high, cap, enabled)
        self.solid_of_owner = solid_of_owner

    def roots(self) -> dict:
        n = len(self.motion)
        owner = np.arange(n)
        near = self.indptr[owner + 1] > self.indptr[owner]
        return _take({"owner": owner, "node": np.zeros(n, dtype=np.int64), "t0": np.zeros(n), "t1": np.ones(n)}, near)

    def _temporal(self, items):
        return 0.5 * (items["t1"] - items["t0"]) * np.linalg.norm(self.motion.sweep[items["owner"]], axis=1)

    def bounds(self, items):
        owner, node, t0, t1 = items["owner"], items["node"], items["t0"], items["t1"]
        n = len(owner)
        sweep = self.motion.sweep[owner]
        x = self.motion.place(self.part.centre[node], owner, 0.5 * (t0 + t1))
        item, solid = expand_pairs(owner, self.indptr, self.indices)
        axes = np.broadcast_to(self.motion.rotation, (len(item), 3, 3))
        lower, _ = self.solids.pair_bounds(x[item], axes, self.part.half[node][item],
                                           (sweep * (t1 - t0)[:, None])[item], self.part.radius[node][item], solid)
        lb, best = segment_min(lower, item, n)
        nearest = solid[best]
        away = self.solids.gradient(x, nearest)
        sample = extreme_samples(self.part, node, -(away @ self.motion.rotation))
        when = _toward(t0, t1, np.einsum("ni,ni->n", away, sweep) < 0)
        ub = self.solids.distance_to(self.motion.place(self.part.points[sample], owner, when), nearest)
        return lb, ub, None

    def nearest_points(self, owner: np.ndarray, node: np.ndarray, t: np.ndarray) -> np.ndarray:
        """(N, 3) scene: each node's sample nearest its owner's solid (for contact normals)."""
        x = self.motion.place(self.part.centre[node], owner, t)
        away = self.solids.gradient(x, self.solid_of_owner[owner])
        sample = extreme_samples(self.part, node, -(away @ self.motion.rotation))
        return self.motion.place(self.part.points[sample], owner, t)

    def splittable(self, items):
        return (self.part.n_children[items["node"]] > 0) | (self._temporal(items) > _time_leaf(self))

    def split(self, items):
        node = items["node"]
        in_time = (self.part.n_children[node] == 0) | (self._temporal(items) > self.part.radius[node])
        return _concat([_halve_time(_take(items, in_time)), _split_nodes(_take(items, ~in_time), self.part, "node")])


class PartVsMeshes:
    """The gap between the moving part's surface and the meshes' surfaces: every tree of ``trees``
    for every owner, or with ``tree_of_owner`` (n,) one tree per owner."""

    def __init__(self, part: BallTree, motion: Motion, forest: Forest, cap: float, trees: np.ndarray | None = None,
                 tree_of_owner: np.ndarray | None = None):
        self.part, self.motion, self.forest = part, motion, forest
        self.slack_mm = part.cover_mm + forest.tree.cover_mm
        n = len(motion)
        if tree_of_owner is not None:
            self.indptr, self.indices = np.arange(n + 1), np.asarray(tree_of_owner, dtype=np.int64)
        else:
            self.indptr, self.indices = _near_trees(forest, *motion.swept_box(part), cap, trees)

    def roots(self) -> dict:
        owner, tree = expand_pairs(np.arange(len(self.motion)), self.indptr, self.indices)
        return {"owner": owner, "a": np.zeros(len(owner), dtype=np.int64), "b": self.forest.roots[tree],
                "t0": np.zeros(len(owner)), "t1": np.ones(len(owner))}

    def _temporal(self, items):
        return 0.5 * (items["t1"] - items["t0"]) * np.linalg.norm(self.motion.sweep[items["owner"]], axis=1)

    def bounds(self, items):
        owner, a, b, t0, t1 = items["owner"], items["a"], items["b"], items["t0"], items["t1"]
        tree, rotation = self.forest.tree, self.motion.rotation
        sweep = self.motion.sweep[owner]
        half_motion = 0.5 * sweep * (t1 - t0)[:, None]
        x = self.motion.place(self.part.centre[a], owner, 0.5 * (t0 + t1))
        rel = x - self.forest.centre[b]
        ball = np.linalg.norm(rel, axis=1) - self.part.radius[a] - tree.radius[b] - np.linalg.norm(half_motion, axis=1)
        boxes = box_gaps(x, np.broadcast_to(rotation, (len(a), 3, 3)), self.part.half[a], self.forest.centre[b],
                         self.forest.axes(b), tree.half[b], half_motion)
        lb = np.maximum(ball, boxes)
        sample_a = extreme_samples(self.part, a, -(rel @ rotation))
        sample_b = self.forest.extreme(b, rel)
        when = _toward(t0, t1, np.einsum("ni,ni->n", rel, sweep) < 0)
        ub = np.linalg.norm(self.motion.place(self.part.points[sample_a], owner, when) - self.forest.points[sample_b],
                            axis=1)
        return lb, ub, None

    def nearest_normals(self, owner: np.ndarray, a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
        """(N, 3) the outward normal of each mesh node's sample nearest the part's node."""
        rel = self.motion.place(self.part.centre[a], owner, t) - self.forest.centre[b]
        return self.forest.normals[self.forest.extreme(b, rel)]

    def splittable(self, items):
        return ((self.part.n_children[items["a"]] > 0) | (self.forest.tree.n_children[items["b"]] > 0)
                | (self._temporal(items) > _time_leaf(self)))

    def split(self, items):
        a, b = items["a"], items["b"]
        tree = self.forest.tree
        ra = np.where(self.part.n_children[a] > 0, self.part.radius[a], -1.0)
        rb = np.where(tree.n_children[b] > 0, tree.radius[b], -1.0)
        temporal = self._temporal(items)
        rt = np.where(temporal > _time_leaf(self), temporal, -1.0)
        pick = np.argmax(np.stack([ra, rb, rt], axis=1), axis=1)
        return _concat([_split_nodes(_take(items, pick == 0), self.part, "a"),
                        _split_nodes(_take(items, pick == 1), tree, "b"),
                        _halve_time(_take(items, pick == 2))])
