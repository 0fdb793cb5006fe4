"""``multiuav_v1``: the PettingZoo ParallelEnv of N UAVs sharing dual-band DUs.

The manual (spaces, actions, reward, infos, arguments, version history) is the docstring of
:class:`MultiUAVParallelEnv`: ``help(multiuav.envs.MultiUAVParallelEnv)`` or
``help(multiuav.parallel_env("tiny"))``.
"""

from __future__ import annotations

import numbers
import warnings
from typing import ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from multiuav.config import BAND_NAMES, Scenario
from multiuav.envs.codec import ActionCodec, ObservationCodec, default_features
from multiuav.envs.render import Renderer
from multiuav.scenarios import get_scenario
from multiuav.seeding import next_episode_seed
from multiuav.sim.core import SimState, Simulator, StepResult
from multiuav.sim.reward import REWARD_TERMS

__all__ = ["INFO_KEYS", "RATE_INFO_KEYS", "RESET_OPTIONS", "REWARD_INFO_KEYS",
           "MultiUAVParallelEnv"]

RESET_OPTIONS = ("start", "destination", "band")
#: Info keys of the unweighted reward terms, in the order of ``multiuav.sim.reward.REWARD_TERMS``.
REWARD_INFO_KEYS: tuple[str, ...] = tuple(f"reward_{term}" for term in REWARD_TERMS)
#: Info keys of the rate on each band, in the order of ``BAND_NAMES``.
RATE_INFO_KEYS: tuple[str, ...] = tuple(f"rate_bps_{band}" for band in BAND_NAMES)
#: Every key of an agent's info, in order (the same at reset and at every step).
INFO_KEYS: tuple[str, ...] = (
    "rate_bps", "sinr_db", "band", "serving_du", "serving_sector", "los", "failure", "switched",
    "blocked_move", *REWARD_INFO_KEYS, *RATE_INFO_KEYS, "position_m", "destination_m",
    "arrived", "n_switches", "n_failures",
)


