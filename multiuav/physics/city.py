"""Buildings and exact line of sight (MODEL.md §2).

A :class:`City` is a set of axis-aligned building boxes ``[x0, x1] × [y0, y1] × [0, height]``
in the global frame (metres, x east, y north, z up). It can be generated from the ITU-R P.1410
statistical parameters (:func:`generate_p1410_city`), built from user boxes, read from a CSV
file or from a height raster.

:meth:`City.los` decides line of sight for millions of DU–UAV segments at once: each segment is
tested only against the boxes registered in the cells of a uniform grid index that it visits, with
the exact slab test of MODEL.md §2. :func:`p1410_los_probability` is the ITU-R P.1410 closed
form, used to validate the generated cities.

Pure numpy: no gymnasium, pettingzoo or matplotlib here.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterator
from os import PathLike

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "P1410_PARAMETER_SETS",
    "City",
    "generate_p1410_city",
    "p1410_los_probability",
]

#: ITU-R P.1410 standard environments as (alpha, beta per km², gamma_m): built-up area ratio,
#: buildings per km², Rayleigh scale of building heights (MODEL.md §2).
P1410_PARAMETER_SETS: dict[str, tuple[float, float, float]] = {
    "suburban": (0.1, 750.0, 8.0),
    "urban": (0.3, 500.0, 15.0),
    "dense_urban": (0.5, 300.0, 20.0),
    "high_rise_urban": (0.5, 300.0, 50.0),
}

_CSV_COLUMNS = ("x", "y", "width", "depth", "height")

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
# Overlap of adjacent built raster cells, in raster cells (see City.from_height_raster).
_RASTER_SEAM = 1e-6

# Work sizes that bound memory: segments per batch, (segment, cell) pairs and
# (segment, box) pairs per chunk. About 2 MiB per float64 array of a chunk, so the temporaries
# of one chunk stay in cache, which is what makes the vectorised passes fast.
_SEGMENT_BATCH = 1 << 14
_CELL_PAIR_BUDGET = 1 << 16
_BOX_PAIR_BUDGET = 1 << 16


class City:
    """An immutable set of axis-aligned building boxes with a uniform-grid spatial index.

    Args:
        boxes_m: array-like of shape (M, 5), columns ``x0, y0, x1, y1, height_m`` in metres;
            the building is ``[x0, x1] × [y0, y1] × [0, height_m]``. Boxes may overlap.
        index_cell_m: side of the square index cells (m). Default ``sqrt(extent area / M)`` over
            the boxes' bounding rectangle: one cell per building on average, which balances
            cells walked against boxes tested per cell.
        index_origin_xy_m: (x, y) of the index grid's lower-left corner (m); must not lie above
            or right of any box. Default: the lower-left corner of the boxes' bounding rectangle.

    Prefer the constructors :meth:`from_boxes`, :meth:`from_csv`, :meth:`from_height_raster`,
    :meth:`empty` and :func:`generate_p1410_city`.
    """

    __slots__ = (
        "_boxes",
        "_cell_count",
        "_cell_m",
        "_cell_start",
        "_cell_top_m",
        "_entry_h",
        "_entry_x0",
        "_entry_x1",
        "_entry_y0",
        "_entry_y1",
        "_max_per_cell",
        "_nx",
        "_ny",
        "_origin_x_m",
        "_origin_y_m",
    )

    def __init__(
        self,
        boxes_m: ArrayLike,
        index_cell_m: float | None = None,
        index_origin_xy_m: tuple[float, float] | None = None,
    ) -> None:
        boxes = np.array(boxes_m, dtype=np.float64)
        if boxes.size == 0:
            boxes = boxes.reshape(0, 5)
        if boxes.ndim != 2 or boxes.shape[1] != 5:
            raise ValueError(
                f"boxes_m must have shape (M, 5) (x0, y0, x1, y1, height_m), got {boxes.shape}"
            )
        _check_boxes(boxes)
        boxes.setflags(write=False)
        self._boxes = boxes
        self._build_index(index_cell_m, index_origin_xy_m)

    # ----------------------------------------------------------------------------------------
    # constructors

    @classmethod
    def from_boxes(cls, xywdh_m: ArrayLike, index_cell_m: float | None = None) -> City:
        """City from rows ``x, y, width, depth, height`` (metres; x, y = the min corner).

        Args:
            xywdh_m: array-like of shape (M, 5). Widths (along x) and depths (along y) must be
                > 0, heights >= 0, all finite.
            index_cell_m: index cell side (m), see :class:`City`.

        Raises:
            ValueError: wrong shape, or the first bad row and value.
        """
        rows = np.array(xywdh_m, dtype=np.float64)
        if rows.size == 0:
            rows = rows.reshape(0, 5)
        if rows.ndim != 2 or rows.shape[1] != 5:
            raise ValueError(
                f"xywdh_m must have shape (M, 5) (x, y, width, depth, height), got {rows.shape}"
            )
        problem = _xywdh_problem(rows)
        if problem is not None:
            row, message = problem
            raise ValueError(f"xywdh_m row {row}: {message}")
        x, y, width, depth, height = rows.T
        return cls(np.column_stack([x, y, x + width, y + depth, height]), index_cell_m)

    @classmethod
    def from_csv(cls, path: str | PathLike[str], index_cell_m: float | None = None) -> City:
        """City from a CSV file with header ``x,y,width,depth,height`` (metres).

        Columns may come in any order; blank lines are skipped. A file with only the header
        gives a city without buildings.

        Raises:
            ValueError: naming the file and line of a bad header, a bad row or a bad value.
        """
        try:
            return cls._from_csv(path, index_cell_m)
        except UnicodeDecodeError as exc:
            raise ValueError(f"{path}: not a UTF-8 text CSV file ({exc})") from None

    @classmethod
    def _from_csv(cls, path: str | PathLike[str], index_cell_m: float | None) -> City:
        rows: list[list[float]] = []
        # utf-8-sig: spreadsheet exports often start with a byte-order mark.
        with open(path, newline="", encoding="utf-8-sig") as handle:
            reader = csv.reader(handle)
            header = next(reader, None)
            names = [name.strip().lower() for name in header] if header else []
            if sorted(names) != sorted(_CSV_COLUMNS):
                raise ValueError(
                    f"{path}:1: header must name the columns {','.join(_CSV_COLUMNS)}, "
                    f"got {header!r}"
                )
            order = [names.index(name) for name in _CSV_COLUMNS]
            for fields in reader:
                line = reader.line_num
                if not fields or all(not field.strip() for field in fields):
                    continue
                if len(fields) != len(_CSV_COLUMNS):
                    raise ValueError(
                        f"{path}:{line}: expected {len(_CSV_COLUMNS)} fields, got {fields!r}"
                    )
                try:
                    values = [float(fields[i]) for i in order]
                except ValueError:
                    raise ValueError(f"{path}:{line}: not a number in {fields!r}") from None
                problem = _xywdh_problem(np.array([values]))
                if problem is not None:
                    raise ValueError(f"{path}:{line}: {problem[1]}")
                rows.append(values)
        return cls.from_boxes(np.array(rows).reshape(-1, 5), index_cell_m)

    @classmethod
    def from_height_raster(
        cls,
        heights_m: ArrayLike,
        cell_m: float,
        origin_xy_m: tuple[float, float] = (0.0, 0.0),
    ) -> City:
        """City from a height map: one box per raster cell with height > 0.

        Args:
            heights_m: array-like (ny, nx) of building heights (m), >= 0 (0 = street). Row j,
                column i covers ``[x0 + i·cell_m, x0 + (i+1)·cell_m] × [y0 + j·cell_m, …]``.
            cell_m: raster cell side (m), > 0.
            origin_xy_m: (x0, y0) of the raster's lower-left corner (m).

        Runs of equal height along x are merged into one box, which cuts the box count of
        typical rasters several-fold. A box reaches 1e-6 cell into each built neighbour: as
        grazing does not block, a ray running exactly along the seam between two built cells
        (a raster line, which lattice-aligned UAV positions hit often) would otherwise see
        through a solid block. Walls facing a street stay exactly on the raster lines.
        """
        heights = np.array(heights_m, dtype=np.float64)
        if heights.ndim != 2:
            raise ValueError(f"heights_m must be a 2-D array (ny, nx), got shape {heights.shape}")
        if not np.all(np.isfinite(heights)) or np.any(heights < 0):
            j, i = np.argwhere(~(np.isfinite(heights) & (heights >= 0)))[0]
            raise ValueError(f"heights_m[{j}, {i}] must be finite and >= 0, got {heights[j, i]!r}")
        cell_m = _positive_finite(cell_m, "cell_m")
        origin_x_m, origin_y_m = _finite_pair(origin_xy_m, "origin_xy_m")

        built = heights > 0
        around = np.pad(built, 1)
        below, above = around[:-2, 1:-1], around[2:, 1:-1]
        left, right = around[1:-1, :-2], around[1:-1, 2:]
        # Cell i + 1 continues the run of cell i if it has the same height and the same built
        # neighbours below and above (so that each run has one seam rule per side).
        continues = (
            (heights[:, 1:] == heights[:, :-1])
            & (below[:, 1:] == below[:, :-1])
            & (above[:, 1:] == above[:, :-1])
        )
        starts, ends = built.copy(), built.copy()
        starts[:, 1:] &= ~continues
        ends[:, :-1] &= ~continues
        # Row-major order pairs the starts with the ends.
        row, first = np.nonzero(starts)
        _, last = np.nonzero(ends)
        seam_m = _RASTER_SEAM * cell_m
        boxes = np.column_stack(
            [
                origin_x_m + first * cell_m - seam_m * left[row, first],
                origin_y_m + row * cell_m - seam_m * below[row, first],
                origin_x_m + (last + 1) * cell_m + seam_m * right[row, last],
                origin_y_m + (row + 1) * cell_m + seam_m * above[row, first],
                heights[row, first],
            ]
        )
        # Index cells: a whole number of raster cells, offset by half a raster cell so that box
        # faces (on raster lines) never lie on index lines and register in one cell per side.
        index_cell_m = None
        if len(boxes):
            extent_m2 = heights.shape[0] * heights.shape[1] * cell_m**2
            index_cell_m = cell_m * max(1, round(math.sqrt(extent_m2 / len(boxes)) / cell_m))
        return cls(
            boxes,
            index_cell_m=index_cell_m,
            index_origin_xy_m=(origin_x_m - cell_m / 2, origin_y_m - cell_m / 2),
        )

    @classmethod
    def empty(cls) -> City:
        """A city without buildings: every segment is LoS."""
        return cls(np.zeros((0, 5)))

    # ----------------------------------------------------------------------------------------
    # descriptive properties

    @property
    def boxes(self) -> np.ndarray:
        """Read-only float64 array (M, 5): ``x0, y0, x1, y1, height_m`` (m)."""
        return self._boxes

    @property
    def n_buildings(self) -> int:
        """Number of boxes M."""
        return int(self.boxes.shape[0])

    @property
    def max_height_m(self) -> float:
        """Tallest roof (m); 0 for an empty city."""
        return float(self.boxes[:, 4].max()) if self.n_buildings else 0.0

    @property
    def index_cell_m(self) -> float:
        """Side of the square cells of the spatial index (m); 0 for an empty city."""
        return self._cell_m

    def __repr__(self) -> str:
        return (
            f"City(n_buildings={self.n_buildings}, max_height_m={self.max_height_m:.2f}, "
            f"index={self._nx}x{self._ny} cells of {self._cell_m:.2f} m)"
        )

    def to_xywdh(self) -> np.ndarray:
        """Boxes as rows ``x, y, width, depth, height`` (m), shape (M, 5): the inverse of
        :meth:`from_boxes` up to rounding."""
        x0, y0, x1, y1, height = self.boxes.T
        return np.column_stack([x0, y0, x1 - x0, y1 - y0, height])

    def to_csv(self, path: str | PathLike[str]) -> None:
        """Write the boxes as a CSV file that :meth:`from_csv` reads back (``repr`` floats)."""
        with open(path, "w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle)
            writer.writerow(_CSV_COLUMNS)
            writer.writerows([repr(float(v)) for v in row] for row in self.to_xywdh())

    def built_up_ratio(self, area_m2: float) -> float:
        """Footprint area over ``area_m2`` (m²): P.1410's α. Overlapping boxes count twice."""
        area_m2 = _positive_finite(area_m2, "area_m2")
        x0, y0, x1, y1, _ = self.boxes.T
        return float(np.sum((x1 - x0) * (y1 - y0)) / area_m2)

    def density_per_km2(self, area_m2: float) -> float:
        """Buildings per km² over ``area_m2`` (m²): P.1410's β."""
        area_m2 = _positive_finite(area_m2, "area_m2")
        return self.n_buildings / (area_m2 / 1e6)

    # ----------------------------------------------------------------------------------------
    # queries

    def height_at(self, x_m: ArrayLike, y_m: ArrayLike) -> np.ndarray:
        """Building height at ground points (m), 0 in the streets.

        Args:
            x_m, y_m: broadcastable arrays of point coordinates (m).

        Returns:
            float64 array of the broadcast shape: the tallest box whose closed footprint holds
            the point (so a point on a shared wall gets the taller roof).
        """
        x, y = np.broadcast_arrays(np.asarray(x_m, np.float64), np.asarray(y_m, np.float64))
        shape = x.shape
        x, y = x.ravel(), y.ravel()
        height = np.zeros(x.shape)
        if self.n_buildings == 0 or x.size == 0:
            return height.reshape(shape)
        u = (x - self._origin_x_m) / self._cell_m
        v = (y - self._origin_y_m) / self._cell_m
        inside = (u >= 0) & (u <= self._nx) & (v >= 0) & (v <= self._ny)
        point = np.flatnonzero(inside)
        cell = _grid_index(v[point], self._ny) * self._nx + _grid_index(u[point], self._nx)
        point, entry = self._expand_cells(point, cell)
        px, py = x[point], y[point]
        holds = (
            (self._entry_x0[entry] <= px)
            & (px <= self._entry_x1[entry])
            & (self._entry_y0[entry] <= py)
            & (py <= self._entry_y1[entry])
        )
        np.maximum.at(height, point[holds], self._entry_h[entry[holds]])
        return height.reshape(shape)

    def los(self, starts_m: ArrayLike, ends_m: ArrayLike) -> np.ndarray:
        """Line of sight of straight segments (MODEL.md §2).

        Args:
            starts_m, ends_m: broadcastable arrays of shape (..., 3), points (x, y, z) in metres.

        Returns:
            bool array of the broadcast batch shape (...): True iff the closed segment crosses
            no building box. A box blocks iff the parameter interval [t_in, t_out] ⊂ [0, 1] in
            which the segment's (x, y) lies in the footprint has t_in < t_out and
            min(z(t_in), z(t_out)) < height. Touching a wall, an edge or a roof over a zero
            length (grazing) does not block.

        Each segment is tested only against the boxes of the index cells it crosses below the
        tallest roof, and only in cells it does not pass entirely above; work is done in
        fixed-size chunks, so memory stays bounded whatever the number of segments.
        """
        starts = np.asarray(starts_m, dtype=np.float64)
        ends = np.asarray(ends_m, dtype=np.float64)
        for name, points in (("starts_m", starts), ("ends_m", ends)):
            if points.ndim == 0 or points.shape[-1] != 3:
                raise ValueError(f"{name} must have shape (..., 3), got {points.shape}")
        try:
            starts, ends = np.broadcast_arrays(starts, ends)
        except ValueError:
            raise ValueError(
                f"starts_m {starts.shape} and ends_m {ends.shape} do not broadcast"
            ) from None
        batch_shape = starts.shape[:-1]
        starts = starts.reshape(-1, 3)
        ends = ends.reshape(-1, 3)
        for name, points in (("starts_m", starts), ("ends_m", ends)):
            if not np.all(np.isfinite(points)):
                row = int(np.argmax(~np.all(np.isfinite(points), axis=1)))
                raise ValueError(f"{name} must be finite, got {points[row]} at flat index {row}")
        clear = np.ones(starts.shape[0], dtype=bool)
        if self.n_buildings:
            for lo in range(0, starts.shape[0], _SEGMENT_BATCH):
                hi = lo + _SEGMENT_BATCH
                self._los_batch(starts[lo:hi], ends[lo:hi], clear[lo:hi])
        return clear.reshape(batch_shape)

    # ----------------------------------------------------------------------------------------
    # spatial index

    def _build_index(
        self, index_cell_m: float | None, index_origin_xy_m: tuple[float, float] | None
    ) -> None:
        """Uniform grid over the boxes, in CSR layout: cell c holds the entries
        ``_cell_start[c] : _cell_start[c] + _cell_count[c]``; entry arrays are box columns
        copied in cell order, so a cell's boxes are read contiguously."""
        boxes = self.boxes
        if len(boxes) == 0:
            self._cell_m, self._nx, self._ny = 0.0, 0, 0
            self._origin_x_m = self._origin_y_m = 0.0
            self._cell_start = self._cell_count = np.zeros(0, np.int64)
            self._entry_x0 = self._entry_y0 = self._entry_x1 = self._entry_y1 = np.zeros(0)
            self._entry_h = np.zeros(0)
            self._max_per_cell = 0
            self._cell_top_m = np.zeros(0)
            return
        x0, y0, x1, y1, height = boxes.T
        if index_origin_xy_m is None:
            origin_x_m, origin_y_m = float(x0.min()), float(y0.min())
        else:
            origin_x_m, origin_y_m = _finite_pair(index_origin_xy_m, "index_origin_xy_m")
            if origin_x_m > x0.min() or origin_y_m > y0.min():
                raise ValueError(
                    f"index_origin_xy_m must be at or below-left of every box, got "
                    f"({origin_x_m}, {origin_y_m}) with boxes from ({x0.min()}, {y0.min()})"
                )
        span_x_m = float(x1.max()) - origin_x_m
        span_y_m = float(y1.max()) - origin_y_m
        if index_cell_m is None:
            cell_m = math.sqrt(span_x_m * span_y_m / len(boxes))
        else:
            cell_m = _positive_finite(index_cell_m, "index_cell_m")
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

        self._cell_m = float(cell_m)
        self._nx, self._ny = nx, ny
        self._origin_x_m, self._origin_y_m = origin_x_m, origin_y_m
        self._cell_count = count
        self._cell_start = np.cumsum(count) - count
        self._entry_x0, self._entry_y0 = x0[box], y0[box]
        self._entry_x1, self._entry_y1 = x1[box], y1[box]
        self._entry_h = height[box]
        self._max_per_cell = int(count.max())
        self._cell_top_m = cell_top_m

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

    # ----------------------------------------------------------------------------------------
    # line of sight internals

    def _los_batch(self, starts: np.ndarray, ends: np.ndarray, clear: np.ndarray) -> None:
        """Line of sight of one batch of segments (starts, ends: (B, 3), m): sets ``clear``
        (B,) bool to False in place where a box blocks."""
        sx, sy, sz = starts.T
        dx, dy, dz = (ends - starts).T

        # Parameter range that can meet a box: z(t) below the tallest roof, and (x, y) inside
        # the index grid (padded by a rounding margin).
        roof_m = self.max_height_m + _ROOF_SLACK_M
        with np.errstate(divide="ignore", invalid="ignore"):
            t_roof = (roof_m - sz) / dz
        level_above = (dz == 0) & (sz >= roof_m)
        t_lo = np.where(dz < 0, t_roof, 0.0)
        t_hi = np.where(dz > 0, t_roof, np.where(level_above, -np.inf, 1.0))
        # Grid coordinates: index cells are unit squares.
        us = (sx - self._origin_x_m) / self._cell_m
        vs = (sy - self._origin_y_m) / self._cell_m
        du = dx / self._cell_m
        dv = dy / self._cell_m
        for s, d, n in ((us, du, self._nx), (vs, dv, self._ny)):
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
            self._nx,
            self._ny,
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


