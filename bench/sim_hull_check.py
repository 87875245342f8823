"""Gripper grasps the simulation rejects as "fingers or palm inside the part at the start": does the
gripper's start pose overlap the part's true mesh (a planner error) or only the V-HACD hulls the
simulation collides with (a simulation artefact)?

    python bench/sim_hull_check.py PART.step GRASPS.json "Robotiq 2F-140 style" [--material abs] [--unit mm]

Prints, for each of the tool's first 10 grasps (the ones ``simulate --max-grasps 10`` runs), how deep
(mm) the opened gripper reaches into the hulls and into the exact mesh (a static concave body).
"""
from __future__ import annotations

import argparse
import json
import os

import numpy as np

from cadgrasp.core.frames import quaternions_from_matrices
from cadgrasp.part.model import load_part
from cadgrasp.families.gripper import simulation as sim_gripper
from cadgrasp.families.gripper.spec import PRE_GRASP_CLEARANCE_MM
from cadgrasp.trials.part_trials import grasp_poses
from cadgrasp.sim.world import ANCHOR_HEIGHT_M, M_PER_MM, PartWorld
from cadgrasp.tools import load_tools


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("part")
    parser.add_argument("grasps")
    parser.add_argument("tool")
    parser.add_argument("--material")
    parser.add_argument("--unit")
    parser.add_argument("--max-grasps", type=int, default=10)
    args = parser.parse_args()

    import pybullet
    import trimesh

    part = load_part(args.part, allow_assembly=True, material=args.material, unit=args.unit)
    with open(args.grasps, encoding="utf-8") as handle:
        sets = json.load(handle)["point_sets"].values()
    points = list(next(s for s in sets if s["tool_name"] == args.tool)["points"].values())[:args.max_grasps]
    tool = sim_gripper.GripperTool.of(next(t for t in load_tools(None) if t.name == args.tool))
    positions, rotations = grasp_poses(points)
    with PartWorld(part) as world:
        p = world.p
        obj = os.path.join(world._folder.name, "exact.obj")
        trimesh.Trimesh(part.mesh.vertices * M_PER_MM, part.mesh.faces, process=False).export(obj)
        exact = p.createMultiBody(baseMass=0, baseCollisionShapeIndex=p.createCollisionShape(
            pybullet.GEOM_MESH, fileName=obj, flags=pybullet.GEOM_FORCE_CONCAVE_TRIMESH))
        urdf = os.path.join(world._folder.name, "gripper.urdf")
        with open(urdf, "w", encoding="utf-8") as handle:
            handle.write(sim_gripper.gripper_urdf(tool, 0.1))
        for i, (point, position, rotation) in enumerate(zip(points, positions, rotations)):
            z, x = rotation[:, 2], rotation[:, 0]
            world.place(position, np.column_stack([x, np.cross(z, x), z]))
            q = quaternions_from_matrices(world.r_world_part[None])[0]
            p.resetBasePositionAndOrientation(exact, world.t_world_part.tolist(), q.tolist())
            body = p.loadURDF(urdf, [0, 0, ANCHOR_HEIGHT_M], [0, 0, 0, 1], useFixedBase=True)
            # The opening the simulation starts from (run_trial).
            opening = min(point["jaw_width"] + 2 * PRE_GRASP_CLEARANCE_MM, tool.max_opening_mm)
            for joint in (0, 1):
                p.resetJointState(body, joint, (tool.max_opening_mm - opening) / 2 * M_PER_MM)
            p.performCollisionDetection()
            depth = [-min((c[8] for c in p.getClosestPoints(body, other, 0.0)), default=0.0) / M_PER_MM
                     for other in (world.body, exact)]
            print(f"#{i}: jaw {point['jaw_width']:.1f} mm, into the hulls {max(depth[0], 0.0) + 0.0:.2f} mm, "
                  f"into the exact mesh {max(depth[1], 0.0) + 0.0:.2f} mm")
            p.removeBody(body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
