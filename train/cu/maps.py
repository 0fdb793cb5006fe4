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

from train.dyna.radio_map import RadioMapEstimate, block_cells

__all__ = ["OracleShareMap", "SharedRadioMap", "cu_map"]


def cu_map(band_policy: str, shape: tuple[int, int, int], cost_cap: float, levels: int):
    """The CU's map for a band rule's learner: :class:`SharedRadioMap` for ``smart``,
    :class:`OracleShareMap` for ``optimal``."""
    return (SharedRadioMap if band_policy == "smart" else OracleShareMap)(shape, cost_cap,
                                                                          levels)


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

    def arrays(self) -> dict[str, NDArray]:
        """What :meth:`load_arrays` reads back (the run's ``radio_map_estimate.npz``)."""
        ex = self.experienced
        return {"count": self.count, "cost_sum": self.cost_sum, "failures_sum": self.fail_sum,
                "experienced_count": ex.count, "experienced_cost_sum": ex.cost_sum,
                "experienced_failures_sum": ex.fail_sum}

    def load_arrays(self, data) -> None:
        """Restore :meth:`arrays`."""
        self.count[:], self.cost_sum[:], self.fail_sum[:] = (
            data["count"], data["cost_sum"], data["failures_sum"])
        ex = self.experienced
        ex.count[:], ex.cost_sum[:], ex.fail_sum[:] = (
            data["experienced_count"], data["experienced_cost_sum"],
            data["experienced_failures_sum"])

    def level_costs(self, prior_weight: float, optimism: float, block: int,
                    failures: bool = False) -> NDArray:
        """(M, 2, P) estimated rate cost (or failure probability) per share level."""
        return np.stack([self.level(m).cost(prior_weight, optimism, block, failures)
                         for m in range(1, self.levels + 1)])


