"""Foam pads: which samples a rectangular pad of w x h mm, compression d_p and minimum coverage p_c
can hold, at which rotation about the normal, and how far it may slide.

The test is the thesis's Algorithm 4 on the height map under the pad's footprint (a lattice of
w/res x h/res cells, res = the height-map resolution):

* peak = the highest height in the footprint; if peak > d_p, something of the part stands above the
  pad (or the pad would not reach the sample) and the grasp fails: the free-approach filter, since
  the rays come from outside the part and see first whatever stands above;
* coverage = share of footprint cells whose height lies within d_p below the peak (a miss, -inf,
  is never covered), less a row and a column of cells when the footprint is only partly covered
  (the most a lattice count can overstate it: ``coverage_slack``); the grasp holds when coverage >= p_c.

Every sample is tried at each pad rotation (``FoamPad.rotations_deg``); the best-scoring rotation
is kept, so the exported quaternion carries it (tool +X along the pad's width).

Speed. On plane faces no per-sample rays are cast: the plane's shared height lattice is resampled
onto a lattice aligned with the rotated pad, where every footprint is an axis-aligned window; each
rotation is resampled once for all pads (a smaller pad's lattice is a block of the largest one's).
The window maximum (the peak) is two 1-D running maxima over the lattice, each a few passes of
doubling windows, and the count of covered cells a summed-area table per distinct peak level over
the block its windows span (peaks are rounded to 1 um, and a plane face has few levels: itself and
whatever stands on it). Shifted windows for the margin cost a look-up each, and are counted only
where the unshifted pad passes. ``plan`` reads no coverage below p_c: a lattice with fewer hits than
p_c of a window (the turned lattice puts at most two nodes on one map cell) only says, for the
samples not yet cleared at another rotation, whether anything stands above d_p. On curved faces
each sample gets one local lattice (after a coarse rejection) that serves all rotations; its step
is max(res, the pad's shorter side / 30), and margins there are measured only at the sample's
best-covered rotation.

Positional margin: the pad is shifted by k x res mm (k = 1, 2, ... up to the margin cap) in 8
directions of its plane (along its edges and diagonals); the margin is the largest radius all of
whose shifts, and all smaller ones, still pass (coverage counted against max(p_c, the coverage the
force needs when the force comes from vacuum x covered area)). It is a multiple of res, 0 when a
1-res shift already fails. Peel torque barely changes over a few mm, so shifts do not re-test it.
"""
from __future__ import annotations

import numpy as np

from cadgrasp.core.frames import (
    matrices_from_axes, matrices_from_quaternions, quaternions_from_matrices, rotate_about,
    tangent_frames
)
from cadgrasp.core.grasps import GraspSet
from cadgrasp.geometry.heightmap import disk_offsets, local_heights, plane_groups, plane_map
from cadgrasp.core.physics import required_force_n, vacuum_force_n
from cadgrasp.families import loads
from cadgrasp.families.planning import PlanContext
from cadgrasp.families.sponge.spec import FoamPad

_TOL_MM = 1e-3            # float32 ray noise on plane heights is ~1e-4 mm
_LEVEL_MM = 1e-3          # peaks are rounded up to this before counting covered cells
_MAX_LEVELS = 64          # beyond this many peak levels on one lattice, levels are coarsened (rounded up)
_RAY_SLACK_MM = 1.0       # rays end this far beyond the deepest hit that matters (float32 rounding)
_CURVED_CHUNK = 64
_CURVED_CELLS_PER_SIDE = 30
_COARSE_SLACK = 0.8       # curved prefilter: reject when the covered-area estimate < 0.8 x p_c x pad area
_DIRECTIONS = np.array([(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)], dtype=float)
_DIRECTIONS /= np.linalg.norm(_DIRECTIONS, axis=1, keepdims=True)


def _cells(pad: FoamPad, h: float) -> tuple[int, int]:
    return max(1, int(round(pad.width_mm / h))), max(1, int(round(pad.height_mm / h)))


