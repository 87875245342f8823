"""How a rigid frame shares a part's load among its sealed cups.

The frame is rigid and every cup is an elastic lip of the same stiffness per unit lip area (a cup
of twice the area is twice as stiff); a cup's lip is a ring of radius r, so besides its pull it
resists a rotation of the frame with its own ring's bending stiffness (w r^2 / 2) and a turn about
the axis with its ring's polar stiffness (w r^2). The frame moves as a rigid body until the cups'
forces balance the load: each direction of the load is a 3 x 3 linear system per grasp, solved in
closed form (grasps holding with the same cups share one matrix, inverted once).

* along the axis: the frame's lift and its two tilts give each cup its pull (positions x, y in
  the frame) and its bending moment (the ring's share of the tilt); the pulls and ring moments sum
  to the load's pull and to its moment about the frame's centre;
* across the axis: the frame's slide and its turn give each cup its shear and twist.

This is the rigid plate on elastic supports of hand statics (a bolt group, a pile cap): a cup
nearer the centre of mass carries more. A single cup carries the whole pull and the whole moment as
its own peel torque, exactly as the suction family checks it. A cup the frame would push carries
nothing (its plunger gives way, and a lip holds no push) and the load is shared again among the
others until no cup is pushed.

Why not the linear programme of the best sharing: a cup that exceeds its force lets go at once,
so a distribution that the stiffnesses would not produce is not one the frame can count on; the
elastic sharing is the one it gets.

Units: mm, N, N*m. Frames: cup positions and loads are in the tool frame of each grasp (x, y in
the lip plane, z the approach, from the part toward the tool).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cadgrasp.core import statics as lips
from cadgrasp.core.frames import matrices_from_quaternions
from cadgrasp.core.physics import lift_load_n

_TINY = 1e-12


@dataclass(frozen=True)
class CupLoads:
    """The load on each cup of K grasps under P directions of the load: (K, P, n) arrays."""

    pull_n: np.ndarray      # N along the axis (> 0 draws the part off the lip; 0 for cups not holding)
    shear_n: np.ndarray     # N across the axis
    bending_nm: np.ndarray  # N*m, the cup's own peel moment
    twist_nm: np.ndarray    # N*m, about the axis


def _weights(radii_mm: np.ndarray) -> np.ndarray:
    area = np.asarray(radii_mm, dtype=float) ** 2
    return area / area.mean()


def share(force_n: np.ndarray, moment_nmm: np.ndarray, offsets_mm: np.ndarray, radii_mm: np.ndarray,
          holding: np.ndarray, lateral: bool = True) -> CupLoads:
    """The loads on the cups of K grasps under P loads.

    force_n : (K, P, 3) N, the force the cups together must exert on the part, tool frame.
    moment_nmm : (K, P, 3) N*mm, the moment they must exert about the frame's centre, tool frame.
    offsets_mm : (n, 2) cup centres in the tool x-y plane; radii_mm : (n,) lip radii.
    holding : (K, n) bool, the cups that hold (sealed); the others carry nothing.
    lateral : False when the loads have no part across the axis (shear and twist are then 0).
    """
    k, p = force_n.shape[:2]
    offsets = np.asarray(offsets_mm, dtype=float)
    w = _weights(radii_mm)
    ring = 0.5 * np.asarray(radii_mm, dtype=float) ** 2
    active = np.broadcast_to(np.asarray(holding, dtype=bool)[:, None, :], (k, p, len(w))).reshape(k * p, -1).copy()
    pull_load, moment_xy = force_n[..., 2].reshape(-1), moment_nmm[..., :2].reshape(-1, 2)
    pull, bending = _axial(pull_load, moment_xy, offsets, w, ring, active)
    # Tension only: cups that would be pushed let go of their share, and the rest share it again.
    for _ in range(len(w)):
        pushed = active & (pull < -_TINY * (1.0 + np.abs(pull_load[:, None])))
        again = np.flatnonzero(pushed.any(axis=1))
        if len(again) == 0:
            break
        keep = active[again] & ~pushed[again]
        # A load that presses the part onto the lips pushes every cup; then nothing is let go.
        active[again] = np.where(keep.any(axis=1, keepdims=True), keep, active[again])
        pull[again], bending[again] = _axial(pull_load[again], moment_xy[again], offsets, w, ring, active[again])
        if not keep.any(axis=1).all():
            break
    if lateral:
        shear, twist = _lateral(force_n[..., :2].reshape(-1, 2), moment_nmm[..., 2].reshape(-1), offsets, w, ring,
                                active)
    else:
        shear = twist = np.zeros_like(pull)
    shape = (k, p, len(w))
    return CupLoads(pull_n=np.where(active, pull, 0.0).reshape(shape), shear_n=shear.reshape(shape),
                    bending_nm=(bending / 1000.0).reshape(shape), twist_nm=(twist / 1000.0).reshape(shape))


def _patterns(active: np.ndarray):
    """Groups of rows of ``active`` (M, n) bool with the same cups: [(rows, pattern (n,) bool), ...].
    Grasps with the same holding cups share one system matrix, so it is inverted once per group."""
    if active.shape[1] <= 62:
        codes = active @ (np.int64(1) << np.arange(active.shape[1], dtype=np.int64))
        unique, inverse = np.unique(codes, return_inverse=True)
    else:  # pragma: no cover - more cups than bits in a code
        unique, inverse = np.unique(np.packbits(active, axis=1), axis=0, return_inverse=True)
    inverse = inverse.ravel()
    order = np.argsort(inverse, kind="stable")
    bounds = np.searchsorted(inverse[order], np.arange(len(unique) + 1))
    return [(order[bounds[g]:bounds[g + 1]], active[order[bounds[g]]]) for g in range(len(unique))]


def _solved(rows_of, weights: np.ndarray, extra: np.ndarray, rhs: np.ndarray, active: np.ndarray) -> np.ndarray:
    """(M, 3) solutions of each grasp's system sum_i w_i r_i r_i^T + diag(extra . w) (``rows_of``:
    (3, n) the cups' rows), one inverse per group of grasps holding with the same cups; a grasp
    holding with no cup gets zeros."""
    out = np.zeros((len(rhs), 3))
    for rows, pattern in _patterns(active):
        w = weights * pattern
        if not w.any():
            continue
        matrix = (rows_of * w) @ rows_of.T + np.diag(extra @ w)
        out[rows] = rhs[rows] @ np.linalg.inv(matrix).T
    return out


def _axial(pull, moment_xy, offsets, w, ring, active):
    """Pulls (M, n) N and ring bending moments (M, n) N*mm for the frame's lift dz and tilts
    (tx, ty): cup i extends by dz + tx y_i - ty x_i, and its ring turns with (tx, ty)."""
    x, y = offsets[:, 0], offsets[:, 1]
    rows_of = np.stack([np.ones_like(x), y, -x])
    extra = np.stack([np.zeros_like(x), ring, ring])
    rhs = np.column_stack([pull, moment_xy[:, 0], moment_xy[:, 1]])
    dz, tx, ty = _solved(rows_of, w, extra, rhs, active).T
    a = active * w
    extension = dz[:, None] + tx[:, None] * y - ty[:, None] * x
    return a * extension, (a * ring) * np.hypot(tx, ty)[:, None]


def _lateral(force_xy, moment_z, offsets, w, ring, active):
    """Shears (M, n) N and twists (M, n) N*mm for the frame's slide (sx, sy) and turn tz: cup i
    moves by (sx - tz y_i, sy + tz x_i) and its ring turns with tz."""
    x, y = offsets[:, 0], offsets[:, 1]
    polar = 2.0 * ring
    zero, one = np.zeros_like(x), np.ones_like(x)
    # The two slides are two sets of rows: their products are summed as one system.
    rows_of = np.hstack([np.stack([one, zero, -y]), np.stack([zero, one, x])])
    extra = np.hstack([np.stack([zero, zero, polar]), np.zeros((3, len(x)))])
    rhs = np.column_stack([force_xy[:, 0], force_xy[:, 1], moment_z])
    sx, sy, tz = _solved(rows_of, np.tile(w, 2), extra, rhs, np.tile(active, 2)).T
    a = active * w
    move_x = sx[:, None] - tz[:, None] * y
    move_y = sy[:, None] + tz[:, None] * x
    return a * np.hypot(move_x, move_y), (a * polar) * np.abs(tz)[:, None]


def lift_wrench(weight_n: float, com_tool_mm: np.ndarray, downs_tool: np.ndarray):
    """The force (K, P, 3) N and moment about the frame's centre (K, P, 3) N*mm the cups must exert
    to lift a part whose load ``weight_n`` (m (g + a)) acts along ``downs_tool`` (K, P, 3) unit
    vectors at its centre of mass ``com_tool_mm`` (K, 3), all in each grasp's tool frame."""
    load = weight_n * np.asarray(downs_tool, dtype=float)
    force = -load
    moment = -np.cross(np.asarray(com_tool_mm, dtype=float)[:, None, :], load)
    return force, moment


