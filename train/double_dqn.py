"""Double DQN on top of Stable-Baselines3's DQN, with per-slot ε-greedy exploration.

SB3's :class:`~stable_baselines3.DQN` is vanilla DQN: its TD target is
``r + γ (1 − done) max_a Q_target(s', a)``, which over-estimates. :class:`DoubleDQN` changes
only that target (van Hasselt et al., 2016): the online network picks the next action and the
target network evaluates it,

    y = r + γ (1 − done) Q_target(s', argmax_a Q_online(s', a)).

It also replaces SB3's exploration, which draws *one* coin per ``predict`` call for all envs
(so with many parameter-shared UAV slots either every slot acts randomly or none does), by an
independent coin per slot, drawn from a :class:`numpy.random.Generator` owned by the model
(seeded from ``seed``; the global ``np.random`` state is not used).
"""

from __future__ import annotations

import io
import json
import os
import sys
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.logger import HumanOutputFormat, Logger
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

__all__ = ["DoubleDQN"]

_ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # the earliest date a zip entry can hold
#: Attributes that record a process's history, not the model: SB3's clock for its fps log and
#: the step at which the last ``learn`` call began (both set again by every ``learn``).
_PROCESS_FIELDS = ("start_time", "_num_timesteps_at_start")


def _canonical_data(text: bytes) -> bytes:
    """SB3's ``data`` entry in a canonical form: only what ``load`` reads of each serialized
    value (its pickle, not the repr beside it, which holds memory addresses), each pickle
    written afresh (the memo of the pickler depends on which objects the process happened to
    share; deques of episode records are written without memo), keys sorted."""
    import base64
    import collections
    import pickle

    import cloudpickle

    data = json.loads(text)
    out = {}
    for key, value in data.items():
        if isinstance(value, dict) and ":serialized:" in value:
            obj = cloudpickle.loads(base64.b64decode(value[":serialized:"]))
            if isinstance(obj, collections.deque):
                buffer = io.BytesIO()
                pickler = pickle.Pickler(buffer, protocol=pickle.DEFAULT_PROTOCOL)
                pickler.fast = True  # no memo: plain records, written the same in any process
                pickler.dump(obj)
                blob = buffer.getvalue()
            else:
                blob = cloudpickle.dumps(obj)
            value = {":type:": value.get(":type:"),
                     ":serialized:": base64.b64encode(blob).decode()}
        out[key] = value
    return json.dumps(out, sort_keys=True, indent=4).encode()


