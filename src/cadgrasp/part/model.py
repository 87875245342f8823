"""Stage 1, load part: a STEP file becomes a Part (mesh, mass properties, face ids), all in mm and g."""
from __future__ import annotations

import functools
import os
from dataclasses import dataclass, field

import numpy as np

from cadgrasp.core import stages
from cadgrasp.core.errors import InputError

#: Densities in g/cm^3 for ``--material``.
MATERIALS = {
    "steel": 7.85, "stainless": 8.00, "aluminium": 2.70, "aluminum": 2.70, "cast_iron": 7.20,
    "brass": 8.50, "copper": 8.96, "titanium": 4.43, "abs": 1.05, "pla": 1.24, "nylon": 1.15,
    "pom": 1.41, "wood": 0.70,
}
DEFAULT_DENSITY = MATERIALS["steel"]
#: Tessellation tolerances: chord height (mm) and angle (rad). Height maps see the mesh, so the
#: chord height bounds how far a curved surface's height can be off (well under any cup's d_p).
DEFAULT_LINEAR_DEFLECTION = 0.05
DEFAULT_ANGULAR_DEFLECTION = 0.25
_LARGEST_PLAUSIBLE_PART_MM = 5000.0


@dataclass
class Part:
    """A rigid part in the STEP file's frame. Lengths mm, mass g, inertia g*mm^2 about the centre of mass."""

    path: str
    mesh: "trimesh.Trimesh"
    triangle_face: np.ndarray   # (T,) B-rep face index of each mesh triangle
    density: float              # g/cm^3
    volume: float               # mm^3
    area: float                 # mm^2
    mass: float                 # g
    centre_of_mass: np.ndarray  # (3,) mm
    inertia: np.ndarray         # (3, 3) g*mm^2 about the centre of mass, axes of the STEP frame
    file_unit: str
    n_solids: int
    brep: object = field(repr=False)  # cad.BRepHandle: opaque outside the cad subpackage
    warnings: list = field(default_factory=list)
    solid: "SolidOrigin | None" = None  # set when the Part is one solid of a multi-solid file

    @property
    def mass_kg(self) -> float:
        return self.mass / 1000.0

    @property
    def extent(self) -> np.ndarray:
        return self.mesh.bounds[1] - self.mesh.bounds[0]

    def face_corners(self, index: int) -> np.ndarray:
        """(k, 3, 3) mm: the corners of the mesh triangles of B-rep face ``index``."""
        order, starts = self._triangles_by_face
        if not 0 <= index < len(starts) - 1:
            return np.zeros((0, 3, 3))
        return self.mesh.vertices[self.mesh.faces[order[starts[index]:starts[index + 1]]]]

    @functools.cached_property
    def _triangles_by_face(self) -> tuple[np.ndarray, np.ndarray]:
        """The triangles sorted by face (keeping their order within a face), and where each face's
        run starts: face f's triangles are order[starts[f]:starts[f + 1]]."""
        order = np.argsort(self.triangle_face, kind="stable")
        faces = int(self.triangle_face.max()) + 1 if len(self.triangle_face) else 0
        return order, np.searchsorted(self.triangle_face[order], np.arange(faces + 1))


@dataclass
class PartReading:
    """What OpenCASCADE gives of one solid set before the mesh becomes a Part: the tessellation as
    arrays, mass properties per unit density, and the B-rep handle. It needs no mesh library, so a
    process that only reads never imports one; ``assemble`` makes the Part. Without the B-rep
    (``brep=None``) it is plain arrays and travels between processes."""

    path: str
    vertices: np.ndarray        # (V, 3) mm, as tessellated
    triangles: np.ndarray       # (T, 3) int, wound out of the material
    triangle_face: np.ndarray   # (T,) B-rep face index of each triangle
    density: float              # g/cm^3
    volume: float               # mm^3
    area: float                 # mm^2
    centre_of_mass: np.ndarray  # (3,) mm
    inertia_per_density: np.ndarray  # (3, 3) mm^5: the inertia tensor of unit density
    file_unit: str
    n_solids: int
    brep: object = field(repr=False)
    warnings: list = field(default_factory=list)

    @property
    def extent(self) -> np.ndarray:
        """(3,) mm: the size of the box around the triangles' corners (the mesh's bounds)."""
        corners = self.vertices[self.triangles].reshape(-1, 3)
        return corners.max(axis=0) - corners.min(axis=0)

    def face_corners(self, index: int) -> np.ndarray:
        """(k, 3, 3) mm: the corners of the triangles of B-rep face ``index``."""
        return self.vertices[self.triangles[self.triangle_face == index]]


