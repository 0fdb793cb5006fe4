"""The model-based learner's settings: :class:`DynaConfig` (the DDQN part is a
:class:`~train.config.TrainConfig` under ``ddqn``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from train.config import CONFIG_DIR, LearnerConfig

__all__ = ["DYNA_CONFIG_DIR", "DynaConfig"]

DYNA_CONFIG_DIR = CONFIG_DIR / "dyna"


@dataclass(frozen=True)
class DynaConfig(LearnerConfig):
    """Settings of one Dyna run; ``ddqn`` holds :class:`~train.config.TrainConfig` fields
    (scenario, threshold, seed, network, learning rate, γ, batch, reward shaping, evaluation
    seeds); the other fields are the model-based part."""

    KIND = "dyna"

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
    replan_every: int = 250_000
    """Measurements between two plans on the learned map."""
    prior_weight: float = 1.0
    """Pseudo-count of the prior in the cost estimate (``RadioMapEstimate.cost``)."""
    optimism: float = 0.5
    """The prior is (1 − optimism) × the block mean: optimism sends the plan to rarely seen
    points."""
    prior_block: int = 5
    """Side (lattice points) of the horizontal blocks whose mean is the prior."""
    updates_per_step: int = 2
    """Gradient steps per flight step (one flight step = ``n_flights`` measurements)."""
    onpolicy_fraction: float = 0.5
    """Share of each minibatch drawn from the states the greedy network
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
    ema_tau: float = 0.0
    """The run's policy (evaluated, saved in ``model.zip``) is a Polyak
    average of the trained network, updated by this coefficient after every gradient step
    (kept in SB3's otherwise unused target network; the plain mean of all updates so far
    until there are 1 / ema_tau of them, so the random initial weights do not linger), which
    smooths the update-to-update jitter of the greedy actions at near-ties; 0 = the trained
    network itself."""
    state_buffer: int = 200_000
    """Recently visited (point, model state) states kept for sampling."""
    eval_every: int = 250_000
    """Measurements between greedy evaluations."""
    eval_plan: bool = True
    """Also evaluate the plan's own greedy policy (``plan_*`` columns of ``eval.csv``)."""

    @property
    def total_updates(self) -> int:
        """The run's gradient updates: ``updates_per_step`` per flight step from the first plan
        on measured data (``replan_every``) to the last measurement, then ``polish_updates``."""
        n_steps = -(-self.measurements // self.n_flights)  # flight steps in the run
        first_learning_step = -(-self.replan_every // self.n_flights)
        return (max(n_steps - first_learning_step + 1, 0) * self.updates_per_step
                + self.polish_updates)

    def __post_init__(self) -> None:
        for name in ("measurements", "n_flights", "replan_every", "prior_block",
                     "updates_per_step", "state_buffer", "eval_every", "onpolicy_every",
                     "onpolicy_starts"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"dyna config {name} must be an integer >= 1, got {value!r}")
        if not self.advantage_weight > 0:
            raise ValueError(f"dyna config advantage_weight must be > 0, got "
                             f"{self.advantage_weight!r}")
        if not self.cycle_weight >= 1:
            raise ValueError(f"dyna config cycle_weight must be >= 1, got {self.cycle_weight!r}")
        if not self.loop_weight >= 1:
            raise ValueError(f"dyna config loop_weight must be >= 1, got {self.loop_weight!r}")
        for name in ("flight_eps", "optimism", "onpolicy_fraction", "visit_power"):
            value = getattr(self, name)
            if not 0 <= value <= 1:
                raise ValueError(f"dyna config {name} must be in [0, 1], got {value!r}")
        for name in ("polish_updates", "watch_starts"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"dyna config {name} must be an integer >= 0, got {value!r}")
        self._check_learning()
        if self.train_config().gamma != 1:
            raise ValueError("dyna config needs ddqn.gamma = 1: the model return of an action "
                             "is its first step plus the plan's undiscounted return")
        if self.prior_weight < 0:
            raise ValueError(f"dyna config prior_weight must be >= 0, got {self.prior_weight!r}")
        self.train_config()  # validates the DDQN part

    def _check_learning(self) -> None:
        if not self.margin_weight >= 0 or not 0 < self.margin <= 1:
            raise ValueError(f"dyna config margin_weight must be >= 0 and margin in (0, 1], "
                             f"got {self.margin_weight!r}, {self.margin!r}")
        if not 0 <= self.ema_tau <= 1:
            raise ValueError(f"dyna config ema_tau must be in [0, 1], got {self.ema_tau!r}")
