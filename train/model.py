"""The Double DQN of a :class:`~train.config.TrainConfig`: its policy arguments and the model.

:func:`build_model` is the one place a config becomes a :class:`train.double_dqn.DoubleDQN`
(``python -m train``, the Dyna learner, the benchmarks): SB3's ``MlpPolicy``, or
:class:`train.networks.QPolicy` for a dueling head, a fixed output offset / scale or masked
blocked moves; the input encoding (:mod:`train.features`); the replay buffer of the env backend
(:class:`train.bridge.SlotReplayBuffer`, or :class:`train.vector.FlatSlotReplayBuffer` for the
batched one; :class:`train.prioritized.PrioritizedSlotReplayBuffer` for prioritised replay);
the learning-rate schedule; CPU.
"""

from __future__ import annotations

from stable_baselines3.common.utils import LinearSchedule

import multiuav
from train.bridge import SlotReplayBuffer
from train.config import TrainConfig
from train.double_dqn import DoubleDQN
from train.envs import env_kwargs
from train.features import FourierFeatures, LatticeOneHot
from train.networks import QPolicy
from train.prioritized import PrioritizedSlotReplayBuffer
from train.vector import FlatSlotReplayBuffer

__all__ = ["build_model", "policy_kwargs"]


def policy_kwargs(config: TrainConfig, q_policy: bool = False) -> dict:
    """The ``policy_kwargs`` of the config's DoubleDQN (``q_policy``: those of
    :class:`train.networks.QPolicy` even with a plain head)."""
    kwargs: dict = {"net_arch": list(config.net_arch)}
    if q_policy or config.dueling or config.q_offset != 0.0 or config.q_scale != 1.0 \
            or config.mask_blocked_moves:
        position_index = None
        if config.mask_blocked_moves:
            env = multiuav.parallel_env(**env_kwargs(config))
            slices = env.obs_codec.slices
            env.close()
            if "position" not in slices:
                raise ValueError("train config mask_blocked_moves needs the position in the "
                                 f"observation (obs_features {config.obs_features!r})")
            position_index = slices["position"].start
        kwargs.update(dueling=config.dueling, q_offset=config.q_offset, q_scale=config.q_scale,
                      position_index=position_index,
                      optimizer_kwargs={"fused": True})  # torch's one-kernel Adam step
    if config.input_encoding == "fourier" and config.fourier_frequencies:
        kwargs["features_extractor_class"] = FourierFeatures
        kwargs["features_extractor_kwargs"] = {"n_frequencies": config.fourier_frequencies}
        if config.fourier_features is not None:
            kwargs["features_extractor_kwargs"]["encoded"] = _encoded_inputs(config)
    elif config.input_encoding == "onehot":
        shape = multiuav.get_scenario(config.scenario, config.scenario_overrides).area.shape
        kwargs["features_extractor_class"] = LatticeOneHot
        kwargs["features_extractor_kwargs"] = {"lattice_shape": tuple(shape)}
    return kwargs


def _encoded_inputs(config: TrainConfig) -> list[int]:
    """The observation indices of ``config.fourier_features``."""
    env = multiuav.parallel_env(**env_kwargs(config))
    slices = env.obs_codec.slices
    env.close()
    unknown = [f for f in config.fourier_features if f not in slices]
    if unknown or not config.fourier_features:
        raise ValueError(f"train config fourier_features must name observed features "
                         f"{sorted(slices)}; got {config.fourier_features!r}")
    return [i for f in config.fourier_features for i in range(slices[f].start, slices[f].stop)]


def build_model(config: TrainConfig, venv, q_policy: bool = False) -> DoubleDQN:
    """The config's DoubleDQN on ``venv``; ``q_policy``: use :class:`train.networks.QPolicy`
    even with a plain head (its output scale can then be set later)."""
    learning_rate = config.learning_rate if config.learning_rate_final is None else \
        LinearSchedule(config.learning_rate, config.learning_rate_final, 1.0)
    kwargs = policy_kwargs(config, q_policy)
    replay_kwargs: dict = {"n_steps": config.n_steps, "gamma": config.gamma}
    if config.prioritized_replay:
        replay_class = PrioritizedSlotReplayBuffer
        replay_kwargs.update(alpha=config.priority_alpha, beta=config.priority_beta,
                             seed=config.seed)
    else:
        replay_class = FlatSlotReplayBuffer if config.env_backend == "batched" \
            else SlotReplayBuffer
    model = DoubleDQN(
        QPolicy if "dueling" in kwargs else "MlpPolicy", venv,
        learning_rate=learning_rate, buffer_size=config.buffer_size,
        learning_starts=config.learning_starts, batch_size=config.batch_size,
        gamma=config.gamma, train_freq=config.train_freq,
        gradient_steps=config.gradient_steps,
        target_update_interval=config.target_update_interval, tau=config.target_tau,
        exploration_fraction=config.exploration_fraction,
        exploration_initial_eps=config.exploration_initial_eps,
        exploration_final_eps=config.exploration_final_eps,
        replay_buffer_class=replay_class, replay_buffer_kwargs=replay_kwargs,
        policy_kwargs=kwargs,
        seed=config.seed, device="cpu", verbose=0,
    )
    model.advantage_learning = float(config.advantage_learning)
    return model
