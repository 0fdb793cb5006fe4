"""Scenario configuration: frozen, validated dataclasses composed into one :class:`Scenario`.

Every number of MODEL.md §1 is a field here; presets (``multiuav.scenarios``) are values of
:class:`Scenario`, not subclasses. Validation raises :class:`ConfigError` (a ``ValueError``)
naming the dotted field and the bad value, e.g.
``scenario.bands.sub6.bandwidth_hz must be > 0, got -1.0``.

Round trips: :meth:`Scenario.to_dict` / :meth:`Scenario.from_dict` (JSON-compatible, strict:
unknown keys are rejected) and :meth:`Scenario.with_overrides` (a nested mapping of changes).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import ClassVar

from multiuav.validation import (
    ConfigError,
    _choice,
    _Config,
    _fail,
    _finite,
    _int_at_least,
    _non_negative,
    _on_grid,
    _positive,
    merge_overrides,
)

__all__ = [
    "AreaConfig",
    "BandConfig",
    "BandsConfig",
    "ChannelConfig",
    "CityConfig",
    "ConfigError",
    "EpisodeConfig",
    "NetworkConfig",
    "RewardConfig",
    "Scenario",
    "ThresholdSet",
    "merge_overrides",
]

BAND_NAMES: tuple[str, str] = ("sub6", "mmwave")
#: Number of bands (band index b in 0..N_BANDS−1 orders every per-band axis).
N_BANDS = len(BAND_NAMES)


# --------------------------------------------------------------------------- configs


@dataclass(frozen=True)
class AreaConfig(_Config):
    """Flight area and the UAV lattice (MODEL §1, §9).

    Positions are on a lattice of pitch ``step_m`` = V·δ (20 m/s × 0.5 s = 10 m):
    x ∈ {0, step, …, x_max_m}, y likewise, h ∈ {h_min_m, h_min_m + step, …, h_max_m}.
    """

    _path: ClassVar[str] = "area"

    x_max_m: float = 2000.0
    y_max_m: float = 2000.0
    h_min_m: float = 60.0
    h_max_m: float = 120.0
    step_m: float = 10.0

    def validate(self, path: str) -> None:
        _positive(f"{path}.step_m", self.step_m)
        for name in ("x_max_m", "y_max_m", "h_min_m", "h_max_m"):
            _positive(f"{path}.{name}", getattr(self, name))
            if not _on_grid(f"{path}.{name}", getattr(self, name), self.step_m):
                _fail(f"{path}.{name}", f"must be a multiple of step_m={self.step_m}",
                      getattr(self, name))
        if self.h_max_m < self.h_min_m:
            _fail(f"{path}.h_max_m", f"must be >= h_min_m={self.h_min_m}", self.h_max_m)

    @property
    def shape(self) -> tuple[int, int, int]:
        """Lattice shape (n_x, n_y, n_h)."""
        return (
            round(self.x_max_m / self.step_m) + 1,
            round(self.y_max_m / self.step_m) + 1,
            round((self.h_max_m - self.h_min_m) / self.step_m) + 1,
        )


@dataclass(frozen=True)
class CityConfig(_Config):
    """Buildings (MODEL §2).

    ``kind``: ``"p1410"`` generates an ITU-R P.1410 city from the scenario seed with
    (``alpha``, ``beta_per_km2``, ``gamma_m``) (defaults: "urban"); ``"none"`` has no
    buildings (every link LoS); ``"boxes"`` uses ``boxes`` (x, y, width, depth, height rows) or,
    if ``path`` is set, a CSV file with those columns; ``"raster"`` reads a height map from
    ``path`` (``.npy`` or CSV of heights, row j = y, column i = x) with cells of ``raster_cell_m``.
    """

    _path: ClassVar[str] = "city"
    KINDS: ClassVar[tuple[str, ...]] = ("p1410", "none", "boxes", "raster")

    kind: str = "p1410"
    alpha: float = 0.3
    beta_per_km2: float = 500.0
    gamma_m: float = 15.0
    max_height_m: float = 50.0
    du_clearance_m: float = 5.0
    boxes: tuple[tuple[float, float, float, float, float], ...] = ()
    path: str | None = None
    raster_cell_m: float = 10.0

    def validate(self, path: str) -> None:
        _choice(f"{path}.kind", self.kind, self.KINDS)
        _finite(f"{path}.alpha", self.alpha)
        if not 0 < self.alpha < 1:
            _fail(f"{path}.alpha", "must be in (0, 1)", self.alpha)
        _positive(f"{path}.beta_per_km2", self.beta_per_km2)
        _positive(f"{path}.gamma_m", self.gamma_m)
        _positive(f"{path}.max_height_m", self.max_height_m)
        _non_negative(f"{path}.du_clearance_m", self.du_clearance_m)
        _positive(f"{path}.raster_cell_m", self.raster_cell_m)
        for i, row in enumerate(self.boxes):
            if len(row) != 5:
                _fail(f"{path}.boxes[{i}]", "must be (x, y, width, depth, height)", row)
            for j, v in enumerate(row):
                _finite(f"{path}.boxes[{i}][{j}]", v)
            if row[2] <= 0 or row[3] <= 0 or row[4] < 0:
                _fail(f"{path}.boxes[{i}]", "must have width, depth > 0 and height >= 0", row)
        if self.path is not None and (not isinstance(self.path, str) or not self.path):
            _fail(f"{path}.path", "must be a file name (a non-empty string) or null", self.path)
        if self.path is not None and self.boxes:
            _fail(f"{path}.boxes", "must be empty when path is set (give boxes either inline or "
                  "in the file, not both)", self.boxes)
        if self.kind == "raster" and not self.path:
            _fail(f"{path}.path", "must name a height-map file when kind='raster'", self.path)
        if self.kind == "boxes" and self.path is None and not self.boxes:
            _fail(f"{path}.boxes", "must list boxes (or set path) when kind='boxes'", self.boxes)


@dataclass(frozen=True)
class NetworkConfig(_Config):
    """Ground DUs, sectors and the interference rules (MODEL §1, §7, §8, A7, A9).

    A cell is one (DU, sector); cell index = du * n_sectors + sector. Sector boresight
    azimuths are measured from +x, counter-clockwise, plus a per-DU offset.
    """

    _path: ClassVar[str] = "network"
    SCOPES: ClassVar[tuple[str, ...]] = ("all_cells", "other_dus")
    COUPLINGS: ClassVar[tuple[str, ...]] = ("network_band", "full_buffer")

    du_xy_m: tuple[tuple[float, float], ...] = (
        (400.0, 400.0), (1600.0, 400.0), (1000.0, 1000.0), (400.0, 1600.0), (1600.0, 1600.0),
    )
    du_height_m: tuple[float, ...] = (25.0, 25.0, 25.0, 25.0, 25.0)
    sector_azimuths_deg: tuple[float, ...] = (30.0, 150.0, 270.0)
    du_azimuth_offset_deg: tuple[float, ...] = ()
    interference_scope: str = "all_cells"
    coupling: str = "network_band"

    def validate(self, path: str) -> None:
        if not self.du_xy_m:
            _fail(f"{path}.du_xy_m", "must list at least one DU", self.du_xy_m)
        for i, xy in enumerate(self.du_xy_m):
            if len(xy) != 2:
                _fail(f"{path}.du_xy_m[{i}]", "must be (x, y)", xy)
            for v in xy:
                _finite(f"{path}.du_xy_m[{i}]", v)
        if len(self.du_height_m) != len(self.du_xy_m):
            _fail(f"{path}.du_height_m", f"must have one height per DU ({len(self.du_xy_m)})",
                  self.du_height_m)
        for i, h in enumerate(self.du_height_m):
            _positive(f"{path}.du_height_m[{i}]", h)
        if not self.sector_azimuths_deg:
            _fail(f"{path}.sector_azimuths_deg", "must list at least one sector",
                  self.sector_azimuths_deg)
        for i, a in enumerate(self.sector_azimuths_deg):
            _finite(f"{path}.sector_azimuths_deg[{i}]", a)
        if self.du_azimuth_offset_deg and len(self.du_azimuth_offset_deg) != len(self.du_xy_m):
            _fail(f"{path}.du_azimuth_offset_deg",
                  f"must be empty or have one offset per DU ({len(self.du_xy_m)})",
                  self.du_azimuth_offset_deg)
        for i, a in enumerate(self.du_azimuth_offset_deg):
            _finite(f"{path}.du_azimuth_offset_deg[{i}]", a)
        _choice(f"{path}.interference_scope", self.interference_scope, self.SCOPES)
        _choice(f"{path}.coupling", self.coupling, self.COUPLINGS)

    @property
    def n_dus(self) -> int:
        return len(self.du_xy_m)

    @property
    def n_sectors(self) -> int:
        return len(self.sector_azimuths_deg)

    @property
    def n_cells(self) -> int:
        return self.n_dus * self.n_sectors


@dataclass(frozen=True)
class BandConfig(_Config):
    """One band of every cell: carrier, bandwidth, power, path loss, antenna, fading.

    ``pathloss_model``: ``"uma_av"`` (3GPP TR 36.777 Annex B), ``"akdeniz28"`` (Akdeniz 2014
    28 GHz fit) or ``"ci28"`` (NYU close-in). Antenna: ``n_rows`` × ``n_cols`` λ/2 panel on a
    TR 38.901 element; ``tilt_deg`` is the electrical down-tilt (positive below the horizon).
    ``beam``: ``"fixed"`` (tilt ``tilt_deg``, φ_scan = 0) or ``"steered"`` (a serving cell points
    its beam at its UAV in elevation and azimuth, ``|φ_scan| ≤ max_scan_deg``; its step cost
    grows as N² with N UAVs, as every serving beam is evaluated at every UAV: about 12 s per
    step at N = 4 000 on one core, against milliseconds with ``"fixed"``). Fading:
    Nakagami-m power with ``nakagami_m_los`` / ``nakagami_m_nlos``.
    """

    _path: ClassVar[str] = "band"
    PATHLOSS_MODELS: ClassVar[tuple[str, ...]] = ("uma_av", "akdeniz28", "ci28")
    BEAMS: ClassVar[tuple[str, ...]] = ("fixed", "steered")

    carrier_ghz: float
    bandwidth_hz: float
    tx_power_dbm: float
    pathloss_model: str
    n_rows: int
    n_cols: int
    tilt_deg: float
    nakagami_m_los: float
    nakagami_m_nlos: float
    noise_figure_db: float = 0.0
    beam: str = "fixed"
    max_scan_deg: float = 60.0

    def validate(self, path: str) -> None:
        _positive(f"{path}.carrier_ghz", self.carrier_ghz)
        _positive(f"{path}.bandwidth_hz", self.bandwidth_hz)
        _finite(f"{path}.tx_power_dbm", self.tx_power_dbm)
        if not -100 <= self.tx_power_dbm <= 100:  # beyond, linear powers overflow to inf / NaN
            _fail(f"{path}.tx_power_dbm", "must be in [-100, 100] dBm", self.tx_power_dbm)
        _choice(f"{path}.pathloss_model", self.pathloss_model, self.PATHLOSS_MODELS)
        _int_at_least(f"{path}.n_rows", self.n_rows, 1)
        _int_at_least(f"{path}.n_cols", self.n_cols, 1)
        _finite(f"{path}.tilt_deg", self.tilt_deg)
        if abs(self.tilt_deg) >= 90:
            _fail(f"{path}.tilt_deg", "must be in (-90, 90)", self.tilt_deg)
        for name in ("nakagami_m_los", "nakagami_m_nlos"):
            _positive(f"{path}.{name}", getattr(self, name))
            if getattr(self, name) < 0.5:
                _fail(f"{path}.{name}", "must be >= 0.5 (Nakagami-m)", getattr(self, name))
        _non_negative(f"{path}.noise_figure_db", self.noise_figure_db)
        _choice(f"{path}.beam", self.beam, self.BEAMS)
        _finite(f"{path}.max_scan_deg", self.max_scan_deg)
        if not 0 <= self.max_scan_deg <= 90:
            _fail(f"{path}.max_scan_deg", "must be in [0, 90]", self.max_scan_deg)


@dataclass(frozen=True)
class BandsConfig(_Config):
    """The two bands: index 0 = ``sub6`` (f1), index 1 = ``mmwave`` (f2)."""

    _path: ClassVar[str] = "bands"

    sub6: BandConfig = field(default_factory=lambda: BandConfig(
        carrier_ghz=2.0, bandwidth_hz=180e3, tx_power_dbm=30.0, pathloss_model="uma_av",
        n_rows=8, n_cols=1, tilt_deg=10.0, nakagami_m_los=1.0, nakagami_m_nlos=1.0,
    ))
    mmwave: BandConfig = field(default_factory=lambda: BandConfig(
        carrier_ghz=28.0, bandwidth_hz=1800e3, tx_power_dbm=20.0, pathloss_model="akdeniz28",
        n_rows=8, n_cols=8, tilt_deg=-10.0, nakagami_m_los=3.0, nakagami_m_nlos=3.0,
    ))

    def __iter__(self):
        return iter((self.sub6, self.mmwave))

    def __getitem__(self, index: int | str) -> BandConfig:
        if isinstance(index, str):
            if index not in BAND_NAMES:
                raise KeyError(f"unknown band {index!r}; bands are {BAND_NAMES}")
            return getattr(self, index)
        return (self.sub6, self.mmwave)[index]


@dataclass(frozen=True)
class ChannelConfig(_Config):
    """Small- and large-scale channel switches (MODEL §3, §6, §7, A10, A12).

    ``los_model``: ``"buildings"`` (exact segment test against the city), ``"statistical"``
    (TR 36.777 Table B-1 probability; one Bernoulli draw per lattice point and DU from the
    scenario seed) or ``"all_los"``. ``rate``: ``"instantaneous"`` (the step's fading draw,
    default) or ``"ergodic"`` (mean of log2(1+SINR) over ``ergodic_draws`` draws).
    """

    _path: ClassVar[str] = "channel"
    LOS_MODELS: ClassVar[tuple[str, ...]] = ("buildings", "statistical", "all_los")
    RATES: ClassVar[tuple[str, ...]] = ("instantaneous", "ergodic")

    los_model: str = "buildings"
    fading: bool = True
    shadowing: bool = False
    rate: str = "instantaneous"
    ergodic_draws: int = 16

    def validate(self, path: str) -> None:
        _choice(f"{path}.los_model", self.los_model, self.LOS_MODELS)
        for name in ("fading", "shadowing"):
            if not isinstance(getattr(self, name), bool):
                _fail(f"{path}.{name}", "must be true or false", getattr(self, name))
        _choice(f"{path}.rate", self.rate, self.RATES)
        _int_at_least(f"{path}.ergodic_draws", self.ergodic_draws, 1)


@dataclass(frozen=True)
class ThresholdSet(_Config):
    """A named pair of rate thresholds R_TH (bit/s), one per band."""

    _path: ClassVar[str] = "threshold"

    name: str
    sub6_bps: float
    mmwave_bps: float

    def validate(self, path: str) -> None:
        if not isinstance(self.name, str) or not self.name:
            _fail(f"{path}.name", "must be a non-empty string", self.name)
        _positive(f"{path}.sub6_bps", self.sub6_bps)
        _positive(f"{path}.mmwave_bps", self.mmwave_bps)


PAPER_THRESHOLDS: tuple[ThresholdSet, ...] = (
    ThresholdSet("T1", 150e3, 3e6),
    ThresholdSet("T2", 300e3, 3e6),
    ThresholdSet("T3", 400e3, 4e6),
)


@dataclass(frozen=True)
class EpisodeConfig(_Config):
    """Episodes (MODEL §9): starts, destinations, horizon.

    ``destination_m``: one fixed destination for every UAV and episode, or ``None`` for a
    random destination per UAV (uniform over the lattice). Starts are uniform over lattice
    points whose horizontal Manhattan distance to the destination is in
    [``start_min_manhattan_m``, ``start_max_manhattan_m``], at a uniform height level. A start
    never lies above or below the destination: a minimum below one lattice step counts as one
    step (so ``start_min_manhattan_m = 0`` is valid and never draws the destination itself).
    """

    _path: ClassVar[str] = "episode"

    max_moves: int = 200
    destination_m: tuple[float, float, float] | None = (1500.0, 1500.0, 100.0)
    start_min_manhattan_m: float = 300.0
    start_max_manhattan_m: float = 1000.0
    initial_band: str = "sub6"

    def validate(self, path: str) -> None:
        _int_at_least(f"{path}.max_moves", self.max_moves, 1)
        if self.destination_m is not None:
            if len(self.destination_m) != 3:
                _fail(f"{path}.destination_m", "must be (x, y, h) or null", self.destination_m)
            for v in self.destination_m:
                _finite(f"{path}.destination_m", v)
        _non_negative(f"{path}.start_min_manhattan_m", self.start_min_manhattan_m)
        _positive(f"{path}.start_max_manhattan_m", self.start_max_manhattan_m)
        if self.start_max_manhattan_m < self.start_min_manhattan_m:
            _fail(f"{path}.start_max_manhattan_m",
                  f"must be >= start_min_manhattan_m={self.start_min_manhattan_m}",
                  self.start_max_manhattan_m)
        _choice(f"{path}.initial_band", self.initial_band, BAND_NAMES)


@dataclass(frozen=True)
class RewardConfig(_Config):
    """Reward r = time·F1 + rate·F2 + switch·F3 + progress·F4 (MODEL §10; paper λ = 0.1, 0.8,
    0.1, progress 0).

    F1 = −1 per move; F2 = −min(R_TH / R, ``rate_cost_cap``); F3 = −1 on a band switch;
    F4 = lattice steps of Manhattan progress towards the destination (potential-based shaping);
    F5 = +1 on arrival (penalty method for the constraint q_K = q_F). F4 and F5 are off (weight
    0) by default; see ``multiuav.sim.reward``.
    """

    _path: ClassVar[str] = "reward"

    time: float = 0.1
    rate: float = 0.8
    switch: float = 0.1
    rate_cost_cap: float = 5.0
    progress: float = 0.0
    arrival: float = 0.0

    def validate(self, path: str) -> None:
        for name in ("time", "rate", "switch", "progress", "arrival"):
            _non_negative(f"{path}.{name}", getattr(self, name))
        _positive(f"{path}.rate_cost_cap", self.rate_cost_cap)


@dataclass(frozen=True)
class Scenario(_Config):
    """One complete, validated scenario: everything the physics and the episodes need.

    ``seed`` fixes the city (and shadowing / statistical LoS draws), so a scenario always has
    the same city and radio map. ``threshold`` names the active entry of ``thresholds``.
    """

    _path: ClassVar[str] = "scenario"

    name: str = "custom"
    seed: int = 0
    area: AreaConfig = field(default_factory=AreaConfig)
    city: CityConfig = field(default_factory=CityConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    bands: BandsConfig = field(default_factory=BandsConfig)
    channel: ChannelConfig = field(default_factory=ChannelConfig)
    thresholds: tuple[ThresholdSet, ...] = PAPER_THRESHOLDS
    threshold: str = "T3"
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)

    def validate(self, path: str) -> None:
        super().validate(path)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            _fail(f"{path}.seed", "must be an integer >= 0", self.seed)
        names = [t.name for t in self.thresholds]
        if len(set(names)) != len(names):
            _fail(f"{path}.thresholds", "must have unique names", names)
        if self.threshold not in names:
            _fail(f"{path}.threshold", f"must be one of {tuple(names)}", self.threshold)
        area = self.area
        for i, (x, y) in enumerate(self.network.du_xy_m):
            if not (0 <= x <= area.x_max_m and 0 <= y <= area.y_max_m):
                _fail(f"{path}.network.du_xy_m[{i}]", "must lie inside the area", (x, y))
        for i, (x, y, w, d, _) in enumerate(self.city.boxes):
            if x >= area.x_max_m or y >= area.y_max_m or x + w <= 0 or y + d <= 0:
                _fail(f"{path}.city.boxes[{i}]", "must overlap the area "
                      f"[0, {area.x_max_m:g}] x [0, {area.y_max_m:g}] m", self.city.boxes[i])
        if self.episode.destination_m is not None:
            x, y, h = self.episode.destination_m
            inside = 0 <= x <= area.x_max_m and 0 <= y <= area.y_max_m
            inside = inside and area.h_min_m <= h <= area.h_max_m
            on_grid = all(_on_grid("", v, area.step_m) for v in (x, y, h - area.h_min_m))
            if not (inside and on_grid):
                _fail(f"{path}.episode.destination_m",
                      "must be a lattice point inside the area and height band",
                      self.episode.destination_m)

    # ----------------------------------------------------------------- derived values
    @property
    def active_threshold(self) -> ThresholdSet:
        return next(t for t in self.thresholds if t.name == self.threshold)

    @property
    def threshold_bps(self) -> tuple[float, float]:
        """(sub6, mmwave) rate thresholds of the active set, bit/s."""
        t = self.active_threshold
        return (t.sub6_bps, t.mmwave_bps)

    def to_json(self, indent: int | None = 1) -> str:
        return json.dumps(self.to_dict(), indent=indent, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> Scenario:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"scenario JSON is not valid JSON: {exc}") from exc
        return cls.from_dict(data)
