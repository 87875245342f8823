"""The grasp file: the thesis's schema (appendix 1) plus what a cell needs, in documented units.

Kept from the thesis so existing consumers work: cad_file_path, export_time, meta (mass g,
centre_of_mass mm, matrix_of_inertia g*mm^2, descriptions.units), point_sets.tool_K.specifications
and point_sets.tool_K.points.point_J with position, quaternion and max_torque (g*mm).
Added: schema_version, part and run information, per set the tool name, family and counts, per
point the normal, score and its parts, rank and family-specific fields.
"""
from __future__ import annotations

import time

import numpy as np

from cadgrasp import __version__
from cadgrasp.core.numbers import UNIT_DECIMALS, clean, clean_list, clean_tree
from cadgrasp.core.physics import NM_TO_GMM, required_force_n
from cadgrasp.export import robot

SCHEMA_VERSION = "1.0"

UNITS = {"length": "mm", "mass": "g", "torque": "g*mm", "force": "N", "inertia": "g*mm^2",
         "angle": "deg", "acceleration": "m/s^2", "density": "g/cm^3", "area": "mm^2"}


def _xyz(v, decimals: int | None = None) -> dict:
    """A point (mm, ``core.numbers.DECIMALS``) or, with ``UNIT_DECIMALS``, a unit vector."""
    return {k: clean(c) if decimals is None else clean(c, decimals) for k, c in zip("xyz", v)}


def _number(value):
    """A finite number, rounded (``core.numbers``); None (JSON null) for NaN or infinity."""
    return clean(value)


def _value(value):
    """One grasp's extra as JSON: a point {x, y, z}, a number (null for NaN), a flag, or a list of
    records (a structured array's row: one object per record, e.g. a suction array's cups)."""
    if isinstance(value, np.ndarray) and value.dtype.names:
        return [{name: _value(record[name]) for name in value.dtype.names} for record in value]
    if np.ndim(value) == 1 and len(value) == 3:
        return _xyz(value)
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    return _number(value)


def _point(grasp_set, k: int, rank: int, targets: robot.RobotTargets) -> dict:
    point = {
        "position": _xyz(grasp_set.positions[k]),
        "quaternion": {c: clean(v, UNIT_DECIMALS) for c, v in zip("xyzw", grasp_set.quaternions[k])},
        "max_torque": clean(grasp_set.torque_nm[k] * NM_TO_GMM),
        "rank": rank,
        "normal": _xyz(grasp_set.approach[k], UNIT_DECIMALS),
        "score": clean(grasp_set.score[k]),
        "score_parts": {name: _number(values[k]) for name, values in sorted(grasp_set.score_parts.items())},
        "face_id": int(grasp_set.face[k]),
    }
    for name, values in sorted(grasp_set.extras.items()):
        point[name] = _value(values[k])
    point.update(robot.point_fields(targets, k))
    return point


def _pose(entry, index: int, selection: dict | None) -> dict:
    pose = entry.pose
    transform = np.asarray(pose.transform, dtype=np.float64)
    out = {
        "id": index,
        "probability": clean(pose.probability),
        "up": clean_list(pose.up, UNIT_DECIMALS),
        "transform": _rigid(transform),
        "support_face_ids": [int(f) for f in pose.support_face_ids],
        "reachable": {f"tool_{i}": [f"point_{int(j)}" for j in order] for i, order in enumerate(entry.order)},
    }
    if selection is not None:
        out["tool_selection"] = clean_tree(selection)
    return out


def _rigid(matrix: np.ndarray) -> list:
    """A 4 x 4 rigid motion's rows: the rotation to ``UNIT_DECIMALS``, the translation (mm) to ``DECIMALS``."""
    rows = clean_list(matrix)
    for i in range(3):
        rows[i][:3] = clean_list(matrix[i, :3], UNIT_DECIMALS)
    return rows


def to_document(result, selection: dict | None = None, pose_selections: list | None = None) -> dict:
    """The grasp file of a PlanResult (every field: ``io/grasps.schema.json``); ``selection`` and
    ``pose_selections`` are ``planning.selection`` / ``reach`` results. Numbers are rounded as
    ``core.numbers`` says."""
    part = result.part
    document = {
        "schema_version": SCHEMA_VERSION,
        "generator": f"cadgrasp {__version__}",
        "cad_file_path": part.path,
        "export_time": time.strftime("%a %b %d %H:%M:%S %Y", time.localtime()),
        "meta": {**_part_meta(part), "descriptions": {"units": UNITS, **DESCRIPTIONS}, "run": _run_meta(result)},
        "point_sets": _point_sets(result),
    }
    if part.solid is not None:
        _place_solid(document, part.solid)
    if selection is not None:
        document["tool_selection"] = clean_tree(selection)
    if result.poses is not None:
        document["poses"] = [_pose(entry, i, pose_selections[i] if pose_selections else None)
                             for i, entry in enumerate(result.poses)]
    return document


