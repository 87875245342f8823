"""Analytic solids and a STEP writer, for the bundled examples and for tests with known answers.

Every builder takes millimetres and returns an opaque solid that only ``write_step`` and the other
builders here understand.
"""
from __future__ import annotations

import math
import os
import tempfile

from OCP.BRepAlgoAPI import BRepAlgoAPI_Cut, BRepAlgoAPI_Fuse
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace, BRepBuilderAPI_MakePolygon, BRepBuilderAPI_NurbsConvert, \
    BRepBuilderAPI_Transform
from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox, BRepPrimAPI_MakeCylinder, BRepPrimAPI_MakePrism, \
    BRepPrimAPI_MakeSphere
from OCP.IFSelect import IFSelect_RetDone
from OCP.Interface import Interface_Static
from OCP.gp import gp_Ax1, gp_Ax2, gp_Dir, gp_Pnt, gp_Trsf, gp_Vec
from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer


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


def rotated(shape, axis=(0.0, 0.0, 1.0), degrees: float = 0.0, centre=(0.0, 0.0, 0.0)):
    trsf = gp_Trsf()
    trsf.SetRotation(gp_Ax1(gp_Pnt(*centre), gp_Dir(*axis)), math.radians(degrees))
    return BRepBuilderAPI_Transform(shape, trsf, True).Shape()


def translated(shape, dx: float = 0.0, dy: float = 0.0, dz: float = 0.0):
    trsf = gp_Trsf()
    trsf.SetTranslation(gp_Vec(dx, dy, dz))
    return BRepBuilderAPI_Transform(shape, trsf, True).Shape()


def write_step(shape, path: str, unit: str = "MM") -> str:
    """Write a shape to a STEP AP214 file, numbers in ``unit`` (MM, INCH, M), atomically."""
    Interface_Static.SetCVal_s("write.step.unit", unit.upper())
    Interface_Static.SetCVal_s("write.step.schema", "AP214IS")
    writer = STEPControl_Writer()
    writer.Transfer(shape, STEPControl_AsIs)
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(suffix=".step", dir=directory)
    os.close(fd)
    try:
        if writer.Write(tmp) != IFSelect_RetDone:
            raise OSError(f"could not write {path}")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    Interface_Static.SetCVal_s("write.step.unit", "MM")
    return path
