"""What both viewers need beyond the grasps (``export.views``): warnings that a grasp file was
planned for another part, the part and grasps moved into a resting pose, and a lighter mesh."""
from __future__ import annotations

import os

import numpy as np

from cadgrasp.export.views import ToolGrasps


def mismatch_warnings(document: dict, part, grasp_path: str) -> list[str]:
    """Signs that the grasps were planned for another part. Warnings only: a renamed or moved file is
    common and harmless, and the picture itself shows a real mismatch."""
    warnings = []
    planned = os.path.basename(str(document.get("cad_file_path", "")))
    if planned and planned != os.path.basename(part.path):
        warnings.append(f"{grasp_path}: planned for {planned}, drawn on {os.path.basename(part.path)}")
    box = (document.get("meta") or {}).get("bounding_box")
    if box:
        lo = np.array([box["min"][k] for k in "xyz"])
        hi = np.array([box["max"][k] for k in "xyz"])
        low, high = part.mesh.bounds
        diagonal = float(np.linalg.norm(high - low)) or 1.0
        # 1 % of the diagonal: far above tessellation noise, far below a different part or unit.
        if max(np.abs(lo - low).max(), np.abs(hi - high).max()) > 0.01 * diagonal:
            warnings.append(f"{grasp_path}: its bounding box ({_box(lo, hi)}) differs from the part's "
                            f"({_box(low, high)}): another part, unit or version?")
    return warnings


def _box(lo, hi) -> str:
    return " x ".join(f"{v:.1f}" for v in np.asarray(hi) - np.asarray(lo)) + " mm"


def as_it_lies(part, sets: list[ToolGrasps], pose: dict):
    """The part and grasps moved into a resting pose's world frame (support at z = 0, +Z up), each
    grasp marked reachable or not from the pose's ``reachable`` lists: ``(part, sets)``. Each
    tool's grasps are in the pose's order, as the robot outputs have them: the reachable ones first,
    best first in the pose, then the others by rank (so ``--top`` shows what the pose can use)."""
    import dataclasses

    transform = np.asarray(pose["transform"], dtype=float)
    rotation, shift = transform[:3, :3], transform[:3, 3]
    mesh = part.mesh.copy()
    mesh.apply_transform(transform)
    moved_part = dataclasses.replace(part, mesh=mesh, centre_of_mass=rotation @ part.centre_of_mass + shift)

    def move(value):
        point = rotation @ np.array([value[k] for k in "xyz"], dtype=float) + shift
        return dict(zip("xyz", map(float, point)))

    order = {key: {name: i for i, name in enumerate(names)} for key, names in (pose.get("reachable") or {}).items()}
    moved = []
    for tool in sets:
        grasps = []
        reachable = order.get(tool.key, {})
        for g in tool.grasps:
            raw = dict(g.raw)
            for name in ("contact_a", "contact_b"):
                if isinstance(raw.get(name), dict):
                    raw[name] = move(raw[name])
            grasps.append(dataclasses.replace(g, position=rotation @ g.position + shift, rotation=rotation @ g.rotation,
                                              raw=raw, reachable=g.key in reachable))
        grasps.sort(key=lambda g: (not g.reachable, reachable.get(g.key, 0)))  # stable: the rest keep rank order
        moved.append(dataclasses.replace(tool, grasps=grasps))
    return moved_part, moved


def decimate(vertices: np.ndarray, faces: np.ndarray, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """At most ``max_faces`` triangles by vertex clustering: vertices snap to a grid and triangles that
    collapse are dropped. Unlike sampling faces it leaves no holes in a shaded surface, it is
    deterministic, and numpy does it in milliseconds. The grid is refined by bisection on the cell size
    so the budget is used rather than undercut."""
    vertices = np.asarray(vertices, dtype=float)
    faces = np.asarray(faces, dtype=np.int64)
    if len(faces) <= max_faces:
        return vertices, faces
    low, high = vertices.min(axis=0), vertices.max(axis=0)
    diagonal = float(np.linalg.norm(high - low)) or 1.0
    best = None
    small, large = diagonal * 1e-4, diagonal / 4  # cell sizes: too fine (over budget) .. surely under
    for _ in range(18):
        cell = np.sqrt(small * large)
        reduced = _cluster(vertices, faces, low, cell)
        if len(reduced[1]) <= max_faces:
            best, large = reduced, cell
        else:
            small = cell
        if best is not None and len(best[1]) > 0.9 * max_faces:
            break
    if best is None:  # pragma: no cover - a quarter-diagonal grid leaves a handful of triangles
        best = _cluster(vertices, faces, low, large)
    return best


def _cluster(vertices, faces, origin, cell):
    keys = np.floor((vertices - origin) / cell).astype(np.int64)
    _, label = np.unique(keys, axis=0, return_inverse=True)
    label = label.reshape(-1)
    # Each cluster is represented by the mean of its vertices: keeps flat faces flat within one cell.
    counts = np.bincount(label)
    merged = np.column_stack([np.bincount(label, weights=vertices[:, i]) for i in range(3)]) / counts[:, None]
    new_faces = label[faces]
    keep = ((new_faces[:, 0] != new_faces[:, 1]) & (new_faces[:, 1] != new_faces[:, 2])
            & (new_faces[:, 0] != new_faces[:, 2]))
    new_faces = new_faces[keep]
    # Two triangles on the same three clusters (both sides of a thin wall) are kept: they face apart.
    used = np.unique(new_faces)
    remap = np.full(len(merged), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return merged[used], remap[new_faces]
