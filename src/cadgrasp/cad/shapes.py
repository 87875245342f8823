"""Analytic solids and STEP writers (parts and assemblies), for the bundled examples and for tests
with known answers.

Every builder takes millimetres and returns an opaque solid that only ``write_step`` and the other
builders here understand.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from OCP.BRepAlgoAPI import BRepAlgoAPI_Cut, BRepAlgoAPI_Fuse
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace, BRepBuilderAPI_MakePolygon, BRepBuilderAPI_NurbsConvert, \
    BRepBuilderAPI_Transform
from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox, BRepPrimAPI_MakeCone, BRepPrimAPI_MakeCylinder, \
    BRepPrimAPI_MakePrism, BRepPrimAPI_MakeSphere, BRepPrimAPI_MakeTorus
from OCP.IFSelect import IFSelect_RetDone
from OCP.Interface import Interface_Static
from OCP.gp import gp_Ax1, gp_Ax2, gp_Dir, gp_Pnt, gp_Trsf, gp_Vec
from OCP.STEPCAFControl import STEPCAFControl_Writer
from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer
from OCP.TCollection import TCollection_ExtendedString
from OCP.TDataStd import TDataStd_Name
from OCP.TDocStd import TDocStd_Document
from OCP.TopLoc import TopLoc_Location
from OCP.XCAFDoc import XCAFDoc_DocumentTool
from OCP.collections import List_TopoDS_Shape as TopTools_ListOfShape

from cadgrasp.io.atomic import atomic_path
from cadgrasp.cad import reader  # noqa: F401 - its import silences OpenCASCADE's messages on stdout


def box(dx: float, dy: float, dz: float, x: float = 0.0, y: float = 0.0, z: float = 0.0):
    """Axis-aligned box with its minimum corner at (x, y, z)."""
    return BRepPrimAPI_MakeBox(gp_Pnt(x, y, z), dx, dy, dz).Shape()


def centred_box(dx: float, dy: float, dz: float):
    return box(dx, dy, dz, -dx / 2, -dy / 2, -dz / 2)


def cylinder(radius: float, height: float, base=(0.0, 0.0, 0.0), axis=(0.0, 0.0, 1.0)):
    return BRepPrimAPI_MakeCylinder(gp_Ax2(gp_Pnt(*base), gp_Dir(*axis)), radius, height).Shape()


def tube(outer_radius: float, inner_radius: float, height: float, base=(0.0, 0.0, 0.0), axis=(0.0, 0.0, 1.0)):
    """A tube open at both ends."""
    outer = cylinder(outer_radius, height, base, axis)
    d = gp_Dir(*axis)
    start = (base[0] - d.X(), base[1] - d.Y(), base[2] - d.Z())
    return cut(outer, cylinder(inner_radius, height + 2.0, start, axis))


def sphere(radius: float, centre=(0.0, 0.0, 0.0)):
    return BRepPrimAPI_MakeSphere(gp_Pnt(*centre), radius).Shape()


def cone(bottom_radius: float, top_radius: float, height: float, base=(0.0, 0.0, 0.0), axis=(0.0, 0.0, 1.0)):
    """A cone (a frustum when both radii are positive) standing on ``base`` along ``axis``."""
    return BRepPrimAPI_MakeCone(gp_Ax2(gp_Pnt(*base), gp_Dir(*axis)), bottom_radius, top_radius, height).Shape()


def torus(major_radius: float, minor_radius: float, centre=(0.0, 0.0, 0.0), axis=(0.0, 0.0, 1.0)):
    """A ring torus about ``axis`` through ``centre``."""
    return BRepPrimAPI_MakeTorus(gp_Ax2(gp_Pnt(*centre), gp_Dir(*axis)), major_radius, minor_radius).Shape()


def prism(polygon_xy, height: float, z: float = 0.0):
    """Extrusion along +Z of a closed polygon given as (x, y) corners in mm."""
    maker = BRepBuilderAPI_MakePolygon()
    for x, y in polygon_xy:
        maker.Add(gp_Pnt(x, y, z))
    maker.Close()
    face = BRepBuilderAPI_MakeFace(maker.Wire()).Face()
    return BRepPrimAPI_MakePrism(face, gp_Vec(0, 0, height)).Shape()


def planar_face(polygon_xy, z: float = 0.0):
    """A lone face, no solid: what a surface model holds."""
    maker = BRepBuilderAPI_MakePolygon()
    for x, y in polygon_xy:
        maker.Add(gp_Pnt(x, y, z))
    maker.Close()
    return BRepBuilderAPI_MakeFace(maker.Wire()).Face()


def as_nurbs(shape):
    """The same solid with every face a B-spline, as some exporters write even plane faces."""
    return BRepBuilderAPI_NurbsConvert(shape, True).Shape()


def cut(a, b):
    return BRepAlgoAPI_Cut(a, b).Shape()


def fuse(a, b):
    return BRepAlgoAPI_Fuse(a, b).Shape()


def fuse_all(solids: list):
    """All solids fused into one shape by a single Boolean fuse."""
    if len(solids) == 1:
        return solids[0]
    arguments, tools = TopTools_ListOfShape(), TopTools_ListOfShape()
    arguments.Append(solids[0])
    for solid in solids[1:]:
        tools.Append(solid)
    fuse = BRepAlgoAPI_Fuse()
    fuse.SetArguments(arguments)
    fuse.SetTools(tools)
    fuse.SetRunParallel(False)
    fuse.Build()
    return fuse.Shape()


def rotated(shape, axis=(0.0, 0.0, 1.0), degrees: float = 0.0, centre=(0.0, 0.0, 0.0)):
    trsf = gp_Trsf()
    trsf.SetRotation(gp_Ax1(gp_Pnt(*centre), gp_Dir(*axis)), math.radians(degrees))
    return BRepBuilderAPI_Transform(shape, trsf, True).Shape()


def translated(shape, dx: float = 0.0, dy: float = 0.0, dz: float = 0.0):
    trsf = gp_Trsf()
    trsf.SetTranslation(gp_Vec(dx, dy, dz))
    return BRepBuilderAPI_Transform(shape, trsf, True).Shape()


def located(shape, matrix):
    """The same solid placed by a location ((4, 4) rigid matrix, mm), its geometry left in its own
    frame: what a STEP reader hands over for an instance of a product."""
    return shape.Moved(_location(matrix))


def _location(matrix) -> TopLoc_Location:
    trsf = gp_Trsf()
    trsf.SetValues(*map(float, np.asarray(matrix, dtype=float)[:3].ravel()))
    return TopLoc_Location(trsf)


def write_step(shape, path: str, unit: str = "MM") -> str:
    """Write a shape to a STEP AP214 file, numbers in ``unit`` (MM, INCH, M), atomically."""
    writer = STEPControl_Writer()
    return _write(path, unit, lambda: writer.Transfer(shape, STEPControl_AsIs), writer.Write)


@dataclass(eq=False)
class Product:
    """A named solid, placed in assemblies as often as wanted (every placement one instance)."""

    name: str
    shape: object


@dataclass(eq=False)
class Assembly:
    """A named product made of components: (Product or Assembly, (4, 4) placement matrix, mm)."""

    name: str
    components: list = field(default_factory=list)


def placement(axis=(0.0, 0.0, 1.0), degrees: float = 0.0, translation=(0.0, 0.0, 0.0),
              mirror_normal=None) -> np.ndarray:
    """(4, 4) matrix, mm: an optional mirror in the plane through the origin normal to
    ``mirror_normal``, then a rotation about ``axis`` through the origin, then a translation."""
    matrix = np.eye(4)
    if mirror_normal is not None:
        n = np.asarray(mirror_normal, dtype=float) / np.linalg.norm(mirror_normal)
        matrix[:3, :3] = np.eye(3) - 2.0 * np.outer(n, n)
    a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    t = math.radians(degrees)
    rotation = np.eye(3) + math.sin(t) * k + (1 - math.cos(t)) * k @ k
    matrix[:3, :3] = rotation @ matrix[:3, :3]
    matrix[:3, 3] = translation
    return matrix


def write_assembly_step(root: Assembly, path: str, unit: str = "MM") -> str:
    """Write an assembly to STEP AP214 as the CAD systems do: one product per Product (its solid in
    its own frame), assembly links carrying the placements, product names as given."""
    document = TDocStd_Document(TCollection_ExtendedString("XmlXCAF"))
    tool = XCAFDoc_DocumentTool.ShapeTool_s(document.Main())
    labels: dict[int, object] = {}

    def label_of(node):
        if id(node) not in labels:
            if isinstance(node, Product):
                label = tool.AddShape(node.shape, False)
            else:
                label = tool.NewShape()
                for child, matrix in node.components:
                    tool.AddComponent(label, label_of(child), _location(matrix))
            TDataStd_Name.Set_s(label, TCollection_ExtendedString(node.name))
            labels[id(node)] = label
        return labels[id(node)]

    label_of(root)
    tool.UpdateAssemblies()
    writer = STEPCAFControl_Writer()
    writer.SetNameMode(True)
    return _write(path, unit, lambda: writer.Transfer(document, STEPControl_AsIs), writer.Write)


def _write(path: str, unit: str, transfer, write) -> str:
    Interface_Static.SetCVal_s("write.step.unit", unit.upper())
    Interface_Static.SetCVal_s("write.step.schema", "AP214IS")
    try:
        transfer()
        with atomic_path(path, suffix=".step") as tmp:
            if write(tmp) != IFSelect_RetDone:
                raise OSError(f"could not write {path}")
    finally:
        Interface_Static.SetCVal_s("write.step.unit", "MM")
    return path
