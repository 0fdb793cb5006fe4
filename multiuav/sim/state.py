"""The simulator's state: one episode (:class:`SimState`), B episodes in one batch
(:class:`BatchState`), and one step's outputs (:class:`StepResult`). Arrays are indexed by UAV
slot; :class:`~multiuav.sim.core.Simulator` fills and advances them."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from multiuav.sim.coupling import LinkEvaluation

__all__ = ["BatchState", "SimState", "StepResult"]


@dataclass
class SimState:
    """Everything that changes during an episode (arrays indexed by UAV slot)."""

    episode_seed: int
    t: int  # moves done
    pos: NDArray  # (N, 3) lattice indices
    dest: NDArray  # (N, 3)
    point: NDArray  # (N,) flat lattice index of pos
    dest_point: NDArray  # (N,) flat lattice index of dest
    band: NDArray  # (N,) 0 = sub6, 1 = mmwave
    flying: NDArray  # (N,) bool: in U (not arrived, not truncated)
    arrived: NDArray  # (N,) bool
    pending_switch: NDArray  # (N,) bool (blind: failure last step)
    n_switches: NDArray  # (N,) int
    n_failures: NDArray  # (N,) int
    fading: NDArray | None  # (K+1, [M,] 2, N, C) float32 LoS (or all) links (a view of the
    # slot-major (N, K+1, [M,] 2, C) draws)
    fading_nlos: NDArray | None  # same, NLoS links, when m differs by LoS
    link: LinkEvaluation | None = None  # at the current positions and bands
    history: list = field(default_factory=list)  # (pos, band, failure) per step, for render

    n_episodes: ClassVar[int] = 1

    def fading_rows(self, t: int) -> tuple[NDArray | None, NDArray | None]:
        """The ([M,] 2, N, C) fading gains (float64) of step t (LoS / all links, NLoS links or
        None)."""
        if self.fading is None:
            return None, None
        # contiguous float64 copies, as the batch hands them to evaluate()
        return (np.ascontiguousarray(self.fading[t], dtype=np.float64),
                None if self.fading_nlos is None else
                np.ascontiguousarray(self.fading_nlos[t], dtype=np.float64))


@dataclass
class BatchState:
    """B independent episodes of N slots each, flat over S = B·N slots (slot s is UAV s % N of
    episode s // N). Fields as in :class:`SimState`, with (S, ...) arrays; ``t`` is (S,) (each
    slot carries its episode's move count) and ``episode_seed`` (B,) int64. Fading is stored
    per slot, ``(S, K+1, [M,] 2, C)``: the same draws as the episode's ``SimState.fading``
    (``(K+1, [M,] 2, N, C)``), with the slot axis moved first."""

    n_episodes: int
    episode_seed: NDArray  # (B,)
    t: NDArray  # (S,)
    pos: NDArray  # (S, 3)
    dest: NDArray  # (S, 3)
    point: NDArray  # (S,)
    dest_point: NDArray  # (S,)
    band: NDArray  # (S,)
    flying: NDArray  # (S,)
    arrived: NDArray  # (S,)
    pending_switch: NDArray  # (S,)
    n_switches: NDArray  # (S,)
    n_failures: NDArray  # (S,)
    fading: NDArray | None  # (S, K+1, [M,] 2, C)
    fading_nlos: NDArray | None
    link: LinkEvaluation | None = None  # (S, 2) arrays
    #: fresh fading: every step's gains drawn from this generator as they are needed (no
    #: stored draws, no episode seeds; :meth:`Simulator.restart_episodes`), else None
    fading_rng: np.random.Generator | None = None

    def fading_rows(self, t: NDArray) -> tuple[NDArray | None, NDArray | None]:
        """The ([M,] 2, S, C) fading gains (float64) of each slot at its episode's step ``t``
        (S,)."""
        if self.fading is None:
            return None, None
        s, k1 = self.fading.shape[:2]
        at = _index(s) * k1 + t
        rows = [np.ascontiguousarray(np.moveaxis(
                    np.take(f.reshape(s * k1, *f.shape[2:]), at, axis=0), 0, -2), dtype=np.float64)
                for f in (self.fading, self.fading_nlos) if f is not None]
        return rows[0], rows[1] if len(rows) > 1 else None


@dataclass(slots=True)
class StepResult:
    """Outputs of one step for all N slots (zeros / False for UAVs that did not act)."""

    acted: NDArray  # (N,) bool: flying at the start of the step
    rate_bps: NDArray  # (N,) on the UAV's band
    sinr_db: NDArray  # (N,)
    rates_bps: NDArray  # (N, 2) on each band, others' bands held fixed
    serving_cell: NDArray  # (N,) on the UAV's band
    los: NDArray  # (N,) LoS to the serving DU
    failure: NDArray  # (N,) bool
    switched: NDArray  # (N,) bool
    blocked: NDArray  # (N,) bool: the move would have left the area or height band
    terms: NDArray  # (N, 5) reward terms (time, rate, switch, progress, arrival)
    reward: NDArray  # (N,)
    terminated: NDArray  # (N,) bool: arrived this step
    truncated: NDArray  # (N,) bool: K-th move without arriving


_SLOT_FIELDS = ("t", "pos", "dest", "point", "dest_point", "band", "flying", "arrived",
                "pending_switch", "n_switches", "n_failures")
_INDEX: dict[int, NDArray] = {}
_FALSE: dict[int, NDArray] = {}


def _index(n: int) -> NDArray:
    """Cached read-only arange(n) (the hot path needs it every step)."""
    idx = _INDEX.get(n)
    if idx is None:
        idx = _INDEX[n] = np.arange(n)
        idx.setflags(write=False)
    return idx


def _false(n: int) -> NDArray:
    """Cached read-only (n,) all-False."""
    out = _FALSE.get(n)
    if out is None:
        out = _FALSE[n] = np.zeros(n, dtype=bool)
        out.setflags(write=False)
    return out
