"""The foam-pad test on plane faces: no per-sample rays, one shared lattice per plane.

Every sample of one plane (all coplanar faces together) shares a frame, so the plane's height
lattice (``geometry.heightmap.plane_map``) is cast once, wide enough for the largest pad. For each
pad rotation it is resampled onto a lattice aligned with the turned pad, where every footprint is
an axis-aligned window; each rotation is resampled once for all pads (a smaller pad's lattice is a
block of the largest one's). The window maximum (the peak) is two 1-D running maxima over the
lattice, each a few passes of doubling windows, and the count of covered cells a summed-area table
per distinct peak level over the block its windows span (peaks are rounded to 1 um, and a plane
face has few levels: itself and whatever stands on it). Shifted windows for the margin cost a
look-up each, and are counted only where the unshifted pad passes.

``passing_only`` (what ``plan`` reads) reads no coverage below p_c: a lattice with fewer hits than
p_c of a window (the turned lattice puts at most two nodes on one map cell) only says, for the
samples not yet cleared at another rotation, whether anything stands above d_p.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cadgrasp.families.planning import PlanContext
from cadgrasp.families.sponge.lattice import (
    TOL_MM, CoverageCounter, Windows, cells, levels, margins, safe_coverage, shift_rings, window_max
)
from cadgrasp.families.sponge.spec import FoamPad
from cadgrasp.geometry.heightmap import PlaneMap, plane_groups, plane_map


#: Plane lattices cut short end their rays this far (mm) below the deepest d_p (float32 ray ends).
RAY_SLACK_MM = 1.0


@dataclass
class PlaneGroup:
    """The samples of one plane (indices into the plan's samples) and the plane's height lattice,
    cast ``reach`` mm around them; ``below_mm``: its rays end that far under the plane (None: they
    run through the part)."""

    members: np.ndarray
    pmap: PlaneMap
    reach: float
    below_mm: float | None = None

    def whole(self, ctx) -> "PlaneGroup":
        """The same group with its rays cast through the part."""
        if self.below_mm is None:
            return self
        pts = ctx.samples.points[self.members]
        return PlaneGroup(self.members, plane_map(ctx.caster, pts, self.pmap.normal, self.pmap.offset, self.reach,
                                                  self.pmap.h, within_mm=self.reach), self.reach)


class CutTooShallow(Exception):
    """A window read on a lattice cut short peaks so low that a height cut off could count."""


@dataclass(frozen=True)
class LatticeSpan:
    """A lattice of a turned pad: its first node (u_lo, v_lo), mm in the turned frame, and its size
    (gu, gv) in nodes."""

    u_lo: float
    v_lo: float
    gu: int
    gv: int


def plane_maps(ctx: PlanContext, pads: list[FoamPad]) -> list[PlaneGroup]:
    """The plane groups of the plane samples, each with a lattice wide enough for every pad of ``pads``.

    A window holds its own sample's cell, whose height is 0, wherever a margin shift takes it when
    the pad is wider than twice the shifts: its peak is then at least about 0, and no cell lower
    than d_p under the plane is ever covered, so the rays end there (``PlaneEvaluation`` checks the
    peaks, and a group whose windows peak lower is cast again whole).

    Only the cells within ``reach`` of a sample are cast: a window, shifted by up to the margin
    cap, reads nodes within the pad's footprint radius, the cap and about 1.8 cells of a sample
    (node rounding, and a turned node's nearest map cell), and ``reach`` has 3 cells to spare."""
    h = ctx.options.resolution_mm
    reach = max(pad.footprint_radius_mm() for pad in pads) + ctx.options.margin_cap_mm + 3 * h
    pts, nrm = ctx.samples.points, ctx.samples.normals
    index = np.flatnonzero(ctx.samples.planar)
    _, rings = shift_rings(h, ctx.options.margin_cap_mm)
    pad_nodes = int(np.abs(rings).max()) + 2 if len(rings) else 2
    holds = all(min(cells(pad, h)) // 2 > pad_nodes for pad in pads)
    below = max(pad.planned_depth_mm for pad in pads) + TOL_MM + RAY_SLACK_MM if holds else None
    return [PlaneGroup(members, ctx.plane_maps.get(ctx.caster, pts[members], normal, offset, reach, h, below,
                                                   within_mm=reach), reach, below)
            for members, normal, offset in plane_groups(pts, nrm, index)]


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

    def lattice(self, reach) -> LatticeSpan:
        """The lattice reaching ``reach`` (u, v) nodes beyond the samples."""
        h = self.h
        return LatticeSpan((self.fu - reach[0]) * h, (self.fv - reach[1]) * h,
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
        span = turn.lattice(reach)
        row, col = _node_cells(pmap, span.u_lo + np.array([[0], [span.gu - 1]]) * turn.h,
                               span.v_lo + np.array([[0, span.gv - 1]]) * turn.h, turn.c, turn.s, turn.h)
        over = max(over, int(-min(row.min(), col.min())), int(row.max()) - na + 1, int(col.max()) - nb + 1)
    return over + 1


class PlaneEvaluation:
    """The pads of one plan on one plane group: per pad, per sample of the group and per rotation
    of the pad (K, R), peak (mm), coverage (the lattice count) and margin (mm; measured where the
    unshifted pad passes, else 0).

    Each rotation is resampled once, on the lattice of the pad that reaches farthest; a smaller
    pad's lattice is a block of it (the same nodes, checked). ``passing_only``: see
    ``planner.evaluate_pads``; where a lattice has fewer hits than a passing window must cover, only
    the peaks of samples whose peak has not yet passed at another rotation are measured, on the
    block their windows span.

    ``settle`` (per pad, for ``plan``: the coverage slack of a pad whose score at a rotation depends
    on its margin alone, else None): rotations are tried smallest angle first, and a sample whose pad
    passed at one with the full margin is settled there (no later rotation scores higher, and ties
    go to the smaller angle), so later rotations leave it out: peak +inf, coverage and margin 0."""

    def __init__(self, ctx, pads: list[FoamPad], pmap: PlaneMap, ab: np.ndarray, need_shifts: list[float],
                 passing_only: bool = False, settle: list | None = None, cut_short: bool = False):
        self.pads, self.pmap, self.need_shifts, self.passing_only = pads, pmap, need_shifts, passing_only
        self.settle = settle or [None] * len(pads)
        #: On a lattice cut short (``cut_short``), the lowest peak a counted window may have (mm).
        self.floor = -0.5 * RAY_SLACK_MM if cut_short else None
        self.h = h = ctx.options.resolution_mm
        self.k = len(ab)
        self.radii, rings = shift_rings(h, ctx.options.margin_cap_mm)
        pad_nodes = int(np.abs(rings).max()) + 2 if len(self.radii) else 2
        self.shifts = np.concatenate([np.zeros((1, 2), np.int64), rings.reshape(-1, 2)])  # (S, 2), unshifted first
        self.cells = [cells(pad, h) for pad in pads]
        self.reaches = [(nw // 2 + pad_nodes, nh // 2 + pad_nodes) for nw, nh in self.cells]
        self.wide = (max(r[0] for r in self.reaches), max(r[1] for r in self.reaches))
        self.columns = [{float(a): col for col, a in enumerate(pad.rotations_deg())} for pad in pads]
        angles = sorted({a for c in self.columns for a in c})
        self.turns = [_Turn(ab, degrees, angle, h) for degrees, angle in zip(angles, np.radians(angles))]
        self.border = border = _map_border(pmap, self.turns, self.wide)
        self.padded = np.full((pmap.heights.shape[0] + 2 * border, pmap.heights.shape[1] + 2 * border), -np.inf)
        self.padded[border:-border, border:-border] = pmap.heights
        self.hits = int(np.isfinite(pmap.heights).sum())
        # Nodes are whole multiples of a step that is a power of two: the same numbers however summed.
        self.exact_nodes = float(np.log2(h)).is_integer()
        self._wide_grid: np.ndarray | None = None   # the widest pad's lattice at the current turn

    def run(self) -> list[Windows]:
        """Per pad: its Windows (K, R) on this plane group."""
        k = self.k
        out = [Windows(np.full((k, len(c)), np.inf), np.zeros((k, len(c))), np.zeros((k, len(c))))
               for c in self.columns]
        peak_seen = [np.zeros(k, dtype=bool) for _ in self.pads]   # the sample's peak passed at some rotation
        settled = [np.zeros(k, dtype=bool) for _ in self.pads]     # passed with the full margin
        full = self.radii[-1] if len(self.radii) else 0.0
        for turn in self.turns:
            self._wide_grid = None
            for p, pad in enumerate(self.pads):
                column = self.columns[p].get(turn.degrees)
                rows = np.flatnonzero(~settled[p])
                if column is None or len(rows) == 0:
                    continue
                result = self._pad_at(turn, p, ~peak_seen[p][rows], rows)
                peak_seen[p][rows] |= result.peak <= pad.planned_depth_mm + TOL_MM
                out[p].peak[rows, column] = result.peak
                out[p].coverage[rows, column] = result.coverage
                out[p].margin[rows, column] = result.margin
                if self.settle[p] is not None:
                    settled[p][rows] |= ((result.peak <= pad.planned_depth_mm + TOL_MM) & (result.margin >= full)
                                         & (safe_coverage(result.coverage, self.settle[p]) >= pad.min_coverage - 1e-9))
        return out

    def _pad_at(self, turn: _Turn, p: int, open_peaks: np.ndarray, rows: np.ndarray) -> Windows:
        """Pad p at one turn, per sample ``rows`` (K,): the full windows, or only whether the samples
        whose peak is still open (``open_peaks``) are obstructed, where no window can pass."""
        pad, h = self.pads[p], self.h
        span = turn.lattice(self.reaches[p])
        u_all, v_all = (turn.u - span.u_lo) / h, (turn.v - span.v_lo) / h
        u, v = u_all[rows], v_all[rows]
        nw, nh = self.cells[p]
        need = (pad.min_coverage - 1e-9) * nw * nh
        if self.passing_only and turn.multiplicity(self.exact_nodes) * self.hits < need:
            # No window can pass, whatever the lattice holds: only a block of it is needed, made on
            # its own when small (the samples whose peak is still open), else cut from the whole.
            return _obstruction_only(lambda rows, cols: self._block(turn, p, span, rows, cols), span, u, v,
                                     self.cells[p], pad.planned_depth_mm, open_peaks)
        grid = self._lattice_of(turn, p, span)
        if self.passing_only and np.isfinite(grid).sum() < need:
            return _obstruction_only(lambda rows, cols: grid[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1], span,
                                     u, v, self.cells[p], pad.planned_depth_mm, open_peaks)
        return _plane_windows(grid, u_all, v_all, self.cells[p], self.shifts, pad, self.radii, self.need_shifts[p],
                              rows, self.floor)

    def _block(self, turn: _Turn, p: int, span: LatticeSpan, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Heights of nodes ``rows`` x ``cols`` (consecutive) of pad p's lattice at this turn."""
        if len(rows) * len(cols) < span.gu * span.gv / 2 and self._wide_grid is None:
            return _turned_lattice(self.padded, self.border, self.pmap, span.u_lo, span.v_lo, rows, cols,
                                   turn.c, turn.s, self.h)
        return self._lattice_of(turn, p, span)[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]

    def _lattice_of(self, turn: _Turn, p: int, span: LatticeSpan) -> np.ndarray:
        """Pad p's whole lattice at this turn: a block of the widest one, when its nodes are the
        same numbers (made on first need and kept for the turn's other pads)."""
        h = self.h
        wide = turn.lattice(self.wide)
        du, dv = self.wide[0] - self.reaches[p][0], self.wide[1] - self.reaches[p][1]
        if self.exact_nodes or (
                np.array_equal(span.u_lo + np.arange(span.gu) * h, wide.u_lo + np.arange(du, du + span.gu) * h)
                and np.array_equal(span.v_lo + np.arange(span.gv) * h, wide.v_lo + np.arange(dv, dv + span.gv) * h)):
            if self._wide_grid is None:
                self._wide_grid = _turned_lattice(self.padded, self.border, self.pmap, wide.u_lo, wide.v_lo,
                                                  np.arange(wide.gu), np.arange(wide.gv), turn.c, turn.s, h)
            return self._wide_grid[du:du + span.gu, dv:dv + span.gv]
        # A step h that is no binary fraction rounds the nodes differently.
        return _turned_lattice(self.padded, self.border, self.pmap, span.u_lo, span.v_lo, np.arange(span.gu),
                               np.arange(span.gv), turn.c, turn.s, h)


def _base_nodes(u: np.ndarray, v: np.ndarray, nw: int, nh: int) -> np.ndarray:
    """(K, 2) first node of the nw x nh window centred on each sample at lattice coordinates u, v."""
    return np.column_stack([np.rint(u - (nw - 1) / 2.0), np.rint(v - (nh - 1) / 2.0)]).astype(np.int64)


def _obstruction_only(block, span: LatticeSpan, u: np.ndarray, v: np.ndarray, footprint, dp: float,
                      todo: np.ndarray) -> Windows:
    """``_plane_windows`` on a lattice ``span`` where no window can pass, for ``plan``: per sample (K,)
    a peak that passes (-inf) or not (+inf), measured for the samples ``todo`` (K,) bool only (+inf
    for the others); coverage and margin 0. ``block(rows, cols)`` gives the heights of those lattice
    nodes. A window's peak passes when none of its cells stands higher than d_p: the cells that do
    are few, and often none."""
    nw, nh = footprint
    k = len(u)
    peak = np.full(k, np.inf)
    rows = np.flatnonzero(todo)
    if len(rows):
        base = _base_nodes(u[rows], v[rows], nw, nh)
        np.clip(base[:, 0], 0, span.gu - nw, out=base[:, 0])
        np.clip(base[:, 1], 0, span.gv - nh, out=base[:, 1])
        lo = base.min(axis=0)
        hi = base.max(axis=0)
        above = block(np.arange(lo[0], hi[0] + nw), np.arange(lo[1], hi[1] + nh)) > dp + TOL_MM
        if above.any():
            blocked = window_max(above, nw, nh)[base[:, 0] - lo[0], base[:, 1] - lo[1]]
        else:
            blocked = np.zeros(len(rows), dtype=bool)
        peak[rows] = np.where(blocked, np.inf, -np.inf)
    return Windows(peak, np.zeros(k), np.zeros(k))


def _plane_windows(grid: np.ndarray, u: np.ndarray, v: np.ndarray, footprint, shifts: np.ndarray, pad: FoamPad,
                   radii: np.ndarray, need_shift: float, rows: np.ndarray, floor: float | None = None) -> Windows:
    """Per sample ``rows`` (K,) of those at lattice coordinates u, v (in nodes) of ``grid``: peak
    (mm), coverage and margin (mm) of the pad's nw x nh window, shifted by ``shifts`` (S, 2) nodes
    for the margin (first row: unshifted). Shifted windows are counted only where the unshifted one
    passes. The peaks of every sample set the counting levels (``levels``), so which samples are
    measured changes no count. ``floor``: on a lattice cut short, CutTooShallow when a counted
    window peaks lower."""
    nw, nh = footprint
    dp = pad.planned_depth_mm
    base = _base_nodes(u, v, nw, nh)
    peaks_map = window_max(grid, nw, nh)
    starts = base[:, None, :] + shifts[None]
    np.clip(starts[..., 0], 0, peaks_map.shape[0] - 1, out=starts[..., 0])
    np.clip(starts[..., 1], 0, peaks_map.shape[1] - 1, out=starts[..., 1])
    peaks = peaks_map[starts[..., 0], starts[..., 1]]                       # (all samples, S)
    live = np.isfinite(peaks) & (peaks <= dp + TOL_MM)
    level = np.zeros(peaks.shape)
    level[live] = levels(peaks[live])
    peaks, live, level, starts = peaks[rows], live[rows], level[rows], starts[rows]
    if floor is not None and np.any(live & (peaks < floor)):
        raise CutTooShallow
    k = len(rows)
    candidates = live & live[:, :1]
    counter = CoverageCounter(grid, nw, nh, dp, int(np.abs(shifts).max()))
    coverage = np.zeros(peaks.shape)
    centre = np.flatnonzero(live[:, 0])
    coverage[centre, 0] = counter.coverage(starts[centre, 0], level[centre, 0])
    passing = live[:, 0] & (coverage[:, 0] >= pad.min_coverage - 1e-9)
    shifted = candidates & passing[:, None]
    shifted[:, 0] = False
    reached = np.zeros(peaks.shape, dtype=bool)
    reached[shifted] = counter.reaches(starts[shifted], level[shifted], need_shift)
    shifted_ok = (peaks[:, 1:] <= dp + TOL_MM) & reached[:, 1:]
    return Windows(peaks[:, 0], coverage[:, 0], margins(shifted_ok.reshape(k, len(radii), 8).all(axis=2), radii))
