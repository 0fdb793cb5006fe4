"""Path loss, LoS probability, noise, shadowing and fading (MODEL.md §3, §4, §6, §1/A1).

All functions are numpy-vectorised: arguments broadcast against each other and the result has
the broadcast shape. Distances in metres, frequencies in GHz, powers in dB / dBm.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "BOLTZMANN_J_PER_K",
    "NAKAGAMI_PRODUCT_MAX_M",
    "REFERENCE_TEMPERATURE_K",
    "mmwave_pathloss_db",
    "nakagami_gains_f32",
    "nakagami_power_gain",
    "noise_power_dbm",
    "pathloss_db",
    "shadowing_sigma_db",
    "uma_av_los_probability",
    "uma_av_pathloss_db",
]

BOLTZMANN_J_PER_K = 1.380649e-23
REFERENCE_TEMPERATURE_K = 290.0
# kT0 in dBm/Hz: -173.975 dBm/Hz (-203.975 dBW/Hz, the paper's "-204 dB/Hz"; MODEL A1).
_KT0_DBM_PER_HZ = 10.0 * np.log10(BOLTZMANN_J_PER_K * REFERENCE_TEMPERATURE_K * 1e3)


def noise_power_dbm(bandwidth_hz: ArrayLike, noise_figure_db: ArrayLike = 0.0) -> NDArray:
    """Thermal noise kT0·B plus the receiver noise figure, dBm (MODEL §1, A1).

    180 kHz → −121.42 dBm; 1.8 MHz → −111.42 dBm (NF = 0 dB).
    """
    bandwidth_hz = np.asarray(bandwidth_hz, dtype=float)
    if np.any(bandwidth_hz <= 0):
        raise ValueError(f"bandwidth_hz must be > 0, got {bandwidth_hz}")
    return _KT0_DBM_PER_HZ + 10.0 * np.log10(bandwidth_hz) + np.asarray(noise_figure_db)


# ---------------------------------------------------------------- sub-6 GHz: 3GPP UMa-AV


def uma_av_pathloss_db(
    d3d_m: ArrayLike, h_ut_m: ArrayLike, fc_ghz: ArrayLike, los: ArrayLike
) -> NDArray:
    """UMa-AV path loss, 3GPP TR 36.777 V15.0.0 Annex B Table B-2 (MODEL §3).

    LoS:  28.0 + 22 log10(d3D) + 20 log10(fc)          (22.5 m < h ≤ 300 m, d2D ≤ 4 km)
    NLoS: −17.5 + (46 − 7 log10 h) log10(d3D) + 20 log10(40π fc / 3), defined by 3GPP up to
    h = 100 m and extrapolated above (MODEL A4); clamped to be ≥ the LoS value.

    Args:
        d3d_m: 3-D distance DU–UAV, m.  h_ut_m: UAV height, m.  fc_ghz: carrier, GHz.
        los: boolean, True for a LoS link.
    """
    d3d_m = np.maximum(np.asarray(d3d_m, dtype=float), 1.0)
    h_ut_m = np.asarray(h_ut_m, dtype=float)
    fc_ghz = np.asarray(fc_ghz, dtype=float)
    pl_los = 28.0 + 22.0 * np.log10(d3d_m) + 20.0 * np.log10(fc_ghz)
    pl_nlos = (
        -17.5
        + (46.0 - 7.0 * np.log10(h_ut_m)) * np.log10(d3d_m)
        + 20.0 * np.log10(40.0 * np.pi * fc_ghz / 3.0)
    )
    return np.where(np.asarray(los, dtype=bool), pl_los, np.maximum(pl_nlos, pl_los))


def uma_av_los_probability(d2d_m: ArrayLike, h_ut_m: ArrayLike) -> NDArray:
    """UMa-AV LoS probability, TR 36.777 Table B-1 (statistical mode only; MODEL §3).

    For 22.5 m < h ≤ 100 m: d1 = max(460 log10 h − 700, 18), p1 = 4300 log10 h − 3800,
    P = 1 if d2D ≤ d1 else d1/d2D + exp(−d2D/p1)(1 − d1/d2D). P = 1 above 100 m. Below
    22.5 m the same expression is used (TR 38.901 UMa gives the ground-UE value there).
    """
    d2d_m = np.maximum(np.asarray(d2d_m, dtype=float), 1e-9)
    h_ut_m = np.asarray(h_ut_m, dtype=float)
    log_h = np.log10(np.maximum(h_ut_m, 1.0))
    d1 = np.maximum(460.0 * log_h - 700.0, 18.0)
    p1 = 4300.0 * log_h - 3800.0
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        p = d1 / d2d_m + np.exp(-d2d_m / p1) * (1.0 - d1 / d2d_m)
    p = np.where(d2d_m <= d1, 1.0, p)
    return np.where(h_ut_m > 100.0, 1.0, np.clip(p, 0.0, 1.0))


# ---------------------------------------------------------------- 28 GHz

# (intercept dB, 10·exponent) for LoS / NLoS: PL = −10 log10 X + 10 α log10 d (paper eq. 1).
_MMWAVE_MODELS: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    # Akdeniz et al., IEEE JSAC 2014, 28 GHz New York fit (ns-3 mmWave module constants).
    "akdeniz28": ((61.4, 20.0), (72.0, 29.2)),
    # NYU close-in free-space reference, Rappaport et al. 2015: FSPL(1 m) + 10 n log d.
    "ci28": ((61.38, 21.0), (61.38, 34.0)),
}


def mmwave_pathloss_db(d3d_m: ArrayLike, los: ArrayLike, model: str = "akdeniz28") -> NDArray:
    """28 GHz path loss from the 3-D distance (MODEL §4, A11), dB.

    ``model``: ``"akdeniz28"`` (LoS 61.4 + 20.0 log d; NLoS 72.0 + 29.2 log d) or ``"ci28"``
    (LoS 61.38 + 21 log d; NLoS 61.38 + 34 log d).
    """
    if model not in _MMWAVE_MODELS:
        raise ValueError(f"unknown mmWave path-loss model {model!r}; use {sorted(_MMWAVE_MODELS)}")
    (a_los, b_los), (a_nlos, b_nlos) = _MMWAVE_MODELS[model]
    log_d = np.log10(np.maximum(np.asarray(d3d_m, dtype=float), 1.0))
    return np.where(np.asarray(los, dtype=bool), a_los + b_los * log_d, a_nlos + b_nlos * log_d)


def pathloss_db(
    model: str, d3d_m: ArrayLike, h_ut_m: ArrayLike, fc_ghz: float, los: ArrayLike
) -> NDArray:
    """Dispatch on a band's ``pathloss_model`` name (``uma_av``, ``akdeniz28``, ``ci28``)."""
    if model == "uma_av":
        return uma_av_pathloss_db(d3d_m, h_ut_m, fc_ghz, los)
    return mmwave_pathloss_db(d3d_m, los, model)


