"""Grid runner overhead per cell: serial, local processes and Ray (local instance).

    python benchmarks/bench_grid.py [--cells 40] [--repeats 3] [--workers 2] [--no-ray]

Each cell is ``eval.grid:noop_cell`` (does nothing), so the time is the runner's own: cache
look-up, dispatch, result transfer, the atomic writes of result.json. Reported per backend:
median wall time of the whole grid (fresh cache each repeat; includes starting the worker pool or
the Ray instance), and the per-cell overhead = (wall of 2·cells − wall of cells) / cells, which
cancels the start-up cost. A second run on a warm cache measures the cached look-up.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

from eval.grid import Cell, run_grid


def _wall(cells, backend, workers) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        results = run_grid(cells, tmp, backend=backend, workers=workers, progress=False)
        wall = time.perf_counter() - t0
        assert all(r.status == "done" for r in results)
        t0 = time.perf_counter()
        again = run_grid(cells, tmp, backend=backend, workers=workers, progress=False)
        assert all(r.status == "cached" for r in again)
        _wall.cached = time.perf_counter() - t0
    return wall


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--cells", type=int, default=40)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--no-ray", action="store_true")
    args = parser.parse_args()
    backends = ["serial", "local"] + ([] if args.no_ray else ["ray"])
    print(f"{args.cells} / {2 * args.cells} no-op cells, {args.workers} workers, "
          f"median of {args.repeats}")
    print(f"{'backend':8} {'wall(n) s':>10} {'wall(2n) s':>11} {'per cell ms':>12} "
          f"{'cached look-up ms/cell':>23}")
    for backend in backends:
        small, large, cached = [], [], []
        for r in range(args.repeats):
            cells = [Cell("eval.grid:noop_cell", {"i": i, "r": r}) for i in range(args.cells)]
            cells2 = [Cell("eval.grid:noop_cell", {"i": i, "r": r, "big": 1})
                      for i in range(2 * args.cells)]
            small.append(_wall(cells, backend, args.workers))
            large.append(_wall(cells2, backend, args.workers))
            cached.append(_wall.cached / len(cells2))
        s, lg = statistics.median(small), statistics.median(large)
        print(f"{backend:8} {s:10.2f} {lg:11.2f} {1e3 * (lg - s) / args.cells:12.2f} "
              f"{1e3 * statistics.median(cached):23.2f}")


if __name__ == "__main__":
    main()
