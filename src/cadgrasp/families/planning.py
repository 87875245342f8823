"""What every planner receives: the part, its surface samples, a ray caster and the options."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cadgrasp.core.physics import DEFAULT_ACCELERATION, DEFAULT_SAFETY_FACTOR
from cadgrasp.part.model import Part
from cadgrasp.geometry.heightmap import SharedPlaneMaps
from cadgrasp.geometry.raycast import RayCaster
from cadgrasp.part.sampling import SurfaceSamples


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
    poses: "stable" (the part's stable resting poses, ``poses.stable_poses``) or "none".
    up: (3,) part-frame axis pointing up, for one given pose instead of the stable ones.
    max_tilt_deg: a grasp is reachable in a pose when its approach is within this of world up.
    noise_mm / noise_deg: the placement error robustness is measured under: offsets up to this far
        across the approach, tilts of the approach up to this (``planning.robust``).
    robustness_samples: perturbed placements per grasp (K); 0 measures no robustness.
    min_robustness: a grasp is reachable in a pose only when this share of them passes (0..1).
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
    poses: str = "stable"
    up: tuple | None = None
    max_tilt_deg: float = 60.0
    noise_mm: float = 2.0
    noise_deg: float = 3.0
    robustness_samples: int = 32
    min_robustness: float = 0.9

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
        if self.poses not in ("stable", "none"):
            raise ValueError(f"poses must be 'stable' or 'none', got {self.poses!r}")
        if self.up is not None:
            up = np.asarray(self.up, dtype=float)
            if self.poses == "none":
                raise ValueError("give up or poses='none', not both")
            if up.shape != (3,) or not np.isfinite(up).all() or not up.any():
                raise ValueError(f"up must be three finite numbers, not all zero, got {self.up}")
        if not np.isfinite(self.max_tilt_deg) or not 0 <= self.max_tilt_deg <= 180:
            raise ValueError(f"max_tilt_deg must be in 0..180 deg, got {self.max_tilt_deg}")
        if not np.isfinite(self.noise_mm) or not 0 <= self.noise_mm <= 100:
            raise ValueError(f"noise_mm must be in 0..100 mm, got {self.noise_mm}")
        if not np.isfinite(self.noise_deg) or not 0 <= self.noise_deg <= 45:
            raise ValueError(f"noise_deg must be in 0..45 deg, got {self.noise_deg}")
        if int(self.robustness_samples) != self.robustness_samples or not 0 <= self.robustness_samples <= 1024:
            raise ValueError(f"robustness_samples must be a whole number in 0..1024, got {self.robustness_samples}")
        if not np.isfinite(self.min_robustness) or not 0 <= self.min_robustness <= 1:
            raise ValueError(f"min_robustness must be in 0..1, got {self.min_robustness}")
        return self


@dataclass
class PlanContext:
    """``plane_maps``: the plane maps cast so far in this plan, which planners share."""

    part: Part
    samples: SurfaceSamples
    caster: RayCaster
    options: PlanOptions
    plane_maps: SharedPlaneMaps = field(default_factory=SharedPlaneMaps)
