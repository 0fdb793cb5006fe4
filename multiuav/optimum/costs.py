"""Expected step costs of one UAV per (band, lattice point), from the radio map (MODEL §14).

With one UAV every other cell interferes on the UAV's band (a = 1, τ = 1, MODEL §8), so the
rate at lattice point p on band b is R = B_b log2(1 + g_0 S / (N_b + Σ_j g_j I_j)) with S the
serving cell's mean RSRP, I_j the interferers' (the scenario's interference scope), and the
fading gains g i.i.d. Gamma(m, 1/m) per link and step (MODEL §6; m per band, by the link's
LoS when ``nakagami_m_los`` ≠ ``nakagami_m_nlos``). Let X = R / R_TH^b and G(u) = P(X < u)
= P(SINR < 2^{u R_TH / B} − 1). The module computes, for both bands and every point:

* ``p_fail`` = G(1) = P(R < R_TH) (a radio failure);
* ``c_rate`` = E[min(R_TH / R, c_max)] = ∫_0^{c_max} G(1/t) dt, split into the part of the
  passing steps ``pass_cost`` = E[min(1/X, c_max); X ≥ 1] and of the failing ones;
* for the failure-aware oracle (``optimal``, MODEL §10) arriving on band b (the other band o):
  ``oracle_keep`` = P(the oracle keeps b) = P(X_b ≥ 1) + P(X_o < X_b < 1) and
  ``oracle_rate_cost`` = E[min(1/X_chosen, c_max)] — the two bands' rates at one point are
  independent (different links, different fading draws).

Method (no Monte Carlo). For integer m the success probability has a closed form: with
g_0 ~ Gamma(m_0, 1/m_0) and Y = N + Σ g_j I_j,
P(SINR ≥ γ) = E[e^{−sY} Σ_{k<m_0} (sY)^k / k!] with s = m_0 γ / S, i.e.
L(s) Σ_{k<m_0} s^k μ_k / k!, where L(s) = e^{−sN} Π_j (1 + s I_j / m_j)^{−m_j} is the Laplace
transform of Y and μ_k its exponentially tilted moments, from the tilted cumulants
κ_1 = N + Σ_j I_j / (1 + s I_j / m_j), κ_n = (n−1)! Σ_j m_j (I_j/m_j / (1 + s I_j/m_j))^n by the
moment recursion μ_n = Σ_{k<n} C(n−1, k) κ_{k+1} μ_{n−1−k} (every term is positive, so there is
no cancellation; sums are taken in log space). For m_0 = 1 (sub-6, Rayleigh) this is
exp(−γN/S) Π_j 1/(1 + γ I_j/S). ``p_fail`` is therefore exact to rounding. The expectations
are integrals over the law of ln SINR, whose density follows from the same moments
(γ dP(SINR < γ)/dγ = L(s) s^{m_0} μ_{m_0} / (m_0 − 1)!): per point and band, bisection finds ln
SINR brackets of the ε- and (1 − ε)-quantiles (ε = 1e-9), and ``nodes``-point Gauss–Legendre
rules integrate over the passing part, the failing part with 1/c_max ≤ X < 1 and, for the
oracle's both-fail terms (which need the other band's CDF at the same X), X < 1/c_max too; the
probability mass left outside the brackets is ≤ 2ε (brackets are searched within −60 … +120
dB SINR; below, every cost is the cap, which P(X < 1/c_max) accounts for exactly).

Error: doubling ``nodes`` from 16 (the default) to 32 on ``paper`` T3 changes ``c_rate``,
``pass_cost`` and ``oracle_rate_cost`` by at most 1.3e-4 and ``oracle_keep`` by 1.1e-4 at the
worst of the 565 614 (band, point) pairs (99.9 % of them below 4e-5), ``p_fail`` not at all
(:func:`quadrature_error`; ``benchmarks/bench_optimum.py --check-nodes`` also flies both
solutions).

Fading off (``channel.fading = False``): X is deterministic and the costs are the indicator /
capped ratio themselves. Not implemented (``NotImplementedError`` naming the setting): the
ergodic rate (``channel.rate = "ergodic"``, a mean over draws has no closed-form law),
non-integer Nakagami m, and ``reward.rate_cost_cap`` < 1 with fading.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from multiuav.config import BAND_NAMES
from multiuav.sim.core import Simulator

__all__ = ["StepCosts", "quadrature_error", "sinr_cdf", "step_costs"]

DEFAULT_NODES = 16
_CHUNK_ELEMENTS = 2_000_000  # points × nodes × cells per chunk (~16 MB per float64 array)


@dataclass(frozen=True)
class StepCosts:
    """(2, P) arrays, band 0 = sub-6; see the module docstring for their definitions."""

    p_fail: NDArray
    c_rate: NDArray
    pass_cost: NDArray
    oracle_keep: NDArray
    oracle_rate_cost: NDArray

    @property
    def both_fail(self) -> NDArray:
        """(P,) P(both bands fail) = the oracle's failure probability at each point."""
        return self.p_fail[0] * self.p_fail[1]

    def oracle_switch(self) -> NDArray:
        """(2, P) P(the oracle switches | arriving on band b)."""
        return 1.0 - self.oracle_keep


