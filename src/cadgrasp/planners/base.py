"""What every planner receives: the part, its surface samples, a ray caster and the options."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..physics import DEFAULT_ACCELERATION, DEFAULT_SAFETY_FACTOR
from ..part import Part
from ..raycast import RayCaster
from ..sampling import SurfaceSamples


@dataclass(frozen=True)
class PlanOptions:
    """Planner options; every length in mm.

    resolution_mm: height-map cell size. A feature wider than one cell is always seen.
    margin_cap_mm: positional margins are measured up to this far (and the score saturates there).
    min_margin_mm: a grasp must survive a slide of this much in its plane (robot placement error;
        also keeps a cup rim clear of the mesh's 0.05 mm chord error at an edge).
    safety_factor: holding force must reach S x m (g + a).
    acceleration: vertical acceleration a of the lift, m/s^2.
    normal_angle_deg / position_eps_mm: the two DBSCAN radii (position default: 1.5 x sample spacing).
    approach_mm / retreat_mm: how far the exported pre-grasp and retreat poses lie from the TCP.
    """

    resolution_mm: float = 1.0
    margin_cap_mm: float = 5.0
    min_margin_mm: float = 0.5
    safety_factor: float = DEFAULT_SAFETY_FACTOR
    acceleration: float = DEFAULT_ACCELERATION
    normal_angle_deg: float = 10.0
    position_eps_mm: float | None = None
    cluster: bool = True
    approach_mm: float = 50.0
    retreat_mm: float = 50.0

    def validate(self) -> "PlanOptions":
        for name in ("resolution_mm", "margin_cap_mm", "safety_factor", "normal_angle_deg"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a positive number, got {value}")
        if not np.isfinite(self.min_margin_mm) or not 0 <= self.min_margin_mm < self.margin_cap_mm:
            raise ValueError(f"min_margin_mm must be in [0, margin_cap_mm), got {self.min_margin_mm}")
        if not np.isfinite(self.acceleration) or self.acceleration < 0:
            raise ValueError(f"acceleration must be >= 0 m/s^2, got {self.acceleration}")
        for name in ("approach_mm", "retreat_mm"):
            value = getattr(self, name)
            if not np.isfinite(value) or not 0 <= value <= 10000:
                raise ValueError(f"{name} must be in 0..10000 mm, got {value}")
        if self.safety_factor < 1:
            raise ValueError(f"safety_factor must be >= 1, got {self.safety_factor}")
        return self


@dataclass
class PlanContext:
    part: Part
    samples: SurfaceSamples
    caster: RayCaster
    options: PlanOptions