# --------------------------------------------------------------------------------------------
# ITU-R P.1410 statistical city


def generate_p1410_city(
    area_x_m: float,
    area_y_m: float,
    alpha: float,
    beta_per_km2: float,
    gamma_m: float,
    rng: np.random.Generator,
    max_height_m: float = 50.0,
    keep_clear_xy_m: ArrayLike | None = None,
    clearance_m: float = 5.0,
) -> City:
    """Gridded city with the building statistics of Rec. ITU-R P.1410 (MODEL.md §2).

    Square buildings of side W = 1000·√(α/β) m stand centred in the cells of a regular grid of
    pitch p = 1000/√β m (street width S = p − W), floor(area / p) cells per axis, building (i, j)
    at ``x0 = i·p + S/2``, ``y0 = j·p + S/2``. Heights are Rayleigh(γ), redrawn while above
    ``max_height_m`` (a truncated Rayleigh, no spike at the cap).

    Args:
        area_x_m, area_y_m: size of the area [0, area_x_m] × [0, area_y_m] (m), > 0.
        alpha: built-up area ratio, 0 < α < 1.
        beta_per_km2: buildings per km², > 0.
        gamma_m: Rayleigh scale of building heights (m), > 0.
        rng: the only source of randomness; heights are drawn for the whole grid in row-major
            order (j outer, i inner), then redrawn, before any building is removed, so a given
            generator state always gives the same heights.
        max_height_m: height cap (m), > 0.
        keep_clear_xy_m: points (K, 2) (m), e.g. the DU masts; a building whose footprint lies
            closer than ``clearance_m`` to any of them is removed.
        clearance_m: clearance around ``keep_clear_xy_m`` (m), >= 0.

    Returns:
        City indexed on the generator's own grid (one building per index cell).
    """
    area_x_m = _positive_finite(area_x_m, "area_x_m")
    area_y_m = _positive_finite(area_y_m, "area_y_m")
    if not (0.0 < alpha < 1.0):
        raise ValueError(f"alpha (built-up ratio) must be in (0, 1), got {alpha!r}")
    beta_per_km2 = _positive_finite(beta_per_km2, "beta_per_km2")
    gamma_m = _positive_finite(gamma_m, "gamma_m")
    max_height_m = _positive_finite(max_height_m, "max_height_m")
    if not (math.isfinite(clearance_m) and clearance_m >= 0):
        raise ValueError(f"clearance_m must be finite and >= 0, got {clearance_m!r}")
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    # The redraw loop needs about log(n) / P(h <= cap) rounds; refuse caps that make it crawl.
    accept = -math.expm1(-(max_height_m**2) / (2 * gamma_m**2))
    if accept < 1e-4:
        raise ValueError(
            f"max_height_m={max_height_m!r} is too small for gamma_m={gamma_m!r}: "
            f"only {accept:.1e} of the Rayleigh draws would be kept"
        )
    keep_clear = np.zeros((0, 2))
    if keep_clear_xy_m is not None:
        keep_clear = np.array(keep_clear_xy_m, dtype=np.float64)
        if keep_clear.size == 0:
            keep_clear = keep_clear.reshape(0, 2)
        if keep_clear.ndim != 2 or keep_clear.shape[1] != 2:
            raise ValueError(f"keep_clear_xy_m must have shape (K, 2), got {keep_clear.shape}")
        if not np.all(np.isfinite(keep_clear)):
            raise ValueError(f"keep_clear_xy_m must be finite, got {keep_clear.tolist()}")

    side_m = 1000.0 * math.sqrt(alpha / beta_per_km2)
    pitch_m = 1000.0 / math.sqrt(beta_per_km2)
    street_m = pitch_m - side_m
    # The tiny slack keeps an area that is an exact multiple of the pitch from losing a row to
    # rounding.
    nx = math.floor(area_x_m / pitch_m + 1e-9)
    ny = math.floor(area_y_m / pitch_m + 1e-9)

    heights_m = rng.rayleigh(gamma_m, size=nx * ny)
    too_tall = np.flatnonzero(heights_m > max_height_m)
    while too_tall.size:
        heights_m[too_tall] = rng.rayleigh(gamma_m, size=too_tall.size)
        too_tall = too_tall[heights_m[too_tall] > max_height_m]

    j, i = np.divmod(np.arange(nx * ny), nx)
    x0 = i * pitch_m + street_m / 2
    y0 = j * pitch_m + street_m / 2
    boxes = np.column_stack([x0, y0, x0 + side_m, y0 + side_m, heights_m])
    if len(keep_clear) and len(boxes):
        # Distance from each point (K, 1) to each footprint (1, M); 0 inside.
        px, py = keep_clear[:, :1], keep_clear[:, 1:]
        gap_x = np.maximum(np.maximum(boxes[:, 0] - px, px - boxes[:, 2]), 0.0)
        gap_y = np.maximum(np.maximum(boxes[:, 1] - py, py - boxes[:, 3]), 0.0)
        too_close = np.any(np.hypot(gap_x, gap_y) < clearance_m, axis=0)
        boxes = boxes[~too_close]
    return City(boxes, index_cell_m=pitch_m, index_origin_xy_m=(0.0, 0.0))