def _tilted(gamma: NDArray, signal: NDArray, interferer: NDArray, noise: float,
            m_signal: NDArray, m_interferer, order: int):
    """log L(s), log s and the tilted moments μ_0..μ_order of Y at s = m_0 γ / S.

    gamma (Q, n); signal (n,); interferer (n, C); m_signal (n,) int; m_interferer (n, C) or a
    scalar (the same m on every interfering link). Cells lie on the first axis of the
    temporaries (C, Q, n), so every sum over cells adds whole contiguous slabs."""
    s = (m_signal * gamma) / signal  # (Q, n)
    uniform = np.ndim(m_interferer) == 0
    m_c = m_interferer if uniform else np.asarray(m_interferer).T[:, None, :]  # (C, 1, n)
    x = (interferer.T / (m_interferer if uniform else np.asarray(m_interferer).T))[:, None, :]
    one_sx = s[None] * x
    one_sx += 1.0
    if uniform:
        # Σ_j m log(1 + s x_j) = m log Π_j (1 + s x_j): one log per point (an overflow to inf
        # means L(s) = 0, which is the limit)
        log_l = -s * noise - m_interferer * np.log(np.prod(one_sx, axis=0))
    else:
        log_l = -s * noise - (m_c * np.log(one_sx)).sum(axis=0)
    mu = [None] * (order + 1)
    if order >= 1:
        r = np.divide(x, one_sx, out=one_sx)  # (C, Q, n), overwrites 1 + s x
        weighted = r if uniform else r * m_c  # uniform: the factor m is applied to the sums
        m_sum = m_interferer if uniform else 1.0
        kappa = [None, noise + m_sum * weighted.sum(axis=0)]
        for n in range(2, order + 1):
            weighted = weighted * r
            kappa.append(math.factorial(n - 1) * m_sum * weighted.sum(axis=0))
        mu[0] = np.ones_like(s)
        for n in range(1, order + 1):
            mu[n] = sum(math.comb(n - 1, k) * kappa[k + 1] * mu[n - 1 - k] for k in range(n))
    with np.errstate(divide="ignore"):
        log_s = np.log(s)
    return log_l, log_s, mu


