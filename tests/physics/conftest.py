"""Fixtures of the physics tests."""

from __future__ import annotations

import numpy as np
import pytest

from multiuav.physics.city import City
from multiuav.physics.p1410 import generate_p1410_city
from tests.physics.cities import AREA_M, DU_XY_M, URBAN


@pytest.fixture(scope="module")
def urban_city() -> City:
    """The 2 km urban P.1410 city of the tests, clear of the five DUs (seed 0)."""
    return generate_p1410_city(
        AREA_M, AREA_M, *URBAN, np.random.default_rng(0), keep_clear_xy_m=DU_XY_M
    )
