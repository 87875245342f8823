"""The only part of cadgrasp that imports OpenCASCADE (OCP). Everything it returns is numpy arrays,
plain dataclasses, or opaque handles that only this subpackage opens."""
from .brep import FaceEvaluator, FaceGeometry, MassProperties, faces_of, mass_properties, tessellate
from .reader import MM_PER_UNIT, StepFile, read_step

__all__ = ["FaceEvaluator", "FaceGeometry", "MassProperties", "MM_PER_UNIT", "StepFile", "faces_of",
           "mass_properties", "read_step", "tessellate"]
