"""ITU-R P.1410 statistical cities and the P.1410 closed-form LoS probability (MODEL.md §2).

:func:`generate_p1410_city` draws a gridded :class:`~multiuav.physics.city.City` with the
building statistics of a P.1410 environment (:data:`P1410_PARAMETER_SETS`);
:func:`p1410_los_probability` is the recommendation's closed form, used to validate the
generated cities.

Pure numpy.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from multiuav.physics.city import City, positive_finite

__all__ = [
    "P1410_PARAMETER_SETS",
    "generate_p1410_city",
    "p1410_los_probability",
]

#: ITU-R P.1410 standard environments as (alpha, beta per km², gamma_m): built-up area ratio,
#: buildings per km², Rayleigh scale of building heights (MODEL.md §2).
P1410_PARAMETER_SETS: dict[str, tuple[float, float, float]] = {
    "suburban": (0.1, 750.0, 8.0),
    "urban": (0.3, 500.0, 15.0),
    "dense_urban": (0.5, 300.0, 20.0),
    "high_rise_urban": (0.5, 300.0, 50.0),
}


def generate_p1410_city(
    area_x_m: float,
    area_y_m: float,
    alpha: float,
    beta_per_km2: float,
    gamma_m: float,
    rng: np.random.Generator,
    max_height_m: float = 50.0,
    keep_clear_xy_m: ArrayLike | None = None,
    clearance_m: float = 5.0,
) -> City:
    """Gridded city with the building statistics of Rec. ITU-R P.1410 (MODEL.md §2).

    Square buildings of side W = 1000·√(α/β) m stand centred in the cells of a regular grid of
    pitch p = 1000/√β m (street width S = p − W), floor(area / p) cells per axis, building (i, j)
    at ``x0 = i·p + S/2``, ``y0 = j·p + S/2``. Heights are Rayleigh(γ), redrawn while above
    ``max_height_m`` (a truncated Rayleigh, no spike at the cap).

    Args:
        area_x_m, area_y_m: size of the area [0, area_x_m] × [0, area_y_m] (m), > 0.
        alpha: built-up area ratio, 0 < α < 1.
        beta_per_km2: buildings per km², > 0.
        gamma_m: Rayleigh scale of building heights (m), > 0.
        rng: the only source of randomness; heights are drawn for the whole grid in row-major
            order (j outer, i inner), then redrawn, before any building is removed, so a given
            generator state always gives the same heights.
        max_height_m: height cap (m), > 0.
        keep_clear_xy_m: points (K, 2) (m), e.g. the DU masts; a building whose footprint lies
            closer than ``clearance_m`` to any of them is removed.
        clearance_m: clearance around ``keep_clear_xy_m`` (m), >= 0.

    Returns:
        City indexed on the generator's own grid (one building per index cell).
    """
    area_x_m = positive_finite(area_x_m, "area_x_m")
    area_y_m = positive_finite(area_y_m, "area_y_m")
    if not (0.0 < alpha < 1.0):
        raise ValueError(f"alpha (built-up ratio) must be in (0, 1), got {alpha!r}")
    beta_per_km2 = positive_finite(beta_per_km2, "beta_per_km2")
    gamma_m = positive_finite(gamma_m, "gamma_m")
    max_height_m = positive_finite(max_height_m, "max_height_m")
    if not (math.isfinite(clearance_m) and clearance_m >= 0):
        raise ValueError(f"clearance_m must be finite and >= 0, got {clearance_m!r}")
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    # The redraw loop needs about log(n) / P(h <= cap) rounds; refuse caps that make it crawl.
    accept = -math.expm1(-(max_height_m**2) / (2 * gamma_m**2))
    if accept < 1e-4:
        raise ValueError(
            f"max_height_m={max_height_m!r} is too small for gamma_m={gamma_m!r}: "
            f"only {accept:.1e} of the Rayleigh draws would be kept"
        )
    keep_clear = np.zeros((0, 2))
    if keep_clear_xy_m is not None:
        keep_clear = np.array(keep_clear_xy_m, dtype=np.float64)
        if keep_clear.size == 0:
            keep_clear = keep_clear.reshape(0, 2)
        if keep_clear.ndim != 2 or keep_clear.shape[1] != 2:
            raise ValueError(f"keep_clear_xy_m must have shape (K, 2), got {keep_clear.shape}")
        if not np.all(np.isfinite(keep_clear)):
            raise ValueError(f"keep_clear_xy_m must be finite, got {keep_clear.tolist()}")

    side_m = 1000.0 * math.sqrt(alpha / beta_per_km2)
    pitch_m = 1000.0 / math.sqrt(beta_per_km2)
    street_m = pitch_m - side_m
    # The tiny slack keeps an area that is an exact multiple of the pitch from losing a row to
    # rounding.
    nx = math.floor(area_x_m / pitch_m + 1e-9)
    ny = math.floor(area_y_m / pitch_m + 1e-9)

    heights_m = rng.rayleigh(gamma_m, size=nx * ny)
    too_tall = np.flatnonzero(heights_m > max_height_m)
    while too_tall.size:
        heights_m[too_tall] = rng.rayleigh(gamma_m, size=too_tall.size)
        too_tall = too_tall[heights_m[too_tall] > max_height_m]

    j, i = np.divmod(np.arange(nx * ny), nx)
    x0 = i * pitch_m + street_m / 2
    y0 = j * pitch_m + street_m / 2
    boxes = np.column_stack([x0, y0, x0 + side_m, y0 + side_m, heights_m])
    if len(keep_clear) and len(boxes):
        # Distance from each point (K, 1) to each footprint (1, M); 0 inside.
        px, py = keep_clear[:, :1], keep_clear[:, 1:]
        gap_x = np.maximum(np.maximum(boxes[:, 0] - px, px - boxes[:, 2]), 0.0)
        gap_y = np.maximum(np.maximum(boxes[:, 1] - py, py - boxes[:, 3]), 0.0)
        too_close = np.any(np.hypot(gap_x, gap_y) < clearance_m, axis=0)
        boxes = boxes[~too_close]
    return City(boxes, index_cell_m=pitch_m, index_origin_xy_m=(0.0, 0.0))


def p1410_los_probability(
    d2d_m: ArrayLike,
    h_tx_m: ArrayLike,
    h_rx_m: ArrayLike,
    alpha: float,
    beta_per_km2: float,
    gamma_m: float,
    max_height_m: float | None = None,
) -> np.ndarray:
    """Closed-form LoS probability of Rec. ITU-R P.1410 (MODEL.md §2), for validation.

    P = Π_{j=0}^{N_b−1} P(building height < h_j), N_b = ⌊(d2D/1000)·√(αβ)⌋ buildings crossed,
    h_j = h_tx − (j + ½)(h_tx − h_rx)/N_b the ray height over the j-th one; an empty product
    (N_b = 0) is 1. With Rayleigh(γ) heights, P(height < h) = 1 − exp(−h²/2γ²).

    Args:
        d2d_m, h_tx_m, h_rx_m: broadcastable arrays: horizontal distance (m), >= 0, and the two
            antenna heights (m), >= 0.
        alpha, beta_per_km2, gamma_m: P.1410 parameters (see :data:`P1410_PARAMETER_SETS`).
        max_height_m: if given, heights follow the Rayleigh truncated at this cap, as drawn by
            :func:`generate_p1410_city`: P(height < h) = min(1, F(h)/F(cap)). The shared
            ``p1410`` test vectors use cap 50 m.

    Returns:
        float64 array of the broadcast shape, in [0, 1].
    """
    if not (0.0 < alpha < 1.0):
        raise ValueError(f"alpha (built-up ratio) must be in (0, 1), got {alpha!r}")
    beta_per_km2 = positive_finite(beta_per_km2, "beta_per_km2")
    gamma_m = positive_finite(gamma_m, "gamma_m")
    d2d, h_tx, h_rx = np.broadcast_arrays(
        *(np.asarray(a, dtype=np.float64) for a in (d2d_m, h_tx_m, h_rx_m))
    )
    for name, values in (("d2d_m", d2d), ("h_tx_m", h_tx), ("h_rx_m", h_rx)):
        if not np.all(np.isfinite(values) & (values >= 0)):
            bad = values[~(np.isfinite(values) & (values >= 0))].flat[0]
            raise ValueError(f"{name} must be finite and >= 0, got {bad!r}")

    n_b = np.floor(d2d / 1000.0 * math.sqrt(alpha * beta_per_km2)).astype(np.int64)
    j = np.arange(int(n_b.max(initial=0)))
    with np.errstate(divide="ignore", invalid="ignore"):
        h_j = h_tx[..., None] - (j + 0.5) * ((h_tx - h_rx) / n_b)[..., None]
    p_below = -np.expm1(-(h_j**2) / (2.0 * gamma_m**2))
    if max_height_m is not None:
        max_height_m = positive_finite(max_height_m, "max_height_m")
        p_below = np.minimum(p_below / -math.expm1(-(max_height_m**2) / (2.0 * gamma_m**2)), 1.0)
    # Buildings beyond N_b do not exist for this link: factor 1.
    p_below = np.where(j < n_b[..., None], p_below, 1.0)
    return np.prod(p_below, axis=-1)
