"""A grasp document's tools and grasps as objects, best first, with rotation matrices: what the
robot exports, the PNG renderer and the HTML viewer read (the file itself is checked by
``io.grasp_file.read_grasp_file`` first)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cadgrasp.core.errors import InputError
from cadgrasp.core.frames import matrices_from_quaternions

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
    from cadgrasp.families import drawing, family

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
