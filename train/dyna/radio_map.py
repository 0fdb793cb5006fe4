"""The learned radio map (SNARM-style): running per-(band, point) means of what the flights
measure, and the planner's cost arrays with a prior for points seen rarely or never (a
coarse-block average of what was measured on that band, shrunk towards an optimistic value).

Each measurement is a ``(band, point, rate cost, statistic)`` of the band rule
(:meth:`multiuav.sim.band_rules.BandRule.measurements`): the statistic is the failure
indicator, or for the failure-aware oracle its switch indicator (``BandRule.statistic``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["RadioMapEstimate", "block_cells"]


def block_cells(shape: tuple[int, int, int], block: int) -> tuple[NDArray, int]:
    """The prior's blocks: for every flat point of a lattice of ``shape`` (nx, ny, nh) the
    index of its block × block × 1 horizontal block, and the number of blocks."""
    nx, ny, nh = shape
    bx, by = -(-nx // block), -(-ny // block)
    ix, iy = np.arange(nx) // block, np.arange(ny) // block
    cell = (ix[:, None, None] * by + iy[None, :, None]) * nh + np.arange(nh)[None, None, :]
    return cell.reshape(-1), bx * by * nh


class RadioMapEstimate:
    """Running per-(band, point) means of the measured rate cost and the rule's statistic
    (``fail_sum``: the failure indicator, or the oracle's switch indicator).

    Args:
        shape: the lattice shape (nx, ny, nh); points are flat indices into it.
        cost_cap: c_max (the largest possible rate cost).
    """

    def __init__(self, shape: tuple[int, int, int], cost_cap: float) -> None:
        self.shape = tuple(int(n) for n in shape)
        self.n_points = int(np.prod(self.shape))
        self.cost_cap = float(cost_cap)
        self.count = np.zeros((2, self.n_points))
        self.cost_sum = np.zeros((2, self.n_points))
        self.fail_sum = np.zeros((2, self.n_points))

    def update(self, band: NDArray, point: NDArray, cost: NDArray, failure: NDArray) -> None:
        """Add measurements (arrays of one length) of ``cost`` and ``failure`` at (band, point)."""
        flat = np.asarray(band) * self.n_points + np.asarray(point)
        size = 2 * self.n_points
        self.count += np.bincount(flat, minlength=size).reshape(2, -1)
        self.cost_sum += np.bincount(flat, weights=cost, minlength=size).reshape(2, -1)
        self.fail_sum += np.bincount(flat, weights=np.asarray(failure, dtype=float),
                                     minlength=size).reshape(2, -1)

    @classmethod
    def of_arrays(cls, shape: tuple[int, int, int], cost_cap: float, count: NDArray,
                  cost_sum: NDArray, fail_sum: NDArray) -> RadioMapEstimate:
        """A map on the given (2, P) arrays (shared, not copied)."""
        out = cls(shape, cost_cap)
        out.count, out.cost_sum, out.fail_sum = count, cost_sum, fail_sum
        return out

    def _block_prior(self, total: NDArray, block: int, fallback: NDArray) -> NDArray:
        """(2, P): per band, the measured mean over the block × block × 1 horizontal block
        around each point (the band's overall mean where a block has no measurement)."""
        cell, n_cells = block_cells(self.shape, block)
        out = np.empty((2, self.n_points))
        for b in range(2):
            n = np.bincount(cell, weights=self.count[b], minlength=n_cells)
            s = np.bincount(cell, weights=total[b], minlength=n_cells)
            mean = np.where(n > 0, s / np.maximum(n, 1), fallback[b])
            out[b] = mean[cell]
        return out

    def cost(self, prior_weight: float = 1.0, optimism: float = 0.0, block: int = 5,
             failures: bool = False) -> NDArray:
        """(2, P) estimated mean rate cost (or failure probability with ``failures``).

        The estimate at (b, p) is (Σ measured + w·prior) / (n + w): the prior is the block mean
        of the band (:meth:`_block_prior`) times ``1 − optimism`` (``optimism`` ∈ [0, 1]: 0 =
        no optimism, 1 = unvisited points look free, which sends the plan to explore them).
        """
        if prior_weight < 0 or not 0 <= optimism <= 1 or block < 1:
            raise ValueError(f"need prior_weight >= 0, optimism in [0, 1], block >= 1; got "
                             f"{prior_weight!r}, {optimism!r}, {block!r}")
        total = self.fail_sum if failures else self.cost_sum
        seen = self.count.sum(axis=1)
        default = 1.0 if failures else self.cost_cap
        fallback = np.where(seen > 0, total.sum(axis=1) / np.maximum(seen, 1), default)
        prior = self._block_prior(total, block, fallback) * (1.0 - optimism)
        return (total + prior_weight * prior) / np.maximum(self.count + prior_weight, 1e-12)
