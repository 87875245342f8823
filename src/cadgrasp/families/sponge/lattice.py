"""Lattice kernels of the foam-pad test, shared by the plane-face and the curved-face paths.

A pad's footprint on a lattice of step h is a window of nw x nh nodes (``cells``); its peak is the
window's highest height, its coverage the share of nodes within d_p below the peak. Here: window
maxima by doubling running maxima, covered-node counts by summed-area tables per peak level (or
cell by cell for a level of few windows), pass-or-fail decisions bounded by the counts at a few
bracket thresholds, the shift rings of the positional margin, and how far a lattice count can
overstate the coverage.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cadgrasp.families.sponge.spec import FoamPad

TOL_MM = 1e-3             # float32 ray noise on plane heights is ~1e-4 mm
_LEVEL_MM = 1e-3          # peaks are rounded up to this before counting covered cells
_MAX_LEVELS = 64          # beyond this many peak levels on one lattice, levels are coarsened (rounded up)
_DIRECT_CELLS = 1 << 21  # cells of the windows counted directly at once (memory)
_BRACKETS = 5             # thresholds at which ``CoverageCounter.reaches`` bounds the windows' counts
#: The eight shift directions of the margin test, unit vectors along the pad's edges and diagonals.
DIRECTIONS = np.array([(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)], dtype=float)
DIRECTIONS /= np.linalg.norm(DIRECTIONS, axis=1, keepdims=True)


@dataclass
class Windows:
    """Per sample (K,) or per sample and rotation (K, R) of one pad: its peak (mm, +inf where
    something stands above d_p when only obstruction is measured), covered share (the lattice
    count) and margin (mm; measured where the unshifted pad passes, else 0; -1 = not measured)."""

    peak: np.ndarray
    coverage: np.ndarray
    margin: np.ndarray


def cells(pad: FoamPad, h: float) -> tuple[int, int]:
    """Nodes (nw, nh) of the pad's footprint along its width and height on a lattice of step h mm."""
    return max(1, int(round(pad.width_mm / h))), max(1, int(round(pad.height_mm / h)))


