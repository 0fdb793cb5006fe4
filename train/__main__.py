"""``python -m train``: train parameter-shared Double DQN on a multiuav scenario.

    python -m train --config paper_smart_T3            # a config of train/configs/
    python -m train --config tiny_smart --set total_timesteps=50000 --name quick
    python -m train --config paper_smart_T3 --resume   # continue an interrupted run
    python -m train --list                             # every shipped config, by learner

Ctrl-C finishes the current rollout, writes a checkpoint and prints the command that resumes
it (a second Ctrl-C stops at once; the last checkpoint is kept). Exit status: 0 done, 2 bad
input or a refused resume, 130 interrupted.
"""

from __future__ import annotations

import argparse
import shlex
import sys

from multiuav.extras import missing_extra_message
from multiuav.fileio import LockedError, cli_errors
from train.checkpoint import RunDir
from train.config import CONFIG_DIR, TrainConfig, add_run_arguments, parse_set
from train.rundir import run_directory, summary

#: The model-based learners' config folders (train/configs/<kind>/): what each trains, and its
#: command.
LEARNERS = {"dyna": ("the model-based learner, one UAV", "python -m train.dyna"),
            "cu": ("the CU learner, N UAVs", "python -m train.cu")}


@cli_errors
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m train", description=__doc__.split("\n")[0])
    add_run_arguments(parser, "paper_smart_T3", "a JSON file or the name of one in train/configs/",
                      "override a config field (JSON value), e.g. seed=3")
    parser.add_argument("--resume", action="store_true", help="continue the run in its folder")
    parser.add_argument("--force", action="store_true",
                        help="with --resume: continue even if the config, scenario or package "
                             "version changed since the run started (the saved model keeps its "
                             "hyperparameters; total_timesteps and evaluation settings apply)")
    parser.add_argument("--list", action="store_true", help="list the shipped configs")
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv:  # a 200 000-step paper run is not what a bare command should start
        parser.print_help(sys.stderr)
        print("\nerror: name a config: python -m train --config NAME (python -m train --list "
              "shows them; tiny_smart trains in a few minutes)", file=sys.stderr)
        return 2
    args = parser.parse_args(argv)
    if args.list:
        print("the paper's Double DQN (python -m train --config NAME):")
        for path in sorted(CONFIG_DIR.glob("*.json")):
            print(f"  {path.stem}")
        for kind, (what, command) in LEARNERS.items():
            print(f"{what} ({command} --config {kind}/NAME):")
            for path in sorted((CONFIG_DIR / kind).glob("*.json")):
                print(f"  {kind}/{path.stem}")
        return 0
    message = missing_extra_message("train", "python -m train")
    if message is not None:
        print(f"error: {message}", file=sys.stderr)
        return 2
    resume_command = shlex.join(["python", "-m", "train", *argv,
                                 *([] if args.resume else ["--resume"])])
    config = None
    try:
        config = TrainConfig.from_file(args.config)
        changes = parse_set(args.set)
        if args.name:
            changes["name"] = args.name
        if changes:
            config = config.replace(**changes)
        # torch and SB3 are the train extra: --list and --help work without it
        from train.run import TrainingInterrupted, train

        try:
            run_dir = train(config, runs_dir=args.runs_dir, resume=args.resume,
                            progress=not args.no_progress, force=args.force, handle_sigint=True)
        except LockedError as exc:
            raise ValueError(str(exc)) from None
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except TrainingInterrupted as exc:
        print(f"interrupted at step {exc.step}; checkpoint written in {exc.run_dir}.\n"
              f"resume with: {resume_command}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        run_dir = run_directory(args.runs_dir, config.name) if config is not None else None
        if run_dir is not None and RunDir(run_dir).latest(clean=False) is not None:
            print(f"\ninterrupted; the run keeps its last complete checkpoint.\n"
                  f"resume with: {resume_command}", file=sys.stderr)
        else:
            print("\ninterrupted before the first checkpoint: nothing of this run was saved",
                  file=sys.stderr)
        return 130
    print(summary(run_dir))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
