"""What both viewers need: a checked grasp document, its grasps in pose form, and a lighter mesh.

The PNG renderer and the HTML viewer read the same things: the grasp file (``grasp_file.read_grasp_file``
checks it against the published schema first, so a viewer never draws half a file), each tool's grasps best first with their
rotation matrices, and the part's mesh cut down to a triangle budget.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..frames import matrices_from_quaternions


@dataclass
class Grasp:
    key: str                 # point_J in the file
    rank: int
    score: float
    position: np.ndarray     # (3,) mm
    rotation: np.ndarray     # (3, 3) columns = tool x, y, z in the part frame
    raw: dict = field(repr=False)  # the point as stored: score_parts, extras, ...
    reachable: bool = True   # from above in the resting pose drawn (always True without one)

    @property
    def approach(self) -> np.ndarray:
        return self.rotation[:, 2]


@dataclass
class ToolGrasps:
    key: str                 # tool_K in the file
    name: str
    family: str
    spec: dict               # native tool spec (sizes in mm), possibly rebuilt from the thesis block
    grasps: list             # Grasp, best first
    shape: dict | None = None  # what the viewers draw at a grasp (families.drawing); None: size unknown
    caption: str = ""          # a short description of the tool

    def top(self, k: int | None) -> list:
        return self.grasps if k is None else self.grasps[:k]


def _index(key: str) -> int:
    try:
        return int(key.rsplit("_", 1)[1])
    except (IndexError, ValueError):
        return 1 << 30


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


def rotation_from_quaternion(q) -> np.ndarray:
    """Rotation matrix of a quaternion (x, y, z, w); normalised first, as files round their numbers."""
    return matrices_from_quaternions(q)[0]


def _spec(entry: dict) -> dict:
    """The native tool spec; files without one (older or thesis-made) still give the cup width."""
    spec = entry.get("tool")
    if isinstance(spec, dict):
        return spec
    specs = entry.get("specifications") or {}
    width = specs.get("max_width")
    return {"name": entry.get("tool_name"), "type": entry.get("family"),
            **({"diameter_mm": width} if width else {})}


def tool_drawing(family_name: str, spec: dict) -> tuple[dict | None, str]:
    """The family's shape data and caption for a tool spec from a grasp file. A spec the family does
    not accept (an older file, or one rebuilt from the thesis block) is drawn as a disk of its
    width, and a family this cadgrasp does not know as nothing (None)."""
    from ..families import drawing, family

    try:
        fam = family(family_name)
        tool = fam.spec.model_validate(spec)
    except (KeyError, ValueError):  # pydantic's ValidationError is a ValueError
        width = spec.get("diameter_mm") or spec.get("width_mm")
        return (drawing.disk(float(width) / 2) if width else None), family_name
    return fam.drawing(tool), fam.caption(tool)


def tool_grasps(document: dict) -> list[ToolGrasps]:
    """Every point set of the document in file order, each tool's grasps sorted by rank."""
    out = []
    for key, entry in sorted(document["point_sets"].items(), key=lambda kv: _index(kv[0])):
        grasps = []
        for point_key, point in (entry.get("points") or {}).items():
            position = np.array([point["position"][k] for k in "xyz"], dtype=float)
            quaternion = [point["quaternion"][k] for k in "xyzw"]
            grasps.append(Grasp(key=point_key, rank=int(point["rank"]), score=float(point["score"]),
                                position=position, rotation=rotation_from_quaternion(quaternion), raw=point))
        grasps.sort(key=lambda g: (g.rank, _index(g.key)))
        spec = _spec(entry)
        shape, caption = tool_drawing(str(entry["family"]), spec)
        out.append(ToolGrasps(key=key, name=str(entry["tool_name"]), family=str(entry["family"]),
                              spec=spec, grasps=grasps, shape=shape, caption=caption))
    return out


def as_it_lies(part, sets: list[ToolGrasps], pose: dict):
    """The part and grasps moved into a resting pose's world frame (support at z = 0, +Z up), each
    grasp marked reachable or not from the pose's ``reachable`` lists: ``(part, sets)``."""
    import dataclasses

    transform = np.asarray(pose["transform"], dtype=float)
    rotation, shift = transform[:3, :3], transform[:3, 3]
    mesh = part.mesh.copy()
    mesh.apply_transform(transform)
    # Samples made in the file's frame (read_ahead) do not describe the moved part.
    moved_part = dataclasses.replace(part, mesh=mesh, centre_of_mass=rotation @ part.centre_of_mass + shift,
                                     samples_ahead={})

    def move(value):
        point = rotation @ np.array([value[k] for k in "xyz"], dtype=float) + shift
        return dict(zip("xyz", map(float, point)))

    reachable = {key: set(names) for key, names in (pose.get("reachable") or {}).items()}
    moved = []
    for tool in sets:
        grasps = []
        for g in tool.grasps:
            raw = dict(g.raw)
            for name in ("contact_a", "contact_b"):
                if isinstance(raw.get(name), dict):
                    raw[name] = move(raw[name])
            grasps.append(dataclasses.replace(g, position=rotation @ g.position + shift, rotation=rotation @ g.rotation,
                                              raw=raw, reachable=g.key in reachable.get(tool.key, ())))
        moved.append(dataclasses.replace(tool, grasps=grasps))
    return moved_part, moved


def select_tools(sets: list[ToolGrasps], names: list[str] | None) -> list[ToolGrasps]:
    """The sets named by ``--tool`` (name, case-insensitive, or tool_K key), in the order given."""
    if not names:
        return sets
    chosen = []
    for name in names:
        match = [s for s in sets if name.lower() in (s.name.lower(), s.key.lower())]
        if not match:
            known = ", ".join(s.name for s in sets)
            raise InputError(f"no tool named {name!r} in the grasp file; it has: {known}")
        chosen.extend(s for s in match if s not in chosen)
    return chosen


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
