"""Assemblies: every solid sampled, meshed and weighed at its placement in the file (nested links,
repeated instances, mirrored instances), faces where solids touch left out of the body, and
``--per-solid`` (one grasp file per solid, its placement recorded)."""
import json
import os

import jsonschema
import numpy as np
import pytest
import trimesh

from cadgrasp import load_part
from cadgrasp.batch import run_batch
from cadgrasp.cad import shapes
from cadgrasp.cad.brep import mass_properties
from cadgrasp.cad.reader import read_step
from cadgrasp.core.errors import InputError
from cadgrasp.export import load_schema
from cadgrasp.io.file_names import solid_file_names
from cadgrasp.part.model import SolidOrigin, load_solids
from cadgrasp.planning.pipeline import plan
from cadgrasp.families.gripper import planner as gripper
from cadgrasp.families.planning import PlanContext, PlanOptions
from cadgrasp.geometry.raycast import RayCaster
from cadgrasp.part.sampling import sample_surface

from conftest import SHARED_CAD

#: The on-mesh test: a ray cast back along the sample's normal from this far outside (mm) ...
STANDOFF_MM = 2.0
#: ... meets a mesh triangle facing the same way within this distance (mm) of the sample.
ON_MESH_MM = 0.2
MIN_ON_MESH = 0.97
CUPS = [{"name": "cup 6", "type": "suction", "diameter_mm": 6, "penetration_mm": 0.3, "rated_torque_nm": 0.05},
        {"name": "cup 10", "type": "suction", "diameter_mm": 10, "penetration_mm": 0.5, "rated_torque_nm": 0.2},
        {"name": "cup 15", "type": "suction", "diameter_mm": 15, "penetration_mm": 0.5, "rated_torque_nm": 0.5},
        {"name": "cup 30", "type": "suction", "diameter_mm": 30, "penetration_mm": 1.0, "rated_torque_nm": 2.0}]
MULTI_SOLID_FILES = ["caxif_as1_assembly.stp", "caxif_pm4_pump_assembly.stp", "occt_ball_valve_assembly.step",
                     "pyocc_as1_pe203_inch_quirk.stp", "sparkfun_de9_male.step", "trimesh_box_sides_inch.step"]


def on_mesh(mesh: trimesh.Trimesh, points: np.ndarray, normals: np.ndarray, first_hit_only: bool) -> np.ndarray:
    """True where the ray from ``STANDOFF_MM`` outside back along the normal meets ``mesh`` within
    ``ON_MESH_MM`` of the point on a triangle facing the normal's way: the first hit, or (when another
    solid stands closer than the standoff) any hit. trimesh's own intersector, not cadgrasp's."""
    origins = points + STANDOFF_MM * normals
    hits, ray, tri = mesh.ray.intersects_location(origins, -normals, multiple_hits=not first_hit_only)
    distance = np.linalg.norm(hits - origins[ray], axis=1)
    good = (np.abs(distance - STANDOFF_MM) <= ON_MESH_MM) & \
        (np.einsum("ij,ij->i", mesh.face_normals[tri], normals[ray]) > 0.5)
    if first_hit_only:
        return np.isin(np.arange(len(points)), ray[good])
    found = np.zeros(len(points), dtype=bool)
    found[ray[good]] = True
    return found


def fused_properties(solids):
    """Mass properties of the solids fused into one (OpenCASCADE's Boolean fuse, not cadgrasp's path)."""
    return mass_properties(shapes.fuse_all(solids))


def assert_same_mass_properties(part, props, rtol=1e-6):
    assert part.volume == pytest.approx(props.volume, rel=rtol)
    scale = float(np.linalg.norm(part.extent))
    np.testing.assert_allclose(part.centre_of_mass, props.centre_of_mass, atol=rtol * scale)
    inertia = props.inertia_per_density * part.density / 1000.0
    np.testing.assert_allclose(part.inertia, inertia, atol=rtol * np.abs(inertia).max() * 10)


def moved_poles(samples, reference, mm: float = 2.0) -> list:
    """The points (mm) of ``samples`` and ``reference`` that are not in the other, after checking
    that they pair up as one plane face's pole on either side: the same plane and normal, within
    ``mm`` of each other. Everything else must be identical. A pole lies anywhere on a plateau of
    the face's room (a rectangle's middle segment), and the face outlines of an assembly and of its
    fused solid come from different meshes, so the search may end at another point of it."""
    key = lambda s: set(map(tuple, np.round(np.column_stack([s.points, s.normals]), 6)))  # noqa: E731
    mine, theirs = key(samples), key(reference)
    only_mine, only_theirs = sorted(mine - theirs), sorted(theirs - mine)
    assert len(only_mine) == len(only_theirs)
    for a in map(np.array, only_mine):
        partners = [b for b in map(np.array, only_theirs) if np.allclose(a[3:], b[3:], atol=1e-6)
                    and abs(a[:3] @ a[3:] - b[:3] @ b[3:]) < 1e-6 and np.linalg.norm(a[:3] - b[:3]) < mm]
        assert partners, f"sample {a} of the assembly has no pole partner in the fused solid"
    return [p[:3] for p in only_mine + only_theirs]


