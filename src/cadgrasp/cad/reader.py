"""STEP reading: the file's unit, its solids, and whether it is an assembly.

OpenCASCADE converts every length to the session unit (mm) while it transfers the file, so all
shapes that leave this module are in millimetres whatever the file declares.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass

from OCP.BRep import BRep_Builder
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeSolid, BRepBuilderAPI_Transform
from OCP.BRepCheck import BRepCheck_Analyzer
from OCP.collections import Sequence_TCollection_AsciiString
from OCP.gp import gp_Pnt, gp_Trsf
from OCP.IFSelect import IFSelect_RetDone
from OCP.Message import Message, Message_PrinterOStream
from OCP.STEPControl import STEPControl_Reader
from OCP.TopAbs import TopAbs_SHELL, TopAbs_SOLID
from OCP.TopExp import TopExp_Explorer
from OCP.TopoDS import TopoDS, TopoDS_Compound, TopoDS_Shape

from ..errors import InputError

#: Millimetres per unit, for the length units STEP files declare.
MM_PER_UNIT = {
    "mm": 1.0, "millimetre": 1.0, "millimeter": 1.0,
    "cm": 10.0, "centimetre": 10.0, "centimeter": 10.0,
    "m": 1000.0, "metre": 1000.0, "meter": 1000.0,
    "inch": 25.4, "in": 25.4,
    "foot": 304.8, "ft": 304.8,
    "um": 0.001, "micrometre": 0.001, "micron": 0.001,
}

_STEP_SUFFIXES = (".step", ".stp")
_ASSEMBLY_LINK = re.compile(rb"NEXT_ASSEMBLY_USAGE_OCCURRENCE\s*\(", re.IGNORECASE)

# OpenCASCADE prints reader chatter on stdout; the CLI's output must stay clean.
Message.DefaultMessenger_s().RemovePrinters(Message_PrinterOStream.get_type_descriptor_s())


@dataclass
class StepFile:
    """What a STEP file holds, in millimetres."""

    shape: TopoDS_Shape          # compound of all solids of the file
    solids: list                 # TopoDS_Solid
    file_unit: str               # the length unit the file declares
    assembly_links: int          # NEXT_ASSEMBLY_USAGE_OCCURRENCE count (0 for a single part)
    shells_closed_by_us: int     # closed shells with no solid that we turned into solids


def _iter(shape, kind):
    explorer = TopExp_Explorer(shape, kind)
    while explorer.More():
        yield explorer.Current()
        explorer.Next()


def _declared_unit(reader: STEPControl_Reader) -> str:
    lengths = Sequence_TCollection_AsciiString()
    reader.FileUnits(lengths, Sequence_TCollection_AsciiString(), Sequence_TCollection_AsciiString())
    names = {lengths.Value(i).ToCString().strip().lower() for i in range(1, lengths.Length() + 1)}
    if not names:
        return "mm"
    if len(names) > 1:
        raise InputError(f"declares several length units ({', '.join(sorted(names))}); cadgrasp needs one")
    name = names.pop()
    return {"millimetre": "mm", "millimeter": "mm", "metre": "m", "meter": "m", "centimetre": "cm",
            "centimeter": "cm"}.get(name, name)


def _check_path(path: str) -> None:
    if not os.path.exists(path):
        raise InputError("file not found")
    if os.path.isdir(path):
        raise InputError("is a folder, not a STEP file")
    if not path.lower().endswith(_STEP_SUFFIXES):
        raise InputError("is not a STEP file (expected a .step or .stp suffix)")
    if os.path.getsize(path) == 0:
        raise InputError("is empty")
    with open(path, "rb") as handle:
        head = handle.read(64)
    if not head.lstrip().upper().startswith(b"ISO-10303-21"):
        raise InputError("is not a STEP file (no ISO-10303-21 header)")


def read_step(path: str, unit_override: str | None = None, allow_assembly: bool = False) -> StepFile:
    """Read every solid of a STEP file, lengths in mm.

    ``unit_override`` names the unit the file's numbers are really in, for files whose header lies
    (an exporter that writes mm values under an INCH header).
    """
    _check_path(path)
    with open(path, "rb") as handle:
        links = len(_ASSEMBLY_LINK.findall(handle.read()))

    reader = STEPControl_Reader()
    if reader.ReadFile(path) != IFSelect_RetDone:
        raise InputError("is a corrupt or unreadable STEP file")
    if reader.TransferRoots() == 0:
        raise InputError("holds no geometry that could be transferred")
    root = reader.OneShape()
    if root is None or root.IsNull():
        raise InputError("holds no geometry")
    file_unit = _declared_unit(reader)

    solids = [TopoDS.Solid(s) for s in _iter(root, TopAbs_SOLID)]
    closed_by_us = 0
    if not solids:
        # A closed shell is a solid whose exporter forgot to say so; an open one is a surface model.
        for shell in _iter(root, TopAbs_SHELL):
            shell = TopoDS.Shell(shell)
            if BRepCheck_Analyzer(shell).IsValid() and shell.Closed():
                maker = BRepBuilderAPI_MakeSolid(shell)
                if maker.IsDone():
                    solids.append(maker.Solid())
                    closed_by_us += 1
    if not solids:
        raise InputError("holds no solid (a surface or wireframe model); cadgrasp needs a closed solid")
    if links > 0 and len(solids) > 1 and not allow_assembly:
        raise InputError(
            f"is an assembly ({len(solids)} solids placed by {links} assembly links); plan one part per "
            "file, or pass --allow-assembly to treat it as one rigid body")

    compound = TopoDS_Compound()
    builder = BRep_Builder()
    builder.MakeCompound(compound)
    for solid in solids:
        builder.Add(compound, solid)
    shape: TopoDS_Shape = compound

    if unit_override is not None:
        key = unit_override.lower()
        if key not in MM_PER_UNIT:
            raise InputError(f"unknown unit {unit_override!r}; use one of mm, cm, m, inch, foot")
        declared = MM_PER_UNIT.get(file_unit, 1.0)
        factor = MM_PER_UNIT[key] / declared
        if abs(factor - 1.0) > 1e-12:
            trsf = gp_Trsf()
            trsf.SetScale(gp_Pnt(0, 0, 0), factor)
            shape = BRepBuilderAPI_Transform(shape, trsf, True).Shape()
            solids = [TopoDS.Solid(s) for s in _iter(shape, TopAbs_SOLID)]
        file_unit = f"{key} (override of {file_unit})"
    return StepFile(shape=shape, solids=solids, file_unit=file_unit, assembly_links=links,
                    shells_closed_by_us=closed_by_us)
