"""Dyna Double DQN with a learned radio map (SNARM's idea, Zeng et al.) for one UAV.

    python -m train.dyna --config dyna/paper_smart_T3
    python -m train.dyna --config dyna/paper_blind_T3      # or dyna/paper_optimal_T<k>
    python -m train.dyna --config dyna/tiny_smart --set measurements=200000 --name quick

Any band rule with a planning view (``ddqn.band_policy``: ``smart``, ``blind``, ``optimal``;
:mod:`multiuav.sim.band_rules`) is learned the same way: the rule says what its model state is
(the band; blind: band + pending, so the network must see ``obs_features`` position, band and
``pending``), what a measured step tells about the map (the oracle: what it does at that point
for either band it arrives on), how it plans and what an action's step does in the model.

One room per job:

* :mod:`train.dyna.config` — :class:`DynaConfig`, every knob documented;
* :mod:`train.dyna.flights` — the B one-UAV flights, through the simulator's batch;
* :mod:`train.dyna.radio_map` — the learned map (running means, prior);
* :mod:`train.dyna.model` — the plan on the learned map and each action's model return (the
  targets);
* :mod:`train.dyna.experience` — the states the network is fitted on (recent flight states,
  the greedy network's own states in the model);
* :mod:`train.dyna.loop` — :func:`train_dyna`, the run.

What is evaluated is the Q-network's greedy policy in the env (``eval.csv``: greedy arrival,
% failures, return on the evaluation seeds), as for every other run — with ``ema_tau`` the
Polyak average of the trained network, which is also what ``model.zip`` holds; the plan's own
greedy policy is evaluated beside it (``plan_*`` columns) as a diagnostic. ``onpolicy.csv``
logs every on-policy refresh: the trained network's model arrival, its cycle states and their
median distance to the goal, and (``ema_tau``) the run policy's own model arrival
(``policy_model_arrival``). Runs do not resume: an interrupted run is started again under its
name (it is minutes long).
"""

from train.dyna.config import DYNA_CONFIG_DIR, DynaConfig
from train.dyna.loop import plan_policy, train_dyna

__all__ = ["DYNA_CONFIG_DIR", "DynaConfig", "plan_policy", "train_dyna"]
