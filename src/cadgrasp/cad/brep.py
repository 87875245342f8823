"""B-rep queries that return plain numpy arrays: mass properties, tessellation, faces and UV evaluation."""
from __future__ import annotations

import io
from dataclasses import dataclass

import numpy as np
from OCP.BRep import BRep_Builder, BRep_Tool
from OCP.BRepAdaptor import BRepAdaptor_Surface
from OCP.BRepAlgoAPI import BRepAlgoAPI_BuilderAlgo
from OCP.BRepGProp import BRepGProp, BRepGProp_Face
from OCP.BRepMesh import BRepMesh_IncrementalMesh
from OCP.BRepTools import BRepTools
from OCP.BinTools import BinTools_ShapeSet
from OCP.GeomAbs import GeomAbs_Cone, GeomAbs_Cylinder, GeomAbs_Plane, GeomAbs_Sphere, GeomAbs_Torus
from OCP.GeomLib import GeomLib_IsPlanarSurface
from OCP.ShapeAnalysis import ShapeAnalysis_Surface
from OCP.gp import gp_Pnt, gp_Pnt2d, gp_Vec
from OCP.GProp import GProp_GProps
from OCP.IntTools import IntTools_FClass2d
from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE, TopAbs_IN, TopAbs_REVERSED, TopAbs_SOLID
from OCP.TopExp import TopExp
from OCP.TopLoc import TopLoc_Location
from OCP.TopoDS import TopoDS, TopoDS_Compound, TopoDS_Face
from OCP.collections import IndexedDataMap_TopoDS_Shape_List_TopoDS_Shape_TopTools_ShapeMapHasher as \
    TopTools_IndexedDataMapOfShapeListOfShape
from OCP.collections import IndexedMap_TopoDS_Shape_TopTools_ShapeMapHasher as TopTools_IndexedMapOfShape
from OCP.collections import List_TopoDS_Shape as TopTools_ListOfShape

from cadgrasp.cad import classify

#: Surfaces whose points ``FaceEvaluator._analytic_points`` computes in closed form, and the adaptor
#: method that gives each one's shape.
_ANALYTIC = {GeomAbs_Cylinder: "Cylinder", GeomAbs_Cone: "Cone", GeomAbs_Sphere: "Sphere", GeomAbs_Torus: "Torus"}


@dataclass
class MassProperties:
    volume: float                 # mm^3
    centre_of_mass: np.ndarray    # (3,) mm
    inertia_per_density: np.ndarray  # (3, 3) mm^5, about the centre of mass; x density = mass * mm^2
    area: float                   # mm^2, total face area
    face_areas: np.ndarray | None = None  # (F,) mm^2, each face's area, in the order of ``faces``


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
    face_areas = []
    for face in faces_of(shape) if faces is None else faces:
        surface_props = GProp_GProps()
        BRepGProp.SurfaceProperties_s(face, surface_props)
        face_areas.append(surface_props.Mass())
        area += face_areas[-1]
    return MassProperties(volume=float(volume), centre_of_mass=np.array([com.X(), com.Y(), com.Z()]),
                          inertia_per_density=inertia, area=float(area), face_areas=np.array(face_areas))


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


@dataclass
class FaceMesh:
    """One face's triangulation: ``nodes`` (V, 3) mm in the part frame, their surface parameters
    ``uv`` (V, 2) (None where not read: plane faces, whose UV are their in-plane coordinates), and
    ``triangles`` (T, 3) node indices as OpenCASCADE wound them."""

    nodes: np.ndarray
    uv: np.ndarray | None
    triangles: np.ndarray


