"""The foam-pad test on curved faces: one local lattice of rays per sample, shared by every rotation.

A sample on a curved face shares no frame with its neighbours, so it gets a square lattice of
rays around it in its tangent plane (after a coarse test that settles most samples cheaply); each
rotation of the pad reads its window out of that lattice by index. The lattice's step is
max(res, the pad's shorter side / 30), so the rays per sample do not grow with the pad, and the
pipeline re-tests the few grasps that survive clustering at full resolution (``planner.verify``).
Margins are measured only at each sample's best-covered passing rotation.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cadgrasp.core.frames import tangent_frames
from cadgrasp.families.sponge.lattice import DIRECTIONS, TOL_MM, Windows, cells, shift_rings
from cadgrasp.families.sponge.spec import FoamPad
from cadgrasp.geometry.heightmap import cut_short_heights, disk_offsets, heights_until_above, local_heights

_RAY_SLACK_MM = 1.0       # rays end this far beyond the deepest hit that matters (float32 rounding)
_CURVED_CHUNK = 64
_CURVED_CELLS_PER_SIDE = 30
_COARSE_SLACK = 0.8       # curved prefilter: reject when the covered-area estimate < 0.8 x p_c x pad area


def curved_step(pad: FoamPad, resolution: float) -> float:
    """The lattice step (mm) of ``pad`` on curved faces."""
    # Rays per sample grow with the pad's area, so big pads get a coarser lattice on curved faces:
    # the coverage error stays near 1 / _CURVED_CELLS_PER_SIDE of the pad's side.
    return max(resolution, min(pad.width_mm, pad.height_mm) / _CURVED_CELLS_PER_SIDE)


def _square_lattice(radius: float, h: float):
    n = int(np.ceil(radius / h))
    i, j = np.meshgrid(np.arange(-n, n + 1), np.arange(-n, n + 1), indexing="ij")
    offsets = np.column_stack([i.ravel(), j.ravel()]) * h
    return n, offsets, np.hypot(offsets[:, 0], offsets[:, 1]) <= radius + 1e-9


def _coarse_rejection(ctx, pad: FoamPad, pts, nrm, h: float):
    """Curved samples the coarse test settles: (blocked, hopeless) masks. Every rotated footprint
    holds the pad's inscribed disk, so a coarse point there higher than d_p fails every rotation
    (blocked); and a covered cell is at most d_p below the sample (the peak is at least the sample's
    own height, 0), so coarse points of the circumscribed disk at or above -d_p bound the covered
    area from above (as an estimate, hence the slack)."""
    dp = pad.planned_depth_mm
    step = max(h, min(pad.width_mm, pad.height_mm) / 12.0)
    coarse = disk_offsets(pad.footprint_radius_mm(), step)
    inner = np.hypot(coarse[:, 0], coarse[:, 1]) <= min(pad.width_mm, pad.height_mm) / 2.0
    # Nothing lower than d_p under the sample counts here: the rays end just below that. The
    # inscribed disk is cast first, nearest point first, and a sample stops being cast once a
    # point stands above d_p: a blocked sample needs no area estimate.
    below = dp + TOL_MM + _RAY_SLACK_MM
    rough, blocked = heights_until_above(ctx.caster, pts, nrm, coarse[inner], dp + TOL_MM, below_mm=below)
    count = (rough >= -dp - TOL_MM).sum(axis=1)
    floor = _COARSE_SLACK * pad.min_coverage * pad.area_mm2
    # The outer ring only adds to the count: a sample whose inscribed disk reaches the floor alone
    # is not hopeless whatever the ring holds, and its ring is not cast.
    open_ = np.flatnonzero(~blocked & (count * step * step < floor))
    if len(open_) and not inner.all():
        rough = local_heights(ctx.caster, pts[open_], nrm[open_], coarse[~inner], below_mm=below)
        count[open_] += (rough >= -dp - TOL_MM).sum(axis=1)
    area_estimate = count * step * step
    return blocked, area_estimate < floor


def _rotated_index(uu, vv, angle_rad: float, h: float, n: int, side: int):
    """Indices into a (side, side) lattice centred on node n of the pad-aligned grid (uu, vv) turned
    by ``angle_rad``: ``lattice[:, ia, ib]`` is the grid with the pad axes along its rows and columns."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    ia = np.clip(np.rint((uu * c - vv * s) / h).astype(np.int64) + n, 0, side - 1)
    ib = np.clip(np.rint((uu * s + vv * c) / h).astype(np.int64) + n, 0, side - 1)
    return ia, ib


