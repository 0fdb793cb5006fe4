"""From a :class:`~multiuav.config.Scenario` to the physical scene: DUs, sectors, interference
scope, lattice, city.

The only place that turns configuration into geometry, so every other physics module works on
plain arrays.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from multiuav.config import CityConfig, Scenario
from multiuav.physics.city import City
from multiuav.physics.p1410 import generate_p1410_city
from multiuav.seeding import named_rng

__all__ = [
    "Scene",
    "build_city",
    "city_source_digest",
    "du_positions_m",
    "interference_mask",
    "lattice_axes_m",
    "lattice_points_m",
    "scene_of",
    "sector_azimuths_deg",
]


def du_positions_m(scenario: Scenario) -> NDArray:
    """(D, 3) DU antenna positions x, y, height."""
    net = scenario.network
    xy = np.asarray(net.du_xy_m, dtype=float).reshape(-1, 2)
    return np.column_stack([xy, np.asarray(net.du_height_m, dtype=float)])


def sector_azimuths_deg(scenario: Scenario) -> NDArray:
    """(D, S) sector boresight azimuths from +x, counter-clockwise."""
    net = scenario.network
    offsets = np.asarray(net.du_azimuth_offset_deg or (0.0,) * net.n_dus, dtype=float)
    return offsets[:, None] + np.asarray(net.sector_azimuths_deg, dtype=float)[None, :]


def lattice_axes_m(scenario: Scenario) -> tuple[NDArray, NDArray, NDArray]:
    """The lattice axes x (n_x,), y (n_y,), h (n_h,) of MODEL §9."""
    area = scenario.area
    nx, ny, nh = area.shape
    step = area.step_m
    return (np.arange(nx) * step, np.arange(ny) * step, area.h_min_m + np.arange(nh) * step)


def lattice_points_m(scenario: Scenario) -> NDArray:
    """(n_x, n_y, n_h, 3) positions of every lattice point."""
    xs, ys, hs = lattice_axes_m(scenario)
    grid = np.meshgrid(xs, ys, hs, indexing="ij")
    return np.stack(grid, axis=-1)


def interference_mask(scenario: Scenario) -> NDArray:
    """(C, C) bool: entry [k, j] is True when cell j interferes with a UAV served by cell k
    (MODEL §7; the scope of A9: all other cells, or the cells of other DUs only)."""
    net = scenario.network
    du_of_cell = np.repeat(np.arange(net.n_dus), net.n_sectors)
    mask = ~np.eye(net.n_cells, dtype=bool)
    if net.interference_scope == "other_dus":
        mask &= du_of_cell[:, None] != du_of_cell[None, :]
    return mask


def build_city(scenario: Scenario) -> City:
    """The scenario's city (MODEL §2); a P.1410 city is drawn from ``named_rng(seed, "city")``."""
    cfg = scenario.city
    if cfg.kind == "none":
        return City.empty()
    if cfg.kind == "p1410":
        return generate_p1410_city(
            scenario.area.x_max_m,
            scenario.area.y_max_m,
            cfg.alpha,
            cfg.beta_per_km2,
            cfg.gamma_m,
            named_rng(scenario.seed, "city"),
            max_height_m=cfg.max_height_m,
            keep_clear_xy_m=np.asarray(scenario.network.du_xy_m, dtype=float),
            clearance_m=cfg.du_clearance_m,
        )
    area = scenario.area
    if cfg.kind == "boxes":
        if cfg.path is None:
            return City.from_boxes(np.asarray(cfg.boxes, dtype=float))
        city = City.from_csv(cfg.path)
        xywdh = city.to_xywdh()
        outside = (xywdh[:, 0] >= area.x_max_m) | (xywdh[:, 1] >= area.y_max_m) | (
            xywdh[:, 0] + xywdh[:, 2] <= 0) | (xywdh[:, 1] + xywdh[:, 3] <= 0)
        if np.any(outside):
            raise ValueError(f"scenario.city.path {cfg.path!r}: box {int(np.argmax(outside))} "
                             f"({xywdh[np.argmax(outside)].tolist()}) lies wholly outside the "
                             f"{area.x_max_m:g} x {area.y_max_m:g} m area")
        return city
    # raster
    path = Path(cfg.path)  # type: ignore[arg-type]
    try:
        heights = (np.load(path, allow_pickle=False) if path.suffix == ".npy"
                   else np.loadtxt(path, delimiter=",", ndmin=2))
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise ValueError(f"scenario.city.path {str(path)!r}: not a height map (.npy or CSV of "
                         f"heights): {exc}") from None
    want = (round(area.y_max_m / cfg.raster_cell_m), round(area.x_max_m / cfg.raster_cell_m))
    if np.shape(heights) != want:
        raise ValueError(f"scenario.city.path {str(path)!r}: the height map has shape "
                         f"{np.shape(heights)} (rows = y, columns = x) but the "
                         f"{area.x_max_m:g} x {area.y_max_m:g} m area with raster_cell_m="
                         f"{cfg.raster_cell_m:g} needs {want}")
    return City.from_height_raster(heights, cfg.raster_cell_m)


def city_source_digest(cfg: CityConfig) -> str | None:
    """sha256 of a user city file (so the radio-map key changes when the file does)."""
    if cfg.path is None or cfg.kind not in ("boxes", "raster"):
        return None
    path = Path(cfg.path)
    if not path.is_file():
        raise FileNotFoundError(f"scenario.city.path: no such file {str(path)!r}")
    return hashlib.sha256(path.read_bytes()).hexdigest()


@dataclass(frozen=True, eq=False)
class Scene:
    """The geometry of one scenario, built once and handed down (arrays are read-only):
    DU positions, sector azimuths, the interference mask of its scope, and the city (built on
    first use). Get it with :func:`scene_of`."""

    scenario: Scenario

    @cached_property
    def du_xyz(self) -> NDArray:
        """(D, 3) DU antenna positions x, y, height (m)."""
        return _frozen(du_positions_m(self.scenario))

    @cached_property
    def sector_az_deg(self) -> NDArray:
        """(D, S) sector boresight azimuths (degrees from +x, counter-clockwise)."""
        return _frozen(sector_azimuths_deg(self.scenario))

    @cached_property
    def interference_mask(self) -> NDArray:
        """(C, C) bool: cell j interferes with a UAV served by cell k (MODEL §7, A9)."""
        return _frozen(interference_mask(self.scenario))

    @cached_property
    def city(self) -> City:
        """The scenario's city (:func:`build_city`)."""
        return build_city(self.scenario)


def _frozen(array: NDArray) -> NDArray:
    array.setflags(write=False)
    return array


_SCENES: OrderedDict[tuple[str, str | None], Scene] = OrderedDict()
_MAX_SCENES = 8


def scene_of(scenario: Scenario) -> Scene:
    """The :class:`Scene` of ``scenario``, shared by every module in the process (an LRU of the
    last 8 scenarios, keyed by the scenario's JSON and the digest of a user city file, so an
    edited city file gives a new scene)."""
    key = (scenario.to_json(indent=None), city_source_digest(scenario.city))
    scene = _SCENES.get(key)
    if scene is None:
        scene = _SCENES[key] = Scene(scenario)
        while len(_SCENES) > _MAX_SCENES:
            _SCENES.popitem(last=False)
    else:
        _SCENES.move_to_end(key)
    return scene