def tessellate(shape, faces: list, linear_deflection: float, angular_deflection: float, uv_faces=()):
    """Triangles of every face, wound so that normals point out of the material.

    Returns vertices (V, 3) mm, triangles (T, 3) int, the face index of each triangle (T,), and each
    face's FaceMesh (None for a face OpenCASCADE could not mesh), with the UV nodes of the faces
    whose index is in ``uv_faces``."""
    BRepMesh_IncrementalMesh(shape, linear_deflection, False, angular_deflection, True)
    vertex_blocks, triangle_blocks, face_blocks = [], [], []
    meshes = face_meshes(faces, uv_faces)
    offset = 0
    for index, (face, mesh) in enumerate(zip(faces, meshes)):
        if mesh is None:
            continue
        tris = mesh.triangles[:, ::-1] if face.Orientation() == TopAbs_REVERSED else mesh.triangles
        vertex_blocks.append(mesh.nodes)
        triangle_blocks.append(tris + offset)
        face_blocks.append(np.full(len(tris), index, dtype=np.int64))
        offset += len(mesh.nodes)
    if not triangle_blocks:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), np.zeros(0, dtype=np.int64), meshes
    return np.vstack(vertex_blocks), np.vstack(triangle_blocks), np.concatenate(face_blocks), meshes


def face_meshes(faces: list, uv_faces=()) -> list:
    """Each face's stored triangulation as a FaceMesh (None where it has none), with its UV nodes
    where the face's index is in ``uv_faces``.

    OCP reads a triangulation one node and one triangle per call (about 0.3 s per 100,000 nodes),
    so the faces whose triangulation sits at the face's own frame (an identity location, the rule
    after ``reader.read_step``) are read at once from OpenCASCADE's binary shape format instead
    (``_binary_meshes``): the same doubles and indices, checked against each triangulation's
    counts and end nodes. Other faces, and every face when the check fails, are read per node.
    """
    uv_faces = set(uv_faces)
    located = []
    for face in faces:
        location = TopLoc_Location()
        poly = BRep_Tool.Triangulation_s(face, location)
        located.append(poly if poly is not None and location.IsIdentity() else None)
    held = [poly for poly in located if poly is not None]
    bulk = _binary_meshes(held) if held else []
    if bulk is None:
        bulk, located = [], [None] * len(faces)
    read = iter(bulk)
    meshes = []
    for index, (face, poly) in enumerate(zip(faces, located)):
        with_uv = index in uv_faces
        if poly is None:
            meshes.append(_face_mesh(face, with_uv))
            continue
        nodes, uv, triangles = next(read)
        meshes.append(FaceMesh(nodes, uv if with_uv else None, triangles))
    return meshes


#: The layout ``_binary_meshes`` reads: OpenCASCADE's binary shape format of this version, where a
#: triangulation is int32 node and triangle counts, a UV flag byte, a normals flag byte, a float64
#: deflection, then float64 nodes (x, y, z), float64 UV nodes (u, v) when flagged, and int32
#: triangles (three 1-based node indices), all little-endian.
_BINARY_FORMAT = 4


def _binary_meshes(polys: list) -> list | None:
    """``[(nodes (V, 3) float mm, uv (V, 2) float or None, triangles (T, 3) int 0-based)]`` of the
    triangulations ``polys``, in order, from one binary write of them all (each held by a bare
    face of one compound); None when the stream is not laid out as ``_BINARY_FORMAT`` says."""
    builder, compound = BRep_Builder(), TopoDS_Compound()
    builder.MakeCompound(compound)
    for poly in polys:
        holder = TopoDS_Face()
        builder.MakeFace(holder, poly)
        builder.Add(compound, holder)
    shape_set = BinTools_ShapeSet()
    shape_set.SetFormatNb(_BINARY_FORMAT)
    shape_set.SetWithTriangles(True)
    shape_set.SetWithNormals(False)
    if shape_set.FormatNb() != _BINARY_FORMAT:
        return None
    shape_set.Add(compound)
    stream = io.BytesIO()
    shape_set.WriteTriangulation(stream)
    data = stream.getvalue()
    start = data.find(b"\n") + 1
    head = data[:start].split()
    if len(head) != 2 or head[0] != b"Triangulations" or head[1] != str(len(polys)).encode():
        return None
    out, at = [], start
    for poly in polys:
        read = _binary_mesh(data, at, poly)
        if read is None:
            return None
        at = read[3]
        out.append(read[:3])
    return out if at == len(data) else None