# --------------------------------------------------------------------------- assemblies built here

BASE = (60.0, 40.0, 10.0)
BLOCK = (20.0, 16.0, 12.0)
BLOCK_PLACEMENT = shapes.placement((0, 0, 1), 30.0, (30.0, 20.0, BASE[2] + BLOCK[2] / 2))


@pytest.fixture(scope="module")
def two_boxes(tmp_path_factory):
    """A block standing on a base, placed by links with a rotation and a translation, and the same
    two solids fused into one part."""
    folder = tmp_path_factory.mktemp("two_boxes")
    base = shapes.Product("base plate", shapes.box(*BASE))
    block = shapes.Product("block", shapes.centred_box(*BLOCK))
    assembly = shapes.write_assembly_step(
        shapes.Assembly("pair", [(base, np.eye(4)), (block, BLOCK_PLACEMENT)]), str(folder / "pair.step"))
    fused = shapes.fuse(shapes.box(*BASE),
                        shapes.translated(shapes.rotated(shapes.centred_box(*BLOCK), degrees=30.0),
                                          *BLOCK_PLACEMENT[:3, 3]))
    return assembly, shapes.write_step(fused, str(folder / "pair_fused.step"))


WEDGE = [(0.0, 0.0), (30.0, 0.0), (0.0, 20.0)]
WEDGE_HEIGHT = 8.0
#: (4, 4) placements of the wedge in the file frame: as built, turned and moved, and mirrored inside
#: a sub-assembly that is itself placed (two links between it and the file frame).
SUB_PLACEMENT = shapes.placement((1, 0, 0), 90.0, (0.0, 60.0, 5.0))
MIRRORED_IN_SUB = shapes.placement(mirror_normal=(1, 0, 0), translation=(-10.0, 0.0, 0.0))
WEDGE_PLACEMENTS = [np.eye(4), shapes.placement((0, 0, 1), 90.0, (100.0, 0.0, 0.0)),
                    SUB_PLACEMENT @ MIRRORED_IN_SUB]


@pytest.fixture(scope="module")
def wedges(tmp_path_factory):
    """One wedge product instanced three times: directly, turned, and mirrored in a sub-assembly."""
    folder = tmp_path_factory.mktemp("wedges")
    wedge = shapes.Product("wedge", shapes.prism(WEDGE, WEDGE_HEIGHT))
    sub = shapes.Assembly("mirror side", [(wedge, MIRRORED_IN_SUB)])
    root = shapes.Assembly("wedge set", [(wedge, WEDGE_PLACEMENTS[0]), (wedge, WEDGE_PLACEMENTS[1]),
                                         (sub, SUB_PLACEMENT)])
    return shapes.write_assembly_step(root, str(folder / "wedges.step"))


def wedge_corners(matrix: np.ndarray) -> np.ndarray:
    corners = np.array([(x, y, z) for x, y in WEDGE for z in (0.0, WEDGE_HEIGHT)])
    return corners @ matrix[:3, :3].T + matrix[:3, 3]


def test_faces_of_a_located_solid_are_evaluated_at_its_location():
    """A plane face's adaptor already carries the face's location; applying it again put every plane
    sample of an instanced solid at twice its placement."""
    from cadgrasp.cad.brep import FaceEvaluator, faces_of

    solid = shapes.located(shapes.box(10, 20, 30), BLOCK_PLACEMENT)
    evaluator = FaceEvaluator(faces_of(solid))
    for index in range(6):
        geometry = evaluator.geometry(index)
        u0, u1, v0, v1 = geometry.uv_bounds
        uv = np.array([[(u0 + u1) / 2, (v0 + v1) / 2]])
        point = geometry.plane_origin + uv[0, 0] * geometry.plane_u + uv[0, 1] * geometry.plane_v
        exact, normal, _ = evaluator.points_normals(index, uv)
        np.testing.assert_allclose(point, exact[0], atol=1e-9)
        np.testing.assert_allclose(geometry.plane_normal, normal[0], atol=1e-9)
        local = (point - BLOCK_PLACEMENT[:3, 3]) @ BLOCK_PLACEMENT[:3, :3]
        assert np.any(np.isclose(local, 0.0, atol=1e-9) | np.isclose(local, [10, 20, 30], atol=1e-9))


