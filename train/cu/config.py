"""The CU learner's settings: :class:`CUConfig` (the DDQN part is a
:class:`~train.config.TrainConfig` under ``ddqn``, with ``n_uavs`` and ``obs_features``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from train.config import CONFIG_DIR, LearnerConfig

__all__ = ["CONTINUATIONS", "CU_CONFIG_DIR", "CUConfig"]

CU_CONFIG_DIR = CONFIG_DIR / "cu"
#: What an action's model return adds after its step (:mod:`train.cu.model`).
CONTINUATIONS = ("experienced", "alone")


@dataclass(frozen=True)
class CUConfig(LearnerConfig):
    """Settings of one run of the CU learner (:mod:`train.cu`); ``ddqn`` holds
    :class:`~train.config.TrainConfig` fields (scenario, threshold, ``n_uavs``, ``obs_features``,
    seed, network, learning rate, batch, evaluation seeds)."""

    KIND = "cu"

    name: str = "cu_paper_smart_n4"
    ddqn: dict = field(default_factory=dict)
    measurements: int = 8_000_000
    """Slot-steps flown (one UAV's step each), all UAVs of every flight together."""
    n_flights: int = 512
    """Episodes of N UAVs flown in parallel (B · N slots a step)."""
    flight_eps: float = 0.1
    """Share of the slots that take a random action each step (the others: the greedy network,
    the plan before the network has been fitted)."""
    replan_every: int = 1_000_000
    """Slot-steps between two plans on the learned maps."""
    prior_weight: float = 1.0
    """Weight (in measurements) of a point's prior in its estimate."""
    optimism: float = 0.5
    """Shrinks the prior of rarely measured points towards free (exploration)."""
    prior_block: int = 5
    """Side (lattice points) of the horizontal blocks whose mean is the prior."""
    updates_per_step: int = 4
    """Q-network gradient steps per flight step (after the first plan)."""
    state_buffer: int = 400_000
    """Recently visited (point, band, cell load) states kept for sampling."""
    polish_updates: int = 2_000
    """Gradient steps on the final maps after the last flight."""
    advantage_weight: float = 1.0
    margin_weight: float = 10.0
    margin: float = 0.5
    ema_tau: float = 0.002
    """Polyak averaging of the trained network: the run's policy (0: the network itself)."""
    normalise_q: bool = True
    continuation: str = "experienced"
    """The cost to go after an action's step: the plan on the ``experienced`` map (costs as
    the UAVs measured them, time sharing and interference of the training traffic included) or
    on the ``alone`` map (the one-UAV costs: measurements with their time share removed)."""
    eval_every: int = 2_000_000
    destinations: int = 64
    """Where the scenario draws a destination per UAV: the live training destinations, drawn
    as the scenario draws them (seeded); new flights fly to one of them, and each has its plan
    on the CU's map. Unused where the destination is fixed."""
    destination_every: int = 25_000
    """Where destinations vary: slot-steps between two new training destinations (each new one,
    planned on the CU's map of the moment, replaces the oldest live one), so a run trains on
    about measurements / destination_every + destinations of them. The network is evaluated on
    the scenario's own draws: destinations it never trained on."""

    def __post_init__(self) -> None:
        for name in ("measurements", "n_flights", "replan_every", "prior_block",
                     "updates_per_step", "state_buffer", "eval_every", "destinations",
                     "destination_every"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"cu config {name} must be an integer >= 1, got {value!r}")
        if isinstance(self.polish_updates, bool) or not isinstance(self.polish_updates, int) \
                or self.polish_updates < 0:
            raise ValueError(f"cu config polish_updates must be an integer >= 0, got "
                             f"{self.polish_updates!r}")
        for name in ("flight_eps", "optimism", "ema_tau"):
            value = getattr(self, name)
            if not 0 <= value <= 1:
                raise ValueError(f"cu config {name} must be in [0, 1], got {value!r}")
        if not self.advantage_weight > 0 or not self.margin_weight >= 0 \
                or not 0 < self.margin <= 1:
            raise ValueError(f"cu config needs advantage_weight > 0, margin_weight >= 0, margin "
                             f"in (0, 1]; got {self.advantage_weight!r}, {self.margin_weight!r}, "
                             f"{self.margin!r}")
        if self.prior_weight < 0:
            raise ValueError(f"cu config prior_weight must be >= 0, got {self.prior_weight!r}")
        if self.continuation not in CONTINUATIONS:
            raise ValueError(f"cu config continuation must be one of {CONTINUATIONS}, got "
                             f"{self.continuation!r}")
        tc = self.train_config()
        if tc.gamma != 1:
            raise ValueError("cu config needs ddqn.gamma = 1: the model return of an action is "
                             "its first step plus the plan's undiscounted return")
