"""Parallel gripper trials: two prismatic fingers close on the part with the tool's grip force, then
lift, a lateral push and a hold. The gripper family's own physics (no other family uses it), with
the family's simulation adapter, ``GripperSimulation``.

Geometry follows ``spec.py``: in the tool frame (origin midway between the contacts, +X the closing
axis, +Z the approach, pointing away from the part) each finger is a box of thickness (X) x width (Y)
x depth (Z) whose pad centre is at the contact, and a palm closes the fingers' far ends.

Physics: the palm is a dynamic body held by a fixed constraint that the robot moves; each finger is
a prismatic joint under a velocity motor whose force is capped, so a finger stalled on the part
squeezes with exactly the cap. The part's own friction is set to 1 and the fingers' to the tool's
coefficient, because Bullet multiplies the two. The phases, each step for a reason given in
``_GripperTrial``: the part rests on a table (its weight carried, held against sliding by mu m g
only); both fingers close at a tenth of the grip force; once they stall the table goes, finger b
holds its place (a gripper's fingers are coupled and its drive does not back-drive) and finger a's
force rises to the grip force over 0.1 s. Each pad is a 3 x 3 grid of collision cells whose contact
points are springs (a rubber pad: ``_PAD_GIVE_MM``), and the fingers are as heavy as the part (1 g to
1 kg), so that Bullet spreads the grip over the pad and converges on light parts.

The part is lost when a finger has not touched it for ``_CONTACT_GAP_S`` or the grasp point has
slid more than ``slip_mm`` relative to the palm; turning about the closing axis through the contacts
is allowed (the trial reports the most it turned, ``turn_deg``).
"""
from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass

import numpy as np

from cadgrasp.core.frames import orthogonal_unit
from cadgrasp.core.physics import G, friction_grip_n
from cadgrasp.sim import baseline
from cadgrasp.sim.trial import Simulation, Trial
from cadgrasp.sim.world import (
    ANCHOR_HEIGHT_M, COLLISION_MARGIN_M, M_PER_MM, WORLD_SOLVER_ITERATIONS, PartWorld,
    lift_profile
)
from cadgrasp.families.gripper.spec import PRE_GRASP_CLEARANCE_MM

_PALM_MM = 10.0
_PAD_CELLS = 3           # pad collision cells along each side (see gripper_urdf)
#: Contact points Bullet keeps between a box face and a flat face (its manifold's four corners).
_POINTS_PER_CELL = 4
#: How far (mm) a pad pressed flat on a face with the grip force gives. A gripper's pads are rubber:
#: 2-4 mm of Shore A 50-70 elastomer (E about 2-5 MPa) on a 20-30 mm pad at 100-250 N gives 0.1-0.5
#: mm, and 0.2 mm is the middle of that. The finger's squeeze (_SQUEEZE_SPEED_M_S over _RAMP_S: 1 mm)
#: closes that far and more, also when a sliding cell keeps one point in place of four.
_PAD_GIVE_MM = 0.2
_TABLE_FRICTION = 0.5    # friction coefficient of the surface the part rests on while the fingers close
_CLOSE_SPEED_M_S = 0.05
#: Closing speed (m/s) asked of the finger motors once they hold the part: any positive value keeps them
#: saturated at the grip force while the part is held; a small one limits what a slipping finger does.
_SQUEEZE_SPEED_M_S = 0.01
_TOUCH_SHARE = 0.1       # share of the grip force the fingers close with (see _GripperTrial._close_on_table)
_RAMP_S = 0.1            # time over which the squeeze rises from the touch force to the grip force
_BIG_FORCE_N = 1e7
#: A finger has let go of the part when it has touched it at no point for this long (s). Bullet
#: rebuilds its contact points every step, and with the 0.5 mm breaking threshold a pad on a thin
#: wall loses its points for a single step while the surfaces stay pressed together (a 4 mm plate
#: held within 0.4 mm of slip for a whole trial, bar five single steps without a point). A part that
#: has really left a finger stays apart: it falls, or slides out past ``slip_mm``.
_CONTACT_GAP_S = 0.02
#: Finger mass (kg) = the part's, within these bounds. Bullet's contact solver needs the bodies it
#: squeezes together to have similar masses: 50 g fingers closed straight through the 2.5 mm wall of a
#: 9 g key (the contact held 53 N each side but not the fingers' speed), 5 g fingers held it. The
#: fingers' mass loads only their own joints and the palm, never the grip.
_FINGER_KG_RANGE = (0.001, 1.0)
_PALM_KG = 0.5
#: Solver iterations during a gripper trial. Bullet's sequential-impulse solver converges slowly on
#: friction grasps: too few let a box held at half the friction capacity creep under the lateral
#: push (tests/test_sim.py asks for under 0.05 mm); 400 hold it, and the solve is most of a trial's
#: cost (docs/history.md has the measurements).
_SOLVER_ITERATIONS = 400