def resolve_density(density: float | None, material: str | None) -> float:
    if density is not None and material is not None:
        raise InputError("give --density or --material, not both")
    if material is not None:
        key = material.lower().replace("-", "_").replace(" ", "_")
        if key not in MATERIALS:
            raise InputError(f"unknown material {material!r}; known: {', '.join(sorted(MATERIALS))}")
        return MATERIALS[key]
    if density is None:
        return DEFAULT_DENSITY
    if not np.isfinite(density) or density <= 0:
        raise InputError(f"density must be a positive number of g/cm^3, got {density}")
    return float(density)


@dataclass
class SolidOrigin:
    """Which solid of a multi-solid file a Part is (``load_solids``), and where the file puts it."""

    index: int              # 0-based, in the file's order
    count: int              # solids in the file
    name: str | None        # the product's name in the file
    placement: np.ndarray   # (4, 4) rigid motion, mm: this Part's frame -> the file's frame


def load_part(path: str | os.PathLike, density: float | None = None, material: str | None = None,
              unit: str | None = None, allow_assembly: bool = False,
              linear_deflection: float = DEFAULT_LINEAR_DEFLECTION,
              angular_deflection: float = DEFAULT_ANGULAR_DEFLECTION) -> Part:
    """Read a STEP file into a Part. Raises InputError (naming the file) for anything unusable."""
    return assemble(read_part(path, density=density, material=material, unit=unit, allow_assembly=allow_assembly,
                              linear_deflection=linear_deflection, angular_deflection=angular_deflection))


def load_arguments(density: float | None = None, material: str | None = None, unit: str | None = None,
                   allow_assembly: bool = False, linear_deflection: float = DEFAULT_LINEAR_DEFLECTION,
                   angular_deflection: float = DEFAULT_ANGULAR_DEFLECTION) -> dict:
    """``load_part``'s keyword arguments with its defaults filled in."""
    return dict(density=density, material=material, unit=unit, allow_assembly=allow_assembly,
                linear_deflection=linear_deflection, angular_deflection=angular_deflection)


def read_part(path: str | os.PathLike, density: float | None = None, material: str | None = None,
              unit: str | None = None, allow_assembly: bool = False,
              linear_deflection: float = DEFAULT_LINEAR_DEFLECTION,
              angular_deflection: float = DEFAULT_ANGULAR_DEFLECTION) -> PartReading:
    """``load_part`` up to the mesh: the STEP file's solid set as a PartReading (OpenCASCADE only)."""
    handle, rho = open_part(path, density, material, unit, allow_assembly)
    return read_solid(os.fspath(path), handle, rho, linear_deflection, angular_deflection)


def open_part(path: str | os.PathLike, density: float | None = None, material: str | None = None,
              unit: str | None = None, allow_assembly: bool = False):
    """``read_part`` up to the B-rep: the opened STEP file (a ``cad`` handle) and the density
    (g/cm^3); raises what ``load_part`` raises for an unusable file."""
    from cadgrasp.cad.handle import open_step  # OCP is imported only when a part is loaded

    path = os.fspath(path)
    rho = resolve_density(density, material)
    _reading(path)
    try:
        return open_step(path, unit_override=unit, allow_assembly=allow_assembly), rho
    except InputError as error:
        error.subject = error.subject or path
        raise