def _canonical_zip(path: Path) -> None:
    """Rewrite SB3's zip archive ``path``: every entry dated :data:`_ZIP_DATE`, the ``data``
    entry in :func:`_canonical_data` form (contents of the other entries, order and compression
    kept)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(path) as source, zipfile.ZipFile(buffer, "w") as target:
        for info in source.infolist():
            fixed = zipfile.ZipInfo(info.filename, date_time=_ZIP_DATE)
            fixed.compress_type, fixed.external_attr = info.compress_type, info.external_attr
            content = source.read(info)
            target.writestr(fixed, _canonical_data(content) if info.filename == "data"
                            else content)
    path.write_bytes(buffer.getvalue())  # a temporary file: the caller's writer names the file


class DoubleDQN(DQN):
    """:class:`stable_baselines3.DQN` with the Double DQN target and per-slot ε-greedy.

    Same constructor, ``learn``, ``save`` / ``load`` as ``DQN``. The exploration generator is
    saved with the model; :meth:`load` continues its stream, unless a different ``seed`` is
    passed to ``load`` (then it is re-seeded from that seed).
    """

    _explore_rng: np.random.Generator
    advantage_learning: float = 0.0
    """α of the advantage-learning operator (Baird 1999; Bellemare et al., AAAI 2016) in the TD
    target (:meth:`double_q_target`); 0 = plain Double DQN. Set after construction
    (``train.model.build_model``); saved with the model."""

    # ------------------------------------------------------------------ saving
    def save(self, path, exclude=None, include=None) -> None:
        """SB3's ``save``, written so that two identical runs write byte-identical files (also
        when one was killed and resumed): no wall-clock time (:data:`_PROCESS_FIELDS` are left
        out, every zip entry gets one fixed date) and SB3's ``data`` entry in a canonical form
        (:func:`_canonical_data`). ``load`` reads it as any SB3 file."""
        super().save(path, exclude=[*(exclude or ()), *_PROCESS_FIELDS], include=include)
        if isinstance(path, str | os.PathLike):
            path = Path(path)
            _canonical_zip(path if path.suffix == ".zip" else path.with_name(path.name + ".zip"))

    # ------------------------------------------------------------------ seeding
    def set_random_seed(self, seed: int | None = None) -> None:
        """SB3's seeding (python, numpy, torch, action space, env) plus the exploration
        generator: ``default_rng(seed)`` (fresh OS entropy when ``seed`` is None)."""
        super().set_random_seed(seed)
        self._explore_rng = np.random.default_rng(seed)
        self._explore_seed = seed

    def _setup_model(self) -> None:
        # ``load()`` puts the saved attributes in ``__dict__`` before calling ``_setup_model``,
        # which re-seeds through ``set_random_seed``; keep the saved exploration stream when it
        # was derived from the seed the model is now set up with.
        saved_rng = self.__dict__.get("_explore_rng")
        saved_seed = self.__dict__.get("_explore_seed")
        super()._setup_model()
        if isinstance(saved_rng, np.random.Generator) and saved_seed == self.seed:
            self._explore_rng = saved_rng

    # ------------------------------------------------------------------ logging
    def _setup_learn(self, *args, **kwargs):
        """SB3's, except that without a logger of the caller's (``set_logger``) or a
        ``tensorboard_log`` folder the default logger writes nowhere but stdout (``verbose``
        >= 1): SB3's own default makes an empty ``SB3-<date>`` folder in the temp directory at
        every ``learn``."""
        if not self._custom_logger and self.tensorboard_log is None:
            self._set_default_logger()
        return super()._setup_learn(*args, **kwargs)

    def _set_default_logger(self) -> None:
        """A logger with no folder: SB3's table on stdout with ``verbose`` >= 1, else none."""
        formats = [HumanOutputFormat(sys.stdout)] if self.verbose >= 1 else []
        self.set_logger(Logger(folder=None, output_formats=formats))

    # ------------------------------------------------------------------ target
    def double_q_target(self, replay_data) -> th.Tensor:
        """The Double DQN TD target, shape ``(batch, 1)``, without gradient.

        ``replay_data``: a ``ReplayBufferSamples`` (``next_observations``, ``rewards`` and
        ``dones`` of shape ``(batch, 1)``; ``discounts``, when not None (n-step buffers),
        replaces ``gamma``).

        With :attr:`advantage_learning` α > 0 the target is the advantage-learning one,
        y − α (max_b Q_target(s, b) − Q_target(s, a)): every non-greedy action's value is lowered
        by α times its gap, so at the fixed point the action gaps are 1 / (1 − α) times those of
        Q* while the greedy actions stay optimal (Bellemare et al. 2016 prove the operator
        optimality-preserving and gap-increasing).
        """
        discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
        with th.no_grad():
            next_actions = self.q_net(replay_data.next_observations).argmax(dim=1, keepdim=True)
            next_q_values = th.gather(
                self.q_net_target(replay_data.next_observations), dim=1, index=next_actions
            )
            target = replay_data.rewards + (1 - replay_data.dones) * discounts * next_q_values
            alpha = self.advantage_learning
            if alpha:
                q_here = self.q_net_target(replay_data.observations)
                gap = q_here.max(dim=1, keepdim=True).values - th.gather(
                    q_here, dim=1, index=replay_data.actions.long())
                target = target - alpha * gap
            return target

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        # A copy of stable_baselines3 2.9.2 DQN.train (stable_baselines3/dqn/dqn.py); the
        # changes: the TD target, computed by ``double_q_target`` instead of the max over the
        # target network, and prioritised replay (``train.prioritized``) when the buffer has
        # priorities: importance-weighted losses, |TD error| as the new priorities.
        # Switch to train mode (this affects batch norm / dropout)
        self.policy.set_training_mode(True)
        # Update learning rate according to schedule
        self._update_learning_rate(self.policy.optimizer)

        losses = []
        prioritized = hasattr(self.replay_buffer, "update_priorities")
        if prioritized:
            self.replay_buffer.set_progress(1.0 - self._current_progress_remaining)
        for _ in range(gradient_steps):
            # Sample replay buffer (prioritised replay also returns the importance weights)
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            if prioritized:
                replay_data, weights = replay_data

            # Double DQN: online argmax, target evaluation (the changed line)
            target_q_values = self.double_q_target(replay_data)

            # Get current Q-values estimates
            current_q_values = self.q_net(replay_data.observations)

            # Retrieve the q-values for the actions from the replay buffer
            current_q_values = th.gather(current_q_values, dim=1, index=replay_data.actions.long())

            # Compute Huber loss (less sensitive to outliers)
            if prioritized:  # importance-weighted; the TD errors become the new priorities
                loss = (weights * F.smooth_l1_loss(current_q_values, target_q_values,
                                                   reduction="none")).mean()
                self.replay_buffer.update_priorities(
                    self.replay_buffer.last_indices,
                    (target_q_values - current_q_values).detach().numpy())
            else:
                loss = F.smooth_l1_loss(current_q_values, target_q_values)
            losses.append(loss.item())

            # Optimize the policy
            self.policy.optimizer.zero_grad()
            loss.backward()
            # Clip gradient norm
            th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()

        # Increase update counter
        self._n_updates += gradient_steps

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", np.mean(losses))

    def polyak_average(self, tau: float) -> None:
        """Fold the online network into the Polyak average kept in the target network (which
        the model-based learners do not otherwise use): a running mean until 1 / tau updates,
        then θ̄ ← τ θ + (1 − τ) θ̄."""
        polyak_update(self.q_net.parameters(), self.q_net_target.parameters(),
                      max(tau, 1.0 / max(self._n_updates, 1)))

    @contextmanager
    def averaged(self, enabled: bool = True) -> Iterator[None]:
        """Within the block the online network holds the Polyak average (what a run with
        averaging evaluates and saves); restored afterwards. ``enabled=False``: no change."""
        if not enabled:
            yield
            return
        online = {k: v.clone() for k, v in self.q_net.state_dict().items()}
        self.q_net.load_state_dict(self.q_net_target.state_dict())
        try:
            yield
        finally:
            self.q_net.load_state_dict(online)

    def fit_q_values(self, observations: th.Tensor, targets: th.Tensor,
                     prepare: bool = True, advantage_weight: float = 1.0,
                     margin_weight: float = 0.0, margin: float = 0.5) -> float:
        """One gradient step regressing the online network's Q-values of *every* action on
        ``targets`` (batch, n_actions) — for model-based learners (:mod:`train.dyna`) that know
        the return of each action. Same optimizer, learning-rate schedule, gradient clipping
        and update counter as :meth:`train`; the loss is the mean squared error in units of
        the network's output scale (``q_scale`` of :class:`train.networks.ScaledQNetwork`,
        1 for SB3's network).
        The squared error of a state splits exactly into the error of its mean over the
        actions and the error of the centred values (the action gaps, which alone decide the
        greedy action); ``advantage_weight`` weighs the second part (1: plain mean squared
        error).
        ``margin_weight`` adds a large-margin ranking term (DQfD's supervised margin loss,
        Hester et al. 2018, with a margin proportional to the target's own gap): for every
        action a with target gap g = max(targets) − targets[a] > 0, the squared hinge
        relu(Q[a] − Q[a*] + ``margin`` · g)² (a* the best target action, in output-scale
        units), so the network's ranking keeps at least ``margin`` of every true gap and only
        true ties can swap: ordering errors at a near-tie are what make a greedy policy loop.
        ``prepare=False`` skips setting the training mode and the scheduled learning rate
        (for the second and later of consecutive calls). Returns the loss."""
        if getattr(self, "_logger", None) is None:  # set by learn() or set_logger()
            self._set_default_logger()
            prepare = True
        if prepare:
            self.policy.set_training_mode(True)
            self._update_learning_rate(self.policy.optimizer)
        q_values = self.q_net(observations)
        if q_values.shape != targets.shape:
            raise ValueError(f"targets must have shape {tuple(q_values.shape)}, got "
                             f"{tuple(targets.shape)}")
        scale = getattr(self.q_net, "q_scale", None)
        error = (q_values - targets) if scale is None else (q_values - targets) / scale
        mean = error.mean(dim=1, keepdim=True)
        loss = mean.square().mean() + advantage_weight * (error - mean).square().mean()
        if margin_weight:
            best = targets.argmax(dim=1, keepdim=True)
            gap = targets.gather(1, best) - targets
            q_gap = q_values - q_values.gather(1, best)
            if scale is not None:
                gap, q_gap = gap / scale, q_gap / scale
            loss = loss + margin_weight * th.relu(q_gap + margin * gap).square().mean()
        self.policy.optimizer.zero_grad()
        loss.backward()
        th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
        self.policy.optimizer.step()
        self._n_updates += 1
        value = float(loss.item())
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", value)
        return value

    # ------------------------------------------------------------------ acting
    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Greedy action per slot; when not ``deterministic``, each slot independently takes
        a uniform random action with probability ``exploration_rate``.

        Every non-deterministic call draws the same amount from the model's generator (one
        coin and one random action per slot), whatever the coins show.
        """
        action, state = self.policy.predict(observation, state, episode_start, deterministic)
        if deterministic:
            return action, state
        rng = self._explore_rng
        n_actions = int(self.action_space.n)  # type: ignore[attr-defined]
        action = np.asarray(action)
        size = action.shape  # (n_slots,) for a batch, () for a single observation
        explore = rng.random(size) < self.exploration_rate
        random_action = rng.integers(n_actions, size=size).astype(action.dtype)
        return np.where(explore, random_action, action), state
