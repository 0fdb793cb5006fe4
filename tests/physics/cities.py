"""Shared helpers of the city tests: the P.1410 area of the tests, a brute-force line of sight
and random cities and segments to compare against it."""

from __future__ import annotations

import numpy as np

from multiuav.physics.city import City
from multiuav.physics.p1410 import P1410_PARAMETER_SETS

URBAN = P1410_PARAMETER_SETS["urban"]
AREA_M = 2000.0
DU_XY_M = np.array(
    [[400.0, 400.0], [1600.0, 400.0], [1000.0, 1000.0], [400.0, 1600.0], [1600.0, 1600.0]]
)
DU_HEIGHT_M = 25.0


def reference_los(boxes: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Brute-force LoS: every segment (N, 3) against every box (M, 5) with the exact slab test
    of MODEL.md §2, written out with explicit axis-parallel cases."""
    starts = np.asarray(starts, dtype=np.float64).reshape(-1, 3)
    ends = np.asarray(ends, dtype=np.float64).reshape(-1, 3)
    d = ends - starts
    clear = np.ones(len(starts), dtype=bool)
    for x0, y0, x1, y1, height in boxes:
        t_in = np.zeros(len(starts))
        t_out = np.ones(len(starts))
        for axis, lo, hi in ((0, x0, x1), (1, y0, y1)):
            s, ds = starts[:, axis], d[:, axis]
            moving = ds != 0
            with np.errstate(divide="ignore", invalid="ignore"):
                ta = (lo - s) / ds
                tb = (hi - s) / ds
            # A segment that does not move along this axis is inside the slab for all t if it
            # is strictly between the walls, else never.
            strictly_inside = (lo < s) & (s < hi)
            enter = np.where(moving, np.minimum(ta, tb), np.where(strictly_inside, -np.inf, np.inf))
            leave = np.where(moving, np.maximum(ta, tb), np.where(strictly_inside, np.inf, -np.inf))
            t_in = np.maximum(t_in, enter)
            t_out = np.minimum(t_out, leave)
        overlap = t_in < t_out
        z_in = starts[:, 2] + np.where(overlap, t_in, 0.0) * d[:, 2]
        z_out = starts[:, 2] + np.where(overlap, t_out, 0.0) * d[:, 2]
        clear &= ~(overlap & (np.minimum(z_in, z_out) < height))
    return clear


def random_city(rng: np.random.Generator, n_boxes: int, index_cell_m: float | None) -> City:
    """Overlapping boxes of very different sizes in [0, 100]², heights 0..40 m."""
    xy = rng.uniform(0.0, 100.0, (n_boxes, 2))
    size = rng.uniform(0.5, 15.0, (n_boxes, 2)) * rng.choice([1.0, 1.0, 4.0], (n_boxes, 1))
    height = rng.uniform(0.0, 40.0, n_boxes)
    return City.from_boxes(np.column_stack([xy, size, height]), index_cell_m=index_cell_m)


def random_segments(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Segments (n, 3) reaching well outside [0, 100]², among them axis-parallel, vertical
    and zero-length ones."""
    starts = rng.uniform(-40.0, 140.0, (n, 3))
    ends = rng.uniform(-40.0, 140.0, (n, 3))
    starts[:, 2] = rng.uniform(0.0, 50.0, n)
    ends[:, 2] = rng.uniform(0.0, 50.0, n)
    kind = rng.integers(0, 6, n)
    ends[kind == 1, 0] = starts[kind == 1, 0]  # dx = 0
    ends[kind == 2, 1] = starts[kind == 2, 1]  # dy = 0
    ends[kind == 3, :2] = starts[kind == 3, :2]  # vertical
    ends[kind == 4] = starts[kind == 4]  # a point
    return starts, ends
