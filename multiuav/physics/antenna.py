"""DU sector antennas: 3GPP element pattern, λ/2 panel array factor, tilt (MODEL.md §5).

Angles in degrees. θ is the zenith angle (90° = horizon, > 90° below it), φ the azimuth in the
sector frame (0 = boresight). All functions broadcast their array arguments.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "array_factor",
    "array_gain_dbi",
    "element_gain_dbi",
    "panel_local_angles",
    "sector_angles",
]

_ELEMENT_MAX_GAIN_DBI = 8.0
_BEAMWIDTH_3DB_DEG = 65.0
_SIDE_LOBE_DB = 30.0


def element_gain_dbi(theta_deg: ArrayLike, phi_deg: ArrayLike) -> NDArray:
    """Sector element gain, TR 38.901 Table 7.3-1, dBi.

    A_V = −min{12((θ−90)/65)², 30}, A_H = −min{12(φ/65)², 30},
    A_E = 8 − min{−(A_V + A_H), 30}. φ is wrapped to [−180°, 180°).
    """
    theta = np.asarray(theta_deg, dtype=float)
    phi = _wrap_deg(np.asarray(phi_deg, dtype=float))
    a_v = -np.minimum(12.0 * ((theta - 90.0) / _BEAMWIDTH_3DB_DEG) ** 2, _SIDE_LOBE_DB)
    a_h = -np.minimum(12.0 * (phi / _BEAMWIDTH_3DB_DEG) ** 2, _SIDE_LOBE_DB)
    return _ELEMENT_MAX_GAIN_DBI - np.minimum(-(a_v + a_h), _SIDE_LOBE_DB)


def _dirichlet_power(n: int, psi: NDArray) -> NDArray:
    """|Σ_{k=0}^{n−1} exp(j k ψ)|² = sin²(nψ/2) / sin²(ψ/2), equal to n² where ψ ≡ 0 (mod 2π)."""
    half = 0.5 * psi
    den = np.sin(half)
    small = np.abs(den) < 1e-12
    num = np.sin(n * half)
    safe = np.where(small, 1.0, den)
    return np.where(small, float(n * n), (num / safe) ** 2)


def array_factor(
    theta_deg: ArrayLike,
    phi_deg: ArrayLike,
    n_rows: int,
    n_cols: int,
    tilt_deg: ArrayLike,
    scan_deg: ArrayLike = 0.0,
) -> NDArray:
    """Power array factor ``AF = |Σ w v|²`` of an n_rows × n_cols λ/2 panel (linear, peak N_V·N_H).

    ITU-R M.2101 Table 4 / TR 37.840 §5.4.4.2 with d = λ/2, rows along local z, columns along
    local y: v = exp(j2π[(n−1)·½·cos θ + (m−1)·½·sin θ sin φ]),
    w = (N_V N_H)^−½ exp(j2π[(n−1)·½·sin θ_tilt − (m−1)·½·cos θ_tilt sin φ_scan]).
    The sums over n and m factorise into two Dirichlet kernels. The peak is at
    θ = 90° + ``tilt_deg`` (positive = below the horizon) and φ = ``scan_deg``.
    """
    theta = np.radians(np.asarray(theta_deg, dtype=float))
    phi = np.radians(np.asarray(phi_deg, dtype=float))
    tilt = np.radians(np.asarray(tilt_deg, dtype=float))
    scan = np.radians(np.asarray(scan_deg, dtype=float))
    psi_rows = np.pi * (np.cos(theta) + np.sin(tilt))
    psi_cols = np.pi * (np.sin(theta) * np.sin(phi) - np.cos(tilt) * np.sin(scan))
    af = _dirichlet_power(n_rows, psi_rows)
    if n_cols > 1:
        af = af * _dirichlet_power(n_cols, psi_cols)
    return af / (n_rows * n_cols)


def array_gain_dbi(
    theta_deg: ArrayLike,
    phi_deg: ArrayLike,
    n_rows: int,
    n_cols: int,
    tilt_deg: ArrayLike,
    scan_deg: ArrayLike = 0.0,
) -> NDArray:
    """Total sector gain G = A_E(θ, φ) + 10 log10 AF, dBi (MODEL §5).

    ``tilt_deg`` is the electrical down-tilt (positive below the horizon), ``scan_deg`` the
    horizontal beam steering angle. f1: 8 × 1, tilt +10°; f2: 8 × 8, tilt −10°.
    """
    af = array_factor(theta_deg, phi_deg, n_rows, n_cols, tilt_deg, scan_deg)
    with np.errstate(divide="ignore"):
        af_db = 10.0 * np.log10(af)
    # An exact null of the array factor: floor it instead of returning −inf.
    return element_gain_dbi(theta_deg, phi_deg) + np.maximum(af_db, -300.0)


def panel_local_angles(
    theta_deg: ArrayLike, phi_deg: ArrayLike, bearing_deg: ArrayLike, downtilt_deg: ArrayLike
) -> tuple[NDArray, NDArray]:
    """Global (θ, φ) to the frame of a panel rotated by bearing α and *mechanical* downtilt β.

    TR 38.901 §7.1.3, eqs. (7.1-7) and (7.1-8) with slant γ = 0:
    θ' = arccos(cos β cos θ + sin β cos(φ − α) sin θ),
    φ' = arg(cos β sin θ cos(φ − α) − sin β cos θ + j sin θ sin(φ − α)).
    multiuav's sectors use electrical tilt; this is for cross-checks with tools (ns-3) that
    rotate the whole panel.
    """
    th = np.radians(np.asarray(theta_deg, dtype=float))
    dphi = np.radians(np.asarray(phi_deg, dtype=float) - np.asarray(bearing_deg, dtype=float))
    beta = np.radians(np.asarray(downtilt_deg, dtype=float))
    cos_t = np.cos(beta) * np.cos(th) + np.sin(beta) * np.cos(dphi) * np.sin(th)
    theta_local = np.degrees(np.arccos(np.clip(cos_t, -1.0, 1.0)))
    re = np.cos(beta) * np.sin(th) * np.cos(dphi) - np.sin(beta) * np.cos(th)
    im = np.sin(th) * np.sin(dphi)
    return theta_local, np.degrees(np.arctan2(im, re))


def sector_angles(
    du_xyz_m: ArrayLike, points_xyz_m: ArrayLike, sector_azimuth_deg: ArrayLike
) -> tuple[NDArray, NDArray]:
    """Zenith angle at the DU and azimuth in each sector's frame, for every DU × point.

    Args:
        du_xyz_m: (D, 3) DU antenna positions.  points_xyz_m: (..., 3) UAV positions.
        sector_azimuth_deg: (D, S) boresight azimuths (from +x, counter-clockwise).
    Returns:
        theta_deg (..., D) and phi_local_deg (..., D, S), φ wrapped to [−180°, 180°).
    """
    du = np.asarray(du_xyz_m, dtype=float)
    pts = np.asarray(points_xyz_m, dtype=float)[..., None, :]
    delta = pts - du  # (..., D, 3)
    d2d = np.hypot(delta[..., 0], delta[..., 1])
    theta = np.degrees(np.arctan2(d2d, delta[..., 2]))
    azimuth = np.degrees(np.arctan2(delta[..., 1], delta[..., 0]))
    phi_local = _wrap_deg(azimuth[..., None] - np.asarray(sector_azimuth_deg, dtype=float))
    return theta, phi_local


def _wrap_deg(angle: NDArray) -> NDArray:
    return (angle + 180.0) % 360.0 - 180.0
