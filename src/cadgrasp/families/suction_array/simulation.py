"""Suction arrays in the simulation: every cup seals (or not) on its own, and every sealed cup holds
the part through constraints of its own on the one frame the robot lifts.

Seal: each cup comes down the array's axis at its place on the frame and is judged by the vacuum
tools' own seal test (``sim.vacuum.evaluate_seal``: rim, holes, obstruction, the lip swivelling up to
``cup_tilt_deg``). The plungers: a cup whose lip lands lower than the highest contact by more than the
stroke and its lip's compression cannot reach. The holding set is the sealed cups that reach
(``valve_per_cup``: at least ``min_sealed``; ``shared``: every cup, or the vacuum is lost).

Holding: each holding cup is its own compliant constraint between the part and the frame (the
anchor the robot moves): a ring of ``_RING_POINTS`` springs on its lip circle, stiff in every
direction (as stiff as a stable explicit step allows: the part sags about a millimetre or less)
and critically damped on its stiffest mode, whose stiffness is in proportion to the lip's area, so
the part's load is shared among the cups as the frame's stiffnesses share it (the planner's
statics) and each cup carries a moment only through its own ring. PyBullet's rigid constraints were tried first: several on one body are redundant, and the
solver split the load among them arbitrarily (one cup carried the whole lateral push). Each step,
every cup's spring forces are summed into its pull, shear, peel and twist in its lip frame, and
checked against its own holding force and torque limit (``sim.vacuum.limits``) as a single cup's
are. The first cup to let go ends the trial with the cups' failure code, and the trial records
which cup it was (``first_cup``, layout index) and why (``first_cup_reason``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cadgrasp.core.frames import orthogonal_unit
from cadgrasp.core.physics import G
from cadgrasp.sim import baseline
from cadgrasp.sim.trial import Simulation, Trial
from cadgrasp.sim.vacuum import DEFAULT_LIP_FRICTION, VacuumTool, evaluate_seal, limits, worst_lateral
from cadgrasp.sim.world import ANCHOR_HEIGHT_M, M_PER_MM, PartWorld, lift_profile

#: Springs per cup, equally spaced on its lip circle: a ring whose bending stiffness is the
#: planner's (r^2 / 2 per unit of pull stiffness).
_RING_POINTS = 4
#: The stiffest mode's natural frequency times the timestep: with that mode critically damped an
#: explicit step is stable below 1; a lift mode this stiff sags the part g (dt / 0.7)^2 (0.35 mm at
#: 240 Hz) under its weight, and more where a rotation is the stiffest mode.
_OMEGA_DT = 0.7
#: Float noise (mm) allowed on the plungers' reach.
_REACH_TOL_MM = 1e-3


@dataclass
class ArrayTool:
    """What the trials need of a suction array (pickles with the chunks)."""

    name: str
    cups: list                    # VacuumTool per layout position
    offsets_mm: np.ndarray        # (n, 2) cup centres, tool x-y
    stroke_mm: float
    needed: int
    shared: bool
    lip_friction: float | None = None  # None: the simulation's own lip friction

    @classmethod
    def of(cls, spec) -> "ArrayTool":
        cups = [VacuumTool(name=f"{spec.name} cup {k}", shape="disk", radius_mm=c.radius_mm,
                           penetration_mm=c.penetration_mm, rated_force_n=c.rated_force_n,
                           rated_torque_nm=c.rated_torque_nm, vacuum_kpa=c.vacuum_kpa)
                for k, c in enumerate(spec.cup_specs)]
        return cls(name=spec.name, cups=cups, offsets_mm=np.asarray(spec.offsets_mm, dtype=float),
                   stroke_mm=float(spec.stroke_mm), needed=int(spec.needed), shared=spec.circuit == "shared")


@dataclass
class _Hold:
    """The cups holding in one trial: index, seal, force and torque caps, and their springs: ring
    points (R, 3) in the part frame (mm) and per point stiffness (N/m) and damping (N s/m)."""

    index: list = field(default_factory=list)
    seals: list = field(default_factory=list)
    caps: list = field(default_factory=list)
    points_mm: list = field(default_factory=list)
    stiffness: list = field(default_factory=list)
    damping: list = field(default_factory=list)


def seals(world: PartWorld, caster, tool: ArrayTool, point, axis, x_axis):
    """Every cup's seal coming down ``axis`` at its place on the frame centred at ``point`` (part
    frame, mm), and which of them hold (sealed and within the plungers' reach)."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    x = orthogonal_unit(np.asarray(x_axis, float)[None], axis[None])[0]
    y = np.cross(axis, x)
    found = [evaluate_seal(caster, world.part.mesh, cup, np.asarray(point, float) + u * x + v * y, axis, x,
                           world.options) for cup, (u, v) in zip(tool.cups, tool.offsets_mm)]
    level = np.array([(s.centre_mm - point) @ axis if s.contact else -np.inf for s in found])
    top = level.max()
    reach = np.array([top - lv <= tool.stroke_mm + cup.penetration_mm + _REACH_TOL_MM
                      for lv, cup in zip(level, tool.cups)])
    holding = np.array([s.sealed for s in found]) & reach
    return found, holding, reach


def _seal_words(seal, holds: bool, reaches: bool) -> str:
    if holds:
        return "sealed"
    if seal.contact and not reaches:
        return "out of stroke"
    return seal.reason


def run_trial(world: PartWorld, caster, tool: ArrayTool, point, axis, x_axis) -> Trial:
    """One trial of an array grasp whose frame centre is ``point``, approached along ``axis``."""
    found, holding, reach = seals(world, caster, tool, point, axis, x_axis)
    detail = {"seal": ";".join(_seal_words(s, h, r) for s, h, r in zip(found, holding, reach)),
              "sealed_cups": int(holding.sum()), "first_cup": None, "first_cup_reason": None}
    if not any(s.contact for s in found):
        return Trial("no_initial_contact", "no_initial_contact", detail)
    hold = _Hold()
    for i in np.flatnonzero(holding):
        hold.index.append(int(i))
        hold.seals.append(found[i])
        hold.caps.append(limits(tool.cups[i], found[i]))
    weight = world.mass_kg * G
    total = sum(f for f, _ in hold.caps)
    detail.update(holding_force_n=round(total, 4), weight_n=round(weight, 4))
    enough = len(hold.index) == len(tool.cups) if tool.shared else len(hold.index) >= tool.needed
    if not enough or total < weight:
        return Trial("insufficient_vacuum", "insufficient_vacuum", detail)
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    x = orthogonal_unit(np.asarray(x_axis, float)[None], axis[None])[0]
    world.place(np.asarray(point, float), np.column_stack([x, np.cross(axis, x), axis]))
    _springs(world, tool, hold)
    return _lift_and_push(world, tool, hold, detail)


def _springs(world: PartWorld, tool: ArrayTool, hold: _Hold) -> None:
    """Each holding cup's ring of springs on its lip circle, its share of the stiffness by its lip
    area, spread evenly over its ring. The stiffness is as high as a stable explicit step allows:
    the stiffest mode of the part on its springs, a translation or a rotation (a thin plate tips
    about its long axis faster than it moves), runs at ``_OMEGA_DT`` / timestep, and the damping,
    proportional to the stiffness, damps that mode critically."""
    angles = 2.0 * math.pi * np.arange(_RING_POINTS) / _RING_POINTS
    areas = np.array([tool.cups[i].radius_mm ** 2 for i in hold.index])
    for i, seal in zip(hold.index, hold.seals):
        radius = tool.cups[i].radius_mm
        hold.points_mm.append(seal.centre_mm + radius * (np.cos(angles)[:, None] * seal.lip[:, 0] +
                                                         np.sin(angles)[:, None] * seal.lip[:, 1]))
    shares = areas / areas.sum() / _RING_POINTS
    omega = _OMEGA_DT / world.options.timestep_s
    scale = omega ** 2 / _stiffest_mode(world, hold.points_mm, shares)
    for share in shares:
        hold.stiffness.append(scale * share)
        hold.damping.append(2.0 / omega * scale * share)


def _stiffest_mode(world: PartWorld, rings_mm: list, shares: np.ndarray) -> float:
    """The largest squared angular frequency (1/s^2) of the part (mass and inertia about its centre
    of mass) on isotropic springs of stiffness ``shares[k]`` N/m at every point of ring k: the
    largest eigenvalue of M^-1/2 K M^-1/2 for the 6 x 6 stiffness K and mass matrix M."""
    r = np.concatenate([np.asarray(ring, float) for ring in rings_mm]) * M_PER_MM - world.com_m
    k = np.repeat(shares, [len(ring) for ring in rings_mm])
    cross = np.zeros((len(r), 3, 3))  # [r]x: cross @ v = r x v
    cross[:, 0, 1], cross[:, 0, 2], cross[:, 1, 2] = -r[:, 2], r[:, 1], -r[:, 0]
    cross -= cross.transpose(0, 2, 1)
    stiffness = np.zeros((6, 6))
    stiffness[:3, :3] = k.sum() * np.eye(3)
    stiffness[:3, 3:] = -np.einsum("p,pij->ij", k, cross)
    stiffness[3:, :3] = -stiffness[:3, 3:]
    stiffness[3:, 3:] = -np.einsum("p,pij,pjk->ik", k, cross, cross)
    inertia = world.principal @ np.diag(world.inertia_kgm2) @ world.principal.T
    root = np.zeros((6, 6))
    root[:3, :3] = np.eye(3) / math.sqrt(world.mass_kg)
    values, vectors = np.linalg.eigh(inertia)
    root[3:, 3:] = vectors @ np.diag(1.0 / np.sqrt(values)) @ vectors.T
    return float(np.linalg.eigvalsh(root @ stiffness @ root).max())


def _spring_forces(world: PartWorld, hold: _Hold, starts: list, lift_m: float, speed_m_s: float) -> list:
    """Apply every cup's spring forces to the part for this step: [(points (R, 3) m, forces (R, 3)
    N), ...] per holding cup, world frame."""
    p = world.p
    rotation, shift = world.part_pose()
    com = world.com_world()
    velocity, spin = (np.asarray(v) for v in p.getBaseVelocity(world.body))
    out = []
    for k in range(len(hold.index)):
        points = hold.points_mm[k] * M_PER_MM @ rotation.T + shift
        moving = velocity + np.cross(spin, points - com)
        forces = (-hold.stiffness[k] * (points - (starts[k] + lift_m * world.lift_axis))
                  - hold.damping[k] * (moving - speed_m_s * world.lift_axis))
        for q, f in zip(points, forces):
            p.applyExternalForce(world.body, -1, f.tolist(), q.tolist(), p.WORLD_FRAME)
        out.append((points, forces))
    return out


def _cup_state(world: PartWorld, hold: _Hold, k: int, points: np.ndarray, forces: np.ndarray):
    """(pull, shear N; peel, twist N*m) holding cup k exerts on the part, in its lip frame."""
    rotation, shift = world.part_pose()
    lip = rotation @ hold.seals[k].lip
    centre = rotation @ (hold.seals[k].centre_mm * M_PER_MM) + shift
    force = forces.sum(axis=0)
    moment = np.cross(points - centre, forces).sum(axis=0)
    f_lip, m_lip = lip.T @ force, lip.T @ moment
    return f_lip[2], math.hypot(f_lip[0], f_lip[1]), math.hypot(m_lip[0], m_lip[1]), abs(m_lip[2])


def _first_to_let_go(world: PartWorld, tool: ArrayTool, hold: _Hold, applied: list, phase: str, peaks: dict):
    """(code, cup index, why) of the first holding cup over a limit, or None."""
    friction = next(f for f in (world.options.lip_friction, tool.lip_friction, DEFAULT_LIP_FRICTION) if f is not None)
    for k, i in enumerate(hold.index):
        pull, shear, peel, twist = _cup_state(world, hold, k, *applied[k])
        peaks["pull_n"] = max(peaks["pull_n"], pull)
        peaks["peel_nm"] = max(peaks["peel_nm"], peel)
        force_cap, torque_cap = hold.caps[k]
        pressing = max(force_cap - pull, 0.0)
        twist_arm = 2.0 / 3.0 * tool.cups[i].radius_mm * M_PER_MM
        if peel > torque_cap:
            return ("torque_exceeded_lift" if phase == "lift" else "torque_exceeded_perturb"), i, \
                f"peel {peel:.3g} N*m > {torque_cap:.3g}"
        if pull > force_cap or shear > friction * pressing or twist > friction * pressing * twist_arm:
            return ("lost_during_lift" if phase == "lift" else "lost_at_end"), i, \
                f"pull {pull:.3g} N, shear {shear:.3g} N, twist {twist:.3g} N*m over {force_cap:.3g} N"
    return None


def _lift_and_push(world: PartWorld, tool: ArrayTool, hold: _Hold, detail: dict) -> Trial:
    """Settle, lift, hold, push sideways and hold, as a single cup's trial; the first cup over a
    limit ends it."""
    p, options = world.p, world.options
    anchor = np.array([0.0, 0.0, ANCHOR_HEIGHT_M])
    starts = [np.array([world.to_world(q) for q in ring]) for ring in hold.points_mm]
    weight = world.mass_kg * G
    lateral_n = options.perturb_factor * weight
    push = worst_lateral(world.com_world() - anchor, weight, lateral_n, world.lift_axis) * lateral_n
    peaks = {"pull_n": 0.0, "peel_nm": 0.0}
    lift = lift_profile(options)
    heights = np.concatenate([np.zeros(options.steps(options.settle_s)), lift,
                              np.full(options.steps(options.hold_s), lift[-1])])
    speeds = np.diff(np.concatenate([[0.0], heights])) / options.timestep_s
    phases = [("lift", False)] * len(heights)
    if options.perturb_s > 0 and options.perturb_factor > 0:
        phases += [("perturb", True)] * options.steps(options.perturb_s)
        phases += [("perturb", False)] * options.steps(options.hold_s)
    for step, (phase, pushing) in enumerate(phases):
        z = heights[min(step, len(heights) - 1)]
        speed = speeds[step] if step < len(speeds) else 0.0
        applied = _spring_forces(world, hold, starts, z, speed)
        if pushing:
            p.applyExternalForce(world.body, -1, push.tolist(), world.com_world().tolist(), p.WORLD_FRAME)
        p.stepSimulation()
        failed = _first_to_let_go(world, tool, hold, applied, phase, peaks)
        if failed is not None:
            code, cup, why = failed
            detail.update(first_cup=int(cup), first_cup_reason=why, **{k: round(v, 5) for k, v in peaks.items()})
            return Trial(code, code if phase == "lift" else "success", detail)
    detail.update({k: round(v, 5) for k, v in peaks.items()})
    return Trial("success", "success", detail)


class ArraySimulation(Simulation):
    """Trials of a suction array (``tool``: an ``ArrayTool``): the thesis's random baseline (the
    frame centred on random surface points) and ``run_trial`` on each grasp."""

    chunk_size = 8

    def random(self, caster, points, normals, rng):
        return baseline.random_vacuum_grasps(points, normals, rng)

    def run_trials(self, world: PartWorld, caster, points, axes, x_axes) -> list[Trial]:
        return [run_trial(world, caster, self.tool, points[i], axes[i], x_axes[i]) for i in range(len(points))]
