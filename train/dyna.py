"""Dyna Double DQN with a learned radio map (SNARM's idea, Zeng et al.) for one UAV.

    python -m train.dyna --config dyna/paper_smart_T3
    python -m train.dyna --config dyna/paper_blind_T3      # or dyna/paper_optimal_T<k>
    python -m train.dyna --config dyna/tiny_smart --set measurements=200000 --name quick

Band policies (``ddqn.band_policy``; :class:`_BandModel` and its subclasses hold what differs):
``smart`` (12 actions, model state (point, band)); ``blind`` (6 moves, model state (point,
band, pending): the network must see ``obs_features`` position, band and ``pending``, blind's
whole state, so it can reach the blind bound of MODEL §14; the map keeps the failure rate
beside the rate cost, the planner is ``plan_blind``); ``optimal`` (6 moves, the
failure-aware oracle picks the band from both bands' rates, which it sees: each measurement
tells what the oracle does at that point for either band it arrives on, the map keeps the
oracle's rate cost and switch rate per (band arrived on, point), the planner is
``plan_oracle``). For the two stochastic rules the model return of an action is the
expectation over the rule's band change at the next point.

The learner alternates three things, all seeded from ``seed`` (same seed, same run):

1. **Flights** (:class:`train.radio_model.Flights`): B one-UAV episodes flown ε-greedily around
   the current plan. Each step measures the rate of the band the UAV flew on (only that band,
   as a real smart UAV would; ``measure_both`` makes it an oracle that also sees the other
   band) and adds the rate cost min(R_TH / R, c_max) and the failure to the
   :class:`~train.radio_model.RadioMapEstimate`.
2. **Planning**: every ``replan_every`` measurements the shortest path over (point, band)
   (MODEL §14) is recomputed on the *estimated* costs (prior for rarely seen points).
3. **Double DQN updates** of :class:`train.double_dqn.DoubleDQN` (SB3) on model experience.
   ``targets = "all"`` (the default, second version): a sampled state gets the model return
   of each of its 12 actions — the action's step on the learned map (the env's reward with the
   learned rate cost; moves and switches deterministic as in the env), then the plan's return
   to the destination — and ``DoubleDQN.fit_q_values`` regresses all 12 Q-values on them. The
   states are the flights' recent states and (``onpolicy_fraction``) the states the greedy
   network itself visits when flown in the learned model from observed starts (refreshed
   every ``onpolicy_every`` updates; rollouts that loop weighted ``loop_weight``, their cycle
   states ``cycle_weight``), so the network is corrected where its own policy goes. Updates
   start with the first plan on measured data (its returns set the network's output scale,
   ``normalise_q``); ``polish_updates`` more follow the last measurement, on the final plan.
   ``targets = "one"`` (the first version): a uniform action per state, then
   ``rollout_steps`` steps simulated along the plan; the TD target is the n-step return plus
   the Double DQN bootstrap (online argmax, target evaluation) where the rollout has not
   arrived, trained by ``DoubleDQN.train``; a share ``real_fraction`` of each minibatch are
   real one-step transitions (measured rewards); the target network follows the online one
   by Polyak averaging (``tau`` per update).

What is evaluated is the Q-network's greedy policy in the env (``eval.csv``: greedy arrival,
% failures, return on the evaluation seeds), as for every other run — with ``ema_tau`` the
Polyak average of the trained network, which is also what ``model.zip`` holds; the plan's own
greedy policy is evaluated beside it (``plan_*`` columns) as a diagnostic. Further knobs
against the greedy network's loops at near-ties: ``visit_power`` (on-policy states weighted
by how many rollouts pass them), ``margin_weight`` (a ranking term in the fit),
``repair_every`` and ``hard_fraction`` (more refreshes while it loops, a memory of its cycle
states). ``onpolicy.csv`` logs every on-policy refresh: the trained network's model arrival,
its cycle states and their median distance to the goal, and (``ema_tau``) the run policy's
own model arrival (``policy_model_arrival``, ``watch_starts`` starts), so loops between two
evaluations are seen too.

The planner is ``multiuav.optimum.plan_smart`` (or any callable with its signature and a
result with ``value`` and ``action`` (2, P)). Runs do not resume: an interrupted run is
started again under its name (it is minutes long).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from multiuav.fileio import atomic_write, atomic_write_text
from multiuav.sim.reward import reward_weights
from train.checkpoint import write_eval_csv
from train.config import CONFIG_DIR, TrainConfig, add_run_arguments, from_known_fields
from train.radio_model import Flights, RadioMapEstimate

__all__ = ["DYNA_CONFIG_DIR", "DynaConfig", "plan_policy", "train_dyna"]

DYNA_CONFIG_DIR = CONFIG_DIR / "dyna"


@dataclass(frozen=True)
class DynaConfig:
    """Settings of one Dyna run; ``ddqn`` holds :class:`~train.config.TrainConfig` fields
    (scenario, threshold, seed, network, learning rate, γ, batch, reward shaping, evaluation
    seeds); the other fields are the model-based part."""

    name: str = "dyna_paper_smart_T3"
    """Run name: the run directory is ``<runs_dir>/<name>``."""
    ddqn: dict = field(default_factory=dict)
    """TrainConfig fields (``name`` is ignored). Their defaults apply to the rest."""
    measurements: int = 2_000_000
    """Real flight steps (slot-steps) in the run: the budget."""
    n_flights: int = 256
    """UAVs flown in parallel (each alone in its own world)."""
    flight_eps: float = 0.1
    """Probability that a flight takes a uniform random action instead of the plan's."""
    measure_both: bool = False
    """Oracle measurements (both bands' rates each step). False: the flown band only."""
    replan_every: int = 250_000
    """Measurements between two plans on the learned map."""
    prior_weight: float = 1.0
    """Pseudo-count of the prior in the cost estimate (``RadioMapEstimate.cost``)."""
    optimism: float = 0.5
    """The prior is (1 − optimism) × the block mean: optimism sends the plan to rarely seen
    points."""
    prior_block: int = 5
    """Side (lattice points) of the horizontal blocks whose mean is the prior."""
    rollout_steps: int = 0
    """Steps of each simulated rollout along the plan (1 = one-step Dyna). 0 = the whole way
    to the destination: the return is read from the planner's value (the same number a
    rollout to the destination sums, without the loop; needs γ = 1), no bootstrap."""
    real_fraction: float = 0.0
    """Share of every minibatch drawn from real one-step transitions."""
    updates_per_step: int = 2
    """Gradient steps per flight step (one flight step = ``n_flights`` measurements)."""
    targets: str = "all"
    """``all``: every sampled state gets the model return of all 12 actions (the first step
    on the learned map, then the plan's return), fitted by ``DoubleDQN.fit_q_values``;
    ``one``: a uniform action per state through ``DoubleDQN.train`` (the first version)."""
    onpolicy_fraction: float = 0.5
    """Share of each minibatch (``targets = all``) drawn from the states the greedy network
    itself visits when flown in the learned model (deterministic moves) from observed starts,
    so the network is corrected where its own policy goes (DAgger-like); the rest are states
    the flights visited."""
    onpolicy_every: int = 2_500
    """Gradient steps between two refreshes of those on-policy states."""
    onpolicy_starts: int = 4_096
    """Starts (drawn from the flights' observed starts) of each on-policy refresh."""
    watch_starts: int = 1_024
    """With ``ema_tau``: starts of the diagnostic rollout of the run's policy at every
    on-policy refresh (``policy_model_arrival``); 0 = none. Its time grows with the starts:
    4 096 cost as much as the refresh itself (a few seconds each)."""
    repair_every: int = 0
    """Once the greedy network has arrived (model arrival ≥ 0.99 at a refresh): gradient
    steps between two on-policy refreshes while the last refresh found loops (its model
    arrival < 1), so a new cycle is seen and drawn soon; 0 = always ``onpolicy_every``.
    Must divide ``onpolicy_every``."""
    hard_fraction: float = 0.0
    """Share of each minibatch drawn uniformly from every state a refresh found on a cycle
    since the greedy network first arrived (a memory of the near-ties where it looped, kept
    across replans: the same ones tend to loop again when the targets move); 0 = none."""
    visit_power: float = 0.0
    """The on-policy states' sampling weights are also multiplied by (rollouts through the
    state) ** visit_power: 1 = the greedy policy's own state distribution (the states where
    many starts' paths meet, near the destination, count as often as they are flown), 0 =
    each visited state alike."""
    loop_weight: float = 10.0
    """Sampling weight of the on-policy states of rollouts that did not arrive within K
    moves (loops), against 1 for the others."""
    polish_updates: int = 0
    """Gradient steps after the last measurement, on the final plan (frozen targets; the
    learning-rate schedule runs over all updates, so its low end lands here). While the plan
    is still replanned the targets move and the network lags behind them."""
    advantage_weight: float = 1.0
    """Weight of the action-gap part of the squared error (``DoubleDQN.fit_q_values``;
    1 = plain mean squared error over the 12 actions)."""
    margin_weight: float = 0.0
    """Weight of the large-margin ranking term of ``DoubleDQN.fit_q_values`` (each action's
    Q-value kept below the best target action's by at least ``margin`` × its target gap);
    0 = none."""
    margin: float = 0.5
    """Share of each target gap the ranking term keeps (in (0, 1])."""
    cycle_weight: float = 100.0
    """Sampling weight of the states on the cycle itself of such a rollout (the states it
    visits twice): where the greedy action points back."""
    normalise_q: bool = True
    """Set the network's output scale (``ddqn.q_offset``, ``ddqn.q_scale``) from the first
    plan: mean and standard deviation of its return over the observed starts."""
    tau: float = 0.01
    """Polyak coefficient of the target network per gradient step (``targets = one``)."""
    ema_tau: float = 0.0
    """``targets = all``: the run's policy (evaluated, saved in ``model.zip``) is a Polyak
    average of the trained network, updated by this coefficient after every gradient step
    (kept in SB3's otherwise unused target network; the plain mean of all updates so far
    until there are 1 / ema_tau of them, so the random initial weights do not linger), which
    smooths the update-to-update jitter of the greedy actions at near-ties; 0 = the trained
    network itself."""
    state_buffer: int = 200_000
    """Recently visited (point, band) states (and real transitions) kept for sampling."""
    eval_every: int = 250_000
    """Measurements between greedy evaluations."""
    eval_plan: bool = True
    """Also evaluate the plan's own greedy policy (``plan_*`` columns of ``eval.csv``)."""

    def __post_init__(self) -> None:
        for name in ("measurements", "n_flights", "replan_every", "prior_block",
                     "updates_per_step", "state_buffer", "eval_every", "onpolicy_every",
                     "onpolicy_starts"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"dyna config {name} must be an integer >= 1, got {value!r}")
        if self.polish_updates and self.targets != "all":
            raise ValueError("dyna config polish_updates needs targets = 'all'")
        if self.targets not in ("all", "one"):
            raise ValueError(f"dyna config targets must be 'all' or 'one', got {self.targets!r}")
        if not self.advantage_weight > 0:
            raise ValueError(f"dyna config advantage_weight must be > 0, got "
                             f"{self.advantage_weight!r}")
        if not self.cycle_weight >= 1:
            raise ValueError(f"dyna config cycle_weight must be >= 1, got {self.cycle_weight!r}")
        if not self.loop_weight >= 1:
            raise ValueError(f"dyna config loop_weight must be >= 1, got {self.loop_weight!r}")
        for name in ("flight_eps", "optimism", "real_fraction", "onpolicy_fraction",
                     "hard_fraction", "visit_power"):
            value = getattr(self, name)
            if not 0 <= value <= 1:
                raise ValueError(f"dyna config {name} must be in [0, 1], got {value!r}")
        if not 0 < self.tau <= 1:
            raise ValueError(f"dyna config tau must be in (0, 1], got {self.tau!r}")

        for name in ("rollout_steps", "polish_updates", "repair_every", "watch_starts"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"dyna config {name} must be an integer >= 0, got {value!r}")
        self._check_learning()
        if self.rollout_steps == 0 and self.train_config().gamma != 1:
            raise ValueError("dyna config rollout_steps = 0 (to the destination) needs "
                             "ddqn.gamma = 1")
        if self.prior_weight < 0:
            raise ValueError(f"dyna config prior_weight must be >= 0, got {self.prior_weight!r}")
        self.train_config()  # validates the DDQN part

    def _check_learning(self) -> None:
        if not self.margin_weight >= 0 or not 0 < self.margin <= 1:
            raise ValueError(f"dyna config margin_weight must be >= 0 and margin in (0, 1], "
                             f"got {self.margin_weight!r}, {self.margin!r}")
        if not 0 <= self.ema_tau <= 1 or (self.ema_tau and self.targets != "all"):
            raise ValueError(f"dyna config ema_tau must be in [0, 1] (and 0 unless targets = "
                             f"'all'), got {self.ema_tau!r}")
        if self.onpolicy_fraction + self.hard_fraction > 1:
            raise ValueError("dyna config onpolicy_fraction + hard_fraction must be <= 1, got "
                             f"{self.onpolicy_fraction + self.hard_fraction!r}")
        if self.repair_every and self.onpolicy_every % self.repair_every:
            raise ValueError(f"dyna config repair_every must divide onpolicy_every "
                             f"({self.onpolicy_every}), got {self.repair_every!r}")

    def train_config(self) -> TrainConfig:
        """The DDQN settings as a TrainConfig (its ``name`` is this run's)."""
        return TrainConfig.from_dict({**self.ddqn, "name": self.name})

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> DynaConfig:
        return from_known_fields(cls, data, "dyna")

    @classmethod
    def from_file(cls, path: str | Path) -> DynaConfig:
        path = Path(path)
        for candidate in (path, CONFIG_DIR / path, CONFIG_DIR / f"{path}.json"):
            if candidate.is_file():
                path = candidate
                break
        else:
            raise ValueError(f"no dyna config {str(path)!r} (configs: "
                             f"{sorted('dyna/' + p.stem for p in DYNA_CONFIG_DIR.glob('*.json'))})")
        try:
            return cls.from_dict(json.loads(path.read_text()))
        except json.JSONDecodeError as exc:
            raise ValueError(f"dyna config {str(path)!r} is not valid JSON: {exc}") from None

    def replace(self, **changes) -> DynaConfig:
        ddqn = {**self.ddqn, **changes.pop("ddqn", {})}
        return DynaConfig.from_dict({**self.to_dict(), **changes, "ddqn": ddqn})


