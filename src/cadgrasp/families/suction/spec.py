"""Suction cup spec."""
from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from cadgrasp.core.physics import NM_TO_GMM, vacuum_force_n
from cadgrasp.families.spec import DEFAULT_BODY_LENGTH_MM, DEFAULT_LIP_FRICTION, SweptPrism, ToolSpec
from cadgrasp.families.template import body_length, lip_friction, need


class SuctionCup(ToolSpec):
    """A round suction cup. ``penetration_mm`` is how far its lip compresses (the thesis's d_p)."""

    family = "suction"
    type: Literal["suction"] = "suction"
    diameter_mm: float = Field(gt=0, le=2000)
    penetration_mm: float = Field(gt=0, le=200)
    rated_force_n: float | None = Field(default=None, gt=0, description="vertical holding force, N")
    rated_torque_nm: float | None = Field(default=None, gt=0, description="peel (tilting) torque, N*m")
    vacuum_kpa: float | None = Field(default=None, gt=0, le=101.325,
                                     description="vacuum below ambient, kPa; gives force when not rated")
    max_payload_kg: float | None = Field(default=None, gt=0)
    friction_coefficient: float = Field(default=DEFAULT_LIP_FRICTION, gt=0, le=5,
                                        description="lip on the part: the shear it carries per N pressing")
    reach_mm: float | None = Field(default=None, ge=0, description="tool length from flange, mm (kept)")
    body_length_mm: float = Field(default=DEFAULT_BODY_LENGTH_MM, gt=0, le=5000,
                                  description="cup and body behind the lip along the approach, mm")

    @property
    def radius_mm(self) -> float:
        return self.diameter_mm / 2.0

    @property
    def area_mm2(self) -> float:
        return float(np.pi * self.radius_mm ** 2)

    def footprint_radius_mm(self) -> float:
        return self.radius_mm

    def holding_force_n(self) -> float | None:
        """What the cup holds wherever it seals, N: its rating, else its vacuum over its disk;
        None when neither is given (not rated)."""
        if self.rated_force_n is not None:
            return self.rated_force_n
        if self.vacuum_kpa is not None:
            return float(vacuum_force_n(self.vacuum_kpa, np.pi * self.radius_mm ** 2))
        return None

    def tcp_press_mm(self) -> float:
        """The lip is compressed by ``penetration_mm`` when the cup seals."""
        return self.penetration_mm

    def swept_prisms(self, grasps) -> list[SweptPrism]:
        """A cylinder of the cup's diameter from the lip (at the contact) back ``body_length_mm``."""
        return [SweptPrism(z_low=0.0, z_high=self.body_length_mm, radius_mm=self.radius_mm)]

    def thesis_specifications(self) -> dict:
        return {"name": self.name, "type": "suction", "max_width": self.diameter_mm,
                "max_penetration": self.penetration_mm,
                "max_torque": None if self.rated_torque_nm is None else self.rated_torque_nm * NM_TO_GMM}

    @classmethod
    def from_template(cls, entry: dict) -> dict:
        """Native fields from a thesis-template entry already checked by the template model."""
        spec = entry["specification"]
        load, dist = spec.get("max_load", {}), spec.get("max_distances", {})
        return {"name": entry["name"], "type": "suction",
                "diameter_mm": need(entry, "specification.end_effector.dimensions.diameter", "a suction cup"),
                "penetration_mm": need(entry, "specification.max_distances.max_height_diff", "a suction cup"),
                "rated_force_n": load.get("max_force") or None,
                "rated_torque_nm": load.get("max_torque") or None,
                "max_payload_kg": load.get("max_payload") or None,
                "reach_mm": dist.get("max_reach") or None,
                **lip_friction(entry), **body_length(spec)}

