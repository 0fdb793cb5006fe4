"""Joint plans as policies: ``predict(observation, state=None, episode_start=None,
deterministic=True) -> (actions, state)``, flown by :func:`multiuav.evaluation.rollout` like
any method (MODEL §15).

A joint plan is time-indexed and per UAV, while a rollout hands the policy a batch of
observations of the live agents and nothing else. The observation features
:data:`JOINT_FEATURES` — position, band, destination and time (moves left / K) — identify a
UAV on its own plan: at step t the planned point of UAV u is known, so the row whose
destination is u's and whose position is u's planned point at t (and, for ``smart``, whose
band is u's planned band) is u. A policy may hold the plans of many episodes (e.g. one per
evaluation seed): the rows of one ``predict`` call are one episode's, so the episode is the
plan that matches every row. Two UAVs with the same destination at the same point, time (and
band) are in the same state; they are assigned to distinct planned UAVs in index order (their
plans may differ from there on, both are flown). A row that matches no plan — a flight that
left its plan, or an env whose starts or destinations are not the plan's — raises
ValueError.

Fly a plan on the episodes it was made for: either plan the episodes an env's seeds draw
(``reset(seed=s)``; e.g. ``eval.multi_reference.draw_episodes``) and fly the seeds, or fix
the starts and destinations with :class:`FixedEpisodes` (each seed then only draws the
fading).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from multiuav.envs.codec import ObservationCodec
from multiuav.sim.band_rules import SMART

__all__ = ["JOINT_FEATURES", "FixedEpisodes", "JointPlanPolicy"]

#: The observation features a joint plan is flown with.
JOINT_FEATURES: tuple[str, ...] = ("position", "band", "destination", "time")


class JointPlanPolicy:
    """Fly one or several :class:`~multiuav.optimum.joint.JointPlan` (module docstring).

    Args:
        plans: a JointPlan or a sequence of them (one scenario; e.g. one per episode seed).
        obs_features: the env's observation features (must hold :data:`JOINT_FEATURES`;
            default them).
    """

    def __init__(self, plans, obs_features: Sequence[str] | None = None) -> None:
        plans = [plans] if hasattr(plans, "points") else list(plans)
        if not plans:
            raise ValueError("JointPlanPolicy needs at least one plan")
        features = tuple(obs_features or JOINT_FEATURES)
        missing = [f for f in JOINT_FEATURES if f not in features]
        if missing:
            raise ValueError(f"a joint plan needs the observation features {JOINT_FEATURES}; "
                             f"missing {missing}")
        scenario = plans[0].scenario
        if any(p.scenario != scenario for p in plans):
            raise ValueError("the plans of one JointPlanPolicy must share a scenario")
        self.plans = plans
        self._slices = ObservationCodec(scenario, features, n_neighbours=0).slices
        shape = np.array(scenario.area.shape)
        self._span = np.maximum(shape - 1, 1)
        self._strides = np.array([shape[1] * shape[2], shape[2], 1])
        self._k = int(scenario.episode.max_moves)
        self._smart = plans[0].band_policy == SMART
        # (t, point, destination[, band]) -> [(plan, uav), ...] for every flying UAV-step
        index: dict[tuple, list] = {}
        for i, plan in enumerate(plans):
            live = plan.actions >= 0  # (N, K)
            for u, t in zip(*np.nonzero(live), strict=True):
                key = (int(t), int(plan.points[u, t]), int(plan.destinations[u]))
                if self._smart:
                    key += (int(plan.bands[u, t]),)
                index.setdefault(key, []).append((i, int(u)))
        self._index = index

    def _decode(self, obs):
        def point(name):
            idx = np.rint(obs[:, self._slices[name]] * self._span).astype(np.int64)
            return idx @ self._strides

        left = np.rint(obs[:, self._slices["time"]][:, 0] * self._k).astype(np.int64)
        band = np.rint(obs[:, self._slices["band"]][:, 0]).astype(np.int64)
        return point("position"), point("destination"), self._k - left, band

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.atleast_2d(np.asarray(observation, dtype=np.float32))
        pos, dest, t, band = self._decode(obs)
        keys = [(int(t[i]), int(pos[i]), int(dest[i])) + ((int(band[i]),) if self._smart
                                                           else ()) for i in range(len(obs))]
        matches = []
        for i, key in enumerate(keys):
            found = self._index.get(key)
            if not found:
                raise ValueError(f"observation {i} (step {key[0]}, point {key[1]}, destination "
                                 f"{key[2]}) matches no planned UAV: the flight left its plan, "
                                 "or the env's starts / destinations are not the plan's")
            matches.append(found)
        common = set.intersection(*({p for p, _ in m} for m in matches))
        if not common:
            raise ValueError("the observations match no single plan (one episode per call)")
        plan_i = min(common)
        plan = self.plans[plan_i]
        taken: set[int] = set()
        actions = np.empty(len(obs), dtype=np.int64)
        for i, m in enumerate(matches):
            uavs = [u for p, u in m if p == plan_i and u not in taken]
            if not uavs:
                raise ValueError(f"observation {i}: more rows than planned UAVs in that state")
            taken.add(uavs[0])
            actions[i] = plan.actions[uavs[0], t[i]]
        return actions, state


class FixedEpisodes:
    """An env whose every ``reset(seed)`` places the UAVs at a plan's starts and destinations
    (reset options), so that the seeds only draw the fading: a plan flown on many fading
    draws. Other attributes are the wrapped env's.

    Args:
        env: a :func:`multiuav.parallel_env` with the plan's scenario and band policy and
            :data:`JOINT_FEATURES` among its observation features.
        starts_m, destinations_m: (N, 3) metres (``JointPlan.starts_m()``).
    """

    def __init__(self, env, starts_m, destinations_m) -> None:
        self.env = env
        agents = env.possible_agents
        starts_m, destinations_m = np.asarray(starts_m), np.asarray(destinations_m)
        if len(starts_m) != len(agents) or len(destinations_m) != len(agents):
            raise ValueError(f"the env has {len(agents)} agents, the plan {len(starts_m)} UAVs")
        self.options = {
            "start": {a: tuple(map(float, s)) for a, s in zip(agents, starts_m, strict=True)},
            "destination": {a: tuple(map(float, d))
                            for a, d in zip(agents, destinations_m, strict=True)}}

    @classmethod
    def of(cls, env, plan) -> FixedEpisodes:
        return cls(env, plan.starts_m(), plan.destinations_m())

    def reset(self, seed=None, options=None):
        return self.env.reset(seed=seed, options={**self.options, **(options or {})})

    def __getattr__(self, name):
        return getattr(self.env, name)