def plan_policy(scenario, value, action, dest_point: int, policy: str = "smart",
                obs_features=None):
    """A plan (value and action per (model state, point)) as a policy with ``predict``: the
    exact optimum's :class:`~multiuav.optimum.OptimumPolicy` flying the learner's plan in an
    env with ``obs_features`` (default: the optimum's own)."""
    from multiuav.optimum import OptimumPolicy

    optimum = BAND_MODELS[policy].optimum(scenario, np.asarray(value), np.asarray(action),
                                          dest_point)
    return OptimumPolicy(optimum, tuple(obs_features) if obs_features else None)


class _BandModel:
    """What the learner knows of one band rule's one-UAV dynamics (MODEL §10, §14): its
    model state, the statistics its learned map keeps, the plan on them, and each action's
    model return. The model state ``s`` of a UAV is an index: its band for ``smart`` and
    ``optimal``, band + 2 · pending for ``blind`` (the planners' (p, b, pending))."""

    policy = "smart"
    n_states = 2
    n_actions = 12
    needs: tuple[str, ...] = ("position", "band")  # observation features the network needs

    def __init__(self, flights: Flights, config: DynaConfig, planner: Callable | None) -> None:
        self.flights, self.config, self.planner = flights, config, planner

    def state(self, band, pending):
        return np.asarray(band, dtype=np.int64)

    def band_pending(self, s):
        return s % 2, s >= 2

    @property
    def start_state(self) -> int:
        return int(self.flights.initial_band)

    def measure(self, radio: RadioMapEstimate, step: dict) -> None:
        """Add the step's measurements: the rate of the band flown (both with
        ``measure_both``)."""
        radio.update(step["next_band"], step["next_point"], step["cost"], step["failure"])
        if self.config.measure_both:
            other = 1 - step["next_band"]
            rows = np.arange(len(other))
            c2, f2 = self.flights.step_cost(step["rates"][rows, other], other)
            radio.update(other, step["next_point"], c2, f2)

    #: the name of the map's second statistic (its ``fail_sum``), if the rule's plan needs it
    second: str | None = None

    def learned_costs(self, radio: RadioMapEstimate) -> dict:
        """The learned map as the planner's (2, P) arrays: ``rate`` (mean rate cost) and, for
        rules with a :attr:`second` statistic, its estimated probability under that name."""
        cfg = self.config
        costs = {"rate": radio.cost(cfg.prior_weight, cfg.optimism, cfg.prior_block)}
        if self.second is not None:
            costs[self.second] = radio.cost(cfg.prior_weight, cfg.optimism, cfg.prior_block,
                                            failures=True)
        return costs

    def plan(self, costs: dict, w) -> tuple[np.ndarray, np.ndarray]:
        """(value, action), each (n_states, P)."""
        from multiuav.optimum import plan_smart

        planner = self.planner or plan_smart
        f = self.flights
        sol = planner(f.next_point, f.dest_point, w.rate * costs["rate"], w.time, w.switch)
        return np.asarray(sol.value), np.asarray(sol.action, dtype=np.int64)

    @staticmethod
    def _step_rewards(exp, point, next_point, switched, rate_cost) -> np.ndarray:
        """``exp.reward_of`` of the steps from ``point`` (n,) to ``next_point`` (n, k), with
        ``switched`` and ``rate_cost`` broadcast to (n, k): an (n, k) array."""
        shape = next_point.shape
        return exp.reward_of(np.broadcast_to(point[:, None], shape).ravel(), next_point.ravel(),
                             np.broadcast_to(switched, shape).ravel(),
                             np.broadcast_to(rate_cost, shape).ravel()).reshape(shape)

    def targets(self, exp, point, s) -> np.ndarray:
        """(n, n_actions): each action's first step on the learned map (the env's reward with
        the learned costs), then the plan's return to the destination."""
        a = np.arange(12)
        switched = np.broadcast_to(a >= 6, (len(point), 12))
        next_band = s[:, None] ^ switched
        next_point = self.flights.next_point[point[:, None], a % 6]
        reward = self._step_rewards(exp, point, next_point, switched,
                                    exp.cost[next_band, next_point])
        return reward + exp.plan_return[next_band, next_point]

    def model_step(self, exp, point, s, action, rng):
        """The next model state of each (point, s) under ``action`` (moves and switches are
        deterministic; the stochastic rules draw their band change from the learned map)."""
        return self.flights.next_point[point, action % 6], s ^ (action >= 6)

    @classmethod
    def optimum(cls, scenario, value, action, dest_point):
        """A plan (value, action) (n_states, P) as an :class:`~multiuav.optimum.Optimum`."""
        from multiuav.optimum import Optimum

        return Optimum(scenario, cls.policy, "reward", value, action, int(dest_point))


