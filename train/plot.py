"""Learning curves of one or more runs from their ``eval.csv``.

    python -m train.plot runs/paper_smart_T3 runs/paper_blind_T3 --out curves.png
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path


def read_eval(run_dir: str | Path) -> dict[str, list[float]]:
    path = Path(run_dir) / "eval.csv"
    if not path.is_file():
        raise ValueError(f"no eval.csv in {run_dir}")
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    return {key: [float(r[key]) for r in rows] for key in rows[0]} if rows else {}


def plot_learning_curves(runs: dict[str, dict[str, list[float]]]):
    """Greedy arrival rate and % radio failures against training slot-steps, one line a run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_arr, ax_fail) = plt.subplots(1, 2, figsize=(11, 4))
    for name, data in runs.items():
        steps = [s / 1e3 for s in data.get("timesteps", [])]
        ax_arr.plot(steps, data.get("arrival_rate", []), marker="o", label=name)
        ax_fail.plot(steps, data.get("failure_pct", []), marker="o", label=name)
    ax_arr.set(title="greedy arrival rate (evaluation seeds)", xlabel="training slot-steps (k)",
               ylabel="arrival rate", ylim=(-0.02, 1.02))
    ax_fail.set(title="radio failures, greedy", xlabel="training slot-steps (k)",
                ylabel="% of steps in radio failure")
    for ax in (ax_arr, ax_fail):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m train.plot", description=__doc__.split(
        "\n")[0])
    parser.add_argument("runs", nargs="+", help="run directories")
    parser.add_argument("--out", default="learning_curves.png")
    args = parser.parse_args(argv)
    try:
        runs = {Path(r).name: read_eval(r) for r in args.runs}
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    plot_learning_curves(runs).savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
