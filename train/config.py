"""Training configuration: one documented, validated dataclass (JSON in ``train/configs/``).

The paper (MODEL §1) fixes replay 100 000, batch 32, ε = 0.4, γ = 1, four hidden ReLU layers and
Adam; everything else is our choice, documented field by field.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from multiuav.fileio import cli_errors
from multiuav.seeding import TRAINING_SEED_MIN

__all__ = ["CONFIG_DIR", "LearnerConfig", "TrainConfig", "learner_main", "parse_set"]

CONFIG_DIR = Path(__file__).parent / "configs"


def _json_kind(value) -> str:
    names = {list: "list", str: "string", int: "number", float: "number", bool: "boolean",
             type(None): "null"}
    return f"JSON {names.get(type(value), type(value).__name__)}"


def read_config_file(path: str | Path, what: str, shipped: list[str]) -> dict:
    """The JSON object of a config file: ``path`` itself, else the shipped config of that name
    in ``train/configs/`` (with or without ``.json``); a missing file (``shipped`` listed),
    invalid JSON or a top level other than an object is a ValueError naming the file."""
    path = Path(path)
    for candidate in (path, CONFIG_DIR / path, CONFIG_DIR / f"{path}.json"):
        if candidate.is_file():
            path = candidate
            break
    else:
        raise ValueError(f"no {what} config {str(path)!r} (configs: {shipped})")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{what} config {str(path)!r} is not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{what} config {str(path)!r} must be a JSON object of fields "
                         f"(field: value), got a {_json_kind(data)}")
    return data


def from_known_fields(cls, data: dict[str, Any], what: str):
    """``cls(**data)`` for a config dataclass, an unknown key named in a ValueError."""
    if not isinstance(data, dict):
        raise ValueError(f"a {what} config must be a JSON object of fields (field: value), "
                         f"got a {_json_kind(data)}")
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"unknown {what} config field {unknown[0]!r}; known: {sorted(known)}")
    return cls(**data)


def add_run_arguments(parser, default_config: str, config_help: str, set_help: str) -> None:
    """The options every training CLI shares: --config, --set, --name, --runs-dir,
    --no-progress."""
    parser.add_argument("--config", default=default_config, help=config_help)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=set_help)
    parser.add_argument("--name", help="run name (default: the config's name)")
    parser.add_argument("--runs-dir", default="runs")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


@dataclass(frozen=True)
class TrainConfig:
    """Hyperparameters and the task of one training run."""

    name: str = "paper_smart_T3"
    """Run name: the run directory is ``<runs_dir>/<name>``."""
    scenario: str = "paper"
    """Scenario preset (``multiuav.scenarios``)."""
    scenario_overrides: dict = field(default_factory=dict)
    """Nested scenario overrides (e.g. ``{"channel": {"fading": false}}``)."""
    band_policy: str = "smart"
    """smart | blind | optimal | max_rate | sub6 | mmwave (MODEL §10)."""
    threshold: str = "T3"
    """Threshold set (T1 / T2 / T3 for the paper presets)."""
    n_uavs: int = 1
    """UAVs per env copy; all share one Q-network (parameter sharing at the CU)."""
    obs_features: list | None = None
    """Observation features (``multiuav.envs.codec``); None = the paper's state."""
    progress_shaping: float = 3.0
    """Weight of the potential-based progress term F4 (0 = the paper's reward exactly). With
    γ = 1 it leaves the objective over arriving trajectories unchanged (``multiuav.sim.reward``);
    it speeds up learning where to go (README, "Training")."""
    arrival_bonus: float = 20.0
    """Weight of the arrival term F5 (0 = the paper's reward exactly): the penalty method for the
    paper's constraint q_K = q_F. Every arriving trajectory gets the same constant; without it
    the learned greedy policies hovered short of the destination (README, "Training")."""
    total_timesteps: int = 600_000
    """Environment slot-steps (SB3 counts every slot of every copy)."""
    n_copies: int = 4
    """Independent env copies, each seeded from ``seed``; slots = n_copies × n_uavs."""
    seed: int = 0
    """Seeds the network, the replay sampling, exploration and every env copy."""
    learning_rate: float = 2.5e-4
    """Adam step size (not given by the paper)."""
    learning_rate_final: float | None = None
    """None: constant ``learning_rate``. Else the step size falls linearly from
    ``learning_rate`` to this value over the run (SB3 ``LinearSchedule``)."""
    buffer_size: int = 100_000
    """Replay capacity in real transitions (paper)."""
    batch_size: int = 32
    """Minibatch (paper)."""
    gamma: float = 1.0
    """Discount (paper: 1; truncations bootstrap). It learns once the target period is long
    enough; with the old 2 000-step period it oscillated (README "Training")."""
    learning_starts: int = 2_000
    """Slot-steps of random play before the first update."""
    train_freq: int = 4
    """One gradient step every ``train_freq`` vectorised steps."""
    gradient_steps: int = 1
    """Gradient steps per update."""
    n_steps: int = 1
    """n-step returns (1 = one-step TD), accumulated per slot by ``SlotReplayBuffer``."""
    advantage_learning: float = 0.0
    """α ∈ [0, 1) of the advantage-learning TD target (``DoubleDQN.double_q_target``): the
    action gaps grow by 1 / (1 − α) at the fixed point, greedy actions unchanged; 0 = the
    paper's Double DQN target."""
    prioritized_replay: bool = False
    """Proportional prioritised replay (``train.prioritized``) instead of uniform sampling."""
    priority_alpha: float = 0.6
    """Prioritised replay: P(i) ∝ p_i^α (Schaul et al. 2016's 0.6)."""
    priority_beta: float = 0.4
    """Prioritised replay: importance-weight exponent at the start, rising linearly to 1."""
    target_update_interval: int = 20_000
    """Slot-steps between hard target-network updates (C, not given by the paper). With 2 000
    (≈ 125 gradient steps) the paper runs learned to arrive and then unlearned it; 20 000
    (≈ 1 250 gradient steps) reached 100 % arrival (README "Training")."""
    target_tau: float = 1.0
    """Target-network update every ``target_update_interval`` slot-steps: θ⁻ ← τ θ + (1 − τ) θ⁻
    (SB3 ``tau``; 1 = a hard copy, < 1 = Polyak averaging)."""
    exploration_initial_eps: float = 0.4
    """ε at the start (paper: constant 0.4)."""
    exploration_final_eps: float = 0.4
    """ε after ``exploration_fraction`` of the run (paper: constant 0.4)."""
    exploration_fraction: float = 0.3
    """Share of the run over which ε decays linearly."""
    net_arch: list = field(default_factory=lambda: [128, 128, 128, 128])
    """Hidden layers (paper: four ReLU layers; width not given)."""
    dueling: bool = False
    """Dueling head (V + A − mean A, ``train.networks``) instead of SB3's plain Q output."""
    q_offset: float = 0.0
    """The network outputs ``q_offset + q_scale × head`` (fixed; ``train.networks``), so the
    layers fit values of order one; (0, 1) is the plain network. The Dyna learner sets both
    from its first plan when ``normalise_q`` is on."""
    q_scale: float = 1.0
    """See ``q_offset`` (> 0)."""
    mask_blocked_moves: bool = False
    """Greedy actions only among the moves that stay inside the flight area (invalid-action
    masking, ``train.networks``); a blocked move is a one-step hover that never helps."""
    input_encoding: str = "fourier"
    """How the Q-network sees the observation (``train.features``): ``fourier``, ``onehot``
    (lattice coordinates one-hot) or ``raw``. With ``raw`` inputs the network could not resolve
    single lattice cells (README "Training")."""
    fourier_frequencies: int = 10
    """Octaves of the ``fourier`` encoding (2^k π, k < n); 10 resolves the 1/200 lattice step."""
    fourier_features: list[str] | None = None
    """The observation features the ``fourier`` encoding covers (default: all); the others
    enter the network as they are (e.g. the cell loads: counts, smooth in their value)."""
    eval_every: int = 25_000
    """Slot-steps between greedy evaluations (and checkpoints)."""
    n_eval_episodes: int = 50
    """Greedy evaluation episodes, on seeds ``eval_seed_base + i``."""
    eval_seed_base: int = 1_000_000
    """Evaluation seeds are below ``multiuav.seeding.TRAINING_SEED_MIN`` (2**32), training
    episode seeds at or above it: disjoint."""
    torch_threads: int = 1
    """CPU threads for torch (1 is fastest for these small networks)."""
    env_backend: str = "supersuit"
    """How the ``n_copies`` env copies become SB3's ``VecEnv``: ``supersuit`` (one ParallelEnv per
    copy through SuperSuit, :mod:`train.bridge`; the reference) or ``batched`` (every copy a row
    of one ``multiuav.vector_env``, :mod:`train.vector`). Same transitions for the same seeds;
    ``batched`` is the fast one for many copies (README "Batched env")."""

    def __post_init__(self) -> None:
        self._check_types()
        if (not self.name or self.name in (".", "..") or "/" in self.name or "\\" in self.name
                or "\0" in self.name):
            raise ValueError(f"train config name must be a plain folder name (no '/', '\\', "
                             f"'.' or '..'), got {self.name!r}")
        if self.obs_features is not None and not self.obs_features:
            raise ValueError("train config obs_features must list at least one feature (null "
                             "gives the paper's state)")
        positive = ("n_uavs", "total_timesteps", "n_copies", "buffer_size", "batch_size", "n_steps",
                    "train_freq", "gradient_steps", "target_update_interval", "eval_every",
                    "n_eval_episodes", "torch_threads")
        for name in positive:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"train config {name} must be an integer >= 1, got {value!r}")
        for name in ("learning_starts", "seed", "eval_seed_base", "fourier_frequencies"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"train config {name} must be an integer >= 0, got {value!r}")
        if self.eval_seed_base + self.n_eval_episodes > TRAINING_SEED_MIN:
            raise ValueError("train config eval seeds must stay below 2**32 "
                             "(multiuav.seeding.TRAINING_SEED_MIN: training seeds start there), "
                             f"got eval_seed_base={self.eval_seed_base}")
        if not 0 < self.learning_rate < 1:
            raise ValueError(f"train config learning_rate must be in (0, 1), got "
                             f"{self.learning_rate!r}")
        if self.learning_rate_final is not None and not 0 <= self.learning_rate_final < 1:
            raise ValueError(f"train config learning_rate_final must be None or in [0, 1), got "
                             f"{self.learning_rate_final!r}")
        if not 0 <= self.advantage_learning < 1:
            raise ValueError(f"train config advantage_learning must be in [0, 1), got "
                             f"{self.advantage_learning!r}")
        for name in ("priority_alpha", "priority_beta"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"train config {name} must be in [0, 1], got "
                                 f"{getattr(self, name)!r}")
        if not 0 < self.target_tau <= 1:
            raise ValueError(f"train config target_tau must be in (0, 1], got "
                             f"{self.target_tau!r}")
        if not 0 < self.gamma <= 1:
            raise ValueError(f"train config gamma must be in (0, 1], got {self.gamma!r}")
        for name in ("exploration_initial_eps", "exploration_final_eps", "exploration_fraction"):
            value = getattr(self, name)
            if not 0 <= value <= 1:
                raise ValueError(f"train config {name} must be in [0, 1], got {value!r}")
        if self.env_backend not in ("supersuit", "batched"):
            raise ValueError(f"train config env_backend must be supersuit or batched, got "
                             f"{self.env_backend!r}")
        if self.input_encoding not in ("fourier", "onehot", "raw"):
            raise ValueError(f"train config input_encoding must be fourier, onehot or raw, got "
                             f"{self.input_encoding!r}")
        for name in ("progress_shaping", "arrival_bonus"):
            if getattr(self, name) < 0:
                raise ValueError(f"train config {name} must be >= 0, got "
                                 f"{getattr(self, name)!r}")
        if not self.q_scale > 0:
            raise ValueError(f"train config q_scale must be > 0, got {self.q_scale!r}")
        if not self.net_arch or not all(isinstance(w, int) and w > 0 for w in self.net_arch):
            raise ValueError(f"train config net_arch must list positive widths, got "
                             f"{self.net_arch!r}")

    def _check_types(self) -> None:
        """Each field has its annotated type (ints for int fields, finite numbers for float
        fields, lists for list fields...), so a value such as ``learning_rate="abc"`` from
        ``--set`` is named instead of failing later."""
        checks = {
            "int": (lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
            "float": (lambda v: isinstance(v, int | float) and not isinstance(v, bool)
                      and math.isfinite(v), "a finite number"),
            "bool": (lambda v: isinstance(v, bool), "true or false"),
            "str": (lambda v: isinstance(v, str), "a string"),
            "list": (lambda v: isinstance(v, list | tuple), "a list"),
            "dict": (lambda v: isinstance(v, dict), "a mapping"),
            "list | None": (lambda v: v is None or isinstance(v, list | tuple), "a list or null"),
        }
        for f in fields(self):
            check = checks.get(str(f.type))
            value = getattr(self, f.name)
            if check is not None and not check[0](value):
                raise ValueError(f"train config {f.name} must be {check[1]}, got {value!r}")
        if self.obs_features is not None and not all(isinstance(v, str)
                                                     for v in self.obs_features):
            raise ValueError(f"train config obs_features must list feature names, got "
                             f"{self.obs_features!r}")
        if self.fourier_features is not None and (
                isinstance(self.fourier_features, str) or not self.fourier_features
                or not all(isinstance(v, str) for v in self.fourier_features)):
            raise ValueError(f"train config fourier_features must list observation feature "
                             f"names (or be null: all), got {self.fourier_features!r}")

    # ------------------------------------------------------------------ (de)serialisation
    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        return from_known_fields(cls, data, "train")

    @classmethod
    def from_file(cls, path: str | Path) -> TrainConfig:
        shipped = sorted(p.stem for p in CONFIG_DIR.glob("*.json"))
        return cls.from_dict(read_config_file(path, "train", shipped))

    def replace(self, **changes) -> TrainConfig:
        return TrainConfig.from_dict({**self.to_dict(), **changes})


def parse_set(items: list[str]) -> dict:
    """``--set key=value`` items of a CLI as a dict (each value parsed as JSON, else kept as
    the string); ValueError for an item without ``=``."""
    changes = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--set expects key=value, got {item!r}")
        try:
            changes[key] = json.loads(value)
        except json.JSONDecodeError:
            changes[key] = value
    return changes


class LearnerConfig:
    """What the model-based learners' configs share (a frozen dataclass with ``name`` and a
    ``ddqn`` dict of :class:`TrainConfig` fields; ``KIND`` names it in errors and is the
    subfolder of ``train/configs/`` of its shipped configs)."""

    KIND = "learner"

    def train_config(self) -> TrainConfig:
        """The DDQN settings as a TrainConfig (its ``name`` is this run's)."""
        return TrainConfig.from_dict({**self.ddqn, "name": self.name})

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict):
        return from_known_fields(cls, data, cls.KIND)

    @classmethod
    def from_file(cls, path: str | Path):
        shipped = sorted(f"{cls.KIND}/{p.stem}" for p in (CONFIG_DIR / cls.KIND).glob("*.json"))
        return cls.from_dict(read_config_file(path, cls.KIND, shipped))

    def replace(self, **changes):
        ddqn = {**self.ddqn, **changes.pop("ddqn", {})}
        return type(self).from_dict({**self.to_dict(), **changes, "ddqn": ddqn})


