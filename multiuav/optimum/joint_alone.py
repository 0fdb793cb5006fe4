"""Each UAV's one-UAV exact optimum as a path (the ``alone`` yardstick of MODEL §15), kept in
memory and on disk, and the disk-cache helpers of the joint plans."""

from __future__ import annotations

import hashlib
import json
import warnings
import zipfile
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from multiuav.fileio import load_npz, save_npz
from multiuav.optimum.joint_model import SMART_ACTIONS, JointModel
from multiuav.optimum.solve import plan_capped

__all__ = ["JOINT_FORMAT_VERSION", "JointCacheWarning", "alone_paths", "cache_path",
           "clear_memory_cache", "jsonable"]


JOINT_FORMAT_VERSION = 2  # 2: content digests in the meta entry


class JointCacheWarning(UserWarning):
    """A joint-plan cache file was unusable (corrupt, stale) and is being recomputed."""


def _plan_capped(model: JointModel, dest: int, starts: NDArray):
    """The one-UAV K-capped smart optimum to ``dest`` (:func:`~multiuav.optimum.solve.
    plan_capped`): ``(value, action, info)``."""
    return plan_capped("smart", model.objective, model.scenario, model.base, model.problem,
                       int(dest), starts)


def alone_paths(model: JointModel, starts: NDArray, dests: NDArray, progress: bool = False
                ) -> tuple[NDArray, NDArray]:
    """(N, K+1) points and bands of each UAV's one-UAV exact smart optimum (MODEL §14), one
    plan per distinct destination, followed from the start on the initial band. The paths are
    kept in memory and, with the model's ``cache_plans``, on disk per destination
    (``joint-alone-v<FORMAT>-<key>.npz``; they do not depend on the coupling); ``progress``:
    a tqdm bar over the destinations (≈ 10 s each on ``paper-multi``)."""
    k_max = model.max_moves
    n = starts.size
    pts = np.empty((n, k_max + 1), dtype=np.intp)
    bds = np.empty((n, k_max + 1), dtype=np.intp)
    base_key = _alone_key(model)
    distinct = np.unique(dests).tolist()
    bar = None
    if progress:
        import sys

        from tqdm.auto import tqdm

        bar = tqdm(total=len(distinct), desc="one-UAV optimum per destination", unit="plan",
                   file=sys.stderr)
    for d in distinct:
        uavs = np.flatnonzero(dests == d)
        key = f"{base_key}-{d}"
        known = _ALONE.get(key)
        path = cache_path(model.cache_dir, hashlib.sha256(key.encode()).hexdigest(), "alone")
        if known is None and model.cache_plans:
            known = _load_alone(path, key, k_max, model.lattice.n_points)
        known = known or {}
        todo = [int(s) for s in np.unique(starts[uavs]).tolist() if int(s) not in known]
        if todo:
            p_new, b_new = _follow_alone(model, d, np.array(todo, dtype=np.intp))
            known.update({s: (p_new[i], b_new[i]) for i, s in enumerate(todo)})
            if model.cache_plans:
                _save_alone(path, key, known)
        _ALONE[key] = known
        while len(_ALONE) > 256:
            _ALONE.pop(next(iter(_ALONE)))
        for u in uavs.tolist():
            pts[u], bds[u] = known[int(starts[u])]
        if bar is not None:
            bar.update()
    if bar is not None:
        bar.close()
    return pts, bds


_ALONE: dict[str, dict[int, tuple[NDArray, NDArray]]] = {}


def clear_memory_cache() -> None:
    """Forget the one-UAV paths kept in this process (disk files are kept)."""
    _ALONE.clear()


def _alone_key(model: JointModel) -> str:
    """What a one-UAV plan depends on: the scenario but its coupling, the objective, nodes."""
    fields = json.loads(model.scenario.to_json())
    fields["network"].pop("coupling", None)
    text = json.dumps({"format": JOINT_FORMAT_VERSION, "scenario": fields,
                       "objective": model.objective, "nodes": model.nodes},
                      sort_keys=True, separators=(",", ":"), default=float)
    return hashlib.sha256(text.encode()).hexdigest()


def _follow_alone(model: JointModel, d: int, starts: NDArray) -> tuple[NDArray, NDArray]:
    k_max = model.max_moves
    nxt = model.lattice.next_point
    _, action, _ = _plan_capped(model, d, starts)
    timed = action.ndim == 3
    p = starts.copy()
    b = np.full(starts.size, model.initial_band, dtype=np.intp)
    pts = np.empty((starts.size, k_max + 1), dtype=np.intp)
    bds = np.empty((starts.size, k_max + 1), dtype=np.intp)
    pts[:, 0], bds[:, 0] = p, b
    done = np.zeros(starts.size, dtype=bool)
    for t in range(k_max):
        a = (action[action.shape[0] - 1 - t, b, p] if timed else action[b, p]).astype(np.intp)
        a = np.where(done, 0, a)
        move, switch = SMART_ACTIONS.decode(a)
        b = np.where(done, b, b ^ switch)
        p = np.where(done, p, nxt[p, move])
        pts[:, t + 1], bds[:, t + 1] = p, b
        done |= p == d
    return pts, bds


def _save_alone(path: Path, key: str, known: dict) -> None:
    starts = np.array(sorted(known), dtype=np.int64)
    pts = np.stack([known[s][0] for s in starts.tolist()])
    bds = np.stack([known[s][1] for s in starts.tolist()])

    save_npz(path, {"starts": starts, "points": pts, "bands": bds}, {"key": key},
             compressed=True)


def _load_alone(path: Path, key: str, k_max: int, n_points: int) -> dict | None:
    if not path.exists():
        return None
    try:
        meta, data = load_npz(path, ranges={"starts": n_points, "points": n_points, "bands": 2})
        starts, pts, bds = data["starts"], data["points"], data["bands"]
        if meta.get("key") != key:
            raise ValueError("the file's key does not match")
        if pts.shape != (starts.size, k_max + 1) or bds.shape != pts.shape:
            raise ValueError(f"arrays of shape {pts.shape}, expected {(starts.size, k_max + 1)}")
        return {int(s): (pts[i].astype(np.intp), bds[i].astype(np.intp))
                for i, s in enumerate(starts.tolist())}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        warnings.warn(f"joint plan cache file {str(path)!r} is unusable ({exc}); recomputing "
                      "it", JointCacheWarning, stacklevel=3)
        return None


def cache_path(cache_dir, key: str, kind: str = "plan") -> Path:
    from multiuav.physics.radiomap import default_cache_dir

    directory = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    return directory / f"joint-{kind}-v{JOINT_FORMAT_VERSION}-{key[:24]}.npz"


def jsonable(value):
    """``json.dumps`` default for NumPy values."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.integer | np.floating | np.bool_):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value)}")