def test_assembly_in_a_wrong_unit_scales_solids_and_placements(wedges):
    parts = load_solids(wedges, unit="inch")
    whole = load_part(wedges, unit="inch", allow_assembly=True)
    assert whole.volume == pytest.approx(3 * 30.0 * 20.0 / 2 * WEDGE_HEIGHT * 25.4 ** 3, rel=1e-9)
    for part, matrix in zip(parts, WEDGE_PLACEMENTS):
        np.testing.assert_allclose(part.solid.placement[:3, 3], 25.4 * matrix[:3, 3], atol=1e-6)
        assert part.volume == pytest.approx(whole.volume / 3, rel=1e-9)


def test_assembly_refusal_names_both_options(two_boxes):
    with pytest.raises(InputError) as error:
        load_part(two_boxes[0])
    assert "--allow-assembly" in str(error.value) and "--per-solid" in str(error.value)


def test_assembly_links_are_counted_in_any_case(two_boxes):
    from cadgrasp.cad.reader import assembly_links

    text = open(two_boxes[0], "rb").read()
    assert assembly_links(text) == 2 and text.count(b"NEXT_ASSEMBLY_USAGE_OCCURRENCE") == 2
    assert assembly_links(b"#7=next_Assembly_usage_occurrence\t ('1','a','',#5,#6,$);#8=NEXT_ASSEMBLY_USAGE_OCCURRENCE("
                          b"'2');NEXT_ASSEMBLY_USAGE_OCCURRENCE_X(") == 2
    assert assembly_links(b"#1=PRODUCT('NEXT_ASSEMBLY_USAGE','',$);") == 0


def test_two_boxes_weigh_and_sample_like_their_fused_solid(two_boxes):
    assembly, fused = (load_part(two_boxes[0], allow_assembly=True), load_part(two_boxes[1]))
    assert assembly.n_solids == 2
    volume = np.prod(BASE) + np.prod(BLOCK)
    assert assembly.volume == pytest.approx(volume, rel=1e-9)
    assert_same_mass_properties(assembly, fused_properties(read_step(two_boxes[1]).solids), rtol=1e-9)
    # The touching square is inside the body: its area is not on the outside.
    assert assembly.area == pytest.approx(fused.area, rel=1e-9)
    assert assembly.area == pytest.approx(2 * (BASE[0] * BASE[1] + BASE[0] * BASE[2] + BASE[1] * BASE[2])
                                          + 2 * BLOCK[2] * (BLOCK[0] + BLOCK[1]), rel=1e-9)
    assert assembly.mesh.volume == pytest.approx(volume, rel=1e-6)
    samples = sample_surface(assembly)
    assert on_mesh(assembly.mesh, samples.points, samples.normals, first_hit_only=True).mean() >= 0.999
    # No sample lies on the touching faces: not on the base's top under the block, not on its bottom.
    local = (samples.points - BLOCK_PLACEMENT[:3, 3]) @ BLOCK_PLACEMENT[:3, :3]
    under_block = (np.abs(local[:, 0]) < BLOCK[0] / 2) & (np.abs(local[:, 1]) < BLOCK[1] / 2)
    assert not np.any(under_block & (np.abs(samples.points[:, 2] - BASE[2]) < 1e-6))
    reference = sample_surface(fused)
    moved = moved_poles(samples, reference)
    assert len(moved) <= np.unique(reference.face[reference.planar]).size


def test_two_boxes_give_the_grasps_of_their_fused_solid(two_boxes):
    options = PlanOptions(cluster=False)
    assembly = plan(two_boxes[0], allow_assembly=True, options=options)
    fused = plan(two_boxes[1], options=options)
    for mine, theirs in zip(assembly.grasp_sets, fused.grasp_sets):
        if mine.tool.family == "gripper":
            continue  # its search budget follows the sample order, which the face order sets
        key = lambda g: sorted(map(tuple, np.round(np.column_stack([g.positions, g.approach, g.score]), 5)))  # noqa: E731
        assert key(mine) == key(theirs), mine.tool.name
    # Grippers: the same antipodal pairs. A face between the two boxes would be an exit point of
    # every ray from the base's top and the block's sides: a jaw pressing inside the body.
    pairs = [gripper._contact_pairs(PlanContext(part=r.part, samples=r.samples, caster=RayCaster(r.part.mesh),
                                                options=options), 200.0) for r in (assembly, fused)]
    moved = moved_poles(assembly.samples, fused.samples)
    key = lambda p: sorted(t for t in map(tuple, np.round(np.column_stack([p["a"], p["b"]]), 4))  # noqa: E731
                           if not any(np.allclose(t[:3], m, atol=1e-4) for m in moved))
    assert key(pairs[0]) == key(pairs[1])
    for mine, theirs in zip(assembly.grasp_sets, fused.grasp_sets):
        if mine.tool.family == "gripper":
            assert abs(len(mine) - len(theirs)) <= 0.05 * len(theirs)
            # The best grasp's robustness is a share of perturbed placements, whose pairs follow the
            # sample order too: the two may differ by a step or two of W_ROBUSTNESS / K.
            assert mine.score.max(initial=0) == pytest.approx(theirs.score.max(initial=0), abs=0.015)