def p1410_los_probability(
    d2d_m: ArrayLike,
    h_tx_m: ArrayLike,
    h_rx_m: ArrayLike,
    alpha: float,
    beta_per_km2: float,
    gamma_m: float,
    max_height_m: float | None = None,
) -> np.ndarray:
    """Closed-form LoS probability of Rec. ITU-R P.1410 (MODEL.md §2), for validation.

    P = Π_{j=0}^{N_b−1} P(building height < h_j), N_b = ⌊(d2D/1000)·√(αβ)⌋ buildings crossed,
    h_j = h_tx − (j + ½)(h_tx − h_rx)/N_b the ray height over the j-th one; an empty product
    (N_b = 0) is 1. With Rayleigh(γ) heights, P(height < h) = 1 − exp(−h²/2γ²).

    Args:
        d2d_m, h_tx_m, h_rx_m: broadcastable arrays: horizontal distance (m), >= 0, and the two
            antenna heights (m), >= 0.
        alpha, beta_per_km2, gamma_m: P.1410 parameters (see :data:`P1410_PARAMETER_SETS`).
        max_height_m: if given, heights follow the Rayleigh truncated at this cap, as drawn by
            :func:`generate_p1410_city`: P(height < h) = min(1, F(h)/F(cap)). The shared
            ``p1410`` test vectors use cap 50 m.

    Returns:
        float64 array of the broadcast shape, in [0, 1].
    """
    if not (0.0 < alpha < 1.0):
        raise ValueError(f"alpha (built-up ratio) must be in (0, 1), got {alpha!r}")
    beta_per_km2 = _positive_finite(beta_per_km2, "beta_per_km2")
    gamma_m = _positive_finite(gamma_m, "gamma_m")
    d2d, h_tx, h_rx = np.broadcast_arrays(
        *(np.asarray(a, dtype=np.float64) for a in (d2d_m, h_tx_m, h_rx_m))
    )
    for name, values in (("d2d_m", d2d), ("h_tx_m", h_tx), ("h_rx_m", h_rx)):
        if not np.all(np.isfinite(values) & (values >= 0)):
            bad = values[~(np.isfinite(values) & (values >= 0))].flat[0]
            raise ValueError(f"{name} must be finite and >= 0, got {bad!r}")

    n_b = np.floor(d2d / 1000.0 * math.sqrt(alpha * beta_per_km2)).astype(np.int64)
    j = np.arange(int(n_b.max(initial=0)))
    with np.errstate(divide="ignore", invalid="ignore"):
        h_j = h_tx[..., None] - (j + 0.5) * ((h_tx - h_rx) / n_b)[..., None]
    p_below = -np.expm1(-(h_j**2) / (2.0 * gamma_m**2))
    if max_height_m is not None:
        max_height_m = _positive_finite(max_height_m, "max_height_m")
        p_below = np.minimum(p_below / -math.expm1(-(max_height_m**2) / (2.0 * gamma_m**2)), 1.0)
    # Buildings beyond N_b do not exist for this link: factor 1.
    p_below = np.where(j < n_b[..., None], p_below, 1.0)
    return np.prod(p_below, axis=-1)


