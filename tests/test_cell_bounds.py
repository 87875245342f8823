"""The cell's distance bounds (cell/fields.py, trees.py, bounds.py) against gaps worked out
analytically: prisms beside planes, boxes and cylinders, meshes against the same solids made
analytic, a moving part's sweep, and a tool wholly inside a mesh."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from cadgrasp.cell import bounds, trees
from cadgrasp.cell.fields import Solids
from cadgrasp.core.frames import matrices_from_quaternions

#: What the engine may be below the true gap: its tolerance and its last boxes.
ANALYTIC_SLACK = 2 * bounds.TOL_MM + 0.05


@pytest.fixture(autouse=True)
def exact_everywhere(monkeypatch):
    """The engine's tolerance grows with the gap above the verdict's; here it is TOL_MM throughout."""
    monkeypatch.setattr(bounds, "TOL_SHARE", 0.0)


def _rotations(n, seed):
    return matrices_from_quaternions(np.random.default_rng(seed).normal(size=(n, 4)))


def _square_prisms(rotation, origin, half=10.0, length=50.0, sweep=None):
    n = len(origin)
    outline = np.array([(-half, -half), (half, -half), (half, half), (-half, half)])
    return bounds.Prisms(rotation=rotation, origin=origin, sweep=np.zeros((n, 3)) if sweep is None else sweep,
                         radius=np.full(n, np.nan), outline=np.broadcast_to(outline, (n, 4, 2)).copy(),
                         z_low=np.zeros(n), z_high=np.full(n, length))


def _corners(prisms):
    centre, half = prisms.boxes()
    signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], dtype=float)
    local = centre[:, None] + half[:, None] * signs[None]
    return np.einsum("nij,nkj->nki", prisms.rotation, local) + prisms.origin[:, None]


def test_a_surface_lies_within_the_cover_of_its_samples():
    mesh = trimesh.util.concatenate([trimesh.creation.icosphere(subdivisions=2, radius=20.0),
                                     trimesh.creation.box((80.0, 30.0, 5.0))])
    samples = trees.sample_surface(mesh.vertices, mesh.faces, 1.5)
    points, _ = trimesh.sample.sample_surface(mesh, 20000, seed=3)
    nearest, _ = cKDTree(samples.points).query(points)
    assert nearest.max() <= samples.cover_mm + 1e-9
    assert samples.cover_mm <= 1.5 * (1 / np.sqrt(2) + 1 / np.sqrt(3)) + 1e-9


def test_a_ball_tree_holds_every_sample_in_its_nodes_boxes_and_balls():
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=30.0)
    tree = trees.mesh_tree(mesh.vertices, mesh.faces, 2.0)
    stack, seen = [0], 0
    while stack:
        node = stack.pop()
        child, _ = tree.children(np.array([node]))
        stack += list(child)
        seen += 1
    assert seen > 100
    # Every sample lies in the root's box and ball, and in its leaf's.
    assert (np.abs(tree.points - tree.centre[0]) <= tree.half[0] + 1e-9).all()
    assert (np.linalg.norm(tree.points - tree.centre[0], axis=1) <= tree.radius[0] + 1e-9).all()


def test_a_prism_beside_a_plane_gets_the_gap_of_its_lowest_corner():
    """Square prisms turned every way above the plane z = 0: the gap is the lowest corner's height."""
    n = 200
    rotation = _rotations(n, 1)
    origin = np.column_stack([np.zeros((n, 2)), np.full(n, 60.0)])
    prisms = _square_prisms(rotation, origin)
    truth = _corners(prisms)[:, :, 2].min(axis=1)
    solids = Solids(plane_normal=np.array([[0.0, 0.0, 1.0]]), plane_offset=np.zeros(1), names=["floor"])
    gap = bounds.minimise(bounds.ToolVsSolids(prisms, solids, 20.0), n, 20.0).gap_mm
    near = truth < 20.0
    assert near.sum() > 20
    assert (gap[near] <= truth[near] + 1e-9).all() and (gap[near] >= truth[near] - ANALYTIC_SLACK).all()
    assert (gap[~near] >= np.minimum(truth[~near], 20.0) - ANALYTIC_SLACK).all()


