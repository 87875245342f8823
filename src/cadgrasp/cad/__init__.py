"""The only part of cadgrasp that imports OpenCASCADE (OCP). Everything it returns is numpy arrays,
plain dataclasses, or opaque handles that only this subpackage opens."""
import gc

# OpenCASCADE's bindings make about 180 000 Python objects as they load. The cyclic collector runs
# every few hundred of them and walks all that exist, a third of the import's time; the objects live
# as long as the process, so they are loaded with the collector off and then frozen out of later
# collections.
_collecting = gc.isenabled()
gc.disable()
try:
    from cadgrasp.cad.brep import (
        FaceEvaluator, FaceGeometry, MassProperties, faces_of, mass_properties, tessellate
    )
    from cadgrasp.cad.reader import MM_PER_UNIT, StepFile, read_step
finally:
    gc.freeze()
    if _collecting:
        gc.enable()

__all__ = ["FaceEvaluator", "FaceGeometry", "MassProperties", "MM_PER_UNIT", "StepFile", "faces_of",
           "mass_properties", "read_step", "tessellate"]