def _window(grid, di: int, dj: int, pad_nodes: int, nw: int, nh: int, dp: float):
    """Peak (mm) and the share of cells within d_p below it, of the pad window shifted (di, dj)
    cells, in each grid (B, gu, gv)."""
    w = grid[:, pad_nodes + di: pad_nodes + di + nw, pad_nodes + dj: pad_nodes + dj + nh]
    top = w.max(axis=(1, 2))
    return top, (w >= (top - dp - TOL_MM)[:, None, None]).sum(axis=(1, 2)) / float(nw * nh)


def _ring_margin(grid, radii, rings, pad_nodes: int, nw: int, nh: int, dp: float, need_shift: float):
    """Per grid (B, gu, gv): the largest ring radius (mm) up to which every shifted window still
    passes (peak within d_p, coverage at least ``need_shift``). On a lattice coarser than the
    rings' step several shifts round to one node shift: each node shift is tested once, on the
    grids still in the running when it first comes up (later rings test a subset of those)."""
    still, reached = np.arange(len(grid)), np.zeros(len(grid))
    passed: dict = {}   # node shift -> (B,) bool, whether that shifted window passes
    for radius, ring in zip(radii, rings):
        if len(still) == 0:
            break
        ring_ok = np.ones(len(still), dtype=bool)
        for di, dj in sorted({(int(di), int(dj)) for di, dj in ring}):
            if (di, dj) not in passed:
                t, cv = _window(grid[still], di, dj, pad_nodes, nw, nh, dp)
                passed[di, dj] = np.zeros(len(grid), dtype=bool)
                passed[di, dj][still] = (t <= dp + TOL_MM) & (cv >= need_shift - 1e-9)
            ring_ok &= passed[di, dj][still]
        still = still[ring_ok]
        reached[still] = radius
    return reached


@dataclass
class _CurvedLattice:
    """One pad's local lattice on curved faces: step ``h`` (mm), footprint ``nw`` x ``nh`` nodes with
    ``pad_nodes`` of room for the margin's shifts around it; the margin's ring radii (R,) mm and
    node shifts ``rings`` (R, 8, 2); the square lattice of ``side`` x ``side`` nodes centred on node
    ``n``, its in-plane ``offsets`` (side^2, 2) mm and which of them are ``cast`` (the nodes of the
    casting disk that some rotation's grid reads, and the sample's own); and per rotation the
    (ia, ib) indices of the turned footprint grid into it."""

    h: float
    nw: int
    nh: int
    pad_nodes: int
    radii: np.ndarray
    rings: np.ndarray
    n: int
    side: int
    offsets: np.ndarray
    cast: np.ndarray
    index_maps: list
    below_mm: float | None

    @classmethod
    def of(cls, pad: FoamPad, options, angles_deg) -> "_CurvedLattice":
        h = curved_step(pad, options.resolution_mm)
        nw, nh = cells(pad, h)
        radii, _ = shift_rings(options.resolution_mm, options.margin_cap_mm)
        rings = np.rint(radii[:, None, None] * DIRECTIONS[None] / h).astype(np.int64)
        pad_nodes = int(np.abs(rings).max()) + 1 if len(radii) else 1
        n, offsets, in_disk = _square_lattice(pad.footprint_radius_mm() + (pad_nodes + 1) * h, h)
        side = 2 * n + 1
        gu, gv = nw + 2 * pad_nodes, nh + 2 * pad_nodes
        uu = (np.arange(gu) - (gu - 1) / 2.0)[:, None] * h
        vv = (np.arange(gv) - (gv - 1) / 2.0)[None, :] * h
        index_maps = [_rotated_index(uu, vv, angle, h, n, side) for angle in np.radians(angles_deg)]
        # A node no rotation's grid reads (every window and shift lies in the grid) is not cast.
        read = np.zeros(side * side, dtype=bool)
        read[n * side + n] = True
        for ia, ib in index_maps:
            read[(ia * side + ib).ravel()] = True
        # Every window read here, shifted or not, holds the sample's own node (height 0), so its peak
        # is at least 0 and no node lower than d_p below the sample is ever covered: the rays end
        # there (a little deeper: float32 ray ends), unless a shift can take the window off the sample.
        holds_sample = min(nw, nh) // 2 > pad_nodes
        below = pad.planned_depth_mm + TOL_MM + _RAY_SLACK_MM if holds_sample else None
        return cls(h, nw, nh, pad_nodes, radii, rings, n, side, offsets, in_disk & read, index_maps, below)


