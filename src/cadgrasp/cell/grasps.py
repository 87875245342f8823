"""What a pick reads from a grasp file, once: every tool's planned grasps as a GraspSet, and the held
part (mass, centre of mass and the ball tree of its surface, from the planned STEP file).

The part file is the grasp file's ``cad_file_path`` (as given to ``plan``: relative to the current
folder, else to the grasp file's folder, else its name beside the grasp file) unless one is given;
its bounding box must match the grasp file's, so a pick never checks the retreat of another part.
A grasp file of one solid of a multi-solid file (``plan --per-solid``) reads that solid.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from cadgrasp.cell.loads import torque_from_file_nm
from cadgrasp.cell.trees import BallTree, mesh_tree, sample_spacing_mm
from cadgrasp.core.errors import InputError
from cadgrasp.core.frames import quaternions_from_matrices
from cadgrasp.core.grasps import GraspSet
from cadgrasp.export.picks import tool_spec, topic_names
from cadgrasp.export.views import tool_grasps

#: A part file matches the grasp file when their bounding boxes agree this closely, mm.
BOX_MATCH_MM = 0.01
#: Point fields that are not per-grasp extras (the pose, the ranking, the robot targets).
_NOT_EXTRAS = {"position", "quaternion", "normal", "rank", "score", "score_parts", "max_torque", "face_id",
               "tcp", "pre_grasp", "retreat", "flange", "pre_grasp_opening_mm", "grasp_opening_mm"}


@dataclass
class ToolSet:
    """One tool of the grasp file: ``key`` (tool_K), ``name``, ``family``, ``topic`` (its ROS name
    token), ``tool`` (the ToolSpec), ``grasps`` (GraspSet, part frame, best first) with ``points``
    (point_J of each) and ``ranks`` (K,) int as in the file."""

    key: str
    name: str
    family: str
    topic: str
    tool: object
    grasps: GraspSet
    points: list
    ranks: np.ndarray


@dataclass
class HeldPart:
    """The planned part: ``path``, ``mass`` g, ``centre_of_mass`` (3,) mm, ``tree`` (its surface's
    ball tree, part frame)."""

    path: str
    mass: float
    centre_of_mass: np.ndarray
    tree: BallTree


@dataclass
class GraspFile:
    """A grasp file read for picking: ``tools`` (ToolSet, file order), the ``part``, the plan's
    ``approach_mm``/``retreat_mm`` (TCP to pre-grasp and to retreat), ``safety_factor`` and
    ``acceleration`` (m/s^2), ``min_robustness`` (the share of perturbed placements a grasp
    must pass; 0 for a file planned without it), and ``resting``: resting pose id -> (4, 4) part
    -> support frame."""

    path: str
    document: dict
    tools: list
    part: HeldPart
    approach_mm: float
    retreat_mm: float
    safety_factor: float
    acceleration: float
    min_robustness: float = 0.0
    resting: dict = field(default_factory=dict)


def _vector(value) -> list | None:
    if isinstance(value, dict) and set("xyz") <= set(value):
        return [value[k] for k in "xyz"]
    return None


def _extras(raws: list) -> dict:
    """Per-grasp arrays of the fields every point of a set has: numbers (K,) and x, y, z (K, 3)."""
    if not raws:
        return {}
    out = {}
    for key in sorted(set(raws[0]) - _NOT_EXTRAS):
        values = [raw.get(key) for raw in raws]
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            out[key] = np.asarray(values, dtype=float)
        elif all(_vector(v) is not None for v in values):
            out[key] = np.asarray([_vector(v) for v in values], dtype=float)
    return out


def _grasp_set(tool, grasps: list) -> GraspSet:
    n = len(grasps)
    raws = [g.raw for g in grasps]
    rotations = np.array([g.rotation for g in grasps], dtype=float).reshape(n, 3, 3)
    parts = [raw.get("score_parts") or {} for raw in raws]

    def part(name):
        return np.array([np.nan if p.get(name) is None else p[name] for p in parts], dtype=float)

    return GraspSet(
        tool=tool, positions=np.array([g.position for g in grasps], dtype=float).reshape(n, 3),
        approach=rotations[:, :, 2], quaternions=quaternions_from_matrices(rotations) if n else np.zeros((0, 4)),
        torque_nm=torque_from_file_nm([raw.get("max_torque") or 0.0 for raw in raws]),
        score=np.array([g.score for g in grasps], dtype=float),
        face=np.array([int(raw.get("face_id", -1)) for raw in raws], dtype=np.int64),
        score_parts={"force_safety_factor": part("force_safety_factor"), "robustness": part("robustness")},
        extras=_extras(raws))


def part_file(document: dict, grasp_path: str, given: str | None = None) -> str:
    """The planned STEP file of a grasp document (module doc); InputError naming where it looked."""
    if given is not None:
        if not os.path.isfile(given):
            raise InputError("part file not found", subject=given)
        return given
    planned = str(document.get("cad_file_path", ""))
    folder = os.path.dirname(os.path.abspath(grasp_path))
    tried = [planned, os.path.join(folder, planned), os.path.join(folder, os.path.basename(planned))]
    for candidate in tried:
        if planned and os.path.isfile(candidate):
            return candidate
    raise InputError(f"the planned part {planned or '(none named)'} was not found (looked in the current folder "
                     "and beside the grasp file); give it with --part", subject=grasp_path)


def read_held_part(document: dict, path: str) -> HeldPart:
    """The part of a grasp document from its STEP file, checked against the document's box."""
    from cadgrasp.part.model import DEFAULT_LINEAR_DEFLECTION, load_part, load_solids

    meta = document["meta"]
    solid = meta.get("solid")
    part = load_solids(path)[solid["index"]] if solid else load_part(path)
    vertices, triangles = np.asarray(part.mesh.vertices, dtype=float), np.asarray(part.mesh.faces)
    box = meta.get("bounding_box")
    if box is not None:
        planned = np.array([[box["min"][k] for k in "xyz"], [box["max"][k] for k in "xyz"]])
        found = np.array([vertices.min(axis=0), vertices.max(axis=0)])
        if np.abs(planned - found).max() > BOX_MATCH_MM + 1e-4 * np.abs(planned).max():
            raise InputError(f"is not the planned part: its box {np.round(found, 2).tolist()} mm differs from the "
                             f"grasp file's {np.round(planned, 2).tolist()} mm", subject=path)
    tree = mesh_tree(vertices, triangles, sample_spacing_mm(vertices, triangles))
    tree.inflate(DEFAULT_LINEAR_DEFLECTION)   # the tessellation may lie that far inside the solid
    return HeldPart(path=path, mass=float(meta["mass"]), centre_of_mass=np.asarray(meta["centre_of_mass"], dtype=float),
                    tree=tree)


