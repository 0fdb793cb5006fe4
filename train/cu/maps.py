"""The CU's radio map, fed by every UAV's measurements (MODEL §8 time sharing taken out).

A UAV on band b at point p that shares its cell with n − 1 others measures R = (B / n) log2(1 +
SINR). The CU schedules the time shares, so it knows n and the UAV's full-time rate n · R. From
it, :class:`SharedRadioMap` keeps, per (band, point) and every share level m = 1..M (M = the
fleet size), the running means of what the step would have cost with m sharers: the failure
indicator [n R < m R_TH] and the rate cost min(m R_TH / (n R), c_max). The level-1 means are
the one-UAV ("alone") map; the other levels are what crowding a cell costs there.

Under ``full_buffer`` every cell transmits on both bands all the time (a_j = 1), so n · R is a
draw of the one-UAV rate and every level is exact in the limit. Under ``network_band`` the
interference of a measurement depends on which cells were active on its band at that step:
the map averages that over the traffic the flights met (a mean field of the band activity).

``experienced`` is the plain map of what the UAVs measured, time sharing included
(:class:`~train.dyna.radio_map.RadioMapEstimate`): the costs a UAV meets among the fleet.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from train.dyna.radio_map import RadioMapEstimate

__all__ = ["SharedRadioMap"]


class SharedRadioMap:
    """Running means per (share level, band, point) of the rate cost and failure indicator.

    Args:
        shape: the lattice shape (nx, ny, nh).
        cost_cap: c_max.
        levels: M, the largest share level kept (shares above it are counted as M).
    """

    def __init__(self, shape: tuple[int, int, int], cost_cap: float, levels: int) -> None:
        if isinstance(levels, bool) or not isinstance(levels, int) or levels < 1:
            raise ValueError(f"levels must be an integer >= 1, got {levels!r}")
        self.levels = levels
        self.experienced = RadioMapEstimate(shape, cost_cap)
        self.shape, self.n_points = self.experienced.shape, self.experienced.n_points
        self.cost_cap = float(cost_cap)
        self.count = np.zeros((2, self.n_points))
        self.cost_sum = np.zeros((levels, 2, self.n_points))
        self.fail_sum = np.zeros((levels, 2, self.n_points))

    def update(self, band: NDArray, point: NDArray, rate_bps: NDArray, n_share: NDArray,
               threshold_bps: NDArray) -> None:
        """Add measured steps (arrays of one length): ``rate_bps`` on ``band`` at ``point``
        with ``n_share`` UAVs in the cell (itself included); ``threshold_bps`` (2,) R_TH."""
        band = np.asarray(band, dtype=np.intp)
        point = np.asarray(point, dtype=np.intp)
        rate = np.asarray(rate_bps, dtype=float)
        n = np.asarray(n_share, dtype=float)
        th = np.asarray(threshold_bps, dtype=float)[band]
        cost = np.minimum(th / np.maximum(rate, 1e-300), self.cost_cap)
        self.experienced.update(band, point, cost, rate < th)
        full = n * rate  # the full-time rate
        m = np.arange(1, self.levels + 1, dtype=float)[:, None]
        need = m * th[None]
        flat = band * self.n_points + point
        np.add.at(self.count.reshape(-1), flat, 1.0)
        level_flat = (np.arange(self.levels)[:, None] * (2 * self.n_points) + flat[None]).ravel()
        np.add.at(self.cost_sum.reshape(-1), level_flat,
                  np.minimum(need / np.maximum(full[None], 1e-300), self.cost_cap).ravel())
        np.add.at(self.fail_sum.reshape(-1), level_flat, (full[None] < need).ravel())

    def level(self, m: int) -> RadioMapEstimate:
        """The share-level-m map as a :class:`RadioMapEstimate` (shared arrays): its
        ``cost(...)`` gives the estimates with the prior."""
        if not 1 <= m <= self.levels:
            raise ValueError(f"share level must be in [1, {self.levels}], got {m!r}")
        return RadioMapEstimate.of_arrays(self.shape, self.cost_cap, self.count,
                                          self.cost_sum[m - 1], self.fail_sum[m - 1])

    def level_costs(self, prior_weight: float, optimism: float, block: int,
                    failures: bool = False) -> NDArray:
        """(M, 2, P) estimated rate cost (or failure probability) per share level."""
        return np.stack([self.level(m).cost(prior_weight, optimism, block, failures)
                         for m in range(1, self.levels + 1)])
