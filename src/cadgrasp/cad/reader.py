"""STEP reading: the file's unit, its solids (named, each at its placement), and whether it is an assembly.

OpenCASCADE converts every length to the session unit (mm) while it transfers the file, so all
shapes that leave this module are in millimetres whatever the file declares.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, field

import numpy as np

from OCP.BRep import BRep_Builder
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeSolid, BRepBuilderAPI_Transform
from OCP.BRepCheck import BRepCheck_Analyzer
from OCP.collections import Sequence_TCollection_AsciiString
from OCP.gp import gp_Trsf
from OCP.IFSelect import IFSelect_RetDone
from OCP.Message import Message, Message_PrinterOStream
from OCP.STEPCAFControl import STEPCAFControl_Reader
from OCP.STEPControl import STEPControl_Reader
from OCP.TCollection import TCollection_ExtendedString
from OCP.TDataStd import TDataStd_Name
from OCP.TDF import TDF_Label
from OCP.TDocStd import TDocStd_Document
from OCP.TopAbs import TopAbs_SHELL, TopAbs_SOLID
from OCP.TopExp import TopExp_Explorer
from OCP.TopLoc import TopLoc_Location
from OCP.TopoDS import TopoDS, TopoDS_Compound, TopoDS_Shape
from OCP.XCAFDoc import XCAFDoc_DocumentTool, XCAFDoc_ShapeTool
from OCP.collections import Sequence_TDF_Label as TDF_LabelSequence

from cadgrasp.core.errors import InputError
from cadgrasp.io.file_names import STEP_SUFFIXES

#: Millimetres per unit, for the length units STEP files declare.
MM_PER_UNIT = {
    "mm": 1.0, "millimetre": 1.0, "millimeter": 1.0,
    "cm": 10.0, "centimetre": 10.0, "centimeter": 10.0,
    "m": 1000.0, "metre": 1000.0, "meter": 1000.0,
    "inch": 25.4, "in": 25.4,
    "foot": 304.8, "ft": 304.8,
    "um": 0.001, "micrometre": 0.001, "micron": 0.001,
}

#: Matched in the file's text upper-cased (entity names are case-insensitive): a case-sensitive
#: pattern searches for its literal prefix, several times faster than re.IGNORECASE on a big file.
_ASSEMBLY_LINK = re.compile(rb"NEXT_ASSEMBLY_USAGE_OCCURRENCE\s*\(")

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
    parts: list = field(default_factory=list)  # StepSolid, one per solid, in the order of ``solids``


@dataclass
class StepSolid:
    """One solid of a STEP file in its own product frame, and where the file places it."""

    solid: TopoDS_Shape          # in the product's frame, mm (a mirrored instance: mirrored in its XY plane)
    name: str | None             # the product's name in the file
    placement: np.ndarray        # (4, 4) rigid motion, mm: product frame -> file frame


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


def assembly_links(text: bytes) -> int:
    """How many NEXT_ASSEMBLY_USAGE_OCCURRENCE entities (assembly links) a STEP file's text holds."""
    return len(_ASSEMBLY_LINK.findall(text.upper()))


def _check_path(path: str) -> None:
    if not os.path.exists(path):
        raise InputError("file not found")
    if os.path.isdir(path):
        raise InputError("is a folder, not a STEP file")
    if not path.lower().endswith(STEP_SUFFIXES):
        raise InputError("is not a STEP file (expected a .step or .stp suffix)")
    if os.path.getsize(path) == 0:
        raise InputError("is empty")
    with open(path, "rb") as handle:
        head = handle.read(64)
    if not head.lstrip().upper().startswith(b"ISO-10303-21"):
        raise InputError("is not a STEP file (no ISO-10303-21 header)")


def _name(label: TDF_Label) -> str | None:
    attribute = TDataStd_Name()
    if not label.FindAttribute(TDataStd_Name.GetID_s(), attribute):
        return None
    return attribute.Get().ToExtString().strip() or None


def _products(tool, label: TDF_Label, location: TopLoc_Location, out: list) -> None:
    """Every simple shape under ``label`` as (product name, shape at its placement in the file),
    composing the placements of nested assembly links from the root down."""
    if XCAFDoc_ShapeTool.IsReference_s(label):
        referred = TDF_Label()
        XCAFDoc_ShapeTool.GetReferredShape_s(label, referred)
        _products(tool, referred, location * XCAFDoc_ShapeTool.GetLocation_s(label), out)
    elif XCAFDoc_ShapeTool.IsAssembly_s(label):
        components = TDF_LabelSequence()
        XCAFDoc_ShapeTool.GetComponents_s(label, components, False)
        for i in range(1, components.Length() + 1):
            _products(tool, components.Value(i), location, out)
    else:
        shape = XCAFDoc_ShapeTool.GetShape_s(label)
        if not shape.IsNull():
            out.append((_name(label), shape.Moved(location, False)))


def _solids_of(shape) -> tuple[list, int]:
    """The solids of a shape (their locations composed), or its closed shells made solids when it
    has none: a closed shell is a solid whose exporter forgot to say so; an open one is a surface."""
    solids = [TopoDS.Solid(s) for s in _iter(shape, TopAbs_SOLID)]
    if solids:
        return solids, 0
    for shell in _iter(shape, TopAbs_SHELL):
        shell = TopoDS.Shell(shell)
        if BRepCheck_Analyzer(shell).IsValid() and shell.Closed():
            maker = BRepBuilderAPI_MakeSolid(shell.Located(TopLoc_Location()))
            if maker.IsDone():
                solids.append(TopoDS.Solid(maker.Solid().Moved(shell.Location(), False)))
    return solids, len(solids)


