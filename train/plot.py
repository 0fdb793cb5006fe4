"""Learning curves of one or more runs from their ``eval.csv``, with the exact optimum.

    python -m train.plot runs/paper_smart_T3 runs/dyna_paper_smart_T3 --out curves.png
    python -m train.plot runs/dyna_paper_smart_T3 --optimum 7.6          # % failures
    python -m train.plot runs/dyna_paper_smart_T3 --optimum-from paper/smart/T3

Panels: greedy arrival rate and % radio failures against training slot-steps, and % failures
against wall time (when the runs log ``wall_s``). The optimum is drawn as a horizontal line on
the failure panels: a number (``--optimum``), or ``--optimum-from SCENARIO/POLICY/THRESHOLD``,
which asks the exact solver (``python -m eval.optimum ... --json``, MODEL §14) for its
``failure_pct`` on the same evaluation seeds.

``arrival_holds(rows)`` is the no-collapse check: once the greedy arrival rate has reached the
level, it never falls below it again.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from multiuav.fileio import cli_errors
from train.checkpoint import read_eval_csv

__all__ = ["arrival_holds", "first_at_level", "optimum_failure_pct", "plot_learning_curves",
           "read_eval"]


def read_eval(run_dir: str | Path) -> dict[str, list[float]]:
    """The columns of a run's ``eval.csv`` (:func:`train.checkpoint.read_eval_csv`)."""
    path = Path(run_dir) / "eval.csv"
    if not path.is_file():
        raise ValueError(f"no eval.csv in {run_dir}")
    rows = read_eval_csv(path)
    return {key: [r[key] for r in rows] for key in rows[0]} if rows else {}


def first_at_level(arrival: list[float], level: float = 0.99) -> int | None:
    """The index of the first evaluation whose greedy arrival rate is ≥ ``level`` (None if
    none is)."""
    return next((i for i, a in enumerate(arrival) if a >= level), None)


def arrival_holds(data: dict[str, list[float]], level: float = 0.99) -> bool:
    """True when the greedy arrival rate, from its first evaluation ≥ ``level`` to the last,
    never falls below ``level`` (vacuously true when it never reaches it: check that too)."""
    arrival = data.get("arrival_rate", [])
    first = first_at_level(arrival, level)
    return first is None or all(a >= level for a in arrival[first:])


def optimum_failure_pct(spec: str, episodes: int = 200, seed_base: int = 2_000_000) -> float:
    """% failures of the exact optimum ``SCENARIO/POLICY/THRESHOLD`` from ``eval.optimum``."""
    try:
        scenario, policy, threshold = spec.split("/")
    except ValueError:
        raise ValueError(f"--optimum-from expects SCENARIO/POLICY/THRESHOLD, got "
                         f"{spec!r}") from None
    cmd = [sys.executable, "-m", "eval.optimum", "--scenario", scenario, "--policy", policy,
           "--threshold", threshold, "--episodes", str(episodes), "--json"]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise ValueError(f"eval.optimum failed ({' '.join(cmd[1:])}): "
                         f"{done.stderr.strip()[-500:]}")
    result = json.loads(done.stdout)
    if isinstance(result, list):
        result = result[0]
    if "failure_pct" not in result:
        raise ValueError(f"eval.optimum printed no failure_pct: {sorted(result)}")
    return float(result["failure_pct"])


def plot_learning_curves(runs: dict[str, dict[str, list[float]]], optimum: float | None = None,
                         optimum_label: str = "exact optimum"):
    """Greedy arrival rate and % radio failures against training slot-steps (and % failures
    against wall time when the runs have ``wall_s``), one line a run; ``optimum`` (% failures)
    as a horizontal line."""
    # matplotlib (heavy) for the figure only, with Agg chosen before pyplot loads
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with_wall = any("wall_s" in data for data in runs.values())
    fig, axes = plt.subplots(1, 3 if with_wall else 2, figsize=(16 if with_wall else 11, 4))
    ax_arr, ax_fail = axes[0], axes[1]
    for name, data in runs.items():
        steps = [s / 1e3 for s in data.get("timesteps", [])]
        ax_arr.plot(steps, data.get("arrival_rate", []), marker="o", label=name)
        ax_fail.plot(steps, data.get("failure_pct", []), marker="o", label=name)
        if with_wall and "wall_s" in data:
            axes[2].plot(data["wall_s"], data.get("failure_pct", []), marker="o", label=name)
    ax_arr.set(title="greedy arrival rate (evaluation seeds)", xlabel="training slot-steps (k)",
               ylabel="arrival rate", ylim=(-0.02, 1.02))
    ax_fail.set(title="radio failures, greedy", xlabel="training slot-steps (k)",
                ylabel="% of steps in radio failure")
    fail_axes = [ax_fail]
    if with_wall:
        axes[2].set(title="radio failures, greedy, against wall time", xlabel="wall time (s)",
                    ylabel="% of steps in radio failure")
        fail_axes.append(axes[2])
    if optimum is not None:
        for ax in fail_axes:
            ax.axhline(optimum, color="k", linestyle="--", label=f"{optimum_label} "
                       f"({optimum:.2f} %)")
            ax.axhline(1.25 * optimum, color="k", linestyle=":", label="1.25 × optimum")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


@cli_errors
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m train.plot", description=__doc__.split(
        "\n")[0])
    parser.add_argument("runs", nargs="+", help="run directories")
    parser.add_argument("--out", default="learning_curves.png")
    parser.add_argument("--optimum", type=float, help="%% failures of the optimum (a line)")
    parser.add_argument("--optimum-from", metavar="SCENARIO/POLICY/THRESHOLD",
                        help="take the optimum from the exact solver (eval.optimum)")
    args = parser.parse_args(argv)
    try:
        runs = {Path(r).name: read_eval(r) for r in args.runs}
        optimum = args.optimum
        if args.optimum_from:
            optimum = optimum_failure_pct(args.optimum_from)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    plot_learning_curves(runs, optimum).savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    for name, data in runs.items():
        if not arrival_holds(data):
            print(f"warning: {name}: greedy arrival fell below 0.99 after reaching it")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
