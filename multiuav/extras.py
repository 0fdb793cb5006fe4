"""Optional dependencies ("extras" of the ``multiuav`` distribution) and the error naming them.

The wheel needs only numpy, gymnasium, pettingzoo, matplotlib and tqdm. Training (``train/``)
needs the ``train`` extra (torch, stable-baselines3, supersuit, tensorboard, scipy), the evaluation
drivers (``eval/``) also ``eval`` (pandas), the Ray grid backend ``ray``, the integrations
of :mod:`multiuav.integrations` ``torchrl``, ``benchmarl`` and ``rllib`` (RLlib proper:
``ray[rllib]``; ``tree`` is its dm-tree). A missing extra gives one line that names it
instead of a bare ``ModuleNotFoundError``.
"""

from __future__ import annotations

import importlib.util

__all__ = ["EXTRAS", "MissingExtraError", "missing_extra_message", "require_extra"]

#: Extra name -> the import names it provides (what pyproject's optional-dependencies install).
EXTRAS: dict[str, tuple[str, ...]] = {
    "train": ("torch", "stable_baselines3", "supersuit", "scipy"),
    "eval": ("pandas",),
    "ray": ("ray",),
    "torchrl": ("torchrl", "tensordict"),
    "benchmarl": ("benchmarl", "torchrl", "tensordict"),
    "rllib": ("ray", "tree"),
}


class MissingExtraError(ImportError):
    """An optional dependency is not installed; the message names the extra to install."""


def missing_extra_message(extra: str, what: str) -> str | None:
    """None when every module of ``extra`` imports, else the one-line message for ``what``."""
    if extra not in EXTRAS:
        raise ValueError(f"unknown extra {extra!r}; known: {sorted(EXTRAS)}")
    missing = [m for m in EXTRAS[extra] if importlib.util.find_spec(m) is None]
    if not missing:
        return None
    return (f"{what} needs {', '.join(missing)} (not installed): install the {extra} extra: "
            f"pip install -e '.[{extra}]' (from the repository root; add -c constraints.txt "
            f"for the pinned versions)")


def require_extra(extra: str, what: str) -> None:
    """Raise :class:`MissingExtraError` naming ``extra`` when one of its modules is missing.

    >>> require_extra("train", "training")  # installed here: no error
    """
    message = missing_extra_message(extra, what)
    if message is not None:
        raise MissingExtraError(message)
