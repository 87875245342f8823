"""An opaque handle on a loaded B-rep, the one OCP object that travels with a Part."""
from __future__ import annotations

from dataclasses import replace

from cadgrasp.cad.brep import FaceEvaluator, faces_of, mass_properties, merged_body, tessellate
from cadgrasp.cad.reader import StepFile, read_step


class BRepHandle:
    """Faces of a loaded STEP solid set, evaluated on request; nothing outside ``cad`` looks inside.

    Several solids are one rigid body: their faces are those of its outside (``brep.merged_body``),
    so faces where two solids touch are neither sampled nor meshed, and overlapping material is
    weighed once.
    """

    def __init__(self, step: StepFile):
        self._step = step
        self._shape = step.shape
        self.warnings: list[str] = []
        merged = merged_body(step.solids) if len(step.solids) > 1 else None
        if merged is not None:
            self._shape, self._faces = merged
        else:
            self._faces = faces_of(step.shape)
            if len(step.solids) > 1:
                self.warnings.append(f"its {len(step.solids)} solids could not be merged into one body; faces "
                                     "where they touch are treated as outside")
        self.evaluator = FaceEvaluator(self._faces)
        self.file_unit = step.file_unit
        self.n_solids = len(step.solids)
        self.n_faces = len(self._faces)

    def mass_properties(self):
        return self.weighed(mass_properties(self._shape, self._faces))

    def weighed(self, props):
        """``props``, this handle's mass properties (made here, or by a process forked with it),
        kept: the sampling reads the faces' areas."""
        self.evaluator.use_areas(props.face_areas)
        return props

    def tessellate(self, linear_deflection: float, angular_deflection: float):
        """Vertices (V, 3) mm, triangles (T, 3) and each triangle's face (T,); the faces' meshes
        (with the UV nodes of the faces that are not planes) stay with the evaluator."""
        curved = [i for i in range(self.n_faces) if not self.evaluator.geometry(i).is_plane]
        vertices, triangles, triangle_face, meshes = tessellate(self._shape, self._faces, linear_deflection,
                                                                angular_deflection, curved)
        self.evaluator.use_mesh(meshes, linear_deflection)
        return vertices, triangles, triangle_face


def open_step(path: str, unit_override: str | None = None, allow_assembly: bool = False) -> BRepHandle:
    return BRepHandle(read_step(path, unit_override=unit_override, allow_assembly=allow_assembly))


def open_step_solids(path: str, unit_override: str | None = None) -> list:
    """Each solid of a STEP file as its own part: ``[(BRepHandle, StepSolid)]`` in file order, each
    handle in its solid's product frame (``StepSolid.placement`` puts it back in the file's frame)."""
    step = read_step(path, unit_override=unit_override, allow_assembly=True)
    return [(BRepHandle(replace(step, shape=part.solid, solids=[part.solid], parts=[part])), part)
            for part in step.parts]
