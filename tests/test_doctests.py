"""The examples in the manuals (module docstrings) run as written."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["multiuav", "multiuav.scenarios", "multiuav.envs.parallel", "train.bridge",
           "multiuav.optimum"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0, f"{name} has no examples"
    assert result.failed == 0