def shift_rings(h: float, cap_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Shift radii (R,) mm = h, 2h, ... <= cap, and their node shifts (R, 8, 2) along the pad's axes."""
    radii = h * np.arange(1, int(np.floor(cap_mm / h + 1e-9)) + 1)
    return radii, np.rint(radii[:, None, None] * _DIRECTIONS[None] / h).astype(np.int64)


def running_max(values: np.ndarray, n: int) -> np.ndarray:
    """Maximum of every n consecutive rows of ``values`` (n - 1 rows fewer): windows of 1, 2, 4, ...
    rows, each the maximum of two halves, and the last from two overlapping ones."""
    width = 1
    while 2 * width <= n:
        values = np.maximum(values[:len(values) - width], values[width:])
        width *= 2
    if width < n:
        values = np.maximum(values[:len(values) - (n - width)], values[n - width:])
    return values


def window_max(heights: np.ndarray, nw: int, nh: int) -> np.ndarray:
    """(GU-nw+1, GV-nh+1): the maximum of ``heights`` over the nw x nh window starting at each node."""
    return running_max(np.ascontiguousarray(running_max(heights, nw).T), nh).T


def _levels(peaks: np.ndarray) -> np.ndarray:
    """Peak levels for counting, never below the peak (a higher level counts fewer cells: conservative)."""
    steps = np.ceil(peaks / _LEVEL_MM - 1e-6)
    level = steps * _LEVEL_MM
    # Levels are whole steps: fewer than _MAX_LEVELS steps from the lowest to the highest cannot
    # make more than _MAX_LEVELS distinct levels.
    if len(level) and steps.max() - steps.min() >= _MAX_LEVELS and len(np.unique(level)) > _MAX_LEVELS:
        step = max(_LEVEL_MM, float(np.ptp(level)) / _MAX_LEVELS)
        level = np.ceil(level / step - 1e-9) * step
    return level


class _CoverageCounter:
    """Covered cells of nw x nh windows of one lattice of heights, at given peak levels: a cell is
    covered at level L when its height is >= L - d_p. One summed-area table per level, over the
    block of the lattice that the windows asked for span, widened by ``spread`` nodes (the shifted
    windows asked for next lie there); a later window outside it makes the table again, larger."""

    def __init__(self, heights: np.ndarray, nw: int, nh: int, dp: float, spread: int):
        self.heights, self.nw, self.nh, self.dp, self.spread = heights, nw, nh, dp, spread
        self.tables: dict = {}

    def coverage(self, starts: np.ndarray, level: np.ndarray) -> np.ndarray:
        """(K,) share of covered cells of the windows starting at ``starts`` (K, 2), at ``level`` (K,)."""
        out = np.zeros(len(starts))
        if len(starts) == 0:
            return out
        values, inverse = np.unique(level, return_inverse=True)
        order = np.argsort(inverse, kind="stable")
        bounds = np.searchsorted(inverse[order], np.arange(len(values) + 1))
        nw, nh = self.nw, self.nh
        for value, lo, hi in zip(values, bounds[:-1], bounds[1:]):
            rows = order[lo:hi]
            i, j = starts[rows, 0], starts[rows, 1]
            i0, j0, table = self._table(float(value), i.min(), j.min(), i.max() + nw, j.max() + nh)
            a, b = i - i0, j - j0
            count = table[a + nw, b + nh] - table[a, b + nh] - table[a + nw, b] + table[a, b]
            out[rows] = count / float(nw * nh)
        return out

    def _table(self, value: float, i0: int, j0: int, i1: int, j1: int):
        """The table of ``value`` covering rows i0:i1 and columns j0:j1 of the lattice."""
        if value in self.tables:
            block, table = self.tables[value]
            if block[0] <= i0 and block[1] <= j0 and block[2] >= i1 and block[3] >= j1:
                return block[0], block[1], table
            i0, j0, i1, j1 = min(i0, block[0]), min(j0, block[1]), max(i1, block[2]), max(j1, block[3])
        gu, gv = self.heights.shape
        i0, j0 = max(0, i0 - self.spread), max(0, j0 - self.spread)
        i1, j1 = min(gu, i1 + self.spread), min(gv, j1 + self.spread)
        covered = self.heights[i0:i1, j0:j1] >= value - self.dp - _TOL_MM
        table = np.zeros((i1 - i0 + 1, j1 - j0 + 1), dtype=np.int32)
        np.cumsum(covered, axis=0, dtype=np.int32, out=table[1:, 1:])
        np.cumsum(table[1:, 1:], axis=1, dtype=np.int32, out=table[1:, 1:])
        self.tables[value] = ((i0, j0, i1, j1), table)
        return i0, j0, table


def _margins(ring_pass: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """ring_pass (K, R): every shift of ring r passes -> the margin (mm): radius of the last ring before
    the first failing one."""
    if ring_pass.shape[1] == 0:
        return np.zeros(len(ring_pass))
    leading = np.cumprod(ring_pass, axis=1).sum(axis=1)
    return np.concatenate([[0.0], radii])[leading]


def _node_cells(pmap, uu: np.ndarray, vv: np.ndarray, c, s, h: float):
    """Row and column (float, whole numbers) of the plane-map cell nearest to each node of the
    turned lattice with node coordinates uu (gu, 1), vv (1, gv) mm, turned by (cos c, sin s). Each
    is monotonic along both lattice axes, so the lattice's corners hold its extremes."""
    row = uu * c - vv * s
    row -= pmap.a0
    col = uu * s + vv * c
    col -= pmap.b0
    if h != 1.0:  # x / 1.0 is x
        row /= h
        col /= h
    return np.rint(row, out=row), np.rint(col, out=col)


def _turned_lattice(padded: np.ndarray, border: int, pmap, u_lo: float, v_lo: float, rows: np.ndarray,
                    cols: np.ndarray, c, s, h: float) -> np.ndarray:
    """Heights (len(rows), len(cols)) of the nodes ``rows`` x ``cols`` of the lattice turned by
    (cos c, sin s) whose node (i, j) lies at (u_lo + i h, v_lo + j h) mm: those of the plane-map
    cells nearest to each node. ``padded`` is the plane map with ``border`` cells of misses (-inf)
    around it, where nodes off the map land."""
    uu = u_lo + rows[:, None] * h
    vv = v_lo + cols[None, :] * h
    width = padded.shape[1]
    if c == 1.0 and s == 0.0:  # unturned: rows depend on uu only, columns on vv only
        row, col = _node_cells(pmap, uu, vv[:, :1], c, s, h)[0], _node_cells(pmap, uu[:1], vv, c, s, h)[1]
        at_row = np.clip(row[:, 0] + border, 0, padded.shape[0] - 1).astype(np.int64)
        at_col = np.clip(col[0] + border, 0, width - 1).astype(np.int64)
        return padded[at_row][:, at_col]
    row, col = _node_cells(pmap, uu, vv, c, s, h)
    corners = np.ix_([0, -1], [0, -1])
    if (row[corners].min() < -border or row[corners].max() >= padded.shape[0] - border
            or col[corners].min() < -border or col[corners].max() >= width - border):
        np.clip(row, -border, padded.shape[0] - 1 - border, out=row)
        np.clip(col, -border, width - 1 - border, out=col)
    row *= width
    row += col
    row += border * width + border
    return padded.ravel().take(row.astype(np.int64))


class _Turn:
    """One pad rotation over a plane group: the samples' turned coordinates u, v (K,) mm and the
    lowest lattice node below them (fu, fv) and their spans (nodes)."""

    def __init__(self, ab: np.ndarray, degrees: float, angle, h: float):
        self.degrees, self.h = degrees, h
        self.c, self.s = c, s = np.cos(angle), np.sin(angle)
        self.u = ab[:, 0] * c + ab[:, 1] * s
        self.v = -ab[:, 0] * s + ab[:, 1] * c
        self.fu, self.fv = np.floor(self.u.min() / h), np.floor(self.v.min() / h)
        self.span_u = int(np.ceil(self.u.max() / h) - self.fu)
        self.span_v = int(np.ceil(self.v.max() / h) - self.fv)

    def lattice(self, reach) -> tuple[float, float, int, int]:
        """First node (u_lo, v_lo) mm and size (gu, gv) of the lattice reaching ``reach`` nodes beyond
        the samples."""
        h = self.h
        return ((self.fu - reach[0]) * h, (self.fv - reach[1]) * h,
                self.span_u + 2 * reach[0] + 1, self.span_v + 2 * reach[1] + 1)

    def multiplicity(self, exact_nodes: bool) -> int:
        """At most this many nodes of the turned lattice share a plane-map cell. Nodes of one cell
        lie less than a cell's width apart along both map axes, so they differ by one lattice step,
        or by a diagonal step whose turned components reach |cos| + |sin|: when that exceeds one,
        at most two nodes share a cell. Unturned with exact nodes, each cell has one node."""
        if self.c == 1.0 and self.s == 0.0 and exact_nodes:
            return 1
        return 2 if abs(self.c) + abs(self.s) > 1.0 + 1e-6 else 4


def _map_border(pmap, turns: list[_Turn], reach) -> int:
    """Cells by which the turned lattices reaching ``reach`` nodes beyond the samples overhang the
    plane map, at most (the lattice's corners hold the extremes of its cell indices)."""
    over = 1
    na, nb = pmap.heights.shape
    for turn in turns:
        u_lo, v_lo, gu, gv = turn.lattice(reach)
        row, col = _node_cells(pmap, u_lo + np.array([[0], [gu - 1]]) * turn.h,
                               v_lo + np.array([[0, gv - 1]]) * turn.h, turn.c, turn.s, turn.h)
        over = max(over, int(-min(row.min(), col.min())), int(row.max()) - na + 1, int(col.max()) - nb + 1)
    return over + 1


def _evaluate_plane(ctx, pads: list[FoamPad], pmap, ab: np.ndarray, need_shifts: list[float],
                    passing_only: bool = False):
    """Per pad, per sample of one plane group and per rotation of the pad (K, R): peak (mm),
    coverage (the lattice count) and margin (mm; measured where the unshifted pad passes, else 0).

    Each rotation is resampled once, on the lattice of the pad that reaches farthest; a smaller
    pad's lattice is a block of it (the same nodes, checked). ``passing_only``: see ``evaluate_pads``;
    where a lattice has fewer hits than a passing window must cover, only the peaks of samples whose
    peak has not yet passed at another rotation are measured, on the block their windows span."""
    h = ctx.options.resolution_mm
    radii, rings = shift_rings(h, ctx.options.margin_cap_mm)
    pad_nodes = int(np.abs(rings).max()) + 2 if len(radii) else 2
    shifts = np.concatenate([np.zeros((1, 2), np.int64), rings.reshape(-1, 2)])   # (S, 2), unshifted first
    k = len(ab)
    cells = [_cells(pad, h) for pad in pads]
    reaches = [(nw // 2 + pad_nodes, nh // 2 + pad_nodes) for nw, nh in cells]
    wide = (max(r[0] for r in reaches), max(r[1] for r in reaches))
    columns = [{float(a): col for col, a in enumerate(pad.rotations_deg())} for pad in pads]
    out = [tuple(np.empty((k, len(c))) for _ in range(3)) for c in columns]
    angles = sorted({a for c in columns for a in c})
    turns = [_Turn(ab, degrees, angle, h) for degrees, angle in zip(angles, np.radians(angles))]
    border = _map_border(pmap, turns, wide)
    padded = np.full((pmap.heights.shape[0] + 2 * border, pmap.heights.shape[1] + 2 * border), -np.inf)
    padded[border:-border, border:-border] = pmap.heights
    hits = int(np.isfinite(pmap.heights).sum())
    # Nodes are whole multiples of a step that is a power of two: the same numbers however summed.
    exact_nodes = float(np.log2(h)).is_integer()
    peak_seen = [np.zeros(k, dtype=bool) for _ in pads]   # the sample's peak passed at some rotation
    for turn in turns:
        wide_grid = []   # the widest pad's lattice at this turn, made on first need

        def lattice_of(p, u_lo, v_lo, gu, gv):
            """Pad p's whole lattice: a block of the widest one, when its nodes are the same numbers."""
            w_lo, v_wide, w_gu, w_gv = turn.lattice(wide)
            du, dv = wide[0] - reaches[p][0], wide[1] - reaches[p][1]
            if exact_nodes or (np.array_equal(u_lo + np.arange(gu) * h, w_lo + np.arange(du, du + gu) * h)
                               and np.array_equal(v_lo + np.arange(gv) * h, v_wide + np.arange(dv, dv + gv) * h)):
                if not wide_grid:
                    wide_grid.append(_turned_lattice(padded, border, pmap, w_lo, v_wide, np.arange(w_gu),
                                                     np.arange(w_gv), turn.c, turn.s, h))
                return wide_grid[0][du:du + gu, dv:dv + gv]
            # A step h that is no binary fraction rounds the nodes differently.
            return _turned_lattice(padded, border, pmap, u_lo, v_lo, np.arange(gu), np.arange(gv), turn.c, turn.s, h)

        for p, pad in enumerate(pads):
            if turn.degrees not in columns[p]:
                continue
            u_lo, v_lo, gu, gv = turn.lattice(reaches[p])
            u, v = (turn.u - u_lo) / h, (turn.v - v_lo) / h
            nw, nh = cells[p]
            need = (pad.min_coverage - 1e-9) * nw * nh
            if passing_only and turn.multiplicity(exact_nodes) * hits < need:
                # No window can pass, whatever the lattice holds: only a block of it is needed, made
                # on its own when small (the samples whose peak is still open), else cut from the whole.
                def block(rows, cols, p=p, u_lo=u_lo, v_lo=v_lo, gu=gu, gv=gv):
                    if len(rows) * len(cols) < gu * gv / 2 and not wide_grid:
                        return _turned_lattice(padded, border, pmap, u_lo, v_lo, rows, cols, turn.c, turn.s, h)
                    return lattice_of(p, u_lo, v_lo, gu, gv)[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]

                result = _obstruction_only(block, gu, gv, u, v, cells[p], pad.penetration_mm, ~peak_seen[p])
            else:
                grid = lattice_of(p, u_lo, v_lo, gu, gv)
                if passing_only and np.isfinite(grid).sum() < need:
                    result = _obstruction_only(lambda rows, cols: grid[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1],
                                               gu, gv, u, v, cells[p], pad.penetration_mm, ~peak_seen[p])
                else:
                    result = _plane_windows(grid, u, v, cells[p], shifts, pad, radii, need_shifts[p])
            peak_seen[p] |= result[0] <= pad.penetration_mm + _TOL_MM
            for kind, values in zip(out[p], result):
                kind[:, columns[p][turn.degrees]] = values
    return out


def _base_nodes(u: np.ndarray, v: np.ndarray, nw: int, nh: int) -> np.ndarray:
    """(K, 2) first node of the nw x nh window centred on each sample at lattice coordinates u, v."""
    return np.column_stack([np.rint(u - (nw - 1) / 2.0), np.rint(v - (nh - 1) / 2.0)]).astype(np.int64)


def _obstruction_only(block, gu: int, gv: int, u: np.ndarray, v: np.ndarray, cells, dp: float,
                      todo: np.ndarray):
    """``_plane_windows`` on a (gu, gv) lattice where no window can pass, for ``plan``: per sample (K,)
    a peak that passes (-inf) or not (+inf), measured for the samples ``todo`` (K,) bool only (+inf
    for the others); coverage and margin 0. ``block(rows, cols)`` gives the heights of those lattice
    nodes. A window's peak passes when none of its cells stands higher than d_p: the cells that do
    are few, and often none."""
    nw, nh = cells
    k = len(u)
    peak = np.full(k, np.inf)
    rows = np.flatnonzero(todo)
    if len(rows):
        base = _base_nodes(u[rows], v[rows], nw, nh)
        np.clip(base[:, 0], 0, gu - nw, out=base[:, 0])
        np.clip(base[:, 1], 0, gv - nh, out=base[:, 1])
        lo = base.min(axis=0)
        hi = base.max(axis=0)
        above = block(np.arange(lo[0], hi[0] + nw), np.arange(lo[1], hi[1] + nh)) > dp + _TOL_MM
        if above.any():
            blocked = window_max(above, nw, nh)[base[:, 0] - lo[0], base[:, 1] - lo[1]]
        else:
            blocked = np.zeros(len(rows), dtype=bool)
        peak[rows] = np.where(blocked, np.inf, -np.inf)
    return peak, np.zeros(k), np.zeros(k)


def _plane_windows(grid: np.ndarray, u: np.ndarray, v: np.ndarray, cells, shifts: np.ndarray, pad: FoamPad,
                   radii: np.ndarray, need_shift: float):
    """Per sample (K,), at lattice coordinates u, v (in nodes) of ``grid``: peak (mm), coverage and
    margin (mm) of the pad's nw x nh window, shifted by ``shifts`` (S, 2) nodes for the margin (first
    row: unshifted). Shifted windows are counted only where the unshifted one passes."""
    nw, nh = cells
    dp = pad.penetration_mm
    k = len(u)
    base = _base_nodes(u, v, nw, nh)
    peaks_map = window_max(grid, nw, nh)
    starts = base[:, None, :] + shifts[None]
    np.clip(starts[..., 0], 0, peaks_map.shape[0] - 1, out=starts[..., 0])
    np.clip(starts[..., 1], 0, peaks_map.shape[1] - 1, out=starts[..., 1])
    peaks = peaks_map[starts[..., 0], starts[..., 1]]                       # (K, S)
    live = np.isfinite(peaks) & (peaks <= dp + _TOL_MM)
    level = np.zeros(peaks.shape)
    level[live] = _levels(peaks[live])
    candidates = live & live[:, :1]
    counter = _CoverageCounter(grid, nw, nh, dp, int(np.abs(shifts).max()))
    coverage = np.zeros(peaks.shape)
    centre = np.flatnonzero(live[:, 0])
    coverage[centre, 0] = counter.coverage(starts[centre, 0], level[centre, 0])
    passing = live[:, 0] & (coverage[:, 0] >= pad.min_coverage - 1e-9)
    shifted = candidates & passing[:, None]
    shifted[:, 0] = False
    coverage[shifted] = counter.coverage(starts[shifted], level[shifted])
    shifted_ok = (peaks[:, 1:] <= dp + _TOL_MM) & (coverage[:, 1:] >= need_shift - 1e-9)
    return peaks[:, 0], coverage[:, 0], _margins(shifted_ok.reshape(k, len(radii), 8).all(axis=2), radii)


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
    dp = pad.penetration_mm
    step = max(h, min(pad.width_mm, pad.height_mm) / 12.0)
    coarse = disk_offsets(pad.footprint_radius_mm(), step)
    inner = np.hypot(coarse[:, 0], coarse[:, 1]) <= min(pad.width_mm, pad.height_mm) / 2.0
    # Nothing lower than d_p under the sample counts here: the rays end just below that. The
    # inscribed disk is cast first; a blocked sample needs no area estimate.
    below = dp + _TOL_MM + _RAY_SLACK_MM
    rough = local_heights(ctx.caster, pts, nrm, coarse[inner], below_mm=below)
    blocked = np.any(rough > dp + _TOL_MM, axis=1)
    count = (rough >= -dp - _TOL_MM).sum(axis=1)
    open_ = np.flatnonzero(~blocked)
    if len(open_) and not inner.all():
        rough = local_heights(ctx.caster, pts[open_], nrm[open_], coarse[~inner], below_mm=below)
        count[open_] += (rough >= -dp - _TOL_MM).sum(axis=1)
    area_estimate = count * step * step
    return blocked, area_estimate < _COARSE_SLACK * pad.min_coverage * pad.area_mm2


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
    return top, (w >= (top - dp - _TOL_MM)[:, None, None]).sum(axis=(1, 2)) / float(nw * nh)


def _ring_margin(grid, radii, rings, pad_nodes: int, nw: int, nh: int, dp: float, need_shift: float):
    """Per grid (B, gu, gv): the largest ring radius (mm) up to which every shifted window still
    passes (peak within d_p, coverage at least ``need_shift``)."""
    still, reached = np.arange(len(grid)), np.zeros(len(grid))
    for radius, ring in zip(radii, rings):
        if len(still) == 0:
            break
        ring_ok = np.ones(len(still), dtype=bool)
        for di, dj in ring:
            t, cv = _window(grid[still], di, dj, pad_nodes, nw, nh, dp)
            ring_ok &= (t <= dp + _TOL_MM) & (cv >= need_shift - 1e-9)
        still = still[ring_ok]
        reached[still] = radius
    return reached


def _evaluate_curved(ctx, pad: FoamPad, index: np.ndarray, angles_deg, need_shift: float):
    """Per curved sample and rotation: peak, coverage, margin; samples the coarse test rejects get
    peak +inf when something stands above, else coverage 0."""
    dp, opts = pad.penetration_mm, ctx.options
    h = _curved_step(pad, opts.resolution_mm)
    pts, nrm = ctx.samples.points[index], ctx.samples.normals[index]
    k, r = len(index), len(angles_deg)
    peak, coverage, margin = np.full((k, r), -np.inf), np.zeros((k, r)), np.zeros((k, r))
    if k == 0:
        return peak, coverage, margin
    nw, nh = _cells(pad, h)
    radii, _ = shift_rings(opts.resolution_mm, opts.margin_cap_mm)
    rings = np.rint(radii[:, None, None] * _DIRECTIONS[None] / h).astype(np.int64)
    pad_nodes = int(np.abs(rings).max()) + 1 if len(radii) else 1
    blocked, hopeless = _coarse_rejection(ctx, pad, pts, nrm, h)
    peak[blocked] = np.inf
    alive = np.flatnonzero(~blocked & ~hopeless)
    if len(alive) == 0:
        return peak, coverage, margin
    n, lattice, in_disk = _square_lattice(pad.footprint_radius_mm() + (pad_nodes + 1) * h, h)
    side = 2 * n + 1
    x0, _ = tangent_frames(nrm)
    gu, gv = nw + 2 * pad_nodes, nh + 2 * pad_nodes
    uu = (np.arange(gu) - (gu - 1) / 2.0)[:, None] * h
    vv = (np.arange(gv) - (gv - 1) / 2.0)[None, :] * h
    index_maps = [_rotated_index(uu, vv, angle, h, n, side) for angle in np.radians(angles_deg)]
    for start in range(0, len(alive), _CURVED_CHUNK):
        chunk = alive[start:start + _CURVED_CHUNK]
        local = np.full((len(chunk), side * side), -np.inf)
        local[:, in_disk] = local_heights(ctx.caster, pts[chunk], nrm[chunk], lattice[in_disk], x_axes=x0[chunk])
        local = local.reshape(len(chunk), side, side)
        for col, (ia, ib) in enumerate(index_maps):
            top, cover = _window(local[:, ia, ib], 0, 0, pad_nodes, nw, nh, dp)
            cover[~(top <= dp + _TOL_MM)] = 0.0
            peak[chunk, col], coverage[chunk, col] = top, cover
        # Margins only at each sample's best-covered passing rotation (ties: the smallest angle): the
        # shifted windows are most of the cost, and the other rotations are then not candidates.
        ok = (peak[chunk] <= dp + _TOL_MM) & (coverage[chunk] >= pad.min_coverage - 1e-9)
        best = np.argmax(np.where(ok, np.round(coverage[chunk], 9), -1.0), axis=1)
        for col, (ia, ib) in enumerate(index_maps):
            rows = np.flatnonzero(ok[np.arange(len(chunk)), best] & (best == col))
            if len(rows):
                margin[chunk[rows], col] = _ring_margin(local[rows][:, ia, ib], radii, rings, pad_nodes, nw, nh,
                                                        dp, need_shift)
        # The other passing rotations get margin -1 ("not measured"): the planner skips them.
        others = ok.copy()
        others[np.arange(len(chunk)), best] = False
        block = margin[chunk]
        block[others] = -1.0
        margin[chunk] = block
    return peak, coverage, margin


def _hold_force(pad: FoamPad, coverage: np.ndarray):
    """Holding force (N): the rating when there is one, else vacuum x covered area; None: not rated."""
    if pad.rated_force_n is not None:
        return pad.rated_force_n
    if pad.vacuum_kpa is not None:
        return vacuum_force_n(pad.vacuum_kpa, coverage * pad.area_mm2)
    return None


def _force_coverage(ctx: PlanContext, pad: FoamPad) -> float:
    """Coverage the force check needs when the force is vacuum x covered area (else 0)."""
    if pad.rated_force_n is not None or pad.vacuum_kpa is None:
        return 0.0
    required = required_force_n(ctx.part.mass, ctx.options.acceleration, ctx.options.safety_factor)
    return float(required / vacuum_force_n(pad.vacuum_kpa, pad.area_mm2))


def evaluate(ctx: PlanContext, pad: FoamPad, groups=None):
    """Per sample and rotation (N, R): peak (mm), coverage (0..1), margin (mm; measured where the
    unshifted pad passes). ``groups``: cached (members, plane map) pairs of the plane samples."""
    return evaluate_pads(ctx, [pad], groups)[0]


def evaluate_pads(ctx: PlanContext, pads: list[FoamPad], groups=None, passing_only: bool = False) -> list[tuple]:
    """``evaluate`` of each pad, ``(angles, peak, coverage, margin)``; on plane faces the pads share
    the turned lattices. ``passing_only`` (what ``plan`` reads): on plane faces, coverage and margin
    only where the pad can pass (0 elsewhere); where it cannot, a peak only says whether it is within
    d_p (-inf) or not (+inf), and it is +inf once the sample's peak passed at another rotation, so
    whether a sample is obstructed at every rotation stays exact."""
    samples, h = ctx.samples, ctx.options.resolution_mm
    n = len(samples)
    if groups is None:
        groups = _plane_maps(ctx, pads)
    results = []
    for pad in pads:
        r = len(pad.rotations_deg())
        results.append((pad.rotations_deg(), np.full((n, r), -np.inf), np.zeros((n, r)), np.zeros((n, r))))
    need_shift = [max(pad.min_coverage, _force_coverage(ctx, pad)) for pad in pads]
    plane_slack = [coverage_slack(pad, h) for pad in pads]
    for members, pmap in groups:
        planes = _evaluate_plane(ctx, pads, pmap, pmap.coords(samples.points[members]),
                                 [need + slack for need, slack in zip(need_shift, plane_slack)], passing_only)
        for (_, peak, coverage, margin), (p, c, m), slack in zip(results, planes, plane_slack):
            peak[members], coverage[members], margin[members] = p, _safe(c, slack), m
    curved = np.flatnonzero(~samples.planar)
    for pad, (angles, peak, coverage, margin), need in zip(pads, results, need_shift):
        curved_slack = coverage_slack(pad, _curved_step(pad, h))
        p, c, m = _evaluate_curved(ctx, pad, curved, angles, need + curved_slack)
        peak[curved], coverage[curved], margin[curved] = p, _safe(c, curved_slack), m
    return results


def most_covered_share(pad: FoamPad, extent: np.ndarray, step: float) -> float:
    """An upper bound of the covered share any footprint of ``pad`` reaches, on a lattice of
    ``step`` mm, on a part whose box has sides ``extent`` (3,) mm. A covered node stands on a ray
    hit, which lies in the part's projection onto the pad's plane, inside the box's projection: a
    convex hexagon of area at most |(L2 L3, L1 L3, L1 L2)| and perimeter at most 2 (L1 + L2 + L3),
    which holds at most A / s^2 + P / (2 s) + 1 lattice nodes (Bokowski, Hadwiger and Wills); a
    turned pad puts at most four of its nodes on one lattice node."""
    l1, l2, l3 = (float(x) for x in extent)
    area = float(np.linalg.norm([l2 * l3, l1 * l3, l1 * l2]))
    nodes = area / step ** 2 + (l1 + l2 + l3) / step + 1.0
    nw, nh = _cells(pad, step)
    return 4.0 * nodes / (nw * nh)


def outgrown(pad: FoamPad, extent: np.ndarray, resolution: float) -> bool:
    """True when no footprint of ``pad`` can reach its minimum coverage on a part whose box has
    sides ``extent`` (3,) mm, on the plane lattice (``resolution``) or the curved one."""
    best = max(most_covered_share(pad, extent, step) for step in (resolution, _curved_step(pad, resolution)))
    return best < pad.min_coverage - 1e-9


def coverage_slack(pad: FoamPad, step: float) -> float:
    """How far a lattice count of covered cells can overstate the covered share: the footprint is
    placed to the nearest node and resampled to the nearest cell, and a face's edges may fall on
    nodes (both boundary rows count), so the covered region can gain up to one row of cells along
    each of the pad's axes: 1 / nw + 1 / nh."""
    nw, nh = _cells(pad, step)
    return 1.0 / nw + 1.0 / nh


def _safe(coverage: np.ndarray, slack: float) -> np.ndarray:
    """Coverage stated on the safe side: a footprint with every cell covered is exact; a partial one
    is reduced by the lattice's possible overstatement."""
    return np.where(coverage < 1.0, np.maximum(coverage - slack, 0.0), coverage)


def _curved_step(pad: FoamPad, resolution: float) -> float:
    # Rays per sample grow with the pad's area, so big pads get a coarser lattice on curved faces:
    # the coverage error stays near 1 / _CURVED_CELLS_PER_SIDE of the pad's side.
    return max(resolution, min(pad.width_mm, pad.height_mm) / _CURVED_CELLS_PER_SIDE)


def _plane_maps(ctx: PlanContext, pads: list[FoamPad]):
    """(members, plane map) of each plane group, wide enough for every pad of ``pads``."""
    h = ctx.options.resolution_mm
    reach = max(pad.footprint_radius_mm() for pad in pads) + ctx.options.margin_cap_mm + 3 * h
    pts, nrm = ctx.samples.points, ctx.samples.normals
    index = np.flatnonzero(ctx.samples.planar)
    return [(members, plane_map(ctx.caster, pts[members], normal, offset, reach, h))
            for members, normal, offset in plane_groups(pts, nrm, index)]


def plan(ctx: PlanContext, tools: list[FoamPad]) -> list[GraspSet]:
    """Candidate grasps (before clustering) of every foam pad in ``tools``: one per sample, at its
    best-scoring pad rotation."""
    samples, opts = ctx.samples, ctx.options
    if len(samples) == 0:
        return [GraspSet.empty(t, {"no_samples": 0}) for t in tools]
    x0, _ = tangent_frames(samples.normals)
    results = []
    skipped = {}
    for i, pad in enumerate(tools):
        # A part over the payload, or over a fixed force rating, fails at every sample: skip the maps.
        verdict = loads.unliftable(ctx.part, opts, pad.max_payload_kg, pad.rated_force_n)
        if verdict is not None:
            skipped[i] = GraspSet.empty(pad, {verdict: len(samples)}, len(samples))
    able = [pad for i, pad in enumerate(tools) if i not in skipped]
    # One set of plane maps, wide enough for the largest pad, serves every pad.
    evaluated = iter(evaluate_pads(ctx, able, _plane_maps(ctx, tools),
                                   passing_only=True) if able else [])
    for i, pad in enumerate(tools):
        if i in skipped:
            results.append(skipped[i])
            continue
        dp = pad.penetration_mm
        angles, peak, coverage, margin = next(evaluated)
        peak_ok = peak <= dp + _TOL_MM
        geometry_ok = peak_ok & (coverage >= pad.min_coverage - 1e-9)
        scores, force_ok, checks_by_rotation = [], [], []
        for col in range(len(angles)):
            checks = loads.load_checks(ctx, samples.points, samples.normals, _hold_force(pad, coverage[:, col]),
                                        pad.rated_torque_nm, pad.max_payload_kg)
            checks_by_rotation.append(checks)
            force_ok.append(checks["force_ok"])
            scores.append(loads.score(ctx, checks, np.minimum(margin[:, col], opts.margin_cap_mm)))
        force_ok, scores = np.column_stack(force_ok), np.column_stack(scores)
        first = checks_by_rotation[0]  # torque and payload do not depend on the rotation
        torque_ok, payload_ok = first["torque_ok"], first["payload_ok"]
        ok = geometry_ok & force_ok & torque_ok[:, None] & payload_ok & (margin >= 0)
        best = np.argmax(np.where(ok, np.round(scores, 9), -np.inf), axis=1)  # ties: the smallest angle
        keep = np.flatnonzero(ok.any(axis=1))
        geometry_any = geometry_ok.any(axis=1)
        rejected = loads.rejection_counts({
            "obstructed": int((~peak_ok.any(axis=1)).sum()),
            "low_coverage": int((peak_ok.any(axis=1) & ~geometry_any).sum()),
            "torque": int((geometry_any & ~torque_ok).sum()),
            "force": int((geometry_any & torque_ok & ~(geometry_ok & force_ok).any(axis=1)).sum()),
        }, payload_ok, len(samples))
        col = best[keep]
        pick = (keep, col)
        x_axes = rotate_about(x0[keep], samples.normals[keep], np.radians(angles[col]))
        quaternions = quaternions_from_matrices(matrices_from_axes(x_axes, samples.normals[keep]))
        stacked = {name: np.column_stack([c[name] for c in checks_by_rotation])
                   for name in ("torque_nm", "torque_ratio", "force_safety_factor")}
        results.append(GraspSet(
            tool=pad, positions=samples.points[keep], approach=samples.normals[keep], quaternions=quaternions,
            torque_nm=stacked["torque_nm"][pick], score=scores[pick], face=samples.face[keep],
            score_parts={"torque_ratio": stacked["torque_ratio"][pick],
                         "force_safety_factor": stacked["force_safety_factor"][pick],
                         "margin_mm": np.minimum(margin[pick], opts.margin_cap_mm)},
            extras={"coverage": coverage[pick], "rotation_deg": angles[col].astype(float)},
            rejected=rejected, n_samples=len(samples)))
    return results


def verify(ctx: PlanContext, grasps: GraspSet) -> np.ndarray:
    """Re-test grasps on curved faces at the full height-map resolution, in their exported pose.

    On curved faces ``evaluate`` works on a coarser lattice (see ``_curved_step``) that can miss a
    thin wall standing above the pad (caxif_pm4_pump_assembly: a Foam-110 grasp at coverage 0.51 on
    the coarse lattice, 0.21 at 0.25 mm). The pipeline calls this on the few grasps that survive
    clustering; it returns the mask of those that still pass, and lowers their coverage to the
    re-tested value where that is smaller."""
    ok = np.ones(len(grasps), dtype=bool)
    flat_faces = np.unique(ctx.samples.face[ctx.samples.planar])
    todo = np.flatnonzero(~np.isin(grasps.face, flat_faces))
    if len(todo) == 0:
        return ok
    pad, h = grasps.tool, ctx.options.resolution_mm
    nw, nh = _cells(pad, h)
    u = (np.arange(nw) - (nw - 1) / 2.0) * (pad.width_mm / nw)
    v = (np.arange(nh) - (nh - 1) / 2.0) * (pad.height_mm / nh)
    offsets = np.column_stack([np.repeat(u, nh), np.tile(v, nw)])
    rotation = matrices_from_quaternions(grasps.quaternions[todo])
    heights = local_heights(ctx.caster, grasps.positions[todo], grasps.approach[todo], offsets,
                            x_axes=rotation[:, :, 0])
    top = heights.max(axis=1)
    covered = (heights >= (top - pad.penetration_mm - _TOL_MM)[:, None]).mean(axis=1)
    coverage = _safe(covered, coverage_slack(pad, h))
    passes = (top <= pad.penetration_mm + _TOL_MM) & (coverage >= max(pad.min_coverage, _force_coverage(ctx, pad)) - 1e-9)
    ok[todo] = passes
    grasps.extras["coverage"][todo] = np.minimum(grasps.extras["coverage"][todo], coverage)
    return ok