def shadowing_sigma_db(model: str, h_ut_m: ArrayLike, los: ArrayLike) -> NDArray:
    """Log-normal shadowing standard deviation, dB (MODEL A10; off by default).

    ``uma_av``: TR 36.777 Table B-3, σ_LoS = 4.64·exp(−0.0066 h), σ_NLoS = 6 dB.
    ``akdeniz28`` / ``ci28``: Akdeniz 2014, σ = 5.8 dB LoS / 8.7 dB NLoS.
    """
    los = np.asarray(los, dtype=bool)
    if model == "uma_av":
        return np.where(los, 4.64 * np.exp(-0.0066 * np.asarray(h_ut_m, dtype=float)), 6.0)
    if model in _MMWAVE_MODELS:
        return np.where(los, 5.8, 8.7) * np.ones(np.broadcast(h_ut_m, los).shape)
    raise ValueError(f"unknown path-loss model {model!r}")


# ---------------------------------------------------------------- fading


def nakagami_power_gain(
    rng: np.random.Generator, m: ArrayLike, size: tuple[int, ...] | None = None
) -> NDArray:
    """Nakagami-m small-scale *power* gain: g ~ Gamma(shape m, scale 1/m), E[g] = 1 (MODEL §6).

    m = 1 is Rayleigh fading (exponential power). ``m`` broadcasts against ``size``.
    """
    m = np.asarray(m, dtype=float)
    return rng.gamma(m, 1.0 / m, size=size)



#: Integer Nakagami m up to this are drawn by :func:`nakagami_gains_f32` as a product of m
#: uniforms (the product of 4 float32 uniforms cannot underflow); other m by NumPy's Gamma
#: sampler.
NAKAGAMI_PRODUCT_MAX_M = 4


def nakagami_gains_f32(
    rng: np.random.Generator, ms: ArrayLike, size: tuple[int, ...], out: NDArray | None = None
) -> NDArray:
    """Float32 Nakagami-m power gains g ~ Gamma(m, 1/m), E[g] = 1, Var[g] = 1/m (MODEL §6), one
    set of ``size`` (..., C) for each m of ``ms`` (one per band), stacked on axis −2: shape
    ``(*size[:-1], len(ms), C)``. The env's fading stream (env v1).

    Band by band, in order: an integer m in [1, :data:`NAKAGAMI_PRODUCT_MAX_M`] (every preset:
    m = 1 sub-6, m = 3 mmWave) draws ``U = rng.random((m, *size), dtype=float32)`` and
    g = −ln Π_i (1 − U_i) / m — the sum of m unit exponentials (by inversion) over m, i.e.
    Gamma(m, 1/m) up to the 2^−24 grid of float32 uniforms (one exponential is capped at
    24 ln 2 ≈ 16.6; P(E > 16.6) = 6·10^−8); any other m draws
    ``rng.standard_gamma(m, size, dtype=float32) / m``. About 3× faster than float64 Gamma
    draws. Written into ``out`` (any strides) when given.
    """
    ms = [float(m) for m in np.atleast_1d(ms)]
    if out is None:
        out = np.empty((*size[:-1], len(ms), size[-1]), dtype=np.float32)
    ks = [int(m) if m.is_integer() and 1 <= m <= NAKAGAMI_PRODUCT_MAX_M else 0 for m in ms]
    if all(ks):  # one draw: the bands' uniforms in turn, as band-by-band draws would give
        u = rng.random((sum(ks), *size), dtype=np.float32)
        np.subtract(np.float32(1.0), u, out=u)  # (0, 1]
        j = 0
        for b, k in enumerate(ks):
            for i in range(j + 1, j + k):
                np.multiply(u[j], u[i], out=u[j])
            np.log(u[j], out=u[j])
            np.multiply(u[j], np.float32(-1.0 / k), out=out[..., b, :])
            j += k
        return out
    for b, (m, k) in enumerate(zip(ms, ks, strict=True)):
        if k:
            u = np.subtract(np.float32(1.0), rng.random((k, *size), dtype=np.float32))
            np.log(np.multiply.reduce(u, axis=0), out=out[..., b, :])
            out[..., b, :] *= np.float32(-1.0 / k)
        else:
            np.divide(rng.standard_gamma(m, size=size, dtype=np.float32), np.float32(m),
                      out=out[..., b, :])
    return out
