"""Exact optima as policies: ``predict(observation, state=None, episode_start=None,
deterministic=True) -> (actions, state)`` like :mod:`multiuav.policies.scripted`.

The policy decodes the lattice point and the band from the observation and looks the action up
in the solution. The paper's observation of ``blind`` and ``optimal`` is the position only,
which cannot carry the band (nor blind's pending switch), so these optima are flown in an env
whose observation adds them (:data:`OPTIMUM_FEATURES`); observation features never change the
dynamics, so it is the same MDP. A time-indexed smart solution (K-capped, see
:func:`~multiuav.optimum.solve.solve`) reads the moves left from the ``time`` feature.
Blind's pending flag is the ``pending`` feature where the observation has it, else "the last
step failed": from the ``rate`` feature (min(R / R_TH, 4) / 4 < 1/4) except at the episode's
first step (``time`` feature = 1), when nothing is pending. (The float32 feature rounds R / R_TH
within 6e-8 below 1 up to the threshold: such a step is read as passing, a probability ~1e-7
per step.)
"""

from __future__ import annotations

import numpy as np

from multiuav.envs.codec import RATE_RATIO_CAP, ObservationCodec
from multiuav.optimum.solve import OPTIMUM_POLICIES, Optimum
from multiuav.sim.band_rules import band_rule

__all__ = ["OPTIMUM_FEATURES", "OptimumPolicy"]

#: Observation features the optimum of each band policy is flown with (the rule's
#: ``optimum_features``).
OPTIMUM_FEATURES: dict[str, tuple[str, ...]] = {
    name: band_rule(name).optimum_features for name in OPTIMUM_POLICIES}


class OptimumPolicy:
    """Fly an :class:`~multiuav.optimum.solve.Optimum` (one UAV, fixed destination)."""

    def __init__(self, optimum: Optimum, obs_features: tuple[str, ...] | None = None) -> None:
        self.rule = rule = band_rule(optimum.policy)
        features = tuple(obs_features or rule.optimum_features)
        self._timed = optimum.action.ndim == 3
        # the model state's features; a pending switch is read from the last step's rate
        # and the time where the observation has no ``pending`` feature
        self._reads_pending = "pending" in rule.state_features
        state = tuple(f for f in rule.state_features
                      if f != "pending" or "pending" in features)
        needed = ("position", *state)
        if self._reads_pending and "pending" not in features:
            needed += ("rate", "time")
        if self._timed:
            needed += ("time",)
        needed = tuple(dict.fromkeys(needed))
        missing = [f for f in needed if f not in features]
        if missing:
            raise ValueError(f"the {optimum.policy} optimum needs the observation features "
                             f"{needed}; missing {missing}")
        scenario = optimum.scenario
        self.optimum = optimum
        self._slices = ObservationCodec(scenario, features, n_neighbours=0).slices
        shape = np.array(scenario.area.shape)
        self._span = np.maximum(shape - 1, 1)
        self._strides = np.array([shape[1] * shape[2], shape[2], 1])

    def _feature(self, obs, name: str):
        return obs[:, self._slices[name]][:, 0]

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.atleast_2d(np.asarray(observation, dtype=np.float32))
        pos = np.rint(obs[:, self._slices["position"]] * self._span).astype(np.int64)
        point = pos @ self._strides
        band = np.rint(self._feature(obs, "band")).astype(np.int64)
        pending = np.zeros(len(band), dtype=bool)
        if self._reads_pending:
            if "pending" in self._slices:
                pending = np.rint(self._feature(obs, "pending")) > 0
            else:
                failed = self._feature(obs, "rate") < np.float32(1.0 / RATE_RATIO_CAP)
                first = self._feature(obs, "time") >= 1.0
                pending = failed & ~first
        s = self.rule.model_state(band, pending)
        action = self.optimum.action
        if self._timed:  # action[k − 1] with k = K − t moves left
            horizon = action.shape[0]
            left = np.rint(self._feature(obs, "time") * horizon).astype(np.int64)
            return action[np.clip(left, 1, horizon) - 1, s, point].astype(np.int64), state
        return action[s, point].astype(np.int64), state