@dataclass
class GripperTool:
    name: str
    min_opening_mm: float
    max_opening_mm: float
    finger_width_mm: float
    finger_depth_mm: float
    finger_thickness_mm: float
    pad_mm: float
    grip_force_n: float
    friction: float

    def pad_stiffness_n_m(self) -> float:
        """Normal stiffness (N/m) of one contact point of a pad: the whole pad, pressed flat with the
        grip force, gives ``_PAD_GIVE_MM``. A cell flat on a face has ``_POINTS_PER_CELL`` points."""
        return self.grip_force_n / (_PAD_GIVE_MM * M_PER_MM) / (_POINTS_PER_CELL * _PAD_CELLS ** 2)

    @classmethod
    def of(cls, tool) -> "GripperTool":
        """The simulation's view of a ``ParallelGripper`` spec."""
        return cls(name=tool.name, min_opening_mm=tool.min_opening_mm, max_opening_mm=tool.max_opening_mm,
                   finger_width_mm=tool.finger_width_mm, finger_depth_mm=tool.finger_depth_mm,
                   finger_thickness_mm=tool.finger_thickness_mm, pad_mm=tool.pad_mm,
                   grip_force_n=tool.grip_force_n, friction=tool.friction_coefficient)


def _box_inertia(mass: float, size) -> str:
    x, y, z = size
    return (f'<inertia ixx="{mass * (y * y + z * z) / 12:.9g}" iyy="{mass * (x * x + z * z) / 12:.9g}" '
            f'izz="{mass * (x * x + y * y) / 12:.9g}" ixy="0" ixz="0" iyz="0"/>')


