"""Foam (sponge) vacuum pad spec: a rectangular pad that seals with partial contact."""
from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from cadgrasp.core.physics import NM_TO_GMM
from cadgrasp.families import template
from cadgrasp.families.spec import DEFAULT_BODY_LENGTH_MM, DEFAULT_LIP_FRICTION, SweptPrism, ToolSpec

#: Compression, as a share of the free thickness, below which a foam does not seal: the sponge
#: gasket makers' minimum for a seal is 10-15 % of the thickness (docs/tools.md, "Foam pads").
SEAL_STRAIN = 0.15
#: Free thickness per mm of compressible depth when a pad gives no ``thickness_mm``: the thesis's
#: Kenos KCS Foam-110 compresses 20 of its 30 mm.
THICKNESS_PER_DEPTH = 1.5
#: The planner counts a surface as covered only this share of the usable depth below the peak: cut
#: foam's thickness tolerance is about +-10 %, so a pad may compress that much less than nominal.
PLAN_DEPTH_SHARE = 0.9


class FoamPad(ToolSpec):
    """A rectangular foam vacuum pad of ``width_mm`` (tool +X) by ``height_mm`` (tool +Y).

    ``penetration_mm`` is how far the foam compresses (the thesis's d_p); ``min_coverage`` the share
    of the pad's own area that must touch the part (p_c, 0..1). The foam seals only where it is
    compressed by at least ``SEAL_STRAIN`` of its thickness, so a surface seals within
    ``usable_depth_mm`` = ``usable_share`` x d_p below the highest point under the pad (default share
    1 - SEAL_STRAIN x thickness / d_p); the planner counts ``PLAN_DEPTH_SHARE`` of that. The planner tries the pad rotated
    about its axis in steps of ``rotation_step_deg``: over 0..90 deg (exclusive) for a square pad,
    0..180 deg (exclusive) for a rectangle, since a pad rotated by its symmetry angle is the same pad.
    """

    family = "sponge"
    type: Literal["sponge"] = "sponge"
    width_mm: float = Field(gt=0, le=2000)
    height_mm: float = Field(gt=0, le=2000)
    thickness_mm: float | None = Field(default=None, gt=0, description="pad thickness, mm (kept)")
    penetration_mm: float = Field(gt=0, le=500)
    min_coverage: float = Field(gt=0, le=1)
    usable_share: float | None = Field(default=None, gt=0, le=1,
                                       description="share of penetration_mm over which the foam seals; "
                                                   "default 1 - 0.15 x thickness / penetration")
    rated_force_n: float | None = Field(default=None, gt=0, description="vertical holding force, N")
    rated_torque_nm: float | None = Field(default=None, gt=0, description="peel (tilting) torque, N*m")
    vacuum_kpa: float | None = Field(default=None, gt=0, le=101.325,
                                     description="vacuum below ambient, kPa; with the covered area it "
                                                 "gives the force when none is rated")
    max_payload_kg: float | None = Field(default=None, gt=0)
    friction_coefficient: float = Field(default=DEFAULT_LIP_FRICTION, gt=0, le=5,
                                        description="foam on the part: the shear it carries per N pressing")
    reach_mm: float | None = Field(default=None, ge=0, description="tool length from flange, mm (kept)")
    rotation_step_deg: float = Field(default=15.0, gt=0, le=90)
    body_length_mm: float = Field(default=DEFAULT_BODY_LENGTH_MM, gt=0, le=5000,
                                  description="pad and body behind the foam face along the approach, mm")

    @model_validator(mode="after")
    def _penetration_fits_pad(self):
        if self.thickness_mm is not None and self.penetration_mm > self.thickness_mm:
            raise ValueError(f"penetration_mm ({self.penetration_mm}) exceeds thickness_mm ({self.thickness_mm})")
        return self

    @property
    def usable_depth_mm(self) -> float:
        """How far below the highest point under the pad a surface still seals, mm (class doc)."""
        if self.usable_share is not None:
            return self.usable_share * self.penetration_mm
        thickness = self.thickness_mm if self.thickness_mm is not None else THICKNESS_PER_DEPTH * self.penetration_mm
        return max(self.penetration_mm - SEAL_STRAIN * thickness, 0.25 * self.penetration_mm)

    @property
    def planned_depth_mm(self) -> float:
        """The depth the planner counts coverage over, mm: the usable depth less its margin."""
        return PLAN_DEPTH_SHARE * self.usable_depth_mm

    @property
    def area_mm2(self) -> float:
        return self.width_mm * self.height_mm

    @property
    def is_square(self) -> bool:
        return math.isclose(self.width_mm, self.height_mm, rel_tol=1e-9)

    def rotations_deg(self) -> np.ndarray:
        """The pad angles tried about the approach axis, deg (0 = width along the frame's x axis)."""
        period = 90.0 if self.is_square else 180.0
        return np.arange(0.0, period - 1e-9, self.rotation_step_deg)

    def footprint_radius_mm(self) -> float:
        return 0.5 * math.hypot(self.width_mm, self.height_mm)

    def tcp_press_mm(self) -> float:
        """The foam is pressed in by the depth it seals over (``usable_depth_mm``), not its whole
        compressible depth."""
        return self.usable_depth_mm

    def swept_prisms(self, grasps) -> list[SweptPrism]:
        """A box of the pad's outline from the foam face (at the contact) back ``body_length_mm``."""
        w, h = self.width_mm / 2.0, self.height_mm / 2.0
        outline = np.array([(-w, -h), (w, -h), (w, h), (-w, h)])
        return [SweptPrism(z_low=0.0, z_high=self.body_length_mm, outline=outline)]

    def thesis_specifications(self) -> dict:
        return {"name": self.name, "type": "sponge", "max_width": self.width_mm, "max_height": self.height_mm,
                "max_penetration": self.penetration_mm, "min_coverage": self.min_coverage,
                "max_torque": None if self.rated_torque_nm is None else self.rated_torque_nm * NM_TO_GMM}

    @classmethod
    def from_template(cls, entry: dict) -> dict:
        """Native fields from a thesis-template entry (already checked by the template model)."""
        what = "a foam pad"
        dims = "specification.end_effector.dimensions"
        spec = entry["specification"]
        load, dist = spec.get("max_load", {}), spec.get("max_distances", {})
        return {"name": entry["name"], "type": "sponge",
                "width_mm": template.need(entry, f"{dims}.x", what),
                "height_mm": template.need(entry, f"{dims}.y", what),
                "thickness_mm": spec["end_effector"]["dimensions"].get("z") or None,
                "penetration_mm": template.need(entry, "specification.max_distances.max_height_diff", what),
                "min_coverage": template.min_coverage(entry, what),
                "rated_force_n": load.get("max_force") or None,
                "rated_torque_nm": load.get("max_torque") or None,
                "max_payload_kg": load.get("max_payload") or None,
                "reach_mm": dist.get("max_reach") or None,
                **template.lip_friction(entry), **template.body_length(spec)}