class OracleShareMap:
    """The CU's map for the failure-aware oracle (``optimal``, MODEL §10 A14) among N UAVs.

    The oracle reads both bands' rates at the new point, so every measured step gives both
    full-time rate ratios x_b = n_b R_b / R_TH,b (n_b: the UAVs the cell that would serve it on
    band b serves, itself included; the CU knows it). Per (band, point) the map keeps a
    histogram of x in log bins whose edges include every share level m and m / c_max
    (m = 1..M), with the sum of 1 / x per bin. For any pair of shares (n_b, n_o) on the band the
    UAV arrives on and on the other one, :meth:`oracle` gives what the oracle's step costs:

    * it keeps b when x_b ≥ n_b (exact: an edge), paying n_b / x_b (exact: the bin sums);
    * else it takes o when x_o ≥ n_o (exact), paying n_o / x_o;
    * else both fail: it picks the higher R / R_TH and pays min(c_b, c_o), c = min(n / x,
      c_max). The two bands' draws at a point are taken as independent (as the exact oracle
      terms take them), and the expectation is a sum over a log grid of ``t_points`` cost
      values in [1, c_max] (the cumulative histograms interpolated in log x): the one
      approximation, whose error :mod:`tests.train.test_cu` measures.

    Rarely seen points get the block prior of :class:`~train.dyna.radio_map.RadioMapEstimate`
    (a block-mean histogram, a share ``optimism`` of it moved to "free"). Under
    ``full_buffer`` x is a draw of the one-UAV rate ratio, so every share pair is exact in the
    limit (up to the both-fail grid); under ``network_band`` it averages the band activity
    the flights met. ``experienced`` is the oracle's outcomes as the UAVs met them (time
    shares included): what :class:`~train.dyna.model.LearnedModel` learns for one UAV.

    Args:
        shape: the lattice shape (nx, ny, nh).
        cost_cap: c_max.
        levels: M, the largest share (shares above it are counted as M).
        bins_per_octave: resolution of the log grid between 1 / c_max and M.
        t_points: cost grid points of the both-fail term.
    """

    #: Octaves below 1 / c_max that the histogram resolves (the oracle's choice between
    #: two failing bands compares rates below the cost cap too).
    SWITCH_OCTAVES = 4

    def __init__(self, shape: tuple[int, int, int], cost_cap: float, levels: int,
                 bins_per_octave: int = 4, t_points: int = 16) -> None:
        if isinstance(levels, bool) or not isinstance(levels, int) or levels < 1:
            raise ValueError(f"levels must be an integer >= 1, got {levels!r}")
        if not cost_cap > 1:
            raise ValueError(f"cost_cap must be > 1, got {cost_cap!r}")
        self.levels = levels
        self.experienced = RadioMapEstimate(shape, cost_cap)
        self.shape, self.n_points = self.experienced.shape, self.experienced.n_points
        self.cost_cap = float(cost_cap)
        m = np.arange(1, levels + 1, dtype=float)
        low = -np.log2(cost_cap) - self.SWITCH_OCTAVES  # the switch grid reaches below the cap
        grid = np.exp2(np.linspace(low, np.log2(levels),
                                   int(np.ceil((np.log2(levels) - low) * bins_per_octave)) + 1))
        edges = np.unique(np.round(np.concatenate([m, m / cost_cap, grid]), 12))
        self.edges = edges
        self._log_edges = np.log(edges)
        self._level_edge = np.searchsorted(edges, m)  # index of edge m
        self.n_bins = edges.size + 1  # bin 0: x < e_0; bin k: e_(k-1) <= x < e_k
        self.count = np.zeros((2, self.n_points))
        self.hist = np.zeros((2, self.n_points, self.n_bins), dtype=np.float32)
        self.inv_sum = np.zeros((2, self.n_points, self.n_bins), dtype=np.float32)
        # the cost grid 1 .. c_max (t_points + 1 values), continued beyond c_max for the
        # oracle's choice between two capped bands (its higher R / R_TH)
        ratio = cost_cap ** (1.0 / t_points)
        n_t = t_points + 1 + int(np.ceil(self.SWITCH_OCTAVES * np.log(2) / np.log(ratio)))
        self._t = ratio ** np.arange(n_t)
        self._n_cost = t_points + 1
        self._t_mid = np.sqrt(self._t[:t_points] * self._t[1:self._n_cost])
        # where n / t falls among the edges, for every share n and grid value t: the bin k
        # (clipped to the interior) and the position in it, linear in log x
        u = np.log(m)[:, None] - np.log(self._t)[None]
        k = np.clip(np.searchsorted(self._log_edges, u, side="right"), 1, self.n_bins - 2)
        lo, hi = self._log_edges[k - 1], self._log_edges[k]
        self._grid_bin, self._grid_frac = k, np.clip((u - lo) / (hi - lo), 0.0, 1.0)
        self._cdf = self._cinv = None

    def update(self, point: NDArray, rates_bps: NDArray, share: NDArray,
               threshold_bps: NDArray, rule) -> None:
        """Add measured steps: ``rates_bps`` (n, 2) both bands' rates at flat ``point`` (n,)
        with time shares ``share`` (n, 2) (1 / the UAVs of the cell on each band); ``rule``
        the oracle band rule (its measurements feed ``experienced``)."""
        point = np.asarray(point, dtype=np.intp)
        rates = np.asarray(rates_bps, dtype=float)
        th = np.asarray(threshold_bps, dtype=float)
        for band, pt, cost, stat in rule.measurements(rates, point, None, th, self.cost_cap):
            self.experienced.update(band, pt, cost, stat)
        x = rates / np.asarray(share, dtype=float) / th[None]
        self.count += np.bincount(point, minlength=self.n_points)  # both bands, every step
        # one flat (band, point, bin) index for both bands
        flat = ((np.arange(2)[None] * self.n_points + point[:, None]) * self.n_bins
                + np.searchsorted(self.edges, x, side="right")).ravel()
        cell, times = np.unique(flat, return_counts=True)  # counts: exact in any order
        self.hist.reshape(-1)[cell] += times
        # 1 / x is read above x = 1 only; below the lowest edge it is capped (float32)
        np.add.at(self.inv_sum.reshape(-1), flat, 1.0 / np.maximum(x, self.edges[0]).ravel())

    def prepare(self, prior_weight: float, optimism: float, block: int) -> None:
        """The estimated cumulative histograms (with the prior) that :meth:`oracle` reads: a
        snapshot of the measurements so far (the CU's plan of the moment)."""
        if prior_weight < 0 or not 0 <= optimism <= 1 or block < 1:
            raise ValueError(f"need prior_weight >= 0, optimism in [0, 1], block >= 1; got "
                             f"{prior_weight!r}, {optimism!r}, {block!r}")
        cell, n_cells = block_cells(self.shape, block)
        free = np.zeros(self.n_bins)
        free[-1] = 1.0  # x above every edge: cost 0
        nothing = np.zeros(self.n_bins)
        nothing[0] = 1.0  # a band with no measurement at all: a failure at the cap
        cdf = np.zeros((2, self.n_points, self.n_bins + 1), dtype=np.float32)
        cinv = np.zeros_like(cdf)
        for b in range(2):
            seen = self.count[b]
            block_n = np.bincount(cell, weights=seen, minlength=n_cells)
            has = (block_n > 0)[:, None]
            norm = np.maximum(seen + prior_weight, 1e-12)[:, None]
            for sums, out, default, shift in ((self.hist[b], cdf, nothing, free),
                                              (self.inv_sum[b], cinv, np.zeros(self.n_bins),
                                               0.0)):
                sums = sums.astype(float)
                block_sums = np.stack([np.bincount(cell, weights=sums[:, k], minlength=n_cells)
                                       for k in range(self.n_bins)], axis=1)
                # the band's overall histogram where a block has no measurement
                fallback = sums.sum(axis=0) / seen.sum() if seen.sum() > 0 else default
                prior = np.where(has, block_sums / np.maximum(block_n, 1)[:, None],
                                 fallback[None])[cell] * (1.0 - optimism) + optimism * shift
                out[b, :, 1:] = np.cumsum((sums + prior_weight * prior) / norm, axis=1)
        self._cdf, self._cinv = cdf, cinv

    @staticmethod
    def _survival(cdf: NDArray, k: NDArray, frac: NDArray) -> NDArray:
        """(q, len(t)) P(n / x > t) = P(x < n / t) on the grid t from the rows ``cdf``
        (q, bins + 1) of the queried (band, point)s, the grid's bins ``k`` and positions
        ``frac`` (q, len(t)) of their shares n (interpolated in log x within a bin)."""
        below = np.take_along_axis(cdf, k, axis=1)
        return below + frac * (np.take_along_axis(cdf, k + 1, axis=1) - below)

    def oracle(self, band: NDArray, point: NDArray, n_band: NDArray, n_other: NDArray
               ) -> tuple[NDArray, NDArray, NDArray]:
        """The oracle's step arriving at flat ``point`` on ``band`` with ``n_band`` UAVs in the
        cell serving it there on that band and ``n_other`` on the other band (itself
        included; arrays of one length): (expected rate cost, switch probability, failure
        probability: both bands fail). Needs :meth:`prepare`."""
        if self._cdf is None:
            raise RuntimeError("OracleShareMap.oracle needs prepare() first")
        band = np.asarray(band, dtype=np.intp)
        point = np.asarray(point, dtype=np.intp)
        other = 1 - band
        n = [np.clip(np.asarray(v, dtype=np.int64), 1, self.levels) for v in (n_band, n_other)]
        cap = self.cost_cap
        fail, keep_cost, survival = [], [], []
        for bb, nn in zip((band, other), n, strict=True):
            cdf = self._cdf[bb, point].astype(float)  # (q, bins + 1) each queried row once
            edge = self._level_edge[nn - 1] + 1  # P(x < n), E[1 / x; x < n]
            fail.append(cdf[np.arange(nn.size), edge])
            # E[n / x; x >= n]
            keep_cost.append(nn * (self._cinv[bb, point, -1].astype(float)
                                   - self._cinv[bb, point, edge].astype(float)))
            # P(n / x > t), t beyond c_max too
            survival.append(self._survival(cdf, self._grid_bin[nn - 1], self._grid_frac[nn - 1]))
        s_b, s_o = survival
        both = s_b[:, :self._n_cost] * s_o[:, :self._n_cost]  # P(both costs > t), t <= c_max
        # E[min; both fail] = P(both fail)·1 + Σ_j (t_mid_j − 1) P(min in bin j) + (c_max − 1)
        # P(both capped)
        min_cost = both[:, 0] + (both[:, :-1] - both[:, 1:]) @ (self._t_mid - 1.0) \
            + both[:, -1] * (cap - 1.0)
        # both fail: it switches when n_o / x_o < n_b / x_b (within a grid bin, and where
        # both lie beyond the grid's end, either order is taken as equally likely)
        q_o = s_o[:, :-1] - s_o[:, 1:]  # P(n_o / x_o in grid bin j)
        q_b = s_b[:, :-1] - s_b[:, 1:]
        switch_both = (q_o * (s_b[:, 1:] + 0.5 * q_b)).sum(axis=1) \
            + 0.5 * s_o[:, -1] * s_b[:, -1]
        rate_cost = keep_cost[0] + fail[0] * keep_cost[1] + min_cost
        switch = fail[0] * (1.0 - fail[1]) + switch_both
        return rate_cost, switch, fail[0] * fail[1]

    def alone_costs(self):
        """The one-UAV oracle costs (shares 1 on both bands) at every (band, point), as the
        rule's :class:`~multiuav.sim.band_rules.ExpectedCosts` (needs :meth:`prepare`)."""
        from multiuav.sim.band_rules import ExpectedCosts

        p = np.tile(np.arange(self.n_points), 2)
        b = np.repeat([0, 1], self.n_points)
        one = np.ones(p.size, dtype=np.int64)
        rate, switch, fail = self.oracle(b, p, one, one)
        return ExpectedCosts(rate=rate.reshape(2, -1), fail=fail.reshape(2, -1),
                             switch=switch.reshape(2, -1))

    def arrays(self) -> dict[str, NDArray]:
        """What :meth:`load_arrays` reads back (the run's ``radio_map_estimate.npz``)."""
        ex = self.experienced
        return {"count": self.count, "histogram": self.hist, "inverse_sum": self.inv_sum,
                "edges": self.edges, "experienced_count": ex.count,
                "experienced_cost_sum": ex.cost_sum, "experienced_failures_sum": ex.fail_sum}

    def load_arrays(self, data) -> None:
        """Restore :meth:`arrays` (refused when the bins differ)."""
        if not np.array_equal(np.asarray(data["edges"]), self.edges):
            raise ValueError("the saved oracle map has other histogram bins")
        self.count[:], self.hist[:], self.inv_sum[:] = (data["count"], data["histogram"],
                                                        data["inverse_sum"])
        ex = self.experienced
        ex.count[:], ex.cost_sum[:], ex.fail_sum[:] = (
            data["experienced_count"], data["experienced_cost_sum"],
            data["experienced_failures_sum"])
        self._cdf = self._cinv = None
