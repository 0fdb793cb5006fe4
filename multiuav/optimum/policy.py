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
from multiuav.optimum.solve import Optimum

__all__ = ["OPTIMUM_FEATURES", "OptimumPolicy"]

#: Observation features the optimum of each band policy is flown with.
OPTIMUM_FEATURES: dict[str, tuple[str, ...]] = {
    "smart": ("position", "band", "time"),  # time: read by a time-indexed (K-capped) solution
    "optimal": ("position", "band"),
    "blind": ("position", "band", "rate", "time"),
}


class OptimumPolicy:
    """Fly an :class:`~multiuav.optimum.solve.Optimum` (one UAV, fixed destination)."""

    def __init__(self, optimum: Optimum, obs_features: tuple[str, ...] | None = None) -> None:
        features = tuple(obs_features or OPTIMUM_FEATURES[optimum.policy])
        self._timed = optimum.action.ndim == 3 if optimum.policy == "smart" else False
        needed = ("position", "band", "time") if self._timed else {
            "smart": ("position", "band")}.get(optimum.policy, OPTIMUM_FEATURES[optimum.policy])
        if optimum.policy == "blind" and "pending" in features:
            needed = ("position", "band", "pending")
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

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.atleast_2d(np.asarray(observation, dtype=np.float32))
        pos = np.rint(obs[:, self._slices["position"]] * self._span).astype(np.int64)
        point = pos @ self._strides
        band = np.rint(obs[:, self._slices["band"]][:, 0]).astype(np.int64)
        action = self.optimum.action
        if self.optimum.policy == "blind":
            if "pending" in self._slices:
                pending = np.rint(obs[:, self._slices["pending"]][:, 0]).astype(np.int64)
            else:
                failed = obs[:, self._slices["rate"]][:, 0] < np.float32(1.0 / RATE_RATIO_CAP)
                first = obs[:, self._slices["time"]][:, 0] >= 1.0
                pending = (failed & ~first).astype(np.int64)
            return action[band, pending, point].astype(np.int64), state
        if self._timed:  # action[k − 1] with k = K − t moves left
            horizon = action.shape[0]
            left = np.rint(obs[:, self._slices["time"]][:, 0] * horizon).astype(np.int64)
            return action[np.clip(left, 1, horizon) - 1, band, point].astype(np.int64), state
        return action[band, point].astype(np.int64), state