def evaluate_curved(ctx, pad: FoamPad, index: np.ndarray, angles_deg, need_shift: float) -> Windows:
    """Per curved sample ``index`` and rotation (K, R): peak, coverage, margin; samples the coarse
    test rejects get peak +inf when something stands above, else coverage 0."""
    k, r = len(index), len(angles_deg)
    out = Windows(np.full((k, r), -np.inf), np.zeros((k, r)), np.zeros((k, r)))
    if k == 0:
        return out
    lattice = _CurvedLattice.of(pad, ctx.options, angles_deg)
    pts, nrm = ctx.samples.points[index], ctx.samples.normals[index]
    blocked, hopeless = _coarse_rejection(ctx, pad, pts, nrm, lattice.h)
    out.peak[blocked] = np.inf
    alive = np.flatnonzero(~blocked & ~hopeless)
    if len(alive) == 0:
        return out
    x0, _ = tangent_frames(nrm)
    for start in range(0, len(alive), _CURVED_CHUNK):
        chunk = alive[start:start + _CURVED_CHUNK]
        local = _local_lattices(ctx, lattice, pts[chunk], nrm[chunk], x0[chunk])
        _rotations(pad, lattice, local, chunk, out)
        _best_rotation_margins(pad, lattice, local, chunk, out, need_shift)
    return out


def _local_lattices(ctx, lattice: _CurvedLattice, pts, nrm, x0) -> np.ndarray:
    """(B, side, side) heights of the local lattices of B samples; misses and nodes not cast
    -inf. Rays end ``lattice.below_mm`` under the sample's plane, except for a
    sample whose own ray comes back lower than the sample (it slipped past an edge): its windows'
    peaks are then not bounded below, and its lattice is cast whole."""
    cast = np.flatnonzero(lattice.cast)
    own = int(np.searchsorted(cast, lattice.n * lattice.side + lattice.n))   # the sample's own node
    local = np.full((len(pts), lattice.side * lattice.side), -np.inf)
    local[:, cast] = cut_short_heights(ctx.caster, pts, nrm, lattice.offsets[cast], lattice.below_mm,
                                       lambda heights: ~(heights[:, own] >= -0.5 * _RAY_SLACK_MM), x_axes=x0)
    return local.reshape(len(pts), lattice.side, lattice.side)


def _rotations(pad: FoamPad, lattice: _CurvedLattice, local: np.ndarray, chunk: np.ndarray, out: Windows) -> None:
    """The unshifted window's peak and coverage at every rotation, of the samples ``chunk`` whose
    local lattices are ``local`` (B, side, side)."""
    dp = pad.planned_depth_mm
    for col, (ia, ib) in enumerate(lattice.index_maps):
        top, cover = _window(local[:, ia, ib], 0, 0, lattice.pad_nodes, lattice.nw, lattice.nh, dp)
        cover[~(top <= dp + TOL_MM)] = 0.0
        out.peak[chunk, col], out.coverage[chunk, col] = top, cover


def _best_rotation_margins(pad: FoamPad, lattice: _CurvedLattice, local: np.ndarray, chunk: np.ndarray,
                           out: Windows, need_shift: float) -> None:
    """Margins only at each sample's best-covered passing rotation (ties: the smallest angle): the
    shifted windows are most of the cost, and the other rotations are then not candidates. The
    other passing rotations get margin -1 ("not measured"): the planner skips them."""
    dp = pad.planned_depth_mm
    ok = (out.peak[chunk] <= dp + TOL_MM) & (out.coverage[chunk] >= pad.min_coverage - 1e-9)
    best = np.argmax(np.where(ok, np.round(out.coverage[chunk], 9), -1.0), axis=1)
    for col, (ia, ib) in enumerate(lattice.index_maps):
        rows = np.flatnonzero(ok[np.arange(len(chunk)), best] & (best == col))
        if len(rows):
            out.margin[chunk[rows], col] = _ring_margin(local[rows][:, ia, ib], lattice.radii, lattice.rings,
                                                        lattice.pad_nodes, lattice.nw, lattice.nh, dp, need_shift)
    others = ok.copy()
    others[np.arange(len(chunk)), best] = False
    block = out.margin[chunk]
    block[others] = -1.0
    out.margin[chunk] = block