def frame_holding(part, grasps, downs: np.ndarray, options) -> lips.Holding:
    """``Family.holding`` of a suction array: whether each of the K grasps of ``grasps`` holds the
    part lifted with gravity along each of ``downs`` ((P, 3) or (K, P, 3) unit vectors, part frame).
    The frame shares the load among its sealed cups (``share``, shear and twist too), and each cup
    is checked as a single lip (``core.statics.vacuum_holds``: pull, shear and twist against its
    friction, peel) with its own holding force, friction and torque rating; a grasp holds when
    every sealed cup does, and its verdict is its most loaded cup's."""
    tool = grasps.tool
    rotation = matrices_from_quaternions(grasps.quaternions)                   # (K, 3, 3)
    com = np.einsum("kji,kj->ki", rotation, part.centre_of_mass - grasps.positions)
    downs = np.asarray(downs, dtype=float)
    downs = np.broadcast_to(downs, (len(rotation),) + downs.shape[-2:]) if downs.ndim == 2 else downs
    force, moment = lift_wrench(lift_load_n(part.mass, options.acceleration), com,
                                np.einsum("kji,kpj->kpi", rotation, downs))
    sealed = np.asarray(grasps.extras["cups"]["sealed"], dtype=bool)
    cups = share(force, moment, tool.offsets_mm, tool.radii_mm, sealed)
    verdicts = []
    for i, cup in enumerate(tool.cup_specs):
        loads = lips.GraspLoads(axial_n=cups.pull_n[..., i], lateral_n=cups.shear_n[..., i],
                                bending_nm=cups.bending_nm[..., i], twist_nm=cups.twist_nm[..., i])
        hold = cup.holding_force_n()
        verdicts.append(lips.vacuum_holds(loads, np.inf if hold is None else hold, cup.friction_coefficient,
                                          options.safety_factor, cup.radius_mm, 2.0 * cup.radius_mm / 3.0,
                                          cup.rated_torque_nm))
    return _worst_cup(verdicts, sealed)


def _worst_cup(verdicts: list, sealed: np.ndarray) -> lips.Holding:
    """One verdict per grasp and load from each cup's (K, P): the most utilised sealed cup's."""
    utilisation = np.stack([np.where(sealed[:, None, i], v.utilisation, 0.0) for i, v in enumerate(verdicts)])
    worst = np.argmax(utilisation, axis=0)                                     # (K, P)

    def pick(name):
        return np.take_along_axis(np.stack([getattr(v, name) for v in verdicts]), worst[None], axis=0)[0]

    ok = np.all(np.stack([v.ok | ~sealed[:, None, i] for i, v in enumerate(verdicts)]), axis=0)
    return lips.Holding(ok=ok, limit=np.where(ok, lips.HELD, pick("limit")), need=pick("need"), have=pick("have"),
                        utilisation=utilisation.max(axis=0))
