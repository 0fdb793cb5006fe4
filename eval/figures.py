"""The paper's figures, each one pure function from records to a matplotlib Figure.

Inputs are the dicts (or dataclasses) of :mod:`multiuav.evaluation` and estimates of
:mod:`eval.metrics`; nothing here runs a simulation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")

import itertools

import matplotlib.pyplot as plt
import numpy as np

from eval.metrics import Estimate

__all__ = ["fig1a_rates_along_trajectory", "fig1b_single_band_failures",
           "fig2a_failures_by_method", "fig2b_switch_cdf", "fig_trajectories"]

BAND_COLOURS = {"sub6": "tab:blue", "mmwave": "tab:orange"}
BAND_LABELS = {"sub6": "sub-6 GHz (2 GHz)", "mmwave": "mmWave (28 GHz)"}


def _values_and_errors(estimates: Sequence[Estimate]) -> tuple[np.ndarray, np.ndarray]:
    """Point values and the (2, n) asymmetric error bars of their confidence intervals."""
    y = np.array([e.value for e in estimates])
    below = [e.value - e.low for e in estimates]
    above = [e.high - e.value for e in estimates]
    return y, np.array([below, above])


def _finish(fig, ax, title: str, xlabel: str, ylabel: str, **grid):
    """The common frame of every 2-D figure: title, axis labels, light grid, and the legend
    outside the axes (right of them), so that it never covers data."""
    ax.set(title=title, xlabel=xlabel, ylabel=ylabel)
    ax.grid(alpha=0.3, **grid)
    fig.set_layout_engine("constrained")
    fig.legend(*ax.get_legend_handles_labels(), loc="outside right upper", fontsize=8)
    return fig


def _rows(records) -> list[dict]:
    return [r if isinstance(r, dict) else r.as_dict() for r in records]


def fig1a_rates_along_trajectory(steps: Sequence, thresholds_bps: Mapping[str, float],
                                 title: str = "Fig. 1a: rate of both bands along one trajectory"):
    """Both bands' instantaneous rate at each step of one agent's trajectory, with thresholds."""
    rows = _rows(steps)
    t = [r["t"] for r in rows]
    fig, ax = plt.subplots(figsize=(9.5, 4))
    for band in ("sub6", "mmwave"):
        rate = np.array([r[f"rate_{band}_bps"] for r in rows]) / 1e6
        ax.semilogy(t, np.maximum(rate, 1e-4), color=BAND_COLOURS[band], label=BAND_LABELS[band])
        ax.axhline(thresholds_bps[band] / 1e6, color=BAND_COLOURS[band], ls="--", lw=1,
                   label=f"threshold {BAND_LABELS[band].split()[0]}")
    return _finish(fig, ax, title, "trajectory step", "rate (Mbit/s)", which="both")


def fig1b_single_band_failures(table: Mapping[str, Mapping[str, Estimate]]):
    """% radio failures with one band only, per threshold; ``table[band][threshold]``."""
    fig, ax = plt.subplots(figsize=(7.5, 4))
    for band, per_threshold in table.items():
        names = list(per_threshold)
        y, err = _values_and_errors([per_threshold[n] for n in names])
        ax.errorbar(names, y, yerr=err, marker="o", capsize=4, color=BAND_COLOURS[band],
                    label=f"{BAND_LABELS[band]} only")
    return _finish(fig, ax, "Fig. 1b: radio failures without band switching", "rate threshold",
                   "% of steps in radio failure")


def fig2a_failures_by_method(table: Mapping[str, Mapping[str, Estimate]]):
    """Grouped bars with 95 % CIs: ``table[method][threshold]`` = % radio failures."""
    methods = list(table)
    thresholds = list(next(iter(table.values())))
    width = 0.8 / max(len(methods), 1)
    fig, ax = plt.subplots(figsize=(10, 4.2))
    x = np.arange(len(thresholds))
    for i, method in enumerate(methods):
        y, err = _values_and_errors([table[method][t] for t in thresholds])
        ax.bar(x + (i - (len(methods) - 1) / 2) * width, y, width, yerr=err, capsize=3,
               label=method)
    ax.set_xticks(x, thresholds)
    return _finish(fig, ax, "Fig. 2a: radio failures by band-switch method", "rate threshold",
                   "% of steps in radio failure", axis="y")


def fig2b_switch_cdf(records: Sequence, group_by: Sequence[str] = ("policy", "threshold")):
    """Empirical CDF of band switches per episode, one curve per (method, threshold)."""
    rows = _rows(records)
    groups: dict[tuple, list[int]] = {}
    for r in rows:
        groups.setdefault(tuple(r[g] for g in group_by), []).append(r["switches"])
    fig, ax = plt.subplots(figsize=(7.5, 4))
    for key, values in sorted(groups.items()):
        v = np.sort(values)
        ax.step(v, np.arange(1, len(v) + 1) / len(v), where="post", label=" ".join(map(str, key)))
    return _finish(fig, ax, "Fig. 2b: CDF of band switches per episode",
                   "band switches per episode", "fraction of episodes")


def fig_trajectories(steps: Sequence, city_heights=None, extent=None,
                     title: str = "trajectories coloured by band"):
    """One column per policy: the top view of its trajectories over the city, cropped to the
    region flown (the same crop for every column), and below it the flight height along each
    trajectory. Colour = band, red x = radio failure, o = first step, * = last step; buildings
    are grey (darker = taller). One legend for the figure, outside the axes."""
    from matplotlib.patches import Patch

    rows = _rows(steps)
    policies = sorted({r["policy"] for r in rows})
    xs = [r["x_m"] for r in rows]
    ys = [r["y_m"] for r in rows]
    pad = max(max(xs) - min(xs), max(ys) - min(ys), 50.0) * 0.08
    x_lim = (min(xs) - pad, max(xs) + pad)
    y_lim = (min(ys) - pad, max(ys) + pad)
    aspect = (y_lim[1] - y_lim[0]) / (x_lim[1] - x_lim[0])
    hs = [r["h_m"] for r in rows]
    h_lim = (min(hs) - 5.0, max(hs) + 5.0)  # one height scale for every column
    width = 3.6 * len(policies) + 2.6  # + the legend column
    fig, axes = plt.subplots(2, len(policies), squeeze=False, layout="constrained",
                             figsize=(width, 3.4 * min(max(aspect, 0.5), 1.6) + 2.2),
                             gridspec_kw={"height_ratios": [3, 1]})
    tallest = None
    for col, name in enumerate(policies):
        top, side = axes[0, col], axes[1, col]
        if city_heights is not None:
            heights = np.asarray(city_heights, dtype=float)
            tallest = float(np.nanmax(heights)) if heights.size else 0.0
            shown = np.where(heights > 0, heights, np.nan)  # streets stay white
            top.imshow(shown, origin="lower", extent=extent, cmap="Greys", alpha=0.75,
                       vmin=0.0, vmax=max(tallest, 1.0) * 1.15, interpolation="nearest")
        episodes: dict[tuple, list[dict]] = {}
        for r in rows:
            if r["policy"] == name:
                episodes.setdefault((r["episode_seed"], r["agent"]), []).append(r)
        for path in episodes.values():
            for a, b in itertools.pairwise(path):
                colour = BAND_COLOURS[b["band"]]
                top.plot([a["x_m"], b["x_m"]], [a["y_m"], b["y_m"]], color=colour, lw=1.5)
                side.plot([a["t"], b["t"]], [a["h_m"], b["h_m"]], color=colour, lw=1.5)
            fails = [p for p in path if p["failure"]]
            top.plot([p["x_m"] for p in fails], [p["y_m"] for p in fails], "x", color="crimson",
                     ms=4)
            side.plot([p["t"] for p in fails], [p["h_m"] for p in fails], "x", color="crimson",
                      ms=4)
            top.plot(path[0]["x_m"], path[0]["y_m"], "o", color="black", ms=5, mfc="none")
            top.plot(path[-1]["x_m"], path[-1]["y_m"], "*", color="black", ms=8)
        top.set_xlim(*x_lim)
        top.set_ylim(*y_lim)
        top.set_aspect("equal")
        top.set(title=f"{name}: {title} (top view)", xlabel="x (m)", ylabel="y (m)")
        side.set(title=f"{name}: flight height", xlabel="trajectory step", ylabel="h (m)",
                 ylim=h_lim)
        side.grid(alpha=0.3)
        top.title.set_fontsize(9)
        side.title.set_fontsize(9)
    handles = [plt.Line2D([], [], color=c, label=BAND_LABELS[b]) for b, c in BAND_COLOURS.items()]
    handles += [plt.Line2D([], [], ls="", marker="x", color="crimson", label="radio failure"),
                plt.Line2D([], [], ls="", marker="o", color="black", mfc="none",
                           label="first step"),
                plt.Line2D([], [], ls="", marker="*", color="black", ms=8, label="last step")]
    if tallest is not None:
        handles.append(Patch(facecolor="0.55", edgecolor="none",
                             alpha=0.75,
                             label=f"buildings (grey; darker = taller, up to {tallest:.0f} m)"))
    fig.legend(handles=handles, loc="outside right upper", fontsize=8)
    return fig