def _blind_states(array: np.ndarray) -> np.ndarray:
    """A blind planner's (2, 2, P) [band, pending, p] array as (4, P) [band + 2 pending, p]."""
    return np.asarray(array).transpose(1, 0, 2).reshape(4, -1)


def _blind_planner_layout(array: np.ndarray) -> np.ndarray:
    """The inverse of :func:`_blind_states`: (4, P) -> (2, 2, P) [band, pending, p]."""
    return np.asarray(array).reshape(2, 2, -1).transpose(1, 0, 2)


class _BlindModel(_BandModel):
    """``blind``: the move only; the band switches before the move when the last step failed.
    The map keeps the rate cost and the failure rate of each (band, point)."""

    policy = "blind"
    n_states = 4
    n_actions = 6
    needs = ("position", "band", "pending")
    second = "fail"

    def state(self, band, pending):
        return np.asarray(band, dtype=np.int64) + 2 * np.asarray(pending, dtype=np.int64)

    def plan(self, costs, w):
        from multiuav.optimum import plan_blind

        f = self.flights
        sol = plan_blind(f.next_point, f.dest_point, w.rate * costs["rate"], costs["fail"],
                         w.time, w.switch)
        return _blind_states(sol.value), _blind_states(np.asarray(sol.action, dtype=np.int64))

    def targets(self, exp, point, s):
        band, pending = self.band_pending(s)
        flown = np.broadcast_to((band ^ pending)[:, None], (len(point), 6))
        next_point = self.flights.next_point[point[:, None], np.arange(6)]
        fail = exp.costs["fail"][flown, next_point]
        reward = self._step_rewards(exp, point, next_point, pending[:, None],
                                    exp.cost[flown, next_point])
        ret = exp.plan_return
        return reward + (1 - fail) * ret[flown, next_point] + fail * ret[flown + 2, next_point]

    def model_step(self, exp, point, s, action, rng):
        band, pending = self.band_pending(s)
        flown = band ^ pending
        p2 = self.flights.next_point[point, action % 6]
        failed = rng.random(len(point)) < exp.costs["fail"][flown, p2]
        return p2, flown + 2 * failed

    @classmethod
    def optimum(cls, scenario, value, action, dest_point):
        from multiuav.optimum import Optimum

        return Optimum(scenario, "blind", "reward", _blind_planner_layout(value),
                       _blind_planner_layout(action), int(dest_point))


