"""B-rep queries that return plain numpy arrays: mass properties, tessellation, faces and UV evaluation."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from OCP.BRep import BRep_Tool
from OCP.BRepAdaptor import BRepAdaptor_Surface
from OCP.BRepAlgoAPI import BRepAlgoAPI_BuilderAlgo
from OCP.BRepGProp import BRepGProp, BRepGProp_Face
from OCP.BRepMesh import BRepMesh_IncrementalMesh
from OCP.BRepTools import BRepTools
from OCP.GeomAbs import GeomAbs_Plane
from OCP.GeomLib import GeomLib_IsPlanarSurface
from OCP.ShapeAnalysis import ShapeAnalysis_Surface
from OCP.gp import gp_Pnt, gp_Pnt2d, gp_Vec
from OCP.GProp import GProp_GProps
from OCP.IntTools import IntTools_FClass2d
from OCP.TopAbs import TopAbs_FACE, TopAbs_IN, TopAbs_REVERSED, TopAbs_SOLID
from OCP.TopExp import TopExp
from OCP.TopLoc import TopLoc_Location
from OCP.TopoDS import TopoDS
from OCP.collections import IndexedDataMap_TopoDS_Shape_List_TopoDS_Shape_TopTools_ShapeMapHasher as \
    TopTools_IndexedDataMapOfShapeListOfShape
from OCP.collections import IndexedMap_TopoDS_Shape_TopTools_ShapeMapHasher as TopTools_IndexedMapOfShape
from OCP.collections import List_TopoDS_Shape as TopTools_ListOfShape


@dataclass
class MassProperties:
    volume: float                 # mm^3
    centre_of_mass: np.ndarray    # (3,) mm
    inertia_per_density: np.ndarray  # (3, 3) mm^5, about the centre of mass; x density = mass * mm^2
    area: float                   # mm^2, total face area


def mass_properties(shape, faces: list | None = None) -> MassProperties:
    """Volume, centre of mass and inertia of ``shape``; area of ``faces`` (default: all its faces)."""
    volume_props = GProp_GProps()
    BRepGProp.VolumeProperties_s(shape, volume_props)
    volume = volume_props.Mass()
    com = volume_props.CentreOfMass()
    matrix = volume_props.MatrixOfInertia()
    inertia = np.array([[matrix.Value(i, j) for j in (1, 2, 3)] for i in (1, 2, 3)])
    if volume < 0:  # a solid stored inside out: same body, reversed signs
        volume, inertia = -volume, -inertia
    area = 0.0
    for face in faces_of(shape) if faces is None else faces:
        surface_props = GProp_GProps()
        BRepGProp.SurfaceProperties_s(face, surface_props)
        area += surface_props.Mass()
    return MassProperties(volume=float(volume), centre_of_mass=np.array([com.X(), com.Y(), com.Z()]),
                          inertia_per_density=inertia, area=float(area))


def faces_of(shape) -> list:
    """The unique faces of a shape, in the deterministic order of OpenCASCADE's indexed map."""
    face_map = TopTools_IndexedMapOfShape()
    TopExp.MapShapes_s(shape, TopAbs_FACE, face_map)
    return [TopoDS.Face(face_map.FindKey(i)) for i in range(1, face_map.Extent() + 1)]


def merged_body(solids: list):
    """The solids of one rigid body split where they meet (OpenCASCADE's general fuse), and the faces
    of its outside: ``(shape, faces)``, or None when the fuse fails.

    Where two solids touch face to face, or overlap, the faces between them bound two solids and lie
    inside the body; every other face bounds one. The shape counts overlapping material once.
    """
    arguments = TopTools_ListOfShape()
    for solid in solids:
        arguments.Append(solid)
    fuse = BRepAlgoAPI_BuilderAlgo()
    fuse.SetArguments(arguments)
    fuse.SetRunParallel(False)  # deterministic, and the machine's cores belong to the batch workers
    fuse.Build()
    if not fuse.IsDone():
        return None
    shape = fuse.Shape()
    owners = TopTools_IndexedDataMapOfShapeListOfShape()
    TopExp.MapShapesAndAncestors_s(shape, TopAbs_FACE, TopAbs_SOLID, owners)
    faces = [TopoDS.Face(owners.FindKey(i)) for i in range(1, owners.Extent() + 1)
             if owners.FindFromIndex(i).Size() == 1]
    return (shape, faces) if faces else None


def tessellate(shape, faces: list, linear_deflection: float, angular_deflection: float):
    """Triangles of every face, wound so that normals point out of the material.

    Returns vertices (V, 3) mm, triangles (T, 3) int, and the face index of each triangle (T,).
    """
    BRepMesh_IncrementalMesh(shape, linear_deflection, False, angular_deflection, True)
    vertex_blocks, triangle_blocks, face_blocks = [], [], []
    offset = 0
    for index, face in enumerate(faces):
        location = TopLoc_Location()
        poly = BRep_Tool.Triangulation_s(face, location)
        if poly is None:
            continue
        trsf = location.Transformation()
        nodes = np.empty((poly.NbNodes(), 3))
        for i in range(poly.NbNodes()):
            p = poly.Node(i + 1).Transformed(trsf)
            nodes[i] = (p.X(), p.Y(), p.Z())
        tris = np.empty((poly.NbTriangles(), 3), dtype=np.int64)
        for i in range(poly.NbTriangles()):
            tris[i] = poly.Triangle(i + 1).Get()
        tris -= 1
        if face.Orientation() == TopAbs_REVERSED:
            tris = tris[:, ::-1]
        vertex_blocks.append(nodes)
        triangle_blocks.append(tris + offset)
        face_blocks.append(np.full(len(tris), index, dtype=np.int64))
        offset += len(nodes)
    if not triangle_blocks:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.vstack(vertex_blocks), np.vstack(triangle_blocks), np.concatenate(face_blocks)


