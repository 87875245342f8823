"""An opaque handle on a loaded B-rep, the one OCP object that travels with a Part."""
from __future__ import annotations

from .brep import FaceEvaluator, faces_of, mass_properties, tessellate
from .reader import read_step


class BRepHandle:
    """Faces of a loaded STEP solid set, evaluated on request; nothing outside ``cad`` looks inside."""

    def __init__(self, step):
        self._step = step
        self._faces = faces_of(step.shape)
        self.evaluator = FaceEvaluator(self._faces)
        self.file_unit = step.file_unit
        self.n_solids = len(step.solids)
        self.n_faces = len(self._faces)

    def mass_properties(self):
        return mass_properties(self._step.shape)

    def tessellate(self, linear_deflection: float, angular_deflection: float):
        return tessellate(self._step.shape, self._faces, linear_deflection, angular_deflection)


def open_step(path: str, unit_override: str | None = None, allow_assembly: bool = False) -> BRepHandle:
    return BRepHandle(read_step(path, unit_override=unit_override, allow_assembly=allow_assembly))
