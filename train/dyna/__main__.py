"""``python -m train.dyna``: one run of the model-based learner (train/dyna/loop.py)."""

from __future__ import annotations

from train.config import learner_main
from train.dyna.config import DynaConfig
from train.dyna.loop import train_dyna

DESCRIPTION = "Dyna Double DQN with a learned radio map (SNARM's idea) for one UAV."


def main(argv: list[str] | None = None) -> int:
    return learner_main(argv, "python -m train.dyna", DESCRIPTION, "dyna/paper_smart_T3",
                        DynaConfig, train_dyna)


if __name__ == "__main__":
    raise SystemExit(main())
