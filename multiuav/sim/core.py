"""The simulator: all episode state in one :class:`SimState`, all randomness handed in.

One core for every view (the PettingZoo env, the Gymnasium single-UAV view, the scripted
baselines). It knows nothing about agents' names or spaces; it works on arrays indexed by UAV.

Step order (MODEL §10): apply the switch (``smart``) or the pending switch (``blind``); move;
evaluate the link at the new position on the resulting band (``optimal`` / ``max_rate`` choose
the band here; each policy is a :mod:`multiuav.sim.band_rules` rule);
count failure and switch; reward; arrivals terminate, the K-th move truncates.

Random streams per episode (``multiuav.seeding.named_rng(episode_seed, name)``): ``"starts"``
(destinations when they vary, then starts) and ``"fading"`` (every link of both bands, every
step, drawn for all N UAV slots at reset so a UAV's draws do not depend on the others': common
random numbers across policies). The fading stream (env v1): for each link kind (LoS / all
links, then NLoS when m differs), :func:`~multiuav.physics.channel.nakagami_gains_f32` of the
bands' m, slot-major (N, K+1, [M,] 2, C) (UAV, step, [draw,] band, cell); float32 gains.

Batches: :class:`BatchState` holds B independent episodes of the same N slots each, flat
(S = B·N slots; slot s belongs to episode s // N, each episode keeps its own t, seed and fading
draws). :meth:`Simulator.reset_episodes` / :meth:`Simulator.step_batch` advance it with the very
code of :meth:`Simulator.reset` / :meth:`Simulator.step` (one physics: a :class:`SimState` is
the B = 1 case; the coupling of MODEL §8 acts within each episode only).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from multiuav.config import N_BANDS, Scenario
from multiuav.physics.antenna import array_gain_dbi, sector_angles
from multiuav.physics.channel import nakagami_gains_f32, noise_power_dbm
from multiuav.physics.linkbudget import db_to_linear
from multiuav.physics.radiomap import RadioMap, get_radio_map
from multiuav.physics.scene import scene_of
from multiuav.seeding import named_pcg64_states, named_rng
from multiuav.sim.band_rules import BAND_RULES, BandRule, band_rule, oracle_band, switch_band
from multiuav.sim.coupling import LinkEvaluation, evaluate
from multiuav.sim.lattice import MOVES, Lattice, LinkTables
from multiuav.sim.problem import DecisionProblem
from multiuav.sim.reward import REWARD_TERMS, reward_terms, reward_weights
from multiuav.sim.state import _SLOT_FIELDS, BatchState, SimState, StepResult, _false, _index

__all__ = ["BAND_POLICIES", "MOVES", "BatchState", "SimState", "Simulator", "StepResult",
           "oracle_band"]

#: The registered band policies (:data:`multiuav.sim.band_rules.BAND_RULES`) at import.
BAND_POLICIES: tuple[str, ...] = tuple(BAND_RULES)


#: Resets of at least this many episodes hash their seeds together (cheaper from about 6).
_VECTOR_SEEDS_MIN = 8


class Simulator:
    """N UAVs over one scenario with one band policy (MODEL §7–§10).

    Args:
        scenario: the scenario (physics, episode, reward).
        n_uavs: number of UAVs N ≥ 1.
        band_policy: a registered band rule (:mod:`multiuav.sim.band_rules`): ``smart`` |
            ``blind`` | ``optimal`` | ``max_rate`` | ``sub6`` | ``mmwave``.
        radio_map: a prebuilt map (default: :func:`~multiuav.physics.radiomap.get_radio_map`).
        record_history: keep (positions, bands, failures) of every step in ``state.history``
            (for rendering).

    One episode: :meth:`reset` → :class:`SimState`, :meth:`step`. B episodes at once:
    :meth:`batch_state`, :meth:`reset_episodes`, :meth:`step_batch` on a :class:`BatchState`
    (the same step code; ``multiuav.vector_env`` uses them).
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
        self.rule: BandRule = band_rule(band_policy)  # ValueError for an unknown name
        self.scenario = scenario
        self.record_history = record_history
        self.n_uavs = int(n_uavs)
        self.band_policy = band_policy
        self.radio_map = radio_map if radio_map is not None else get_radio_map(
            scenario, cache_dir=cache_dir
        )
        self.shape = np.array(scenario.area.shape)
        self._shape_column = self.shape[:, None]
        self.max_moves = scenario.episode.max_moves
        self.scene = scene_of(scenario)
        self.mask = self.scene.interference_mask
        bands = list(scenario.bands)
        self.noise_mw = np.array(
            [db_to_linear(noise_power_dbm(b.bandwidth_hz, b.noise_figure_db)) for b in bands]
        )
        self.bandwidth_hz = np.array([b.bandwidth_hz for b in bands])
        self.threshold_bps = np.array(scenario.threshold_bps)
        self.m_los = np.array([b.nakagami_m_los for b in bands])
        self.m_nlos = np.array([b.nakagami_m_nlos for b in bands])
        self._same_m = bool(np.array_equal(self.m_los, self.m_nlos))
        self.full_buffer = scenario.network.coupling == "full_buffer"
        self.steered = [b.beam == "steered" for b in bands]
        self.n_sectors = scenario.network.n_sectors
        self.du_xyz = self.scene.du_xyz
        self.sector_az = self.scene.sector_az_deg
        self.origin_m = np.array([0.0, 0.0, scenario.area.h_min_m])
        self._uav = np.arange(self.n_uavs)
        self._no_uav = np.zeros(self.n_uavs, dtype=bool)
        # Flat views of the radio map: one gather per quantity and step.
        rm = self.radio_map
        n_points = int(np.prod(rm.shape))
        self.lattice = Lattice.of(scenario)
        if self.lattice.shape != tuple(rm.shape):
            raise ValueError(f"radio map shape {rm.shape} does not match the scenario's "
                             f"lattice {self.lattice.shape}")
        self._lattice_strides = self.lattice.strides
        self._serving_flat = rm.serving_cell.reshape(N_BANDS, n_points).astype(np.intp)
        self._interferer_flat, self._signal_flat = rm.point_powers(self.mask)  # views of:
        self._point_record = rm.point_record(self.mask)  # (P, 2, C + 1)
        self._los_flat = rm.los.reshape(n_points, -1)
        # LoS of the link to the serving DU, per band and point (one gather per step).
        self._serving_los_flat = np.take_along_axis(
            self._los_flat[None], self._serving_flat[..., None] // self.n_sectors, -1)[..., 0]
        self._any_steered = any(b.beam == "steered" for b in scenario.bands)
        self._coords, self._next_point = self.lattice.coords, self.lattice.next_point
        self._next_point_flat = self._next_point.reshape(-1)
        self._n_points = n_points
        self._no_steering = (None, None)
        reward = scenario.reward
        self._weights = reward_weights(reward)
        self.step_m = scenario.area.step_m
        dest = scenario.episode.destination_m
        self.fixed_dest = None if dest is None else self.to_lattice(np.array(dest)[None])[0]
        self.problem = DecisionProblem(scenario, band_policy, self.fixed_dest)
        self.links = LinkTables(
            serving_cell=self._serving_flat, signal=self._signal_flat,
            interferer=self._interferer_flat, los=self._los_flat,
            serving_los=self._serving_los_flat, noise_mw=self.noise_mw,
            bandwidth_hz=self.bandwidth_hz, threshold_bps=self.threshold_bps, m_los=self.m_los,
            m_nlos=self.m_nlos, n_sectors=self.n_sectors,
            rate_cost_cap=float(scenario.reward.rate_cost_cap))
        self._reused_rngs: tuple[np.random.Generator, np.random.Generator] | None = None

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
        pos, dest, band, fading, fading_nlos = self._draw_episode(episode_seed, starts,
                                                                  destinations, bands)
        # the documented (K+1, [M,] 2, N, C) views of the slot-major draws
        fading, fading_nlos = (None if f is None else np.moveaxis(f, 0, -2)
                               for f in (fading, fading_nlos))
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

    def _draw_episode(self, episode_seed, starts=None, destinations=None, bands=None,
                      fading_out=None, fading_nlos_out=None, rngs=None):
        """Destinations, starts, initial bands (N, 3), (N, 3), (N,) and the fading draws of one
        episode: everything random in it, from its seed alone (streams ``starts``, ``fading``,
        or ``rngs``, the two generators already at those streams' start; the gains are
        written into ``fading_out`` / ``fading_nlos_out`` when given)."""
        n = self.n_uavs
        rng, rng_fading = rngs if rngs is not None else (named_rng(episode_seed, "starts"),
                                                           None)
        if self.fixed_dest is not None:
            dest = np.repeat(self.fixed_dest[None], n, axis=0)
        else:
            # one call, the draws of x (N), y (N), h (N) in turn (per-element bounds draw the
            # same values as one call per axis)
            dest = rng.integers(0, self._shape_column, size=(3, n)).T
        for u, d in (destinations or {}).items():
            dest[u] = d
        pos = self.draw_starts(rng, dest)
        for u, p in (starts or {}).items():
            pos[u] = p
        same = (pos == dest).all(axis=1)
        if same.any():
            u = int(np.flatnonzero(same)[0])
            raise ValueError(
                f"uav_{u}: start equals destination {tuple(self.to_metres(dest[u]).tolist())}"
            )
        band = np.full(n, self.rule.initial_band(self.scenario), dtype=np.int64)
        for u, b in (bands or {}).items():
            band[u] = b
        if rng_fading is None:
            rng_fading = named_rng(episode_seed, "fading")
        fading, fading_nlos = self._draw_fading(rng_fading, fading_out, fading_nlos_out)
        return pos, dest, band, fading, fading_nlos

    def start_facts(self, state: SimState | BatchState) -> StepResult:
        """The link facts at the current positions and bands of every slot, as the
        :class:`StepResult` of a step that moved nobody (after :meth:`reset` /
        :meth:`reset_episodes`: the start). ``acted`` is ``state.flying``; rates, SINR,
        serving cell, LoS and failure are those of ``state.link`` on each slot's band
        (not masked by ``acted``); switched / blocked / terminated / truncated are False and
        the reward and its terms 0."""
        link, band, point = state.link, state.band, state.point
        n_slots = len(band)
        uav = _index(n_slots)
        rate = link.rate_bps[uav, band]
        serving = link.serving_cell[uav, band]
        no = _false(n_slots)
        return StepResult(
            acted=state.flying.copy(), rate_bps=rate, sinr_db=link.sinr_db[uav, band],
            rates_bps=link.rate_bps, serving_cell=serving,
            los=self._los_flat[point, serving // self.n_sectors],
            failure=rate < self.threshold_bps[band], switched=no, blocked=no,
            terms=np.zeros((n_slots, len(REWARD_TERMS))), reward=np.zeros(n_slots),
            terminated=no, truncated=no,
        )

    # ------------------------------------------------------------------ batches
    def batch_state(self, n_episodes: int, fading_rng: np.random.Generator | None = None
                    ) -> BatchState:
        """An empty :class:`BatchState` of ``n_episodes`` episodes (every slot finished); fill
        it with :meth:`reset_episodes` (episode seeds: each row replays an env episode).

        ``fading_rng``: a batch with fresh fading instead, for learners that fly millions of
        episodes and need no episode of their own to replay: every step's gains are drawn
        from this generator when the step needs them (i.i.d. over steps and links, the same
        law, MODEL §6), nothing is stored; fill it with :meth:`restart_episodes`."""
        if isinstance(n_episodes, bool) or not isinstance(n_episodes, int | np.integer) \
                or n_episodes < 1:
            raise ValueError(f"n_episodes must be an integer >= 1, got {n_episodes!r}")
        b = int(n_episodes)
        s = b * self.n_uavs
        fading = fading_nlos = None
        if self.scenario.channel.fading and fading_rng is None:
            draws = () if self.scenario.channel.rate == "instantaneous" else (
                self.scenario.channel.ergodic_draws,
            )
            shape = (s, self.max_moves + 1, *draws, N_BANDS, self.radio_map.n_cells)
            fading = np.zeros(shape, dtype=np.float32)
            if not self._same_m:
                fading_nlos = np.zeros(shape, dtype=np.float32)
        zeros = np.zeros(s, dtype=np.int64)
        state = BatchState(
            n_episodes=b, episode_seed=np.zeros(b, dtype=np.int64), t=zeros.copy(),
            pos=np.zeros((s, 3), dtype=np.int64), dest=np.zeros((s, 3), dtype=np.int64),
            point=zeros.copy(), dest_point=zeros.copy(), band=zeros.copy(),
            flying=np.zeros(s, dtype=bool), arrived=np.zeros(s, dtype=bool),
            pending_switch=np.zeros(s, dtype=bool), n_switches=zeros.copy(),
            n_failures=zeros.copy(), fading=fading, fading_nlos=fading_nlos,
        )
        state.fading_rng = fading_rng
        per_band = (s, N_BANDS)
        state.link = LinkEvaluation(np.zeros(per_band), np.zeros(per_band),
                                    np.zeros(per_band, dtype=np.intp), np.ones(per_band))
        return state

    def reset_episodes(self, state: BatchState, episodes, seeds,
                       overrides: list[tuple[dict | None, dict | None, dict | None]] | None = None
                       ) -> NDArray:
        """Start new episodes in rows ``episodes`` of ``state`` (in place), with episode seeds
        ``seeds``: row b then holds exactly the episode ``reset(seed)`` would (same starts,
        destinations, bands and fading draws). ``overrides``: per episode, None or the
        ``(starts, destinations, bands)`` of :meth:`reset`. Returns the slots of those rows."""
        n = self.n_uavs
        episodes = np.asarray(episodes, dtype=np.intp).reshape(-1)
        seeds = [int(x) for x in np.asarray(seeds).reshape(-1)]
        if len(seeds) != len(episodes):
            raise ValueError(f"expected one seed per episode ({len(episodes)}), got {len(seeds)}")
        if overrides is not None and len(overrides) != len(episodes):
            raise ValueError(f"expected one override per episode ({len(episodes)}), got "
                             f"{len(overrides)}")
        if state.fading_rng is not None:
            raise ValueError("a batch with fresh fading has no episode seeds; start its "
                             "episodes with restart_episodes()")
        # Copy before writing: a StepResult of the last step may share these arrays.
        for name in _SLOT_FIELDS:
            setattr(state, name, getattr(state, name).copy())
        rngs = self._episode_rngs(seeds)
        for i, (b, seed) in enumerate(zip(episodes.tolist(), seeds, strict=True)):
            sl = slice(b * n, (b + 1) * n)
            # the row's fading: the batch's (N, K+1, [M,] 2, C) rows, drawn in place
            views = [None if f is None else f[sl] for f in (state.fading, state.fading_nlos)]
            given = (overrides[i] if overrides is not None else None) or (None, None, None)
            pos, dest, band, _, _ = self._draw_episode(seed, *given, fading_out=views[0],
                                                       fading_nlos_out=views[1],
                                                       rngs=next(rngs))
            state.pos[sl], state.dest[sl], state.band[sl] = pos, dest, band
            state.episode_seed[b] = seed
        slots = (episodes[:, None] * n + _index(n)).reshape(-1)
        fading = fading_nlos = None
        if state.fading is not None:  # the start links' draws (row 0 of each new episode)
            fading = np.ascontiguousarray(np.moveaxis(state.fading[slots, 0], 0, -2),
                                          dtype=np.float64)
            if state.fading_nlos is not None:
                fading_nlos = np.ascontiguousarray(
                    np.moveaxis(state.fading_nlos[slots, 0], 0, -2), dtype=np.float64)
        self._start_rows(state, slots, len(episodes), fading, fading_nlos)
        return slots

    def restart_episodes(self, state: BatchState, episodes, rng: np.random.Generator,
                         destinations=None) -> NDArray:
        """Start new episodes in rows ``episodes`` of a fresh-fading batch
        (:meth:`batch_state` with ``fading_rng``), in place: destinations (where they vary)
        and starts drawn from ``rng`` for all rows at once, from the distribution of MODEL §9,
        on the initial band. ``destinations``: (slots, 3) lattice indices, one per slot of
        those rows, instead of the drawn ones (only where the scenario draws them; the starts
        are then drawn around them). Returns the slots of those rows."""
        if state.fading_rng is None and self.scenario.channel.fading:
            raise ValueError("restart_episodes() needs a batch with fresh fading "
                             "(batch_state(..., fading_rng=...)); use reset_episodes()")
        n = self.n_uavs
        episodes = np.asarray(episodes, dtype=np.intp).reshape(-1)
        slots = (episodes[:, None] * n + _index(n)).reshape(-1)
        if destinations is not None:
            if self.fixed_dest is not None:
                raise ValueError(f"scenario {self.scenario.name!r} has a fixed destination; "
                                 "restart_episodes() takes destinations only where they vary")
            destinations = np.asarray(destinations)
            if destinations.shape != (slots.size, 3) or not np.issubdtype(
                    destinations.dtype, np.integer) or (destinations < 0).any() or (
                    destinations >= self.shape).any():
                raise ValueError(f"destinations must be ({slots.size}, 3) lattice indices "
                                 f"inside {tuple(self.shape.tolist())}, one per slot; got "
                                 f"shape {destinations.shape}")
        for name in _SLOT_FIELDS:
            setattr(state, name, getattr(state, name).copy())
        if self.fixed_dest is not None:
            dest = np.repeat(self.fixed_dest[None], slots.size, axis=0)
        elif destinations is not None:
            dest = destinations.astype(np.int64)
        else:
            dest = rng.integers(0, self._shape_column, size=(3, slots.size)).T
        state.dest[slots] = dest
        state.pos[slots] = self.draw_starts(rng, dest)
        state.band[slots] = self.rule.initial_band(self.scenario)
        self._start_rows(state, slots, len(episodes), *self._fresh_fading(state, slots.size))
        return slots

    def _start_rows(self, state: BatchState, slots: NDArray, n_episodes: int, fading,
                    fading_nlos) -> None:
        """The start bookkeeping of new episodes in ``slots`` (their positions, destinations
        and bands set) and their start links, evaluated together (each episode on its own)."""
        state.point[slots] = state.pos[slots] @ self._lattice_strides
        state.dest_point[slots] = state.dest[slots] @ self._lattice_strides
        state.t[slots] = 0
        state.flying[slots] = True
        state.arrived[slots] = False
        state.pending_switch[slots] = False
        state.n_switches[slots] = 0
        state.n_failures[slots] = 0
        link = self._evaluate_links(state.point[slots], state.pos[slots], state.band[slots],
                                    state.flying[slots], fading, fading_nlos, n_episodes)
        for name in ("rate_bps", "sinr_db", "serving_cell", "share"):
            merged = np.array(getattr(state.link, name))  # the step's arrays may be views
            merged[slots] = getattr(link, name)
            setattr(state.link, name, merged)

    def _episode_rngs(self, seeds: list[int]):
        """The (starts, fading) generators of each seed in turn (``named_rng``'s). For many
        seeds, two reused generators set to states hashed for all seeds at once
        (:func:`~multiuav.seeding.named_pcg64_states`); each pair is valid until the next."""
        if len(seeds) < _VECTOR_SEEDS_MIN:
            for seed in seeds:
                yield named_rng(seed, "starts"), named_rng(seed, "fading")
            return
        if self._reused_rngs is None:
            self._reused_rngs = (np.random.Generator(np.random.PCG64()),
                                 np.random.Generator(np.random.PCG64()))
        starts, fading = self._reused_rngs
        for s, f in zip(*named_pcg64_states(seeds, "starts", "fading"), strict=True):
            starts.bit_generator.state = s
            fading.bit_generator.state = f
            yield starts, fading

    def draw_starts(self, rng: np.random.Generator, dest: NDArray) -> NDArray:
        """Uniform over lattice points at Manhattan distance [min, max] of the destination
        (horizontal), at a uniform height level (MODEL §9). Rejection sampling."""
        ep = self.scenario.episode
        # at least one step: a start above or below the destination could be the destination
        lo = max(1, int(np.ceil(ep.start_min_manhattan_m / self.step_m - 1e-9)))
        hi = int(np.floor(ep.start_max_manhattan_m / self.step_m + 1e-9))
        n = len(dest)
        (nx, ny), dxy = self.shape[:2].tolist(), dest[:, :2].tolist()
        xy: list = [None] * n
        todo = list(range(n))
        # The draws of a vectorised sampler (per round, one (len(todo), 2) draw for the slots
        # still to place, in slot order), checked with Python ints (a few slots per episode).
        for _ in range(10_000):
            if not todo:
                break
            if len(todo) == 1:  # two scalar draws: the values of one size-2 draw, sooner
                offsets = [(int(rng.integers(-hi, hi + 1)), int(rng.integers(-hi, hi + 1)))]
            else:
                offsets = rng.integers(-hi, hi + 1, size=(len(todo), 2)).tolist()
            left = []
            for u, (ox, oy) in zip(todo, offsets, strict=True):
                x, y = dxy[u][0] + ox, dxy[u][1] + oy
                if lo <= abs(ox) + abs(oy) <= hi and 0 <= x < nx and 0 <= y < ny:
                    xy[u] = (x, y)
                else:
                    left.append(u)
            todo = left
        if todo:
            raise ValueError(
                f"no start within Manhattan distance [{ep.start_min_manhattan_m}, "
                f"{ep.start_max_manhattan_m}] m of destination "
                f"{self.to_metres(dest[todo[0]])} inside the area"
            )
        pos = np.empty((n, 3), dtype=np.int64)
        pos[:, :2] = xy
        pos[:, 2] = rng.integers(0, self.shape[2], size=n)
        return pos

    def _draw_fading(self, rng: np.random.Generator, out: NDArray | None = None,
                     out_nlos: NDArray | None = None):
        """The episode's float32 gains, slot-major (N, K+1, [M,] 2, C) per link kind, written
        into ``out`` / ``out_nlos`` when given (a batch's rows), else into new arrays."""
        if not self.scenario.channel.fading:
            return None, None
        draws = () if self.scenario.channel.rate == "instantaneous" else (
            self.scenario.channel.ergodic_draws,
        )
        shape = (self.n_uavs, self.max_moves + 1, *draws, self.radio_map.n_cells)
        los = nakagami_gains_f32(rng, self.m_los, shape, out)
        if self._same_m:
            return los, None
        return los, nakagami_gains_f32(rng, self.m_nlos, shape, out_nlos)

    # ------------------------------------------------------------------ links
    def _fresh_fading(self, state, n_slots: int) -> tuple[NDArray | None, NDArray | None]:
        """([M,] 2, S, C) float64 gains of one step drawn from the batch's ``fading_rng`` (None
        without fading)."""
        rng = getattr(state, "fading_rng", None)
        if rng is None or not self.scenario.channel.fading:
            return None, None
        draws = () if self.scenario.channel.rate == "instantaneous" else (
            self.scenario.channel.ergodic_draws,)
        size = (n_slots, *draws, self.radio_map.n_cells)
        out = [np.ascontiguousarray(np.moveaxis(nakagami_gains_f32(rng, m, size), 0, -2),
                                    dtype=np.float64)
               for m in ((self.m_los,) if self._same_m else (self.m_los, self.m_nlos))]
        return out[0], out[1] if len(out) > 1 else None

    def _fading_at(self, state: SimState | BatchState, t):
        """The step-t fading gains of every slot: the stored draws, or a fresh draw."""
        if getattr(state, "fading_rng", None) is not None:
            return self._fresh_fading(state, len(state.point))
        return state.fading_rows(t)

    def _links(self, state: SimState | BatchState, t, flying: NDArray,
               rows: tuple | None = None) -> LinkEvaluation:
        fading, fading_nlos = self._fading_at(state, t) if rows is None else rows
        return self._evaluate_links(state.point, state.pos, state.band, flying, fading,
                                    fading_nlos, state.n_episodes)

    def _evaluate_links(self, point, pos, band, flying, fading, fading_nlos,
                        n_episodes: int) -> LinkEvaluation:
        """Links of S = n_episodes · N slots (each episode coupled within itself, MODEL §8).
        ``fading`` / ``fading_nlos``: ([M,] 2, S, C) gains of this step, or None."""
        if fading_nlos is not None:
            los_cells = np.repeat(np.take(self._los_flat, point, axis=0), self.n_sectors,
                                  axis=-1)  # (S, C)
            fading = np.where(los_cells, fading, fading_nlos)
        # np.take gathers whole rows (several times faster than fancy indexing; same values)
        serving_cell = np.take(self._serving_flat, point, axis=1)
        ratios = self._no_steering
        if self._any_steered and self.n_uavs > 1:
            ratios = tuple(
                self._steer_ratio(pos, serving_cell[b], b, n_episodes) if self.steered[b]
                else None
                for b in range(N_BANDS)
            )
        # one row per slot: both bands' interferer powers and serving RSRP (P, 2, C + 1)
        record = np.take(self._point_record, point, axis=0).transpose(1, 0, 2)
        n_cells = record.shape[-1] - 1
        return evaluate(
            record[..., :n_cells], record[..., n_cells], serving_cell,
            band, flying, fading, self.noise_mw, self.bandwidth_hz, self.full_buffer,
            ratios, n_episodes,
        )

    def _steer_ratio(self, pos: NDArray, serving: NDArray, b: int,
                     n_episodes: int = 1) -> NDArray:
        """(B, N_u, N_v): gain at u of v's serving cell with its beam on v, over its fixed gain
        (u, v in the same episode)."""
        band = self.scenario.bands[b]
        points = self.to_metres(pos)
        theta, phi = sector_angles(self.du_xyz, points, self.sector_az)  # (S, D), (S, D, S)
        n = len(pos) // n_episodes
        theta = theta.reshape(n_episodes, n, -1)
        phi = phi.reshape(n_episodes, n, *phi.shape[1:])
        du_v = (serving // self.n_sectors).reshape(n_episodes, 1, n)
        sec_v = (serving % self.n_sectors).reshape(n_episodes, 1, n)
        ep = _index(n_episodes)[:, None, None]
        u = _index(n)[None, :, None]
        theta_u = theta[ep, u, du_v]  # (B, N_u, N_v)
        phi_u = phi[ep, u, du_v, sec_v]
        v = _index(n)[None, None, :]
        tilt = theta[ep, v, du_v] - 90.0  # (B, 1, N_v)
        scan = np.clip(phi[ep, v, du_v, sec_v], -band.max_scan_deg, band.max_scan_deg)
        steer = array_gain_dbi(theta_u, phi_u, band.n_rows, band.n_cols, tilt, scan)
        fixed = array_gain_dbi(theta_u, phi_u, band.n_rows, band.n_cols, band.tilt_deg, 0.0)
        return db_to_linear(steer - fixed)

    # ------------------------------------------------------------------ step
    def step(self, state: SimState, moves: NDArray, switch: NDArray | None = None) -> StepResult:
        """Advance every flying UAV by one move (in place).

        ``moves``: (N,) ints in 0..5 (entries of UAVs not flying are ignored); ``switch``:
        (N,) bool switch requests, used by the ``smart`` policy only.
        """
        if not state.flying.any():
            raise RuntimeError("step() called after every UAV has finished; call reset()")
        result = self._advance(state, moves, switch)
        if self.record_history:
            state.history.append((state.pos.copy(), state.band.copy(), result.failure))
        return result

    def step_batch(self, state: BatchState, moves: NDArray,
                   switch: NDArray | None = None) -> StepResult:
        """:meth:`step` for every episode of a :class:`BatchState` at once (in place); moves /
        switch (S,). Every episode must have a flying slot (reset finished ones first)."""
        live = state.flying.reshape(state.n_episodes, self.n_uavs).any(axis=1)
        if not live.all():
            raise RuntimeError(f"episode {int(np.flatnonzero(~live)[0])} of the batch has "
                               "finished; reset_episodes() it before step_batch()")
        return self._advance(state, moves, switch)

    def _advance(self, state: SimState | BatchState, moves: NDArray,
                 switch: NDArray | None) -> StepResult:
        """One step of every slot of ``state`` (one episode or a batch; MODEL §10 order)."""
        acted = state.flying
        n_slots = len(acted)
        uav = _index(n_slots)
        rule = self.rule
        switched = rule.before_move(acted, switch, state.pending_switch)
        if switched is None:
            switched = _false(n_slots)
        band = switch_band(state.band, switched)

        point = state.point
        target = np.take(self._next_point_flat, point * 6 + moves)  # == point where blocked
        blocked = acted & (target == point)
        shaping = self.scenario.reward.progress
        if shaping:
            before = np.abs(state.pos - state.dest).sum(axis=1)
        point = np.where(acted, target, point)
        pos = np.take(self._coords, point, axis=0)
        state.point, state.pos, state.band, state.t = point, pos, band, state.t + 1

        rows = self._fading_at(state, state.t)  # one draw for the step's evaluations
        link = self._links(state, state.t, acted, rows)
        better = rule.after_link(link.rate_bps, band, self.threshold_bps, acted)
        if better is not None and better.any():
            band = state.band = switch_band(band, better)
            switched = better
            if self.n_uavs > 1:  # the others' bands changed too: final rates use them all
                link = self._links(state, state.t, acted, rows)
        state.link = link

        rate = link.rate_bps[uav, band]
        threshold = self.threshold_bps[band]
        failure = (rate < threshold) & acted
        state.pending_switch = rule.pending_after(failure, state.pending_switch)
        state.n_switches = state.n_switches + switched
        state.n_failures = state.n_failures + failure

        progress = before - np.abs(pos - state.dest).sum(axis=1) if shaping else 0.0
        arrived = (point == state.dest_point) & acted
        terms = reward_terms(self.scenario.reward, acted, progress, rate, threshold, switched,
                             arrived)
        flying = acted & ~arrived
        truncated = flying & (state.t >= self.max_moves)
        state.arrived = state.arrived | arrived
        state.flying = flying & ~truncated
        serving = link.serving_cell[uav, band]  # the cell serving the new point on its band
        los = np.take(self._serving_los_flat, band * self._n_points + point)
        # BLAS computes a one-row product as a dot and more rows as gemv (different rounding):
        # one UAV per episode always takes the dot, so a batch of such episodes matches one.
        reward = np.vecdot(terms, self._weights) if self.n_uavs == 1 else terms @ self._weights
        return StepResult(
            acted, rate * acted, link.sinr_db[uav, band], link.rate_bps * acted[:, None],
            serving, los, failure, switched, blocked, terms, reward, arrived, truncated,
        )
