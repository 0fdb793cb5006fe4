"""The CU learner: one parameter-shared Double DQN network for N UAVs, trained at the central
unit on what every UAV measures (MODEL §15, "The CU learner").

    python -m train.cu --config cu/paper_smart_n4
    python -m train.cu --config cu/paper_smart_n16 --set measurements=2000000 --name quick

The CU keeps one radio map fed by every UAV's measurements, its time share taken out
(:mod:`train.cu.maps`); it plans on that map and gives every (UAV state, cell loads) the model
return of each action (:mod:`train.cu.model`); the network regresses those
(:mod:`train.cu.loop`). Each UAV acts on its own observation: its position, its band and the
cell loads (``load``, :mod:`multiuav.envs.codec`). No central plan runs at flight time: what is
evaluated is the network.

One room per job: :mod:`train.cu.config` (:class:`CUConfig`), :mod:`train.cu.maps`,
:mod:`train.cu.model`, :mod:`train.cu.loop` (:func:`train_cu`). Runs do not resume: an
interrupted run is started again under its name.
"""

from train.cu.config import CU_CONFIG_DIR, CUConfig
from train.cu.loop import CU_FEATURES, train_cu

__all__ = ["CU_CONFIG_DIR", "CU_FEATURES", "CUConfig", "train_cu"]
