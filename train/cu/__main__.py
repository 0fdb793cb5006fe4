"""``python -m train.cu``: one run of the CU learner (train/cu/loop.py)."""

from __future__ import annotations

from train.config import learner_main
from train.cu.config import CUConfig
from train.cu.loop import train_cu

DESCRIPTION = ("The CU learner: one parameter-shared Double DQN for N UAVs, trained on the "
               "CU's radio map.")


def main(argv: list[str] | None = None) -> int:
    return learner_main(argv, "python -m train.cu", DESCRIPTION, "cu/paper_smart_n4", CUConfig,
                        train_cu)


if __name__ == "__main__":
    raise SystemExit(main())
