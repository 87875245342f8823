"""The grasp file: the thesis's schema (appendix 1) plus what a cell needs, in documented units.

Kept from the thesis so existing consumers work: cad_file_path, export_time, meta (mass g,
centre_of_mass mm, matrix_of_inertia g*mm^2, descriptions.units), point_sets.tool_K.specifications
and point_sets.tool_K.points.point_J with position, quaternion and max_torque (g*mm).
Added: schema_version, part and run information, per set the tool name, family and counts, per
point the normal, score and its parts, rank and family-specific fields.
"""
from __future__ import annotations

import json
import math
import time

import numpy as np

from cadgrasp import __version__
from cadgrasp.core.physics import NM_TO_GMM, required_force_n
from cadgrasp.export import robot

SCHEMA_VERSION = "1.0"

UNITS = {"length": "mm", "mass": "g", "torque": "g*mm", "force": "N", "inertia": "g*mm^2",
         "angle": "deg", "acceleration": "m/s^2", "density": "g/cm^3", "area": "mm^2"}


def _xyz(v) -> dict:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _number(value):
    value = float(value)
    return value if math.isfinite(value) else None


def _point(grasp_set, k: int, rank: int, targets: robot.RobotTargets) -> dict:
    point = {
        "position": _xyz(grasp_set.positions[k]),
        "quaternion": dict(zip("xyzw", map(float, grasp_set.quaternions[k]))),
        "max_torque": float(grasp_set.torque_nm[k] * NM_TO_GMM),
        "rank": rank,
        "normal": _xyz(grasp_set.approach[k]),
        "score": float(grasp_set.score[k]),
        "score_parts": {name: _number(values[k]) for name, values in sorted(grasp_set.score_parts.items())},
        "face_id": int(grasp_set.face[k]),
    }
    for name, values in sorted(grasp_set.extras.items()):
        value = values[k]
        point[name] = _xyz(value) if np.ndim(value) == 1 and len(value) == 3 else _number(value)
    point.update(robot.point_fields(targets, k))
    return point


def _pose(entry, index: int, selection: dict | None) -> dict:
    pose = entry.pose
    out = {
        "id": index,
        "probability": None if pose.probability is None else float(pose.probability),
        "up": [float(c) for c in pose.up],
        "transform": [[float(c) for c in row] for row in pose.transform],
        "support_face_ids": [int(f) for f in pose.support_face_ids],
        "reachable": {f"tool_{i}": [f"point_{int(j)}" for j in order] for i, order in enumerate(entry.order)},
    }
    if selection is not None:
        out["tool_selection"] = selection
    return out


def to_document(result, selection: dict | None = None, pose_selections: list | None = None) -> dict:
    part, options = result.part, result.options
    point_sets = {}
    for i, grasp_set in enumerate(result.grasp_sets):
        tool = grasp_set.tool
        targets = robot.grasp_set_targets(grasp_set, options.approach_mm, options.retreat_mm)
        point_sets[f"tool_{i}"] = {
            "tool_name": tool.name,
            "family": tool.family,
            "specifications": tool.thesis_specifications(),
            "tool": tool.model_dump(mode="json"),
            "n_samples": int(grasp_set.n_samples),
            "n_points": len(grasp_set),
            "rejected": dict(sorted(grasp_set.rejected.items())),
            "points": {f"point_{j}": _point(grasp_set, j, j, targets) for j in range(len(grasp_set))},
        }
    document = {
        "schema_version": SCHEMA_VERSION,
        "generator": f"cadgrasp {__version__}",
        "cad_file_path": part.path,
        "export_time": time.strftime("%a %b %d %H:%M:%S %Y", time.localtime()),
        "meta": {
            "mass": float(part.mass),
            "centre_of_mass": [float(c) for c in part.centre_of_mass],
            "matrix_of_inertia": [[float(c) for c in row] for row in part.inertia],
            "volume": float(part.volume),
            "surface_area": float(part.area),
            "density": float(part.density),
            "bounding_box": {"min": _xyz(part.mesh.bounds[0]), "max": _xyz(part.mesh.bounds[1])},
            "file_unit": part.file_unit,
            "n_solids": int(part.n_solids),
            "warnings": list(part.warnings),
            "descriptions": {
                "units": UNITS,
                "coordinate_frame": "step_file_origin",
                "tool_origin": "step_file_origin",
                "position": "Global coordinate using step file coordinate space: the tool's contact point "
                            "(vacuum tools) or the midpoint between the two contacts (grippers).",
                "normal": "Pointing towards the approach direction: unit vector from the part toward the tool "
                          "(the tool's +Z axis).",
                "quaternion": "(x, y, z, w), rotates the tool frame into the part frame; tool +Z is the "
                              "normal, so a grasp on a face whose outward normal is +Z has the identity "
                              "(suction) or a rotation about Z only.",
                "tcp": "Robot TCP target {position, quaternion}: tool +Z along the approach into the part (the "
                       "opposite of normal), pressed in by the tool's press depth; pre_grasp and retreat "
                       "share its orientation (README 'Robot targets').",
                "max_torque": "Peel torque m * (g + a) * lever at this grasp during the lift, g*mm (gram-force times mm).",
                "score": "0..1, higher is better; see score_parts and the README.",
            },
            "run": {
                "sample_spacing": float(result.samples.spacing),
                "n_samples": len(result.samples),
                "height_map_resolution": options.resolution_mm,
                "safety_factor": options.safety_factor,
                "acceleration": options.acceleration,
                "required_force": required_force_n(part.mass, options.acceleration, options.safety_factor),
                "margin_cap": options.margin_cap_mm,
                "clustered": options.cluster,
                "pre_grasp_distance": options.approach_mm,
                "retreat_distance": options.retreat_mm,
                "poses": "up" if options.up is not None else options.poses,
                "max_tilt": options.max_tilt_deg,
                "timings_s": {k: round(v, 4) for k, v in result.timings.items()},
            },
        },
        "point_sets": point_sets,
    }
    if part.solid is not None:
        document["meta"]["solid"] = {
            "index": part.solid.index, "count": part.solid.count, "name": part.solid.name,
            "placement": [[float(c) for c in row] for row in part.solid.placement]}
        descriptions = document["meta"]["descriptions"]
        descriptions["coordinate_frame"] = descriptions["tool_origin"] = "solid_frame"
        descriptions["position"] = descriptions["position"].replace(
            "Global coordinate using step file coordinate space", "Coordinate in the solid's own frame")
        descriptions["solid_placement"] = (
            "meta.solid.placement (4 x 4, mm) maps this file's frame (the solid's own product frame) to the "
            "STEP file's frame: p_file = R p + t for positions and normals (R only); quaternions q_file = "
            "quat(R) * q.")
    if selection is not None:
        document["tool_selection"] = selection
    if result.poses is not None:
        document["poses"] = [_pose(entry, i, pose_selections[i] if pose_selections else None)
                             for i, entry in enumerate(result.poses)]
    return document