def _point_sets(result) -> dict:
    """``point_sets.tool_K`` for every grasp set, in the result's tool order, points best first."""
    options = result.options
    point_sets = {}
    for i, grasp_set in enumerate(result.grasp_sets):
        tool = grasp_set.tool
        targets = robot.grasp_set_targets(grasp_set, options.approach_mm, options.retreat_mm)
        point_sets[f"tool_{i}"] = {
            "tool_name": tool.name,
            "family": tool.family,
            "specifications": clean_tree(tool.thesis_specifications()),
            "tool": tool.model_dump(mode="json"),
            "n_samples": int(grasp_set.n_samples),
            "n_points": len(grasp_set),
            "rejected": dict(sorted(grasp_set.rejected.items())),
            "points": {f"point_{j}": _point(grasp_set, j, j, targets) for j in range(len(grasp_set))},
        }
    return point_sets


def _part_meta(part) -> dict:
    """The part's physical properties (g, mm, g*mm^2, g/cm^3) and how it was read."""
    return {
        "mass": clean(part.mass),
        "centre_of_mass": clean_list(part.centre_of_mass),
        "matrix_of_inertia": clean_list(part.inertia),
        "volume": clean(part.volume),
        "surface_area": clean(part.area),
        "density": clean(part.density),
        "bounding_box": {"min": _xyz(part.mesh.bounds[0]), "max": _xyz(part.mesh.bounds[1])},
        "file_unit": part.file_unit,
        "n_solids": int(part.n_solids),
        "warnings": list(part.warnings),
    }


#: ``meta.descriptions`` (``units`` added): what the thesis's consumers read the fields as.
DESCRIPTIONS = {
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
           "share its orientation (docs/robot-formats.md).",
    "max_torque": "Peel torque m * (g + a) * lever at this grasp during the lift, g*mm (gram-force times mm).",
    "score": "0..1, higher is better; see score_parts and docs/method.md.",
    "precision": "lengths 1e-6 mm, masses, forces, torques, scores 1e-6 of their unit; unit vectors, "
                 "quaternions and rotations 1e-9 (docs/output.md).",
}


def _run_meta(result) -> dict:
    """``meta.run``: how the part was sampled and planned."""
    part, options = result.part, result.options
    return {
        "sample_spacing": clean(result.samples.spacing),
        "n_samples": len(result.samples),
        "height_map_resolution": options.resolution_mm,
        "safety_factor": options.safety_factor,
        "acceleration": options.acceleration,
        "required_force": clean(required_force_n(part.mass, options.acceleration, options.safety_factor)),
        "margin_cap": options.margin_cap_mm,
        "clustered": options.cluster,
        "pre_grasp_distance": options.approach_mm,
        "retreat_distance": options.retreat_mm,
        "poses": "up" if options.up is not None else options.poses,
        "max_tilt": options.max_tilt_deg,
        "noise_mm": options.noise_mm,
        "noise_deg": options.noise_deg,
        "robustness_samples": options.robustness_samples,
        "min_robustness": options.min_robustness,
        "timings_s": {k: round(v, 4) for k, v in result.timings.items()},
    }


def _place_solid(document: dict, solid) -> None:
    """``meta.solid`` and the descriptions of a file planned for one solid of a multi-solid file."""
    document["meta"]["solid"] = {"index": solid.index, "count": solid.count, "name": solid.name,
                                 "placement": _rigid(np.asarray(solid.placement, dtype=np.float64))}
    descriptions = document["meta"]["descriptions"]
    descriptions["coordinate_frame"] = descriptions["tool_origin"] = "solid_frame"
    descriptions["position"] = descriptions["position"].replace(
        "Global coordinate using step file coordinate space", "Coordinate in the solid's own frame")
    descriptions["solid_placement"] = (
        "meta.solid.placement (4 x 4, mm) maps this file's frame (the solid's own product frame) to the "
        "STEP file's frame: p_file = R p + t for positions and normals (R only); quaternions q_file = "
        "quat(R) * q.")