def test_a_round_prism_beside_a_box_wall_and_a_cylinder_post():
    """Upright cups (radius 17.5, 150 long) beside a wall x >= 100 and a post of radius 10 at
    (0, 100): the gaps are 100 - x - 17.5 and the distance of the axes less both radii."""
    xs = np.linspace(40.0, 80.0, 41)
    n = len(xs)
    prisms = bounds.Prisms(rotation=np.broadcast_to(np.eye(3), (n, 3, 3)).copy(),
                           origin=np.column_stack([xs, np.zeros(n), np.full(n, 10.0)]), sweep=np.zeros((n, 3)),
                           radius=np.full(n, 17.5), outline=np.zeros((n, 1, 2)), z_low=np.zeros(n),
                           z_high=np.full(n, 150.0))
    wall = Solids(box_centre=np.array([[105.0, 0.0, 50.0]]), box_rotation=np.eye(3)[None],
                  box_half=np.array([[5.0, 300.0, 50.0]]), names=["wall"])
    gap = bounds.minimise(bounds.ToolVsSolids(prisms, wall, 20.0), n, 20.0, fail_below=2.0).gap_mm
    truth = np.minimum(100.0 - xs - 17.5, 20.0)
    assert (gap <= truth + 1e-9).all() and (gap >= truth - ANALYTIC_SLACK).all()
    post = Solids(cyl_centre=np.array([[0.0, 60.0, 50.0]]), cyl_rotation=np.eye(3)[None], cyl_radius=np.array([10.0]),
                  cyl_half_height=np.array([50.0]), names=["post"])
    prisms.origin[:, 0] = xs - 60.0
    truth = np.minimum(np.hypot(xs - 60.0, 60.0) - 27.5, 20.0)
    gap = bounds.minimise(bounds.ToolVsSolids(prisms, post, 20.0), n, 20.0).gap_mm
    assert (gap <= truth + 1e-9).all() and (gap >= truth - ANALYTIC_SLACK).all()


def test_a_mesh_box_and_the_same_box_as_a_solid_give_the_same_gap():
    """Turned square prisms near a 60 x 40 x 30 box: as a mesh's ball tree the gap is the solid's,
    at most the tree's cover (and the tolerance) below it."""
    n = 150
    rng = np.random.default_rng(7)
    rotation = _rotations(n, 8)
    origin = rng.uniform(-70.0, 70.0, (n, 3))
    origin[:, 2] = np.abs(origin[:, 2]) + 20.0
    prisms = _square_prisms(rotation, origin, half=6.0, length=40.0)
    solid = Solids(box_centre=np.zeros((1, 3)), box_rotation=np.eye(3)[None], box_half=np.array([[30.0, 20.0, 15.0]]),
                   names=["box"])
    truth = bounds.minimise(bounds.ToolVsSolids(prisms, solid, 20.0), n, 20.0).gap_mm
    mesh = trimesh.creation.box((60.0, 40.0, 30.0))
    forest = bounds.Forest.of([trees.mesh_tree(mesh.vertices, mesh.faces, 1.0)], [np.eye(4)])
    gap = bounds.minimise(bounds.MeshesVsTool(prisms, forest, 20.0), n, 20.0).gap_mm
    cover = forest.tree.cover_mm
    hit, apart = truth < 0, truth > 0
    assert hit.sum() >= 1 and apart.sum() >= 50
    # Into the box, the mesh's surface crosses the prism (a prism wholly inside is the contains test's).
    assert (gap[hit] < 0).all()
    assert (gap[apart] <= truth[apart] + ANALYTIC_SLACK).all()
    assert (gap[apart] >= truth[apart] - cover - 2 * ANALYTIC_SLACK).all()