def test_instanced_and_mirrored_solids_sit_where_the_file_puts_them(wedges):
    part = load_part(wedges, allow_assembly=True)
    assert part.n_solids == 3
    volume = 3 * 30.0 * 20.0 / 2 * WEDGE_HEIGHT
    assert part.volume == pytest.approx(volume, rel=1e-9)
    assert part.mesh.volume == pytest.approx(volume, rel=1e-6)  # every instance wound outward
    corners = np.vstack([wedge_corners(m) for m in WEDGE_PLACEMENTS])
    np.testing.assert_allclose(part.mesh.bounds, [corners.min(axis=0), corners.max(axis=0)], atol=1e-6)
    centroid = np.array([10.0, 20.0 / 3, WEDGE_HEIGHT / 2, 1.0])
    expected_com = np.mean([(m @ centroid)[:3] for m in WEDGE_PLACEMENTS], axis=0)
    np.testing.assert_allclose(part.centre_of_mass, expected_com, atol=1e-6)
    assert_same_mass_properties(part, fused_properties(read_step(wedges, allow_assembly=True).solids), rtol=1e-9)
    samples = sample_surface(part)
    assert on_mesh(part.mesh, samples.points, samples.normals, first_hit_only=True).mean() >= 0.999
    # Every sample's normal points out of the material: just outside, no instance contains it.
    for matrix in WEDGE_PLACEMENTS:
        local = (samples.points + 0.05 * samples.normals - matrix[:3, 3]) @ matrix[:3, :3]
        x, y, z = local.T
        inside = (x > 0) & (y > 0) & (x / 30.0 + y / 20.0 < 1) & (z > 0) & (z < WEDGE_HEIGHT)
        assert not inside.any()


def test_per_solid_parts_carry_their_placement(wedges):
    parts = load_solids(wedges)
    assert [p.solid.index for p in parts] == [0, 1, 2] and {p.solid.count for p in parts} == {3}
    assert {p.solid.name for p in parts} == {"wedge"}
    assert solid_file_names([p.solid for p in parts]) == ["wedge_1", "wedge_2", "wedge_3"]
    for part, matrix in zip(parts, WEDGE_PLACEMENTS):
        placement = part.solid.placement
        np.testing.assert_allclose(placement[:3, :3] @ placement[:3, :3].T, np.eye(3), atol=1e-9)
        assert np.linalg.det(placement[:3, :3]) == pytest.approx(1.0)  # rigid, even for the mirrored one
        assert part.volume == pytest.approx(30.0 * 20.0 / 2 * WEDGE_HEIGHT, rel=1e-9)
        # Put back by its placement, the part's mesh is the instance in the file.
        placed = part.mesh.vertices @ placement[:3, :3].T + placement[:3, 3]
        corners = wedge_corners(matrix)
        np.testing.assert_allclose([placed.min(axis=0), placed.max(axis=0)],
                                   [corners.min(axis=0), corners.max(axis=0)], atol=1e-6)
        samples = sample_surface(part)
        assert on_mesh(part.mesh, samples.points, samples.normals, first_hit_only=True).mean() >= 0.999


