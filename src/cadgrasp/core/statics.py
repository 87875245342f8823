"""Statics of a held part: what K grasps must carry under P directions of gravity, and whether a
vacuum lip or a friction grip carries it. Every family, the multi-cup planner and the cell pick
share these formulas; each supplies its own capacities (forces, lever arms, radii).

Frames and units: every vector is in the part frame. Points mm, masses g, forces N, moments N*m,
accelerations m/s^2. ``downs`` are unit vectors of world down seen in the part frame (a resting
pose's down is ``-pose.up``; the planner's axis test of a vacuum grasp is ``down = -axis``). The
robot lifts along world up accelerating at ``a``, so the part loads its grasp with
``W = m (g + a)`` along down, applied at its centre of mass.

Shapes: K grasps, P gravity directions. ``downs`` is (P, 3), shared by every grasp, or (K, P, 3),
one set per grasp (perturbed placements, each with its own axis). Results are (K, P), or
(K, P, 3) for vectors.

1. ``grasp_loads(mass_g, com_mm, points, axes, downs, a)`` splits the load at each contact in the
   frame of each grasp's ``axes`` (K, 3) unit vectors:

   - ``axial_n``: the force along ``-axis``, signed. For a vacuum tool (axis = approach, from the
     part toward the tool) it is the pull that draws the part off the lip (< 0: the part presses
     onto it); for a gripper (axis = closing axis) the share along the closing axis.
   - ``lateral_n``: the force across the axis (shear on a lip; along the pads of a gripper).
   - ``bending_nm``: the moment about the contact point across the axis (peels a lip about its
     edge; a gripper's pads carry it by pressure and it is not checked).
   - ``twist_nm``: the moment about the axis (twists a lip; for a gripper the moment about the
     line through both contacts, which only the pads' friction resists).

2. ``vacuum_holds(loads, hold_n, friction, safety_factor, edge_mm, twist_mm, rated_torque_nm)``,
   the suction-cup makers' load cases with safety factor S, for a lip holding with force F:

   - pull: ``S * pull <= F`` (pull = max(axial, 0));
   - friction: the lip presses on the part with ``N = F - S * pull``; shear and twist share its
     friction ``mu N``: ``(S shear / (mu N))^2 + (S twist / (mu N r_t))^2 <= 1`` (an elliptic
     limit surface; a cup on a vertical face, pull 0, needs ``F >= m (g + a) S / mu``);
   - peel: the lip lifts about its worst (nearest) edge, ``edge_mm`` from the contact, when the
     moment about it beats the pressing force's: ``S * bending <= N * edge``. A tool rated for
     torque ``T`` instead: ``S * bending <= T * N / F`` (the rating shrinks with the force the
     pull leaves).

3. ``grip_holds(loads, grip_n, friction, safety_factor, twist_mm, rated_torque_nm)``, a parallel
   gripper squeezing with F per pad:

   - closing axis: the driven finger presses with F whatever the load and the other does not
     back-drive, so a load along the closing axis unloads one pad: ``S * |axial| < F``, and the
     pads press with ``N = 2 F - S |axial|`` in all;
   - friction: the weight along the pads and the moment about the contact line share ``mu N``:
     ``(S lateral / (mu N))^2 + (S twist / (mu N r_t))^2 <= 1`` (``r_t``: the pads' mean radius
     times the share that touches); a tool rated for torque ``T`` checks ``S twist <= T`` instead
     of the twist term.

Both return a ``Holding``: ``ok`` (K, P) bool, the first failing check ``limit`` (K, P) int (one
of ``PULL, SHEAR, PEEL, TWIST, CLOSING``; ``HELD`` when none fails) with its ``need`` and ``have``
(K, P) in that check's unit (N or N*m), and ``utilisation`` (K, P): the largest need / have over
every check (<= 1 where the grasp holds). ``describe(limit, need, have, family_words)`` words one.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cadgrasp.core.physics import DEFAULT_ACCELERATION, lift_load_n

HELD, PULL, SHEAR, PEEL, TWIST, CLOSING = 0, 1, 2, 3, 4, 5
#: Plain words per check, with the unit of its need and have; a family may word SHEAR its own way.
WORDS = {PULL: ("of pull-off force", "N"), SHEAR: ("across the lip", "N"), PEEL: ("of peel torque", "N*m"),
         TWIST: ("of twist about the axis", "N*m"), CLOSING: ("along the closing axis", "N")}
_TINY = 1e-12


@dataclass(frozen=True)
class GraspLoads:
    """The load of the part at K grasps under P gravity directions (module doc, item 1)."""

    axial_n: np.ndarray      # (K, P) N, along -axis (> 0 draws the part off a vacuum lip)
    lateral_n: np.ndarray    # (K, P) N, across the axis
    bending_nm: np.ndarray   # (K, P) N*m, moment about the contact across the axis
    twist_nm: np.ndarray     # (K, P) N*m, |moment about the axis|

    @property
    def pull_n(self) -> np.ndarray:
        """(K, P) N: the axial force where it draws the part off the tool, else 0."""
        return np.maximum(self.axial_n, 0.0)


@dataclass(frozen=True)
class Holding:
    """Whether K grasps hold under P gravity directions (module doc)."""

    ok: np.ndarray            # (K, P) bool
    limit: np.ndarray         # (K, P) int: the first failing check, HELD where none fails
    need: np.ndarray          # (K, P): what that check needs (N or N*m), S included
    have: np.ndarray          # (K, P): what the tool has for it
    utilisation: np.ndarray   # (K, P): the largest need / have over all checks


def grasp_loads(mass_g: float, com_mm, points, axes, downs, acceleration: float = DEFAULT_ACCELERATION
                ) -> GraspLoads:
    """The load at ``points`` (K, 3) mm with unit ``axes`` (K, 3) under unit ``downs`` (P, 3) or
    (K, P, 3), for a part of ``mass_g`` g whose centre of mass is ``com_mm`` (3,) mm."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    axes = np.asarray(axes, dtype=float).reshape(-1, 3)
    downs = np.asarray(downs, dtype=float)
    if downs.ndim == 2:
        downs = np.broadcast_to(downs[None], (len(points),) + downs.shape)
    force = lift_load_n(mass_g, acceleration) * downs                        # (K, P, 3) N
    lever = (np.asarray(com_mm, dtype=float) - points)[:, None, :] / 1000.0   # (K, 1, 3) m
    moment = np.cross(lever, force)                                           # (K, P, 3) N*m
    axis = axes[:, None, :]
    along = np.einsum("kpi,kpi->kp", force, np.broadcast_to(axis, force.shape))
    about = np.einsum("kpi,kpi->kp", moment, np.broadcast_to(axis, moment.shape))
    lateral = np.linalg.norm(force - along[..., None] * axis, axis=-1)
    bending = np.linalg.norm(moment - about[..., None] * axis, axis=-1)
    return GraspLoads(axial_n=-along, lateral_n=lateral, bending_nm=bending, twist_nm=np.abs(about))