def _matrix(trsf: gp_Trsf) -> np.ndarray:
    """A transformation as a (4, 4) matrix, translation in mm (its scale factor included)."""
    matrix = np.eye(4)
    matrix[:3] = [[trsf.Value(i, j) for j in (1, 2, 3, 4)] for i in (1, 2, 3)]
    return matrix


def _trsf(matrix: np.ndarray) -> gp_Trsf:
    trsf = gp_Trsf()
    trsf.SetValues(*map(float, matrix[:3].ravel()))
    return trsf


def _transformed(shape, matrix: np.ndarray):
    """The shape with ``matrix`` built into its geometry (a copy, identity location); a mirror
    reverses its faces, so the solid still bounds its material from outside."""
    if np.allclose(matrix, np.eye(4), rtol=0.0, atol=1e-12):
        return shape
    return TopoDS.Solid(BRepBuilderAPI_Transform(shape, _trsf(matrix), True).Shape())


def _unit_factor(unit_override: str | None, file_unit: str) -> float:
    if unit_override is None:
        return 1.0
    key = unit_override.lower()
    if key not in MM_PER_UNIT:
        raise InputError(f"unknown unit {unit_override!r}; use one of mm, cm, m, inch, foot")
    return MM_PER_UNIT[key] / MM_PER_UNIT.get(file_unit, 1.0)


def _compound(solids: list) -> TopoDS_Compound:
    compound = TopoDS_Compound()
    builder = BRep_Builder()
    builder.MakeCompound(compound)
    for solid in solids:
        builder.Add(compound, solid)
    return compound


def read_step(path: str, unit_override: str | None = None, allow_assembly: bool = False) -> StepFile:
    """Read every solid of a STEP file, lengths in mm.

    ``unit_override`` names the unit the file's numbers are really in, for files whose header lies
    (an exporter that writes mm values under an INCH header). Each solid of ``solids`` (and of
    ``shape``) has its placement in the file built into its geometry, so every query on it (faces,
    mesh, mass) sees it where the file puts it; ``parts`` keeps each one in its own product frame
    with that placement beside it.
    """
    _check_path(path)
    with open(path, "rb") as handle:
        links = assembly_links(handle.read())

    reader = STEPCAFControl_Reader()
    reader.SetColorMode(False)
    reader.SetLayerMode(False)
    reader.SetNameMode(True)
    if reader.ReadFile(path) != IFSelect_RetDone:
        raise InputError("is a corrupt or unreadable STEP file")
    document = TDocStd_Document(TCollection_ExtendedString("XmlXCAF"))
    if not reader.Transfer(document):
        raise InputError("holds no geometry that could be transferred")
    file_unit = _declared_unit(reader.ChangeReader())
    tool = XCAFDoc_DocumentTool.ShapeTool_s(document.Main())
    free = TDF_LabelSequence()
    tool.GetFreeShapes(free)
    products: list = []
    for i in range(1, free.Length() + 1):
        _products(tool, free.Value(i), TopLoc_Location(), products)
    if not products:
        raise InputError("holds no geometry")

    factor = _unit_factor(unit_override, file_unit)
    if unit_override is not None:
        file_unit = f"{unit_override.lower()} (override of {file_unit})"
    scale = np.diag([factor, factor, factor, 1.0])
    parts, closed_by_us = [], 0
    for name, shape in products:
        solids, closed = _solids_of(shape)
        closed_by_us += closed
        for solid in solids:
            parts.append(_solid_part(solid, name, scale))
    if not parts:
        raise InputError("holds no solid (a surface or wireframe model); cadgrasp needs a closed solid")
    if links > 0 and len(parts) > 1 and not allow_assembly:
        raise InputError(
            f"is an assembly ({len(parts)} solids placed by {links} assembly links); plan one part per "
            "file, pass --allow-assembly to treat it as one rigid body, or --per-solid to plan each solid "
            "as its own part")
    solids = [_transformed(part.solid, part.placement) for part in parts]
    return StepFile(shape=_compound(solids), solids=solids, file_unit=file_unit, assembly_links=links,
                    shells_closed_by_us=closed_by_us, parts=parts)


#: Mirrors a product frame in its own XY plane: a mirrored placement is this mirror followed by a
#: rigid motion, so every placement cadgrasp reports is rigid.
_MIRROR_Z = np.diag([1.0, 1.0, -1.0, 1.0])


def _solid_part(solid, name: str | None, scale: np.ndarray) -> "StepSolid":
    placement = _matrix(solid.Location().Transformation())
    local = scale.copy()
    if np.linalg.det(placement[:3, :3]) < 0:
        local = local @ _MIRROR_Z
        placement = placement @ _MIRROR_Z
    placement[:3, 3] *= scale[0, 0]  # the file's unit applies to where the solid sits, too
    return StepSolid(solid=_transformed(solid.Located(TopLoc_Location()), local), name=name,
                     placement=placement)