def _cdf(gamma: NDArray, signal, interferer, noise, m_signal, m_interferer) -> NDArray:
    """P(SINR < γ) for thresholds gamma (Q, n) > 0; Nakagami m_signal on the serving link,
    m_interferer on the others (MODEL §6): P(SINR ≥ γ) = L(s) Σ_{k<m_0} s^k μ_k / k!."""
    k_max = int(np.max(m_signal))
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        log_l, log_s, mu = _tilted(gamma, signal, interferer, noise, m_signal, m_interferer,
                                   k_max - 1)
        terms = log_l.copy()[None].repeat(k_max, axis=0)
        for k in range(1, k_max):
            terms[k] += np.where(k < m_signal, k * log_s + np.log(mu[k]) - math.lgamma(k + 1),
                                 -np.inf)
        out = 1.0 - np.exp(np.logaddexp.reduce(terms, axis=0))
    return np.nan_to_num(out, nan=1.0)


def sinr_cdf(gamma, signal, interferer, noise: float, m_signal, m_interferer) -> NDArray:
    """P(SINR < γ) of one link with Nakagami-m fading on every link (integer m).

    Args:
        gamma: (Q, n) SINR thresholds (linear, ≥ 0).
        signal: (n,) mean RSRP of the serving link, mW.  interferer: (n, C) mean RSRP of the
            interferers, mW (0 for cells that do not interfere).  noise: mW.
        m_signal: (n,) Nakagami m of the serving link.  m_interferer: (n, C) or a scalar.
    """
    gamma = np.asarray(gamma, dtype=float)
    positive = np.maximum(gamma, 1e-300)
    return np.where(gamma > 0, _cdf(positive, signal, interferer, noise, np.asarray(m_signal),
                                    m_interferer), 0.0)


@functools.lru_cache(maxsize=8)
def _legendre_nodes(n: int) -> tuple[NDArray, NDArray]:
    """n-point Gauss–Legendre nodes and weights on [−1, 1] (read-only: shared by every call)."""
    x, w = np.polynomial.legendre.leggauss(n)
    x.flags.writeable = w.flags.writeable = False
    return x, w


def _gauss_legendre(lo: NDArray, hi: NDArray, n: int) -> tuple[NDArray, NDArray]:
    """Nodes (Q, n) and weights (Q, n) of n-point Gauss–Legendre on [lo, hi] per point (an
    empty interval lo ≥ hi gets zero weights)."""
    x, w = _legendre_nodes(n)
    width = np.maximum(hi - lo, 0.0)
    return (0.5 * width * (x[:, None] + 1.0) + lo), 0.5 * width * w[:, None]


def _check_supported(scenario) -> None:
    if scenario.channel.fading and scenario.channel.rate != "instantaneous":
        raise NotImplementedError(
            "exact step costs need channel.rate = 'instantaneous'; the ergodic rate "
            "(channel.rate = 'ergodic', a mean of log2(1 + SINR) over draws) has no closed-form "
            "law here")
    if scenario.channel.fading:
        if scenario.reward.rate_cost_cap < 1:
            raise NotImplementedError(
                f"exact step costs with fading need reward.rate_cost_cap >= 1, got "
                f"{scenario.reward.rate_cost_cap!r}")
        for name, band in zip(BAND_NAMES, scenario.bands, strict=True):
            for field in ("nakagami_m_los", "nakagami_m_nlos"):
                m = getattr(band, field)
                if float(m) != int(m):
                    raise NotImplementedError(
                        f"exact step costs need an integer Nakagami m, got bands.{name}.{field}"
                        f" = {m!r}")


#: ln SINR range searched for the ε-quantiles of every link (−60 dB … +120 dB).
_LN_SINR_RANGE = (np.log(1e-6), np.log(1e12))
_TAIL = 1e-9  # ε: the integrals cover ln SINR between the ε- and (1 − ε)-quantiles
_BISECTIONS = 7


