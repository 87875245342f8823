"""Two-finger parallel gripper spec.

Geometry, in the tool frame the planner exports (origin at the midpoint between the two contacts,
+X the closing axis, +Z the approach axis pointing from the part toward the tool, +Y = Z x X):

* each finger is a box ``finger_thickness_mm`` (X) x ``finger_width_mm`` (Y) x ``finger_depth_mm``
  (Z), standing outside its contact; its inner face is the pad;
* ``finger_depth_mm`` is the finger's length from the palm to the fingertip, so the part may reach at
  most that far between the fingers before it meets the palm;
* the pad is the last ``pad_length_mm`` of the finger (default: ``finger_width_mm``, at most the
  finger depth) and the contact is planned at its centre, so the fingertip reaches
  ``pad_length_mm / 2`` past the contact and the palm sits ``finger_depth_mm - pad_length_mm / 2``
  behind it;
* the palm spans ``max_opening_mm + 2 * finger_thickness_mm`` along X and ``finger_width_mm`` along Y
  whatever the jaw width (the fingers slide along it), and everything behind it (flange, robot) is
  treated as a prism of the same cross-section, ``body_length_mm`` long;
* before closing, the fingers stand ``PRE_GRASP_CLEARANCE_MM`` outside each contact (jaw width
  + 2 x that, at most the stroke).

Thesis template mapping (``type: "gripper"``): ``max_distances.min_stroke`` / ``max_stroke`` ->
min / max opening, ``end_effector.dimensions.y`` -> finger width, ``.z`` -> finger depth (the
Robotiq 2F-140 example's 65.5 mm is its finger length), ``.x`` (optional) -> finger thickness,
``max_load.max_force`` -> grip force, ``max_payload`` / ``max_torque`` as for suction cups, and an
optional top-level ``friction_coefficient``.
"""
from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from cadgrasp.core.physics import NM_TO_GMM
from cadgrasp.families.spec import DEFAULT_BODY_LENGTH_MM, JointPosture, SweptPrism, ToolSpec
from cadgrasp.families.template import lip_friction, need

#: Rubber-like pads on machined metal; the thesis does not give a value. Documented in docs/tools.md.
DEFAULT_FRICTION = 0.5
#: Each finger stands this far off its contact before the jaws close, so it clears the surface.
PRE_GRASP_CLEARANCE_MM = 5.0
#: Finger thickness when a template does not give ``dimensions.x``: a typical aluminium finger.
DEFAULT_FINGER_THICKNESS_MM = 10.0


#: The joint a gripper without ``finger_joints`` is described by: the distance between the jaws, m.
JAW_JOINT = "jaw_opening"


