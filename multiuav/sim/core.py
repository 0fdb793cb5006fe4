"""The simulator: all episode state in one :class:`SimState`, all randomness handed in.

One core for every view (the PettingZoo env, the Gymnasium single-UAV view, the scripted
baselines). It knows nothing about agents' names or spaces; it works on arrays indexed by UAV.

Step order (MODEL §10): apply the switch (``smart``) or the pending switch (``blind``); move;
evaluate the link at the new position on the resulting band (``optimal`` / ``max_rate`` choose
the band here);
count failure and switch; reward; arrivals terminate, the K-th move truncates.

Random streams per episode (``multiuav.seeding.named_rng(episode_seed, name)``): ``"starts"``
(destinations when they vary, then starts) and ``"fading"`` (every link of both bands, every
step, drawn for all N UAV slots at reset so a UAV's draws do not depend on the others': common
random numbers across policies).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from multiuav.config import BAND_NAMES, Scenario
from multiuav.physics.antenna import array_gain_dbi, sector_angles
from multiuav.physics.channel import noise_power_dbm
from multiuav.physics.linkbudget import db_to_linear, interference_mask
from multiuav.physics.radiomap import RadioMap, get_radio_map
from multiuav.physics.scene import du_positions_m, sector_azimuths_deg
from multiuav.seeding import named_rng
from multiuav.sim.coupling import LinkEvaluation, evaluate
from multiuav.sim.reward import reward_terms, reward_weights

__all__ = ["BAND_POLICIES", "MOVES", "SimState", "Simulator", "StepResult", "oracle_band"]

#: Lattice steps of the six moves (MODEL §9): 0 +x, 1 −x, 2 +y, 3 −y, 4 up, 5 down.
MOVES = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.int64
)
BAND_POLICIES: tuple[str, ...] = ("smart", "blind", "optimal", "max_rate", "sub6", "mmwave")
SUB6, MMWAVE = 0, 1


def oracle_band(rates_bps: NDArray, band: NDArray, threshold_bps: NDArray,
                acted: NDArray) -> NDArray:
    """The ``optimal`` policy's band (MODEL §10, A14): the failure-aware oracle.

    Keep the current band if its rate meets its threshold, else take the other band if that one
    meets its threshold, else the band with the higher R / R_TH (a tie keeps the current band).

    Args:
        rates_bps: (N, 2) each UAV's instantaneous rate on each band at its new position, the
            other UAVs' bands held fixed (``LinkEvaluation.rate_bps``).
        band: (N,) current band (0 sub-6, 1 mmWave).  threshold_bps: (2,) R_TH per band.
        acted: (N,) bool, UAVs that moved this step (the others keep their band).
    Returns:
        (N,) int, the band each UAV transmits on this step.
    """
    uav = np.arange(len(band))
    other = 1 - band
    r_cur, r_oth = rates_bps[uav, band], rates_bps[uav, other]
    t_cur, t_oth = threshold_bps[band], threshold_bps[other]
    # R_o / T_o > R_b / T_b, cross-multiplied (thresholds are > 0) so R = 0 needs no division.
    switch = acted & (r_cur < t_cur) & ((r_oth >= t_oth) | (r_oth * t_cur > r_cur * t_oth))
    return np.where(switch, other, band)


@dataclass
class SimState:
    """Everything that changes during an episode (arrays indexed by UAV slot)."""

    episode_seed: int
    t: int  # moves done
    pos: NDArray  # (N, 3) lattice indices
    dest: NDArray  # (N, 3)
    point: NDArray  # (N,) flat lattice index of pos
    dest_point: NDArray  # (N,) flat lattice index of dest
    band: NDArray  # (N,) 0 = sub6, 1 = mmwave
    flying: NDArray  # (N,) bool: in U (not arrived, not truncated)
    arrived: NDArray  # (N,) bool
    pending_switch: NDArray  # (N,) bool (blind: failure last step)
    n_switches: NDArray  # (N,) int
    n_failures: NDArray  # (N,) int
    fading: NDArray | None  # (K+1, [M,] 2, N, C) LoS (or all) links
    fading_nlos: NDArray | None  # same, NLoS links, when m differs by LoS
    link: LinkEvaluation | None = None  # at the current positions and bands
    history: list = field(default_factory=list)  # (pos, band, failure) per step, for render


@dataclass(slots=True)
class StepResult:
    """Outputs of one step for all N slots (zeros / False for UAVs that did not act)."""

    acted: NDArray  # (N,) bool: flying at the start of the step
    rate_bps: NDArray  # (N,) on the UAV's band
    sinr_db: NDArray  # (N,)
    rates_bps: NDArray  # (N, 2) on each band, others' bands held fixed
    serving_cell: NDArray  # (N,) on the UAV's band
    los: NDArray  # (N,) LoS to the serving DU
    failure: NDArray  # (N,) bool
    switched: NDArray  # (N,) bool
    blocked: NDArray  # (N,) bool: the move would have left the area or height band
    terms: NDArray  # (N, 5) reward terms (time, rate, switch, progress, arrival)
    reward: NDArray  # (N,)
    terminated: NDArray  # (N,) bool: arrived this step
    truncated: NDArray  # (N,) bool: K-th move without arriving


_POWERS: dict[tuple[str, bytes], tuple[NDArray, NDArray]] = {}


def _per_point_powers(radio_map: RadioMap, mask: NDArray) -> tuple[NDArray, NDArray]:
    """Per lattice point and band: every cell's mean RSRP masked to the interferers of the
    serving cell (2, P, C), and the serving cell's RSRP (2, P). Shared by every simulator of
    one radio map and interference scope in the process (read-only)."""
    key = (radio_map.key, mask.tobytes())
    if key not in _POWERS:
        n_points = int(np.prod(radio_map.shape))
        serving = radio_map.serving_cell.reshape(2, n_points).astype(np.intp)
        rsrp = radio_map.rsrp_mw.reshape(2, n_points, -1)
        interferer = rsrp * mask[serving]
        signal = np.take_along_axis(radio_map.serving_rsrp_mw.reshape(2, n_points, -1),
                                    serving[..., None], -1)[..., 0]
        interferer.setflags(write=False)
        signal.setflags(write=False)
        _POWERS.clear()  # keep one scenario's arrays at a time (they are ~70 MB for paper)
        _POWERS[key] = (interferer, signal)
    return _POWERS[key]


_MOVE_TABLES: dict[tuple[int, int, int], tuple[NDArray, NDArray]] = {}


def _move_table(shape: tuple[int, int, int]) -> tuple[NDArray, NDArray]:
    """Lattice coordinates (P, 3) of every flat index and the flat index after each of the six
    moves (P, 6), equal to the start where the move would leave the lattice (MODEL §9)."""
    shape = tuple(int(n) for n in shape)
    if shape not in _MOVE_TABLES:
        _MOVE_TABLES[shape] = _build_move_table(shape)
    return _MOVE_TABLES[shape]


def _build_move_table(shape: tuple[int, int, int]) -> tuple[NDArray, NDArray]:
    coords = np.stack(np.meshgrid(*(np.arange(n) for n in shape), indexing="ij"), axis=-1)
    coords = coords.reshape(-1, 3)
    strides = np.array([shape[1] * shape[2], shape[2], 1])
    target = coords[:, None, :] + MOVES[None, :, :]  # (P, 6, 3)
    inside = np.all((target >= 0) & (target < np.array(shape)), axis=-1)
    flat = target @ strides
    own = np.arange(len(coords))[:, None]
    table = np.where(inside, flat, own).astype(np.intp)
    coords.setflags(write=False)
    table.setflags(write=False)
    return coords, table


class Simulator:
    """N UAVs over one scenario with one band policy (MODEL §7–§10).

    Args:
        scenario: the scenario (physics, episode, reward).
        n_uavs: number of UAVs N ≥ 1.
        band_policy: ``smart`` | ``blind`` | ``optimal`` | ``max_rate`` | ``sub6`` | ``mmwave``.
        radio_map: a prebuilt map (default: :func:`~multiuav.physics.radiomap.get_radio_map`).
        record_history: keep (positions, bands, failures) of every step in ``state.history``
            (for rendering).
    """

    def __init__(
        self,
        scenario: Scenario,
        n_uavs: int = 1,
        band_policy: str = "smart",
        radio_map: RadioMap | None = None,
        cache_dir: str | None = None,
        record_history: bool = False,
    ) -> None:
        if isinstance(n_uavs, bool) or not isinstance(n_uavs, int | np.integer) or n_uavs < 1:
            raise ValueError(f"n_uavs must be an integer >= 1, got {n_uavs!r}")
        if band_policy not in BAND_POLICIES:
            raise ValueError(f"band_policy must be one of {BAND_POLICIES}, got {band_policy!r}")
        self.scenario = scenario
        self.record_history = record_history
        self.n_uavs = int(n_uavs)
        self.band_policy = band_policy
        self.radio_map = radio_map if radio_map is not None else get_radio_map(
            scenario, cache_dir=cache_dir
        )
        self.shape = np.array(scenario.area.shape)
        self.max_moves = scenario.episode.max_moves
        self.mask = interference_mask(scenario)
        bands = list(scenario.bands)
        self.noise_mw = np.array(
            [db_to_linear(noise_power_dbm(b.bandwidth_hz, b.noise_figure_db)) for b in bands]
        )
        self.bandwidth_hz = np.array([b.bandwidth_hz for b in bands])
        self.threshold_bps = np.array(scenario.threshold_bps)
        self.m_los = np.array([b.nakagami_m_los for b in bands])
        self.m_nlos = np.array([b.nakagami_m_nlos for b in bands])
        self.full_buffer = scenario.network.coupling == "full_buffer"
        self.steered = [b.beam == "steered" for b in bands]
        self.n_sectors = scenario.network.n_sectors
        self.du_xyz = du_positions_m(scenario)
        self.sector_az = sector_azimuths_deg(scenario)
        self.origin_m = np.array([0.0, 0.0, scenario.area.h_min_m])
        self._uav = np.arange(self.n_uavs)
        self._no_uav = np.zeros(self.n_uavs, dtype=bool)
        # Flat views of the radio map: one gather per quantity and step.
        rm = self.radio_map
        n_points = int(np.prod(rm.shape))
        _nx, ny, nh = rm.shape
        self._lattice_strides = np.array([ny * nh, nh, 1])
        self._serving_flat = rm.serving_cell.reshape(2, n_points).astype(np.intp)
        self._interferer_flat, self._signal_flat = _per_point_powers(rm, self.mask)
        self._los_flat = rm.los.reshape(n_points, -1)
        # LoS of the link to the serving DU, per band and point (one gather per step).
        self._serving_los_flat = np.take_along_axis(
            self._los_flat[None], self._serving_flat[..., None] // self.n_sectors, -1)[..., 0]
        self._any_steered = any(b.beam == "steered" for b in scenario.bands)
        self._coords, self._next_point = _move_table(rm.shape)
        self._no_steering = (None, None)
        reward = scenario.reward
        self._weights = reward_weights(reward)
        self.step_m = scenario.area.step_m
        dest = scenario.episode.destination_m
        self.fixed_dest = None if dest is None else self.to_lattice(np.array(dest)[None])[0]

    def __reduce__(self):
        # Derived arrays (radio-map views, move table) are rebuilt, not pickled; the radio map
        # itself pickles as its scenario (and is fetched from the cache when unpickled).
        return (Simulator, (self.scenario, self.n_uavs, self.band_policy, self.radio_map, None,
                            self.record_history))

    # ------------------------------------------------------------------ coordinates
    def to_metres(self, lattice: NDArray) -> NDArray:
        return lattice * self.step_m + self.origin_m

    def to_lattice(self, points_m: NDArray) -> NDArray:
        """Lattice indices of positions in metres; ValueError if a point is off the lattice."""
        ix, iy, ih = self.radio_map.index_of(points_m)
        return np.stack([ix, iy, ih], axis=-1).astype(np.int64)

    # ------------------------------------------------------------------ reset
    def reset(
        self,
        episode_seed: int,
        starts: dict[int, NDArray] | None = None,
        destinations: dict[int, NDArray] | None = None,
        bands: dict[int, int] | None = None,
    ) -> SimState:
        """A new episode; ``starts`` / ``destinations`` (lattice indices) / ``bands`` override
        the drawn values for the given UAV slots."""
        n = self.n_uavs
        rng = named_rng(episode_seed, "starts")
        if self.fixed_dest is not None:
            dest = np.repeat(self.fixed_dest[None], n, axis=0)
        else:
            dest = np.stack([rng.integers(0, s, size=n) for s in self.shape], axis=-1)
        for u, d in (destinations or {}).items():
            dest[u] = d
        pos = self._draw_starts(rng, dest)
        for u, p in (starts or {}).items():
            pos[u] = p
        same = np.all(pos == dest, axis=1)
        if np.any(same):
            u = int(np.flatnonzero(same)[0])
            raise ValueError(
                f"uav_{u}: start equals destination {tuple(self.to_metres(dest[u]).tolist())}"
            )
        initial = BAND_NAMES.index(self.scenario.episode.initial_band)
        if self.band_policy in ("sub6", "mmwave"):
            initial = BAND_NAMES.index(self.band_policy)
        band = np.full(n, initial, dtype=np.int64)
        for u, b in (bands or {}).items():
            band[u] = b
        fading, fading_nlos = self._draw_fading(named_rng(episode_seed, "fading"))
        state = SimState(
            episode_seed=int(episode_seed), t=0, pos=pos, dest=dest,
            point=pos @ self._lattice_strides, dest_point=dest @ self._lattice_strides, band=band,
            flying=np.ones(n, dtype=bool), arrived=np.zeros(n, dtype=bool),
            pending_switch=np.zeros(n, dtype=bool), n_switches=np.zeros(n, dtype=np.int64),
            n_failures=np.zeros(n, dtype=np.int64), fading=fading, fading_nlos=fading_nlos,
        )
        state.link = self._links(state, 0, state.flying)
        if self.record_history:
            state.history.append((pos.copy(), band.copy(), np.zeros(n, dtype=bool)))
        return state

    def _draw_starts(self, rng: np.random.Generator, dest: NDArray) -> NDArray:
        """Uniform over lattice points at Manhattan distance [min, max] of the destination
        (horizontal), at a uniform height level (MODEL §9). Rejection sampling, vectorised."""
        ep = self.scenario.episode
        lo = int(np.ceil(ep.start_min_manhattan_m / self.step_m - 1e-9))
        hi = int(np.floor(ep.start_max_manhattan_m / self.step_m + 1e-9))
        n = len(dest)
        pos = np.zeros((n, 3), dtype=np.int64)
        todo = np.arange(n)
        for _ in range(10_000):
            if todo.size == 0:
                break
            offset = rng.integers(-hi, hi + 1, size=(todo.size, 2))
            manhattan = np.abs(offset).sum(axis=1)
            xy = dest[todo, :2] + offset
            ok = (manhattan >= lo) & (manhattan <= hi) & np.all(
                (xy >= 0) & (xy < self.shape[:2]), axis=1
            )
            pos[todo[ok], :2] = xy[ok]
            todo = todo[~ok]
        if todo.size:
            raise ValueError(
                f"no start within Manhattan distance [{ep.start_min_manhattan_m}, "
                f"{ep.start_max_manhattan_m}] m of destination "
                f"{self.to_metres(dest[todo[0]])} inside the area"
            )
        pos[:, 2] = rng.integers(0, self.shape[2], size=n)
        return pos

    def _draw_fading(self, rng: np.random.Generator):
        if not self.scenario.channel.fading:
            return None, None
        draws = () if self.scenario.channel.rate == "instantaneous" else (
            self.scenario.channel.ergodic_draws,
        )
        shape = (self.max_moves + 1, *draws, self.n_uavs, self.radio_map.n_cells)
        los = np.stack([rng.gamma(m, 1.0 / m, size=shape) for m in self.m_los], axis=-3)
        if np.array_equal(self.m_los, self.m_nlos):
            return los, None
        nlos = np.stack([rng.gamma(m, 1.0 / m, size=shape) for m in self.m_nlos], axis=-3)
        return los, nlos

    # ------------------------------------------------------------------ links
    def _links(self, state: SimState, t: int, flying: NDArray) -> LinkEvaluation:
        point = state.point
        fading = None
        if state.fading is not None:
            fading = state.fading[t]
            if state.fading_nlos is not None:
                los_cells = np.repeat(self._los_flat[point], self.n_sectors, axis=-1)  # (N, C)
                fading = np.where(los_cells, fading, state.fading_nlos[t])
        serving_cell = self._serving_flat[:, point]
        ratios = self._no_steering
        if self._any_steered and self.n_uavs > 1:
            ratios = tuple(
                self._steer_ratio(state.pos, serving_cell[b], b) if self.steered[b] else None
                for b in range(2)
            )
        return evaluate(
            self._interferer_flat[:, point], self._signal_flat[:, point], serving_cell,
            state.band, flying, fading, self.noise_mw, self.bandwidth_hz, self.full_buffer,
            ratios,
        )

    def _steer_ratio(self, pos: NDArray, serving: NDArray, b: int) -> NDArray:
        """(N_u, N_v): gain at u of v's serving cell with its beam on v, over its fixed gain."""
        band = self.scenario.bands[b]
        points = self.to_metres(pos)
        theta, phi = sector_angles(self.du_xyz, points, self.sector_az)  # (N, D), (N, D, S)
        du_v, sec_v = serving // self.n_sectors, serving % self.n_sectors
        theta_u = theta[:, du_v]  # (N_u, N_v)
        phi_u = phi[:, du_v, sec_v]
        v = np.arange(len(pos))
        tilt = theta[v, du_v] - 90.0
        scan = np.clip(phi[v, du_v, sec_v], -band.max_scan_deg, band.max_scan_deg)
        steer = array_gain_dbi(theta_u, phi_u, band.n_rows, band.n_cols, tilt, scan)
        fixed = array_gain_dbi(theta_u, phi_u, band.n_rows, band.n_cols, band.tilt_deg, 0.0)
        return db_to_linear(steer - fixed)

    # ------------------------------------------------------------------ step
    def step(self, state: SimState, moves: NDArray, switch: NDArray | None = None) -> StepResult:
        """Advance every flying UAV by one move (in place).

        ``moves``: (N,) ints in 0..5 (entries of UAVs not flying are ignored); ``switch``:
        (N,) bool switch requests, used by the ``smart`` policy only.
        """
        acted = state.flying
        if not acted.any():
            raise RuntimeError("step() called after every UAV has finished; call reset()")
        uav = self._uav
        if self.band_policy == "smart" and switch is not None:
            switched = acted & switch
        elif self.band_policy == "blind":
            switched = acted & state.pending_switch
        else:
            switched = self._no_uav
        band = state.band ^ switched  # 0 <-> 1

        point = state.point
        target = self._next_point[point, moves]  # == point where the move is blocked
        blocked = acted & (target == point)
        shaping = self.scenario.reward.progress
        if shaping:
            before = np.abs(state.pos - state.dest).sum(axis=1)
        point = np.where(acted, target, point)
        pos = self._coords[point]
        state.point, state.pos, state.band, state.t = point, pos, band, state.t + 1

        link = self._links(state, state.t, acted)
        if self.band_policy in ("optimal", "max_rate"):
            rates = link.rate_bps
            if self.band_policy == "optimal":
                better = oracle_band(rates, band, self.threshold_bps, acted) != band
            else:
                better = acted & (rates[uav, 1 - band] > rates[uav, band])
            if better.any():
                band = state.band = band ^ better
                switched = better
                if self.n_uavs > 1:  # the others' bands changed too: final rates use them all
                    link = self._links(state, state.t, acted)
        state.link = link

        rate = link.rate_bps[uav, band]
        threshold = self.threshold_bps[band]
        failure = (rate < threshold) & acted
        if self.band_policy == "blind":
            state.pending_switch = failure
        state.n_switches = state.n_switches + switched
        state.n_failures = state.n_failures + failure

        progress = before - np.abs(pos - state.dest).sum(axis=1) if shaping else 0.0
        arrived = (point == state.dest_point) & acted
        terms = reward_terms(self.scenario.reward, acted, progress, rate, threshold, switched,
                             arrived)
        flying = acted & ~arrived
        truncated = flying if state.t >= self.max_moves else self._no_uav
        state.arrived = state.arrived | arrived
        state.flying = flying & ~truncated
        serving = self._serving_flat[band, point]
        los = self._serving_los_flat[band, point]
        if self.record_history:
            state.history.append((pos.copy(), band.copy(), failure))
        return StepResult(
            acted, rate * acted, link.sinr_db[uav, band], link.rate_bps * acted[:, None],
            serving, los, failure, switched, blocked, terms, terms @ self._weights, arrived,
            truncated,
        )
