"""``python -m train.cu``: one run of the CU learner (train/cu/loop.py)."""

from __future__ import annotations

import argparse
import sys

from train.config import add_run_arguments, parse_set
from train.cu.config import CUConfig
from train.cu.loop import train_cu

DESCRIPTION = ("The CU learner: one parameter-shared Double DQN for N UAVs, trained on the "
               "CU's radio map.")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m train.cu", description=DESCRIPTION)
    add_run_arguments(parser, "cu/paper_smart_n4",
                      "a JSON file or the name of one in train/configs/ (cu/...)",
                      "override a field (JSON value); ddqn.FIELD=VALUE for the DDQN part")
    args = parser.parse_args(argv)
    try:
        config = CUConfig.from_file(args.config)
        changes = parse_set(args.set)
        ddqn = {k.removeprefix("ddqn."): v for k, v in changes.items() if k.startswith("ddqn.")}
        changes = {k: v for k, v in changes.items() if not k.startswith("ddqn.")}
        if args.name:
            changes["name"] = args.name
        config = config.replace(**changes, ddqn=ddqn)
        run_dir = train_cu(config, runs_dir=args.runs_dir, progress=not args.no_progress)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"run written to {run_dir}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