class FingerJoints(BaseModel):
    """A gripper's finger joints and their positions at jaw openings: ``positions[i]`` (one value
    per joint of ``names``, rad or m as the robot's description has it) holds at ``openings_mm[i]``;
    between rows the positions are interpolated linearly. Two rows describe a gripper whose joints
    move in proportion to the opening; more rows follow a linkage (a Robotiq 2F's finger joint
    turns by an angle that is not proportional to the opening)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    names: list[str] = Field(min_length=1, description="joint names, as the robot's URDF names them")
    openings_mm: list[float] = Field(min_length=2, description="jaw openings, mm, increasing")
    positions: list[list[float]] = Field(description="per opening, one position per joint (rad or m)")

    @model_validator(mode="after")
    def _check(self):
        if len(set(self.names)) != len(self.names):
            raise ValueError("finger_joints.names must not repeat a joint")
        if any(b <= a for a, b in zip(self.openings_mm, self.openings_mm[1:])):
            raise ValueError("finger_joints.openings_mm must increase")
        if len(self.positions) != len(self.openings_mm) or any(len(row) != len(self.names) for row in self.positions):
            raise ValueError(f"finger_joints.positions needs one row per opening ({len(self.openings_mm)}) of "
                             f"one value per joint ({len(self.names)})")
        return self

    def at(self, opening_mm: float) -> list[float]:
        """(joints,) positions at a jaw opening, mm (inside the table: the spec checks it spans the stroke)."""
        table = np.asarray(self.positions, dtype=np.float64)
        return [float(np.interp(opening_mm, self.openings_mm, table[:, j])) for j in range(len(self.names))]


class ParallelGripper(ToolSpec):
    """A two-finger parallel gripper (see the module docstring for the geometry)."""

    family = "gripper"
    type: Literal["gripper"] = "gripper"
    min_opening_mm: float = Field(default=0.0, ge=0, le=2000, description="smallest jaw width, mm")
    max_opening_mm: float = Field(gt=0, le=2000, description="largest jaw width (stroke), mm")
    finger_width_mm: float = Field(gt=0, le=500, description="pad width across the closing axis, mm")
    finger_depth_mm: float = Field(gt=0, le=1000, description="finger length, palm to fingertip, mm")
    finger_thickness_mm: float = Field(default=DEFAULT_FINGER_THICKNESS_MM, gt=0, le=500,
                                       description="finger size along the closing axis, mm")
    pad_length_mm: float | None = Field(default=None, gt=0, le=1000,
                                        description="pad length at the fingertip along the approach, mm")
    grip_force_n: float = Field(gt=0, le=1e5, description="closing force of the jaws, N")
    friction_coefficient: float = Field(default=DEFAULT_FRICTION, gt=0, le=5)
    max_payload_kg: float | None = Field(default=None, gt=0)
    rated_torque_nm: float | None = Field(default=None, gt=0,
                                          description="torque about the closing axis the grasp may carry, N*m")
    min_pad_overlap: float = Field(default=0.25, ge=0, le=1,
                                   description="share of each pad that must touch the part, 0..1")
    pad_tolerance_mm: float = Field(default=1.0, gt=0, le=20,
                                    description="surface within this of the pad plane counts as touching, mm")
    reach_mm: float | None = Field(default=None, ge=0, description="tool length from flange, mm (kept)")
    body_length_mm: float = Field(default=DEFAULT_BODY_LENGTH_MM, gt=0, le=5000,
                                  description="palm and body behind the fingers along the approach, mm")
    finger_joints: FingerJoints | None = Field(default=None, description="the robot's finger joints and their "
                                               "positions by jaw opening; default one joint `jaw_opening`, m")
    squeeze_mm: float = Field(default=0.0, ge=0, le=100, description="the grasp posture closes to the jaw "
                                                                      "width less this, mm (the fingers press)")
    posture_s: float = Field(default=0.0, ge=0, le=60, description="time to reach each posture, s")

    @model_validator(mode="after")
    def _check(self):
        joints = self.finger_joints
        if joints is not None and not (joints.openings_mm[0] <= self.min_opening_mm
                                       and joints.openings_mm[-1] >= self.max_opening_mm):
            raise ValueError(f"finger_joints.openings_mm ({joints.openings_mm[0]:g} .. {joints.openings_mm[-1]:g}) "
                             f"must span the stroke, {self.min_opening_mm:g} .. {self.max_opening_mm:g} mm")
        if self.min_opening_mm >= self.max_opening_mm:
            raise ValueError(f"min_opening_mm ({self.min_opening_mm}) must be below max_opening_mm "
                             f"({self.max_opening_mm})")
        if self.pad_length_mm is not None and self.pad_length_mm > self.finger_depth_mm:
            raise ValueError(f"pad_length_mm ({self.pad_length_mm}) cannot exceed finger_depth_mm "
                             f"({self.finger_depth_mm})")
        return self

    @property
    def pad_mm(self) -> float:
        """Pad length along the approach, mm."""
        if self.pad_length_mm is not None:
            return self.pad_length_mm
        return min(self.finger_width_mm, self.finger_depth_mm)

    @property
    def tip_past_contact_mm(self) -> float:
        return self.pad_mm / 2.0

    @property
    def palm_behind_contact_mm(self) -> float:
        return self.finger_depth_mm - self.tip_past_contact_mm

    def footprint_radius_mm(self) -> float:
        return self.finger_width_mm / 2.0

    def openings_mm(self, jaw_width_mm):
        """Open by ``PRE_GRASP_CLEARANCE_MM`` per finger beyond the jaw width (at most the stroke)
        before closing on the jaw width."""
        jaw = np.asarray(jaw_width_mm, dtype=float)
        return np.minimum(jaw + 2.0 * PRE_GRASP_CLEARANCE_MM, self.max_opening_mm), jaw

    def max_contact_force_n(self) -> float:
        return self.grip_force_n

    def joint_posture(self, opening_mm: float, grasp: bool) -> JointPosture:
        """The finger joints at ``opening_mm``; the grasp posture closes ``squeeze_mm`` past the jaw
        width (not below the smallest opening) and pushes with the grip force on every joint."""
        target = max(float(opening_mm) - self.squeeze_mm, self.min_opening_mm) if grasp else float(opening_mm)
        if self.finger_joints is None:
            names, positions = [JAW_JOINT], [target * 1e-3]
        else:
            names, positions = list(self.finger_joints.names), self.finger_joints.at(target)
        return JointPosture(names=names, positions=positions, effort=[self.grip_force_n] * len(names) if grasp else [],
                            seconds=self.posture_s)

    def pad_mean_radius_mm(self) -> float:
        """Mean distance (mm) of a pad's area (finger width x pad length) from its centre: the lever
        of its twisting friction under evenly spread pressure."""
        n = 64
        x = ((np.arange(n) + 0.5) / n - 0.5) * self.finger_width_mm
        y = ((np.arange(n) + 0.5) / n - 0.5) * self.pad_mm
        return float(np.hypot(x[:, None], y[None, :]).mean())

    def swept_prisms(self, grasps) -> list[SweptPrism]:
        """Both fingers at the pre-grasp opening (fingertip to palm), and the palm with the body
        behind it (module docstring geometry)."""
        half = self.openings_mm(grasps.extras["jaw_width"])[0] / 2.0              # (K,)
        t, w = self.finger_thickness_mm, self.finger_width_mm / 2.0
        tip, palm = -self.tip_past_contact_mm, self.palm_behind_contact_mm
        fingers = []
        for inner, outer in ((half, half + t), (-half - t, -half)):
            outline = np.stack([np.column_stack([inner, -np.full_like(half, w)]),
                                np.column_stack([outer, -np.full_like(half, w)]),
                                np.column_stack([outer, np.full_like(half, w)]),
                                np.column_stack([inner, np.full_like(half, w)])], axis=1)   # (K, 4, 2)
            fingers.append(SweptPrism(z_low=tip, z_high=palm, outline=outline))
        span = self.max_opening_mm / 2.0 + t
        body = np.array([(-span, -w), (span, -w), (span, w), (-span, w)])
        return fingers + [SweptPrism(z_low=palm, z_high=palm + self.body_length_mm, outline=body)]

    def contact_points(self, grasps) -> np.ndarray:
        """Both finger contacts."""
        return np.stack([grasps.extras["contact_a"], grasps.extras["contact_b"]], axis=1)

    def thesis_specifications(self) -> dict:
        return {"name": self.name, "type": "gripper", "max_width": self.max_opening_mm,
                "min_width": self.min_opening_mm, "finger_width": self.finger_width_mm,
                "finger_depth": self.finger_depth_mm,
                "max_torque": None if self.rated_torque_nm is None else self.rated_torque_nm * NM_TO_GMM}

    @classmethod
    def from_template(cls, entry: dict) -> dict:
        """Native fields from a thesis-template entry already checked by the template model."""
        what = "a parallel gripper"
        spec = entry["specification"]
        dims = spec["end_effector"]["dimensions"]
        load, dist = spec.get("max_load") or {}, spec.get("max_distances") or {}
        fields = {
            "name": entry["name"], "type": "gripper",
            "min_opening_mm": dist.get("min_stroke") or 0.0,
            "max_opening_mm": need(entry, "specification.max_distances.max_stroke", what),
            "finger_width_mm": need(entry, "specification.end_effector.dimensions.y", what),
            "finger_depth_mm": need(entry, "specification.end_effector.dimensions.z", what),
            "grip_force_n": need(entry, "specification.max_load.max_force", what),
            "max_payload_kg": load.get("max_payload") or None,
            "rated_torque_nm": load.get("max_torque") or None,
            "reach_mm": dist.get("max_reach") or None,
        }
        if dims.get("x"):
            fields["finger_thickness_mm"] = dims["x"]
        return {**fields, **lip_friction(entry)}
