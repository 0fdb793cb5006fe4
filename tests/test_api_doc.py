"""docs/api.md lists every public name (``__all__``) of the modules an env user imports."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest

API_DOC = Path(__file__).resolve().parent.parent / "docs" / "api.md"
MODULES = ["multiuav", "multiuav.config", "multiuav.scenarios", "multiuav.envs",
           "multiuav.envs.parallel", "multiuav.envs.codec", "multiuav.envs.render",
           "multiuav.policies", "multiuav.sim", "multiuav.sim.reward", "multiuav.sim.coupling",
           "multiuav.physics.channel", "multiuav.physics.antenna", "multiuav.physics.city",
           "multiuav.physics.los", "multiuav.physics.p1410", "multiuav.physics.linkbudget",
           "multiuav.physics.radiomap", "multiuav.physics.scene",
           "multiuav.maps", "multiuav.seeding", "multiuav.fileio", "multiuav.extras",
           "multiuav.optimum", "multiuav.envs.vector", "multiuav.sim.core", "multiuav.evaluation",
           "multiuav.metrics", "multiuav.integrations.torchrl", "multiuav.integrations.benchmarl",
           "multiuav.integrations.rllib"]


@pytest.mark.parametrize("name", MODULES)
def test_every_public_name_is_listed(name):
    text = API_DOC.read_text()
    missing = [n for n in importlib.import_module(name).__all__ if f"`{n}" not in text
               and f".{n}`" not in text and f"{n}(" not in text and f", `{n}" not in text]
    assert not missing, f"{name}: not in docs/api.md: {missing}"
