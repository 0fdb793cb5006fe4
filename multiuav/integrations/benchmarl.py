"""BenchMARL tasks on the batched TorchRL env (needs the ``benchmarl`` extra).

>>> from multiuav.integrations.benchmarl import MultiUAVTask
>>> task = MultiUAVTask.TINY.get_from_yaml()
>>> task.config["scenario"], task.config["n_uavs"]
('tiny', 2)

Tasks (:class:`MultiUAVTask`; their configs ship in ``multiuav/integrations/benchmarl_tasks``,
each key an argument of :class:`~multiuav.integrations.torchrl.MultiUAVTorchEnv`):

* ``TINY``: ``tiny``, 2 UAVs, smart (a 300 m test city: seconds per iteration);
* ``PAPER``: ``paper``, one UAV, smart, T3 (the task of the one-UAV exact optimum);
* ``PAPER_MULTI``: ``paper-multi``, 4 UAVs with a destination each, smart, T3.

``get_from_yaml(path)`` reads another file; ``get_task(config)`` takes a dict (for example
``{**task.config, "n_uavs": 8}``). BenchMARL's ``num_envs`` is the env's batch B, so a
collector steps B episodes of N UAVs as one batch (no SerialEnv). Discrete actions only;
the env's ``action_mask`` (blocked moves) is passed to the algorithms that use one, and
:meth:`MultiUAVClass.log_info` adds ``multiuav/failure_pct`` and ``multiuav/arrival`` of the
collected batch to BenchMARL's logs. The example ``examples/benchmarl_mappo.py`` trains MAPPO
on ``PAPER_MULTI``.
"""

from __future__ import annotations

from multiuav.extras import require_extra

require_extra("benchmarl", "multiuav.integrations.benchmarl")

import copy  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

import yaml  # noqa: E402
from benchmarl.environments.common import Task, TaskClass  # noqa: E402
from torchrl.data import Composite  # noqa: E402
from torchrl.envs import EnvBase  # noqa: E402

from multiuav.integrations.torchrl import MultiUAVTorchEnv  # noqa: E402

#: BenchMARL's algorithms with discrete actions: the name the helpers take -> its config class.
_ALGORITHM_CONFIGS = {"ippo": "IppoConfig", "mappo": "MappoConfig", "iql": "IqlConfig",
                      "qmix": "QmixConfig", "vdn": "VdnConfig", "masac": "MasacConfig",
                      "isac": "IsacConfig"}
#: The algorithm names :func:`experiment` takes.
ALGORITHMS = tuple(_ALGORITHM_CONFIGS)

__all__ = ["ALGORITHMS", "TASK_DIR", "MultiUAVClass", "MultiUAVTask", "experiment",
           "experiment_config"]

#: The folder of the task configs (``<task name lower case>.yaml``).
TASK_DIR = Path(__file__).with_name("benchmarl_tasks")


def _only(spec: Composite, groups, keep: str) -> Composite:
    """The (unbatched) spec with, in each group, only the entry ``keep`` (BenchMARL reads the
    observation, the info and the action mask apart)."""
    spec = spec.clone()
    for group in groups:
        for key in list(spec[group].keys()):
            if key != keep:
                del spec[group][key]
    return spec