def gripper_urdf(tool: GripperTool, finger_kg: float) -> str:
    """URDF (SI) of the gripper; joint value 0 = fully open, positive = closing."""
    t, w, d = (tool.finger_thickness_mm * M_PER_MM, tool.finger_width_mm * M_PER_MM,
               tool.finger_depth_mm * M_PER_MM)
    z_finger = (tool.finger_depth_mm / 2 - tool.pad_mm / 2) * M_PER_MM
    z_palm = (tool.finger_depth_mm - tool.pad_mm / 2 + _PALM_MM / 2) * M_PER_MM
    half_open = tool.max_opening_mm / 2 * M_PER_MM
    palm = (tool.max_opening_mm * M_PER_MM + 2 * t, w, _PALM_MM * M_PER_MM)
    travel = (tool.max_opening_mm - tool.min_opening_mm) / 2 * M_PER_MM
    finger = (t, w, d)
    # Bullet finds one contact point per step between two convex shapes and keeps it while nothing
    # moves, so a pad that is one box presses a held part at a single point, often a corner: the two
    # fingers then press at points that are not opposite and the couple turns the part out (a steel
    # disc gripped at its rim, lost in every trial). The pad as a grid of cells has a point per
    # touching cell, spread over the pad as pressure would be.
    n = _PAD_CELLS
    pad_cell = (t, w / n, tool.pad_mm * M_PER_MM / n)
    # In the finger's link frame (the box centre) the pad is the first pad_mm from the tip, z = -d / 2.
    pad = [(pad_cell, (0.0, (i + 0.5) * pad_cell[1] - w / 2, (k + 0.5) * pad_cell[2] - d / 2))
           for i in range(n) for k in range(n)]
    rest = d - tool.pad_mm * M_PER_MM
    if rest > 1e-9:
        pad.append(((t, w, rest), (0.0, 0.0, d / 2 - rest / 2)))

    def box_xml(size, xyz):
        return (f'<collision><origin xyz="{xyz[0]:.9g} {xyz[1]:.9g} {xyz[2]:.9g}"/><geometry>'
                f'<box size="{size[0]:.9g} {size[1]:.9g} {size[2]:.9g}"/></geometry></collision>\n')

    def link(name, mass, size, xyz, boxes=None):
        """A box link; ``boxes`` (size, centre) pairs, when given, make its collision instead of the box."""
        origin = f'<origin xyz="{xyz[0]:.9g} {xyz[1]:.9g} {xyz[2]:.9g}"/>'
        collisions = "".join(box_xml(*b) for b in (boxes or [(size, xyz)]))
        return (f'<link name="{name}"><inertial>{origin}<mass value="{mass}"/>{_box_inertia(mass, size)}'
                f'</inertial>\n{collisions}</link>\n')

    def joint(name, child, x_sign):
        return (f'<joint name="{name}" type="prismatic"><parent link="palm"/><child link="{child}"/>'
                f'<origin xyz="{x_sign * (half_open + t / 2):.9g} 0 {z_finger:.9g}"/>'
                f'<axis xyz="{-x_sign} 0 0"/><limit lower="0" upper="{travel:.9g}" effort="{tool.grip_force_n}" '
                f'velocity="1"/></joint>')

    return ('<?xml version="1.0"?><robot name="parallel_gripper">'
            + link("palm", _PALM_KG, palm, (0, 0, z_palm))
            + link("finger_a", finger_kg, finger, (0, 0, 0), pad)
            + link("finger_b", finger_kg, finger, (0, 0, 0), pad)
            + joint("joint_a", "finger_a", -1) + joint("joint_b", "finger_b", +1)
            + "</robot>")


def run_trial(world: PartWorld, tool: GripperTool, midpoint_mm, approach, closing, jaw_mm: float,
              slip_mm: float = 5.0) -> Trial:
    """One gripper trial; ``midpoint_mm``, ``approach`` (+Z) and ``closing`` (+X) in the part frame."""
    return _GripperTrial(world, tool, midpoint_mm, approach, closing, jaw_mm, slip_mm).run()