def shift_rings(h: float, cap_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Shift radii (R,) mm = h, 2h, ... <= cap, and their node shifts (R, 8, 2) along the pad's axes."""
    radii = h * np.arange(1, int(np.floor(cap_mm / h + 1e-9)) + 1)
    return radii, np.rint(radii[:, None, None] * DIRECTIONS[None] / h).astype(np.int64)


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


def levels(peaks: np.ndarray) -> np.ndarray:
    """Peak levels for counting, never below the peak (a higher level counts fewer cells: conservative)."""
    steps = np.ceil(peaks / _LEVEL_MM - 1e-6)
    level = steps * _LEVEL_MM
    # Levels are whole steps: fewer than _MAX_LEVELS steps from the lowest to the highest cannot
    # make more than _MAX_LEVELS distinct levels.
    if len(level) and steps.max() - steps.min() >= _MAX_LEVELS and len(np.unique(level)) > _MAX_LEVELS:
        step = max(_LEVEL_MM, float(np.ptp(level)) / _MAX_LEVELS)
        level = np.ceil(level / step - 1e-9) * step
    return level


class CoverageCounter:
    """Covered cells of nw x nh windows of one lattice of heights, at given peak levels: a cell is
    covered at level L when its height is >= L - d_p. One summed-area table per distinct covered
    set, over the block of the lattice that the windows asked for span, widened by ``spread`` nodes
    (the shifted windows asked for next lie there); a later window outside it makes the table again,
    larger. Levels that differ only by float noise (a plane's heights are ray hits in float32) leave
    the same cells covered, so they share one table: a threshold's covered set is that of the
    lowest height at or above it."""

    def __init__(self, heights: np.ndarray, nw: int, nh: int, dp: float, spread: int):
        self.heights, self.nw, self.nh, self.dp, self.spread = heights, nw, nh, dp, spread
        self.tables: dict = {}
        #: (floor, per window start its lowest height at or above floor (+inf: none), the table of
        #: those heights): the heights below floor count as misses.
        self._lowest: tuple | None = None

    def coverage(self, starts: np.ndarray, level: np.ndarray) -> np.ndarray:
        """(K,) share of covered cells of the windows starting at ``starts`` (K, 2), at ``level`` (K,).

        A window none of whose hits lies below its threshold covers exactly its hits: one table of
        the lattice's hits serves every such window, at any level; the others are counted level
        by level."""
        out = np.zeros(len(starts))
        if len(starts) == 0:
            return out
        every_hit, hits_share = self._hits_shares(starts, level - self.dp - TOL_MM)
        out[every_hit] = hits_share[every_hit]
        rest = np.flatnonzero(~every_hit)
        if len(rest):
            out[rest] = self._by_level(starts[rest], level[rest])
        return out

    def reaches(self, starts: np.ndarray, level: np.ndarray, need: float) -> np.ndarray:
        """(K,) bool: ``coverage(starts, level) >= need - 1e-9``, for a caller that reads nothing
        else of these windows (the shifted windows of the margin test). The covered count falls as
        the threshold rises, so counts at a few thresholds around a window's own bound its count
        from both sides; only the windows those bounds leave undecided are counted exactly."""
        ok = np.zeros(len(starts), dtype=bool)
        if len(starts) == 0:
            return ok
        threshold = level - self.dp - TOL_MM
        every_hit, hits_share = self._hits_shares(starts, threshold)
        # Every hit at or above the lowest threshold: the count at any threshold is at most that.
        ok = hits_share >= need - 1e-9
        open_ = np.flatnonzero(~every_hit & ok)
        if len(open_):
            ok[open_] = self._bracketed(starts[open_], level[open_], threshold[open_], need)
        return ok

    def _hits_shares(self, starts: np.ndarray, threshold: np.ndarray):
        """Per window (K,): whether none of its hits lies below its ``threshold`` (K,) (its covered
        cells are then exactly its hits), and its share of hits at or above the lowest threshold."""
        floor = float(threshold.min())
        if self._lowest is None or self._lowest[0] > floor:
            # Hits below every threshold asked for are never covered: they count as misses.
            hits = self.heights >= floor
            low = _float32_below(np.where(hits, self.heights, np.inf))
            self._lowest = (floor, -window_max(np.negative(low, out=low), self.nw, self.nh), _summed(hits))
        _, lowest, table = self._lowest
        return lowest[starts[:, 0], starts[:, 1]] >= threshold, self._counts(table, starts, 0, 0)

    def _bracketed(self, starts: np.ndarray, level: np.ndarray, threshold: np.ndarray, need: float) -> np.ndarray:
        """``reaches`` of windows some of whose hits lie below their threshold: shares at up to
        _BRACKETS thresholds (window-weighted quantiles of theirs) over the block the windows
        span; a window's share lies between those at the nearest bracket thresholds above and
        below its own (exact at its own), and the windows left between them are counted exactly."""
        nw, nh = self.nw, self.nh
        i0, j0 = starts.min(axis=0)
        block = self.heights[i0:starts[:, 0].max() + nw, j0:starts[:, 1].max() + nh]
        ordered = np.sort(threshold)
        brackets = np.unique(ordered[np.linspace(0, len(ordered) - 1, _BRACKETS).astype(np.int64)])
        shares = np.stack([self._counts(_summed(block >= b), starts, i0, j0) for b in brackets])   # (B, K)
        above = np.searchsorted(brackets, threshold, side="left")     # first bracket >= the threshold
        below = np.searchsorted(brackets, threshold, side="right") - 1  # last bracket <= it
        columns = np.arange(len(starts))
        low = np.where(above < len(brackets), shares[np.minimum(above, len(brackets) - 1), columns], 0.0)
        high = np.where(below >= 0, shares[np.maximum(below, 0), columns], np.inf)
        ok = low >= need - 1e-9
        open_ = np.flatnonzero(~ok & (high >= need - 1e-9))
        if len(open_):
            ok[open_] = self._by_level(starts[open_], level[open_]) >= need - 1e-9
        return ok

    def _counts(self, table: np.ndarray, starts: np.ndarray, i0: int, j0: int) -> np.ndarray:
        """Covered shares of the windows at ``starts`` from a summed-area ``table`` whose first
        cell is lattice node (i0, j0)."""
        nw, nh = self.nw, self.nh
        a, b = starts[:, 0] - i0, starts[:, 1] - j0
        return (table[a + nw, b + nh] - table[a, b + nh] - table[a + nw, b] + table[a, b]) / float(nw * nh)

    def _by_level(self, starts: np.ndarray, level: np.ndarray) -> np.ndarray:
        out = np.zeros(len(starts))
        values, inverse = np.unique(level, return_inverse=True)
        # Only the cells of these windows decide which levels cover alike.
        block = self.heights[starts[:, 0].min():starts[:, 0].max() + self.nw, starts[:, 1].min():starts[:, 1].max() + self.nh]
        keys = self._covering_heights(block, values - self.dp - TOL_MM)
        keys, inverse = np.unique(keys[inverse], return_inverse=True)
        order = np.argsort(inverse, kind="stable")
        bounds = np.searchsorted(inverse[order], np.arange(len(keys) + 1))
        nw, nh = self.nw, self.nh
        direct = []   # (rows, key) of the levels whose few windows cost less to count cell by cell
        for key, lo, hi in zip(keys, bounds[:-1], bounds[1:]):
            rows = order[lo:hi]
            i, j = starts[rows, 0], starts[rows, 1]
            area = (np.ptp(i) + nw + 2 * self.spread) * (np.ptp(j) + nh + 2 * self.spread)
            if float(key) not in self.tables and len(rows) * nw * nh < area:
                direct.append((rows, key))
                continue
            i0, j0, table = self._table(float(key), i.min(), j.min(), i.max() + nw, j.max() + nh)
            out[rows] = self._counts(table, starts[rows], i0, j0)
        if direct:
            rows = np.concatenate([r for r, _ in direct])
            keys = np.concatenate([np.full(len(r), k) for r, k in direct])
            out[rows] = self._direct(starts[rows], keys)
        return out

    def _direct(self, starts: np.ndarray, keys: np.ndarray) -> np.ndarray:
        """(K,) covered shares of the windows at ``starts`` (K, 2), cell by cell: the cells at or
        above each window's ``keys`` (K,), the same counts a summed-area table gives."""
        windows = np.lib.stride_tricks.sliding_window_view(self.heights, (self.nw, self.nh))
        out = np.empty(len(starts))
        chunk = max(1, _DIRECT_CELLS // (self.nw * self.nh))
        for lo in range(0, len(starts), chunk):
            at = starts[lo:lo + chunk]
            covered = windows[at[:, 0], at[:, 1]] >= keys[lo:lo + chunk, None, None]
            out[lo:lo + chunk] = np.count_nonzero(covered, axis=(1, 2)) / float(self.nw * self.nh)
        return out

    @staticmethod
    def _covering_heights(heights: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
        """(T,) for increasing ``thresholds``: the lowest of ``heights`` at or above each (inf when
        none is); of those heights, the ones >= it are exactly the ones >= the threshold."""
        low, high = thresholds[0], thresholds[-1]
        between = heights[(heights >= low) & (heights < high)]
        above = heights[heights >= high]
        candidates = np.unique(np.concatenate([between, [above.min() if len(above) else np.inf]]))
        return candidates[np.minimum(np.searchsorted(candidates, thresholds, side="left"), len(candidates) - 1)]

    def _table(self, key: float, i0: int, j0: int, i1: int, j1: int):
        """The table of cells at or above height ``key`` covering rows i0:i1 and columns j0:j1."""
        if key in self.tables:
            block, table = self.tables[key]
            if block[0] <= i0 and block[1] <= j0 and block[2] >= i1 and block[3] >= j1:
                return block[0], block[1], table
            i0, j0, i1, j1 = min(i0, block[0]), min(j0, block[1]), max(i1, block[2]), max(j1, block[3])
        gu, gv = self.heights.shape
        i0, j0 = max(0, i0 - self.spread), max(0, j0 - self.spread)
        i1, j1 = min(gu, i1 + self.spread), min(gv, j1 + self.spread)
        table = _summed(self.heights[i0:i1, j0:j1] >= key)
        self.tables[key] = ((i0, j0, i1, j1), table)
        return i0, j0, table


def _float32_below(values: np.ndarray) -> np.ndarray:
    """``values`` (float64) as float32, each rounded down where float32 cannot hold it: a lower
    bound of each, so a window whose float32 minimum clears a threshold clears it in float64 too
    (and one that does not is counted level by level, exactly), at half the memory traffic."""
    low = values.astype(np.float32)
    over = np.flatnonzero(low.ravel() > values.ravel())
    low.ravel()[over] = np.nextafter(low.ravel()[over], np.float32(-np.inf))
    return low


def _summed(mask: np.ndarray) -> np.ndarray:
    """The summed-area table of a (m, n) bool lattice: (m + 1, n + 1) int32, zero first row and column."""
    table = np.zeros((mask.shape[0] + 1, mask.shape[1] + 1), dtype=np.int32)
    np.cumsum(mask, axis=0, dtype=np.int32, out=table[1:, 1:])
    np.cumsum(table[1:, 1:], axis=1, dtype=np.int32, out=table[1:, 1:])
    return table


def margins(ring_pass: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """ring_pass (K, R): every shift of ring r passes -> the margin (mm): radius of the last ring before
    the first failing one."""
    if ring_pass.shape[1] == 0:
        return np.zeros(len(ring_pass))
    leading = np.cumprod(ring_pass, axis=1).sum(axis=1)
    return np.concatenate([[0.0], radii])[leading]


def coverage_slack(pad: FoamPad, step: float) -> float:
    """How far a lattice count of covered cells can overstate the covered share: the footprint is
    placed to the nearest node and resampled to the nearest cell, and a face's edges may fall on
    nodes (both boundary rows count), so the covered region can gain up to one row of cells along
    each of the pad's axes: 1 / nw + 1 / nh."""
    nw, nh = cells(pad, step)
    return 1.0 / nw + 1.0 / nh


def safe_coverage(coverage: np.ndarray, slack: float) -> np.ndarray:
    """Coverage stated on the safe side: a footprint with every cell covered is exact; a partial one
    is reduced by the lattice's possible overstatement."""
    return np.where(coverage < 1.0, np.maximum(coverage - slack, 0.0), coverage)


def most_covered_share(pad: FoamPad, extent: np.ndarray, step: float) -> float:
    """An upper bound of the covered share any footprint of ``pad`` reaches, on a lattice of
    ``step`` mm, on a part whose box has sides ``extent`` (3,) mm. A covered node stands on a ray
    hit, which lies in the part's projection onto the pad's plane, inside the box's projection: a
    convex hexagon of area at most |(L2 L3, L1 L3, L1 L2)| and perimeter at most 2 (L1 + L2 + L3),
    which holds at most A / s^2 + P / (2 s) + 1 lattice nodes (Bokowski, Hadwiger and Wills); a
    footprint puts at most four of its nodes on one lattice node."""
    l1, l2, l3 = (float(x) for x in extent)
    area = float(np.linalg.norm([l2 * l3, l1 * l3, l1 * l2]))
    nodes = area / step ** 2 + (l1 + l2 + l3) / step + 1.0
    nw, nh = cells(pad, step)
    return 4.0 * nodes / (nw * nh)
