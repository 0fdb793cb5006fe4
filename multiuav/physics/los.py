"""The uniform-grid index of building boxes and the exact line-of-sight walk (MODEL.md §2).

:class:`GridIndex` registers axis-aligned boxes ``[x0, x1] × [y0, y1] × [0, height]`` in the
cells of a uniform grid (CSR layout). :meth:`GridIndex.clear` decides line of sight for millions
of segments at once: each segment is tested only against the boxes registered in the cells it
visits (:class:`_CellWalk`), with the exact slab test of MODEL.md §2.

It works on checked arrays: :class:`~multiuav.physics.city.City` validates its inputs and owns
one index. Pure numpy.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

__all__ = ["GridIndex"]

# Tolerances of the grid index, in index-cell units. Cell walking names the cell just past each
# grid-line crossing (a point offset by _WALK_EPS along the direction of travel), and boxes
# register in every cell within _REGISTER_EPS of their footprint. Together these make the
# candidates a superset of the boxes the segment really overlaps, whatever the rounding of
# crossings near grid lines and vertices: a cell the offset skips is visited only within
# _WALK_EPS of a grid line, and every box overlapping the segment there is registered across
# that line too.
_WALK_EPS = 1e-9
_REGISTER_EPS = 1e-8
# A segment only needs the part below the tallest roof; this slack (metres) keeps the clipped
# part from losing a rounding-sized piece at that height.
_ROOF_SLACK_M = 1e-6

# Work sizes that bound memory: segments per batch, (segment, cell) pairs and
# (segment, box) pairs per chunk. About 2 MiB per float64 array of a chunk, so the temporaries
# of one chunk stay in cache, which is what makes the vectorised passes fast.
_SEGMENT_BATCH = 1 << 14
_CELL_PAIR_BUDGET = 1 << 16
_BOX_PAIR_BUDGET = 1 << 16


class GridIndex:
    """Building boxes registered in the cells of a uniform grid, and line of sight over them.

    Args:
        boxes: float64 array (M, 5), columns ``x0, y0, x1, y1, height`` (m), already checked
            (finite, x1 > x0, y1 > y0, height >= 0); M may be 0.
        cell_m: side of the square cells (m), > 0. None: ``sqrt(extent area / M)`` over the
            boxes' bounding rectangle, one cell per box on average, which balances cells walked
            against boxes tested per cell.
        origin_xy_m: (x, y) of the grid's lower-left corner (m), at or below-left of every box.
            None: the lower-left corner of the boxes' bounding rectangle.

    The layout is CSR: cell c = row·nx + col holds the entries
    ``_cell_start[c] : _cell_start[c] + _cell_count[c]``; entry arrays are box columns copied in
    cell order, so a cell's boxes are read contiguously.
    """

    __slots__ = (
        "_cell_count",
        "_cell_start",
        "_cell_top_m",
        "_entry_h",
        "_entry_x0",
        "_entry_x1",
        "_entry_y0",
        "_entry_y1",
        "_max_height_m",
        "_max_per_cell",
        "cell_m",
        "n_boxes",
        "nx",
        "ny",
        "origin_x_m",
        "origin_y_m",
    )

    def __init__(
        self,
        boxes: np.ndarray,
        cell_m: float | None = None,
        origin_xy_m: tuple[float, float] | None = None,
    ) -> None:
        self.n_boxes = len(boxes)
        if len(boxes) == 0:
            self.cell_m, self.nx, self.ny = 0.0, 0, 0
            self.origin_x_m = self.origin_y_m = 0.0
            self._cell_start = self._cell_count = np.zeros(0, np.int64)
            self._entry_x0 = self._entry_y0 = self._entry_x1 = self._entry_y1 = np.zeros(0)
            self._entry_h = np.zeros(0)
            self._max_per_cell = 0
            self._cell_top_m = np.zeros(0)
            self._max_height_m = 0.0
            return
        x0, y0, x1, y1, height = boxes.T
        if origin_xy_m is None:
            origin_x_m, origin_y_m = float(x0.min()), float(y0.min())
        else:
            origin_x_m, origin_y_m = origin_xy_m
        span_x_m = float(x1.max()) - origin_x_m
        span_y_m = float(y1.max()) - origin_y_m
        if cell_m is None:
            cell_m = math.sqrt(span_x_m * span_y_m / len(boxes))
        nx = max(1, math.ceil(span_x_m / cell_m))
        ny = max(1, math.ceil(span_y_m / cell_m))

        def cell_range(lo_m: np.ndarray, hi_m: np.ndarray, origin_m: float, n: int):
            first = np.floor((lo_m - origin_m) / cell_m - _REGISTER_EPS).astype(np.int64)
            last = np.floor((hi_m - origin_m) / cell_m + _REGISTER_EPS).astype(np.int64)
            return np.clip(first, 0, n - 1), np.clip(last, 0, n - 1)

        col0, col1 = cell_range(x0, x1, origin_x_m, nx)
        row0, row1 = cell_range(y0, y1, origin_y_m, ny)
        n_cols = col1 - col0 + 1
        n_cells = n_cols * (row1 - row0 + 1)
        # One registration per (box, cell) under the box's footprint, enumerated row-major.
        box = np.repeat(np.arange(len(boxes)), n_cells)
        k = np.arange(len(box)) - np.repeat(np.cumsum(n_cells) - n_cells, n_cells)
        cell = (row0[box] + k // n_cols[box]) * nx + col0[box] + k % n_cols[box]
        count = np.bincount(cell, minlength=nx * ny)
        # Tallest roof per cell, so that walks can skip cells they pass above.
        cell_top_m = np.full(nx * ny, -np.inf)
        np.maximum.at(cell_top_m, cell, height[box])
        box = box[np.argsort(cell, kind="stable")]

        self.cell_m = float(cell_m)
        self.nx, self.ny = nx, ny
        self.origin_x_m, self.origin_y_m = origin_x_m, origin_y_m
        self._cell_count = count
        self._cell_start = np.cumsum(count) - count
        self._entry_x0, self._entry_y0 = x0[box], y0[box]
        self._entry_x1, self._entry_y1 = x1[box], y1[box]
        self._entry_h = height[box]
        self._max_per_cell = int(count.max())
        self._cell_top_m = cell_top_m
        self._max_height_m = float(height.max())

    # ----------------------------------------------------------------------------------------
    # queries

    def heights_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Tallest box whose closed footprint holds each ground point (m), 0 elsewhere.

        Args:
            x, y: float64 arrays (N,) of point coordinates (m).

        Returns:
            float64 array (N,).
        """
        height = np.zeros(x.shape)
        if self.n_boxes == 0 or x.size == 0:
            return height
        u = (x - self.origin_x_m) / self.cell_m
        v = (y - self.origin_y_m) / self.cell_m
        inside = (u >= 0) & (u <= self.nx) & (v >= 0) & (v <= self.ny)
        point = np.flatnonzero(inside)
        cell = _grid_index(v[point], self.ny) * self.nx + _grid_index(u[point], self.nx)
        point, entry = self._expand_cells(point, cell)
        px, py = x[point], y[point]
        holds = (
            (self._entry_x0[entry] <= px)
            & (px <= self._entry_x1[entry])
            & (self._entry_y0[entry] <= py)
            & (py <= self._entry_y1[entry])
        )
        np.maximum.at(height, point[holds], self._entry_h[entry[holds]])
        return height

    def clear(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Line of sight of segments (MODEL.md §2), the rule of
        :meth:`~multiuav.physics.city.City.los`.

        Args:
            starts, ends: finite float64 arrays (N, 3), points (x, y, z) in metres.

        Returns:
            bool array (N,): True iff the closed segment crosses no box. Work is done in
            fixed-size chunks, so memory stays bounded whatever N.
        """
        clear = np.ones(starts.shape[0], dtype=bool)
        if self.n_boxes:
            for lo in range(0, starts.shape[0], _SEGMENT_BATCH):
                hi = lo + _SEGMENT_BATCH
                self._los_batch(starts[lo:hi], ends[lo:hi], clear[lo:hi])
        return clear

    # ----------------------------------------------------------------------------------------
    # internals

    def _expand_cells(self, owner: np.ndarray, cell: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(owner, cell) pairs → (owner, index entry) pairs, one per box registered in the
        cell. Returns int arrays (P,), (P,)."""
        count = self._cell_count[cell]
        start = self._cell_start[cell]
        if self._max_per_cell <= 1:
            # The usual gridded city: at most one box per cell, no expansion needed.
            occupied = count > 0
            return owner[occupied], start[occupied]
        total = int(count.sum())
        owner = np.repeat(owner, count)
        entry = np.arange(total) + np.repeat(start - (np.cumsum(count) - count), count)
        return owner, entry


    def _los_batch(self, starts: np.ndarray, ends: np.ndarray, clear: np.ndarray) -> None:
        """Line of sight of one batch of segments (starts, ends: (B, 3), m): sets ``clear``
        (B,) bool to False in place where a box blocks."""
        sx, sy, sz = starts.T
        dx, dy, dz = (ends - starts).T

        # Parameter range that can meet a box: z(t) below the tallest roof, and (x, y) inside
        # the index grid (padded by a rounding margin).
        roof_m = self._max_height_m + _ROOF_SLACK_M
        with np.errstate(divide="ignore", invalid="ignore"):
            t_roof = (roof_m - sz) / dz
        level_above = (dz == 0) & (sz >= roof_m)
        t_lo = np.where(dz < 0, t_roof, 0.0)
        t_hi = np.where(dz > 0, t_roof, np.where(level_above, -np.inf, 1.0))
        # Grid coordinates: index cells are unit squares.
        us = (sx - self.origin_x_m) / self.cell_m
        vs = (sy - self.origin_y_m) / self.cell_m
        du = dx / self.cell_m
        dv = dy / self.cell_m
        for s, d, n in ((us, du, self.nx), (vs, dv, self.ny)):
            lo, hi = _slab_interval(s, d, -_WALK_EPS, n + _WALK_EPS)
            t_lo = np.maximum(t_lo, lo)
            t_hi = np.minimum(t_hi, hi)
        t_lo = np.maximum(t_lo, 0.0)
        t_hi = np.minimum(t_hi, 1.0)
        active = np.flatnonzero(t_lo < t_hi)
        if active.size == 0:
            return

        walk = _CellWalk(
            us[active],
            vs[active],
            sz[active],
            du[active],
            dv[active],
            dz[active],
            t_lo[active],
            t_hi[active],
            self.nx,
            self.ny,
        )
        segments = (sx[active], sy[active], sz[active], dx[active], dy[active], dz[active])
        blocked = np.zeros(active.size, dtype=bool)
        for first, last in _budget_slices(walk.n_cells, _CELL_PAIR_BUDGET):
            seg, cell = walk.cells(first, last, self._cell_top_m)
            seg, entry = self._expand_cells(seg, cell)
            for lo in range(0, seg.size, _BOX_PAIR_BUDGET):
                s = seg[lo : lo + _BOX_PAIR_BUDGET]
                e = entry[lo : lo + _BOX_PAIR_BUDGET]
                hits = _slab_blocks(
                    *(column[s] for column in segments),
                    self._entry_x0[e],
                    self._entry_y0[e],
                    self._entry_x1[e],
                    self._entry_y1[e],
                    self._entry_h[e],
                )
                blocked[s[hits]] = True
        clear[active[blocked]] = False


class _CellWalk:
    """The index cells that 2-D segments visit low enough to hit a box there.

    Works in grid units (index cells are unit squares). Segment i is
    ``(u, v, z) = (us, vs, sz) + t·(du, dv, dz)`` for t in [t_lo, t_hi], already clipped to the
    grid and to the tallest roof. Its cells are its start cell, the cell entered at each crossing
    of a vertical grid line and the cell entered at each crossing of a horizontal grid line. Each
    is computed on its own from the crossing's number m, so no sorting along the segment is
    needed and a segment's n_cells = 1 + n_u + n_v candidates can be laid out with np.repeat.

    A segment stays in a cell for at most τ = min(1/|du|, 1/|dv|) after entering it, so over
    that window z cannot drop below a bound computed per crossing; cells whose tallest box is
    below that bound are dropped before any box is tested. In a city of mostly low buildings
    this removes most candidates.
    """

    def __init__(self, us, vs, sz, du, dv, dz, t_lo, t_hi, nx: int, ny: int) -> None:
        self.nx, self.ny = nx, ny
        su, sv = np.sign(du), np.sign(dv)
        # Cells of the points just inside each end, so that an end lying on a grid line counts
        # the cell the segment goes on into, not the one it leaves.
        self.col0 = _grid_index(us + t_lo * du + _WALK_EPS * su, nx)
        self.row0 = _grid_index(vs + t_lo * dv + _WALK_EPS * sv, ny)
        col1 = _grid_index(us + t_hi * du - _WALK_EPS * su, nx)
        row1 = _grid_index(vs + t_hi * dv - _WALK_EPS * sv, ny)
        self.su, self.sv = su.astype(np.int64), sv.astype(np.int64)
        self.n_u = np.maximum(self.su * (col1 - self.col0), 0)
        self.n_v = np.maximum(self.sv * (row1 - self.row0), 0)
        self.n_cells = 1 + self.n_u + self.n_v

        with np.errstate(divide="ignore", invalid="ignore"):
            t_per_col = np.where(du != 0, 1.0 / np.abs(du), 0.0)
            t_per_row = np.where(dv != 0, 1.0 / np.abs(dv), 0.0)
        # The m-th vertical crossing (m = 1..n_u) enters column col0 + su·m through the line
        # u = col0 + su·m + (su < 0) at t = t_at_u + m·t_per_col; horizontal ones alike.
        t_at_u = (self.col0 + (su < 0) - us) * su * t_per_col
        t_at_v = (self.row0 + (sv < 0) - vs) * sv * t_per_row
        # The coordinate across the line there, nudged along the travel direction to name the
        # cell entered.
        self.v_at_u = vs + t_at_u * dv + _WALK_EPS * sv
        self.v_step = t_per_col * dv
        self.u_at_v = us + t_at_v * du + _WALK_EPS * su
        self.u_step = t_per_row * du
        # Lowest z within a cell: over [t_entry - pad, t_entry + τ + pad]. The pad covers the
        # rounding of t_entry and the nudges above (a nudged cell is entered up to
        # _WALK_EPS·t_per_* later), generously.
        dwell = np.where(
            (du != 0) & (dv != 0), np.minimum(t_per_col, t_per_row), t_per_col + t_per_row
        )
        pad = 1e-6 * (t_per_col + t_per_row)
        z_drop = np.minimum(-dz * pad, dz * (dwell + pad))
        self.z_low_u = sz + dz * t_at_u + z_drop
        self.z_step_u = dz * t_per_col
        self.z_low_v = sz + dz * t_at_v + z_drop
        self.z_step_v = dz * t_per_row
        # The start cell is entered at t_lo; a segment that does not move in (u, v) stays in it.
        t_leave = np.where((du != 0) | (dv != 0), np.minimum(t_lo + dwell + pad, t_hi), t_hi)
        self.z_low_start = sz + np.minimum(dz * (t_lo - pad), dz * t_leave)

    def cells(self, first: int, last: int, cell_top_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(segment, cell id) candidates of segments first..last-1, int arrays (P,); the cell
        id is row·nx + col. ``cell_top_m`` (nx·ny,) is the tallest box registered per cell
        (-inf if none); cells the segment passes above it are left out."""
        nx, ny = self.nx, self.ny
        seg = np.arange(first, last)
        cell = self.row0[seg] * nx + self.col0[seg]
        keep = self.z_low_start[seg] < cell_top_m[cell]
        parts_seg, parts_cell = [seg[keep]], [cell[keep]]
        # Crossings of vertical grid lines: the column steps, the row follows the segment.
        k, m = _expand_crossings(seg, self.n_u[first:last])
        col = self.col0[k] + self.su[k] * m
        row = _grid_index(self.v_at_u[k] + m * self.v_step[k], ny)
        cell = row * nx + col
        keep = self.z_low_u[k] + m * self.z_step_u[k] < cell_top_m[cell]
        parts_seg.append(k[keep])
        parts_cell.append(cell[keep])
        # Crossings of horizontal grid lines: the row steps, the column follows.
        k, m = _expand_crossings(seg, self.n_v[first:last])
        row = self.row0[k] + self.sv[k] * m
        col = _grid_index(self.u_at_v[k] + m * self.u_step[k], nx)
        cell = row * nx + col
        keep = self.z_low_v[k] + m * self.z_step_v[k] < cell_top_m[cell]
        parts_seg.append(k[keep])
        parts_cell.append(cell[keep])
        return np.concatenate(parts_seg), np.concatenate(parts_cell)


def _expand_crossings(seg: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For items ``seg`` (N,) with ``counts`` (N,) crossings each: the item of every crossing
    and its number m = 1..count, int arrays (sum(counts),)."""
    item = np.repeat(seg, counts)
    m = np.arange(1, item.size + 1) - np.repeat(np.cumsum(counts) - counts, counts)
    return item, m


def _grid_index(coordinate: np.ndarray, n: int) -> np.ndarray:
    """Index of the unit cell holding ``coordinate`` (grid units), clamped to [0, n - 1]."""
    return np.clip(np.floor(coordinate), 0, n - 1).astype(np.int64)


def _slab_interval(
    s: np.ndarray, d: np.ndarray, lo: float, hi: float
) -> tuple[np.ndarray, np.ndarray]:
    """Parameter interval where ``s + t·d`` lies in [lo, hi] (arrays (N,)); for d = 0 it is
    (-inf, inf) when s is inside, else empty (+inf, -inf)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = (lo - s) / d
        t1 = (hi - s) / d
    inside = (s >= lo) & (s <= hi)
    moving = d != 0
    t_min = np.where(moving, np.minimum(t0, t1), np.where(inside, -np.inf, np.inf))
    t_max = np.where(moving, np.maximum(t0, t1), np.where(inside, np.inf, -np.inf))
    return t_min, t_max


def _slab_blocks(sx, sy, sz, dx, dy, dz, x0, y0, x1, y1, height) -> np.ndarray:
    """Exact slab test of MODEL.md §2 for (segment, box) pairs, all arrays (P,): does the box
    ``[x0, x1] × [y0, y1] × [0, height]`` block the segment ``(sx, sy, sz) + t·(dx, dy, dz)``,
    t ∈ [0, 1]?

    Axis-parallel segments rely on IEEE arithmetic: with dx = 0 the x slab is (-inf, inf) when
    x0 < sx < x1, empty (both bounds +inf, or both -inf) when sx is outside, and NaN when sx
    lies on a wall, which makes every comparison below False: grazing a wall does not block.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        tx0 = (x0 - sx) / dx
        tx1 = (x1 - sx) / dx
        ty0 = (y0 - sy) / dy
        ty1 = (y1 - sy) / dy
        t_in = np.maximum(np.maximum(np.minimum(tx0, tx1), np.minimum(ty0, ty1)), 0.0)
        t_out = np.minimum(np.minimum(np.maximum(tx0, tx1), np.maximum(ty0, ty1)), 1.0)
        # z is linear in t, so its minimum over [t_in, t_out] is at one end.
        z_low = sz + np.minimum(dz * t_in, dz * t_out)
    return (t_in < t_out) & (z_low < height)


def _budget_slices(counts: np.ndarray, budget: int) -> Iterator[tuple[int, int]]:
    """Split items with work ``counts`` (N,) into consecutive slices [lo, hi) of total work at
    most ``budget`` (a single item above the budget gets a slice of its own)."""
    total = np.cumsum(counts)
    lo = 0
    n = len(counts)
    while lo < n:
        done = total[lo - 1] if lo else 0
        hi = int(np.searchsorted(total, done + budget, side="right"))
        hi = max(hi, lo + 1)
        yield lo, hi
        lo = hi
