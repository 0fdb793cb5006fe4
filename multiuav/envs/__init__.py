"""RL views of the simulator: the PettingZoo ParallelEnv (and AEC form), the Gymnasium view."""

from multiuav.envs.parallel import MultiUAVParallelEnv
from multiuav.envs.single import SingleUAVEnv

__all__ = ["MultiUAVParallelEnv", "SingleUAVEnv"]
