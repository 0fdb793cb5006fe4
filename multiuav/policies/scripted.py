"""The no-learning reference: fly the shortest lattice path to the destination.

The move is chosen from the observation alone (positions are decoded from the normalised
``position`` feature; the destination from the ``destination`` feature when the observation has
it, else the scenario's fixed destination). Horizontal moves first, at the start height (a
fixed-height reference), along the straight line: each step reduces the axis with the larger
remaining offset (ties: x), which traces a lattice staircase along the diagonal; the height is
matched last. Every shortest path has the same length; this one is deterministic. Band decisions
are the env's ``band_policy`` (blind, optimal, max_rate, sub6, mmwave); in a ``smart`` env this
policy never asks for a switch.
"""

from __future__ import annotations

import numpy as np

from multiuav.config import Scenario
from multiuav.envs.codec import ObservationCodec

__all__ = ["ShortestPathPolicy"]


class ShortestPathPolicy:
    def __init__(self, scenario: Scenario, obs_features: tuple[str, ...]) -> None:
        slices = ObservationCodec(scenario, tuple(obs_features), n_neighbours=0).slices
        if "position" not in slices:
            raise ValueError("ShortestPathPolicy needs the 'position' observation feature")
        self.span = np.maximum(np.array(scenario.area.shape) - 1, 1)
        # Neighbour features come last in the codec's order, so their count never shifts these.
        self._pos = slices["position"]
        self._dest = slices.get("destination")
        if self._dest is None:
            if scenario.episode.destination_m is None:
                raise ValueError("destinations vary in this scenario: the observation must "
                                 "include the 'destination' feature")
            area = scenario.area
            dest = np.array(scenario.episode.destination_m) - [0.0, 0.0, area.h_min_m]
            self._fixed_dest = np.rint(dest / area.step_m).astype(int)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.atleast_2d(np.asarray(observation, dtype=float))
        pos = np.rint(obs[:, self._pos] * self.span).astype(int)
        if self._dest is None:
            dest = np.broadcast_to(self._fixed_dest, pos.shape)
        else:
            dest = np.rint(obs[:, self._dest] * self.span).astype(int)
        delta = dest - pos
        ax, ay = np.abs(delta[:, 0]), np.abs(delta[:, 1])
        move_x = np.where(delta[:, 0] > 0, 0, 1)
        move_y = np.where(delta[:, 1] > 0, 2, 3)
        move_h = np.where(delta[:, 2] > 0, 4, 5)
        horizontal = np.where(ax >= ay, move_x, move_y)
        actions = np.where((ax > 0) | (ay > 0), horizontal, move_h)
        actions = np.where((delta == 0).all(axis=1), 0, actions)  # already there: any move
        return actions.astype(np.int64), state