def _binary_mesh(data: bytes, at: int, poly):
    """One triangulation of ``_binary_meshes``'s stream from byte ``at``: (nodes, uv, triangles,
    the byte after it), or None when its counts or end nodes are not ``poly``'s."""
    if at + 18 > len(data):
        return None
    counts = np.frombuffer(data, "<i4", 2, at)
    nodes_n, triangles_n, has_uv, has_normals = int(counts[0]), int(counts[1]), data[at + 8], data[at + 9]
    at += 18
    size = nodes_n * (24 + 16 * (has_uv == 1)) + triangles_n * 12
    if (nodes_n, triangles_n) != (poly.NbNodes(), poly.NbTriangles()) or has_normals != 0 or has_uv > 1 \
            or at + size > len(data) or nodes_n == 0:
        return None
    nodes = np.frombuffer(data, "<f8", 3 * nodes_n, at).reshape(-1, 3).astype(float)
    at += 24 * nodes_n
    uv = None
    if has_uv:
        uv = np.frombuffer(data, "<f8", 2 * nodes_n, at).reshape(-1, 2).astype(float)
        at += 16 * nodes_n
    triangles = np.frombuffer(data, "<i4", 3 * triangles_n, at).reshape(-1, 3).astype(np.int64) - 1
    at += 12 * triangles_n
    if tuple(nodes[0]) != poly.Node(1).Coord() or tuple(nodes[-1]) != poly.Node(nodes_n).Coord():
        return None
    return nodes, uv, triangles, at


