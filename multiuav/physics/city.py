"""Buildings (MODEL.md §2): the city, its constructors and its files.

A :class:`City` is a set of axis-aligned building boxes ``[x0, x1] × [y0, y1] × [0, height]``
in the global frame (metres, x east, y north, z up). It can be built from user boxes, read from
a CSV file or from a height raster, or generated from the ITU-R P.1410 statistical parameters
(:func:`~multiuav.physics.p1410.generate_p1410_city`).

:meth:`City.los` decides line of sight for millions of DU–UAV segments at once, on the city's
uniform-grid index (:class:`~multiuav.physics.los.GridIndex`, the exact walk of MODEL.md §2).

Pure numpy: no gymnasium, pettingzoo or matplotlib here.
"""

from __future__ import annotations

import csv
import math
from os import PathLike

import numpy as np
from numpy.typing import ArrayLike

from multiuav.physics.los import GridIndex

__all__ = ["City"]

_CSV_COLUMNS = ("x", "y", "width", "depth", "height")

# Overlap of adjacent built raster cells, in raster cells (see City.from_height_raster).
_RASTER_SEAM = 1e-6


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
    :meth:`empty` and :func:`~multiuav.physics.p1410.generate_p1410_city`.
    """

    __slots__ = ("_boxes", "_index")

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
        if len(boxes):
            x0, y0 = boxes[:, 0], boxes[:, 1]
            if index_origin_xy_m is not None:
                origin_x_m, origin_y_m = _finite_pair(index_origin_xy_m, "index_origin_xy_m")
                if origin_x_m > x0.min() or origin_y_m > y0.min():
                    raise ValueError(
                        f"index_origin_xy_m must be at or below-left of every box, got "
                        f"({origin_x_m}, {origin_y_m}) with boxes from ({x0.min()}, {y0.min()})"
                    )
                index_origin_xy_m = (origin_x_m, origin_y_m)
            if index_cell_m is not None:
                index_cell_m = positive_finite(index_cell_m, "index_cell_m")
        self._index = GridIndex(boxes, index_cell_m, index_origin_xy_m)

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
        cell_m = positive_finite(cell_m, "cell_m")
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
        return self._index.cell_m

    def __repr__(self) -> str:
        index = self._index
        return (
            f"City(n_buildings={self.n_buildings}, max_height_m={self.max_height_m:.2f}, "
            f"index={index.nx}x{index.ny} cells of {index.cell_m:.2f} m)"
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
        area_m2 = positive_finite(area_m2, "area_m2")
        x0, y0, x1, y1, _ = self.boxes.T
        return float(np.sum((x1 - x0) * (y1 - y0)) / area_m2)

    def density_per_km2(self, area_m2: float) -> float:
        """Buildings per km² over ``area_m2`` (m²): P.1410's β."""
        area_m2 = positive_finite(area_m2, "area_m2")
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
        return self._index.heights_at(x.ravel(), y.ravel()).reshape(x.shape)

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
        return self._index.clear(starts, ends).reshape(batch_shape)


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


def positive_finite(value: float, name: str) -> float:
    """``value`` as a float; ValueError naming ``name`` unless it is finite and > 0 (shared with
    :mod:`multiuav.physics.p1410`)."""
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