# --------------------------------------------------------------------------------------------
# validation helpers


def _check_boxes(boxes: np.ndarray) -> None:
    """Raise ValueError naming the first row (x0, y0, x1, y1, h) that is not a box."""
    _check_finite_rows(boxes, "boxes_m")
    x0, y0, x1, y1, height = boxes.T
    for bad, what in (
        (~(x1 > x0), "x1 must be > x0"),
        (~(y1 > y0), "y1 must be > y0"),
        (~(height >= 0), "height must be >= 0"),
    ):
        if bad.any():
            row = int(np.argmax(bad))
            raise ValueError(f"boxes_m row {row}: {what}, got {boxes[row].tolist()}")


def _xywdh_problem(rows: np.ndarray) -> tuple[int, str] | None:
    """First row of (M, 5) ``x, y, width, depth, height`` that is not a building, with what is
    wrong with it; None if all are fine."""
    for column, name, bad in (
        (0, "x", ~np.isfinite(rows[:, 0])),
        (1, "y", ~np.isfinite(rows[:, 1])),
        (2, "width", ~(np.isfinite(rows[:, 2]) & (rows[:, 2] > 0))),
        (3, "depth", ~(np.isfinite(rows[:, 3]) & (rows[:, 3] > 0))),
        (4, "height", ~(np.isfinite(rows[:, 4]) & (rows[:, 4] >= 0))),
    ):
        if bad.any():
            row = int(np.argmax(bad))
            rule = {"x": "finite", "y": "finite", "height": "finite and >= 0"}.get(
                name, "finite and > 0"
            )
            return row, f"{name} must be {rule}, got {rows[row, column]!r}"
    return None


def _check_finite_rows(rows: np.ndarray, name: str) -> None:
    finite = np.all(np.isfinite(rows), axis=1)
    if not finite.all():
        row = int(np.argmax(~finite))
        raise ValueError(f"{name} row {row} must be finite, got {rows[row].tolist()}")


def _positive_finite(value: float, name: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(number) and number > 0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return number


def _finite_pair(pair: tuple[float, float], name: str) -> tuple[float, float]:
    values = np.asarray(pair, dtype=np.float64)
    if values.shape != (2,) or not np.all(np.isfinite(values)):
        raise ValueError(f"{name} must be two finite numbers (x, y), got {pair!r}")
    return float(values[0]), float(values[1])