def load_solids(path: str | os.PathLike, density: float | None = None, material: str | None = None,
                unit: str | None = None, linear_deflection: float = DEFAULT_LINEAR_DEFLECTION,
                angular_deflection: float = DEFAULT_ANGULAR_DEFLECTION) -> list[Part]:
    """Every solid of a STEP file (an assembly, a kit of separate parts) as its own Part, in its
    product's frame, with ``Part.solid`` saying which solid it is and where the file places it."""
    from cadgrasp.cad.handle import open_step_solids

    path = os.fspath(path)
    rho = resolve_density(density, material)
    _reading(path)
    try:
        handles = open_step_solids(path, unit_override=unit)
    except InputError as error:
        error.subject = error.subject or path
        raise
    parts = []
    for index, (handle, solid) in enumerate(handles):
        label = f"solid {index + 1} of {len(handles)}" + (f" ({solid.name})" if solid.name else "")
        part = _part_of(path, handle, rho, linear_deflection, angular_deflection, label)
        part.solid = SolidOrigin(index=index, count=len(handles), name=solid.name, placement=solid.placement)
        parts.append(part)
    return parts


def _reading(path: str) -> None:
    # Everything up to the mesh runs OpenCASCADE on the file: a crash here is the file's.
    stages.mark(stages.READING, path)


def _part_of(path: str, handle, rho: float, linear_deflection: float, angular_deflection: float,
             label: str | None = None) -> Part:
    return assemble(read_solid(path, handle, rho, linear_deflection, angular_deflection, label))


def read_solid(path: str, handle, rho: float, linear_deflection: float, angular_deflection: float,
               label: str | None = None, weighed=None) -> PartReading:
    """Mass properties and the tessellation of an opened STEP file (``cad.handle``), as arrays.
    ``weighed``: None weighs the solid here, first; else a function that gives its mass
    properties (``handle.mass_properties()`` made in a process forked with the handle), asked
    once the tessellation, which runs meanwhile, is done."""
    where = path if label is None else f"{path}: {label}"
    stages.mark(stages.READING, path)  # each solid's mesh is OpenCASCADE's work on the file
    props = _weighed(handle.mass_properties(), where) if weighed is None else None
    vertices, triangles, triangle_face = handle.tessellate(linear_deflection, angular_deflection)
    if props is None:
        props = _weighed(handle.weighed(weighed()), where)
    if len(triangles) == 0:
        raise InputError("could not be tessellated", subject=where)
    reading = PartReading(path=path, vertices=vertices, triangles=triangles, triangle_face=triangle_face,
                          density=rho, volume=props.volume, area=props.area, centre_of_mass=props.centre_of_mass,
                          inertia_per_density=props.inertia_per_density, file_unit=handle.file_unit,
                          n_solids=handle.n_solids, brep=handle, warnings=list(handle.warnings))
    longest = float(reading.extent.max())
    if longest > _LARGEST_PLAUSIBLE_PART_MM:
        reading.warnings.append(
            f"part is {longest:.0f} mm long; if the file's unit ({handle.file_unit}) is wrong, "
            "pass --unit with the unit its numbers are really in")
    return reading


def _weighed(props, where: str):
    """``props`` when the solid has a volume; else InputError."""
    if props.volume <= 1e-9:
        raise InputError("has solids with no volume", subject=where)
    return props


def assemble(reading: PartReading) -> Part:
    """The Part of a reading: its triangles as a mesh (duplicate vertices merged), masses in g."""
    import trimesh

    vertices, triangles, triangle_face = reading.vertices, reading.triangles, reading.triangle_face
    mesh = trimesh.Trimesh(vertices, triangles, process=True, validate=False)
    # process=True merges duplicate vertices but keeps triangle order, so face ids still line up.
    if len(mesh.faces) != len(triangle_face):
        mesh = trimesh.Trimesh(vertices, triangles, process=False)
    if mesh.volume < 0:  # a solid stored inside out: flip so normals point out of the material
        mesh.invert()
    stages.mark("working on the loaded part", reading.path)

    rho_g_per_mm3 = reading.density / 1000.0
    return Part(path=reading.path, mesh=mesh, triangle_face=triangle_face, density=reading.density,
                volume=reading.volume, area=reading.area, mass=reading.volume * rho_g_per_mm3,
                centre_of_mass=reading.centre_of_mass, inertia=reading.inertia_per_density * rho_g_per_mm3,
                file_unit=reading.file_unit, n_solids=reading.n_solids, brep=reading.brep,
                warnings=list(reading.warnings))