@cli_errors
def learner_main(argv, prog: str, description: str, default_config: str, config_cls,
                 train_fn) -> int:
    """The CLI of a model-based learner (``python -m train.dyna``, ``python -m train.cu``):
    ``--config``, ``--set key=value`` (``ddqn.FIELD=VALUE`` for the DDQN part), ``--name``,
    ``--runs-dir``, ``--no-progress``; exit 2 with ``error: ...`` on bad input."""
    import argparse
    import sys

    parser = argparse.ArgumentParser(prog=prog, description=description)
    add_run_arguments(parser, default_config,
                      f"a JSON file or the name of one in train/configs/ ({config_cls.KIND}/...)",
                      "override a field (JSON value); ddqn.FIELD=VALUE for the DDQN part")
    parser.add_argument("--force", action="store_true",
                        help="restart an unfinished run in the folder although its config "
                             "differs (a finished run is never overwritten)")
    args = parser.parse_args(argv)
    try:
        config = config_cls.from_file(args.config)
        changes = parse_set(args.set)
        ddqn = {k.removeprefix("ddqn."): v for k, v in changes.items() if k.startswith("ddqn.")}
        changes = {k: v for k, v in changes.items() if not k.startswith("ddqn.")}
        if args.name:
            changes["name"] = args.name
        config = config.replace(**changes, ddqn=ddqn)
        run_dir = train_fn(config, runs_dir=args.runs_dir, progress=not args.no_progress,
                           force=args.force)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"run written to {run_dir}")
    return 0
