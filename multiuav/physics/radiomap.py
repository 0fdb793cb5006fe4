"""The radio map: large-scale radio quantities on the whole UAV lattice, cached on disk.

For every lattice point (MODEL §9) × cell × band the mean RSRP (MODEL §7), and for every lattice
point × DU the LoS flag. Nothing here changes during an episode, so it is a pure function of
the scenario's *physics* fields (:func:`radio_map_key_fields`) — a change of reward, threshold,
fading, noise figure or episode settings never forces a rebuild.

Cache: ``<cache_dir>/radiomap-v<FORMAT>-<key>.npz`` where ``cache_dir`` is
``$MULTIUAV_CACHE_DIR``, else ``$XDG_CACHE_HOME/multiuav``, else ``~/.cache/multiuav``. Files are
written atomically (temporary file + ``os.replace``, mode 0o666 minus the umask, so a shared
cache folder works for every user the umask lets in); a file that is corrupt, truncated, of
another format version or of another key is reported with a warning and rebuilt. A cache that
cannot be written (read-only folder, full disk, a folder where the file should be) gives one
:class:`RadioMapCacheWarning` per folder and process; the map is then used from memory.
Temporary files that killed processes left in the cache folder are removed when a process first
uses it (once they are 10 minutes old: the folder may be shared by machines).

Within one process every env of a scenario shares one :class:`RadioMap` (read-only arrays); a
pickled map carries the scenario, not the arrays, and is re-fetched from the cache when
unpickled. The process keeps at most :func:`max_maps` maps (least recently used first out;
``$MULTIUAV_MAX_MAPS``, default 4, or :func:`set_max_maps`): a paper-size map is ~100 MB, and a
grid worker that runs many scenario variants would otherwise keep all of them. An evicted map
stays alive as long as an env holds it.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import hashlib
import json
import os
import time
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from multiuav.config import BAND_NAMES, N_BANDS, Scenario
from multiuav.fileio import load_npz, remove_stale_temps, save_npz
from multiuav.physics.channel import shadowing_sigma_db, uma_av_los_probability
from multiuav.physics.linkbudget import band_mean_rsrp_dbm, db_to_linear, scenario_los
from multiuav.physics.scene import city_source_digest, lattice_axes_m, scene_of
from multiuav.seeding import named_rng

__all__ = [
    "RADIO_MAP_FORMAT_VERSION",
    "RadioMap",
    "RadioMapCacheWarning",
    "build_radio_map",
    "clear_memory_cache",
    "default_cache_dir",
    "get_radio_map",
    "max_maps",
    "radio_map_key",
    "radio_map_key_fields",
    "set_max_maps",
]

#: Bump whenever the arrays or their meaning change: old cache files are then rebuilt.
RADIO_MAP_FORMAT_VERSION = 2  # 2: content digests in the meta entry

_BAND_PHYSICS_FIELDS = (
    "carrier_ghz", "tx_power_dbm", "pathloss_model", "n_rows", "n_cols", "tilt_deg",
    "beam", "max_scan_deg",
)


class RadioMapCacheWarning(UserWarning):
    """A radio-map cache file was unusable (corrupt, stale) and is being rebuilt."""


def default_cache_dir() -> Path:
    if os.environ.get("MULTIUAV_CACHE_DIR"):
        return Path(os.environ["MULTIUAV_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "multiuav"


def radio_map_key_fields(scenario: Scenario) -> dict[str, Any]:
    """The scenario fields the radio map depends on (and nothing else)."""
    bands = {
        name: {f: getattr(band, f) for f in _BAND_PHYSICS_FIELDS}
        for name, band in zip(BAND_NAMES, scenario.bands, strict=True)
    }
    network = scenario.network.to_dict()
    for not_physics in ("interference_scope", "coupling"):  # used per step, not in the map
        network.pop(not_physics)
    return {
        "format_version": RADIO_MAP_FORMAT_VERSION,
        "seed": scenario.seed,
        "area": scenario.area.to_dict(),
        "city": scenario.city.to_dict(),
        "city_file_sha256": city_source_digest(scenario.city),
        "network": network,
        "bands": bands,
        "los_model": scenario.channel.los_model,
        "shadowing": scenario.channel.shadowing,
    }


def radio_map_key(scenario: Scenario) -> str:
    """sha256 of the canonical JSON of :func:`radio_map_key_fields`."""
    text = json.dumps(radio_map_key_fields(scenario), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True, eq=False)
class RadioMap:
    """Large-scale radio quantities on the lattice (all arrays read-only).

    Attributes:
        key: the cache key (:func:`radio_map_key`).
        scenario: a scenario it was built for (only its physics fields matter).
        axes_m: lattice axes (x (n_x,), y (n_y,), h (n_h,)).
        rsrp_dbm: (2, n_x, n_y, n_h, C) float32 mean RSRP, fixed beams; band 0 = sub6.
        serving_rsrp_dbm: same shape; the RSRP a cell gives when it serves the point (steered
            beam on a steered band, else the same array object as ``rsrp_dbm``).
        serving_cell: (2, n_x, n_y, n_h) int16, argmax of ``serving_rsrp_dbm`` (association).
        los: (n_x, n_y, n_h, D) bool.
        build_seconds: wall time of the build that produced the arrays.
    """

    key: str
    scenario: Scenario
    axes_m: tuple[NDArray, NDArray, NDArray]
    rsrp_dbm: NDArray
    serving_rsrp_dbm: NDArray
    serving_cell: NDArray
    los: NDArray
    build_seconds: float
    cache_dir: str | None = field(default=None, compare=False)

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.rsrp_dbm.shape[1:4]  # type: ignore[return-value]

    @property
    def n_cells(self) -> int:
        return self.rsrp_dbm.shape[-1]

    @functools.cached_property
    def rsrp_mw(self) -> NDArray:
        """Linear mean RSRP (mW), float64, computed once per map and shared."""
        out = db_to_linear(self.rsrp_dbm)
        out.setflags(write=False)
        return out

    @functools.cached_property
    def serving_rsrp_mw(self) -> NDArray:
        if self.serving_rsrp_dbm is self.rsrp_dbm:
            return self.rsrp_mw
        out = db_to_linear(self.serving_rsrp_dbm)
        out.setflags(write=False)
        return out

    def point_powers(self, mask: NDArray) -> tuple[NDArray, NDArray]:
        """Per lattice point and band, for the interference scope ``mask`` (C, C) bool
        (``scene.interference_mask``): every cell's mean RSRP masked to the interferers of
        the point's serving cell (N_BANDS, P, C) mW, and the serving cell's RSRP (N_BANDS, P)
        mW; P = flat lattice points. Read-only, computed once per map and mask and kept on the
        map (so they live and die with it: every simulator of the map shares them)."""
        return self._point_views(mask)[1:]

    def point_record(self, mask: NDArray) -> NDArray:
        """:meth:`point_powers` as one read-only (P, N_BANDS, C + 1) array (its views): per
        point and band the C interferer powers, then the serving cell's RSRP, mW — one
        contiguous row per point, so a simulator step gathers both with one ``take``."""
        return self._point_views(mask)[0]

    def _point_views(self, mask: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        views = self.__dict__.setdefault("_point_powers", {})
        key = (mask.shape, mask.tobytes())
        if key not in views:
            n_points = int(np.prod(self.shape))
            serving = self.serving_cell.reshape(N_BANDS, n_points).astype(np.intp)
            rsrp = self.rsrp_mw.reshape(N_BANDS, n_points, -1)
            n_cells = rsrp.shape[-1]
            record = np.empty((n_points, N_BANDS, n_cells + 1))
            np.multiply(rsrp, mask[serving], out=record[..., :n_cells].transpose(1, 0, 2))
            record[..., n_cells] = np.take_along_axis(
                self.serving_rsrp_mw.reshape(N_BANDS, n_points, -1), serving[..., None], -1
            )[..., 0].T
            record.setflags(write=False)
            views[key] = (record, record[..., :n_cells].transpose(1, 0, 2),
                          record[..., n_cells].T)
        return views[key]

    def index_of(self, points_m: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
        """Lattice indices (ix, iy, ih) of positions that must lie on the lattice."""
        pts = np.asarray(points_m, dtype=float)
        area = self.scenario.area
        idx = (pts - np.array([0.0, 0.0, area.h_min_m])) / area.step_m
        rounded = np.rint(idx)
        limits = np.array(self.shape) - 1
        if np.any(np.abs(idx - rounded) > 1e-6) or np.any(rounded < 0) or np.any(
            rounded > limits
        ):
            raise ValueError(f"positions are not lattice points of the scenario area: {pts}")
        ix, iy, ih = np.moveaxis(rounded.astype(np.intp), -1, 0)
        return ix, iy, ih

    def __reduce__(self):
        return (_restore, (self.scenario.to_json(indent=None), self.cache_dir))


def _restore(scenario_json: str, cache_dir: str | None) -> RadioMap:
    return get_radio_map(Scenario.from_json(scenario_json), cache_dir=cache_dir)


# --------------------------------------------------------------------------- build


def build_radio_map(scenario: Scenario, progress: bool = False) -> RadioMap:
    """Compute the radio map of ``scenario`` (no cache). Vectorised per height level."""
    start = time.perf_counter()
    xs, ys, hs = lattice_axes_m(scenario)
    scene = scene_of(scenario)
    du, az = scene.du_xyz, scene.sector_az_deg
    n_x, n_y, n_h = len(xs), len(ys), len(hs)
    n_dus, n_cells = scenario.network.n_dus, scenario.network.n_cells
    channel = scenario.channel
    city = scene.city if channel.los_model == "buildings" else None
    steered = [band.beam == "steered" for band in scenario.bands]

    rsrp = np.empty((N_BANDS, n_x, n_y, n_h, n_cells), dtype=np.float32)
    serving_rsrp = np.empty_like(rsrp) if any(steered) else rsrp
    los = np.empty((n_x, n_y, n_h, n_dus), dtype=bool)
    shadow_rngs = [named_rng(scenario.seed, "shadowing", str(b)) for b in range(N_BANDS)]
    los_rng = named_rng(scenario.seed, "statistical_los")

    levels = range(n_h)
    if progress:
        # Lazy: only a progress bar needs tqdm, and tqdm.auto probes for a notebook on import.
        from tqdm.auto import tqdm

        levels = tqdm(levels, desc="radio map", unit="height")
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    for ih in levels:
        points = np.stack([gx, gy, np.full_like(gx, hs[ih])], axis=-1)  # (n_x, n_y, 3)
        if channel.los_model == "statistical":
            d2d = np.hypot(points[..., None, 0] - du[:, 0], points[..., None, 1] - du[:, 1])
            p_los = uma_av_los_probability(d2d, hs[ih])
            los_h = los_rng.random(p_los.shape) < p_los
        else:
            los_h = scenario_los(scenario, points, city)
        los[:, :, ih] = los_h
        for b, band in enumerate(scenario.bands):
            shadow = None
            if channel.shadowing:
                sigma = shadowing_sigma_db(band.pathloss_model, hs[ih], los_h)
                shadow = sigma * shadow_rngs[b].standard_normal(los_h.shape)
            fixed = band_mean_rsrp_dbm(band, du, az, points, los_h, shadowing_db=shadow)
            rsrp[b, :, :, ih] = fixed
            if any(steered):
                serving_rsrp[b, :, :, ih] = (
                    band_mean_rsrp_dbm(
                        band, du, az, points, los_h, steered=True, shadowing_db=shadow
                    )
                    if steered[b]
                    else fixed
                )
    serving_cell = np.argmax(serving_rsrp, axis=-1).astype(np.int16)
    return _make_map(
        scenario, (xs, ys, hs), rsrp, serving_rsrp, serving_cell, los,
        time.perf_counter() - start,
    )


def _make_map(scenario, axes, rsrp, serving_rsrp, serving_cell, los, seconds, cache_dir=None):
    for arr in (*axes, rsrp, serving_rsrp, serving_cell, los):
        arr.setflags(write=False)
    return RadioMap(
        key=radio_map_key(scenario), scenario=scenario, axes_m=tuple(axes), rsrp_dbm=rsrp,
        serving_rsrp_dbm=serving_rsrp, serving_cell=serving_cell, los=los,
        build_seconds=float(seconds), cache_dir=cache_dir,
    )


# --------------------------------------------------------------------------- cache

_MEMORY: collections.OrderedDict[str, RadioMap] = collections.OrderedDict()
_DEFAULT_MAX_MAPS = 4
_max_maps: int | None = None
_UNWRITABLE: set[str] = set()  # cache folders already reported as not writable
_CLEANED: set[str] = set()  # cache folders whose stale temporary files were removed
#: A temporary file of a process not running here is removed once it is this old (the cache may
#: be shared by machines, and a pid not running here may be writing on another machine).
_STALE_TEMP_AGE_S = 600.0


def clear_memory_cache() -> None:
    """Forget the radio maps shared in this process (disk files are kept)."""
    _MEMORY.clear()
    _UNWRITABLE.clear()


def max_maps() -> int:
    """How many radio maps this process keeps in memory: :func:`set_max_maps`, else
    ``$MULTIUAV_MAX_MAPS``, else 4."""
    if _max_maps is not None:
        return _max_maps
    text = os.environ.get("MULTIUAV_MAX_MAPS")
    if not text:
        return _DEFAULT_MAX_MAPS
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise ValueError(f"MULTIUAV_MAX_MAPS must be an integer >= 1, got {text!r}")
    return value


def set_max_maps(n: int | None) -> None:
    """Keep at most ``n`` radio maps in memory (None: back to ``$MULTIUAV_MAX_MAPS`` / 4)."""
    global _max_maps
    if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
        raise ValueError(f"max_maps must be an integer >= 1 or None, got {n!r}")
    _max_maps = n
    _evict()


def _evict() -> None:
    limit = max_maps()
    while len(_MEMORY) > limit:
        _MEMORY.popitem(last=False)


def cache_path(scenario: Scenario, cache_dir: str | os.PathLike | None = None) -> Path:
    directory = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    return directory / f"radiomap-v{RADIO_MAP_FORMAT_VERSION}-{radio_map_key(scenario)[:24]}.npz"


def get_radio_map(
    scenario: Scenario,
    cache_dir: str | os.PathLike | None = None,
    *,
    use_disk: bool = True,
    progress: bool = False,
) -> RadioMap:
    """The radio map of ``scenario``: from this process, else from disk, else built and saved."""
    key = radio_map_key(scenario)
    if key in _MEMORY:
        _MEMORY.move_to_end(key)
        return _MEMORY[key]
    cache_dir_str = None if cache_dir is None else str(cache_dir)
    path = cache_path(scenario, cache_dir)
    if use_disk and str(path.parent) not in _CLEANED:
        _CLEANED.add(str(path.parent))
        remove_stale_temps(path.parent, min_age_s=_STALE_TEMP_AGE_S)
    radio_map = None
    if use_disk and path.exists() and not path.is_dir():
        try:
            radio_map = _load(path, scenario, key, cache_dir_str)
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
            warnings.warn(
                f"radio map cache file {str(path)!r} is unusable ({exc}); rebuilding it",
                RadioMapCacheWarning,
                stacklevel=2,
            )
    if radio_map is None:
        built = build_radio_map(scenario, progress=progress)
        radio_map = dataclasses.replace(built, cache_dir=cache_dir_str)
        if use_disk:
            _save_or_warn(path, radio_map)
    _MEMORY[key] = radio_map
    _evict()
    return radio_map


def _save_or_warn(path: Path, radio_map: RadioMap) -> None:
    """Save into the cache; if it cannot be written, warn once per folder and go on."""
    folder = str(path.parent)
    if folder in _UNWRITABLE:
        return
    try:
        if path.is_dir():
            raise IsADirectoryError(f"{path} is a directory")
        _save_atomic(path, radio_map)
    except OSError as exc:
        _UNWRITABLE.add(folder)
        warnings.warn(
            f"radio map cache {folder!r} cannot be written ({exc}); using the map from memory "
            "(it is rebuilt in every new process: set MULTIUAV_CACHE_DIR to a writable folder)",
            RadioMapCacheWarning, stacklevel=3,
        )


def _save_atomic(path: Path, radio_map: RadioMap) -> None:
    meta = {
        "format_version": RADIO_MAP_FORMAT_VERSION,
        "key": radio_map.key,
        "build_seconds": radio_map.build_seconds,
        "fields": radio_map_key_fields(radio_map.scenario),
    }
    arrays = {
        "rsrp_dbm": radio_map.rsrp_dbm,
        "serving_cell": radio_map.serving_cell,
        "los": radio_map.los,
    }
    if radio_map.serving_rsrp_dbm is not radio_map.rsrp_dbm:
        arrays["serving_rsrp_dbm"] = radio_map.serving_rsrp_dbm
    save_npz(path, arrays, meta)


def _load(path: Path, scenario: Scenario, key: str, cache_dir: str | None) -> RadioMap:
    meta, data = load_npz(path)
    if meta.get("format_version") != RADIO_MAP_FORMAT_VERSION:
        raise ValueError(
            f"format version {meta.get('format_version')} != {RADIO_MAP_FORMAT_VERSION}"
        )
    if meta.get("key") != key:
        raise ValueError("the file's key does not match the scenario")
    rsrp = data["rsrp_dbm"]
    serving_rsrp = data.get("serving_rsrp_dbm", rsrp)
    serving_cell = data["serving_cell"]
    los = data["los"]
    axes = lattice_axes_m(scenario)
    n_cells, n_dus = scenario.network.n_cells, scenario.network.n_dus
    shape = tuple(len(a) for a in axes)
    expected = {
        "rsrp_dbm": (rsrp, (N_BANDS, *shape, n_cells), np.float32),
        "serving_rsrp_dbm": (serving_rsrp, (N_BANDS, *shape, n_cells), np.float32),
        "serving_cell": (serving_cell, (N_BANDS, *shape), np.int16),
        "los": (los, (*shape, n_dus), np.bool_),
    }
    for name, (arr, want_shape, want_dtype) in expected.items():
        if arr.shape != want_shape or arr.dtype != want_dtype:
            raise ValueError(f"array {name} has shape {arr.shape} dtype {arr.dtype}, "
                             f"expected {want_shape} {np.dtype(want_dtype)}")
    if not np.all(np.isfinite(rsrp)):
        raise ValueError("array rsrp_dbm has non-finite values")
    if serving_cell.size and (serving_cell.min() < 0 or serving_cell.max() >= n_cells):
        raise ValueError(f"array serving_cell holds cells {int(serving_cell.min())}.."
                         f"{int(serving_cell.max())}, outside 0..{n_cells - 1}")
    return _make_map(scenario, axes, rsrp, serving_rsrp, serving_cell, los,
                     meta.get("build_seconds", float("nan")), cache_dir)