class _GripperTrial:
    """One trial, phase by phase: place the gripper open around the grasp, close the fingers on the
    part resting on a table, squeeze with the grip force, lift and hold, push across the jaws and hold."""

    def __init__(self, world: PartWorld, tool: GripperTool, midpoint_mm, approach, closing, jaw_mm: float,
                 slip_mm: float):
        self.world, self.p, self.options, self.tool = world, world.p, world.options, tool
        self.midpoint_mm = np.asarray(midpoint_mm, float)
        self.approach, self.closing, self.jaw_mm, self.slip_mm = approach, closing, jaw_mm, slip_mm
        self.detail = {"jaw_mm": None if not np.isfinite(jaw_mm) else round(float(jaw_mm), 3),
                       "capacity_n": round(friction_grip_n(tool.friction, tool.grip_force_n), 4),
                       "weight_n": round(world.mass_kg * G, 4)}
        self.anchor = np.array([0.0, 0.0, ANCHOR_HEIGHT_M])
        self.gripper = self.cid = None
        self.reference = None                # the grasp point (m) and the part's rotation in the palm frame once held
        self.peak_slip_mm = self.peak_turn_deg = 0.0
        self.untouched_steps = [0, 0]        # per finger: steps since it last touched the part

    def run(self) -> Trial:
        if not self._jaw_in_stroke():
            return self._no_contact()
        self._place()
        try:
            self._open()
            if self._starts_inside():
                return self._no_contact()
            self._close_on_table()
            if not self._squeeze():
                return self._no_contact()
            self.reference = self._grasp_in_palm()
            if not self._lift():
                return self._finish("lost_during_lift", "lost_during_lift")
            if self.options.perturb_s <= 0 or self.options.perturb_factor <= 0:
                return self._finish("success", "success")
            if not self._push():
                return self._finish("lost_at_end", "success")
            return self._finish("success", "success")
        finally:
            self._remove()

    def _no_contact(self) -> Trial:
        return Trial("no_initial_contact", "no_initial_contact", self.detail)

    def _finish(self, code: str, lift_code: str) -> Trial:
        self.detail["slip_mm"] = round(self.peak_slip_mm, 3)
        self.detail["turn_deg"] = round(self.peak_turn_deg, 2)
        return Trial(code, lift_code, self.detail)

    def _jaw_in_stroke(self) -> bool:
        if not np.isfinite(self.jaw_mm) or self.jaw_mm <= 0:
            return False
        if self.jaw_mm > self.tool.max_opening_mm or self.jaw_mm < self.tool.min_opening_mm:
            self.detail["reason"] = "jaw width outside the stroke"
            return False
        return True

    def _place(self) -> None:
        """The part placed so that the grasp's tool frame is the world's; the gripper loaded at the anchor."""
        z = np.asarray(self.approach, float) / np.linalg.norm(self.approach)
        x = orthogonal_unit(np.asarray(self.closing, float)[None], z[None])[0]
        self.r_tool = np.column_stack([x, np.cross(z, x), z])
        self.world.place(self.midpoint_mm, self.r_tool)
        finger_kg = self.finger_kg = float(np.clip(self.world.mass_kg, *_FINGER_KG_RANGE))
        self.finger_support = (finger_kg * G * self.world.lift_axis).tolist()
        urdf = gripper_urdf(self.tool, finger_kg)
        path = os.path.join(self.world._folder.name, f"gripper_{hashlib.sha1(urdf.encode()).hexdigest()[:12]}.urdf")
        if not os.path.exists(path):
            with open(path, "w", encoding="utf-8") as handle:
                handle.write(urdf)
        self.gripper = self.p.loadURDF(path, self.anchor.tolist(), [0, 0, 0, 1], useFixedBase=False)
        self.p.setPhysicsEngineParameter(numSolverIterations=_SOLVER_ITERATIONS)

    def _open(self) -> None:
        """Fingers free and opened to the pre-grasp opening; the palm held at the anchor."""
        p, tool, gripper = self.p, self.tool, self.gripper
        stiffness = tool.pad_stiffness_n_m()
        damping = 2.0 * math.sqrt(stiffness * self.finger_kg)
        for j in (0, 1):
            # The pads are compliant, as a gripper's rubber pads are: on a rigid pad pressed flat on
            # a rigid face the contact forces are indeterminate, Bullet's solver may put the whole
            # grip on one point of each pad, and two opposite points hold no twist. A spring per
            # contact point shares the grip by how far each point is pressed in, as rubber does;
            # damped critically on the finger's mass (docs/history.md has the trials).
            # (PyBullet drops the stiffness when the same call sets the collision margin.)
            p.changeDynamics(gripper, j, lateralFriction=tool.friction, jointDamping=0.0,
                             collisionMargin=COLLISION_MARGIN_M)
            p.changeDynamics(gripper, j, contactStiffness=stiffness, contactDamping=damping)
            p.setJointMotorControl2(gripper, j, p.VELOCITY_CONTROL, targetVelocity=0, force=0)
        p.changeDynamics(gripper, -1, lateralFriction=tool.friction, collisionMargin=COLLISION_MARGIN_M)
        start_open = min(self.jaw_mm + 2 * PRE_GRASP_CLEARANCE_MM, tool.max_opening_mm)
        q0 = (tool.max_opening_mm - start_open) / 2 * M_PER_MM
        for j in (0, 1):
            p.resetJointState(gripper, j, q0)
        # Constraint pivots are in the inertial frame; the URDF's link origin is the tool frame.
        inertial = -np.asarray(p.getDynamicsInfo(gripper, -1)[3])
        self.cid = p.createConstraint(gripper, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], inertial.tolist(),
                                      self.anchor.tolist())
        p.changeConstraint(self.cid, maxForce=_BIG_FORCE_N)

    def _starts_inside(self) -> bool:
        p = self.p
        p.performCollisionDetection()
        overlap = [c[8] for c in p.getContactPoints(self.gripper, self.world.body)]
        if overlap and min(overlap) < -1e-3:
            self.detail["reason"] = f"fingers or palm inside the part by {-min(overlap) / M_PER_MM:.1f} mm at the start"
            return True
        return False

    def _drive(self, speed_m_s: float, force_n: float, joints=(0, 1)) -> None:
        # A velocity motor capped at a force pushes with exactly that force while the finger is
        # stalled on the part, and cannot fling a finger through a thin wall the way a pure force
        # (50 g finger, 100 N: 8 m/s gained per step) does.
        for j in joints:
            self.p.setJointMotorControl2(self.gripper, j, self.p.VELOCITY_CONTROL, targetVelocity=speed_m_s,
                                         force=force_n)

    def _step(self) -> None:
        """One step with the fingers' weight carried: their mass is a numerical device (as heavy as
        the part, for the contact solver), and a real gripper's mechanism carries its fingers, so
        their weight must not push them along the closing axis when the part lies tilted (a 26 deg
        closing axis let 2 N of finger weight walk a 260 g bracket and both fingers 20 mm along it)."""
        for j in (0, 1):
            position = self.p.getLinkState(self.gripper, j)[0]
            self.p.applyExternalForce(self.gripper, j, self.finger_support, position, self.p.WORLD_FRAME)
        self.p.stepSimulation()

    def _rest_on_table(self) -> None:
        world = self.world
        self.p.applyExternalForce(world.body, -1, self.weight, world.com_world().tolist(), self.p.WORLD_FRAME)

    def _close_on_table(self) -> None:
        """The fingers close at the touch force until they stall; then the table goes and the grasp
        starts from rest."""
        # The part rests on a table while the fingers close: its weight is carried, and table friction
        # holds it with no more than mu m g, so the first finger to touch still pushes it onto the
        # other, while the few newtons by which two 100 N contacts differ do not set it walking. (A rigid
        # pin does not converge against 50-100 N fingers: it gave 0.6 mm under a 9 g key, and a finger
        # went through the key's 2.5 mm wall.)
        p, world, gripper = self.p, self.world, self.gripper
        self.weight = (world.mass_kg * G * world.lift_axis).tolist()
        table = p.createConstraint(world.body, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0],
                                   world.com_world().tolist(),
                                   childFrameOrientation=p.getBasePositionAndOrientation(world.body)[1])
        p.changeConstraint(table, maxForce=_TABLE_FRICTION * world.mass_kg * G)
        # Fingers close on the part at a tenth of the grip force and the force then rises to the full
        # grip over _RAMP_S: the full force at the moment of touch drove the fingers of a light part
        # through its 2.5 mm wall before the contact solve caught up.
        self.touch_n = _TOUCH_SHARE * self.tool.grip_force_n
        self._drive(_CLOSE_SPEED_M_S, self.touch_n)
        still = 0
        for _ in range(self.options.steps(1.5)):
            self._rest_on_table()
            self._hold_where_it_is(table)
            self._step()
            speeds = [abs(p.getJointState(gripper, j)[1]) for j in (0, 1)]
            still = still + 1 if max(speeds) < 1e-3 else 0
            if still >= 10:
                break
        # Off the table, the grasp starts from rest: the table's friction has stopped what the closing moved.
        p.removeConstraint(table)
        p.resetBaseVelocity(world.body, [0, 0, 0], [0, 0, 0])
        for j in (0, 1):
            p.resetJointState(gripper, j, p.getJointState(gripper, j)[0], 0.0)

    def _hold_where_it_is(self, table: int) -> None:
        """The table constraint's target moved to the part's pose now: the table resists only the
        part's motion (as friction does, up to its force) and never pulls it back, so a wall a
        finger pushed to the jaws' centre stays there (a fixed target would drag the wall and both
        fingers back toward the start, past a finger's stroke; see docs/history.md)."""
        position, orientation = self.p.getBasePositionAndOrientation(self.world.body)
        self.p.changeConstraint(table, jointChildPivot=list(position), jointChildFrameOrientation=orientation,
                                maxForce=_TABLE_FRICTION * self.world.mass_kg * G)

    def _squeeze(self) -> bool:
        """Finger a's force rises to the grip force against finger b; True when both then touch the part."""
        # Holding, finger b stays where it stopped (a gripper's fingers are coupled and its drive does
        # not back-drive) and finger a squeezes with the grip force, which b returns. Two free,
        # force-driven fingers let the part and both fingers walk along the closing axis on the few
        # newtons by which their contacts differ (8 mm/s, out of the grasp; Bullet's gear constraint
        # for the coupling loosened the grip instead).
        p, tool, gripper = self.p, self.tool, self.gripper
        p.setJointMotorControl2(gripper, 1, p.POSITION_CONTROL, targetPosition=p.getJointState(gripper, 1)[0],
                                targetVelocity=0.0, force=_BIG_FORCE_N)
        ramp = self.options.steps(_RAMP_S)
        for k in range(1, ramp + 1):
            self._drive(_SQUEEZE_SPEED_M_S, self.touch_n + (tool.grip_force_n - self.touch_n) * k / ramp, joints=(0,))
            self._rest_on_table()
            self._step()
            self._count_touching()
        closed = [p.getJointState(gripper, j)[0] for j in (0, 1)]
        travel = (tool.max_opening_mm - tool.min_opening_mm) / 2 * M_PER_MM
        if not self._both_touch() or max(closed) >= travel - 1e-5:
            self.detail["reason"] = "fingers closed without holding the part"
            return False
        return True

    def _grasp_in_palm(self) -> tuple[np.ndarray, np.ndarray]:
        """The grasp point (3,) m and the part's rotation (3, 3), both in the palm frame."""
        r_part, t_part = self.world.part_pose()
        point = r_part @ (self.midpoint_mm * M_PER_MM) + t_part
        pos, q = self.p.getBasePositionAndOrientation(self.gripper)
        r_palm = np.array(self.p.getMatrixFromQuaternion(q)).reshape(3, 3)
        return r_palm.T @ (point - np.asarray(pos)), r_palm.T @ r_part

    def _lost(self) -> bool:
        # Along the closing axis the fingers move together with the part: that is not slip.
        point, rotation = self._grasp_in_palm()
        drift = point - self.reference[0]
        slip = float(np.hypot(drift[1], drift[2])) / M_PER_MM
        self.peak_slip_mm = max(self.peak_slip_mm, slip)
        cos_turn = (np.trace(rotation @ self.reference[1].T) - 1.0) / 2.0
        self.peak_turn_deg = max(self.peak_turn_deg, float(np.degrees(np.arccos(np.clip(cos_turn, -1.0, 1.0)))))
        self._count_touching()
        return slip > self.slip_mm or not self._both_touch()

    def _count_touching(self) -> None:
        """After a step: each finger's count of steps since it last touched the part."""
        for j in (0, 1):
            touches = bool(self.p.getContactPoints(self.gripper, self.world.body, j, -1))
            self.untouched_steps[j] = 0 if touches else self.untouched_steps[j] + 1

    def _both_touch(self) -> bool:
        """Both fingers on the part: neither has gone ``_CONTACT_GAP_S`` without touching it."""
        return max(self.untouched_steps) <= self.options.steps(_CONTACT_GAP_S)

    def _survives(self, n_steps: int, before_step=None) -> bool:
        """Step n times (calling ``before_step(k)`` first each time); False once the part is lost."""
        for k in range(n_steps):
            if before_step is not None:
                before_step(k)
            self._step()
            if self._lost():
                return False
        return True

    def _lift(self) -> bool:
        """Settle, lift along the lift profile and hold; False once the part is lost."""
        options, world = self.options, self.world
        heights = list(lift_profile(options))

        def raise_to(k: int) -> None:
            self.p.changeConstraint(self.cid, jointChildPivot=(self.anchor + heights[k] * world.lift_axis).tolist(),
                                    maxForce=_BIG_FORCE_N)

        return (self._survives(options.steps(options.settle_s)) and self._survives(len(heights), raise_to)
                and self._survives(options.steps(options.hold_s)))

    def _push(self) -> bool:
        """A lateral push of ``perturb_factor`` x the weight, then a hold; False once the part is lost."""
        options, world = self.options, self.world
        # Across the jaws, where only friction holds the part (along the closing axis a finger pushes back).
        push = world.r_world_part @ self.r_tool[:, 1]
        push = push - (push @ world.lift_axis) * world.lift_axis
        push = (push / max(np.linalg.norm(push), 1e-12)) * options.perturb_factor * world.mass_kg * G

        def push_part(_k: int) -> None:
            self.p.applyExternalForce(world.body, -1, push.tolist(), world.com_world().tolist(), self.p.WORLD_FRAME)

        return (self._survives(options.steps(options.perturb_s), push_part)
                and self._survives(options.steps(options.hold_s)))

    def _remove(self) -> None:
        """The gripper out of the world and the world's solver iterations back."""
        self.p.setPhysicsEngineParameter(numSolverIterations=WORLD_SOLVER_ITERATIONS)
        if self.cid is not None:
            self.p.removeConstraint(self.cid)
        self.p.removeBody(self.gripper)