def _column(value, shape) -> np.ndarray:
    """A scalar or per-grasp (K,) value as a (K, P) array."""
    value = np.asarray(value, dtype=float)
    if value.ndim == 1:
        value = value[:, None]
    return np.broadcast_to(value, shape)


def _friction_term(lateral_need, twist_need, capacity_n, twist_mm):
    """(S lateral / (mu N))^2 + (S twist / (mu N r_t))^2, with a zero capacity failing any load."""
    capacity = np.maximum(capacity_n, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        shear = np.where(lateral_need > _TINY, lateral_need / capacity, 0.0)
        twist = np.where(twist_need > _TINY, twist_need / (capacity * np.maximum(twist_mm, 0.0) / 1000.0), 0.0)
    with np.errstate(over="ignore"):
        combined = np.hypot(np.nan_to_num(shear, nan=np.inf), np.nan_to_num(twist, nan=np.inf))
    return combined, shear, twist


def _verdict(checks: list) -> Holding:
    """``checks``: (code, need, have) triples of (K, P) arrays, in the order they are tried; a check
    fails where need > have (a have of 0 fails any positive need)."""
    shape = checks[0][1].shape
    limit = np.full(shape, HELD)
    need, have = np.zeros(shape), np.zeros(shape)
    utilisation = np.zeros(shape)
    for code, n, h in checks:
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(n > _TINY, n / np.maximum(h, 0.0), 0.0)
        ratio = np.nan_to_num(ratio, nan=np.inf, posinf=np.inf)
        utilisation = np.maximum(utilisation, ratio)
        first = (limit == HELD) & (ratio > 1.0 + 1e-9)
        limit = np.where(first, code, limit)
        need, have = np.where(first, n, need), np.where(first, h, have)
    return Holding(ok=limit == HELD, limit=limit, need=need, have=have, utilisation=utilisation)


def vacuum_holds(loads: GraspLoads, hold_n, friction: float, safety_factor: float, edge_mm, twist_mm,
                 rated_torque_nm: float | None = None) -> Holding:
    """Module doc, item 2. ``hold_n``: the lip's holding force F, scalar or (K,) N; ``edge_mm``:
    distance from the contact to the lip's nearest edge, scalar or (K,) mm; ``twist_mm``: the
    lip's friction radius for twist, scalar or (K,) mm."""
    shape = loads.axial_n.shape
    s = float(safety_factor)
    force = _column(hold_n, shape)
    pull = s * loads.pull_n
    pressing = force - pull                                                   # N, what friction works with
    combined, shear, twist = _friction_term(s * loads.lateral_n, s * loads.twist_nm, friction * pressing,
                                            _column(twist_mm, shape))
    with np.errstate(divide="ignore", invalid="ignore"):
        if rated_torque_nm is None:
            peel_have = np.maximum(pressing, 0.0) * _column(edge_mm, shape) / 1000.0
        else:
            share = np.where(np.isinf(force), 1.0, np.clip(pressing / force, 0.0, 1.0))  # inf: not rated
            peel_have = rated_torque_nm * share
    # The friction check is worded after its larger part: shear across the lip, or twist.
    friction_code = np.where(twist > shear, TWIST, SHEAR)
    friction_need = np.where(twist > shear, s * loads.twist_nm, s * loads.lateral_n)
    friction_have = np.where(combined > 0, friction_need / np.where(combined > 0, combined, 1.0), np.inf)
    holding = _verdict([(PULL, pull, force), (SHEAR, friction_need, friction_have),
                        (PEEL, s * loads.bending_nm, peel_have)])
    return _with_code(holding, SHEAR, friction_code)


def grip_holds(loads: GraspLoads, grip_n, friction: float, safety_factor: float, twist_mm,
               rated_torque_nm: float | None = None) -> Holding:
    """Module doc, item 3. ``grip_n``: the force each pad presses with, scalar or (K,) N;
    ``twist_mm``: the pads' friction radius for twist about the contact line (the whole pad's mean
    radius times the twist share of the patches that touch), scalar or (K,) mm. ``loads`` must be
    taken about the closing axis."""
    shape = loads.axial_n.shape
    s = float(safety_factor)
    grip = _column(grip_n, shape)
    along = s * np.abs(loads.axial_n)
    pressing = 2.0 * grip - along                                             # N, both pads
    twist_load = s * loads.twist_nm if rated_torque_nm is None else np.zeros(shape)
    combined, shear, twist = _friction_term(s * loads.lateral_n, twist_load, friction * pressing,
                                            _column(twist_mm, shape))
    friction_code = np.where(twist > shear, TWIST, SHEAR)
    friction_need = np.where(twist > shear, twist_load, s * loads.lateral_n)
    friction_have = np.where(combined > 0, friction_need / np.where(combined > 0, combined, 1.0), np.inf)
    checks = [(CLOSING, along, grip), (SHEAR, friction_need, friction_have)]
    if rated_torque_nm is not None:
        checks.append((TWIST, s * loads.twist_nm, np.full(shape, float(rated_torque_nm))))
    return _with_code(_verdict(checks), SHEAR, friction_code)


def _with_code(holding: Holding, placeholder: int, codes: np.ndarray) -> Holding:
    """The verdict with the friction check's code (``placeholder``) replaced by its worded part."""
    limit = np.where(holding.limit == placeholder, codes, holding.limit)
    return Holding(ok=holding.ok, limit=limit, need=holding.need, have=holding.have,
                   utilisation=holding.utilisation)


def describe(limit: int, need: float, have: float, words: dict | None = None) -> str:
    """``needs 23 N across the lip, holds 9 N`` for one failing check (``words`` overrides
    ``WORDS`` per code, e.g. ``{SHEAR: ("along the pads", "N")}`` for a gripper)."""
    what, unit = {**WORDS, **(words or {})}[int(limit)]
    return f"needs {_figure(need)} {unit} {what}, holds {_figure(have)} {unit}"


def _figure(value: float) -> str:
    """A force or moment for a sentence: three significant figures, no exponent below 1e-3."""
    value = float(value)
    if not np.isfinite(value):
        return "unlimited" if value > 0 else "nothing"
    if abs(value) < 5e-4:
        return "0"
    return f"{value:.3g}" if abs(value) >= 0.01 else f"{value:.4f}".rstrip("0")