def read_grasps(path: str, part: str | None = None) -> GraspFile:
    """A grasp file (checked against its schema) with its part, for picking."""
    from cadgrasp.io.grasp_file import read_grasp_file

    document = read_grasp_file(path, need_tools=True)
    run = document["meta"].get("run") or {}
    sets = tool_grasps(document)
    topics = topic_names([s.name for s in sets])
    tools = []
    for entry, topic in zip(sets, topics):
        tool = tool_spec(entry, path)
        tools.append(ToolSet(key=entry.key, name=entry.name, family=entry.family, topic=topic, tool=tool,
                             grasps=_grasp_set(tool, entry.grasps), points=[g.key for g in entry.grasps],
                             ranks=np.array([g.rank for g in entry.grasps], dtype=np.int64)))
    resting = {str(p["id"]): np.asarray(p["transform"], dtype=float) for p in document.get("poses") or []
               if isinstance(p, dict) and "transform" in p}
    return GraspFile(path=path, document=document, tools=tools,
                     part=read_held_part(document, part_file(document, path, part)),
                     approach_mm=float(run.get("pre_grasp_distance", 50.0)),
                     retreat_mm=float(run.get("retreat_distance", 50.0)),
                     safety_factor=float(run.get("safety_factor", 2.0)),
                     acceleration=float(run.get("acceleration", 5.0)),
                     min_robustness=float(run.get("min_robustness") or 0.0), resting=resting)
