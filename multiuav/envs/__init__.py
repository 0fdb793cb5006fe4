"""RL views of the simulator: the PettingZoo ParallelEnv (and AEC form), the Gymnasium view,
the batched vector env and its Gymnasium ``VectorEnv`` view."""

from multiuav.envs.parallel import MultiUAVParallelEnv
from multiuav.envs.single import SingleUAVEnv
from multiuav.envs.vector import MultiUAVVectorEnv, SingleUAVVectorEnv

__all__ = ["MultiUAVParallelEnv", "MultiUAVVectorEnv", "SingleUAVEnv", "SingleUAVVectorEnv"]