class MultiUAVClass(TaskClass):
    """A multiuav task: builds :class:`~multiuav.integrations.torchrl.MultiUAVTorchEnv` from
    its config (``scenario``, ``n_uavs``, ``band_policy``, ``threshold``, ``obs_features``,
    ``n_neighbours``, ``cache_dir``, ``group``; any other key is a scenario override, e.g.
    ``network: {coupling: full_buffer}``)."""

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None,
                    device) -> Callable[[], EnvBase]:
        if continuous_actions:
            raise ValueError("multiuav has discrete actions only (moves and band switches): "
                             "set prefer_continuous_actions: False or use a discrete "
                             "algorithm")
        config = copy.deepcopy(self.config)
        return lambda: MultiUAVTorchEnv(num_envs=num_envs, seed=seed, device=device, **config)

    def supports_continuous_actions(self) -> bool:
        return False

    def supports_discrete_actions(self) -> bool:
        return True

    def max_steps(self, env: EnvBase) -> int:
        return env.max_cycles

    def has_render(self, env: EnvBase) -> bool:
        return False

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return env.group_map

    def observation_spec(self, env: EnvBase) -> Composite:
        return _only(env.full_observation_spec_unbatched, env.group_map, "observation")

    def info_spec(self, env: EnvBase) -> Composite | None:
        return _only(env.full_observation_spec_unbatched, env.group_map, "info")

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return _only(env.full_observation_spec_unbatched, env.group_map, "action_mask")

    def state_spec(self, env: EnvBase) -> Composite | None:
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    @staticmethod
    def env_name() -> str:
        return "multiuav"

    @staticmethod
    def log_info(batch) -> dict[str, float]:
        """% failures over the UAV-steps flown in ``batch`` and the share of UAVs that finished
        by arriving."""
        out = {}
        for group in list(batch.keys()):  # a TensorDict iterates over its rows
            if group in ("next", "done", "terminated", "truncated", "collector"):
                continue
            try:
                acted = batch.get((group, "mask"))
                fail = batch.get(("next", group, "info", "failure"))
                term = batch.get(("next", group, "terminated")).squeeze(-1)
                trunc = batch.get(("next", group, "truncated")).squeeze(-1)
            except KeyError:
                continue
            flown = int(acted.sum())
            if flown:
                out["multiuav/failure_pct"] = 100.0 * float((fail & acted).sum()) / flown
            finished = (term | trunc) & acted
            if int(finished.sum()):
                out["multiuav/arrival"] = float((term & acted).sum()) / float(finished.sum())
        return out


class MultiUAVTask(Task):
    """The multiuav tasks of BenchMARL (module docstring)."""

    TINY = None
    PAPER = None
    PAPER_MULTI = None

    @staticmethod
    def associated_class():
        return MultiUAVClass

    def get_from_yaml(self, path: str | None = None) -> TaskClass:
        """The task with its config from ``path`` (default: the shipped
        ``benchmarl_tasks/<name>.yaml``)."""
        path = Path(path) if path is not None else TASK_DIR / f"{self.name.lower()}.yaml"
        try:
            config = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise ValueError(f"task config {path}: {exc}") from None
        if not isinstance(config, dict):
            raise ValueError(f"task config {path}: expected a mapping of env arguments, got "
                             f"{type(config).__name__}")
        return self.get_task(config=config)


def experiment_config(**fields):
    """BenchMARL's default ``ExperimentConfig`` with what multiuav needs (discrete actions:
    ``prefer_continuous_actions = False``) and quiet defaults (no loggers, no rendering, no
    JSON), then ``fields`` (any ExperimentConfig field, e.g. ``max_n_frames``,
    ``on_policy_collected_frames_per_batch``, ``save_folder``, ``loggers=["csv"]``); an
    unknown field raises ValueError naming it."""
    from benchmarl.experiment import ExperimentConfig

    config = ExperimentConfig.get_from_yaml()
    config.prefer_continuous_actions = False
    config.loggers = []
    config.render = False
    config.create_json = False
    for key, value in fields.items():
        if not hasattr(config, key):
            raise ValueError(f"unknown ExperimentConfig field {key!r}")
        setattr(config, key, value)
    return config


def experiment(algorithm: str, task: MultiUAVTask | TaskClass = MultiUAVTask.TINY,
               seed: int = 0, config=None, callbacks=None, **fields):
    """A BenchMARL ``Experiment`` of ``algorithm`` (one of :data:`ALGORITHMS`) on ``task`` (a
    :class:`MultiUAVTask`, loaded from its shipped config, or a TaskClass) with BenchMARL's
    default algorithm and MLP configs; ``config`` an ExperimentConfig (default:
    :func:`experiment_config` of ``fields``); ``callbacks`` BenchMARL ``Callback`` objects.
    ``.run()`` trains it."""
    from benchmarl import algorithms
    from benchmarl.experiment import Experiment
    from benchmarl.models.mlp import MlpConfig

    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {ALGORITHMS}, got {algorithm!r}")
    algo = getattr(algorithms, _ALGORITHM_CONFIGS[algorithm])
    if isinstance(task, MultiUAVTask):
        task = task.get_from_yaml()
    if config is None:
        config = experiment_config(**fields)
    elif fields:
        raise ValueError("pass either config or ExperimentConfig fields, not both")
    return Experiment(task=task, algorithm_config=algo.get_from_yaml(),
                      model_config=MlpConfig.get_from_yaml(),
                      critic_model_config=MlpConfig.get_from_yaml(), seed=seed, config=config,
                      callbacks=callbacks)
