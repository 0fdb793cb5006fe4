"""The examples in the manuals (module docstrings) run as written."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["multiuav", "multiuav.scenarios", "multiuav.envs.parallel", "train.bridge",
           "multiuav.optimum", "multiuav.sim.problem", "multiuav.optimum.reference"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0, f"{name} has no examples"
    assert result.failed == 0


def test_the_env_manual_is_the_class_docstring():
    # help() on the class (and on the env a user gets) shows the manual, complete.
    import multiuav
    from multiuav.envs.parallel import INFO_KEYS

    cls = multiuav.envs.MultiUAVParallelEnv
    assert type(multiuav.parallel_env("tiny")) is cls
    doc = cls.__doc__
    for section in ("Action space", "Observation space", "Rewards", "Info", "Arguments",
                    "Version history"):
        assert f"\n    {section}" in doc, section
    missing = [key for key in INFO_KEYS if f"``{key}``" not in doc]
    assert not missing, f"info keys missing from the manual: {missing}"
