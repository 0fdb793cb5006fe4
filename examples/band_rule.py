"""A new band rule in one file: ``mmwave_first`` — after each move, transmit on mmWave whenever
it meets its threshold, else on sub-6 if that one does, else keep the band (a CU that prefers
the capacity layer).

The class below is all the project needs: its env behaviour (``after_link``) makes it a band
policy of the env, the vector env and every scripted rollout; its planning view
(``expected_costs`` and ``outcomes``) gives it an exact optimum (``multiuav.optimum.solve``,
planned by value iteration on its outcomes), an exact evaluation, a single-UAV reference and the
model-based learner (``train.dyna``), which learns its switch rate from both bands' rates as it
does the oracle's.

    python examples/band_rule.py              # tiny; --scenario paper for the paper's city
"""

from __future__ import annotations

import argparse

import numpy as np

import multiuav
from multiuav.metrics import failure_pct
from multiuav.optimum import get_step_costs, solve
from multiuav.optimum.exact_eval import expected_episodes
from multiuav.sim.band_rules import (
    BandRule,
    ExpectedCosts,
    StepOutcomes,
    after_link_outcomes,
    register,
)

SUB6, MMWAVE = 0, 1


@register
class MmWaveFirst(BandRule):
    """mmWave when it meets its threshold, else sub-6 when that one does, else keep."""

    name = "mmwave_first"
    plannable = True
    statistic = "switch"  # it chooses after the move, from both bands' rates (like the oracle)

    def after_link(self, rates_bps, band, threshold_bps, acted):
        passes = rates_bps >= threshold_bps  # (S, 2)
        chosen = np.where(passes[:, MMWAVE], MMWAVE, np.where(passes[:, SUB6], SUB6, band))
        return acted & (chosen != band)

    def expected_costs(self, costs) -> ExpectedCosts:
        """From the exact one-UAV step costs (the two bands fade independently): arriving on
        sub-6 it switches when mmWave passes; arriving on mmWave, when mmWave fails and sub-6
        passes. The rate cost is that of the band it picks."""
        fail, rate, passing = (np.asarray(a) for a in (costs.p_fail, costs.c_rate,
                                                       costs.pass_cost))
        switch = np.stack([1.0 - fail[MMWAVE], fail[MMWAVE] * (1.0 - fail[SUB6])])
        from_sub6 = passing[MMWAVE] + fail[MMWAVE] * rate[SUB6]
        from_mmwave = passing[MMWAVE] + fail[MMWAVE] * passing[SUB6] \
            + fail[SUB6] * (rate[MMWAVE] - passing[MMWAVE])
        both = fail[SUB6] * fail[MMWAVE]
        return ExpectedCosts(rate=np.stack([from_sub6, from_mmwave]),
                             fail=np.stack([both, both]), switch=switch)

    def outcomes(self, next_point, point, state, action, costs) -> StepOutcomes:
        """Model state = the band it arrives on, the action the move; at the new point it keeps
        the band with probability 1 − switch (the model of every rule that picks the band after
        the move)."""
        return after_link_outcomes(next_point, point, state, action, costs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", default="tiny")
    parser.add_argument("--episodes", type=int, default=200)
    args = parser.parse_args()
    scenario = multiuav.get_scenario(args.scenario)

    # 1. the env flies it like any band policy
    env = multiuav.parallel_env(scenario, band_policy=MmWaveFirst.name,
                                obs_features=("position", "band"))
    # 2. its exact optimum (value iteration on its outcomes) flown in the env
    optimum = solve(scenario, MmWaveFirst.name, use_disk=False)
    from multiuav.evaluation import rollout
    from multiuav.optimum import OptimumPolicy

    seeds = range(2_000_000, 2_000_000 + args.episodes)
    records, _ = rollout(OptimumPolicy(optimum), lambda: env, seeds, policy_name="optimum")
    flown = failure_pct(sum(r.failures for r in records), sum(r.steps for r in records))
    # 3. its exact evaluation from the same starts (the episodes' own draws)
    problem = env.sim.problem
    starts = np.array([int(env.sim.reset(seed).point[0]) for seed in seeds])
    costs, _ = get_step_costs(scenario, use_disk=False)
    exact = expected_episodes(costs, problem.lattice.next_point, optimum.action,
                              problem.dest_point, starts, problem.initial_band,
                              problem.max_moves, MmWaveFirst.name, scenario.reward)
    expected = failure_pct(exact["failures"], exact["steps"])
    print(f"{MmWaveFirst.name} optimum on {scenario.name}, {args.episodes} episodes: "
          f"{flown:.2f} % failures flown, {expected:.2f} % exact from the same starts, "
          f"exact arrival {exact['arrival'].mean():.3f}")


if __name__ == "__main__":
    main()