def _face_mesh(face, with_uv: bool) -> FaceMesh | None:
    """The triangulation OpenCASCADE stored on ``face``, as arrays (one call per node and triangle)."""
    location = TopLoc_Location()
    poly = BRep_Tool.Triangulation_s(face, location)
    if poly is None:
        return None
    count = poly.NbNodes()
    node = poly.Node
    if location.IsIdentity():
        nodes = [node(i).Coord() for i in range(1, count + 1)]
    else:
        trsf = location.Transformation()
        nodes = [node(i).Transformed(trsf).Coord() for i in range(1, count + 1)]
    triangle = poly.Triangle
    tris = np.array([triangle(i).Get() for i in range(1, poly.NbTriangles() + 1)], dtype=np.int64).reshape(-1, 3) - 1
    uv = None
    if with_uv and poly.HasUVNodes():
        uv_node = poly.UVNode
        uv = np.array([uv_node(i).Coord() for i in range(1, count + 1)], dtype=float).reshape(-1, 2)
    return FaceMesh(np.array(nodes, dtype=float).reshape(-1, 3), uv, tris)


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
        self._geometries: dict[int, FaceGeometry] = {}
        self._surface_evaluators: dict[int, BRepGProp_Face] = {}
        #: Each face's mesh outline (``_outline``), made on first need.
        self._outlines: dict[int, tuple | None] = {}
        #: Set when the shape is meshed and weighed (``use_mesh``, ``use_areas``): each face's
        #: FaceMesh (or None), the mesh's chord tolerance (mm) and each face's area (mm^2). Without
        #: them ``inside_grid`` asks the exact classifier about every point.
        self.meshes: list | None = None
        self.chord_mm: float = 0.0
        self.face_areas: np.ndarray | None = None

    def use_mesh(self, meshes: list, chord_mm: float) -> None:
        """The faces' FaceMeshes (None where a face has none) and the mesh's chord tolerance, mm."""
        self.meshes, self.chord_mm, self._outlines = meshes, chord_mm, {}

    def use_areas(self, face_areas: np.ndarray) -> None:
        """The faces' areas (F,) mm^2."""
        self.face_areas, self._outlines = face_areas, {}

    def geometry(self, index: int) -> FaceGeometry:
        """The face's FaceGeometry (made once)."""
        if index not in self._geometries:
            self._geometries[index] = self._geometry(index)
        return self._geometries[index]

    def _geometry(self, index: int) -> FaceGeometry:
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
        """True where a UV point lies inside the face's trimmed boundary (holes excluded): the exact
        classifier, one per face, made on first need."""
        if len(uv) == 0:
            return np.zeros(0, dtype=bool)
        classifier = self._classifiers.get(index)
        if classifier is None:
            classifier = self._classifiers[index] = IntTools_FClass2d(self._faces[index], 1e-7)
        return np.fromiter((classifier.Perform(gp_Pnt2d(u, v)) == TopAbs_IN for u, v in uv),
                           dtype=bool, count=len(uv))

    def inside_grids(self, indices: list, grids: list) -> list:
        """For faces ``indices`` and a UV grid ``(us (nu,), vs (nv,))`` (each increasing) of each:
        ``inside`` at every grid point, (nu, nv) bool per face, the same answers: all faces' grids
        at once against their mesh outlines (``classify.grids_inside``) where a point is clear of
        its outline, the exact classifier near it and on faces without a usable mesh."""
        out = [None] * len(indices)
        self._make_outlines(indices)
        outlined = [(k, outline) for k, outline in enumerate(self._outline(index) for index in indices) if outline]
        classified = classify.grids_inside([grids[k] for k, _ in outlined], [outline for _, outline in outlined])
        for (k, _), (inside, unsure) in zip(outlined, classified):
            rows, cols = np.nonzero(unsure)
            if len(rows):
                us, vs = grids[k]
                inside[rows, cols] = self.inside(indices[k], np.column_stack([us[rows], vs[cols]]))
            out[k] = inside
        for k, index in enumerate(indices):
            if out[k] is None:
                us, vs = grids[k]
                uv = np.column_stack([np.repeat(us, len(vs)), np.tile(vs, len(us))])
                out[k] = self.inside(index, uv).reshape(len(us), len(vs))
        return out

    def inside_points(self, index: int, uv: np.ndarray) -> np.ndarray:
        """``inside`` for a few scattered UV points (K, 2): the same answers, from the mesh outline
        where a point is clear of it."""
        if len(uv) == 0:
            return np.zeros(0, dtype=bool)
        outline = self._outline(index)
        if outline is None:
            return self.inside(index, uv)
        inside, unsure = classify.points_inside(uv, *outline)
        if unsure.any():
            inside[unsure] = self.inside(index, uv[unsure])
        return inside

    def _outline(self, index: int):
        """The face's mesh outline in UV (S, 2, 2) and its band (2,), or None (``classify.Outlines``),
        made on first need."""
        self._make_outlines([index])
        return self._outlines[index]

    def _make_outlines(self, indices) -> None:
        """The outlines of the faces ``indices`` not made yet, made at once (``classify.outlines``)
        and kept per face. A face's outline depends on its own mesh alone, so the faces one process
        samples are all it outlines (a reader that samples the plane faces skips the curved faces'
        many triangles)."""
        wanted = sorted({index for index in indices if index not in self._outlines})
        if not wanted:
            return
        if self.meshes is None or self.face_areas is None:
            self._outlines.update(dict.fromkeys(wanted))
            return
        count = len(self._faces)
        meshes, uvs = [None] * count, [None] * count
        # The faces not asked for have no mesh here, so no outline: any positive size will do.
        tolerance, uv_size, plane = np.ones(count), np.ones((count, 2)), np.zeros(count, dtype=bool)
        for index in wanted:
            geometry, mesh = self.geometry(index), self.meshes[index]
            if mesh is not None and geometry.is_plane:  # a plane's parameters are its in-plane coordinates
                uvs[index] = (mesh.nodes - geometry.plane_origin) @ np.column_stack([geometry.plane_u, geometry.plane_v])
            else:
                uvs[index] = None if mesh is None else mesh.uv
            meshes[index] = mesh
            tolerance[index] = self.chord_mm + BRep_Tool.MaxTolerance_s(self._faces[index], TopAbs_EDGE)
            u0, u1, v0, v1 = geometry.uv_bounds
            uv_size[index], plane[index] = (u1 - u0, v1 - v0), geometry.is_plane
        made = classify.outlines(meshes, uvs, plane, tolerance, self.face_areas, uv_size)
        self._outlines.update((index, made.of(index)) for index in wanted)

    def points_normals(self, index: int, uv: np.ndarray):
        """Exact surface points (K, 3) and outward unit normals (K, 3) at UV parameters."""
        if len(uv) == 0:
            return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=bool)
        evaluator = self._surface_evaluators.get(index)
        if evaluator is None:
            evaluator = self._surface_evaluators[index] = BRepGProp_Face(self._faces[index])
        p, n = gp_Pnt(), gp_Vec()
        normal, point_of, normal_of = evaluator.Normal, p.Coord, n.Coord
        evaluated = []
        for u, v in uv.tolist():
            normal(u, v, p, n)
            evaluated.append(point_of())
            evaluated.append(normal_of())
        evaluated = np.array(evaluated, dtype=float).reshape(len(uv), 2, 3)
        points, normals = np.ascontiguousarray(evaluated[:, 0]), np.ascontiguousarray(evaluated[:, 1])
        length = np.linalg.norm(normals, axis=1)
        ok = length > 1e-12
        normals[ok] /= length[ok, None]
        return points, normals, ok

    def _analytic_points(self, index: int, uv: np.ndarray) -> np.ndarray | None:
        """Surface points (K, 3) at UV (K, 2) from the closed form of a cylinder, cone, sphere or
        torus (OpenCASCADE's parametrisations), all at once; None for any other surface. They
        match OpenCASCADE's points to a few units of the last digit: good for lengths, not for
        samples, which take OpenCASCADE's own (``points_normals``)."""
        adaptor = BRepAdaptor_Surface(self._faces[index], False)
        kind = adaptor.GetType()
        if kind not in _ANALYTIC:
            return None
        shape = getattr(adaptor, _ANALYTIC[kind])()
        frame = shape.Position()
        axes = [np.array(d.Coord()) for d in (frame.XDirection(), frame.YDirection(), frame.Direction())]
        u, v = uv[:, :1], uv[:, 1:]
        around = np.cos(u) * axes[0] + np.sin(u) * axes[1]
        if kind == GeomAbs_Cylinder:
            offset = shape.Radius() * around + v * axes[2]
        elif kind == GeomAbs_Cone:
            angle = shape.SemiAngle()
            offset = (shape.RefRadius() + v * np.sin(angle)) * around + v * np.cos(angle) * axes[2]
        elif kind == GeomAbs_Sphere:
            offset = shape.Radius() * (np.cos(v) * around + np.sin(v) * axes[2])
        else:
            offset = (shape.MajorRadius() + shape.MinorRadius() * np.cos(v)) * around + shape.MinorRadius() * np.sin(v) * axes[2]
        return np.array(frame.Location().Coord()) + offset

    def iso_lengths(self, index: int, lines: int = 5, points: int = 9):
        """Mean 3D lengths (mm) of the face's u and v iso-lines, taken at the centres of ``lines``
        equal bands of its UV box (centres, not edges: a sphere's edge iso-lines shrink to its poles)."""
        u0, u1, v0, v1 = BRepTools.UVBounds_s(self._faces[index])
        centres = (np.arange(lines) + 0.5) / lines
        along = np.linspace(0.0, 1.0, points)
        a, b = (x.ravel() for x in np.meshgrid(centres, along, indexing="ij"))  # a: which line, b: where on it
        uv = np.vstack([np.column_stack([u0 + b * (u1 - u0), v0 + a * (v1 - v0)]),    # u iso-lines (v fixed)
                        np.column_stack([u0 + a * (u1 - u0), v0 + b * (v1 - v0)])])   # v iso-lines (u fixed)
        pts = self._analytic_points(index, uv)
        if pts is None:
            pts, _, _ = self.points_normals(index, uv)
        grid = pts.reshape(2, lines, points, 3)
        along_u, along_v = (float(x) for x in np.linalg.norm(np.diff(grid, axis=2), axis=3).sum(axis=2).mean(axis=1))
        return along_u, along_v