def jaw_from_point(point: dict) -> float:
    """Jaw width (mm) of an exported gripper point: its ``jaw_width`` or the contacts' distance."""
    if point.get("jaw_width") is not None:
        return float(point["jaw_width"])
    a, b = point.get("contact_a"), point.get("contact_b")
    if isinstance(a, dict) and isinstance(b, dict):
        return float(math.dist([a["x"], a["y"], a["z"]], [b["x"], b["y"], b["z"]]))
    return math.nan


class GripperSimulation(Simulation):
    """Trials of a parallel gripper (``tool``: a ``GripperTool``); each trial also takes its jaw width
    (mm): the grasp file's, or for the random baseline the material's thickness along the closing axis."""

    chunk_size = 4
    needs_friction = True

    def ours(self, points, positions, axes, x_axes):
        return positions, axes, x_axes, np.array([jaw_from_point(p) for p in points], dtype=float)

    def random(self, caster, points, normals, rng):
        return baseline.random_gripper_grasps(caster, points, normals, rng)

    def run_trials(self, world: PartWorld, caster, midpoints, approach, closing, jaws) -> list[Trial]:
        """Trials of the grasps (midpoints (n, 3) mm, approach (n, 3), closing (n, 3), part frame; jaws (n,)
        mm), in order. ``caster`` is unused: a gripper needs no seal test."""
        return [run_trial(world, self.tool, midpoints[i], approach[i], closing[i], jaws[i])
                for i in range(len(midpoints))]
