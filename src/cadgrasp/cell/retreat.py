"""The held part on its way out: what it touches where it lies, and whether the retreat takes it
into anything (docs/pick.md, rule 4).

The part lies on something (the bin's floor, a fixture) and may lean on something (a wall, a
neighbour); those it touches, within the clearance, are its contacts. Lifted along the retreat,

* it keeps the clearance from everything else (or comes no closer to it than it started);
* it moves no deeper into a contact than it starts: its gap to that obstacle over the whole
  motion stays within a margin (``CONTACT_SLACK`` times the samples' cover, plus the tolerance:
  about 1 mm against a bin's floor or wall, 4 mm against a meshed neighbour) of its gap where it
  lies (the same bound computed the same way, so it slides along a wall or rises off a floor, and
  a motion into a neighbour is refused).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cadgrasp.cell import bounds
from cadgrasp.cell.trees import BallTree

#: Gaps are reported up to this (mm); the ranking treats larger ones as equal.
CLEARANCE_CAP_MM = 20.0
#: The held part's gaps are resolved up to this far (mm) above the clearance: beyond it the part
#: does not limit the pick (the tool's gap ranks it), and two surfaces facing each other from far
#: off need no finer look.
PART_GAP_MARGIN_MM = 5.0
#: A motion goes into an obstacle the part touches when its gap to it falls below the gap where
#: it lies by more than this many times the samples' cover (plus the tolerance): a part sliding
#: along a neighbour's face keeps its gap, one pushed into it loses it.
CONTACT_SLACK = 1.5


@dataclass
class Contacts:
    """What the held part touches where it lies (closer than the clearance): ``solid`` (S,) and
    ``mesh`` (M,) bool, their ``names``, and ``overlap_mm`` per touched obstacle: how deep a
    sample of the part lies inside it (> 0: the pose puts the part into it)."""

    solid: np.ndarray
    mesh: np.ndarray
    names: list
    overlap_mm: list


def contacts(part: BallTree, scene, part_pose: np.ndarray, clearance_mm: float) -> Contacts:
    """The obstacles the part touches where it lies."""
    n_solid, n_mesh = len(scene.solids), len(scene.meshes)
    def still(n):
        return bounds.Motion(rotation=part_pose[:3, :3], shift=part_pose[:3, 3], sweep=np.zeros((n, 3)))

    query = bounds.PartVsSolids(part, still(n_solid), scene.solids, clearance_mm, solid_of_owner=np.arange(n_solid))
    near = bounds.minimise(query, n_solid, clearance_mm, fail_below=clearance_mm)
    solid = near.gap_mm < clearance_mm
    names = [scene.solids.names[i] for i in np.flatnonzero(solid)]
    overlap = list(-near.upper_mm[solid])
    mesh = np.zeros(n_mesh, dtype=bool)
    if n_mesh:
        query = bounds.PartVsMeshes(part, still(n_mesh), scene.forest, clearance_mm, tree_of_owner=np.arange(n_mesh))
        near = bounds.minimise(query, n_mesh, clearance_mm, fail_below=clearance_mm)
        mesh = near.gap_mm < clearance_mm
        names += [scene.meshes[i].name for i in np.flatnonzero(mesh)]
        overlap += list(-near.upper_mm[mesh])
    return Contacts(solid=solid, mesh=mesh, names=names, overlap_mm=overlap)


def _free_gaps(part: BallTree, scene, part_pose: np.ndarray, motions: np.ndarray, touching: Contacts,
               clearance_mm: float) -> np.ndarray:
    """(n,) mm: the part's lower-bound gap, moved along each of ``motions`` (n, 3), to every solid
    and mesh it does not touch, up to ``PART_GAP_MARGIN_MM`` above the clearance."""
    cap = clearance_mm + PART_GAP_MARGIN_MM
    motion = bounds.Motion(rotation=part_pose[:3, :3], shift=part_pose[:3, 3], sweep=motions)
    query = bounds.PartVsSolids(part, motion, scene.solids, cap, enabled=~touching.solid)
    gap = bounds.minimise(query, len(motions), cap, clearance_mm).gap_mm
    free_meshes = np.flatnonzero(~touching.mesh)
    if len(free_meshes):
        query = bounds.PartVsMeshes(part, motion, scene.forest, cap, trees=free_meshes)
        gap = np.minimum(gap, bounds.minimise(query, len(motions), cap, clearance_mm).gap_mm)
    return gap


def _into_contacts(part: BallTree, scene, part_pose: np.ndarray, motions: np.ndarray, touching: Contacts,
                   clearance_mm: float) -> np.ndarray:
    """(n,) bool: which motions take the part deeper into an obstacle it touches than it starts
    (the gap over the motion against the gap of no motion, each touched obstacle on its own)."""
    every = np.vstack([motions, np.zeros((1, 3))])           # the last: where it lies
    n = len(every)
    into = np.zeros(len(motions), dtype=bool)
    for which, make in ((np.flatnonzero(touching.solid), "solids"), (np.flatnonzero(touching.mesh), "meshes")):
        if len(which) == 0:
            continue
        motion = bounds.Motion(rotation=part_pose[:3, :3], shift=part_pose[:3, 3], sweep=np.tile(every, (len(which), 1)))
        of_owner = np.repeat(which, n)
        if make == "solids":
            query = bounds.PartVsSolids(part, motion, scene.solids, clearance_mm, solid_of_owner=of_owner)
        else:
            query = bounds.PartVsMeshes(part, motion, scene.forest, clearance_mm, tree_of_owner=of_owner)
        query.slack_mm *= CONTACT_SLACK   # how deep into a contact counts: coarser than the samples
        gap = bounds.minimise(query, len(of_owner), clearance_mm).gap_mm.reshape(len(which), n)
        margin = query.slack_mm + 2 * bounds.TOL_MM
        into |= (gap[:, :-1] < gap[:, -1:] - margin).any(axis=0)
    return into


def part_retreat_gaps(part: BallTree, scene, part_pose: np.ndarray, sweeps: np.ndarray, touching: Contacts,
                      clearance_mm: float) -> np.ndarray:
    """(n,) mm per sweep (n, 3): the held part's gap, moved along it, to the obstacles it does not
    touch (``CLEARANCE_CAP_MM`` when it comes no closer to them than it starts, or stays farther
    than ``PART_GAP_MARGIN_MM`` above the clearance: the part does not limit the pick); -inf where
    the motion goes into one it touches."""
    unique, inverse_rows = np.unique(np.round(sweeps, 6), axis=0, return_inverse=True)
    inverse_rows = inverse_rows.ravel()
    gap = _free_gaps(part, scene, part_pose, np.vstack([unique, np.zeros((1, 3))]), touching, clearance_mm)
    start, gap = gap[-1], gap[:-1]
    far = gap >= clearance_mm + PART_GAP_MARGIN_MM
    gap = np.where(far | (gap >= start - bounds.TOL_MM), CLEARANCE_CAP_MM, gap)
    gap[_into_contacts(part, scene, part_pose, unique, touching, clearance_mm)] = -np.inf
    return gap[inverse_rows]