def step_costs(scenario, radio_map=None, nodes: int = DEFAULT_NODES, progress: bool = False,
               cache_dir=None) -> StepCosts:
    """Expected step costs of ``scenario`` (its active threshold, its ``reward.rate_cost_cap``)
    on every lattice point, one UAV (MODEL §14). Vectorised over points (chunked)."""
    if isinstance(nodes, bool) or not isinstance(nodes, int) or nodes < 2:
        raise ValueError(f"nodes must be an integer >= 2, got {nodes!r}")
    _check_supported(scenario)
    sim = Simulator(scenario, 1, "smart", radio_map=radio_map, cache_dir=cache_dir)
    cap = float(scenario.reward.rate_cost_cap)
    tables = sim.links
    signal, interferer = tables.signal, tables.interferer  # (2, P), (2, P, C)
    n_points = signal.shape[1]
    # X = R / R_TH = u  <=>  SINR = 2^{u R_TH / B} − 1; and back: u(γ) = log2(1 + γ) B / R_TH
    ratio = sim.threshold_bps / sim.bandwidth_hz  # (2,)
    if not scenario.channel.fading:
        sinr = signal / (sim.noise_mw[:, None] + interferer.sum(axis=-1))
        return _deterministic(np.log2(1.0 + sinr) / ratio[:, None], cap)
    du_of_cell = np.arange(sim.radio_map.n_cells) // sim.n_sectors
    fields = ("p_fail", "c_rate", "pass_cost", "oracle_keep", "oracle_rate_cost")
    out = {k: np.empty((2, n_points)) for k in fields}
    chunk = max(256, _CHUNK_ELEMENTS // (nodes * sim.radio_map.n_cells))
    starts = range(0, n_points, chunk)
    if progress:
        from tqdm.auto import tqdm

        starts = tqdm(starts, desc="step costs", unit="chunk")
    uniform = [sim.m_los[b] == sim.m_nlos[b] for b in range(2)]
    for lo in starts:
        hi = min(lo + chunk, n_points)
        n = hi - lo
        los_cell = tables.los[lo:hi][:, du_of_cell]  # (n, C)
        links = []
        for b in range(2):
            m_sig = np.where(tables.serving_los[b, lo:hi], sim.m_los[b],
                             sim.m_nlos[b]).astype(int)
            m_int = float(sim.m_los[b]) if uniform[b] else np.where(
                los_cell, sim.m_los[b], sim.m_nlos[b]).astype(float)
            links.append((signal[b, lo:hi], interferer[b, lo:hi], sim.noise_mw[b], m_sig,
                          m_int))
        # the quadrature of every link, both bands and the oracle's terms (_link_terms)
        got = _link_terms(links, np.broadcast_to(ratio[:, None], (2, n)), cap, nodes, True)
        for key in fields:
            out[key][:, lo:hi] = got[key]
    return StepCosts(**out)


def _quantiles(cdf, n: int) -> tuple[NDArray, NDArray]:
    """Per point, ln SINR brackets of the ε- and (1 − ε)-quantiles by bisection (the outer
    ends of the final brackets, so the integration range contains them)."""
    lo = np.full((2, n), _LN_SINR_RANGE[0])
    hi = np.full((2, n), _LN_SINR_RANGE[1])
    target = np.array([_TAIL, 1.0 - _TAIL])[:, None]
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        below = cdf(mid) < target
        lo = np.where(below, mid, lo)
        hi = np.where(below, hi, mid)
    return lo[0], hi[1]


def _deterministic(x: NDArray, cap: float) -> StepCosts:
    """Costs without fading: X (2, P) is the rate ratio itself."""
    fail = (x < 1.0).astype(float)
    with np.errstate(divide="ignore"):
        cost = np.minimum(1.0 / x, cap)
    pass_cost = np.where(x >= 1.0, cost, 0.0)
    other = x[::-1]
    # oracle: keep b if it passes, or if both fail and X_b ≥ X_o (a tie keeps the band)
    keep = ((x >= 1.0) | ((other < 1.0) & (x >= other))).astype(float)
    chosen = np.where(keep > 0, cost, cost[::-1])
    return StepCosts(fail, cost, pass_cost, keep, chosen)


def quadrature_error(scenario, radio_map=None, nodes: int = DEFAULT_NODES,
                     cache_dir=None) -> dict[str, float]:
    """Max ``|difference|`` of every cost between ``nodes`` and ``2 · nodes`` quadrature nodes."""
    base = step_costs(scenario, radio_map, nodes, cache_dir=cache_dir)
    fine = step_costs(scenario, radio_map, 2 * nodes, cache_dir=cache_dir)
    return {k: float(np.abs(getattr(base, k) - getattr(fine, k)).max())
            for k in ("p_fail", "c_rate", "pass_cost", "oracle_keep", "oracle_rate_cost")}


def link_costs(links, ratio, cap: float, nodes: int = DEFAULT_NODES,
               oracle: bool = False) -> dict[str, NDArray]:
    """Exact expected step costs of arbitrary links with Nakagami-m fading (module docstring),
    for the coupled model of N UAVs (MODEL §8): interferer powers already scaled by the cells'
    band activities a_j^b and the threshold by the time share (n sharers: ``ratio`` =
    n · R_TH / B), so that R = τ B log2(1 + SINR) < R_TH ⟺ B log2(1 + SINR) < n R_TH.

    Args:
        links: one or two per-band tuples ``(signal (n,) mW, interferer (n, C) mW, noise (n,)
            or scalar mW, m_signal (n,) int, m_interferer (n, C) or scalar)`` of the same n
            links (two: the link on each band at the same positions, for the oracle).
        ratio: (B, n) n_share · R_TH / B_b of each link and band (B = ``len(links)``).
        cap: c_max (``reward.rate_cost_cap`` ≥ 1).
        nodes: Gauss–Legendre nodes per integral (error as for :func:`step_costs`).
        oracle: also the failure-aware oracle's terms of MODEL §10 (needs two bands):
            ``oracle_keep`` and ``oracle_rate_cost`` (2, n), arriving on band b, the two bands'
            rates independent.

    Returns a dict of (B, n) arrays ``p_fail`` = P(R < R_TH), ``c_rate`` =
    E[min(R_TH / R, c_max)], ``pass_cost`` (the passing steps' part of c_rate) and, with
    ``oracle``, ``oracle_keep`` and ``oracle_rate_cost``. With one band, ratio 1 · R_TH / B and
    unscaled interferers this is :func:`step_costs` of those points (the same quadrature).
    """
    ratio = np.atleast_2d(np.asarray(ratio, dtype=float))
    n_bands, n = ratio.shape
    if len(links) != n_bands or (oracle and n_bands != 2):
        raise ValueError(f"link_costs: {len(links)} bands of links for ratio of shape "
                         f"{ratio.shape} (the oracle needs two)")
    out = {k: np.empty((n_bands, n)) for k in ("p_fail", "c_rate", "pass_cost")}
    if oracle:
        out["oracle_keep"], out["oracle_rate_cost"] = np.empty((2, n)), np.empty((2, n))
    if n == 0:
        return out
    n_cells = np.shape(links[0][1])[-1]
    chunk = max(256, _CHUNK_ELEMENTS // (nodes * max(n_cells, 1)))
    for lo in range(0, n, chunk):
        hi = min(lo + chunk, n)
        part = [tuple(np.asarray(x)[lo:hi] if np.ndim(x) else x for x in link)
                for link in links]
        got = _link_terms(part, ratio[:, lo:hi], cap, nodes, oracle)
        for k, v in got.items():
            out[k][:, lo:hi] = v
    return out


def _link_terms(links, ratio: NDArray, cap: float, nodes: int, oracle: bool) -> dict:
    """:func:`link_costs` on one chunk: the quadrature of :func:`step_costs` with a threshold
    ratio per link (the same formulas, the same brackets)."""
    n_bands, n = ratio.shape
    ln2 = np.log(2.0)
    ln_g1 = np.log(np.expm1(ln2 * ratio))  # ln γ at u = 1, (B, n)
    ln_ga = np.log(np.expm1(ln2 * ratio / cap))  # at u = 1 / c_max

    def u_of(ln_gamma, b):
        return np.log1p(np.exp(ln_gamma)) / ln2 / ratio[b]

    def ln_gamma_of(u, b):
        return np.log(np.expm1(ln2 * ratio[b] * u))

    def cdf(b, ln_gamma):
        return _cdf(np.exp(np.atleast_2d(ln_gamma)), *links[b])

    def pdf(b, ln_gamma):
        return _ln_sinr_density(np.exp(ln_gamma), *links[b])

    g1, ga, pass_cost, fail_b, win_b, win_cost_b, win_a = ([None] * n_bands for _ in range(7))
    for b in range(n_bands):
        q_lo, q_hi = _quantiles(lambda v, b=b: cdf(b, v), n)
        g1[b] = cdf(b, ln_g1[b][None])[0]
        ga[b] = cdf(b, ln_ga[b][None])[0]
        v, w = _gauss_legendre(np.maximum(q_lo, ln_g1[b]), np.maximum(q_hi, ln_g1[b]), nodes)
        pass_cost[b] = (w * pdf(b, v) / u_of(v, b)).sum(axis=0)
        v, w = _gauss_legendre(np.clip(q_lo, ln_ga[b], ln_g1[b]),
                               np.clip(q_hi, ln_ga[b], ln_g1[b]), nodes)
        dens = w * pdf(b, v)
        u = u_of(v, b)
        fail_b[b] = (dens / u).sum(axis=0)
        if oracle:
            o = 1 - b
            other_below = cdf(o, ln_gamma_of(u, o))
            win_b[b] = (dens * other_below).sum(axis=0)
            win_cost_b[b] = (dens * other_below / u).sum(axis=0)
            if b == 0:
                v, w = _gauss_legendre(np.minimum(q_lo, ln_ga[b]), np.minimum(q_hi, ln_ga[b]),
                                       nodes)
                win_a[b] = (w * pdf(b, v) * cdf(o, ln_gamma_of(u_of(v, b), o))).sum(axis=0)
    out = {"p_fail": np.stack(g1), "pass_cost": np.stack(pass_cost),
           "c_rate": np.stack([pass_cost[b] + cap * ga[b] + fail_b[b] for b in range(n_bands)])}
    if oracle:
        win_a[1] = ga[0] * ga[1] - win_a[0]
        keep, chosen = [], []
        for b in range(2):
            o = 1 - b
            keep.append(np.clip((1.0 - g1[b]) + (win_a[b] + win_b[b]), 0.0, 1.0))
            chosen.append(pass_cost[b] + g1[b] * pass_cost[o] + cap * win_a[b] + win_cost_b[b]
                          + cap * win_a[o] + win_cost_b[o])
        out["oracle_keep"], out["oracle_rate_cost"] = np.stack(keep), np.stack(chosen)
    return out


def _ln_sinr_density(gamma: NDArray, signal, interferer, noise, m_signal, m_interferer
                     ) -> NDArray:
    """The density of ln SINR at ln γ, γ · dP(SINR < γ)/dγ = L(s) s^{m_0} μ_{m_0} / (m_0 − 1)!
    (Q, n), the lgamma of each integer m_0 looked up."""
    m_signal = np.asarray(m_signal)
    k_max = int(np.max(m_signal))
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        log_l, log_s, mu = _tilted(gamma, signal, interferer, noise, m_signal, m_interferer,
                                   k_max)
        m0 = np.broadcast_to(m_signal, log_s.shape)
        log_mu = np.log(np.choose(m0, mu[: k_max + 1], mode="clip")) if k_max > 1 else (
            np.log(mu[1]))
        lgamma = np.array([math.inf] + [math.lgamma(k) for k in range(1, k_max + 1)])
        out = np.exp(log_l + m0 * log_s + log_mu - lgamma[m0])
    return np.nan_to_num(out, nan=0.0)