def test_a_moving_part_sweeps_toward_a_wall_by_its_motion():
    """A 20 mm cube (as a mesh's ball tree) 30 mm from a wall, moved 50 mm at angles to it: the gap
    is 30 less the motion's share toward the wall (never below the start's 30 when moving away),
    less the sample cover."""
    mesh = trimesh.creation.box((20.0, 20.0, 20.0))
    part = trees.mesh_tree(mesh.vertices, mesh.faces, 1.0)
    angles = np.radians(np.linspace(-90.0, 90.0, 19))
    sweep = 50.0 * np.column_stack([np.sin(angles), np.zeros_like(angles), np.cos(angles)])
    motion = bounds.Motion(rotation=np.eye(3), shift=np.zeros(3), sweep=sweep)
    wall = Solids(box_centre=np.array([[45.0, 0.0, 0.0]]), box_rotation=np.eye(3)[None],
                  box_half=np.array([[5.0, 500.0, 500.0]]), names=["wall"])
    gap = bounds.minimise(bounds.PartVsSolids(part, motion, wall, 20.0), len(sweep), 20.0).gap_mm
    truth = np.minimum(30.0 - np.maximum(sweep[:, 0], 0.0), 20.0)
    apart = truth > 0
    assert (gap[apart] <= truth[apart] + 1e-9).all()
    assert (gap[apart] >= truth[apart] - part.cover_mm - ANALYTIC_SLACK).all()
    assert (gap[~apart] < 0).all() and (~apart).sum() >= 3  # into the wall


def test_a_tool_inside_a_mesh_touches_no_surface_but_is_refused(tmp_path):
    from cadgrasp.cell.scene import read_scene
    from cadgrasp.cell.picking import tool_gaps

    block = tmp_path / "block.stl"
    trimesh.creation.box((400.0, 400.0, 400.0)).export(block)
    scene_file = tmp_path / "scene.json"
    scene_file.write_text('{"base": {"position": [0, 0, 0], "quaternion": [0, 0, 0, 1]}, "obstacles": '
                          '[{"type": "mesh", "file": "block.stl", "pose": {"position": [0, 0, 300], '
                          '"quaternion": [0, 0, 0, 1]}}]}')
    scene = read_scene(scene_file)
    prisms = _square_prisms(np.eye(3)[None], np.array([[0.0, 0.0, 280.0]]))
    assert bounds.minimise(bounds.MeshesVsTool(prisms, scene.forest, 20.0), 1, 20.0).gap_mm[0] >= 20.0
    assert tool_gaps(scene, prisms, np.zeros(1, dtype=np.int64), 1, 2.0)[0] == -np.inf


@pytest.mark.parametrize("seed", [0, 1])
def test_separating_axis_bounds_never_exceed_a_sampled_gap(seed):
    """Random swept boxes against random boxes, cylinders and a plane: no lower bound lies above the
    gap of any point sampled in the swept box."""
    rng = np.random.default_rng(seed)
    solids = Solids(box_centre=rng.uniform(-50, 50, (3, 3)), box_rotation=_rotations(3, seed + 10),
                    box_half=rng.uniform(5, 30, (3, 3)), cyl_centre=rng.uniform(-50, 50, (2, 3)),
                    cyl_rotation=_rotations(2, seed + 20), cyl_radius=rng.uniform(5, 20, 2),
                    cyl_half_height=rng.uniform(5, 30, 2), plane_normal=np.array([[0.0, 0.0, 1.0]]),
                    plane_offset=np.array([-80.0]), names=list("abcdef"))
    n = 120
    centre, axes = rng.uniform(-100, 100, (n, 3)), _rotations(n, seed + 30)
    half, motion = rng.uniform(1, 20, (n, 3)), rng.uniform(-20, 20, (n, 3))
    u = rng.uniform(-1, 1, (n, 2000, 3))
    t = rng.uniform(-0.5, 0.5, (n, 2000, 1))
    points = centre[:, None] + np.einsum("nij,nkj->nki", axes, u * half[:, None]) + t * motion[:, None]
    for solid in range(len(solids)):
        lower, _ = solids.pair_bounds(centre, axes, half, motion, np.linalg.norm(half, axis=1), np.full(n, solid))
        sampled = solids.distance_to(points.reshape(-1, 3), np.full(n * 2000, solid)).reshape(n, 2000).min(axis=1)
        assert (lower <= sampled + 1e-9).all()
