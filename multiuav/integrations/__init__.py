"""The MARL libraries researchers use, each on its own extra (importing a module of this
package without its extra raises :class:`~multiuav.extras.MissingExtraError` naming it):

* :mod:`multiuav.integrations.torchrl` (``torchrl``): :class:`MultiUAVTorchEnv`, B episodes of
  N UAVs as one batched TorchRL env, one agent group;
* :mod:`multiuav.integrations.benchmarl` (``benchmarl``): the BenchMARL tasks ``tiny``,
  ``paper`` and ``paper_multi`` on that env;
* :mod:`multiuav.integrations.rllib` (``rllib``): the RLlib env creator, registered with
  ``register_env`` under ``"multiuav"``.
"""
