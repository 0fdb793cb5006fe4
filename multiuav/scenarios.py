"""Named scenario presets and :func:`get_scenario`.

Presets are values of :class:`multiuav.config.Scenario`:

``paper``
    MODEL.md §1: the 2 km urban city, 5 three-sector dual-band DUs, fixed destination
    (1500, 1500, 100), thresholds ``T1`` / ``T2`` / ``T3`` (active: ``T3``).
``paper-multi``
    The paper city with a random start *and* destination per UAV (for N UAVs).
``tiny``
    A 400 m × 400 m urban patch with two DUs and heights 60–80 m, for fast tests.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from multiuav.config import (
    AreaConfig,
    ConfigError,
    EpisodeConfig,
    NetworkConfig,
    Scenario,
)

__all__ = ["PRESETS", "get_scenario", "list_scenarios"]


def _paper() -> Scenario:
    return Scenario(name="paper")


def _paper_multi() -> Scenario:
    return Scenario(name="paper-multi", episode=EpisodeConfig(destination_m=None))


def _tiny() -> Scenario:
    return Scenario(
        name="tiny",
        area=AreaConfig(x_max_m=400.0, y_max_m=400.0, h_min_m=60.0, h_max_m=80.0),
        network=NetworkConfig(
            du_xy_m=((100.0, 100.0), (300.0, 300.0)), du_height_m=(25.0, 25.0),
        ),
        episode=EpisodeConfig(
            max_moves=60, destination_m=(320.0, 320.0, 70.0),
            start_min_manhattan_m=100.0, start_max_manhattan_m=300.0,
        ),
    )


PRESETS: dict[str, Callable[[], Scenario]] = {
    "paper": _paper,
    "paper-multi": _paper_multi,
    "tiny": _tiny,
}


def list_scenarios() -> list[str]:
    return sorted(PRESETS)


def get_scenario(
    name: str | Scenario = "paper", overrides: Mapping[str, Any] | None = None
) -> Scenario:
    """Return a preset (or the given scenario) with nested ``overrides`` applied.

    >>> get_scenario("paper", {"threshold": "T1"}).threshold_bps
    (150000.0, 3000000.0)
    >>> get_scenario("paper", {"bands": {"sub6": {"bandwidth_hz": -1}}})
    Traceback (most recent call last):
    ...
    multiuav.validation.ConfigError: scenario.bands.sub6.bandwidth_hz must be > 0, got -1.0
    """
    if isinstance(name, Scenario):
        base = name
    else:
        if name not in PRESETS:
            raise ConfigError(f"unknown scenario {name!r}; presets are {list_scenarios()}")
        base = PRESETS[name]()
    return base.with_overrides(overrides)
