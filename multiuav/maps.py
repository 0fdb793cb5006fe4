"""Maps you can look at: the city and, per band, the best-cell mean SINR and the serving cell.

Usage::

    python -m multiuav.maps --scenario paper --height 100 --out results/maps

writes ``city.png`` (building heights, DUs, sector boresights), ``sinr_<band>_h<H>.png`` (mean
SINR of the serving cell, no fading, MODEL §7) and ``serving_<band>_h<H>.png`` (which cell
serves each point) plus ``los_h<H>.png`` (how many DUs are in LoS), and ``summary.json`` with
the numbers behind them.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from multiuav.config import BAND_NAMES, Scenario, merge_overrides
from multiuav.fileio import atomic_write_text, cli_errors, save_figure
from multiuav.physics.channel import noise_power_dbm
from multiuav.physics.linkbudget import db_to_linear, linear_to_db
from multiuav.physics.radiomap import RadioMap, get_radio_map
from multiuav.physics.scene import scene_of
from multiuav.scenarios import get_scenario, list_scenarios

__all__ = ["mean_sinr_db", "plot_city", "plot_serving_cell", "plot_sinr", "write_maps"]

BAND_LABELS = {"sub6": "sub-6 GHz (2 GHz)", "mmwave": "mmWave (28 GHz)"}


def mean_sinr_db(radio_map: RadioMap, scenario: Scenario, band: int, h_index: int) -> NDArray:
    """(n_x, n_y) SINR of the serving cell without fading, one UAV (MODEL §7), dB."""
    rsrp = radio_map.rsrp_mw[band][:, :, h_index]  # (n_x, n_y, C)
    serving = radio_map.serving_cell[band][:, :, h_index].astype(np.intp)
    signal = np.take_along_axis(radio_map.serving_rsrp_mw[band][:, :, h_index],
                                serving[..., None], -1)[..., 0]
    interference = np.sum(rsrp * scene_of(scenario).interference_mask[serving], axis=-1)
    cfg = scenario.bands[band]
    noise = db_to_linear(noise_power_dbm(cfg.bandwidth_hz, cfg.noise_figure_db))
    return linear_to_db(signal / (noise + interference))


def _height_index(scenario: Scenario, height_m: float) -> int:
    area = scenario.area
    idx = (height_m - area.h_min_m) / area.step_m
    if not (0 <= idx <= area.shape[2] - 1) or abs(idx - round(idx)) > 1e-9:
        valid = [area.h_min_m + i * area.step_m for i in range(area.shape[2])]
        raise ValueError(f"--height {height_m} is not a lattice height; choose one of {valid}")
    return round(idx)


def _draw_dus(ax, scenario: Scenario, color: str = "white") -> None:
    scene = scene_of(scenario)
    du = scene.du_xyz
    az = np.radians(scene.sector_az_deg)
    arrow = 0.06 * max(scenario.area.x_max_m, scenario.area.y_max_m)
    for d in range(len(du)):
        ax.plot(du[d, 0], du[d, 1], marker="^", color="red", markersize=9,
                markeredgecolor="black", linestyle="none", label="DU" if d == 0 else None)
        for a in az[d]:
            ax.annotate("", xy=(du[d, 0] + arrow * np.cos(a), du[d, 1] + arrow * np.sin(a)),
                        xytext=(du[d, 0], du[d, 1]),
                        arrowprops={"arrowstyle": "->", "color": color, "lw": 1.2})


def _extent(scenario: Scenario) -> list[float]:
    return [0.0, scenario.area.x_max_m, 0.0, scenario.area.y_max_m]


def plot_city(scenario: Scenario, city=None):
    """Top view of building heights with the DUs and their sector boresights."""
    import matplotlib.pyplot as plt

    city = scene_of(scenario).city if city is None else city
    res = 2.0
    xs = np.arange(0.0, scenario.area.x_max_m + res, res)
    ys = np.arange(0.0, scenario.area.y_max_m + res, res)
    gx, gy = np.meshgrid(xs, ys, indexing="xy")
    heights = city.height_at(gx, gy)
    fig, ax = plt.subplots(figsize=(7, 6))
    im = ax.imshow(heights, origin="lower", extent=_extent(scenario), cmap="viridis",
                   vmin=0.0, vmax=max(scenario.city.max_height_m, 1.0))
    fig.colorbar(im, ax=ax, label="building height (m)")
    _draw_dus(ax, scenario)
    ax.set_title(f"{scenario.name}: {city.n_buildings} buildings "
                 f"(max {city.max_height_m:.1f} m), DUs and sector boresights", fontsize=10)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right")
    return fig


def plot_sinr(scenario: Scenario, sinr_db: NDArray, band: str, height_m: float):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 6))
    im = ax.imshow(sinr_db.T, origin="lower", extent=_extent(scenario), cmap="turbo",
                   vmin=-15, vmax=max(25.0, float(np.nanpercentile(sinr_db, 99))))
    fig.colorbar(im, ax=ax, label="mean SINR of the serving cell (dB)")
    _draw_dus(ax, scenario, color="black")
    ax.set_title(f"{BAND_LABELS[band]}: best-cell mean SINR at h = {height_m:g} m (no fading)",
                 fontsize=10)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right")
    return fig


def plot_serving_cell(scenario: Scenario, serving: NDArray, band: str, height_m: float):
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    n_cells = scenario.network.n_cells
    n_sec = scenario.network.n_sectors
    cmap = ListedColormap(plt.get_cmap("tab20", max(n_cells, 2))(np.arange(n_cells)))
    fig, ax = plt.subplots(figsize=(7, 6))
    im = ax.imshow(serving.T, origin="lower", extent=_extent(scenario), cmap=cmap,
                   vmin=-0.5, vmax=n_cells - 0.5, interpolation="nearest")
    bar = fig.colorbar(im, ax=ax, ticks=np.arange(n_cells))
    bar.ax.set_yticklabels([f"DU{k // n_sec}/s{k % n_sec}" for k in range(n_cells)])
    bar.set_label("serving cell (DU / sector)")
    _draw_dus(ax, scenario, color="black")
    ax.set_title(f"{BAND_LABELS[band]}: serving cell at h = {height_m:g} m", fontsize=10)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right")
    return fig


def plot_los_count(scenario: Scenario, los: NDArray, height_m: float):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 6))
    n_dus = los.shape[-1]
    im = ax.imshow(los.sum(axis=-1).T, origin="lower", extent=_extent(scenario),
                   cmap="magma", vmin=0, vmax=n_dus, interpolation="nearest")
    fig.colorbar(im, ax=ax, ticks=np.arange(n_dus + 1), label="DUs in line of sight")
    _draw_dus(ax, scenario, color="white")
    ax.set_title(f"line of sight to the DUs at h = {height_m:g} m")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right")
    return fig


def write_maps(scenario: Scenario, height_m: float, out_dir: str | os.PathLike,
               progress: bool = True) -> dict:
    """Write every map PNG and ``summary.json`` into ``out_dir``; return the summary."""
    import matplotlib

    matplotlib.use("Agg")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    h_index = _height_index(scenario, height_m)
    t0 = time.perf_counter()
    radio_map = get_radio_map(scenario, progress=progress)
    load_s = time.perf_counter() - t0
    city = scene_of(scenario).city
    written = ["city.png"]
    save_figure(plot_city(scenario, city), out / "city.png")
    los = radio_map.los[:, :, h_index]
    save_figure(plot_los_count(scenario, los, height_m), out / f"los_h{height_m:g}.png")
    written.append(f"los_h{height_m:g}.png")
    summary: dict = {
        "scenario": scenario.name, "height_m": height_m, "radio_map_key": radio_map.key,
        "radio_map_seconds": round(load_s, 3), "n_buildings": city.n_buildings,
        "los_fraction": float(los.mean()), "bands": {},
    }
    for b, band in enumerate(BAND_NAMES):
        sinr = mean_sinr_db(radio_map, scenario, b, h_index)
        serving = radio_map.serving_cell[b][:, :, h_index]
        save_figure(plot_sinr(scenario, sinr, band, height_m),
                            out / f"sinr_{band}_h{height_m:g}.png")
        save_figure(plot_serving_cell(scenario, serving, band, height_m),
                            out / f"serving_{band}_h{height_m:g}.png")
        written += [f"sinr_{band}_h{height_m:g}.png", f"serving_{band}_h{height_m:g}.png"]
        summary["bands"][band] = {
            "sinr_db_percentiles_5_50_95": [round(float(v), 2) for v in
                                            np.percentile(sinr, [5, 50, 95])],
            "share_below_0db": round(float((sinr < 0).mean()), 4),
        }
    summary["files"] = written
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1))
    return summary


@cli_errors
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m multiuav.maps", description=__doc__.split("Usage::")[0].strip(),
        epilog=__doc__.split("Usage::")[1].strip() + "\n\nThe radio map comes from the cache "
        "($MULTIUAV_CACHE_DIR, else ~/.cache/multiuav) or is built and cached (seconds).",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="paper",
                        help=f"scenario preset, one of {list_scenarios()} (default %(default)s)")
    parser.add_argument("--height", type=float, default=100.0,
                        help="UAV height of the maps in m, one of the scenario's lattice heights "
                             "(paper: 60, 70, ..., 120; default %(default)s)")
    parser.add_argument("--out", default="results/maps",
                        help="output directory (default %(default)s)")
    parser.add_argument("--set", action="append", default=[], metavar="JSON",
                        help='nested scenario overrides as JSON, repeatable and merged in order, '
                             'e.g. \'{"city": {"kind": "none"}}\' or \'{"bands": {"mmwave": '
                             '{"beam": "steered"}}}\'')
    args = parser.parse_args(argv)
    overrides: dict = {}
    for text in args.set:
        overrides = merge_overrides(overrides, json.loads(text))
    try:
        scenario = get_scenario(args.scenario, overrides)
        summary = write_maps(scenario, args.height, args.out)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {len(summary['files'])} maps to {args.out} "
          f"(radio map ready in {summary['radio_map_seconds']} s)")
    for band, info in summary["bands"].items():
        p5, p50, p95 = info["sinr_db_percentiles_5_50_95"]
        print(f"  {band:6s} mean SINR at {args.height:g} m: median {p50} dB "
              f"(5-95 %: {p5} .. {p95} dB), {100 * info['share_below_0db']:.1f} % below 0 dB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
