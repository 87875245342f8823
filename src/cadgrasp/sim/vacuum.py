"""Suction cups and foam pads in the simulation: seal and effective area on the exact mesh, then a
lift, a lateral perturbation and a hold in PyBullet (thesis section 3.8.1, Algorithms 13 and 14).

Seal and area are judged on the tessellated B-rep, not on the convex hulls: hulls close holes and
pockets, so a cup over a bore would seal on a hull. The tool comes down along its axis; rays parallel
to the axis over the footprint give the surface under it.

* Cup: the lip swivels (up to ``cup_tilt_deg``) onto the plane under its rim that needs the least
  compression (a minimax fit, not least squares) and compresses by up to d_p. It seals when every rim
  point lies within d_p of each other about that plane, no ray through the footprint misses the part
  (a through-hole or an edge leaks) and nothing inside stands more than d_p above the rim (the cup would bottom out before the lip touched).
* Foam pad: the foam seals over its usable depth d below the highest point under it (the spec's
  ``usable_depth_mm``: less than its compressible depth, since a surface must compress the foam by
  some share of its thickness to seal); it seals when the share of the footprint within that band
  reaches the pad's ``min_coverage``.

Effective area (Algorithm 13): the footprint cells that carry the seal, each weighted by |cos| of
its surface normal to the lip normal. Holding force: the rated force, or vacuum x effective area,
the smaller when both are known. Torque limit: the rated peel torque, or when none is rated the
force times the footprint's inner radius (for a cup that is the thesis's vacuum x pi x r^3).

Loads: the part hangs from a fixed constraint at the contact whose anchor the robot moves. Each
step the constraint's reaction is read (PyBullet reports its force in the world frame and its moment
about the pivot in the joint frame, which is the tool frame here) and split in the lip frame into
pull-off force, shear, peel and twist. A grasp is lost when the pull-off force exceeds the holding
force, or shear / twist exceed what friction mu x (holding force - pull-off force) can carry on the
lip (mu: the tool's friction coefficient), and torque is exceeded when the peel moment exceeds the
torque limit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cadgrasp.core.frames import orthogonal_unit
from cadgrasp.core.physics import G, vacuum_force_n
from cadgrasp.sim import baseline
from cadgrasp.sim.trial import Simulation, Trial
from cadgrasp.sim.world import ANCHOR_HEIGHT_M, M_PER_MM, PartWorld

_BIG_FORCE_N = 1e7
#: A lip's friction coefficient when neither the tool nor the options give one (families.spec's default).
DEFAULT_LIP_FRICTION = 0.5
_RIM_POINTS_MIN = 48
# Embree casts in float32: over the ~100 mm rays used here a height carries a few 1e-6 mm of noise, so a
# surface exactly d_p below the rim (a 0.5 mm step under a 0.5 mm cup) must not fail by 2e-6 mm.
_RAY_TOL_MM = 1e-3
# A footprint cell on a face nearly along the axis stands for a patch no larger than this cosine allows.
_GRAZING_COS = 0.1
# The tilt limit is imposed as a polygon inscribed in the circle |grad| <= tan(limit), with this many sides.
_TILT_SIDES = 24


@dataclass
class VacuumTool:
    """What the simulation needs of a vacuum tool, in mm, N and N*m."""

    name: str
    shape: str                    # "disk" or "rect"
    radius_mm: float = 0.0
    width_mm: float = 0.0         # along tool +X
    height_mm: float = 0.0        # along tool +Y
    penetration_mm: float = 0.0   # a cup's lip compression d_p; a pad's depth it seals over (usable depth)
    min_coverage: float | None = None
    rated_force_n: float | None = None
    rated_torque_nm: float | None = None
    vacuum_kpa: float | None = None
    friction: float | None = None  # the lip on the part (the spec's); ``SimOptions.lip_friction`` overrides it

    @property
    def area_mm2(self) -> float:
        return math.pi * self.radius_mm ** 2 if self.shape == "disk" else self.width_mm * self.height_mm

    @property
    def inner_radius_mm(self) -> float:
        return self.radius_mm if self.shape == "disk" else 0.5 * min(self.width_mm, self.height_mm)


@dataclass
class Seal:
    contact: bool
    sealed: bool
    reason: str                      # why it does not seal ("" when it does)
    area_mm2: float = 0.0            # effective area (Algorithm 13)
    coverage: float = 0.0            # effective area / footprint area
    centre_mm: np.ndarray = field(default_factory=lambda: np.zeros(3))  # contact centre, part frame
    lip: np.ndarray = field(default_factory=lambda: np.eye(3))          # lip axes (columns), part frame
    tilt_deg: float = 0.0


def _footprint(tool: VacuumTool, grid_mm: float):
    """Cell centres (N, 2) of the footprint in tool (x, y), their area each (mm^2), and rim points (M, 2)."""
    if tool.shape == "disk":
        r = tool.radius_mm
        step = min(grid_mm, r / 6.0)
        ticks = np.arange(-r + step / 2, r, step)
        xx, yy = np.meshgrid(ticks, ticks, indexing="ij")
        cells = np.column_stack([xx.ravel(), yy.ravel()])
        cells = cells[np.hypot(cells[:, 0], cells[:, 1]) <= r]
        n_rim = max(_RIM_POINTS_MIN, int(math.ceil(2 * math.pi * r / step)))
        angle = np.linspace(0, 2 * math.pi, n_rim, endpoint=False)
        rim = (r - 1e-3) * np.column_stack([np.cos(angle), np.sin(angle)])
    else:
        step = min(grid_mm, min(tool.width_mm, tool.height_mm) / 6.0)
        xs = np.arange(-tool.width_mm / 2 + step / 2, tool.width_mm / 2, step)
        ys = np.arange(-tool.height_mm / 2 + step / 2, tool.height_mm / 2, step)
        xx, yy = np.meshgrid(xs, ys, indexing="ij")
        cells = np.column_stack([xx.ravel(), yy.ravel()])
        rim = np.zeros((0, 2))
    return cells, tool.area_mm2 / len(cells), rim


def _heights(caster, mesh, point, x_axis, y_axis, axis, uv):
    """Surface height (mm, along ``axis``, above the plane through ``point``) under footprint points,
    -inf where the ray misses, and the unit normal of the triangle hit."""
    origins = point + uv[:, :1] * x_axis + uv[:, 1:2] * y_axis
    start = float(caster.clearance_above(point[None])[0])
    distance, triangle = caster.first_hit(origins + axis * start, -axis)
    height = np.where(np.isfinite(distance), start - distance, -np.inf)
    normals = np.zeros((len(uv), 3))
    hit = triangle >= 0
    normals[hit] = mesh.face_normals[triangle[hit]]
    return height, normals


def _projected_area(cell_area: float, normals: np.ndarray, axis: np.ndarray, onto: np.ndarray) -> float:
    """Area (mm^2) of the surface under footprint cells, projected onto the plane normal to ``onto``.

    Thesis Algorithm 13 weights each face's true area by |cos| to the pull; a footprint cell is
    already a projection along ``axis`` (its surface patch has area cell / |n . axis|), so weighting
    the cell by |cos| again understated a foam pad's coverage on a curved face by the mean cosine
    (0.48 against the planner's 0.53 on pyocc_cylinder_block)."""
    along_axis = np.maximum(np.abs(normals @ axis), _GRAZING_COS)
    return float((cell_area * np.abs(normals @ onto) / along_axis).sum())


def evaluate_seal(caster, mesh, tool: VacuumTool, point, axis, x_axis, options) -> Seal:
    """Where the tool lands coming down ``axis`` onto ``point`` (part frame, mm) and whether it seals."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    x_axis = orthogonal_unit(np.asarray(x_axis, float)[None], axis[None])[0]
    y_axis = np.cross(axis, x_axis)
    frame = np.column_stack([x_axis, y_axis, axis])
    cells, cell_area, rim = _footprint(tool, options.grid_mm)
    h_cells, n_cells = _heights(caster, mesh, point, x_axis, y_axis, axis, cells)
    h_rim, _ = _heights(caster, mesh, point, x_axis, y_axis, axis, rim) if len(rim) else (np.zeros(0), None)
    hit = np.isfinite(h_cells)
    if not hit.any() and not np.isfinite(h_rim).any():
        return Seal(False, False, "tool misses the part", lip=frame)
    dp = tool.penetration_mm

    if tool.shape == "rect":
        peak = float(h_cells[hit].max())
        covered = hit & (h_cells >= peak - dp)
        area = _projected_area(cell_area, n_cells[covered], axis, axis)
        coverage = area / tool.area_mm2
        centre = point + axis * peak
        need = tool.min_coverage or 0.0
        sealed = coverage >= need
        reason = "" if sealed else f"coverage {coverage:.2f} < {need:.2f}"
        return Seal(True, sealed, reason, area, coverage, centre, frame)

    # Cup: the lip swivels (within ``cup_tilt_deg``) onto the plane that needs the least compression.
    if not np.isfinite(h_rim).all():
        return Seal(True, False, "rim off the part", lip=frame, centre_mm=point)
    a, b, c, tilt = _rim_plane(rim, h_rim, options.cup_tilt_deg)
    plane_cells = cells @ np.array([a, b]) + c
    plane_rim = rim @ np.array([a, b]) + c
    lip_normal = frame @ np.array([-a, -b, 1.0])
    lip_normal /= np.linalg.norm(lip_normal)
    cos_tilt = 1.0 / math.sqrt(1.0 + a * a + b * b)  # heights along the axis -> along the lip normal
    res_rim = (h_rim - plane_rim) * cos_tilt
    res_cells = (h_cells - plane_cells) * cos_tilt
    lip_x = orthogonal_unit(x_axis[None], lip_normal[None])[0]
    lip = np.column_stack([lip_x, np.cross(lip_normal, lip_x), lip_normal])
    centre = point + axis * c
    spread = float(res_rim.max() - res_rim.min())
    if spread > dp + _RAY_TOL_MM:
        return Seal(True, False, f"rim gap {spread:.2f} mm > d_p", lip=lip, centre_mm=centre, tilt_deg=tilt)
    if not hit.all():
        return Seal(True, False, "hole or edge inside the cup", lip=lip, centre_mm=centre, tilt_deg=tilt)
    if float(res_cells.max()) > float(res_rim.max()) + dp + _RAY_TOL_MM:
        return Seal(True, False, "obstruction inside the cup", lip=lip, centre_mm=centre, tilt_deg=tilt)
    area = _projected_area(cell_area, n_cells, axis, lip_normal)
    return Seal(True, True, "", area, area / tool.area_mm2, centre, lip, tilt)


def _rim_plane(rim: np.ndarray, heights: np.ndarray, max_tilt_deg: float):
    """The plane z = a x + b y + c (tool frame, mm) under the rim that minimises the spread of the rim
    heights about it (a Chebyshev fit, a small linear programme), with a tilt of at most ``max_tilt_deg``.
    Returns (a, b, c, tilt_deg); c puts the plane midway in the band.

    Why not least squares: a compliant lip settles on whatever plane it can reach with the least
    compression, and on a stepped surface (half the rim on a face 0.5 mm lower) least squares tilts the
    plane to split the step and so spreads the residuals wider than the step itself (0.88 mm for a
    0.5 mm step on prusa_psu_cover), failing cups that seal untilted.
    """
    flat = (0.0, 0.0, 0.5 * float(heights.max() + heights.min()), 0.0)
    if max_tilt_deg <= 0 or len(rim) < 3 or float(heights.max() - heights.min()) <= _RAY_TOL_MM:
        return flat  # flat rims (most trials) need no programme
    from scipy.optimize import linprog

    # Variables (a, b, top, t, s): every rim point lies in [plane_top - t, plane_top]; s bounds the
    # gradient (polygon). Minimise t, and by a hair s: on a step every tilt up to the one that lifts the
    # low side to the high side gives the same spread, and the lip then stays as it came down.
    x, y = rim[:, 0], rim[:, 1]
    ones, zeros = np.ones(len(rim)), np.zeros(len(rim))
    below_top = np.column_stack([-x, -y, -ones, zeros, zeros])    # h <= a x + b y + top
    above_low = np.column_stack([x, y, ones, -ones, zeros])        # a x + b y + top - t <= h
    angle = np.linspace(0, 2 * math.pi, _TILT_SIDES, endpoint=False)
    limit = math.tan(math.radians(max_tilt_deg)) * math.cos(math.pi / _TILT_SIDES)
    tilt_rows = np.column_stack([np.cos(angle), np.sin(angle), np.zeros((_TILT_SIDES, 2)),
                                 -np.ones(_TILT_SIDES)])
    a_ub = np.vstack([below_top, above_low, tilt_rows])
    b_ub = np.concatenate([-heights, heights, np.zeros(_TILT_SIDES)])
    radius = float(np.hypot(x, y).max())
    result = linprog([0, 0, 0, 1, 1e-3 * radius], A_ub=a_ub, b_ub=b_ub,
                     bounds=[(None, None)] * 3 + [(0, None), (0, limit)], method="highs")
    if not result.success or result.x[3] >= float(heights.max() - heights.min()):  # untilted is as good
        return flat
    a, b, top, t, _ = result.x
    return float(a), float(b), float(top - 0.5 * t), math.degrees(math.atan(math.hypot(a, b)))


def limits(tool: VacuumTool, seal: Seal) -> tuple[float, float]:
    """Holding force (N) and peel torque limit (N*m) on this seal; inf when the spec gives no bound."""
    forces = []
    if tool.rated_force_n is not None:
        forces.append(tool.rated_force_n)
    if tool.vacuum_kpa is not None:
        forces.append(float(vacuum_force_n(tool.vacuum_kpa, seal.area_mm2)))
    force = min(forces) if forces else math.inf
    if tool.rated_torque_nm is not None:
        torque = tool.rated_torque_nm
    else:
        torque = force * tool.inner_radius_mm * M_PER_MM
    return force, torque


def worst_lateral(r_world: np.ndarray, weight_n: float, lateral_n: float, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """The horizontal direction (across world ``up``) of the lateral push that peels the grasp
    (about the tool axis, world z) hardest (unit vector)."""
    up = np.asarray(up, dtype=float)
    start = np.array([1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
    across = start - (start @ up) * up  # world x when up is world z
    across /= np.linalg.norm(across)
    angles = np.linspace(0, 2 * math.pi, 72, endpoint=False)
    d = np.cos(angles)[:, None] * across + np.sin(angles)[:, None] * np.cross(up, across)
    moment = np.cross(r_world, -weight_n * up)[None] + np.cross(r_world[None], lateral_n * d)
    peel = np.hypot(moment[:, 0], moment[:, 1])
    return d[int(np.argmax(peel))]


def run_trial(world: PartWorld, caster, tool: VacuumTool, point, axis, x_axis) -> Trial:
    """One suction / foam trial of a grasp at ``point`` approached along ``axis`` (part frame, mm)."""
    return _VacuumTrial(world, caster, tool, point, axis, x_axis).run()


class _VacuumTrial:
    """One trial, phase by phase: the seal on the exact mesh; the part hung from a fixed constraint
    at the seal; settle, lift and hold; the sideways push and a hold. Every step reads the
    constraint's reaction and checks it against what the lip holds (``_check``)."""

    def __init__(self, world: PartWorld, caster, tool: VacuumTool, point, axis, x_axis):
        self.world, self.p, self.options, self.tool = world, world.p, world.options, tool
        self.point = np.asarray(point, float)
        self.axis = np.asarray(axis, float) / np.linalg.norm(axis)
        self.seal = evaluate_seal(caster, world.part.mesh, tool, self.point, self.axis, x_axis, world.options)
        self.detail = {"seal": self.seal.reason or "sealed", "coverage": round(self.seal.coverage, 4),
                       "tilt_deg": round(self.seal.tilt_deg, 2)}
        self.friction = next(f for f in (world.options.lip_friction, tool.friction, DEFAULT_LIP_FRICTION)
                             if f is not None)
        self.peaks = {"pull_n": 0.0, "shear_n": 0.0, "peel_nm": 0.0, "twist_nm": 0.0}
        self.cid = None

    def run(self) -> Trial:
        if not self.seal.contact:
            return Trial("no_initial_contact", "no_initial_contact", self.detail)
        self.force_cap, self.torque_cap = limits(self.tool, self.seal)
        weight = self.world.mass_kg * G
        self.detail.update(holding_force_n=round(self.force_cap, 4), torque_limit_nm=round(self.torque_cap, 5),
                           weight_n=round(weight, 4))
        if not self.seal.sealed or self.force_cap < weight:
            return Trial("insufficient_vacuum", "insufficient_vacuum", self.detail)
        self._attach()
        try:
            if (code := self._lift()) is not None:
                return self._finish(code, code)
            if self.options.perturb_s <= 0 or self.options.perturb_factor <= 0:
                return self._finish("success", "success")
            code = self._push()
            return self._finish(code or "success", "success")
        except BaseException:
            self.p.removeConstraint(self.cid)
            raise

    def _attach(self) -> None:
        """The part placed with the lip frame at the anchor, hung from a fixed constraint there."""
        world, p, seal = self.world, self.p, self.seal
        x_tool = orthogonal_unit(seal.lip[None, :, 0], self.axis[None])[0]
        r_tool = np.column_stack([x_tool, np.cross(self.axis, x_tool), self.axis])
        world.place(seal.centre_mm, r_tool)
        self.lip_world = world.r_world_part @ seal.lip
        self.anchor = np.array([0.0, 0.0, ANCHOR_HEIGHT_M])
        q_joint = _quaternion(world.com_frame_rotation(r_tool))
        self.cid = p.createConstraint(world.body, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0],
                                      world.in_com_frame(seal.centre_mm).tolist(), self.anchor.tolist(),
                                      q_joint.tolist(), [0, 0, 0, 1])
        p.changeConstraint(self.cid, maxForce=_BIG_FORCE_N)
        self.twist_arm = 2.0 / 3.0 * self.tool.inner_radius_mm * M_PER_MM

    def _check(self, phase: str) -> str | None:
        """After a step: the failure code when the reaction exceeds what the lip holds, else None."""
        state = self.p.getConstraintState(self.cid)
        force = self.lip_world.T @ np.asarray(state[:3])           # on the part, world -> lip frame
        moment = self.lip_world.T @ np.asarray(state[3:6])         # joint (= world) frame -> lip frame
        pull, shear = force[2], math.hypot(force[0], force[1])
        peel, twist = math.hypot(moment[0], moment[1]), abs(moment[2])
        for key, value in (("pull_n", pull), ("shear_n", shear), ("peel_nm", peel), ("twist_nm", twist)):
            self.peaks[key] = max(self.peaks[key], value)
        pressing = max(self.force_cap - pull, 0.0)
        if peel > self.torque_cap:
            return "torque_exceeded_lift" if phase == "lift" else "torque_exceeded_perturb"
        if pull > self.force_cap or shear > self.friction * pressing or \
                twist > self.friction * pressing * self.twist_arm:
            return "lost_during_lift" if phase == "lift" else "lost_at_end"
        return None

    def _steps(self, n: int, phase: str, before_step=None) -> str | None:
        """Step n times (``before_step(k)`` first each time); the first failure code, or None."""
        for k in range(n):
            if before_step is not None:
                before_step(k)
            self.p.stepSimulation()
            if (code := self._check(phase)) is not None:
                return code
        return None

    def _lift(self) -> str | None:
        """Settle, lift along the lift profile and hold; the failure code, or None."""
        options, world = self.options, self.world
        heights = list(_lift(options))

        def raise_to(k: int) -> None:
            self.p.changeConstraint(self.cid, jointChildPivot=(self.anchor + heights[k] * world.lift_axis).tolist(),
                                    maxForce=_BIG_FORCE_N)

        return (self._steps(options.steps(options.settle_s), "lift")
                or self._steps(len(heights), "lift", raise_to)
                or self._steps(options.steps(options.hold_s), "lift"))

    def _push(self) -> str | None:
        """The sideways push that peels the grasp hardest, then a hold; the failure code, or None."""
        options, world = self.options, self.world
        weight = world.mass_kg * G
        lateral_n = options.perturb_factor * weight
        push = worst_lateral(world.com_world() - self.anchor, weight, lateral_n, world.lift_axis) * lateral_n

        def push_part(_k: int) -> None:
            self.p.applyExternalForce(world.body, -1, push.tolist(), world.com_world().tolist(), self.p.WORLD_FRAME)

        return (self._steps(options.steps(options.perturb_s), "perturb", push_part)
                or self._steps(options.steps(options.hold_s), "perturb"))

    def _finish(self, code: str, lift_code: str) -> Trial:
        self.p.removeConstraint(self.cid)
        self.detail.update({k: round(v, 5) for k, v in self.peaks.items()})
        return Trial(code, lift_code, self.detail)


class VacuumSimulation(Simulation):
    """Trials of a suction cup or foam pad (``tool``: a ``VacuumTool``): the thesis's random baseline
    and ``run_trial`` on each grasp."""

    chunk_size = 16

    def random(self, caster, points, normals, rng):
        return baseline.random_vacuum_grasps(points, normals, rng)

    def run_trials(self, world: PartWorld, caster, points, axes, x_axes) -> list[Trial]:
        """Trials of the grasps (points (n, 3) mm, axes (n, 3), x_axes (n, 3), part frame), in order."""
        return [run_trial(world, caster, self.tool, points[i], axes[i], x_axes[i]) for i in range(len(points))]


def _lift(options):
    from cadgrasp.sim.world import lift_profile

    return lift_profile(options)


def _quaternion(matrix: np.ndarray) -> np.ndarray:
    from cadgrasp.core.frames import quaternions_from_matrices

    return quaternions_from_matrices(matrix[None])[0]