class MultiUAVParallelEnv(ParallelEnv):
    """N cellular-connected UAVs flying over one city, sharing dual-band DUs (``multiuav_v1``).

    Description
        N UAV-UEs fly from their starts to their destinations over a city served by ground DUs
        (3 sectors each) transmitting on 2 GHz (sub-6) and 28 GHz (mmWave). Every step each UAV
        moves 10 m (one lattice step) and, depending on the band policy, may switch band. A step
        whose rate is below the band's threshold is a *radio failure*. UAVs share the DUs: time
        sharing on a cell and the bands of the other cells couple them (docs/MODEL.md §8). With
        ``n_uavs=1`` this is exactly the paper (Fontanesi et al., VTC 2021-Fall).

    Agents
        ``uav_0`` … ``uav_{N-1}``; one shared observation space and one shared action space
        (parameter sharing needs it).

    Action space
        ``band_policy="smart"``: ``Discrete(12)``, move = a mod 6, switch = a div 6.
        ``blind`` / ``optimal`` / ``max_rate`` / ``sub6`` / ``mmwave`` / ``first_fit``:
        ``Discrete(6)``, the move only; the band follows the policy (blind: switch for the next
        step after a failure; optimal: the failure-aware oracle — with both instantaneous rates
        at the new position known, keep the current band if it meets its threshold, else the
        other band if that one does, else the band with the higher R / R_TH; max_rate: each step
        the band with the higher instantaneous rate; first_fit: the oracle without its last
        clause (both fail: keep); all three with the other UAVs' bands held fixed; sub6 / mmwave:
        never switch). Each policy is a rule of :mod:`multiuav.sim.band_rules`. Moves: 0 +x,
        1 −x, 2 +y, 3 −y, 4 up, 5 down. A move that would leave the
        area or the height band leaves the UAV in place (``blocked_move`` in info).

    Observation space
        float32 ``Box`` of normalised features (see :mod:`multiuav.envs.codec` for the table and
        bounds). Default, the paper's state: (x, y, h, band) for smart, (x, y, h) otherwise, all in
        [0, 1]; the destination (3 more, [0, 1]) is added when destinations vary (``paper-multi``).
        Optional: ``rate`` (last step's R / R_TH, capped at 4, scaled to [0, 1]), ``time`` (moves
        left / K), ``neighbours`` (nearest flying UAVs' relative positions and bands).
        With ``action_mask=True`` every observation is the dict ``{"observation": <the Box
        row>, "action_mask": int8 (n_actions,)}`` (PettingZoo's convention, which TorchRL's
        ``PettingZooWrapper`` and RLlib read): 1 for the actions whose move stays in the
        area and the height band, 0 for those whose move is blocked (allowed, but the UAV
        stays where it is).

    Rewards
        r = λ1 F1 + λ2 F2 + λ3 F3 + λ4 F4 + λ5 F5, weights ``scenario.reward`` = (time, rate,
        switch, progress, arrival), the paper's (0.1, 0.8, 0.1, 0, 0) by default:
        F1 = −1 per move, F2 = −min(R_TH / R, 5), F3 = −1 on a band switch, F4 = Manhattan progress
        towards the destination in lattice steps (potential-based shaping), F5 = +1 on arrival
        (penalty method for the paper's constraint q_K = q_F); F4 and F5 are off (weight 0) in the
        paper's reward (see :mod:`multiuav.sim.reward`). Each unweighted term is an info key
        ``reward_<term>`` (below).

    Starting state
        ``paper``: destination (1500, 1500, 100); start uniform over lattice points at horizontal
        Manhattan distance 300–1000 m of it, at a uniform height in {60, …, 120} m; band sub-6.
        ``reset(options={"start": {agent: (x, y, h)}, "destination": {agent: (x, y, h)},
        "band": {agent: "sub6" | "mmwave"}})`` sets them (lattice points in metres).

    Seeding
        ``reset(seed=s)`` makes the episode a pure function of s (starts, destinations, fading).
        A reset without a seed draws the next episode seed from a generator seeded by the last
        explicit seed; drawn seeds are ≥ 2**32, so evaluation seeds below 2**32 stay disjoint from
        every episode a trainer plays.

    Episode end
        An agent *terminates* when it reaches its destination and *truncates* after K = 200 moves
        (``scenario.episode.max_moves``, also ``env.max_cycles``). Finished agents leave
        ``env.agents`` and stop transmitting. UAVs finish at different steps; the episode ends
        when no agent is left.

    Info (per agent, every step; keys in :data:`INFO_KEYS`)
        Every value is a number (int, float or bool) or a tuple of floats, so that array-based
        clients (TorchRL's ``PettingZooWrapper``, BenchMARL) can build a tensor spec of each.

        ==================== ======= =====================================================
        key                  type    meaning
        ==================== ======= =====================================================
        ``rate_bps``         float   rate R this step on the current band, bit/s
        ``sinr_db``          float   SINR on the current band, dB
        ``band``             int     current band, an index into ``multiuav.config.BAND_NAMES``
                                     (0 ``"sub6"``, 1 ``"mmwave"``)
        ``serving_du``       int     DU of the serving cell (index into ``network.du_xy_m``)
        ``serving_sector``   int     sector of the serving cell on that DU (0, 1, 2)
        ``los``              bool    line of sight to the serving DU
        ``failure``          bool    radio failure this step: R < R_TH of the current band
        ``switched``         bool    the band changed this step
        ``blocked_move``     bool    the move would have left the area or height band
        ``reward_time``      float   F1 this step, unweighted (−1 per move)
        ``reward_rate``      float   F2 this step, unweighted (−min(R_TH / R, 5))
        ``reward_switch``    float   F3 this step, unweighted (−1 on a switch)
        ``reward_progress``  float   F4 this step, unweighted (+1 / 0 / −1 lattice step)
        ``reward_arrival``   float   F5 this step, unweighted (+1 on arrival)
        ``rate_bps_sub6``    float   rate on sub-6 at this position, the other UAVs' bands
                                     held fixed, bit/s
        ``rate_bps_mmwave``  float   the same on mmWave
        ``position_m``       tuple   (x, y, h) after the move, metres (3 floats)
        ``destination_m``    tuple   (x, y, h) of the agent's destination, metres (3 floats)
        ``arrived``          bool    the agent is at its destination
        ``n_switches``       int     band switches so far this episode
        ``n_failures``       int     radio failures so far this episode
        ==================== ======= =====================================================

        The reward keys are ``reward_<term>`` for each term of
        ``multiuav.sim.reward.REWARD_TERMS`` in that order (:data:`REWARD_INFO_KEYS`), the
        per-band rates ``rate_bps_<band>`` for each of ``BAND_NAMES`` (:data:`RATE_INFO_KEYS`).
        At reset the same keys describe the start position (``failure`` there is informational,
        never counted; the reward terms are 0).

    Arguments
        ``scenario``: preset name or :class:`~multiuav.config.Scenario` (default ``"paper"``);
        ``n_uavs`` (1); ``band_policy`` ("smart"); ``threshold``: name of the threshold set
        (default: the scenario's, ``T3`` for the presets); ``render_mode``: None, "rgb_array",
        "human"; ``obs_features``: tuple of feature names (default: the paper's state, see above);
        ``n_neighbours`` (2, used with the ``neighbours`` feature); ``cache_dir``: radio-map cache;
        ``**overrides``: nested scenario overrides, e.g. ``channel={"fading": False}``.

        >>> import multiuav
        >>> env = multiuav.parallel_env("tiny", n_uavs=2, band_policy="blind")
        >>> obs, infos = env.reset(seed=0)
        >>> sorted(obs), obs["uav_0"].shape, int(env.action_space("uav_0").n)
        (['uav_0', 'uav_1'], (3,), 6)
        >>> from multiuav.config import BAND_NAMES
        >>> info = infos["uav_0"]
        >>> BAND_NAMES[info["band"]], sorted(k for k in info if k.startswith("rate_bps_"))
        ('sub6', ['rate_bps_mmwave', 'rate_bps_sub6'])

    Bad input
        A missing action for a live agent, an action for an unknown agent, a non-integer or
        out-of-range action, a bad reset option → ``ValueError`` naming the agent and the
        value. An action for an agent that has finished is ignored (as PettingZoo's
        ``aec_to_parallel`` does; batch clients such as TorchRL send one for every agent). An
        unknown top-level reset-option key is warned about (PettingZoo's own
        ``parallel_api_test`` passes ``{"options": 1}``).

    Version history
        (the env version is the id's: ``multiuav_v1``, ``multiuav/SingleUAV-v1``; multiuav
        0.1.0 carries v0, the next release v1)

        v1 (unreleased; CHANGELOG.md): every info value is numeric. ``band`` is an index into
        ``BAND_NAMES`` (was the name); ``serving_cell`` (du, sector) became ``serving_du`` and
        ``serving_sector``; the dicts ``reward_terms`` and ``rates_bps`` became the flat keys
        ``reward_<term>`` and ``rate_bps_<band>``. The Gymnasium id is
        ``multiuav/SingleUAV-v1``. ``band_policy="optimal"`` changed meaning: it is now the
        failure-aware oracle of docs/MODEL.md §10 / A14 (keep the current band if it meets its
        threshold, else the other if it does, else the higher R / R_TH); the former rule (the
        band with the higher instantaneous rate) is ``band_policy="max_rate"``. The fading
        stream: every link's gains are float32 draws of
        ``multiuav.physics.channel.nakagami_gains_f32`` (integer m ≤ 4: −ln of a product of m
        uniforms over m; other m: NumPy's Gamma sampler), slot-major from the episode's
        ``"fading"`` stream, and the interference sum is one ``einsum``: a seed gives the same
        starts, destinations and bands as in v0 but other fading draws, so other rates,
        failures and rewards (the distribution Gamma(m, 1/m) is unchanged). New observation
        feature ``pending`` (opt-in through ``obs_features``; 1 when a band switch is pending
        for the next step: ``blind`` after a failure), so a learner can see blind's whole state
        (position, band, pending); the default observations are unchanged. Actions for agents
        that have finished are ignored (they raised ``ValueError``); actions for agents that
        never existed still raise. New: ``action_mask=True`` (dict observations with the
        mask of blocked moves), ``env.max_cycles`` (K), ``render()`` accepts and ignores
        extra arguments. Other dynamics, spaces and rewards are unchanged.
        v0 (multiuav 0.1.0): initial release.
    """

    metadata: ClassVar[dict] = {
        "name": "multiuav_v1",
        "render_modes": ["rgb_array", "human"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: str | Scenario = "paper",
        n_uavs: int = 1,
        band_policy: str = "smart",
        threshold: str | None = None,
        render_mode: str | None = None,
        obs_features: tuple[str, ...] | None = None,
        n_neighbours: int = 2,
        cache_dir: str | None = None,
        action_mask: bool = False,
        **overrides,
    ) -> None:
        if threshold is not None:
            overrides = {**overrides, "threshold": threshold}
        if not isinstance(action_mask, bool):
            raise ValueError(f"action_mask must be True or False, got {action_mask!r}")
        self.scenario = get_scenario(scenario, overrides)
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        self.render_mode = render_mode
        self.band_policy = band_policy
        self.sim = Simulator(self.scenario, n_uavs, band_policy, cache_dir=cache_dir,
                             record_history=render_mode is not None)
        self.n_uavs = self.sim.n_uavs
        #: K, the moves after which a UAV truncates (``scenario.episode.max_moves``).
        self.max_cycles = int(self.sim.max_moves)
        self.possible_agents = [f"uav_{i}" for i in range(self.n_uavs)]
        self._slot = {agent: i for i, agent in enumerate(self.possible_agents)}
        self.agents: list[str] = []
        features = obs_features if obs_features is not None else default_features(
            self.scenario, band_policy)
        self.obs_codec = ObservationCodec(self.scenario, tuple(features), n_neighbours,
                                          serving_cell=self.sim.links.serving_cell,
                                          n_uavs=self.n_uavs)
        self.action_codec = ActionCodec(band_policy)
        self.action_mask = action_mask
        self._observation_space = self.obs_codec.space
        if action_mask:
            self._observation_space = spaces.Dict({
                "observation": self.obs_codec.space,
                "action_mask": spaces.Box(0, 1, (self.action_codec.n,), dtype=np.int8)})
        self._action_space = self.action_codec.space
        self.state: SimState | None = None
        self._seed_rng: np.random.Generator | None = None
        self._renderer = Renderer(self.scenario) if render_mode is not None else None

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str):
        self._check_agent_name(agent)
        return self._observation_space

    def action_space(self, agent: str):
        self._check_agent_name(agent)
        return self._action_space

    def _check_agent_name(self, agent) -> int:
        slot = self._slot.get(agent)
        if slot is None:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}")
        return slot

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
                raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
            self._seed_rng = np.random.default_rng(int(seed))
            episode_seed = int(seed)
        else:
            if self._seed_rng is None:
                self._seed_rng = np.random.default_rng()
            # Drawn seeds are >= TRAINING_SEED_MIN: evaluation below it never replays training.
            episode_seed = next_episode_seed(self._seed_rng)
        starts, dests, bands = self._parse_options(options)
        self.state = self.sim.reset(episode_seed, starts, dests, bands)
        self._dest_m = self._positions_m(self.state.dest)
        self.agents = list(self.possible_agents)
        state = self.state
        start = self.sim.start_facts(state)
        obs = self._observations(state, start.rate_bps)
        infos = self._step_infos(start, self.possible_agents, list(range(self.n_uavs)))
        if self.render_mode == "human":
            self.render()
        return {a: obs[i] for i, a in enumerate(self.agents)}, infos

    def _parse_options(self, options):
        if options is None:
            return None, None, None
        if not isinstance(options, dict):
            raise ValueError(f"reset options must be a dict, got {options!r}")
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            warnings.warn(f"unknown reset option(s) {unknown} ignored; known: {RESET_OPTIONS}",
                          stacklevel=3)
        parsed = []
        for key in ("start", "destination"):
            per_agent = options.get(key)
            if per_agent is None:
                parsed.append(None)
                continue
            if not isinstance(per_agent, dict):
                raise ValueError(f"reset option {key!r} must map agent -> (x, y, h), "
                                 f"got {per_agent!r}")
            out = {}
            for agent, point in per_agent.items():
                slot = self._option_slot(key, agent)
                arr = np.asarray(point, dtype=float) if _is_point(point) else None
                if arr is None:
                    raise ValueError(f"reset option {key!r} for {agent}: expected (x, y, h) in "
                                     f"metres, got {point!r}")
                try:
                    out[slot] = self.sim.to_lattice(arr[None])[0]
                except ValueError:
                    raise ValueError(
                        f"reset option {key!r} for {agent}: {tuple(point)} is not a lattice "
                        f"point of the area (x, y in 0..{self.scenario.area.x_max_m:g}, "
                        f"{self.scenario.area.y_max_m:g} step {self.scenario.area.step_m:g}; "
                        f"h in {self.scenario.area.h_min_m:g}..{self.scenario.area.h_max_m:g})"
                    ) from None
            parsed.append(out)
        bands = options.get("band")
        band_out = None
        if bands is not None:
            if not isinstance(bands, dict):
                raise ValueError(f"reset option 'band' must map agent -> band, got {bands!r}")
            band_out = {}
            for agent, name in bands.items():
                slot = self._option_slot("band", agent)
                if name not in BAND_NAMES:
                    raise ValueError(f"reset option 'band' for {agent}: must be one of "
                                     f"{BAND_NAMES}, got {name!r}")
                fixed = self.sim.rule.fixed_band
                if fixed is not None and name != BAND_NAMES[fixed]:
                    raise ValueError(f"reset option 'band' for {agent}: the {self.band_policy!r} "
                                     f"policy never leaves its band, got {name!r}")
                band_out[slot] = BAND_NAMES.index(name)
        starts, dests = parsed
        return starts, dests, band_out

    def _option_slot(self, key, agent) -> int:
        slot = self._slot.get(agent)
        if slot is None:
            raise ValueError(f"reset option {key!r}: unknown agent {agent!r}; agents are "
                             f"{self.possible_agents}")
        return slot

    # ------------------------------------------------------------------ step
    def step(self, actions: dict):
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        if not self.agents:
            raise RuntimeError("every agent has finished; call reset()")
        moves, switch = self._decode(actions)
        state = self.state
        live = self.agents
        result = self.sim.step(state, moves, switch)
        obs = self._observations(state, result.rate_bps)
        slots = [self._slot[a] for a in live]
        infos = self._step_infos(result, live, slots)
        rewards, term, trunc = (result.reward.tolist(), result.terminated.tolist(),
                                result.truncated.tolist())
        observations, reward, terminations, truncations = {}, {}, {}, {}
        for a, i in zip(live, slots, strict=True):
            observations[a] = obs[i]
            reward[a] = rewards[i]
            terminations[a] = term[i]
            truncations[a] = trunc[i]
        flying = state.flying
        self.agents = [a for a, i in zip(live, slots, strict=True) if flying[i]]
        if self.render_mode == "human":
            self.render()
        return observations, reward, terminations, truncations, infos

    def _decode(self, actions):
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict agent -> action, got {type(actions)}")
        for agent in actions:
            # an action for a finished agent is ignored (as PettingZoo's aec_to_parallel
            # does): batch clients send one for every agent of a group
            if agent not in self._slot:
                raise ValueError(f"action for unknown agent {agent!r}; agents are "
                                 f"{self.possible_agents}")
        raw = np.zeros(self.n_uavs, dtype=np.int64)
        n_actions = self.action_codec.n
        for agent in self.agents:
            if agent not in actions:
                raise ValueError(f"missing action for live agent {agent!r}")
            value = actions[agent]
            if type(value) is not int:  # fast path for plain ints; else validate the type
                if isinstance(value, np.ndarray) and value.shape == ():
                    value = value[()]
                if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
                    raise ValueError(f"action for {agent} must be an integer in "
                                     f"[0, {n_actions}), got {value!r}")
            if not 0 <= value < n_actions:
                raise ValueError(f"action for {agent} out of range [0, {n_actions}): {value!r}")
            raw[self._slot[agent]] = value
        return self.action_codec.decode(raw)

    # ------------------------------------------------------------------ encoding
    def _observations(self, state: SimState, rate_bps):
        """One observation per slot: the Box row, or with ``action_mask`` the dict
        ``{"observation": row, "action_mask": int8 (n_actions,)}``."""
        rate_ratio = None
        if self.obs_codec.uses_rate:
            rate_ratio = rate_bps / self.sim.threshold_bps[state.band]
        obs = self.obs_codec.encode(state.pos, state.dest, state.band, rate_ratio, state.t,
                                    state.flying, pending=state.pending_switch)
        if not self.action_mask:
            return obs
        masks = self.action_codec.legal(self.sim.lattice.blocked_moves(state.pos))
        masks = masks.astype(np.int8)
        return [{"observation": o, "action_mask": m} for o, m in zip(obs, masks, strict=True)]

    def _positions_m(self, lattice) -> list[tuple[float, float, float]]:
        step, h0 = float(self.sim.step_m), float(self.sim.origin_m[2])
        return [(x * step, y * step, h0 + h * step) for x, y, h in lattice.tolist()]

    def _step_infos(self, r: StepResult, live, slots) -> dict:
        state = self.state
        n_sec = self.sim.n_sectors
        rate, sinr = r.rate_bps.tolist(), r.sinr_db.tolist()
        rates = r.rates_bps.tolist()
        band = state.band.tolist()
        cell = r.serving_cell.tolist()
        los, fail, sw = r.los.tolist(), r.failure.tolist(), r.switched.tolist()
        blocked, terms = r.blocked.tolist(), r.terms.tolist()
        pos, dest = self._positions_m(state.pos), self._dest_m
        arrived = state.arrived.tolist()
        n_sw, n_fail = state.n_switches.tolist(), state.n_failures.tolist()
        infos = {}
        for a, i in zip(live, slots, strict=True):
            info = {
                "rate_bps": rate[i], "sinr_db": sinr[i], "band": band[i],
                "serving_du": cell[i] // n_sec, "serving_sector": cell[i] % n_sec,
                "los": los[i], "failure": fail[i], "switched": sw[i], "blocked_move": blocked[i],
            }
            info.update(zip(REWARD_INFO_KEYS, terms[i], strict=True))
            info.update(zip(RATE_INFO_KEYS, rates[i], strict=True))
            info.update(position_m=pos[i], destination_m=dest[i], arrived=arrived[i],
                        n_switches=n_sw[i], n_failures=n_fail[i])
            infos[a] = info
        return infos

    # ------------------------------------------------------------------ render, misc
    def render(self, *args, **kwargs):
        """The frame (``rgb_array``) or a window update (``human``). Extra arguments (RLlib
        passes the render mode) are accepted and ignored: the mode is the constructor's."""
        if self.render_mode is None:
            warnings.warn("render() called with render_mode=None; pass render_mode="
                          "'rgb_array' or 'human' to the constructor", stacklevel=2)
            return None
        if self.state is None:
            raise RuntimeError("call reset() before render()")
        state = self.state
        title = (f"{self.metadata['name']} {self.scenario.name}: {self.band_policy}, "
                 f"N={self.n_uavs}, step {state.t}/{self.sim.max_moves}, "
                 f"failures {int(state.n_failures.sum())}, switches {int(state.n_switches.sum())}")
        frame = self._renderer.frame(state.history, self.sim.to_metres(state.dest),
                                     self.sim.step_m, self.sim.origin_m, title)
        if self.render_mode == "human":
            self._renderer.show(frame)
            return None
        return frame

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()

    def __getstate__(self):
        d = self.__dict__.copy()
        d["_renderer"] = None  # matplotlib figures do not pickle; rebuilt lazily
        return d

    def __setstate__(self, d):
        self.__dict__.update(d)
        if self.render_mode is not None:
            self._renderer = Renderer(self.scenario)


def _is_point(value) -> bool:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return arr.shape == (3,) and bool(np.all(np.isfinite(arr)))
