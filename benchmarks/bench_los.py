"""Time City.los on the `paper` workload (MODEL.md §1-2).

Segments from each of the 5 DUs (25 m) to every lattice point x, y ∈ {0, 10, …, 2000} m,
h ∈ {60, 70, …, 120} m: 201 × 201 × 7 = 282,807 points × 5 DUs ≈ 1.41 M segments, over the
ITU-R P.1410 urban city generated with rng = np.random.default_rng(0).

    python benchmarks/bench_los.py --repeats 3
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from multiuav.physics.p1410 import P1410_PARAMETER_SETS, generate_p1410_city

AREA_M = 2000.0
DU_XY_M = np.array(
    [[400.0, 400.0], [1600.0, 400.0], [1000.0, 1000.0], [400.0, 1600.0], [1600.0, 1600.0]]
)
DU_HEIGHT_M = 25.0
LATTICE_STEP_M = 10.0
HEIGHTS_M = np.arange(60.0, 121.0, 10.0)


def paper_workload() -> tuple[np.ndarray, np.ndarray]:
    """DU antennas (5, 1, 1, 1, 3) and lattice points (1, nh, ny, nx, 3), metres, which
    broadcast to the (5, 7, 201, 201) batch of segments."""
    grid = np.arange(0.0, AREA_M + 1.0, LATTICE_STEP_M)
    h, y, x = np.meshgrid(HEIGHTS_M, grid, grid, indexing="ij")
    points = np.stack([x, y, h], axis=-1)[None]
    dus = np.column_stack([DU_XY_M, np.full(len(DU_XY_M), DU_HEIGHT_M)])
    return dus[:, None, None, None, :], points


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="timed runs (median reported)")
    args = parser.parse_args()

    alpha, beta, gamma = P1410_PARAMETER_SETS["urban"]
    t0 = time.perf_counter()
    city = generate_p1410_city(
        AREA_M, AREA_M, alpha, beta, gamma, np.random.default_rng(0), keep_clear_xy_m=DU_XY_M
    )
    print(f"{city!r}, generated in {time.perf_counter() - t0:.3f} s")

    starts, ends = paper_workload()
    n_segments = int(np.prod(np.broadcast_shapes(starts.shape, ends.shape)[:-1]))
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        los = city.los(starts, ends)
        times.append(time.perf_counter() - t0)
    median_s = statistics.median(times)
    print(
        f"City.los: {n_segments:,} segments, median {median_s:.3f} s over {args.repeats} "
        f"repeats ({', '.join(f'{t:.3f}' for t in times)}), "
        f"{median_s / n_segments * 1e6:.2f} µs/segment"
    )
    print("LoS fraction per UAV height (all DUs, all lattice points):")
    for height_m, fraction in zip(HEIGHTS_M, los.mean(axis=(0, 2, 3)), strict=True):
        print(f"  h = {height_m:5.0f} m: {fraction:.4f}")


if __name__ == "__main__":
    main()
