"""A cell's scene file (``cell/scene.schema.json``, docs/pick.md) read into what the pick tests against.

The scene frame has +Z up and the support plane at z = 0. Bins, boxes and cylinders become analytic
solids (``fields.Solids``): a bin is its floor and four walls, each a box, named after the bin and
the side. Mesh obstacles and neighbouring parts are read from their files (STEP through the part
reader, STL/OBJ/PLY as mm meshes), placed by their poses and sampled into ball trees
(``trees.py``); a STEP file's chord error is added to the tree's cover, since its tessellation may
lie that far inside the solid. Everything is built once per scene and reused by every pick.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

import numpy as np

from cadgrasp.cell import bounds
from cadgrasp.cell.fields import Solids
from cadgrasp.cell.frames import rigid_from_pose
from cadgrasp.cell.trees import BallTree, mesh_tree, sample_spacing_mm
from cadgrasp.core.errors import InputError
from cadgrasp.io.json_file import check_schema, json_path, load_json

#: An obstacle's STEP file is tessellated to this chord height (mm) and angle (rad): coarser than a
#: planned part's, since the chord is added to its tree's cover (the bounds stay below the gap)
#: and a fixture of many features meshes in a fraction of the time.
OBSTACLE_CHORD_MM = 0.1
OBSTACLE_ANGLE_RAD = 0.5
STEP_SUFFIXES = (".step", ".stp")
MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off")


def load_scene_schema() -> dict:
    """The published JSON Schema of a scene file (``cell/scene.schema.json``)."""
    import json
    from importlib import resources

    return json.loads((resources.files("cadgrasp.cell") / "scene.schema.json").read_text(encoding="utf-8"))


@dataclass
class MeshSolid:
    """One mesh obstacle or neighbouring part, placed in the scene: ``vertices`` (V, 3) mm scene
    frame, ``triangles`` (T, 3), its ball tree (in the file's frame, so its boxes lie along the
    part's own faces), ``pose`` (4, 4) file frame -> scene, and where it came from."""

    name: str
    file: str
    vertices: np.ndarray
    triangles: np.ndarray
    tree: BallTree
    pose: np.ndarray
    neighbour: bool
    _caster: object = field(default=None, repr=False)

    @property
    def low(self) -> np.ndarray:
        return self.vertices.min(axis=0)

    @property
    def high(self) -> np.ndarray:
        return self.vertices.max(axis=0)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: which points (N, 3) mm lie inside the (closed) mesh, by the parity of a ray's
        crossings (Embree, built on first use)."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        inside = np.zeros(len(points), dtype=bool)
        near = np.flatnonzero(((points >= self.low) & (points <= self.high)).all(axis=1))
        if len(near) == 0:
            return inside
        if self._caster is None:
            import trimesh

            from cadgrasp.geometry.raycast import RayCaster

            self._caster = RayCaster(trimesh.Trimesh(self.vertices, self.triangles, process=False))
        length = float(np.linalg.norm(self.high - self.low)) + 1.0
        ray, _, _ = self._caster.hits_within(points[near], np.array([1.0, 0.0, 0.0]), length, max_hits=256)
        inside[near] = np.bincount(ray, minlength=len(near)) % 2 == 1
        return inside


@dataclass
class Scene:
    """A read scene: ``base`` (4, 4) the robot base frame in the scene (base -> scene), the
    analytic ``solids`` (the support plane first), the ``meshes`` and their ``forest`` (their
    trees side by side, in order), the file's ``path`` and ``document``, and ``load_s``."""

    path: str
    document: dict
    base: np.ndarray
    solids: Solids
    meshes: list
    forest: bounds.Forest
    load_s: float = 0.0

    def names(self) -> list[str]:
        """Every obstacle's name: the solids', then the meshes'."""
        return list(self.solids.names) + [m.name for m in self.meshes]


def read_scene(path: str | os.PathLike) -> Scene:
    """Read, check and build a scene file; InputError (one line, naming the file and the JSON path)
    for anything unusable."""
    started = time.perf_counter()
    path = os.fspath(path)
    document = load_json(path, "scene file")
    check_schema(document, load_scene_schema(), "scene file", path)
    base = _pose(document["base"], ["base"], path)
    solids = _solids(document.get("obstacles", []), path)
    folder = os.path.dirname(os.path.abspath(path))
    meshes, files = [], {}
    for index, entry in enumerate(document.get("obstacles", [])):
        if entry["type"] == "mesh":
            meshes.append(_mesh(entry, ["obstacles", index], folder, path, files, neighbour=False,
                                default_name=f"mesh {index}"))
    for index, entry in enumerate(document.get("parts", [])):
        meshes.append(_mesh(entry, ["parts", index], folder, path, files, neighbour=True,
                            default_name=f"part {index}"))
    forest = bounds.Forest.of([m.tree for m in meshes], [m.pose for m in meshes])
    return Scene(path=path, document=document, base=base, solids=solids, meshes=meshes, forest=forest,
                 load_s=time.perf_counter() - started)


def _pose(entry: dict, where: list, path: str) -> np.ndarray:
    try:
        return rigid_from_pose(entry["position"], entry["quaternion"])
    except ValueError as error:
        raise InputError(f"{json_path(where)}: {error}", subject=path) from None


def _box_rows(pose: np.ndarray, centres: list, halves: list) -> tuple[list, list, list]:
    rotation, shift = pose[:3, :3], pose[:3, 3]
    return ([rotation @ np.asarray(c, dtype=float) + shift for c in centres], [rotation] * len(centres),
            [np.asarray(h, dtype=float) for h in halves])


def bin_boxes(inner_mm, wall_mm: float, height_mm: float, floor_mm: float | None = None) -> tuple[list, list, list]:
    """(names, centres, half sizes) of a bin's floor and walls in the bin's frame (origin at the
    centre of the floor's underside, +Z up): the x walls span the outer width, the y walls fit between."""
    lx, ly = (float(v) / 2.0 for v in inner_mm)
    w, h = float(wall_mm), float(height_mm)
    floor = w if floor_mm is None else float(floor_mm)
    names = ["floor", "wall -x", "wall +x", "wall -y", "wall +y"]
    centres = [(0.0, 0.0, floor / 2), (-lx - w / 2, 0.0, h / 2), (lx + w / 2, 0.0, h / 2),
               (0.0, -ly - w / 2, h / 2), (0.0, ly + w / 2, h / 2)]
    halves = [(lx + w, ly + w, floor / 2), (w / 2, ly + w, h / 2), (w / 2, ly + w, h / 2),
              (lx, w / 2, h / 2), (lx, w / 2, h / 2)]
    return names, centres, halves


def _solids(obstacles: list, path: str) -> Solids:
    """The support plane, then every bin's floor and walls and every box, then the cylinders."""
    names, box_c, box_r, box_h = [], [], [], []
    cyl = {"names": [], "centre": [], "rotation": [], "radius": [], "half": []}
    for index, entry in enumerate(obstacles):
        where = ["obstacles", index]
        label = entry.get("name") or f"{entry['type']} {index}"
        if entry["type"] == "mesh":
            continue
        pose = _pose(entry["pose"], where + ["pose"], path)
        if entry["type"] == "bin":
            floor = entry.get("floor_mm")
            if floor is not None and floor >= entry["height_mm"]:
                raise InputError(f"{json_path(where)}: floor_mm ({floor:g}) must be below height_mm "
                                 f"({entry['height_mm']:g})", subject=path)
            sides, centres, halves = bin_boxes(entry["inner_mm"], entry["wall_mm"], entry["height_mm"], floor)
            c, r, h = _box_rows(pose, centres, halves)
            names += [f"{label} {side}" for side in sides]
        elif entry["type"] == "box":
            c, r, h = _box_rows(pose, [(0.0, 0.0, 0.0)], [np.asarray(entry["size_mm"], dtype=float) / 2.0])
            names.append(label)
        else:
            cyl["names"].append(label)
            cyl["centre"].append(pose[:3, 3])
            cyl["rotation"].append(pose[:3, :3])
            cyl["radius"].append(float(entry["radius_mm"]))
            cyl["half"].append(float(entry["height_mm"]) / 2.0)
            continue
        box_c += c
        box_r += r
        box_h += h
    return Solids(box_centre=np.array(box_c).reshape(-1, 3), box_rotation=np.array(box_r).reshape(-1, 3, 3),
                  box_half=np.array(box_h).reshape(-1, 3), cyl_centre=np.array(cyl["centre"]).reshape(-1, 3),
                  cyl_rotation=np.array(cyl["rotation"]).reshape(-1, 3, 3), cyl_radius=np.array(cyl["radius"]),
                  cyl_half_height=np.array(cyl["half"]), plane_normal=np.array([[0.0, 0.0, 1.0]]),
                  plane_offset=np.zeros(1), names=names + cyl["names"] + ["support plane (z = 0)"])


def read_mesh_file(file: str) -> tuple[np.ndarray, np.ndarray, float]:
    """(vertices (V, 3) mm, triangles (T, 3), chord_mm) of a STEP or mesh file in its own frame;
    ``chord_mm``: how far the triangles may lie inside the solid (a STEP file's tessellation)."""
    suffix = os.path.splitext(file)[1].lower()
    if not os.path.exists(file):
        raise InputError("file not found", subject=file)
    if suffix in STEP_SUFFIXES:
        from cadgrasp.part.model import open_part

        # An obstacle needs its surface only (no mass), and may be an assembly (a fixture's bodies).
        handle, _ = open_part(file, allow_assembly=True)
        vertices, triangles, _ = handle.tessellate(OBSTACLE_CHORD_MM, OBSTACLE_ANGLE_RAD)
        if len(triangles) == 0:
            raise InputError("could not be tessellated", subject=file)
        return np.asarray(vertices, dtype=float), np.asarray(triangles), OBSTACLE_CHORD_MM
    if suffix in MESH_SUFFIXES:
        import trimesh

        try:
            mesh = trimesh.load(file, force="mesh", process=False)
        except Exception as error:  # noqa: BLE001 - any reader failure is the file's
            raise InputError(f"could not be read as a mesh ({type(error).__name__}: {error})", subject=file) from None
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            raise InputError("holds no triangles", subject=file)
        return np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces), 0.0
    raise InputError(f"unknown file type {suffix or '(none)'}: use STEP ({', '.join(STEP_SUFFIXES)}) or a mesh "
                     f"({', '.join(MESH_SUFFIXES)})", subject=file)


def _mesh(entry: dict, where: list, folder: str, path: str, files: dict, neighbour: bool,
          default_name: str) -> MeshSolid:
    """One mesh obstacle or part; ``files`` keeps each file's reading, so a part that lies in the
    cell many times is read once."""
    file = os.path.join(folder, entry["file"])
    try:
        key = os.path.realpath(file)
        if key not in files:
            files[key] = read_mesh_file(file)
        vertices, triangles, chord = files[key]
    except InputError as error:
        raise InputError(f"{json_path(where + ['file'])}: {entry['file']}: {error.message}", subject=path) from None
    pose = _pose(entry["pose"], where + ["pose"], path)
    if ("tree", key) not in files:
        files[("tree", key)] = mesh_tree(vertices, triangles, sample_spacing_mm(vertices, triangles))
        files[("tree", key)].inflate(chord)  # the tessellation may lie that far inside the solid
    tree = files[("tree", key)]
    vertices = vertices @ pose[:3, :3].T + pose[:3, 3]
    return MeshSolid(name=entry.get("name") or f"{default_name} ({os.path.basename(file)})", file=file,
                     vertices=vertices, triangles=triangles, tree=tree, pose=pose, neighbour=neighbour)
