"""Force, torque and payload checks every family's planner applies to its candidate grasps."""
from __future__ import annotations

import numpy as np

from cadgrasp.core import physics, scoring, statics
from cadgrasp.core.frames import matrices_from_quaternions
from cadgrasp.families.planning import PlanContext


def load_checks(ctx: PlanContext, points: np.ndarray, axes: np.ndarray, holding_force_n,
                rated_torque_nm: float | None, max_payload_kg: float | None):
    """Per-grasp arrays: torque (N*m), torque ratio, force safety factor, and pass masks.

    ``holding_force_n`` is a scalar or per-grasp array, or None when the tool has no force rating
    (then the force check passes and the safety factor is NaN: "not rated").
    """
    part, opts = ctx.part, ctx.options
    lever = physics.lever_mm(points, axes, part.centre_of_mass)
    # The lift's acceleration loads the seal's peel moment as much as its pull, so both checks use g + a.
    torque = physics.peel_torque_nm(part.mass, lever, opts.acceleration)
    if rated_torque_nm is None:
        torque_ratio = lever / max(ctx.caster.bounding_radius, 1e-9)
        torque_ok = np.ones(len(points), dtype=bool)
    else:
        torque_ratio = torque / rated_torque_nm
        torque_ok = torque <= rated_torque_nm
    load = physics.lift_load_n(part.mass, opts.acceleration)
    if holding_force_n is None:
        force_sf = np.full(len(points), np.nan)
        force_ok = np.ones(len(points), dtype=bool)
    else:
        force_sf = np.broadcast_to(np.asarray(holding_force_n, dtype=float) / load, (len(points),)).copy()
        force_ok = force_sf >= opts.safety_factor
    payload_ok = max_payload_kg is None or part.mass_kg <= max_payload_kg
    return {"torque_nm": torque, "torque_ratio": torque_ratio, "force_safety_factor": force_sf,
            "torque_ok": torque_ok, "force_ok": force_ok, "payload_ok": payload_ok}


def unliftable(part, options, max_payload_kg: float | None, most_force_n: float | None) -> str | None:
    """The load filter that rejects every grasp of a tool on ``part`` whatever the grasp: "payload"
    when the part weighs more than ``max_payload_kg``, "force" when ``most_force_n`` (the most any
    grasp of the tool can hold, N) falls short of the safety factor S times m (g + a); None when
    neither does (or the tool is not rated). The same comparisons as ``load_checks``."""
    if max_payload_kg is not None and part.mass_kg > max_payload_kg:
        return "payload"
    load = physics.lift_load_n(part.mass, options.acceleration)
    if most_force_n is not None and load > 0 and not most_force_n / load >= options.safety_factor:
        return "force"
    return None


def rejection_counts(counts: dict, payload_ok: bool, n_samples: int) -> dict:
    """Samples removed per filter, each sample counted once: a part over the tool's payload removes
    every sample, whatever the geometry filters found."""
    if payload_ok:
        return {**counts, "payload": 0}
    return {**dict.fromkeys(counts, 0), "payload": int(n_samples)}


def score(ctx: PlanContext, checks: dict, margin_mm: np.ndarray) -> np.ndarray:
    return scoring.combine(checks["torque_ratio"], margin_mm, checks["force_safety_factor"],
                           ctx.options.margin_cap_mm, ctx.options.safety_factor)


def lip_holding(part, grasps, downs: np.ndarray, options, hold_n, edge_mm: float, twist_mm: float):
    """``Family.holding`` of a vacuum lip (cup or pad) of ``grasps.tool``: the tool's axis is the
    approach; ``hold_n`` its holding force (scalar or (K,) N; None: not rated), ``edge_mm`` the
    distance from the contact to the lip's nearest edge, ``twist_mm`` its friction radius for twist."""
    tool = grasps.tool
    loads = statics.grasp_loads(part.mass, part.centre_of_mass, grasps.positions, grasps.approach, downs,
                                options.acceleration)
    hold = np.inf if hold_n is None else hold_n
    return statics.vacuum_holds(loads, hold, tool.friction_coefficient, options.safety_factor, edge_mm, twist_mm,
                                tool.rated_torque_nm)


def vacuum_hold_n(rated_force_n: float | None, vacuum_kpa: float | None, area_mm2):
    """A lip's holding force, N: the smaller of its rating and vacuum x the area that seals (the
    simulation's rule), whichever is known; None when neither is."""
    hold = rated_force_n
    if vacuum_kpa is not None:
        suction = physics.vacuum_force_n(vacuum_kpa, area_mm2)
        hold = suction if hold is None else np.minimum(hold, suction)
    return hold


def grip_holding(part, grasps, downs: np.ndarray, options, twist_mm):
    """``Family.holding`` of a parallel gripper (``grasps.tool``): loads about the closing axis (the
    grasp frame's +X) through the midpoint of the contacts; ``twist_mm`` (K,) the pads' friction
    radius for twist about that line."""
    tool = grasps.tool
    closing = matrices_from_quaternions(grasps.quaternions)[:, :, 0]
    loads = statics.grasp_loads(part.mass, part.centre_of_mass, grasps.positions, closing, downs,
                                options.acceleration)
    return statics.grip_holds(loads, tool.grip_force_n, tool.friction_coefficient, options.safety_factor,
                              twist_mm, tool.rated_torque_nm)
