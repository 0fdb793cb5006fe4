"""Mean RSRP, association, SINR and rate (MODEL.md §7) — one UAV, no fading.

P̄_k^b(q) = P_b + G_k^b(θ, φ) − PL_b(d3D, h, LoS)  (dBm), for band b and cell k = (DU, sector).
The UAV associates with the cell of highest P̄ on its band (no fading, no hysteresis);
SINR = P̄_k / (N_b + Σ_{j ≠ k} P̄_j) in linear units, R = B_b log2(1 + SINR).
The interference sum runs over all other cells (``interference_scope = "all_cells"``, the serving
DU's other sectors included) or over the cells of other DUs only (``"other_dus"``; MODEL A9).

With ``beam = "steered"`` on a band, the serving cell points its beam at the UAV (elevation and
azimuth, the azimuth clipped to ±``max_scan_deg``): association
uses the steered RSRP, interferers (serving nobody) keep the fixed beam (MODEL §5).

The multi-UAV step (time sharing, band activity, fading; MODEL §8) lives in
``multiuav.sim.coupling``, on the per-point powers of the radio map
(:meth:`multiuav.physics.radiomap.RadioMap.point_powers`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from multiuav.config import BAND_NAMES, BandConfig, Scenario
from multiuav.physics.antenna import array_gain_dbi, sector_angles
from multiuav.physics.channel import noise_power_dbm, pathloss_db
from multiuav.physics.scene import scene_of

__all__ = [
    "BandBudget",
    "LinkBudget",
    "band_mean_rsrp_dbm",
    "db_to_linear",
    "linear_to_db",
    "link_budget",
    "scenario_los",
    "sinr_from_powers",
]


def db_to_linear(x_db: ArrayLike) -> NDArray:
    return np.power(10.0, 0.1 * np.asarray(x_db, dtype=float))


def linear_to_db(x: ArrayLike) -> NDArray:
    with np.errstate(divide="ignore"):
        return 10.0 * np.log10(np.asarray(x, dtype=float))


def band_mean_rsrp_dbm(
    band: BandConfig,
    du_xyz_m: NDArray,
    sector_azimuth_deg: NDArray,
    points_m: ArrayLike,
    los: ArrayLike,
    *,
    steered: bool = False,
    shadowing_db: ArrayLike | None = None,
) -> NDArray:
    """Mean RSRP of every cell of one band at every point, dBm.

    Args:
        band: the band's configuration.  du_xyz_m: (D, 3).  sector_azimuth_deg: (D, S).
        points_m: (..., 3) UAV positions.  los: (..., D) LoS of each DU link.
        steered: if True, each cell's beam is pointed at the point — in elevation
            (θ_tilt = θ − 90°) and azimuth (φ_scan = φ clipped to ±max_scan_deg): the RSRP a
            serving cell would give (matches vector ``mmw_steered_serving``). Else the fixed
            beam (θ_tilt = the band's tilt, φ_scan = 0).
        shadowing_db: optional (..., D) log-normal shadowing added to the path loss.
    Returns:
        (..., D·S) with cell index k = du · S + sector.
    """
    points = np.asarray(points_m, dtype=float)
    theta, phi = sector_angles(du_xyz_m, points, sector_azimuth_deg)  # (...,D), (...,D,S)
    delta = points[..., None, :] - du_xyz_m
    d3d = np.linalg.norm(delta, axis=-1)  # (..., D)
    pl = pathloss_db(band.pathloss_model, d3d, points[..., None, 2], band.carrier_ghz, los)
    if shadowing_db is not None:
        pl = pl + np.asarray(shadowing_db, dtype=float)
    if steered:
        tilt = theta[..., None] - 90.0
        scan = np.clip(phi, -band.max_scan_deg, band.max_scan_deg)
    else:
        tilt, scan = band.tilt_deg, 0.0
    gain = array_gain_dbi(theta[..., None], phi, band.n_rows, band.n_cols, tilt, scan)
    rsrp = band.tx_power_dbm + gain - pl[..., None]
    return rsrp.reshape(*rsrp.shape[:-2], -1)


def sinr_from_powers(
    signal_mw: ArrayLike, interference_mw: ArrayLike, noise_mw: ArrayLike
) -> NDArray:
    """SINR = S / (N + I), linear (MODEL §7)."""
    return np.asarray(signal_mw) / (np.asarray(noise_mw) + np.asarray(interference_mw))


def scenario_los(scenario: Scenario, points_m: ArrayLike, city=None) -> NDArray:
    """(..., D) LoS of every DU link for ``buildings`` and ``all_los`` LoS models.

    The ``statistical`` model is a random draw per lattice point; it lives in the radio map
    (pass ``los=`` to :func:`link_budget` to evaluate it elsewhere).
    """
    points = np.asarray(points_m, dtype=float)
    n_dus = scenario.network.n_dus
    model = scenario.channel.los_model
    if model == "all_los":
        return np.ones((*points.shape[:-1], n_dus), dtype=bool)
    if model == "statistical":
        raise ValueError(
            "scenario.channel.los_model='statistical' is drawn per lattice point by the radio "
            "map; pass los= explicitly to evaluate it at arbitrary points"
        )
    scene = scene_of(scenario)
    city = scene.city if city is None else city
    return city.los(scene.du_xyz, points[..., None, :])


@dataclass(frozen=True)
class BandBudget:
    """Link budget of one band at a batch of points (shapes: batch ``...``, C cells)."""

    band: str
    rsrp_dbm: NDArray  # (..., C) mean RSRP, fixed beam
    serving_rsrp_dbm: NDArray  # (..., C) RSRP used for association (steered if steered)
    serving_cell: NDArray  # (...,) int, k = du * S + sector
    serving_du: NDArray  # (...,)
    serving_sector: NDArray  # (...,)
    sinr_db: NDArray
    snr_db: NDArray
    inr_db: NDArray
    rate_bps: NDArray


@dataclass(frozen=True)
class LinkBudget:
    """Per band link budgets plus the LoS of every DU link (..., D)."""

    los: NDArray
    sub6: BandBudget
    mmwave: BandBudget

    def __getitem__(self, band: str | int) -> BandBudget:
        name = BAND_NAMES[band] if isinstance(band, int) else band
        return getattr(self, name)


def link_budget(
    scenario: Scenario,
    points_m: ArrayLike,
    *,
    los: ArrayLike | None = None,
    city=None,
    shadowing_db: ArrayLike | None = None,
) -> LinkBudget:
    """Every cell's mean RSRP, the serving cell, SINR and rate per band (one UAV, no fading).

    Args:
        scenario: the scenario (DUs, bands, LoS model, interference scope).
        points_m: (..., 3) UAV positions, m.
        los: optional (..., D) LoS override; default from the scenario's city / LoS model.
        city: optional prebuilt :class:`~multiuav.physics.city.City`.
        shadowing_db: optional (2, ..., D) shadowing per band.
    """
    points = np.asarray(points_m, dtype=float)
    if points.shape[-1:] != (3,):
        raise ValueError(f"points_m must have shape (..., 3), got {points.shape}")
    scene = scene_of(scenario)
    du, az = scene.du_xyz, scene.sector_az_deg
    los_arr = scenario_los(scenario, points, city) if los is None else np.asarray(los, bool)
    mask = scene.interference_mask
    budgets = []
    for b, band in enumerate(scenario.bands):
        shadow = None if shadowing_db is None else np.asarray(shadowing_db)[b]
        rsrp = band_mean_rsrp_dbm(band, du, az, points, los_arr, shadowing_db=shadow)
        if band.beam == "steered":
            assoc = band_mean_rsrp_dbm(
                band, du, az, points, los_arr, steered=True, shadowing_db=shadow
            )
        else:
            assoc = rsrp
        serving = np.argmax(assoc, axis=-1)
        signal_mw = db_to_linear(np.take_along_axis(assoc, serving[..., None], -1)[..., 0])
        interference_mw = np.sum(db_to_linear(rsrp) * mask[serving], axis=-1)
        noise_mw = db_to_linear(noise_power_dbm(band.bandwidth_hz, band.noise_figure_db))
        sinr = sinr_from_powers(signal_mw, interference_mw, noise_mw)
        budgets.append(
            BandBudget(
                band=BAND_NAMES[b],
                rsrp_dbm=rsrp,
                serving_rsrp_dbm=assoc,
                serving_cell=serving,
                serving_du=serving // scenario.network.n_sectors,
                serving_sector=serving % scenario.network.n_sectors,
                sinr_db=linear_to_db(sinr),
                snr_db=linear_to_db(signal_mw / noise_mw),
                inr_db=linear_to_db(interference_mw / noise_mw),
                rate_bps=band.bandwidth_hz * np.log2(1.0 + sinr),
            )
        )
    return LinkBudget(los=los_arr, sub6=budgets[0], mmwave=budgets[1])