def test_solid_file_names_are_safe_and_unique():
    solids = [SolidOrigin(i, 5, name, np.eye(4)) for i, name in
              enumerate(["Plate A/B", None, "plate a b", "gusset", "  "])]
    names = solid_file_names(solids)
    assert names == ["Plate_A_B_1", "solid_2", "plate_a_b_2", "gusset", "solid_5"]
    assert all(set(n) <= set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._-") for n in names)


@pytest.mark.slow
def test_per_solid_batch_writes_one_file_per_solid_and_resumes(wedges, tmp_path):
    tools = tmp_path / "cups.json"
    tools.write_text(json.dumps(CUPS))
    out = tmp_path / "out"
    report = run_batch([wedges], out, tools=str(tools), spacing=2.0, per_solid=True)
    assert report.exit_code == 0
    assert [r.solid for r in report.rows] == ["wedge_1", "wedge_2", "wedge_3"]
    schema = load_schema()
    for row, matrix in zip(report.rows, WEDGE_PLACEMENTS):
        assert os.path.basename(row.output) == f"wedges_{row.solid}_grasps.json"
        document = json.loads(open(row.output).read())
        jsonschema.validate(document, schema)
        assert document["meta"]["solid"]["name"] == "wedge"
        assert document["meta"]["descriptions"]["coordinate_frame"] == "solid_frame"
    again = run_batch([wedges], out, tools=str(tools), spacing=2.0, per_solid=True, resume=True)
    assert [r.resumed for r in again.rows] == [True] * 3
    assert [r.output for r in again.rows] == [r.output for r in report.rows]
    # A part that no longer plans leaves none of its earlier solid files behind.
    broken = tmp_path / "wedges.step"
    broken.write_text("ISO-10303-21;\nHEADER;\nnot a STEP body\n")
    stale = [os.path.join(out, f"wedges_wedge_{k}_grasps.json") for k in (1, 2, 3)]
    for path in stale:
        with open(path) as handle:
            document = json.load(handle)
        document["cad_file_path"] = str(broken)
        with open(path, "w") as handle:
            json.dump(document, handle)
    failed = run_batch([str(broken)], out, tools=str(tools), per_solid=True)
    assert failed.exit_code == 3 and len(failed.rows) == 1
    assert not any(os.path.exists(path) for path in stale)


# --------------------------------------------------------------------------- the shared real files

def shared(name):
    path = SHARED_CAD / name
    if not path.exists():
        pytest.skip("shared parts absent")
    return str(path)


@pytest.mark.parametrize("name", MULTI_SOLID_FILES)
def test_real_assembly_samples_lie_on_its_mesh_and_it_weighs_as_fused(name):
    path = shared(name)
    part = load_part(path, allow_assembly=True)
    assert part.n_solids > 1
    samples = sample_surface(part)
    assert on_mesh(part.mesh, samples.points, samples.normals, first_hit_only=False).mean() >= MIN_ON_MESH
    assert_same_mass_properties(part, fused_properties(read_step(path, allow_assembly=True).solids), rtol=1e-4)
    assert part.mesh.volume == pytest.approx(part.volume, rel=5e-3)


def test_per_solid_box_sides_gives_each_plate_flat_cup_grasps(tmp_path, cli):
    path = shared("trimesh_box_sides_inch.step")
    tools = tmp_path / "cups.json"
    tools.write_text(json.dumps(CUPS))
    result = cli("plan", path, "--per-solid", "-o", tmp_path, "--tools", tools, "--quiet")
    assert result.returncode == 0, result.stderr
    files = sorted(tmp_path.glob("trimesh_box_sides_inch_*_grasps.json"))
    documents = [json.loads(f.read_text()) for f in files]
    assert len(files) == documents[0]["meta"]["solid"]["count"] == 10
    assert sorted(d["meta"]["solid"]["index"] for d in documents) == list(range(10))
    plates = {p.solid.index: p for p in load_solids(path)}
    body = load_part(path, allow_assembly=True).mesh
    for document in documents:
        solid = document["meta"]["solid"]
        plate = plates[solid["index"]].mesh
        placement = np.array(solid["placement"])
        points = [(p, s["tool"]["diameter_mm"] / 2) for s in document["point_sets"].values()
                  for p in s["points"].values()]
        assert points, f"{solid['name']}: no cup grasp"
        on_plate = on_body = 0
        for point, radius in points:
            centre = np.array([point["position"][k] for k in "xyz"])
            normal = np.array([point["normal"][k] for k in "xyz"])
            # The cup's centre and eight points of its rim lie on one flat face.
            u = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
            u /= np.linalg.norm(u)
            v = np.cross(normal, u)
            angles = np.linspace(0, 2 * np.pi, 8, endpoint=False)
            rim = centre + radius * (np.outer(np.cos(angles), u) + np.outer(np.sin(angles), v))
            disk = np.vstack([centre, rim])
            normals = np.broadcast_to(normal, disk.shape)
            on_plate += on_mesh(plate, disk, normals, first_hit_only=True).all()
            # Put back by the placement, the grasp is on the assembly's plate (unless another plate
            # now covers that face).
            R, t = placement[:3, :3], placement[:3, 3]
            on_body += on_mesh(body, disk @ R.T + t, normals @ R.T, first_hit_only=False).all()
        assert on_plate == len(points), solid["name"]
        assert on_body >= 1, solid["name"]
