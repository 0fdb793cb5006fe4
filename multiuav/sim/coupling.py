"""N UAVs sharing the DUs: time sharing, band activity and the SINR of every UAV (MODEL §8).

One step, U = the UAVs still flying, b_u / k_u = band and serving cell of UAV u:

* a cell k serving n_k ≥ 1 UAVs gives each 1/n_k of the time (τ_u = 1/n_{k_u}) and in each
  UAV's slot transmits on that UAV's band: ``a_k^b = |{u : k_u = k, b_u = b}| / n_k``;
* a cell serving nobody follows the CU's network band mix: ``a_k^b = |{u ∈ U : b_u = b}| / |U|``;
* ``coupling = "full_buffer"``: every cell transmits on both bands all the time (a = 1);
  UAVs couple only through time sharing.

SINR_u = g_{k_u} P̄_{k_u} / (N_b + Σ_{j ≠ k_u} a_j^b g_j P̄_j) and R_u = τ_u B_b log2(1 + SINR_u).

:func:`evaluate` computes, for every UAV u and *both* bands o, the rate u would get on band o at
its position with every other UAV's band held fixed — the "optimal" oracle's choice and the
``rates_bps`` info — in one vectorised pass (no Python loop over UAVs, cells or links). The
actual rate of u is the entry o = b_u. For N = 1 every interferer has a = 1 and τ = 1: the paper.

Steered mmWave beams (MODEL §5): a busy cell's beam points at the UAV(s) it serves, so the
interference it causes at u is the fixed-beam RSRP times the gain ratio G(beam at v) / G(fixed)
averaged over its served UAVs v (time-weighted); idle cells keep the fixed beam.

Batches: with ``n_episodes = B`` the N "UAVs" are S = B·N flat slots of B independent episodes
(slot s in episode s // N); counts, band mixes and beams then act within each episode only
(keys (episode, band, cell)), so a batch gives each episode exactly what it gets alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from multiuav.config import N_BANDS

__all__ = ["LinkEvaluation", "evaluate"]


@dataclass(slots=True)
class LinkEvaluation:
    """Per UAV u and band option o (shapes (N, 2))."""

    rate_bps: NDArray
    sinr_db: NDArray
    serving_cell: NDArray  # (N, 2) int: the cell that would serve u on band o
    share: NDArray  # (N, 2) time share τ


def evaluate(
    interferer_mw: NDArray,
    signal_mw: NDArray,
    serving_cell: NDArray,
    band: NDArray,
    flying: NDArray,
    fading: NDArray | None,
    noise_mw: NDArray,
    bandwidth_hz: NDArray,
    full_buffer: bool,
    steer_ratio: tuple[NDArray | None, NDArray | None] = (None, None),
    n_episodes: int = 1,
) -> LinkEvaluation:
    """Rates of every UAV on both bands (MODEL §7–§8).

    Args:
        interferer_mw: (2, N, C) mean RSRP (fixed beams, mW) of every cell at each UAV, zero
            for the cells that do not interfere with the UAV's serving cell on that band (the
            serving cell itself, and its co-sited sectors with ``other_dus`` scope).
        signal_mw: (2, N) mean RSRP of the serving cell on each band (steered if steered).
        serving_cell: (2, N) int, the cell each UAV associates with on each band.
        band: (N,) int current band of each UAV (0 = sub6, 1 = mmwave).
        flying: (N,) bool, UAVs in U (still flying; others neither transmit nor count).
        fading: (..., 2, N, C) power gains of every link (leading axes = ergodic draws, whose
            rates are averaged), or None for no fading.
        noise_mw: (2,) noise power per band.  bandwidth_hz: (2,).
        full_buffer: the ``full_buffer`` coupling (a = 1 everywhere).
        steer_ratio: per band, None (fixed beam) or (N_u, N_v) gain ratio at u of the cell
            serving v when that cell's beam points at v, over its fixed-beam gain ((B, N_u,
            N_v) for a batch).
        n_episodes: B; the N axis holds B episodes of N / B slots each (see the module doc).
    """
    k_opt = serving_cell  # (2, N)
    two, n_uavs = k_opt.shape
    if n_episodes == 1:
        lone = np.count_nonzero(flying) <= 1
    else:
        lone = n_uavs == n_episodes or flying.reshape(n_episodes, -1).sum(axis=1).max() <= 1
    if lone:
        # |U| ≤ 1: nobody to share a cell with, every interferer active (a = 1, τ = 1) in both
        # coupling modes — exactly the paper's single-UAV case.
        weight = interferer_mw
        bandwidth = bandwidth_hz[:, None]
        share = None
    else:
        if steer_ratio[0] is None and steer_ratio[1] is None \
                and n_uavs >= FIXED_BEAM_KERNEL_MIN_SLOTS:
            # the same weights bit for bit (tested), cheaper from about a hundred slots
            activity, share = fixed_beam_activity(k_opt, band, flying, full_buffer,
                                                  interferer_mw.shape[2], n_episodes)
        else:
            activity, share = coupled_activity(k_opt, band, flying, full_buffer, steer_ratio,
                                               interferer_mw.shape[2], n_episodes)
        weight = interferer_mw if activity is None else interferer_mw * activity
        bandwidth = share * bandwidth_hz[:, None]
    if fading is None:
        sinr = signal_mw / (noise_mw[:, None] + weight.sum(axis=-1))
        spectral = np.log2(1.0 + sinr)
    else:
        signal = fading[..., _BAND_INDEX[:, None], _uav_index(n_uavs), k_opt] * signal_mw
        # Σ_j g_j w_j in one pass (no (…, 2, N, C) product array); float64 operands, so NumPy
        # neither buffers nor casts and every (draw, band, UAV) sums its C terms alike
        interference = np.einsum("...ouc,ouc->...ou", fading.astype(np.float64, copy=False),
                                 weight)
        sinr = signal / (noise_mw[:, None] + interference)
        spectral = np.log2(1.0 + sinr)
        if spectral.ndim > 2:  # ergodic: average the spectral efficiency over the draws
            spectral = spectral.reshape(-1, two, n_uavs).mean(axis=0)
            sinr = np.exp2(spectral) - 1.0  # SINR equivalent of the averaged rate (info only)
    rate = bandwidth * spectral
    if share is None:
        share = _full_share(n_uavs)
    # SINR 0 is possible: env v1's float32 fading gives a gain of exactly 0 with probability
    # 2^-24 per m = 1 draw (nakagami_gains_f32); its dB value is -inf, not a warning
    with np.errstate(divide="ignore"):
        sinr_db = 10.0 * np.log10(sinr)
    return LinkEvaluation(rate.T, sinr_db.T, k_opt.T, share.T)


#: From this many slots evaluate() uses :func:`fixed_beam_activity` (without steered beams);
#: below, :func:`coupled_activity` (fewer NumPy calls). Both give the same weights.
FIXED_BEAM_KERNEL_MIN_SLOTS = 128
_BAND_INDEX = np.arange(N_BANDS)
_UAV_INDEX: dict[int, NDArray] = {}
_FULL_SHARE: dict[int, NDArray] = {}


def _full_share(n: int) -> NDArray:
    """Cached read-only (2, n) ones: τ = 1 for a lone UAV."""
    share = _FULL_SHARE.get(n)
    if share is None:
        share = _FULL_SHARE[n] = np.ones((N_BANDS, n))
        share.setflags(write=False)
    return share


def _uav_index(n: int) -> NDArray:
    """Cached (1, n) arange (the hot path calls this every step)."""
    idx = _UAV_INDEX.get(n)
    if idx is None:
        idx = _UAV_INDEX[n] = np.arange(n)[None, :]
    return idx


def fixed_beam_activity(
    k_opt: NDArray,
    band: NDArray,
    flying: NDArray,
    full_buffer: bool,
    n_cells: int,
    n_episodes: int = 1,
) -> tuple[NDArray | None, NDArray]:
    """:func:`coupled_activity` without steered beams, from per-episode counts: activity
    (2, N, C) — ``None`` for ``full_buffer`` (a = 1) — and time share τ (2, N).

    Equal to :func:`coupled_activity` (bit for bit: the same integer-valued counts and one
    division each) on every entry that :func:`evaluate` uses, i.e. every cell but u's serving
    cell k_opt[o, u] on option o, whose interferer power is 0 (any finite value is left
    there). For u on option o and a cell j ≠ k_opt[o, u], with cnt[e, b, j] the UAVs of u's
    episode e in U that j serves on band b and n = Σ_b cnt[e, b, j] − [u ∈ U, j = k_u]:
    a = cnt[e, o, j] / n if n > 0 else the idle band mix of u on o. Cost: a few passes over
    (2, N, C) instead of about fifteen.
    """
    n_uavs = k_opt.shape[1]
    per = n_uavs // n_episodes
    uav = np.arange(n_uavs)
    k_cur = k_opt[band, uav]  # (N,)
    flying_f = flying.astype(float)
    episode = uav // per
    cnt = np.bincount((episode * N_BANDS + band) * n_cells + k_cur, weights=flying_f,
                      minlength=n_episodes * N_BANDS * n_cells)
    cnt = cnt.reshape(n_episodes, N_BANDS, n_cells)
    tot = cnt[:, 0] + cnt[:, 1]  # (B, C): UAVs in U served by cell j (either band)
    # τ on option o: 1 / (the others served by k_opt[o, u], plus u)
    own_k = flying_f * (k_opt == k_cur)  # (2, N): u is in U and k_opt[o, u] is its cell
    share = 1.0 / (np.take(tot, episode * n_cells + k_opt) - own_k + 1.0)
    if full_buffer:
        return None, share
    # Idle cells follow u's episode's band mix, u counted once, on option o: the same for
    # every u of a class (0 not in U, 1 in U on sub-6, 2 in U on mmWave) of an episode.
    band_tot = cnt.sum(axis=2)  # (B, 2)
    # (B, 3, 2); the maximum only keeps classes absent from an episode finite
    idle = ((band_tot[:, None, :] - _CLASS_ON + 1.0)
            / np.maximum(band_tot.sum(axis=1)[:, None] - _CLASS_IN_U + 1.0, 1.0)[:, :, None])
    busy = cnt / np.maximum(tot, 1.0)[:, None, :]  # (B, 2, C)
    per_class = np.where((tot == 0)[None, :, None, :], idle.transpose(2, 0, 1)[..., None],
                         busy.transpose(1, 0, 2)[:, :, None, :])  # (2, B, 3, C)
    cls = flying * (1 + band)
    activity = np.take(per_class.reshape(N_BANDS, n_episodes * 3, n_cells), episode * 3 + cls,
                       axis=1)  # (2, N, C)
    # u's own cell k_u on the other option: u has left it, the others remain
    fly = np.flatnonzero(flying)
    j, e = k_cur[fly], episode[fly]
    n_left = np.take(tot, e * n_cells + j) - 1.0  # (F,)
    at = (e * N_BANDS)[None, :] + _BAND_INDEX[:, None]  # (2, F): (episode, option) rows
    left = np.take(cnt, at * n_cells + j) / np.maximum(n_left, 1.0)
    idle_fly = np.take(idle, (e * 3 + cls[fly])[None, :] * N_BANDS + _BAND_INDEX[:, None])
    np.put(activity, (_BAND_INDEX[:, None] * n_uavs + fly) * n_cells + j,
           np.where(n_left > 0, left, idle_fly))
    return activity, share


#: Per class of UAV (0 not in U, 1 in U on sub-6, 2 in U on mmWave): counted on option o, in U.
_CLASS_ON = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
_CLASS_IN_U = np.array([0.0, 1.0, 1.0])


def coupled_activity(
    k_opt: NDArray,
    band: NDArray,
    flying: NDArray,
    full_buffer: bool,
    steer_ratio: tuple[NDArray | None, NDArray | None],
    n_cells: int,
    n_episodes: int = 1,
) -> tuple[NDArray, NDArray]:
    """Activity a_j (2, N, C) of every cell j on band o as seen by u choosing band o, and
    u's time share τ (2, N) on option o, every other UAV's band held fixed (MODEL §8).
    ``n_episodes``: B independent episodes of N / B slots each (module doc)."""
    n_uavs = k_opt.shape[1]
    uav = np.arange(n_uavs)
    k_cur = k_opt[band, uav]  # (N,)
    flying_f = flying.astype(float)
    # cnt[e, b, j]: UAVs in U of episode e served by cell j on band b; cnt_u: u's episode's.
    key = band * n_cells + k_cur
    if n_episodes == 1:
        cnt = np.bincount(key, weights=flying_f, minlength=N_BANDS * n_cells)
        cnt = cnt.reshape(1, N_BANDS, n_cells)
        cnt_u = cnt  # broadcasts over the slots
    else:
        episode = uav // (n_uavs // n_episodes)
        cnt = np.bincount(episode * (N_BANDS * n_cells) + key, weights=flying_f,
                          minlength=n_episodes * N_BANDS * n_cells)
        cnt = cnt.reshape(n_episodes, N_BANDS, n_cells)
        cnt_u = cnt[episode]  # (N, 2, C)
    own = np.zeros((n_uavs, n_cells))
    own[uav, k_cur] = flying_f  # u's own membership, removed for its counterfactuals
    n_others = cnt_u.sum(axis=1) - own  # (N, C)
    joins = k_opt[:, :, None] == np.arange(n_cells)  # (2, N, C): u joins k_opt[o, u]
    n_served = n_others[None] + joins  # (2, N, C)
    share = 1.0 / n_served[_BAND_INDEX[:, None], uav[None, :], k_opt]  # (2, N)
    on_band = (band[None, :] == _BAND_INDEX[:, None]).astype(float)  # (2, N)
    if full_buffer:
        busy = np.ones((N_BANDS, n_uavs, n_cells))
    else:
        # Busy part: UAVs other than u that cell j serves on band o.
        busy = cnt_u.transpose(1, 0, 2) - own[None] * on_band[:, :, None]  # (2, N, C)
    for o, ratio in enumerate(steer_ratio):
        if ratio is None:
            continue
        # Σ_{v ≠ u, v ∈ U, b_v = o (any band if full buffer), k_v = j} ratio[u, v]
        serves = np.zeros((n_uavs, n_cells))
        serves[uav, k_cur] = flying_f if full_buffer else flying_f * on_band[o]
        per = n_uavs // n_episodes
        ratio = ratio.reshape(n_episodes, per, per)
        busy_o = ((ratio * (1.0 - np.eye(per))) @ serves.reshape(n_episodes, per, n_cells)
                  ).reshape(n_uavs, n_cells)  # (N, C)
        if full_buffer:  # busy cells: beam time-averaged over their UAVs; idle: fixed beam
            busy[o] = np.where(n_others > 0, busy_o / np.maximum(n_others, 1.0), 1.0)
        else:
            busy[o] = busy_o
    if full_buffer:
        return busy, share
    # Network band mix seen by u when u is on band o: u counted once, on band o.
    others_on = cnt_u.sum(axis=2).T - flying_f[None, :] * on_band  # (2, N)
    u_size = cnt_u.sum(axis=(1, 2)) - flying_f + 1.0  # (N,)
    idle = (others_on + 1.0) / u_size[None, :]  # (2, N)
    activity = np.where(n_served > 0, busy / np.maximum(n_served, 1.0), idle[:, :, None])
    return activity, share