class _OracleModel(_BandModel):
    """``optimal``: the move only; at the new point the failure-aware oracle picks the band
    from both bands' rates (which it sees, as in the env). Each measurement of both rates at
    a point tells what the oracle does there for *either* band it arrives on: the map keeps,
    per (band arrived on, point), the rate cost of the band the oracle picks and how often
    it switches."""

    policy = "optimal"
    n_actions = 6
    second = "switch"  # the map's failure slot holds the oracle's switch indicator

    def measure(self, radio, step):
        from multiuav.sim.band_rules import oracle_band

        f = self.flights
        rates, point = step["rates"], step["next_point"]
        acted = np.ones(len(point), dtype=bool)
        for b in range(2):
            arrived_on = np.full(len(point), b, dtype=np.int64)
            chosen = oracle_band(rates, arrived_on, f.threshold_bps, acted)
            cost, _ = f.step_cost(rates[np.arange(len(point)), chosen], chosen)
            radio.update(arrived_on, point, cost, chosen != b)

    def plan(self, costs, w):
        from multiuav.optimum import plan_oracle

        f = self.flights
        step = w.rate * costs["rate"] + w.switch * costs["switch"]
        sol = plan_oracle(f.next_point, f.dest_point, step, 1.0 - costs["switch"], w.time)
        return np.asarray(sol.value), np.asarray(sol.action, dtype=np.int64)

    def targets(self, exp, point, s):
        arrive = np.broadcast_to(s[:, None], (len(point), 6))
        next_point = self.flights.next_point[point[:, None], np.arange(6)]
        switch = exp.costs["switch"][arrive, next_point]
        reward = self._step_rewards(exp, point, next_point, switch,
                                    exp.cost[arrive, next_point])
        ret = exp.plan_return
        return reward + (1 - switch) * ret[arrive, next_point] + switch * ret[1 - arrive,
                                                                              next_point]

    def model_step(self, exp, point, s, action, rng):
        p2 = self.flights.next_point[point, action % 6]
        switched = rng.random(len(point)) < exp.costs["switch"][s, p2]
        return p2, s ^ switched


BAND_MODELS = {"smart": _BandModel, "blind": _BlindModel, "optimal": _OracleModel}



