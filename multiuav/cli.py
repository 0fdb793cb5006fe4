"""The console scripts (``[project.scripts]`` of pyproject.toml), beside the ``python -m`` forms.

=============================  ==========================================================
``multiuav-train``             ``python -m train``: the paper's parameter-shared Double DQN
``multiuav-dyna``              ``python -m train.dyna``: the model-based learner (one UAV)
``multiuav-cu``                ``python -m train.cu``: one network for N UAVs, at the CU
``multiuav-compare``           ``python -m train.compare``: are two run folders the same run
``multiuav-reproduce``         ``python -m eval.reproduce``: the paper's figures and claims
``multiuav-study``             ``python -m eval.multi``: the multi-UAV study
``multiuav-joint``             ``python -m eval.multi_joint``: learners beside the N-UAV yardsticks
``multiuav-against-optimum``   ``python -m eval.against_optimum``: a run against its optimum
``multiuav-optimum``           ``python -m eval.optimum``: the exact one-UAV optima, flown
``multiuav-maps``              ``python -m multiuav.maps``: radio maps of a scenario
=============================  ==========================================================

Training and evaluation (``train/``, ``eval/``) run from a checkout, not from the wheel: a
console script run elsewhere says so in one line (exit status 2).
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

__all__ = ["COMMANDS", "run"]

#: Console script → the module whose ``main`` it runs (``python -m <module>``).
COMMANDS = {
    "multiuav-train": "train.__main__",
    "multiuav-dyna": "train.dyna.__main__",
    "multiuav-cu": "train.cu.__main__",
    "multiuav-compare": "train.compare",
    "multiuav-reproduce": "eval.reproduce",
    "multiuav-study": "eval.multi",
    "multiuav-joint": "eval.multi_joint",
    "multiuav-against-optimum": "eval.against_optimum",
    "multiuav-optimum": "eval.optimum",
    "multiuav-maps": "multiuav.maps",
}


def _import_from_checkout(module: str):
    """Import ``module``; ``train`` and ``eval`` come from the checkout in the current folder
    when the installed package does not have them (they are not in the wheel)."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        top = module.split(".")[0]
        if exc.name != top or not (Path.cwd() / top / "__init__.py").is_file():
            raise
    sys.path.insert(0, str(Path.cwd()))
    return importlib.import_module(module)


def run(command: str, argv: list[str] | None = None) -> int:
    """Run console script ``command`` (a key of :data:`COMMANDS`) with ``argv``."""
    module = COMMANDS[command]
    try:
        main = _import_from_checkout(module).main
    except ModuleNotFoundError as exc:
        if exc.name not in ("train", "eval"):
            raise
        print(f"error: {command} runs from a checkout of multiuav: its {exc.name}/ folder is "
              "not in the wheel; run it from the repository root (where train/ and eval/ "
              "are)", file=sys.stderr)
        return 2
    return main(sys.argv[1:] if argv is None else argv)


def _entry(command: str):
    def entry() -> int:
        return run(command)

    entry.__name__ = command.replace("-", "_")
    entry.__doc__ = f"The ``{command}`` console script (``python -m {COMMANDS[command]}``)."
    return entry


train = _entry("multiuav-train")
dyna = _entry("multiuav-dyna")
cu = _entry("multiuav-cu")
compare = _entry("multiuav-compare")
reproduce = _entry("multiuav-reproduce")
study = _entry("multiuav-study")
joint = _entry("multiuav-joint")
against_optimum = _entry("multiuav-against-optimum")
optimum = _entry("multiuav-optimum")
maps = _entry("multiuav-maps")