@dataclass
class FaceGeometry:
    """What sampling needs to know of one face, with no OCP type in it."""

    index: int
    is_plane: bool
    uv_bounds: tuple          # (u0, u1, v0, v1)
    plane_origin: np.ndarray | None = None  # plane faces: point at (u, v) = (0, 0)
    plane_u: np.ndarray | None = None       # plane faces: unit vector of +u
    plane_v: np.ndarray | None = None       # plane faces: unit vector of +v
    plane_normal: np.ndarray | None = None  # plane faces: outward unit normal
    flat_normal: np.ndarray | None = None   # any face lying in a plane (also a planar B-spline): outward normal

    @property
    def is_flat(self) -> bool:
        return self.flat_normal is not None


class FaceEvaluator:
    """Evaluates points and outward normals of the faces of one shape at UV parameters."""

    def __init__(self, faces: list):
        self._faces = faces
        self._classifiers: dict[int, IntTools_FClass2d] = {}

    def geometry(self, index: int) -> FaceGeometry:
        face = self._faces[index]
        u0, u1, v0, v1 = BRepTools.UVBounds_s(face)
        adaptor = BRepAdaptor_Surface(face, True)
        geometry = FaceGeometry(index=index, is_plane=adaptor.GetType() == GeomAbs_Plane,
                                uv_bounds=(u0, u1, v0, v1))
        if geometry.is_plane:
            # The adaptor's plane already carries the face's location (its placement in the file).
            position = adaptor.Plane().Position()
            to_np = lambda d: np.array([d.X(), d.Y(), d.Z()])  # noqa: E731
            sign = -1.0 if face.Orientation() == TopAbs_REVERSED else 1.0
            geometry.plane_origin = to_np(position.Location())
            geometry.plane_u, geometry.plane_v = to_np(position.XDirection()), to_np(position.YDirection())
            # The surface's own normal is u x v; a mirrored plane's axis (Direction) points the other way.
            geometry.plane_normal = sign * np.cross(geometry.plane_u, geometry.plane_v)
            geometry.flat_normal = geometry.plane_normal
        else:
            # Exporters often write flat faces as B-spline patches; they are planes all the same, and
            # the planners treat planes much better (shared height maps, exact margins).
            check = GeomLib_IsPlanarSurface(BRep_Tool.Surface_s(face), 1e-7)
            if check.IsPlanar():
                u_mid, v_mid = (u0 + u1) / 2, (v0 + v1) / 2
                _, evaluated, ok = self.points_normals(index, np.array([[u_mid, v_mid]]))
                axis = check.Plan().Axis().Direction()
                normal = np.array([axis.X(), axis.Y(), axis.Z()])
                if ok[0]:
                    geometry.flat_normal = normal if normal @ evaluated[0] >= 0 else -normal
        return geometry

    def uv_of(self, index: int, point: np.ndarray) -> np.ndarray:
        """UV parameters of the surface point nearest to ``point``."""
        uv = ShapeAnalysis_Surface(BRep_Tool.Surface_s(self._faces[index])).ValueOfUV(gp_Pnt(*map(float, point)), 1e-6)
        return np.array([uv.X(), uv.Y()])

    def inside(self, index: int, uv: np.ndarray) -> np.ndarray:
        """True where a UV point lies inside the face's trimmed boundary (holes excluded)."""
        classifier = self._classifiers.get(index)
        if classifier is None:
            classifier = self._classifiers[index] = IntTools_FClass2d(self._faces[index], 1e-7)
        return np.fromiter((classifier.Perform(gp_Pnt2d(u, v)) == TopAbs_IN for u, v in uv),
                           dtype=bool, count=len(uv))

    def points_normals(self, index: int, uv: np.ndarray):
        """Exact surface points (K, 3) and outward unit normals (K, 3) at UV parameters."""
        evaluator = BRepGProp_Face(self._faces[index])
        points = np.empty((len(uv), 3))
        normals = np.empty((len(uv), 3))
        p, n = gp_Pnt(), gp_Vec()
        for k, (u, v) in enumerate(uv):
            evaluator.Normal(u, v, p, n)
            points[k] = (p.X(), p.Y(), p.Z())
            normals[k] = (n.X(), n.Y(), n.Z())
        length = np.linalg.norm(normals, axis=1)
        ok = length > 1e-12
        normals[ok] /= length[ok, None]
        return points, normals, ok

    def iso_lengths(self, index: int, lines: int = 5, points: int = 9):
        """Mean 3D lengths (mm) of the face's u and v iso-lines, taken at the centres of ``lines``
        equal bands of its UV box (centres, not edges: a sphere's edge iso-lines shrink to its poles)."""
        u0, u1, v0, v1 = BRepTools.UVBounds_s(self._faces[index])
        centres = (np.arange(lines) + 0.5) / lines
        along = np.linspace(0.0, 1.0, points)
        lengths = []
        for fixed_u in (False, True):
            a, b = np.meshgrid(centres, along, indexing="ij")  # a: which line, b: position along it
            if fixed_u:
                uv = np.column_stack([u0 + a.ravel() * (u1 - u0), v0 + b.ravel() * (v1 - v0)])
            else:
                uv = np.column_stack([u0 + b.ravel() * (u1 - u0), v0 + a.ravel() * (v1 - v0)])
            pts, _, _ = self.points_normals(index, uv)
            grid = pts.reshape(lines, points, 3)
            lengths.append(float(np.linalg.norm(np.diff(grid, axis=1), axis=2).sum(axis=1).mean()))
        along_u, along_v = lengths
        return along_u, along_v