class _ModelExperience:
    """Minibatches for ``DoubleDQN.train``: simulated n-step rollouts on the learned map plus
    real one-step transitions (stands in for SB3's replay buffer; ``sample`` is all it uses)."""

    def __init__(self, flights: Flights, obs_codec, weights: np.ndarray, gamma: float,
                 config: DynaConfig, rng: np.random.Generator, device,
                 model: _BandModel | None = None) -> None:
        self.flights, self.codec, self.rng = flights, obs_codec, rng
        self.model = model if model is not None else BAND_MODELS[flights.band_policy](
            flights, config, None)
        self.weights, self.gamma, self.config, self.device = weights, gamma, config, device
        size = config.state_buffer
        self.size, self.full, self.head = size, False, 0
        self.point = np.zeros(size, dtype=np.intp)
        self.state = np.zeros(size, dtype=np.int64)  # model state (band [+ 2 pending])
        self.action = np.zeros(size, dtype=np.int64)
        self.next_point = np.zeros(size, dtype=np.intp)
        self.next_state = np.zeros(size, dtype=np.int64)
        self.reward = np.zeros(size)
        self.done = np.zeros(size, dtype=bool)
        self.costs = {}  # the learned map's (2, P) arrays (rate cost, and the rule's others)
        self.cost = None  # (2, P) learned rate cost
        self.plan = None  # (S, P) plan actions, S = the model's n_states
        self.value = None  # (S, P) the plan's cost to go
        self.plan_return = None  # (S, P) return of following the plan to the destination
        dest = flights.coords[flights.dest_point]
        self.distance = np.abs(flights.coords - dest).sum(axis=1)  # lattice Manhattan (F4)
        self.is_start = np.zeros(flights.n_points, dtype=bool)  # start points seen so far
        self.onpolicy = None  # (point, model state, cumulative sampling probability)
        self.onpolicy_arrival = float("nan")
        self.hard = np.zeros(0, dtype=np.int64)  # keys point * S + state found on a cycle
        self.arrived = False  # a refresh has seen model arrival >= 0.99
        self.last_refresh: dict = {}  # what the last refresh found (onpolicy.csv columns)

    def add_starts(self, points: np.ndarray) -> None:
        self.is_start[points] = True

    @property
    def starts(self) -> np.ndarray:
        """Distinct start points the flights saw (flat lattice indices, sorted)."""
        return np.flatnonzero(self.is_start)

    def all_action_targets(self, point: np.ndarray, state: np.ndarray) -> np.ndarray:
        """(n, n_actions) model returns of every action from each (point, model state): the
        action's first step on the learned map (the env's reward with the learned costs,
        in expectation over the rule's band change), then the plan's return to the
        destination (:meth:`_BandModel.targets`)."""
        return self.model.targets(self, point, state)

    def _rollouts(self, greedy: Callable, rng: np.random.Generator, n: int | None = None):
        """Fly ``greedy`` from ``n`` (default ``onpolicy_starts``) observed starts (drawn
        with ``rng``) in the learned model for up to K moves: the visited points, model
        states and rollout index per step, and which rollouts did not arrive."""
        f = self.flights
        point = rng.choice(self.starts, size=n or self.config.onpolicy_starts)
        state = np.full(len(point), self.model.start_state, dtype=np.int64)
        live = np.arange(len(point))
        seen_p, seen_s, seen_r = [], [], []
        # greedy is a function of (point, state): ask it once per distinct pair, since the
        # rollouts' paths merge (the same actions as asking at every visit, for less)
        memo = np.full(self.model.n_states * f.n_points, -1, dtype=np.int64)
        for _ in range(f.max_moves):
            seen_p.append(point[live]), seen_s.append(state[live]), seen_r.append(live)
            key = state[live] * f.n_points + point[live]
            new = np.unique(key[memo[key] < 0])
            if new.size:
                memo[new] = greedy(new % f.n_points, new // f.n_points)
            action = memo[key]
            point[live], state[live] = self.model.model_step(self, point[live], state[live],
                                                             action, rng)
            live = live[point[live] != f.dest_point]
            if live.size == 0:
                break
        looped = np.zeros(len(point), dtype=bool)
        looped[live] = True
        return seen_p, seen_s, seen_r, looped

    def model_arrival(self, greedy: Callable, rng: np.random.Generator, n: int) -> float:
        """Share of ``n`` rollouts of ``greedy`` in the learned model that arrive within K
        moves (a diagnostic: draws from ``rng``, changes nothing)."""
        return 1.0 - float(self._rollouts(greedy, rng, n)[3].mean())

    def refresh_onpolicy(self, greedy: Callable) -> None:
        """Fly ``greedy(point, state) -> actions`` from ``onpolicy_starts`` observed starts
        (the initial band, nothing pending) in the learned model for up to K moves; keep the
        visited states, those of rollouts that do not arrive weighted by ``loop_weight``,
        those on their cycles by ``cycle_weight``."""
        f, cfg, n_states = self.flights, self.config, self.model.n_states
        seen_p, seen_s, seen_r, looped = self._rollouts(greedy, self.rng)
        key = np.concatenate(seen_p) * n_states + np.concatenate(seen_s)
        rollout = np.concatenate(seen_r)
        # a state a rollout visits twice lies on its cycle
        _, pair_inverse, pair_count = np.unique(rollout * (n_states * f.n_points) + key,
                                                return_inverse=True, return_counts=True)
        on_cycle = pair_count[pair_inverse] >= 2
        unique, inverse, visits = np.unique(key, return_inverse=True, return_counts=True)
        weight = np.ones(len(unique))
        np.maximum.at(weight, inverse, np.where(on_cycle, cfg.cycle_weight, np.where(
            looped[rollout], cfg.loop_weight, 1.0)))
        if cfg.visit_power:
            weight *= visits.astype(float) ** cfg.visit_power
        self.onpolicy = (unique // n_states, unique % n_states,
                         np.cumsum(weight) / weight.sum())
        self.onpolicy_arrival = 1.0 - float(looped.mean())
        cycle_keys = np.unique(key[on_cycle])
        self.arrived = self.arrived or self.onpolicy_arrival >= 0.99
        if self.config.hard_fraction and self.arrived:
            self.hard = np.union1d(self.hard, cycle_keys)
        self.last_refresh = {
            "cycle_states": len(cycle_keys), "model_arrival": self.onpolicy_arrival,
            "hard_states": len(self.hard),
            # median lattice distance of the cycle states to the goal
            "cycle_distance": (float(np.median(self.distance[cycle_keys // n_states]))
                               if len(cycle_keys) else float("nan"))}

    def sample_states(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``n`` (point, model state) pairs: ``onpolicy_fraction`` of them from the on-policy
        rollouts, the rest from the flights' recent states."""
        stored = self.size if self.full else self.head
        n_on = round(self.config.onpolicy_fraction * n) if self.onpolicy is not None else 0
        n_hard = round(self.config.hard_fraction * n) if len(self.hard) else 0
        idx = self.rng.integers(stored, size=n - n_on - n_hard)
        point, state = self.point[idx], self.state[idx]
        if n_hard:
            key = self.hard[self.rng.integers(len(self.hard), size=n_hard)]
            point = np.concatenate([point, key // self.model.n_states])
            state = np.concatenate([state, key % self.model.n_states])
        if n_on:
            op_point, op_state, cdf = self.onpolicy
            j = np.minimum(np.searchsorted(cdf, self.rng.random(n_on), side="right"),
                           len(cdf) - 1)
            point = np.concatenate([point, op_point[j]])
            state = np.concatenate([state, op_state[j]])
        return point, state

    def add(self, step: dict, reward: np.ndarray) -> None:
        n = len(reward)
        idx = (self.head + np.arange(n)) % self.size
        self.point[idx] = step["point"]
        self.state[idx] = self.model.state(step["band"], step["pending"])
        self.action[idx] = step["action"]
        self.next_point[idx] = step["next_point"]
        self.next_state[idx] = self.model.state(step["next_band"], step["next_pending"])
        self.reward[idx], self.done[idx] = reward, step["arrived"]
        self.full = self.full or self.head + n >= self.size
        self.head = (self.head + n) % self.size

    def reward_of(self, point, next_point, switched, rate_cost) -> np.ndarray:
        """The env's reward (MODEL §10 with the config's F4 / F5 weights) of the given steps
        (``switched`` may be a switch probability: the expected reward)."""
        terms = np.empty((len(point), 5))
        terms[:, 0] = -1.0
        terms[:, 1] = -rate_cost
        terms[:, 2] = -np.asarray(switched, dtype=float)
        terms[:, 3] = self.distance[point] - self.distance[next_point]
        terms[:, 4] = next_point == self.flights.dest_point
        return terms @ self.weights

    def encode(self, point, state) -> np.ndarray:
        """The env's observation of one UAV at these (point, model state) states."""
        pos = self.flights.coords[point]
        band, pending = self.model.band_pending(np.asarray(state))
        return self.codec.encode(pos, pos, band, None, 0, np.ones(len(point), dtype=bool),
                                 pending=pending)

    def sample(self, batch_size: int, env=None):
        import torch as th
        from stable_baselines3.common.type_aliases import ReplayBufferSamples

        stored = self.size if self.full else self.head
        n_real = round(self.config.real_fraction * batch_size)
        n_sim = batch_size - n_real
        f, nxt = self.flights, self.flights.next_point
        # simulated: visited state, uniform action, then the plan on the learned map
        idx = self.rng.integers(stored, size=n_sim)
        p0, b0 = self.point[idx], self.state[idx]
        a0 = self.rng.integers(12, size=n_sim)
        p, b = p0.copy(), b0.copy()
        ret = np.zeros(n_sim)
        disc = np.ones(n_sim)
        done = np.zeros(n_sim, dtype=bool)
        if self.config.rollout_steps == 0:  # first step, then the plan's return from there
            switched = a0 >= 6
            b, p = b0 ^ switched, nxt[p0, a0 % 6]
            ret = self.reward_of(p0, p, switched, self.cost[b, p]) + self.plan_return[b, p]
            done[:] = True
        for k in range(self.config.rollout_steps):
            a = a0 if k == 0 else self.plan[b, p]
            switched = a >= 6
            b2 = b ^ switched
            p2 = nxt[p, a % 6]
            r = self.reward_of(p, p2, switched, self.cost[b2, p2])
            live = ~done
            ret += np.where(live, disc * r, 0.0)
            disc = np.where(live, disc * self.gamma, disc)
            p, b = np.where(live, p2, p), np.where(live, b2, b)
            done = done | (live & (p2 == f.dest_point))
            if done.all():
                break
        # real one-step transitions
        jdx = self.rng.integers(stored, size=n_real)
        obs = np.concatenate([self.encode(p0, b0), self.encode(self.point[jdx],
                                                                  self.state[jdx])])
        next_obs = np.concatenate([self.encode(p, b), self.encode(self.next_point[jdx],
                                                                    self.next_state[jdx])])
        actions = np.concatenate([a0, self.action[jdx]])
        rewards = np.concatenate([ret, self.reward[jdx]])
        dones = np.concatenate([done, self.done[jdx]])
        discounts = np.concatenate([disc, np.full(n_real, self.gamma)])

        def t(x, dtype=th.float32):
            return th.as_tensor(np.asarray(x), dtype=dtype, device=self.device)

        return ReplayBufferSamples(t(obs), t(actions[:, None], th.int64), t(next_obs),
                                   t(dones[:, None]), t(rewards[:, None]),
                                   t(discounts[:, None]))


def train_dyna(config: DynaConfig, runs_dir: str = "runs",  # noqa: C901 - the run loop
               planner: Callable | None = None,
               progress: bool = True) -> Path:
    """Run ``config``; return the run directory (``dyna.json``, ``config.json`` — the DDQN
    part as a TrainConfig —, ``eval.csv``, ``model.zip`` — the final DDQN, loadable by
    ``train.policy.TrainedPolicy`` —, and
    ``radio_map_estimate.npz``, the learned map's counts and sums)."""
    import torch as th
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.utils import polyak_update

    from multiuav.envs.codec import default_features
    from train.bridge import make_vec_env
    from train.run import _build_model, env_kwargs, evaluate_greedy_batched, make_env_fn

    tc = config.train_config()
    if tc.band_policy not in BAND_MODELS or tc.n_uavs != 1:
        raise ValueError(f"the Dyna learner flies one UAV (n_uavs 1) with band_policy one of "
                         f"{tuple(BAND_MODELS)}; got {tc.band_policy!r}, n_uavs {tc.n_uavs}")
    model_cls = BAND_MODELS[tc.band_policy]
    if config.targets == "one" and tc.band_policy != "smart":
        raise ValueError("dyna targets = 'one' (the first version) is for smart only")
    if planner is not None and tc.band_policy != "smart":
        raise ValueError("a custom planner is for smart only")
    features = tuple(tc.obs_features) if tc.obs_features else None
    th.set_num_threads(tc.torch_threads)
    run_dir = Path(runs_dir) / config.name
    if run_dir.exists() and any(run_dir.glob("*.zip")):
        raise ValueError(f"run directory {run_dir} already holds a run; choose another --name")
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(run_dir / "dyna.json", json.dumps(config.to_dict(), indent=1))
    atomic_write_text(run_dir / "config.json", json.dumps(tc.to_dict(), indent=1))
    env_fn = make_env_fn(tc)
    eval_kwargs = env_kwargs(tc)  # the evaluations' env, batched (train.run)
    env = env_fn()
    scenario = env.scenario
    features = features or default_features(scenario, tc.band_policy)
    missing = [f for f in model_cls.needs if f not in features]
    extra = [f for f in features if f not in ("position", "band", "pending")]
    if missing or extra:
        raise ValueError(
            f"the {tc.band_policy} Dyna learner's network sees its model state: ddqn."
            f"obs_features must hold {list(model_cls.needs)} (and at most 'pending' more); "
            f"got {list(features)}" + (f" (missing {missing})" if missing else "")
            + (f" ({extra} cannot be encoded from a model state)" if extra else ""))
    atomic_write_text(run_dir / "scenario.json", scenario.to_json())

    venv = make_vec_env(env_fn, n_copies=1, seed=tc.seed)  # spaces for SB3 only
    model = _build_model(tc, venv, q_policy=config.normalise_q)
    model.set_logger(configure(str(run_dir), ["csv"]))
    flights = Flights(scenario, config.n_flights, seed=int(
        np.random.SeedSequence([tc.seed, 1]).generate_state(1)[0]), radio_map=env.sim.radio_map,
        band_policy=tc.band_policy)
    rng = np.random.default_rng([tc.seed, 2])
    radio = RadioMapEstimate(scenario.area.shape, scenario.reward.rate_cost_cap)
    band_model = model_cls(flights, config, planner)
    experience = _ModelExperience(flights, env.obs_codec, reward_weights(scenario.reward),
                                  tc.gamma, config, rng, model.device, band_model)
    experience.add_starts(flights.point)
    model.replay_buffer = experience
    w = scenario.reward
    all_targets = config.targets == "all"

    def replan():
        costs = band_model.learned_costs(radio)
        value, action = band_model.plan(costs, w)
        experience.costs, experience.cost = costs, costs["rate"]
        experience.plan, experience.value = action, value
        # The plan's return to the destination under the env's reward: −(its cost) plus the
        # F4 potential (distance left) and the F5 bonus still to come (γ = 1).
        arrive = np.arange(flights.n_points) != flights.dest_point
        experience.plan_return = (-value + w.progress * experience.distance
                                  + w.arrival * arrive)

    def greedy(point, band, net=None):
        net = model.q_net if net is None else net
        out = np.empty(len(point), dtype=np.int64)
        with th.no_grad():
            for i in range(0, len(point), 65_536):
                obs = th.as_tensor(experience.encode(point[i:i + 65_536], band[i:i + 65_536]))
                out[i:i + 65_536] = net._predict(obs).numpy()  # masked if so
        return out

    diagnostic_rng = np.random.default_rng([tc.seed, 3])

    def policy_model_arrival() -> float:
        # the run's policy (the Polyak average) flown in the model; nan without one
        if not config.ema_tau or not config.watch_starts:
            return float("nan")
        return experience.model_arrival(
            lambda p, b: greedy(p, b, model.q_net_target), diagnostic_rng, config.watch_starts)

    def set_output_scale():
        # the first plan on measured data: Q-values are of the order of its returns
        returns = experience.plan_return[band_model.start_state, experience.starts]
        offset, scale = float(returns.mean()), float(max(returns.std(), 1e-3))
        model.policy.set_output_scale(offset, scale)
        atomic_write_text(run_dir / "config.json", json.dumps(
            tc.replace(q_offset=offset, q_scale=scale).to_dict(), indent=1))

    def learn(n_updates: int = config.updates_per_step):
        if not all_targets:
            model.train(n_updates, tc.batch_size)
            polyak_update(model.q_net.parameters(), model.q_net_target.parameters(),
                          config.tau)
            return
        for k in range(n_updates):
            every = (config.repair_every if config.repair_every and experience.arrived
                     and experience.onpolicy_arrival < 1 else config.onpolicy_every)
            if experience.onpolicy is None or model._n_updates % every == 0:
                experience.refresh_onpolicy(greedy)
                refresh_log.append({"gradient_steps": model._n_updates,
                                    "timesteps": done_steps, **experience.last_refresh,
                                    "policy_model_arrival": policy_model_arrival()})
            point, band = experience.sample_states(tc.batch_size)
            obs = th.as_tensor(experience.encode(point, band))
            targets = th.as_tensor(experience.all_action_targets(point, band),
                                   dtype=th.float32)
            losses.append(model.fit_q_values(obs, targets, prepare=k == 0,
                                             advantage_weight=config.advantage_weight,
                                             margin_weight=config.margin_weight,
                                             margin=config.margin))
            if config.ema_tau:  # a running mean until 1 / ema_tau updates, then the EMA
                polyak_update(model.q_net.parameters(), model.q_net_target.parameters(),
                              max(config.ema_tau, 1.0 / model._n_updates))

    @contextmanager
    def run_policy():
        # the network the run reports and saves: the Polyak average where ema_tau is set
        if not config.ema_tau:
            yield
            return
        online = {k: v.clone() for k, v in model.q_net.state_dict().items()}
        model.q_net.load_state_dict(model.q_net_target.state_dict())
        try:
            yield
        finally:
            model.q_net.load_state_dict(online)

    def evaluate_row(done_steps: int) -> dict:
        with run_policy():
            result = evaluate_greedy_batched(model, eval_kwargs, seeds)
        row = {"timesteps": done_steps, **result.as_dict()}
        row["polished"] = float(model._n_updates >= total_updates and config.polish_updates > 0)
        if config.eval_plan:
            policy = plan_policy(scenario, experience.value, experience.plan,
                                 flights.dest_point, tc.band_policy, features)
            plan_result = evaluate_greedy_batched(policy, eval_kwargs, seeds)
            row.update({f"plan_{k}": v for k, v in plan_result.as_dict().items()
                        if k in ("arrival_rate", "failure_pct", "episode_return")})
        row["seen_fraction"] = float((radio.count > 0).mean())
        row["gradient_steps"] = float(model._n_updates)
        if all_targets and learning:  # the greedy network flown in the model, now
            experience.refresh_onpolicy(greedy)
        row["model_arrival"] = experience.onpolicy_arrival
        if config.ema_tau:
            row["policy_model_arrival"] = policy_model_arrival()
        row["loss"] = float(np.mean(losses)) if losses else float("nan")
        losses.clear()
        row["wall_s"] = time.perf_counter() - started
        row["cpu_s"] = time.process_time() - cpu_started
        return row

    n_steps = -(-config.measurements // config.n_flights)  # flight steps in the run
    first_learning_step = -(-config.replan_every // config.n_flights) if all_targets else 1
    total_updates = (max(n_steps - first_learning_step + 1, 0) * config.updates_per_step
                     + config.polish_updates)

    def progress_left(done_steps: int) -> float:
        if all_targets:  # share of the gradient steps left (measurements, then polishing)
            return max(1.0 - model._n_updates / max(total_updates, 1), 0.0)
        return max(1.0 - done_steps / config.measurements, 0.0)

    refresh_log: list[dict] = []  # every on-policy refresh of training: when, what it found

    def save_progress() -> None:
        # eval.csv, onpolicy.csv and model.zip (the run's policy) after an evaluation
        write_eval_csv(run_dir / "eval.csv", history)
        if all_targets:
            write_eval_csv(run_dir / "onpolicy.csv", refresh_log, (
                "gradient_steps", "timesteps", "cycle_states", "model_arrival", "hard_states",
                "policy_model_arrival", "cycle_distance"))
        with run_policy():
            atomic_write(run_dir / "model.zip", model.save)

    seeds = range(tc.eval_seed_base, tc.eval_seed_base + tc.n_eval_episodes)
    history: list[dict] = []
    started, cpu_started = time.perf_counter(), time.process_time()
    replan()
    done_steps, next_replan, next_eval = 0, config.replan_every, config.eval_every
    # with all-action targets, updates start after the first plan on measured data
    learning = not all_targets
    losses: list[float] = []
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=config.measurements, desc=config.name, unit="step", dynamic_ncols=True)
    while done_steps < config.measurements:
        plan_action = experience.plan[band_model.state(flights.band, flights.pending),
                                      flights.point]
        explore = rng.random(config.n_flights) < config.flight_eps
        actions = np.where(explore, rng.integers(flights.n_actions, size=config.n_flights),
                           plan_action)
        step = flights.step(actions)
        band_model.measure(radio, step)
        experience.add(step, experience.reward_of(step["point"], step["next_point"],
                                                  step["switched"], step["cost"]))
        restarted = step["arrived"] | step["truncated"]
        experience.add_starts(flights.point[restarted])
        done_steps += config.n_flights
        # SB3's learning-rate schedule runs on the share of the budget left
        model._current_progress_remaining = progress_left(done_steps)
        if done_steps >= next_replan:
            next_replan += config.replan_every
            replan()
            if not learning:
                learning = True
                if config.normalise_q:
                    set_output_scale()
        if learning:
            learn()
        if done_steps >= next_eval or done_steps >= config.measurements:
            next_eval += config.eval_every
            row = evaluate_row(done_steps)
            history.append(row)
            save_progress()
            if bar is not None:
                bar.set_postfix(arrival=f"{row['arrival_rate']:.2f}",
                                fail=f"{row['failure_pct']:.1f}%")
        if bar is not None:
            bar.n = min(done_steps, config.measurements)
            bar.refresh()
    if bar is not None:
        bar.close()
    if config.polish_updates and learning:  # the final plan, frozen
        for start in range(0, config.polish_updates, config.updates_per_step):
            model._current_progress_remaining = progress_left(done_steps)
            learn(min(config.updates_per_step, config.polish_updates - start))
        history.append(evaluate_row(done_steps))
        save_progress()

    def save_map(tmp: str) -> None:
        # the map's second statistic under its meaning (optimal: the oracle's switches)
        with open(tmp, "wb") as fh:
            np.savez(fh, count=radio.count, cost_sum=radio.cost_sum,
                     **{f"{band_model.second or 'fail'}_sum": radio.fail_sum})

    atomic_write(run_dir / "radio_map_estimate.npz", save_map)
    venv.close()
    return run_dir


def main(argv: list[str] | None = None) -> int:
    from train.__main__ import _parse_set

    parser = argparse.ArgumentParser(prog="python -m train.dyna", description=__doc__.split(
        "\n")[0])
    add_run_arguments(parser, "dyna/paper_smart_T3",
                      "a JSON file or the name of one in train/configs/ (dyna/...)",
                      "override a field (JSON value); ddqn.FIELD=VALUE for the DDQN part")
    args = parser.parse_args(argv)
    try:
        config = DynaConfig.from_file(args.config)
        changes = _parse_set(args.set)
        ddqn = {k.removeprefix("ddqn."): v for k, v in changes.items() if k.startswith("ddqn.")}
        changes = {k: v for k, v in changes.items() if not k.startswith("ddqn.")}
        if args.name:
            changes["name"] = args.name
        config = config.replace(**changes, ddqn=ddqn)
        run_dir = train_dyna(config, runs_dir=args.runs_dir, progress=not args.no_progress)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"run written to {run_dir}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
