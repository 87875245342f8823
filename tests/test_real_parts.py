"""Every third-party part of ../shared/cad, planned with the catalogue's cups, each grasp re-checked
by an independent ray test (trimesh's own ray API, not the planner's height maps), and each grasp
reachable in a resting pose re-checked from the pose transform and the cup's dimensions."""
import numpy as np
import pytest
from trimesh.ray.ray_pyembree import RayMeshIntersector

from cadgrasp import PlanOptions, load_part, plan_part
from cadgrasp.families.suction.spec import SuctionCup
from cadgrasp.tools import builtin_catalogue

from conftest import real_parts

CUPS = [t for t in builtin_catalogue() if isinstance(t, SuctionCup)]


def independent_disk_check(intersector, mesh, position, normal, radius):
    """Largest |height| of the topmost surface over points of the cup disk, seen from far above."""
    helper = np.array([1.0, 0, 0]) if abs(normal[0]) < 0.9 else np.array([0, 1.0, 0])
    u = np.cross(normal, helper)
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    rings = [(0.0, 1)] + [(f * radius, 24) for f in (0.25, 0.5, 0.75, 0.97)]
    offsets = np.vstack([[(r * np.cos(a), r * np.sin(a)) for a in np.linspace(0, 2 * np.pi, k, endpoint=False)]
                         for r, k in rings])
    far = float(np.linalg.norm(mesh.extents)) * 2 + 10.0
    origins = position + offsets[:, :1] * u + offsets[:, 1:] * v + far * normal
    directions = np.repeat(-normal[None], len(origins), axis=0)
    locations, index_ray, _ = intersector.intersects_location(origins, directions, multiple_hits=False)
    heights = np.full(len(origins), -np.inf)
    heights[index_ray] = (locations - position) @ normal
    return np.abs(heights).max()


@pytest.mark.parametrize("path", real_parts(), ids=lambda p: p.name)
def test_real_part(path):
    # This exporter wrote mm values under an INCH header (see MANIFEST.tsv): say what they really are.
    unit = "mm" if "inch_quirk" in path.name else None
    part = load_part(path, material="abs", allow_assembly=True, unit=unit)
    result = plan_part(part, CUPS, options=PlanOptions())
    assert len(result.samples) > 0
    assert len(result.grasp_sets) == len(CUPS)
    intersector = RayMeshIntersector(part.mesh)
    for grasp_set in result.grasp_sets:
        tool = grasp_set.tool
        assert np.all(np.diff(-grasp_set.score) >= -1e-9)  # best first (scores compared at 1e-9)
        for position, normal, torque in zip(grasp_set.positions, grasp_set.approach, grasp_set.torque_nm):
            worst = independent_disk_check(intersector, part.mesh, position, normal, tool.radius_mm)
            assert worst <= tool.penetration_mm + 1e-3, (tool.name, position, normal, worst)
            lever = np.linalg.norm(np.cross(part.centre_of_mass - position, normal))
            assert torque == pytest.approx(part.mass / 1000 * (9.80665 + 5.0) * lever / 1000, rel=1e-9, abs=1e-12)
            assert torque <= tool.rated_torque_nm + 1e-12

    check_poses(part, result)


def check_poses(part, result):
    """Poses sorted, distinct and resting on z = 0; every reachable cup grasp within the tilt and its
    cup (a dense ring at the lip and at the body's end) at least 1 mm above the support."""
    probabilities = [entry.pose.probability for entry in result.poses]
    assert 1 <= len(probabilities) <= 12 and min(probabilities) >= 0.01 and sum(probabilities) <= 1 + 1e-9
    assert np.all(np.diff(probabilities) <= 1e-9)
    ring = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    for i, entry in enumerate(result.poses):
        pose = entry.pose
        world = part.mesh.vertices @ pose.transform[:3, :3].T + pose.transform[:3, 3]
        assert world[:, 2].min() == pytest.approx(0.0, abs=1e-6)
        assert all(pose.up @ other.pose.up < np.cos(np.radians(1.0)) for other in result.poses[i + 1:])
        for grasp_set, order in zip(result.grasp_sets, entry.order):
            tool = grasp_set.tool
            for k in order:
                normal = pose.transform[:3, :3] @ grasp_set.approach[k]
                assert normal[2] >= np.cos(np.radians(60.0)) - 1e-9
                lip = pose.transform[:3, :3] @ grasp_set.positions[k] + pose.transform[:3, 3]
                sideways = tool.radius_mm * np.sqrt(max(0.0, 1.0 - normal[2] ** 2))
                lowest = min(lip[2], lip[2] + tool.body_length_mm * normal[2]) - sideways
                assert lowest >= 1.0 - 1e-6, (tool.name, k, lowest)
